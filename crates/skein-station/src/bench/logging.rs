//! `skein bench logging`: what a flight log costs, in disk and in flight-loop time.
//!
//! A swarm of N drones in a grid 1 m apart flies 1 m along +x (a wave: every drone moves,
//! neighbours stay clear) in SITL with a log, full and lean ([`LogDetail`]). Reported: MB of log per drone-minute of flight,
//! and the wall time the flight loop spent in the recorder per round (encoding, compression,
//! writing), measured around each observer call.

use std::{
    path::{Path, PathBuf},
    sync::Arc,
    time::Instant,
};

use serde::Serialize;
use skein_link::LinkUri;
use skein_mpc::Plan;
use skein_supervisor::Transition;
use skein_types::{Setpoint, State, Vec3};

use crate::{
    config::{DroneConfig, FlightConfig},
    flightlog::{FlightLog, LogDetail},
    observer::{EventLevel, FlightObserver, RoundView},
    sim::{SimError, SitlRig},
    swarm::FlightReport,
};

/// Results for one swarm size.
#[derive(Debug, Clone, Serialize)]
pub struct LoggingCost {
    /// Drones.
    pub agents: usize,
    /// What the log kept: `full` or `lean` ([`LogDetail`]).
    pub detail: &'static str,
    /// Simulated flight time (s).
    pub flight_s: f64,
    /// Log size (bytes).
    pub bytes: u64,
    /// Messages written.
    pub messages: u64,
    /// Log size per drone-minute (MB, 10^6 bytes).
    pub mb_per_drone_minute: f64,
    /// Rounds flown.
    pub rounds: u64,
    /// Mean recorder time per round, link ticks included (us).
    pub log_us_per_round: f64,
    /// Mean controller step time (us), for scale.
    pub step_us_mean: f64,
}

/// Errors of the benchmark.
#[derive(Debug, thiserror::Error)]
pub enum LoggingBenchError {
    /// The flight failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The generated config or the log failed.
    #[error("{0}")]
    Other(String),
}

/// Measure the cost of logging a wave flight of each size in `agents`, full and lean, logs
/// written in `dir`.
pub fn run_logging(
    template: &FlightConfig,
    agents: &[usize],
    dir: &Path,
) -> Result<Vec<LoggingCost>, LoggingBenchError> {
    let cases = agents.iter().flat_map(|&n| [(n, LogDetail::Full), (n, LogDetail::Lean)]);
    cases.map(|(n, detail)| one(template, n, detail, dir)).collect()
}

fn one(template: &FlightConfig, n: usize, detail: LogDetail, dir: &Path) -> Result<LoggingCost, LoggingBenchError> {
    let name = match detail {
        LogDetail::Full => "full",
        LogDetail::Lean => "lean",
    };
    let side = (n as f64).sqrt().ceil() as usize;
    let mut cfg = template.clone();
    cfg.mpc.workspace_min = Vec3::new(-1.0, -1.0, 0.2);
    cfg.mpc.workspace_max = Vec3::new(side as f64 + 1.0, side as f64, 2.0);
    let drones = (0..n)
        .map(|i| {
            let start = Vec3::new((i % side) as f64, (i / side) as f64, 1.0);
            DroneConfig {
                name: format!("cf{}", i + 1),
                uri: LinkUri::Sitl { name: format!("cf{}", i + 1) },
                start_world: start,
                goal_world: start + Vec3::new(1.0, 0.0, 0.0),
                rigid_body: Arc::from(format!("cf{}", i + 1)),
            }
        })
        .collect();
    let cfg = cfg.with_drones(drones).map_err(|e| LoggingBenchError::Other(e.to_string()))?;
    let path: PathBuf = dir.join(format!("logging-{n}-{name}.mcap"));
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().map_err(SimError::from)?;
    let (out, messages, timed) = rt.block_on(async {
        let rig = SitlRig::new(&cfg, 1)?;
        let rec = FlightLog::new(&cfg, 1).with_detail(detail).with_truth(rig.sitl.clone());
        let rec = rec.with_file(&path).map_err(SimError::from)?;
        let mut timed = Timed { inner: rec, us: 0.0 };
        let out = rig.fly_observed(&cfg, 1, &mut timed).await?;
        let messages = timed.inner.finish(&out.summary, &out.report).map_err(SimError::from)?;
        Ok::<_, SimError>((out, messages, timed.us))
    })?;
    let bytes = std::fs::metadata(&path).map_err(|e| LoggingBenchError::Other(e.to_string()))?.len();
    let flight_s = out.summary.sim_time_s;
    let rounds = out.report.rounds.max(1);
    let steps = &out.report.step_us;
    Ok(LoggingCost {
        agents: n,
        detail: name,
        flight_s,
        bytes,
        messages,
        mb_per_drone_minute: bytes as f64 / 1e6 / (n as f64 * flight_s / 60.0),
        rounds,
        log_us_per_round: timed / rounds as f64,
        step_us_mean: steps.iter().sum::<f64>() / steps.len().max(1) as f64,
    })
}

/// Times every call into the wrapped observer.
struct Timed<O> {
    inner: O,
    us: f64,
}

impl<O> Timed<O> {
    fn time<R>(&mut self, f: impl FnOnce(&mut O) -> R) -> R {
        let t = Instant::now();
        let r = f(&mut self.inner);
        self.us += t.elapsed().as_secs_f64() * 1e6;
        r
    }
}

impl<O: FlightObserver> FlightObserver for Timed<O> {
    fn on_start(&mut self, t0_ns: u64, hold_plans: &[Arc<Plan>]) {
        self.time(|o| o.on_start(t0_ns, hold_plans));
    }
    fn on_round(&mut self, round: &RoundView<'_>) {
        self.time(|o| o.on_round(round));
    }
    fn on_transition(&mut self, drone: usize, transition: &Transition) {
        self.time(|o| o.on_transition(drone, transition));
    }
    fn on_telemetry(&mut self, drone: usize, telemetry: &skein_link::Telemetry) {
        self.time(|o| o.on_telemetry(drone, telemetry));
    }
    fn on_tick(&mut self, t_ns: u64, setpoints: &[Option<Setpoint>], estimates: &[Option<State>]) {
        self.time(|o| o.on_tick(t_ns, setpoints, estimates));
    }
    fn on_event(&mut self, t_ns: u64, level: EventLevel, source: &str, message: &str) {
        self.time(|o| o.on_event(t_ns, level, source, message));
    }
    fn on_goal(&mut self, t_ns: u64, drone: usize, goal_world: Option<skein_types::Vec3>) {
        self.time(|o| o.on_goal(t_ns, drone, goal_world));
    }
    fn on_formation(&mut self, records: &crate::formation_log::FormationRecords) {
        self.time(|o| o.on_formation(records));
    }
    fn on_end(&mut self, report: &FlightReport) {
        self.time(|o| o.on_end(report));
    }
}
