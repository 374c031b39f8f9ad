//! Axis conventions of mocap systems, converted to our z-up world frame.
//!
//! OptiTrack Motive streams y-up by default (x, y up, z); it can be set to z-up, and Qualisys
//! and VRPN servers are usually z-up. A y-up frame is turned into z-up by the rotation of +90°
//! about x: `(x, y, z) -> (x, -z, y)`, applied to positions and to orientations alike.

use skein_types::{UnitQuaternion, Vec3};

/// Which axis of the mocap system points up.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// y up (OptiTrack Motive's default).
    Y,
    /// z up (our world; Motive's "Z up" option, Qualisys, most VRPN servers).
    #[default]
    Z,
}

impl UpAxis {
    /// The rotation from the mocap frame to our world frame.
    pub fn rotation(self) -> UnitQuaternion<f64> {
        match self {
            Self::Y => UnitQuaternion::from_axis_angle(&Vec3::x_axis(), std::f64::consts::FRAC_PI_2),
            Self::Z => UnitQuaternion::identity(),
        }
    }

    /// A position in the mocap frame, in our world frame.
    pub fn position(self, p: Vec3) -> Vec3 {
        match self {
            Self::Y => Vec3::new(p.x, -p.z, p.y),
            Self::Z => p,
        }
    }

    /// An orientation (body to mocap frame), as body to world.
    pub fn orientation(self, q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        self.rotation() * q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn y_up_positions_and_orientations_agree() {
        let p = Vec3::new(0.3, 1.2, -0.5); // 1.2 m up in Motive's y-up frame
        let w = UpAxis::Y.position(p);
        assert!((w - Vec3::new(0.3, 0.5, 1.2)).norm() < 1e-12, "{w:?}");
        assert!((UpAxis::Y.rotation() * p - w).norm() < 1e-12);
        // A body yawed 30° about Motive's up (y) is yawed 30° about our up (z).
        let q_m = UnitQuaternion::from_axis_angle(&Vec3::y_axis(), 30f64.to_radians());
        let q_w = UpAxis::Y.orientation(&q_m) * UpAxis::Y.rotation().inverse();
        assert!((q_w.euler_angles().2 - 30f64.to_radians()).abs() < 1e-12);
        assert_eq!(UpAxis::Z.position(p), p);
    }
}
