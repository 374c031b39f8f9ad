//! Formation controllers (chapter 3): the velocity-sharing DMPC of Algorithm 1
//! (eq. 3.8-3.10), solved by real-time-iteration SQP ([`sqp`]) like the report's ACADO runs;
//! the decentralized MPC of section 3.4 ([`decentralized`]: EKF neighbour velocities held
//! constant, no communication); the PSO-based DMPC of Algorithm 3 ([`pso`]); the ADMM-based
//! DMPC of Algorithm 2 ([`admm`]: primal, slack and dual updates, two exchanges per step).
//!
//! Every architecture implements [`FormationController`]: one call per agent and control step,
//! given the agent's own state estimate and what it has received from its neighbours.

pub mod admm;
pub mod decentralized;
pub mod pso;
pub mod sqp;
pub mod velocity_sharing;

use skein_types::Vec3;

use crate::model::{FollowerState, LeaderState, ModelError, MpcInput};
use crate::scenario::ReferenceSample;

pub use admm::{AdmmFollower, AdmmParams, Consensus, hold_shifted};
pub use decentralized::{DecentralizedFollowerMpc, hold_constant_velocity};
pub use pso::{PsoMpc, PsoParams, PsoStats};
pub use sqp::{QpCache, QpSettings, QpStep, TrackingQp};
pub use velocity_sharing::{FollowerMpc, LeaderMpc, compensate_stale_velocity, hold_shared_velocity};

