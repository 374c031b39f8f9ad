//! `skein bench faults`: how fast the station answers a fault.
//!
//! A lab config (by default `configs/sim/lab-4.toml`, its mocap in-process) is flown in SITL
//! again and again with one fault whose onset sweeps the link tick's phase (each onset 7.37 ms
//! later than the last): a 1 s mocap dropout of the second drone (rungs: hold, then land blind)
//! and a 1 s link loss of the third (rung: lost). For each rung it measures the time from the
//! threshold crossing (the mocap `mocap_hold_s` / `mocap_land_s` old, the link
//! `link_timeout_s` silent: the supervisor's `Transition::trigger_ns`) to the transition, which
//! is also when the first command that answers it goes out: the station runs each state's entry
//! (a hold plan streamed at that tick, a landing command, the neighbours' obstacle) at the
//! transition itself. The target is one link tick.

use serde::Serialize;
use skein_metrics::percentile;
use skein_supervisor::{DroneState, Reason};

use crate::{
    config::{FlightConfig, MocapKind},
    sim::{SimError, run_sim},
};

/// First onset (s of simulated time): the swarm flies its mission by then.
const FIRST_ONSET_S: f64 = 6.5;
/// Step between onsets (s): not a divisor of the tick, so onsets sweep its phase.
const ONSET_STEP_S: f64 = 0.00737;

/// One rung's reaction times.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RungLatency {
    /// The fault (`mocap dropout`, `link loss`).
    pub fault: String,
    /// The state the rung enters (`holding`).
    pub rung: String,
    /// Its threshold (s after the fault's onset).
    pub threshold_s: f64,
    /// Flights in which the rung was taken.
    pub count: usize,
    /// Threshold to first answering command: median, 99th percentile and worst (ms).
    pub median_ms: f64,
    /// 99th percentile (ms).
    pub p99_ms: f64,
    /// Worst (ms).
    pub max_ms: f64,
}

/// The benchmark's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultBench {
    /// The link tick (ms): the target.
    pub tick_ms: f64,
    /// Per rung.
    pub rungs: Vec<RungLatency>,
}

/// A rung to time: the state it enters, why, and its threshold in the config (s).
type Rung = (DroneState, Reason, fn(&FlightConfig) -> f64);

/// A fault to inject, the drone it hits, and the rungs to time.
struct Case {
    fault: &'static str,
    sitl: fn(f64) -> String,
    drone: usize,
    rungs: &'static [Rung],
}

const CASES: [Case; 2] = [
    Case {
        fault: "mocap dropout",
        sitl: |at| format!("mocap_faults = [{{ kind = \"dropout\", body = \"cf2\", at_s = {at}, duration_s = 1.0 }}]"),
        drone: 1,
        rungs: &[
            (DroneState::Holding, Reason::MocapStale, |c| c.safety.mocap_hold_s),
            (DroneState::EmergencyLanding, Reason::MocapStale, |c| c.safety.mocap_land_s),
        ],
    },
    Case {
        fault: "link loss",
        sitl: |at| format!("link_faults = [{{ body = \"cf3\", at_s = {at}, duration_s = 1.0 }}]"),
        drone: 2,
        rungs: &[(DroneState::Lost, Reason::LinkLost, |c| c.safety.link_timeout_s)],
    },
];

/// `template` with its mocap in-process and `sitl` added to its `[sitl]` table.
fn with_fault(template: &FlightConfig, sitl: &str) -> Result<FlightConfig, SimError> {
    let mut cfg = template.clone();
    cfg.mocap.kind = MocapKind::Sitl;
    cfg.mocap.server = None;
    cfg.mocap.up = None;
    let table: toml::Table = toml::from_str(sitl).map_err(|e| SimError::Setup(e.to_string()))?;
    let mut sitl_cfg = toml::Table::try_from(&cfg.sitl).map_err(|e| SimError::Setup(e.to_string()))?;
    sitl_cfg.extend(table);
    cfg.sitl = sitl_cfg.try_into().map_err(|e: toml::de::Error| SimError::Setup(e.to_string()))?;
    Ok(cfg)
}

/// Fly `onsets` flights per fault; `progress(done, total)` after each.
pub fn run(
    template: &FlightConfig,
    onsets: usize,
    mut progress: impl FnMut(usize, usize),
) -> Result<FaultBench, SimError> {
    let total = onsets * CASES.len();
    let mut done = 0;
    let mut rungs = Vec::new();
    for case in &CASES {
        let mut ms: Vec<Vec<f64>> = vec![Vec::new(); case.rungs.len()];
        for k in 0..onsets {
            let at = FIRST_ONSET_S + k as f64 * ONSET_STEP_S;
            let out = run_sim(&with_fault(template, &(case.sitl)(at))?, 1, None)?;
            for (r, (state, reason, _)) in case.rungs.iter().enumerate() {
                let tr = out
                    .report
                    .transitions
                    .iter()
                    .find(|(i, t)| *i == case.drone && t.to == *state && t.reason == *reason);
                if let Some((_, t)) = tr {
                    ms[r].push(t.t_ns.saturating_sub(t.trigger_ns) as f64 * 1e-6);
                }
            }
            done += 1;
            progress(done, total);
        }
        for (r, (state, _, threshold)) in case.rungs.iter().enumerate() {
            let v = &mut ms[r];
            v.sort_by(f64::total_cmp);
            rungs.push(RungLatency {
                fault: case.fault.into(),
                rung: state.as_str().replace('_', " "),
                threshold_s: threshold(template),
                count: v.len(),
                median_ms: percentile(v, 50.0),
                p99_ms: percentile(v, 99.0),
                max_ms: v.last().copied().unwrap_or(0.0),
            });
        }
    }
    Ok(FaultBench { tick_ms: 1e3 / template.link.setpoint_rate_hz, rungs })
}
