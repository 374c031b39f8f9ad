//! The EKF's discrete process model.
//!
//! Inputs over a step of `dt`: the commanded thrust `F` (the MPC's own output, eq. 3.2) and
//! one gyro reading `w_m` (body rates). With `a = g + (F/m) R(t) e3` (eq. 2.2 / 2.3):
//!
//! ```text
//! t+     = t + dt T(t) w_m                         (eq. 2.2, T the Euler-rate matrix)
//! x+     = x + dt v + dt^2/2 a                     (leader only)
//! v+     = v + dt a
//! dx_j+  = dx_j + dt (v_j - v) - dt^2/2 a          (eq. 3.3, neighbour acceleration unknown)
//! v_j+   = v_j                                     (random walk)
//! dpsi_j+ = dpsi_j - dt [T(t) w_m]_yaw              (neighbour yaw rate unknown)
//! ```
//!
//! Noise: the gyro's (its reading enters `t` and `dpsi_j` through `dt T`); white accelerations
//! of the agent (`accel_psd_m2_s3`) and of each neighbour (`neighbour_accel_psd_m2_s3`) integrated exactly
//! over the step (`q dt^3/3`, `q dt^2/2`, `q dt`); a white neighbour yaw rate
//! (`neighbour_yaw_rate_psd_rad2_s`).

use nalgebra::{DMatrix, DVector, Matrix3};
use skein_types::Vec3;

use super::EkfError;
use super::layout::{EkfLayout, EkfParams, block3};
use crate::euler::{body_z_partials, body_z_world, euler_rate_matrix, euler_rates_partials, wrap_angle_rad};

/// The process inputs of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessInput {
    /// Commanded collective thrust (N).
    pub thrust_n: f64,
    /// Gyro reading, body rates (rad/s), standing for the step's mean rate (e.g. the average of
    /// the IMU samples since the last step), with the noise of one reading (Table 4.1).
    pub gyro_rad_s: Vec3,
}

/// Mean propagation `x+ = f(x, input)`; angles wrapped. Fails at gimbal lock.
pub fn propagate(
    layout: &EkfLayout,
    params: &EkfParams,
    x: &DVector<f64>,
    input: &ProcessInput,
    dt_s: f64,
) -> Result<DVector<f64>, EkfError> {
    let att = block3(x, layout.att());
    let t = euler_rate_matrix(&att).ok_or(EkfError::GimbalLock)?;
    let euler_rates = t * input.gyro_rad_s;
    let acc = acceleration(params, &att, input.thrust_n);
    let vel = block3(x, layout.vel());
    let mut out = x.clone();
    if let Some(i) = layout.pos() {
        out.fixed_rows_mut::<3>(i).copy_from(&(block3(x, i) + vel * dt_s + acc * (0.5 * dt_s * dt_s)));
    }
    out.fixed_rows_mut::<3>(layout.vel()).copy_from(&(vel + acc * dt_s));
    let mut att_next = att + euler_rates * dt_s;
    att_next.z = wrap_angle_rad(att_next.z);
    out.fixed_rows_mut::<3>(layout.att()).copy_from(&att_next);
    for j in 0..layout.neighbours() {
        let (r, vj) = (layout.rel_pos(j), block3(x, layout.neighbour_vel(j)));
        out.fixed_rows_mut::<3>(r).copy_from(&(block3(x, r) + (vj - vel) * dt_s - acc * (0.5 * dt_s * dt_s)));
        let y = layout.rel_yaw(j);
        out[y] = wrap_angle_rad(x[y] - dt_s * euler_rates.z);
    }
    Ok(out)
}

