//! PSO-based DMPC (section 3.3, Algorithm 3, eq. 3.28): the velocity-sharing sub-problems of
//! eq. 3.9 / 3.10, each agent searching its own input sequence with one particle swarm.
//!
//! - **Cost** = the RTI-SQP's tracking cost ([`super::sqp`]) evaluated on the *nonlinear*
//!   prediction model: `sum_{n=1..N} ||C x_n - r_n||_{W_n}^2 + sum_{n<N} ||u_n - u_hover||_R^2 +
//!   ||u_n - u_prev,n||_Rd^2`, `x_n` rolled out with [`PredictionModel::step`] (leader) or
//!   [`PredictionModel::follower_step`] (followers, neighbour velocities `v_hat_ij[k+n|k]` as
//!   parameters, exactly as in the QP); `u_prev` is the previous plan shifted, as in the QP.
//! - **Particles** (our parametrisation, documented choice): move blocking, the `N` inputs are
//!   piecewise constant over [`PsoParams::blocks`] equal blocks, so a particle has `3 * blocks`
//!   coordinates (`blocks = N` is the report's full sequence; its MATLAB `particleswarm` ran
//!   on the full 45-dimensional sequence and was the slowest and least accurate architecture).
//! - **Update**: eq. 3.28 with `R_1, R_2` diagonal `U[0, 1]`, inertia decreasing linearly over
//!   the iterations, particle velocities clamped to a fraction of the input range, positions
//!   clamped to the input bounds (the clamped velocity component zeroed, as MATLAB does).
//! - **Initial swarm**: particle 0 is the previous best plan shifted (warm start), particle 1
//!   hover, the others the warm start plus uniform noise; global-best topology.
//! - **Termination**: `max_iterations`, or earlier when the best cost improved by less than
//!   `function_tolerance` (relative, Table 4.1's `10^-2`) over `stall_iterations` iterations.
//! - **Randomness**: one seeded Xoshiro256++ stream per agent.

use std::time::Instant;

use nalgebra::Vector3;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt as _, SeedableRng};
use skein_types::Vec3;

use super::{ControlError, ControlInput, ControlOutput, DmpcParams, FormationController};
use crate::model::{FollowerState, LeaderState, MpcInput, PredictionModel};
use crate::scenario::ReferenceSample;

/// Swarm settings. The report gives only the function tolerance (Table 4.1: `10^-2`); the rest
/// are ours, see [`PsoParams::default`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PsoParams {
    /// Particles per swarm.
    pub swarm_size: usize,
    /// Iteration limit per control step.
    pub max_iterations: u32,
    /// Inertia `omega_l` at the first and at the last iteration (linear in between).
    pub inertia: [f64; 2],
    /// Cognitive coefficient `c_1`.
    pub c_cognitive: f64,
    /// Social coefficient `c_2`.
    pub c_social: f64,
    /// Number of piecewise-constant input blocks over the horizon (`1..=N`).
    pub blocks: usize,
    /// Initial spread around the warm start, as a fraction of the half input range.
    pub init_spread: f64,
    /// Particle velocity limit, as a fraction of the input range.
    pub max_velocity: f64,
    /// Relative improvement of the best cost below which the swarm has stalled.
    pub function_tolerance: f64,
    /// Iterations over which the stall is measured.
    pub stall_iterations: u32,
}

impl Default for PsoParams {
    /// 30 particles, at most 40 iterations, inertia 0.9 -> 0.4, `c_1 = c_2 = 1.49` (MATLAB's
    /// `particleswarm` self/social adjustment), 5 blocks of 3 steps (15 coordinates), initial
    /// spread 0.3, velocity limit 0.2, function tolerance `10^-2` (Table 4.1) over 10 iterations.
    fn default() -> Self {
        Self {
            swarm_size: 30,
            max_iterations: 40,
            inertia: [0.9, 0.4],
            c_cognitive: 1.49,
            c_social: 1.49,
            blocks: 5,
            init_spread: 0.3,
            max_velocity: 0.2,
            function_tolerance: 1e-2,
            stall_iterations: 10,
        }
    }
}

/// Statistics of the last swarm search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PsoStats {
    /// Best cost in the initial swarm.
    pub initial_best_cost: f64,
    /// Cost of the returned global best.
    pub best_cost: f64,
    /// Iterations run.
    pub iterations: u32,
    /// Cost evaluations (rollouts).
    pub evaluations: u32,
}

