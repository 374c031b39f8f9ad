//! The SITL world behind real sockets: every byte between the station and a simulated drone
//! crosses a real encoder, the loopback network and a real decoder.
//!
//! [`NetSitl`] binds one UDP socket per simulated Crazyflie (raw CRTP, cflib `udp://`
//! compatible) and one per simulated PX4/ArduPilot vehicle (MAVLink, sending to the station's
//! address as PX4 SITL does). Advancing time first applies every datagram that has arrived,
//! then integrates the physics in slices of [`SLICE_NS`], emitting vehicle telemetry on the way.
//! On simulated time ([`NetClock`]) the station sends, then sleeps, and the sleep delivers, so a
//! flight is as reproducible as in-process; on wall time (`skein sitl`) it runs live.

pub mod crtp_log;
pub mod crtp_param;
mod crtp_port;
pub mod crtp_services;
mod mav_port;

pub use crtp_port::{CrtpPort, CrtpPortStats};
pub use mav_port::{MavPort, MavPortStats};

use std::{
    net::SocketAddr,
    sync::{Arc, Mutex, MutexGuard},
};

use skein_types::{BoxFuture, Clock};

use skein_link::mav::Autopilot;

use crate::Sitl;

/// Physics slice between socket reads and telemetry (ns): 2 ms, one physics step at 500 Hz.
pub const SLICE_NS: u64 = 2_000_000;

/// How a simulated drone is reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Vehicle {
    /// A Crazyflie listening for CRTP datagrams on `bind` (port 0: any free port).
    Crazyflie {
        /// Address to listen on.
        bind: SocketAddr,
    },
    /// A PX4 or ArduPilot vehicle sending MAVLink to the station at `station` as system `sysid`.
    Mavlink {
        /// The station's MAVLink address.
        station: SocketAddr,
        /// System id.
        sysid: u8,
        /// Autopilot behaviour (PX4 or ArduPilot).
        autopilot: Autopilot,
    },
}

/// The SITL mocap system served over NatNet: world frames are published as they are captured.
#[derive(Debug)]
struct NatNetOut {
    server: crate::natnet_server::NatNetServer,
    up: skein_mocap::UpAxis,
    /// Frames taken from the world, to publish (rigid body `i` streams as id `i + 1`).
    frames: Vec<skein_mocap::MocapFrame>,
}

#[derive(Debug)]
enum Port {
    Crtp(CrtpPort),
    Mav(Box<MavPort>),
}

/// A SITL world whose drones are reached over UDP.
#[derive(Debug)]
pub struct NetSitl {
    sitl: Sitl,
    ports: Vec<Port>,
    natnet: Option<NatNetOut>,
}

impl NetSitl {
    /// Put drone `i` of `sitl` behind `vehicles[i]`.
    pub fn bind(sitl: Sitl, vehicles: &[Vehicle], signing_key: Option<[u8; 32]>) -> std::io::Result<Self> {
        let mut ports = Vec::with_capacity(vehicles.len());
        for (i, v) in vehicles.iter().enumerate() {
            ports.push(match *v {
                Vehicle::Crazyflie { bind } => Port::Crtp(CrtpPort::bind(i, bind)?),
                Vehicle::Mavlink { station, sysid, autopilot } => {
                    let (start, held) = {
                        let world = sitl.world();
                        let start = world.drones().get(i).map_or_else(Default::default, |d| d.state.pos_world);
                        (start, world.spawn() == crate::Spawn::Hovering)
                    };
                    Port::Mav(Box::new(MavPort::bind(i, station, sysid, autopilot, start, held, signing_key)?))
                }
            });
        }
        Ok(Self { sitl, ports, natnet: None })
    }

    /// Serve the world's mocap frames from `server` (a NatNet emulator whose bodies are the
    /// world's rigid bodies with streaming ids 1, 2, ...), in the axes `up` (as Motive would
    /// stream them). The in-process mocap source then sees no frames: they go over the wire.
    pub fn with_natnet(mut self, server: crate::natnet_server::NatNetServer, up: skein_mocap::UpAxis) -> Self {
        self.natnet = Some(NatNetOut { server, up, frames: Vec::new() });
        self
    }

    /// Answer NatNet clients without advancing time (while a client connects).
    pub fn pump_natnet(&mut self) {
        if let Some(n) = self.natnet.as_mut()
            && let Err(e) = n.server.pump()
        {
            tracing::warn!(error = %e, "SITL NatNet server");
        }
    }

