//! NatNet client (unicast and multicast) behind `MocapSource`.
//!
//! [`NatNetSource::connect`] sends a connect request to the server's command port, learns the
//! NatNet version (and, from the server info, whether it streams multicast, on which group and
//! port), requests the model definitions that name the rigid-body ids, and waits for both up
//! to the configured timeout. From then on [`NatNetSource::poll`] never blocks: it drains the
//! command socket (model definitions, and frames in unicast, which Motive sends to the address
//! the connect came from) and, in multicast, the data socket joined to the group; it stamps
//! each frame with the station clock on arrival and with its capture time on the server's clock
//! (the cameras' mid-exposure), converts it to our z-up world with the configured [`UpAxis`], sends a keep-alive every second (unicast), and asks for the model
//! definitions again when a frame carries an unknown id or flags changed models.
//!
//! Anyone on the network can send to our sockets, so before a datagram is read its sender is
//! checked: on the command socket it must be the server's command address (or its host at the
//! data port, where Motive may send unicast frames from); on the multicast data socket the
//! server's host, from the one port its first frame came from. Others are dropped unread and
//! counted (`foreign`). The first server info fixes version and mode: later ones are ignored
//! and counted. Datagrams that do not decode are counted and dropped, transient socket errors
//! counted and read past; each kind is warned of once, then at most every 5 s with a count.
//! A poll reads at most [`MAX_DATAGRAMS_PER_POLL`] datagrams a socket. See `docs/natnet.md`.

use std::collections::HashMap;
use std::io::{self, ErrorKind};

use super::{Outcome, received};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::sync::Arc;
use std::time::{Duration, Instant};

use skein_mocap::natnet::{
    self, Connect, ConnectionOptions, FrameOfData, FrameSuffix, Message, ModelDef, RigidBodyData, Sender, ServerInfo,
    Version,
};
use skein_mocap::{BodyPose, MocapError, MocapFrame, MocapHealth, MocapSource, UpAxis};
use skein_types::{Clock, NS_PER_S, UnitQuaternion, Vec3};

/// Keep-alive period (unicast), as the SDK's clients send them.
const KEEP_ALIVE_NS: u64 = NS_PER_S;
/// Shortest time between two model-definition requests.
const MODEL_REQUEST_NS: u64 = NS_PER_S / 2;
/// Connect requests are repeated this often until the server answers.
const RETRY: Duration = Duration::from_millis(250);

/// Most datagrams one poll reads from each socket (a flood waits in the kernel, which drops
/// its excess, and the flight loop gets its turn).
pub const MAX_DATAGRAMS_PER_POLL: usize = 256;

/// Most rigid bodies named from one model definition (the rest stay unnamed, counted).
pub const MAX_MODEL_BODIES: usize = 1024;

/// Where and how to reach a NatNet server.
#[derive(Debug, Clone, PartialEq)]
pub struct NatNetConfig {
    /// The server's address.
    pub server: IpAddr,
    /// Local address to bind and to join the multicast group on (unspecified: any).
    pub local: IpAddr,
    /// Whether the server streams multicast (Motive's "Transmission Type"); must match it.
    pub multicast: bool,
    /// Multicast group, if the server info does not give one.
    pub multicast_group: Ipv4Addr,
    /// The server's command port (1510).
    pub command_port: u16,
    /// Data port (1511), if the server info does not give one.
    pub data_port: u16,
    /// Up axis of the server's stream (Motive's "Up Axis": y by default).
    pub up: UpAxis,
    /// How long `connect` waits for the server info and model definitions.
    pub timeout: Duration,
}

impl Default for NatNetConfig {
    fn default() -> Self {
        Self {
            server: IpAddr::V4(Ipv4Addr::LOCALHOST),
            local: IpAddr::V4(Ipv4Addr::UNSPECIFIED),
            multicast: true,
            multicast_group: natnet::DEFAULT_MULTICAST_GROUP,
            command_port: natnet::DEFAULT_COMMAND_PORT,
            data_port: natnet::DEFAULT_DATA_PORT,
            up: UpAxis::Y,
            timeout: Duration::from_secs(2),
        }
    }
}

