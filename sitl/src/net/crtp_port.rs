//! A simulated Crazyflie behind a UDP socket speaking raw CRTP, as CrazySim does: cflib's
//! `udp://` driver (its `Crazyflie` class included), and the station's `CrtpUdpLink`, can both
//! fly it.
//!
//! Every packet received is answered, as the Crazyradio's ack channel would carry the drone's
//! answer or an empty ack: with the firmware's reply where it has one (supervisor arming and
//! info, high-level commander results, the log and parameter subsystems of
//! [`super::crtp_log`] and [`super::crtp_param`], the services of [`super::crtp_services`]),
//! else with a null packet `[0xFF]`. Started log blocks send their data on their own, at their
//! period, to the last address heard from. Inside the drone's `link_faults` windows datagrams
//! are dropped both ways, unanswered, and no log data goes out; once the drone has heard
//! nothing for the radio's activity timeout (1 s) its logging is reset, as the firmware does
//! (`logRunBlock` when `crtpIsConnected` fails). Over UDP only a link fault can cause that:
//! cflib's UDP driver sends nothing while it has nothing to say, so silence alone is not
//! taken for a lost link.
//!
//! `radio.rssi` is modelled as a radio at the world origin: -40 dBm at 1 m, falling off as
//! free space (20 dB a decade), at least 0.1 m away.

use std::{
    io::ErrorKind,
    net::{SocketAddr, UdpSocket},
};

use skein_link::{crtp, crtp::CrtpMessage};
use skein_types::{Setpoint, Vec3};

use super::{
    crtp_log::LogService,
    crtp_param,
    crtp_services::{self, packet},
};
use crate::{CrazyflieSim, HlError, SitlWorld, crazyflie::tables::LogInputs};

/// Counters of one simulated Crazyflie's socket.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CrtpPortStats {
    /// Datagrams received (outside link faults).
    pub received: u64,
    /// Datagrams that did not decode.
    pub rejected: u64,
    /// Setpoints applied (streamed, stop and legacy zero-thrust).
    pub setpoints: u64,
    /// High-level commander commands applied (accepted or refused by the planner).
    pub high_level: u64,
    /// Decoded packets the simulation does not act on (velocity setpoints, packed poses).
    pub ignored: u64,
    /// Answers sent: null-packet acks and firmware replies.
    pub answered: u64,
    /// Datagrams dropped by a link fault.
    pub dropped: u64,
    /// Log data packets sent.
    pub log_packets: u64,
    /// Parameter writes answered (applied, or an unknown id).
    pub param_writes: u64,
}

/// Drone `index` of the world, listening on one UDP socket.
#[derive(Debug)]
pub struct CrtpPort {
    index: usize,
    socket: UdpSocket,
    peer: Option<SocketAddr>,
    buf: [u8; 64],
    stats: CrtpPortStats,
    radio: Box<Radio>,
}

/// The log subsystem and what the radio knows of the link.
#[derive(Debug, Default)]
struct Radio {
    log: LogService,
    /// When a datagram last arrived (world time, ns).
    last_heard_ns: Option<u64>,
    /// Since when a link fault cuts the drone off (world time, ns).
    cut_since_ns: Option<u64>,
}

/// The radio's activity timeout (`RADIO_ACTIVITY_TIMEOUT_MS`, ns).
const ACTIVITY_TIMEOUT_NS: u64 = 1_000_000_000;

/// The supervisor port and its channels (`crtp_supervisor.h`); answers set bit 7 of the command.
const PORT_SUPERVISOR: u8 = 9;
const CMD_RESPONSE: u8 = 0x80;
const CMD_GET_STATE_BITFIELD: u8 = 0x0C;
/// Legacy RPYT setpoints (`crtp_commander_rpyt.c`): 3 f32 angles and a u16 thrust.
const PORT_RPYT: u8 = 3;

