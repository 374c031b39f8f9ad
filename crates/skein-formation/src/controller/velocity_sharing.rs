//! Velocity-sharing DMPC (Algorithm 1, eq. 3.8-3.10), one real-time-iteration SQP per step.
//!
//! Each step: shift the previous input plan by one step (last input repeated; hover at the first
//! step), simulate it from the current state with the prediction model while computing the
//! exact Jacobians ([`PredictionModel::linearise`] / [`PredictionModel::linearise_follower`]),
//! solve one [`TrackingQp`], add its step to the plan, apply the first input and keep the plan
//! for the next step's shift and `Delta u` penalty. ACADO's RTI keeps the shifted *state*
//! trajectory too (multiple shooting with defects); we re-simulate the shifted inputs from the
//! measured state instead, so the linearisation point is dynamically consistent and `dx_0 = 0`.
//!
//! The follower's neighbour velocities are parameters of its QP, not variables: eq. 3.10 uses
//! the `v_hat_ij` of eq. 3.8 ([`hold_shared_velocity`]) in its model and in the cost.

use std::time::Instant;

use nalgebra::{DMatrix, DVector, Vector3};
use skein_types::Vec3;

use super::admm::hold_shifted;
use super::sqp::{QpCache, TrackingQp};
use super::{ControlError, ControlInput, ControlOutput, DmpcParams, FormationController};
use crate::model::{FollowerState, LeaderState, MpcInput, PredictionModel};

/// Eq. 3.8 for a message sent at `sent_step` holding `v_bar_j[s+m|s]`, `m = 0..`: the
/// prediction `v_hat_ij[k+n|k]`, `n = 0..=horizon`, is entry `min(k + n - s, last)`, i.e. the
/// last predicted velocity is held. With `s = k - 1` this is eq. 3.8 exactly; older (delayed)
/// messages are used the same way. An empty message (nothing received yet) gives zeros, as
/// Algorithm 1 starts.
pub fn hold_shared_velocity(msg: &[Vec3], sent_step: u64, k: u64, horizon: usize) -> Vec<Vec3> {
    hold_shifted(msg, k.saturating_sub(sent_step), horizon + 1)
}

/// Delay compensation of a shared prediction (our extension of eq. 3.8): a message `age`
/// steps old predicted `v[0]` for now, while the follower's own estimate of that neighbour's
/// current velocity (its EKF, section 3.4) says `own_estimate`. The whole prediction is moved
/// by `alpha (own_estimate - v[0])` with `alpha = ((age - 1) / N)^2` clamped to `[0, 1]`
/// (`N = v.len() - 1`): nothing for the fresh messages of eq. 3.8 (age 1), where the prediction
/// beats a noisy estimate, the estimate entirely once the message is a horizon old.
pub fn compensate_stale_velocity(v: &mut [Vec3], own_estimate: Vec3, age: u64) {
    let (Some(&first), Some(horizon)) = (v.first(), v.len().checked_sub(1).filter(|&n| n > 0)) else { return };
    let alpha = ((age.saturating_sub(1)) as f64 / horizon as f64).clamp(0.0, 1.0).powi(2);
    let offset = (own_estimate - first) * alpha;
    for x in v.iter_mut() {
        *x += offset;
    }
}

/// The input bounds `(u_min, u_max)` of [`DmpcParams`] for a model.
pub(crate) fn bounds(p: &DmpcParams, model: &PredictionModel) -> (DVector<f64>, DVector<f64>) {
    let mg = model.hover_input().thrust_n;
    let t = p.tilt_max_rad;
    (
        DVector::from_column_slice(&[-t, -t, p.thrust_range_hover[0] * mg]),
        DVector::from_column_slice(&[t, t, p.thrust_range_hover[1] * mg]),
    )
}

/// The per-agent state of the RTI: the input plan `u[k+n|k]`, `n = 0..N-1`, and its rate
/// reference.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Plan {
    pub(crate) u: Vec<Vector3<f64>>,
    u_prev: Vec<Vector3<f64>>,
    last_k: Option<u64>,
    qp: QpCache,
}

