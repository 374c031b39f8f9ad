//! The station's side: a Zenoh router, one remote controller task per drone (the same
//! channels as an in-process controller), the plans it shares, and who is there.

use std::{
    collections::VecDeque,
    sync::{Arc, Mutex, PoisonError},
    time::{Duration, Instant},
};

use skein_mpc::Plan;
use skein_types::{DroneId, Vec3};
use tokio::sync::mpsc;
use zenoh::{Session, liveliness::LivelinessToken, pubsub::Subscriber, qos::CongestionControl, sample::SampleKind};

use super::{
    key, key_chunk,
    wire::{PlanKey, SharedPlan, Source, ToAgent, decode, encode},
    zenoh_config,
};
use crate::{
    bus::WireStats,
    config::FlightConfig,
    swarm::{ControllerEvent, RemoteControllers, RoundOutput, SharedBy, TaskChannels, TaskMsg},
};

/// Plans of each drone the station keeps, to tell what an agent planned against.
const CACHE_PER_DRONE: usize = 32;

/// Errors of the station's Zenoh side.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    /// Zenoh failed (config, listening, declaring).
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// Some agents did not show up.
    #[error("no agent for {0:?} within {1} s")]
    Missing(Vec<String>, f64),
    /// An agent process could not be started, or stopped before the flight.
    #[error("agent of {0}: {1}")]
    Agent(String, String),
}

fn zerr(e: impl std::fmt::Display) -> HostError {
    HostError::Zenoh(e.to_string())
}

/// State shared by the station's tasks and Zenoh's callbacks.
#[derive(Default)]
struct Shared {
    /// Per drone: agent present (liveliness), agent stalled (missed a round since).
    present: Vec<(bool, bool)>,
    /// Per drone: how many times its agent (re)appeared.
    generation: Vec<u64>,
    cache: Vec<VecDeque<(PlanKey, Arc<Plan>)>>,
    stats: WireStats,
}

type Locked = Arc<Mutex<Shared>>;

fn lock(s: &Locked) -> std::sync::MutexGuard<'_, Shared> {
    s.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Shared {
    fn remember(&mut self, drone: usize, plan: &Arc<Plan>) {
        if let Some(c) = self.cache.get_mut(drone) {
            c.push_back((PlanKey::of(drone as u32, plan), plan.clone()));
            if c.len() > CACHE_PER_DRONE {
                c.pop_front();
            }
        }
    }

    fn find(&self, k: &PlanKey) -> Option<Arc<Plan>> {
        self.cache.get(k.drone as usize)?.iter().rev().find(|(key, _)| key == k).map(|(_, p)| p.clone())
    }

    fn up(&self, i: usize) -> bool {
        self.present.get(i).is_some_and(|&(alive, stalled)| alive && !stalled)
    }
}

/// The station's Zenoh router and its agents.
pub struct AgentHost {
    session: Session,
    cfg: FlightConfig,
    endpoint: String,
    timeout: Duration,
    shared: Locked,
    events: (mpsc::UnboundedSender<ControllerEvent>, Option<mpsc::UnboundedReceiver<ControllerEvent>>),
    replies: Vec<Option<mpsc::UnboundedReceiver<SharedPlan>>>,
    obstacles: mpsc::UnboundedSender<SharedPlan>,
    _subscribers: Vec<Subscriber<()>>,
    _token: LivelinessToken,
}

