//! The client's answers: what each log and parameter response does to it.

use std::sync::Arc;

use super::{
    EEXIST, LogStage, ParamStage, TelemetryClient,
    blocks::{self, Stage, Var},
    fetch::{Fetch, Progress, TocFetch},
    inflight::Key,
    status::severity,
};
use crate::{
    Telemetry,
    crtp::{
        LOG_CMD_APPEND_V2, LOG_CMD_CREATE_V2, LOG_CMD_RESET, LOG_CMD_START, LogData, LogResponse, ParamResponse, Toc,
        TocItem, TocKind, Value, decode_log_values,
    },
};
use skein_types::{State, Vec3};

impl TelemetryClient {
    pub(super) fn on_log(&mut self, t_ns: u64, resp: LogResponse, out: &mut Vec<Telemetry>) {
        match resp {
            LogResponse::TocInfo { count, crc, max_blocks, max_ops } => {
                self.log_limits = (max_blocks, max_ops);
                if let LogStage::Toc(f) = &mut self.log_stage {
                    let p = f.info(count, crc, &self.cache, &mut self.inflight);
                    self.log_fetched(t_ns, p, out);
                }
            }
            LogResponse::TocItem(item) => self.log_item(t_ns, Some(item), out),
            LogResponse::NoSuchItem => self.log_item(t_ns, None, out),
            LogResponse::Control { command, block_id, result } => {
                self.log_control(t_ns, command, block_id, result, out)
            }
            LogResponse::Data(d) => self.log_data(t_ns, &d, out),
        }
    }

    fn log_item(&mut self, t_ns: u64, item: Option<TocItem>, out: &mut Vec<Telemetry>) {
        if let LogStage::Toc(f) = &mut self.log_stage {
            let is_item = item.is_some();
            let p = match item {
                Some(item) => f.item(item, &mut self.inflight),
                None => f.no_such_item(&mut self.inflight),
            };
            if is_item && p != Progress::None {
                self.stats.toc_items_fetched += 1;
            }
            self.log_fetched(t_ns, p, out);
        }
    }

    /// After a log TOC answer: on to the blocks once the table is there.
    fn log_fetched(&mut self, t_ns: u64, p: Progress, out: &mut Vec<Telemetry>) {
        let LogStage::Toc(f) = &self.log_stage else { return };
        match p {
            Progress::None | Progress::Some => {}
            Progress::Failed => {
                if let Fetch::Failed(why) = &f.state {
                    Self::text(t_ns, severity::ERROR, format!("{why}: no log telemetry"), out);
                }
                self.log_stage = LogStage::Off;
                self.begin_params();
            }
            Progress::Done { cached } => {
                let Some(toc) = f.toc().cloned() else { return };
                self.took_toc(&toc, cached);
                self.log_toc = Some(toc);
                self.begin_blocks(t_ns, out);
            }
        }
    }

    /// Count a table, and keep it for the cache if it was fetched.
    fn took_toc(&mut self, toc: &Arc<Toc>, cached: bool) {
        if cached {
            self.stats.toc_cache_hits += 1;
        } else {
            self.cache.insert(toc.clone());
            self.new_tocs.push(toc.clone());
        }
    }

    /// Plan the blocks from the log TOC and send their create requests.
    fn begin_blocks(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) {
        let Some(toc) = self.log_toc.clone() else { return };
        let (planned, missing) = blocks::plan(&toc, self.periods_10ms.0, self.periods_10ms.1);
        if !missing.is_empty() && !self.told_missing {
            self.told_missing = true;
            let text = format!("log variables not in this firmware's TOC, skipped: {}", missing.join(", "));
            Self::text(t_ns, severity::WARNING, text, out);
        }
        let (max_blocks, max_ops) = self.log_limits;
        let ops: usize = planned.iter().map(|b| b.vars.len()).sum();
        if planned.len() > usize::from(max_blocks) || ops > usize::from(max_ops) {
            let text = format!(
                "log: {} blocks of {ops} variables exceed the firmware's {max_blocks} and {max_ops}",
                planned.len()
            );
            Self::text(t_ns, severity::ERROR, text, out);
            self.log_stage = LogStage::Off;
            self.begin_params();
            return;
        }
        self.blocks = planned;
        self.log_stage = if self.blocks.is_empty() { LogStage::Off } else { LogStage::Blocks };
        if self.blocks.is_empty() {
            self.begin_params();
        }
        for i in 0..self.blocks.len() {
            self.push_block_request(i);
        }
    }

