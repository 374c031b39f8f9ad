//! 6D bodies to and from poses in metres and quaternions (QTM's frame; axes are the caller's).

use skein_types::{UnitQuaternion, Vec3};

use super::Body6d;

/// Largest deviation of `RᵀR` from the identity accepted as a rotation (QTM's `f32` matrices
/// are orthonormal to about 1e-6).
const ORTHONORMAL_TOL: f64 = 1e-3;

impl Body6d {
    /// Position (m) and orientation (body to QTM's frame), or `None` when the body is not
    /// tracked (any NaN or infinity) or the matrix is not a rotation.
    pub fn pose(&self) -> Option<(Vec3, UnitQuaternion<f64>)> {
        if !self.position_mm.iter().chain(&self.rotation).all(|v| v.is_finite()) {
            return None;
        }
        let [x, y, z] = self.position_mm.map(|v| f64::from(v) / 1000.0);
        let r = self.rotation.map(f64::from);
        let cols = [Vec3::new(r[0], r[1], r[2]), Vec3::new(r[3], r[4], r[5]), Vec3::new(r[6], r[7], r[8])];
        if !is_rotation(&cols) {
            return None;
        }
        let mut q = UnitQuaternion::from_basis_unchecked(&cols);
        q.renormalize();
        q.coords.iter().all(|v| v.is_finite()).then_some((Vec3::new(x, y, z), q))
    }

    /// The body at `pos_m` (m) with orientation `q` (body to QTM's frame), in QTM's units.
    pub fn from_pose(pos_m: &Vec3, q: &UnitQuaternion<f64>) -> Self {
        let m = q.to_rotation_matrix();
        let m = m.matrix();
        let mut rotation = [0.0; 9];
        for (i, v) in rotation.iter_mut().enumerate() {
            *v = m[(i % 3, i / 3)] as f32;
        }
        Self { position_mm: [pos_m.x, pos_m.y, pos_m.z].map(|v| (v * 1000.0) as f32), rotation }
    }
}

/// Columns orthonormal and right-handed, within [`ORTHONORMAL_TOL`].
fn is_rotation(cols: &[Vec3; 3]) -> bool {
    let ok = |a: f64, b: f64| (a - b).abs() <= ORTHONORMAL_TOL;
    let unit = cols.iter().all(|c| ok(c.norm_squared(), 1.0));
    let orthogonal = ok(cols[0].dot(&cols[1]), 0.0) && ok(cols[0].dot(&cols[2]), 0.0) && ok(cols[1].dot(&cols[2]), 0.0);
    unit && orthogonal && ok(cols[0].cross(&cols[1]).dot(&cols[2]), 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_and_nan() {
        let b = Body6d { position_mm: [1000.0, -2000.0, 500.0], rotation: [1., 0., 0., 0., 1., 0., 0., 0., 1.] };
        let (p, q) = b.pose().unwrap_or_else(|| panic!("tracked"));
        assert!((p - Vec3::new(1.0, -2.0, 0.5)).norm() < 1e-9);
        assert!(q.angle() < 1e-9);
        assert!(Body6d::UNTRACKED.pose().is_none());
        let skew = Body6d { rotation: [2., 0., 0., 0., 1., 0., 0., 0., 1.], ..b };
        assert!(skew.pose().is_none());
    }

    #[test]
    fn column_major_yaw() {
        // Yaw +90° about z: the body's x axis points along global +y, so column 0 is (0, 1, 0).
        let b = Body6d { position_mm: [0.0; 3], rotation: [0., 1., 0., -1., 0., 0., 0., 0., 1.] };
        let (_, q) = b.pose().unwrap_or_else(|| panic!("tracked"));
        assert!((q.euler_angles().2 - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        let again = Body6d::from_pose(&Vec3::zeros(), &q);
        for (a, e) in again.rotation.iter().zip(&b.rotation) {
            assert!((a - e).abs() < 1e-6);
        }
    }
}
