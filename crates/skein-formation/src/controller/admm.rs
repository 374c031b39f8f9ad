//! ADMM-based DMPC (Algorithm 2, eq. 3.14-3.27), after Van Parys and Pipeleers.
//!
//! Slack variables copy the velocity trajectories: follower `i` keeps `z_i` (its own, eq. 3.15)
//! and `z_ij` for every follower neighbour `j`; the leader's copy `z_iL := v~_L` is fixed to what
//! the leader sent. The formation terms `G_ij` (eq. 3.19) are moved onto the slacks, so each
//! control step is one ADMM iteration, warm-started from the previous step:
//!
//! 1. **primal** (eq. 3.23, [`AdmmFollower::primal`]): the agent's own MPC with only its input
//!    cost (eq. 3.17) and the augmented-Lagrangian terms `lambda^T (v - z) + rho/2 ||v - z||^2`
//!    for its own slack and for every copy `z~_ji` a follower neighbour holds of it: a tracking
//!    problem on `v_i`, solved by one RTI-SQP step like the velocity-sharing MPC;
//! 2. **exchange**: `v_i` goes to the neighbours;
//! 3. **slack** (eq. 3.24/3.25, [`AdmmFollower::update`]): an unconstrained QP in
//!    `(z_i, z_ij)`, separable per axis, solved exactly by Cholesky of its normal equations;
//! 4. **dual** (eq. 3.26/3.27): `lambda_i += rho (v_i - z_i)`, `lambda_ij += rho (v~_j - z_ij)`;
//! 5. **exchange**: `(z_ij, lambda_ij)` go to follower `j`, for its next primal step.
//!
//! The leader is the plain [`super::LeaderMpc`] (eq. 3.16: it has no slack or dual variable).
//!
//! # Our choices where the report is loose
//!
//! - Slacks and duals cover the predicted velocities `n = 1..=N`; `v[k|k]` is a measurement
//!   nobody can change, so `z_i[0] = v_i[k|k]` and `z_ij[0] = v~_j[0]` are data.
//! - Eq. 3.19 integrates the velocities with a left Riemann sum; we use the trapezoidal rule,
//!   `dx_ij[n] = dx_ij[0] + dt sum_{t<n} ((z_ij + z_ij') - (z_i + z_i'))/2` (second-order, and the
//!   same integration the prediction model's RK4 gives for a linear velocity profile). Its weight
//!   is the follower's `Q_dx` (`q_rel_pos`, terminal `terminal_factor` times), as in eq. 3.10.
//! - Eq. 3.26 writes `v~_j[k-1]` in the cross dual update; standard ADMM (eq. 3.13) uses the
//!   velocity the slack step just saw, `v~_j[k]`, which is what we use.
//! - Messages older than one step (delay, eq. 4.6) and the warm start are shifted by their age,
//!   the last entry held, exactly like the shared velocities of eq. 3.8.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use skein_types::Vec3;

use super::velocity_sharing::{Plan, Tracking, leader_lineariser, output, sqp_iteration};
use super::{ControlError, ControlOutput, DmpcParams};
use crate::channel::Delivered;
use crate::model::{FollowerState, MpcInput, PredictionModel};

/// ADMM settings. The report gives no penalty parameter; see [`AdmmParams::default`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdmmParams {
    /// Penalty parameter `rho` of the augmented Lagrangian (eq. 3.22), (s/m)^2.
    pub rho: f64,
}

impl Default for AdmmParams {
    /// `rho = 2`: best of 0.2-100 on scenario 1 with EKF feedback and no delay (e = 0.061,
    /// 0.059, 0.073, 0.095 for `rho` = 1, 2, 5, 20; 0.54 at 100, where the consensus terms
    /// freeze the primal step on the previous slacks).
    fn default() -> Self {
        Self { rho: 2.0 }
    }
}

/// A slack trajectory and its dual, `n = 1..=N`: what follower `i` sends to follower `j`
/// (`z_ij`, `lambda_ij`, Algorithm 2 line 10).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Consensus {
    /// `z[k+n|k]`, `n = 1..=N` (m/s).
    pub z: Vec<Vec3>,
    /// `lambda[k+n|k]`, `n = 1..=N`.
    pub lambda: Vec<Vec3>,
}

impl Consensus {
    fn zeros(n: usize) -> Self {
        Self { z: vec![Vec3::zeros(); n], lambda: vec![Vec3::zeros(); n] }
    }

