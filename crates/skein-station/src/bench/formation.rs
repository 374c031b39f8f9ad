//! `skein bench formation`: the report's formation benchmark (issue 6), on the pure closed loop
//! of `skein-formation`.
//!
//! - **Table 4.2 layout** ([`FormationBenchResult::constant_delay`]): eq. 4.1's overall error `e`
//!   for every controller and constant delay `tau` (eq. 4.6, [`ChannelParams::matlab`]) with
//!   5 % loss, on scenario 1 (the MATLAB reference), EKF feedback, seeds `1..=seeds`; mean and
//!   sample standard deviation (`n - 1`, as MATLAB's `std`; 0 for one seed) across seeds.
//! - **Table 4.3 layout** ([`FormationBenchResult::gaussian_delay`]): the same for Gaussian delays
//!   of the given means, sigma 1 step, rounded and clamped at 0 ([`ChannelParams::webots`]), with
//!   the same loss, on scenario 2 (the Webots reference) by default.
//! - **Solve time** ([`FormationBenchResult::solve_us`]): median and p99 of every solve (leader
//!   and followers) of every run of a controller, in both tables. These are wall-clock times
//!   measured while [`FormationBenchOptions::threads`] runs go on at once; run with one thread for
//!   figures free of that contention.
//! - **Plots** ([`FormationBenchResult::plots`]): `e(k)`, `e_ij(k)` and `P_ij(eps)` of the
//!   zero-delay, seed-1 run of every Table 4.2 controller, for [`write_plots`].
//!
//! Runs are independent and deterministic: they go to a pool of threads pulling from a shared
//! queue, and every figure except the solve times is the same for any number of threads.

use std::{
    path::{Path, PathBuf},
    time::Instant,
};

use serde::Serialize;
use skein_formation::{
    ChannelParams, ControllerKind, FeedbackKind, FlightSpecError, FormationFlightSpec, FormationMetrics, ScenarioSpec,
    closed_loop::{ClosedLoopError, run},
};
use skein_log::{
    LogError,
    formation_plots::{FormationPlotData, PairSeries, write_formation_plots},
};

mod json;
pub use json::{REPORT_SOLVE_S, REPORT_TABLE_4_2, REPORT_TABLE_4_2_COLUMNS, REPORT_TABLE_4_3, report_value};

/// Degradation thresholds of the plots: 0 to 0.5 m by 0.01 m.
pub const EPS_GRID_M: (f64, f64, usize) = (0.0, 0.5, 51);

/// Which reference a table flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum ScenarioChoice {
    /// [`ScenarioSpec::scenario_1`]: the MATLAB reference of Figure 4.1 (Table 4.2).
    #[serde(rename = "scenario_1")]
    Scenario1,
    /// [`ScenarioSpec::scenario_2`]: the Webots way-point loop of Figure 4.7 (Table 4.3).
    #[serde(rename = "scenario_2")]
    Scenario2,
}

impl ScenarioChoice {
    /// The scenario.
    pub fn spec(self) -> ScenarioSpec {
        match self {
            Self::Scenario1 => ScenarioSpec::scenario_1(),
            Self::Scenario2 => ScenarioSpec::scenario_2(),
        }
    }
}

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationBenchOptions {
    /// Controllers of the constant-delay table (and of the plots).
    pub controllers: Vec<ControllerKind>,
    /// Constant delays `tau` (steps).
    pub delays: Vec<u32>,
    /// Controllers of the Gaussian-delay table.
    pub gaussian_controllers: Vec<ControllerKind>,
    /// Means of the Gaussian delays (steps).
    pub gaussian_means: Vec<f64>,
    /// Reference of the Gaussian-delay table.
    pub gaussian_scenario: ScenarioChoice,
    /// Seeds `1..=seeds` per cell.
    pub seeds: u64,
    /// Simulated time per run (s); `None` = the whole reference.
    pub duration_s: Option<f64>,
    /// Loss probability `theta` of every link, in both tables.
    pub loss_probability: f64,
    /// Runs at once.
    pub threads: usize,
}