/// Why a NatNet client could not start.
#[derive(Debug, thiserror::Error)]
pub enum NatNetError {
    /// A socket could not be opened, bound, joined or used.
    #[error("NatNet socket: {0}")]
    Socket(#[from] io::Error),
    /// No server info arrived in time.
    #[error("no NatNet server info from {server} within {waited:?}")]
    NoServer {
        /// Where the connect requests went.
        server: SocketAddr,
        /// How long we waited.
        waited: Duration,
    },
    /// The server streams a version the codec cannot read.
    #[error("the server streams NatNet {0}; 3.0 to 4.x are supported")]
    UnsupportedVersion(Version),
    /// The server streams multicast and we asked for unicast, or the reverse.
    #[error("the server streams {server}, the config asks for {config}")]
    ModeMismatch {
        /// What the server info says.
        server: &'static str,
        /// What the config says.
        config: &'static str,
    },
    /// Multicast needs IPv4 addresses.
    #[error("NatNet multicast needs an IPv4 local address")]
    Ipv6Multicast,
}

/// Counters of a [`NatNetSource`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NatNetStats {
    /// Frames decoded.
    pub frames: u64,
    /// Datagrams that did not decode (dropped).
    pub bad_packets: u64,
    /// Rigid bodies whose id no model definition names (dropped from their frame).
    pub unknown_ids: u64,
    /// Model definitions requested.
    pub model_requests: u64,
    /// Model definitions received.
    pub model_defs: u64,
    /// Keep-alives sent.
    pub keep_alives: u64,
    /// Datagrams from another address than the server's, dropped unread.
    pub foreign: u64,
    /// Server infos after the first (from the server), ignored.
    pub late_server_infos: u64,
    /// Transient socket errors (ICMP answers, unreachable routes), read and sent past.
    pub socket_errors: u64,
    /// Bodies of model definitions beyond [`MAX_MODEL_BODIES`], left unnamed.
    pub capped: u64,
    /// Polls that stopped at [`MAX_DATAGRAMS_PER_POLL`] on a socket.
    pub budget_hits: u64,
}

/// The kinds of problem a [`NatNetSource`] warns of, each de-duplicated.
#[derive(Debug, Default)]
struct Warnings {
    foreign: super::Warner,
    undecodable: super::Warner,
    socket: super::Warner,
    late_info: super::Warner,
    last: Option<String>,
}

/// The station's NatNet client.
pub struct NatNetSource {
    cfg: NatNetConfig,
    clock: Arc<dyn Clock>,
    command: UdpSocket,
    data: Option<UdpSocket>,
    server: SocketAddr,
    info: Option<ServerInfo>,
    names: HashMap<i32, Arc<str>>,
    pending: Vec<MocapFrame>,
    last_keep_alive_ns: u64,
    last_model_request_ns: Option<u64>,
    stats: NatNetStats,
    /// The server's host and port its multicast frames come from (their first one's).
    data_from: Option<SocketAddr>,
    warnings: Warnings,
    buf: Vec<u8>,
}

impl std::fmt::Debug for NatNetSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NatNetSource").field("server", &self.server).field("stats", &self.stats).finish_non_exhaustive()
    }
}

