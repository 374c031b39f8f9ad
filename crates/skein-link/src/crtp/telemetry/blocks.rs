//! The log blocks the client asks for, and what their data becomes.
//!
//! Two blocks: the state (`stateEstimate.x/y/z/vx/vy/vz`, six floats, 24 of the 26 bytes a
//! packet carries) and the status (`pm.vbat`, `pm.state`, `supervisor.info`, `radio.rssi`).
//! Variables are fetched as their TOC type. A variable the firmware does not have is left
//! out (the state block only whole: a position without its velocity is no state).

use crate::crtp::{LOG_MAX_DATA, LOG_MAX_VARS_PER_PACKET, LogRequest, LogVarSetting, Toc, Value, ValueType};

/// A log variable the client reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Var {
    /// `stateEstimate.x` (m).
    X,
    /// `stateEstimate.y` (m).
    Y,
    /// `stateEstimate.z` (m).
    Z,
    /// `stateEstimate.vx` (m/s).
    Vx,
    /// `stateEstimate.vy` (m/s).
    Vy,
    /// `stateEstimate.vz` (m/s).
    Vz,
    /// `pm.vbat` (V).
    Vbat,
    /// `pm.state` (0 battery, 1 charging, 2 charged, 3 low power, 4 shutdown).
    PmState,
    /// `supervisor.info` (bitfield).
    SupervisorInfo,
    /// `radio.rssi` (-dBm).
    Rssi,
}

/// The state block's variables, in data order.
pub(super) const STATE_VARS: [Var; 6] = [Var::X, Var::Y, Var::Z, Var::Vx, Var::Vy, Var::Vz];
/// The status block's variables, in data order.
pub(super) const STATUS_VARS: [Var; 4] = [Var::Vbat, Var::PmState, Var::SupervisorInfo, Var::Rssi];

impl Var {
    /// Its name in the firmware's log TOC.
    pub(super) fn name(self) -> &'static str {
        match self {
            Self::X => "stateEstimate.x",
            Self::Y => "stateEstimate.y",
            Self::Z => "stateEstimate.z",
            Self::Vx => "stateEstimate.vx",
            Self::Vy => "stateEstimate.vy",
            Self::Vz => "stateEstimate.vz",
            Self::Vbat => "pm.vbat",
            Self::PmState => "pm.state",
            Self::SupervisorInfo => "supervisor.info",
            Self::Rssi => "radio.rssi",
        }
    }
}

/// Where a block's setup is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Stage {
    /// Its create request is (to be) out.
    Create,
    /// Its append request for the variables from this index is out.
    Append(usize),
    /// Its start request is out.
    Start,
    /// Started: data flows.
    Started,
    /// The firmware refused it.
    Failed,
}

/// One log block.
#[derive(Debug, Clone)]
pub(super) struct Block {
    /// Its id.
    pub id: u8,
    /// Its period (10 ms units).
    pub period_10ms: u8,
    /// Its variables, in data order.
    pub vars: Vec<(Var, LogVarSetting)>,
    /// Where its setup is.
    pub stage: Stage,
    /// The drone's timestamp of the newest data (ms, 24 bits).
    pub last_timestamp_ms: Option<u32>,
}

impl Block {
    /// The request its stage asks for (none once started or failed).
    pub(super) fn request(&self) -> Option<LogRequest> {
        let settings = |from: usize| self.vars.iter().skip(from).take(LOG_MAX_VARS_PER_PACKET).map(|v| v.1).collect();
        match self.stage {
            Stage::Create => Some(LogRequest::CreateBlock { block_id: self.id, vars: settings(0) }),
            Stage::Append(from) => Some(LogRequest::AppendBlock { block_id: self.id, vars: settings(from) }),
            Stage::Start => Some(LogRequest::StartBlock { block_id: self.id, period_10ms: self.period_10ms }),
            Stage::Started | Stage::Failed => None,
        }
    }

    /// Its create or append request was accepted: the next stage.
    pub(super) fn accepted(&mut self) {
        let next = match self.stage {
            Stage::Create => LOG_MAX_VARS_PER_PACKET,
            Stage::Append(from) => from + LOG_MAX_VARS_PER_PACKET,
            s => {
                self.stage = if s == Stage::Start { Stage::Started } else { s };
                return;
            }
        };
        self.stage = if next < self.vars.len() { Stage::Append(next) } else { Stage::Start };
    }

    /// The types its data carries, in order.
    pub(super) fn types(&self) -> Vec<ValueType> {
        self.vars.iter().map(|v| v.1.fetch_as).collect()
    }

    /// Whether data stamped `timestamp_ms` is newer than the last (24-bit wrap-around: newer
    /// means less than half the range ahead); remembers it if so.
    pub(super) fn fresh(&mut self, timestamp_ms: u32) -> bool {
        const HALF: u32 = 1 << 23;
        let newer = self.last_timestamp_ms.is_none_or(|last| {
            let ahead = timestamp_ms.wrapping_sub(last) & 0x00FF_FFFF;
            ahead != 0 && ahead < HALF
        });
        if newer {
            self.last_timestamp_ms = Some(timestamp_ms);
        }
        newer
    }
}

