//! State layout, sensor noise (Table 4.1) and process-noise parameters of the EKF.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use skein_types::Vec3;

use crate::model::RigidBodyState;

/// Where each quantity lives in an agent's EKF state vector.
///
/// The state follows eq. 3.1 and adds what the sensors and the decentralised MPC (section 3.4)
/// need:
///
/// - leader (`absolute_position`): `[x, v, t]`, exactly `xi_L`;
/// - follower with `n` neighbours: `[v, t, (dx_j, v_j, dpsi_j) for each neighbour j]`, i.e. `xi_f`
///   plus each neighbour's velocity `v_j` (world frame, needed to propagate `dx_j' = v_j - v`)
///   and relative yaw `dpsi_j = psi_j - psi` (the "orientation" of the relative localisation).
///
/// Block sizes: 3 + 3 + 3 (leader), 3 + 3 + 7 n (follower); a follower with an absolute fix can
/// be described too (`absolute_position` and neighbours). Neighbour slot `j` is the `j`-th entry
/// of the agent's `Formation::neighbours(i)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EkfLayout {
    absolute_position: bool,
    neighbours: usize,
}

impl EkfLayout {
    /// The leader: `[x, v, t]`.
    pub fn leader() -> Self {
        Self { absolute_position: true, neighbours: 0 }
    }
    /// A follower with `neighbours` relatively localised neighbours.
    pub fn follower(neighbours: usize) -> Self {
        Self { absolute_position: false, neighbours }
    }
    /// Any combination.
    pub fn new(absolute_position: bool, neighbours: usize) -> Self {
        Self { absolute_position, neighbours }
    }
    /// True when the state holds the absolute position.
    pub fn has_absolute_position(&self) -> bool {
        self.absolute_position
    }
    /// Number of neighbours.
    pub fn neighbours(&self) -> usize {
        self.neighbours
    }
    /// Length of the state vector.
    pub fn dim(&self) -> usize {
        self.neighbour_base() + 7 * self.neighbours
    }
    /// Index of `x` (absolute position), if present.
    pub fn pos(&self) -> Option<usize> {
        self.absolute_position.then_some(0)
    }
    /// Index of own velocity `v`.
    pub fn vel(&self) -> usize {
        if self.absolute_position { 3 } else { 0 }
    }
    /// Index of own attitude `t` (roll, pitch, yaw).
    pub fn att(&self) -> usize {
        self.vel() + 3
    }
    /// Index of `dx_j = x_j - x` of neighbour slot `j`.
    pub fn rel_pos(&self, j: usize) -> usize {
        self.neighbour_base() + 7 * j
    }
    /// Index of neighbour `j`'s velocity `v_j`.
    pub fn neighbour_vel(&self, j: usize) -> usize {
        self.rel_pos(j) + 3
    }
    /// Index of the relative yaw `dpsi_j = psi_j - psi`.
    pub fn rel_yaw(&self, j: usize) -> usize {
        self.rel_pos(j) + 6
    }
    /// Indices of angle components, wrapped to `(-pi, pi]` (own yaw and relative yaws).
    pub fn angle_indices(&self) -> Vec<usize> {
        std::iter::once(self.att() + 2).chain((0..self.neighbours).map(|j| self.rel_yaw(j))).collect()
    }

    /// The state vector describing ground truth: own rigid-body state and one per neighbour slot.
    pub fn vector_from_truth(&self, own: &RigidBodyState, neighbours: &[RigidBodyState]) -> DVector<f64> {
        let mut x = DVector::zeros(self.dim());
        if let Some(i) = self.pos() {
            x.fixed_rows_mut::<3>(i).copy_from(&own.pos_world);
        }
        x.fixed_rows_mut::<3>(self.vel()).copy_from(&own.vel_world);
        x.fixed_rows_mut::<3>(self.att()).copy_from(&own.att_rad);
        for (j, nb) in neighbours.iter().enumerate().take(self.neighbours) {
            x.fixed_rows_mut::<3>(self.rel_pos(j)).copy_from(&(nb.pos_world - own.pos_world));
            x.fixed_rows_mut::<3>(self.neighbour_vel(j)).copy_from(&nb.vel_world);
            x[self.rel_yaw(j)] = crate::euler::wrap_angle_rad(nb.att_rad.z - own.att_rad.z);
        }
        x
    }

    /// Error `a - b` with angle components wrapped.
    pub fn difference(&self, a: &DVector<f64>, b: &DVector<f64>) -> DVector<f64> {
        let mut d = a - b;
        for i in self.angle_indices() {
            d[i] = crate::euler::wrap_angle_rad(d[i]);
        }
        d
    }

    fn neighbour_base(&self) -> usize {
        self.att() + 3
    }
}

