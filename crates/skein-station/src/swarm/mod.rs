//! The flight loop: preflight, arming, take-off, the DMPC mission, landing and motor stop,
//! with one supervisor per drone watching over it (`skein_supervisor`).
//!
//! Every `h` seconds a round runs: the drones flying their mission solve their QPs in parallel
//! (one tokio task each, a barrier), and every other drone's take-off, hold or landing is put
//! on the bus as an obstacle. Between rounds, at the link rate, the loop reads mocap, polls the
//! links, lets each supervisor react to what it sees, and streams each drone what its state
//! asks for. Time comes only from the [`Clock`], so the same loop flies SITL and hardware.
//! No path out of the loop leaves a drone in the air on purpose: errors and Ctrl-C land the
//! swarm, and the loop ends only when every drone is stopped (or lost to its own failsafe).

mod air;
mod drone;
mod formation;
mod landing;
mod mission;
mod mocap_in;
mod neighbours;
mod preflight;
mod reassign;
mod round;

pub use formation::FormationReport;
pub use preflight::PreflightFailure;
#[cfg(feature = "zenoh")]
pub(crate) use round::{ControllerEvent, RoundOutput};
pub(crate) use round::{RemoteControllers, SharedBy, TaskChannels, TaskMsg};

use std::sync::{Arc, mpsc as std_mpsc};

use skein_estimate::TrackEvent;
use skein_link::{Command, Link, LinkStats, Telemetry};
use skein_mocap::{MocapError, MocapSource};
use skein_mpc::{Controller, Plan, StepError};
use skein_supervisor::{BatteryLevel, DroneState, Reason, Request, Severity, Transition};
use skein_types::{Clock, DroneId, State, Vec3, ellipsoidal_distance, s_to_ns};

use self::{
    drone::{Drone, Lifecycle},
    mocap_in::{MocapIn, describe},
    round::spawn_controller,
};
use crate::{
    bus::{Bus, BusStats},
    config::{FlightConfig, StartOn},
    formation_station::mission::FormationMission,
    observer::{BodyMocapStats, EventLevel, FlightObserver, NoObserver, SupervisorView},
};

/// Errors that stop a flight before anything flew.
#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    /// A controller could not be built (bad parameters).
    #[error("controller of {drone} failed")]
    Controller {
        /// Which drone.
        drone: String,
        /// Why.
        source: StepError,
    },
    /// The mocap source failed.
    #[error("mocap source failed")]
    Mocap(#[from] MocapError),
    /// Some rigid bodies were never seen.
    #[error("no mocap data for rigid bodies {0:?} within {1} s")]
    NoMocap(Vec<String>, f64),
    /// Some links never became ready (e.g. a PX4 that would not enter offboard mode).
    #[error("links not ready within {1} s: {0:?}")]
    LinksNotReady(Vec<String>, f64),
    /// Preflight found the world unlike the config; no motor was started.
    #[error("preflight failed, no motor was started:{}", lines(.0))]
    Preflight(Vec<PreflightFailure>),
    /// An operator cancelled the flight before take-off.
    #[error("cancelled before take-off")]
    Cancelled,
    /// The formation of a formation flight could not be set up.
    #[error("formation")]
    Formation(#[source] crate::config::ConfigError),
}

fn lines(failures: &[PreflightFailure]) -> String {
    failures.iter().map(|f| format!("\n  {f}")).collect()
}

/// How the rounds went, per outcome.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OutcomeCounts {
    /// Optimal plans.
    pub optimal: u64,
    /// Plans at reduced accuracy.
    pub reduced: u64,
    /// Failed solves that kept the previous plan.
    pub keep_previous: u64,
    /// Failed solves that braked.
    pub brake: u64,
}

