//! The log subsystem, port 5 (`log.c` in the firmware; cflib 0.1.34 `log.py`).
//!
//! - Channel 0: the table of contents ([`super::toc`]); the info answer adds the firmware's
//!   limits `[u8 max blocks][u8 max ops]` (`LOG_MAX_BLOCKS` 16, `LOG_MAX_OPS` 128).
//! - Channel 1, control, byte 0 = command, byte 1 = block id: 2 delete `[2][id]`, 3 start
//!   `[3][id][u8 period in 10 ms]`, 4 stop `[4][id]`, 5 reset `[5]` (every block deleted), 6
//!   create (v2) and 7 append (v2) `[6|7][id]` then per variable `[u8 type][u16 TOC id]` (type
//!   = fetch type in bits 3:0, storage type in bits 7:4, which the firmware takes from its TOC
//!   for TOC variables), 8 start with a period in ms `[8][id][u16 ms]` (newer firmware; cflib
//!   0.1.34 does not send it). Every command is answered `[command][id][result]`, result 0 or
//!   an errno (`ENOENT` 2, `E2BIG` 7, `ENOEXEC` 8, `ENOMEM` 12, `EEXIST` 17); a reset's id
//!   byte is whatever the firmware's buffer held.
//! - Channel 2, data: `[block id][u24 timestamp, ms][values]`, the values in the block's
//!   order, each as its fetch type, at most 26 bytes (`LOG_MAX_LEN`).

use super::{
    CrtpError, MAX_PACKET, PORT_LOG, TocItem, Value, ValueType, header,
    toc::{self, TocKind},
};

/// Control channel.
const CONTROL_CHANNEL: u8 = 1;
/// Data channel.
const DATA_CHANNEL: u8 = 2;

/// Control command: delete a block.
pub const LOG_CMD_DELETE: u8 = 2;
/// Control command: start a block, period in 10 ms units.
pub const LOG_CMD_START: u8 = 3;
/// Control command: stop a block.
pub const LOG_CMD_STOP: u8 = 4;
/// Control command: delete every block.
pub const LOG_CMD_RESET: u8 = 5;
/// Control command: create a block (v2 ids).
pub const LOG_CMD_CREATE_V2: u8 = 6;
/// Control command: append variables to a block (v2 ids).
pub const LOG_CMD_APPEND_V2: u8 = 7;
/// Control command: start a block, period in ms.
pub const LOG_CMD_START_MS: u8 = 8;

/// Bytes of values one data packet carries at most (`LOG_MAX_LEN`).
pub const LOG_MAX_DATA: usize = 26;
/// Variables one create or append request carries at most: (30 - 2) / 3.
pub const LOG_MAX_VARS_PER_PACKET: usize = 9;
/// The largest timestamp (24 bits, ms).
pub const LOG_TIMESTAMP_MAX_MS: u32 = 0x00FF_FFFF;

/// One variable of a create or append request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogVarSetting {
    /// Its id in the log TOC.
    pub toc_id: u16,
    /// The type the values travel as.
    pub fetch_as: ValueType,
    /// The type it has on board (cflib sends its TOC type; the firmware uses its own).
    pub stored_as: ValueType,
}

impl LogVarSetting {
    /// The variable `item` of a log TOC fetched as it is stored, as cflib does by default.
    pub fn of(item: &TocItem) -> Option<Self> {
        let ty = item.value_type(TocKind::Log)?;
        Some(Self { toc_id: item.id, fetch_as: ty, stored_as: ty })
    }
}

/// What the station sends to the log subsystem.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LogRequest {
    /// `GET_INFO_V2`: the table's size and CRC.
    TocInfo,
    /// `GET_ITEM_V2`: one item.
    TocItem {
        /// Its id.
        id: u16,
    },
    /// Create block `block_id` with these variables (at most [`LOG_MAX_VARS_PER_PACKET`]).
    CreateBlock {
        /// The block's id.
        block_id: u8,
        /// Its variables, in data order.
        vars: Vec<LogVarSetting>,
    },
    /// Append variables to block `block_id`.
    AppendBlock {
        /// The block's id.
        block_id: u8,
        /// More variables, in data order.
        vars: Vec<LogVarSetting>,
    },
    /// Delete block `block_id`.
    DeleteBlock {
        /// The block's id.
        block_id: u8,
    },
    /// Start block `block_id` every `period_10ms` × 10 ms (0: send once).
    StartBlock {
        /// The block's id.
        block_id: u8,
        /// Period (10 ms units).
        period_10ms: u8,
    },
    /// Start block `block_id` every `period_ms` ms (newer firmware only).
    StartBlockMs {
        /// The block's id.
        block_id: u8,
        /// Period (ms).
        period_ms: u16,
    },
    /// Stop block `block_id` (it stays defined).
    StopBlock {
        /// The block's id.
        block_id: u8,
    },
    /// Delete every block.
    Reset,
}