    fn push_block_request(&mut self, i: usize) {
        let Some(b) = self.blocks.get(i) else { return };
        if let Some(req) = b.request() {
            let key = Key::LogControl { command: req.command().unwrap_or_default(), block_id: b.id };
            self.push_log(key, &req);
        }
    }

    fn log_control(&mut self, t_ns: u64, command: u8, block_id: u8, result: u8, out: &mut Vec<Telemetry>) {
        if command == LOG_CMD_RESET {
            if self.inflight.answered(Key::LogControl { command, block_id: 0 })
                && matches!(self.log_stage, LogStage::Reset)
            {
                if self.log_toc.is_some() {
                    self.begin_blocks(t_ns, out);
                } else {
                    self.log_stage = LogStage::Toc(TocFetch::start(TocKind::Log, &mut self.inflight));
                }
            }
            return;
        }
        if !self.inflight.answered(Key::LogControl { command, block_id }) {
            return;
        }
        let Some(i) = self.blocks.iter().position(|b| b.id == block_id) else { return };
        let expected = match self.blocks[i].stage {
            Stage::Create => LOG_CMD_CREATE_V2,
            Stage::Append(_) => LOG_CMD_APPEND_V2,
            Stage::Start => LOG_CMD_START,
            Stage::Started | Stage::Failed => return,
        };
        if command != expected {
            return;
        }
        if result == 0 || (command == LOG_CMD_CREATE_V2 && result == EEXIST) {
            self.blocks[i].accepted();
            self.push_block_request(i);
        } else {
            self.blocks[i].stage = Stage::Failed;
            let names: Vec<&str> = self.blocks[i].vars.iter().map(|v| v.0.name()).collect();
            let text = format!("log block {block_id} ({}) refused: errno {result}", names.join(", "));
            Self::text(t_ns, severity::ERROR, text, out);
        }
        if self.blocks.iter().all(|b| matches!(b.stage, Stage::Started | Stage::Failed)) {
            let any = self.blocks.iter().any(|b| b.stage == Stage::Started);
            self.log_stage = if any { LogStage::Running } else { LogStage::Off };
            self.last_data_ns = t_ns;
            self.begin_params();
        }
    }

    fn log_data(&mut self, t_ns: u64, d: &LogData, out: &mut Vec<Telemetry>) {
        let Some(b) =
            self.blocks.iter_mut().find(|b| b.id == d.block_id && matches!(b.stage, Stage::Start | Stage::Started))
        else {
            self.stats.log_dropped += 1;
            return;
        };
        let values = match decode_log_values(&b.types(), &d.data) {
            Ok(v) if b.fresh(d.timestamp_ms) => v,
            _ => {
                self.stats.log_dropped += 1;
                return;
            }
        };
        self.stats.log_packets += 1;
        self.last_data_ns = t_ns;
        let b = b.clone();
        let get = |var| blocks::value_of(&b, &values, var);
        if let (Some(x), Some(y), Some(z), Some(vx), Some(vy), Some(vz)) =
            (get(Var::X), get(Var::Y), get(Var::Z), get(Var::Vx), get(Var::Vy), get(Var::Vz))
        {
            let state = State { pos_world: Vec3::new(x, y, z), vel_world: Vec3::new(vx, vy, vz) };
            out.push(Telemetry::State { t_ns, state });
        }
        if let Some(volts) = get(Var::Vbat) {
            out.push(Telemetry::Battery { t_ns, volts, remaining_pct: None });
        }
        if let Some(v) = get(Var::PmState) {
            self.tracker.pm_state(t_ns, v, out);
        }
        if let Some(v) = get(Var::SupervisorInfo) {
            self.tracker.info(t_ns, v, self.cfg.report_landed, out);
        }
        if let Some(rssi) = get(Var::Rssi) {
            out.push(Telemetry::LinkQuality { t_ns, quality_pct: None, rssi_dbm: Some(-rssi) });
        }
    }

