//! One Crazyflie as raw CRTP datagrams over UDP: one datagram is one packet (header byte and
//! up to 30 bytes of payload, no checksum), as cflib's `udp://` driver and CrazySim speak it.
//!
//! Liveness: when nothing has been sent for [`KEEPALIVE_NS`], `poll` sends a null packet
//! (`[0xFF]`, cflib's scan probe), which a Crazyflie (or the SITL) answers, so `received` keeps
//! growing on the ground too; a link whose `received` is still 0 has no drone answering.
//!
//! Telemetry: unless told otherwise, the link runs a
//! [`skein_link::crtp::telemetry::TelemetryClient`] in `poll` (log blocks for the state
//! estimate, battery, power and supervisor state, RSSI; parameters set at connection), whose
//! requests go out after what arrived has been read; setpoints and commands never wait for it.

use std::{
    io::ErrorKind,
    net::{SocketAddr, UdpSocket},
};

use skein_link::{
    Command, Link, LinkError, LinkStats, Telemetry,
    crtp::{self, telemetry::Incoming},
};

use crate::crtp_telemetry::{LinkTelemetry, TocStore};

/// How long the last setpoint stays valid after a notify-setpoint-stop (ms), before the
/// onboard high-level commander takes over.
const NOTIFY_STOP_VALID_MS: u32 = 100;

/// With nothing sent for this long (ns), `poll` sends a null packet to be answered.
pub const KEEPALIVE_NS: u64 = 100_000_000;

/// The CRTP protocol version whose forms [`command_packets`] adds for older firmware: the
/// platform port's arming request and the localization port's emergency stop.
const LEGACY_PROTOCOL: u32 = crtp::SUPERVISOR_PROTOCOL_VERSION - 1;

/// A Crazyflie (or a simulator) at a UDP address.
#[derive(Debug)]
pub struct CrtpUdpLink {
    socket: UdpSocket,
    stats: LinkStats,
    buf: Vec<u8>,
    /// When the last packet left (station time, ns).
    last_sent_ns: Option<u64>,
    telemetry: LinkTelemetry,
}

impl CrtpUdpLink {
    /// Open a non-blocking socket on an ephemeral port, connected to `addr`, with the default
    /// telemetry and a table cache of its own.
    pub fn connect(addr: SocketAddr) -> std::io::Result<Self> {
        Self::connect_with(addr, Some(crtp::telemetry::TelemetryConfig::default()), TocStore::in_memory())
    }

    /// Open a link to `addr` that runs `telemetry` (none for `None`), knowing the tables in
    /// `store` and adding those it fetches.
    ///
    /// # Errors
    /// The socket could not be bound or connected; `InvalidInput` for a telemetry
    /// configuration the firmware cannot run (a log period that is not a multiple of 10 ms).
    pub fn connect_with(
        addr: SocketAddr,
        telemetry: Option<crtp::telemetry::TelemetryConfig>,
        store: TocStore,
    ) -> std::io::Result<Self> {
        let telemetry = LinkTelemetry::new(telemetry, store)
            .map_err(|e| std::io::Error::new(ErrorKind::InvalidInput, e.to_string()))?;
        let local: SocketAddr =
            if addr.is_ipv4() { ([0, 0, 0, 0], 0).into() } else { "[::]:0".parse().map_err(std::io::Error::other)? };
        let socket = UdpSocket::bind(local)?;
        socket.connect(addr)?;
        socket.set_nonblocking(true)?;
        Ok(Self { socket, stats: LinkStats::default(), buf: vec![0; 64], last_sent_ns: None, telemetry })
    }

    /// The telemetry client, if the link runs one (its statistics, tables, parameter values).
    pub fn telemetry(&self) -> Option<&crtp::telemetry::TelemetryClient> {
        self.telemetry.client()
    }

    /// Set parameter `name` (`group.name`) to `value` once the parameter table is known
    /// (written, read back, reported as a [`Telemetry::Text`]); false without telemetry.
    pub fn set_param(&mut self, name: &str, value: f64) -> bool {
        self.telemetry.client_mut().map(|c| c.set_param(name, value)).is_some()
    }

    /// The socket's local address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Encode `msg` and send it as one datagram at station time `t_ns`.
    pub fn send_message(&mut self, t_ns: u64, msg: &crtp::CrtpMessage) -> Result<(), LinkError> {
        let packet = crtp::encode(msg).map_err(encode_error)?;
        self.send_bytes(t_ns, &packet)
    }