impl Plan {
    pub(crate) fn hover(model: &PredictionModel, n: usize) -> Self {
        let u = vec![model.hover_input().to_vector(); n];
        Self { u_prev: u.clone(), u, last_k: None, qp: QpCache::default() }
    }

    /// Shift by the steps elapsed since the last solve (last input repeated).
    pub(crate) fn shift_to(&mut self, k: u64) {
        let by = self.last_k.map_or(0, |l| k.saturating_sub(l));
        let n = self.u.len();
        let by = usize::try_from(by).unwrap_or(n).min(n);
        if by > 0 {
            let last = self.u[n - 1];
            self.u.drain(..by);
            self.u.resize(n, last);
        }
        self.u_prev.clone_from(&self.u);
        self.last_k = Some(k);
    }
}

/// `(x_next, A, B)` of one prediction step.
pub(crate) type StepLinearisation = (DVector<f64>, DMatrix<f64>, DMatrix<f64>);
/// `lin(n, x, u)`: the prediction step `n` linearised at `(x, u)`.
pub(crate) type Lineariser<'a> =
    dyn Fn(usize, &DVector<f64>, &Vector3<f64>) -> Result<StepLinearisation, ControlError> + 'a;

/// Cost data of one agent's QP: `C`, targets `r_1..r_N`, stage weights.
pub(crate) struct Tracking {
    pub(crate) c: DMatrix<f64>,
    pub(crate) targets: Vec<DVector<f64>>,
    pub(crate) w_stage: DVector<f64>,
    /// Terminal weights; `None` = `terminal_factor` times the stage weights.
    pub(crate) w_terminal: Option<DVector<f64>>,
}

/// One SQP iteration around `plan.u` from `x0`; `lin(n, x, u)` returns `(x_next, A, B)`.
/// Updates `plan.u` and returns the predicted states `x_0..x_N` and QP statistics.
pub(crate) fn sqp_iteration(
    p: &DmpcParams,
    model: &PredictionModel,
    plan: &mut Plan,
    x0: DVector<f64>,
    tracking: &Tracking,
    lin: &Lineariser<'_>,
) -> Result<(Vec<DVector<f64>>, u32, f64), ControlError> {
    let n = p.horizon;
    let (mut a, mut b, mut x_bar) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n + 1));
    x_bar.push(x0);
    for (k, u) in plan.u.iter().enumerate() {
        let (next, ak, bk) = lin(k, &x_bar[k], u)?;
        a.push(ak);
        b.push(bk);
        x_bar.push(next);
    }
    let (u_min, u_max) = bounds(p, model);
    let dv = |v: &Vector3<f64>| DVector::from_column_slice(v.as_slice());
    let hover = model.hover_input().to_vector();
    let qp = TrackingQp {
        a,
        b,
        u_bar: plan.u.iter().map(dv).collect(),
        c: tracking.c.clone(),
        targets: tracking.targets.clone(),
        w_terminal: tracking.w_terminal.clone().unwrap_or_else(|| &tracking.w_stage * p.terminal_factor),
        w_stage: tracking.w_stage.clone(),
        u_ref: dv(&hover),
        r_input: DVector::from_column_slice(&p.r_input),
        u_prev: plan.u_prev.iter().map(dv).collect(),
        r_rate: DVector::from_column_slice(&p.r_rate),
        u_min: u_min.clone(),
        u_max: u_max.clone(),
        x_bar,
    };
    let step = qp.solve_cached(&p.qp, &mut plan.qp)?;
    let mut norm2 = 0.0;
    for (u, du) in plan.u.iter_mut().zip(&step.du) {
        norm2 += du.norm_squared();
        for r in 0..3 {
            u[r] = (u[r] + du[r]).clamp(u_min[r], u_max[r]);
        }
    }
    let states = qp.x_bar.iter().zip(&step.dx).map(|(x, d)| x + d).collect();
    Ok((states, step.iterations, norm2.sqrt()))
}

fn vel_of(x: &DVector<f64>, offset: usize) -> Vec3 {
    Vec3::new(x[offset], x[offset + 1], x[offset + 2])
}

/// The leader's controller, eq. 3.9: tracks `x_ref` (and `v_ref`) over the horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderMpc {
    params: DmpcParams,
    model: PredictionModel,
    plan: Plan,
}