    /// This pair of trajectories `age` steps later: entry `n` is entry `n + age`, the last held.
    pub fn shifted(&self, age: u64) -> Self {
        Self { z: hold_shifted(&self.z, age, self.z.len()), lambda: hold_shifted(&self.lambda, age, self.lambda.len()) }
    }
}

/// `len` entries of `traj` starting `age` entries in, the last entry held; zeros if empty.
pub fn hold_shifted(traj: &[Vec3], age: u64, len: usize) -> Vec<Vec3> {
    let Some(last) = traj.len().checked_sub(1) else { return vec![Vec3::zeros(); len] };
    (0..len).map(|n| traj[usize::try_from(age.saturating_add(n as u64)).unwrap_or(usize::MAX).min(last)]).collect()
}

/// One follower's ADMM state and its three updates.
#[derive(Debug, Clone, PartialEq)]
pub struct AdmmFollower {
    params: DmpcParams,
    admm: AdmmParams,
    model: PredictionModel,
    desired_rel_world: Vec<Vec3>,
    leader_slot: Vec<bool>,
    plan: Plan,
    /// `v_i[k+n|k]`, `n = 0..=N`, of the last primal step.
    vel: Vec<Vec3>,
    /// `(z_i, lambda_i)` and the step they belong to.
    own: (u64, Consensus),
    /// `(z_ij, lambda_ij)` per neighbour slot (unused for the leader's slot).
    copies: Vec<Consensus>,
}

impl AdmmFollower {
    /// A follower with desired `dx_ref,ij = x_j - x_i` per neighbour slot (eq. 3.7);
    /// `leader_slot[m]` marks the slot that is the leader (its copy is fixed, not a slack).
    pub fn new(
        params: DmpcParams,
        admm: AdmmParams,
        model: PredictionModel,
        desired_rel_world: Vec<Vec3>,
        leader_slot: Vec<bool>,
    ) -> Result<Self, ControlError> {
        params.validate()?;
        if !(admm.rho.is_finite() && admm.rho > 0.0) {
            return Err(ControlError::InvalidParam("admm.rho"));
        }
        if desired_rel_world.is_empty() || leader_slot.len() != desired_rel_world.len() {
            return Err(ControlError::Dimension("ADMM follower neighbours"));
        }
        let n = params.horizon;
        Ok(Self {
            plan: Plan::hover(&model, n),
            vel: vec![Vec3::zeros(); n + 1],
            own: (0, Consensus::zeros(n)),
            copies: vec![Consensus::zeros(n); desired_rel_world.len()],
            params,
            admm,
            model,
            desired_rel_world,
            leader_slot,
        })
    }

    /// The current input plan `u[k+n|k]`.
    pub fn plan(&self) -> Vec<MpcInput> {
        self.plan.u.iter().map(MpcInput::from_vector).collect()
    }

    /// Own slack and dual `(z_i, lambda_i)`.
    pub fn own_consensus(&self) -> &Consensus {
        &self.own.1
    }

    /// Primal update (eq. 3.23) at step `k`: shift the plan, then one SQP iteration of the
    /// own-dynamics problem. `incoming` holds the `(z_ji, lambda_ji)` follower neighbours sent
    /// (Algorithm 2 line 5), each shifted by its age. Returns `v_i[k+n|k]` to send.
    pub fn primal(
        &mut self,
        k: u64,
        state: &FollowerState,
        incoming: &[&Delivered<Consensus>],
    ) -> Result<ControlOutput, ControlError> {
        let t0 = Instant::now();
        self.plan.shift_to(k);
        let mut out = self.primal_iterate(k, state, incoming)?;
        out.solve_us = u64::try_from(t0.elapsed().as_micros()).unwrap_or(u64::MAX);
        Ok(out)
    }

