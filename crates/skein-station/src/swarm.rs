//! The flight loop: one tokio task per drone, a round barrier, the bus, and the streamer.
//!
//! Every `h` seconds a round runs: the coordinator hands each drone task its state estimate
//! and the plans in its inbox, waits for every task (the barrier), then publishes the new
//! plans on the bus. Between rounds it streams each drone's plan as setpoints at the link
//! rate and feeds mocap frames to the estimators. Time comes only from the [`Clock`], so the
//! same loop flies SITL (simulated time, as fast as the CPU allows) and hardware.

use std::{collections::HashMap, sync::Arc, time::Instant};

use skein_estimate::{Measurement, TrackEvent, Tracker, TrackerConfig};
use skein_link::{Command, Link, LinkStats};
use skein_mocap::{MocapError, MocapFrame, MocapSource};
use skein_mpc::{ActiveConstraint, DmpcController, FallbackAction, Neighbour, Outcome, Plan, StepError, StepInput};
use skein_types::{Clock, DroneId, Setpoint, State, s_to_ns};
use tokio::sync::mpsc;

use crate::{
    bus::{Bus, BusStats},
    config::FlightConfig,
    observer::{BodyMocapStats, DroneRoundView, EventLevel, FlightObserver, MocapCounters, NoObserver},
};

/// Errors that end a flight.
#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    /// A controller could not run (bad parameters, or no state at all).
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
    /// A drone task stopped unexpectedly.
    #[error("task of {0} stopped")]
    TaskStopped(String),
    /// Some links never became ready (e.g. a PX4 that would not enter offboard mode).
    #[error("links not ready within {1} s: {0:?}")]
    LinksNotReady(Vec<String>, f64),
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
    /// Controller step wall times (us), one per drone per round.
    pub step_us: Vec<f64>,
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
    /// What the mocap tracker noticed (swaps, jumps, stale bodies), with the frame time (ns).
    pub track_events: Vec<(u64, TrackEvent)>,
    /// Each drone's rigid body at the end: tracker counters, last rate, reported latency.
    pub mocap_bodies: Vec<BodyMocapStats>,
}

/// What the coordinator tells a drone task.
enum TaskMsg {
    /// Adopt this plan as the controller's own (the initial hold plan).
    Seed(Arc<Plan>),
    /// Run a round.
    Round { t_ns: u64, measured: State, inbox: Vec<(DroneId, Arc<Plan>)> },
}

/// A controller step's result: plan, outcome, active constraints, near-term slack.
type StepResult = (Arc<Plan>, Outcome, Vec<ActiveConstraint>, f64);

struct RoundOutput {
    result: Result<StepResult, StepError>,
    step_us: f64,
}

struct DroneSlot {
    name: String,
    link: Box<dyn Link>,
    tx: mpsc::Sender<TaskMsg>,
    rx: mpsc::Receiver<RoundOutput>,
    plan: Option<Arc<Plan>>,
    last_setpoint: Option<Setpoint>,
    link_failed: bool,
}

/// A swarm ready to fly.
pub struct Swarm {
    cfg: FlightConfig,
    clock: Arc<dyn Clock>,
    mocap: Box<dyn MocapSource>,
    drones: Vec<DroneSlot>,
    bus: Bus,
    body_index: HashMap<Arc<str>, usize>,
    tracker: Tracker,
    events: Vec<(u64, TrackEvent)>,
    accepted_at_round: Vec<u64>,
    latency_ms: Vec<Option<f64>>,
}

/// How often the loop reads mocap (ns): a frame waits at most 1 ms before it is tracked and
/// forwarded (`skein bench mocap`).
pub const MOCAP_POLL_NS: u64 = 1_000_000;

/// How long to wait for the first mocap frame of every body (s).
const MOCAP_WAIT_S: f64 = 2.0;
/// How long to wait for every link to be ready (s): a PX4 needs 1 s of setpoints, then two
/// acknowledged commands.
const LINK_WAIT_S: f64 = 10.0;

