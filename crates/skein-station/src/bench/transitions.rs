//! `skein bench transitions`: Luis & Schoellig's random point-to-point benchmark (RA-L 2019).
//!
//! N drones get random starts and goals in a cube of side 1.5874 m (4 m^3, floor at 0.2 m),
//! drawn by rejection sampling so that no two are closer than the planning radius r_min +
//! margin under the downwash ellipsoid (theirs: r_min). A trial succeeds when every drone is
//! within 0.01 m of its goal before the deadline (20 s unless asked otherwise),
//! no pair came closer than r_min, and no drone left the cube; all judged on the SITL
//! plant's ground truth at 500 Hz, not on the plans. [`TransitionSpec::luis_vukosavljev`] is
//! the online setting of Luis, Vukosavljev & Schoellig (RA-L 2020) in the same terms.

use std::{collections::BTreeMap, sync::Arc};

use rand::{Rng, RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use serde::Serialize;
use skein_link::LinkUri;
use skein_metrics::QpStats;
use skein_types::{Vec3, ellipsoidal_distance};

use crate::{
    config::{ConfigError, DroneConfig, FlightConfig},
    sim::{SimError, run_sim},
};

/// The benchmark's fixed geometry ([`Default`]: Luis & Schoellig's cube).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransitionSpec {
    /// Room size along x, y, z (m), centred on the origin in x and y.
    pub room_m: [f64; 3],
    /// Room floor (m).
    pub floor_m: f64,
    /// r_min (m) instead of the controller template's, if set.
    pub r_min_m: Option<f64>,
    /// Starts and goals are drawn this far inside the walls (m), so that tracking error at
    /// a start on the wall does not count as leaving the workspace.
    pub wall_clearance_m: f64,
    /// Deadline (s).
    pub deadline_s: f64,
    /// Arrival tolerance (m).
    pub goal_tol_m: f64,
}

impl Default for TransitionSpec {
    fn default() -> Self {
        Self {
            room_m: [1.5874; 3],
            floor_m: 0.2,
            r_min_m: None,
            wall_clearance_m: 0.05,
            deadline_s: 20.0,
            goal_tol_m: 0.01,
        }
    }
}

impl TransitionSpec {
    /// Luis, Vukosavljev & Schoellig's online setting (RA-L 2020): a 3 x 3 x 2 m room,
    /// r_min 0.3 m (the template's downwash ellipsoid, z scale 2, is theirs too).
    pub fn luis_vukosavljev() -> Self {
        Self { room_m: [3.0, 3.0, 2.0], r_min_m: Some(0.3), ..Self::default() }
    }
}

/// Results for one swarm size.
#[derive(Debug, Clone, Serialize)]
pub struct SizeResult {
    /// Trials run.
    pub trials: usize,
    /// Fraction that succeeded.
    pub success_rate: f64,
    /// Mean transition time of successful trials (s).
    pub transition_time_mean_s: Option<f64>,
    /// Standard deviation of those (s).
    pub transition_time_std_s: Option<f64>,
    /// Controller time summed over every step of every trial (s).
    pub compute_time_total_s: f64,
    /// Controller time per trial, mean (s).
    pub compute_time_per_trial_s: f64,
    /// Controller step timing over all trials.
    pub qp: QpStats,
    /// Failures by cause.
    pub failures: Failures,
}

/// Why trials failed (a trial may count in several).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Failures {
    /// Not every drone arrived before the deadline.
    pub not_arrived: usize,
    /// Some pair came closer than r_min.
    pub collision: usize,
    /// Some drone left the cube.
    pub left_workspace: usize,
    /// Collisions whose plans gave up more than the tracking margin (near-term collision
    /// slack above `margin_m`): the controller planned them.
    pub collision_planned: usize,
    /// Collisions with less slack than that: tracking error used up the margin.
    pub collision_tracking: usize,
    /// Trials without a collision where, at the deadline, some drone was more than
    /// [`FAR_FROM_GOAL_M`] from its goal (jammed or detouring).
    pub not_arrived_far: usize,
    /// Trials without a collision where every drone was within [`FAR_FROM_GOAL_M`] of its
    /// goal but some not within the tolerance (still settling, jostled by the last ones).
    pub not_arrived_near: usize,
    /// Trials in which some QP gave no usable solution (infeasible or failed).
    pub failed_solves: usize,
}

/// Beyond this distance from its goal at the deadline a drone counts as far (m).
pub const FAR_FROM_GOAL_M: f64 = 0.1;

impl Failures {
    /// Count one trial's failures; whether it had any.
    fn count(&mut self, sim: &crate::sim::SimOutcome, goals: &[Vec3], arrived: bool, margin_m: f64) -> bool {
        let m = &sim.metrics;
        let (collided, left) = (m.collisions() > 0, m.workspace_violations() > 0);
        self.not_arrived += usize::from(!arrived);
        self.collision += usize::from(collided);
        self.left_workspace += usize::from(left);
        let planned = sim.report.max_slack_m > margin_m;
        self.collision_planned += usize::from(collided && planned);
        self.collision_tracking += usize::from(collided && !planned);
        if !arrived && !collided {
            let far = sim.final_pos_world.iter().zip(goals).any(|(p, g)| (p - g).norm() > FAR_FROM_GOAL_M);
            self.not_arrived_far += usize::from(far);
            self.not_arrived_near += usize::from(!far);
        }
        let o = sim.report.outcomes;
        self.failed_solves += usize::from(o.keep_previous + o.brake > 0);
        !arrived || collided || left
    }
}

