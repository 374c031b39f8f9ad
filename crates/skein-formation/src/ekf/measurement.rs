//! Measurement models `z = h(x) + n`, `n ~ N(0, R)`, of the report's sensors (section 2,
//! Table 4.1), each with its Jacobian `H = d h / d x`.
//!
//! - optic flow + sonar: own velocity in the body frame, `R(t)^T v`;
//! - IMU attitude: `t` (roll, pitch, yaw);
//! - relative localisation of neighbour `j`: its position in the own body frame,
//!   `R(t)^T dx_j`, and the relative yaw `dpsi_j`;
//! - global localisation (leader): `x`.
//!
//! The gyro is not a measurement here: it drives the process model (see `process`).

use nalgebra::{DMatrix, DVector, Matrix3};
use skein_types::Vec3;

use super::EkfError;
use super::layout::{EkfLayout, SensorNoise, block3};
use crate::euler::{rotation_partials, rotation_world_from_body};

/// One linearised measurement model.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasurementModel {
    /// Predicted measurement `h(x)`.
    pub h: DVector<f64>,
    /// Jacobian `H = d h / d x`.
    pub jac: DMatrix<f64>,
    /// Noise covariance `R`.
    pub noise_cov: DMatrix<f64>,
    /// Rows that are angles (their innovations are wrapped).
    pub angle_rows: Vec<usize>,
}

/// Optic flow: `h = R(t)^T v`, noise `optic_flow_mps` per axis.
pub fn optic_flow(layout: &EkfLayout, noise: &SensorNoise, x: &DVector<f64>) -> MeasurementModel {
    let (h, jac) = body_frame_of(layout, x, layout.vel());
    MeasurementModel { h, jac, noise_cov: iso(3, noise.optic_flow_mps), angle_rows: Vec::new() }
}

/// IMU attitude: `h = t`, noise `attitude_rad` per angle.
pub fn attitude(layout: &EkfLayout, noise: &SensorNoise, x: &DVector<f64>) -> MeasurementModel {
    let mut jac = DMatrix::zeros(3, layout.dim());
    jac.fixed_view_mut::<3, 3>(0, layout.att()).copy_from(&Matrix3::identity());
    let h = DVector::from_column_slice(block3(x, layout.att()).as_slice());
    MeasurementModel { h, jac, noise_cov: iso(3, noise.attitude_rad), angle_rows: vec![0, 1, 2] }
}

/// Absolute position: `h = x`, noise `abs_pos_m` per axis. Only for layouts that hold `x`.
pub fn absolute_position(
    layout: &EkfLayout,
    noise: &SensorNoise,
    x: &DVector<f64>,
) -> Result<MeasurementModel, EkfError> {
    let p = layout.pos().ok_or(EkfError::NoAbsolutePosition)?;
    let mut jac = DMatrix::zeros(3, layout.dim());
    jac.fixed_view_mut::<3, 3>(0, p).copy_from(&Matrix3::identity());
    let h = DVector::from_column_slice(block3(x, p).as_slice());
    Ok(MeasurementModel { h, jac, noise_cov: iso(3, noise.abs_pos_m), angle_rows: Vec::new() })
}

/// Relative localisation of neighbour slot `j`: `h = [R(t)^T dx_j, dpsi_j]`, noise `rel_pos_m`
/// per axis and `rel_yaw_rad`.
pub fn neighbour(
    layout: &EkfLayout,
    noise: &SensorNoise,
    x: &DVector<f64>,
    j: usize,
) -> Result<MeasurementModel, EkfError> {
    if j >= layout.neighbours() {
        return Err(EkfError::UnknownNeighbour { slot: j, neighbours: layout.neighbours() });
    }
    let (hp, jp) = body_frame_of(layout, x, layout.rel_pos(j));
    let mut h = DVector::zeros(4);
    h.rows_mut(0, 3).copy_from(&hp);
    h[3] = x[layout.rel_yaw(j)];
    let mut jac = DMatrix::zeros(4, layout.dim());
    jac.rows_mut(0, 3).copy_from(&jp);
    jac[(3, layout.rel_yaw(j))] = 1.0;
    let mut r = iso(4, noise.rel_pos_m);
    r[(3, 3)] = noise.rel_yaw_rad.powi(2);
    Ok(MeasurementModel { h, jac, noise_cov: r, angle_rows: vec![3] })
}

/// A neighbour's velocity as its own message predicts it: `h = v_j` of slot `j`, noise `std_mps`
/// per axis.
pub fn shared_velocity(
    layout: &EkfLayout,
    x: &DVector<f64>,
    j: usize,
    std_mps: f64,
) -> Result<MeasurementModel, EkfError> {
    if j >= layout.neighbours() {
        return Err(EkfError::UnknownNeighbour { slot: j, neighbours: layout.neighbours() });
    }
    let i = layout.neighbour_vel(j);
    let mut jac = DMatrix::zeros(3, layout.dim());
    jac.fixed_view_mut::<3, 3>(0, i).copy_from(&Matrix3::identity());
    let h = DVector::from_column_slice(block3(x, i).as_slice());
    Ok(MeasurementModel { h, jac, noise_cov: iso(3, std_mps), angle_rows: Vec::new() })
}

/// `R(t)^T w` for the world vector `w` at `idx`, and its Jacobian (attitude and `w` columns).
fn body_frame_of(layout: &EkfLayout, x: &DVector<f64>, idx: usize) -> (DVector<f64>, DMatrix<f64>) {
    let att = block3(x, layout.att());
    let w: Vec3 = block3(x, idx);
    let rt = rotation_world_from_body(&att).transpose();
    let mut jac = DMatrix::zeros(3, layout.dim());
    for (k, dr) in rotation_partials(&att).iter().enumerate() {
        jac.fixed_view_mut::<3, 1>(0, layout.att() + k).copy_from(&(dr.transpose() * w));
    }
    jac.fixed_view_mut::<3, 3>(0, idx).copy_from(&rt);
    (DVector::from_column_slice((rt * w).as_slice()), jac)
}

fn iso(n: usize, sigma: f64) -> DMatrix<f64> {
    DMatrix::identity(n, n) * sigma.powi(2)
}