impl Swarm {
    /// Build the swarm and spawn one controller task per drone (call inside a tokio runtime).
    pub fn new(
        cfg: FlightConfig,
        clock: Arc<dyn Clock>,
        mocap: Box<dyn MocapSource>,
        links: Vec<Box<dyn Link>>,
        seed: u64,
    ) -> Result<Self, FlightError> {
        let mut drones = Vec::with_capacity(cfg.drones.len());
        for (i, (d, link)) in cfg.drones.iter().zip(links).enumerate() {
            let ctrl = DmpcController::new(DroneId(i as u32), cfg.mpc.clone(), d.goal_world)
                .map_err(|source| FlightError::Controller { drone: d.name.clone(), source })?;
            let (tx, rx) = spawn_controller(ctrl);
            drones.push(DroneSlot {
                name: d.name.clone(),
                link,
                tx,
                rx,
                plan: None,
                last_setpoint: None,
                link_failed: false,
            });
        }
        let body_index = cfg.drones.iter().enumerate().map(|(i, d)| (d.rigid_body.clone(), i)).collect();
        let bus = Bus::new(cfg.drones.len(), cfg.bus, seed);
        let tracker = Tracker::new(TrackerConfig::for_rate(cfg.mocap.rate_hz, cfg.mocap.noise_m), cfg.drones.len());
        let n = cfg.drones.len();
        Ok(Self {
            cfg,
            clock,
            mocap,
            drones,
            bus,
            body_index,
            tracker,
            events: Vec::new(),
            accepted_at_round: vec![0; n],
            latency_ms: vec![None; n],
        })
    }

    /// Fly until every drone has arrived and settled, or `mission.max_time_s` passes.
    pub async fn run(self) -> Result<FlightReport, FlightError> {
        self.run_observed(&mut NoObserver).await
    }

    /// [`Self::run`], telling `obs` what happens.
    pub async fn run_observed(mut self, obs: &mut dyn FlightObserver) -> Result<FlightReport, FlightError> {
        self.wait_for_mocap().await?;
        let t0 = self.wait_for_links(obs).await?;
        let h_ns = s_to_ns(self.cfg.mpc.h_s);
        let tick_ns = s_to_ns(1.0 / self.cfg.link.setpoint_rate_hz);
        let poll_ns = tick_ns.min(MOCAP_POLL_NS);
        let end_ns = t0 + s_to_ns(self.cfg.mission.max_time_s);
        let settle_ns = s_to_ns(self.cfg.mission.settle_s);
        let mut report = FlightReport { t0_ns: t0, ..FlightReport::default() };
        self.share_initial_plans(t0, obs).await?;
        let mut arrived_since: Option<u64> = None;
        let mut round = 0u64;
        loop {
            let t_round = t0 + round * h_ns;
            self.clock.sleep_until(t_round).await;
            self.ingest_mocap(&mut report)?;
            self.run_round(round, t_round, &mut report, obs).await?;
            report.rounds += 1;
            let next_round = t_round + h_ns;
            // Mocap is read (and forwarded) at the mocap rate, setpoints go out at the link rate.
            let (mut t, mut next_tick) = (t_round, t_round);
            while t < next_round {
                self.clock.sleep_until(t).await;
                self.ingest_mocap(&mut report)?;
                if t >= next_tick {
                    self.poll_links(t, &mut report, obs);
                    self.stream(t, &mut report, obs);
                    next_tick += tick_ns;
                }
                t = (t + poll_ns).min(next_tick);
            }
            round += 1;
            if self.all_arrived(next_round) {
                let since = *arrived_since.get_or_insert(next_round);
                if next_round - since >= settle_ns {
                    report.completed = true;
                }
            } else {
                arrived_since = None;
            }
            if report.completed || next_round >= end_ns {
                self.clock.sleep_until(next_round).await;
                report.t_end_ns = next_round;
                break;
            }
        }
        report.bus = self.bus.stats();
        report.links = self.drones.iter().map(|d| d.link.stats()).collect();
        report.mocap_bodies = self.mocap_stats(&report).bodies;
        obs.on_end(&report);
        Ok(report)
    }

