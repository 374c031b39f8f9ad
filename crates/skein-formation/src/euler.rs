//! ZYX Euler angles (roll, pitch, yaw) and their derivatives.
//!
//! The attitude `t` of eq. 2.1 is stored as `att_rad = [roll, pitch, yaw]` and composes as
//! `R_b^n = Rz(yaw) Ry(pitch) Rx(roll)` (body to world, z-up world, body x forward, z up).
//! Positive pitch tilts the thrust towards +x, positive roll towards -y.

use nalgebra::Matrix3;
use skein_types::Vec3;

/// `cos(pitch)` below which the Euler-rate matrix `T` of eq. 2.2 is treated as singular.
pub const GIMBAL_LOCK_COS: f64 = 1e-3;

/// Rotation `R_b^n` from body to world (eq. 2.2) for `att_rad = [roll, pitch, yaw]`.
pub fn rotation_world_from_body(att_rad: &Vec3) -> Matrix3<f64> {
    let [rx, ry, rz] = axis_rotations(att_rad);
    rz * ry * rx
}

/// Partial derivatives `[dR/droll, dR/dpitch, dR/dyaw]` of [`rotation_world_from_body`].
pub fn rotation_partials(att_rad: &Vec3) -> [Matrix3<f64>; 3] {
    let [rx, ry, rz] = axis_rotations(att_rad);
    let (sr, cr) = att_rad.x.sin_cos();
    let (sp, cp) = att_rad.y.sin_cos();
    let (sy, cy) = att_rad.z.sin_cos();
    let drx = Matrix3::new(0.0, 0.0, 0.0, 0.0, -sr, -cr, 0.0, cr, -sr);
    let dry = Matrix3::new(-sp, 0.0, cp, 0.0, 0.0, 0.0, -cp, 0.0, -sp);
    let drz = Matrix3::new(-sy, -cy, 0.0, cy, -sy, 0.0, 0.0, 0.0, 0.0);
    [rz * ry * drx, rz * dry * rx, drz * ry * rx]
}

/// The body z axis in the world frame, `R_b^n e3`: the direction of the thrust `F` of eq. 2.2.
pub fn body_z_world(att_rad: &Vec3) -> Vec3 {
    let (sr, cr) = att_rad.x.sin_cos();
    let (sp, cp) = att_rad.y.sin_cos();
    let (sy, cy) = att_rad.z.sin_cos();
    Vec3::new(cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)
}

/// Jacobian of [`body_z_world`] with respect to `[roll, pitch, yaw]` (columns).
pub fn body_z_partials(att_rad: &Vec3) -> Matrix3<f64> {
    let (sr, cr) = att_rad.x.sin_cos();
    let (sp, cp) = att_rad.y.sin_cos();
    let (sy, cy) = att_rad.z.sin_cos();
    Matrix3::new(
        -cy * sp * sr + sy * cr,
        cy * cp * cr,
        -sy * sp * cr + cy * sr,
        -sy * sp * sr - cy * cr,
        sy * cp * cr,
        cy * sp * cr + sy * sr,
        -cp * sr,
        -sp * cr,
        0.0,
    )
}

/// The angular transformation matrix `T` of eq. 2.2 (`t' = T w`, `w` body rates), or `None`
/// when `|cos(pitch)| < GIMBAL_LOCK_COS`.
pub fn euler_rate_matrix(att_rad: &Vec3) -> Option<Matrix3<f64>> {
    let (sr, cr) = att_rad.x.sin_cos();
    let (sp, cp) = att_rad.y.sin_cos();
    if cp.abs() < GIMBAL_LOCK_COS {
        return None;
    }
    let tp = sp / cp;
    Some(Matrix3::new(1.0, sr * tp, cr * tp, 0.0, cr, -sr, 0.0, sr / cp, cr / cp))
}

