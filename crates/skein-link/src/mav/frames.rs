//! Frame conversions between skein's world (z-up ENU, bodies FLU) and MAVLink's local frames
//! (NED, bodies FRD).
//!
//! - Vectors: ENU (x east, y north, z up) -> NED (x north, y east, z down) is
//!   `(x, y, z) -> (y, x, -z)`; the map is its own inverse.
//! - Bodies: FLU (forward, left, up) -> FRD (forward, right, down) is `(x, y, z) -> (x, -y, -z)`.
//! - Yaw: ENU yaw is counter-clockwise from east about up; NED yaw is clockwise from north about
//!   down: `yaw_ned = pi/2 - yaw_enu` (again its own inverse), wrapped to (-pi, pi].
//! - Attitude `q_world_body`: `q_ned_frd = q_ned_enu * q_enu_flu * q_flu_frd`, where both fixed
//!   rotations are half turns (about (1, 1, 0)/sqrt 2 and about x).

use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_2, PI, TAU};

use skein_types::{UnitQuaternion, Vec3};

/// ENU vector to NED: `(x, y, z) -> (y, x, -z)`.
pub fn enu_to_ned(v: Vec3) -> Vec3 {
    Vec3::new(v.y, v.x, -v.z)
}

/// NED vector to ENU: `(x, y, z) -> (y, x, -z)` (the same swap; it is an involution).
pub fn ned_to_enu(v: Vec3) -> Vec3 {
    Vec3::new(v.y, v.x, -v.z)
}