impl LeaderMpc {
    /// A leader controller starting from the hover plan.
    pub fn new(params: DmpcParams, model: PredictionModel) -> Result<Self, ControlError> {
        params.validate()?;
        let plan = Plan::hover(&model, params.horizon);
        Ok(Self { params, model, plan })
    }

    /// The current input plan `u[k+n|k]`.
    pub fn plan(&self) -> Vec<MpcInput> {
        self.plan.u.iter().map(MpcInput::from_vector).collect()
    }

    /// One SQP iteration at the current plan, without shifting (for convergence studies).
    pub fn iterate(&mut self, input: &ControlInput) -> Result<ControlOutput, ControlError> {
        let ControlInput::Leader { state, reference } = input else { return Err(ControlError::WrongInput) };
        let (p, n) = (&self.params, self.params.horizon);
        if reference.len() != n + 1 {
            return Err(ControlError::Dimension("leader reference"));
        }
        let mut c = DMatrix::zeros(6, 9);
        c.view_mut((0, 0), (6, 6)).fill_with_identity();
        let targets = reference[1..]
            .iter()
            .map(|r| DVector::from_iterator(6, r.pos_world.iter().chain(r.vel_world.iter()).copied()))
            .collect();
        let w = [p.q_pos_leader; 3].into_iter().chain([p.q_vel_leader; 3]);
        let tracking = Tracking { c, targets, w_stage: DVector::from_iterator(6, w), w_terminal: None };
        let lin = leader_lineariser(self.model, p.yaw_ref_rad, p.dt_s);
        let x0 = DVector::from_column_slice(state.to_vector().as_slice());
        let (states, iterations, step_norm) = sqp_iteration(p, &self.model, &mut self.plan, x0, &tracking, &lin)?;
        Ok(output(&self.plan, p.yaw_ref_rad, &states, 3, iterations, step_norm))
    }
}

/// The leader model's step (`[x v t]`, eq. 2.3) as a [`Lineariser`].
pub(crate) fn leader_lineariser(
    model: PredictionModel,
    yaw: f64,
    dt: f64,
) -> impl Fn(usize, &DVector<f64>, &Vector3<f64>) -> Result<StepLinearisation, ControlError> {
    move |_: usize, x: &DVector<f64>, u: &Vector3<f64>| {
        let xs = LeaderState::from_vector(&nalgebra::SVector::<f64, 9>::from_column_slice(x.as_slice()));
        let l = model.linearise(&xs, &MpcInput::from_vector(u), yaw, dt);
        let next = DVector::from_column_slice(l.next.to_vector().as_slice());
        let a = DMatrix::from_column_slice(9, 9, l.a.as_slice());
        let b = DMatrix::from_column_slice(9, 3, l.b.as_slice());
        Ok((next, a, b))
    }
}

pub(crate) fn output(
    plan: &Plan,
    yaw: f64,
    states: &[DVector<f64>],
    vel_offset: usize,
    it: u32,
    norm: f64,
) -> ControlOutput {
    ControlOutput {
        input: MpcInput::from_vector(&plan.u[0]),
        yaw_ref_rad: yaw,
        predicted_vel_world: states.iter().map(|x| vel_of(x, vel_offset)).collect(),
        solve_us: 0,
        qp_iterations: it,
        step_norm: norm,
    }
}

/// `iterations` SQP iterations (at least one) of a step begun at `t0`: the last output, with the
/// QP iterations of all of them and the step's wall time.
pub(crate) fn sqp_step(
    t0: Instant,
    iterations: u32,
    mut iterate: impl FnMut() -> Result<ControlOutput, ControlError>,
) -> Result<ControlOutput, ControlError> {
    let mut out = iterate()?;
    let mut total = out.qp_iterations;
    for _ in 1..iterations {
        out = iterate()?;
        total += out.qp_iterations;
    }
    out.qp_iterations = total;
    out.solve_us = u64::try_from(t0.elapsed().as_micros()).unwrap_or(u64::MAX);
    Ok(out)
}

