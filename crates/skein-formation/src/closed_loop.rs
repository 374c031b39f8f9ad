//! Closed-loop simulation of Algorithm 1: one leader and `M` followers, each a 6-DoF
//! [`RigidBody`] under its own velocity-sharing MPC, the predicted velocities travelling over
//! eq. 4.6 channels. Pure and deterministic: the only randomness is the seeded channels.
//!
//! - **State feedback** ([`Feedback`]): either perfect state (the leader gets its true
//!   `[x, v, t]`, a follower its true `[v, t]` and the true `x_j - x_i` of its neighbours), or
//!   one [`Ekf`] per agent fed by a seeded [`SensorSim`] with Table 4.1 noise: predicted with the
//!   commanded thrust and the gyro (mean body rate over the step), updated with optic flow, IMU
//!   attitude, the absolute fix (leader) and relative localisation of every neighbour
//!   (followers), started at the true state with [`InitialUncertainty::default`].
//! - **Timing of messages.** At step `k` every agent solves, then sends `v_bar_i[k+n|k]` to each
//!   follower that has it as a neighbour (the leader listens to nobody, eq. 3.9). A follower
//!   solving at step `k` uses what arrived by step `k - 1`, so with `tau = 0` it uses the
//!   predictions of step `k - 1` exactly as eq. 3.8; a delay `tau` makes them `tau` steps older
//!   (eq. 4.6), [`hold_shared_velocity`] indexes them by age.
//! - **Architecture** ([`Architecture`]): velocity sharing (default, Algorithm 1), the
//!   decentralized MPC of section 3.4 (no messages: each follower holds its own estimate of the
//!   neighbours' current velocities, from its EKF or, with perfect state, the true ones), or the
//!   PSO-based DMPC of Algorithm 3 (messages as in Algorithm 1, one seeded swarm per agent).
//! - **Metrics.** Eq. 4.1-4.5 recorded after every plant step, positions at `t = (k + 1) dt`.

use skein_types::Vec3;

use crate::channel::{Channel, ChannelError, ChannelParams, ChannelStats, LatestValue, link_seed};
use crate::controller::{
    ControlError, ControlInput, DecentralizedFollowerMpc, DmpcParams, FollowerMpc, FormationController, LeaderMpc,
    PsoMpc, PsoParams, hold_shared_velocity,
};
use crate::ekf::{Ekf, EkfError, EkfLayout, EkfParams, InitialUncertainty, ProcessInput, SensorSim};
use crate::metrics::{FormationMetrics, MetricsError};
use crate::model::{
    AttitudeCommand, FollowerState, LeaderState, ModelError, PredictionModel, PredictionParams, RigidBody,
    RigidBodyState,
};
use crate::scenario::{ReferenceSample, Scenario, ScenarioError, ScenarioSpec};

