//! `skein bench ...`: the benchmarks, each printing its figures (and JSON with `--json`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use skein_station::bench::TransitionSpec;

use crate::{BENCH_CONFIG, DEFAULT_CONFIG, LAB_CONFIG, shipped, write_json};

#[derive(Subcommand)]
pub(crate) enum BenchCmd {
    /// The drones' controllers as agent processes over Zenoh (build with `--features zenoh`):
    /// N drones on a grid at the density of the 100-agent C++ run fly to a shuffled grid,
    /// free-running and in lockstep: plan round trip, what went over Zenoh per drone and round,
    /// arrivals and separation on ground truth.
    Agents {
        /// Swarm sizes (one agent process each).
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = vec![10, 100])]
        agents: Vec<usize>,
        /// Modes: free-running, lockstep.
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values = ["free-running", "lockstep"])]
        modes: Vec<String>,
        /// Seed of the goals' shuffle and of each flight's noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Where the generated configs are written (the agents read them).
        #[arg(long, default_value = "runs/bench-agents")]
        dir: PathBuf,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Whether the console slows the flight: the controller step's median and p99 over one
    /// SITL flight on wall time without the console and one with it drawing at 10 Hz.
    Console {
        /// The flight.
        #[arg(long, default_value = DEFAULT_CONFIG)]
        config: PathBuf,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// How fast the station answers a fault: threshold crossing to first answering command,
    /// per rung of the safety ladder, over onsets sweeping the link tick's phase.
    Faults {
        /// The lab config flown (its mocap is made in-process).
        #[arg(long, default_value = LAB_CONFIG)]
        config: PathBuf,
        /// Flights per fault.
        #[arg(long, default_value_t = 20)]
        onsets: usize,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Mocap ingest-to-forward latency: NatNet in, tracker, external pose out.
    Mocap {
        /// Frame rates (Hz).
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = vec![100.0, 360.0])]
        rates: Vec<f64>,
        /// Bodies per frame.
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = vec![10, 50])]
        bodies: Vec<usize>,
        /// Wall time per case (s).
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// The station's CPU under a flood of garbage datagrams at its MAVLink and NatNet sockets,
    /// while a SITL MAVLink flight runs on wall time; and a CRTP link under the same flood.
    Garbage {
        /// The flight (flown over MAVLink; its mocap through NatNet if it says so).
        #[arg(long, default_value = LAB_CONFIG)]
        config: PathBuf,
        /// Garbage datagrams per second.
        #[arg(long, default_value_t = 1000.0)]
        rate: f64,
        /// Bytes per datagram.
        #[arg(long, default_value_t = 4096)]
        size: usize,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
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
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = vec![10, 100])]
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
        /// The setting: Luis & Schoellig's 4 m^3 cube (RA-L 2019), or Luis, Vukosavljev &
        /// Schoellig's online one (RA-L 2020: 3 x 3 x 2 m, r_min 0.3 m; 30 drones, 50 trials).
        #[arg(long, value_enum, default_value = "luis-schoellig")]
        preset: crate::bench_transitions::TransitionPreset,
        /// Swarm sizes [default: 4,8,12,16,20,30; the online setting: 30].
        #[arg(long, value_delimiter = ',', num_args = 1..)]
        agents: Option<Vec<usize>>,
        /// Trials per size [default: 20; the online setting: 50].
        #[arg(long)]
        trials: Option<usize>,
        /// Seed of the random scenarios (and of each flight's noise).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Controller template.
        #[arg(long, default_value = BENCH_CONFIG)]
        config: PathBuf,
        /// Fly the template recursively feasible (`[mpc] recursive_feasibility`, with
        /// `n_ctrl = horizon_steps + degree`, and blocked drones detouring after 2 rounds below
        /// 0.1 m/s): plans end at rest, no planned collision.
        #[arg(long)]
        recursive_feasibility: bool,
        /// Deadline of each trial (s) [default: 20].
        #[arg(long)]
        deadline: Option<f64>,
    },
    /// Scale: random transitions from 10 to 1000 drones at the density of the 100-agent C++
    /// run (100 in 6 x 6 x 3 m), one flight per size: round compute, real-time factor,
    /// arrival, separation, peak memory. Build with `--release`.
    Scale {
        /// Swarm sizes.
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = vec![10, 100, 300, 1000])]
        agents: Vec<usize>,
        /// Seed of the scenarios (and of each flight's noise).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Deadline of each flight (s).
        #[arg(long, default_value_t = 60.0)]
        deadline: f64,
        /// Write each flight's lean log (no SITL ground truth, the scene at 1 Hz) here.
        #[arg(long)]
        log_dir: Option<PathBuf>,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Controller template.
        #[arg(long, default_value = BENCH_CONFIG)]
        config: PathBuf,
        /// Fly the template recursively feasible, as `bench transitions --recursive-feasibility`.
        #[arg(long)]
        recursive_feasibility: bool,
    },
    /// Collision avoidance under delay and loss: the robust controller beside the synchronous
    /// one, every delay (constant and Gaussian, eq. 4.6) and loss, SITL flights judged on
    /// ground truth: colliding pairs, closest approach, drones arrived, transition time.
    /// Writes plots; build with `--release`.
    Robustness {
        /// Delays (rounds of h beyond the synchronous one).
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = vec![0, 1, 2, 3])]
        delays: Vec<u32>,
        /// Delay kinds: constant, gaussian (sigma 1 round, as Table 4.3).
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values = ["constant", "gaussian"])]
        kinds: Vec<String>,
        /// Loss probabilities.
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = vec![0.0, 0.1, 0.3])]
        loss: Vec<f64>,
        /// Seeds per case: 1..=N.
        #[arg(long, default_value_t = 20)]
        seeds: u64,
        /// Controllers: robust, synchronous.
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values = ["robust", "synchronous"])]
        controllers: Vec<String>,
        /// Scenarios: poster-10 (the poster's swap), transitions (random, Luis & Schoellig's cube).
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values = ["poster-10", "transitions"])]
        scenarios: Vec<String>,
        /// Drones of the transitions scenario.
        #[arg(long, default_value_t = 20)]
        transition_agents: usize,
        /// Longest flight (s).
        #[arg(long, default_value_t = 60.0)]
        deadline: f64,
        /// Flights at once [default: one per core].
        #[arg(long)]
        threads: Option<usize>,
        /// The poster scenario's config.
        #[arg(long, default_value = DEFAULT_CONFIG)]
        poster_config: PathBuf,
        /// The transition benchmark's template.
        #[arg(long, default_value = BENCH_CONFIG)]
        config: PathBuf,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the plots (PNG and SVG) into this directory.
        #[arg(long, default_value = crate::bench_robustness::PLOTS)]
        plots: PathBuf,
    },
    /// The QP solvers side by side: record every QP the controllers solve in transition
    /// flights (a fixture file), then solve each with skein-qp's active set and with clarabel:
    /// solve times, and agreement (objective, constraints, active set).
    Qp {
        /// The fixture (MCAP, `/qp`): written, then read back.
        #[arg(long, default_value = "runs/bench-qp.mcap")]
        fixture: PathBuf,
        /// Only compare the solvers on an existing fixture.
        #[arg(long, conflicts_with = "record_only")]
        compare_only: bool,
        /// Only record the fixture.
        #[arg(long)]
        record_only: bool,
        /// Swarm sizes of the recorded flights.
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = vec![10, 20])]
        agents: Vec<usize>,
        /// Flights per size.
        #[arg(long, default_value_t = 5)]
        trials: usize,
        /// Seed of the flights.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The transition benchmark's template.
        #[arg(long, default_value = BENCH_CONFIG)]
        config: PathBuf,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Goal assignment: the Hungarian optimum against the drones' auction over a lossy,
    /// delayed bus (cost against the optimum, rounds, messages, wall time), and flights with
    /// and without assignment (the poster's scenario, random transitions).
    Assignment {
        /// Swarm sizes of the assignment part.
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = vec![10, 100, 1000])]
        agents: Vec<usize>,
        /// Delay of the auction's bus (rounds).
        #[arg(long, default_value_t = 0)]
        delay: u32,
        /// Loss probability of the auction's bus.
        #[arg(long, default_value_t = 0.0)]
        loss: f64,
        /// The auction's bid increment (m^2).
        #[arg(long, default_value_t = 1e-3)]
        epsilon: f64,
        /// Seed of the random scenarios.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Random-transition flights per method (0: none).
        #[arg(long, default_value_t = 10)]
        trials: usize,
        /// Drones in those flights.
        #[arg(long, default_value_t = 20)]
        transition_agents: usize,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// A formation config flown every way, side by side over seeds: the pure closed loop
    /// (perfect state; the config's feedback) and through the station (SITL drones in process,
    /// behind CRTP sockets, as PX4 vehicles over MAVLink; mocap states, and with Table 4.1's
    /// relative-sensing noise): e (eq. 4.1), max e(k), P_ij, the leader's tracking, clean
    /// landings. Build with `--release`.
    FormationLinks {
        /// Formation configs.
        #[arg(default_values = ["configs/formation/lab-circle.toml", "configs/formation/velocity-sharing.toml"])]
        configs: Vec<PathBuf>,
        /// Seeds per way: 1..=N.
        #[arg(long, default_value_t = 3)]
        seeds: u64,
        /// Transports through the station (in-process, udp, mavlink).
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values = ["in-process", "udp", "mavlink"])]
        transports: Vec<String>,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// The report's formation benchmark (issue 6): Table 4.2 (constant delays) and Table 4.3
    /// (Gaussian delays) of the overall formation error, solve times, and plots. Slow: build
    /// with `--release`.
    Formation {
        /// Constant delays of Table 4.2 (steps), scenario 1.
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = vec![0, 3, 5, 7, 10, 13, 15])]
        delays: Vec<u32>,
        /// Gaussian delay means of Table 4.3 (steps; sigma 1 step, rounded, clamped at 0).
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values_t = vec![0.0, 3.0, 10.0])]
        gaussian: Vec<f64>,
        /// Seeds per cell: 1..=N.
        #[arg(long, default_value_t = 5)]
        seeds: u64,
        /// Controllers of Table 4.2 and of the plots [default: all].
        #[arg(long, value_delimiter = ',', num_args = 1..)]
        controllers: Option<Vec<String>>,
        /// Controllers of Table 4.3.
        #[arg(long, value_delimiter = ',', num_args = 1.., default_values = ["velocity_sharing", "decentralized"])]
        gaussian_controllers: Vec<String>,
        /// Reference of Table 4.3: scenario 1 (MATLAB) or 2 (Webots, the report's).
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
        gaussian_scenario: u8,
        /// Simulated time per run (s) [default: the whole reference].
        #[arg(long)]
        duration: Option<f64>,
        /// Loss probability of every link, both tables.
        #[arg(long, default_value_t = 0.05)]
        loss: f64,
        /// Runs at once [default: one per core]. Solve times are wall-clock and include the
        /// other runs' contention: use 1 for timing.
        #[arg(long)]
        threads: Option<usize>,
        /// Write results as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the plots (PNG and SVG) into this directory.
        #[arg(long, default_value = "runs/bench-formation")]
        plots: PathBuf,
    },
}

