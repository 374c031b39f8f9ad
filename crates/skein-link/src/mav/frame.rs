//! MAVLink framing: encode one MAVLink 2 frame per message, decode datagrams or chunks of a
//! serial stream, check CRC + CRC_EXTRA, sign and verify (MAVLink 2 signing).
//!
//! Payload (de)serialisation and the SHA-256 signature are the `mavlink` crate's; framing,
//! resync, signing timestamps and the replay window are ours, because the crate's signing reads
//! the wall clock and we inject time.
//!
//! Decoding is linear in the bytes that arrive, whatever they are: a start marker whose header
//! cannot begin a frame (a MAVLink 1 length that is not its message's) is skipped at once, and
//! a candidate frame whose CRC fails is skipped whole, as MAVLink's reference C parser does, so
//! no byte is run through the CRC twice ([`CodecStats::crc_bytes`] counts them).

use std::collections::HashMap;
use std::sync::OnceLock;

use mavlink::consts::{MAX_FRAME_SIZE, v2::IFLAG_SIGNED};
use mavlink::{MAV_STX, MAV_STX_V2, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, calculate_crc};

use super::{Endpoint, MavError, MavMessage};

/// MAVLink 2 signing epoch: 2015-01-01T00:00:00Z in Unix seconds.
pub const SIGNING_EPOCH_UNIX_S: u64 = 1_420_070_400;

/// Signing timestamps are 48 bits.
const TIMESTAMP_MAX: u64 = (1 << 48) - 1;

/// A new signed stream may start at most one minute (in 10 us units) behind the newest
/// timestamp accepted, as in the MAVLink signing guide and pymavlink.
const NEW_STREAM_WINDOW: u64 = 60 * 100_000;

/// A signed frame may be at most one minute (in 10 us units) ahead of the newest timestamp we
/// know (accepted, or our own last sent, which follows the wall clock).
pub const FUTURE_WINDOW: u64 = 60 * 100_000;

/// Senders whose sequence numbers are followed (for `rx_lost`); later ones are not.
pub const MAX_TRACKED_SENDERS: usize = 256;

/// Signed streams (system, component, link id) whose timestamps are kept; frames of further
/// streams are refused.
pub const MAX_SIGNED_STREAMS: usize = 256;

const V1_HEADER: usize = 6; // STX, len, seq, sysid, compid, msgid
const V2_HEADER: usize = 10; // STX, len, incompat, compat, seq, sysid, compid, msgid (3)
const CRC_LEN: usize = 2;
const SIGNATURE_LEN: usize = 13;

/// Signing timestamp (10 us units since 2015-01-01) for Unix time `t_ns_unix` (ns); 0 before 2015.
pub fn signing_timestamp(t_ns_unix: u64) -> u64 {
    (t_ns_unix / 10_000).saturating_sub(SIGNING_EPOCH_UNIX_S * 100_000)
}

/// Counters of one codec.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CodecStats {
    /// Frames encoded.
    pub tx_frames: u64,
    /// Frames decoded and accepted.
    pub rx_frames: u64,
    /// Decode errors reported (bad CRC, refused signatures, ...).
    pub rx_errors: u64,
    /// Frames known lost from gaps in the senders' sequence numbers.
    pub rx_lost: u64,
    /// Bytes skipped while looking for a start of frame, or in a frame whose CRC failed.
    pub garbage_bytes: u64,
    /// Bytes run through the CRC: each received byte at most once, so decoding stays linear
    /// in what arrives.
    pub crc_bytes: u64,
}

#[derive(Debug, Clone)]
struct Signing {
    key: [u8; 32],
    link_id: u8,
    /// Last timestamp we signed with (strictly increasing, from the wall clock).
    last_tx: u64,
    /// Newest timestamp accepted (0: none yet): the reference for new streams, so the replay
    /// window starts from the first signed frame seen.
    newest: u64,
    /// Last accepted timestamp per (system, component, link id).
    streams: HashMap<(u32, u8, u8), u64>,
}

/// One socket's or serial port's MAVLink codec. Pure: time is passed in, bytes are returned.
#[derive(Debug, Clone)]
pub struct MavCodec {
    me: Endpoint,
    seq: u8,
    signing: Option<Signing>,
    /// Unparsed tail of a stream (a partial frame), at most one frame long.
    pending: Vec<u8>,
    /// Last sequence number seen per (system, component).
    rx_seq: HashMap<(u32, u8), u8>,
    stats: CodecStats,
}