impl CrtpPort {
    /// Bind drone `index` to `addr` (port 0 picks a free one).
    pub fn bind(index: usize, addr: SocketAddr) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_nonblocking(true)?;
        Ok(Self { index, socket, peer: None, buf: [0; 64], stats: CrtpPortStats::default(), radio: Box::default() })
    }

    /// The address the drone listens on.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Counters so far.
    pub fn stats(&self) -> CrtpPortStats {
        self.stats
    }

    /// Apply every datagram that has arrived to the world, at the world's current time, then
    /// send the log data that is due.
    pub fn pump(&mut self, world: &mut SitlWorld) {
        self.receive(world);
        self.send_logs(world);
    }

    fn receive(&mut self, world: &mut SitlWorld) {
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
            if !world.link_up(self.index) {
                self.stats.dropped += 1;
                continue;
            }
            self.stats.received += 1;
            self.peer = Some(from);
            self.radio.last_heard_ns = Some(world.t_ns());
            let request = self.buf[..n].to_vec();
            let answer = self.answer(world, &request).unwrap_or_else(|| crtp::NULL_PACKET.to_vec());
            if self.socket.send_to(&answer, from).is_ok() {
                self.stats.answered += 1;
            }
        }
    }

    /// Apply one packet; the firmware's reply, if it sends one.
    fn answer(&mut self, world: &mut SitlWorld, request: &[u8]) -> Option<Vec<u8>> {
        if crtp::is_null(request) {
            return None;
        }
        if let Some(reply) = crtp_services::reply(request) {
            return Some(reply);
        }
        let t = world.t_ns();
        let cf = world.drone_mut(self.index)?;
        match crtp::port_of(request[0]) {
            crtp::PORT_LOG => return self.radio.log.answer(t, request),
            crtp::PORT_PARAM => {
                let reply = crtp_param::answer(cf, request);
                self.stats.param_writes += u64::from(crtp::channel_of(request[0]) == 2 && reply.is_some());
                return reply;
            }
            _ => {}
        }
        if let Some(reply) = supervisor_info(cf, request) {
            return Some(reply);
        }
        if crtp::port_of(request[0]) == PORT_RPYT && request.len() == 15 {
            // cflib's close_link sends a zero RPYT setpoint: motors off, as the stop setpoint.
            if request[13..15] == [0, 0] {
                self.stats.setpoints += 1;
                cf.stop_setpoint(t);
            } else {
                self.stats.ignored += 1;
            }
            return None;
        }
        match crtp::decode(request) {
            Ok(msg) => self.apply(cf, t, request, &msg),
            Err(_) => {
                self.stats.rejected += 1;
                None
            }
        }
    }

    fn apply(&mut self, cf: &mut CrazyflieSim, t: u64, request: &[u8], msg: &CrtpMessage) -> Option<Vec<u8>> {
        let setpoint = |pos: &Vec3, vel: &Vec3, acc: &Vec3, yaw: f64| Setpoint::new(*pos, *vel, *acc, yaw).ok();
        let z = Vec3::zeros();
        match msg {
            CrtpMessage::FullState { pos_world, vel_world, acc_world, quat, .. } => {
                self.streamed(cf, t, setpoint(pos_world, vel_world, acc_world, quat.euler_angles().2))
            }
            CrtpMessage::Position { pos_world, yaw_deg } => {
                self.streamed(cf, t, setpoint(pos_world, &z, &z, yaw_deg.to_radians()))
            }
            CrtpMessage::Stop => {
                self.stats.setpoints += 1;
                cf.stop_setpoint(t);
            }
            CrtpMessage::NotifySetpointsStop { .. } => cf.notify_setpoints_stop(),
            CrtpMessage::EmergencyStop => cf.emergency_stop(),
            CrtpMessage::EmergencyStopWatchdog => cf.emergency_stop_watchdog(t),
            CrtpMessage::ExtPose { .. } | CrtpMessage::ExtPosition { .. } => cf.external_pose(),
            CrtpMessage::Arm(do_arm) => {
                let ok = cf.request_arming(*do_arm);
                // Supervisor form (9/1) answers [0x81, ok, armed]; legacy platform form (13/0) [1, ok, armed].
                let cmd = if crtp::port_of(request[0]) == PORT_SUPERVISOR { CMD_RESPONSE | 1 } else { 1 };
                let (port, ch) = (crtp::port_of(request[0]), crtp::channel_of(request[0]));
                return Some(packet(port, ch, &[cmd, u8::from(ok), u8::from(cf.is_armed())]));
            }
            CrtpMessage::Takeoff { .. }
            | CrtpMessage::Land { .. }
            | CrtpMessage::GoTo { .. }
            | CrtpMessage::HighLevelStop { .. } => return self.high_level(cf, t, request, msg),
            CrtpMessage::VelocityWorld { .. } | CrtpMessage::ExtPosePacked(_) | CrtpMessage::ExtPositionPacked(_) => {
                self.stats.ignored += 1
            }
        }
        None
    }

    fn streamed(&mut self, cf: &mut CrazyflieSim, t: u64, sp: Option<Setpoint>) {
        match sp {
            Some(sp) => {
                self.stats.setpoints += 1;
                cf.set_setpoint(t, sp);
            }
            None => self.stats.rejected += 1,
        }
    }

    /// A high-level command, for every drone (group mask 0) or none (we are in no group, as the
    /// firmware's default `group_mask` 0); answered `[command, data[1], data[2], result]`.
    fn high_level(&mut self, cf: &mut CrazyflieSim, t: u64, request: &[u8], msg: &CrtpMessage) -> Option<Vec<u8>> {
        self.stats.high_level += 1;
        let yaw_of = |yaw: f64, current: bool| if current { None } else { Some(yaw) };
        let result = match *msg {
            CrtpMessage::Takeoff { group_mask: 0, height_m, yaw_rad, use_current_yaw, duration_s } => {
                cf.hl_takeoff(t, height_m, yaw_of(yaw_rad, use_current_yaw), duration_s)
            }
            CrtpMessage::Land { group_mask: 0, height_m, yaw_rad, use_current_yaw, duration_s } => {
                cf.hl_land(t, height_m, yaw_of(yaw_rad, use_current_yaw), duration_s)
            }
            CrtpMessage::GoTo { group_mask: 0, relative, linear, pos, yaw_rad, duration_s } => {
                cf.hl_go_to(t, pos, yaw_rad, duration_s, relative, linear)
            }
            CrtpMessage::HighLevelStop { group_mask: 0 } => {
                cf.hl_stop();
                Ok(())
            }
            _ => Ok(()),
        };
        let mut answer = request.get(..4).map(<[u8]>::to_vec).unwrap_or_else(|| request.to_vec());
        answer.resize(4, 0);
        answer[3] = result.err().map_or(0, HlError::code);
        Some(answer)
    }
}

