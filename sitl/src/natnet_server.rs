//! NatNet server emulator: SITL poses served as OptiTrack Motive serves them.
//!
//! One non-blocking UDP command socket answers what clients send to Motive's command port:
//! a connect with the server info (application "Motive", its NatNet version, clock frequency,
//! data port, multicast flag and group), a model-definition request with one rigid-body
//! description per configured body, keep-alives, disconnects, a frame request with the last
//! frame, the `"Bitstream"` query; anything else gets "unrecognized request". Frames from
//! [`NatNetServer::publish`] go, as in the SDK's own clients, either to the multicast group
//! (from a socket bound to the chosen interface) or, unicast, from the command socket to the
//! address every connected client sent its connect or keep-alive from: the SDK's packet and
//! Python clients bind their unicast data sockets to port 0 and read frames on their command
//! socket. Unicast clients that stay silent longer than the client timeout are dropped.
//!
//! The emulator makes no poses: the SITL world calls `publish` at its mocap rate with its own
//! noise, latency and dropouts. See `docs/natnet.md`.

use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::time::{Duration, Instant};

use skein_mocap::natnet::{
    self, ConnectionInfo, FrameOfData, FrameSuffix, IDENTITY_XYZW, Message, ModelDef, Response, RigidBodyData,
    RigidBodyDescription, Sender, ServerInfo, Version,
};
use skein_types::{NS_PER_S, UnitQuaternion, Vec3, ns_to_s, s_to_ns};

/// Where frames go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataTarget {
    /// To each connected client, from the command socket.
    Unicast,
    /// To a multicast group.
    Multicast {
        /// Group (Motive's default: 239.255.42.99).
        group: Ipv4Addr,
        /// Data port (Motive's default: 1511).
        port: u16,
        /// Local interface the group is sent on (127.0.0.1 for loopback).
        iface: Ipv4Addr,
    },
}

/// High-resolution clock the suffix timestamps are counted in (ticks per second), as a
/// Windows performance counter runs.
pub const CLOCK_FREQUENCY: u64 = 10_000_000;

/// Unicast clients silent for longer than this are dropped (the SDK clients send a
/// keep-alive every second or two).
pub const DEFAULT_CLIENT_TIMEOUT: Duration = Duration::from_secs(10);

/// Counters of a [`NatNetServer`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServerStats {
    /// Connect requests answered.
    pub connects: u64,
    /// Model definitions sent.
    pub model_defs: u64,
    /// Keep-alives received.
    pub keep_alives: u64,
    /// Frames published.
    pub frames: u64,
    /// Frame datagrams sent (one per client, or one per frame multicast).
    pub datagrams: u64,
    /// Datagrams that did not decode.
    pub bad_packets: u64,
    /// Sends that failed.
    pub send_errors: u64,
}

#[derive(Debug, Clone, Copy)]
struct Client {
    addr: SocketAddr,
    last_heard: Instant,
}

/// A NatNet server on std UDP sockets (see the module docs).
#[derive(Debug)]
pub struct NatNetServer {
    command: UdpSocket,
    data: Option<(UdpSocket, SocketAddrV4)>,
    version: Version,
    bodies: Vec<(String, i32)>,
    models_changed: bool,
    clients: Vec<Client>,
    client_timeout: Option<Duration>,
    last_frame: Option<Vec<u8>>,
    stats: ServerStats,
}