/// Wrap an angle (rad) to (-pi, pi]. Non-finite input is returned unchanged.
pub fn wrap_angle(a: f64) -> f64 {
    if !a.is_finite() {
        return a;
    }
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

/// ENU yaw (counter-clockwise from east) to NED yaw (clockwise from north), wrapped to (-pi, pi].
pub fn enu_yaw_to_ned(yaw_enu: f64) -> f64 {
    wrap_angle(FRAC_PI_2 - yaw_enu)
}

/// NED yaw (clockwise from north) to ENU yaw (counter-clockwise from east), wrapped to (-pi, pi].
pub fn ned_yaw_to_enu(yaw_ned: f64) -> f64 {
    wrap_angle(FRAC_PI_2 - yaw_ned)
}

/// Unit quaternion from MAVLink's order (w, x, y, z), normalised. `None` when a component is
/// not finite or the norm is (close to) zero.
pub fn quat_from_wxyz(w: f64, x: f64, y: f64, z: f64) -> Option<UnitQuaternion<f64>> {
    if ![w, x, y, z].iter().all(|c| c.is_finite()) {
        return None;
    }
    let mut q = UnitQuaternion::<f64>::identity().into_inner();
    q.w = w;
    q.i = x;
    q.j = y;
    q.k = z;
    UnitQuaternion::try_new(q, 1e-9)
}

/// The components of `q` in MAVLink's order (w, x, y, z).
pub fn quat_to_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// Rotation taking ENU coordinates to NED: a half turn about (1, 1, 0)/sqrt 2.
fn q_ned_enu() -> UnitQuaternion<f64> {
    quat_from_wxyz(0.0, FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0).unwrap_or_else(UnitQuaternion::identity)
}

/// Rotation taking FRD body coordinates to FLU: a half turn about x.
fn q_flu_frd() -> UnitQuaternion<f64> {
    quat_from_wxyz(0.0, 1.0, 0.0, 0.0).unwrap_or_else(UnitQuaternion::identity)
}

/// Attitude of an FLU body in the ENU world to the attitude of the same body as FRD in NED.
pub fn quat_enu_flu_to_ned_frd(q_enu_flu: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    q_ned_enu() * q_enu_flu * q_flu_frd()
}

/// Attitude of an FRD body in NED to the attitude of the same body as FLU in the ENU world.
pub fn quat_ned_frd_to_enu_flu(q_ned_frd: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    q_ned_enu().inverse() * q_ned_frd * q_flu_frd().inverse()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn vectors_both_directions() {
        let east = Vec3::new(1.0, 0.0, 0.0);
        let north = Vec3::new(0.0, 1.0, 0.0);
        let up = Vec3::new(0.0, 0.0, 1.0);
        assert_eq!(enu_to_ned(east), Vec3::new(0.0, 1.0, 0.0)); // NED y = east
        assert_eq!(enu_to_ned(north), Vec3::new(1.0, 0.0, 0.0)); // NED x = north
        assert_eq!(enu_to_ned(up), Vec3::new(0.0, 0.0, -1.0)); // NED z = down
        assert_eq!(ned_to_enu(Vec3::new(1.0, 0.0, 0.0)), north);
        assert_eq!(ned_to_enu(Vec3::new(0.0, 1.0, 0.0)), east);
        assert_eq!(ned_to_enu(Vec3::new(0.0, 0.0, 1.0)), -up);
        let v = Vec3::new(1.5, -2.0, 3.25);
        assert_eq!(ned_to_enu(enu_to_ned(v)), v);
        assert_eq!(enu_to_ned(ned_to_enu(v)), v);
    }

    #[test]
    fn yaw_both_directions() {
        // Facing east: ENU 0, NED +90 deg. Facing north: ENU +90, NED 0. West: ENU 180, NED -90.
        assert!(close(enu_yaw_to_ned(0.0), FRAC_PI_2));
        assert!(close(enu_yaw_to_ned(FRAC_PI_2), 0.0));
        assert!(close(enu_yaw_to_ned(PI), -FRAC_PI_2));
        assert!(close(ned_yaw_to_enu(0.0), FRAC_PI_2));
        assert!(close(ned_yaw_to_enu(FRAC_PI_2), 0.0));
        assert!(close(ned_yaw_to_enu(-FRAC_PI_2), PI));
        for i in -20..=20 {
            let y = f64::from(i) * 0.3;
            assert!(close(wrap_angle(ned_yaw_to_enu(enu_yaw_to_ned(y)) - y), 0.0));
        }
    }

    #[test]
    fn wrap_range() {
        assert!(close(wrap_angle(PI), PI));
        assert!(close(wrap_angle(-PI), PI));
        assert!(close(wrap_angle(3.0 * PI), PI));
        assert!(close(wrap_angle(0.5), 0.5));
        assert!(wrap_angle(f64::NAN).is_nan());
    }

    #[test]
    fn quaternion_identity_and_yaw() {
        // An FLU body aligned with ENU faces east: in NED/FRD that is roll 0, pitch 0, yaw +90 deg.
        let q = quat_enu_flu_to_ned_frd(&UnitQuaternion::identity());
        let (r, p, y) = q.euler_angles();
        assert!(close(r, 0.0) && close(p, 0.0) && close(y, FRAC_PI_2), "{r} {p} {y}");
        // Any ENU yaw maps to the NED yaw given by enu_yaw_to_ned.
        for i in -10..=10 {
            let yaw = f64::from(i) * 0.31;
            let q = quat_enu_flu_to_ned_frd(&UnitQuaternion::from_euler_angles(0.0, 0.0, yaw));
            let (_, _, y) = q.euler_angles();
            assert!(close(wrap_angle(y - enu_yaw_to_ned(yaw)), 0.0));
        }
        // FRD identity in NED faces north: ENU yaw +90 deg.
        let q = quat_ned_frd_to_enu_flu(&UnitQuaternion::identity());
        let (r, p, y) = q.euler_angles();
        assert!(close(r, 0.0) && close(p, 0.0) && close(y, FRAC_PI_2));
    }

    #[test]
    fn quaternion_rotates_vectors_consistently() {
        // Rotating a body vector then converting == converting then rotating.
        let q_enu_flu = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let q_ned_frd = quat_enu_flu_to_ned_frd(&q_enu_flu);
        let v_flu = Vec3::new(0.4, -1.2, 2.0);
        let v_frd = Vec3::new(v_flu.x, -v_flu.y, -v_flu.z);
        let a = enu_to_ned(q_enu_flu * v_flu);
        let b = q_ned_frd * v_frd;
        assert!((a - b).norm() < 1e-12);
        // Both directions round trip.
        let back = quat_ned_frd_to_enu_flu(&q_ned_frd);
        assert!(back.angle_to(&q_enu_flu) < 1e-12);
        // And the fixed rotations are what the module docs say.
        let e = Vec3::new(1.0, 2.0, 3.0);
        assert!((q_ned_enu() * e - enu_to_ned(e)).norm() < 1e-12);
        assert!((q_flu_frd() * e - Vec3::new(1.0, -2.0, -3.0)).norm() < 1e-12);
    }

    #[test]
    fn wxyz_helpers() {
        let q = quat_from_wxyz(2.0, 0.0, 0.0, 0.0).unwrap();
        assert_eq!(quat_to_wxyz(&q), [1.0, 0.0, 0.0, 0.0]);
        assert!(quat_from_wxyz(f64::NAN, 0.0, 0.0, 0.0).is_none());
        assert!(quat_from_wxyz(0.0, 0.0, 0.0, 0.0).is_none());
    }
}
