//! VRPN tracker client behind `MocapSource`.
//!
//! [`VrpnSource::connect`] opens TCP straight to the server's port (3883 by default): VRPN
//! servers accept TCP on their listening port for clients behind firewalls, and with no UDP
//! description from us they send everything over that connection. Both sides write the
//! cookie; we check the server's major version, then describe our trackers and the
//! `vrpn_Tracker Pos_Quat` type as `vrpn_Tracker_Remote` does (servers send regardless). The
//! handshake blocks up to a timeout; after it the socket is non-blocking.
//!
//! Each tracker is a VRPN sender: `cf1@host` subscribes to the sender `cf1` (what follows `@`
//! is ignored); an empty list takes every tracker. A report of sensor 0 becomes the body
//! `cf1`, of sensor `n` the body `cf1:n`. Reports sharing a server timestamp, read in the same
//! poll, form one [`MocapFrame`]; its `frame_number` counts distinct timestamps. Frames are
//! stamped with the station clock on arrival and carry the server's timestamp as their capture
//! time on the source clock; positions are taken as metres. Messages that do
//! not decode are counted and dropped.
//!
//! What the server names is kept in bounded tables: only the senders we subscribed to (at
//! most [`MAX_SENDERS`] when subscribing to all), sensor 0 and at most [`MAX_SENSORS`] others of
//! each; reports of other senders or further sensors are dropped and counted (`capped`).

use super::resolve;
use std::{
    collections::HashMap,
    io::Write,
    net::TcpStream,
    sync::Arc,
    time::{Duration, Instant},
};

use skein_mocap::{
    BodyPose, MocapError, MocapFrame, MocapSource, UpAxis,
    vrpn::{self, COOKIE_LEN, Cookie, Header, PosQuat},
};
use skein_types::{Clock, UnitQuaternion, Vec3};

/// Most bytes read in one poll.
const MAX_READ_PER_POLL: usize = 1 << 20;

/// Most senders (trackers) named by the server that are kept, when subscribing to all.
pub const MAX_SENDERS: usize = 256;

/// Most sensors of one tracker besides sensor 0 (the tracker's own body, always kept) that
/// become bodies; further sensor ids are dropped.
pub const MAX_SENSORS: usize = 64;

/// Default wait for the connection and the server's cookie.
const DEFAULT_TIMEOUT: Duration = Duration::from_secs(3);

/// Counters of a VRPN connection.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VrpnStats {
    /// Frames handed out.
    pub frames: u64,
    /// Pose reports read (of subscribed trackers).
    pub reports: u64,
    /// Messages dropped because they did not decode.
    pub bad_messages: u64,
    /// Times the stream lost its framing and bytes were skipped to find it again.
    pub resyncs: u64,
    /// Sender descriptions and reports dropped because a table was full
    /// ([`MAX_SENDERS`], [`MAX_SENSORS`]).
    pub capped: u64,
}

