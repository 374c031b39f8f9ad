//! `skein bench qp`: record the controllers' QPs of transition flights into a fixture, then
//! time both solvers on it and compare their answers (`docs/qp.md`).

use std::path::Path;

use anyhow::{Context, Result};
use skein_station::bench::TransitionSpec;

use crate::{shipped, write_json};

/// What `skein bench qp` was asked for.
pub(crate) struct QpArgs<'a> {
    pub(crate) fixture: &'a Path,
    pub(crate) compare_only: bool,
    pub(crate) record_only: bool,
    pub(crate) agents: &'a [usize],
    pub(crate) trials: usize,
    pub(crate) seed: u64,
    pub(crate) config: &'a Path,
}

fn bar(len: usize, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len as u64);
    let style = format!("{{bar:40}} {{pos}}/{{len}} {what}, {{elapsed}} elapsed, eta {{eta}}");
    bar.set_style(
        indicatif::ProgressStyle::with_template(&style).unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// Record (unless `compare_only`), then compare (unless `record_only`).
pub(crate) fn qp(a: &QpArgs<'_>, json: Option<&Path>) -> Result<()> {
    use skein_station::bench::qp as bench_qp;
    if !a.compare_only {
        let template = shipped::load_template(a.config).map_err(anyhow::Error::msg)?;
        if let Some(dir) = a.fixture.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let b = bar(a.agents.len() * a.trials, "flights");
        let spec = TransitionSpec::default();
        let n =
            bench_qp::record(&template, &spec, a.agents, a.trials, a.seed, a.fixture, |d, _| b.set_position(d as u64));
        b.finish_and_clear();
        let n = n.context("recording the QPs")?;
        let sizes: Vec<String> = a.agents.iter().map(usize::to_string).collect();
        say!(
            "recorded {n} QPs from {} transition flights ({} drones, seed {}) into {}",
            a.agents.len() * a.trials,
            sizes.join(", "),
            a.seed,
            a.fixture.display()
        );
        if a.record_only {
            return Ok(());
        }
    }
    let qps = bench_qp::read(a.fixture).with_context(|| format!("reading {}", a.fixture.display()))?;
    let b = bar(qps.len(), "QPs");
    let c = bench_qp::compare(&qps, |d, _| b.set_position(d as u64));
    b.finish_and_clear();
    say!("{} QPs: n median {} (max {}), m median {} (max {})", c.qps, c.n_median, c.n_max, c.m_median, c.m_max);
    say!("  {:<12} {:>10} {:>10} {:>10}", "solver", "median us", "p99 us", "max us");
    for (name, s) in [("active_set", &c.active_set), ("clarabel", &c.clarabel)] {
        say!("  {name:<12} {:>10.1} {:>10.1} {:>10.1}", s.median_us, s.p99_us, s.max_us);
    }
    say!(
        "  agreement    {} solved by both, {} infeasible for both, {} with different statuses; objective within {:.1e} (relative), constraints within {:.1e}, x within {:.1e}; same active set on {} of {} non-degenerate QPs",
        c.both_solved,
        c.both_infeasible,
        c.status_differs,
        c.max_objective_rel,
        c.max_violation,
        c.max_x_diff,
        c.same_active_set,
        c.non_degenerate
    );
    if let Some(path) = json {
        write_json(path, &c)?;
        say!("results written to {}", path.display());
    }
    Ok(())
}