impl LogRequest {
    /// The control command byte, for control requests (what the answer echoes).
    pub fn command(&self) -> Option<u8> {
        match self {
            Self::TocInfo | Self::TocItem { .. } => None,
            Self::CreateBlock { .. } => Some(LOG_CMD_CREATE_V2),
            Self::AppendBlock { .. } => Some(LOG_CMD_APPEND_V2),
            Self::DeleteBlock { .. } => Some(LOG_CMD_DELETE),
            Self::StartBlock { .. } => Some(LOG_CMD_START),
            Self::StartBlockMs { .. } => Some(LOG_CMD_START_MS),
            Self::StopBlock { .. } => Some(LOG_CMD_STOP),
            Self::Reset => Some(LOG_CMD_RESET),
        }
    }
}

/// One data packet: a block's values at one instant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogData {
    /// The block.
    pub block_id: u8,
    /// The drone's clock when it sampled (ms since boot, 24 bits: wraps after 4.66 h).
    pub timestamp_ms: u32,
    /// The values, as [`encode_log_values`] lays them out; read them with [`decode_log_values`].
    pub data: Vec<u8>,
}

/// What the log subsystem sends to the station.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LogResponse {
    /// Answer to [`LogRequest::TocInfo`].
    TocInfo {
        /// Variables in the table.
        count: u16,
        /// The table's CRC.
        crc: u32,
        /// Blocks the firmware can hold.
        max_blocks: u8,
        /// Variables (over every block) the firmware can hold.
        max_ops: u8,
    },
    /// Answer to [`LogRequest::TocItem`].
    TocItem(TocItem),
    /// Answer to [`LogRequest::TocItem`] for an id past the end.
    NoSuchItem,
    /// Answer to a control request.
    Control {
        /// The command answered.
        command: u8,
        /// The block (meaningless for a reset).
        block_id: u8,
        /// 0, or the firmware's errno.
        result: u8,
    },
    /// Values of a started block.
    Data(LogData),
}

/// Encode a request as one packet.
///
/// # Errors
/// [`CrtpError::TooManyItems`] for more than [`LOG_MAX_VARS_PER_PACKET`] variables,
/// [`CrtpError::Unsupported`] for a 64-bit or double variable (they cannot be logged).
pub fn encode_log_request(req: &LogRequest) -> Result<Vec<u8>, CrtpError> {
    let (channel, payload) = match req {
        LogRequest::TocInfo => (toc::TOC_CHANNEL, toc::encode_request(None)),
        LogRequest::TocItem { id } => (toc::TOC_CHANNEL, toc::encode_request(Some(*id))),
        LogRequest::CreateBlock { block_id, vars } | LogRequest::AppendBlock { block_id, vars } => {
            if vars.len() > LOG_MAX_VARS_PER_PACKET {
                return Err(CrtpError::TooManyItems { max: LOG_MAX_VARS_PER_PACKET, got: vars.len() });
            }
            let mut p = vec![req.command().unwrap_or_default(), *block_id];
            for v in vars {
                let code = |t: ValueType| t.log_code().ok_or(CrtpError::Unsupported { what: t.c_name() });
                p.push(code(v.fetch_as)? | code(v.stored_as)? << 4);
                p.extend_from_slice(&v.toc_id.to_le_bytes());
            }
            (CONTROL_CHANNEL, p)
        }
        LogRequest::DeleteBlock { block_id } | LogRequest::StopBlock { block_id } => {
            (CONTROL_CHANNEL, vec![req.command().unwrap_or_default(), *block_id])
        }
        LogRequest::StartBlock { block_id, period_10ms } => {
            (CONTROL_CHANNEL, vec![LOG_CMD_START, *block_id, *period_10ms])
        }
        LogRequest::StartBlockMs { block_id, period_ms } => {
            let [lo, hi] = period_ms.to_le_bytes();
            (CONTROL_CHANNEL, vec![LOG_CMD_START_MS, *block_id, lo, hi])
        }
        LogRequest::Reset => (CONTROL_CHANNEL, vec![LOG_CMD_RESET]),
    };
    Ok(packet(channel, &payload))
}