/// Errors opening a VRPN connection.
#[derive(Debug, thiserror::Error)]
pub enum VrpnError {
    /// The address could not be resolved or the socket failed.
    #[error("VRPN server at {addr}: {source}")]
    Io {
        /// The address.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// The peer's cookie is not VRPN's, or of another major version.
    #[error("not a compatible VRPN server: {0}")]
    Protocol(String),
    /// No cookie in time.
    #[error("no cookie from the VRPN server within {0:?}")]
    Timeout(Duration),
}

/// A VRPN connection reading tracker poses.
pub struct VrpnSource {
    stream: TcpStream,
    addr: String,
    buf: Vec<u8>,
    pos: usize,
    /// Subscribed sender names (empty: all).
    wanted: Vec<String>,
    /// Remote sender ids to names.
    senders: HashMap<i32, Arc<str>>,
    /// Remote type id of `vrpn_Tracker Pos_Quat`.
    pos_quat_type: Option<i32>,
    /// Body names by remote sender id, then sensor.
    bodies: HashMap<i32, HashMap<i32, Arc<str>>>,
    up: UpAxis,
    clock: Arc<dyn Clock>,
    stats: VrpnStats,
    frame_number: u64,
    last_stamp: Option<(u32, u32)>,
    resyncing: bool,
    closed: bool,
}

impl std::fmt::Debug for VrpnSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VrpnSource")
            .field("addr", &self.addr)
            .field("wanted", &self.wanted)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl VrpnSource {
    /// Connect to the VRPN server at `addr` (`host` or `host:port`, default port 3883) and read
    /// the poses of `trackers` (`cf1` or `cf1@host`; empty: every tracker).
    pub fn connect(addr: &str, trackers: Vec<String>, up: UpAxis, clock: Arc<dyn Clock>) -> Result<Self, VrpnError> {
        Self::connect_timeout(addr, trackers, up, clock, DEFAULT_TIMEOUT)
    }

    /// [`connect`](Self::connect) with a handshake timeout.
    pub fn connect_timeout(
        addr: &str,
        trackers: Vec<String>,
        up: UpAxis,
        clock: Arc<dyn Clock>,
        timeout: Duration,
    ) -> Result<Self, VrpnError> {
        let io = |source| VrpnError::Io { addr: addr.to_string(), source };
        let sock = resolve(addr, vrpn::DEFAULT_PORT).map_err(io)?;
        let mut stream = TcpStream::connect_timeout(&sock, timeout).map_err(io)?;
        stream.set_nodelay(true).map_err(io)?;
        let cookie = Cookie::CURRENT.encode().map_err(|e| VrpnError::Protocol(e.to_string()))?;
        stream.write_all(&cookie).map_err(io)?;
        let wanted: Vec<String> =
            trackers.iter().map(|t| t.split_once('@').map_or(t.as_str(), |(name, _)| name).to_string()).collect();
        let mut source = Self {
            stream,
            addr: addr.to_string(),
            buf: Vec::new(),
            pos: 0,
            wanted,
            senders: HashMap::new(),
            pos_quat_type: None,
            bodies: HashMap::new(),
            up,
            clock,
            stats: VrpnStats::default(),
            frame_number: 0,
            last_stamp: None,
            resyncing: false,
            closed: false,
        };
        source.read_cookie(timeout)?;
        source.describe_ourselves().map_err(io)?;
        source.stream.set_nonblocking(true).map_err(io)?;
        Ok(source)
    }

    /// Counters so far.
    pub fn stats(&self) -> VrpnStats {
        self.stats
    }

    /// Senders and bodies (sender and sensor) known: bounded by [`MAX_SENDERS`] and
    /// 1 + [`MAX_SENSORS`] per sender, whatever the server sends.
    pub fn known(&self) -> (usize, usize) {
        (self.senders.len(), self.bodies.values().map(HashMap::len).sum())
    }

    /// Whether `name` is a tracker we read.
    fn subscribed(&self, name: &str) -> bool {
        self.wanted.is_empty() || self.wanted.iter().any(|w| w == name)
    }

    fn read_cookie(&mut self, timeout: Duration) -> Result<(), VrpnError> {
        let deadline = Instant::now() + timeout;
        while self.buf.len() < COOKIE_LEN {
            let io = |source| VrpnError::Io { addr: self.addr.clone(), source };
            match super::read_before(&mut self.stream, &mut self.buf, deadline).map_err(io)? {
                super::Handshake::More => {}
                super::Handshake::Closed => {
                    return Err(VrpnError::Protocol("connection closed before the cookie".into()));
                }
                super::Handshake::TimedOut => return Err(VrpnError::Timeout(timeout)),
            }
        }
        let text = String::from_utf8_lossy(&self.buf[..19]).into_owned();
        match Cookie::decode(&self.buf) {
            Ok(c) if c.is_compatible() => {
                self.pos = COOKIE_LEN;
                Ok(())
            }
            Ok(_) => Err(VrpnError::Protocol(format!("server is {text:?}, we speak {:?}", vrpn::Cookie::CURRENT))),
            Err(_) => Err(VrpnError::Protocol(format!("bad cookie {text:?}"))),
        }
    }

    /// Sender descriptions of our trackers and the type description of `Pos_Quat`.
    fn describe_ourselves(&mut self) -> std::io::Result<()> {
        let t_ns = self.clock.now_ns();
        let (sec, usec) = ((t_ns / 1_000_000_000) as u32, (t_ns % 1_000_000_000 / 1000) as u32);
        let mut out = Vec::new();
        let names = self.wanted.iter().map(|n| (vrpn::SENDER_DESCRIPTION, n.as_str()));
        let types = std::iter::once((vrpn::TYPE_DESCRIPTION, vrpn::POS_QUAT_TYPE));
        let (mut senders, mut sequence) = (0, 0);
        for (kind, name) in names.chain(types) {
            let Ok(payload) = vrpn::encode_name(name) else { continue };
            let id = if kind == vrpn::SENDER_DESCRIPTION { senders } else { 0 };
            let header = Header { sec, usec, sender: id, msg_type: kind, sequence };
            if vrpn::encode_message(&header, &payload, &mut out).is_ok() {
                senders += i32::from(kind == vrpn::SENDER_DESCRIPTION);
                sequence += 1;
            }
        }
        self.stream.write_all(&out)
    }

    /// Read what the socket has; true when the peer closed the connection.
    fn fill(&mut self) -> bool {
        super::fill(&mut self.stream, &mut self.buf, MAX_READ_PER_POLL, &self.addr, "VRPN")
    }

    /// Handle the complete messages in the buffer, adding poses to `out`.
    fn drain_messages(&mut self, t_ns: u64, out: &mut Vec<MocapFrame>) {
        let mut frame: Option<MocapFrame> = None;
        loop {
            let (header, payload_range, len) = match vrpn::split_message(&self.buf[self.pos..]) {
                Ok(None) => break,
                Ok(Some(m)) => (m.header, vrpn::HEADER_LEN..vrpn::HEADER_LEN + m.payload.len(), m.len),
                Err(_) => {
                    if !self.resyncing {
                        self.stats.resyncs += 1;
                        self.resyncing = true;
                    }
                    self.pos += 1;
                    continue;
                }
            };
            self.resyncing = false;
            let start = self.pos;
            self.pos += len;
            let payload = self.buf[start..start + len][payload_range].to_vec();
            if let Some(body) = self.handle(&header, &payload) {
                let stamp = (header.sec, header.usec);
                if self.last_stamp != Some(stamp) {
                    self.last_stamp = Some(stamp);
                    self.frame_number += 1;
                    out.extend(frame.take());
                }
                let f = frame.get_or_insert_with(|| MocapFrame {
                    t_ns,
                    frame_number: self.frame_number,
                    t_source_ns: timeval_ns(header.sec, header.usec),
                    // The server's timestamp is on its own clock: no latency from it.
                    latency_ns: None,
                    bodies: Vec::new(),
                });
                f.bodies.push(body);
            }
        }
        out.extend(frame);
    }

    /// Handle one message; a pose of a subscribed tracker comes back as a body.
    fn handle(&mut self, header: &Header, payload: &[u8]) -> Option<BodyPose> {
        match header.msg_type {
            vrpn::SENDER_DESCRIPTION => match vrpn::decode_name(payload) {
                Ok(name) => {
                    self.bodies.remove(&header.sender);
                    self.senders.remove(&header.sender);
                    if !self.subscribed(&name) {
                        return None;
                    }
                    if self.senders.len() >= MAX_SENDERS {
                        self.stats.capped += 1;
                        return None;
                    }
                    self.senders.insert(header.sender, name.into());
                }
                Err(_) => self.stats.bad_messages += 1,
            },
            vrpn::TYPE_DESCRIPTION => match vrpn::decode_name(payload) {
                Ok(name) if name == vrpn::POS_QUAT_TYPE => self.pos_quat_type = Some(header.sender),
                Ok(_) if self.pos_quat_type == Some(header.sender) => self.pos_quat_type = None,
                Ok(_) => {}
                Err(_) => self.stats.bad_messages += 1,
            },
            t if Some(t) == self.pos_quat_type => return self.pose(header.sender, payload),
            _ => {}
        }
        None
    }

    fn pose(&mut self, sender: i32, payload: &[u8]) -> Option<BodyPose> {
        let tracker = self.senders.get(&sender)?.clone();
        let Ok(report) = PosQuat::decode(payload) else {
            self.stats.bad_messages += 1;
            return None;
        };
        let sensors = self.bodies.entry(sender).or_default();
        let name = match sensors.get(&report.sensor) {
            Some(name) => name.clone(),
            None if report.sensor != 0 && sensors.len() >= MAX_SENSORS => {
                self.stats.capped += 1;
                return None;
            }
            None => {
                let name: Arc<str> = match report.sensor {
                    0 => tracker,
                    n => format!("{tracker}:{n}").into(),
                };
                sensors.insert(report.sensor, name.clone());
                name
            }
        };
        self.stats.reports += 1;
        Some(match report.pose() {
            Some((p, q)) => BodyPose {
                name,
                pos_world: self.up.position(p),
                quat_world_body: self.up.orientation(&q),
                tracked: true,
            },
            None => {
                BodyPose { name, pos_world: Vec3::zeros(), quat_world_body: UnitQuaternion::identity(), tracked: false }
            }
        })
    }
}

impl MocapSource for VrpnSource {
    fn health(&self) -> skein_mocap::MocapHealth {
        skein_mocap::MocapHealth {
            undecodable: self.stats.bad_messages,
            capped: self.stats.capped,
            ..Default::default()
        }
    }

    fn poll(&mut self, out: &mut Vec<MocapFrame>) -> Result<(), MocapError> {
        if self.closed {
            return Err(MocapError::Closed);
        }
        let eof = self.fill();
        let t_ns = self.clock.now_ns();
        let before = out.len();
        self.drain_messages(t_ns, out);
        self.stats.frames += (out.len() - before) as u64;
        self.buf.drain(..self.pos);
        self.pos = 0;
        if eof {
            self.closed = true;
            if out.len() == before {
                return Err(MocapError::Closed);
            }
        }
        Ok(())
    }
}

/// A VRPN timeval (`tv_sec`, `tv_usec`) in ns; `None` when the microseconds are not below 10^6.
fn timeval_ns(sec: u32, usec: u32) -> Option<u64> {
    (usec < 1_000_000).then(|| u64::from(sec) * 1_000_000_000 + u64::from(usec) * 1000)
}
