//! `skein agent` and `skein sim --bus zenoh`: drone controllers as processes over Zenoh.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use skein_station::{BusRuntime, ZenohBus, bus::WireStats};

/// `skein agent`'s arguments.
#[derive(Debug, clap::Args)]
pub struct AgentArgs {
    /// Flight config (the station's).
    pub config: PathBuf,
    /// Which drone's controller to run (its `name` in the config).
    #[arg(long)]
    pub drone: String,
    /// The station's Zenoh endpoint.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub connect: String,
    /// Seed of the `[bus]` losses and delays injected on what reaches this agent.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// `skein sim --bus`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Bus {
    /// Controllers as tasks of the station's process.
    InProcess,
    /// Controllers as agent processes over Zenoh (build with `--features zenoh`).
    Zenoh,
}

/// `skein sim --agents`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AgentsMode {
    /// The station starts one `skein agent` process per drone on this machine.
    Processes,
    /// Agents are started by someone else (`skein agent ... --connect`), here or elsewhere.
    External,
}

/// How long `skein sim --bus zenoh` waits for its agents.
const JOIN_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(60);

/// The [`BusRuntime`] of `skein sim` and `skein fly`'s flags.
pub fn bus_runtime(bus: Option<Bus>, agents: Option<AgentsMode>, listen: Option<String>) -> Result<BusRuntime> {
    match bus.unwrap_or(Bus::InProcess) {
        Bus::InProcess if agents.is_some() || listen.is_some() => bail!("--agents and --listen need --bus zenoh"),
        Bus::InProcess => Ok(BusRuntime::InProcess),
        Bus::Zenoh => {
            if !cfg!(feature = "zenoh") {
                bail!("this skein was built without Zenoh: build it with `cargo build --release --features zenoh`");
            }
            let spawn = match agents.unwrap_or(AgentsMode::Processes) {
                AgentsMode::Processes => Some(std::env::current_exe().context("finding the skein executable")?),
                AgentsMode::External => None,
            };
            let listen = match (listen, spawn.is_none()) {
                (Some(l), _) => Some(l),
                (None, true) => Some("tcp/127.0.0.1:7447".to_string()),
                (None, false) => None,
            };
            let min_reply_timeout = std::time::Duration::ZERO;
            Ok(BusRuntime::Zenoh(ZenohBus { listen, spawn, join_timeout: JOIN_TIMEOUT, min_reply_timeout }))
        }
    }
}

/// Run one drone's controller as an agent until its station goes away.
#[cfg(feature = "zenoh")]
pub fn agent(a: &AgentArgs) -> Result<()> {
    let cfg = skein_station::FlightConfig::load(&a.config)?;
    let s = skein_station::agents::run_agent(&cfg, &a.drone, &a.connect, a.seed)
        .with_context(|| format!("agent of {} at {}", a.drone, a.connect))?;
    tracing::info!(
        "agent {}: {} rounds planned, {} incomplete, {} bad messages",
        a.drone,
        s.rounds,
        s.incomplete,
        s.bad
    );
    Ok(())
}

/// Without Zenoh there are no agents.
#[cfg(not(feature = "zenoh"))]
pub fn agent(_: &AgentArgs) -> Result<()> {
    bail!("this skein was built without Zenoh: build it with `cargo build --release --features zenoh`")
}

/// What went over Zenoh, one line.
pub fn print_wire(w: &WireStats, drones: usize) {
    let mut rt: Vec<f64> = w.round_trip_us.clone();
    rt.sort_by(f64::total_cmp);
    let q = |p: f64| rt.get(((rt.len() as f64 - 1.0) * p).round() as usize).copied().unwrap_or(f64::NAN) * 1e-3;
    let per = |x: u64| x as f64 / w.rounds.max(1) as f64;
    say!(
        "  zenoh        {drones} agents, {} rounds ({} missed): plan round trip median {:.2} ms, p99 {:.2} ms",
        w.rounds,
        w.missed,
        q(0.5),
        q(0.99)
    );
    say!(
        "               per drone and round: station sent {:.2} msgs / {:.2} kB; agent sent {:.2} plans / {:.2} kB to the station, {:.2} / {:.2} kB to each of {} agents",
        per(w.sent.0),
        per(w.sent.1) * 1e-3,
        per(w.steps.0),
        per(w.steps.1) * 1e-3,
        per(w.plans.0),
        per(w.plans.1) * 1e-3,
        drones.saturating_sub(1)
    );
    if w.bad > 0 {
        say!("               {} messages did not decode", w.bad);
    }
}