/// Outcome of looking at bytes that start with a start-of-frame marker (short-lived; the large
/// variant is the common one).
#[allow(clippy::large_enum_variant)]
enum Scan {
    /// Not enough bytes yet.
    NeedMore,
    /// A whole frame of `len` bytes (accepted or refused).
    Frame(usize, Result<(MavHeader, MavMessage), MavError>),
    /// The header cannot start a frame: skip the marker and look again (nothing was checked).
    NotAFrame,
    /// A candidate of `len` bytes whose CRC fails: skip all of it (its bytes went through the
    /// CRC once; looking inside again would make garbage cost quadratic time).
    BadCrc(usize, MavError),
}

/// Payload length of each MAVLink 1 message id (v1 frames are never truncated); 0: unknown id.
fn v1_payload_len(msg_id: u8) -> usize {
    static LENGTHS: OnceLock<[u16; 256]> = OnceLock::new();
    let lengths = LENGTHS.get_or_init(|| {
        let mut out = [0u16; 256];
        let mut payload = [0u8; 2 * 255];
        for (id, len) in out.iter_mut().enumerate() {
            if let Some(m) = MavMessage::default_message_from_id(id as u32) {
                *len = m.ser(MavlinkVersion::V1, &mut payload) as u16;
            }
        }
        out
    });
    usize::from(lengths[usize::from(msg_id)])
}

impl MavCodec {
    /// A codec sending as `me`; with `signing_key`, outgoing frames are signed (link id 0) and
    /// incoming MAVLink 1, unsigned, badly signed and replayed frames are refused.
    pub fn new(me: Endpoint, signing_key: Option<[u8; 32]>) -> Self {
        let signing =
            signing_key.map(|key| Signing { key, link_id: 0, last_tx: 0, newest: 0, streams: HashMap::new() });
        MavCodec { me, seq: 0, signing, pending: Vec::new(), rx_seq: HashMap::new(), stats: CodecStats::default() }
    }

    /// Sets the signing link id (one per physical link; no effect without a key).
    pub fn with_link_id(mut self, link_id: u8) -> Self {
        if let Some(s) = self.signing.as_mut() {
            s.link_id = link_id;
        }
        self
    }

    /// Who we send as.
    pub fn endpoint(&self) -> Endpoint {
        self.me
    }

    /// True when a signing key is configured.
    pub fn is_signing(&self) -> bool {
        self.signing.is_some()
    }

    /// Counters so far.
    pub fn stats(&self) -> CodecStats {
        self.stats
    }

    /// Bytes of a partial frame kept for the next [`decode`](Self::decode) call.
    pub fn pending_len(&self) -> usize {
        self.pending.len()
    }

    /// One MAVLink 2 frame carrying `msg`, signed when a key is set. `t_ns_unix` (Unix time, ns)
    /// gives the signing timestamp; timestamps are forced strictly increasing.
    pub fn encode(&mut self, msg: &MavMessage, t_ns_unix: u64) -> Result<Vec<u8>, MavError> {
        let header =
            MavHeader { system_id: u32::from(self.me.sysid), component_id: self.me.compid, sequence: self.seq };
        let mut raw = MAVLinkV2MessageRaw::new();
        match self.signing.as_mut() {
            None => raw.serialize_message(header, msg),
            Some(s) => {
                let ts = signing_timestamp(t_ns_unix).max(s.last_tx.saturating_add(1));
                if ts > TIMESTAMP_MAX {
                    return Err(MavError::TimestampOverflow);
                }
                raw.serialize_message_for_signing(header, msg);
                *raw.signature_link_id_mut() = s.link_id;
                raw.signature_timestamp_bytes_mut().copy_from_slice(&ts.to_le_bytes()[..6]);
                let mut sig = [0u8; 6];
                raw.calculate_signature(&s.key, &mut sig);
                raw.signature_value_mut().copy_from_slice(&sig);
                s.last_tx = ts;
            }
        }
        self.seq = self.seq.wrapping_add(1);
        self.stats.tx_frames += 1;
        Ok(raw.raw_bytes().to_vec())
    }