/// Jacobian `d(T(att) w)/d att` (columns roll, pitch, yaw) for fixed body rates `w`; `None` at
/// gimbal lock like [`euler_rate_matrix`].
pub fn euler_rates_partials(att_rad: &Vec3, rate_body_rad_s: &Vec3) -> Option<Matrix3<f64>> {
    let (sr, cr) = att_rad.x.sin_cos();
    let (sp, cp) = att_rad.y.sin_cos();
    if cp.abs() < GIMBAL_LOCK_COS {
        return None;
    }
    let (q, r) = (rate_body_rad_s.y, rate_body_rad_s.z);
    let tp = sp / cp;
    let a = sr * q + cr * r;
    let da = cr * q - sr * r;
    let c2 = cp * cp;
    Some(Matrix3::new(da * tp, a / c2, 0.0, -sr * q - cr * r, 0.0, 0.0, da / cp, a * sp / c2, 0.0))
}

/// Wrap an angle to `(-pi, pi]`.
pub fn wrap_angle_rad(a_rad: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let w = a_rad - two_pi * ((a_rad + std::f64::consts::PI) / two_pi).floor();
    if w <= -std::f64::consts::PI { w + two_pi } else { w }
}

fn axis_rotations(att_rad: &Vec3) -> [Matrix3<f64>; 3] {
    let (sr, cr) = att_rad.x.sin_cos();
    let (sp, cp) = att_rad.y.sin_cos();
    let (sy, cy) = att_rad.z.sin_cos();
    [
        Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr),
        Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp),
        Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    const ATT: [f64; 3] = [0.3, -0.4, 1.2];

    fn fd_columns(f: impl Fn(&Vec3) -> Vec3, at: &Vec3) -> Matrix3<f64> {
        let h = 1e-6;
        let mut m = Matrix3::zeros();
        for k in 0..3 {
            let (mut p, mut n) = (*at, *at);
            p[k] += h;
            n[k] -= h;
            m.set_column(k, &((f(&p) - f(&n)) / (2.0 * h)));
        }
        m
    }

    #[test]
    fn body_z_is_third_column_and_partials_match_finite_differences() {
        let att = Vec3::from(ATT);
        let r = rotation_world_from_body(&att);
        assert!((r.column(2) - body_z_world(&att)).norm() < 1e-15);
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-14);
        assert!((body_z_partials(&att) - fd_columns(body_z_world, &att)).norm() < 1e-8);
        let parts = rotation_partials(&att);
        for (k, part) in parts.iter().enumerate() {
            let mut col = Matrix3::zeros();
            for c in 0..3 {
                let f = |a: &Vec3| rotation_world_from_body(a).column(c).into_owned();
                col.set_column(c, &fd_columns(f, &att).column(k));
            }
            assert!((part - col).norm() < 1e-8, "dR/d{k}");
        }
    }

    #[test]
    fn euler_rate_partials_match_finite_differences() {
        let att = Vec3::from(ATT);
        let w = Vec3::new(0.5, -1.0, 2.0);
        let f = |a: &Vec3| euler_rate_matrix(a).map(|t| t * w).unwrap_or_else(Vec3::zeros);
        let analytic = euler_rates_partials(&att, &w).unwrap();
        assert!((analytic - fd_columns(f, &att)).norm() < 1e-7);
        assert!(euler_rate_matrix(&Vec3::new(0.0, std::f64::consts::FRAC_PI_2, 0.0)).is_none());
    }

    #[test]
    fn positive_pitch_tilts_thrust_forward_and_roll_to_minus_y() {
        assert!(body_z_world(&Vec3::new(0.0, 0.2, 0.0)).x > 0.19);
        assert!(body_z_world(&Vec3::new(0.2, 0.0, 0.0)).y < -0.19);
    }

    #[test]
    fn wrap_angle_stays_in_half_open_interval() {
        use std::f64::consts::PI;
        assert!((wrap_angle_rad(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle_rad(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle_rad(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap_angle_rad(7.0) - (7.0 - 2.0 * PI)).abs() < 1e-12);
    }
}
