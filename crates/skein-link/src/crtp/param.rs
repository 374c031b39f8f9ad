//! The parameter subsystem, port 2 (`param_task.c`, `param_logic.c` in the firmware; cflib
//! 0.1.34 `param.py`), with v2 (16-bit) ids as cflib uses from protocol 4 on.
//!
//! - Channel 0: the table of contents ([`super::toc`]).
//! - Channel 1, read: `[u16 id]`, answered `[u16 id][0][value]`, or `[u16 id][ENOENT]` for an
//!   unknown id.
//! - Channel 2, write: `[u16 id][value]`; the firmware sets the value and sends the packet
//!   back as it came (an unknown id is answered `[u16 id][2]`, `PARAM_NOT_FOUND`; a read-only
//!   parameter is not answered at all).
//! - Channel 3, misc, byte 0 = command: 1 value updated `[1][u16 id][value]` (the firmware
//!   changed a parameter itself); 7 get extended type (protocol 11 on) `[7][u16 id]`,
//!   answered `[7][u16 id][0][extended type]` (1 = persistent) or `[7][u16 id][ENOENT]`.
//!
//! Values are little-endian in the parameter's type, 1, 2, 4 or 8 bytes; packets carry their
//! bytes (see [`super::Value`] for typed ones), since only the table knows the type.

use super::{
    CrtpError, MAX_PACKET, PORT_PARAM, TocItem, header,
    logging::split_port,
    toc::{self, TocKind},
};

/// Read channel.
const READ_CHANNEL: u8 = 1;
/// Write channel.
const WRITE_CHANNEL: u8 = 2;
/// Misc channel.
const MISC_CHANNEL: u8 = 3;
/// Misc command: a value changed on board.
const MISC_VALUE_UPDATED: u8 = 1;
/// Misc command: extended type (v2 answer format).
const MISC_GET_EXTENDED_TYPE_V2: u8 = 7;

/// `ENOENT`: no such parameter.
pub const PARAM_ENOENT: u8 = 2;
/// The extended type of a persistent parameter.
pub const PARAM_EXTENDED_PERSISTENT: u8 = 1;

/// What the station sends to the parameter subsystem.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ParamRequest {
    /// `GET_INFO_V2`: the table's size and CRC.
    TocInfo,
    /// `GET_ITEM_V2`: one item.
    TocItem {
        /// Its id.
        id: u16,
    },
    /// Read a value.
    Read {
        /// The parameter.
        id: u16,
    },
    /// Write a value.
    Write {
        /// The parameter.
        id: u16,
        /// Its bytes in the parameter's type (1, 2, 4 or 8).
        value: Vec<u8>,
    },
    /// Ask for the extended type (whether it is persistent).
    GetExtendedType {
        /// The parameter.
        id: u16,
    },
}

/// What the parameter subsystem sends to the station.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ParamResponse {
    /// Answer to [`ParamRequest::TocInfo`].
    TocInfo {
        /// Parameters in the table.
        count: u16,
        /// The table's CRC.
        crc: u32,
    },
    /// Answer to [`ParamRequest::TocItem`].
    TocItem(TocItem),
    /// Answer to [`ParamRequest::TocItem`] for an id past the end.
    NoSuchItem,
    /// Answer to [`ParamRequest::Read`]: the value's bytes, or the firmware's errno.
    Read {
        /// The parameter.
        id: u16,
        /// Its bytes, or why not.
        value: Result<Vec<u8>, u8>,
    },
    /// Answer to [`ParamRequest::Write`]: the request sent back. For an unknown id the
    /// firmware sends `[id][2]`, which reads as a 1-byte value 2: only the table can tell.
    Write {
        /// The parameter.
        id: u16,
        /// The bytes written.
        value: Vec<u8>,
    },
    /// The firmware changed a parameter itself.
    ValueUpdated {
        /// The parameter.
        id: u16,
        /// Its new bytes.
        value: Vec<u8>,
    },
    /// Answer to [`ParamRequest::GetExtendedType`].
    ExtendedType {
        /// The parameter.
        id: u16,
        /// Its extended type ([`PARAM_EXTENDED_PERSISTENT`]), or the errno.
        value: Result<u8, u8>,
    },
}

