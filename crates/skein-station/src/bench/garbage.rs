//! `skein bench garbage`: what a flood of garbage datagrams costs the station, and whether the
//! flight notices.
//!
//! A SITL flight on wall time (`skein sim --transport mavlink --realtime`: PX4 vehicles behind
//! loopback sockets, the mocap through the NatNet emulator when the config says so) is flown
//! once quiet, then once per target with a thread sending `rate_hz` datagrams of `size_bytes`
//! bytes of 0xFE from another port to one of the station's sockets (the shared MAVLink socket,
//! the NatNet client's). Reported per flight: the process's CPU time over the flight less the
//! attacker thread's own, as % of one core (the SITL's physics run in the same process, so the
//! quiet flight is the baseline to subtract), and the flight's outcome. A last check floods a
//! CRTP link's socket (connected to its drone, so the kernel should drop what comes from
//! elsewhere) while the link polls at 50 Hz.

use std::{
    net::{SocketAddr, UdpSocket},
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    thread::JoinHandle,
    time::{Duration, Instant},
};

use serde::Serialize;
use skein_link::Link;
use skein_transport::CrtpUdpLink;

use crate::{
    FlightConfig, SimError, SimTransport, SitlRig,
    clock::PacedClock,
    cpu::{process_cpu_s, thread_cpu_s},
};

/// The flood.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloodSpec {
    /// Datagrams per second.
    pub rate_hz: f64,
    /// Bytes per datagram (all 0xFE, MAVLink 1's start marker).
    pub size_bytes: usize,
    /// Seed of the flight's noise.
    pub seed: u64,
}

impl Default for FloodSpec {
    fn default() -> Self {
        Self { rate_hz: 1000.0, size_bytes: 4096, seed: 1 }
    }
}

/// One flight, quiet or flooded.
#[derive(Debug, Clone, Serialize)]
pub struct FloodedFlight {
    /// The station socket flooded (`none`: the quiet baseline).
    pub target: String,
    /// Garbage datagrams sent during the flight.
    pub datagrams: u64,
    /// Their rate over the flight (Hz).
    pub flood_rate_hz: f64,
    /// Wall time of the flight (s).
    pub wall_s: f64,
    /// The station process's CPU over the flight, less the attacker's, % of one core.
    pub station_cpu_pct: f64,
    /// The attacker thread's own CPU, % of one core.
    pub attacker_cpu_pct: f64,
    /// Drones that reached their goals, of all.
    pub reached: usize,
    /// Drones flown.
    pub agents: usize,
    /// Transition time (s), when every drone arrived.
    pub transition_time_s: Option<f64>,
    /// Closest approach of two drones (m).
    pub min_distance_m: f64,
    /// Why the station brought the swarm down early, if it did.
    pub aborted: Option<String>,
    /// Setpoints and poses the links could not send, all drones.
    pub link_lost: u64,
    /// Every drone arrived, nothing aborted, and (a flooded flight) its transition time is
    /// within [`UNAFFECTED_S`] of the quiet flight's.
    pub unaffected: bool,
}

/// How far a flooded flight's transition time may be from the quiet one's and still count as
/// unaffected (s): the flights are seeded alike, but on wall time.
pub const UNAFFECTED_S: f64 = 0.25;

/// The CRTP link under a flood.
#[derive(Debug, Clone, Serialize)]
pub struct CrtpFlood {
    /// Garbage datagrams sent to the link's socket.
    pub datagrams: u64,
    /// Packets the link received (the flood's only, its drone is silent).
    pub received: u64,
    /// CPU of the thread polling the link at 50 Hz, % of one core.
    pub poll_cpu_pct: f64,
}

/// Every flight and the CRTP check.
#[derive(Debug, Clone, Serialize)]
pub struct GarbageBench {
    /// The config flown.
    pub config: String,
    /// Datagrams per second of each flood.
    pub rate_hz: f64,
    /// Bytes per datagram.
    pub size_bytes: usize,
    /// The quiet flight first, then one per flooded socket.
    pub flights: Vec<FloodedFlight>,
    /// The CRTP link's check.
    pub crtp: CrtpFlood,
}