#[derive(Debug, Clone, PartialEq)]
enum Role {
    Leader,
    Follower(Vec<Vec3>),
}

/// One agent's PSO-based MPC (leader: eq. 3.9, follower: eq. 3.10).
#[derive(Debug, Clone, PartialEq)]
pub struct PsoMpc {
    params: DmpcParams,
    pso: PsoParams,
    model: PredictionModel,
    role: Role,
    rng: Xoshiro256PlusPlus,
    plan: Vec<Vector3<f64>>,
    last_k: Option<u64>,
    stats: Option<PsoStats>,
}

/// The problem of one step, borrowed from the [`ControlInput`].
enum Problem<'a> {
    Leader(&'a LeaderState, &'a [ReferenceSample]),
    Follower(&'a FollowerState, &'a [Vec<Vec3>], &'a [Vec3]),
}

impl PsoMpc {
    /// The leader's swarm controller, seeded.
    pub fn leader(params: DmpcParams, pso: PsoParams, model: PredictionModel, seed: u64) -> Result<Self, ControlError> {
        Self::new(params, pso, model, Role::Leader, seed)
    }

    /// A follower's swarm controller for the desired `dx_ref,ij = x_j - x_i` (eq. 3.7), seeded.
    pub fn follower(
        params: DmpcParams,
        pso: PsoParams,
        model: PredictionModel,
        desired_rel_world: Vec<Vec3>,
        seed: u64,
    ) -> Result<Self, ControlError> {
        if desired_rel_world.is_empty() {
            return Err(ControlError::InvalidParam("follower without neighbours"));
        }
        Self::new(params, pso, model, Role::Follower(desired_rel_world), seed)
    }

    fn new(p: DmpcParams, pso: PsoParams, model: PredictionModel, role: Role, seed: u64) -> Result<Self, ControlError> {
        p.validate()?;
        let ok = pso.swarm_size >= 1
            && pso.max_iterations >= 1
            && (1..=p.horizon).contains(&pso.blocks)
            && [pso.c_cognitive, pso.c_social, pso.init_spread, pso.max_velocity, pso.function_tolerance]
                .iter()
                .chain(&pso.inertia)
                .all(|v| v.is_finite() && *v >= 0.0);
        if !ok {
            return Err(ControlError::InvalidParam("pso"));
        }
        let plan = vec![model.hover_input().to_vector(); p.horizon];
        let rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        Ok(Self { params: p, pso, model, role, rng, plan, last_k: None, stats: None })
    }

    /// The current input plan `u[k+n|k]`.
    pub fn plan(&self) -> Vec<MpcInput> {
        self.plan.iter().map(MpcInput::from_vector).collect()
    }

    /// Statistics of the last step (`None` before the first).
    pub fn stats(&self) -> Option<PsoStats> {
        self.stats
    }

    fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let (mg, t) = (self.model.hover_input().thrust_n, self.params.tilt_max_rad);
        let [lo, hi] = self.params.thrust_range_hover;
        ([-t, -t, lo * mg], [t, t, hi * mg])
    }

    /// Block of step `n`.
    fn block_of(&self, n: usize) -> usize {
        n * self.pso.blocks / self.params.horizon
    }

    fn decode(&self, r: &[f64]) -> Vec<Vector3<f64>> {
        (0..self.params.horizon)
            .map(|n| {
                let b = 3 * self.block_of(n);
                Vector3::new(r[b], r[b + 1], r[b + 2])
            })
            .collect()
    }

    /// Block means of a full plan.
    fn encode(&self, u: &[Vector3<f64>]) -> Vec<f64> {
        let mut sum = vec![0.0; 3 * self.pso.blocks];
        let mut count = vec![0.0; self.pso.blocks];
        for (n, un) in u.iter().enumerate() {
            let b = self.block_of(n);
            count[b] += 1.0;
            for r in 0..3 {
                sum[3 * b + r] += un[r];
            }
        }
        sum.iter().enumerate().map(|(i, s)| s / f64::max(count[i / 3], 1.0)).collect()
    }

    /// Roll `u` out: the cost and the predicted own velocities `v_0..v_N`.
    fn rollout(
        &self,
        prob: &Problem<'_>,
        u: &[Vector3<f64>],
        u_prev: &[Vector3<f64>],
    ) -> Result<(f64, Vec<Vec3>), ControlError> {
        let p = &self.params;
        let (n, yaw, dt) = (p.horizon, p.yaw_ref_rad, p.dt_s);
        let hover = self.model.hover_input().to_vector();
        let mut cost = 0.0;
        for (un, up) in u.iter().zip(u_prev) {
            for r in 0..3 {
                cost += p.r_input[r] * (un[r] - hover[r]).powi(2) + p.r_rate[r] * (un[r] - up[r]).powi(2);
            }
        }
        let terminal = |s: usize| if s == n { p.terminal_factor } else { 1.0 };
        let mut vels = Vec::with_capacity(n + 1);
        match prob {
            Problem::Leader(x0, reference) => {
                let mut x = **x0;
                vels.push(x.vel_world);
                for (s, un) in u.iter().enumerate() {
                    x = self.model.step(&x, &MpcInput::from_vector(un), yaw, dt);
                    let r = &reference[s + 1];
                    let e = p.q_pos_leader * (x.pos_world - r.pos_world).norm_squared()
                        + p.q_vel_leader * (x.vel_world - r.vel_world).norm_squared();
                    cost += terminal(s + 1) * e;
                    vels.push(x.vel_world);
                }
            }
            Problem::Follower(x0, nb, desired) => {
                let mut x = (*x0).clone();
                vels.push(x.vel_world);
                let mut v_nb = vec![Vec3::zeros(); nb.len()];
                for (s, un) in u.iter().enumerate() {
                    v_nb.iter_mut().zip(nb.iter()).for_each(|(v, traj)| *v = traj[s]);
                    x = self.model.follower_step(&x, &MpcInput::from_vector(un), yaw, &v_nb, dt)?;
                    let mut e = 0.0;
                    for (j, d) in desired.iter().enumerate() {
                        e += p.q_rel_pos * (x.rel_pos_world[j] - d).norm_squared()
                            + p.q_rel_vel * (x.vel_world - nb[j][s + 1]).norm_squared();
                    }
                    cost += terminal(s + 1) * e;
                    vels.push(x.vel_world);
                }
            }
        }
        Ok((if cost.is_finite() { cost } else { f64::INFINITY }, vels))
    }

    fn shift_to(&mut self, k: u64) {
        let n = self.plan.len();
        let by = self.last_k.map_or(0, |l| usize::try_from(k.saturating_sub(l)).unwrap_or(n).min(n));
        if by > 0 {
            let last = self.plan[n - 1];
            self.plan.drain(..by);
            self.plan.resize(n, last);
        }
        self.last_k = Some(k);
    }

    /// Run the swarm on `prob` from the (shifted) plan; returns the best particle and its cost.
    fn search(&mut self, prob: &Problem<'_>) -> Result<(Vec<f64>, PsoStats), ControlError> {
        let (lo3, hi3) = self.bounds();
        let dim = 3 * self.pso.blocks;
        let (lo, hi): (Vec<f64>, Vec<f64>) = (0..dim).map(|d| (lo3[d % 3], hi3[d % 3])).unzip();
        let vmax: Vec<f64> = (0..dim).map(|d| self.pso.max_velocity * (hi[d] - lo[d])).collect();
        let u_prev = self.plan.clone();
        let warm = self.encode(&self.plan);
        let hover = self.encode(&vec![self.model.hover_input().to_vector(); self.params.horizon]);
        let pso = self.pso;
        let clamp = |r: &mut [f64]| r.iter_mut().enumerate().for_each(|(d, v)| *v = v.clamp(lo[d], hi[d]));
        let mut pos: Vec<Vec<f64>> = Vec::with_capacity(pso.swarm_size);
        let mut vel: Vec<Vec<f64>> = Vec::with_capacity(pso.swarm_size);
        for i in 0..pso.swarm_size {
            let mut r = match i {
                0 => warm.clone(),
                1 => hover.clone(),
                _ => (0..dim)
                    .map(|d| warm[d] + pso.init_spread * 0.5 * (hi[d] - lo[d]) * self.rng.random_range(-1.0..=1.0))
                    .collect(),
            };
            clamp(&mut r);
            pos.push(r);
            vel.push((0..dim).map(|d| vmax[d] * self.rng.random_range(-1.0..=1.0)).collect());
        }
        let mut cost = Vec::with_capacity(pso.swarm_size);
        for r in &pos {
            cost.push(self.rollout(prob, &self.decode(r), &u_prev)?.0);
        }
        let argmin = |c: &[f64]| (0..c.len()).fold(0, |b, i| if c[i] < c[b] { i } else { b });
        let (mut pbest, mut pcost) = (pos.clone(), cost.clone());
        let mut g = argmin(&pcost);
        let initial_best_cost = pcost[g];
        let mut history = vec![initial_best_cost];
        let mut evaluations = u32::try_from(pso.swarm_size).unwrap_or(u32::MAX);
        let mut iterations = 0;
        for l in 0..pso.max_iterations {
            let frac = if pso.max_iterations > 1 { f64::from(l) / f64::from(pso.max_iterations - 1) } else { 0.0 };
            let w = pso.inertia[0] + (pso.inertia[1] - pso.inertia[0]) * frac;
            let gbest = pbest[g].clone();
            for i in 0..pso.swarm_size {
                for d in 0..dim {
                    let (r1, r2) = (self.rng.random::<f64>(), self.rng.random::<f64>());
                    let h = w * vel[i][d]
                        + pso.c_cognitive * r1 * (pbest[i][d] - pos[i][d])
                        + pso.c_social * r2 * (gbest[d] - pos[i][d]);
                    vel[i][d] = h.clamp(-vmax[d], vmax[d]);
                    let next = pos[i][d] + vel[i][d];
                    pos[i][d] = next.clamp(lo[d], hi[d]);
                    if pos[i][d] != next {
                        vel[i][d] = 0.0;
                    }
                }
                let c = self.rollout(prob, &self.decode(&pos[i]), &u_prev)?.0;
                evaluations = evaluations.saturating_add(1);
                if c < pcost[i] {
                    pcost[i] = c;
                    pbest[i].clone_from(&pos[i]);
                }
            }
            g = argmin(&pcost);
            history.push(pcost[g]);
            iterations = l + 1;
            let s = pso.stall_iterations as usize;
            if s > 0 && history.len() > s {
                let old = history[history.len() - 1 - s];
                if old - pcost[g] <= pso.function_tolerance * pcost[g].abs().max(1.0) {
                    break;
                }
            }
        }
        let stats = PsoStats { initial_best_cost, best_cost: pcost[g], iterations, evaluations };
        Ok((pbest[g].clone(), stats))
    }
}

