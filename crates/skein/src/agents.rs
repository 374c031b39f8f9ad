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

/// Where the controllers run: `skein sim` and `skein fly`'s flags.
#[derive(Debug, clap::Args)]
pub struct BusArgs {
    /// Where the controllers run: tasks of this process, or agent processes over Zenoh
    /// (`docs/agents.md`) [default: in-process].
    #[arg(long, value_enum)]
    pub bus: Option<Bus>,
    /// With --bus zenoh: start one agent process per drone here, or wait for agents started
    /// elsewhere (`skein agent`) [default: processes].
    #[arg(long, value_enum)]
    pub agents: Option<AgentsMode>,
    /// With --bus zenoh: the endpoint the station listens on [default: a free loopback port;
    /// tcp/127.0.0.1:7447 with --agents external].
    #[arg(long)]
    pub listen: Option<String>,
}

impl BusArgs {
    /// The [`BusRuntime`] these flags ask for.
    pub fn runtime(self) -> Result<BusRuntime> {
        let Self { bus, agents, listen } = self;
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
                let listen = listen.or_else(|| spawn.is_none().then(|| "tcp/127.0.0.1:7447".to_string()));
                let min_reply_timeout = std::time::Duration::ZERO;
                Ok(BusRuntime::Zenoh(ZenohBus { listen, spawn, join_timeout: JOIN_TIMEOUT, min_reply_timeout }))
            }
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

/// `skein bench agents`.
pub fn bench(
    agents: &[usize],
    modes: &[String],
    seed: u64,
    dir: &std::path::Path,
    json: Option<&std::path::Path>,
) -> Result<()> {
    use skein_station::bench::agents::{Mode, run_case};
    if !cfg!(feature = "zenoh") {
        bail!("this skein was built without Zenoh: build it with `cargo build --release --features zenoh`");
    }
    let modes: Vec<Mode> = modes
        .iter()
        .map(|m| match m.as_str() {
            "free-running" => Ok(Mode::FreeRunning),
            "lockstep" => Ok(Mode::Lockstep),
            other => bail!("unknown mode `{other}` (free-running, lockstep)"),
        })
        .collect::<Result<_>>()?;
    if agents.contains(&0) {
        bail!("--agents must be at least 1");
    }
    let exe = std::env::current_exe().context("finding the skein executable")?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let bar = indicatif::ProgressBar::new((agents.len() * modes.len()) as u64);
    let mut cases = Vec::new();
    for &n in agents {
        for &mode in &modes {
            let case = tracing::subscriber::with_default(tracing::subscriber::NoSubscriber::default(), || {
                run_case(n, mode, seed, &exe, dir)
            })
            .with_context(|| format!("{n} agents, {mode:?}"))?;
            cases.push(case);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    say!(
        "skein bench agents: each drone's controller a `skein agent` process, the station a Zenoh router, on loopback ({cores} cores)"
    );
    say!(
        "  {:>6} {:<12} {:>17} {:>6} {:>18} {:>18} {:>18} {:>8} {:>5} {:>7} {:>12} {:>14}",
        "agents",
        "mode",
        "round trip ms",
        "missed",
        "station>agent",
        "agent>station",
        "agent>each agent",
        "reached",
        "pairs",
        "min m",
        "transition s",
        "sim / wall s"
    );
    for c in &cases {
        let kb = |(m, k): (f64, f64)| format!("{m:.2} msg {k:.2} kB");
        say!(
            "  {:>6} {:<12} {:>17} {:>6} {:>18} {:>18} {:>18} {:>8} {:>5} {:>7.3} {:>12} {:>14}",
            c.agents,
            if c.mode == Mode::Lockstep { "lockstep" } else { "free-running" },
            format!("{:.1} / {:.1}", c.round_trip_ms.median, c.round_trip_ms.p99),
            c.missed_rounds,
            kb(c.station_to_agent),
            kb(c.agent_to_station),
            kb(c.agent_to_agent),
            c.reached,
            c.collisions,
            c.min_distance_m,
            c.transition_time_s.map_or("-".into(), |t| format!("{t:.2}")),
            format!("{:.1} / {:.1}", c.sim_time_s, c.wall_time_s)
        );
    }
    say!("  (round trip: station to agent and back, the solve included; kB per drone and round)");
    if let Some(path) = json {
        let v = serde_json::json!({ "benchmark": "agents", "seed": seed, "cores": cores, "cases": cases });
        crate::write_json(path, &v)?;
        say!("results written to {}", path.display());
    }
    Ok(())
}
