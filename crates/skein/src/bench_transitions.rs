//! `skein bench transitions`: random transitions in Luis & Schoellig's cube or Luis,
//! Vukosavljev & Schoellig's online setting, with a progress bar, the table, and why trials
//! failed; `--json` writes it all.

use std::{collections::BTreeMap, path::Path};

use anyhow::Result;
use skein_station::{
    bench::{SizeResult, TransitionSpec, run_transitions},
    config::FlightConfig,
};

use crate::{shipped, write_json};

/// The settings `skein bench transitions` flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum TransitionPreset {
    /// Luis & Schoellig, RA-L 2019: a 4 m^3 cube, the template's r_min.
    LuisSchoellig,
    /// Luis, Vukosavljev & Schoellig, RA-L 2020: 3 x 3 x 2 m, r_min 0.3 m.
    LuisVukosavljev,
}

/// `--recursive-feasibility` of the transition and scale benchmarks: make `template` (loaded
/// from `config`) recursively feasible if `recursive`; the header's addition ("; ..." or "").
pub(crate) fn feasible_if(recursive: bool, template: &mut FlightConfig, config: &Path) -> Result<String> {
    if !recursive {
        return Ok(String::new());
    }
    let line = skein_station::bench::recursively_feasible(&mut template.mpc)
        .map_err(|e| anyhow::anyhow!("{}: mpc.{e}", config.display()))?;
    Ok(format!("; {line}"))
}

/// Fly `spec` with the template at `config`, made recursively feasible if asked.
pub(crate) fn transitions(
    (config, recursive): (&Path, bool),
    spec: &TransitionSpec,
    agents: &[usize],
    trials: usize,
    seed: u64,
    json: Option<&Path>,
) -> Result<()> {
    let mut template = shipped::load_template(config).map_err(anyhow::Error::msg)?;
    let feasible = feasible_if(recursive, &mut template, config)?;
    let mpc = &template.mpc;
    let [x, y, z] = spec.room_m;
    let r_min = spec.r_min_m.unwrap_or(template.mpc.r_min_m);
    say!(
        "room {x} x {y} x {z} m, r_min {r_min} m, {} s deadline, {} m arrival tolerance{}",
        spec.deadline_s,
        spec.goal_tol_m,
        feasible
    );
    let bar = indicatif::ProgressBar::new((agents.len() * trials) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} trials, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let results = run_transitions(&template, spec, agents, trials, seed, |done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    print_transitions(&results)?;
    if let Some(path) = json {
        let keyed: BTreeMap<String, &SizeResult> = results.iter().map(|(n, r)| (n.to_string(), r)).collect();
        let setting = serde_json::json!({
            "room_m": spec.room_m,
            "r_min_m": r_min,
            "deadline_s": spec.deadline_s,
            "recursive_feasibility": mpc.recursive_feasibility,
            "deadlock_rounds": mpc.deadlock_rounds,
            "deadlock_speed_mps": mpc.deadlock_speed_mps,
        });
        write_json(
            path,
            &serde_json::json!({ "benchmark": "transitions", "seed": seed, "setting": setting, "agents": keyed }),
        )?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn print_transitions(results: &BTreeMap<usize, SizeResult>) -> Result<()> {
    say!(
        "{:>4} {:>7} {:>9} {:>14} {:>10} {:>9} {:>9}  {}",
        "N",
        "trials",
        "success",
        "transition s",
        "compute s",
        "med us",
        "p99 us",
        "failures: not arrived / collision / left cube"
    );
    for (n, r) in results {
        let tt = match (r.transition_time_mean_s, r.transition_time_std_s) {
            (Some(m), Some(s)) => format!("{m:.2} +- {s:.2}"),
            _ => "-".into(),
        };
        let f = r.failures;
        say!(
            "{n:>4} {:>7} {:>8.0}% {tt:>14} {:>10.2} {:>9.0} {:>9.0}  {} / {} / {}",
            r.trials,
            100.0 * r.success_rate,
            r.compute_time_total_s,
            r.qp.median_us,
            r.qp.p99_us,
            f.not_arrived,
            f.collision,
            f.left_workspace
        );
        if f.not_arrived + f.collision + f.left_workspace > 0 {
            say!(
                "      why: collisions {} planned (near-term slack > margin) + {} tracking; without a collision, \
                 {} with a drone > {} m from its goal, {} all within it; {} with a failed solve",
                f.collision_planned,
                f.collision_tracking,
                f.not_arrived_far,
                skein_station::bench::transitions::FAR_FROM_GOAL_M,
                f.not_arrived_near,
                f.failed_solves
            );
        }
    }
    Ok(())
}