/// Decode a request (what a simulated Crazyflie receives). Total.
///
/// # Errors
/// [`CrtpError`]: not port 5, unknown channel or command, wrong length, a variable type that
/// is not a log type, a memory variable (TOC id `0xFFFF`, not supported).
pub fn decode_log_request(packet: &[u8]) -> Result<LogRequest, CrtpError> {
    let (channel, payload) = split(packet)?;
    match channel {
        toc::TOC_CHANNEL => Ok(match toc::decode_request(PORT_LOG, payload)? {
            None => LogRequest::TocInfo,
            Some(id) => LogRequest::TocItem { id },
        }),
        CONTROL_CHANNEL => decode_control_request(payload),
        _ => Err(CrtpError::UnknownChannel { port: PORT_LOG, channel }),
    }
}

fn decode_control_request(payload: &[u8]) -> Result<LogRequest, CrtpError> {
    match *payload {
        [LOG_CMD_RESET] => Ok(LogRequest::Reset),
        [LOG_CMD_DELETE, block_id] => Ok(LogRequest::DeleteBlock { block_id }),
        [LOG_CMD_STOP, block_id] => Ok(LogRequest::StopBlock { block_id }),
        [LOG_CMD_START, block_id, period_10ms] => Ok(LogRequest::StartBlock { block_id, period_10ms }),
        [LOG_CMD_START_MS, block_id, lo, hi] => {
            Ok(LogRequest::StartBlockMs { block_id, period_ms: u16::from_le_bytes([lo, hi]) })
        }
        [LOG_CMD_CREATE_V2, block_id, ref settings @ ..] => {
            Ok(LogRequest::CreateBlock { block_id, vars: decode_settings(settings, payload.len())? })
        }
        [LOG_CMD_APPEND_V2, block_id, ref settings @ ..] => {
            Ok(LogRequest::AppendBlock { block_id, vars: decode_settings(settings, payload.len())? })
        }
        [kind, ..] => {
            let expected = match kind {
                LOG_CMD_RESET => 1,
                LOG_CMD_DELETE | LOG_CMD_STOP | LOG_CMD_CREATE_V2 | LOG_CMD_APPEND_V2 => 2,
                LOG_CMD_START => 3,
                LOG_CMD_START_MS => 4,
                _ => return Err(CrtpError::UnknownType { port: PORT_LOG, channel: CONTROL_CHANNEL, kind }),
            };
            Err(CrtpError::BadLength { expected, got: payload.len() })
        }
        [] => Err(CrtpError::BadLength { expected: 1, got: 0 }),
    }
}

/// `[u8 type][u16 id]` × n.
fn decode_settings(bytes: &[u8], payload_len: usize) -> Result<Vec<LogVarSetting>, CrtpError> {
    if !bytes.len().is_multiple_of(3) {
        return Err(CrtpError::BadLength { expected: payload_len - bytes.len() % 3, got: payload_len });
    }
    bytes
        .chunks_exact(3)
        .map(|c| {
            let (code, toc_id) = (c[0], u16::from_le_bytes([c[1], c[2]]));
            if toc_id == 0xFFFF {
                return Err(CrtpError::Unsupported { what: "memory log variables" });
            }
            let ty = |code: u8| {
                ValueType::from_log_code(code).ok_or(CrtpError::UnknownType {
                    port: PORT_LOG,
                    channel: CONTROL_CHANNEL,
                    kind: c[0],
                })
            };
            Ok(LogVarSetting { toc_id, fetch_as: ty(code & 0x0F)?, stored_as: ty(code >> 4)? })
        })
        .collect()
}

