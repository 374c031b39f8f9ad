//! The MPC prediction model of eq. 2.3 (leader) and eq. 3.3 (followers).
//!
//! Continuous model, z-up world, `g = [0, 0, -g]`:
//! `x' = v`, `m v' = m g + R_b^n [0, 0, F]`, `t' = (k t_ref - t) / tau` per angle.
//! The input is eq. 3.2's `u = [roll_ref, pitch_ref, F]` (the report names roll `theta` and
//! pitch `phi`); the yaw reference is a parameter, not a decision variable (section 3.1.1).
//!
//! Discretisation: `substeps` classic RK4 steps per sample with `u` held (zero-order hold).
//! [`PredictionModel::linearise`] returns the exact Jacobians `A = d x+/d x`, `B = d x+/d u` of
//! that discrete map, propagated through the RK4 stages from the analytic continuous Jacobians
//! (forward sensitivities), as ACADO's real-time iteration does.

use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};
use skein_types::Vec3;

use super::ModelError;
use crate::euler::{body_z_partials, body_z_world};

/// Length of the leader state `xi_L = [x, v, t]` (eq. 3.1).
pub const LEADER_DIM: usize = 9;

type LVec = SVector<f64, LEADER_DIM>;
type LMat = SMatrix<f64, LEADER_DIM, LEADER_DIM>;
type LInMat = SMatrix<f64, LEADER_DIM, 3>;

/// Parameters of eq. 2.3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictionParams {
    /// Mass `m` (kg).
    pub mass_kg: f64,
    /// Attitude time constant `tau` (s). The report gives none; the default 0.1 s is the
    /// equivalent time constant of the default attitude controller.
    pub tau_att_s: f64,
    /// Attitude gain `k` (the report's `k_L`); default 1.
    pub gain_att: f64,
    /// Gravitational acceleration (m/s^2).
    pub g_mps2: f64,
    /// RK4 steps per discrete step; default 2 (25 ms at the report's 0.05 s).
    pub substeps: u32,
}

impl Default for PredictionParams {
    fn default() -> Self {
        Self { mass_kg: 1.37, tau_att_s: 0.1, gain_att: 1.0, g_mps2: super::G_MPS2, substeps: 2 }
    }
}

/// The MPC input `u_i` of eq. 3.2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcInput {
    /// Roll reference (rad) (the report's `theta_ref`).
    pub roll_ref_rad: f64,
    /// Pitch reference (rad) (the report's `phi_ref`).
    pub pitch_ref_rad: f64,
    /// Collective thrust `F` (N).
    pub thrust_n: f64,
}

impl MpcInput {
    /// `[roll_ref, pitch_ref, F]`.
    pub fn to_vector(&self) -> Vector3<f64> {
        Vector3::new(self.roll_ref_rad, self.pitch_ref_rad, self.thrust_n)
    }
    /// Inverse of [`MpcInput::to_vector`].
    pub fn from_vector(u: &Vector3<f64>) -> Self {
        Self { roll_ref_rad: u.x, pitch_ref_rad: u.y, thrust_n: u.z }
    }
}

/// The leader state `xi_L = [x, v, t]` of eq. 3.1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderState {
    /// Position (m).
    pub pos_world: Vec3,
    /// Velocity (m/s).
    pub vel_world: Vec3,
    /// Roll, pitch, yaw (rad).
    pub att_rad: Vec3,
}

impl LeaderState {
    /// `[x, v, t]`.
    pub fn to_vector(&self) -> SVector<f64, LEADER_DIM> {
        let mut v = LVec::zeros();
        v.fixed_rows_mut::<3>(0).copy_from(&self.pos_world);
        v.fixed_rows_mut::<3>(3).copy_from(&self.vel_world);
        v.fixed_rows_mut::<3>(6).copy_from(&self.att_rad);
        v
    }
    /// Inverse of [`LeaderState::to_vector`].
    pub fn from_vector(v: &SVector<f64, LEADER_DIM>) -> Self {
        Self {
            pos_world: v.fixed_rows::<3>(0).into_owned(),
            vel_world: v.fixed_rows::<3>(3).into_owned(),
            att_rad: v.fixed_rows::<3>(6).into_owned(),
        }
    }
}

