//! `skein`: the ground station's command line.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use skein_metrics::Summary;
use skein_station::{
    FlightConfig, SimOptions, SimTransport,
    formation_sim::{ConfigKind, is_formation_config},
    report::{AnyLog, LoggedFlight, open_any},
};

#[macro_use]
mod out;
mod agents;
mod bench;
mod bench_assign;
mod bench_formation;
mod bench_formation_links;
mod bench_garbage;
mod bench_qp;
mod bench_robustness;
mod bench_scale;
mod bench_transitions;
mod formation;
mod report_cmd;
mod shipped;
mod verdict;
mod watch;

/// The default flight: the poster's 10-drone transition.
pub(crate) use shipped::{BENCH_CONFIG, DEFAULT_CONFIG, LAB_CONFIG};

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
    /// Fly a config in SITL (default: the poster's 10-drone transition). A formation config
    /// (`mode = "formation"`, configs/formation/) flies its leader-follower closed loop.
    Sim {
        /// Flight config.
        #[arg(default_value = DEFAULT_CONFIG)]
        config: PathBuf,
        /// Seed of sensor noise, gusts and packet loss [default: 1; a formation config's `seed`].
        #[arg(long)]
        seed: Option<u64>,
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
        /// What the log keeps: everything, or no SITL ground truth and the scene at 1 Hz
        /// (large swarms; report and replay need no more).
        #[arg(long, value_enum, default_value = "full")]
        log_detail: LogDetailArg,
        /// Pace the simulation at wall-clock speed, as a real flight runs.
        #[arg(long)]
        realtime: bool,
        /// Serve the flight live to the Foxglove app (WebSocket); implies --realtime.
        #[arg(long, num_args = 0..=1, default_missing_value = "127.0.0.1:8765", value_name = "ADDR")]
        live: Option<std::net::SocketAddr>,
        /// With --realtime or --live on a terminal: plain event lines instead of the console.
        #[arg(long)]
        no_console: bool,
        /// How the station reaches the simulated drones: function calls, CRTP over UDP
        /// (Crazyflies, one socket each) or MAVLink over UDP (PX4 vehicles on one socket)
        /// [default: in-process].
        #[arg(long, value_enum)]
        transport: Option<Transport>,
        /// Ingest the SITL mocap through a NatNet emulator on loopback and the station's NatNet
        /// client (as `[mocap] kind = "natnet"`, `server = "127.0.0.1:0"` would).
        #[arg(long)]
        natnet: bool,
        #[command(flatten)]
        bus: agents::BusArgs,
    },
    /// Run one drone's controller as its own process, planning over Zenoh with the station
    /// of `skein sim --bus zenoh --agents external` (build with `--features zenoh`).
    Agent(agents::AgentArgs),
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
    /// Fly the config's drones for real: their URIs' links (radio, udp, mavlink) and the
    /// configured mocap system (natnet, qualisys, vrpn), on wall time. `skein sitl` on the same
    /// config provides simulated drones and a NatNet mocap to fly against.
    Fly {
        /// Flight config.
        config: PathBuf,
        /// Write the flight log here (default: runs/<config>-<UTC time>.mcap).
        #[arg(long, conflicts_with = "no_log")]
        log: Option<PathBuf>,
        /// Do not write a flight log.
        #[arg(long)]
        no_log: bool,
        /// Plain event lines instead of the full-screen console (which is drawn on a terminal).
        #[arg(long)]
        no_console: bool,
        #[command(flatten)]
        bus: agents::BusArgs,
    },
    /// Say what a flight log holds, recompute its summary from it, and draw its plots. Exit
    /// code: the flight's verdict, as for sim and fly (0 clean, 1 unreadable or not a skein log,
    /// 2 unsafe end, 3 not arrived, 4 separation violated, 5 the log is incomplete).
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
        #[arg(required_unless_present = "ranges")]
        configs: Vec<PathBuf>,
        /// Print every swarm-config key's valid range (as checked) instead.
        #[arg(long)]
        ranges: bool,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        bench: bench::BenchCmd,
    },
}

