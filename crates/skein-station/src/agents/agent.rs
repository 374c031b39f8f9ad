//! `skein agent`: one drone's controller as its own process, planning over Zenoh.

use std::{
    collections::VecDeque,
    sync::Arc,
    time::{Duration, Instant},
};

use skein_mpc::{Controller, Neighbour, Plan, StepError, StepInput};
use skein_types::{DroneId, State, Vec3};
use tokio::sync::mpsc;
use zenoh::sample::SampleKind;

use super::{
    key, key_chunk,
    wire::{PlanKey, SharedPlan, Source, StepReport, ToAgent, decode, encode},
    zenoh_config,
};
use crate::{
    bus::{due_round, lost},
    config::{BusConfig, FlightConfig},
};

/// Plans an agent keeps per neighbour, waiting for their (injected) delay.
const HELD_PER_DRONE: usize = 64;

/// How long a lockstep agent waits at least for the plans the station named.
const LOCKSTEP_WAIT: Duration = Duration::from_secs(10);

/// Errors of an agent.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The config has no drone of that name.
    #[error("no drone `{0}` in the config (its drones: {1})")]
    UnknownDrone(String, String),
    /// The controller could not be built.
    #[error("controller")]
    Controller(#[from] StepError),
    /// Zenoh failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// The async runtime could not start.
    #[error("async runtime")]
    Runtime(#[from] std::io::Error),
}

fn zerr(e: impl std::fmt::Display) -> AgentError {
    AgentError::Zenoh(e.to_string())
}

/// What an agent did, when its station went away.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AgentSummary {
    /// Rounds planned.
    pub rounds: u64,
    /// Lockstep rounds skipped because a neighbour's plan never came.
    pub incomplete: u64,
    /// Messages that did not decode.
    pub bad: u64,
}

/// Run drone `drone`'s controller of `cfg`, connected to the station at `endpoint`, until
/// the station goes away. `seed` seeds the bus's injected losses and delays (`[bus]`).
pub fn run_agent(cfg: &FlightConfig, drone: &str, endpoint: &str, seed: u64) -> Result<AgentSummary, AgentError> {
    let Some(i) = cfg.drones.iter().position(|d| d.name == drone) else {
        let names = cfg.drones.iter().map(|d| d.name.as_str()).collect::<Vec<_>>().join(", ");
        return Err(AgentError::UnknownDrone(drone.to_string(), names));
    };
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    rt.block_on(agent(cfg, i, endpoint, seed))
}

