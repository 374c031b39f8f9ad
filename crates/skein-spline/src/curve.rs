//! A B-spline curve in R^3.

use nalgebra::Vector3;

use crate::{Knots, MAX_DEGREE, SplineError};

/// A B-spline curve with 3-D control points, e.g. a position trajectory in the world frame.
///
/// It also keeps its polynomial pieces (Taylor coefficients about each non-empty span's
/// start), worked out once when it is built: evaluation is then a span search and a Horner
/// scheme, several times cheaper than the Cox-de Boor recursion, and a shared plan is
/// evaluated by every neighbour on a dense grid each round.
#[derive(Debug, Clone, PartialEq)]
pub struct Spline3 {
    knots: Knots,
    ctrl: Vec<Vector3<f64>>,
    pieces: Vec<Piece>,
}

/// The curve on one span `[t0, next knot)`: `sum_r coef[r] (t - t0)^r`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    t0: f64,
    coef: [Vector3<f64>; MAX_DEGREE + 1],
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
        let pieces = pieces(&knots, &ctrl);
        Ok(Self { knots, ctrl, pieces })
    }

    /// The knot vector.
    pub fn knots(&self) -> &Knots {
        &self.knots
    }

    /// The control points.
    pub fn ctrl(&self) -> &[Vector3<f64>] {
        &self.ctrl
    }

    /// Point on the curve at `t` (clamped to the domain): its polynomial piece by Horner.
    pub fn eval(&self, t: f64) -> Vector3<f64> {
        // No hint: a binary search for the piece.
        self.eval_from(t, &mut { usize::MAX })
    }

    /// [`Self::eval`], bit for bit, with its piece looked for from `hint` on (and `hint` set to
    /// it) when `t` lies at or past the hinted piece's start: along ascending times (a
    /// sampling grid) the span search walks on from the previous piece. Any `hint` is valid.
    pub fn eval_from(&self, t: f64, hint: &mut usize) -> Vector3<f64> {
        // A clamped curve starts and ends exactly on its end control points.
        let (Some(first), Some(last)) = (self.ctrl.first(), self.ctrl.last()) else { return Vector3::zeros() };
        if t <= self.knots.t_start() {
            return *first;
        }
        if t >= self.knots.t_end() {
            return *last;
        }
        let mut i = *hint;
        if i < self.pieces.len() && self.pieces[i].t0 <= t {
            while i + 1 < self.pieces.len() && self.pieces[i + 1].t0 <= t {
                i += 1;
            }
        } else {
            i = self.pieces.partition_point(|pc| pc.t0 <= t).saturating_sub(1);
        }
        *hint = i;
        let pc = &self.pieces[i];
        let s = t - pc.t0;
        pc.coef[..=self.knots.degree()].iter().rev().fold(Vector3::zeros(), |acc, c| acc * s + c)
    }

    /// The derivative curve (degree `p - 1`): control points
    /// `c_i (P_{i+1} - P_i)`, `c_i = p / (k_{i+p+1} - k_{i+1})` (the columns of
    /// [`crate::derivative_map`]).
    pub fn derivative(&self) -> Result<Self, SplineError> {
        let (p, k) = (self.knots.degree(), self.knots.as_slice());
        let ctrl = self
            .ctrl
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let dk = k[i + p + 1] - k[i + 1];
                let c = if dk > 0.0 { p as f64 / dk } else { 0.0 };
                w[0] * -c + w[1] * c
            })
            .collect();
        Self::new(self.knots.derivative()?, ctrl)
    }
}

