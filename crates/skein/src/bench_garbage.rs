//! `skein bench garbage`: the station's CPU under a flood of garbage datagrams, flight by flight.

use std::path::Path;

use anyhow::{Result, bail};
use skein_station::bench::garbage::{FloodSpec, GarbageBench, UNAFFECTED_S, run};

use crate::write_json;

/// Fly, print, write.
pub(crate) fn garbage(config: &Path, spec: FloodSpec, json: Option<&Path>) -> Result<()> {
    if !(spec.rate_hz > 0.0 && spec.rate_hz.is_finite() && spec.size_bytes > 0 && spec.size_bytes <= 65_507) {
        bail!("--rate must be positive and --size in 1..=65507 bytes");
    }
    let cfg = crate::shipped::load(config).map_err(anyhow::Error::msg)?;
    let bar = indicatif::ProgressBar::new(1);
    // The flights' own warnings would bury the figures.
    let quiet = tracing::subscriber::NoSubscriber::default();
    let r = tracing::subscriber::with_default(quiet, || {
        run(&cfg, spec, |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        })
    })?;
    bar.finish_and_clear();
    print(&r)?;
    if let Some(path) = json {
        write_json(path, &r)?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn print(r: &GarbageBench) -> Result<()> {
    say!(
        "skein bench garbage: {} over MAVLink on wall time, floods of {} datagrams/s of {} bytes of 0xFE",
        r.config,
        r.rate_hz,
        r.size_bytes
    );
    say!(
        "  {:<8} {:>10} {:>8} {:>12} {:>12} {:>9} {:>10} {:>9} {:>6} {:>10}  aborted",
        "flooded",
        "datagrams",
        "rate/s",
        "station CPU",
        "flood cost",
        "reached",
        "transition",
        "min dist",
        "lost",
        "unaffected"
    );
    let quiet = r.flights.first().map_or(f64::NAN, |f| f.station_cpu_pct);
    for f in &r.flights {
        let cost = if f.target == "none" { String::from("-") } else { format!("{:+.1} %", f.station_cpu_pct - quiet) };
        say!(
            "  {:<8} {:>10} {:>8.0} {:>10.1} % {:>12} {:>5}/{:<3} {:>8} s {:>7.3} m {:>6} {:>10}  {}",
            f.target,
            f.datagrams,
            f.flood_rate_hz,
            f.station_cpu_pct,
            cost,
            f.reached,
            f.agents,
            f.transition_time_s.map_or("-".into(), |t| format!("{t:.2}")),
            f.min_distance_m,
            f.link_lost,
            if f.unaffected { "yes" } else { "NO" },
            f.aborted.as_deref().unwrap_or("no")
        );
    }
    let c = &r.crtp;
    say!(
        "  crtp link (connected socket): {} datagrams sent at it, {} received, polling at 50 Hz: {:.2} % CPU",
        c.datagrams,
        c.received,
        c.poll_cpu_pct
    );
    say!("  (station CPU: the process, SITL included, less the attacker thread; flood cost: less the quiet flight;");
    say!(
        "   unaffected: every drone arrived, nothing aborted, transition time within {UNAFFECTED_S} s of the quiet one's)"
    );
    Ok(())
}