/// Errors of a closed-loop run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClosedLoopError {
    /// Bad scenario.
    #[error("scenario: {0}")]
    Scenario(#[from] ScenarioError),
    /// A controller failed (agent index, error).
    #[error("controller of agent {0}: {1}")]
    Control(usize, ControlError),
    /// The plant or prediction model failed.
    #[error("model: {0}")]
    Model(#[from] ModelError),
    /// Bad channel parameters.
    #[error("channel: {0}")]
    Channel(#[from] ChannelError),
    /// Metrics bookkeeping.
    #[error("metrics: {0}")]
    Metrics(#[from] MetricsError),
    /// A state estimator failed.
    #[error("EKF: {0}")]
    Ekf(#[from] EkfError),
}

/// Where the controllers' states come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Feedback {
    /// The plant's true state.
    PerfectState,
    /// One EKF per agent on simulated sensors (sensor seeds derived from the run seed).
    Ekf(EkfParams),
}

/// Which controller every agent runs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Architecture {
    /// Velocity-sharing DMPC, RTI-SQP (Algorithm 1).
    #[default]
    VelocitySharing,
    /// Decentralized MPC (section 3.4): no communication, neighbour velocities estimated and
    /// held constant; the leader is the same [`LeaderMpc`].
    Decentralized,
    /// PSO-based DMPC (Algorithm 3) with these swarm settings.
    Pso(PsoParams),
}

/// A closed-loop experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopConfig {
    /// Scenario (formation and reference).
    pub scenario: ScenarioSpec,
    /// Controller parameters (shared by all agents).
    pub params: DmpcParams,
    /// Eq. 2.3 prediction model of every MPC (the plant is [`RigidBody::report`]).
    pub model: PredictionParams,
    /// Every inter-agent link (eq. 4.6).
    pub channel: ChannelParams,
    /// Run seed (per-link seeds by [`link_seed`]).
    pub seed: u64,
    /// Simulated time (s); `None` = the whole trajectory.
    pub duration_s: Option<f64>,
    /// State feedback.
    pub feedback: Feedback,
    /// Controller architecture.
    pub architecture: Architecture,
    /// Keep a [`TraceStep`] of every step in [`ClosedLoopResult::trace`] (for logs and plots).
    pub record: bool,
}

impl ClosedLoopConfig {
    /// Scenario 1 with default controller parameters, a perfect channel and seed 0.
    pub fn scenario_1() -> Self {
        Self {
            scenario: ScenarioSpec::scenario_1(),
            params: DmpcParams::default(),
            model: PredictionParams::default(),
            channel: ChannelParams::default(),
            seed: 0,
            duration_s: None,
            feedback: Feedback::PerfectState,
            architecture: Architecture::VelocitySharing,
            record: false,
        }
    }
}

/// One simulated step: the commands applied at step `k` and the truth at `t = (k + 1) dt`.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceStep {
    /// Step index `k`.
    pub k: usize,
    /// Leader reference at `t = (k + 1) dt`.
    pub reference: ReferenceSample,
    /// True state of every agent after the step (agent 0 = leader).
    pub states: Vec<RigidBodyState>,
    /// Attitude command every agent applied during the step.
    pub commands: Vec<AttitudeCommand>,
    /// Eq. 4.2's `e(k)` after the step.
    pub error: f64,
}

/// What a run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopResult {
    /// Eq. 4.1-4.5 over the run.
    pub metrics: FormationMetrics,
    /// Eq. 4.1's overall average relative formation error `e` (`None` for an empty run).
    pub overall_error: Option<f64>,
    /// Every solve's wall time (microseconds), all agents, in order.
    pub solve_us: Vec<u64>,
    /// Leader position error `||x_L - x_ref||` after every step (m).
    pub leader_tracking_error_m: Vec<f64>,
    /// Steps simulated.
    pub steps: usize,
    /// Every step, when [`ClosedLoopConfig::record`] is set (else empty).
    pub trace: Vec<TraceStep>,
    /// Messages over all links, summed.
    pub messages: ChannelStats,
}

/// A follower's incoming link from one neighbour: the channel and the freshest prediction.
type Link = (Channel<Vec<Vec3>>, LatestValue<Vec<Vec3>>);

enum Agent {
    Leader(Box<dyn FormationController>),
    Follower(Box<dyn FormationController>),
}

fn boxed<C: FormationController + 'static>(
    c: Result<C, ControlError>,
) -> Result<Box<dyn FormationController>, ControlError> {
    c.map(|c| Box::new(c) as Box<dyn FormationController>)
}

/// Salt separating the PSO seeds from the channel and sensor seeds.
const PSO_SEED_SALT: u64 = 0x9505_5eed_9505_5eed;

