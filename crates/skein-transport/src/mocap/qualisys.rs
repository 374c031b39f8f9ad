//! Qualisys RT client (TCP, 6D) behind `MocapSource`.
//!
//! [`QualisysSource::connect`] opens TCP to QTM (port 22223: little-endian), reads the welcome,
//! selects the protocol version (1.25, then older ones down to 1.13 if QTM refuses), reads the
//! body names from `GetParameters 6D` and starts `StreamFrames AllFrames 6D` on the same
//! connection; that handshake blocks up to a timeout, after which the socket is non-blocking.
//! Each data packet becomes a [`MocapFrame`] stamped with the station clock on arrival and with
//! QTM's timestamp as its capture time on the source clock,
//! positions in metres and orientations from QTM's rotation matrices, turned to our z-up world
//! by the configured [`UpAxis`]. Packets that do not decode are counted and dropped; when the
//! body count stops matching the names (bodies added in QTM) the names are asked for again.

use super::resolve;
use std::{
    io::Write,
    net::TcpStream,
    sync::Arc,
    time::{Duration, Instant},
};

use skein_mocap::{
    BodyPose, MocapError, MocapFrame, MocapSource, UpAxis,
    qualisys::{self, DataPacket, Packet, StreamRate},
};
use skein_types::{Clock, UnitQuaternion, Vec3};

/// Protocol versions tried, newest first (the 6D layout is the same in all of them).
const VERSIONS: std::ops::RangeInclusive<u32> = 13..=25;

/// Largest packet the client expects (6D packets are small); a larger size means lost framing.
const MAX_PACKET: usize = 1 << 20;

/// Highest packet type QTM sends (9, "none"); a higher one means lost framing.
const MAX_TYPE: u32 = 9;

/// Most bytes read in one poll (keeps a poll short behind a fast stream).
const MAX_READ_PER_POLL: usize = 1 << 20;

/// QTM events after which the 6D bodies may have changed: connected (a new measurement),
/// capture started, RT from file started, camera settings changed.
const SETTINGS_EVENTS: [u8; 4] = [1, 3, 8, 11];

/// Options of a QTM connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QualisysOptions {
    /// How often QTM streams frames.
    pub rate: StreamRate,
    /// Longest wait for the connection and for each handshake reply.
    pub timeout: Duration,
    /// Newest protocol minor version to ask for (1.x).
    pub minor_version: u32,
}

impl Default for QualisysOptions {
    fn default() -> Self {
        Self { rate: StreamRate::AllFrames, timeout: Duration::from_secs(3), minor_version: *VERSIONS.end() }
    }
}

/// Most body names kept from QTM's 6D parameters (further bodies stay unnamed: dropped).
pub const MAX_BODIES: usize = 1024;

/// Counters of a QTM connection.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct QualisysStats {
    /// Frames handed out.
    pub frames: u64,
    /// Packets dropped because they did not decode (data or XML).
    pub bad_packets: u64,
    /// Times the stream lost its framing and bytes were skipped to find it again.
    pub resyncs: u64,
    /// Error packets from QTM.
    pub qtm_errors: u64,
    /// Times the body names were fetched again.
    pub name_refreshes: u64,
}

