//! `skein bench robustness`: the robust controller beside the synchronous one under delay
//! and loss (issue 14). Every case flies SITL drones through the station over the bus of
//! eq. 4.6 (constant or Gaussian delay, independent loss), judged on the plant's ground truth:
//! colliding pairs, closest approach, drones arrived, transition time.

use serde::Serialize;
use skein_log::formation_plots::LineChart;
pub use skein_mpc::Sharing;

use crate::{
    bench::{BenchError, TransitionSpec, bench_config, random_drones, trial_seed},
    config::{BusConfig, FlightConfig},
    sim::run_sim,
};

/// How the delay of a case is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DelayKind {
    /// Every message is delayed by the same number of rounds.
    Constant,
    /// Eq. 4.6 with Table 4.3's spread: the delay plus N(0, 1 round), rounded, at least 0.
    Gaussian,
}

/// A scenario: a config whose drones are flown as they are, or a transition template whose
/// drones are drawn per seed.
#[derive(Debug, Clone)]
pub enum Scenario {
    /// The config's own drones (the poster's ten-drone swap).
    Fixed {
        /// Name in the table.
        name: String,
        /// The flight.
        cfg: FlightConfig,
    },
    /// Random transitions of `agents` drones in Luis & Schoellig's cube.
    Transitions {
        /// Name in the table.
        name: String,
        /// The transition benchmark's template.
        template: FlightConfig,
        /// Drones.
        agents: usize,
    },
}

impl Scenario {
    fn name(&self) -> &str {
        match self {
            Scenario::Fixed { name, .. } | Scenario::Transitions { name, .. } => name,
        }
    }

    /// The flight of one seed, with `bus` and `sharing`, ending at `deadline_s` at the latest.
    fn flight(&self, bus: BusConfig, sharing: Sharing, seed: u64, deadline_s: f64) -> Result<FlightConfig, BenchError> {
        let mut cfg = match self {
            Scenario::Fixed { cfg, .. } => cfg.clone(),
            Scenario::Transitions { template, agents, .. } => {
                let spec = TransitionSpec { deadline_s, ..TransitionSpec::default() };
                let cfg = bench_config(template, &spec);
                let drones = random_drones(&cfg, &spec, *agents, trial_seed(seed, *agents, 0))?;
                cfg.with_drones(drones)?
            }
        };
        if matches!(self, Scenario::Transitions { .. }) && sharing != Sharing::Synchronous {
            super::robust_blocked(&mut cfg.mpc);
        }
        cfg.bus = bus;
        cfg.mpc.robust.sharing = sharing;
        cfg.mission.max_time_s = cfg.mission.max_time_s.max(deadline_s);
        Ok(cfg)
    }
}

/// What to fly.
#[derive(Debug, Clone)]
pub struct RobustnessSpec {
    /// Delays (rounds beyond the synchronous one).
    pub delays: Vec<u32>,
    /// Constant and/or Gaussian.
    pub kinds: Vec<DelayKind>,
    /// Loss probabilities.
    pub losses: Vec<f64>,
    /// Seeds per case: 1..=seeds.
    pub seeds: u64,
    /// Controllers ([`Sharing::Robust`], [`Sharing::Synchronous`]).
    pub controllers: Vec<Sharing>,
    /// Flights at once.
    pub threads: usize,
    /// Longest flight (s): drones that wait for each other arrive later.
    pub deadline_s: f64,
}

/// A case's result over its seeds.
#[derive(Debug, Clone, Serialize)]
pub struct Case {
    /// Scenario name.
    pub scenario: String,
    /// `robust` or `synchronous`.
    pub controller: &'static str,
    /// Delay (rounds).
    pub delay_rounds: u32,
    /// Delay kind.
    pub delay: DelayKind,
    /// Loss probability.
    pub loss: f64,
    /// Seeds flown.
    pub seeds: u64,
    /// Colliding pairs summed over the seeds (closer than r_min, ellipsoidal, ground truth).
    pub collisions: usize,
    /// Closest approach over every seed (m, ellipsoidal).
    pub min_distance_m: f64,
    /// Drones that reached their goals, over all drones of all seeds.
    pub reached_fraction: f64,
    /// Swarm transition time of the seeds in which every drone arrived (s).
    pub transition_time_s: TimeStats,
    /// Seeds in which every drone arrived.
    pub all_arrived: u64,
}

