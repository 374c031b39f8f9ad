//! `skein sitl CONFIG`: the configured drones, simulated, behind real sockets on wall time.
//!
//! Each `udp://IP:PORT` drone is a Crazyflie listening there for CRTP datagrams (cflib's
//! `udp://` driver can fly it); each `mavlink+udp://IP:PORT?sysid=N` drone is a PX4 vehicle
//! that sends MAVLink to IP:PORT from its own port, as PX4 SITL does, with PX4's offboard
//! rules and failsafes. The drones spawn hovering at their `start`. With `[mocap] kind =
//! "natnet"` the SITL mocap is served by a NatNet emulator at `mocap.server`, so that
//! `skein fly` on the same config flies them from another process. With `[link]
//! mavlink_key_file` the MAVLink vehicles sign with that key (and refuse what is not signed).

use std::time::{Duration, Instant};

use skein_link::LinkUri;
use skein_metrics::FlightMetrics;
use skein_sitl::{
    MocapSim, Sitl, SitlWorld,
    net::{NetSitl, Vehicle},
};
use skein_types::Vec3;

use crate::{
    config::{FlightConfig, MocapKind},
    sim::{metrics_config, natnet_server},
};

/// Errors of `skein sitl`.
#[derive(Debug, thiserror::Error)]
pub enum SitlHostError {
    /// A drone's URI names no transport `skein sitl` can host.
    #[error("drone {0}: `{1}` cannot be hosted: use udp://IP:PORT (Crazyflie) or mavlink+udp://IP:PORT?sysid=N (PX4)")]
    Unhostable(String, String),
    /// Setting up the world or its sockets failed.
    #[error("{0}")]
    Setup(String),
}

/// After being asked to stop, falling drones get this long to reach the floor.
const FALL_WAIT: Duration = Duration::from_secs(3);

/// What the hosted world looks like at one instant, for the status line.
#[derive(Debug, Clone)]
pub struct HostStatus {
    /// Simulated (= wall) time since start (s).
    pub t_s: f64,
    /// Each drone: name, address, position (m).
    pub drones: Vec<(String, String, Vec3)>,
    /// Each drone's motors run.
    pub motors_on: Vec<bool>,
    /// The crashes so far.
    pub crashes: Vec<skein_sitl::Crash>,
    /// The NatNet emulator's command address, when mocap is served.
    pub natnet: Option<String>,
}

/// The vehicle that hosts a drone URI.
fn vehicle(name: &str, uri: &LinkUri) -> Result<Vehicle, SitlHostError> {
    match uri {
        LinkUri::CrtpUdp { addr } => Ok(Vehicle::Crazyflie { bind: *addr }),
        LinkUri::MavlinkUdp { addr, sysid, connect: false, .. } => {
            Ok(Vehicle::Mavlink { station: *addr, sysid: *sysid, autopilot: skein_link::mav::Autopilot::Px4 })
        }
        other => Err(SitlHostError::Unhostable(name.to_string(), other.to_string())),
    }
}

/// Host `cfg`'s drones for `duration` (forever if `None`) or until `stop` is set, calling
/// `status` once a second.
pub fn serve(
    cfg: &FlightConfig,
    seed: u64,
    duration: Option<Duration>,
    stop: &std::sync::atomic::AtomicBool,
    mut status: impl FnMut(&HostStatus),
) -> Result<HostStatus, SitlHostError> {
    let vehicles = cfg.drones.iter().map(|d| vehicle(&d.name, &d.uri)).collect::<Result<Vec<_>, _>>()?;
    let bodies: Vec<_> = cfg.drones.iter().map(|d| (d.rigid_body.clone(), d.start_world)).collect();
    let mocap = MocapSim { rate_hz: cfg.mocap.rate_hz, noise_m: cfg.mocap.noise_m };
    let mut world = SitlWorld::new(cfg.sitl.clone(), mocap, &bodies, seed, crate::sim::spawn(cfg))
        .map_err(|e| SitlHostError::Setup(e.to_string()))?;
    world.attach_metrics(FlightMetrics::new(metrics_config(cfg)));
    let sitl = Sitl::new(world);
    // The vehicles sign with the flight's key, as the station does.
    let key = cfg.mavlink_key().map_err(|e| SitlHostError::Setup(e.to_string()))?;
    let mut host =
        NetSitl::bind(sitl.clone(), &vehicles, key).map_err(|e| SitlHostError::Setup(format!("sockets: {e}")))?;
    if cfg.mocap.kind == MocapKind::Natnet {
        let server = natnet_server(cfg, false).map_err(|e| SitlHostError::Setup(e.to_string()))?;
        host = host.with_natnet(server, crate::sim::streamed_up(cfg));
    }
    let started = Instant::now();
    let mut next_status = Duration::ZERO;
    let mut asked_at: Option<Duration> = None;
    loop {
        let now = started.elapsed();
        host.advance_to(u64::try_from(now.as_nanos()).unwrap_or(u64::MAX));
        if asked_at.is_none() && (duration.is_some_and(|d| now >= d) || stop.load(std::sync::atomic::Ordering::Relaxed))
        {
            asked_at = Some(now);
        }
        // Asked to stop, a drone whose motors were cut may still be falling: let it land (up
        // to FALL_WAIT), so that its crash is on record.
        let falling = host.sitl().world().drones().iter().any(|d| !d.motors_on() && !d.on_floor());
        let done = asked_at.is_some_and(|a| !falling || now.saturating_sub(a) >= FALL_WAIT);
        if now >= next_status || done {
            next_status += Duration::from_secs(1);
            let snapshot = snapshot(&host, cfg, now);
            status(&snapshot);
            if done {
                return Ok(snapshot);
            }
        }
        std::thread::sleep(Duration::from_micros(500));
    }
}

fn snapshot(host: &NetSitl, cfg: &FlightConfig, now: Duration) -> HostStatus {
    let world = host.sitl().world();
    let drones = cfg
        .drones
        .iter()
        .zip(world.drones())
        .enumerate()
        .map(|(i, (d, cf))| {
            let addr = host.local_addr(i).map_or_else(|| "?".into(), |a| a.to_string());
            (d.name.clone(), addr, cf.state.pos_world)
        })
        .collect();
    HostStatus {
        t_s: now.as_secs_f64(),
        drones,
        motors_on: world.drones().iter().map(|d| d.motors_on()).collect(),
        crashes: world.crashes().to_vec(),
        natnet: host.natnet_addr().map(|a| a.to_string()),
    }
}