/// What a flight did, from the station's side.
#[derive(Debug, Clone, Default)]
pub struct FlightReport {
    /// Rounds run.
    pub rounds: u64,
    /// Controller step wall times (us), one per flying drone per round.
    pub step_us: Vec<f64>,
    /// Wall time of each round's controller steps (us): from handing the flying drones their
    /// inputs to the last one's plan, all controllers running in parallel.
    pub round_us: Vec<f64>,
    /// Outcome counts.
    pub outcomes: OutcomeCounts,
    /// Largest collision slack used (m).
    pub max_slack_m: f64,
    /// Bus counters.
    pub bus: BusStats,
    /// Link counters per drone.
    pub links: Vec<LinkStats>,
    /// True if every drone arrived and settled before `mission.max_time_s`.
    pub completed: bool,
    /// Start of the first round (ns).
    pub t0_ns: u64,
    /// When the swarm took off (ns); `None` for flights that start in the air or never did.
    pub takeoff_ns: Option<u64>,
    /// When the last drone finished its take-off and the mission (the transition) began (ns);
    /// transition times count from here. `None` for flights that start in the air.
    pub mission_start_ns: Option<u64>,
    /// When the mission ended: every drone arrived, or the time limit, a shutdown or an
    /// error sent the swarm down (ns).
    pub mission_end_ns: Option<u64>,
    /// End of the flight (ns).
    pub t_end_ns: u64,
    /// Mocap frames received.
    pub mocap_frames: u64,
    /// Mocap measurements the estimators rejected.
    pub rejected_measurements: u64,
    /// Setpoints replaced by the previous one because the plan was not finite.
    pub non_finite_setpoints: u64,
    /// Mocap poses forwarded to the drones as external pose.
    pub poses_forwarded: u64,
    /// Telemetry messages received from the drones.
    pub telemetry: u64,
    /// What the mocap timeline counted: duplicates, late and reordered frames, clock resets.
    pub mocap_timeline: skein_mocap::TimelineStats,
    /// What the mocap tracker noticed (swaps, jumps, stale bodies), with the capture time (ns).
    pub track_events: Vec<(u64, TrackEvent)>,
    /// Each drone's rigid body at the end: tracker counters, last rate, reported latency.
    pub mocap_bodies: Vec<BodyMocapStats>,
    /// Every supervisor transition, by drone.
    pub transitions: Vec<(usize, Transition)>,
    /// Each drone's state at the end, and why.
    pub final_states: Vec<(DroneState, Reason)>,
    /// Why the station brought the swarm down early, if it did (an error, links not ready).
    pub aborted: Option<String>,
    /// Per drone, how much of its time in the air its estimate rested on fresh mocap.
    pub mocap_coverage: Vec<MocapCoverage>,
    /// A formation flight's records and messages (`None` for point-to-point flights).
    pub formation: Option<FormationReport>,
}

/// How much of a drone's time in the air its estimate rested on fresh mocap: link ticks while
/// airborne, and those with an accepted measurement at most `safety.mocap_hold_s` old.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MocapCoverage {
    /// Ticks in the air.
    pub airborne_ticks: u64,
    /// Of those, ticks on fresh mocap.
    pub fresh_ticks: u64,
}

impl MocapCoverage {
    /// The share of ticks in the air on fresh mocap; `None` if it never flew.
    pub fn fraction(&self) -> Option<f64> {
        (self.airborne_ticks > 0).then(|| self.fresh_ticks as f64 / self.airborne_ticks as f64)
    }
}

impl FlightReport {
    /// Drones that ended lost (their own failsafe flies them), by index.
    pub fn lost(&self) -> Vec<usize> {
        self.final_states.iter().enumerate().filter(|(_, s)| s.0 == DroneState::Lost).map(|(i, _)| i).collect()
    }

    /// Drones whose motors were cut rather than stopped after a landing, by index.
    pub fn cut(&self) -> Vec<usize> {
        let cut = |s: &(DroneState, Reason)| s.0 == DroneState::Stopped && s.1 != Reason::MotorsStopped;
        self.final_states.iter().enumerate().filter(|(_, s)| cut(s)).map(|(i, _)| i).collect()
    }
}

/// A command from outside the loop (an operator's console, Ctrl-C): `request` for `drone`,
/// or for every drone when `None`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OperatorCommand {
    /// Which drone (`None`: all).
    pub drone: Option<usize>,
    /// What.
    pub request: Request,
    /// Why (logged with the transition).
    pub reason: Reason,
}