impl AgentHost {
    /// Listen on `endpoint` (`tcp/127.0.0.1:7447`) for the agents of `cfg`'s drones; wait for
    /// a round's plan `[bus] reply_timeout_ms`, at least `min_reply_timeout`.
    pub async fn open(cfg: &FlightConfig, endpoint: &str, min_reply_timeout: Duration) -> Result<Self, HostError> {
        let session = zenoh::open(zenoh_config(true, endpoint).map_err(HostError::Zenoh)?).await.map_err(zerr)?;
        let n = cfg.drones.len();
        let shared: Locked = Arc::new(Mutex::new(Shared {
            present: vec![(false, false); n],
            generation: vec![0; n],
            cache: vec![VecDeque::new(); n],
            stats: WireStats::default(),
        }));
        let (events_tx, events_rx) = mpsc::unbounded_channel();
        let events = (events_tx, Some(events_rx));
        let mut replies = Vec::with_capacity(n);
        let mut reply_tx = Vec::with_capacity(n);
        for _ in 0..n {
            let (tx, rx) = mpsc::unbounded_channel();
            reply_tx.push(tx);
            replies.push(Some(rx));
        }
        let names: Vec<String> = cfg.drones.iter().map(|d| key_chunk(&d.name)).collect();
        let swarm = key_chunk(&cfg.name);
        let plans = {
            let (shared, events) = (shared.clone(), events.0.clone());
            session
                .declare_subscriber(format!("skein/{swarm}/*/step"))
                .callback(move |s| on_plan(&shared, &events, &reply_tx, &s.payload().to_bytes()))
                .await
                .map_err(zerr)?
        };
        let alive = {
            let (shared, events, names) = (shared.clone(), events.0.clone(), names.clone());
            session
                .liveliness()
                .declare_subscriber(format!("skein/{swarm}/*/alive"))
                .history(true)
                .callback(move |s| {
                    let drone = s.key_expr().as_str().split('/').nth(2).and_then(|d| names.iter().position(|n| n == d));
                    if let Some(i) = drone {
                        on_presence(&shared, &events, i, s.kind() == SampleKind::Put);
                    }
                })
                .await
                .map_err(zerr)?
        };
        let token = session.liveliness().declare_token(key(&cfg.name, "station", "alive")).await.map_err(zerr)?;
        let obstacles = spawn_obstacle_publisher(session.clone(), cfg, shared.clone());
        Ok(Self {
            session,
            cfg: cfg.clone(),
            endpoint: endpoint.to_string(),
            timeout: Duration::from_millis(u64::from(cfg.bus.reply_timeout_ms)).max(min_reply_timeout),
            shared,
            events,
            replies,
            obstacles,
            _subscribers: vec![plans, alive],
            _token: token,
        })
    }

    /// The endpoint agents connect to.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// The drones whose agents are not there (or not answering).
    pub fn missing(&self) -> Vec<String> {
        let s = lock(&self.shared);
        let names = self.cfg.drones.iter().map(|d| d.name.clone());
        names.enumerate().filter(|(i, _)| !s.up(*i)).map(|(_, n)| n).collect()
    }

    /// What went over Zenoh so far.
    pub fn stats(&self) -> WireStats {
        lock(&self.shared).stats.clone()
    }

    /// One remote controller task per drone (call once), and the handle the flight loop
    /// shares plans through and hears presence changes from.
    pub(crate) async fn controllers(&mut self) -> Result<(Vec<TaskChannels>, Box<dyn RemoteControllers>), HostError> {
        let mut tasks = Vec::with_capacity(self.cfg.drones.len());
        for i in 0..self.cfg.drones.len() {
            let replies = self.replies[i].take().ok_or_else(|| HostError::Zenoh("controllers made twice".into()))?;
            let input = self
                .session
                .declare_publisher(key(&self.cfg.name, &self.cfg.drones[i].name, "input"))
                .congestion_control(CongestionControl::Block)
                .await
                .map_err(zerr)?;
            let remote = Remote {
                i,
                input,
                replies,
                shared: self.shared.clone(),
                events: self.events.0.clone(),
                lockstep: self.cfg.bus.lockstep,
                timeout: self.timeout,
            };
            tasks.push(remote.spawn());
        }
        let events = self.events.1.take();
        let handle = Handle { obstacles: self.obstacles.clone(), shared: self.shared.clone(), events };
        Ok((tasks, Box::new(handle)))
    }
}

