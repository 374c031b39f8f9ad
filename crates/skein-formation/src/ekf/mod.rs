//! One extended Kalman filter per agent (section 2, Figure 2.1), fusing the report's sensors
//! with the noise of Table 4.1.
//!
//! State: [`EkfLayout`] (eq. 3.1 plus neighbour velocities and relative yaws). Process model:
//! [`process`] (commanded thrust and gyro as inputs). Measurements: [`measurement`]. Updates use
//! the Joseph form and return the normalised innovation squared (NIS) for consistency checks.

pub mod layout;
pub mod measurement;
pub mod process;
pub mod sensors;

use nalgebra::{DMatrix, DVector};
use skein_types::Vec3;

use crate::euler::wrap_angle_rad;
use crate::model::{FollowerState, LeaderState};
use layout::block3;
pub use layout::{EkfLayout, EkfParams, InitialUncertainty, SensorNoise};
pub use measurement::MeasurementModel;
pub use process::ProcessInput;
pub use sensors::{RelativeMeasurement, SensorSim};

/// Errors of the EKF.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EkfError {
    /// Initial state or covariance of the wrong size.
    #[error("dimension mismatch: layout has {expected} states, got {got}")]
    Dimension {
        /// Layout dimension.
        expected: usize,
        /// Given dimension.
        got: usize,
    },
    /// A neighbour slot the layout does not have.
    #[error("neighbour slot {slot} out of range ({neighbours} neighbours)")]
    UnknownNeighbour {
        /// Requested slot.
        slot: usize,
        /// Slots in the layout.
        neighbours: usize,
    },
    /// An absolute fix for a layout without absolute position (a follower).
    #[error("this agent's state has no absolute position")]
    NoAbsolutePosition,
    /// Pitch reached 90 degrees: the Euler-rate matrix is singular.
    #[error("gimbal lock")]
    GimbalLock,
    /// Innovation covariance not positive definite (or a non-finite value).
    #[error("innovation covariance not positive definite")]
    NotPositiveDefinite,
    /// A non-finite input (named).
    #[error("non-finite {0}")]
    NonFinite(&'static str),
}

/// Outcome of one measurement update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation {
    /// Normalised innovation squared `y^T S^-1 y`.
    pub nis: f64,
    /// Measurement dimension (the NIS is chi-square with this many degrees of freedom).
    pub dim: usize,
}

/// The filter of one agent.
#[derive(Debug, Clone, PartialEq)]
pub struct Ekf {
    layout: EkfLayout,
    params: EkfParams,
    x: DVector<f64>,
    p: DMatrix<f64>,
}

impl Ekf {
    /// A filter with initial mean `x0` and covariance `p0` (sizes must match the layout).
    pub fn new(layout: EkfLayout, params: EkfParams, x0: DVector<f64>, p0: DMatrix<f64>) -> Result<Self, EkfError> {
        let n = layout.dim();
        if x0.len() != n || p0.nrows() != n || p0.ncols() != n {
            return Err(EkfError::Dimension { expected: n, got: if x0.len() != n { x0.len() } else { p0.nrows() } });
        }
        if x0.iter().chain(p0.iter()).any(|v| !v.is_finite()) {
            return Err(EkfError::NonFinite("initial state"));
        }
        Ok(Self { layout, params, x: x0, p: p0 })
    }