impl NatNetSource {
    /// Connects (see the module docs); blocks for at most `cfg.timeout`.
    pub fn connect(cfg: NatNetConfig, clock: Arc<dyn Clock>) -> Result<Self, NatNetError> {
        let command = UdpSocket::bind(SocketAddr::new(cfg.local, 0))?;
        command.set_read_timeout(Some(Duration::from_millis(20)))?;
        let server = SocketAddr::new(cfg.server, cfg.command_port);
        let mut me = Self {
            cfg,
            clock,
            command,
            data: None,
            server,
            info: None,
            names: HashMap::new(),
            pending: Vec::new(),
            last_keep_alive_ns: 0,
            last_model_request_ns: None,
            stats: NatNetStats::default(),
            data_from: None,
            warnings: Warnings::default(),
            buf: vec![0; 65_536],
        };
        me.handshake()?;
        me.command.set_read_timeout(None)?;
        me.command.set_nonblocking(true)?;
        Ok(me)
    }

    /// Counters.
    pub fn stats(&self) -> NatNetStats {
        self.stats
    }

    /// The NatNet version the server streams.
    pub fn version(&self) -> Version {
        self.info.as_ref().map_or_else(Version::default, |i| i.sender.natnet_version)
    }

    /// The server info.
    pub fn server_info(&self) -> Option<&ServerInfo> {
        self.info.as_ref()
    }

    /// Rigid-body names by streaming id, from the last model definitions.
    pub fn names(&self) -> &HashMap<i32, Arc<str>> {
        &self.names
    }