/// Encode a response as one packet (what a simulated Crazyflie sends).
///
/// # Errors
/// A TOC item that does not fit (see [`super::TocItem`]); data longer than
/// [`LOG_MAX_DATA`]; a timestamp beyond 24 bits ([`CrtpError::OutOfRange`]).
pub fn encode_log_response(resp: &LogResponse) -> Result<Vec<u8>, CrtpError> {
    let (channel, payload) = match resp {
        LogResponse::TocInfo { count, crc, max_blocks, max_ops } => {
            let mut p = toc::encode_info(*count, *crc);
            p.extend_from_slice(&[*max_blocks, *max_ops]);
            (toc::TOC_CHANNEL, p)
        }
        LogResponse::TocItem(item) => (toc::TOC_CHANNEL, toc::encode_item(TocKind::Log, item)?),
        LogResponse::NoSuchItem => (toc::TOC_CHANNEL, vec![toc::CMD_GET_ITEM_V2]),
        LogResponse::Control { command, block_id, result } => (CONTROL_CHANNEL, vec![*command, *block_id, *result]),
        LogResponse::Data(d) => {
            if d.timestamp_ms > LOG_TIMESTAMP_MAX_MS {
                return Err(CrtpError::OutOfRange { field: "timestamp_ms", value: f64::from(d.timestamp_ms) });
            }
            if d.data.len() > LOG_MAX_DATA {
                return Err(CrtpError::BadLength { expected: LOG_MAX_DATA, got: d.data.len() });
            }
            let mut p = vec![d.block_id];
            p.extend_from_slice(&d.timestamp_ms.to_le_bytes()[..3]);
            p.extend_from_slice(&d.data);
            (DATA_CHANNEL, p)
        }
    };
    Ok(packet(channel, &payload))
}

/// Decode a response (what the station receives). Total.
///
/// # Errors
/// [`CrtpError`]: not port 5, unknown channel or command, wrong length, a TOC item with a
/// bad type or names.
pub fn decode_log_response(packet: &[u8]) -> Result<LogResponse, CrtpError> {
    let (channel, payload) = split(packet)?;
    match (channel, payload) {
        (toc::TOC_CHANNEL, [toc::CMD_GET_INFO_V2, rest @ ..]) => match (rest.len(), toc::decode_info(rest)) {
            (8, Some((count, crc))) => Ok(LogResponse::TocInfo { count, crc, max_blocks: rest[6], max_ops: rest[7] }),
            _ => Err(CrtpError::BadLength { expected: 9, got: payload.len() }),
        },
        (toc::TOC_CHANNEL, [toc::CMD_GET_ITEM_V2]) => Ok(LogResponse::NoSuchItem),
        (toc::TOC_CHANNEL, [toc::CMD_GET_ITEM_V2, rest @ ..]) => {
            toc::decode_item(TocKind::Log, rest).map(LogResponse::TocItem)
        }
        (toc::TOC_CHANNEL, [kind, ..]) => Err(CrtpError::UnknownType { port: PORT_LOG, channel, kind: *kind }),
        (CONTROL_CHANNEL, [command, block_id, result]) => {
            Ok(LogResponse::Control { command: *command, block_id: *block_id, result: *result })
        }
        (CONTROL_CHANNEL, _) => Err(CrtpError::BadLength { expected: 3, got: payload.len() }),
        (DATA_CHANNEL, [block_id, t0, t1, t2, data @ ..]) if data.len() <= LOG_MAX_DATA => {
            let timestamp_ms = u32::from_le_bytes([*t0, *t1, *t2, 0]);
            Ok(LogResponse::Data(LogData { block_id: *block_id, timestamp_ms, data: data.to_vec() }))
        }
        (DATA_CHANNEL, _) => Err(CrtpError::BadLength { expected: 4, got: payload.len() }),
        (toc::TOC_CHANNEL, []) => Err(CrtpError::BadLength { expected: 1, got: 0 }),
        _ => Err(CrtpError::UnknownChannel { port: PORT_LOG, channel }),
    }
}

