//! `skein sim` and `validate` on formation configs, and their summary as `sim` and `report`
//! print it (`docs/formation.md`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use skein_station::{
    ConfigError, FlightConfig, FormationConfig, FormationOptions, FormationSummary,
    formation_log::DEGRADATION_EPS_M,
    formation_sim::{self, ConfigKind},
    formation_station::{self, Sensing},
    swarm::FlightReport,
};

/// A formation config as the swarm config it flies through the station as (`skein sim
/// --transport`, `skein sitl`, `skein fly`).
pub(crate) fn station_config(config: &Path) -> Result<FlightConfig> {
    let cfg = FormationConfig::load(config).map_err(anyhow::Error::msg)?;
    formation_station::flight_config(&cfg, &config.display().to_string()).map_err(anyhow::Error::msg)
}

/// `skein fly` flies what the drones sense: Table 4.1's simulated sensor noise is for SITL.
pub(crate) fn refuse_simulated_sensing(cfg: &FlightConfig) -> Result<()> {
    let Some(f) = cfg.formation.as_deref() else { return Ok(()) };
    if formation_station::sensing(f, &cfg.file).map_err(anyhow::Error::msg)? == Sensing::Table41 {
        bail!(
            "{}: station.sensing = \"table41\" adds simulated sensor noise, for SITL flights only \
             (`skein sim --transport ...`); remove it to fly",
            cfg.file
        );
    }
    Ok(())
}

/// After a formation flight through the station: its formation summary (eq. 4.1-4.5 from the
/// station's mocap estimates); nothing for a point-to-point flight.
pub(crate) fn print_station(cfg: &FlightConfig, report: &FlightReport, wall_time_s: f64) -> Result<()> {
    let (Some(f), Some(r)) = (cfg.formation.as_deref(), report.formation.as_ref()) else { return Ok(()) };
    let s = formation_station::summary(f, &r.records, r.messages, wall_time_s);
    say!(
        "  formation    {} ({}), {} of {} steps flown, from the station's mocap estimates",
        s.controller,
        s.agents.join(", "),
        s.steps,
        r.planned_steps
    );
    print_summary(&s, true)
}

/// `skein sim` options that a formation flight cannot honour, by flag name, if given.
pub(crate) struct Unsupported {
    pub(crate) threads: bool,
    pub(crate) realtime: bool,
    pub(crate) live: bool,
    pub(crate) natnet: bool,
}

/// `skein sim CONFIG` on a formation config. `seed` overrides the config's `seed` when given.
pub(crate) fn sim(
    config: &Path,
    seed: Option<u64>,
    summary_json: Option<&Path>,
    log: Option<Option<PathBuf>>,
    unsupported: &Unsupported,
) -> Result<()> {
    let given: Vec<&str> = [
        (unsupported.threads, "--threads"),
        (unsupported.realtime, "--realtime"),
        (unsupported.live, "--live"),
        (unsupported.natnet, "--natnet"),
    ]
    .into_iter()
    .filter_map(|(given, flag)| given.then_some(flag))
    .collect();
    if !given.is_empty() {
        bail!(
            "{} is a formation config: {} not apply to its pure closed loop (one in-process loop on \
             simulated time, with no station, links or mocap); add --transport in-process|udp|mavlink \
             to fly it through the station (docs/formation.md)",
            config.display(),
            if given.len() == 1 { format!("{} does", given[0]) } else { format!("{} do", given.join(", ")) }
        );
    }
    let mut cfg = FormationConfig::load(config).map_err(anyhow::Error::msg)?;
    if let Some(seed) = seed {
        cfg.spec.seed = seed;
    }
    let followers = cfg.agent_names().len().saturating_sub(1);
    say!(
        "skein sim: {} (formation: {}, leader + {followers} followers, seed {})",
        cfg.name,
        cfg.spec.controller.name(),
        cfg.spec.seed
    );
    let log = log.map(|l| l.unwrap_or_else(|| crate::default_log_path(&cfg.name)));
    let out =
        formation_sim::fly(&cfg, &FormationOptions { log }).with_context(|| format!("flying {}", config.display()))?;
    print_summary(&out.summary, true)?;
    match &out.log {
        Some((path, Ok(n))) => say!("  log          {} ({n} messages)", path.display()),
        Some((path, Err(e))) => tell!("warning: flight log {} incomplete: {e}", path.display()),
        None => {}
    }
    if let Some(path) = summary_json {
        crate::write_json(path, &out.summary)?;
        say!("  summary written to {}", path.display());
    }
    Ok(())
}