/// Check `input` against the agent's role and borrow its problem.
fn problem<'a>(role: &'a Role, n: usize, input: &'a ControlInput) -> Result<Problem<'a>, ControlError> {
    match (role, input) {
        (Role::Leader, ControlInput::Leader { state, reference }) => {
            if reference.len() != n + 1 {
                return Err(ControlError::Dimension("leader reference"));
            }
            Ok(Problem::Leader(state, reference))
        }
        (Role::Follower(d), ControlInput::Follower { state, neighbour_vel_world: nb }) => {
            if state.rel_pos_world.len() != d.len() || nb.len() != d.len() || nb.iter().any(|v| v.len() != n + 1) {
                return Err(ControlError::Dimension("follower neighbours"));
            }
            Ok(Problem::Follower(state, nb, d))
        }
        _ => Err(ControlError::WrongInput),
    }
}

impl FormationController for PsoMpc {
    /// Shift the plan, run the swarm, keep its global best as the plan; `qp_iterations` reports
    /// the PSO iterations and `step_norm` the distance of the new plan from the shifted one.
    fn step(&mut self, k: u64, input: &ControlInput) -> Result<ControlOutput, ControlError> {
        let t0 = Instant::now();
        let role = self.role.clone();
        let prob = problem(&role, self.params.horizon, input)?;
        self.shift_to(k);
        let (best, stats) = self.search(&prob)?;
        let u = self.decode(&best);
        let (_, vels) = self.rollout(&prob, &u, &self.plan)?;
        let step_norm = u.iter().zip(&self.plan).map(|(a, b)| (a - b).norm_squared()).sum::<f64>().sqrt();
        self.plan = u;
        self.stats = Some(stats);
        let input0 = self.plan.first().map(MpcInput::from_vector).ok_or(ControlError::Dimension("plan"))?;
        Ok(ControlOutput {
            input: input0,
            yaw_ref_rad: self.params.yaw_ref_rad,
            predicted_vel_world: vels,
            solve_us: u64::try_from(t0.elapsed().as_micros()).unwrap_or(u64::MAX),
            qp_iterations: stats.iterations,
            step_norm,
        })
    }
}