/// Errors of the benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A generated config was invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A flight failed to run.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The cube cannot hold that many drones r_plan (r_min + margin) apart.
    #[error("could not place {0} drones r_min + margin apart in the cube")]
    Crowded(usize),
    /// Goals could not be given out.
    #[error("assignment: {0}")]
    Assign(String),
    /// A flight of a parallel run was left without a result.
    #[error("a benchmark flight was left without a result")]
    Incomplete,
    /// A benchmark file could not be written or read.
    #[error("benchmark file")]
    Log(#[from] skein_log::LogError),
}

/// Run `trials` trials for each size in `agents`; `progress(done, total)` after each trial.
pub fn run_transitions(
    template: &FlightConfig,
    spec: &TransitionSpec,
    agents: &[usize],
    trials: usize,
    seed: u64,
    mut progress: impl FnMut(usize, usize),
) -> Result<BTreeMap<usize, SizeResult>, BenchError> {
    let cfg = bench_config(template, spec);
    let total = agents.len() * trials;
    let mut out = BTreeMap::new();
    let mut done = 0;
    for &n in agents {
        let (mut ok_times, mut steps, mut failures) = (Vec::new(), Vec::new(), Failures::default());
        let mut compute_s = 0.0;
        for trial in 0..trials {
            let trial_seed = trial_seed(seed, n, trial);
            let flight = cfg.with_drones(random_drones(&cfg, spec, n, trial_seed)?)?;
            let sim = run_sim(&flight, trial_seed, None)?;
            let m = &sim.metrics;
            let arrived = m.transition_time_s().is_some_and(|t| t < spec.deadline_s);
            let goals: Vec<Vec3> = flight.drones.iter().map(|d| d.goal_world).collect();
            if !failures.count(&sim, &goals, arrived, flight.mpc.margin_m) {
                ok_times.extend(m.transition_time_s());
            }
            compute_s += sim.report.step_us.iter().sum::<f64>() * 1e-6;
            steps.extend_from_slice(&sim.report.step_us);
            done += 1;
            progress(done, total);
        }
        let (mean, std) = mean_std(&ok_times);
        out.insert(
            n,
            SizeResult {
                trials,
                success_rate: ok_times.len() as f64 / trials.max(1) as f64,
                transition_time_mean_s: mean,
                transition_time_std_s: std,
                compute_time_total_s: compute_s,
                compute_time_per_trial_s: compute_s / trials.max(1) as f64,
                qp: QpStats::from_samples(&steps),
                failures,
            },
        );
    }
    Ok(out)
}