    /// One primal SQP iteration at the current plan, without shifting it (for convergence
    /// studies on a static problem).
    pub fn primal_iterate(
        &mut self,
        k: u64,
        state: &FollowerState,
        incoming: &[&Delivered<Consensus>],
    ) -> Result<ControlOutput, ControlError> {
        let (p, n, rho) = (&self.params, self.params.horizon, self.admm.rho);
        let own = self.own.1.shifted(k.saturating_sub(self.own.0));
        let others: Vec<Consensus> = incoming.iter().map(|d| d.msg.shifted(k.saturating_sub(d.sent_step))).collect();
        if others.iter().chain([&own]).any(|c| c.z.len() != n || c.lambda.len() != n) {
            return Err(ControlError::Dimension("ADMM consensus message"));
        }
        // sum_c rho/2 ||v - (z_c - lambda_c / rho)||^2 = (count rho / 2) ||v - mean_c(...)||^2 + const.
        let count = 1 + others.len();
        let targets = (0..n)
            .map(|s| {
                let sum: Vec3 = others.iter().chain([&own]).map(|c| c.z[s] - c.lambda[s] / rho).sum();
                DVector::from_column_slice((sum / count as f64).as_slice())
            })
            .collect();
        let mut c = DMatrix::zeros(3, 9);
        c.view_mut((0, 3), (3, 3)).fill_with_identity();
        let w = DVector::from_element(3, rho / 2.0 * count as f64);
        // Eq. 3.17: no terminal cost beyond the consensus terms, which are the same at n = N.
        let tracking = Tracking { c, targets, w_terminal: Some(w.clone()), w_stage: w };
        let lin = leader_lineariser(self.model, p.yaw_ref_rad, p.dt_s);
        let mut x0 = DVector::zeros(9);
        x0.rows_mut(3, 3).copy_from(&state.vel_world);
        x0.rows_mut(6, 3).copy_from(&state.att_rad);
        let (states, it, norm) = sqp_iteration(p, &self.model, &mut self.plan, x0, &tracking, &lin)?;
        let out = output(&self.plan, p.yaw_ref_rad, &states, 3, it, norm);
        self.vel.clone_from(&out.predicted_vel_world);
        Ok(out)
    }

    /// Slack (eq. 3.24/3.25) and dual (eq. 3.26/3.27) updates at step `k`, after the primal
    /// step: `rel_pos_world[m]` is the measured `dx_ij[k|k]`, `received[m]` the freshest
    /// `v~_j[k+n|s]` from slot `m` (none yet: zeros, Algorithm 2 line 2). Returns, per slot,
    /// the `(z_ij, lambda_ij)` to send to that follower (`None` for the leader's slot).
    pub fn update(
        &mut self,
        k: u64,
        rel_pos_world: &[Vec3],
        received: &[Option<&Delivered<Vec<Vec3>>>],
    ) -> Result<Vec<Option<Consensus>>, ControlError> {
        let (n, slots, rho) = (self.params.horizon, self.desired_rel_world.len(), self.admm.rho);
        if rel_pos_world.len() != slots || received.len() != slots {
            return Err(ControlError::Dimension("ADMM follower neighbours"));
        }
        let age = k.saturating_sub(self.own.0);
        let own = self.own.1.shifted(age);
        let copies: Vec<Consensus> = self.copies.iter().map(|c| c.shifted(age)).collect();
        let v_nb: Vec<Vec<Vec3>> = received
            .iter()
            .map(|d| d.map_or_else(|| vec![Vec3::zeros(); n + 1], |d| hold_shifted(&d.msg, k - d.sent_step, n + 1)))
            .collect();
        let problem = SlackProblem {
            dt: self.params.dt_s,
            rho,
            w_pos: self.params.q_rel_pos,
            w_pos_terminal: self.params.q_rel_pos * self.params.terminal_factor,
            own_vel: &self.vel,
            own: &own,
            slots: (0..slots)
                .map(|m| SlackSlot {
                    rel0: rel_pos_world[m],
                    desired: self.desired_rel_world[m],
                    vel: &v_nb[m],
                    copy: (!self.leader_slot[m]).then_some(&copies[m]),
                })
                .collect(),
        };
        let (z_own, z_copies) = problem.solve()?;
        // Dual ascent.
        let lambda_own = (0..n).map(|s| own.lambda[s] + (self.vel[s + 1] - z_own[s]) * rho).collect();
        self.own = (k, Consensus { z: z_own, lambda: lambda_own });
        let mut out = Vec::with_capacity(slots);
        for m in 0..slots {
            match &z_copies[m] {
                Some(z) => {
                    let lambda = (0..n).map(|s| copies[m].lambda[s] + (v_nb[m][s + 1] - z[s]) * rho).collect();
                    self.copies[m] = Consensus { z: z.clone(), lambda };
                    out.push(Some(self.copies[m].clone()));
                }
                None => out.push(None),
            }
        }
        Ok(out)
    }
}

