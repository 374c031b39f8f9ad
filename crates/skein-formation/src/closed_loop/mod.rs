//! Closed-loop simulation of chapter 3's architectures: one leader and `M` followers, each a
//! 6-DoF [`RigidBody`] under its own MPC, every message travelling over an eq. 4.6 channel.
//! Pure and deterministic: the only randomness is seeded (channels, sensors, PSO swarms).
//!
//! - **State feedback** ([`Feedback`]): either perfect state (the leader gets its true
//!   `[x, v, t]`, a follower its true `[v, t]` and the true `x_j - x_i` of its neighbours), or
//!   one EKF per agent fed by a seeded sensor simulator with Table 4.1 noise: predicted with the
//!   commanded thrust and the gyro (mean body rate over the step), updated with optic flow, IMU
//!   attitude, the absolute fix (leader) and relative localisation of every neighbour
//!   (followers), started at the true state.
//! - **Architecture** ([`Architecture`]) and its messages (module `teams`):
//!   - velocity sharing (Algorithm 1) and PSO (Algorithm 3): at step `k` every agent solves,
//!     then sends `v_bar_i[k+n|k]` to each follower that has it as a neighbour (the leader
//!     listens to nobody, eq. 3.9); a follower solving at `k` uses what arrived by `k - 1`, so
//!     with `tau = 0` it uses the predictions of step `k - 1` exactly as eq. 3.8, and a delay
//!     makes them older ([`crate::controller::hold_shared_velocity`] indexes them by age,
//!     [`crate::controller::compensate_stale_velocity`] corrects old ones);
//!   - decentralized (section 3.4): no messages, each follower holds its own estimate of the
//!     neighbours' current velocities;
//!   - ADMM (Algorithm 2): primal step, velocity exchange (used in the same step), slack and
//!     dual step, consensus exchange (used from the next step), each message on its own channel.
//! - **Metrics.** Eq. 4.1-4.5 recorded after every plant step, positions at `t = (k + 1) dt`.

use skein_types::Vec3;

mod estimator;
mod teams;

use estimator::Estimator;
pub use teams::{FollowerObservation, Observation};

use crate::channel::{ChannelError, ChannelParams, ChannelStats};
use crate::controller::{AdmmParams, ControlError, ControlOutput, DmpcParams, PsoParams};
use crate::ekf::{EkfError, EkfParams};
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
    /// held constant; the leader is the same [`crate::LeaderMpc`].
    Decentralized,
    /// PSO-based DMPC (Algorithm 3) with these swarm settings.
    Pso(PsoParams),
    /// ADMM-based DMPC (Algorithm 2): one ADMM iteration per step, two exchanges.
    Admm(AdmmParams),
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
    /// Run seed (per-link seeds by [`crate::link_seed`]).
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
    /// Per agent, the mean normalised estimation error squared of its EKF's own velocity
    /// against the plant's true velocity, after every step (chi-square with 3 degrees of
    /// freedom when the filter is consistent: mean 3; below 3 it is conservative, above it
    /// overconfident). Empty with perfect state.
    pub ekf_velocity_nees: Vec<f64>,
}

/// The agents of one architecture and the eq. 4.6 channels between them, stepped from outside
/// the closed loop: the station's formation flights through real links, where the states come
/// from motion capture and the plant is a real (or SITL) drone.
pub struct FormationTeam {
    team: Box<dyn teams::Team>,
    horizon: usize,
}

impl FormationTeam {
    /// The team of `cfg` (its architecture, parameters, channel and seed; the scenario's
    /// formation and step), as [`run`] builds it.
    pub fn new(cfg: &ClosedLoopConfig) -> Result<Self, ClosedLoopError> {
        let scenario = Scenario::from_spec(&cfg.scenario)?;
        let mut params = cfg.params.clone();
        params.dt_s = scenario.dt_s;
        let model = PredictionModel::new(cfg.model)?;
        let heading0_rad = scenario.reference_at_step(0).heading_rad;
        let team = teams::build(cfg, &params, model, &scenario.formation, heading0_rad)?;
        Ok(Self { team, horizon: params.horizon })
    }