/// Errors opening a QTM connection.
#[derive(Debug, thiserror::Error)]
pub enum QualisysError {
    /// The address could not be resolved or the socket failed.
    #[error("QTM at {addr}: {source}")]
    Io {
        /// The address.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// QTM answered with an error packet.
    #[error("QTM refused: {0}")]
    Refused(String),
    /// The peer does not speak QTM RT as expected.
    #[error("not a QTM RT peer: {0}")]
    Protocol(String),
    /// No reply in time.
    #[error("no reply from QTM within {0:?}")]
    Timeout(Duration),
}

/// A QTM RT connection streaming 6D frames.
pub struct QualisysSource {
    stream: TcpStream,
    addr: String,
    buf: Vec<u8>,
    /// Start of the unread bytes in `buf`.
    pos: usize,
    names: Vec<Arc<str>>,
    version: (u32, u32),
    up: UpAxis,
    clock: Arc<dyn Clock>,
    stats: QualisysStats,
    names_requested: bool,
    /// Body count of data packets that last made us fetch the names (fetched once per count).
    refreshed_for: Option<usize>,
    resyncing: bool,
    closed: bool,
}

impl std::fmt::Debug for QualisysSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QualisysSource")
            .field("addr", &self.addr)
            .field("version", &self.version)
            .field("names", &self.names)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl QualisysSource {
    /// Connect to QTM at `addr` (`host` or `host:port`, default port 22223) with the default
    /// options, and start streaming 6D frames.
    pub fn connect(addr: &str, up: UpAxis, clock: Arc<dyn Clock>) -> Result<Self, QualisysError> {
        Self::connect_with(addr, up, clock, &QualisysOptions::default())
    }

    /// [`connect`](Self::connect) with options.
    pub fn connect_with(
        addr: &str,
        up: UpAxis,
        clock: Arc<dyn Clock>,
        options: &QualisysOptions,
    ) -> Result<Self, QualisysError> {
        let io = |source| QualisysError::Io { addr: addr.to_string(), source };
        let sock = resolve(addr, qualisys::DEFAULT_PORT).map_err(io)?;
        let stream = TcpStream::connect_timeout(&sock, options.timeout).map_err(io)?;
        stream.set_nodelay(true).map_err(io)?;
        let mut source = Self {
            stream,
            addr: addr.to_string(),
            buf: Vec::new(),
            pos: 0,
            names: Vec::new(),
            version: (1, options.minor_version),
            up,
            clock,
            stats: QualisysStats::default(),
            names_requested: false,
            refreshed_for: None,
            resyncing: false,
            closed: false,
        };
        source.handshake(options)?;
        source.stream.set_nonblocking(true).map_err(io)?;
        Ok(source)
    }

    /// The body names, in QTM's order.
    pub fn body_names(&self) -> &[Arc<str>] {
        &self.names
    }

    /// The protocol version in use.
    pub fn version(&self) -> (u32, u32) {
        self.version
    }

    /// Counters so far.
    pub fn stats(&self) -> QualisysStats {
        self.stats
    }

    fn handshake(&mut self, options: &QualisysOptions) -> Result<(), QualisysError> {
        match self.reply(options.timeout)? {
            Packet::Command(s) if s.starts_with(qualisys::WELCOME) => {}
            Packet::Error(e) => return Err(QualisysError::Refused(e)),
            other => return Err(QualisysError::Protocol(format!("expected the welcome, got {}", describe(&other)))),
        }
        self.version = self.negotiate(options)?;
        self.send_blocking(qualisys::GET_PARAMETERS_6D)?;
        match self.reply(options.timeout)? {
            Packet::Xml(xml) => self.set_names(&xml).map_err(|e| QualisysError::Protocol(format!("6D XML: {e}")))?,
            Packet::Error(e) => return Err(QualisysError::Refused(e)),
            other => return Err(QualisysError::Protocol(format!("expected 6D XML, got {}", describe(&other)))),
        }
        self.send_blocking(&qualisys::stream_frames(options.rate, &["6D"]))
    }

    /// Ask for the newest version QTM accepts.
    fn negotiate(&mut self, options: &QualisysOptions) -> Result<(u32, u32), QualisysError> {
        let mut last = String::new();
        for minor in VERSIONS.rev().filter(|m| *m <= options.minor_version) {
            self.send_blocking(&qualisys::version_command(1, minor))?;
            match self.reply(options.timeout)? {
                Packet::Command(s) => match qualisys::parse_version_set(&s) {
                    Some(v) => return Ok(v),
                    None => last = s,
                },
                Packet::Error(e) => last = e,
                other => return Err(QualisysError::Protocol(format!("version reply: {}", describe(&other)))),
            }
        }
        Err(QualisysError::Refused(format!("no protocol version accepted: {last}")))
    }

    fn set_names(&mut self, xml: &str) -> Result<(), qualisys::XmlError> {
        let names = qualisys::body_names(xml)?;
        self.names = names
            .into_iter()
            .take(MAX_BODIES)
            .enumerate()
            .map(|(i, n)| if n.is_empty() { format!("body{i}").into() } else { n.into() })
            .collect();
        Ok(())
    }

    fn send_blocking(&mut self, command: &str) -> Result<(), QualisysError> {
        let bytes =
            Packet::Command(command.to_string()).to_bytes().map_err(|e| QualisysError::Protocol(e.to_string()))?;
        self.stream.write_all(&bytes).map_err(|source| QualisysError::Io { addr: self.addr.clone(), source })
    }

    /// The next reply to a command (events, data and other packets in between are skipped).
    fn reply(&mut self, timeout: Duration) -> Result<Packet, QualisysError> {
        let deadline = Instant::now() + timeout;
        loop {
            while let Some(p) = self.next_packet() {
                match p {
                    Ok(p @ (Packet::Command(_) | Packet::Xml(_) | Packet::Error(_))) => return Ok(p),
                    Ok(_) => {}
                    Err(_) => self.stats.bad_packets += 1,
                }
            }
            let io = |source| QualisysError::Io { addr: self.addr.clone(), source };
            match super::read_before(&mut self.stream, &mut self.buf, deadline).map_err(io)? {
                super::Handshake::More => {}
                super::Handshake::Closed => return Err(QualisysError::Protocol("connection closed".into())),
                super::Handshake::TimedOut => return Err(QualisysError::Timeout(timeout)),
            }
        }
    }

    /// The next complete packet in the buffer (`None`: more bytes needed). Lost framing is
    /// recovered by skipping a byte at a time until a plausible header (size at most
    /// [`MAX_PACKET`], type at most [`MAX_TYPE`]).
    fn next_packet(&mut self) -> Option<Result<Packet, qualisys::DecodeError>> {
        loop {
            let rest = &self.buf[self.pos..];
            let word = |i: usize| rest.get(i..i + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            let framed = match (word(0), word(4)) {
                (Some(size), _) if size as usize > MAX_PACKET => Err(qualisys::DecodeError::BadSize(size)),
                (Some(size), Some(kind)) if kind > MAX_TYPE => Err(qualisys::DecodeError::BadSize(size)),
                _ => qualisys::split_packet(rest),
            };
            match framed {
                Ok(None) => return None,
                Ok(Some(raw)) => {
                    let packet = Packet::decode(raw.kind, raw.body);
                    self.pos += raw.len;
                    self.resyncing = false;
                    return Some(packet);
                }
                Err(_) => {
                    if !self.resyncing {
                        self.stats.resyncs += 1;
                        self.resyncing = true;
                    }
                    self.pos += 1;
                }
            }
        }
    }

    /// Read what the socket has; true when the peer closed the connection.
    fn fill(&mut self) -> bool {
        super::fill(&mut self.stream, &mut self.buf, MAX_READ_PER_POLL, &self.addr, "QTM")
    }

    fn handle(&mut self, packet: Packet, t_ns: u64, out: &mut Vec<MocapFrame>) {
        match packet {
            Packet::Data(data) => {
                if let Some(frame) = self.frame(&data, t_ns) {
                    self.stats.frames += 1;
                    out.push(frame);
                }
            }
            Packet::Xml(xml) if self.names_requested => {
                self.names_requested = false;
                if self.set_names(&xml).is_err() {
                    self.stats.bad_packets += 1;
                }
            }
            Packet::Error(e) => {
                self.stats.qtm_errors += 1;
                self.names_requested = false;
                tracing::warn!(addr = %self.addr, error = %e, "QTM error");
            }
            Packet::Event(e) if SETTINGS_EVENTS.contains(&e) => self.request_names(),
            _ => {}
        }
    }

    /// Ask for the 6D names again (the answer is read by `poll`).
    fn request_names(&mut self) {
        if self.names_requested {
            return;
        }
        let Ok(bytes) = Packet::Command(qualisys::GET_PARAMETERS_6D.into()).to_bytes() else { return };
        if self.stream.write_all(&bytes).is_ok() {
            self.names_requested = true;
            self.stats.name_refreshes += 1;
        }
    }

    fn frame(&mut self, data: &DataPacket, t_ns: u64) -> Option<MocapFrame> {
        let bodies = data.six_d_bodies()?;
        if bodies.len() != self.names.len() && self.refreshed_for != Some(bodies.len()) {
            self.refreshed_for = Some(bodies.len());
            self.request_names();
        }
        let bodies = bodies
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let name = self.names.get(i).cloned().unwrap_or_else(|| format!("body{i}").into());
                match b.pose() {
                    Some((p, q)) => BodyPose {
                        name,
                        pos_world: self.up.position(p),
                        quat_world_body: self.up.orientation(&q),
                        tracked: true,
                    },
                    None => BodyPose {
                        name,
                        pos_world: Vec3::zeros(),
                        quat_world_body: UnitQuaternion::identity(),
                        tracked: false,
                    },
                }
            })
            .collect();
        // QTM's timestamp (µs) counts from the measurement's start on QTM's clock: it is the
        // capture time on the source clock, but gives no latency.
        Some(MocapFrame {
            t_ns,
            frame_number: u64::from(data.frame_number),
            t_source_ns: data.timestamp_us.checked_mul(1000),
            latency_ns: None,
            bodies,
        })
    }
}

impl MocapSource for QualisysSource {
    fn poll(&mut self, out: &mut Vec<MocapFrame>) -> Result<(), MocapError> {
        if self.closed {
            return Err(MocapError::Closed);
        }
        let eof = self.fill();
        let t_ns = self.clock.now_ns();
        let before = out.len();
        while let Some(packet) = self.next_packet() {
            match packet {
                Ok(p) => self.handle(p, t_ns, out),
                Err(_) => self.stats.bad_packets += 1,
            }
        }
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

/// A short description of a packet for error messages.
fn describe(p: &Packet) -> String {
    match p {
        Packet::Error(s) | Packet::Command(s) | Packet::Xml(s) => format!("{:.80}", s),
        Packet::Data(_) => "a data packet".into(),
        Packet::NoMoreData => "no-more-data".into(),
        Packet::Event(e) => format!("event {e}"),
        Packet::Other { kind, .. } => format!("a packet of type {kind}"),
    }
}