/// Encode a request as one packet.
///
/// # Errors
/// [`CrtpError::BadLength`] for a value that is not 1, 2, 4 or 8 bytes.
pub fn encode_param_request(req: &ParamRequest) -> Result<Vec<u8>, CrtpError> {
    let (channel, payload) = match req {
        ParamRequest::TocInfo => (toc::TOC_CHANNEL, toc::encode_request(None)),
        ParamRequest::TocItem { id } => (toc::TOC_CHANNEL, toc::encode_request(Some(*id))),
        ParamRequest::Read { id } => (READ_CHANNEL, id.to_le_bytes().to_vec()),
        ParamRequest::Write { id, value } => (WRITE_CHANNEL, [&id.to_le_bytes()[..], check_value(value)?].concat()),
        ParamRequest::GetExtendedType { id } => (MISC_CHANNEL, misc(MISC_GET_EXTENDED_TYPE_V2, *id, &[])),
    };
    Ok(packet(channel, &payload))
}

/// Decode a request (what a simulated Crazyflie receives). Total.
///
/// # Errors
/// [`CrtpError`]: not port 2, unknown channel or command, wrong length.
pub fn decode_param_request(packet: &[u8]) -> Result<ParamRequest, CrtpError> {
    let (channel, payload) = split_port(PORT_PARAM, packet)?;
    match (channel, payload) {
        (toc::TOC_CHANNEL, _) => Ok(match toc::decode_request(PORT_PARAM, payload)? {
            None => ParamRequest::TocInfo,
            Some(id) => ParamRequest::TocItem { id },
        }),
        (READ_CHANNEL, [lo, hi]) => Ok(ParamRequest::Read { id: u16::from_le_bytes([*lo, *hi]) }),
        (READ_CHANNEL, _) => Err(CrtpError::BadLength { expected: 2, got: payload.len() }),
        (WRITE_CHANNEL, [lo, hi, value @ ..]) => {
            Ok(ParamRequest::Write { id: u16::from_le_bytes([*lo, *hi]), value: check_value(value)?.to_vec() })
        }
        (WRITE_CHANNEL, _) => Err(CrtpError::BadLength { expected: 3, got: payload.len() }),
        (MISC_CHANNEL, [MISC_GET_EXTENDED_TYPE_V2, lo, hi]) => {
            Ok(ParamRequest::GetExtendedType { id: u16::from_le_bytes([*lo, *hi]) })
        }
        (MISC_CHANNEL, [MISC_GET_EXTENDED_TYPE_V2, ..]) => {
            Err(CrtpError::BadLength { expected: 3, got: payload.len() })
        }
        (MISC_CHANNEL, [kind, ..]) => Err(CrtpError::UnknownType { port: PORT_PARAM, channel, kind: *kind }),
        (MISC_CHANNEL, []) => Err(CrtpError::BadLength { expected: 1, got: 0 }),
        _ => Err(CrtpError::UnknownChannel { port: PORT_PARAM, channel }),
    }
}

/// Encode a response as one packet (what a simulated Crazyflie sends).
///
/// # Errors
/// A TOC item that does not fit; a value that is not 1, 2, 4 or 8 bytes.
pub fn encode_param_response(resp: &ParamResponse) -> Result<Vec<u8>, CrtpError> {
    let id_and = |id: &u16, rest: &[u8]| [&id.to_le_bytes()[..], rest].concat();
    let (channel, payload) = match resp {
        ParamResponse::TocInfo { count, crc } => (toc::TOC_CHANNEL, toc::encode_info(*count, *crc)),
        ParamResponse::TocItem(item) => (toc::TOC_CHANNEL, toc::encode_item(TocKind::Param, item)?),
        ParamResponse::NoSuchItem => (toc::TOC_CHANNEL, vec![toc::CMD_GET_ITEM_V2]),
        ParamResponse::Read { id, value: Ok(v) } => (READ_CHANNEL, id_and(id, &[&[0u8][..], check_value(v)?].concat())),
        ParamResponse::Read { id, value: Err(errno) } => (READ_CHANNEL, id_and(id, &[nonzero(*errno)?])),
        ParamResponse::Write { id, value } => (WRITE_CHANNEL, id_and(id, check_value(value)?)),
        ParamResponse::ValueUpdated { id, value } => (MISC_CHANNEL, misc(MISC_VALUE_UPDATED, *id, check_value(value)?)),
        ParamResponse::ExtendedType { id, value: Ok(t) } => {
            (MISC_CHANNEL, misc(MISC_GET_EXTENDED_TYPE_V2, *id, &[0, *t]))
        }
        ParamResponse::ExtendedType { id, value: Err(errno) } => {
            (MISC_CHANNEL, misc(MISC_GET_EXTENDED_TYPE_V2, *id, &[nonzero(*errno)?]))
        }
    };
    Ok(packet(channel, &payload))
}

