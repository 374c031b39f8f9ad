//! Bezier extraction: the Bezier control points of a spline's polynomial piece as a linear map
//! of its B-spline control points (the convex-hull bounds of the collision constraints).

use nalgebra::DMatrix;

use crate::{Knots, MAX_DEGREE, SplineError, bernstein};

/// Sampling points and their inverse Bernstein collocation for one degree, computed once:
/// [`Self::window`] then extracts a piece without allocating or inverting.
#[derive(Debug, Clone, PartialEq)]
pub struct BezierExtractor {
    degree: usize,
    /// `inv[m][j]`: sample `j` (at `u_j = j / p`) to Bezier point `m`.
    inv: [[f64; MAX_DEGREE + 1]; MAX_DEGREE + 1],
}

/// The Bezier map of one piece, restricted to the `p + 1` control points it depends on:
/// Bezier point `m` is `sum_r e[m][r] P_{first + r}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BezierWindow {
    /// Index of the first control point of the window.
    pub first: usize,
    /// Coefficients, `(p + 1) x (p + 1)` used.
    pub e: [[f64; MAX_DEGREE + 1]; MAX_DEGREE + 1],
}

/// One Bezier point of a piece as a combination of control points:
/// `sum_r e[r] P_{first + r}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BezierRow {
    /// Index of the first control point it depends on.
    pub first: usize,
    /// Coefficients, `p + 1` used.
    pub e: [f64; MAX_DEGREE + 1],
}

impl BezierRow {
    /// Coefficient of control point `l` (zero outside the window).
    pub fn coef(&self, l: usize) -> f64 {
        match l.checked_sub(self.first) {
            Some(r) if r <= MAX_DEGREE => self.e[r],
            _ => 0.0,
        }
    }
}

impl BezierWindow {
    /// Bezier point `m`.
    pub fn row(&self, m: usize) -> BezierRow {
        BezierRow { first: self.first, e: self.e[m] }
    }

    /// Coefficient of control point `l` in Bezier point `m` (zero outside the window).
    pub fn coef(&self, m: usize, l: usize) -> f64 {
        self.row(m).coef(l)
    }
}

impl BezierExtractor {
    /// The extractor for `degree` (at most [`MAX_DEGREE`]).
    pub fn new(degree: usize) -> Result<Self, SplineError> {
        if degree > MAX_DEGREE {
            return Err(SplineError::InvalidArgument(format!("degree {degree} exceeds {MAX_DEGREE}")));
        }
        let u = |m: usize| if degree == 0 { 0.5 } else { m as f64 / degree as f64 };
        let colloc = DMatrix::from_fn(degree + 1, degree + 1, |m, j| bernstein(degree, j, u(m)));
        let inv_m = colloc
            .try_inverse()
            .ok_or_else(|| SplineError::InvalidArgument("singular Bernstein collocation".into()))?;
        let mut inv = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
        for (m, row) in inv.iter_mut().enumerate().take(degree + 1) {
            for (j, v) in row.iter_mut().enumerate().take(degree + 1) {
                *v = inv_m[(m, j)];
            }
        }
        Ok(Self { degree, inv })
    }

    /// Bezier extraction on `[a, b]`, which must lie inside one knot span of `knots` (of this
    /// degree), where the curve is a single polynomial. Exact: the polynomial is sampled at
    /// `p + 1` points and the collocation inverted. By the convex-hull property the curve on
    /// `[a, b]` lies in the hull of the resulting points.
    pub fn window(&self, knots: &Knots, a: f64, b: f64) -> Result<BezierWindow, SplineError> {
        let p = self.degree;
        if knots.degree() != p {
            return Err(SplineError::InvalidArgument(format!(
                "knots of degree {} for an extractor of {p}",
                knots.degree()
            )));
        }
        if !(a.is_finite() && b.is_finite() && b > a) {
            return Err(SplineError::InvalidArgument(format!("interval [{a}, {b}] is empty")));
        }
        let mu = knots.span(0.5 * (a + b));
        let k = knots.as_slice();
        let tol = 1e-12 * (1.0 + knots.t_end().abs());
        if a < k[mu] - tol || b > k[mu + 1] + tol {
            return Err(SplineError::InvalidArgument(format!(
                "interval [{a}, {b}] crosses a knot of span [{}, {}]",
                k[mu],
                k[mu + 1]
            )));
        }
        // samples[j][r]: basis B_{mu-p+r} at the j-th sampling point.
        let mut samples = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
        for (j, row) in samples.iter_mut().enumerate().take(p + 1) {
            let u = if p == 0 { 0.5 } else { j as f64 / p as f64 };
            knots.nonzero_basis_into(mu, a + u * (b - a), row);
        }
        let mut e = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
        for (m, row) in e.iter_mut().enumerate().take(p + 1) {
            for (r, v) in row.iter_mut().enumerate().take(p + 1) {
                *v = (0..=p).map(|j| self.inv[m][j] * samples[j][r]).sum();
            }
        }
        Ok(BezierWindow { first: mu - p, e })
    }
}