    /// The NatNet emulator's command address, if one is attached.
    pub fn natnet_addr(&self) -> Option<SocketAddr> {
        self.natnet.as_ref().and_then(|n| n.server.local_addr().ok())
    }

    /// The address drone `i` listens on (its local socket address).
    pub fn local_addr(&self, i: usize) -> Option<SocketAddr> {
        match self.ports.get(i)? {
            Port::Crtp(p) => p.local_addr().ok(),
            Port::Mav(p) => p.local_addr().ok(),
        }
    }

    /// The shared world.
    pub fn sitl(&self) -> &Sitl {
        &self.sitl
    }

    /// Counters of drone `i`'s CRTP socket, if it is a Crazyflie.
    pub fn crtp_stats(&self, i: usize) -> Option<CrtpPortStats> {
        match self.ports.get(i)? {
            Port::Crtp(p) => Some(p.stats()),
            Port::Mav(_) => None,
        }
    }

    /// Counters of drone `i`'s MAVLink socket, if it is a MAVLink vehicle.
    pub fn mav_stats(&self, i: usize) -> Option<MavPortStats> {
        match self.ports.get(i)? {
            Port::Mav(p) => Some(p.stats()),
            Port::Crtp(_) => None,
        }
    }

    /// The MAVLink behaviour of drone `i` (mode, arming, failsafes), if it is a MAVLink vehicle.
    pub fn mav_model(&self, i: usize) -> Option<&crate::px4::Px4Model> {
        match self.ports.get(i)? {
            Port::Mav(p) => Some(p.model()),
            Port::Crtp(_) => None,
        }
    }

    /// Apply what has arrived, then integrate to `t_ns` slice by slice.
    pub fn advance_to(&mut self, t_ns: u64) {
        let mut world = self.sitl.world();
        loop {
            for p in &mut self.ports {
                match p {
                    Port::Crtp(p) => p.pump(&mut world),
                    Port::Mav(p) => p.pump(&mut world),
                }
            }
            if let Some(n) = self.natnet.as_mut() {
                n.serve(&mut world);
            }
            let now = world.t_ns();
            if now >= t_ns {
                return;
            }
            world.advance_to((now + SLICE_NS).min(t_ns).max(now + 1));
            for p in &mut self.ports {
                if let Port::Mav(p) = p {
                    p.tick(&mut world);
                }
            }
            if world.t_ns() == now {
                return; // t_ns falls inside a physics step
            }
        }
    }

    /// A clock on simulated time that pumps the sockets while it advances.
    pub fn into_clock(self) -> NetClock {
        NetClock(Arc::new(Mutex::new(self)))
    }
}

impl NatNetOut {
    /// Answer clients, then publish every frame that has reached the wire by now (frames
    /// delivered together go out back to back).
    fn serve(&mut self, world: &mut crate::SitlWorld) {
        if let Err(e) = self.server.pump() {
            tracing::warn!(error = %e, "SITL NatNet server");
        }
        world.drain_frames(&mut self.frames);
        let back = self.up.rotation().inverse();
        for f in self.frames.drain(..) {
            let bodies: Vec<_> = f
                .bodies
                .iter()
                .enumerate()
                .map(|(i, b)| {
                    let id = i32::try_from(i + 1).unwrap_or(i32::MAX);
                    (id, back * b.pos_world, back * b.quat_world_body, b.tracked)
                })
                .collect();
            // Stamped on the mocap system's clock: mid-exposure at capture, sent a latency later.
            let latency_ns = f.latency_ns.unwrap_or(0);
            let exposure_ns = f.t_source_ns.unwrap_or_else(|| f.t_ns.saturating_sub(latency_ns));
            let transmit_ns = exposure_ns.saturating_add(latency_ns);
            if let Err(e) = self.server.publish_stamped_ns(f.frame_number, exposure_ns, transmit_ns, &bodies) {
                tracing::warn!(error = %e, "SITL NatNet publish");
            }
        }
    }
}

/// Simulated time for a [`NetSitl`]: `sleep_until` delivers the datagrams, then advances.
#[derive(Debug, Clone)]
pub struct NetClock(Arc<Mutex<NetSitl>>);

impl NetClock {
    /// The hosted world.
    pub fn host(&self) -> MutexGuard<'_, NetSitl> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Clock for NetClock {
    fn now_ns(&self) -> u64 {
        self.host().sitl.world().t_ns()
    }

    fn sleep_until(&self, t_ns: u64) -> BoxFuture<'_, ()> {
        self.host().advance_to(t_ns);
        Box::pin(std::future::ready(()))
    }
}