/// An agent's plan and step arrived: remember it, count it, hand it to its drone's task.
fn on_plan(
    shared: &Locked,
    events: &mpsc::UnboundedSender<ControllerEvent>,
    replies: &[mpsc::UnboundedSender<SharedPlan>],
    bytes: &[u8],
) {
    let mut s = lock(shared);
    let Ok(p) = decode::<SharedPlan>(bytes) else {
        s.stats.bad += 1;
        return;
    };
    let i = p.drone as usize;
    if i >= replies.len() || p.source != Source::Agent || p.step.is_none() || p.plan.setpoint(p.plan.t0_ns).is_err() {
        s.stats.bad += 1;
        return;
    }
    s.stats.plans.0 += 1;
    s.stats.plans.1 += p.step.as_ref().map_or(0, |r| r.shared_bytes);
    s.stats.steps.0 += 1;
    s.stats.steps.1 += bytes.len() as u64;
    s.remember(i, &p.plan);
    if let Some(slot) = s.present.get_mut(i)
        && slot.1
    {
        // A stalled agent answers again (late): it is back.
        slot.1 = false;
        let _ = events.send(ControllerEvent::Back(i));
    }
    let _ = replies[i].send(p);
}

/// Drone `i`'s agent appeared (`up`) or went away.
fn on_presence(shared: &Locked, events: &mpsc::UnboundedSender<ControllerEvent>, i: usize, up: bool) {
    let mut s = lock(shared);
    let was = s.up(i);
    s.present[i] = (up, false);
    if up {
        s.generation[i] += 1;
    }
    // An agent's first appearance is its joining, not a return.
    let event = match (was, up) {
        (true, false) => Some(ControllerEvent::Lost(i, "its agent went away".into())),
        (false, true) if s.generation[i] > 1 => Some(ControllerEvent::Back(i)),
        _ => None,
    };
    if let Some(e) = event {
        let _ = events.send(e);
    }
}

/// Publish the station's shared plans (obstacles, seeds) on each drone's `obstacle` key.
fn spawn_obstacle_publisher(session: Session, cfg: &FlightConfig, shared: Locked) -> mpsc::UnboundedSender<SharedPlan> {
    let (tx, mut rx) = mpsc::unbounded_channel::<SharedPlan>();
    let keys: Vec<String> = cfg.drones.iter().map(|d| key(&cfg.name, &d.name, "obstacle")).collect();
    let lockstep = cfg.bus.lockstep;
    tokio::spawn(async move {
        while let Some(p) = rx.recv().await {
            let Some(k) = keys.get(p.drone as usize) else { continue };
            let bytes = encode(&p);
            {
                let mut s = lock(&shared);
                s.stats.sent.0 += 1;
                s.stats.sent.1 += bytes.len() as u64;
            }
            let put = session.put(k, bytes).congestion_control(super::plan_congestion(lockstep)).await;
            if let Err(e) = put {
                tracing::warn!("zenoh: sharing a plan failed: {e}");
            }
        }
    });
    tx
}

/// What the flight loop holds of the host.
struct Handle {
    obstacles: mpsc::UnboundedSender<SharedPlan>,
    shared: Locked,
    events: Option<mpsc::UnboundedReceiver<ControllerEvent>>,
}

impl RemoteControllers for Handle {
    fn share(&self, drone: usize, round: u64, by: SharedBy, plan: &Arc<Plan>) {
        lock(&self.shared).remember(drone, plan);
        let source = match by {
            SharedBy::Seed => Source::Seed,
            SharedBy::Obstacle => Source::Obstacle,
        };
        let msg = SharedPlan { drone: drone as u32, round, source, plan: plan.clone(), step: None };
        let _ = self.obstacles.send(msg);
    }

    fn events(&mut self) -> Vec<ControllerEvent> {
        let mut out = Vec::new();
        if let Some(rx) = self.events.as_mut() {
            while let Ok(e) = rx.try_recv() {
                out.push(e);
            }
        }
        out
    }
}

/// One drone's remote controller task.
struct Remote {
    i: usize,
    input: zenoh::pubsub::Publisher<'static>,
    replies: mpsc::UnboundedReceiver<SharedPlan>,
    shared: Locked,
    events: mpsc::UnboundedSender<ControllerEvent>,
    lockstep: bool,
    timeout: Duration,
}