    fn send_bytes(&mut self, t_ns: u64, packet: &[u8]) -> Result<(), LinkError> {
        self.last_sent_ns = Some(t_ns);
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

fn encode_error(e: crtp::CrtpError) -> LinkError {
    LinkError::Transport(format!("CRTP encode: {e}"))
}

/// The packets (header byte and payload) that carry `cmd` to a Crazyflie, in order. The firmware
/// version is unknown here, so where cflib 0.1.34 picks a form by CRTP protocol version, both go:
/// - `Arm`: the platform port's arming request (13/0, firmware before protocol 12; later
///   firmware still obeys it, deprecated), then the supervisor's (9/1). Arming twice is harmless
///   (`supervisorRequestArming` returns at once when the state is already the one asked for).
/// - `StopMotors`: the stop setpoint (motors off), then the disarm request in both forms, so a
///   Crazyflie with an idle thrust (the brushless one spins its motors at idle while armed)
///   stops them at once rather than when its supervisor's landed timeout disarms it.
/// - `EmergencyStop`: the localization port's form (6/1, before protocol 12), then the
///   supervisor's.
/// - `Land`: notify-setpoint-stop first (`commanderRelaxPriority`), so the high-level commander's
///   landing overrides the streamed setpoints at once, then `land_2`.
///
/// # Errors
/// A value that does not fit its wire type (non-finite, out of range).
pub fn command_packets(cmd: &Command) -> Result<Vec<Vec<u8>>, crtp::CrtpError> {
    use crtp::{CrtpMessage as M, encode, encode_for_protocol as legacy};
    Ok(match cmd {
        Command::Arm => vec![legacy(&M::Arm(true), LEGACY_PROTOCOL)?, encode(&M::Arm(true))?],
        // cflib's idiom: the stop setpoint, then notify-setpoint-stop so the idle high-level
        // commander keeps the motors off (a lone stop setpoint ages into the setpoint watchdog,
        // which locks a Crazyflie still counted as flying); then disarm.
        Command::StopMotors => vec![
            encode(&M::Stop)?,
            encode(&M::NotifySetpointsStop { remain_valid_ms: NOTIFY_STOP_VALID_MS })?,
            legacy(&M::Arm(false), LEGACY_PROTOCOL)?,
            encode(&M::Arm(false))?,
        ],
        Command::EmergencyStop => vec![legacy(&M::EmergencyStop, LEGACY_PROTOCOL)?, encode(&M::EmergencyStop)?],
        Command::Land { .. } => {
            vec![
                encode(&M::NotifySetpointsStop { remain_valid_ms: NOTIFY_STOP_VALID_MS })?,
                encode(&crtp_message(cmd))?,
            ]
        }
        _ => vec![encode(&crtp_message(cmd))?],
    })
}

/// The main CRTP message that carries a station command (see [`command_packets`] for the ones
/// sent with it).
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
    fn send(&mut self, t_ns: u64, cmd: &Command) -> Result<(), LinkError> {
        for packet in command_packets(cmd).map_err(encode_error)? {
            self.send_bytes(t_ns, &packet)?;
        }
        Ok(())
    }

    /// Drain the socket, then send the telemetry client's requests, then a null packet if
    /// nothing went out for [`KEEPALIVE_NS`]. Every packet counts as received. Log and
    /// parameter packets go to the telemetry client (state, battery, status, link quality,
    /// texts); replies to our commands are read (a high-level command the firmware refused is
    /// reported as a mode message); other packets on ports we speak that fail to decode, and
    /// log or parameter packets that do not, are counted as rejected.
    fn poll(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) -> Result<(), LinkError> {
        self.drain(t_ns, out)?;
        let packets: Vec<Vec<u8>> = self.telemetry.outgoing(t_ns, out).collect();
        for p in &packets {
            self.send_bytes(t_ns, p)?;
        }
        if self.last_sent_ns.is_none_or(|l| t_ns.saturating_sub(l) >= KEEPALIVE_NS) {
            self.send_bytes(t_ns, &crtp::NULL_PACKET)?;
        }
        Ok(())
    }

    fn stats(&self) -> LinkStats {
        self.stats
    }
}

impl CrtpUdpLink {
    /// Read every datagram that has arrived.
    fn drain(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) -> Result<(), LinkError> {
        loop {
            match self.socket.recv(&mut self.buf) {
                Ok(n) => {
                    self.stats.received += 1;
                    let packet = &self.buf[..n];
                    if crtp::is_null(packet) {
                        continue;
                    }
                    match self.telemetry.incoming(t_ns, packet, out) {
                        Incoming::Used => continue,
                        Incoming::Rejected => {
                            self.stats.rejected += 1;
                            continue;
                        }
                        Incoming::Other => {}
                    }
                    match crtp::reply(packet) {
                        Some(crtp::Reply::HighLevel { command, result }) if result != 0 => {
                            let mode = format!("high-level command {command} refused (error {result})");
                            out.push(Telemetry::Mode { t_ns, mode });
                        }
                        Some(_) => {}
                        None => {
                            let ours = packet.first().is_some_and(|h| matches!(h >> 4, 6..=9));
                            if ours && crtp::decode(packet).is_err() {
                                self.stats.rejected += 1;
                            }
                        }
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
                // A previous datagram hit a closed port (ICMP unreachable): nobody listens yet.
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => self.stats.lost += 1,
                Err(e) => return Err(LinkError::Transport(e.to_string())),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use skein_link::crtp::{CrtpMessage, PORT_LOCALIZATION, PORT_PLATFORM, PORT_SUPERVISOR, decode, port_of};
    use skein_types::{Setpoint, UnitQuaternion, Vec3};

    use super::*;

    fn decoded(cmd: &Command) -> Vec<CrtpMessage> {
        command_packets(cmd).unwrap().iter().map(|p| decode(p).unwrap()).collect()
    }

    fn ports(cmd: &Command) -> Vec<u8> {
        command_packets(cmd).unwrap().iter().map(|p| port_of(p[0])).collect()
    }

    #[test]
    fn commands_and_their_packets() {
        let sp = Setpoint::hover(Vec3::new(0.5, -1.0, 1.2)).unwrap();
        assert_eq!(
            command_packets(&Command::Setpoint(sp)).unwrap(),
            vec![crtp::encode(&crtp::full_state(&sp)).unwrap()]
        );
        let pose =
            Command::ExternalPose { pos_world: Vec3::new(1.0, 2.0, 0.3), quat_world_body: UnitQuaternion::identity() };
        assert!(matches!(decoded(&pose)[..], [CrtpMessage::ExtPose { .. }]));
        assert_eq!(decoded(&Command::NotifyStop), vec![CrtpMessage::NotifySetpointsStop { remain_valid_ms: 100 }]);
        assert_eq!(decoded(&Command::Arm), vec![CrtpMessage::Arm(true); 2]);
        assert_eq!(ports(&Command::Arm), vec![PORT_PLATFORM, PORT_SUPERVISOR], "legacy form first");
        assert_eq!(
            decoded(&Command::StopMotors),
            vec![
                CrtpMessage::Stop,
                CrtpMessage::NotifySetpointsStop { remain_valid_ms: 100 },
                CrtpMessage::Arm(false),
                CrtpMessage::Arm(false)
            ]
        );
        assert_eq!(ports(&Command::StopMotors)[2..], [PORT_PLATFORM, PORT_SUPERVISOR]);
        assert_eq!(decoded(&Command::EmergencyStop), vec![CrtpMessage::EmergencyStop; 2]);
        assert_eq!(ports(&Command::EmergencyStop), vec![PORT_LOCALIZATION, PORT_SUPERVISOR]);
        let takeoff = Command::Takeoff { height_m: 0.5, duration_s: 2.0 };
        let want =
            CrtpMessage::Takeoff { group_mask: 0, height_m: 0.5, yaw_rad: 0.0, use_current_yaw: true, duration_s: 2.0 };
        assert_eq!(decoded(&takeoff), vec![want]);
        let land = Command::Land { height_m: 0.0, duration_s: 3.0 };
        let want =
            CrtpMessage::Land { group_mask: 0, height_m: 0.0, yaw_rad: 0.0, use_current_yaw: true, duration_s: 3.0 };
        assert_eq!(decoded(&land), vec![CrtpMessage::NotifySetpointsStop { remain_valid_ms: 100 }, want]);
    }

    #[test]
    fn unencodable_commands_are_errors_not_panics() {
        let far =
            Command::ExternalPose { pos_world: Vec3::new(f64::NAN, 0.0, 0.0), quat_world_body: Default::default() };
        assert!(command_packets(&far).is_err());
        assert!(command_packets(&Command::Land { height_m: f64::INFINITY, duration_s: 1.0 }).is_err());
        assert!(command_packets(&Command::Takeoff { height_m: 0.5, duration_s: 1e300 }).is_err());
    }

    /// A link without telemetry and the socket it talks to.
    fn pair() -> (CrtpUdpLink, UdpSocket) {
        let drone = UdpSocket::bind("127.0.0.1:0").unwrap();
        drone.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
        (CrtpUdpLink::connect_with(drone.local_addr().unwrap(), None, TocStore::in_memory()).unwrap(), drone)
    }

    fn recv(drone: &UdpSocket) -> Option<Vec<u8>> {
        let mut buf = [0u8; 64];
        drone.recv_from(&mut buf).ok().map(|(n, _)| buf[..n].to_vec())
    }

    #[test]
    fn an_idle_link_sends_null_packets_and_counts_the_answers() {
        const MS: u64 = 1_000_000;
        let (mut link, drone) = pair();
        link.poll(0, &mut Vec::new()).unwrap();
        assert_eq!(recv(&drone), Some(crtp::NULL_PACKET.to_vec()), "the first poll probes at once");
        drone.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        link.poll(50 * MS, &mut Vec::new()).unwrap();
        assert_eq!(recv(&drone), None, "50 ms after the last packet: nothing");
        let sp = Command::Setpoint(Setpoint::hover(Vec3::new(0.0, 0.0, 1.0)).unwrap());
        link.send(120 * MS, &sp).unwrap();
        assert!(recv(&drone).is_some_and(|p| port_of(p[0]) == crtp::PORT_COMMANDER_GENERIC));
        link.poll(210 * MS, &mut Vec::new()).unwrap();
        assert_eq!(recv(&drone), None, "a setpoint 90 ms ago keeps the link busy enough");
        // The drone answers the next probe, as a Crazyflie (or the SITL) does.
        link.poll(220 * MS, &mut Vec::new()).unwrap();
        let (probe, from) = {
            let mut buf = [0u8; 64];
            let (n, from) = drone.recv_from(&mut buf).unwrap();
            (buf[..n].to_vec(), from)
        };
        assert!(crtp::is_null(&probe));
        drone.send_to(&[0xF3], from).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        link.poll(230 * MS, &mut Vec::new()).unwrap();
        let s = link.stats();
        assert_eq!((s.sent, s.received, s.rejected, s.lost), (3, 1, 0, 0));
    }

    #[test]
    fn telemetry_requests_go_out_in_poll_and_probes_still_follow_silence() {
        const MS: u64 = 1_000_000;
        let drone = UdpSocket::bind("127.0.0.1:0").unwrap();
        drone.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
        let mut link = CrtpUdpLink::connect(drone.local_addr().unwrap()).unwrap();
        let sp = Command::Setpoint(Setpoint::hover(Vec3::new(0.0, 0.0, 1.0)).unwrap());
        link.send(0, &sp).unwrap();
        assert!(recv(&drone).is_some_and(|p| port_of(p[0]) == crtp::PORT_COMMANDER_GENERIC), "send never waits");
        link.poll(MS, &mut Vec::new()).unwrap();
        assert_eq!(recv(&drone), Some(vec![0x5D, 5]), "the log reset, as cflib starts");
        link.poll(101 * MS, &mut Vec::new()).unwrap();
        assert_eq!(recv(&drone), Some(crtp::NULL_PACKET.to_vec()), "unanswered: the link still probes");
        link.poll(201 * MS, &mut Vec::new()).unwrap();
        assert_eq!(recv(&drone), Some(vec![0x5D, 5]), "and asks again");
        assert!(link.set_param("stabilizer.estimator", 2.0));
        let off = CrtpUdpLink::connect_with(drone.local_addr().unwrap(), None, TocStore::in_memory()).unwrap();
        assert!(off.telemetry().is_none());
        let bad = crtp::telemetry::TelemetryConfig { status_period_ms: 5, ..Default::default() };
        let refused = CrtpUdpLink::connect_with(drone.local_addr().unwrap(), Some(bad), TocStore::in_memory());
        assert_eq!(refused.unwrap_err().kind(), ErrorKind::InvalidInput);
    }

    #[test]
    fn no_answer_means_nothing_received() {
        let (mut link, drone) = pair();
        for t in 0..10 {
            link.poll(t * KEEPALIVE_NS, &mut Vec::new()).unwrap();
        }
        let mut probes = 0;
        drone.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        while recv(&drone).is_some() {
            probes += 1;
        }
        assert_eq!(probes, 10);
        assert_eq!(link.stats().received, 0);
    }
}