impl NatNetServer {
    /// Binds the command socket to `command_addr` (port 0 picks one) and, for multicast, a
    /// data socket on the interface. `version` must be 3.0 to 4.x; `bodies` are the rigid
    /// bodies of the model definition, `(name, streaming id)`.
    pub fn bind(
        command_addr: SocketAddr,
        data: DataTarget,
        version: Version,
        bodies: Vec<(String, i32)>,
    ) -> io::Result<Self> {
        if !version.is_supported() {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, format!("NatNet {version} is not emulated")));
        }
        let command = UdpSocket::bind(command_addr)?;
        command.set_nonblocking(true)?;
        let data = match data {
            DataTarget::Unicast => None,
            DataTarget::Multicast { group, port, iface } => {
                // Bound to the interface's address, multicast leaves through that interface.
                let socket = UdpSocket::bind(SocketAddrV4::new(iface, 0))?;
                socket.set_multicast_loop_v4(true)?;
                socket.set_multicast_ttl_v4(1)?;
                socket.set_nonblocking(true)?;
                Some((socket, SocketAddrV4::new(group, port)))
            }
        };
        Ok(Self {
            command,
            data,
            version,
            bodies,
            models_changed: false,
            clients: Vec::new(),
            client_timeout: Some(DEFAULT_CLIENT_TIMEOUT),
            last_frame: None,
            stats: ServerStats::default(),
        })
    }

    /// Address of the command socket.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.command.local_addr()
    }

    /// The NatNet version streamed.
    pub fn version(&self) -> Version {
        self.version
    }

    /// Unicast clients frames go to.
    pub fn clients(&self) -> Vec<SocketAddr> {
        self.clients.iter().map(|c| c.addr).collect()
    }

    /// Counters.
    pub fn stats(&self) -> ServerStats {
        self.stats
    }

    /// Drop unicast clients silent for longer than `timeout` (`None`: never).
    pub fn set_client_timeout(&mut self, timeout: Option<Duration>) {
        self.client_timeout = timeout;
    }

    /// Replaces the rigid bodies of the model definition; the next frame flags the change.
    pub fn set_bodies(&mut self, bodies: Vec<(String, i32)>) {
        self.bodies = bodies;
        self.models_changed = true;
    }

    /// Answers every datagram waiting on the command socket, then drops silent clients.
    pub fn pump(&mut self) -> io::Result<()> {
        let mut buf = vec![0u8; 65_536];
        loop {
            match self.command.recv_from(&mut buf) {
                Ok((n, from)) => self.handle(buf.get(..n).unwrap_or_default(), from),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if matches!(e.kind(), io::ErrorKind::ConnectionReset | io::ErrorKind::ConnectionRefused) => {}
                Err(e) => return Err(e),
            }
        }
        if let Some(timeout) = self.client_timeout {
            self.clients.retain(|c| c.last_heard.elapsed() <= timeout);
        }
        Ok(())
    }

    /// Sends one frame: `bodies` are `(streaming id, position (m), orientation, tracked)` in the
    /// server's axes; `timestamp_s` is the frame's time on the server (its suffix timestamp and
    /// high-resolution stamps, all equal). Returns the datagrams sent.
    pub fn publish(
        &mut self,
        frame_number: u64,
        timestamp_s: f64,
        bodies: &[(i32, Vec3, UnitQuaternion<f64>, bool)],
    ) -> io::Result<usize> {
        self.publish_stamped(frame_number, timestamp_s, timestamp_s, bodies)
    }

    /// As [`NatNetServer::publish`], with the cameras' mid-exposure at `exposure_s` and the
    /// transmission at `transmit_s` (server time, s): clients read the latency between them.
    pub fn publish_stamped(
        &mut self,
        frame_number: u64,
        exposure_s: f64,
        transmit_s: f64,
        bodies: &[(i32, Vec3, UnitQuaternion<f64>, bool)],
    ) -> io::Result<usize> {
        self.publish_stamped_ns(frame_number, s_to_ns(exposure_s), s_to_ns(transmit_s), bodies)
    }

    /// As [`NatNetServer::publish_stamped`], with the times in ns of the server's clock (the
    /// mocap system's own clock, not the station's): the high-resolution stamps carry them to
    /// the tick (100 ns), the suffix timestamp as seconds.
    pub fn publish_stamped_ns(
        &mut self,
        frame_number: u64,
        exposure_ns: u64,
        transmit_ns: u64,
        bodies: &[(i32, Vec3, UnitQuaternion<f64>, bool)],
    ) -> io::Result<usize> {
        let frame = self.frame(frame_number, (exposure_ns, transmit_ns), bodies);
        let bytes = self.encode(&Message::FrameOfData(frame))?;
        self.stats.frames += 1;
        let (sent, targets) = match &self.data {
            Some((socket, group)) => (usize::from(socket.send_to(&bytes, *group).is_ok()), 1),
            None => {
                let ok = self.clients.iter().filter(|c| self.command.send_to(&bytes, c.addr).is_ok()).count();
                (ok, self.clients.len())
            }
        };
        self.stats.send_errors += (targets - sent) as u64;
        self.stats.datagrams += sent as u64;
        self.last_frame = Some(bytes);
        Ok(sent)
    }

    fn frame(
        &mut self,
        frame_number: u64,
        (exposure_ns, transmit_ns): (u64, u64),
        bodies: &[(i32, Vec3, UnitQuaternion<f64>, bool)],
    ) -> FrameOfData {
        let rigid_bodies =
            bodies.iter().map(|(id, p, q, tracked)| RigidBodyData::from_pose(*id, p, q, *tracked)).collect();
        let ticks = |t_ns: u64| t_ns / (NS_PER_S / CLOCK_FREQUENCY);
        let params = if std::mem::take(&mut self.models_changed) { FrameSuffix::MODELS_CHANGED } else { 0 };
        FrameOfData {
            frame_number: (frame_number % (1 << 31)) as i32,
            rigid_bodies,
            skipped: Default::default(),
            suffix: FrameSuffix {
                timestamp: ns_to_s(exposure_ns),
                stamp_camera_mid_exposure: ticks(exposure_ns),
                stamp_data_received: ticks(exposure_ns),
                stamp_transmit: ticks(transmit_ns),
                params,
                ..FrameSuffix::default()
            },
        }
    }

    fn encode(&self, msg: &Message) -> io::Result<Vec<u8>> {
        natnet::encode(msg, self.version).map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))
    }

    fn reply(&mut self, msg: &Message, to: SocketAddr) {
        let sent = self.encode(msg).and_then(|bytes| self.command.send_to(&bytes, to));
        if sent.is_err() {
            self.stats.send_errors += 1;
        }
    }

    fn heard_from(&mut self, addr: SocketAddr) {
        if self.data.is_some() {
            return; // multicast: nothing to register
        }
        let now = Instant::now();
        match self.clients.iter_mut().find(|c| c.addr == addr) {
            Some(c) => c.last_heard = now,
            None => self.clients.push(Client { addr, last_heard: now }),
        }
    }

    fn handle(&mut self, datagram: &[u8], from: SocketAddr) {
        let Ok(msg) = natnet::decode(datagram, self.version) else {
            self.stats.bad_packets += 1;
            return;
        };
        match msg {
            Message::Connect(_) => {
                self.stats.connects += 1;
                self.heard_from(from);
                self.reply(&Message::ServerInfo(self.server_info()), from);
            }
            Message::RequestModelDef => {
                self.stats.model_defs += 1;
                self.reply(&Message::ModelDef(self.model_def()), from);
            }
            Message::KeepAlive => {
                self.stats.keep_alives += 1;
                self.heard_from(from);
            }
            Message::Disconnect => self.clients.retain(|c| c.addr != from),
            Message::RequestFrameOfData => {
                if let Some(bytes) = &self.last_frame
                    && self.command.send_to(bytes, from).is_err()
                {
                    self.stats.send_errors += 1;
                }
            }
            Message::Request(cmd) => {
                let v = self.version;
                let answer = if cmd == "Bitstream" {
                    Response::Text(format!("Bitstream,{}.{}", v.major, v.minor))
                } else {
                    Response::Code(1) // not carried out: the emulator runs no timeline
                };
                self.reply(&Message::Response(answer), from);
            }
            Message::Other { .. } => self.reply(&Message::UnrecognizedRequest, from),
            _ => {} // server-to-client messages sent to the server
        }
    }

    fn server_info(&self) -> ServerInfo {
        let v = self.version;
        let (data_port, multicast, group) = match &self.data {
            Some((_, group)) => (group.port(), true, *group.ip()),
            None => (natnet::DEFAULT_DATA_PORT, false, natnet::DEFAULT_MULTICAST_GROUP),
        };
        // Motive 2.x streams NatNet 3.x, Motive 3.x streams NatNet 4.x.
        let motive = [v.major - 1, v.minor, 0, 0];
        ServerInfo {
            sender: Sender { name: "Motive".into(), version: motive, natnet_version: v },
            connection: Some(ConnectionInfo {
                clock_frequency: CLOCK_FREQUENCY,
                data_port,
                multicast,
                multicast_group: group,
            }),
        }
    }

    fn model_def(&self) -> ModelDef {
        let bodies = self.bodies.iter().map(|(name, id)| RigidBodyDescription {
            name: name.clone(),
            id: *id,
            parent_id: -1,
            offset: [0.0; 3],
            orientation: IDENTITY_XYZW,
            markers: Vec::new(),
        });
        ModelDef::rigid_bodies(bodies.collect())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use skein_mocap::natnet::{Connect, decode, encode};

    const V: Version = Version::V4_1;

    fn client() -> UdpSocket {
        let c = UdpSocket::bind("127.0.0.1:0").unwrap();
        c.set_read_timeout(Some(Duration::from_millis(10))).unwrap();
        c
    }

    /// Pumps the server until `socket` receives a datagram (2 s at most).
    fn recv(server: &mut NatNetServer, socket: &UdpSocket) -> Message {
        let deadline = Instant::now() + Duration::from_secs(2);
        let mut buf = vec![0u8; 65_536];
        while Instant::now() < deadline {
            server.pump().unwrap();
            if let Ok((n, _)) = socket.recv_from(&mut buf) {
                return decode(&buf[..n], server.version()).unwrap();
            }
        }
        panic!("nothing received");
    }

    fn ask(server: &mut NatNetServer, c: &UdpSocket, msg: &Message) -> Message {
        c.send_to(&encode(msg, V).unwrap(), server.local_addr().unwrap()).unwrap();
        recv(server, c)
    }

    fn unicast() -> NatNetServer {
        let bodies = vec![("cf1".into(), 1), ("cf2".into(), 2)];
        NatNetServer::bind("127.0.0.1:0".parse().unwrap(), DataTarget::Unicast, V, bodies).unwrap()
    }

    fn poses() -> Vec<(i32, Vec3, UnitQuaternion<f64>, bool)> {
        let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
        vec![(1, Vec3::new(0.5, 1.0, -2.0), q, true), (2, Vec3::new(0.0, 0.25, 1.5), q.inverse(), false)]
    }

    fn assert_frame(msg: Message, frame_number: i32) {
        let Message::FrameOfData(f) = msg else { panic!("a frame, got {msg:?}") };
        assert_eq!(f.frame_number, frame_number);
        for ((id, p, q, tracked), b) in poses().iter().zip(&f.rigid_bodies) {
            assert_eq!(b.id, *id);
            assert_eq!(b.position, [p.x as f32, p.y as f32, p.z as f32]);
            assert_eq!(b.orientation, [q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
            assert_eq!(b.tracking_valid(), *tracked);
        }
    }

    #[test]
    fn unicast_clients_get_server_info_model_def_and_frames_on_their_command_socket() {
        let mut server = unicast();
        let c = client();
        let Message::ServerInfo(info) = ask(&mut server, &c, &Message::Connect(Connect::Empty)) else { panic!() };
        assert_eq!((info.sender.name.as_str(), info.sender.natnet_version), ("Motive", V));
        let conn = info.connection.unwrap();
        assert!(!conn.multicast);
        assert_eq!((conn.clock_frequency, conn.data_port), (CLOCK_FREQUENCY, 1511));
        let Message::ModelDef(m) = ask(&mut server, &c, &Message::RequestModelDef) else { panic!() };
        let names: Vec<_> = m.bodies().map(|b| (b.name.as_str(), b.id, b.parent_id)).collect();
        assert_eq!(names, [("cf1", 1, -1), ("cf2", 2, -1)]);
        assert_eq!(server.publish(42, 1.5, &poses()).unwrap(), 1);
        assert_frame(recv(&mut server, &c), 42);
        assert_frame(ask(&mut server, &c, &Message::RequestFrameOfData), 42);
        server.set_bodies(vec![("cf3".into(), 3)]);
        server.publish_stamped(43, 1.5, 1.6, &poses()).unwrap();
        let Message::FrameOfData(f) = recv(&mut server, &c) else { panic!() };
        assert_eq!(f.suffix.params, FrameSuffix::MODELS_CHANGED);
        let s = f.suffix;
        assert_eq!((s.stamp_camera_mid_exposure, s.stamp_transmit, s.timestamp), (15_000_000, 16_000_000, 1.5));
        assert_eq!(server.stats().connects, 1);
    }

    #[test]
    fn stamps_in_ns_reach_clients_to_the_tick() {
        let mut server = unicast();
        let c = client();
        ask(&mut server, &c, &Message::Connect(Connect::Empty));
        let exposure_ns = 1_000_000_000_123_400; // 11.6 days on the server's clock
        server.publish_stamped_ns(5, exposure_ns, exposure_ns + 4_000_000, &poses()).unwrap();
        let Message::FrameOfData(f) = recv(&mut server, &c) else { panic!() };
        let s = f.suffix;
        assert_eq!((s.stamp_camera_mid_exposure, s.stamp_transmit), (10_000_000_001_234, 10_000_000_041_234));
        assert_eq!(s.timestamp, 1_000_000.0001234);
    }

    #[test]
    fn keep_alives_register_clients_disconnects_and_silence_drop_them() {
        let mut server = unicast();
        let (a, b) = (client(), client());
        for c in [&a, &b] {
            c.send_to(&encode(&Message::KeepAlive, V).unwrap(), server.local_addr().unwrap()).unwrap();
        }
        while server.clients().len() < 2 {
            server.pump().unwrap();
        }
        a.send_to(&encode(&Message::Disconnect, V).unwrap(), server.local_addr().unwrap()).unwrap();
        while server.clients().len() > 1 {
            server.pump().unwrap();
        }
        assert_eq!(server.clients(), [b.local_addr().unwrap()]);
        server.set_client_timeout(Some(Duration::ZERO));
        std::thread::sleep(Duration::from_millis(2));
        server.pump().unwrap();
        assert!(server.clients().is_empty());
        assert_eq!(server.publish(1, 0.0, &poses()).unwrap(), 0);
    }

    #[test]
    fn requests_garbage_and_unknown_messages_are_answered_as_motive_does() {
        let mut server = unicast();
        let c = client();
        let bitstream = ask(&mut server, &c, &Message::Request("Bitstream".into()));
        assert_eq!(bitstream, Message::Response(Response::Text("Bitstream,4.1".into())));
        let other = ask(&mut server, &c, &Message::Other { id: 12, payload: vec![] });
        assert_eq!(other, Message::UnrecognizedRequest);
        c.send_to(&[7, 0, 200, 0, 1], server.local_addr().unwrap()).unwrap();
        while server.stats().bad_packets == 0 {
            server.pump().unwrap();
        }
        assert!(
            NatNetServer::bind("127.0.0.1:0".parse().unwrap(), DataTarget::Unicast, Version::new(2, 9), vec![])
                .is_err()
        );
    }

    #[test]
    fn multicast_frames_reach_the_group_on_loopback() {
        let port = UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let (group, iface) = (Ipv4Addr::new(239, 255, 42, 97), Ipv4Addr::LOCALHOST);
        let rx = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, port)).unwrap();
        if let Err(e) = rx.join_multicast_v4(&group, &iface) {
            eprintln!("SKIPPED: no multicast on loopback here ({e})");
            return;
        }
        rx.set_read_timeout(Some(Duration::from_millis(10))).unwrap();
        let target = DataTarget::Multicast { group, port, iface };
        let mut server = NatNetServer::bind("127.0.0.1:0".parse().unwrap(), target, V, vec![]).unwrap();
        let c = client();
        let Message::ServerInfo(info) = ask(&mut server, &c, &Message::Connect(Connect::Empty)) else { panic!() };
        let conn = info.connection.unwrap();
        assert_eq!((conn.multicast, conn.data_port, conn.multicast_group), (true, port, group));
        assert!(server.clients().is_empty(), "multicast registers nobody");
        assert_eq!(server.publish(7, 0.1, &poses()).unwrap(), 1);
        assert_frame(recv(&mut server, &rx), 7);
    }
}
