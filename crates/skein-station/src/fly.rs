//! `skein fly CONFIG`: a flight on wall time through the drones' real links and a real mocap
//! system — Crazyflies over `radio://` or `udp://`, PX4/ArduPilot over MAVLink, mocap over
//! NatNet, Qualisys or VRPN. Against `skein sitl` it flies simulated drones across processes.
//!
//! There is no ground truth: the summary is computed from the station's own mocap estimates.

use std::{path::PathBuf, sync::Arc, time::Instant};

use skein_link::{Link, LinkUri};
use skein_metrics::{FlightMetrics, Summary};
use skein_mocap::MocapSource;
use skein_transport::{
    Transports,
    mocap::{
        natnet::{NatNetConfig, NatNetSource},
        qualisys::QualisysSource,
        vrpn::VrpnSource,
    },
};
use skein_types::{Clock, Setpoint, State};

use skein_supervisor::{Reason, Request};

use crate::{
    OperatorCommand,
    clock::WallClock,
    config::{FlightConfig, MocapKind, StartOn},
    flightlog::FlightLog,
    observer::{FlightObserver, Tee},
    remote::{BusRuntime, RemoteFlight},
    sim::metrics_config,
    swarm::{FlightError, FlightReport, Swarm},
};

/// Errors of a real flight.
#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    /// A drone's link could not be opened.
    #[error("link of {0}")]
    Link(String, #[source] skein_transport::TransportError),
    /// The mocap system could not be reached.
    #[error("mocap: {0}")]
    Mocap(String),
    /// A file the config names could not be used (the MAVLink key).
    #[error("{0}")]
    Config(String),
    /// The flight failed.
    #[error(transparent)]
    Flight(#[from] FlightError),
    /// The flight log could not be created.
    #[error("flight log")]
    Log(#[from] skein_log::LogError),
    /// The async runtime could not start.
    #[error("async runtime")]
    Runtime(#[from] std::io::Error),
    /// The agents could not be started or did not all join.
    #[error("agents: {0}")]
    Agents(String),
    /// The config starts the drones in the air, which only SITL can.
    #[error("`fly.start = \"air\"` is for SITL only: real drones take off from the floor (fly.start = \"ground\")")]
    AirStart,
}

/// What a real flight did.
#[derive(Debug, Clone)]
pub struct FlyOutcome {
    /// Summary from the station's mocap estimates (not ground truth).
    pub summary: Summary,
    /// The station's side of the flight.
    pub report: FlightReport,
    /// The flight log, if one was written: its path and message count, or why it failed.
    pub log: Option<(PathBuf, Result<u64, skein_log::LogError>)>,
    /// What went over Zenoh, when the controllers ran as agents.
    pub wire: Option<crate::bus::WireStats>,
}

/// Open every drone's link (MAVLink signed with `link.mavlink_key_file`'s key, if the config
/// names one); `sitl://` drones cannot fly for real.
fn open_links(cfg: &FlightConfig) -> Result<Vec<Box<dyn Link>>, FlyError> {
    let options =
        cfg.transport_options(skein_transport::TocStore::default_dir()).map_err(|e| FlyError::Config(e.to_string()))?;
    let mut transports = Transports::new(options);
    cfg.drones.iter().map(|d| transports.open(&d.uri).map_err(|e| FlyError::Link(d.name.clone(), e))).collect()
}

/// Connect to the configured mocap system.
fn open_mocap(cfg: &FlightConfig, clock: Arc<dyn Clock>) -> Result<Box<dyn MocapSource>, FlyError> {
    let m = &cfg.mocap;
    let server = || m.server_addr().map_err(FlyError::Mocap);
    let up = m.up_axis();
    Ok(match m.kind {
        MocapKind::Sitl => return Err(FlyError::Mocap("kind = \"sitl\" is in-process only: use `skein sim`".into())),
        MocapKind::Natnet => {
            let addr = server()?;
            let local = m.local_ip().map_err(FlyError::Mocap)?;
            let ncfg = NatNetConfig {
                server: addr.ip(),
                local,
                multicast: m.multicast,
                command_port: addr.port(),
                up,
                ..NatNetConfig::default()
            };
            Box::new(NatNetSource::connect(ncfg, clock).map_err(|e| FlyError::Mocap(e.to_string()))?)
        }
        MocapKind::Qualisys => Box::new(
            QualisysSource::connect(&server()?.to_string(), up, clock).map_err(|e| FlyError::Mocap(e.to_string()))?,
        ),
        MocapKind::Vrpn => {
            let trackers =
                m.trackers.clone().unwrap_or_else(|| cfg.drones.iter().map(|d| d.rigid_body.to_string()).collect());
            Box::new(
                VrpnSource::connect(&server()?.to_string(), trackers, up, clock)
                    .map_err(|e| FlyError::Mocap(e.to_string()))?,
            )
        }
    })
}

/// Fly `cfg` for real, logging to `log` if given.
pub fn fly(cfg: &FlightConfig, log: Option<PathBuf>) -> Result<FlyOutcome, FlyError> {
    fly_with(cfg, FlyOptions { log, ..FlyOptions::default() })
}

/// How a real flight is watched and commanded.
#[derive(Default)]
pub struct FlyOptions<'a> {
    /// Write the flight log here.
    pub log: Option<PathBuf>,
    /// Also tell this observer everything (a console).
    pub observer: Option<&'a mut dyn FlightObserver>,
    /// Take commands from here (a console's keys); then the caller turns signals into
    /// commands itself (see [`forward_signals_in_thread`]). `None`: Ctrl-C and SIGTERM land the
    /// swarm, and again stop every motor.
    pub commands: Option<std::sync::mpsc::Receiver<OperatorCommand>>,
    /// Where the drones' controllers run (agents over Zenoh: `docs/agents.md`).
    pub bus: BusRuntime,
}

/// Fly `cfg` for real with `options`.
pub fn fly_with(cfg: &FlightConfig, options: FlyOptions<'_>) -> Result<FlyOutcome, FlyError> {
    let FlyOptions { log, observer, commands, bus } = options;
    if cfg.fly.start == StartOn::Air {
        return Err(FlyError::AirStart);
    }
    if let Some(d) = cfg.drones.iter().find(|d| matches!(d.uri, LinkUri::Sitl { .. })) {
        return Err(FlyError::Link(
            d.name.clone(),
            skein_transport::TransportError::Unsupported {
                uri: d.uri.to_string(),
                reason: "use `skein sim` for sitl:// drones".into(),
            },
        ));
    }
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async {
        let clock = WallClock::new();
        let mut agents = RemoteFlight::start(cfg, 0, &bus).await.map_err(FlyError::Agents)?;
        let links = open_links(cfg)?;
        let mocap = open_mocap(cfg, Arc::new(clock))?;
        let mut rec = FlightLog::new(cfg, 0);
        if let Some(path) = &log {
            rec = rec.with_file(path)?;
        }
        let mut measured = EstimateMetrics { metrics: FlightMetrics::new(metrics_config(cfg)) };
        let started = Instant::now();
        let mut swarm = match agents.as_mut().and_then(RemoteFlight::take_controllers) {
            None => Swarm::new(cfg.clone(), Arc::new(clock), mocap, links, 0)?,
            Some((tasks, remote)) => {
                Swarm::with_tasks(cfg.clone(), Arc::new(clock), mocap, links, 0, tasks, Some(remote))?
            }
        };
        let signals = match commands {
            Some(rx) => {
                swarm = swarm.with_commands(rx);
                None
            }
            None => Some(tokio::spawn(forward_signals(swarm.commands()))),
        };
        let mut logged = Tee(&mut rec, &mut measured);
        let flown = match observer {
            Some(extra) => swarm.run_observed(&mut Tee(&mut logged, extra)).await,
            None => swarm.run_observed(&mut logged).await,
        };
        if let Some(s) = signals {
            s.abort();
        }
        let report = match flown {
            Ok(report) => report,
            Err(e) => {
                // Nothing flew (preflight, a cancel): still close the log, with what it saw.
                let _ = rec
                    .finish(&measured.metrics.summary(&[], started.elapsed().as_secs_f64()), &FlightReport::default());
                return Err(e.into());
            }
        };
        let mut metrics = measured.metrics;
        metrics.set_start_ns(report.mission_start_ns.unwrap_or(report.t0_ns));
        if let Some(end) = report.mission_end_ns {
            metrics.set_mission_end_ns(end);
        }
        let summary = metrics.summary(&report.step_us, started.elapsed().as_secs_f64());
        let written = rec.finish(&summary, &report);
        let wire = agents.map(|a| a.stats());
        Ok(FlyOutcome { summary, report, log: log.map(|p| (p, written)), wire })
    })
}

/// Turn Ctrl-C and SIGTERM into commands: the first lands every drone, the next ones stop
/// every motor. Runs until aborted.
pub async fn forward_signals(tx: std::sync::mpsc::Sender<OperatorCommand>) {
    #[cfg(unix)]
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
    for n in 0u32.. {
        #[cfg(unix)]
        let terminated = async {
            match term.as_mut() {
                Some(t) => {
                    t.recv().await;
                }
                None => std::future::pending::<()>().await,
            }
        };
        #[cfg(not(unix))]
        let terminated = std::future::pending::<()>();
        tokio::select! {
            r = tokio::signal::ctrl_c() => if r.is_err() { return },
            () = terminated => {}
        }
        let (request, what) = if n == 0 {
            (Request::Land, "landing every drone (again: stop every motor)")
        } else {
            (Request::EmergencyStop, "emergency stop: cutting every motor")
        };
        // Never panics: standard error may be a closed pipe.
        let _ = std::io::Write::write_fmt(&mut std::io::stderr(), format_args!("skein: interrupted: {what}\n"));
        if tx.send(OperatorCommand { drone: None, request, reason: Reason::Shutdown }).is_err() {
            return;
        }
    }
}

/// [`forward_signals`] on a thread of its own (for callers without a runtime, e.g. a console
/// that reads Ctrl-C as a key but must still answer SIGTERM).
pub fn forward_signals_in_thread(tx: std::sync::mpsc::Sender<OperatorCommand>) {
    std::thread::spawn(move || {
        if let Ok(rt) = tokio::runtime::Builder::new_current_thread().enable_all().build() {
            rt.block_on(forward_signals(tx));
        }
    });
}

/// Flight metrics computed from the station's estimates at each tick (teed with the log: it
/// watches ticks and goals only).
struct EstimateMetrics {
    metrics: FlightMetrics,
}

impl FlightObserver for EstimateMetrics {
    fn on_tick(&mut self, t_ns: u64, _setpoints: &[Option<Setpoint>], estimates: &[Option<State>]) {
        let states: Option<Vec<State>> = estimates.iter().copied().collect();
        if let Some(s) = states {
            let pos: Vec<_> = s.iter().map(|x| x.pos_world).collect();
            let vel: Vec<_> = s.iter().map(|x| x.vel_world).collect();
            self.metrics.observe(t_ns, &pos, &vel);
        }
    }

    fn on_goal(&mut self, _t_ns: u64, drone: usize, goal_world: Option<skein_types::Vec3>) {
        self.metrics.set_goal(drone, goal_world);
    }
}