impl CrtpPort {
    /// Send the log data due now to the last address heard from; reset logging once a link
    /// fault has cut the drone off for the radio's activity timeout.
    fn send_logs(&mut self, world: &SitlWorld) {
        let t = world.t_ns();
        if !world.link_up(self.index) {
            let since = *self.radio.cut_since_ns.get_or_insert(t);
            if t.saturating_sub(since) >= ACTIVITY_TIMEOUT_NS {
                self.radio.log.reset();
            }
            return;
        }
        self.radio.cut_since_ns = None;
        let (Some(peer), Some(cf)) = (self.peer, world.drones().get(self.index)) else { return };
        let connected = self.radio.last_heard_ns.is_some_and(|h| t.saturating_sub(h) < ACTIVITY_TIMEOUT_NS);
        let inputs = LogInputs { cf, rssi: rssi_at(&cf.state.pos_world), connected };
        for p in self.radio.log.due(t, &inputs) {
            if self.socket.send_to(&p, peer).is_ok() {
                self.stats.log_packets += 1;
            }
        }
    }
}

/// `radio.rssi` (-dBm) of a drone at `pos_world` from a radio at the origin: 40 at 1 m, 20 dB
/// more a decade farther, at least 0.1 m away.
fn rssi_at(pos_world: &Vec3) -> u8 {
    let d = pos_world.norm().max(0.1);
    let rssi = (40.0 + 20.0 * d.log10()).round().clamp(0.0, 255.0);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // rounded, within u8
    let rssi = rssi as u8;
    rssi
}

/// The supervisor's info channel (9/0): the state bitfield (`0x0C`) or one bit (`0x01..=0x0B`).
fn supervisor_info(cf: &CrazyflieSim, request: &[u8]) -> Option<Vec<u8>> {
    let (&hdr, data) = request.split_first()?;
    if crtp::port_of(hdr) != PORT_SUPERVISOR || crtp::channel_of(hdr) != 0 {
        return None;
    }
    let cmd = *data.first()?;
    let bits = cf.info_bitfield();
    match cmd {
        CMD_GET_STATE_BITFIELD => {
            let [lo, hi] = bits.to_le_bytes();
            Some(packet(PORT_SUPERVISOR, 0, &[CMD_RESPONSE | cmd, lo, hi]))
        }
        1..=0x0B => Some(packet(PORT_SUPERVISOR, 0, &[CMD_RESPONSE | cmd, u8::from(bits >> (cmd - 1) & 1 == 1)])),
        _ => None,
    }
}