/// Lay out `values` as a data packet carries them.
///
/// # Errors
/// [`CrtpError::BadLength`] beyond [`LOG_MAX_DATA`] bytes; [`CrtpError::Unsupported`] for a
/// type that cannot be logged.
pub fn encode_log_values(values: &[Value]) -> Result<Vec<u8>, CrtpError> {
    let mut out = Vec::with_capacity(LOG_MAX_DATA);
    for v in values {
        if v.ty().log_code().is_none() {
            return Err(CrtpError::Unsupported { what: v.ty().c_name() });
        }
        out.extend_from_slice(&v.to_bytes());
    }
    if out.len() > LOG_MAX_DATA {
        return Err(CrtpError::BadLength { expected: LOG_MAX_DATA, got: out.len() });
    }
    Ok(out)
}

/// The values of a data packet whose block fetches `types`, in order. Total.
///
/// # Errors
/// [`CrtpError::BadLength`] when the data is not exactly as long as the types ask.
pub fn decode_log_values(types: &[ValueType], data: &[u8]) -> Result<Vec<Value>, CrtpError> {
    let expected: usize = types.iter().map(|t| t.size()).sum();
    if data.len() != expected {
        return Err(CrtpError::BadLength { expected, got: data.len() });
    }
    let mut at = 0;
    types
        .iter()
        .map(|t| {
            let bytes = data.get(at..at + t.size()).ok_or(CrtpError::BadLength { expected, got: data.len() })?;
            at += t.size();
            Value::from_bytes(*t, bytes)
        })
        .collect()
}

fn packet(channel: u8, payload: &[u8]) -> Vec<u8> {
    let mut p = Vec::with_capacity(MAX_PACKET);
    p.push(header(PORT_LOG, channel));
    p.extend_from_slice(payload);
    p
}

/// Channel and payload of a port-5 packet.
pub(super) fn split(packet: &[u8]) -> Result<(u8, &[u8]), CrtpError> {
    split_port(PORT_LOG, packet)
}