    /// The layout.
    pub fn layout(&self) -> &EkfLayout {
        &self.layout
    }
    /// The parameters.
    pub fn params(&self) -> &EkfParams {
        &self.params
    }
    /// State mean.
    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }
    /// State covariance.
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// Time update over `dt_s` with the commanded thrust and a gyro reading.
    pub fn predict(&mut self, input: &ProcessInput, dt_s: f64) -> Result<(), EkfError> {
        if !(input.thrust_n.is_finite() && skein_types::all_finite(&input.gyro_rad_s) && dt_s.is_finite()) {
            return Err(EkfError::NonFinite("process input"));
        }
        let f = process::jacobian(&self.layout, &self.params, &self.x, input, dt_s)?;
        let q = process::process_noise(&self.layout, &self.params, &self.x, dt_s)?;
        self.x = process::propagate(&self.layout, &self.params, &self.x, input, dt_s)?;
        self.p = &f * &self.p * f.transpose() + q;
        self.symmetrise();
        Ok(())
    }

    /// Optic-flow update with a body-frame velocity reading (m/s).
    pub fn update_optic_flow(&mut self, vel_body_mps: &Vec3) -> Result<Innovation, EkfError> {
        let m = measurement::optic_flow(&self.layout, &self.params.noise, &self.x);
        self.update(&m, &DVector::from_column_slice(vel_body_mps.as_slice()))
    }

    /// IMU attitude update (roll, pitch, yaw in rad).
    pub fn update_attitude(&mut self, att_rad: &Vec3) -> Result<Innovation, EkfError> {
        let m = measurement::attitude(&self.layout, &self.params.noise, &self.x);
        self.update(&m, &DVector::from_column_slice(att_rad.as_slice()))
    }

    /// Absolute position update (leader).
    pub fn update_absolute_position(&mut self, pos_world: &Vec3) -> Result<Innovation, EkfError> {
        let m = measurement::absolute_position(&self.layout, &self.params.noise, &self.x)?;
        self.update(&m, &DVector::from_column_slice(pos_world.as_slice()))
    }

    /// Relative-localisation update of neighbour slot `j`.
    pub fn update_neighbour(&mut self, j: usize, z: &RelativeMeasurement) -> Result<Innovation, EkfError> {
        let m = measurement::neighbour(&self.layout, &self.params.noise, &self.x, j)?;
        let zv =
            DVector::from_column_slice(&[z.rel_pos_body_m.x, z.rel_pos_body_m.y, z.rel_pos_body_m.z, z.rel_yaw_rad]);
        self.update(&m, &zv)
    }

    /// Update neighbour slot `j`'s velocity with what its own message predicts for now.
    /// A noise that is not positive and finite is refused.
    pub fn update_shared_velocity(&mut self, j: usize, vel_world: &Vec3, std_mps: f64) -> Result<Innovation, EkfError> {
        if !(std_mps.is_finite() && std_mps > 0.0) {
            return Err(EkfError::NonFinite("shared velocity noise"));
        }
        let m = measurement::shared_velocity(&self.layout, &self.x, j, std_mps)?;
        self.update(&m, &DVector::from_column_slice(vel_world.as_slice()))
    }

    /// Generic EKF update with measurement `z` under model `m` (Joseph form).
    pub fn update(&mut self, m: &MeasurementModel, z: &DVector<f64>) -> Result<Innovation, EkfError> {
        if z.len() != m.h.len() {
            return Err(EkfError::Dimension { expected: m.h.len(), got: z.len() });
        }
        if z.iter().any(|v| !v.is_finite()) {
            return Err(EkfError::NonFinite("measurement"));
        }
        let mut y = z - &m.h;
        for &r in &m.angle_rows {
            y[r] = wrap_angle_rad(y[r]);
        }
        let pht = &self.p * m.jac.transpose();
        let s = &m.jac * &pht + &m.noise_cov;
        let chol = s.clone().cholesky().ok_or(EkfError::NotPositiveDefinite)?;
        let nis = y.dot(&chol.solve(&y));
        // K = P H^T S^-1, via S K^T = H P.
        let k = chol.solve(&pht.transpose()).transpose();
        let ikh = DMatrix::identity(self.layout.dim(), self.layout.dim()) - &k * &m.jac;
        self.x += &k * y;
        for i in self.layout.angle_indices() {
            self.x[i] = wrap_angle_rad(self.x[i]);
        }
        self.p = &ikh * &self.p * ikh.transpose() + &k * &m.noise_cov * k.transpose();
        self.symmetrise();
        Ok(Innovation { nis, dim: z.len() })
    }

    /// Own velocity estimate (m/s).
    pub fn vel_world(&self) -> Vec3 {
        block3(&self.x, self.layout.vel())
    }
    /// Own attitude estimate (rad).
    pub fn att_rad(&self) -> Vec3 {
        block3(&self.x, self.layout.att())
    }
    /// Absolute position estimate, if the layout has one (m).
    pub fn pos_world(&self) -> Option<Vec3> {
        self.layout.pos().map(|i| block3(&self.x, i))
    }
    /// Relative position `x_j - x` of neighbour slot `j` (m).
    pub fn rel_pos_world(&self, j: usize) -> Option<Vec3> {
        (j < self.layout.neighbours()).then(|| block3(&self.x, self.layout.rel_pos(j)))
    }
    /// Velocity estimate of neighbour slot `j` (m/s), what the decentralised MPC extrapolates.
    pub fn neighbour_vel_world(&self, j: usize) -> Option<Vec3> {
        (j < self.layout.neighbours()).then(|| block3(&self.x, self.layout.neighbour_vel(j)))
    }
    /// Relative yaw `psi_j - psi` of neighbour slot `j` (rad).
    pub fn rel_yaw_rad(&self, j: usize) -> Option<f64> {
        (j < self.layout.neighbours()).then(|| self.x[self.layout.rel_yaw(j)])
    }

    /// `xi'_L[k]` of eq. 3.5 for the leader's MPC, if the layout has an absolute position.
    pub fn leader_mpc_state(&self) -> Option<LeaderState> {
        Some(LeaderState { pos_world: self.pos_world()?, vel_world: self.vel_world(), att_rad: self.att_rad() })
    }
    /// `xi'_f[k]` of eq. 3.5 for a follower's MPC: `[v, t, dx_j...]` (eq. 3.1).
    pub fn follower_mpc_state(&self) -> FollowerState {
        FollowerState {
            vel_world: self.vel_world(),
            att_rad: self.att_rad(),
            rel_pos_world: (0..self.layout.neighbours()).map(|j| block3(&self.x, self.layout.rel_pos(j))).collect(),
        }
    }

    fn symmetrise(&mut self) {
        self.p = (&self.p + self.p.transpose()) * 0.5;
    }
}