impl Default for FormationBenchOptions {
    /// The report's benchmark: every controller at 0, 3, 5, 7, 10, 13, 15 steps; velocity sharing
    /// and decentralized at Gaussian means 0, 3, 10; 5 seeds, whole references, 5 % loss, one
    /// thread per core.
    fn default() -> Self {
        Self {
            controllers: ControllerKind::ALL.to_vec(),
            delays: vec![0, 3, 5, 7, 10, 13, 15],
            gaussian_controllers: vec![ControllerKind::VelocitySharing, ControllerKind::Decentralized],
            gaussian_means: vec![0.0, 3.0, 10.0],
            gaussian_scenario: ScenarioChoice::Scenario2,
            seeds: 5,
            duration_s: None,
            loss_probability: 0.05,
            threads: std::thread::available_parallelism().map_or(1, usize::from),
        }
    }
}

/// Errors of the benchmark.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FormationBenchError {
    /// A controller name that [`ControllerKind::from_name`] does not know.
    #[error("unknown controller {name:?} (known: {known})")]
    UnknownController {
        /// The name given.
        name: String,
        /// Every known name, comma-separated.
        known: String,
    },
    /// An empty list (named).
    #[error("no {0} given")]
    Empty(&'static str),
    /// A list entry given twice (list, entry).
    #[error("{0} {1} given twice")]
    Duplicate(&'static str, String),
    /// Zero seeds.
    #[error("the number of seeds must be at least 1")]
    NoSeeds,
    /// Zero threads.
    #[error("the number of threads must be at least 1")]
    NoThreads,
    /// A bad duration.
    #[error("duration must be positive and finite, got {0} s")]
    Duration(f64),
    /// A bad loss probability.
    #[error("loss probability must be in [0, 1], got {0}")]
    Loss(f64),
    /// A bad Gaussian mean.
    #[error("Gaussian delay mean must be finite and non-negative, got {0} steps")]
    GaussianMean(f64),
    /// The flight spec of a run was refused.
    #[error("flight spec: {0}")]
    Spec(#[from] FlightSpecError),
    /// A run failed.
    #[error("{run}: {source}")]
    Run {
        /// Which run (controller, channel, seed).
        run: String,
        /// Why.
        source: ClosedLoopError,
    },
    /// A run simulated no step, so it has no `e`.
    #[error("{0}: no step simulated")]
    NoSteps(String),
    /// A worker stopped before every run reported.
    #[error("{0} runs did not report")]
    Incomplete(usize),
    /// The plots could not be written.
    #[error("plots: {0}")]
    Plots(#[from] LogError),
}

/// Controllers by name (`velocity_sharing`, `pso`, ...), in the order given.
pub fn parse_controllers<S: AsRef<str>>(names: &[S]) -> Result<Vec<ControllerKind>, FormationBenchError> {
    names
        .iter()
        .map(|n| {
            let n = n.as_ref().trim();
            ControllerKind::from_name(n).ok_or_else(|| FormationBenchError::UnknownController {
                name: n.to_string(),
                known: ControllerKind::ALL.map(ControllerKind::name).join(", "),
            })
        })
        .collect()
}

impl FormationBenchOptions {
    /// Check every option; the first problem found.
    pub fn validate(&self) -> Result<(), FormationBenchError> {
        use FormationBenchError as E;
        let lists: [(&'static str, Vec<String>); 4] = [
            ("controller", self.controllers.iter().map(|c| c.name().to_string()).collect()),
            ("constant delay", self.delays.iter().map(u32::to_string).collect()),
            ("Gaussian-table controller", self.gaussian_controllers.iter().map(|c| c.name().to_string()).collect()),
            ("Gaussian delay mean", self.gaussian_means.iter().map(|m| key_f64(*m)).collect()),
        ];
        for (what, list) in lists {
            if list.is_empty() {
                return Err(E::Empty(what));
            }
            if let Some((_, dup)) = list.iter().enumerate().find(|(i, x)| list[..*i].contains(x)) {
                return Err(E::Duplicate(what, dup.clone()));
            }
        }
        if let Some(&m) = self.gaussian_means.iter().find(|m| !(m.is_finite() && **m >= 0.0)) {
            return Err(E::GaussianMean(m));
        }
        if self.seeds == 0 {
            return Err(E::NoSeeds);
        }
        if self.threads == 0 {
            return Err(E::NoThreads);
        }
        if let Some(d) = self.duration_s.filter(|d| !(d.is_finite() && *d > 0.0)) {
            return Err(E::Duration(d));
        }
        if !(0.0..=1.0).contains(&self.loss_probability) {
            return Err(E::Loss(self.loss_probability));
        }
        Ok(())
    }

    /// Number of closed-loop runs [`run_formation_bench`] does.
    pub fn runs(&self) -> usize {
        plan(self).len()
    }
}

/// The JSON / table key of a Gaussian mean: `3` for 3.0, `2.5` for 2.5.
fn key_f64(m: f64) -> String {
    format!("{m}")
}

/// One cell of a table: `e` of every seed and their statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Delay in steps (constant `tau` or Gaussian mean).
    pub delay_steps: f64,
    /// `e` (eq. 4.1) of seeds `1..=seeds`, in order.
    pub errors: Vec<f64>,
    /// Mean of [`Cell::errors`].
    pub mean: f64,
    /// Sample standard deviation (`n - 1`) of [`Cell::errors`]; 0 for one seed.
    pub std: f64,
}

impl Cell {
    fn new(delay_steps: f64, errors: Vec<f64>) -> Self {
        let n = errors.len() as f64;
        let mean = errors.iter().sum::<f64>() / n.max(1.0);
        let var =
            if errors.len() > 1 { errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
        Self { delay_steps, errors, mean, std: var.sqrt() }
    }

    /// The key of this cell's delay in JSON and tables (`"0"`, `"3"`, `"2.5"`).
    pub fn key(&self) -> String {
        key_f64(self.delay_steps)
    }
}

/// One controller's column.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// The controller.
    pub controller: ControllerKind,
    /// One cell per delay, in the order of the options.
    pub cells: Vec<Cell>,
}

/// A table: one column per controller, one row per delay.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ErrorTable {
    /// The columns, in the order of the options.
    pub columns: Vec<Column>,
}

/// Solve times of one controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveTimes {
    /// The controller.
    pub controller: ControllerKind,
    /// Solves timed (every agent, every step, every run).
    pub solves: usize,
    /// Median (us).
    pub median_us: f64,
    /// 99th percentile, nearest rank (us).
    pub p99_us: f64,
    /// Mean wall time of one whole run of its constant-delay table (s), `None` if it has none.
    pub wall_s_per_run: Option<f64>,
}

/// What the benchmark measured.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationBenchResult {
    /// Table 4.2 layout.
    pub constant_delay: ErrorTable,
    /// Table 4.3 layout.
    pub gaussian_delay: ErrorTable,
    /// Per controller of either table, in the order of [`ControllerKind::ALL`].
    pub solve_us: Vec<SolveTimes>,
    /// The zero-delay, seed-1 run of every constant-delay controller.
    pub plots: Vec<FormationPlotData>,
    /// The options run.
    pub options: FormationBenchOptions,
    /// Steps of one whole run of each table (constant, Gaussian).
    pub steps: (usize, usize),
}

