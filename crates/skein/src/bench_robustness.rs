//! `skein bench robustness`: the robust controller beside the synchronous one under delay
//! and loss, with a progress bar; `--json` writes the cases, `--plots` the charts.

use std::path::Path;

use anyhow::{Result, bail};
use skein_station::bench::robustness::{Case, DelayKind, RobustnessSpec, Scenario, Sharing, run, write_plots};

use crate::{shipped, write_json};

/// The command's arguments.
pub(crate) struct RobustnessArgs<'a> {
    pub delays: &'a [u32],
    pub kinds: &'a [String],
    pub losses: &'a [f64],
    pub seeds: u64,
    pub controllers: &'a [String],
    pub scenarios: &'a [String],
    pub poster: &'a Path,
    pub transitions: &'a Path,
    pub agents: usize,
    pub deadline_s: f64,
    pub threads: Option<usize>,
    pub json: Option<&'a Path>,
    pub plots: &'a Path,
}

fn scenarios(a: &RobustnessArgs<'_>) -> Result<Vec<Scenario>> {
    a.scenarios
        .iter()
        .map(|name| match name.as_str() {
            "poster-10" => {
                let cfg = shipped::load(a.poster).map_err(anyhow::Error::msg)?;
                Ok(Scenario::Fixed { name: name.clone(), cfg })
            }
            "transitions" => {
                let template = shipped::load_template(a.transitions).map_err(anyhow::Error::msg)?;
                Ok(Scenario::Transitions { name: format!("transitions-{}", a.agents), template, agents: a.agents })
            }
            other => bail!("--scenarios: unknown scenario {other:?} (poster-10, transitions)"),
        })
        .collect()
}

/// Each of `names` looked up in `table`; an unknown one is an error naming `flag`.
fn parse_names<T: Copy>(flag: &str, names: &[String], table: &[(&str, T)]) -> Result<Vec<T>> {
    names
        .iter()
        .map(|n| match table.iter().find(|(k, _)| k == n) {
            Some((_, v)) => Ok(*v),
            None => {
                let known: Vec<&str> = table.iter().map(|(k, _)| *k).collect();
                bail!("{flag}: unknown value {n:?} ({})", known.join(", "))
            }
        })
        .collect()
}

fn spec(a: &RobustnessArgs<'_>) -> Result<RobustnessSpec> {
    let kinds =
        parse_names("--kinds", a.kinds, &[("constant", DelayKind::Constant), ("gaussian", DelayKind::Gaussian)])?;
    let controllers = parse_names(
        "--controllers",
        a.controllers,
        &[("robust", Sharing::Robust), ("synchronous", Sharing::Synchronous)],
    )?;
    crate::bench::positive_deadline(a.deadline_s)?;
    if a.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    if let Some(l) = a.losses.iter().find(|l| !(0.0..1.0).contains(*l)) {
        bail!("--loss: {l} is not a probability below 1");
    }
    let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    Ok(RobustnessSpec {
        delays: a.delays.to_vec(),
        kinds,
        losses: a.losses.to_vec(),
        seeds: a.seeds,
        controllers,
        threads,
        deadline_s: a.deadline_s,
    })
}

/// Run, print, write.
pub(crate) fn robustness(a: &RobustnessArgs<'_>) -> Result<()> {
    let scenarios = scenarios(a)?;
    let spec = spec(a)?;
    let cases = scenarios.len() * spec.controllers.len() * spec.delays.len() * spec.kinds.len() * spec.losses.len();
    let flights = cases as u64 * spec.seeds;
    say!(
        "skein bench robustness: {cases} cases x {} seeds = {flights} SITL flights, deadline {} s, {} at once",
        spec.seeds,
        spec.deadline_s,
        spec.threads
    );
    let (rounds, speed) = skein_station::bench::ROBUST_BLOCKED;
    say!(
        "(random transitions flown robust: drones count as blocked after {rounds} rounds below {speed} m/s, plans ending at rest)"
    );
    let bar = indicatif::ProgressBar::new(flights);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} flights, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let results = run(&scenarios, &spec, |done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    print(&results);
    let written = write_plots(&results, a.plots)?;
    say!("plots: {} files in {}", written.len(), a.plots.display());
    if let Some(path) = a.json {
        write_json(path, &serde_json::json!({ "benchmark": "robustness", "cases": results }))?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn print(cases: &[Case]) {
    say!(
        "{:<16} {:<12} {:>5} {:<9} {:>5} {:>10} {:>9} {:>8} {:>7} {:>13}",
        "scenario",
        "controller",
        "delay",
        "kind",
        "loss",
        "collisions",
        "min m",
        "arrived",
        "all",
        "time s mean/max"
    );
    for c in cases {
        let kind = if c.delay == DelayKind::Gaussian { "gaussian" } else { "constant" };
        let time = match (c.transition_time_s.mean, c.transition_time_s.max) {
            (Some(m), Some(x)) => format!("{m:.1} / {x:.1}"),
            _ => "-".into(),
        };
        say!(
            "{:<16} {:<12} {:>5} {:<9} {:>4.0}% {:>10} {:>9.3} {:>7.1}% {:>7} {:>13}",
            c.scenario,
            c.controller,
            c.delay_rounds,
            kind,
            c.loss * 100.0,
            c.collisions,
            c.min_distance_m,
            c.reached_fraction * 100.0,
            format!("{}/{}", c.all_arrived, c.seeds),
            time
        );
    }
}

/// Default plot directory.
pub(crate) const PLOTS: &str = "runs/bench-robustness";