    /// Decode a chunk of a byte stream (serial) or a datagram. A partial frame at the end is
    /// kept for the next call; bytes before a start-of-frame marker are skipped; a bad CRC skips
    /// the marker and resyncs. Returns one entry per frame found, accepted or refused.
    pub fn decode(&mut self, bytes: &[u8]) -> Vec<Result<(MavHeader, MavMessage), MavError>> {
        let mut buf = std::mem::take(&mut self.pending);
        buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        let used = self.scan(&buf, false, &mut out);
        self.pending = buf.split_off(used.min(buf.len()));
        out
    }

    /// Decode one datagram as complete: nothing is kept, and a frame cut short is reported as
    /// [`MavError::Truncated`] (then scanning resumes after its marker). Independent of the
    /// stream state kept by [`decode`](Self::decode) (sequence and replay state are shared).
    pub fn decode_datagram(&mut self, datagram: &[u8]) -> Vec<Result<(MavHeader, MavMessage), MavError>> {
        let mut out = Vec::new();
        self.scan(datagram, true, &mut out);
        out
    }

    /// Scan `buf`, pushing results; returns how many bytes were consumed. Every step moves
    /// forward and no byte is run through the CRC twice: linear in `buf`.
    fn scan(&mut self, buf: &[u8], complete: bool, out: &mut Vec<Result<(MavHeader, MavMessage), MavError>>) -> usize {
        let mut i = 0;
        let mut truncated = false;
        while i < buf.len() {
            let Some(p) = buf[i..].iter().position(|&b| b == MAV_STX_V2 || b == MAV_STX) else {
                self.stats.garbage_bytes += (buf.len() - i) as u64;
                return buf.len();
            };
            self.stats.garbage_bytes += p as u64;
            i += p;
            match self.scan_one(&buf[i..]) {
                Scan::NeedMore if complete => {
                    // One error per datagram, however many false starts it holds.
                    if !std::mem::replace(&mut truncated, true) {
                        self.push(out, Err(MavError::Truncated));
                    }
                    self.stats.garbage_bytes += 1;
                    i += 1;
                }
                Scan::NeedMore => return i,
                Scan::Frame(len, r) => {
                    self.push(out, r);
                    i += len;
                }
                Scan::NotAFrame => {
                    self.stats.garbage_bytes += 1;
                    i += 1;
                }
                Scan::BadCrc(len, e) => {
                    self.push(out, Err(e));
                    self.stats.garbage_bytes += len as u64;
                    i += len;
                }
            }
        }
        i
    }

    fn push(
        &mut self,
        out: &mut Vec<Result<(MavHeader, MavMessage), MavError>>,
        r: Result<(MavHeader, MavMessage), MavError>,
    ) {
        match &r {
            Ok((h, _)) => {
                self.stats.rx_frames += 1;
                let key = (h.system_id, h.component_id);
                let tracked = self.rx_seq.len() < MAX_TRACKED_SENDERS || self.rx_seq.contains_key(&key);
                if tracked && let Some(prev) = self.rx_seq.insert(key, h.sequence) {
                    self.stats.rx_lost += u64::from(h.sequence.wrapping_sub(prev).wrapping_sub(1));
                }
            }
            Err(_) => self.stats.rx_errors += 1,
        }
        out.push(r);
    }

    /// Look at `b`, which starts with a marker.
    fn scan_one(&mut self, b: &[u8]) -> Scan {
        match b.first() {
            Some(&MAV_STX_V2) => self.scan_v2(b),
            Some(&MAV_STX) => self.scan_v1(b),
            _ => Scan::NotAFrame,
        }
    }

    /// CRC-16/MCRF4XX of `body` (header after the marker, and payload) plus the message's
    /// CRC_EXTRA, against the little-endian `crc` bytes.
    fn crc_ok(&mut self, body: &[u8], crc: &[u8], msg_id: u32) -> bool {
        self.stats.crc_bytes += body.len() as u64;
        let want = calculate_crc(body, MavMessage::extra_crc(msg_id));
        crc == want.to_le_bytes()
    }

