//! The station's client of a Crazyflie's log and parameter subsystems: pure (bytes in, bytes
//! out, time as an argument), driven by a transport's `poll`.
//!
//! On connection it resets the log subsystem (every block deleted, as cflib does), fetches
//! the log TOC, creates and starts two log blocks (the state estimate, and the status:
//! battery, power state, supervisor bitfield, radio RSSI), then fetches the parameter TOC and
//! sets the configured parameters (write, read back). A TOC whose CRC is in the
//! [`TocCache`] is not fetched again. Unanswered requests are sent again (200 ms, doubling to
//! 1 s); at most [`TelemetryConfig::window`] travel at once. If log data stops for longer than
//! [`stale_ns`] (the firmware deletes every block when its radio has heard nothing for 1 s),
//! the blocks are set up again.
//!
//! What comes back becomes [`Telemetry`]: `State` (the on-board estimate, world frame),
//! `Battery` (`pm.vbat`), `Status` (armed from `supervisor.info`), `LinkQuality` (`radio.rssi`)
//! and `Text` (power state changes, tumbled/locked/crashed, parameters set, variables or
//! parameters this firmware does not have, requests unanswered).

mod blocks;
mod fetch;
mod handling;
mod inflight;
mod params;
mod status;
#[cfg(test)]
mod tests;

use std::{collections::HashMap, sync::Arc};

pub use status::{INFO_ARMED, INFO_CRASHED, INFO_FLYING, INFO_LOCKED, INFO_TUMBLED};

use self::{
    blocks::{Block, Stage, Var},
    fetch::TocFetch,
    inflight::{InFlight, Key},
    params::ParamJobs,
    status::{StatusTracker, severity},
};
use super::{LOG_CMD_RESET, LogRequest, PORT_LOG, PORT_PARAM, Toc, TocCache, Value, encode_log_request, port_of};
use crate::Telemetry;

/// `EEXIST`: a create for a block id that exists (accepted as done, as cflib does).
const EEXIST: u8 = 17;
/// Attempts of one request after which the client says the drone does not answer.
const QUIET_ATTEMPTS: u32 = 10;
/// Log data missing for at least this long (ns) restarts the blocks.
const MIN_STALE_NS: u64 = 1_000_000_000;

/// What the client asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct TelemetryConfig {
    /// Period of the state block (`stateEstimate`), ms: a multiple of 10 in 10..=2540.
    pub state_period_ms: u16,
    /// Period of the status block (battery, power state, supervisor, RSSI), ms: a multiple
    /// of 10 in 10..=2540.
    pub status_period_ms: u16,
    /// Parameters to set at connection, by full name (`stabilizer.estimator`), each written
    /// then read back.
    pub params: Vec<(String, f64)>,
    /// Requests travelling at once (TOC items are fetched this many at a time).
    pub window: usize,
    /// Wait before a request is first sent again (ns).
    pub retry_ns: u64,
    /// Report `landed` in [`Telemetry::Status`] as "not flying" from `supervisor.info`. Off by
    /// default: the firmware clears its flying bit 2 s after the thrust went idle, so it lags
    /// a touchdown seen by mocap by about 2 s.
    pub report_landed: bool,
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        Self {
            state_period_ms: 50,
            status_period_ms: 200,
            params: Vec::new(),
            window: 8,
            retry_ns: 200_000_000,
            report_landed: false,
        }
    }
}

/// A configuration the client cannot run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TelemetryError {
    /// A log period that is not a multiple of 10 ms in 10..=2540 ms.
    #[error("{field} = {ms} ms: must be a multiple of 10 in 10..=2540")]
    Period {
        /// The field.
        field: &'static str,
        /// Its value (ms).
        ms: u16,
    },
}

/// What [`TelemetryClient::handle`] made of a packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Incoming {
    /// Not a log or parameter packet: the transport's business.
    Other,
    /// Taken in.
    Used,
    /// A log or parameter packet that did not decode.
    Rejected,
}

/// Counters of one client.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TelemetryStats {
    /// Packets the client sent (requests and their retries).
    pub packets_sent: u64,
    /// Of which TOC requests (info and items; the cache saves these).
    pub toc_packets_sent: u64,
    /// Packets sent again for want of an answer.
    pub retries: u64,
    /// TOC items fetched.
    pub toc_items_fetched: u64,
    /// Tables taken from the cache.
    pub toc_cache_hits: u64,
    /// Log data packets taken in.
    pub log_packets: u64,
    /// Log data packets dropped: unknown block, wrong length, older than the last.
    pub log_dropped: u64,
    /// Log or parameter packets that did not decode.
    pub rejected: u64,
    /// Times the log blocks were set up again after the data stopped.
    pub restarts: u64,
    /// First transmit (station time, ns).
    pub started_ns: Option<u64>,
    /// When log blocks and parameters were first all set up (or given up), ns.
    pub ready_ns: Option<u64>,
}