/// The Taylor coefficients of the curve about the start `a` of each non-empty span `mu`:
/// `coef[r] = D^r(a) / r!`, the `r`-th derivative from the derivative control points
/// `P^(r)_i = (p - r + 1) / (k_{i+p+1} - k_{i+r}) (P^(r-1)_{i+1} - P^(r-1)_i)` of the span's
/// window, which go with the degree `p - r` basis on the same knots. On a non-empty span the
/// denominators are at least the span's length, never zero.
fn pieces(knots: &Knots, ctrl: &[Vector3<f64>]) -> Vec<Piece> {
    let (p, k) = (knots.degree(), knots.as_slice());
    let mut out = Vec::with_capacity(ctrl.len() - p);
    for mu in p..ctrl.len() {
        if k[mu + 1] <= k[mu] {
            continue;
        }
        let a = k[mu];
        let mut window = [Vector3::zeros(); MAX_DEGREE + 1];
        window[..=p].copy_from_slice(&ctrl[mu - p..=mu]);
        let mut coef = [Vector3::zeros(); MAX_DEGREE + 1];
        let (mut b, mut factorial) = ([0.0; MAX_DEGREE + 1], 1.0);
        for r in 0..=p {
            let q = p - r;
            knots.nonzero_basis_of_degree(q, mu, a, &mut b);
            factorial *= r.max(1) as f64;
            coef[r] = (0..=q).fold(Vector3::zeros(), |acc, i| acc + window[i] * b[i]) / factorial;
            for i in 0..q {
                let g = mu - p + i;
                window[i] = (window[i + 1] - window[i]) * (q as f64 / (k[g + p + 1] - k[g + r + 1]));
            }
        }
        out.push(Piece { t0: a, coef });
    }
    out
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

    /// Point on `s` at `t` by the Cox-de Boor recursion, the reference for `eval`.
    fn de_boor(s: &Spline3, t: f64) -> Vector3<f64> {
        let t = t.clamp(s.knots.t_start(), s.knots.t_end());
        let p = s.knots.degree();
        let mu = s.knots.span(t);
        let mut b = [0.0; MAX_DEGREE + 1];
        s.knots.nonzero_basis_into(mu, t, &mut b);
        (0..=p).fold(Vector3::zeros(), |acc, r| acc + s.ctrl[mu - p + r] * b[r])
    }

    #[test]
    fn the_polynomial_pieces_match_the_de_boor_recursion_on_every_span() {
        // Clamped uniform and irregular knots (a double interior knot), degrees 1 to 7.
        for p in 1..=MAX_DEGREE {
            let n = p + 4;
            let mut interior: Vec<f64> = vec![0.3, 0.3, 0.9];
            interior.truncate(n - p - 1);
            let knots = [vec![0.0; p + 1], interior, vec![1.7; p + 1]].concat();
            for k in [Knots::clamped_uniform(p, n, 2.0).unwrap(), Knots::new(p, knots).unwrap()] {
                let ctrl: Vec<_> = (0..k.n_ctrl())
                    .map(|i| Vector3::new((i as f64).sin(), (i * i) as f64 * 0.1, -(i as f64)))
                    .collect();
                let s = Spline3::new(k.clone(), ctrl).unwrap();
                for j in 0..=400 {
                    let t = k.t_end() * j as f64 / 400.0;
                    let (fast, reference) = (s.eval(t), de_boor(&s, t));
                    assert!((fast - reference).norm() < 1e-12, "p {p} t {t}: {fast:?} vs {reference:?}");
                }
            }
        }
    }

    #[test]
    fn eval_from_a_hint_gives_eval_bit_for_bit_in_any_order() {
        let knots = Knots::new(5, [vec![0.0; 6], vec![0.2, 0.2, 0.9], vec![1.6; 6]].concat()).unwrap();
        let ctrl: Vec<_> = (0..9).map(|i| Vector3::new((i as f64).cos(), 0.3 * i as f64, (i * i) as f64)).collect();
        let s = Spline3::new(knots, ctrl).unwrap();
        let ascending: Vec<f64> = (-10..=170).map(|j| j as f64 * 0.01).collect();
        let mixed = [0.5, 0.1, 1.59, 0.2, 0.2, -1.0, 3.0, 0.95, 0.0, 1.6];
        for ts in [&ascending[..], &mixed[..]] {
            let mut hint = 0;
            let many: Vec<_> = ts.iter().map(|&t| s.eval_from(t, &mut hint)).collect();
            let one: Vec<_> = ts.iter().map(|&t| s.eval(t)).collect();
            assert_eq!(many, one);
        }
    }

    #[test]
    fn the_derivative_matches_the_derivative_map() {
        let k = Knots::new(4, [vec![0.0; 5], vec![0.5, 0.5], vec![2.0; 5]].concat()).unwrap();
        let ctrl: Vec<_> = (0..7).map(|i| Vector3::new(i as f64, (i as f64).sin(), -0.5 * (i * i) as f64)).collect();
        let s = Spline3::new(k.clone(), ctrl.clone()).unwrap();
        let m = crate::derivative_map(&k, 1).unwrap();
        let d = s.derivative().unwrap();
        for (c, got) in d.ctrl().iter().enumerate() {
            let want = (0..7).fold(Vector3::zeros(), |acc, l| acc + ctrl[l] * m[(l, c)]);
            assert_eq!(*got, want);
        }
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