fn main() -> std::process::ExitCode {
    let result = run(Cli::parse());
    if let (Ok(()), Some(e)) = (&result, out::output_failure()) {
        tell!("error: writing standard output: {e}");
        return std::process::ExitCode::FAILURE;
    }
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if is_broken_pipe(&e) => std::process::ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<verdict::Unclean>().is_some() => {
            tell!("error: {e:#}");
            std::process::ExitCode::from(e.downcast_ref::<verdict::Unclean>().map_or(2, |u| u.code))
        }
        Err(e) => {
            tell!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Each drone's lifecycle as it ended, one line each.
fn print_lifecycle(cfg: &skein_station::FlightConfig, r: &skein_station::FlightReport) {
    for (i, (d, (state, _))) in cfg.drones.iter().zip(&r.final_states).enumerate() {
        let path: Vec<String> =
            r.transitions.iter().filter(|(j, _)| *j == i).map(|(_, t)| format!("{} ({})", t.to, t.reason)).collect();
        let path = if path.is_empty() { state.to_string() } else { path.join(" > ") };
        say!("  drone {:<8} {path}", d.name);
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
    use std::io::IsTerminal;
    tracing_subscriber::fmt()
        .with_max_level(level)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(|| -> Box<dyn std::io::Write> {
            match LOG_SINK.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
                Some(feed) => Box::new(feed.log_writer()),
                None => Box::new(out::Deduped),
            }
        })
        .init();
    let verbose = cli.verbose > 0;
    match cli.command {
        Cmd::Sim {
            config,
            seed,
            summary_json,
            threads,
            log,
            no_log,
            log_detail,
            realtime,
            live,
            no_console,
            transport,
            natnet,
            bus,
        } => {
            let log = if no_log { None } else { Some(log) };
            let bus = bus.runtime()?;
            if is_formation_config(&config) && transport.is_none() && bus == skein_station::BusRuntime::InProcess {
                let unsupported =
                    formation::Unsupported { threads: threads.is_some(), realtime, live: live.is_some(), natnet };
                return formation::sim(&config, seed, summary_json.as_deref(), log, &unsupported);
            }
            let transport = match transport.unwrap_or(Transport::InProcess) {
                Transport::InProcess => SimTransport::InProcess,
                Transport::Udp => SimTransport::Udp,
                Transport::Mavlink => SimTransport::Mavlink,
            };
            let console = (realtime || live.is_some()) && watch::wants_console(no_console);
            let log_detail = match log_detail {
                LogDetailArg::Full => skein_station::flightlog::LogDetail::Full,
                LogDetailArg::Lean => skein_station::flightlog::LogDetail::Lean,
            };
            let flags = SimFlags { threads, log, log_detail, realtime, live, transport, natnet, console, verbose, bus };
            sim(&config, seed.unwrap_or(1), summary_json.as_deref(), flags)
        }
        Cmd::Sitl { config, seed, duration } => sitl(&config, seed, duration),
        Cmd::Agent(a) => agents::agent(&a),
        Cmd::Fly { config, log, no_log, no_console, bus } => {
            let bus = bus.runtime()?;
            fly(&config, if no_log { None } else { Some(log) }, watch::wants_console(no_console), verbose, bus)
        }
        Cmd::Report { log, json, plots } => report_cmd::report(&log, json.as_deref(), plots.as_deref()),
        Cmd::Replay { log, check, config } => replay(&log, check, config.as_deref()),
        Cmd::Validate { ranges: true, .. } => print_ranges(),
        Cmd::Validate { configs, .. } => validate(&configs),
        Cmd::Bench { bench } => bench::run(bench),
    }
}

/// How `skein sim` runs: threads, log (`None`: no log; `Some(None)`: default path), pacing.
struct SimFlags {
    threads: Option<usize>,
    log: Option<Option<PathBuf>>,
    log_detail: skein_station::flightlog::LogDetail,
    realtime: bool,
    live: Option<std::net::SocketAddr>,
    transport: SimTransport,
    natnet: bool,
    console: bool,
    verbose: bool,
    bus: skein_station::BusRuntime,
}

/// `skein sim --log-detail`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum LogDetailArg {
    /// Everything (in SITL the plant's ground truth at 100 Hz).
    Full,
    /// No SITL ground truth, the scene every fifth round.
    Lean,
}

/// Where log lines go while the console has the terminal (else standard error).
static LOG_SINK: std::sync::Mutex<Option<skein_console::ConsoleFeed>> = std::sync::Mutex::new(None);

/// Watch a flight of `cfg` (the console, or plain lines), fly it with `fly`, give the terminal
/// back, and return what `fly` returned.
fn watched<T>(
    cfg: &skein_station::FlightConfig,
    console: bool,
    verbose: bool,
    fly: impl FnOnce(
        &mut dyn skein_station::observer::FlightObserver,
        Option<std::sync::mpsc::Receiver<skein_station::OperatorCommand>>,
    ) -> T,
) -> Result<T> {
    let feed = console.then(|| watch::feed_of(cfg));
    let mut w = watch::Watch::start(feed.clone(), verbose)?;
    *LOG_SINK.lock().unwrap_or_else(|e| e.into_inner()) = feed;
    let (obs, commands) = w.parts();
    let out = fly(obs, commands);
    *LOG_SINK.lock().unwrap_or_else(|e| e.into_inner()) = None;
    w.finish()?;
    Ok(out)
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

/// A swarm config; a formation config or scenario is refused, naming what to do instead.
fn load_swarm(config: &Path, command: &str) -> Result<FlightConfig> {
    match ConfigKind::of_file(config) {
        ConfigKind::Swarm => shipped::load(config).map_err(anyhow::Error::msg),
        ConfigKind::Formation if command == "replay --config" => {
            bail!("{} is a formation config: `skein replay` re-runs point-to-point controllers only", config.display())
        }
        ConfigKind::Formation => formation::station_config(config),
        ConfigKind::Scenario => bail!("{}", formation::scenario_not_a_flight(config)),
    }
}

fn sim(config: &Path, seed: u64, summary_json: Option<&Path>, flags: SimFlags) -> Result<()> {
    let mut cfg = load_swarm(config, "sim")?;
    if flags.natnet {
        cfg.mocap.kind = skein_station::config::MocapKind::Natnet;
        cfg.mocap.server = Some("127.0.0.1:0".into());
        cfg.mocap.multicast = false;
    }
    say!("skein sim: {} ({} drones, seed {seed})", cfg.name, cfg.drones.len());
    let log = flags.log.map(|l| l.unwrap_or_else(|| default_log_path(&cfg.name)));
    if let Some(addr) = flags.live {
        say!("  live view    ws://{addr} (Foxglove: Open connection, Foxglove WebSocket)");
    }
    let options = SimOptions {
        threads: flags.threads,
        log,
        log_detail: flags.log_detail,
        live: flags.live,
        realtime: flags.realtime,
        transport: flags.transport,
        bus: flags.bus,
    };
    let flown = watched(&cfg, flags.console, flags.verbose, |obs, commands| {
        skein_station::run_sim_watched(&cfg, seed, &options, Some(obs), commands)
    })?;
    let out = flown.with_context(|| format!("flying {}", config.display()))?;
    print_summary(&out.summary, cfg.mpc.r_min_m)?;
    formation::print_station(&cfg, &out.report, out.summary.wall_time_s)?;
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
    if let Some(w) = &out.wire {
        agents::print_wire(w, cfg.drones.len());
    }
    let ground = cfg.fly.start == skein_station::config::StartOn::Ground;
    if ground || !r.transitions.is_empty() {
        print_lifecycle(&cfg, r);
    }
    if let Some(line) = verdict::coverage_line(&cfg, r).filter(|_| ground) {
        say!("{line}");
    }
    let mut findings = verdict::Findings::new();
    findings.summary(&out.summary, cfg.mpc.r_min_m, verdict::interrupted(&r.transitions));
    findings.lifecycle(&cfg, r);
    for c in &out.crashes {
        let name = cfg.drones.get(c.drone).map_or("?", |d| d.name.as_str());
        say!(
            "  crash        {name} at {:.2} s ({:?}, {:.1} m/s at the floor)",
            c.t_ns as f64 * 1e-9,
            c.cause,
            c.impact_mps
        );
    }
    if !out.crashes.is_empty() {
        findings.unsafe_end(format!("{} drone(s) fell", out.crashes.len()));
    }
    match &out.log {
        Some((path, Ok(n))) => say!("  log          {} ({n} messages)", path.display()),
        Some((path, Err(e))) => tell!("warning: flight log {} incomplete: {e}", path.display()),
        None => {}
    }
    if let Some(path) = summary_json {
        write_json(path, &out.summary)?;
        say!("  summary written to {}", path.display());
    }
    Ok(findings.verdict()?)
}

/// `runs/<config name>-<UTC time>.mcap`.
pub(crate) fn default_log_path(name: &str) -> PathBuf {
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

fn replay(log: &Path, check: bool, config: Option<&Path>) -> Result<()> {
    let flight: Box<LoggedFlight> = match open_any(log).with_context(|| format!("reading {}", log.display()))? {
        AnyLog::Formation(_) => bail!(
            "{} is a formation flight's log: it cannot be replayed; the closed loop is deterministic, so \
             `skein sim CONFIG --seed N` flies it again",
            log.display()
        ),
        AnyLog::Swarm(f) => f,
    };
    if flight.is_formation() {
        bail!(
            "{} is a formation flight through the station: replay re-runs point-to-point controllers only \
             (`skein report` recomputes its e, e_ij and P_ij from the log)",
            log.display()
        );
    }
    let cfg = match config {
        Some(path) => load_swarm(path, "replay --config")?,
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

/// `skein validate --ranges`: every key and its range, as `validate` checks them.
fn print_ranges() -> Result<()> {
    let ranges = FlightConfig::ranges();
    let width = ranges.iter().map(|r| r.key.len()).max().unwrap_or(0);
    for r in ranges {
        say!("{:width$}  {}", r.key, r.range);
    }
    Ok(())
}

fn validate(configs: &[PathBuf]) -> Result<()> {
    let mut bad = 0;
    for path in configs {
        if ConfigKind::of_file(path) != ConfigKind::Swarm {
            match formation::validate(path) {
                Ok(what) => say!("{}: ok {what}", path.display()),
                Err(e) => {
                    tell!("{e}");
                    bad += 1;
                }
            }
            continue;
        }
        match shipped::load_template(path) {
            Ok(cfg) if cfg.drones.is_empty() => say!(
                "{}: ok as a template ({}, no drones: `skein bench transitions --config` supplies them; `sim` and `fly` need [[drones]])",
                path.display(),
                cfg.name
            ),
            Ok(cfg) => say!("{}: ok ({}, {} drones)", path.display(), cfg.name, cfg.drones.len()),
            Err(e) => {
                tell!("{e}");
                bad += 1;
            }
        }
    }
    if bad > 0 {
        bail!("{bad} of {} configs invalid", configs.len());
    }
    Ok(())
}

fn sitl(config: &Path, seed: u64, duration: Option<f64>) -> Result<()> {
    let cfg = load_swarm(config, "sitl")?;
    let duration = match duration {
        Some(d) if d.is_finite() && d > 0.0 => Some(std::time::Duration::from_secs_f64(d)),
        Some(d) => bail!("--duration must be positive, got {d}"),
        None => None,
    };
    say!("skein sitl: hosting {} drones of {}", cfg.drones.len(), cfg.name);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    stop_on_signal(stop.clone());
    let mut first = true;
    let last = skein_station::sitl_host::serve(&cfg, seed, duration, &stop, |st| {
        if std::mem::take(&mut first) {
            for (name, addr, _) in &st.drones {
                say_err(&format!("  {name:<8} on {addr}"));
            }
            if let Some(addr) = &st.natnet {
                say_err(&format!("  mocap    NatNet server on {addr}"));
            }
        }
        let line: Vec<String> =
            st.drones.iter().map(|(n, _, p)| format!("{n} ({:.2}, {:.2}, {:.2})", p.x, p.y, p.z)).collect();
        say_err(&format!("t {:6.1} s  {}", st.t_s, line.join("  ")));
    })
    .with_context(|| format!("hosting {}", config.display()))?;
    for ((name, _, p), on) in last.drones.iter().zip(&last.motors_on) {
        say!("{name} {:.4} {:.4} {:.4} motors {}", p.x, p.y, p.z, if *on { "on" } else { "off" });
    }
    for c in &last.crashes {
        let name = cfg.drones.get(c.drone).map_or("?", |d| d.name.as_str());
        say!("crash {name} at {:.2} s: {:?}, {:.1} m/s", c.t_ns as f64 * 1e-9, c.cause, c.impact_mps);
    }
    Ok(())
}

fn fly(
    config: &Path,
    log: Option<Option<PathBuf>>,
    console: bool,
    verbose: bool,
    bus: skein_station::BusRuntime,
) -> Result<()> {
    let cfg = load_swarm(config, "fly")?;
    formation::refuse_simulated_sensing(&cfg)?;
    say!("skein fly: {} ({} drones, mocap {:?})", cfg.name, cfg.drones.len(), cfg.mocap.kind);
    let log = log.map(|l| l.unwrap_or_else(|| default_log_path(&cfg.name)));
    let flown = watched(&cfg, console, verbose, |obs, commands| {
        let options = skein_station::fly::FlyOptions { log, observer: Some(obs), commands, bus };
        skein_station::fly::fly_with(&cfg, options)
    })?;
    let out = flown.with_context(|| format!("flying {}", config.display()))?;
    say!("  (from the station's mocap estimates, not ground truth)");
    print_summary(&out.summary, cfg.mpc.r_min_m)?;
    formation::print_station(&cfg, &out.report, out.summary.wall_time_s)?;
    let r = &out.report;
    say!(
        "  rounds {}, completed {}, mocap frames {}, tracker events {}",
        r.rounds,
        r.completed,
        r.mocap_frames,
        r.track_events.len()
    );
    if let Some(w) = &out.wire {
        agents::print_wire(w, cfg.drones.len());
    }
    for (d, l) in cfg.drones.iter().zip(&r.links) {
        say!(
            "  link {:<8} sent {} acked {} lost {} received {} rejected {}",
            d.name,
            l.sent,
            l.acked,
            l.lost,
            l.received,
            l.rejected
        );
    }
    if let Some((path, written)) = &out.log {
        match written {
            Ok(n) => say!("  log          {} ({n} messages)", path.display()),
            Err(e) => say!("  log          {} FAILED: {e}", path.display()),
        }
    }
    print_lifecycle(&cfg, r);
    if let Some(line) = verdict::coverage_line(&cfg, r) {
        say!("{line}");
    }
    let mut findings = verdict::Findings::new();
    findings.summary(&out.summary, cfg.mpc.r_min_m, verdict::interrupted(&r.transitions));
    if !r.completed && !verdict::interrupted(&r.transitions) && out.summary.reached == out.summary.agents {
        findings.not_arrived("the mission did not complete in time".into());
    }
    findings.lifecycle(&cfg, r);
    findings.coverage(&cfg, r);
    Ok(findings.verdict()?)
}

/// Set `stop` on Ctrl-C or SIGTERM (a thread of its own waits for them).
fn stop_on_signal(stop: std::sync::Arc<std::sync::atomic::AtomicBool>) {
    std::thread::spawn(move || {
        let Ok(rt) = tokio::runtime::Builder::new_current_thread().enable_all().build() else { return };
        rt.block_on(async {
            #[cfg(unix)]
            {
                use tokio::signal::unix::{SignalKind, signal};
                let Ok(mut term) = signal(SignalKind::terminate()) else { return };
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            #[cfg(not(unix))]
            let _ = tokio::signal::ctrl_c().await;
        });
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
    });
}

/// A status line on stderr (stdout carries results).
fn say_err(line: &str) {
    tell!("{line}");
}

pub(crate) fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}