impl Remote {
    fn spawn(mut self) -> TaskChannels {
        let (in_tx, mut in_rx) = mpsc::channel::<TaskMsg>(4);
        let (out_tx, out_rx) = mpsc::channel::<RoundOutput>(1);
        tokio::spawn(async move {
            let (mut goal, mut generation) = (None::<Vec3>, 0);
            while let Some(msg) = in_rx.recv().await {
                let out = match msg {
                    TaskMsg::Seed(plan) => {
                        self.send(&ToAgent::Seed { plan }).await;
                        continue;
                    }
                    TaskMsg::Goal(g) => {
                        goal = Some(g);
                        self.send(&ToAgent::Goal { goal_world: g.into() }).await;
                        continue;
                    }
                    TaskMsg::Round { round, t_ns, measured, inbox } => {
                        let now_gen = lock(&self.shared).generation[self.i];
                        if now_gen != generation {
                            // A (re)started agent starts from the config's goal: tell it ours.
                            generation = now_gen;
                            if let Some(g) = goal {
                                self.send(&ToAgent::Goal { goal_world: g.into() }).await;
                            }
                        }
                        self.round(round, t_ns, measured, &inbox).await
                    }
                };
                if out_tx.send(out).await.is_err() {
                    break;
                }
            }
        });
        (in_tx, out_rx)
    }

    async fn send(&self, m: &ToAgent) {
        let bytes = encode(m);
        {
            let mut s = lock(&self.shared);
            s.stats.sent.0 += 1;
            s.stats.sent.1 += bytes.len() as u64;
        }
        if let Err(e) = self.input.put(bytes).await {
            tracing::warn!("zenoh: sending to an agent failed: {e}");
        }
    }

    /// Ask the agent for round `round`'s plan and wait for it, at most the reply timeout.
    async fn round(
        &mut self,
        round: u64,
        t_ns: u64,
        measured: skein_types::State,
        inbox: &[(DroneId, Arc<Plan>)],
    ) -> RoundOutput {
        if !lock(&self.shared).up(self.i) {
            return RoundOutput::missed();
        }
        let keys = self.lockstep.then(|| inbox.iter().map(|(id, p)| PlanKey::of(id.0, p)).collect());
        let msg = ToAgent::Round {
            round,
            t_ns,
            pos_world: measured.pos_world.into(),
            vel_world: measured.vel_world.into(),
            inbox: keys,
        };
        let sent = Instant::now();
        self.send(&msg).await;
        lock(&self.shared).stats.rounds += 1;
        let deadline = tokio::time::Instant::from_std(sent + self.timeout);
        loop {
            match tokio::time::timeout_at(deadline, self.replies.recv()).await {
                Ok(Some(p)) if p.round == round => return self.answer(p, sent),
                Ok(Some(_late)) => continue,
                Ok(None) => return RoundOutput::missed(),
                Err(_) => {
                    let mut s = lock(&self.shared);
                    s.stats.missed += 1;
                    if s.up(self.i) {
                        s.present[self.i].1 = true;
                        let why = format!("no plan for round {round} within {} ms", self.timeout.as_millis());
                        let _ = self.events.send(ControllerEvent::Lost(self.i, why));
                    }
                    return RoundOutput::missed();
                }
            }
        }
    }

    fn answer(&self, p: SharedPlan, sent: Instant) -> RoundOutput {
        let mut s = lock(&self.shared);
        s.stats.round_trip_us.push(sent.elapsed().as_secs_f64() * 1e6);
        let Some(step) = p.step else { return RoundOutput::missed() };
        let used = (!self.lockstep)
            .then(|| step.used.iter().filter_map(|k| s.find(k).map(|plan| (DroneId(k.drone), plan))).collect());
        let result = (p.plan, step.outcome, step.active_constraints(), step.max_slack_m, Vec::new());
        RoundOutput { result: Ok(Some(result)), step_us: step.step_us, used }
    }
}
