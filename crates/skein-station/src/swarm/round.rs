//! One synchronous DMPC round: the controllers of the drones flying their mission solve in
//! parallel (one tokio task each) against what the bus delivered; every other drone's
//! take-off, hold or landing is shared as an obstacle.

use std::{sync::Arc, time::Instant};

use skein_mpc::{ActiveConstraint, Controller, FallbackAction, Neighbour, Outcome, Plan, StepError, StepInput};
use skein_supervisor::{DroneState, Reason, Request};
use skein_types::{DroneId, State};
use tokio::sync::mpsc;

use super::{FlightReport, OutcomeCounts, Swarm};
use crate::observer::{DroneRoundView, EventLevel, FlightObserver, RoundView};

/// What the coordinator tells a drone task.
pub(crate) enum TaskMsg {
    /// Adopt this plan as the controller's own (the initial hold plan, or the take-off or
    /// hold the drone flew before its mission (re)starts).
    Seed(Arc<Plan>),
    /// Fly to this goal from now on (re-assigned in flight).
    Goal(skein_types::Vec3),
    /// Run a round.
    Round { round: u64, t_ns: u64, measured: State, inbox: Vec<(DroneId, Arc<Plan>)> },
}

/// A controller step's result: plan, outcome, active constraints, near-term slack, and the
/// QPs it solved when recording (`mpc.solver.record`).
pub(super) type StepResult = (Arc<Plan>, Outcome, Vec<ActiveConstraint>, f64, Vec<skein_mpc::DenseQp>);

/// One drone's round: which, the state it was given, its inbox, its step, the step's time (us).
pub(super) type Solved = (usize, State, Vec<(DroneId, Arc<Plan>)>, StepResult, f64);

/// What a drone task answers.
pub(crate) struct RoundOutput {
    /// The step, or `Ok(None)`: no plan this round (a remote controller missed it).
    pub result: Result<Option<StepResult>, StepError>,
    /// The step's wall time (us).
    pub step_us: f64,
    /// The plans the controller planned against, when they are not the bus's (a remote
    /// controller planning against what reached it over the network).
    pub used: Option<Vec<(DroneId, Arc<Plan>)>>,
}

impl RoundOutput {
    /// No plan this round.
    #[cfg_attr(not(feature = "zenoh"), allow(dead_code))]
    pub fn missed() -> Self {
        Self { result: Ok(None), step_us: 0.0, used: None }
    }
}

/// A drone task's two ends: rounds in, answers out.
pub(crate) type TaskChannels = (mpsc::Sender<TaskMsg>, mpsc::Receiver<RoundOutput>);

/// Who shared a plan on the bus: the station before the first round, or for a drone not
/// flying its mission (the bus round it is stamped with is one before the current one).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum SharedBy {
    /// Before the first round.
    Seed,
    /// For a drone taking off, holding, landing or lost.
    Obstacle,
}

/// A change in a remote controller's presence.
#[derive(Debug, Clone, PartialEq, Eq)]
#[cfg_attr(not(feature = "zenoh"), allow(dead_code))]
pub(crate) enum ControllerEvent {
    /// Drone `.0`'s controller went away or stopped answering (why).
    Lost(usize, String),
    /// Drone `.0`'s controller is back.
    Back(usize),
}

/// Controllers that run outside this process (agents over Zenoh): what the station shares
/// with them besides the rounds, and what it hears of them.
pub(crate) trait RemoteControllers: Send {
    /// The station put `plan` on the bus for `drone`, stamped `round`.
    fn share(&self, drone: usize, round: u64, by: SharedBy, plan: &Arc<Plan>);
    /// Presence changes since the last call.
    fn events(&mut self) -> Vec<ControllerEvent>;
}