/// A swarm ready to fly.
pub struct Swarm {
    cfg: FlightConfig,
    lifecycle: Lifecycle,
    clock: Arc<dyn Clock>,
    mocap: MocapIn,
    drones: Vec<Drone>,
    bus: Bus,
    commands: Option<std_mpsc::Receiver<OperatorCommand>>,
    /// Plans to seed controllers with, not yet sent to their tasks.
    pending_seeds: Vec<(usize, Arc<Plan>)>,
    /// Seeds sent since the last round, for the observer.
    seeds: Vec<(usize, Arc<Plan>)>,
    /// Goals re-assigned in flight, not yet sent to their tasks.
    pending_goals: Vec<(usize, Vec3)>,
    transitions: Vec<(usize, Transition)>,
    /// The formation, in a formation flight.
    formation: Option<FormationMission>,
    /// The formation was ended early (a drone left it, its controllers failed).
    formation_ended: bool,
    /// The controllers, when they run outside this process.
    remote: Option<Box<dyn RemoteControllers>>,
}

/// The event level of a drone's text by MAVLink's severities: 0-3 (emergency to error) error,
/// 4 warning, 5-7 (notice to debug) info.
fn text_level(severity: u8) -> EventLevel {
    match severity {
        0..=3 => EventLevel::Error,
        4 => EventLevel::Warning,
        _ => EventLevel::Info,
    }
}

/// How often the loop reads mocap (ns): a frame waits at most 1 ms before it is tracked and
/// forwarded (`skein bench mocap`).
pub const MOCAP_POLL_NS: u64 = 1_000_000;

/// How long a flight that starts in the air waits for the first mocap frame of every body (s).
const MOCAP_WAIT_S: f64 = 2.0;
/// How long a flight that starts in the air waits for every link (s).
const LINK_WAIT_S: f64 = 10.0;
/// Beyond the mission's time limit, the landing gets this long before the motors are cut (s).
const LANDING_BUDGET_S: f64 = 60.0;

impl Swarm {
    /// Build the swarm and spawn one controller task per drone (call inside a tokio runtime).
    pub fn new(
        cfg: FlightConfig,
        clock: Arc<dyn Clock>,
        mocap: Box<dyn MocapSource>,
        links: Vec<Box<dyn Link>>,
        seed: u64,
    ) -> Result<Self, FlightError> {
        let robust = cfg.bus.robust_params(&cfg.mpc.robust);
        let mut tasks = Vec::with_capacity(cfg.drones.len());
        for (i, d) in cfg.drones.iter().enumerate() {
            let ctrl = Controller::new(DroneId(i as u32), cfg.mpc.clone(), d.goal_world, robust)
                .map_err(|source| FlightError::Controller { drone: d.name.clone(), source })?;
            tasks.push(spawn_controller(ctrl));
        }
        Self::with_tasks(cfg, clock, mocap, links, seed, tasks, None)
    }

    /// Build the swarm on controller tasks made elsewhere (one per drone, in config order),
    /// and what the station shares with them when they run outside this process.
    pub(crate) fn with_tasks(
        cfg: FlightConfig,
        clock: Arc<dyn Clock>,
        mocap: Box<dyn MocapSource>,
        links: Vec<Box<dyn Link>>,
        seed: u64,
        tasks: Vec<TaskChannels>,
        remote: Option<Box<dyn RemoteControllers>>,
    ) -> Result<Self, FlightError> {
        let now = clock.now_ns();
        let mut drones = Vec::with_capacity(cfg.drones.len());
        for (i, (link, task)) in links.into_iter().zip(tasks).enumerate() {
            drones.push(Drone::new(&cfg, i, link, task, now));
        }
        let formation = match cfg.formation.as_deref() {
            None => None,
            Some(f) => {
                let sensing = crate::formation_station::sensing(f, &cfg.file).map_err(FlightError::Formation)?;
                Some(FormationMission::new(f, sensing, seed).map_err(FlightError::Formation)?)
            }
        };
        Ok(Self {
            formation,
            formation_ended: false,
            remote,
            lifecycle: Lifecycle::of(&cfg),
            mocap: MocapIn::new(&cfg, mocap),
            bus: Bus::new(cfg.drones.len(), cfg.bus, seed),
            cfg,
            clock,
            drones,
            commands: None,
            pending_seeds: Vec::new(),
            seeds: Vec::new(),
            pending_goals: Vec::new(),
            transitions: Vec::new(),
        })
    }