    /// Address of the command socket.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.command.local_addr()
    }

    fn handshake(&mut self) -> Result<(), NatNetError> {
        let start = Instant::now();
        let mut last_send: Option<Instant> = None;
        while start.elapsed() < self.cfg.timeout && (self.info.is_none() || self.stats.model_defs == 0) {
            if last_send.is_none_or(|t| t.elapsed() >= RETRY) {
                if self.info.is_none() {
                    self.send(&connect_request())?;
                } else {
                    self.stats.model_requests += 1;
                    self.send(&Message::RequestModelDef)?;
                }
                last_send = Some(Instant::now());
            }
            let had_info = self.info.is_some();
            match self.receive(false) {
                Ok(_) => {}
                Err(Received::Io(e)) => return Err(e.into()),
                Err(Received::Fatal(e)) => return Err(e),
            }
            if !had_info && self.info.is_some() {
                last_send = None; // ask for the model definitions at once
            }
        }
        if self.info.is_none() {
            return Err(NatNetError::NoServer { server: self.server, waited: self.cfg.timeout });
        }
        if self.stats.model_defs == 0 {
            tracing::warn!(server = %self.server, "NatNet: no model definitions yet; bodies stay unnamed until they come");
        }
        Ok(())
    }

    /// Takes the first server info: checks version and mode, opens the multicast data socket.
    /// Later ones are ignored: the stream's version and mode do not change under a flight.
    fn on_server_info(&mut self, info: ServerInfo) -> Result<(), NatNetError> {
        let v = info.sender.natnet_version;
        if self.info.is_some() {
            self.stats.late_server_infos += 1;
            let what = format!("ignored a server info after the handshake (NatNet {v})");
            self.warn(Problem::LateInfo, what);
            return Ok(());
        }
        if !v.is_supported() {
            return Err(NatNetError::UnsupportedVersion(v));
        }
        let mode = |m: bool| if m { "multicast" } else { "unicast" };
        let server_multicast = info.connection.map_or(self.cfg.multicast, |c| c.multicast);
        if server_multicast != self.cfg.multicast {
            return Err(NatNetError::ModeMismatch { server: mode(server_multicast), config: mode(self.cfg.multicast) });
        }
        if self.cfg.multicast && self.data.is_none() {
            let (group, port) = info
                .connection
                .map_or((self.cfg.multicast_group, self.cfg.data_port), |c| (c.multicast_group, c.data_port));
            let IpAddr::V4(local) = self.cfg.local else { return Err(NatNetError::Ipv6Multicast) };
            let data = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, port))?;
            data.join_multicast_v4(&group, &local)?;
            data.set_nonblocking(true)?;
            self.data = Some(data);
        }
        tracing::info!(server = %self.server, app = %info.sender.name, version = %v, "NatNet server");
        self.info = Some(info);
        Ok(())
    }

    fn send(&mut self, msg: &Message) -> io::Result<()> {
        let bytes = natnet::encode(msg, self.version()).map_err(io::Error::other)?;
        match self.command.send_to(&bytes, self.server) {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == ErrorKind::WouldBlock => Ok(()),
            Err(e) if crate::transient::is_transient(&e) => {
                self.stats.socket_errors += 1;
                self.warn(Problem::Socket, format!("sending to the server: {e}"));
                Ok(())
            }
            Err(e) => Err(e),
        }
    }

    fn request_model_def(&mut self, t_ns: u64) -> io::Result<()> {
        if self.last_model_request_ns.is_some_and(|t| t_ns.saturating_sub(t) < MODEL_REQUEST_NS) {
            return Ok(());
        }
        self.last_model_request_ns = Some(t_ns);
        self.stats.model_requests += 1;
        self.send(&Message::RequestModelDef)
    }

    /// One datagram, received at `t_ns`.
    fn handle(&mut self, datagram: &[u8], t_ns: u64) -> Result<(), NatNetError> {
        let msg = match natnet::decode(datagram, self.version()) {
            Ok(msg) => msg,
            Err(e) => {
                self.stats.bad_packets += 1;
                self.warn(Problem::Undecodable, format!("a datagram of {} bytes did not decode: {e}", datagram.len()));
                return Ok(());
            }
        };
        match msg {
            Message::ServerInfo(info) => self.on_server_info(info)?,
            Message::ModelDef(m) => self.on_model_def(&m),
            Message::FrameOfData(f) if self.info.is_some() => {
                let frame = self.on_frame(&f, t_ns)?;
                self.pending.push(frame);
            }
            _ => {}
        }
        Ok(())
    }

    fn on_model_def(&mut self, m: &ModelDef) {
        self.stats.model_defs += 1;
        let bodies: Vec<_> = m.bodies().collect();
        self.stats.capped += bodies.len().saturating_sub(MAX_MODEL_BODIES) as u64;
        self.names = bodies.into_iter().take(MAX_MODEL_BODIES).map(|b| (b.id, Arc::from(b.name.as_str()))).collect();
    }

    fn on_frame(&mut self, f: &FrameOfData, t_ns: u64) -> io::Result<MocapFrame> {
        self.stats.frames += 1;
        let mut unknown = false;
        let up = self.cfg.up;
        let bodies = f
            .rigid_bodies
            .iter()
            .filter_map(|b| match self.names.get(&b.id) {
                Some(name) => Some(body_pose(name, b, up)),
                None => {
                    unknown = true;
                    None
                }
            })
            .collect::<Vec<_>>();
        if unknown {
            self.stats.unknown_ids += f.rigid_bodies.len().saturating_sub(bodies.len()) as u64;
        }
        if unknown || f.suffix.params & FrameSuffix::MODELS_CHANGED != 0 {
            self.request_model_def(t_ns)?;
        }
        let latency_ns = self.latency_ns(&f.suffix);
        let clock_frequency = self.info.as_ref().and_then(|i| i.connection).map(|c| c.clock_frequency);
        Ok(MocapFrame {
            t_ns,
            frame_number: u64::from(f.frame_number.cast_unsigned()),
            t_source_ns: source_time_ns(&f.suffix, clock_frequency),
            latency_ns,
            bodies,
        })
    }

    /// Mid-exposure to transmission, from the suffix's high-resolution stamps.
    fn latency_ns(&self, s: &FrameSuffix) -> Option<u64> {
        let freq = self.info.as_ref()?.connection?.clock_frequency;
        let ticks = s.stamp_transmit.checked_sub(s.stamp_camera_mid_exposure)?;
        if freq == 0 || s.stamp_camera_mid_exposure == 0 {
            return None;
        }
        u64::try_from(u128::from(ticks) * u128::from(NS_PER_S) / u128::from(freq)).ok()
    }

    /// Receives and handles one datagram from the data socket (if `data`) or the command
    /// socket; `Ok(false)` when none is waiting (or there is no data socket, or a transient
    /// error was read).
    fn receive(&mut self, data: bool) -> Result<bool, Received> {
        let mut buf = std::mem::take(&mut self.buf);
        let socket = if data { self.data.as_ref() } else { Some(&self.command) };
        let got = socket.map(|s| s.recv_from(&mut buf)).map(|r| received(r, &mut self.stats.socket_errors));
        let result = match got {
            None | Some(Ok(Outcome::Nothing)) => Ok(false),
            Some(Ok(Outcome::Transient(e))) => {
                self.warn(Problem::Socket, format!("reading: {e}"));
                Ok(false)
            }
            Some(Ok(Outcome::Datagram(_, from))) if !self.admits(from, data) => {
                self.stats.foreign += 1;
                self.warn(
                    Problem::Foreign,
                    format!("dropped a datagram from {from}, not the server ({})", self.server),
                );
                Ok(true)
            }
            Some(Ok(Outcome::Datagram(n, _))) => {
                let t_ns = self.clock.now_ns();
                self.handle(buf.get(..n).unwrap_or_default(), t_ns).map(|()| true).map_err(Received::Fatal)
            }
            Some(Err(e)) => Err(Received::Io(e)),
        };
        self.buf = buf;
        result
    }

    /// Whether a datagram from `from` comes from the server (see the module docs); pins the
    /// port of its first multicast frame.
    fn admits(&mut self, from: SocketAddr, data: bool) -> bool {
        if from.ip() != self.server.ip() {
            return false;
        }
        if data {
            return *self.data_from.get_or_insert(from) == from;
        }
        let data_port = self.info.as_ref().and_then(|i| i.connection).map_or(self.cfg.data_port, |c| c.data_port);
        from == self.server || from.port() == data_port
    }

    /// Keep `what` as the latest problem; warn of it when its kind is due ([`super::Warner`]).
    fn warn(&mut self, kind: Problem, what: String) {
        let w = &mut self.warnings;
        let warner = match kind {
            Problem::Foreign => &mut w.foreign,
            Problem::Undecodable => &mut w.undecodable,
            Problem::Socket => &mut w.socket,
            Problem::LateInfo => &mut w.late_info,
        };
        if let Some(times) = warner.tick() {
            tracing::warn!(server = %self.server, times, "NatNet: {what}");
        }
        w.last = Some(what);
    }

    /// Handles the datagrams waiting on one socket, at most [`MAX_DATAGRAMS_PER_POLL`].
    fn drain(&mut self, data: bool) -> Result<(), MocapError> {
        for _ in 0..MAX_DATAGRAMS_PER_POLL {
            match self.receive(data) {
                Ok(true) => {}
                Ok(false) => return Ok(()),
                Err(Received::Fatal(e)) => return Err(MocapError::BadFrame(e.to_string())),
                Err(Received::Io(e)) => {
                    tracing::warn!(error = %e, "NatNet socket failed");
                    return Err(MocapError::Closed);
                }
            }
        }
        self.stats.budget_hits += 1;
        Ok(())
    }
}