/// Why `skein sim`, `sitl` and `fly` refuse a scenario file.
pub(crate) fn scenario_not_a_flight(path: &Path) -> String {
    format!(
        "{} is a formation scenario, not a flight config: name it in a formation config's \
         `scenario_file` (as configs/formation/velocity-sharing.toml does) and fly that",
        path.display()
    )
}

/// `skein validate` of one formation config or scenario file: what it holds (with the drones
/// it flies through the station as), or the first problem.
pub(crate) fn validate(path: &Path) -> Result<String, ConfigError> {
    if ConfigKind::of_file(path) == ConfigKind::Scenario {
        let (spec, scenario) = formation_sim::load_scenario(path)?;
        return Ok(format!(
            "(formation scenario, leader + {} followers, {} steps of {} s)",
            spec.formation.slots_m.len(),
            scenario.steps(),
            scenario.dt_s
        ));
    }
    let cfg = FormationConfig::load(path)?;
    let file = path.display().to_string();
    let steps = cfg.steps().map_err(|e| ConfigError::new(&file, "scenario", e.to_string()))?;
    let station = formation_station::flight_config(&cfg, &file)?;
    let drones: Vec<String> = station.drones.iter().map(|d| format!("{} {}", d.name, d.uri)).collect();
    Ok(format!(
        "(formation, {}, leader + {} followers, {steps} steps); through the station: {}",
        cfg.spec.controller.name(),
        cfg.agent_names().len().saturating_sub(1),
        drones.join(", ")
    ))
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

pub(crate) fn print_summary(s: &FormationSummary, has_end: bool) -> Result<()> {
    let wall = if has_end { format!("{:.2} s", s.wall_time_s) } else { "wall time no data".into() };
    say!("  steps        {} ({:.2} s simulated in {wall}), feedback {}", s.steps, s.sim_time_s, s.feedback);
    say!("  channel      {}", s.channel);
    say!(
        "  formation    e {} (eq. 4.1, the mean of e(k)); max e(k) {} at t {} s; final e(k) {}",
        opt(s.overall_error, 4),
        opt(s.max_step_error, 4),
        opt(s.max_step_error_t_s, 2),
        opt(s.final_step_error, 4)
    );
    for p in &s.pairs {
        say!(
            "  pair {:<11} e_ij mean {:.3} m, max {:.3} m; P_ij({DEGRADATION_EPS_M} m) {:.3}",
            p.name,
            p.mean_e_m,
            p.max_e_m,
            p.p_degraded
        );
    }
    say!(
        "  leader       reference tracking mean {} m, max {} m",
        opt(s.leader_tracking_mean_m, 3),
        opt(s.leader_tracking_max_m, 3)
    );
    say!(
        "  controller   {} solves, median {:.0} us, p99 {:.0} us, max {:.0} us",
        s.solve.count,
        s.solve.median_us,
        s.solve.p99_us,
        s.solve.max_us
    );
    let m = &s.messages;
    let lost = if m.sent == 0 { 0.0 } else { 100.0 * m.dropped as f64 / m.sent as f64 };
    if has_end {
        say!("  messages     sent {}, lost {} ({lost:.1} %), delivered {}", m.sent, m.dropped, m.delivered);
    } else {
        say!("  messages     no data (counted in /formation/summary, which the log lacks)");
    }
    Ok(())
}