    /// Poll mocap until every rigid body has been seen; returns the time the flight starts.
    async fn wait_for_mocap(&mut self) -> Result<u64, FlightError> {
        let start = self.clock.now_ns();
        let mut scratch = FlightReport::default();
        loop {
            self.ingest_mocap(&mut scratch)?;
            let now = self.clock.now_ns();
            let missing: Vec<String> = self
                .cfg
                .drones
                .iter()
                .enumerate()
                .filter(|(i, _)| self.tracker.estimate(*i, now).is_none())
                .map(|(_, c)| c.rigid_body.to_string())
                .collect();
            if missing.is_empty() {
                return Ok(now);
            }
            if now - start > s_to_ns(MOCAP_WAIT_S) {
                return Err(FlightError::NoMocap(missing, MOCAP_WAIT_S));
            }
            self.clock.sleep_until(now + 10_000_000).await;
        }
    }

    /// Stream hover setpoints where each drone is until every link is ready (a PX4 engages
    /// offboard only under a setpoint stream); returns the time the flight starts.
    async fn wait_for_links(&mut self, obs: &mut dyn FlightObserver) -> Result<u64, FlightError> {
        let start = self.clock.now_ns();
        let tick_ns = s_to_ns(1.0 / self.cfg.link.setpoint_rate_hz);
        let mut scratch = FlightReport::default();
        let mut t = start;
        // Allow the motors to spin: a MAVLink vehicle switches mode and arms only after this.
        for d in &mut self.drones {
            if let Err(e) = d.link.send(t, &Command::Arm) {
                tracing::warn!(drone = %d.name, error = %e, "arm request not sent");
            }
        }
        loop {
            self.poll_links(t, &mut scratch, obs);
            let waiting: Vec<String> = self
                .drones
                .iter()
                .filter(|d| !d.link.ready())
                .map(|d| match d.link.failure() {
                    Some(why) => format!("{}: {why}", d.name),
                    None => d.name.clone(),
                })
                .collect();
            if waiting.is_empty() {
                return Ok(t);
            }
            let failed = self.drones.iter().any(|d| d.link.failure().is_some());
            if failed || t - start > s_to_ns(LINK_WAIT_S) {
                return Err(FlightError::LinksNotReady(waiting, LINK_WAIT_S));
            }
            self.ingest_mocap(&mut scratch)?;
            for (i, d) in self.drones.iter_mut().enumerate() {
                let pos = self.tracker.estimate(i, t).map_or(self.cfg.drones[i].start_world, |e| e.state.pos_world);
                if let Ok(sp) = Setpoint::hover(pos)
                    && let Err(e) = d.link.send(t, &Command::Setpoint(sp))
                {
                    tracing::warn!(drone = %d.name, error = %e, "hold setpoint not sent");
                }
            }
            t += tick_ns;
            self.clock.sleep_until(t).await;
        }
    }

    /// Read every link; report mode changes as events.
    fn poll_links(&mut self, t_ns: u64, report: &mut FlightReport, obs: &mut dyn FlightObserver) {
        for (t, e) in std::mem::take(&mut self.events) {
            let (body, what) = describe(&e);
            let name = self.drones.get(body).map_or("mocap", |d| d.name.as_str());
            tracing::warn!(drone = %name, "mocap: {what}");
            obs.on_event(t, EventLevel::Warning, name, &format!("mocap: {what}"));
            report.track_events.push((t, e));
        }
        let mut telemetry = Vec::new();
        for d in &mut self.drones {
            telemetry.clear();
            if let Err(e) = d.link.poll(t_ns, &mut telemetry) {
                tracing::warn!(drone = %d.name, error = %e, "link poll failed");
            }
            report.telemetry += telemetry.len() as u64;
            for tm in &telemetry {
                if let skein_link::Telemetry::Mode { mode, .. } = tm {
                    tracing::info!(drone = %d.name, "{mode}");
                    obs.on_event(t_ns, EventLevel::Info, &d.name, mode);
                }
            }
            if let Some(why) = d.link.failure().filter(|_| !d.link_failed) {
                d.link_failed = true;
                tracing::error!(drone = %d.name, "link failed: {why}");
                obs.on_event(t_ns, EventLevel::Error, &d.name, &format!("link failed: {why}"));
            }
        }
    }