/// The kinds of problem warned of.
#[derive(Debug, Clone, Copy)]
enum Problem {
    Foreign,
    Undecodable,
    Socket,
    LateInfo,
}

/// Why [`NatNetSource::receive`] stopped.
enum Received {
    /// The socket failed.
    Io(io::Error),
    /// A message the client cannot go on with (unsupported version, mode mismatch).
    Fatal(NatNetError),
}

impl MocapSource for NatNetSource {
    fn poll(&mut self, out: &mut Vec<MocapFrame>) -> Result<(), MocapError> {
        self.drain(false)?;
        self.drain(true)?;
        out.append(&mut self.pending);
        let now = self.clock.now_ns();
        if !self.cfg.multicast && now.saturating_sub(self.last_keep_alive_ns) >= KEEP_ALIVE_NS {
            self.last_keep_alive_ns = now;
            self.stats.keep_alives += 1;
            self.send(&Message::KeepAlive).map_err(|_| MocapError::Closed)?;
        }
        Ok(())
    }

    fn health(&self) -> MocapHealth {
        let s = &self.stats;
        MocapHealth {
            foreign: s.foreign,
            ignored: s.late_server_infos,
            undecodable: s.bad_packets,
            socket_errors: s.socket_errors,
            capped: s.capped,
            last: self.warnings.last.clone(),
        }
    }
}

