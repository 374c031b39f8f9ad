//! SITL flights: a [`Swarm`] flying simulated Crazyflies, with ground-truth metrics.

use std::{path::PathBuf, sync::Arc, time::Instant};

use skein_link::{Link, LinkUri};
use skein_metrics::{FlightMetrics, MetricsConfig, Summary};
use skein_mocap::MocapSource;
use skein_sitl::{
    MocapSim, Sitl, SitlWorld, Spawn,
    net::{NetSitl, Vehicle},
};
use skein_sitl::{
    natnet_server::{DataTarget, NatNetServer},
    net::NetClock,
};
use skein_transport::{
    TransportOptions, Transports,
    mocap::natnet::{NatNetConfig, NatNetSource},
};
use skein_types::Clock;
use std::net::SocketAddr;

use skein_log::LogError;

use crate::{
    clock::PacedClock,
    config::{FlightConfig, MocapKind, StartOn},
    flightlog::FlightLog,
    live::LiveServer,
    observer::{FlightObserver, NoObserver},
    remote::{BusRuntime, RemoteFlight},
    swarm::{FlightError, FlightReport, Swarm},
};

/// After a flight, falling drones get this many steps of ...
const FALL_WAIT_STEPS: u32 = 300;
/// ... this long (ns) to reach the floor.
const FALL_STEP_NS: u64 = 10_000_000;

/// Result of a SITL flight.
#[derive(Debug, Clone)]
pub struct SimOutcome {
    /// The summary (ground truth for distances and arrival, station timing for solves).
    pub summary: Summary,
    /// The station's side of the flight.
    pub report: FlightReport,
    /// Ground-truth metrics, for checks beyond the summary.
    pub metrics: FlightMetrics,
    /// True final position of each drone (m).
    pub final_pos_world: Vec<skein_types::Vec3>,
    /// Whether each drone's motors still run at the end.
    pub final_motors_on: Vec<bool>,
    /// Drones that fell or hit the floor hard (the SITL records them; none is silent).
    pub crashes: Vec<skein_sitl::Crash>,
    /// The flight log, if one was written: its path and message count, or why it failed.
    pub log: Option<(PathBuf, Result<u64, LogError>)>,
    /// What went over Zenoh, when the controllers ran as agents.
    pub wire: Option<crate::bus::WireStats>,
}

/// Options of a SITL flight.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SimOptions {
    /// Worker threads for the controllers (`None`: one per core).
    pub threads: Option<usize>,
    /// Write the flight log here.
    pub log: Option<PathBuf>,
    /// How much of the flight the log keeps.
    pub log_detail: crate::flightlog::LogDetail,
    /// Serve the flight over Foxglove's WebSocket protocol at this address (implies realtime).
    pub live: Option<std::net::SocketAddr>,
    /// Pace the simulation at wall-clock speed.
    pub realtime: bool,
    /// How the station reaches the simulated drones.
    pub transport: SimTransport,
    /// Where the drones' controllers run.
    pub bus: BusRuntime,
}

/// How the station reaches the simulated drones in `skein sim`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum SimTransport {
    /// Function calls into the simulation (fastest; the default).
    #[default]
    InProcess,
    /// Every drone a Crazyflie behind its own loopback UDP socket, spoken to in CRTP.
    Udp,
    /// Every drone a PX4 vehicle on one loopback MAVLink socket, told apart by system id.
    Mavlink,
}