/// Decode a response (what the station receives). Total.
///
/// # Errors
/// [`CrtpError`]: not port 2, unknown channel or command, wrong length, a TOC item with a
/// bad type or names.
pub fn decode_param_response(packet: &[u8]) -> Result<ParamResponse, CrtpError> {
    let (channel, payload) = split_port(PORT_PARAM, packet)?;
    let id_of = |lo: u8, hi: u8| u16::from_le_bytes([lo, hi]);
    match (channel, payload) {
        (toc::TOC_CHANNEL, [toc::CMD_GET_INFO_V2, rest @ ..]) => match (rest.len(), toc::decode_info(rest)) {
            (6, Some((count, crc))) => Ok(ParamResponse::TocInfo { count, crc }),
            _ => Err(CrtpError::BadLength { expected: 7, got: payload.len() }),
        },
        (toc::TOC_CHANNEL, [toc::CMD_GET_ITEM_V2]) => Ok(ParamResponse::NoSuchItem),
        (toc::TOC_CHANNEL, [toc::CMD_GET_ITEM_V2, rest @ ..]) => {
            toc::decode_item(TocKind::Param, rest).map(ParamResponse::TocItem)
        }
        (toc::TOC_CHANNEL, [kind, ..]) => Err(CrtpError::UnknownType { port: PORT_PARAM, channel, kind: *kind }),
        (READ_CHANNEL, [lo, hi, 0, value @ ..]) => {
            Ok(ParamResponse::Read { id: id_of(*lo, *hi), value: Ok(check_value(value)?.to_vec()) })
        }
        (READ_CHANNEL, [lo, hi, errno]) => Ok(ParamResponse::Read { id: id_of(*lo, *hi), value: Err(*errno) }),
        (WRITE_CHANNEL, [lo, hi, value @ ..]) => {
            Ok(ParamResponse::Write { id: id_of(*lo, *hi), value: check_value(value)?.to_vec() })
        }
        (MISC_CHANNEL, [MISC_VALUE_UPDATED, lo, hi, value @ ..]) => {
            Ok(ParamResponse::ValueUpdated { id: id_of(*lo, *hi), value: check_value(value)?.to_vec() })
        }
        (MISC_CHANNEL, [MISC_GET_EXTENDED_TYPE_V2, lo, hi, 0, t]) => {
            Ok(ParamResponse::ExtendedType { id: id_of(*lo, *hi), value: Ok(*t) })
        }
        (MISC_CHANNEL, [MISC_GET_EXTENDED_TYPE_V2, lo, hi, errno]) if *errno != 0 => {
            Ok(ParamResponse::ExtendedType { id: id_of(*lo, *hi), value: Err(*errno) })
        }
        (MISC_CHANNEL, [kind, ..]) if ![MISC_VALUE_UPDATED, MISC_GET_EXTENDED_TYPE_V2].contains(kind) => {
            Err(CrtpError::UnknownType { port: PORT_PARAM, channel, kind: *kind })
        }
        (toc::TOC_CHANNEL | READ_CHANNEL | WRITE_CHANNEL | MISC_CHANNEL, _) => {
            Err(CrtpError::BadLength { expected: 4, got: payload.len() })
        }
        _ => Err(CrtpError::UnknownChannel { port: PORT_PARAM, channel }),
    }
}

/// A value's bytes: 1, 2, 4 or 8 of them.
fn check_value(value: &[u8]) -> Result<&[u8], CrtpError> {
    match value.len() {
        1 | 2 | 4 | 8 => Ok(value),
        n => {
            Err(CrtpError::BadLength { expected: [1usize, 2, 4, 8].into_iter().find(|&k| k >= n).unwrap_or(8), got: n })
        }
    }
}

