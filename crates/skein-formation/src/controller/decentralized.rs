//! Decentralized MPC (section 3.4, after Erunsal et al.): no communication at all. A follower
//! takes its neighbours' *current* velocities from its own EKF (the follower EKF state holds
//! `v_j`, see [`crate::ekf::EkfLayout::neighbour_vel`]) and assumes them constant over the
//! horizon, `v_hat_ij[k+n|k] = v_j[k|k]` for all `n in 0..=N`. Everything else is the
//! velocity-sharing follower problem of eq. 3.10, solved by the same RTI-SQP: this controller
//! wraps a [`FollowerMpc`] and only replaces the neighbour-velocity parameters.
//!
//! The leader listens to nobody in either architecture (eq. 3.9), so the decentralized leader is
//! the plain [`super::LeaderMpc`].

use skein_types::Vec3;

use super::{ControlError, ControlInput, ControlOutput, DmpcParams, FollowerMpc, FormationController};
use crate::model::{MpcInput, PredictionModel};

/// `v_hat_ij[k+n|k] = v_j[k|k]`, `n = 0..=horizon`, for every neighbour: the constant-velocity
/// assumption of section 3.4.
pub fn hold_constant_velocity(current_vel_world: &[Vec3], horizon: usize) -> Vec<Vec<Vec3>> {
    current_vel_world.iter().map(|v| vec![*v; horizon + 1]).collect()
}

/// A decentralized follower: [`FollowerMpc`] fed with constant neighbour velocities.
///
/// Its [`ControlInput::Follower`] carries in `neighbour_vel_world[j]` the agent's *own estimate*
/// of neighbour `j`'s current velocity as the first entry (e.g. `vec![ekf.neighbour_vel_world(j)]`);
/// any further entries are ignored, so nothing received can leak in. The output's
/// `predicted_vel_world` is still filled (it is the own prediction) but is not meant to be sent.
#[derive(Debug, Clone, PartialEq)]
pub struct DecentralizedFollowerMpc {
    inner: FollowerMpc,
    horizon: usize,
}

impl DecentralizedFollowerMpc {
    /// A decentralized follower for the desired relative positions `dx_ref,ij = x_j - x_i`
    /// (eq. 3.7), in the order of its state's relative positions.
    pub fn new(params: DmpcParams, model: PredictionModel, desired_rel_world: Vec<Vec3>) -> Result<Self, ControlError> {
        let horizon = params.horizon;
        Ok(Self { inner: FollowerMpc::new(params, model, desired_rel_world)?, horizon })
    }

    /// The current input plan `u[k+n|k]`.
    pub fn plan(&self) -> Vec<MpcInput> {
        self.inner.plan()
    }

    /// The velocity-sharing input with every neighbour's first velocity held over the horizon.
    fn constant_input(&self, input: &ControlInput) -> Result<ControlInput, ControlError> {
        let ControlInput::Follower { state, neighbour_vel_world } = input else { return Err(ControlError::WrongInput) };
        let current = neighbour_vel_world
            .iter()
            .map(|v| v.first().copied().ok_or(ControlError::Dimension("decentralized neighbour velocity")))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ControlInput::Follower {
            state: state.clone(),
            neighbour_vel_world: hold_constant_velocity(&current, self.horizon),
        })
    }

    /// One SQP iteration at the current plan, without shifting (for convergence studies).
    pub fn iterate(&mut self, input: &ControlInput) -> Result<ControlOutput, ControlError> {
        let held = self.constant_input(input)?;
        self.inner.iterate(&held)
    }
}

impl FormationController for DecentralizedFollowerMpc {
    fn step(&mut self, k: u64, input: &ControlInput) -> Result<ControlOutput, ControlError> {
        let held = self.constant_input(input)?;
        self.inner.step(k, &held)
    }
}