/// Mean and largest of some times.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct TimeStats {
    /// Mean (s).
    pub mean: Option<f64>,
    /// Largest (s).
    pub max: Option<f64>,
}

/// One flight's result.
#[derive(Debug, Clone, Copy)]
struct Flown {
    collisions: usize,
    min_distance_m: f64,
    reached: usize,
    drones: usize,
    transition_s: Option<f64>,
}

/// A case to fly: scenario index, controller, delay, kind, loss.
type CaseKey = (usize, Sharing, u32, DelayKind, f64);

/// Fly every case of `spec` on every scenario, on `spec.threads` threads; `progress(done,
/// total)` after each flight (on the calling thread).
pub fn run(
    scenarios: &[Scenario],
    spec: &RobustnessSpec,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<Case>, BenchError> {
    let mut keys: Vec<CaseKey> = Vec::new();
    for s in 0..scenarios.len() {
        for &c in &spec.controllers {
            for &d in &spec.delays {
                for &k in &spec.kinds {
                    for &l in &spec.losses {
                        keys.push((s, c, d, k, l));
                    }
                }
            }
        }
    }
    let jobs: Vec<(usize, u64)> = (0..keys.len()).flat_map(|c| (1..=spec.seeds).map(move |s| (c, s))).collect();
    let fly = |&(c, seed): &(usize, u64)| fly_one(scenarios, spec, &keys[c], seed);
    let slots = super::run_parallel(&jobs, spec.threads, fly, &mut progress)?;
    let mut flown = vec![Vec::new(); keys.len()];
    for (&(c, _), slot) in jobs.iter().zip(slots) {
        flown[c].push(slot.ok_or(BenchError::Incomplete)?);
    }
    Ok(keys.iter().enumerate().map(|(c, key)| summarise(scenarios, spec, key, &flown[c])).collect())
}

fn fly_one(scenarios: &[Scenario], spec: &RobustnessSpec, key: &CaseKey, seed: u64) -> Result<Flown, BenchError> {
    let &(s, sharing, delay, kind, loss) = key;
    let std = if kind == DelayKind::Gaussian { 1.0 } else { 0.0 };
    let bus = BusConfig { delay_rounds: delay, delay_std_rounds: std, drop_prob: loss, ..BusConfig::default() };
    let cfg = scenarios[s].flight(bus, sharing, seed, spec.deadline_s)?;
    let sim = run_sim(&cfg, seed, Some(1))?;
    let m = &sim.metrics;
    Ok(Flown {
        collisions: m.collisions(),
        min_distance_m: m.min_scaled_distance_m(),
        reached: m.reached(),
        drones: cfg.drones.len(),
        transition_s: m.transition_time_s(),
    })
}

fn summarise(scenarios: &[Scenario], spec: &RobustnessSpec, key: &CaseKey, flown: &[Flown]) -> Case {
    let &(s, sharing, delay_rounds, delay, loss) = key;
    let times: Vec<f64> = flown.iter().filter_map(|f| f.transition_s).collect();
    let drones: usize = flown.iter().map(|f| f.drones).sum();
    Case {
        scenario: scenarios[s].name().to_string(),
        controller: if sharing == Sharing::Synchronous { "synchronous" } else { "robust" },
        delay_rounds,
        delay,
        loss,
        seeds: spec.seeds,
        collisions: flown.iter().map(|f| f.collisions).sum(),
        min_distance_m: flown.iter().map(|f| f.min_distance_m).fold(f64::INFINITY, f64::min),
        reached_fraction: flown.iter().map(|f| f.reached).sum::<usize>() as f64 / drones.max(1) as f64,
        transition_time_s: TimeStats {
            mean: (!times.is_empty()).then(|| times.iter().sum::<f64>() / times.len() as f64),
            max: times.iter().copied().reduce(f64::max),
        },
        all_arrived: times.len() as u64,
    }
}

/// A plotted line: its label, closest approach and fraction arrived against the delay.
type Line = (String, Vec<(f64, f64)>, Vec<(f64, f64)>);

/// The plots: per scenario and delay kind, the closest approach against the delay, one line
/// per controller and loss, and the same for the fraction of drones arrived.
pub fn charts(cases: &[Case]) -> Vec<LineChart> {
    let mut groups: Vec<(String, DelayKind)> = Vec::new();
    for c in cases {
        if !groups.iter().any(|(s, k)| *s == c.scenario && *k == c.delay) {
            groups.push((c.scenario.clone(), c.delay));
        }
    }
    let mut out = Vec::new();
    for (scenario, kind) in groups {
        let of = |c: &&Case| c.scenario == scenario && c.delay == kind;
        let mut lines: Vec<Line> = Vec::new();
        for c in cases.iter().filter(of) {
            let label = format!("{}, loss {:.0} %", c.controller, c.loss * 100.0);
            let i = lines.iter().position(|l| l.0 == label).unwrap_or_else(|| {
                lines.push((label, Vec::new(), Vec::new()));
                lines.len() - 1
            });
            lines[i].1.push((f64::from(c.delay_rounds), c.min_distance_m));
            lines[i].2.push((f64::from(c.delay_rounds), c.reached_fraction));
        }
        let kind_name = if kind == DelayKind::Gaussian { "gaussian" } else { "constant" };
        let chart = |what: &str, y_desc: &str, pick: fn(&Line) -> Vec<(f64, f64)>| LineChart {
            file: format!("{scenario}_{kind_name}_{what}"),
            caption: format!("{scenario}, {kind_name} delay: {y_desc}"),
            x_desc: "delay (rounds of 0.2 s)".into(),
            y_desc: y_desc.into(),
            series: lines.iter().map(|l| (l.0.clone(), pick(l))).collect(),
            y_range: None,
        };
        out.push(chart("min_distance", "closest approach (m)", |l| l.1.clone()));
        out.push(chart("reached", "fraction of drones arrived", |l| l.2.clone()));
    }
    out
}

/// Write [`charts`] of `cases` into `dir` (PNG and SVG); returns the files written.
pub fn write_plots(cases: &[Case], dir: &std::path::Path) -> Result<Vec<std::path::PathBuf>, BenchError> {
    Ok(skein_log::formation_plots::write_line_charts(&charts(cases), dir)?)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use skein_types::ellipsoidal_distance;

    fn closest_start(cfg: &FlightConfig) -> f64 {
        let mut closest = f64::INFINITY;
        for (i, a) in cfg.drones.iter().enumerate() {
            for b in &cfg.drones[i + 1..] {
                closest = closest.min(ellipsoidal_distance(&(a.start_world - b.start_world), cfg.mpc.z_scale));
            }
        }
        closest
    }

    #[test]
    fn transitions_start_the_tracking_margin_outside_r_min_as_the_transition_benchmark() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/bench/transitions.toml");
        let template = FlightConfig::load_template(std::path::Path::new(path)).unwrap();
        let scenario = Scenario::Transitions { name: "t".into(), template: template.clone(), agents: 20 };
        let mut ours = f64::INFINITY;
        for seed in 1..=10 {
            let cfg = scenario.flight(BusConfig::default(), Sharing::Robust, seed, 60.0).unwrap();
            ours = ours.min(closest_start(&cfg));
            let spec = TransitionSpec::default();
            let bench = bench_config(&template, &spec);
            let drones = random_drones(&bench, &spec, 20, trial_seed(seed, 20, 0)).unwrap();
            let starts = |d: &[crate::config::DroneConfig]| d.iter().map(|d| d.start_world).collect::<Vec<_>>();
            assert_eq!(starts(&cfg.drones), starts(&drones), "seed {seed}: the benchmark's first trial");
        }
        let p = &template.mpc;
        assert!(ours > p.r_plan_m(), "closest start {ours} (r_plan {})", p.r_plan_m());
    }
}