/// `--deadline` of the benchmarks that take one: `deadline_s` if it is a positive time (s).
pub(crate) fn positive_deadline(deadline_s: f64) -> Result<f64> {
    if !(deadline_s.is_finite() && deadline_s > 0.0) {
        bail!("--deadline must be positive");
    }
    Ok(deadline_s)
}

/// Run one benchmark.
pub(crate) fn run(cmd: BenchCmd) -> Result<()> {
    match cmd {
        BenchCmd::Transitions { preset, agents, trials, seed, json, config, recursive_feasibility, deadline } => {
            let (mut spec, default_agents, default_trials) = match preset {
                crate::bench_transitions::TransitionPreset::LuisSchoellig => {
                    (TransitionSpec::default(), vec![4, 8, 12, 16, 20, 30], 20)
                }
                crate::bench_transitions::TransitionPreset::LuisVukosavljev => {
                    (TransitionSpec::luis_vukosavljev(), vec![30], 50)
                }
            };
            if let Some(deadline_s) = deadline {
                spec.deadline_s = positive_deadline(deadline_s)?;
            }
            let agents = agents.unwrap_or(default_agents);
            crate::bench_transitions::transitions(
                (&config, recursive_feasibility),
                &spec,
                &agents,
                trials.unwrap_or(default_trials),
                seed,
                json.as_deref(),
            )
        }
        BenchCmd::Scale { agents, seed, deadline, log_dir, json, config, recursive_feasibility } => {
            let template = (config.as_path(), recursive_feasibility);
            crate::bench_scale::scale(template, &agents, (seed, deadline), log_dir.as_deref(), json.as_deref())
        }
        BenchCmd::Robustness {
            delays,
            kinds,
            loss,
            seeds,
            controllers,
            scenarios,
            transition_agents,
            deadline,
            threads,
            poster_config,
            config,
            json,
            plots,
        } => crate::bench_robustness::robustness(&crate::bench_robustness::RobustnessArgs {
            delays: &delays,
            kinds: &kinds,
            losses: &loss,
            seeds,
            controllers: &controllers,
            scenarios: &scenarios,
            poster: &poster_config,
            transitions: &config,
            agents: transition_agents,
            deadline_s: deadline,
            threads,
            json: json.as_deref(),
            plots: &plots,
        }),
        BenchCmd::Agents { agents, modes, seed, dir, json } => {
            crate::agents::bench(&agents, &modes, seed, &dir, json.as_deref())
        }
        BenchCmd::FormationLinks { configs, seeds, transports, json } => {
            crate::bench_formation_links::formation_links(&configs, seeds, &transports, json.as_deref())
        }
        BenchCmd::Qp { fixture, compare_only, record_only, agents, trials, seed, config, json } => {
            let args = crate::bench_qp::QpArgs {
                fixture: &fixture,
                compare_only,
                record_only,
                agents: &agents,
                trials,
                seed,
                config: &config,
            };
            crate::bench_qp::qp(&args, json.as_deref())
        }
        BenchCmd::Assignment { agents, delay, loss, epsilon, seed, trials, transition_agents, json } => {
            crate::bench_assign::assignment(&crate::bench_assign::AssignArgs {
                agents: &agents,
                delay,
                loss,
                epsilon,
                seed,
                trials,
                transition_agents,
                json: json.as_deref(),
            })
        }
        BenchCmd::Logging { agents, dir, json } => logging(&agents, &dir, json.as_deref()),
        BenchCmd::Faults { config, onsets, json } => faults(&config, onsets, json.as_deref()),
        BenchCmd::Console { config, json } => console(&config, json.as_deref()),
        BenchCmd::Links { drones, seconds, json } => links(drones, seconds, json.as_deref()),
        BenchCmd::Garbage { config, rate, size, json } => {
            let spec = skein_station::bench::garbage::FloodSpec { rate_hz: rate, size_bytes: size, seed: 1 };
            crate::bench_garbage::garbage(&config, spec, json.as_deref())
        }
        BenchCmd::Mocap { rates, bodies, seconds, json } => mocap(&rates, &bodies, seconds, json.as_deref()),
        BenchCmd::Formation {
            delays,
            gaussian,
            seeds,
            controllers,
            gaussian_controllers,
            gaussian_scenario,
            duration,
            loss,
            threads,
            json,
            plots,
        } => {
            use skein_station::bench::formation::{FormationBenchOptions, ScenarioChoice, parse_controllers};
            let defaults = FormationBenchOptions::default();
            let options = FormationBenchOptions {
                controllers: match controllers {
                    Some(names) => parse_controllers(&names).context("--controllers")?,
                    None => defaults.controllers,
                },
                delays,
                gaussian_controllers: parse_controllers(&gaussian_controllers).context("--gaussian-controllers")?,
                gaussian_means: gaussian,
                gaussian_scenario: if gaussian_scenario == 1 {
                    ScenarioChoice::Scenario1
                } else {
                    ScenarioChoice::Scenario2
                },
                seeds,
                duration_s: duration,
                loss_probability: loss,
                threads: threads.unwrap_or(defaults.threads),
            };
            crate::bench_formation::formation(&options, json.as_deref(), &plots)
        }
    }
}