/// Bezier extraction on `[a, b]` as a dense `(p + 1) x n` matrix `E`: the curve restricted to
/// `[a, b]` has Bezier control points `P E^T` (row `m` of `E` gives Bezier point `m`). See
/// [`BezierExtractor::window`], which this expands.
pub fn bezier_map(knots: &Knots, a: f64, b: f64) -> Result<DMatrix<f64>, SplineError> {
    let p = knots.degree();
    let w = BezierExtractor::new(p)?.window(knots, a, b)?;
    Ok(DMatrix::from_fn(p + 1, knots.n_ctrl(), |m, l| w.coef(m, l)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn knots() -> Knots {
        Knots::clamped_uniform(3, 5, 1.0).unwrap()
    }

    fn eval(k: &Knots, ctrl: &[f64], t: f64) -> f64 {
        k.basis(t).iter().zip(ctrl).map(|(b, c)| b * c).sum()
    }

    #[test]
    fn bezier_map_reproduces_the_curve_and_bounds_it() {
        let k = knots();
        let ctrl = [0.3, -1.2, 2.0, 0.7, 1.5];
        for (a, b) in [(0.0, 0.5), (0.1, 0.35), (0.5, 1.0), (0.62, 0.9)] {
            let e = bezier_map(&k, a, b).unwrap();
            let bez: Vec<f64> = (0..4).map(|m| (0..5).map(|l| e[(m, l)] * ctrl[l]).sum()).collect();
            let (lo, hi) = bez.iter().fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
            for i in 0..=50 {
                let u = i as f64 / 50.0;
                let t = a + u * (b - a);
                let from_bez: f64 = (0..4).map(|j| bernstein(3, j, u) * bez[j]).sum();
                let direct = eval(&k, &ctrl, t);
                assert!((from_bez - direct).abs() < 1e-12);
                assert!(direct >= lo - 1e-12 && direct <= hi + 1e-12);
            }
        }
        assert!(bezier_map(&k, 0.4, 0.6).is_err());
        assert!(bezier_map(&k, 0.6, 0.6).is_err());
    }
    #[test]
    fn a_window_is_the_dense_map_on_its_control_points() {
        let k = Knots::clamped_uniform(5, 9, 1.6).unwrap();
        let x = BezierExtractor::new(5).unwrap();
        for (a, b) in [(0.0, 0.1), (0.45, 0.6), (1.5, 1.6)] {
            let w = x.window(&k, a, b).unwrap();
            let e = bezier_map(&k, a, b).unwrap();
            for m in 0..=5 {
                let total: f64 = (0..9).map(|l| w.coef(m, l)).sum();
                assert!((total - 1.0).abs() < 1e-12, "Bezier points are affine combinations");
                for l in 0..9 {
                    assert_eq!(w.coef(m, l), e[(m, l)]);
                    if l < w.first || l > w.first + 5 {
                        assert_eq!(w.coef(m, l), 0.0);
                    }
                }
            }
        }
        assert!(x.window(&knots(), 0.0, 0.5).is_err(), "degree mismatch");
        assert!(BezierExtractor::new(MAX_DEGREE + 1).is_err());
    }
}