/// An errno byte, never 0 (0 means success on the wire).
fn nonzero(errno: u8) -> Result<u8, CrtpError> {
    if errno == 0 { Err(CrtpError::OutOfRange { field: "errno", value: 0.0 }) } else { Ok(errno) }
}

fn misc(command: u8, id: u16, rest: &[u8]) -> Vec<u8> {
    [&[command][..], &id.to_le_bytes(), rest].concat()
}

fn packet(channel: u8, payload: &[u8]) -> Vec<u8> {
    let mut p = Vec::with_capacity(MAX_PACKET);
    p.push(header(PORT_PARAM, channel));
    p.extend_from_slice(payload);
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn request_layouts() {
        assert_eq!(encode_param_request(&ParamRequest::TocInfo).unwrap(), [0x2C, 3]);
        assert_eq!(encode_param_request(&ParamRequest::Read { id: 0x0105 }).unwrap(), [0x2D, 5, 1]);
        let write = ParamRequest::Write { id: 7, value: vec![2] };
        assert_eq!(encode_param_request(&write).unwrap(), [0x2E, 7, 0, 2]);
        let ext = ParamRequest::GetExtendedType { id: 9 };
        assert_eq!(encode_param_request(&ext).unwrap(), [0x2F, 7, 9, 0]);
        for r in [write, ext, ParamRequest::Read { id: 3 }, ParamRequest::TocItem { id: 4 }] {
            assert_eq!(decode_param_request(&encode_param_request(&r).unwrap()), Ok(r));
        }
        let odd = ParamRequest::Write { id: 7, value: vec![1, 2, 3] };
        assert_eq!(encode_param_request(&odd), Err(CrtpError::BadLength { expected: 4, got: 3 }));
        assert!(decode_param_request(&[0x2D, 1]).is_err());
        assert!(decode_param_request(&[0x2E, 1, 0]).is_err());
        assert!(decode_param_request(&[0x2F, 0]).is_err(), "set-by-name is not decoded");
        assert!(decode_param_request(&[0x5C, 3]).is_err());
    }

    #[test]
    fn response_layouts() {
        let read = ParamResponse::Read { id: 5, value: Ok(0.5f32.to_le_bytes().to_vec()) };
        let p = encode_param_response(&read).unwrap();
        assert_eq!(&p[..4], [0x2D, 5, 0, 0]);
        assert_eq!(decode_param_response(&p), Ok(read));
        let missing = ParamResponse::Read { id: 999, value: Err(PARAM_ENOENT) };
        assert_eq!(encode_param_response(&missing).unwrap(), [0x2D, 0xE7, 3, 2]);
        assert_eq!(decode_param_response(&[0x2D, 0xE7, 3, 2]), Ok(missing));
        assert_eq!(decode_param_response(&[0x2E, 1, 0, 2]), Ok(ParamResponse::Write { id: 1, value: vec![2] }));
        let updated = ParamResponse::ValueUpdated { id: 2, value: vec![1, 0] };
        assert_eq!(encode_param_response(&updated).unwrap(), [0x2F, 1, 2, 0, 1, 0]);
        let ext = ParamResponse::ExtendedType { id: 3, value: Ok(PARAM_EXTENDED_PERSISTENT) };
        assert_eq!(encode_param_response(&ext).unwrap(), [0x2F, 7, 3, 0, 0, 1]);
        let no_ext = ParamResponse::ExtendedType { id: 3, value: Err(PARAM_ENOENT) };
        assert_eq!(encode_param_response(&no_ext).unwrap(), [0x2F, 7, 3, 0, 2]);
        for r in [updated, ext, no_ext, ParamResponse::TocInfo { count: 2, crc: 9 }, ParamResponse::NoSuchItem] {
            assert_eq!(decode_param_response(&encode_param_response(&r).unwrap()), Ok(r));
        }
        assert!(encode_param_response(&ParamResponse::Read { id: 0, value: Err(0) }).is_err());
        assert!(decode_param_response(&[0x2D, 1, 0]).is_err());
        assert!(decode_param_response(&[0x2D, 1, 0, 0, 1, 2, 3]).is_err(), "3 value bytes");
        assert!(decode_param_response(&[0x2F, 7, 3, 0, 0]).is_err());
        assert!(decode_param_response(&[0x2F, 4, 3, 0, 0]).is_err());
        assert!(decode_param_response(&[0x2C, 3, 1, 0]).is_err());
    }
}