    /// Before the first round every drone adopts and "shares" a plan of holding where it is,
    /// so that the first round already plans against its neighbours. The hold plans start
    /// one round before the flight, so no real plan has their time stamp.
    async fn share_initial_plans(&mut self, t0: u64, obs: &mut dyn FlightObserver) -> Result<(), FlightError> {
        let t_hold = t0.saturating_sub(s_to_ns(self.cfg.mpc.h_s));
        let mut holds = Vec::with_capacity(self.drones.len());
        for (i, d) in self.drones.iter().enumerate() {
            let pos = self.tracker.estimate(i, t0).map_or(self.cfg.drones[i].start_world, |e| e.state.pos_world);
            let hold = Arc::new(Plan::brake(t_hold, pos, skein_types::Vec3::zeros(), self.cfg.mpc.acc_max_mps2));
            d.tx.send(TaskMsg::Seed(hold.clone())).await.map_err(|_| FlightError::TaskStopped(d.name.clone()))?;
            self.bus.seed(i, hold.clone());
            holds.push(hold);
        }
        obs.on_start(t0, &holds);
        Ok(())
    }

    fn ingest_mocap(&mut self, report: &mut FlightReport) -> Result<(), FlightError> {
        let mut frames: Vec<MocapFrame> = Vec::new();
        self.mocap.poll(&mut frames)?;
        report.mocap_frames += frames.len() as u64;
        let now = self.clock.now_ns();
        let n = self.drones.len();
        if frames.is_empty() {
            let events = self.tracker.tick(now);
            self.events.extend(events.into_iter().map(|e| (now, e)));
        }
        for frame in &frames {
            let mut measured: Vec<Measurement> = vec![None; n];
            for body in frame.bodies.iter().filter(|b| b.tracked) {
                if let Some(&i) = self.body_index.get(&body.name) {
                    measured[i] = Some((body.pos_world, body.quat_world_body));
                    if let Some(l) = frame.latency_ns {
                        self.latency_ms[i] = Some(l as f64 * 1e-6);
                    }
                }
            }
            let before: Vec<u64> = (0..n).map(|i| self.tracker.counters(i).map_or(0, |c| c.accepted)).collect();
            let rejected_before: u64 = (0..n).filter_map(|i| self.tracker.counters(i)).map(|c| c.rejected).sum();
            let events = self.tracker.update(frame.t_ns, &measured);
            self.events.extend(events.into_iter().map(|e| (frame.t_ns, e)));
            let rejected_after: u64 = (0..n).filter_map(|i| self.tracker.counters(i)).map(|c| c.rejected).sum();
            report.rejected_measurements += rejected_after - rejected_before;
            // Forward what the tracker accepted, as measured: the drone's own filter fuses it.
            for (i, m) in measured.iter().enumerate() {
                let accepted = self.tracker.counters(i).is_some_and(|c| c.accepted > before[i]);
                let (Some((pos_world, quat_world_body)), true) = (m, accepted) else { continue };
                let pose = Command::ExternalPose { pos_world: *pos_world, quat_world_body: *quat_world_body };
                let d = &mut self.drones[i];
                match d.link.send(now, &pose) {
                    Ok(()) => report.poses_forwarded += 1,
                    Err(e) => tracing::warn!(drone = %d.name, error = %e, "pose not forwarded"),
                }
            }
        }
        Ok(())
    }