impl FormationController for LeaderMpc {
    fn step(&mut self, k: u64, input: &ControlInput) -> Result<ControlOutput, ControlError> {
        let t0 = Instant::now();
        self.plan.shift_to(k);
        let iterations = self.params.sqp_iterations;
        sqp_step(t0, iterations, || self.iterate(input))
    }
}

/// A follower's controller, eq. 3.10: keeps `dx_ij` at `dx_ref,ij` and `v_i` near `v_hat_ij`
/// for every neighbour, the neighbour velocities entering the model as parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerMpc {
    params: DmpcParams,
    model: PredictionModel,
    desired_rel_world: Vec<Vec3>,
    plan: Plan,
}

impl FollowerMpc {
    /// A follower controller for the desired relative positions `dx_ref,ij = x_j - x_i` of its
    /// neighbours (eq. 3.7), in the order of its state's relative positions.
    pub fn new(params: DmpcParams, model: PredictionModel, desired_rel_world: Vec<Vec3>) -> Result<Self, ControlError> {
        params.validate()?;
        if desired_rel_world.is_empty() {
            return Err(ControlError::InvalidParam("follower without neighbours"));
        }
        let plan = Plan::hover(&model, params.horizon);
        Ok(Self { params, model, desired_rel_world, plan })
    }

    /// The current input plan `u[k+n|k]`.
    pub fn plan(&self) -> Vec<MpcInput> {
        self.plan.u.iter().map(MpcInput::from_vector).collect()
    }

    /// One SQP iteration at the current plan, without shifting (for convergence studies).
    pub fn iterate(&mut self, input: &ControlInput) -> Result<ControlOutput, ControlError> {
        let ControlInput::Follower { state, neighbour_vel_world: nb } = input else {
            return Err(ControlError::WrongInput);
        };
        let (p, n, nn) = (&self.params, self.params.horizon, self.desired_rel_world.len());
        if state.rel_pos_world.len() != nn || nb.len() != nn || nb.iter().any(|v| v.len() != n + 1) {
            return Err(ControlError::Dimension("follower neighbours"));
        }
        let dim = 6 + 3 * nn;
        // Outputs per neighbour j: [dx_ij (3), v_i (3)], targets [dx_ref,ij, v_hat_ij[n]].
        let mut c = DMatrix::zeros(6 * nn, dim);
        for j in 0..nn {
            c.view_mut((6 * j, 6 + 3 * j), (3, 3)).fill_with_identity();
            c.view_mut((6 * j + 3, 0), (3, 3)).fill_with_identity();
        }
        let targets = (1..=n)
            .map(|s| {
                let it = (0..nn).flat_map(|j| self.desired_rel_world[j].iter().chain(nb[j][s].iter()).copied());
                DVector::from_iterator(6 * nn, it)
            })
            .collect();
        let w = (0..nn).flat_map(|_| [p.q_rel_pos; 3].into_iter().chain([p.q_rel_vel; 3]));
        let tracking = Tracking { c, targets, w_stage: DVector::from_iterator(6 * nn, w), w_terminal: None };
        let (model, yaw, dt) = (self.model, p.yaw_ref_rad, p.dt_s);
        let lin = move |s: usize, x: &DVector<f64>, u: &Vector3<f64>| {
            let xs = FollowerState::from_vector(x)?;
            let v: Vec<Vec3> = nb.iter().map(|traj| traj[s]).collect();
            let l = model.linearise_follower(&xs, &MpcInput::from_vector(u), yaw, &v, dt)?;
            Ok((l.next.to_vector(), l.a, l.b))
        };
        let x0 = state.to_vector();
        let (states, iterations, step_norm) = sqp_iteration(p, &self.model, &mut self.plan, x0, &tracking, &lin)?;
        Ok(output(&self.plan, p.yaw_ref_rad, &states, 0, iterations, step_norm))
    }
}

impl FormationController for FollowerMpc {
    fn step(&mut self, k: u64, input: &ControlInput) -> Result<ControlOutput, ControlError> {
        let t0 = Instant::now();
        self.plan.shift_to(k);
        let iterations = self.params.sqp_iterations;
        sqp_step(t0, iterations, || self.iterate(input))
    }
}