/// The blocks for `toc`, and the wanted variables it lacks (by name).
pub(super) fn plan(toc: &Toc, state_period_10ms: u8, status_period_10ms: u8) -> (Vec<Block>, Vec<&'static str>) {
    let mut missing = Vec::new();
    let mut found = |vars: &[Var]| -> Vec<(Var, LogVarSetting)> {
        vars.iter()
            .filter_map(|v| match toc.find(v.name()).and_then(LogVarSetting::of) {
                Some(s) => Some((*v, s)),
                None => {
                    missing.push(v.name());
                    None
                }
            })
            .collect()
    };
    let state = found(&STATE_VARS);
    let status = found(&STATUS_VARS);
    let mut blocks = Vec::new();
    let size = |vars: &[(Var, LogVarSetting)]| vars.iter().map(|v| v.1.fetch_as.size()).sum::<usize>();
    let mut add = |vars: Vec<(Var, LogVarSetting)>, period_10ms: u8| {
        let id = u8::try_from(blocks.len() + 1).unwrap_or(u8::MAX);
        blocks.push(Block { id, period_10ms, vars, stage: Stage::Create, last_timestamp_ms: None });
    };
    if state.len() == STATE_VARS.len() && size(&state) <= LOG_MAX_DATA {
        add(state, state_period_10ms);
    } else if state.len() == STATE_VARS.len() {
        missing.extend(STATE_VARS.iter().map(|v| v.name()));
    }
    let mut status = status;
    while size(&status) > LOG_MAX_DATA {
        if let Some((v, _)) = status.pop() {
            missing.push(v.name());
        }
    }
    if !status.is_empty() {
        add(status, status_period_10ms);
    }
    (blocks, missing)
}

/// The value of `var` in a block's decoded values, if the block has it and it is finite.
pub(super) fn value_of(block: &Block, values: &[Value], var: Var) -> Option<f64> {
    let i = block.vars.iter().position(|v| v.0 == var)?;
    values.get(i).map(Value::as_f64).filter(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crtp::{TocItem, TocKind};

    fn toc(names: &[(&str, u8)]) -> Toc {
        let items = names
            .iter()
            .enumerate()
            .map(|(i, (full, code))| {
                let (group, name) = full.split_once('.').unwrap();
                TocItem { id: u16::try_from(i).unwrap(), type_code: *code, group: group.into(), name: name.into() }
            })
            .collect();
        Toc::new(TocKind::Log, 1, items).unwrap()
    }

    const ALL: [(&str, u8); 10] = [
        ("pm.vbat", 7),
        ("pm.state", 4),
        ("supervisor.info", 2),
        ("radio.rssi", 1),
        ("stateEstimate.x", 7),
        ("stateEstimate.y", 7),
        ("stateEstimate.z", 7),
        ("stateEstimate.vx", 7),
        ("stateEstimate.vy", 7),
        ("stateEstimate.vz", 7),
    ];

    #[test]
    fn two_blocks_from_a_full_table() {
        let (blocks, missing) = plan(&toc(&ALL), 5, 20);
        assert!(missing.is_empty());
        assert_eq!(blocks.len(), 2);
        assert_eq!((blocks[0].id, blocks[0].period_10ms, blocks[0].vars.len()), (1, 5, 6));
        assert_eq!(blocks[0].vars[0].1.toc_id, 4);
        assert_eq!((blocks[1].id, blocks[1].period_10ms), (2, 20));
        assert_eq!(blocks[1].types(), [ValueType::F32, ValueType::I8, ValueType::U16, ValueType::U8]);
        let mut b = blocks[1].clone();
        assert!(matches!(b.request(), Some(LogRequest::CreateBlock { block_id: 2, ref vars }) if vars.len() == 4));
        b.accepted();
        assert_eq!(b.request(), Some(LogRequest::StartBlock { block_id: 2, period_10ms: 20 }));
        b.accepted();
        assert_eq!((b.stage, b.request()), (Stage::Started, None));
    }

    #[test]
    fn older_firmware_without_some_variables() {
        let (blocks, missing) = plan(&toc(&ALL[..3]), 5, 20);
        assert_eq!(blocks.len(), 1, "no state without stateEstimate");
        assert_eq!(
            missing,
            [
                "stateEstimate.x",
                "stateEstimate.y",
                "stateEstimate.z",
                "stateEstimate.vx",
                "stateEstimate.vy",
                "stateEstimate.vz",
                "radio.rssi"
            ]
        );
        let (blocks, missing) = plan(&toc(&[]), 5, 20);
        assert!(blocks.is_empty() && missing.len() == 10);
    }

    #[test]
    fn timestamps_must_move_forward_across_the_wrap() {
        let (mut blocks, _) = plan(&toc(&ALL), 5, 20);
        let b = &mut blocks[0];
        assert!(b.fresh(0x00FF_FFF0));
        assert!(!b.fresh(0x00FF_FFF0), "a duplicate");
        assert!(!b.fresh(0x00FF_FF00), "older");
        assert!(b.fresh(0x10), "after the wrap");
    }
}
