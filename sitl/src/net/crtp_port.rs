//! A simulated Crazyflie behind a UDP socket speaking raw CRTP, as CrazySim does: cflib's
//! `udp://` driver, and the station's `CrtpUdpLink`, can both fly it.

use std::{
    io::ErrorKind,
    net::{SocketAddr, UdpSocket},
};

use skein_link::{Command, crtp, crtp::CrtpMessage};
use skein_types::Setpoint;

use crate::SitlWorld;

/// Counters of one simulated Crazyflie's socket.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CrtpPortStats {
    /// Datagrams received.
    pub received: u64,
    /// Datagrams that did not decode.
    pub rejected: u64,
    /// Setpoints applied.
    pub setpoints: u64,
    /// Decoded commands the simulation does not act on (high-level commander, arming).
    pub ignored: u64,
}

/// Drone `index` of the world, listening on one UDP socket.
#[derive(Debug)]
pub struct CrtpPort {
    index: usize,
    socket: UdpSocket,
    peer: Option<SocketAddr>,
    buf: [u8; 64],
    stats: CrtpPortStats,
}

impl CrtpPort {
    /// Bind drone `index` to `addr` (port 0 picks a free one).
    pub fn bind(index: usize, addr: SocketAddr) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_nonblocking(true)?;
        Ok(Self { index, socket, peer: None, buf: [0; 64], stats: CrtpPortStats::default() })
    }

    /// The address the drone listens on.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Counters so far.
    pub fn stats(&self) -> CrtpPortStats {
        self.stats
    }

    /// Apply every datagram that has arrived to the world, at the world's current time.
    pub fn pump(&mut self, world: &mut SitlWorld) {
        loop {
            let (n, from) = match self.socket.recv_from(&mut self.buf) {
                Ok(r) => r,
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => continue,
                Err(e) => {
                    tracing::warn!(drone = self.index, error = %e, "SITL CRTP socket");
                    return;
                }
            };
            self.stats.received += 1;
            self.peer = Some(from);
            let packet = &self.buf[..n];
            if crtp::is_null(packet) {
                // cflib's scan probes with a null packet and waits for any answer.
                let _ = self.socket.send_to(&[0xff], from);
                continue;
            }
            match crtp::decode(packet) {
                Ok(msg) => self.apply(world, &msg),
                Err(_) => self.stats.rejected += 1,
            }
        }
    }

    fn apply(&mut self, world: &mut SitlWorld, msg: &CrtpMessage) {
        let cmd = match msg {
            CrtpMessage::FullState { pos_world, vel_world, acc_world, quat, .. } => {
                let yaw = quat.euler_angles().2;
                Setpoint::new(*pos_world, *vel_world, *acc_world, yaw).ok().map(Command::Setpoint)
            }
            CrtpMessage::Position { pos_world, yaw_deg } => {
                let z = skein_types::Vec3::zeros();
                Setpoint::new(*pos_world, z, z, yaw_deg.to_radians()).ok().map(Command::Setpoint)
            }
            CrtpMessage::NotifySetpointsStop { .. } => Some(Command::NotifyStop),
            // The firmware's stop setpoint turns the motors off; mid-air that is an emergency stop.
            CrtpMessage::Stop | CrtpMessage::EmergencyStop => Some(Command::EmergencyStop),
            CrtpMessage::ExtPose { pos_world, quat } => {
                Some(Command::ExternalPose { pos_world: *pos_world, quat_world_body: *quat })
            }
            CrtpMessage::ExtPosition { pos_world } => {
                Some(Command::ExternalPose { pos_world: *pos_world, quat_world_body: Default::default() })
            }
            _ => None,
        };
        match cmd {
            Some(cmd) => {
                if matches!(cmd, Command::Setpoint(_)) {
                    self.stats.setpoints += 1;
                }
                world.command(self.index, &cmd);
            }
            None => self.stats.ignored += 1,
        }
    }
}