    /// A channel for commands into the flight (console keys, Ctrl-C).
    pub fn commands(&mut self) -> std_mpsc::Sender<OperatorCommand> {
        let (tx, rx) = std_mpsc::channel();
        self.commands = Some(rx);
        tx
    }

    /// Take commands from `rx` (made by the caller: a test or a console that exists before
    /// the swarm does).
    pub fn with_commands(mut self, rx: std_mpsc::Receiver<OperatorCommand>) -> Self {
        self.commands = Some(rx);
        self
    }

    /// Fly the whole lifecycle.
    pub async fn run(self) -> Result<FlightReport, FlightError> {
        self.run_observed(&mut NoObserver).await
    }

    /// [`Self::run`], telling `obs` what happens.
    pub async fn run_observed(mut self, obs: &mut dyn FlightObserver) -> Result<FlightReport, FlightError> {
        let ground = self.cfg.fly.start == StartOn::Ground;
        let t0 = if ground {
            self.preflight(obs).await?
        } else {
            self.wait_for_mocap().await?;
            self.wait_for_links(obs).await?
        };
        let mut report = FlightReport { t0_ns: t0, ..FlightReport::default() };
        self.share_initial_plans(t0, obs).await;
        if ground {
            for i in 0..self.drones.len() {
                self.request(i, t0, Request::Arm, Reason::Armed, obs);
            }
        }
        self.fly_rounds(t0, &mut report, obs).await;
        report.bus = self.bus.stats();
        report.links = self.drones.iter().map(|d| d.link.stats()).collect();
        report.mocap_bodies = self.mocap.stats(self.cfg.mpc.h_s).bodies;
        report.mocap_frames = self.mocap.frames;
        report.rejected_measurements = self.mocap.rejected;
        report.mocap_timeline = self.mocap.timeline_stats();
        report.transitions = std::mem::take(&mut self.transitions);
        report.final_states = self.drones.iter().map(|d| (d.sup.state(), d.sup.reason())).collect();
        report.formation = self.formation.as_ref().map(|m| FormationReport {
            records: m.records().clone(),
            messages: m.messages(),
            planned_steps: m.steps(),
        });
        obs.on_end(&report);
        Ok(report)
    }

    /// Rounds and link ticks until the flight is over.
    async fn fly_rounds(&mut self, t0: u64, report: &mut FlightReport, obs: &mut dyn FlightObserver) {
        let h_ns = s_to_ns(self.cfg.mpc.h_s);
        let tick_ns = s_to_ns(1.0 / self.cfg.link.setpoint_rate_hz);
        let poll_ns = tick_ns.min(MOCAP_POLL_NS);
        let mut arrived_since: Option<u64> = None;
        for round in 0u64.. {
            let t_round = t0 + round * h_ns;
            self.clock.sleep_until(t_round).await;
            self.ingest_mocap(t_round, report);
            self.flush_seeds().await;
            self.run_round(round, t_round, report, obs).await;
            report.rounds += 1;
            let next_round = t_round + h_ns;
            // Mocap is read (and forwarded) at the mocap rate, the links at the link rate.
            let (mut t, mut next_tick) = (t_round, t_round);
            while t < next_round {
                self.clock.sleep_until(t).await;
                self.ingest_mocap(t, report);
                if t >= next_tick {
                    self.tick(t, report, obs).await;
                    next_tick += tick_ns;
                }
                t = (t + poll_ns).min(next_tick);
            }
            arrived_since = if self.all_arrived(next_round) { arrived_since.or(Some(next_round)) } else { None };
            let settled = match &self.formation {
                Some(m) => m.finished(),
                None => arrived_since.is_some_and(|s| next_round - s >= s_to_ns(self.cfg.mission.settle_s)),
            };
            if self.mission_step(t0, next_round, settled, report, obs) {
                self.clock.sleep_until(next_round).await;
                report.t_end_ns = next_round;
                return;
            }
        }
    }