/// Run the experiment.
pub fn run(cfg: &ClosedLoopConfig) -> Result<ClosedLoopResult, ClosedLoopError> {
    let scenario = Scenario::from_spec(&cfg.scenario)?;
    let f = &scenario.formation;
    let (agents, n) = (f.agents(), cfg.params.horizon);
    let mut params = cfg.params.clone();
    params.dt_s = scenario.dt_s;
    let plant = RigidBody::report();
    let model = PredictionModel::new(cfg.model)?;
    let r0 = scenario.reference_at_step(0);
    let mut states: Vec<RigidBodyState> =
        scenario.desired_positions_world(&r0).into_iter().map(RigidBodyState::at_rest).collect();
    let mut estimators = match cfg.feedback {
        Feedback::PerfectState => None,
        Feedback::Ekf(p) => Some(
            (0..agents).map(|i| Estimator::new(p, &scenario, &states, i, cfg.seed)).collect::<Result<Vec<_>, _>>()?,
        ),
    };
    let mut ctrls = Vec::with_capacity(agents);
    for i in 0..agents {
        let (p, seed) = (params.clone(), link_seed(cfg.seed ^ PSO_SEED_SALT, i, i));
        let c = if i == 0 {
            match cfg.architecture {
                Architecture::Pso(pso) => boxed(PsoMpc::leader(p, pso, model, seed)),
                _ => boxed(LeaderMpc::new(p, model)),
            }
            .map(Agent::Leader)
        } else {
            let rel: Vec<Vec3> = f.neighbours(i).iter().map(|&j| f.desired_rel_world(i, j, r0.heading_rad)).collect();
            match cfg.architecture {
                Architecture::VelocitySharing => boxed(FollowerMpc::new(p, model, rel)),
                Architecture::Decentralized => boxed(DecentralizedFollowerMpc::new(p, model, rel)),
                Architecture::Pso(pso) => boxed(PsoMpc::follower(p, pso, model, rel, seed)),
            }
            .map(Agent::Follower)
        };
        ctrls.push(c.map_err(|e| ClosedLoopError::Control(i, e))?);
    }
    // links[i][m]: channel from the m-th neighbour of follower i to i, and its freshest message.
    let mut links: Vec<Vec<Link>> = Vec::with_capacity(agents);
    for i in 0..agents {
        let mut row = Vec::new();
        if i > 0 {
            for &j in f.neighbours(i) {
                row.push((Channel::new(cfg.channel, link_seed(cfg.seed, j, i))?, LatestValue::new()));
            }
        }
        links.push(row);
    }
    let steps = match cfg.duration_s {
        Some(d) => ((d / scenario.dt_s).ceil().max(0.0) as usize).min(scenario.steps()),
        None => scenario.steps(),
    };
    let mut metrics = FormationMetrics::new(f.clone());
    let (mut solve_us, mut leader_err) = (Vec::with_capacity(steps * agents), Vec::with_capacity(steps));
    let mut trace = Vec::with_capacity(if cfg.record { steps } else { 0 });
    for k in 0..steps {
        let k64 = k as u64;
        let mut outputs = Vec::with_capacity(agents);
        for (i, ctrl) in ctrls.iter_mut().enumerate() {
            let s = &states[i];
            let out = match ctrl {
                Agent::Leader(c) => {
                    let state = match &estimators {
                        None => LeaderState { pos_world: s.pos_world, vel_world: s.vel_world, att_rad: s.att_rad },
                        Some(es) => es[0].ekf.leader_mpc_state().ok_or(EkfError::NoAbsolutePosition)?,
                    };
                    let reference = (0..=n).map(|m| scenario.reference_at_step(k + m)).collect();
                    c.step(k64, &ControlInput::Leader { state, reference })
                }
                Agent::Follower(c) => {
                    let nbs = f.neighbours(i);
                    let rel_pos_world = nbs.iter().map(|&j| states[j].pos_world - s.pos_world).collect();
                    let neighbour_vel_world = if cfg.architecture == Architecture::Decentralized {
                        // Own estimate of each neighbour's current velocity, nothing received.
                        nbs.iter()
                            .enumerate()
                            .map(|(slot, &j)| match &estimators {
                                None => Some(vec![states[j].vel_world]),
                                Some(es) => es[i].ekf.neighbour_vel_world(slot).map(|v| vec![v]),
                            })
                            .collect::<Option<Vec<_>>>()
                            .ok_or(ClosedLoopError::Control(i, ControlError::Dimension("EKF neighbours")))?
                    } else {
                        links[i]
                            .iter()
                            .map(|(_, latest)| match latest.get() {
                                Some(d) => hold_shared_velocity(&d.msg, d.sent_step, k64, n),
                                None => hold_shared_velocity(&[], 0, k64, n),
                            })
                            .collect()
                    };
                    let state = match &estimators {
                        None => FollowerState { vel_world: s.vel_world, att_rad: s.att_rad, rel_pos_world },
                        Some(es) => es[i].ekf.follower_mpc_state(),
                    };
                    c.step(k64, &ControlInput::Follower { state, neighbour_vel_world })
                }
            };
            let out = out.map_err(|e| ClosedLoopError::Control(i, e))?;
            solve_us.push(out.solve_us);
            outputs.push(out);
        }
        let sends = cfg.architecture != Architecture::Decentralized;
        for (i, row) in links.iter_mut().enumerate().filter(|_| sends) {
            for (m, (ch, latest)) in row.iter_mut().enumerate() {
                let j = f.neighbours(i)[m];
                ch.send(k64, outputs[j].predicted_vel_world.clone());
                latest.offer_all(ch.receive(k64));
            }
        }
        let before = states.clone();
        let commands: Vec<AttitudeCommand> = outputs
            .iter()
            .map(|out| AttitudeCommand {
                roll_ref_rad: out.input.roll_ref_rad,
                pitch_ref_rad: out.input.pitch_ref_rad,
                yaw_ref_rad: out.yaw_ref_rad,
                thrust_n: out.input.thrust_n,
            })
            .collect();
        for (s, cmd) in states.iter_mut().zip(&commands) {
            *s = plant.step(s, cmd, scenario.dt_s)?.0;
        }
        if let Some(es) = estimators.as_mut() {
            for (i, e) in es.iter_mut().enumerate() {
                e.update(&scenario, &before[i], &states, i, outputs[i].input.thrust_n)?;
            }
        }
        let r = scenario.reference_at_step(k + 1);
        let pos: Vec<Vec3> = states.iter().map(|s| s.pos_world).collect();
        let error = metrics.record(&pos, r.heading_rad)?;
        leader_err.push((pos[0] - r.pos_world).norm());
        if cfg.record {
            trace.push(TraceStep { k, reference: r, states: states.clone(), commands, error });
        }
    }
    let mut messages = ChannelStats::default();
    for s in links.iter().flatten().map(|(ch, _)| ch.stats()) {
        messages.sent += s.sent;
        messages.dropped += s.dropped;
        messages.delivered += s.delivered;
    }
    Ok(ClosedLoopResult {
        overall_error: metrics.overall(),
        metrics,
        solve_us,
        leader_tracking_error_m: leader_err,
        steps,
        trace,
        messages,
    })
}