/// A follower state `xi_f = [v, t, dx_{f,j1}, dx_{f,j2}, ...]` of eq. 3.1, generalised to any
/// number of neighbours; `rel_pos_world[n]` is `x_j - x_f` for the `n`-th neighbour.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerState {
    /// Own velocity (m/s).
    pub vel_world: Vec3,
    /// Own roll, pitch, yaw (rad).
    pub att_rad: Vec3,
    /// Relative position of each neighbour, `x_j - x_i` (m).
    pub rel_pos_world: Vec<Vec3>,
}

impl FollowerState {
    /// Length of the stacked vector: `6 + 3 n`.
    pub fn dim(&self) -> usize {
        6 + 3 * self.rel_pos_world.len()
    }
    /// `[v, t, dx_1, ..., dx_n]`.
    pub fn to_vector(&self) -> DVector<f64> {
        let mut v = DVector::zeros(self.dim());
        v.fixed_rows_mut::<3>(0).copy_from(&self.vel_world);
        v.fixed_rows_mut::<3>(3).copy_from(&self.att_rad);
        for (n, d) in self.rel_pos_world.iter().enumerate() {
            v.fixed_rows_mut::<3>(6 + 3 * n).copy_from(d);
        }
        v
    }
    /// Inverse of [`FollowerState::to_vector`]; the length must be `6 + 3 n`.
    pub fn from_vector(v: &DVector<f64>) -> Result<Self, ModelError> {
        if v.len() < 6 || !(v.len() - 6).is_multiple_of(3) {
            return Err(ModelError::Dimension {
                what: "follower state",
                expected: 6 + 3 * (v.len() / 3),
                got: v.len(),
            });
        }
        let n = (v.len() - 6) / 3;
        Ok(Self {
            vel_world: v.fixed_rows::<3>(0).into_owned(),
            att_rad: v.fixed_rows::<3>(3).into_owned(),
            rel_pos_world: (0..n).map(|k| v.fixed_rows::<3>(6 + 3 * k).into_owned()).collect(),
        })
    }
}

/// The discrete leader step and its Jacobians at a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderLinearisation {
    /// `f_L(xi, u)`.
    pub next: LeaderState,
    /// `A = d f_L / d xi` (9 x 9).
    pub a: SMatrix<f64, LEADER_DIM, LEADER_DIM>,
    /// `B = d f_L / d u` (9 x 3).
    pub b: SMatrix<f64, LEADER_DIM, 3>,
}

/// The discrete follower step of eq. 3.3 and its Jacobians at a point.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerLinearisation {
    /// `f_i(xi, u, v_j1, v_j2, ...)`.
    pub next: FollowerState,
    /// `A = d f_i / d xi` (`6+3n` square).
    pub a: DMatrix<f64>,
    /// `B = d f_i / d u` (`6+3n` x 3).
    pub b: DMatrix<f64>,
    /// `E = d f_i / d [v_j1, ..., v_jn]` (`6+3n` x `3n`): the coupling through shared velocities.
    pub e: DMatrix<f64>,
}

/// The prediction model of eq. 2.3 / 3.3 with validated parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictionModel {
    params: PredictionParams,
}

impl PredictionModel {
    /// Validate the parameters (positive finite mass and time constant, finite gain, substeps >= 1).
    pub fn new(params: PredictionParams) -> Result<Self, ModelError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(params.mass_kg) {
            return Err(ModelError::InvalidParam("mass_kg"));
        }
        if !pos(params.tau_att_s) {
            return Err(ModelError::InvalidParam("tau_att_s"));
        }
        if !params.gain_att.is_finite() || !params.g_mps2.is_finite() {
            return Err(ModelError::InvalidParam("gain_att/g_mps2"));
        }
        if params.substeps == 0 {
            return Err(ModelError::InvalidParam("substeps"));
        }
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &PredictionParams {
        &self.params
    }

    /// Level hover input: zero roll/pitch references, thrust `m g`.
    pub fn hover_input(&self) -> MpcInput {
        MpcInput { roll_ref_rad: 0.0, pitch_ref_rad: 0.0, thrust_n: self.params.mass_kg * self.params.g_mps2 }
    }

    /// Right-hand side of eq. 2.3, `d xi_L / dt`.
    pub fn derivative(&self, x: &LeaderState, u: &MpcInput, yaw_ref_rad: f64) -> LeaderState {
        LeaderState::from_vector(&self.f(&x.to_vector(), &u.to_vector(), yaw_ref_rad))
    }