/// Channel and payload of a packet that must be on `port`.
pub(super) fn split_port(port: u8, packet: &[u8]) -> Result<(u8, &[u8]), CrtpError> {
    let Some((&hdr, payload)) = packet.split_first() else { return Err(CrtpError::Empty) };
    if packet.len() > MAX_PACKET {
        return Err(CrtpError::TooLong { len: packet.len() });
    }
    if super::port_of(hdr) != port {
        return Err(CrtpError::UnknownPort { port: super::port_of(hdr) });
    }
    Ok((super::channel_of(hdr), payload))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn float(toc_id: u16) -> LogVarSetting {
        LogVarSetting { toc_id, fetch_as: ValueType::F32, stored_as: ValueType::F32 }
    }

    #[test]
    fn request_layouts() {
        assert_eq!(encode_log_request(&LogRequest::Reset).unwrap(), [0x5D, 5]);
        assert_eq!(encode_log_request(&LogRequest::TocInfo).unwrap(), [0x5C, 3]);
        assert_eq!(encode_log_request(&LogRequest::TocItem { id: 258 }).unwrap(), [0x5C, 2, 2, 1]);
        let create = LogRequest::CreateBlock {
            block_id: 1,
            vars: vec![float(3), LogVarSetting { toc_id: 0x0100, fetch_as: ValueType::F16, stored_as: ValueType::F32 }],
        };
        assert_eq!(encode_log_request(&create).unwrap(), [0x5D, 6, 1, 0x77, 3, 0, 0x78, 0, 1]);
        assert_eq!(
            encode_log_request(&LogRequest::StartBlock { block_id: 1, period_10ms: 10 }).unwrap(),
            [0x5D, 3, 1, 10]
        );
        assert_eq!(
            encode_log_request(&LogRequest::StartBlockMs { block_id: 2, period_ms: 500 }).unwrap(),
            [0x5D, 8, 2, 0xF4, 1]
        );
        assert_eq!(encode_log_request(&LogRequest::StopBlock { block_id: 2 }).unwrap(), [0x5D, 4, 2]);
        assert_eq!(encode_log_request(&LogRequest::DeleteBlock { block_id: 2 }).unwrap(), [0x5D, 2, 2]);
        for r in [create, LogRequest::Reset, LogRequest::TocItem { id: 7 }, LogRequest::StopBlock { block_id: 9 }] {
            assert_eq!(decode_log_request(&encode_log_request(&r).unwrap()), Ok(r));
        }
    }

    #[test]
    fn requests_that_cannot_be_sent_or_read() {
        let ten = LogRequest::AppendBlock { block_id: 1, vars: vec![float(0); 10] };
        assert_eq!(encode_log_request(&ten), Err(CrtpError::TooManyItems { max: 9, got: 10 }));
        let wide = LogRequest::CreateBlock {
            block_id: 1,
            vars: vec![LogVarSetting { toc_id: 0, fetch_as: ValueType::F64, stored_as: ValueType::F64 }],
        };
        assert!(matches!(encode_log_request(&wide), Err(CrtpError::Unsupported { .. })));
        assert!(matches!(decode_log_request(&[0x5D, 6, 1, 0x77, 0xFF, 0xFF]), Err(CrtpError::Unsupported { .. })));
        assert!(matches!(decode_log_request(&[0x5D, 6, 1, 0x77, 0]), Err(CrtpError::BadLength { .. })));
        assert!(matches!(decode_log_request(&[0x5D, 6, 1, 0x79, 0, 0]), Err(CrtpError::UnknownType { .. })));
        assert!(matches!(decode_log_request(&[0x5D, 6]), Err(CrtpError::BadLength { .. })));
        assert!(matches!(decode_log_request(&[0x5D, 3, 1]), Err(CrtpError::BadLength { expected: 3, got: 2 })));
        assert!(matches!(decode_log_request(&[0x5D, 5, 0]), Err(CrtpError::BadLength { expected: 1, got: 2 })));
        assert!(matches!(decode_log_request(&[0x5D, 0, 1]), Err(CrtpError::UnknownType { .. })), "v1 create is gone");
        assert!(matches!(decode_log_request(&[0x5E, 0]), Err(CrtpError::UnknownChannel { .. })));
        assert!(matches!(decode_log_request(&[0x2C, 3]), Err(CrtpError::UnknownPort { port: 2 })));
        assert_eq!(decode_log_request(&[]), Err(CrtpError::Empty));
    }

    #[test]
    fn responses_and_values() {
        let info = LogResponse::TocInfo { count: 300, crc: 0xCAFE_F00D, max_blocks: 16, max_ops: 128 };
        let p = encode_log_response(&info).unwrap();
        assert_eq!(p, [0x5C, 3, 0x2C, 1, 0x0D, 0xF0, 0xFE, 0xCA, 16, 128]);
        assert_eq!(decode_log_response(&p), Ok(info));
        assert_eq!(decode_log_response(&[0x5C, 2]), Ok(LogResponse::NoSuchItem));
        assert_eq!(
            decode_log_response(&[0x5D, 6, 1, 17]),
            Ok(LogResponse::Control { command: 6, block_id: 1, result: 17 })
        );
        let values = [Value::F32(3.7), Value::I8(3), Value::U16(0x1A), Value::U8(42)];
        let data = encode_log_values(&values).unwrap();
        let d = LogResponse::Data(LogData { block_id: 2, timestamp_ms: 0x00AB_CDEF, data: data.clone() });
        let p = encode_log_response(&d).unwrap();
        assert_eq!(&p[..5], [0x5E, 2, 0xEF, 0xCD, 0xAB]);
        assert_eq!(decode_log_response(&p), Ok(d));
        let types: Vec<ValueType> = values.iter().map(Value::ty).collect();
        assert_eq!(decode_log_values(&types, &data), Ok(values.to_vec()));
        assert_eq!(decode_log_values(&types, &data[1..]), Err(CrtpError::BadLength { expected: 8, got: 7 }));
        let too_late = LogResponse::Data(LogData { block_id: 0, timestamp_ms: 1 << 24, data: vec![] });
        assert!(matches!(encode_log_response(&too_late), Err(CrtpError::OutOfRange { .. })));
        assert!(encode_log_values(&[Value::F32(0.0); 7]).is_err(), "28 bytes");
        assert!(matches!(decode_log_response(&[0x5D, 6, 1]), Err(CrtpError::BadLength { .. })));
        assert!(matches!(decode_log_response(&[0x5E, 1, 2]), Err(CrtpError::BadLength { .. })));
        assert!(matches!(decode_log_response(&[0x5C, 3, 0, 0]), Err(CrtpError::BadLength { .. })));
        assert!(matches!(decode_log_response(&[0x5F, 3]), Err(CrtpError::UnknownChannel { .. })));
    }
}