/// Errors of a SITL flight.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The flight failed.
    #[error(transparent)]
    Flight(#[from] FlightError),
    /// A drone's URI is not a SITL one.
    #[error("drone {0}: `{1}` is not a sitl:// URI; `skein sim` flies simulated drones only")]
    NotSitl(String, String),
    /// The plant could not be set up.
    #[error("SITL setup: {0}")]
    Setup(String),
    /// The flight log could not be created.
    #[error("flight log")]
    Log(#[from] LogError),
    /// The live view could not listen.
    #[error("live view on {0}: {1}")]
    Live(std::net::SocketAddr, String),
    /// The async runtime could not start.
    #[error("async runtime")]
    Runtime(#[from] std::io::Error),
    /// A socket of the SITL transport could not be opened.
    #[error("SITL transport")]
    Transport(#[from] skein_transport::TransportError),
}

/// The axes the SITL mocap system streams in: `sitl.mocap_up`, else what the config expects.
pub(crate) fn streamed_up(cfg: &FlightConfig) -> skein_mocap::UpAxis {
    cfg.sitl.mocap_up.unwrap_or_else(|| cfg.mocap.up_axis())
}

/// How the SITL spawns the drones of `cfg`: on the floor, or hovering at their starts.
pub(crate) fn spawn(cfg: &FlightConfig) -> Spawn {
    match cfg.fly.start {
        StartOn::Ground => Spawn::OnGround { floor_z_m: cfg.fly.floor_z_m },
        StartOn::Air => Spawn::Hovering,
    }
}

/// Metrics configuration of a flight.
pub fn metrics_config(cfg: &FlightConfig) -> MetricsConfig {
    MetricsConfig {
        goals_world: cfg.drones.iter().map(|d| d.goal_world).collect(),
        r_min_m: cfg.mpc.r_min_m,
        z_scale: cfg.mpc.z_scale,
        goal_tol_m: cfg.mission.goal_tol_m,
        goal_vel_tol_mps: cfg.mission.goal_vel_tol_mps,
        workspace_min: cfg.mpc.workspace_min,
        workspace_max: cfg.mpc.workspace_max,
    }
}

/// Fly `cfg` in SITL with noise and losses seeded by `seed` on a runtime with `threads`
/// worker threads (`None`: one per core), without a log.
pub fn run_sim(cfg: &FlightConfig, seed: u64, threads: Option<usize>) -> Result<SimOutcome, SimError> {
    run_sim_with(cfg, seed, &SimOptions { threads, ..SimOptions::default() })
}

/// Fly `cfg` in SITL with `options`.
pub fn run_sim_with(cfg: &FlightConfig, seed: u64, options: &SimOptions) -> Result<SimOutcome, SimError> {
    run_sim_watched(cfg, seed, options, None, None)
}

/// [`run_sim_with`], also telling `watcher` everything (a console) and taking commands from
/// `commands` (its keys; then Ctrl-C is the caller's).
pub fn run_sim_watched(
    cfg: &FlightConfig,
    seed: u64,
    options: &SimOptions,
    watcher: Option<&mut dyn FlightObserver>,
    commands: Option<std::sync::mpsc::Receiver<crate::OperatorCommand>>,
) -> Result<SimOutcome, SimError> {
    let workers = options.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(workers.max(1)).enable_all().build()?;
    rt.block_on(async {
        let mut rig = SitlRig::with_transport(cfg, seed, options.transport)?;
        let mut bus = options.bus.clone();
        if let BusRuntime::Zenoh(z) = &mut bus
            && !(options.realtime || options.live.is_some())
        {
            z.min_reply_timeout = z.min_reply_timeout.max(crate::remote::UNPACED_REPLY_TIMEOUT);
        }
        let mut agents = RemoteFlight::start(cfg, seed, &bus).await.map_err(SimError::Setup)?;
        rig.remote = agents.as_mut().and_then(RemoteFlight::take_controllers);
        let mut out = fly_rig(rig, cfg, seed, options, watcher, commands).await?;
        out.wire = agents.map(|a| a.stats());
        Ok(out)
    })
}

/// Fly `rig` with the options' log, live view, watcher and commands.
async fn fly_rig(
    mut rig: SitlRig,
    cfg: &FlightConfig,
    seed: u64,
    options: &SimOptions,
    watcher: Option<&mut dyn FlightObserver>,
    commands: Option<std::sync::mpsc::Receiver<crate::OperatorCommand>>,
) -> Result<SimOutcome, SimError> {
    {
        if options.realtime || options.live.is_some() {
            rig.clock = Arc::new(PacedClock::new(rig.clock));
            rig.signals = true;
        }
        rig.commands = commands;
        let mut none = NoObserver;
        let watcher: &mut dyn FlightObserver = match watcher {
            Some(w) => w,
            None => &mut none,
        };
        if options.log.is_none() && options.live.is_none() {
            return rig.fly_observed(cfg, seed, watcher).await;
        }
        let mut rec = FlightLog::new(cfg, seed).with_detail(options.log_detail).with_truth(rig.sitl.clone());
        if let Some(path) = &options.log {
            rec = rec.with_file(path)?;
        }
        if let Some(addr) = options.live {
            let server = LiveServer::start(addr).await.map_err(|e| SimError::Live(addr, e.to_string()))?;
            tracing::warn!("live view on ws://{} (open it in the Foxglove app)", server.addr());
            rec = rec.with_live(server);
        }
        let mut out = rig.fly_observed(cfg, seed, &mut crate::observer::Tee(&mut rec, watcher)).await?;
        let written = rec.finish(&out.summary, &out.report);
        out.log = options.log.clone().map(|p| (p, written));
        Ok(out)
    }
}

/// The SITL plant of a config, with the station's seams cut out of it: fly it with
/// [`SitlRig::fly`], or take its seams apart to wrap one (tests inject faults this way).
pub struct SitlRig {
    /// The simulated world.
    pub sitl: Sitl,
    /// One link per drone, in config order.
    pub links: Vec<Box<dyn Link>>,
    /// The simulated clock.
    pub clock: Arc<dyn Clock>,
    /// The simulated mocap system.
    pub mocap: Box<dyn MocapSource>,
    /// Turn Ctrl-C into commands (land all, then stop all), for flights paced on wall time.
    pub signals: bool,
    /// Commands into the flight (tests, scripted rehearsals); Ctrl-C then does not apply.
    pub commands: Option<std::sync::mpsc::Receiver<crate::OperatorCommand>>,
    /// The station's own sockets when the drones or the mocap are networked (`"mavlink"`: the
    /// shared MAVLink socket, `"natnet"`: the NatNet client's command socket): what someone else
    /// on the network can send to (tests and `skein bench garbage` play that part).
    pub station_sockets: Vec<(&'static str, SocketAddr)>,
    /// The URI each networked drone is reached by (empty in-process): the station flies the
    /// drone as what it is (a PX4 vehicle behind `--transport mavlink` streams its take-off
    /// and landing, where a `sitl://` Crazyflie would use its on-board commander).
    pub uris: Vec<LinkUri>,
    /// Controllers running elsewhere (agents), instead of one task each in this process.
    pub(crate) remote: Option<crate::remote::RemoteParts>,
}

impl SitlRig {
    /// Build the plant for `cfg` (every drone must have a `sitl://` URI), noise seeded by `seed`.
    pub fn new(cfg: &FlightConfig, seed: u64) -> Result<Self, SimError> {
        Self::with_transport(cfg, seed, SimTransport::InProcess)
    }

    /// [`Self::new`], with the drones reached through `transport`.
    pub fn with_transport(cfg: &FlightConfig, seed: u64, transport: SimTransport) -> Result<Self, SimError> {
        for d in &cfg.drones {
            if !matches!(d.uri, LinkUri::Sitl { .. }) {
                return Err(SimError::NotSitl(d.name.clone(), d.uri.to_string()));
            }
        }
        let bodies: Vec<_> = cfg.drones.iter().map(|d| (d.rigid_body.clone(), d.start_world)).collect();
        let mocap = MocapSim { rate_hz: cfg.mocap.rate_hz, noise_m: cfg.mocap.noise_m };
        let mut world = SitlWorld::new(cfg.sitl.clone(), mocap, &bodies, seed, spawn(cfg))
            .map_err(|e| SimError::Setup(e.to_string()))?;
        world.attach_metrics(FlightMetrics::new(metrics_config(cfg)));
        if cfg.mocap.kind == MocapKind::Sitl {
            // A mocap system streaming other axes than the config says (rehearsal of a mistake).
            let up = cfg.mocap.up_axis();
            world.set_axis_error(Some(skein_sitl::axis_error(streamed_up(cfg), up)));
        }
        let sitl = Sitl::new(world);
        let n = cfg.drones.len();
        let options = cfg.transport_options(None).map_err(|e| SimError::Setup(e.to_string()))?;
        let SimLinks { links, host, uris, sockets: mut station_sockets } = open_links(&sitl, n, transport, &options)?;
        let natnet = match cfg.mocap.kind {
            MocapKind::Sitl => None,
            MocapKind::Natnet => Some(natnet_server(cfg, true)?),
            other => return Err(SimError::Setup(format!("skein sim emulates natnet mocap only, not {other:?}"))),
        };
        let host = match (host, natnet.is_some()) {
            (None, true) => Some(NetSitl::bind(sitl.clone(), &[], None).map_err(|e| SimError::Setup(e.to_string()))?),
            (host, _) => host,
        };
        let Some(mut host) = host else {
            let mocap: Box<dyn MocapSource> = Box::new(sitl.mocap());
            let clock = Arc::new(sitl.clock());
            return Ok(Self {
                links,
                clock,
                mocap,
                sitl,
                signals: false,
                commands: None,
                station_sockets,
                uris,
                remote: None,
            });
        };
        if let Some(server) = natnet {
            host = host.with_natnet(server, streamed_up(cfg));
        }
        let clock = host.into_clock();
        let mocap: Box<dyn MocapSource> = match cfg.mocap.kind {
            MocapKind::Natnet => {
                let source = connect_natnet(&clock, cfg)?;
                station_sockets.extend(source.local_addr().ok().map(|a| ("natnet", a)));
                Box::new(source)
            }
            _ => Box::new(sitl.mocap()),
        };
        let clock: Arc<dyn Clock> = Arc::new(clock);
        Ok(Self { sitl, links, clock, mocap, signals: false, commands: None, station_sockets, uris, remote: None })
    }

    /// Fly `cfg` through this rig's seams and collect the ground truth.
    pub async fn fly(self, cfg: &FlightConfig, seed: u64) -> Result<SimOutcome, SimError> {
        self.fly_observed(cfg, seed, &mut NoObserver).await
    }

    /// [`Self::fly`], telling `obs` what happens.
    pub async fn fly_observed(
        self,
        cfg: &FlightConfig,
        seed: u64,
        obs: &mut dyn FlightObserver,
    ) -> Result<SimOutcome, SimError> {
        let started = Instant::now();
        let clock = self.clock.clone();
        let mut flown = cfg.clone();
        for (d, uri) in flown.drones.iter_mut().zip(&self.uris) {
            d.uri = uri.clone();
        }
        let mut swarm = match self.remote {
            None => Swarm::new(flown, self.clock, self.mocap, self.links, seed)?,
            Some((tasks, remote)) => {
                Swarm::with_tasks(flown, self.clock, self.mocap, self.links, seed, tasks, Some(remote))?
            }
        };
        let signals = match self.commands {
            Some(rx) => {
                swarm = swarm.with_commands(rx);
                None
            }
            None => self.signals.then(|| tokio::spawn(crate::fly::forward_signals(swarm.commands()))),
        };
        let flown = swarm.run_observed(&mut crate::observer::Tee(obs, &mut SitlGoals(self.sitl.clone()))).await;
        if let Some(s) = signals {
            s.abort();
        }
        let report = flown?;
        // Drones whose motors were cut in the air are still falling: let them land, so that
        // every fall is on record as a crash.
        let mut t = clock.now_ns();
        let falling = |sitl: &Sitl| sitl.world().drones().iter().any(|d| !d.motors_on() && !d.on_floor());
        for _ in 0..FALL_WAIT_STEPS {
            if !falling(&self.sitl) {
                break;
            }
            t += FALL_STEP_NS;
            clock.sleep_until(t).await;
        }
        let (metrics, final_pos_world, final_motors_on, crashes) = {
            let mut w = self.sitl.world();
            let finals = w.drones().iter().map(|d| d.state.pos_world).collect();
            let motors = w.drones().iter().map(|d| d.motors_on()).collect();
            let crashes = w.crashes().to_vec();
            let metrics = w.take_metrics().ok_or_else(|| SimError::Setup("metrics were detached".into()))?;
            (metrics, finals, motors, crashes)
        };
        let mut metrics = metrics;
        metrics.set_start_ns(report.mission_start_ns.unwrap_or(report.t0_ns));
        if let (Some(end), StartOn::Ground) = (report.mission_end_ns, cfg.fly.start) {
            metrics.set_mission_end_ns(end);
        }
        let summary = metrics.summary(&report.step_us, started.elapsed().as_secs_f64());
        Ok(SimOutcome { summary, report, metrics, final_pos_world, final_motors_on, crashes, log: None, wire: None })
    }
}

/// The station's side of the simulated drones' links.
struct SimLinks {
    /// One link per drone.
    links: Vec<Box<dyn Link>>,
    /// The socket host, when the drones are networked.
    host: Option<NetSitl>,
    /// The URI each link reaches its drone by (the socket's, when networked).
    uris: Vec<LinkUri>,
    /// The station's own sockets, by kind.
    sockets: Vec<(&'static str, SocketAddr)>,
}

/// Open the links of `transport` to the `n` drones of `sitl`; MAVLink vehicles sign with the
/// station's key, if it has one.
fn open_links(
    sitl: &Sitl,
    n: usize,
    transport: SimTransport,
    options: &TransportOptions,
) -> Result<SimLinks, SimError> {
    let setup = |e: std::io::Error| SimError::Setup(format!("SITL sockets: {e}"));
    let mut transports = Transports::new(options.clone());
    let mut opened = SimLinks { links: Vec::with_capacity(n), host: None, uris: Vec::new(), sockets: Vec::new() };
    match transport {
        SimTransport::InProcess => opened.links = (0..n).map(|i| Box::new(sitl.link(i)) as Box<dyn Link>).collect(),
        SimTransport::Udp => {
            let any: SocketAddr = ([127, 0, 0, 1], 0).into();
            let host = NetSitl::bind(sitl.clone(), &vec![Vehicle::Crazyflie { bind: any }; n], None).map_err(setup)?;
            for i in 0..n {
                let addr = host.local_addr(i).ok_or_else(|| SimError::Setup("SITL socket has no address".into()))?;
                opened.links.push(transports.open(&LinkUri::CrtpUdp { addr })?);
                opened.uris.push(LinkUri::CrtpUdp { addr });
            }
            opened.host = Some(host);
        }
        SimTransport::Mavlink => {
            // One station socket on a free loopback port, shared by every vehicle.
            let uri =
                |sysid| LinkUri::MavlinkUdp { addr: ([127, 0, 0, 1], 0).into(), sysid, compid: 1, connect: false };
            let mut vehicles = Vec::with_capacity(n);
            for i in 0..n {
                let sysid = u8::try_from(i + 1)
                    .ok()
                    .filter(|s| *s < 255)
                    .ok_or_else(|| SimError::Setup("MAVLink SITL flies at most 254 drones".into()))?;
                opened.links.push(transports.open(&uri(sysid))?);
                let station = transports
                    .mavlink_local_addr(&uri(sysid))
                    .ok_or_else(|| SimError::Setup("the MAVLink socket has no address".into()))?;
                vehicles.push(Vehicle::Mavlink { station, sysid, autopilot: skein_link::mav::Autopilot::Px4 });
                opened.uris.push(LinkUri::MavlinkUdp { addr: station, sysid, compid: 1, connect: false });
                if opened.sockets.is_empty() {
                    opened.sockets.push(("mavlink", station));
                }
            }
            opened.host = Some(NetSitl::bind(sitl.clone(), &vehicles, options.mavlink_key).map_err(setup)?);
        }
    }
    Ok(opened)
}

/// The NatNet emulator the SITL mocap is served from, at `mocap.server` (on loopback for
/// `skein sim`; any local address for `skein sitl`).
pub(crate) fn natnet_server(cfg: &FlightConfig, loopback_only: bool) -> Result<NatNetServer, SimError> {
    let addr = cfg.mocap.server_addr().map_err(SimError::Setup)?;
    if loopback_only && !addr.ip().is_loopback() {
        return Err(SimError::Setup(format!(
            "skein sim emulates the NatNet server on loopback; mocap.server is {addr}"
        )));
    }
    let data = if cfg.mocap.multicast {
        let group = skein_mocap::natnet::DEFAULT_MULTICAST_GROUP;
        DataTarget::Multicast {
            group,
            port: skein_mocap::natnet::DEFAULT_DATA_PORT,
            iface: std::net::Ipv4Addr::LOCALHOST,
        }
    } else {
        DataTarget::Unicast
    };
    let bodies = cfg.drones.iter().enumerate().map(|(i, d)| (d.rigid_body.to_string(), i as i32 + 1)).collect();
    NatNetServer::bind(addr, data, skein_mocap::natnet::Version::V4_1, bodies)
        .map_err(|e| SimError::Setup(format!("NatNet emulator on {addr}: {e}")))
}

/// Connect the station's NatNet client to the emulator; the emulator answers meanwhile.
fn connect_natnet(clock: &NetClock, cfg: &FlightConfig) -> Result<NatNetSource, SimError> {
    let server = clock.host().natnet_addr().ok_or_else(|| SimError::Setup("no NatNet emulator".into()))?;
    let ncfg = NatNetConfig {
        server: server.ip(),
        local: cfg.mocap.local_ip().map_err(SimError::Setup)?,
        multicast: cfg.mocap.multicast,
        command_port: server.port(),
        up: cfg.mocap.up_axis(),
        ..NatNetConfig::default()
    };
    let station_clock: Arc<dyn Clock> = Arc::new(clock.clone());
    let connecting = std::thread::spawn(move || NatNetSource::connect(ncfg, station_clock));
    while !connecting.is_finished() {
        clock.host().pump_natnet();
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let joined = connecting.join().map_err(|_| SimError::Setup("NatNet connect panicked".into()))?;
    joined.map_err(|e| SimError::Setup(format!("NatNet client: {e}")))
}

/// Fly `cfg` in SITL on the current runtime.
pub async fn fly_sitl(cfg: &FlightConfig, seed: u64) -> Result<SimOutcome, SimError> {
    SitlRig::new(cfg, seed)?.fly(cfg, seed).await
}

/// Tells the SITL's ground-truth metrics of goals re-assigned in flight (teed with the caller's
/// observer).
struct SitlGoals(Sitl);

impl FlightObserver for SitlGoals {
    fn on_goal(&mut self, _t_ns: u64, drone: usize, goal_world: Option<skein_types::Vec3>) {
        if let Some(m) = self.0.world().metrics_mut() {
            m.set_goal(drone, goal_world);
        }
    }
}
