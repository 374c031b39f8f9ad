//! Message framing (`marshall_message` and `getOneTCPMessage` in vrpn_Connection.C).

use super::{ALIGN, DecodeError, EncodeError};

/// Bytes of a message header: five `i32` and the sequence number (already 8-aligned).
pub const HEADER_LEN: usize = 24;

/// Longest message the decoder accepts (VRPN's TCP buffers are 64000 bytes).
pub const MAX_MESSAGE_LEN: usize = 64_000;

/// The header of a VRPN message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Header {
    /// Sender's time, seconds (`timeval.tv_sec`).
    pub sec: u32,
    /// Sender's time, microseconds (`timeval.tv_usec`).
    pub usec: u32,
    /// Sender id (for a description: the id being described).
    pub sender: i32,
    /// Message type id (negative: system messages).
    pub msg_type: i32,
    /// Sequence number (informational; VRPN never reads it).
    pub sequence: u32,
}

/// A whole message: header and unpadded payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Message {
    /// Header.
    pub header: Header,
    /// Payload, without its alignment padding.
    pub payload: Vec<u8>,
}

fn padded(len: usize) -> usize {
    len.div_ceil(ALIGN) * ALIGN
}

/// Append a message (header, payload, zero padding) to `out`.
pub fn encode_message(header: &Header, payload: &[u8], out: &mut Vec<u8>) -> Result<(), EncodeError> {
    let len = HEADER_LEN + payload.len();
    if len > MAX_MESSAGE_LEN {
        return Err(EncodeError::TooLong(payload.len()));
    }
    for word in [len as u32, header.sec, header.usec, header.sender as u32, header.msg_type as u32, header.sequence] {
        out.extend_from_slice(&word.to_be_bytes());
    }
    out.extend_from_slice(payload);
    out.resize(out.len() + padded(payload.len()) - payload.len(), 0);
    Ok(())
}

/// A framed message found in a buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawMessage<'a> {
    /// Header.
    pub header: Header,
    /// Payload, without padding.
    pub payload: &'a [u8],
    /// Bytes of the whole message (header and padding included).
    pub len: usize,
}

/// The next message in `buf`: `Ok(None)` while it is incomplete. An error means the framing is
/// lost.
pub fn split_message(buf: &[u8]) -> Result<Option<RawMessage<'_>>, DecodeError> {
    let Some(head) = buf.get(..HEADER_LEN) else { return Ok(None) };
    let word = |i: usize| u32::from_be_bytes([head[4 * i], head[4 * i + 1], head[4 * i + 2], head[4 * i + 3]]);
    let len = word(0);
    if !(HEADER_LEN..=MAX_MESSAGE_LEN).contains(&(len as usize)) {
        return Err(DecodeError::BadLength(len));
    }
    let header =
        Header { sec: word(1), usec: word(2), sender: word(3) as i32, msg_type: word(4) as i32, sequence: word(5) };
    let payload_len = len as usize - HEADER_LEN;
    let total = HEADER_LEN + padded(payload_len);
    if buf.len() < total {
        return Ok(None);
    }
    Ok(Some(RawMessage { header, payload: &buf[HEADER_LEN..HEADER_LEN + payload_len], len: total }))
}

/// Decode the next message in `buf`: `Ok(None)` while it is incomplete.
pub fn decode_message(buf: &[u8]) -> Result<Option<(Message, usize)>, DecodeError> {
    Ok(split_message(buf)?.map(|m| (Message { header: m.header, payload: m.payload.to_vec() }, m.len)))
}

impl Message {
    /// This message's bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, EncodeError> {
        let mut out = Vec::with_capacity(HEADER_LEN + padded(self.payload.len()));
        encode_message(&self.header, &self.payload, &mut out)?;
        Ok(out)
    }
}