    fn request_all(&mut self, t_ns: u64, request: Request, reason: Reason, obs: &mut dyn FlightObserver) {
        for i in 0..self.drones.len() {
            self.request(i, t_ns, request, reason, obs);
        }
    }

    /// Ask drone `i`'s supervisor for `request`; applies the transition it makes.
    fn request(&mut self, i: usize, t_ns: u64, request: Request, reason: Reason, obs: &mut dyn FlightObserver) {
        if let Some(tr) = self.drones[i].sup.request(t_ns, request, reason) {
            self.transitioned(i, tr, obs);
        }
    }

    /// Log a transition and do what entering its state asks.
    fn transitioned(&mut self, i: usize, tr: Transition, obs: &mut dyn FlightObserver) {
        let level = match tr.reason.severity() {
            Severity::Info => EventLevel::Info,
            Severity::Warning => EventLevel::Warning,
            Severity::Critical => EventLevel::Error,
        };
        self.event(tr.t_ns, level, i, &tr.to_string(), obs);
        obs.on_transition(i, &tr);
        self.reassign(i, &tr, obs);
        self.transitions.push((i, tr));
        let est = self.mocap.estimate(i, tr.t_ns);
        let spot = self.landing_spot(i, tr.t_ns);
        if let Some(seed) = self.drones[i].enter(&tr, tr.t_ns, est.as_ref(), &self.lifecycle, spot) {
            self.pending_seeds.push((i, seed));
        }
    }

    /// An event about drone `i`, to the log and the observer.
    fn event(&self, t_ns: u64, level: EventLevel, i: usize, message: &str, obs: &mut dyn FlightObserver) {
        let name = self.drones.get(i).map_or("station", |d| d.name.as_str());
        // Shown (de-duplicated) by whoever watches: the console, or plain lines on stderr.
        tracing::debug!(drone = %name, ?level, "{message}");
        obs.on_event(t_ns, level, name, message);
    }

    /// Hand the controllers their new goals and the plans they restart from.
    async fn flush_seeds(&mut self) {
        for (i, goal) in std::mem::take(&mut self.pending_goals) {
            // A task that has gone is reported by its next round.
            let _ = self.drones[i].tx.send(TaskMsg::Goal(goal)).await;
        }
        for (i, plan) in std::mem::take(&mut self.pending_seeds) {
            if self.drones[i].tx.send(TaskMsg::Seed(plan.clone())).await.is_ok() {
                self.drones[i].ctrl_plan = Some(plan.clone());
                self.seeds.push((i, plan));
            }
        }
    }

    /// One link tick: telemetry, commands, the supervisors, then what each drone is sent.
    async fn tick(&mut self, t_ns: u64, report: &mut FlightReport, obs: &mut dyn FlightObserver) {
        self.report_track_events(report, obs);
        self.poll_links(t_ns, report, obs);
        self.take_commands(t_ns, obs);
        self.take_controller_events(t_ns, obs);
        self.check_separation(t_ns);
        for i in 0..self.drones.len() {
            let est = self.mocap.estimate(i, t_ns);
            let o = self.drones[i].observe(t_ns, est.as_ref());
            if let Some(tr) = self.drones[i].sup.update(t_ns, &o) {
                self.transitioned(i, tr, obs);
            }
        }
        self.flush_seeds().await;
        self.stream(t_ns, report, obs);
    }

    fn report_track_events(&mut self, report: &mut FlightReport, obs: &mut dyn FlightObserver) {
        for (t, e) in std::mem::take(&mut self.mocap.events) {
            let (body, what) = describe(&e);
            self.event(t, EventLevel::Warning, body, &format!("mocap: {what}"), obs);
            report.track_events.push((t, e));
        }
    }

