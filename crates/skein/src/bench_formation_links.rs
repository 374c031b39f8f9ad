//! `skein bench formation-links`: every way of flying a formation config, side by side, with a
//! progress bar; `--json` writes the results.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use skein_station::{
    FormationConfig, SimTransport,
    bench::formation_links::{FormationLinksResult, run, ways},
};

use crate::write_json;

fn transport(name: &str) -> Result<SimTransport> {
    Ok(match name {
        "in-process" => SimTransport::InProcess,
        "udp" => SimTransport::Udp,
        "mavlink" => SimTransport::Mavlink,
        other => bail!("--transports: unknown transport {other:?} (in-process, udp, mavlink)"),
    })
}

/// Run, print, write.
pub(crate) fn formation_links(
    configs: &[PathBuf],
    seeds: u64,
    transports: &[String],
    json: Option<&Path>,
) -> Result<()> {
    if seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    let transports = transports.iter().map(|t| transport(t)).collect::<Result<Vec<_>>>()?;
    let ways = ways(&transports);
    let cfgs =
        configs.iter().map(|p| FormationConfig::load(p).map_err(anyhow::Error::msg)).collect::<Result<Vec<_>>>()?;
    say!(
        "formation through the links: {} config(s), {} ways, seeds 1..={seeds} ({} flights)",
        cfgs.len(),
        ways.len(),
        cfgs.len() * ways.len() * seeds as usize
    );
    let mut results = Vec::with_capacity(cfgs.len());
    for cfg in &cfgs {
        let bar = indicatif::ProgressBar::new((ways.len() as u64) * seeds);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} flights, {elapsed} elapsed, eta {eta}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message(cfg.name.clone());
        let r = run(cfg, &ways, seeds, &mut |done, _| bar.set_position(done as u64));
        bar.finish_and_clear();
        let r = r.with_context(|| format!("flying {}", cfg.name))?;
        print(&r)?;
        results.push(r);
    }
    if let Some(path) = json {
        write_json(path, &serde_json::json!({ "configs": results }))?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn print(r: &FormationLinksResult) -> Result<()> {
    say!("");
    say!("{} ({}, {} steps), mean over seeds 1..={}", r.config, r.controller, r.steps, r.seeds);
    say!("  {:<44} {:>8} {:>10} {:>9} {:>16} {:>7}", "way", "e", "max e(k)", "max P_ij", "leader mean/max", "clean");
    for w in &r.ways {
        let clean = w.clean_flights.map_or("-".to_string(), |c| format!("{c}/{}", r.seeds));
        say!(
            "  {:<44} {:>8.4} {:>10.4} {:>9.3} {:>8.3}/{:<7.3} {:>7}",
            w.label,
            w.e_mean,
            w.max_step_error,
            w.p_degraded_max,
            w.leader_tracking_mean_m,
            w.leader_tracking_max_m,
            clean
        );
    }
    Ok(())
}