/// Errors of a controller step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// The prediction model failed.
    #[error("model: {0}")]
    Model(#[from] ModelError),
    /// Mis-sized data (named).
    #[error("dimension mismatch in {0}")]
    Dimension(&'static str),
    /// The input does not match the controller (leader input to a follower or vice versa).
    #[error("wrong input kind for this controller")]
    WrongInput,
    /// Invalid parameters (named).
    #[error("invalid parameter {0}")]
    InvalidParam(&'static str),
    /// clarabel rejected the problem data or settings.
    #[error("QP setup rejected by the solver")]
    SolverSetup,
    /// The QP is infeasible.
    #[error("QP infeasible")]
    Infeasible,
    /// Another non-solution status (iteration limit, numerical trouble).
    #[error("QP not solved: {0}")]
    Solver(String),
    /// A non-finite number (named).
    #[error("non-finite {0}")]
    NonFinite(&'static str),
}

/// What an agent's controller gets at step `k`.
#[derive(Debug, Clone, PartialEq)]
pub enum ControlInput {
    /// The leader: own state estimate and the reference at steps `k, k+1, ..., k+N`.
    Leader {
        /// `xi_L[k|k]` (eq. 3.9).
        state: LeaderState,
        /// Reference samples for `n = 0..=N` (`N + 1` entries).
        reference: Vec<ReferenceSample>,
    },
    /// A follower: own state estimate and each neighbour's velocity prediction of eq. 3.8.
    Follower {
        /// `xi_i[k|k]` (eq. 3.10), relative positions in neighbour order.
        state: FollowerState,
        /// `v_hat_ij[k+n|k]`, `n = 0..=N`, per neighbour (same order as the relative positions).
        neighbour_vel_world: Vec<Vec<Vec3>>,
    },
}

/// What a controller step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlOutput {
    /// `u*[k|k]`, to apply now.
    pub input: MpcInput,
    /// Yaw reference sent to the attitude controller alongside (rad).
    pub yaw_ref_rad: f64,
    /// Own predicted velocity `v_bar_i[k+n|k]`, `n = 0..=N`: what Algorithm 1 transmits.
    pub predicted_vel_world: Vec<Vec3>,
    /// Wall time of the solve (linearisation, QP build and solve), microseconds.
    pub solve_us: u64,
    /// Interior-point iterations summed over the SQP iterations.
    pub qp_iterations: u32,
    /// Norm of the last SQP input step `||du||` (rad, N mixed): a convergence indicator.
    pub step_norm: f64,
}

/// A per-agent formation controller.
pub trait FormationController {
    /// One control step at step `k`.
    fn step(&mut self, k: u64, input: &ControlInput) -> Result<ControlOutput, ControlError>;
}

/// Weights and bounds of eq. 3.6/3.7 (all diagonal, per axis). The report states none; ours are
/// documented in [`DmpcParams::default`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DmpcParams {
    /// Horizon `N` (Table 4.1: 15).
    pub horizon: usize,
    /// Step (s) (Table 4.1: 0.05).
    pub dt_s: f64,
    /// Leader `Q_x` (position error).
    pub q_pos_leader: f64,
    /// Leader `Q_v` on `v - v_ref` (eq. 3.6 writes `||v||`; see [`DmpcParams::default`]).
    pub q_vel_leader: f64,
    /// Follower `Q_dx` per neighbour (relative-position error).
    pub q_rel_pos: f64,
    /// Follower `Q_v` per neighbour (velocity difference).
    pub q_rel_vel: f64,
    /// Terminal weights are the stage weights times this factor (`Q_{x_N} = factor Q_x`, ...).
    pub terminal_factor: f64,
    /// `Q_u` on `[roll_ref, pitch_ref, F - m g]` (1/rad^2, 1/rad^2, 1/N^2).
    pub r_input: [f64; 3],
    /// `Q_Delta_u` on the change from the previous plan.
    pub r_rate: [f64; 3],
    /// `|roll_ref|, |pitch_ref|` bound (rad).
    pub tilt_max_rad: f64,
    /// Thrust bounds as multiples of `m g`.
    pub thrust_range_hover: [f64; 2],
    /// Yaw reference of every agent (rad): Table 4.1's relative yaws are 0.
    pub yaw_ref_rad: f64,
    /// SQP iterations per control step (1 = real-time iteration).
    pub sqp_iterations: u32,
    /// Correct stale shared velocities with the follower's own estimate of the neighbour
    /// ([`compensate_stale_velocity`]; our extension of eq. 3.8, velocity sharing and PSO).
    pub delay_compensation: bool,
    /// QP solver settings.
    pub qp: QpSettings,
}

impl Default for DmpcParams {
    /// Table 4.1's `N = 15`, `dt = 0.05` s; the rest ours (the report gives no weights):
    ///
    /// - leader `Q_x = 20`, `Q_v = 2` on `v - v_ref` (the report's `||v||` would pull the
    ///   leader to rest on a moving reference; the reference velocity is known), followers
    ///   `Q_dx = 20`, `Q_v = 0.2` per neighbour (tuned on scenario 1 with EKF feedback: the
    ///   velocity term matches the neighbours' *shared* velocities, stale under delay, and the
    ///   own optic-flow velocity is noisy; `Q_v = 2` gave e = 0.052 at zero delay, 0.52 at 15
    ///   steps, `0.2` with [`DmpcParams::delay_compensation`] 0.043 / 0.19); terminal weights 5x
    ///   the stage weights;
    /// - `Q_u = (1, 1, 0.01)` on roll/pitch refs and thrust minus hover, `Q_Delta_u = (2, 2, 0.02)`;
    /// - `|roll|, |pitch| <= 0.5` rad, `0.3 m g <= F <= 1.7 m g` (thrust-to-weight 2 of
    ///   [`crate::RigidBodyParams::report`], keeping 15 % of `m g` for the attitude loop).
    fn default() -> Self {
        Self {
            horizon: 15,
            dt_s: crate::scenario::REPORT_DT_S,
            q_pos_leader: 20.0,
            q_vel_leader: 2.0,
            q_rel_pos: 20.0,
            q_rel_vel: 0.2,
            terminal_factor: 5.0,
            r_input: [1.0, 1.0, 0.01],
            r_rate: [2.0, 2.0, 0.02],
            tilt_max_rad: 0.5,
            thrust_range_hover: [0.3, 1.7],
            yaw_ref_rad: 0.0,
            sqp_iterations: 1,
            delay_compensation: true,
            qp: QpSettings::default(),
        }
    }
}

/// Longest prediction horizon (steps).
pub const MAX_HORIZON: usize = 200;

impl DmpcParams {
    /// Validate.
    pub fn validate(&self) -> Result<(), ControlError> {
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if !(1..=MAX_HORIZON).contains(&self.horizon) {
            return Err(ControlError::InvalidParam("horizon (1 to 200 steps)"));
        }
        if !(self.dt_s.is_finite() && self.dt_s > 0.0) {
            return Err(ControlError::InvalidParam("dt_s"));
        }
        let weights = [self.q_pos_leader, self.q_vel_leader, self.q_rel_pos, self.q_rel_vel, self.terminal_factor];
        if !weights.iter().chain(&self.r_input).chain(&self.r_rate).all(|&w| nonneg(w)) {
            return Err(ControlError::InvalidParam("weights"));
        }
        if !(self.r_input.iter().zip(&self.r_rate).all(|(a, b)| a + b > 0.0)) {
            return Err(ControlError::InvalidParam("r_input + r_rate must be positive"));
        }
        let [lo, hi] = self.thrust_range_hover;
        if !(nonneg(self.tilt_max_rad) && nonneg(lo) && hi.is_finite() && lo < hi) {
            return Err(ControlError::InvalidParam("input bounds"));
        }
        if !(1..=100).contains(&self.sqp_iterations) || !self.yaw_ref_rad.is_finite() {
            return Err(ControlError::InvalidParam("sqp_iterations (1 to 100)/yaw_ref_rad"));
        }
        Ok(())
    }
}