/// Where the log side is.
#[derive(Debug)]
enum LogStage {
    /// The reset is out.
    Reset,
    /// The TOC is being fetched.
    Toc(TocFetch),
    /// Blocks are being created and started.
    Blocks,
    /// Blocks run.
    Running,
    /// Nothing to log (no variable, refused, failed).
    Off,
}

/// Where the parameter side is.
#[derive(Debug)]
enum ParamStage {
    /// Waiting for the log side's first setup.
    Waiting,
    /// The TOC is being fetched.
    Toc(TocFetch),
    /// Setting and reading parameters.
    Jobs,
    /// No parameter TOC.
    Off,
}

/// The client (see the module documentation).
#[derive(Debug)]
pub struct TelemetryClient {
    cfg: TelemetryConfig,
    /// The state and status periods, 10 ms units.
    periods_10ms: (u8, u8),
    cache: TocCache,
    new_tocs: Vec<Arc<Toc>>,
    inflight: InFlight,
    log_stage: LogStage,
    log_toc: Option<Arc<Toc>>,
    log_limits: (u8, u8),
    blocks: Vec<Block>,
    last_data_ns: u64,
    param_stage: ParamStage,
    param_toc: Option<Arc<Toc>>,
    jobs: ParamJobs,
    requests: Vec<(String, Option<f64>)>,
    param_values: HashMap<String, Value>,
    tracker: StatusTracker,
    stats: TelemetryStats,
    warned_quiet: bool,
    told_missing: bool,
}

/// How long log data may be missing (ns) before the blocks are set up again: five periods of
/// the slowest block, at least 1 s.
pub fn stale_ns(cfg: &TelemetryConfig) -> u64 {
    let slowest_ms = u64::from(cfg.state_period_ms.max(cfg.status_period_ms));
    (5 * slowest_ms * 1_000_000).max(MIN_STALE_NS)
}

fn period_10ms(field: &'static str, ms: u16) -> Result<u8, TelemetryError> {
    if ms.is_multiple_of(10) && (10..=2540).contains(&ms) {
        u8::try_from(ms / 10).map_err(|_| TelemetryError::Period { field, ms })
    } else {
        Err(TelemetryError::Period { field, ms })
    }
}

impl TelemetryClient {
    /// A client that will ask for `cfg`, knowing the tables in `cache`.
    ///
    /// # Errors
    /// [`TelemetryError::Period`] for a period the firmware cannot run.
    pub fn new(cfg: TelemetryConfig, cache: TocCache) -> Result<Self, TelemetryError> {
        let periods_10ms = (
            period_10ms("state_period_ms", cfg.state_period_ms)?,
            period_10ms("status_period_ms", cfg.status_period_ms)?,
        );
        let requests = cfg.params.iter().map(|(n, v)| (n.clone(), Some(*v))).collect();
        Ok(Self {
            periods_10ms,
            inflight: InFlight::new(cfg.window, cfg.retry_ns),
            cfg,
            cache,
            new_tocs: Vec::new(),
            log_stage: LogStage::Reset,
            log_toc: None,
            log_limits: (0, 0),
            blocks: Vec::new(),
            last_data_ns: 0,
            param_stage: ParamStage::Waiting,
            param_toc: None,
            jobs: ParamJobs::default(),
            requests,
            param_values: HashMap::new(),
            tracker: StatusTracker::default(),
            stats: TelemetryStats::default(),
            warned_quiet: false,
            told_missing: false,
        })
    }

    /// Counters so far.
    pub fn stats(&self) -> TelemetryStats {
        self.stats
    }

    /// Log blocks and parameters are set up (or given up).
    pub fn is_ready(&self) -> bool {
        self.stats.ready_ns.is_some()
    }

    /// The log TOC, once known.
    pub fn log_toc(&self) -> Option<&Arc<Toc>> {
        self.log_toc.as_ref()
    }

    /// The parameter TOC, once known.
    pub fn param_toc(&self) -> Option<&Arc<Toc>> {
        self.param_toc.as_ref()
    }

    /// The tables known (those it was given and those it fetched).
    pub fn cache(&self) -> &TocCache {
        &self.cache
    }

    /// Tables fetched since the last call, for a transport to persist.
    pub fn take_new_tocs(&mut self) -> Vec<Arc<Toc>> {
        std::mem::take(&mut self.new_tocs)
    }

