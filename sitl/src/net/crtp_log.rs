//! A simulated Crazyflie's log subsystem behind CRTP port 5, as `log.c` runs it: the TOC of
//! [`crate::crazyflie::tables::LOG_VARS`], blocks created, appended, started at their
//! period (10 ms units, or ms with the newer command; 0 sends once), stopped, deleted and
//! reset, answered with the firmware's errnos (`EEXIST` 17 for an id in use, `ENOENT` 2 for an
//! unknown block or variable, `E2BIG` 7 beyond 26 bytes of data, `ENOMEM` 12 beyond 16 blocks
//! or 128 variables, `ENOEXEC` 8 for an unknown command). Data packets carry each variable in
//! its fetch type, stamped with the drone's clock (ms, 24 bits). Pure: packets in, packets out.

use skein_link::crtp::{
    LOG_CMD_RESET, LOG_MAX_DATA, LogData, LogRequest, LogResponse, LogVarSetting, Value, ValueType, decode_log_request,
    encode_log_response, encode_log_values,
};

use crate::crazyflie::tables::{LOG_VARS, LogInputs, log_table};

/// `LOG_MAX_BLOCKS`.
pub const MAX_BLOCKS: usize = 16;
/// `LOG_MAX_OPS`.
pub const MAX_OPS: usize = 128;

const ENOENT: u8 = 2;
const E2BIG: u8 = 7;
const ENOEXEC: u8 = 8;
const ENOMEM: u8 = 12;
const EEXIST: u8 = 17;

/// One block on board.
#[derive(Debug, Clone)]
struct Block {
    id: u8,
    /// (variable index, fetch type).
    vars: Vec<(usize, ValueType)>,
    /// Running every this many ns (`None`: stopped).
    period_ns: Option<u64>,
    /// Sent once at the next due time, then stopped (period 0).
    once: bool,
    next_ns: u64,
}

/// The blocks of one drone.
#[derive(Debug, Default)]
pub struct LogService {
    blocks: Vec<Block>,
    /// Data packets sent.
    pub sent: u64,
}

impl LogService {
    /// Variables in every block.
    fn ops(&self) -> usize {
        self.blocks.iter().map(|b| b.vars.len()).sum()
    }

    /// Every block deleted (`logReset`: also what the firmware does when its radio has heard
    /// nothing for a while).
    pub fn reset(&mut self) {
        self.blocks.clear();
    }

    /// Blocks defined.
    pub fn blocks(&self) -> usize {
        self.blocks.len()
    }

    /// The answer to `request` (a port-5 packet) at `t_ns`, if it is one the firmware answers.
    pub fn answer(&mut self, t_ns: u64, request: &[u8]) -> Option<Vec<u8>> {
        let resp = match decode_log_request(request) {
            Ok(req) => self.apply(t_ns, &req),
            // An unknown control command is answered ENOEXEC, as `logControlProcess` does.
            Err(_) if request.len() >= 2 && skein_link::crtp::channel_of(request[0]) == 1 => LogResponse::Control {
                command: request[1],
                block_id: request.get(2).copied().unwrap_or_default(),
                result: ENOEXEC,
            },
            Err(_) => return None,
        };
        encode_log_response(&resp).ok()
    }

    fn apply(&mut self, t_ns: u64, req: &LogRequest) -> LogResponse {
        let table = log_table();
        let command = req.command().unwrap_or_default();
        let done = |block_id: u8, result: u8| LogResponse::Control { command, block_id, result };
        match req {
            LogRequest::TocInfo => LogResponse::TocInfo {
                count: u16::try_from(table.items.len()).unwrap_or(u16::MAX),
                crc: table.crc,
                max_blocks: MAX_BLOCKS as u8,
                max_ops: MAX_OPS as u8,
            },
            LogRequest::TocItem { id } => {
                table.items.get(usize::from(*id)).cloned().map_or(LogResponse::NoSuchItem, LogResponse::TocItem)
            }
            LogRequest::CreateBlock { block_id, vars } => done(*block_id, self.create(*block_id, vars)),
            LogRequest::AppendBlock { block_id, vars } => done(*block_id, self.append(*block_id, vars)),
            LogRequest::DeleteBlock { block_id } => {
                let before = self.blocks.len();
                self.blocks.retain(|b| b.id != *block_id);
                done(*block_id, if before == self.blocks.len() { ENOENT } else { 0 })
            }
            LogRequest::StartBlock { block_id, period_10ms } => {
                done(*block_id, self.start(t_ns, *block_id, u64::from(*period_10ms) * 10))
            }
            LogRequest::StartBlockMs { block_id, period_ms } => {
                done(*block_id, self.start(t_ns, *block_id, u64::from(*period_ms)))
            }
            LogRequest::StopBlock { block_id } => match self.blocks.iter_mut().find(|b| b.id == *block_id) {
                Some(b) => {
                    b.period_ns = None;
                    done(*block_id, 0)
                }
                None => done(*block_id, ENOENT),
            },
            LogRequest::Reset => {
                self.reset();
                LogResponse::Control { command: LOG_CMD_RESET, block_id: 0, result: 0 }
            }
        }
    }

