//! `skein bench scale`: random transitions from ten to a thousand drones at the density of
//! the 100-agent C++ run, one flight per size, with a progress bar; `--json` writes the table.

use std::{collections::BTreeMap, path::Path};

use anyhow::{Context, Result, bail};
use skein_station::bench::scale::{ScaleResult, room_m, run_scale};

use crate::{shipped, write_json};

/// Run the benchmark and print its table.
pub(crate) fn scale(
    (config, recursive): (&Path, bool),
    agents: &[usize],
    (seed, deadline_s): (u64, f64),
    log_dir: Option<&Path>,
    json: Option<&Path>,
) -> Result<()> {
    if agents.is_empty() || agents.contains(&0) {
        bail!("--agents must name positive swarm sizes");
    }
    crate::bench::positive_deadline(deadline_s)?;
    let mut template = shipped::load_template(config).map_err(anyhow::Error::msg)?;
    let feasible = crate::bench_transitions::feasible_if(recursive, &mut template, config)?;
    if let Some(dir) = log_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let logged = match log_dir {
        Some(dir) => format!(
            "lean flight logs in {} (no SITL ground truth, the scene every {} rounds)",
            dir.display(),
            skein_station::flightlog::LEAN_SCENE_EVERY_ROUNDS
        ),
        None => "no flight log (--log-dir DIR writes lean ones)".to_string(),
    };
    say!(
        "random transitions at 100 drones per 6 x 6 x 3 m ({}{feasible}), {deadline_s} s deadline, one SITL flight \
         per size, {logged}",
        config.display()
    );
    let bar = indicatif::ProgressBar::new_spinner();
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let results = run_scale(&template, agents, (seed, deadline_s), log_dir, |n| {
        let [x, y, z] = room_m(n);
        bar.set_message(format!("flying {n} drones in {x:.1} x {y:.1} x {z:.1} m"));
    })?;
    bar.finish_and_clear();
    print_table(&results);
    for (n, log) in results.iter().filter_map(|(n, r)| r.log.as_ref().map(|l| (n, l))) {
        say!(
            "{n:>6} drones: {} ({:.1} MB, {:.3} MB per drone-minute)",
            log.path.display(),
            log.mb,
            log.mb_per_drone_minute
        );
    }
    if let Some(path) = json {
        let keyed: BTreeMap<String, &ScaleResult> = results.iter().map(|(n, r)| (n.to_string(), r)).collect();
        let json = serde_json::json!({
            "benchmark": "scale",
            "seed": seed,
            "recursive_feasibility": template.mpc.recursive_feasibility,
            "agents": keyed,
        });
        write_json(path, &json)?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn print_table(results: &[(usize, ScaleResult)]) {
    say!(
        "{:>6} {:>18} {:>13} {:>13} {:>8} {:>8} {:>10} {:>9} {:>9} {:>8}",
        "N",
        "room m",
        "round med ms",
        "round p99 ms",
        "step us",
        "RT x",
        "arrived",
        "pairs<r",
        "min m",
        "RSS MB"
    );
    for (n, r) in results {
        let [x, y, z] = r.room_m;
        say!(
            "{:>6} {:>18} {:>13.1} {:>13.1} {:>8.0} {:>8.2} {:>9.1}% {:>9} {:>9.3} {:>8}",
            n,
            format!("{x:.1} x {y:.1} x {z:.1}"),
            r.round_ms.median,
            r.round_ms.p99,
            r.step_us.median_us,
            r.realtime_factor,
            r.success_rate * 100.0,
            r.collisions,
            r.min_scaled_distance_m,
            r.peak_rss_mb.map_or("-".to_string(), |mb| format!("{mb:.0}"))
        );
    }
}
