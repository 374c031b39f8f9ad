//! One Crazyflie as raw CRTP datagrams over UDP: one datagram is one packet (header byte and
//! up to 30 bytes of payload, no checksum), as cflib's `udp://` driver and CrazySim speak it.

use std::{
    io::ErrorKind,
    net::{SocketAddr, UdpSocket},
};

use skein_link::{Command, Link, LinkError, LinkStats, Telemetry, crtp};

/// How long the last setpoint stays valid after a notify-setpoint-stop (ms), before the
/// onboard high-level commander takes over.
const NOTIFY_STOP_VALID_MS: u32 = 100;

/// A Crazyflie (or a simulator) at a UDP address.
#[derive(Debug)]
pub struct CrtpUdpLink {
    socket: UdpSocket,
    stats: LinkStats,
    buf: Vec<u8>,
}

impl CrtpUdpLink {
    /// Open a non-blocking socket on an ephemeral port, connected to `addr`.
    pub fn connect(addr: SocketAddr) -> std::io::Result<Self> {
        let local: SocketAddr =
            if addr.is_ipv4() { ([0, 0, 0, 0], 0).into() } else { "[::]:0".parse().map_err(std::io::Error::other)? };
        let socket = UdpSocket::bind(local)?;
        socket.connect(addr)?;
        socket.set_nonblocking(true)?;
        Ok(Self { socket, stats: LinkStats::default(), buf: vec![0; 64] })
    }

    /// The socket's local address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Encode `msg` and send it as one datagram.
    pub fn send_message(&mut self, msg: &crtp::CrtpMessage) -> Result<(), LinkError> {
        let packet = crtp::encode(msg).map_err(|e| LinkError::Transport(format!("CRTP encode: {e}")))?;
        self.send_bytes(&packet)
    }

    fn send_bytes(&mut self, packet: &[u8]) -> Result<(), LinkError> {
        match self.socket.send(packet) {
            Ok(_) => {
                self.stats.sent += 1;
                Ok(())
            }
            // A full socket buffer drops this packet; the next setpoint follows within a tick.
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                self.stats.lost += 1;
                Ok(())
            }
            Err(e) => {
                self.stats.lost += 1;
                Err(LinkError::Transport(e.to_string()))
            }
        }
    }
}

/// The CRTP message that carries a station command.
pub fn crtp_message(cmd: &Command) -> crtp::CrtpMessage {
    match cmd {
        Command::Setpoint(sp) => crtp::full_state(sp),
        Command::NotifyStop => crtp::CrtpMessage::NotifySetpointsStop { remain_valid_ms: NOTIFY_STOP_VALID_MS },
        Command::EmergencyStop => crtp::CrtpMessage::EmergencyStop,
        Command::Arm => crtp::CrtpMessage::Arm(true),
        // The generic commander's stop setpoint: motors off until the next setpoint.
        Command::StopMotors => crtp::CrtpMessage::Stop,
        Command::Takeoff { height_m, duration_s } => crtp::CrtpMessage::Takeoff {
            group_mask: 0,
            height_m: *height_m,
            yaw_rad: 0.0,
            use_current_yaw: true,
            duration_s: *duration_s,
        },
        Command::Land { height_m, duration_s } => crtp::CrtpMessage::Land {
            group_mask: 0,
            height_m: *height_m,
            yaw_rad: 0.0,
            use_current_yaw: true,
            duration_s: *duration_s,
        },
        Command::ExternalPose { pos_world, quat_world_body } => {
            crtp::CrtpMessage::ExtPose { pos_world: *pos_world, quat: *quat_world_body }
        }
    }
}

impl Link for CrtpUdpLink {
    fn send(&mut self, _t_ns: u64, cmd: &Command) -> Result<(), LinkError> {
        if matches!(cmd, Command::EmergencyStop) {
            // Firmware before CRTP protocol 12 stops only on the localization port's form, later
            // firmware on the supervisor's; the version is unknown here, so send both.
            let legacy = crtp::encode_for_protocol(&crtp::CrtpMessage::EmergencyStop, 11)
                .map_err(|e| LinkError::Transport(format!("CRTP encode: {e}")))?;
            self.send_bytes(&legacy)?;
        }
        self.send_message(&crtp_message(cmd))
    }

    /// Drain the socket. The Crazyflie's downlink (console, log blocks) is counted, not decoded:
    /// the station's state comes from mocap. Packets on ports we speak that fail to decode are
    /// counted as rejected.
    fn poll(&mut self, _t_ns: u64, _out: &mut Vec<Telemetry>) -> Result<(), LinkError> {
        loop {
            match self.socket.recv(&mut self.buf) {
                Ok(n) => {
                    self.stats.received += 1;
                    let packet = &self.buf[..n];
                    if crtp::is_null(packet) {
                        continue;
                    }
                    let ours = packet.first().is_some_and(|h| matches!(h >> 4, 6..=9));
                    if ours && crtp::decode(packet).is_err() {
                        self.stats.rejected += 1;
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
                // A previous datagram hit a closed port (ICMP unreachable): nobody listens yet.
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => self.stats.lost += 1,
                Err(e) => return Err(LinkError::Transport(e.to_string())),
            }
        }
    }

    fn stats(&self) -> LinkStats {
        self.stats
    }
}