    /// Once the log side is set up the first time: fetch the parameter TOC.
    fn begin_params(&mut self) {
        if matches!(self.param_stage, ParamStage::Waiting) {
            self.param_stage = ParamStage::Toc(TocFetch::start(TocKind::Param, &mut self.inflight));
        }
    }

    pub(super) fn on_param(&mut self, t_ns: u64, resp: ParamResponse, out: &mut Vec<Telemetry>) {
        let progress = match (&mut self.param_stage, resp) {
            (ParamStage::Toc(f), ParamResponse::TocInfo { count, crc }) => {
                f.info(count, crc, &self.cache, &mut self.inflight)
            }
            (ParamStage::Toc(f), ParamResponse::TocItem(item)) => {
                let p = f.item(item, &mut self.inflight);
                if p != Progress::None {
                    self.stats.toc_items_fetched += 1;
                }
                p
            }
            (ParamStage::Toc(f), ParamResponse::NoSuchItem) => f.no_such_item(&mut self.inflight),
            (_, ParamResponse::Write { id, .. }) => {
                self.jobs.written(id, &mut self.inflight);
                return;
            }
            (_, ParamResponse::Read { id, value }) => {
                let value = value.as_deref().map_err(|e| *e);
                if let Some((name, v)) = self.jobs.read(t_ns, id, value, &mut self.inflight, out) {
                    self.param_values.insert(name, v);
                }
                return;
            }
            (_, ParamResponse::ValueUpdated { id, value }) => {
                self.value_updated(id, &value);
                return;
            }
            _ => return,
        };
        let ParamStage::Toc(f) = &self.param_stage else { return };
        match progress {
            Progress::None | Progress::Some => {}
            Progress::Failed => {
                if let Fetch::Failed(why) = &f.state {
                    Self::text(t_ns, severity::ERROR, format!("{why}: no parameters set"), out);
                }
                self.param_stage = ParamStage::Off;
            }
            Progress::Done { cached } => {
                let Some(toc) = f.toc().cloned() else { return };
                self.took_toc(&toc, cached);
                self.param_toc = Some(toc);
                self.param_stage = ParamStage::Jobs;
                self.run_requests(t_ns, out);
            }
        }
    }

    /// The firmware changed a parameter: remember its new value.
    fn value_updated(&mut self, id: u16, bytes: &[u8]) {
        let Some(toc) = &self.param_toc else { return };
        let Some(item) = toc.get(id) else { return };
        if let Some(v) = item.value_type(TocKind::Param).and_then(|ty| Value::from_bytes(ty, bytes).ok()) {
            self.param_values.insert(item.full_name(), v);
        }
    }

    /// Turn the queued parameter requests into jobs, once the parameter TOC is known.
    pub(super) fn run_requests(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) {
        let (ParamStage::Jobs, Some(toc)) = (&self.param_stage, self.param_toc.clone()) else { return };
        let mut missing = Vec::new();
        for (name, value) in std::mem::take(&mut self.requests) {
            if !self.jobs.add(t_ns, &toc, &name, value, &mut self.inflight, out) {
                missing.push(name);
            }
        }
        if !missing.is_empty() {
            let text = format!("parameters not in this firmware's TOC, skipped: {}", missing.join(", "));
            Self::text(t_ns, severity::WARNING, text, out);
        }
    }
}