/// A thread sending `spec`'s garbage to `target` until `stop`; gives the datagrams sent and
/// its own CPU time (s).
fn flood(target: SocketAddr, spec: FloodSpec, stop: Arc<AtomicBool>) -> std::io::Result<JoinHandle<(u64, f64)>> {
    let socket = UdpSocket::bind(SocketAddr::from(([127, 0, 0, 1], 0)))?;
    Ok(std::thread::spawn(move || {
        let cpu0 = thread_cpu_s().unwrap_or(0.0);
        let garbage = vec![0xFEu8; spec.size_bytes];
        let start = Instant::now();
        let mut sent = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let due = (start.elapsed().as_secs_f64() * spec.rate_hz) as u64;
            while sent < due {
                // A full buffer at the station drops it: that is part of a flood.
                let _ = socket.send_to(&garbage, target);
                sent += 1;
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        (sent, thread_cpu_s().unwrap_or(0.0) - cpu0)
    }))
}

/// Fly `cfg` on wall time with `target` (a key of [`SitlRig::station_sockets`]) flooded.
fn fly(cfg: &FlightConfig, spec: FloodSpec, target: Option<&str>) -> Result<FloodedFlight, SimError> {
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async {
        let mut rig = SitlRig::with_transport(cfg, spec.seed, SimTransport::Mavlink)?;
        rig.clock = Arc::new(PacedClock::new(rig.clock));
        let addr = match target {
            None => None,
            Some(t) => Some(
                rig.station_sockets
                    .iter()
                    .find(|(k, _)| *k == t)
                    .map(|(_, a)| *a)
                    .ok_or_else(|| SimError::Setup(format!("this flight has no {t} socket to flood")))?,
            ),
        };
        let stop = Arc::new(AtomicBool::new(false));
        let (cpu0, started) = (process_cpu_s(), Instant::now());
        let attacker = addr.map(|a| flood(a, spec, stop.clone())).transpose()?;
        let out = rig.fly(cfg, spec.seed).await;
        stop.store(true, Ordering::Relaxed);
        let (datagrams, attacker_s) = attacker.map_or((0, 0.0), |h| h.join().unwrap_or((0, 0.0)));
        let wall_s = started.elapsed().as_secs_f64();
        let station_s = process_cpu_s().zip(cpu0).map_or(f64::NAN, |(b, a)| b - a - attacker_s);
        let out = out?;
        Ok(FloodedFlight {
            target: target.unwrap_or("none").to_string(),
            datagrams,
            flood_rate_hz: datagrams as f64 / wall_s,
            wall_s,
            station_cpu_pct: 100.0 * station_s / wall_s,
            attacker_cpu_pct: 100.0 * attacker_s / wall_s,
            reached: out.summary.reached,
            agents: out.summary.agents,
            transition_time_s: out.summary.transition_time_s,
            min_distance_m: out.summary.min_distance_m,
            aborted: out.report.aborted.clone(),
            link_lost: out.report.links.iter().map(|l| l.lost).sum(),
            unaffected: out.summary.reached == out.summary.agents && out.report.aborted.is_none(),
        })
    })
}

/// Flood a CRTP link's socket for `seconds` while it polls at 50 Hz.
fn crtp(spec: FloodSpec, seconds: f64) -> std::io::Result<CrtpFlood> {
    let drone = UdpSocket::bind(SocketAddr::from(([127, 0, 0, 1], 0)))?;
    let mut link = CrtpUdpLink::connect(drone.local_addr()?)?;
    let stop = Arc::new(AtomicBool::new(false));
    let attacker = flood(link.local_addr()?, spec, stop.clone())?;
    let (cpu0, start) = (thread_cpu_s().unwrap_or(0.0), Instant::now());
    let mut telemetry = Vec::new();
    let mut tick = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        // Poll errors (an ICMP answer from the silent drone socket) do not matter here.
        let _ = link.poll(tick * 20_000_000, &mut telemetry);
        tick += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
    let poll_s = thread_cpu_s().unwrap_or(0.0) - cpu0;
    stop.store(true, Ordering::Relaxed);
    let (datagrams, _) = attacker.join().unwrap_or((0, 0.0));
    Ok(CrtpFlood { datagrams, received: link.stats().received, poll_cpu_pct: 100.0 * poll_s / seconds })
}

/// Run every flight of the benchmark on `cfg`, calling `progress(done, total)` between them.
pub fn run(
    cfg: &FlightConfig,
    spec: FloodSpec,
    mut progress: impl FnMut(usize, usize),
) -> Result<GarbageBench, SimError> {
    let mut targets = vec![None, Some("mavlink")];
    if cfg.mocap.kind == crate::config::MocapKind::Natnet {
        targets.push(Some("natnet"));
    }
    let total = targets.len() + 1;
    let mut flights = Vec::new();
    for (i, t) in targets.into_iter().enumerate() {
        progress(i, total);
        let mut f = fly(cfg, spec, t)?;
        if let (Some(quiet), Some(t)) =
            (flights.first().and_then(|q: &FloodedFlight| q.transition_time_s), f.transition_time_s)
        {
            f.unaffected &= (t - quiet).abs() <= UNAFFECTED_S;
        }
        flights.push(f);
    }
    progress(total - 1, total);
    let crtp = crtp(spec, 3.0)?;
    progress(total, total);
    Ok(GarbageBench { config: cfg.name.clone(), rate_hz: spec.rate_hz, size_bytes: spec.size_bytes, flights, crtp })
}
