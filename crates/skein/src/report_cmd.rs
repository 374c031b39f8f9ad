//! `skein report LOG`: what a flight log holds, its summary recomputed from what it holds, and
//! the flight's verdict as the exit code, the scheme of `skein sim` and `skein fly`
//! ([`crate::verdict`]): an incomplete log is untrusted (5), with what it holds still printed;
//! an unreadable file, or one that is not a skein log, is nothing to judge (1) (`docs/logs.md`).

use std::path::Path;

use anyhow::{Context, Result, bail};
use skein_station::{
    formation_log::LoggedFormation,
    report::{AnyLog, FlightKind, LogContents, LoggedFlight, LoggedLifecycle, ReportError, ReportSummary, open_any},
};

use crate::verdict::{Findings, Unclean};

/// `skein report LOG [--json PATH] [--plots DIR]`.
pub(crate) fn report(log: &Path, json: Option<&Path>, plots: Option<&Path>) -> Result<()> {
    let any = match open_any(log) {
        Ok(any) => any,
        Err(ReportError::Incomplete(why)) => {
            say!("skein report: {}", log.display());
            say!("  log          a skein log, INCOMPLETE: {why}");
            let mut f = Findings::new();
            f.incomplete(&[why]);
            return verdict(log, f);
        }
        Err(e) => return Err(anyhow::Error::new(e).context(format!("reading {}", log.display()))),
    };
    match any {
        AnyLog::Formation(f) => formation(&f, log, json, plots),
        AnyLog::Swarm(f) => swarm(&f, log, json, plots),
    }
}

fn swarm(flight: &LoggedFlight, log: &Path, json: Option<&Path>, plots: Option<&Path>) -> Result<()> {
    let r = flight.report().with_context(|| format!("summarising {}", log.display()))?;
    say!("skein report: {} ({} drones)", flight.cfg.name, flight.cfg.drones.len());
    print_contents(&r.contents)?;
    print_summary(&r.summary, flight.cfg.mpc.r_min_m, &r.contents)?;
    print_lifecycle(flight, &r.lifecycle);
    let formation = flight.formation().with_context(|| format!("reading the formation of {}", log.display()))?;
    if let Some(f) = &formation {
        let s = f.summary();
        say!(
            "  formation    {} ({}), {} steps, from the station's mocap estimates",
            s.controller,
            s.agents.join(", "),
            s.steps
        );
        crate::formation::print_summary(&s, f.end.is_some())?;
    }
    if let Some(path) = json {
        crate::write_json(path, &r.summary)?;
        say!("  summary written to {}", path.display());
    }
    if let Some(dir) = plots {
        let files = flight.write_plots(dir).with_context(|| format!("plotting into {}", dir.display()))?;
        say!("  {} plot files written to {}", files.len(), dir.display());
    }
    let mut f = Findings::new();
    f.logged(&flight.cfg, &r, &r.contents.gaps());
    verdict(log, f)
}

fn formation(f: &LoggedFormation, log: &Path, json: Option<&Path>, plots: Option<&Path>) -> Result<()> {
    if plots.is_some() {
        bail!(
            "{} is a formation flight's log: --plots draws swarm plots only; open the log in Foxglove \
             (docs/formation.md)",
            log.display()
        );
    }
    let s = f.summary();
    let followers = s.agents.len().saturating_sub(1);
    say!("skein report: {} (formation: {}, leader + {followers} followers, seed {})", s.name, s.controller, s.seed);
    print_contents(&f.contents)?;
    let steps = f.contents.rounds > 0;
    if steps {
        crate::formation::print_summary(&s, f.end.is_some())?;
    } else {
        say!("  summary      no data: the log holds no /formation steps");
    }
    if let Some(path) = json {
        let mut v = serde_json::to_value(&s)?;
        if let (false, Some(o)) = (f.contents.is_complete(), v.as_object_mut()) {
            if !steps {
                // Measured over the steps: no data without them, not 0.
                for k in ["solve", "sim_time_s", "steps"] {
                    o.insert(k.into(), serde_json::Value::Null);
                }
            }
            if f.end.is_none() {
                // Counted live, kept only in /formation/summary: no data without it.
                o.insert("messages".into(), serde_json::Value::Null);
                o.insert("wall_time_s".into(), serde_json::Value::Null);
            }
            o.insert("log".into(), serde_json::to_value(&f.contents)?);
        }
        crate::write_json(path, &v)?;
        say!("  summary written to {}", path.display());
    }
    // As `skein sim` judges a formation flight: nothing but whether the log can be trusted.
    let mut findings = Findings::new();
    findings.incomplete(&f.contents.gaps());
    verdict(log, findings)
}