    /// One synchronous DMPC round: inputs out to every task, then wait for all (barrier).
    async fn run_round(
        &mut self,
        round: u64,
        t_ns: u64,
        report: &mut FlightReport,
        obs: &mut dyn FlightObserver,
    ) -> Result<(), FlightError> {
        self.bus.advance(round);
        let mut inputs = Vec::with_capacity(self.drones.len());
        for (i, d) in self.drones.iter().enumerate() {
            let measured =
                self.tracker.estimate(i, t_ns).map_or(State::at_rest(self.cfg.drones[i].start_world), |e| e.state);
            let inbox = self.bus.inbox(i);
            let input = TaskMsg::Round { t_ns, measured, inbox: inbox.clone() };
            d.tx.send(input).await.map_err(|_| FlightError::TaskStopped(d.name.clone()))?;
            inputs.push((measured, inbox));
        }
        let mut outputs = Vec::with_capacity(self.drones.len());
        for d in &mut self.drones {
            let out = d.rx.recv().await.ok_or_else(|| FlightError::TaskStopped(d.name.clone()))?;
            let step = out.result.map_err(|source| FlightError::Controller { drone: d.name.clone(), source })?;
            outputs.push((step, out.step_us));
        }
        for (i, ((plan, outcome, _, slack), step_us)) in outputs.iter().enumerate() {
            report.step_us.push(*step_us);
            report.max_slack_m = report.max_slack_m.max(*slack);
            count(&mut report.outcomes, *outcome);
            if let Outcome::Fallback { status, action } = outcome {
                let msg = format!("round {round}: no usable QP solution ({status:?}), {action:?}");
                tracing::info!(drone = %self.drones[i].name, "{msg}");
                obs.on_event(t_ns, EventLevel::Warning, &self.drones[i].name, &msg);
            }
            self.bus.publish(round, i, plan.clone());
            self.drones[i].plan = Some(plan.clone());
        }
        let views: Vec<DroneRoundView<'_>> = inputs
            .iter()
            .zip(&outputs)
            .map(|((measured, inbox), ((plan, outcome, constraints, _), step_us))| DroneRoundView {
                measured: *measured,
                inbox,
                plan,
                outcome: *outcome,
                step_us: *step_us,
                constraints,
            })
            .collect();
        let links: Vec<LinkStats> = self.drones.iter().map(|d| d.link.stats()).collect();
        let mocap = self.mocap_stats(report);
        obs.on_round(round, t_ns, &views, &links, &mocap);
        Ok(())
    }

    /// Mocap statistics for the observer; per-body rates over the round since the last call.
    fn mocap_stats(&mut self, report: &FlightReport) -> MocapCounters {
        let h_s = self.cfg.mpc.h_s;
        let bodies = (0..self.drones.len())
            .map(|i| {
                let counters = self.tracker.counters(i).unwrap_or_default();
                let before = std::mem::replace(&mut self.accepted_at_round[i], counters.accepted);
                let rate_hz = (counters.accepted - before) as f64 / h_s;
                BodyMocapStats { counters, rate_hz, latency_ms: self.latency_ms[i] }
            })
            .collect();
        MocapCounters { frames: report.mocap_frames, rejected: report.rejected_measurements, bodies }
    }

    /// Send every drone the setpoint of its plan at `t_ns`; never a non-finite one.
    fn stream(&mut self, t_ns: u64, report: &mut FlightReport, obs: &mut dyn FlightObserver) {
        let mut sent = Vec::with_capacity(self.drones.len());
        for d in &mut self.drones {
            sent.push(None);
            let Some(plan) = d.plan.as_ref() else { continue };
            let sp = match plan.setpoint(t_ns) {
                Ok(sp) => sp,
                Err(_) => {
                    report.non_finite_setpoints += 1;
                    match d.last_setpoint {
                        Some(sp) => sp,
                        None => continue,
                    }
                }
            };
            d.last_setpoint = Some(sp);
            if let Err(e) = d.link.send(t_ns, &Command::Setpoint(sp)) {
                tracing::warn!(drone = %d.name, error = %e, "setpoint not sent");
            }
            if let Some(last) = sent.last_mut() {
                *last = Some(sp);
            }
        }
        let estimates: Vec<Option<State>> =
            (0..self.drones.len()).map(|i| self.tracker.estimate(i, t_ns).map(|e| e.state)).collect();
        obs.on_tick(t_ns, &sent, &estimates);
    }