    /// The last value read of parameter `name` (`group.name`).
    pub fn param_value(&self, name: &str) -> Option<Value> {
        self.param_values.get(name).copied()
    }

    /// Whether a started block carries `radio.rssi`.
    pub fn logs_rssi(&self) -> bool {
        self.blocks.iter().any(|b| b.stage == Stage::Started && b.vars.iter().any(|v| v.0 == Var::Rssi))
    }

    /// Set parameter `name` to `value` (written, then read back, reported as a text) once the
    /// parameter TOC is known.
    pub fn set_param(&mut self, name: &str, value: f64) {
        self.requests.push((name.to_string(), Some(value)));
    }

    /// Read parameter `name` once the parameter TOC is known (reported as a text, then
    /// [`TelemetryClient::param_value`]).
    pub fn read_param(&mut self, name: &str) {
        self.requests.push((name.to_string(), None));
    }

    /// The packets to send at `t_ns` (new requests, and those unanswered past their deadline)
    /// into `packets`; what there is to tell into `out`.
    pub fn transmit(&mut self, t_ns: u64, packets: &mut Vec<Vec<u8>>, out: &mut Vec<Telemetry>) {
        if self.stats.started_ns.is_none() {
            self.stats.started_ns = Some(t_ns);
            self.push_log(Key::LogControl { command: LOG_CMD_RESET, block_id: 0 }, &LogRequest::Reset);
        }
        if matches!(self.log_stage, LogStage::Running) && t_ns.saturating_sub(self.last_data_ns) > stale_ns(&self.cfg) {
            self.restart_blocks(t_ns, out);
        }
        self.run_requests(t_ns, out);
        let sends = self.inflight.transmit(t_ns, packets);
        self.stats.packets_sent += sends.packets;
        self.stats.toc_packets_sent += sends.toc;
        self.stats.retries += sends.retries;
        if sends.max_attempts >= QUIET_ATTEMPTS && !self.warned_quiet {
            self.warned_quiet = true;
            let text = format!("log/param: no answer after {QUIET_ATTEMPTS} tries; still asking");
            out.push(Telemetry::Text { t_ns, severity: severity::WARNING, text });
        }
    }

    /// Take in one packet from the drone, received at `t_ns`; telemetry into `out`.
    pub fn handle(&mut self, t_ns: u64, packet: &[u8], out: &mut Vec<Telemetry>) -> Incoming {
        let Some(&hdr) = packet.first() else { return Incoming::Other };
        let used = match port_of(hdr) {
            PORT_LOG => super::decode_log_response(packet).map(|r| self.on_log(t_ns, r, out)),
            PORT_PARAM => super::decode_param_response(packet).map(|r| self.on_param(t_ns, r, out)),
            _ => return Incoming::Other,
        };
        if used.is_err() {
            self.stats.rejected += 1;
            return Incoming::Rejected;
        }
        self.check_ready(t_ns);
        Incoming::Used
    }

    fn push_log(&mut self, key: Key, req: &LogRequest) {
        if let Ok(packet) = encode_log_request(req) {
            self.inflight.push(key, packet);
        }
    }

    fn check_ready(&mut self, t_ns: u64) {
        let log_done = matches!(self.log_stage, LogStage::Running | LogStage::Off);
        let param_done = match self.param_stage {
            ParamStage::Jobs => self.jobs.is_done(),
            ParamStage::Off => true,
            _ => false,
        };
        if log_done && param_done && self.stats.ready_ns.is_none() {
            self.stats.ready_ns = Some(t_ns);
        }
    }

    /// Log data stopped: reset the log subsystem and set the same blocks up again.
    fn restart_blocks(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) {
        self.stats.restarts += 1;
        self.inflight.cancel(|k| matches!(k, Key::LogControl { .. }));
        for b in &mut self.blocks {
            b.stage = Stage::Create;
            b.last_timestamp_ms = None;
        }
        self.log_stage = LogStage::Reset;
        self.last_data_ns = t_ns;
        self.push_log(Key::LogControl { command: LOG_CMD_RESET, block_id: 0 }, &LogRequest::Reset);
        let text = format!("log data stopped for {:.1} s: log blocks set up again", stale_ns(&self.cfg) as f64 * 1e-9);
        out.push(Telemetry::Text { t_ns, severity: severity::NOTICE, text });
    }

    fn text(t_ns: u64, severity: u8, text: String, out: &mut Vec<Telemetry>) {
        out.push(Telemetry::Text { t_ns, severity, text });
    }
}
