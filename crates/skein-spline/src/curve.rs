//! A B-spline curve in R^3.

use nalgebra::Vector3;

use crate::{Knots, MAX_DEGREE, SplineError, derivative_map};

/// A B-spline curve with 3-D control points, e.g. a position trajectory in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Spline3 {
    knots: Knots,
    ctrl: Vec<Vector3<f64>>,
}

impl Spline3 {
    /// Curve from a knot vector and its `n_ctrl` control points.
    pub fn new(knots: Knots, ctrl: Vec<Vector3<f64>>) -> Result<Self, SplineError> {
        if ctrl.len() != knots.n_ctrl() {
            return Err(SplineError::ControlPointCount { expected: knots.n_ctrl(), got: ctrl.len() });
        }
        if ctrl.iter().any(|c| !c.iter().all(|v| v.is_finite())) {
            return Err(SplineError::InvalidArgument("control points must be finite".into()));
        }
        Ok(Self { knots, ctrl })
    }

    /// The knot vector.
    pub fn knots(&self) -> &Knots {
        &self.knots
    }

    /// The control points.
    pub fn ctrl(&self) -> &[Vector3<f64>] {
        &self.ctrl
    }

    /// Point on the curve at `t` (clamped to the domain).
    pub fn eval(&self, t: f64) -> Vector3<f64> {
        let t = t.clamp(self.knots.t_start(), self.knots.t_end());
        let p = self.knots.degree();
        let mu = self.knots.span(t);
        let mut b = [0.0; MAX_DEGREE + 1];
        self.knots.nonzero_basis_into(mu, t, &mut b);
        (0..=p).fold(Vector3::zeros(), |acc, r| acc + self.ctrl[mu - p + r] * b[r])
    }

    /// The derivative curve (degree `p - 1`).
    pub fn derivative(&self) -> Result<Self, SplineError> {
        let m = derivative_map(&self.knots, 1)?;
        let n = self.ctrl.len();
        let ctrl = (0..n - 1).map(|c| (0..n).fold(Vector3::zeros(), |acc, l| acc + self.ctrl[l] * m[(l, c)])).collect();
        Self::new(self.knots.derivative()?, ctrl)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamped_curve_interpolates_its_end_points_and_end_tangents() {
        let k = Knots::clamped_uniform(3, 5, 2.0).unwrap();
        let ctrl: Vec<_> = (0..5).map(|i| Vector3::new(i as f64, (i * i) as f64, -(i as f64))).collect();
        let s = Spline3::new(k, ctrl.clone()).unwrap();
        assert!((s.eval(0.0) - ctrl[0]).norm() < 1e-14);
        assert!((s.eval(2.0) - ctrl[4]).norm() < 1e-14);
        let d = s.derivative().unwrap();
        // z'(0) = p / (k_{p+1} - k_1) (P1 - P0) = 3 / 1 (P1 - P0)
        assert!((d.eval(0.0) - (ctrl[1] - ctrl[0]) * 3.0).norm() < 1e-12);
        let h = 1e-6;
        let fd = (s.eval(0.7 + h) - s.eval(0.7 - h)) / (2.0 * h);
        assert!((d.eval(0.7) - fd).norm() < 1e-6);
    }

    #[test]
    fn wrong_control_point_count_is_an_error() {
        let k = Knots::clamped_uniform(3, 5, 1.0).unwrap();
        assert_eq!(
            Spline3::new(k.clone(), vec![Vector3::zeros(); 4]),
            Err(SplineError::ControlPointCount { expected: 5, got: 4 })
        );
        assert!(Spline3::new(k, vec![Vector3::new(f64::NAN, 0.0, 0.0); 5]).is_err());
    }
}