    /// Read every link: telemetry (to the observer), battery levels, mode changes, texts,
    /// failures.
    fn poll_links(&mut self, t_ns: u64, report: &mut FlightReport, obs: &mut dyn FlightObserver) {
        let mut telemetry = Vec::new();
        for i in 0..self.drones.len() {
            telemetry.clear();
            let d = &mut self.drones[i];
            if let Err(e) = d.link.poll(t_ns, &mut telemetry) {
                d.link_error = Some(format!("link poll failed: {e}"));
            }
            report.telemetry += telemetry.len() as u64;
            let level_before = d.battery_level;
            d.take_telemetry(t_ns, &telemetry, &self.cfg);
            let (level_now, battery) = (d.battery_level, d.battery);
            let failure = d.link.failure().filter(|_| !d.link_failure_reported);
            d.link_failure_reported |= failure.is_some();
            let compromise = d.link.compromised().filter(|_| !d.link_compromise_reported);
            d.link_compromise_reported |= compromise.is_some();
            for tm in &telemetry {
                obs.on_telemetry(i, tm);
                match tm {
                    Telemetry::Mode { mode, .. } => self.event(t_ns, EventLevel::Info, i, mode, obs),
                    Telemetry::Text { severity, text, .. } => self.event(t_ns, text_level(*severity), i, text, obs),
                    _ => {}
                }
            }
            if level_now != level_before && level_now >= BatteryLevel::Warning {
                let (v, pct) = battery.unwrap_or((f64::NAN, None));
                let pct = pct.map_or(String::new(), |p| format!(", {p:.0} %"));
                let (lvl, what) = if level_now == BatteryLevel::Critical {
                    (EventLevel::Error, "critical")
                } else {
                    (EventLevel::Warning, "low")
                };
                self.event(t_ns, lvl, i, &format!("battery {what}: {v:.2} V{pct}"), obs);
            }
            if let Some(why) = failure {
                self.event(t_ns, EventLevel::Error, i, &format!("link failed: {why}"), obs);
            }
            if let Some(why) = compromise {
                self.event(t_ns, EventLevel::Error, i, &format!("link compromised: {why}"), obs);
            }
        }
    }

    /// Apply what the operator (or Ctrl-C) asked for.
    fn take_commands(&mut self, t_ns: u64, obs: &mut dyn FlightObserver) {
        let Some(rx) = self.commands.as_ref() else { return };
        let commands: Vec<OperatorCommand> = rx.try_iter().collect();
        for c in commands {
            match c.drone {
                Some(i) if i < self.drones.len() => self.request(i, t_ns, c.request, c.reason, obs),
                Some(_) => {}
                None => self.request_all(t_ns, c.request, c.reason, obs),
            }
        }
    }

    /// Mark every pair of drones in the air whose trusted estimates are closer than r_min.
    fn check_separation(&mut self, t_ns: u64) {
        let hold_s = self.cfg.safety.mocap_hold_s;
        let pos: Vec<Option<Vec3>> = (0..self.drones.len())
            .map(|i| {
                let airborne = self.drones[i].sup.state().airborne() && self.drones[i].sup.state() != DroneState::Lost;
                self.mocap.estimate(i, t_ns).filter(|e| airborne && e.age_s <= hold_s).map(|e| e.state.pos_world)
            })
            .collect();
        for d in &mut self.drones {
            d.too_close = false;
        }
        // Sweep along x: a pair r_min apart in x is r_min apart (the metric is at least |dx|).
        let mut by_x: Vec<(usize, Vec3)> = pos.iter().enumerate().filter_map(|(i, p)| p.map(|p| (i, p))).collect();
        by_x.sort_unstable_by(|a, b| a.1.x.total_cmp(&b.1.x));
        let r_min = self.cfg.mpc.r_min_m;
        for (k, &(i, a)) in by_x.iter().enumerate() {
            for &(j, b) in by_x[k + 1..].iter().take_while(|(_, b)| b.x - a.x < r_min) {
                if ellipsoidal_distance(&(a - b), self.cfg.mpc.z_scale) < r_min {
                    self.drones[i].too_close = true;
                    self.drones[j].too_close = true;
                }
            }
        }
    }