/// One neighbour slot of the slack problem.
struct SlackSlot<'a> {
    /// Measured `dx_ij[0]`.
    rel0: Vec3,
    /// `dx_ref,ij`.
    desired: Vec3,
    /// `v~_j[n]`, `n = 0..=N`.
    vel: &'a [Vec3],
    /// Previous `(z_ij, lambda_ij)` (shifted) for a follower slot; `None` = leader, `z_iL := v~_L`.
    copy: Option<&'a Consensus>,
}

/// `(z_i, [z_ij per slot, None for the leader])`.
type SlackSolution = (Vec<Vec3>, Vec<Option<Vec<Vec3>>>);

/// Eq. 3.24 for one follower with any number of neighbours.
struct SlackProblem<'a> {
    dt: f64,
    rho: f64,
    w_pos: f64,
    w_pos_terminal: f64,
    /// `v_i[n]`, `n = 0..=N`, from the primal step.
    own_vel: &'a [Vec3],
    own: &'a Consensus,
    slots: Vec<SlackSlot<'a>>,
}

impl SlackProblem<'_> {
    /// `(z_i, [z_ij])`, each `n = 1..=N`; `None` for the leader's slot.
    fn solve(&self) -> Result<SlackSolution, ControlError> {
        let n = self.own.z.len();
        // Unknown blocks: 0 = z_i, then one per follower slot.
        let block_of: Vec<Option<usize>> = {
            let mut next = 1;
            self.slots
                .iter()
                .map(|s| {
                    s.copy.map(|_| {
                        next += 1;
                        next - 1
                    })
                })
                .collect()
        };
        let blocks = 1 + block_of.iter().flatten().count();
        let dim = blocks * n;
        let mut z = vec![DVector::<f64>::zeros(dim); 3];
        for (axis, z_axis) in z.iter_mut().enumerate() {
            let mut h = DMatrix::<f64>::zeros(dim, dim);
            let mut g = DVector::<f64>::zeros(dim);
            let mut add = |row: &DVector<f64>, target: f64, w: f64| {
                h.ger(w, row, row, 1.0);
                g.axpy(w * target, row, 1.0);
            };
            // Augmented-Lagrangian terms: rho/2 ||z - (v + lambda / rho)||^2.
            for s in 0..n {
                let mut row = DVector::zeros(dim);
                row[s] = 1.0;
                add(&row, self.own_vel[s + 1][axis] + self.own.lambda[s][axis] / self.rho, self.rho / 2.0);
            }
            for (slot, b) in self.slots.iter().zip(&block_of) {
                if let (Some(b), Some(copy)) = (b, slot.copy) {
                    for s in 0..n {
                        let mut row = DVector::zeros(dim);
                        row[b * n + s] = 1.0;
                        add(&row, slot.vel[s + 1][axis] + copy.lambda[s][axis] / self.rho, self.rho / 2.0);
                    }
                }
            }
            // Formation terms G_ij: dx_ij[s] = dx_ij[0] + dt sum_{t<s} ((z_ij + z_ij') - (z_i + z_i'))/2
            // (trapezoid): entry 0 is data, entries 1..s-1 weigh dt, entry s weighs dt/2.
            for (slot, b) in self.slots.iter().zip(&block_of) {
                let start = slot.rel0[axis] + self.dt / 2.0 * (slot.vel[0][axis] - self.own_vel[0][axis]);
                for s in 1..=n {
                    let (mut row, mut known) = (DVector::zeros(dim), start);
                    for t in 1..=s {
                        let c = if t == s { self.dt / 2.0 } else { self.dt };
                        row[t - 1] -= c;
                        match b {
                            Some(b) => row[b * n + t - 1] += c,
                            None => known += c * slot.vel[t][axis],
                        }
                    }
                    let w = if s == n { self.w_pos_terminal } else { self.w_pos };
                    add(&row, slot.desired[axis] - known, w);
                }
            }
            let chol = h.cholesky().ok_or(ControlError::Solver("ADMM slack system not positive definite".into()))?;
            *z_axis = chol.solve(&g);
        }
        let take = |b: usize| -> Vec<Vec3> {
            (0..n).map(|s| Vec3::new(z[0][b * n + s], z[1][b * n + s], z[2][b * n + s])).collect()
        };
        if z.iter().any(|v| v.iter().any(|x| !x.is_finite())) {
            return Err(ControlError::NonFinite("ADMM slack"));
        }
        Ok((take(0), block_of.iter().map(|b| b.map(take)).collect()))
    }
}
