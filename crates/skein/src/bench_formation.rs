//! `skein bench formation`: runs the benchmark with a progress bar, prints Tables 4.2 and 4.3
//! next to the report's numbers, writes the plots and, with `--json`, the results.

use std::path::Path;

use anyhow::{Context, Result};
use skein_station::bench::formation::{
    ErrorTable, FormationBenchOptions, FormationBenchResult, REPORT_SOLVE_S, ScenarioChoice, report_value,
    run_formation_bench, write_plots,
};

use crate::write_json;

/// Run, print, plot, write.
pub(crate) fn formation(options: &FormationBenchOptions, json: Option<&Path>, plots: &Path) -> Result<()> {
    options.validate().context("bench formation options")?;
    say!(
        "formation benchmark: {} closed-loop runs on {} thread(s), seeds 1..={}, EKF feedback, {} % loss",
        options.runs(),
        options.threads,
        options.seeds,
        100.0 * options.loss_probability
    );
    let bar = indicatif::ProgressBar::new(options.runs() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let result = run_formation_bench(options, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    let result = result.context("formation benchmark")?;
    print_result(&result)?;
    let files = write_plots(&result, plots).with_context(|| format!("plotting into {}", plots.display()))?;
    say!("{} plot files written to {}", files.len(), plots.display());
    if let Some(path) = json {
        write_json(path, &result)?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn print_result(r: &FormationBenchResult) -> Result<()> {
    let o = &r.options;
    let duration = |steps: usize| match o.duration_s {
        Some(d) => format!("first {d} s ({steps} steps)"),
        None => format!("whole reference ({steps} steps)"),
    };
    say!("");
    say!("Table 4.2 layout: overall average relative formation error e (eq. 4.1), mean +- std over seeds");
    say!(
        "  scenario 1 (MATLAB), {}, constant delay tau (steps), {} % loss",
        duration(r.steps.0),
        100.0 * o.loss_probability
    );
    print_table(&r.constant_delay, false, "delay")?;
    let gs = match o.gaussian_scenario {
        ScenarioChoice::Scenario1 => "scenario 1 (MATLAB)",
        ScenarioChoice::Scenario2 => "scenario 2 (Webots)",
    };
    say!("");
    say!("Table 4.3 layout: the same, Gaussian delay N(mean, 1 step), rounded and clamped at 0");
    say!("  {gs}, {}, {} % loss", duration(r.steps.1), 100.0 * o.loss_probability);
    print_table(&r.gaussian_delay, true, "mean")?;
    say!(
        "  (report: one Webots run per cell; its \"0 delay\" run had perfect communication, and its \
         decentralized MPC, which sends nothing, has one figure for every delay)"
    );
    say!("");
    say!("solve time, every solve of every run (leader and followers), {} run(s) at once:", o.threads);
    say!("{:<18} {:>9} {:>11} {:>11} {:>14}", "controller", "solves", "median us", "p99 us", "s per run (1)");
    for t in &r.solve_us {
        let wall = t.wall_s_per_run.map_or("-".to_string(), |w| format!("{w:.2}"));
        say!("{:<18} {:>9} {:>11.0} {:>11.0} {:>14}", t.controller.name(), t.solves, t.median_us, t.p99_us, wall);
    }
    say!("  (1) mean wall time of one scenario-1 run of {} steps, all agents", r.steps.0);
    if o.threads > 1 {
        say!("  times are wall-clock with {} runs sharing the cores: rerun with --threads 1 for timing", o.threads);
    }
    let report: Vec<String> = REPORT_SOLVE_S.iter().map(|(k, s)| format!("{k} {:.1} ms", s * 1e3)).collect();
    say!("  report, mean per step (MATLAB, i7-8550U): {}", report.join(", "));
    say!("");
    say!("report headline: e = 0.1164 at zero delay, 0.2387 at 15 steps (velocity sharing, ACADO)");
    if let Some(c) = r.constant_delay.columns.iter().find(|c| c.controller.name() == "velocity_sharing") {
        let at = |d: f64| c.cells.iter().find(|x| x.delay_steps == d).map(|x| format!("{:.4}", x.mean));
        say!(
            "ours:            e = {} at zero delay, {} at 15 steps (velocity sharing)",
            at(0.0).unwrap_or_else(|| "(not run)".into()),
            at(15.0).unwrap_or_else(|| "(not run)".into())
        );
    }
    Ok(())
}

/// Rows: delays; per controller a `mean +- std` column and, where the report has figures for it,
/// a `report` column.
fn print_table(t: &ErrorTable, gaussian: bool, delay_label: &str) -> Result<()> {
    let Some(first) = t.columns.first() else { return Ok(()) };
    let has_report: Vec<bool> = t
        .columns
        .iter()
        .map(|c| c.cells.iter().any(|x| report_value(gaussian, c.controller.name(), x.delay_steps).is_some()))
        .collect();
    let mut header = format!("{delay_label:>6}");
    for (c, rep) in t.columns.iter().zip(&has_report) {
        header.push_str(&format!("  {:>17}", c.controller.name()));
        if *rep {
            header.push_str(&format!(" {:>7}", "report"));
        }
    }
    say!("{header}");
    for (row, cell) in first.cells.iter().enumerate() {
        let mut line = format!("{:>6}", cell.key());
        for (c, rep) in t.columns.iter().zip(&has_report) {
            let x = &c.cells[row];
            line.push_str(&format!("  {:>17}", format!("{:.4} +- {:.4}", x.mean, x.std)));
            if *rep {
                let v = report_value(gaussian, c.controller.name(), x.delay_steps);
                line.push_str(&format!(" {:>7}", v.map_or("-".to_string(), |v| format!("{v:.4}"))));
            }
        }
        say!("{line}");
    }
    Ok(())
}