    /// Send every drone what its state asks for at `t_ns`; never a non-finite setpoint.
    fn stream(&mut self, t_ns: u64, report: &mut FlightReport, obs: &mut dyn FlightObserver) {
        let mut sent = Vec::with_capacity(self.drones.len());
        let mut estimates = Vec::with_capacity(self.drones.len());
        report.mocap_coverage.resize(self.drones.len(), MocapCoverage::default());
        for i in 0..self.drones.len() {
            let est = self.mocap.estimate(i, t_ns);
            if self.drones[i].sup.state().airborne() {
                let c = &mut report.mocap_coverage[i];
                c.airborne_ticks += 1;
                c.fresh_ticks += u64::from(est.as_ref().is_some_and(|e| e.age_s <= self.cfg.safety.mocap_hold_s));
            }
            sent.push(self.drones[i].stream(t_ns, est.as_ref(), &self.lifecycle, &mut report.non_finite_setpoints));
            estimates.push(est.map(|e| e.state));
            if let Some(why) = self.drones[i].link_error.take() {
                self.event(t_ns, EventLevel::Warning, i, &why, obs);
            }
        }
        obs.on_tick(t_ns, &sent, &estimates);
    }

    /// Read mocap at `t_ns` and forward what the tracker accepted to the drones.
    fn ingest_mocap(&mut self, t_ns: u64, report: &mut FlightReport) {
        for (i, pos_world, quat_world_body) in self.mocap.ingest(t_ns) {
            let d = &mut self.drones[i];
            if d.sup.state() == DroneState::Stopped {
                continue;
            }
            match d.link.send(t_ns, &Command::ExternalPose { pos_world, quat_world_body }) {
                Ok(()) => report.poses_forwarded += 1,
                Err(e) => d.link_error = Some(format!("pose not forwarded: {e}")),
            }
        }
    }

    /// Every supervisor's state, for the observer.
    fn supervisor_views(&self, t_ns: u64) -> Vec<SupervisorView> {
        (0..self.drones.len())
            .map(|i| {
                let d = &self.drones[i];
                SupervisorView {
                    state: d.sup.state(),
                    reason: d.sup.reason(),
                    since_ns: d.sup.since_ns(),
                    mocap_age_s: self.mocap.estimate(i, t_ns).map(|e| e.age_s),
                    link_silent_s: d.silent_s(t_ns),
                    battery: d.battery,
                    battery_level: d.battery_level,
                    link_quality: d.link_quality,
                }
            })
            .collect()
    }

    /// Before the first round every drone shares a plan of staying where it is: a hold plan
    /// its controller starts from (in the air), or its spot on the floor (an obstacle). The
    /// plans start one round before the flight, so no real plan has their time stamp.
    async fn share_initial_plans(&mut self, t0: u64, obs: &mut dyn FlightObserver) {
        let t_hold = t0.saturating_sub(s_to_ns(self.cfg.mpc.h_s));
        let mut holds = Vec::with_capacity(self.drones.len());
        for i in 0..self.drones.len() {
            let pos = self.mocap.estimate(i, t0).map_or(self.cfg.drones[i].start_world, |e| e.state.pos_world);
            let brake = Plan::brake(t_hold, pos, Vec3::zeros(), self.cfg.mpc.acc_max_mps2);
            let hold = Arc::new(if self.drones[i].sup.state() == DroneState::Flying {
                brake
            } else {
                brake.with_intent(skein_mpc::Intent { goal_world: pos, stuck: false, obstacle_m: Some(0.0) })
            });
            if self.drones[i].tx.send(TaskMsg::Seed(hold.clone())).await.is_err() {
                tracing::error!(drone = %self.drones[i].name, "controller task stopped");
            }
            self.bus.seed(i, hold.clone());
            if let Some(r) = &self.remote {
                r.share(i, 0, SharedBy::Seed, &hold);
            }
            self.drones[i].plan = Some(hold.clone());
            self.drones[i].ctrl_plan = Some(hold.clone());
            holds.push(hold);
        }
        obs.on_start(t0, &holds);
    }

    /// The station's estimate of drone `i` (for tests and the console).
    pub fn estimate(&self, i: usize, t_ns: u64) -> Option<State> {
        self.mocap.estimate(i, t_ns).map(|e| e.state)
    }
}