fn console(config: &Path, json: Option<&Path>) -> Result<()> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let cfg = shipped::load(config).map_err(anyhow::Error::msg)?;
    let options = skein_station::SimOptions { realtime: true, ..skein_station::SimOptions::default() };
    let quiet = tracing::subscriber::NoSubscriber::default();
    let plain =
        tracing::subscriber::with_default(quiet, || skein_station::run_sim_watched(&cfg, 1, &options, None, None))?;
    let feed = crate::watch::feed_of(&cfg);
    let stop = AtomicBool::new(false);
    let (with, frames) = std::thread::scope(|s| {
        // The console's own thread: a full 200 x 50 frame every 100 ms, as on a terminal.
        let drawing = s.spawn(|| {
            let mut frames: Vec<f64> = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                let t = std::time::Instant::now();
                if skein_console::render_text(&feed, 200, 50).is_ok() {
                    frames.push(t.elapsed().as_secs_f64() * 1e3);
                }
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
            frames
        });
        let mut obs = feed.clone();
        let out = tracing::subscriber::with_default(quiet, || {
            skein_station::run_sim_watched(&cfg, 1, &options, Some(&mut obs), None)
        });
        stop.store(true, Ordering::Relaxed);
        (out, drawing.join().unwrap_or_default())
    });
    let with = with?;
    let mut frames = frames;
    frames.sort_by(f64::total_cmp);
    let (a, b) = (&plain.summary.qp, &with.summary.qp);
    say!("skein bench console: {} on wall time, {} controller steps each", cfg.name, a.count);
    say!("  without console  step median {:6.0} us  p99 {:6.0} us", a.median_us, a.p99_us);
    say!("  with console     step median {:6.0} us  p99 {:6.0} us", b.median_us, b.p99_us);
    say!(
        "  console frames   {} drawn, median {:.2} ms, p99 {:.2} ms each",
        frames.len(),
        skein_metrics::percentile(&frames, 50.0),
        skein_metrics::percentile(&frames, 99.0)
    );
    if let Some(path) = json {
        let v = serde_json::json!({
            "config": cfg.name,
            "without_console": { "median_us": a.median_us, "p99_us": a.p99_us, "steps": a.count },
            "with_console": { "median_us": b.median_us, "p99_us": b.p99_us, "steps": b.count },
            "frames": { "count": frames.len(), "median_ms": skein_metrics::percentile(&frames, 50.0),
                        "p99_ms": skein_metrics::percentile(&frames, 99.0) },
        });
        write_json(path, &v)?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn faults(config: &Path, onsets: usize, json: Option<&Path>) -> Result<()> {
    if onsets == 0 {
        bail!("--onsets must be at least 1");
    }
    let template = shipped::load(config).map_err(anyhow::Error::msg)?;
    let bar = indicatif::ProgressBar::new((2 * onsets) as u64);
    // The flights' own warnings (every fault is one) would bury the figures.
    let quiet = tracing::subscriber::NoSubscriber::default();
    let r = tracing::subscriber::with_default(quiet, || {
        skein_station::bench::faults::run(&template, onsets, |done, _| bar.set_position(done as u64))
    })?;
    bar.finish_and_clear();
    say!("skein bench faults: {} ({} onsets per fault, link tick {:.0} ms)", template.name, onsets, r.tick_ms);
    say!("  {:<14} {:<18} {:>9}  {:>5}  threshold to first answering command", "fault", "rung", "threshold", "runs");
    for g in &r.rungs {
        say!(
            "  {:<14} {:<18} {:>7.0} ms  {:>5}  median {:.1} ms, p99 {:.1} ms, max {:.1} ms",
            g.fault,
            g.rung,
            g.threshold_s * 1e3,
            g.count,
            g.median_ms,
            g.p99_ms,
            g.max_ms
        );
    }
    if let Some(path) = json {
        write_json(path, &r)?;
        say!("results written to {}", path.display());
    }
    Ok(())
}

fn links(drones: usize, seconds: f64, json: Option<&Path>) -> Result<()> {
    use skein_station::bench::links::{Wire, run_links};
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
    let template = shipped::load(Path::new(DEFAULT_CONFIG)).map_err(anyhow::Error::msg)?;
    let results = skein_station::bench::logging::run_logging(&template, agents, dir)?;
    say!(
        "{:>6} {:>6} {:>9} {:>10} {:>10} {:>14} {:>16} {:>14}",
        "N",
        "log",
        "flight s",
        "log MB",
        "messages",
        "MB/drone-min",
        "log us/round",
        "step us mean"
    );
    for r in &results {
        say!(
            "{:>6} {:>6} {:>9.2} {:>10.2} {:>10} {:>14.3} {:>16.0} {:>14.0}",
            r.agents,
            r.detail,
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

fn mocap(rates: &[f64], bodies: &[usize], seconds: f64, json: Option<&Path>) -> Result<()> {
    use skein_station::bench::mocap::run_mocap;
    if !(seconds > 0.0 && seconds.is_finite())
        || rates.iter().any(|r| !(*r > 0.0 && *r <= 1000.0))
        || bodies.contains(&0)
    {
        bail!("--seconds, --rates (at most 1000 Hz) and --bodies must be positive");
    }
    say!("NatNet over loopback -> NatNet client -> tracker -> CRTP external pose over UDP, {seconds} s per case");
    say!(
        "{:>8} {:>7} {:>8} {:>10} {:>16} {:>12} {:>16} {:>12}",
        "rate Hz",
        "bodies",
        "frames",
        "forwarded",
        "read->sent med us",
        "p99 us",
        "wire->sent med us",
        "p99 us"
    );
    let mut results = Vec::new();
    for &rate in rates {
        for &n in bodies {
            let r = run_mocap(rate, n, seconds).with_context(|| format!("{rate} Hz, {n} bodies"))?;
            say!(
                "{:>8.0} {:>7} {:>8} {:>10} {:>16.1} {:>12.1} {:>16.1} {:>12.1}",
                r.rate_hz,
                r.bodies,
                r.frames,
                r.forwarded,
                r.read_median_us,
                r.read_p99_us,
                r.wire_median_us,
                r.wire_p99_us
            );
            results.push(r);
        }
    }
    if let Some(path) = json {
        write_json(path, &results)?;
        say!("results written to {}", path.display());
    }
    Ok(())
}