    /// Analytic continuous Jacobians `(d f / d xi, d f / d u)` of eq. 2.3.
    pub fn continuous_jacobians(
        &self,
        x: &LeaderState,
        u: &MpcInput,
    ) -> (SMatrix<f64, LEADER_DIM, LEADER_DIM>, SMatrix<f64, LEADER_DIM, 3>) {
        self.jac(&x.to_vector(), &u.to_vector())
    }

    /// One discrete step `f_L` of `dt_s` (eq. 3.5's discrete version of eq. 2.3).
    pub fn step(&self, x: &LeaderState, u: &MpcInput, yaw_ref_rad: f64, dt_s: f64) -> LeaderState {
        let (uv, n) = (u.to_vector(), self.params.substeps);
        let h = dt_s / f64::from(n);
        let mut y = x.to_vector();
        for _ in 0..n {
            let k1 = self.f(&y, &uv, yaw_ref_rad);
            let k2 = self.f(&(y + k1 * (0.5 * h)), &uv, yaw_ref_rad);
            let k3 = self.f(&(y + k2 * (0.5 * h)), &uv, yaw_ref_rad);
            let k4 = self.f(&(y + k3 * h), &uv, yaw_ref_rad);
            y += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        LeaderState::from_vector(&y)
    }

    /// [`PredictionModel::step`] with its exact Jacobians `A`, `B` at `(x, u)`.
    pub fn linearise(&self, x: &LeaderState, u: &MpcInput, yaw_ref_rad: f64, dt_s: f64) -> LeaderLinearisation {
        let (uv, n) = (u.to_vector(), self.params.substeps);
        let h = dt_s / f64::from(n);
        let mut y = x.to_vector();
        let (mut a, mut b) = (LMat::identity(), LInMat::zeros());
        for _ in 0..n {
            // Stage sensitivities S = d k / d (y0, u) of one RK4 step started at y.
            let stage = |yy: &LVec, dy: &LMat, du: &LInMat| {
                let (jx, ju) = self.jac(yy, &uv);
                (self.f(yy, &uv, yaw_ref_rad), jx * dy, jx * du + ju)
            };
            let (k1, a1, b1) = stage(&y, &LMat::identity(), &LInMat::zeros());
            let (k2, a2, b2) = stage(&(y + k1 * (0.5 * h)), &(LMat::identity() + a1 * (0.5 * h)), &(b1 * (0.5 * h)));
            let (k3, a3, b3) = stage(&(y + k2 * (0.5 * h)), &(LMat::identity() + a2 * (0.5 * h)), &(b2 * (0.5 * h)));
            let (k4, a4, b4) = stage(&(y + k3 * h), &(LMat::identity() + a3 * h), &(b3 * h));
            y += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            let a_s = LMat::identity() + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
            let b_s = (b1 + b2 * 2.0 + b3 * 2.0 + b4) * (h / 6.0);
            b = a_s * b + b_s;
            a = a_s * a;
        }
        LeaderLinearisation { next: LeaderState::from_vector(&y), a, b }
    }

    /// One discrete follower step of eq. 3.3: own `v, t` as in eq. 2.3 and
    /// `dx_ij' = v_j - v_i`, with each neighbour velocity `v_j` (eq. 3.8's `v_hat_ij`) held over
    /// the step. `neighbour_vel_world` must have one entry per relative position.
    pub fn follower_step(
        &self,
        x: &FollowerState,
        u: &MpcInput,
        yaw_ref_rad: f64,
        neighbour_vel_world: &[Vec3],
        dt_s: f64,
    ) -> Result<FollowerState, ModelError> {
        check_neighbours(x, neighbour_vel_world)?;
        let own = self.step(&own_as_leader(x), u, yaw_ref_rad, dt_s);
        Ok(follower_from_own(x, &own, neighbour_vel_world, dt_s))
    }

    /// [`PredictionModel::follower_step`] with its exact Jacobians `A`, `B` and the coupling `E`.
    ///
    /// RK4 on eq. 3.3 integrates `dx_ij` with the same stage velocities as the own position, so
    /// `dx_ij+ = dx_ij + dt v_j - (x_i+ - x_i)`: the blocks come from the leader Jacobians.
    pub fn linearise_follower(
        &self,
        x: &FollowerState,
        u: &MpcInput,
        yaw_ref_rad: f64,
        neighbour_vel_world: &[Vec3],
        dt_s: f64,
    ) -> Result<FollowerLinearisation, ModelError> {
        check_neighbours(x, neighbour_vel_world)?;
        let lin = self.linearise(&own_as_leader(x), u, yaw_ref_rad, dt_s);
        let (dim, nn) = (x.dim(), x.rel_pos_world.len());
        let mut a = DMatrix::zeros(dim, dim);
        let mut b = DMatrix::zeros(dim, 3);
        let mut e = DMatrix::zeros(dim, 3 * nn);
        a.view_mut((0, 0), (6, 6)).copy_from(&lin.a.fixed_view::<6, 6>(3, 3));
        b.view_mut((0, 0), (6, 3)).copy_from(&lin.b.fixed_view::<6, 3>(3, 0));
        for n in 0..nn {
            let r = 6 + 3 * n;
            a.view_mut((r, 0), (3, 6)).copy_from(&(-lin.a.fixed_view::<3, 6>(0, 3)));
            a.view_mut((r, r), (3, 3)).copy_from(&Matrix3::identity());
            b.view_mut((r, 0), (3, 3)).copy_from(&(-lin.b.fixed_view::<3, 3>(0, 0)));
            e.view_mut((r, 3 * n), (3, 3)).copy_from(&(Matrix3::identity() * dt_s));
        }
        let next = follower_from_own(x, &lin.next, neighbour_vel_world, dt_s);
        Ok(FollowerLinearisation { next, a, b, e })
    }

    fn f(&self, y: &LVec, u: &Vector3<f64>, yaw_ref_rad: f64) -> LVec {
        let p = &self.params;
        let att = y.fixed_rows::<3>(6).into_owned();
        let acc = Vec3::new(0.0, 0.0, -p.g_mps2) + body_z_world(&att) * (u.z / p.mass_kg);
        let target = Vec3::new(u.x, u.y, yaw_ref_rad) * p.gain_att;
        let mut d = LVec::zeros();
        d.fixed_rows_mut::<3>(0).copy_from(&y.fixed_rows::<3>(3));
        d.fixed_rows_mut::<3>(3).copy_from(&acc);
        d.fixed_rows_mut::<3>(6).copy_from(&((target - att) / p.tau_att_s));
        d
    }

    fn jac(&self, y: &LVec, u: &Vector3<f64>) -> (LMat, LInMat) {
        let p = &self.params;
        let att = y.fixed_rows::<3>(6).into_owned();
        let mut jx = LMat::zeros();
        jx.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
        jx.fixed_view_mut::<3, 3>(3, 6).copy_from(&(body_z_partials(&att) * (u.z / p.mass_kg)));
        jx.fixed_view_mut::<3, 3>(6, 6).copy_from(&(Matrix3::identity() * (-1.0 / p.tau_att_s)));
        let mut ju = LInMat::zeros();
        ju.fixed_view_mut::<3, 1>(3, 2).copy_from(&(body_z_world(&att) / p.mass_kg));
        ju[(6, 0)] = p.gain_att / p.tau_att_s;
        ju[(7, 1)] = p.gain_att / p.tau_att_s;
        (jx, ju)
    }
}

fn check_neighbours(x: &FollowerState, neighbour_vel_world: &[Vec3]) -> Result<(), ModelError> {
    if neighbour_vel_world.len() == x.rel_pos_world.len() {
        Ok(())
    } else {
        Err(ModelError::Dimension {
            what: "neighbour velocities",
            expected: x.rel_pos_world.len(),
            got: neighbour_vel_world.len(),
        })
    }
}

/// The follower's own `[0, v, t]` as a leader state: its position increment over a step is
/// what eq. 3.3 subtracts from every relative position.
fn own_as_leader(x: &FollowerState) -> LeaderState {
    LeaderState { pos_world: Vec3::zeros(), vel_world: x.vel_world, att_rad: x.att_rad }
}

fn follower_from_own(x: &FollowerState, own: &LeaderState, nb_vel: &[Vec3], dt_s: f64) -> FollowerState {
    FollowerState {
        vel_world: own.vel_world,
        att_rad: own.att_rad,
        rel_pos_world: x.rel_pos_world.iter().zip(nb_vel).map(|(d, vj)| d + vj * dt_s - own.pos_world).collect(),
    }
}
