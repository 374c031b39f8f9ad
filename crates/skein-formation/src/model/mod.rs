//! The report's vehicle models (chapter 2, section 3.1.1).
//!
//! - [`RigidBody`]: the 6-DoF plant of eq. 2.2 below its attitude controller (Figure 2.1).
//! - [`PredictionModel`]: the MPC's model of eq. 2.3 (leader) and eq. 3.3 (followers), with
//!   its discrete step and the Jacobians of that step for a real-time-iteration SQP.

mod prediction;
mod rigid_body;

pub use prediction::{
    FollowerLinearisation, FollowerState, LEADER_DIM, LeaderLinearisation, LeaderState, MpcInput, PredictionModel,
    PredictionParams,
};
pub use rigid_body::{AttitudeCommand, AttitudeGains, G_MPS2, RigidBody, RigidBodyParams, RigidBodyState, Wrench};

/// Errors of the models.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// `|pitch|` reached 90 degrees, where the Euler-rate matrix `T` of eq. 2.2 is singular.
    #[error("gimbal lock at pitch {pitch_rad} rad")]
    GimbalLock {
        /// Pitch at which it happened (rad).
        pitch_rad: f64,
    },
    /// The integration produced a non-finite value.
    #[error("non-finite {0}")]
    NonFinite(&'static str),
    /// A parameter or argument is out of range (named).
    #[error("invalid {0}")]
    InvalidParam(&'static str),
    /// A vector or list has the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    Dimension {
        /// What was mis-sized.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
}