/// Which table a run belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Table {
    Constant,
    Gaussian,
}

/// One closed-loop run.
#[derive(Debug, Clone, Copy)]
struct Job {
    table: Table,
    controller: ControllerKind,
    /// Index into the table's delay list (`None`: a plot-only run at zero delay).
    delay: Option<usize>,
    seed: u64,
    /// Keep its per-step metrics for the plots.
    plot: bool,
}

/// What a run gives back.
#[derive(Debug)]
struct Outcome {
    error: f64,
    solve_us: Vec<u64>,
    wall_s: f64,
    plot: Option<FormationPlotData>,
}

fn plan(o: &FormationBenchOptions) -> Vec<Job> {
    let mut jobs = Vec::new();
    for &controller in &o.controllers {
        for d in 0..o.delays.len() {
            for seed in 1..=o.seeds {
                let plot = o.delays[d] == 0 && seed == 1;
                jobs.push(Job { table: Table::Constant, controller, delay: Some(d), seed, plot });
            }
        }
        if !o.delays.contains(&0) {
            jobs.push(Job { table: Table::Constant, controller, delay: None, seed: 1, plot: true });
        }
    }
    for &controller in &o.gaussian_controllers {
        for d in 0..o.gaussian_means.len() {
            for seed in 1..=o.seeds {
                jobs.push(Job { table: Table::Gaussian, controller, delay: Some(d), seed, plot: false });
            }
        }
    }
    jobs
}