async fn agent(cfg: &FlightConfig, i: usize, endpoint: &str, seed: u64) -> Result<AgentSummary, AgentError> {
    let robust = cfg.bus.network_robust_params(&cfg.mpc.robust);
    let mut ctrl = Controller::new(DroneId(i as u32), cfg.mpc.clone(), cfg.drones[i].goal_world, robust)?;
    let session = zenoh::open(zenoh_config(false, endpoint).map_err(AgentError::Zenoh)?).await.map_err(zerr)?;
    let (swarm, me) = (key_chunk(&cfg.name), &cfg.drones[i].name);
    let (plan_tx, mut plan_rx) = mpsc::unbounded_channel::<Result<SharedPlan, ()>>();
    let mut subs = Vec::new();
    for what in ["plan", "obstacle"] {
        let tx = plan_tx.clone();
        let sub = session
            .declare_subscriber(format!("skein/{swarm}/*/{what}"))
            .callback(move |s| {
                let _ = tx.send(decode::<SharedPlan>(&s.payload().to_bytes()).map_err(|_| ()));
            })
            .await
            .map_err(zerr)?;
        subs.push(sub);
    }
    let (in_tx, mut in_rx) = mpsc::unbounded_channel::<Result<ToAgent, ()>>();
    let input = session
        .declare_subscriber(key(&cfg.name, me, "input"))
        .callback(move |s| {
            let _ = in_tx.send(decode::<ToAgent>(&s.payload().to_bytes()).map_err(|_| ()));
        })
        .await
        .map_err(zerr)?;
    let (st_tx, mut station_rx) = mpsc::unbounded_channel::<bool>();
    let station = session
        .liveliness()
        .declare_subscriber(key(&cfg.name, "station", "alive"))
        .history(true)
        .callback(move |s| {
            let _ = st_tx.send(s.kind() == SampleKind::Put);
        })
        .await
        .map_err(zerr)?;
    let to_neighbours = session
        .declare_publisher(key(&cfg.name, me, "plan"))
        .congestion_control(super::plan_congestion(cfg.bus.lockstep))
        .await
        .map_err(zerr)?;
    let to_station = session
        .declare_publisher(key(&cfg.name, me, "step"))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .await
        .map_err(zerr)?;
    // Declared last: once the station sees it, everything above is in place.
    let token = session.liveliness().declare_token(key(&cfg.name, me, "alive")).await.map_err(zerr)?;
    let mut inbox = Inbox::new(cfg.drones.len(), i, cfg.bus, seed);
    // In lockstep a plan the station named is on its way: waiting longer than the station
    // does costs nothing (a late answer only counts as the agent's return).
    let wait = Duration::from_millis(u64::from(cfg.bus.reply_timeout_ms)).max(LOCKSTEP_WAIT);
    let mut summary = AgentSummary::default();
    loop {
        tokio::select! {
            p = plan_rx.recv() => match p {
                Some(Ok(p)) => inbox.insert(p),
                Some(Err(())) => summary.bad += 1,
                None => break,
            },
            up = station_rx.recv() => if up != Some(true) { break },
            m = in_rx.recv() => match m {
                None => break,
                Some(Err(())) => summary.bad += 1,
                Some(Ok(ToAgent::Seed { plan })) => ctrl.seed(plan.as_ref().clone()),
                Some(Ok(ToAgent::Goal { goal_world })) => ctrl.set_goal(Vec3::from(goal_world)),
                Some(Ok(ToAgent::Round { round, t_ns, pos_world, vel_world, inbox: keys })) => {
                    let plans = match keys {
                        Some(keys) => inbox.wait_for(&keys, &mut plan_rx, wait).await,
                        None => Some(inbox.newest(round)),
                    };
                    let Some(plans) = plans else {
                        summary.incomplete += 1;
                        tracing::warn!("round {round}: a neighbour's plan never came; no plan this round");
                        continue;
                    };
                    let measured = State { pos_world: pos_world.into(), vel_world: vel_world.into() };
                    let lockstep = cfg.bus.lockstep;
                    let Some(mut msg) = step(&mut ctrl, i, round, t_ns, measured, &plans, lockstep) else { continue };
                    // The plan to the neighbours first (they plan the next round with it), then
                    // the plan with its step to the station (which then starts that round).
                    let report = msg.step.take();
                    let plan = encode(&msg);
                    msg.step = report.map(|r| StepReport { shared_bytes: plan.len() as u64, ..r });
                    for (p, bytes) in [(&to_neighbours, plan), (&to_station, encode(&msg))] {
                        if let Err(e) = p.put(bytes).await {
                            tracing::warn!("zenoh: sharing the plan failed: {e}");
                        }
                    }
                    summary.rounds += 1;
                }
            },
        }
    }
    drop((token, subs, input, station, to_neighbours, to_station));
    let _ = session.close().await;
    Ok(summary)
}