/// Spawn the task that owns one controller; it solves each round it is handed.
pub(crate) fn spawn_controller(mut ctrl: Controller) -> TaskChannels {
    let (in_tx, mut in_rx) = mpsc::channel::<TaskMsg>(4);
    let (out_tx, out_rx) = mpsc::channel::<RoundOutput>(1);
    tokio::spawn(async move {
        while let Some(msg) = in_rx.recv().await {
            let (round, t_ns, measured, inbox) = match msg {
                TaskMsg::Seed(plan) => {
                    ctrl.seed(plan.as_ref().clone());
                    continue;
                }
                TaskMsg::Goal(goal_world) => {
                    ctrl.set_goal(goal_world);
                    continue;
                }
                TaskMsg::Round { round, t_ns, measured, inbox } => (round, t_ns, measured, inbox),
            };
            let neighbours: Vec<Neighbour<'_>> =
                inbox.iter().map(|(id, plan)| Neighbour { id: *id, plan: plan.as_ref() }).collect();
            let started = Instant::now();
            let result = ctrl.step(round, &StepInput { t_ns, measured, neighbours: &neighbours });
            let step_us = started.elapsed().as_secs_f64() * 1e6;
            let result = result.map(|o| Some((Arc::new(o.plan), o.outcome, o.constraints, o.max_slack_m, o.qps)));
            if out_tx.send(RoundOutput { result, step_us, used: None }).await.is_err() {
                break;
            }
        }
    });
    (in_tx, out_rx)
}

fn count(c: &mut OutcomeCounts, o: Outcome) {
    match o {
        Outcome::Optimal => c.optimal += 1,
        Outcome::ReducedAccuracy => c.reduced += 1,
        Outcome::Fallback { action: FallbackAction::KeepPrevious, .. } => c.keep_previous += 1,
        Outcome::Fallback { action: FallbackAction::Brake, .. } => c.brake += 1,
    }
}

impl Swarm {
    /// The extra room neighbours keep round drone `i` while it is not flying its mission:
    /// a lost drone's margin, and how far an old estimate may have drifted (`a t^2 / 2`).
    fn obstacle_extra_m(&self, i: usize, t_ns: u64) -> f64 {
        let sup = &self.drones[i].sup;
        let c = sup.config();
        let bad_s = sup.mocap_bad_s(t_ns).min(60.0);
        let drift = (0.5 * c.drift_accel_mps2 * bad_s * bad_s).min(c.drift_radius_max_m);
        let lost = if sup.state() == DroneState::Lost { c.lost_margin_m } else { 0.0 };
        (lost + drift).min(c.drift_radius_max_m + c.lost_margin_m)
    }

    /// Put every drone that is not flying its mission on the bus as an obstacle, as if it had
    /// shared its plan at the end of the previous round (it changed during its ticks).
    fn share_obstacles(&mut self, round: u64, t_ns: u64) -> Vec<(usize, Arc<Plan>)> {
        let mut shared = Vec::new();
        for i in 0..self.drones.len() {
            if self.drones[i].sup.state() == DroneState::Flying {
                continue;
            }
            if self.drones[i].sup.state() == DroneState::Lost {
                let est = self.mocap.estimate(i, t_ns);
                self.drones[i].follow_estimate(t_ns, est.as_ref(), &self.lifecycle);
            }
            let extra = self.obstacle_extra_m(i, t_ns);
            let Some(plan) = self.drones[i].obstacle_plan(extra) else { continue };
            match round.checked_sub(1) {
                Some(prev) => self.bus.publish(prev, i, plan.clone()),
                None => self.bus.seed(i, plan.clone()),
            }
            if let Some(r) = &self.remote {
                let by = if round == 0 { SharedBy::Seed } else { SharedBy::Obstacle };
                r.share(i, round.saturating_sub(1), by, &plan);
            }
            shared.push((i, plan));
        }
        shared
    }