impl Job {
    fn channel(&self, o: &FormationBenchOptions) -> ChannelParams {
        let base = match (self.table, self.delay) {
            (Table::Constant, d) => ChannelParams::matlab(d.map_or(0, |d| o.delays[d])),
            (Table::Gaussian, d) => ChannelParams::webots(d.map_or(0.0, |d| o.gaussian_means[d])),
        };
        ChannelParams { loss_probability: o.loss_probability, ..base }
    }

    /// Channel and seed, e.g. `constant delay 3, 5 % loss, seed 1`.
    fn channel_and_seed(&self, o: &FormationBenchOptions) -> String {
        let delay = match (self.table, self.delay) {
            (Table::Constant, d) => format!("constant delay {}", d.map_or(0, |d| o.delays[d])),
            (Table::Gaussian, d) => format!("Gaussian delay mean {}", key_f64(d.map_or(0.0, |d| o.gaussian_means[d]))),
        };
        format!("{delay}, {} % loss, seed {}", 100.0 * o.loss_probability, self.seed)
    }

    fn describe(&self, o: &FormationBenchOptions) -> String {
        format!("{}, {}", self.controller.name(), self.channel_and_seed(o))
    }

    fn scenario(&self, o: &FormationBenchOptions) -> ScenarioSpec {
        match self.table {
            Table::Constant => ScenarioChoice::Scenario1.spec(),
            Table::Gaussian => o.gaussian_scenario.spec(),
        }
    }

    fn run(&self, o: &FormationBenchOptions) -> Result<Outcome, FormationBenchError> {
        let scenario = self.scenario(o);
        // Every architecture goes through the config translation `skein sim` uses, so a new
        // `ControllerKind` runs here as soon as `FormationFlightSpec` knows it.
        let spec = FormationFlightSpec {
            mode: "formation".into(),
            controller: self.controller,
            seed: self.seed,
            duration_s: o.duration_s,
            feedback: FeedbackKind::Ekf,
            scenario_file: None,
            scenario: Some(scenario.clone()),
            formation: None,
            channel: self.channel(o),
            model: Default::default(),
            mpc: Default::default(),
            pso: Default::default(),
            admm: Default::default(),
        };
        let cfg = spec.closed_loop(scenario.clone())?;
        let t0 = Instant::now();
        let r = run(&cfg).map_err(|source| FormationBenchError::Run { run: self.describe(o), source })?;
        let wall_s = t0.elapsed().as_secs_f64();
        let error = r.overall_error.ok_or_else(|| FormationBenchError::NoSteps(self.describe(o)))?;
        let plot =
            self.plot.then(|| plot_data(self.controller.name(), &self.channel_and_seed(o), &r.metrics, scenario.dt_s));
        Ok(Outcome { error, solve_us: r.solve_us, wall_s, plot })
    }
}

/// `F1-L` for the pair (1, 0), `F1-F2` for (1, 2).
fn pair_label(i: usize, j: usize) -> String {
    let name = |a: usize| if a == 0 { "L".to_string() } else { format!("F{a}") };
    format!("{}-{}", name(i), name(j))
}

fn plot_data(name: &str, what: &str, m: &FormationMetrics, dt_s: f64) -> FormationPlotData {
    let (lo, hi, n) = EPS_GRID_M;
    let eps_m: Vec<f64> = (0..n).map(|k| lo + (hi - lo) * k as f64 / (n - 1).max(1) as f64).collect();
    let pairs = m
        .pairs()
        .iter()
        .map(|&(i, j)| PairSeries {
            label: pair_label(i, j),
            errors_m: m.pair_errors_m(i, j).map(<[f64]>::to_vec).unwrap_or_default(),
            degradation: eps_m.iter().map(|&e| m.degradation(i, j, e).unwrap_or(0.0)).collect(),
        })
        .collect();
    FormationPlotData {
        name: name.to_string(),
        subtitle: what.to_string(),
        time_s: (1..=m.steps()).map(|k| k as f64 * dt_s).collect(),
        step_errors: m.step_errors().to_vec(),
        pairs,
        eps_m,
    }
}

