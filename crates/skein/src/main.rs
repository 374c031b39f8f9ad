//! `skein`: the ground station's command line.

use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use skein_metrics::Summary;
use skein_station::{
    FlightConfig, SimOptions, SimTransport,
    bench::{SizeResult, TransitionSpec, run_transitions},
    report::LoggedFlight,
    run_sim_with,
};

/// `println!` that returns the write error instead of panicking (a closed pipe is not a bug).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout(), $($arg)*)?
    }};
}

/// The default flight: the poster's 10-drone transition.
const DEFAULT_CONFIG: &str = "configs/sim/poster-10.toml";
/// Template of the transitions benchmark.
const BENCH_CONFIG: &str = "configs/bench/transitions.toml";

#[derive(Parser)]
#[command(name = "skein", version, about = "Fly a drone swarm with distributed MPC")]
struct Cli {
    /// More log output (-v info, -vv debug).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Fly a config in SITL (default: the poster's 10-drone transition).
    Sim {
        /// Flight config.
        #[arg(default_value = DEFAULT_CONFIG)]
        config: PathBuf,
        /// Seed of sensor noise, gusts and packet loss.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Write the summary as JSON here.
        #[arg(long)]
        summary_json: Option<PathBuf>,
        /// Worker threads for the controllers (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// Write the flight log here (default: runs/<config>-<UTC time>.mcap).
        #[arg(long, conflicts_with = "no_log")]
        log: Option<PathBuf>,
        /// Do not write a flight log.
        #[arg(long)]
        no_log: bool,
        /// Pace the simulation at wall-clock speed, as a real flight runs.
        #[arg(long)]
        realtime: bool,
        /// Serve the flight live to the Foxglove app (WebSocket); implies --realtime.
        #[arg(long, num_args = 0..=1, default_missing_value = "127.0.0.1:8765", value_name = "ADDR")]
        live: Option<std::net::SocketAddr>,
        /// How the station reaches the simulated drones: function calls, CRTP over UDP
        /// (Crazyflies, one socket each) or MAVLink over UDP (PX4 vehicles on one socket).
        #[arg(long, value_enum, default_value_t = Transport::InProcess)]
        transport: Transport,
    },
    /// Host the config's drones, simulated, behind real sockets on wall time (udp:// drones as
    /// CRTP Crazyflies, mavlink+udp:// drones as PX4 vehicles), for cflib, a GCS or a station.
    Sitl {
        /// Flight config whose drones to host.
        config: PathBuf,
        /// Seed of gusts and noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Stop after this many seconds (default: run until interrupted).
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Recompute a flight's summary from its log, and draw its plots.
    Report {
        /// The flight log (.mcap).
        log: PathBuf,
        /// Write the summary as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write PNG and SVG plots into this directory.
        #[arg(long)]
        plots: Option<PathBuf>,
    },
    /// Re-run the controllers on a log's inputs.
    Replay {
        /// The flight log (.mcap).
        log: PathBuf,
        /// Compare every replayed plan with the logged one, bit for bit; fail at the first difference.
        #[arg(long)]
        check: bool,
        /// Replay with this config instead of the one in the log (to see what a change does).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Check configs and report every problem with file, key and reason.
    Validate {
        /// Config files.
        #[arg(required = true)]
        configs: Vec<PathBuf>,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        bench: BenchCmd,
    },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Setpoint streaming over real loopback sockets: throughput and plan-to-wire latency.
    Links {
        /// Drones streamed to.
        #[arg(long, default_value_t = 100)]
        drones: usize,
        /// Wall time per wire format (s).
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// What a flight log costs: MB per drone-minute, recorder time per round.
    Logging {
        /// Swarm sizes.
        #[arg(long, value_delimiter = ',', default_values_t = vec![10, 100])]
        agents: Vec<usize>,
        /// Where the logs go (kept for inspection).
        #[arg(long, default_value = "runs/bench-logging")]
        dir: PathBuf,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Random point-to-point transitions (Luis & Schoellig, RA-L 2019).
    Transitions {
        /// Swarm sizes.
        #[arg(long, value_delimiter = ',', default_values_t = vec![4, 8, 12, 16, 20, 30])]
        agents: Vec<usize>,
        /// Trials per size.
        #[arg(long, default_value_t = 20)]
        trials: usize,
        /// Seed of the random scenarios (and of each flight's noise).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Controller template.
        #[arg(long, default_value = BENCH_CONFIG)]
        config: PathBuf,
    },
}

fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if is_broken_pipe(&e) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// True when the error is stdout having been closed by the reader (e.g. `skein sim | head`).
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
}

fn run(cli: Cli) -> Result<()> {
    let level = match cli.verbose {
        0 => tracing::Level::WARN,
        1 => tracing::Level::INFO,
        _ => tracing::Level::DEBUG,
    };
    tracing_subscriber::fmt().with_max_level(level).with_writer(std::io::stderr).init();
    match cli.command {
        Cmd::Sim { config, seed, summary_json, threads, log, no_log, realtime, live, transport } => {
            let log = if no_log { None } else { Some(log) };
            let transport = match transport {
                Transport::InProcess => SimTransport::InProcess,
                Transport::Udp => SimTransport::Udp,
                Transport::Mavlink => SimTransport::Mavlink,
            };
            sim(&config, seed, summary_json.as_deref(), SimFlags { threads, log, realtime, live, transport })
        }
        Cmd::Sitl { config, seed, duration } => sitl(&config, seed, duration),
        Cmd::Report { log, json, plots } => report(&log, json.as_deref(), plots.as_deref()),
        Cmd::Replay { log, check, config } => replay(&log, check, config.as_deref()),
        Cmd::Validate { configs } => validate(&configs),
        Cmd::Bench { bench: BenchCmd::Transitions { agents, trials, seed, json, config } } => {
            transitions(&config, &agents, trials, seed, json.as_deref())
        }
        Cmd::Bench { bench: BenchCmd::Logging { agents, dir, json } } => logging(&agents, &dir, json.as_deref()),
        Cmd::Bench { bench: BenchCmd::Links { drones, seconds, json } } => links(drones, seconds, json.as_deref()),
    }
}

/// How `skein sim` runs: threads, log (`None`: no log; `Some(None)`: default path), pacing.
struct SimFlags {
    threads: Option<usize>,
    log: Option<Option<PathBuf>>,
    realtime: bool,
    live: Option<std::net::SocketAddr>,
    transport: SimTransport,
}

/// `skein sim --transport`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Transport {
    /// Function calls into the simulation.
    InProcess,
    /// CRTP datagrams over loopback UDP, one socket per Crazyflie.
    Udp,
    /// MAVLink over loopback UDP, PX4 vehicles on one socket.
    Mavlink,
}

fn sim(config: &Path, seed: u64, summary_json: Option<&Path>, flags: SimFlags) -> Result<()> {
    let cfg = FlightConfig::load(config).map_err(anyhow::Error::msg)?;
    say!("skein sim: {} ({} drones, seed {seed})", cfg.name, cfg.drones.len());
    let log = flags.log.map(|l| l.unwrap_or_else(|| default_log_path(&cfg.name)));
    if let Some(addr) = flags.live {
        say!("  live view    ws://{addr} (Foxglove: Open connection, Foxglove WebSocket)");
    }
    let options = SimOptions {
        threads: flags.threads,
        log,
        live: flags.live,
        realtime: flags.realtime,
        transport: flags.transport,
    };
    let out = run_sim_with(&cfg, seed, &options).with_context(|| format!("flying {}", config.display()))?;
    print_summary(&out.summary, cfg.mpc.r_min_m)?;
    let r = &out.report;
    say!(
        "  rounds {}: {} optimal, {} reduced accuracy, {} kept previous plan, {} braked; max near-term slack {:.4} m",
        r.rounds,
        r.outcomes.optimal,
        r.outcomes.reduced,
        r.outcomes.keep_previous,
        r.outcomes.brake,
        r.max_slack_m
    );
    match &out.log {
        Some((path, Ok(n))) => say!("  log          {} ({n} messages)", path.display()),
        Some((path, Err(e))) => eprintln!("warning: flight log {} incomplete: {e}", path.display()),
        None => {}
    }
    if let Some(path) = summary_json {
        write_json(path, &out.summary)?;
        say!("  summary written to {}", path.display());
    }
    Ok(())
}

/// `runs/<config name>-<UTC time>.mcap`.
fn default_log_path(name: &str) -> PathBuf {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    let (h, m, s) = (rem / 3600, rem / 60 % 60, rem % 60);
    PathBuf::from(format!("runs/{name}-{year:04}{month:02}{day:02}T{h:02}{m:02}{s:02}Z.mcap"))
}

fn report(log: &Path, json: Option<&Path>, plots: Option<&Path>) -> Result<()> {
    let flight = LoggedFlight::open(log).with_context(|| format!("reading {}", log.display()))?;
    if let Some(why) = &flight.log.truncated {
        eprintln!("warning: {} ends early ({why}); reporting what it holds", log.display());
    }
    let summary = flight.summary().with_context(|| format!("summarising {}", log.display()))?;
    say!("skein report: {} ({} drones)", flight.cfg.name, flight.cfg.drones.len());
    print_summary(&summary, flight.cfg.mpc.r_min_m)?;
    if let Some(path) = json {
        write_json(path, &summary)?;
        say!("  summary written to {}", path.display());
    }
    if let Some(dir) = plots {
        let files = flight.write_plots(dir).with_context(|| format!("plotting into {}", dir.display()))?;
        say!("  {} plot files written to {}", files.len(), dir.display());
    }
    Ok(())
}

fn replay(log: &Path, check: bool, config: Option<&Path>) -> Result<()> {
    let flight = LoggedFlight::open(log).with_context(|| format!("reading {}", log.display()))?;
    let cfg = match config {
        Some(path) => FlightConfig::load(path).map_err(anyhow::Error::msg)?,
        None => flight.cfg.clone(),
    };
    let (steps, divergence) = skein_station::replay::check(&flight, &cfg)?;
    match divergence {
        None => {
            say!("skein replay: {steps} controller steps reproduced bit for bit");
            Ok(())
        }
        Some(d) if check => bail!("replay diverges at round {} ({}): {}", d.round, d.drone, d.what),
        Some(d) => {
            say!("skein replay: {steps} steps reproduced, then round {} ({}): {}", d.round, d.drone, d.what);
            Ok(())
        }
    }
}

fn print_summary(s: &Summary, r_min: f64) -> Result<()> {
    let tt = s.transition_time_s.map_or("not all arrived".to_string(), |t| format!("{t:.2} s"));
    say!("  reached      {}/{} (transition time {tt})", s.reached, s.agents);
    say!("  separation   min {:.3} m (r_min {r_min} m), {} colliding pairs", s.min_distance_m, s.collisions);
    say!(
        "  controller   {} steps, median {:.0} us, p99 {:.0} us, max {:.0} us",
        s.qp.count,
        s.qp.median_us,
        s.qp.p99_us,
        s.qp.max_us
    );
    say!("  time         {:.2} s simulated in {:.2} s", s.sim_time_s, s.wall_time_s);
    Ok(())
}

fn validate(configs: &[PathBuf]) -> Result<()> {
    let mut bad = 0;
    for path in configs {
        match FlightConfig::load(path) {
            Ok(cfg) => say!("{}: ok ({}, {} drones)", path.display(), cfg.name, cfg.drones.len()),
            Err(e) => {
                eprintln!("{e}");
                bad += 1;
            }
        }
    }
    if bad > 0 {
        bail!("{bad} of {} configs invalid", configs.len());
    }
    Ok(())
}

fn transitions(config: &Path, agents: &[usize], trials: usize, seed: u64, json: Option<&Path>) -> Result<()> {
    let template = FlightConfig::load_template(config).map_err(anyhow::Error::msg)?;
    let spec = TransitionSpec::default();
    let bar = indicatif::ProgressBar::new((agents.len() * trials) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} trials, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let results = run_transitions(&template, &spec, agents, trials, seed, |done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    print_transitions(&results)?;
    if let Some(path) = json {
        let keyed: BTreeMap<String, &SizeResult> = results.iter().map(|(n, r)| (n.to_string(), r)).collect();
        write_json(path, &serde_json::json!({ "benchmark": "transitions", "seed": seed, "agents": keyed }))?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn sitl(config: &Path, seed: u64, duration: Option<f64>) -> Result<()> {
    let cfg = FlightConfig::load(config).map_err(anyhow::Error::msg)?;
    let duration = match duration {
        Some(d) if d.is_finite() && d > 0.0 => Some(std::time::Duration::from_secs_f64(d)),
        Some(d) => bail!("--duration must be positive, got {d}"),
        None => None,
    };
    say!("skein sitl: hosting {} drones of {}", cfg.drones.len(), cfg.name);
    let mut first = true;
    let last = skein_station::sitl_host::serve(&cfg, seed, duration, |st| {
        if std::mem::take(&mut first) {
            for (name, addr, _) in &st.drones {
                say_err(&format!("  {name:<8} on {addr}"));
            }
        }
        let line: Vec<String> =
            st.drones.iter().map(|(n, _, p)| format!("{n} ({:.2}, {:.2}, {:.2})", p.x, p.y, p.z)).collect();
        say_err(&format!("t {:6.1} s  {}", st.t_s, line.join("  ")));
    })
    .with_context(|| format!("hosting {}", config.display()))?;
    for (name, _, p) in &last.drones {
        say!("{name} {:.4} {:.4} {:.4}", p.x, p.y, p.z);
    }
    Ok(())
}

/// A status line on stderr (stdout carries results).
fn say_err(line: &str) {
    eprintln!("{line}");
}

fn links(drones: usize, seconds: f64, json: Option<&Path>) -> Result<()> {
    use skein_station::bench_links::{Wire, run_links};
    if !(drones > 0 && seconds > 0.0 && seconds.is_finite()) {
        bail!("--drones and --seconds must be positive");
    }
    say!("streaming full-state setpoints to {drones} drones over loopback UDP for {seconds} s per wire");
    say!(
        "{:>8} {:>12} {:>12} {:>10} {:>12} {:>14} {:>12}",
        "wire",
        "sent/s",
        "received/s",
        "delivered",
        "per drone Hz",
        "latency med us",
        "p99 us"
    );
    let mut results = Vec::new();
    for wire in [Wire::Crtp, Wire::Mavlink] {
        let r = run_links(wire, drones, seconds).with_context(|| format!("{wire:?} stream"))?;
        say!(
            "{:>8} {:>12.0} {:>12.0} {:>9.1}% {:>12.0} {:>14.1} {:>12.1}",
            format!("{wire:?}").to_lowercase(),
            r.sent_per_s,
            r.received_per_s,
            r.delivered * 100.0,
            r.per_drone_hz,
            r.latency_median_us,
            r.latency_p99_us
        );
        results.push(r);
    }
    if let Some(path) = json {
        write_json(path, &results)?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn logging(agents: &[usize], dir: &Path, json: Option<&Path>) -> Result<()> {
    let template = FlightConfig::load(Path::new(DEFAULT_CONFIG)).map_err(anyhow::Error::msg)?;
    let results = skein_station::bench_logging::run_logging(&template, agents, dir)?;
    say!(
        "{:>6} {:>9} {:>10} {:>10} {:>14} {:>16} {:>14}",
        "N",
        "flight s",
        "log MB",
        "messages",
        "MB/drone-min",
        "log us/round",
        "step us mean"
    );
    for r in &results {
        say!(
            "{:>6} {:>9.2} {:>10.2} {:>10} {:>14.3} {:>16.0} {:>14.0}",
            r.agents,
            r.flight_s,
            r.bytes as f64 / 1e6,
            r.messages,
            r.mb_per_drone_minute,
            r.log_us_per_round,
            r.step_us_mean
        );
    }
    if let Some(path) = json {
        write_json(path, &results)?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn print_transitions(results: &BTreeMap<usize, SizeResult>) -> Result<()> {
    say!(
        "{:>4} {:>7} {:>9} {:>14} {:>10} {:>9} {:>9}",
        "N",
        "trials",
        "success",
        "transition s",
        "compute s",
        "med us",
        "p99 us"
    );
    for (n, r) in results {
        let tt = match (r.transition_time_mean_s, r.transition_time_std_s) {
            (Some(m), Some(s)) => format!("{m:.2} +- {s:.2}"),
            _ => "-".into(),
        };
        say!(
            "{n:>4} {:>7} {:>8.0}% {tt:>14} {:>10.2} {:>9.0} {:>9.0}",
            r.trials,
            100.0 * r.success_rate,
            r.compute_time_total_s,
            r.qp.median_us,
            r.qp.p99_us
        );
    }
    Ok(())
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}