/// Jacobian `F = d f / d x` of [`propagate`] at `x`.
pub fn jacobian(
    layout: &EkfLayout,
    params: &EkfParams,
    x: &DVector<f64>,
    input: &ProcessInput,
    dt_s: f64,
) -> Result<DMatrix<f64>, EkfError> {
    let att = block3(x, layout.att());
    let d_rates = euler_rates_partials(&att, &input.gyro_rad_s).ok_or(EkfError::GimbalLock)?;
    let d_acc = body_z_partials(&att) * (input.thrust_n / params.mass_kg);
    let (v, a) = (layout.vel(), layout.att());
    let mut f = DMatrix::identity(layout.dim(), layout.dim());
    let i3 = Matrix3::identity();
    if let Some(p) = layout.pos() {
        f.fixed_view_mut::<3, 3>(p, v).copy_from(&(i3 * dt_s));
        f.fixed_view_mut::<3, 3>(p, a).copy_from(&(d_acc * (0.5 * dt_s * dt_s)));
    }
    f.fixed_view_mut::<3, 3>(v, a).copy_from(&(d_acc * dt_s));
    f.fixed_view_mut::<3, 3>(a, a).copy_from(&(i3 + d_rates * dt_s));
    for j in 0..layout.neighbours() {
        let r = layout.rel_pos(j);
        f.fixed_view_mut::<3, 3>(r, v).copy_from(&(-i3 * dt_s));
        f.fixed_view_mut::<3, 3>(r, a).copy_from(&(-d_acc * (0.5 * dt_s * dt_s)));
        f.fixed_view_mut::<3, 3>(r, layout.neighbour_vel(j)).copy_from(&(i3 * dt_s));
        let y = layout.rel_yaw(j);
        for c in 0..3 {
            f[(y, a + c)] = -dt_s * d_rates[(2, c)];
        }
    }
    Ok(f)
}

/// Discrete process noise covariance `Q` of one step at `x` (see the module doc).
pub fn process_noise(
    layout: &EkfLayout,
    params: &EkfParams,
    x: &DVector<f64>,
    dt_s: f64,
) -> Result<DMatrix<f64>, EkfError> {
    let n = layout.dim();
    let mut q = DMatrix::zeros(n, n);
    // Gyro noise through dt T: into the attitude and (negated yaw row) every relative yaw.
    let t = euler_rate_matrix(&block3(x, layout.att())).ok_or(EkfError::GimbalLock)?;
    let mut g = DMatrix::zeros(n, 3);
    g.fixed_view_mut::<3, 3>(layout.att(), 0).copy_from(&(t * dt_s));
    for j in 0..layout.neighbours() {
        for c in 0..3 {
            g[(layout.rel_yaw(j), c)] = -dt_s * t[(2, c)];
        }
    }
    let sg2 = params.noise.gyro_rad_s.powi(2);
    q += &g * g.transpose() * sg2;
    // Integrated white accelerations: (position-like index, sign) pairs and their velocity.
    let own: Vec<(usize, f64)> = layout
        .pos()
        .map(|p| (p, 1.0))
        .into_iter()
        .chain((0..layout.neighbours()).map(|j| (layout.rel_pos(j), -1.0)))
        .collect();
    add_integrated_accel(&mut q, &own, layout.vel(), params.accel_psd_m2_s3, dt_s);
    for j in 0..layout.neighbours() {
        add_integrated_accel(
            &mut q,
            &[(layout.rel_pos(j), 1.0)],
            layout.neighbour_vel(j),
            params.neighbour_accel_psd_m2_s3,
            dt_s,
        );
        q[(layout.rel_yaw(j), layout.rel_yaw(j))] += params.neighbour_yaw_rate_psd_rad2_s * dt_s;
    }
    Ok(q)
}

/// Covariance of a white acceleration of density `psd` integrated over `dt_s` into a velocity
/// block `vel` and position-like blocks `positions` (index, sign), per axis.
fn add_integrated_accel(q: &mut DMatrix<f64>, positions: &[(usize, f64)], vel: usize, psd: f64, dt_s: f64) {
    let (d1, d2, d3) = (dt_s, dt_s * dt_s / 2.0, dt_s.powi(3) / 3.0);
    for axis in 0..3 {
        q[(vel + axis, vel + axis)] += psd * d1;
        for &(pa, sa) in positions {
            q[(pa + axis, vel + axis)] += sa * psd * d2;
            q[(vel + axis, pa + axis)] += sa * psd * d2;
            for &(pb, sb) in positions {
                q[(pa + axis, pb + axis)] += sa * sb * psd * d3;
            }
        }
    }
}

fn acceleration(params: &EkfParams, att: &Vec3, thrust_n: f64) -> Vec3 {
    Vec3::new(0.0, 0.0, -params.g_mps2) + body_z_world(att) * (thrust_n / params.mass_kg)
}
