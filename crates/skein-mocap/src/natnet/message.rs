//! Messages: `u16` id, `u16` payload length, payload (little-endian throughout).

use super::wire::{Reader, Writer};
use super::{Connect, DecodeError, EncodeError, FrameOfData, ModelDef, ServerInfo, Version};

/// Connect request, client to server.
pub const ID_CONNECT: u16 = 0;
/// Server info, the answer to a connect request.
pub const ID_SERVER_INFO: u16 = 1;
/// Command request (a string such as `"Bitstream"` or `"TimelinePlay"`).
pub const ID_REQUEST: u16 = 2;
/// Command response.
pub const ID_RESPONSE: u16 = 3;
/// Model definition request.
pub const ID_REQUEST_MODEL_DEF: u16 = 4;
/// Model definition.
pub const ID_MODEL_DEF: u16 = 5;
/// Request for one frame of data.
pub const ID_REQUEST_FRAME_OF_DATA: u16 = 6;
/// Frame of mocap data.
pub const ID_FRAME_OF_DATA: u16 = 7;
/// Message string from the server.
pub const ID_MESSAGE_STRING: u16 = 8;
/// Client disconnects.
pub const ID_DISCONNECT: u16 = 9;
/// Keep-alive, client to server (unicast clients send it periodically).
pub const ID_KEEP_ALIVE: u16 = 10;
/// The server did not recognise a request.
pub const ID_UNRECOGNIZED_REQUEST: u16 = 100;

/// Bytes of the message header.
pub const HEADER_LEN: usize = 4;
/// Largest payload the `u16` length field allows.
pub const MAX_PAYLOAD: usize = u16::MAX as usize;

/// Answer to a command request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Response {
    /// A 4-byte payload: an `i32` result code (0: success).
    Code(i32),
    /// Any other payload: a NUL-terminated string (e.g. `"Bitstream,4.1"`).
    Text(String),
}

/// One NatNet message.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// Connect request (0).
    Connect(Connect),
    /// Server info (1).
    ServerInfo(ServerInfo),
    /// Command request (2).
    Request(String),
    /// Command response (3).
    Response(Response),
    /// Model definition request (4); any payload is ignored (clients send none or a NUL).
    RequestModelDef,
    /// Model definition (5).
    ModelDef(ModelDef),
    /// Request for one frame (6); any payload is ignored.
    RequestFrameOfData,
    /// Frame of mocap data (7).
    FrameOfData(FrameOfData),
    /// Message string (8).
    MessageString(String),
    /// Disconnect (9); any payload is ignored.
    Disconnect,
    /// Keep-alive (10); any payload is ignored.
    KeepAlive,
    /// Unrecognised request (100); any payload is ignored.
    UnrecognizedRequest,
    /// Any other id, payload kept as it is.
    Other {
        /// Message id.
        id: u16,
        /// Payload.
        payload: Vec<u8>,
    },
}

impl Message {
    /// The message id.
    pub fn id(&self) -> u16 {
        match self {
            Self::Connect(_) => ID_CONNECT,
            Self::ServerInfo(_) => ID_SERVER_INFO,
            Self::Request(_) => ID_REQUEST,
            Self::Response(_) => ID_RESPONSE,
            Self::RequestModelDef => ID_REQUEST_MODEL_DEF,
            Self::ModelDef(_) => ID_MODEL_DEF,
            Self::RequestFrameOfData => ID_REQUEST_FRAME_OF_DATA,
            Self::FrameOfData(_) => ID_FRAME_OF_DATA,
            Self::MessageString(_) => ID_MESSAGE_STRING,
            Self::Disconnect => ID_DISCONNECT,
            Self::KeepAlive => ID_KEEP_ALIVE,
            Self::UnrecognizedRequest => ID_UNRECOGNIZED_REQUEST,
            Self::Other { id, .. } => *id,
        }
    }
}

/// The id of a datagram's message, if it has a header.
pub fn peek_id(datagram: &[u8]) -> Option<u16> {
    datagram.get(..2).map(|b| u16::from_le_bytes([b[0], b[1]]))
}

/// Decodes one datagram. Model definitions and frames are laid out for version `v`; the
/// other messages do not depend on it. Bytes after the payload the header announces are
/// ignored (SDK clients append a NUL to empty requests).
pub fn decode(datagram: &[u8], v: Version) -> Result<Message, DecodeError> {
    let mut r = Reader::new(datagram);
    let id = r.u16()?;
    let len = usize::from(r.u16()?);
    let payload = r.bytes(len)?;
    let versioned = |v: Version| if v.is_supported() { Ok(v) } else { Err(DecodeError::UnsupportedVersion(v)) };
    Ok(match id {
        ID_CONNECT => Message::Connect(Connect::decode(payload)?),
        ID_SERVER_INFO => Message::ServerInfo(ServerInfo::decode(payload)?),
        ID_REQUEST => Message::Request(Reader::new(payload).cstr()?),
        ID_RESPONSE if len == 4 => Message::Response(Response::Code(Reader::new(payload).i32()?)),
        ID_RESPONSE => Message::Response(Response::Text(Reader::new(payload).cstr()?)),
        ID_REQUEST_MODEL_DEF => Message::RequestModelDef,
        ID_MODEL_DEF => Message::ModelDef(ModelDef::decode(payload, versioned(v)?)?),
        ID_REQUEST_FRAME_OF_DATA => Message::RequestFrameOfData,
        ID_FRAME_OF_DATA => Message::FrameOfData(FrameOfData::decode(payload, versioned(v)?)?),
        ID_MESSAGE_STRING => Message::MessageString(Reader::new(payload).cstr()?),
        ID_DISCONNECT => Message::Disconnect,
        ID_KEEP_ALIVE => Message::KeepAlive,
        ID_UNRECOGNIZED_REQUEST => Message::UnrecognizedRequest,
        id => Message::Other { id, payload: payload.to_vec() },
    })
}

/// Encodes one message (header and payload) for version `v`.
pub fn encode(msg: &Message, v: Version) -> Result<Vec<u8>, EncodeError> {
    let versioned = |v: Version| if v.is_supported() { Ok(v) } else { Err(EncodeError::UnsupportedVersion(v)) };
    let mut w = Writer::default();
    match msg {
        Message::Connect(c) => c.encode(&mut w)?,
        Message::ServerInfo(s) => s.encode(&mut w)?,
        Message::Request(s) => w.cstr("request", s)?,
        Message::Response(Response::Code(c)) => w.i32(*c),
        Message::Response(Response::Text(s)) => {
            w.cstr("response", s)?;
            if s.len() == 3 {
                w.u8(0); // 4 bytes would read as a result code
            }
        }
        Message::ModelDef(m) => m.encode(&mut w, versioned(v)?)?,
        Message::FrameOfData(f) => f.encode(&mut w, versioned(v)?)?,
        Message::MessageString(s) => w.cstr("message string", s)?,
        Message::Other { payload, .. } => w.bytes(payload),
        Message::RequestModelDef
        | Message::RequestFrameOfData
        | Message::Disconnect
        | Message::KeepAlive
        | Message::UnrecognizedRequest => {}
    }
    let payload = w.into_bytes();
    let len = u16::try_from(payload.len()).map_err(|_| EncodeError::TooLong(payload.len()))?;
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&msg.id().to_le_bytes());
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}