    fn create(&mut self, id: u8, vars: &[LogVarSetting]) -> u8 {
        if self.blocks.iter().any(|b| b.id == id) {
            return EEXIST;
        }
        if self.blocks.len() >= MAX_BLOCKS {
            return ENOMEM;
        }
        self.blocks.push(Block { id, vars: Vec::new(), period_ns: None, once: false, next_ns: 0 });
        self.append(id, vars)
    }

    /// Append variables in order; the firmware keeps the ones added before an error.
    fn append(&mut self, id: u8, vars: &[LogVarSetting]) -> u8 {
        let ops = self.ops();
        let Some(b) = self.blocks.iter_mut().find(|b| b.id == id) else { return ENOENT };
        for (added, v) in vars.iter().enumerate() {
            let size: usize = b.vars.iter().map(|(_, t)| t.size()).sum();
            if size + v.fetch_as.size() > LOG_MAX_DATA {
                return E2BIG;
            }
            if ops + added >= MAX_OPS {
                return ENOMEM;
            }
            if usize::from(v.toc_id) >= LOG_VARS.len() {
                return ENOENT;
            }
            b.vars.push((usize::from(v.toc_id), v.fetch_as));
        }
        0
    }

    fn start(&mut self, t_ns: u64, id: u8, period_ms: u64) -> u8 {
        let Some(b) = self.blocks.iter_mut().find(|b| b.id == id) else { return ENOENT };
        let period_ns = period_ms * 1_000_000;
        b.once = period_ns == 0;
        b.period_ns = Some(period_ns);
        b.next_ns = t_ns + period_ns;
        0
    }

    /// The data packets due at `t_ns`, read from `inputs`. A block that fell behind (the
    /// world advanced in a jump) sends once and resumes its period from now.
    pub fn due(&mut self, t_ns: u64, inputs: &LogInputs<'_>) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        for b in &mut self.blocks {
            let Some(period_ns) = b.period_ns.filter(|_| t_ns >= b.next_ns) else { continue };
            let values: Vec<Value> = b
                .vars
                .iter()
                .filter_map(|&(i, fetch)| LOG_VARS.get(i).map(|v| convert((v.read)(inputs), fetch)))
                .collect();
            let Ok(data) = encode_log_values(&values) else { continue };
            #[allow(clippy::cast_possible_truncation)] // 24 bits of the ms clock, as the firmware sends
            let timestamp_ms = ((t_ns / 1_000_000) & 0x00FF_FFFF) as u32;
            if let Ok(p) = encode_log_response(&LogResponse::Data(LogData { block_id: b.id, timestamp_ms, data })) {
                out.push(p);
                self.sent += 1;
            }
            if b.once {
                b.period_ns = None;
            } else {
                b.next_ns += period_ns;
                if b.next_ns <= t_ns {
                    b.next_ns = t_ns + period_ns;
                }
            }
        }
        out
    }
}