    fn scan_v1(&mut self, b: &[u8]) -> Scan {
        let (Some(&len), Some(&id)) = (b.get(1), b.get(5)) else { return Scan::NeedMore };
        let msg_id = u32::from(id);
        let known_len = v1_payload_len(id);
        // A MAVLink 1 payload always has its message's length: another length is no frame.
        if known_len != 0 && known_len != usize::from(len) {
            return Scan::NotAFrame;
        }
        let total = V1_HEADER + usize::from(len) + CRC_LEN;
        let Some(frame) = b.get(..total) else { return Scan::NeedMore };
        if known_len == 0 {
            return Scan::Frame(total, Err(MavError::UnknownMessage(msg_id)));
        }
        let body_end = V1_HEADER + usize::from(len);
        if !self.crc_ok(&frame[1..body_end], &frame[body_end..total], msg_id) {
            return Scan::BadCrc(total, MavError::BadCrc { msg_id });
        }
        if self.signing.is_some() {
            return Scan::Frame(total, Err(MavError::Mavlink1Refused));
        }
        let header = MavHeader { system_id: u32::from(frame[3]), component_id: frame[4], sequence: frame[2] };
        Scan::Frame(total, parse(MavlinkVersion::V1, msg_id, &frame[V1_HEADER..body_end]).map(|m| (header, m)))
    }

    fn scan_v2(&mut self, b: &[u8]) -> Scan {
        let (Some(&len), Some(&incompat)) = (b.get(1), b.get(2)) else { return Scan::NeedMore };
        let signed = incompat & IFLAG_SIGNED != 0;
        let body_end = V2_HEADER + usize::from(len);
        let total = body_end + CRC_LEN + if signed { SIGNATURE_LEN } else { 0 };
        let Some(frame) = b.get(..total) else { return Scan::NeedMore };
        let msg_id = u32::from_le_bytes([frame[7], frame[8], frame[9], 0]);
        if MavMessage::default_message_from_id(msg_id).is_none() {
            return Scan::Frame(total, Err(MavError::UnknownMessage(msg_id)));
        }
        if !self.crc_ok(&frame[1..body_end], &frame[body_end..body_end + CRC_LEN], msg_id) {
            return Scan::BadCrc(total, MavError::BadCrc { msg_id });
        }
        if incompat & !IFLAG_SIGNED != 0 {
            return Scan::Frame(total, Err(MavError::UnsupportedIncompatFlags(incompat)));
        }
        let header = MavHeader { system_id: u32::from(frame[5]), component_id: frame[6], sequence: frame[4] };
        if let Some(s) = self.signing.as_mut() {
            if !signed {
                return Scan::Frame(total, Err(MavError::Unsigned));
            }
            if let Err(e) = s.verify(frame, &header) {
                return Scan::Frame(total, Err(e));
            }
        }
        Scan::Frame(total, parse(MavlinkVersion::V2, msg_id, &frame[V2_HEADER..body_end]).map(|m| (header, m)))
    }
}

impl Signing {
    /// Check the signature of a whole signed MAVLink 2 `frame`, then its timestamp against the
    /// replay window; on success, record the timestamp.
    fn verify(&mut self, frame: &[u8], header: &MavHeader) -> Result<(), MavError> {
        if frame.len() > MAX_FRAME_SIZE || frame.len() < SIGNATURE_LEN {
            return Err(MavError::Truncated);
        }
        let mut bytes = [0u8; MAX_FRAME_SIZE];
        bytes[..frame.len()].copy_from_slice(frame);
        let raw = MAVLinkV2MessageRaw::from_bytes_unparsed(bytes);
        let mut sig = [0u8; 6];
        raw.calculate_signature(&self.key, &mut sig);
        if sig != raw.signature_value() {
            return Err(MavError::BadSignature);
        }
        let ts = raw.signature_timestamp();
        let known = self.newest.max(self.last_tx);
        if known > 0 && ts > known.saturating_add(FUTURE_WINDOW) {
            return Err(MavError::FutureTimestamp { timestamp: ts, newest: known });
        }
        let key = (header.system_id, header.component_id, raw.signature_link_id());
        match self.streams.get(&key) {
            Some(&last) if ts <= last => return Err(MavError::Replay { timestamp: ts, newest: last }),
            None if ts.saturating_add(NEW_STREAM_WINDOW) < self.newest => {
                return Err(MavError::Replay { timestamp: ts, newest: self.newest });
            }
            None if self.streams.len() >= MAX_SIGNED_STREAMS => return Err(MavError::TooManyStreams),
            _ => {}
        }
        self.streams.insert(key, ts);
        self.newest = self.newest.max(ts);
        Ok(())
    }
}

fn parse(version: MavlinkVersion, msg_id: u32, payload: &[u8]) -> Result<MavMessage, MavError> {
    MavMessage::parse(version, msg_id, payload).map_err(|e| match e {
        mavlink::error::ParserError::UnknownMessage { id } => MavError::UnknownMessage(id),
        other => MavError::Malformed { msg_id, reason: other.to_string() },
    })
}