/// Standard deviations of the sensors (Table 4.1; the absolute fix is our choice).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorNoise {
    /// Optic-flow velocity, per body axis (m/s). Table 4.1: 0.25.
    pub optic_flow_mps: f64,
    /// IMU attitude, per angle (rad). Table 4.1: 0.005 deg.
    pub attitude_rad: f64,
    /// Gyro, per body axis (rad/s). Table 4.1: 1 deg/s.
    pub gyro_rad_s: f64,
    /// Relative position, per body axis (m). Table 4.1: 0.025.
    pub rel_pos_m: f64,
    /// Relative yaw (rad). Table 4.1: 1 deg.
    pub rel_yaw_rad: f64,
    /// The leader's absolute position, per axis (m). Not in the report: 0.05.
    pub abs_pos_m: f64,
}

impl SensorNoise {
    /// Table 4.1, with a 0.05 m absolute fix.
    pub fn table_4_1() -> Self {
        Self {
            optic_flow_mps: 0.25,
            attitude_rad: 0.005_f64.to_radians(),
            gyro_rad_s: 1.0_f64.to_radians(),
            rel_pos_m: 0.025,
            rel_yaw_rad: 1.0_f64.to_radians(),
            abs_pos_m: 0.05,
        }
    }
}

impl Default for SensorNoise {
    fn default() -> Self {
        Self::table_4_1()
    }
}

/// Process model parameters of the EKF (the report gives none; defaults are ours).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EkfParams {
    /// Mass used to turn the commanded thrust into acceleration (kg).
    pub mass_kg: f64,
    /// Gravitational acceleration (m/s^2).
    pub g_mps2: f64,
    /// Power spectral density of the own unmodelled acceleration ((m/s^2)^2/Hz). Default 0.001 (see [`EkfParams::default`]).
    pub accel_psd_m2_s3: f64,
    /// Power spectral density of each neighbour's acceleration ((m/s^2)^2/Hz). Default 2.
    pub neighbour_accel_psd_m2_s3: f64,
    /// Power spectral density of each neighbour's yaw rate ((rad/s)^2/Hz). Default 0.01.
    pub neighbour_yaw_rate_psd_rad2_s: f64,
    /// Fuse what a neighbour's own message predicts for its current velocity into the
    /// neighbour-velocity states, with this noise (m/s per axis) for a message one step old
    /// (the freshest of Algorithm 1). `None` = never. Only architectures that send velocities
    /// provide messages (the decentralized MPC has none). Default 0.1 m/s.
    pub shared_velocity_std_mps: Option<f64>,
    /// Added to that noise per step of age beyond the first (m/s). Default 0.3 m/s.
    pub shared_velocity_std_growth_mps: f64,
    /// Sensor noise.
    pub noise: SensorNoise,
}

impl Default for EkfParams {
    fn default() -> Self {
        Self {
            mass_kg: 1.37,
            g_mps2: crate::model::G_MPS2,
            accel_psd_m2_s3: 0.001,
            neighbour_accel_psd_m2_s3: 2.0,
            neighbour_yaw_rate_psd_rad2_s: 0.01,
            shared_velocity_std_mps: Some(0.1),
            shared_velocity_std_growth_mps: 0.3,
            noise: SensorNoise::table_4_1(),
        }
    }
}

/// Initial standard deviations, for [`InitialUncertainty::covariance`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialUncertainty {
    /// Absolute or relative position (m).
    pub pos_m: f64,
    /// Own and neighbour velocity (m/s).
    pub vel_mps: f64,
    /// Own roll, pitch, yaw (rad).
    pub att_rad: f64,
    /// Relative yaw (rad).
    pub rel_yaw_rad: f64,
}

impl Default for InitialUncertainty {
    fn default() -> Self {
        Self { pos_m: 0.1, vel_mps: 0.2, att_rad: 0.02, rel_yaw_rad: 0.05 }
    }
}

impl InitialUncertainty {
    /// Diagonal initial covariance for `layout`.
    pub fn covariance(&self, layout: &EkfLayout) -> DMatrix<f64> {
        let mut d = DVector::zeros(layout.dim());
        let mut set = |i: usize, n: usize, s: f64| d.rows_mut(i, n).fill(s * s);
        if let Some(i) = layout.pos() {
            set(i, 3, self.pos_m);
        }
        set(layout.vel(), 3, self.vel_mps);
        set(layout.att(), 3, self.att_rad);
        for j in 0..layout.neighbours() {
            set(layout.rel_pos(j), 3, self.pos_m);
            set(layout.neighbour_vel(j), 3, self.vel_mps);
            set(layout.rel_yaw(j), 1, self.rel_yaw_rad);
        }
        DMatrix::from_diagonal(&d)
    }
}

/// Convenience: a vector's 3-block at `i`.
pub(crate) fn block3(x: &DVector<f64>, i: usize) -> Vec3 {
    x.fixed_rows::<3>(i).into_owned()
}