/// One agent's EKF and sensors.
struct Estimator {
    ekf: Ekf,
    sensors: SensorSim,
}

/// Salt separating the sensor seeds from the channel seeds of [`link_seed`].
const SENSOR_SEED_SALT: u64 = 0x5e45_0a5e_45e5_0a5e;

impl Estimator {
    fn new(p: EkfParams, sc: &Scenario, truth: &[RigidBodyState], i: usize, seed: u64) -> Result<Self, EkfError> {
        let nbs: Vec<RigidBodyState> =
            if i == 0 { Vec::new() } else { sc.formation.neighbours(i).iter().map(|&j| truth[j]).collect() };
        let layout = if i == 0 { EkfLayout::leader() } else { EkfLayout::follower(nbs.len()) };
        let x0 = layout.vector_from_truth(&truth[i], &nbs);
        let p0 = InitialUncertainty::default().covariance(&layout);
        Ok(Self {
            ekf: Ekf::new(layout, p, x0, p0)?,
            sensors: SensorSim::new(p.noise, link_seed(seed ^ SENSOR_SEED_SALT, i, i)),
        })
    }

    /// Time and measurement updates after a plant step of agent `i` from `before` to `truth[i]`.
    fn update(
        &mut self,
        sc: &Scenario,
        before: &RigidBodyState,
        truth: &[RigidBodyState],
        i: usize,
        thrust_n: f64,
    ) -> Result<(), EkfError> {
        let now = &truth[i];
        // The gyro reading stands for the IMU samples of the step: the mean of the end rates.
        let mean = RigidBodyState { rate_body_rad_s: (before.rate_body_rad_s + now.rate_body_rad_s) / 2.0, ..*before };
        let gyro_rad_s = self.sensors.gyro(&mean);
        self.ekf.predict(&ProcessInput { thrust_n, gyro_rad_s }, sc.dt_s)?;
        self.ekf.update_optic_flow(&self.sensors.optic_flow(now))?;
        self.ekf.update_attitude(&self.sensors.attitude(now))?;
        if i == 0 {
            self.ekf.update_absolute_position(&self.sensors.absolute_position(now))?;
        } else {
            for (slot, &j) in sc.formation.neighbours(i).iter().enumerate() {
                let z = self.sensors.relative(now, &truth[j]);
                self.ekf.update_neighbour(slot, &z)?;
            }
        }
        Ok(())
    }
}