/// One controller step against `plans`, as the message to share (in lockstep without the
/// plans it used: the station named them).
fn step(
    ctrl: &mut Controller,
    i: usize,
    round: u64,
    t_ns: u64,
    measured: State,
    plans: &[(PlanKey, Arc<Plan>)],
    lockstep: bool,
) -> Option<SharedPlan> {
    let neighbours: Vec<Neighbour<'_>> =
        plans.iter().map(|(k, p)| Neighbour { id: DroneId(k.drone), plan: p.as_ref() }).collect();
    let started = Instant::now();
    let out = match ctrl.step(round, &StepInput { t_ns, measured, neighbours: &neighbours }) {
        Ok(out) => out,
        Err(e) => {
            // No plan: the station holds the drone when the round times out.
            tracing::error!("round {round}: the controller failed: {e}");
            return None;
        }
    };
    let step_us = started.elapsed().as_secs_f64() * 1e6;
    let constraints =
        out.constraints.iter().map(|c| (c.neighbour.0, c.predicted_min_m, c.slack_m, c.far_slack_m)).collect();
    let used = if lockstep { Vec::new() } else { plans.iter().map(|(k, _)| *k).collect() };
    let step =
        StepReport { outcome: out.outcome, max_slack_m: out.max_slack_m, step_us, constraints, used, shared_bytes: 0 };
    Some(SharedPlan { drone: i as u32, round, source: Source::Agent, plan: Arc::new(out.plan), step: Some(step) })
}

/// A plan that reached an agent: the round it is stamped with, who shared it, its key.
type Held = (u64, Source, PlanKey, Arc<Plan>);

/// The plans that reached an agent, per neighbour, oldest first.
pub(super) struct Inbox {
    me: usize,
    bus: BusConfig,
    seed: u64,
    held: Vec<VecDeque<Held>>,
}

impl Inbox {
    pub(super) fn new(n: usize, me: usize, bus: BusConfig, seed: u64) -> Self {
        Self { me, bus, seed, held: vec![VecDeque::new(); n] }
    }

    pub(super) fn insert(&mut self, p: SharedPlan) {
        let j = p.drone as usize;
        let Some(held) = self.held.get_mut(j).filter(|_| j != self.me) else { return };
        held.push_back((p.round, p.source, PlanKey::of(p.drone, &p.plan), p.plan));
        if held.len() > HELD_PER_DRONE {
            held.pop_front();
        }
    }

    /// Lockstep: exactly the plans of `keys`, waiting for the ones still on their way.
    async fn wait_for(
        &mut self,
        keys: &[PlanKey],
        rx: &mut mpsc::UnboundedReceiver<Result<SharedPlan, ()>>,
        wait: Duration,
    ) -> Option<Vec<(PlanKey, Arc<Plan>)>> {
        let deadline = tokio::time::Instant::now() + wait;
        loop {
            let found: Vec<_> = keys.iter().filter_map(|k| self.find(k).map(|p| (*k, p))).collect();
            if found.len() == keys.len() {
                return Some(found);
            }
            match tokio::time::timeout_at(deadline, rx.recv()).await {
                Ok(Some(Ok(p))) => self.insert(p),
                Ok(Some(Err(()))) => {}
                Ok(None) | Err(_) => return None,
            }
        }
    }

    fn find(&self, k: &PlanKey) -> Option<Arc<Plan>> {
        let held = self.held.get(k.drone as usize)?;
        held.iter().rev().find(|(_, _, key, _)| key == k).map(|(.., p)| p.clone())
    }

    /// The newest plan of each neighbour that may be used in `round`: the `[bus]` losses and
    /// delays applied on top of the network's (seeds always arrive). Older ones are dropped.
    pub(super) fn newest(&mut self, round: u64) -> Vec<(PlanKey, Arc<Plan>)> {
        let (bus, seed, me) = (self.bus, self.seed, self.me);
        let usable = |r: u64, s: Source, j: usize| {
            s == Source::Seed || (!lost(&bus, seed, r, j, me) && due_round(&bus, seed, r, j, me) <= round)
        };
        let mut out = Vec::new();
        for (j, held) in self.held.iter_mut().enumerate() {
            let best = held.iter().filter(|(r, s, ..)| usable(*r, *s, j)).map(|(r, s, ..)| (*r, *s)).max();
            let Some(best) = best else { continue };
            held.retain(|(r, s, ..)| (*r, *s) >= best);
            if let Some((.., k, p)) = held.iter().find(|(r, s, ..)| (*r, *s) == best) {
                out.push((*k, p.clone()));
            }
        }
        out
    }
}