/// What the log holds, and what is missing from it.
fn print_contents(c: &LogContents) -> Result<()> {
    say!("  log          {}", c.describe());
    for (i, gap) in c.gaps().iter().enumerate() {
        say!("  {:<12} {gap}", if i == 0 { "missing" } else { "" });
    }
    if c.truncated.is_none() && !c.summary_intact {
        say!("  note         the file's summary section, after the data, is missing or damaged");
    }
    Ok(())
}

/// Each drone's logged transitions, one line each, as `skein sim` and `skein fly` print them.
fn print_lifecycle(flight: &LoggedFlight, life: &LoggedLifecycle) {
    if life.transitions.is_empty() {
        return;
    }
    for (i, d) in flight.cfg.drones.iter().enumerate() {
        let path: Vec<String> =
            life.transitions.iter().filter(|(j, _)| *j == i).map(|(_, t)| format!("{} ({})", t.to, t.reason)).collect();
        say!(
            "  drone {:<8} {}",
            d.name,
            if path.is_empty() { "no transitions in the log".into() } else { path.join(" > ") }
        );
    }
    if let Some(why) = &life.aborted {
        say!("  aborted      {why}");
    }
}

/// The summary; "no data" for a metric the log holds nothing for.
fn print_summary(s: &ReportSummary, r_min: f64, c: &LogContents) -> Result<()> {
    let by_end = if c.is_complete() { "" } else { ", by the end of the log" };
    match s.reached {
        Some(r) => {
            let tt = s.transition_time_s.map_or("not all arrived".to_string(), |t| format!("{t:.2} s"));
            say!("  reached      {r}/{} (transition time {tt}){by_end}", s.agents);
        }
        None => say!("  reached      no data (of {} drones)", s.agents),
    }
    match (s.min_distance_m, s.collisions) {
        (Some(d), Some(n)) => say!("  separation   min {d:.3} m (r_min {r_min} m), {n} colliding pairs{by_end}"),
        (None, Some(n)) => say!("  separation   no pairs to measure (r_min {r_min} m), {n} colliding pairs"),
        _ => say!("  separation   no data"),
    }
    match s.qp {
        Some(q) => say!(
            "  controller   {} steps, median {:.0} us, p99 {:.0} us, max {:.0} us",
            q.count,
            q.median_us,
            q.p99_us,
            q.max_us
        ),
        None => say!("  controller   no data (no rounds)"),
    }
    let flown = if matches!(c.kind, FlightKind::SitlSwarm | FlightKind::SitlSwarmLean) { "simulated" } else { "flown" };
    match (s.sim_time_s, s.wall_time_s) {
        (Some(t), Some(w)) => say!("  time         {t:.2} s {flown} in {w:.2} s"),
        (Some(t), None) => say!("  time         {t:.2} s {flown} in the log; wall time no data"),
        (None, Some(w)) => say!("  time         no data ({w:.2} s wall time)"),
        (None, None) => say!("  time         no data"),
    }
    Ok(())
}

/// The verdict as the command's result: `Ok` (0) or [`Unclean`] (2 to 5), naming the log.
fn verdict(log: &Path, f: Findings) -> Result<()> {
    f.verdict().map_err(|u| Unclean { code: u.code, why: format!("{}: {}", log.display(), u.why) }.into())
}