impl Drop for NatNetSource {
    fn drop(&mut self) {
        if !self.cfg.multicast {
            let _ = self.send(&Message::Disconnect);
        }
    }
}

/// The connect request of an SDK 4 client: our name, and the server's own bitstream.
fn connect_request() -> Message {
    let sender = Sender { name: "skein".into(), version: [0, 1, 0, 0], natnet_version: Version::V4_1 };
    Message::Connect(Connect::Sender { sender, options: Some(ConnectionOptions::default()), tail: vec![0] })
}

/// A rigid body in our world; a body whose pose is not finite is reported untracked.
fn body_pose(name: &Arc<str>, b: &RigidBodyData, up: UpAxis) -> BodyPose {
    let (pos, quat, valid) = match b.pose() {
        Some((p, q)) => (p, q, true),
        None => (Vec3::zeros(), UnitQuaternion::identity(), false),
    };
    BodyPose {
        name: name.clone(),
        pos_world: up.position(pos),
        quat_world_body: up.orientation(&quat),
        tracked: valid && b.tracking_valid(),
    }
}

/// Capture time on the server's clock (ns): the cameras' mid-exposure in ticks of the server
/// info's clock frequency (NatNet 3+), else the suffix timestamp (s since the server started).
fn source_time_ns(s: &FrameSuffix, clock_frequency: Option<u64>) -> Option<u64> {
    match clock_frequency {
        Some(freq) if freq > 0 && s.stamp_camera_mid_exposure > 0 => {
            let ns = u128::from(s.stamp_camera_mid_exposure) * u128::from(NS_PER_S) / u128::from(freq);
            u64::try_from(ns).ok()
        }
        // Saturating float-to-integer conversion; a negative or NaN timestamp gives none.
        _ => (s.timestamp.is_finite() && s.timestamp >= 0.0).then(|| (s.timestamp * NS_PER_S as f64).round() as u64),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_source_time_is_the_mid_exposure_else_the_software_timestamp() {
        let s = FrameSuffix { timestamp: 12.5, stamp_camera_mid_exposure: 123_456_789, ..FrameSuffix::default() };
        assert_eq!(source_time_ns(&s, Some(10_000_000)), Some(12_345_678_900), "10 MHz ticks");
        assert_eq!(source_time_ns(&s, Some(3_000_000_000)), Some(41_152_263), "rounded down at 3 GHz");
        assert_eq!(source_time_ns(&s, None), Some(12_500_000_000), "no clock frequency (pre-3.0 info)");
        assert_eq!(source_time_ns(&s, Some(0)), Some(12_500_000_000));
        let unstamped = FrameSuffix { stamp_camera_mid_exposure: 0, ..s };
        assert_eq!(source_time_ns(&unstamped, Some(10_000_000)), Some(12_500_000_000));
        let max = FrameSuffix { stamp_camera_mid_exposure: u64::MAX, ..s };
        assert_eq!(source_time_ns(&max, Some(1)), None, "beyond u64 ns");
        for bad in [f64::NAN, -1.0, f64::INFINITY] {
            assert_eq!(source_time_ns(&FrameSuffix { timestamp: bad, ..unstamped }, None), None);
        }
    }
}