    /// Every drone's estimate is within tolerance of its goal and its plan has come to rest
    /// there (the plan's velocity, not the estimate's: with many drones, one noisy velocity
    /// estimate over the threshold would otherwise keep resetting the settle timer).
    fn all_arrived(&self, t_ns: u64) -> bool {
        let m = &self.cfg.mission;
        self.drones.iter().zip(&self.cfg.drones).enumerate().all(|(i, (d, c))| {
            let near = self
                .tracker
                .estimate(i, t_ns)
                .is_some_and(|e| (e.state.pos_world - c.goal_world).norm() < m.goal_tol_m);
            let resting = d.plan.as_ref().is_some_and(|p| p.sample(t_ns).vel_world.norm() < m.goal_vel_tol_mps);
            near && resting
        })
    }
}

/// The body a tracker event is about, and what happened, for people.
fn describe(e: &TrackEvent) -> (usize, String) {
    match *e {
        TrackEvent::Jump { body, dist_m } => (body, format!("jump of {dist_m:.3} m rejected")),
        TrackEvent::AttitudeJump { body, angle_rad } => (body, format!("attitude jump of {angle_rad:.2} rad rejected")),
        TrackEvent::Swapped { a, b } => (a, format!("identities of bodies {a} and {b} swapped; re-assigned")),
        TrackEvent::Merged { body, onto } => (body, format!("measured on top of body {onto}; rejected")),
        TrackEvent::Reacquired { body, frames } => (body, format!("re-acquired after {frames} rejected frames")),
        TrackEvent::Stale { body } => (body, "no fresh pose: holding the estimate".into()),
        TrackEvent::Fresh { body } => (body, "tracked again".into()),
    }
}

fn count(c: &mut OutcomeCounts, o: Outcome) {
    match o {
        Outcome::Optimal => c.optimal += 1,
        Outcome::ReducedAccuracy => c.reduced += 1,
        Outcome::Fallback { action: FallbackAction::KeepPrevious, .. } => c.keep_previous += 1,
        Outcome::Fallback { action: FallbackAction::Brake, .. } => c.brake += 1,
    }
}

/// Spawn the task that owns one controller; it solves each round it is handed.
fn spawn_controller(mut ctrl: DmpcController) -> (mpsc::Sender<TaskMsg>, mpsc::Receiver<RoundOutput>) {
    let (in_tx, mut in_rx) = mpsc::channel::<TaskMsg>(1);
    let (out_tx, out_rx) = mpsc::channel::<RoundOutput>(1);
    tokio::spawn(async move {
        while let Some(msg) = in_rx.recv().await {
            let (t_ns, measured, inbox) = match msg {
                TaskMsg::Seed(plan) => {
                    ctrl.seed(plan.as_ref().clone());
                    continue;
                }
                TaskMsg::Round { t_ns, measured, inbox } => (t_ns, measured, inbox),
            };
            let neighbours: Vec<Neighbour<'_>> =
                inbox.iter().map(|(id, plan)| Neighbour { id: *id, plan: plan.as_ref() }).collect();
            let started = Instant::now();
            let result = ctrl.step(&StepInput { t_ns, measured, neighbours: &neighbours });
            let step_us = started.elapsed().as_secs_f64() * 1e6;
            let result = result.map(|o| (Arc::new(o.plan), o.outcome, o.constraints, o.max_slack_m));
            if out_tx.send(RoundOutput { result, step_us }).await.is_err() {
                break;
            }
        }
    });
    (in_tx, out_rx)
}