    /// Every agent's control step at `k` (index 0 = leader), messages sent and received.
    pub fn control(&mut self, k: u64, obs: &Observation) -> Result<Vec<ControlOutput>, ClosedLoopError> {
        self.team.control(k, obs)
    }

    /// Messages over all links so far, summed.
    pub fn messages(&self) -> ChannelStats {
        self.team.messages()
    }

    /// The MPC horizon `N` (an observation holds `N + 1` reference samples).
    pub fn horizon(&self) -> usize {
        self.horizon
    }
}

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
    let mut team = teams::build(cfg, &params, model, f, r0.heading_rad)?;
    let steps = match cfg.duration_s {
        Some(d) => ((d / scenario.dt_s).ceil().max(0.0) as usize).min(scenario.steps()),
        None => scenario.steps(),
    };
    let mut metrics = FormationMetrics::new(f.clone());
    let (mut solve_us, mut leader_err) = (Vec::with_capacity(steps * agents), Vec::with_capacity(steps));
    let mut trace = Vec::with_capacity(if cfg.record { steps } else { 0 });
    let mut nees_sum = vec![0.0; if estimators.is_some() { agents } else { 0 }];
    for k in 0..steps {
        let obs = observe(&scenario, &states, estimators.as_deref(), k, n)?;
        let outputs = team.control(k as u64, &obs)?;
        solve_us.extend(outputs.iter().map(|o| o.solve_us));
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
                nees_sum[i] += e.velocity_nees(states[i].vel_world);
                if i > 0 {
                    let slots = scenario.formation.neighbours(i).len();
                    e.fuse_shared_velocities(slots, |slot| team.shared_velocity(i, slot, k as u64 + 1))?;
                }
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
    Ok(ClosedLoopResult {
        overall_error: metrics.overall(),
        metrics,
        solve_us,
        leader_tracking_error_m: leader_err,
        steps,
        trace,
        messages: team.messages(),
        ekf_velocity_nees: nees_sum.iter().map(|s| s / steps.max(1) as f64).collect(),
    })
}

/// What every agent knows at step `k`: from the truth, or from its EKF.
fn observe(
    sc: &Scenario,
    truth: &[RigidBodyState],
    estimators: Option<&[Estimator]>,
    k: usize,
    horizon: usize,
) -> Result<Observation, ClosedLoopError> {
    let f = &sc.formation;
    let leader = match estimators {
        None => {
            let s = &truth[0];
            LeaderState { pos_world: s.pos_world, vel_world: s.vel_world, att_rad: s.att_rad }
        }
        Some(es) => es[0].ekf.leader_mpc_state().ok_or(EkfError::NoAbsolutePosition)?,
    };
    let reference = (0..=horizon).map(|m| sc.reference_at_step(k + m)).collect();
    let mut followers = Vec::with_capacity(f.followers());
    for i in 1..f.agents() {
        let (s, nbs) = (&truth[i], f.neighbours(i));
        let obs = match estimators {
            None => FollowerObservation {
                state: FollowerState {
                    vel_world: s.vel_world,
                    att_rad: s.att_rad,
                    rel_pos_world: nbs.iter().map(|&j| truth[j].pos_world - s.pos_world).collect(),
                },
                neighbour_vel_world: nbs.iter().map(|&j| truth[j].vel_world).collect(),
            },
            Some(es) => FollowerObservation {
                state: es[i].ekf.follower_mpc_state(),
                neighbour_vel_world: (0..nbs.len())
                    .map(|slot| es[i].ekf.neighbour_vel_world(slot))
                    .collect::<Option<Vec<_>>>()
                    .ok_or(ClosedLoopError::Control(i, ControlError::Dimension("EKF neighbours")))?,
            },
        };
        followers.push(obs);
    }
    Ok(Observation { leader, reference, followers })
}
