//! QTM RT packet framing: `u32 size` (header included), `u32 type`, body; little-endian.

use super::{DataPacket, DecodeError, EncodeError, HEADER_LEN, MAX_PACKET_LEN, wire::Reader};

/// Packet types of QTM RT (`QRTPacketType` in qtm_rt, `EPacketType` in the C++ SDK).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PacketType {
    /// An error string from QTM.
    Error = 0,
    /// A command (client to QTM) or a command response (QTM to client).
    Command = 1,
    /// An XML document (parameters).
    Xml = 2,
    /// Measured data.
    Data = 3,
    /// QTM has no data to stream (not measuring).
    NoMoreData = 4,
    /// A C3D file.
    C3dFile = 5,
    /// An event (one byte).
    Event = 6,
    /// A discovery packet (UDP).
    Discover = 7,
    /// A QTM file.
    QtmFile = 8,
}

/// One QTM RT packet.
#[derive(Debug, Clone, PartialEq)]
pub enum Packet {
    /// An error message (type 0).
    Error(String),
    /// A command or command response (type 1).
    Command(String),
    /// An XML document (type 2).
    Xml(String),
    /// Measured data (type 3).
    Data(DataPacket),
    /// Nothing to stream (type 4); any body is ignored.
    NoMoreData,
    /// An event (type 6), e.g. 1 connected, 3 capture started, 12 QTM shutting down.
    Event(u8),
    /// Any other type (files, discovery, unknown), body kept as is.
    Other {
        /// Packet type.
        kind: u32,
        /// Body (after the header).
        body: Vec<u8>,
    },
}

/// Types with their own [`Packet`] variant.
const TYPED: [u32; 6] = [0, 1, 2, 3, 4, 6];

/// A framed packet found in a buffer, not decoded yet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawPacket<'a> {
    /// Packet type.
    pub kind: u32,
    /// Body (after the header).
    pub body: &'a [u8],
    /// Bytes of the whole packet (header included).
    pub len: usize,
}

/// The next packet in `buf`: `Ok(None)` while it is incomplete. An error means the framing
/// itself is lost (the size field is out of range).
pub fn split_packet(buf: &[u8]) -> Result<Option<RawPacket<'_>>, DecodeError> {
    let mut r = Reader::new(buf, "packet header");
    let (Ok(size), Ok(kind)) = (r.u32(), r.u32()) else { return Ok(None) };
    let len = size as usize;
    if !(HEADER_LEN..=MAX_PACKET_LEN).contains(&len) {
        return Err(DecodeError::BadSize(size));
    }
    Ok(buf.get(HEADER_LEN..len).map(|body| RawPacket { kind, body, len }))
}

/// Decode the next packet in `buf`: `Ok(None)` while it is incomplete, else the packet and the
/// bytes it used.
pub fn decode_packet(buf: &[u8]) -> Result<Option<(Packet, usize)>, DecodeError> {
    match split_packet(buf)? {
        None => Ok(None),
        Some(raw) => Ok(Some((Packet::decode(raw.kind, raw.body)?, raw.len))),
    }
}

/// Append `packet`, framed, to `out`.
pub fn encode_packet(packet: &Packet, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    let start = out.len();
    out.extend_from_slice(&[0; HEADER_LEN]);
    let kind = match packet {
        Packet::Error(s) => put_string(s, out).map(|()| PacketType::Error as u32),
        Packet::Command(s) => put_string(s, out).map(|()| PacketType::Command as u32),
        Packet::Xml(s) => put_string(s, out).map(|()| PacketType::Xml as u32),
        Packet::Data(d) => d.encode(out).map(|()| PacketType::Data as u32),
        Packet::NoMoreData => Ok(PacketType::NoMoreData as u32),
        Packet::Event(e) => {
            out.push(*e);
            Ok(PacketType::Event as u32)
        }
        Packet::Other { kind, .. } if TYPED.contains(kind) => Err(EncodeError::ReservedType(*kind)),
        Packet::Other { kind, body } => {
            out.extend_from_slice(body);
            Ok(*kind)
        }
    };
    let result = kind.and_then(|kind| {
        let len = out.len() - start;
        let size = u32::try_from(len).ok().filter(|_| len <= MAX_PACKET_LEN).ok_or(EncodeError::TooLarge(len))?;
        out[start..start + 4].copy_from_slice(&size.to_le_bytes());
        out[start + 4..start + 8].copy_from_slice(&kind.to_le_bytes());
        Ok(())
    });
    if result.is_err() {
        out.truncate(start);
    }
    result
}

impl Packet {
    /// Decode a packet from its type and body (the bytes after the header).
    pub fn decode(kind: u32, body: &[u8]) -> Result<Self, DecodeError> {
        Ok(match kind {
            0 => Self::Error(get_string(body)?),
            1 => Self::Command(get_string(body)?),
            2 => Self::Xml(get_string(body)?),
            3 => Self::Data(DataPacket::decode(body)?),
            4 => Self::NoMoreData,
            6 => match body {
                [e] => Self::Event(*e),
                _ => return Err(DecodeError::BadEvent(body.len())),
            },
            _ => Self::Other { kind, body: body.to_vec() },
        })
    }

    /// This packet, framed.
    pub fn to_bytes(&self) -> Result<Vec<u8>, EncodeError> {
        let mut out = Vec::new();
        encode_packet(self, &mut out)?;
        Ok(out)
    }
}

fn put_string(s: &str, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    if s.as_bytes().contains(&0) {
        return Err(EncodeError::Nul);
    }
    out.extend_from_slice(s.as_bytes());
    out.push(0);
    Ok(())
}

/// A string body: UTF-8, one optional trailing NUL (QTM always sends it), no other NUL.
fn get_string(body: &[u8]) -> Result<String, DecodeError> {
    let text = body.strip_suffix(&[0]).unwrap_or(body);
    if text.contains(&0) {
        return Err(DecodeError::InteriorNul);
    }
    String::from_utf8(text.to_vec()).map_err(|_| DecodeError::NotUtf8)
}