/// The seed of one trial: a hash of (benchmark seed, swarm size, trial), so that different
/// benchmark seeds draw different scenarios (an XOR of the three would repeat them).
pub(crate) fn trial_seed(seed: u64, n: usize, trial: usize) -> u64 {
    let mix = |mut z: u64| {
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    mix(mix(mix(seed.wrapping_add(0x9E37_79B9_7F4A_7C15)) ^ n as u64) ^ trial as u64)
}

/// Replace the transition template's deadlock tuning (a drone counts as blocked after 3
/// rounds below 0.2 m/s: drones jostle past each other on slack) by the one measured for
/// recursively feasible plans, which end at rest (2 rounds below 0.1 m/s): they cannot
/// squeeze past, and waiting longer only jams (`docs/benchmarks.md`). Robust flights use
/// [`robust_blocked`].
pub fn detour_sooner(mpc: &mut skein_mpc::DmpcParams) {
    (mpc.deadlock_rounds, mpc.deadlock_speed_mps) = DETOUR_SOONER;
}

/// [`detour_sooner`]'s setting: blocked after this many rounds below this speed (m/s).
pub const DETOUR_SOONER: (u32, f64) = (2, 0.1);

/// The robust controller's deadlock tuning in the benchmarks, measured like
/// [`DETOUR_SOONER`]: blocked after this many rounds below this speed (m/s). Its drones do not
/// detour (`RobustDmpc`), so the rule only says who is stuck, for the give-way rule.
pub const ROBUST_BLOCKED: (u32, f64) = (4, 0.1);

/// Set [`ROBUST_BLOCKED`] (robust flights of the transition scenario).
pub fn robust_blocked(mpc: &mut skein_mpc::DmpcParams) {
    (mpc.deadlock_rounds, mpc.deadlock_speed_mps) = ROBUST_BLOCKED;
}

/// The template flown recursively feasible (`--recursive-feasibility` of the transition and
/// scale benchmarks): `[mpc] recursive_feasibility`, spans one round long
/// (`n_ctrl = horizon_steps + degree`) and [`detour_sooner`], validated. Returns a line
/// saying so.
pub fn recursively_feasible(mpc: &mut skein_mpc::DmpcParams) -> Result<String, skein_mpc::ParamError> {
    mpc.recursive_feasibility = true;
    mpc.n_ctrl = mpc.horizon_steps + mpc.degree;
    detour_sooner(mpc);
    mpc.validate()?;
    Ok(format!(
        "recursively feasible plans (ending at rest; detour after {} rounds below {} m/s)",
        mpc.deadlock_rounds, mpc.deadlock_speed_mps
    ))
}

/// The template with the benchmark's workspace, r_min, tolerance and deadline imposed.
pub(crate) fn bench_config(template: &FlightConfig, spec: &TransitionSpec) -> FlightConfig {
    let mut cfg = template.clone();
    let [x, y, z] = spec.room_m;
    cfg.mpc.workspace_min = Vec3::new(-x / 2.0, -y / 2.0, spec.floor_m);
    cfg.mpc.workspace_max = Vec3::new(x / 2.0, y / 2.0, spec.floor_m + z);
    if let Some(r) = spec.r_min_m {
        cfg.mpc.r_min_m = r;
    }
    cfg.mission.goal_tol_m = spec.goal_tol_m;
    cfg.mission.max_time_s = spec.deadline_s;
    cfg
}

/// The box starts and goals are drawn in: the workspace less the spec's wall clearance (m).
fn clear_box(cfg: &FlightConfig, spec: &TransitionSpec) -> (Vec3, Vec3) {
    (cfg.mpc.workspace_min.add_scalar(spec.wall_clearance_m), cfg.mpc.workspace_max.add_scalar(-spec.wall_clearance_m))
}

/// `n` drones with random starts and goals, both pairwise more than the planning radius
/// r_min + margin apart (Luis & Schoellig ask r_min only: a hover started inside the margin
/// that absorbs tracking error wobbles into r_min, and closer goals could only be reached by
/// giving up that margin).
pub fn random_drones(
    cfg: &FlightConfig,
    spec: &TransitionSpec,
    n: usize,
    seed: u64,
) -> Result<Vec<DroneConfig>, BenchError> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let (lo, hi) = clear_box(cfg, spec);
    let starts = sample_points(&mut rng, cfg, (lo, hi), n, cfg.mpc.r_plan_m())?;
    let goals = sample_points(&mut rng, cfg, (lo, hi), n, cfg.mpc.r_plan_m())?;
    Ok((0..n)
        .map(|i| DroneConfig {
            name: format!("cf{}", i + 1),
            uri: LinkUri::Sitl { name: format!("cf{}", i + 1) },
            start_world: starts[i],
            goal_world: goals[i],
            rigid_body: Arc::from(format!("cf{}", i + 1)),
        })
        .collect())
}

/// `n` uniform points in `[lo, hi]`, pairwise more than `sep` apart (ellipsoid).
fn sample_points(
    rng: &mut impl Rng,
    cfg: &FlightConfig,
    (lo, hi): (Vec3, Vec3),
    n: usize,
    sep: f64,
) -> Result<Vec<Vec3>, BenchError> {
    let mut pts: Vec<Vec3> = Vec::with_capacity(n);
    let mut attempts = 0;
    while pts.len() < n {
        attempts += 1;
        if attempts > 100_000 {
            return Err(BenchError::Crowded(n));
        }
        let p = Vec3::new(
            lo.x + (hi.x - lo.x) * rng.random::<f64>(),
            lo.y + (hi.y - lo.y) * rng.random::<f64>(),
            lo.z + (hi.z - lo.z) * rng.random::<f64>(),
        );
        // Strictly more than `sep` apart, with a 1 mm guard against rounding at the limit.
        if pts.iter().all(|q| ellipsoidal_distance(&(p - q), cfg.mpc.z_scale) > sep + 1e-3) {
            pts.push(p);
        }
    }
    Ok(pts)
}

fn mean_std(v: &[f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
    (Some(mean), Some(var.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_and_goals_keep_the_planning_radius_inside_the_clearance() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/bench/transitions.toml");
        let template = FlightConfig::load_template(std::path::Path::new(path)).unwrap();
        let spec = TransitionSpec::default();
        let cfg = bench_config(&template, &spec);
        let r_plan = cfg.mpc.r_plan_m();
        let (lo, hi) = clear_box(&cfg, &spec);
        for trial in 0..5 {
            let drones = random_drones(&cfg, &spec, 30, trial_seed(1, 30, trial)).unwrap();
            for pick in [|d: &DroneConfig| d.start_world, |d: &DroneConfig| d.goal_world] {
                let pts: Vec<Vec3> = drones.iter().map(pick).collect();
                for (i, p) in pts.iter().enumerate() {
                    assert!((0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]), "{p:?} outside");
                    for q in &pts[i + 1..] {
                        assert!(
                            ellipsoidal_distance(&(p - q), cfg.mpc.z_scale) > r_plan,
                            "{p:?} and {q:?} within r_plan"
                        );
                    }
                }
            }
        }
    }
}
