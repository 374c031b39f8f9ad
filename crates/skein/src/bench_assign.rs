//! `skein bench assignment`: the optimum against the auction, and assignment in flight.

use std::path::Path;

use anyhow::{Result, bail};
use skein_station::bench::assign::{AssignmentBench, FlightResult, fly_methods, random_transitions, run_sizes};
use skein_station::config::BusConfig;

use crate::{BENCH_CONFIG, DEFAULT_CONFIG, shipped, write_json};

/// What `skein bench assignment` was asked.
pub(crate) struct AssignArgs<'a> {
    pub agents: &'a [usize],
    pub delay: u32,
    pub loss: f64,
    pub epsilon: f64,
    pub seed: u64,
    pub trials: usize,
    pub transition_agents: usize,
    pub json: Option<&'a Path>,
}

/// Run, print, write.
pub(crate) fn assignment(a: &AssignArgs<'_>) -> Result<()> {
    let epsilon_ok = a.epsilon > 0.0 && a.epsilon <= 1.0;
    if !(0.0..1.0).contains(&a.loss) || !epsilon_ok || a.delay > 100 {
        bail!("--loss must be in [0, 1), --epsilon in (0, 1] m^2, --delay at most 100 rounds");
    }
    if a.agents.iter().any(|n| !(1..=5000).contains(n)) {
        bail!("--agents: each size in 1..=5000");
    }
    let bus = BusConfig { delay_rounds: a.delay, drop_prob: a.loss, ..BusConfig::default() };
    let bar = indicatif::ProgressBar::new((a.agents.len() * 2 + 3 + 3 * a.trials) as u64);
    let quiet = tracing::subscriber::NoSubscriber::default();
    let r = tracing::subscriber::with_default(quiet, || -> Result<AssignmentBench> {
        let agents = run_sizes(a.agents, bus, a.epsilon, a.seed, |_| bar.inc(1))?;
        let poster = shipped::load(Path::new(DEFAULT_CONFIG)).map_err(anyhow::Error::msg)?;
        let name = poster.name.clone();
        let mut flights = fly_methods(&[(poster, a.seed)], &name, a.epsilon, || bar.inc(1))?;
        if a.trials > 0 {
            let template = shipped::load_template(Path::new(BENCH_CONFIG)).map_err(anyhow::Error::msg)?;
            flights.extend(random_transitions(&template, a.transition_agents, a.trials, a.seed, a.epsilon, || {
                bar.inc(1)
            })?);
        }
        Ok(AssignmentBench { agents, bus, epsilon_m2: a.epsilon, flights })
    })?;
    bar.finish_and_clear();
    print(&r);
    if let Some(path) = a.json {
        write_json(path, &r)?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn print(r: &AssignmentBench) {
    say!(
        "skein bench assignment: squared distances, auction epsilon {} m^2 over a bus with delay {} rounds, loss {}",
        r.epsilon_m2,
        r.bus.delay_rounds,
        r.bus.drop_prob
    );
    say!("  {:>6}  {:<10} {:>10} {:>10} {:>8} {:>12}", "agents", "method", "cost/opt", "wall", "rounds", "messages");
    let mut sizes: Vec<(&String, _)> = r.agents.iter().collect();
    sizes.sort_by_key(|(n, _)| n.parse::<usize>().unwrap_or(usize::MAX));
    for (n, row) in sizes {
        for (method, m) in row {
            say!(
                "  {n:>6}  {method:<10} {:>10.6} {:>7.1} ms {:>8} {:>12}",
                m.cost_ratio,
                m.wall_ms,
                m.rounds.map_or("-".into(), |x| x.to_string()),
                m.messages.map_or("-".into(), |x| x.to_string())
            );
        }
    }
    say!("  {:<12} {:<10} {:>10} {:>10} {:>16}", "flight", "goals", "arrived", "transition", "total distance");
    for f in &r.flights {
        say!("  {}", flight_line(f));
    }
}

fn flight_line(f: &FlightResult) -> String {
    format!(
        "{:<12} {:<10} {:>4} of {:<3} {:>10} {:>14.2} m",
        f.scenario,
        f.method.to_string(),
        f.success,
        f.trials,
        f.transition_time_s.map_or("-".into(), |t| format!("{t:.2} s")),
        f.total_distance_m
    )
}