    /// One round at `t_ns`: obstacles shared, the flying drones' controllers stepped in
    /// parallel (the barrier), or the formation's step, their plans published.
    pub(super) async fn run_round(
        &mut self,
        round: u64,
        t_ns: u64,
        report: &mut FlightReport,
        obs: &mut dyn FlightObserver,
    ) {
        let shared = self.share_obstacles(round, t_ns);
        self.bus.advance(round);
        let started = Instant::now();
        let outputs = if self.formation.is_some() {
            self.formation_round(t_ns, obs)
        } else {
            self.dmpc_round(round, t_ns, obs).await
        };
        if !outputs.is_empty() {
            report.round_us.push(started.elapsed().as_secs_f64() * 1e6);
        }
        for (i, _, _, (plan, outcome, _, slack, _), step_us) in &outputs {
            report.step_us.push(*step_us);
            report.max_slack_m = report.max_slack_m.max(*slack);
            count(&mut report.outcomes, *outcome);
            let failed = matches!(outcome, Outcome::Fallback { .. });
            if let Outcome::Fallback { status, action } = outcome {
                let msg = format!("round {round}: no usable QP solution ({status:?}), {action:?}");
                self.event(t_ns, EventLevel::Warning, *i, &msg, obs);
            }
            self.bus.publish(round, *i, plan.clone());
            self.drones[*i].on_solve(plan.clone(), failed);
        }
        let views: Vec<DroneRoundView<'_>> = outputs
            .iter()
            .map(|(i, measured, inbox, (plan, outcome, constraints, _, qps), step_us)| DroneRoundView {
                drone: *i,
                measured: *measured,
                inbox,
                plan,
                outcome: *outcome,
                step_us: *step_us,
                constraints,
                qps,
            })
            .collect();
        let seeds = std::mem::take(&mut self.seeds);
        let links: Vec<_> = self.drones.iter().map(|d| d.link.stats()).collect();
        let mocap = self.mocap.stats(self.cfg.mpc.h_s);
        let supervisors = self.supervisor_views(t_ns);
        let view = RoundView {
            round,
            t_ns,
            drones: &views,
            shared: &shared,
            seeds: &seeds,
            links: &links,
            mocap: &mocap,
            supervisors: &supervisors,
        };
        obs.on_round(&view);
    }

    /// The flying drones' controllers, stepped in parallel against what the bus delivered.
    async fn dmpc_round(&mut self, round: u64, t_ns: u64, obs: &mut dyn FlightObserver) -> Vec<Solved> {
        let mut inputs = Vec::new();
        let near = self.neighbourhoods(t_ns);
        for i in 0..self.drones.len() {
            if self.drones[i].sup.state() != DroneState::Flying {
                continue;
            }
            let est = self.mocap.estimate(i, t_ns);
            let measured = self.drones[i].measured(t_ns, est.as_ref());
            let inbox = self.inbox(i, t_ns, &measured, near.as_ref());
            let msg = TaskMsg::Round { round, t_ns, measured, inbox: inbox.clone() };
            if self.drones[i].tx.send(msg).await.is_ok() {
                inputs.push((i, measured, inbox));
            } else {
                self.controller_lost(i, t_ns, obs, "its controller task stopped");
            }
        }
        let mut outputs = Vec::with_capacity(inputs.len());
        for (i, measured, inbox) in inputs {
            let Some(out) = self.drones[i].rx.recv().await else {
                self.controller_lost(i, t_ns, obs, "its controller task stopped");
                continue;
            };
            match out.result {
                Ok(Some(step)) => outputs.push((i, measured, out.used.unwrap_or(inbox), step, out.step_us)),
                Ok(None) => {}
                Err(e) => self.controller_lost(i, t_ns, obs, &format!("its controller failed: {e}")),
            }
        }
        outputs
    }

    /// Apply what the remote controllers' presence changes ask for: a drone whose agent
    /// went away holds; when it is back, the drone resumes its mission (or its controller is
    /// re-seeded with the plan it flies, if it never stopped).
    pub(super) fn take_controller_events(&mut self, t_ns: u64, obs: &mut dyn FlightObserver) {
        let Some(remote) = self.remote.as_mut() else { return };
        for e in remote.events() {
            match e {
                ControllerEvent::Lost(i, why) => {
                    self.event(t_ns, EventLevel::Warning, i, &format!("controller lost: {why}"), obs);
                    self.request(i, t_ns, Request::Hold, Reason::ControllerLost, obs);
                }
                ControllerEvent::Back(i) => {
                    let sup = &self.drones[i].sup;
                    let (state, reason) = (sup.state(), sup.reason());
                    if state == DroneState::Holding && reason == Reason::ControllerLost {
                        self.event(t_ns, EventLevel::Info, i, "controller back", obs);
                        self.request(i, t_ns, Request::Resume, Reason::ControllerBack, obs);
                    } else if let Some(plan) = self.drones[i].plan.clone().filter(|_| state == DroneState::Flying) {
                        self.pending_seeds.push((i, plan));
                    }
                }
            }
        }
    }

    /// A drone whose controller cannot plan any more lands.
    fn controller_lost(&mut self, i: usize, t_ns: u64, obs: &mut dyn FlightObserver, why: &str) {
        self.event(t_ns, EventLevel::Error, i, why, obs);
        self.request(i, t_ns, Request::Land, Reason::Aborted, obs);
    }
}