/// Run the benchmark; `progress(done, total)` after every run (on the calling thread).
pub fn run_formation_bench(
    options: &FormationBenchOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<FormationBenchResult, FormationBenchError> {
    options.validate()?;
    let jobs = plan(options);
    let outcomes = run_jobs(&jobs, options, progress)?;
    let table = |t: Table, controllers: &[ControllerKind], delays: Vec<f64>| ErrorTable {
        columns: controllers
            .iter()
            .map(|&c| Column {
                controller: c,
                cells: delays
                    .iter()
                    .enumerate()
                    .map(|(d, &steps)| {
                        let errors = jobs
                            .iter()
                            .zip(&outcomes)
                            .filter(|(j, _)| j.table == t && j.controller == c && j.delay == Some(d))
                            .map(|(_, o)| o.error)
                            .collect();
                        Cell::new(steps, errors)
                    })
                    .collect(),
            })
            .collect(),
    };
    let constant_delay =
        table(Table::Constant, &options.controllers, options.delays.iter().map(|&d| d.into()).collect());
    let gaussian_delay = table(Table::Gaussian, &options.gaussian_controllers, options.gaussian_means.clone());
    let solve_us = ControllerKind::ALL
        .into_iter()
        .filter(|c| options.controllers.contains(c) || options.gaussian_controllers.contains(c))
        .map(|c| solve_times(c, &jobs, &outcomes))
        .collect();
    let plots = outcomes.iter().filter_map(|o| o.plot.clone()).collect();
    let steps = |s: ScenarioSpec| {
        let whole = skein_formation::Scenario::from_spec(&s).map_or(0, |s| s.steps());
        options.duration_s.map_or(whole, |d| ((d / s.dt_s).ceil() as usize).min(whole))
    };
    Ok(FormationBenchResult {
        constant_delay,
        gaussian_delay,
        solve_us,
        plots,
        options: options.clone(),
        steps: (steps(ScenarioChoice::Scenario1.spec()), steps(options.gaussian_scenario.spec())),
    })
}

fn solve_times(c: ControllerKind, jobs: &[Job], outcomes: &[Outcome]) -> SolveTimes {
    let mine = || jobs.iter().zip(outcomes).filter(move |(j, _)| j.controller == c);
    let mut us: Vec<f64> = mine().flat_map(|(_, o)| o.solve_us.iter().map(|&u| u as f64)).collect();
    us.sort_by(f64::total_cmp);
    let walls: Vec<f64> = mine().filter(|(j, _)| j.table == Table::Constant).map(|(_, o)| o.wall_s).collect();
    SolveTimes {
        controller: c,
        solves: us.len(),
        median_us: skein_metrics::percentile(&us, 50.0),
        p99_us: skein_metrics::percentile(&us, 99.0),
        wall_s_per_run: (!walls.is_empty()).then(|| walls.iter().sum::<f64>() / walls.len() as f64),
    }
}

/// Run every job on `options.threads` threads; outcomes in job order.
fn run_jobs(
    jobs: &[Job],
    options: &FormationBenchOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<Outcome>, FormationBenchError> {
    let slots = super::run_parallel(jobs, options.threads, |job| job.run(options), progress)?;
    let missing = slots.iter().filter(|s| s.is_none()).count();
    if missing > 0 {
        return Err(FormationBenchError::Incomplete(missing));
    }
    Ok(slots.into_iter().flatten().collect())
}

/// Write the plots of a result into `dir` (see [`write_formation_plots`]); the files written.
pub fn write_plots(result: &FormationBenchResult, dir: &Path) -> Result<Vec<PathBuf>, FormationBenchError> {
    Ok(write_formation_plots(&result.plots, dir)?)
}