/// `value` (of its storage type) as the fetch type `to`, as `logRunBlock` converts: floats to
/// FP16 through `single2half`, integers to floats exactly, floats to integers truncated,
/// integers to narrower integers by their low bytes.
fn convert(value: Value, to: ValueType) -> Value {
    if value.ty() == to {
        return value;
    }
    let f = value.as_f64();
    if to.is_float() {
        return Value::from_f64(to, f).unwrap_or(match to {
            ValueType::F16 => Value::F16(skein_link::crtp::fp16_from_f32(f as f32)),
            _ => Value::F32(f as f32),
        });
    }
    #[allow(clippy::cast_possible_truncation)] // the firmware's int valuei
    let i = f as i32;
    let bytes = i.to_le_bytes();
    Value::from_bytes(to, &bytes[..to.size().min(4)]).unwrap_or(Value::U8(bytes[0]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crazyflie::CrazyflieSim;
    use skein_link::crtp::{LogVarSetting, decode_log_response, decode_log_values, encode_log_request};
    use skein_types::Vec3;

    const MS: u64 = 1_000_000;

    fn ask(s: &mut LogService, t: u64, r: &LogRequest) -> LogResponse {
        decode_log_response(&s.answer(t, &encode_log_request(r).unwrap()).unwrap()).unwrap()
    }

    fn var(name: &str, fetch_as: ValueType) -> LogVarSetting {
        let i = LOG_VARS.iter().position(|v| format!("{}.{}", v.group, v.name) == name).unwrap();
        LogVarSetting { toc_id: u16::try_from(i).unwrap(), fetch_as, stored_as: LOG_VARS[i].ty }
    }

    #[test]
    fn a_block_runs_at_its_period_with_the_models_values() {
        let cf = CrazyflieSim::hovering(Vec3::new(0.5, -1.0, 1.25), 0, 25.0).unwrap();
        let inputs = LogInputs { cf: &cf, rssi: 40, connected: true };
        let mut s = LogService::default();
        let vars = vec![
            var("pm.vbat", ValueType::F32),
            var("stateEstimate.z", ValueType::F16),
            var("radio.rssi", ValueType::U8),
        ];
        assert_eq!(
            ask(&mut s, 0, &LogRequest::CreateBlock { block_id: 3, vars: vars.clone() }),
            LogResponse::Control { command: 6, block_id: 3, result: 0 }
        );
        assert_eq!(
            ask(&mut s, 0, &LogRequest::CreateBlock { block_id: 3, vars: vec![] }),
            LogResponse::Control { command: 6, block_id: 3, result: EEXIST }
        );
        assert_eq!(
            ask(&mut s, 0, &LogRequest::StartBlock { block_id: 3, period_10ms: 10 }),
            LogResponse::Control { command: 3, block_id: 3, result: 0 }
        );
        assert!(s.due(99 * MS, &inputs).is_empty());
        let sent: Vec<_> = (100..=1000).step_by(2).flat_map(|t| s.due(t * MS, &inputs)).collect();
        assert_eq!(sent.len(), 10, "10 Hz over 0.9 s from 0.1 s");
        let LogResponse::Data(d) = decode_log_response(&sent[0]).unwrap() else { panic!() };
        assert_eq!((d.block_id, d.timestamp_ms), (3, 100));
        let v = decode_log_values(&[ValueType::F32, ValueType::F16, ValueType::U8], &d.data).unwrap();
        assert_eq!(v[0].as_f64(), f64::from(cf.battery_v() as f32));
        assert_eq!(v[1].as_f64(), 1.25);
        assert_eq!(v[2], Value::U8(40));
        assert_eq!(
            ask(&mut s, 0, &LogRequest::StopBlock { block_id: 3 }),
            LogResponse::Control { command: 4, block_id: 3, result: 0 }
        );
        assert!(s.due(5_000 * MS, &inputs).is_empty());
    }

    #[test]
    fn the_firmwares_errors() {
        let mut s = LogService::default();
        let control = |command, block_id, result| LogResponse::Control { command, block_id, result };
        assert_eq!(ask(&mut s, 0, &LogRequest::StartBlock { block_id: 1, period_10ms: 1 }), control(3, 1, ENOENT));
        let seven = vec![var("pm.vbat", ValueType::F32); 7];
        assert_eq!(ask(&mut s, 0, &LogRequest::CreateBlock { block_id: 1, vars: seven }), control(6, 1, E2BIG));
        let bad = vec![LogVarSetting { toc_id: 999, fetch_as: ValueType::U8, stored_as: ValueType::U8 }];
        assert_eq!(ask(&mut s, 0, &LogRequest::AppendBlock { block_id: 2, vars: bad.clone() }), control(7, 2, ENOENT));
        assert_eq!(ask(&mut s, 0, &LogRequest::CreateBlock { block_id: 2, vars: bad }), control(6, 2, ENOENT));
        for id in 3..=16 {
            ask(&mut s, 0, &LogRequest::CreateBlock { block_id: id, vars: vec![] });
        }
        assert_eq!(ask(&mut s, 0, &LogRequest::CreateBlock { block_id: 17, vars: vec![] }), control(6, 17, ENOMEM));
        assert_eq!(ask(&mut s, 0, &LogRequest::DeleteBlock { block_id: 40 }), control(2, 40, ENOENT));
        assert_eq!(ask(&mut s, 0, &LogRequest::Reset), control(5, 0, 0));
        assert_eq!(s.blocks(), 0);
        let unknown = s.answer(0, &[0x5D, 0, 1]).unwrap();
        assert_eq!(decode_log_response(&unknown), Ok(control(0, 1, ENOEXEC)), "v1 create: ENOEXEC");
        let info = ask(&mut s, 0, &LogRequest::TocInfo);
        assert!(matches!(info, LogResponse::TocInfo { count: 16, max_blocks: 16, max_ops: 128, .. }));
        assert_eq!(ask(&mut s, 0, &LogRequest::TocItem { id: 16 }), LogResponse::NoSuchItem);
    }

    #[test]
    fn fetch_types_convert_as_the_firmware_does() {
        assert_eq!(convert(Value::F32(-2.75), ValueType::I8), Value::I8(-2));
        assert_eq!(convert(Value::U16(0x1234), ValueType::U8), Value::U8(0x34));
        assert_eq!(convert(Value::I8(-3), ValueType::F32), Value::F32(-3.0));
        assert_eq!(convert(Value::F32(1.5), ValueType::F16), Value::F16(0x3E00));
    }
}
