//! Matrices of the horizon that do not change from round to round.

use nalgebra::DMatrix;
use skein_spline::{BezierExtractor, Knots, MAX_DEGREE, SplineError, bernstein, derivative_map, gram};

use skein_types::Vec3;

use crate::{DmpcParams, collision::Track};

/// Precomputed B-spline maps over one horizon `[0, T]` (local time, s).
#[derive(Debug, Clone)]
pub(crate) struct Horizon {
    /// Position knots.
    pub knots: Knots,
    /// Number of position control points N.
    pub n: usize,
    /// `P1 = P0 + p1_gain * v0` pins the initial velocity (clamped spline end tangent).
    pub p1_gain: f64,
    /// `M_1`: position to velocity control points (`n x (n-1)`).
    pub m1: DMatrix<f64>,
    /// `M_2`: position to acceleration control points (`n x (n-2)`).
    pub m2: DMatrix<f64>,
    /// `sum_k b_k b_k^T` over the prediction steps k = 1..N_p, `b_k = B_p(k h)`.
    pub track_outer: DMatrix<f64>,
    /// `sum_k b_k`.
    pub track_sum: Vec<f64>,
    /// `M_2 G M_2^T`, G the exact Gram matrix of the input basis `B_{p-2}`.
    pub energy: DMatrix<f64>,
    /// `c c^T` with `c` the column of `M_1` giving the end velocity.
    pub vel_end_outer: DMatrix<f64>,
    /// Greville abscissae: a constant-velocity line has control points `P_0 + v0 xi_l`.
    pub greville: Vec<f64>,
    /// `sum_m |beta_lm|`: `|P_l - P_0 - v0 xi_l| <= a_max * this` when every input
    /// control point is within `+-a_max` (per axis).
    pub pos_reach: Vec<f64>,
    /// Same for velocity control points: `|P^(1)_j - v0| <= a_max * vel_reach[j]`.
    pub vel_reach: Vec<f64>,
    /// Inverse Bernstein collocation at `u_m = m / p`: samples -> Bezier points.
    pub colloc_inv: DMatrix<f64>,
    /// Bezier extraction of a piece of our plan (collision rows).
    pub bezier: BezierExtractor,
    /// Acceleration control points of the plan through given positions at the Greville
    /// abscissae (`(n-2) x n`: `M_2^T B^-1`, `B` the collocation matrix there).
    pub acc_of_samples: DMatrix<f64>,
}

impl Horizon {
    pub fn new(p: &DmpcParams) -> Result<Self, SplineError> {
        let t_end = p.horizon_s();
        let knots = Knots::clamped_uniform(p.degree, p.n_ctrl, t_end)?;
        let n = p.n_ctrl;
        let k = knots.as_slice();
        let p1_gain = (k[p.degree + 1] - k[1]) / p.degree as f64;
        let m1 = derivative_map(&knots, 1)?;
        let m2 = derivative_map(&knots, 2)?;
        let g = gram(&knots.derivative()?.derivative()?);
        let energy = &m2 * g * m2.transpose();
        let mut track_outer = DMatrix::zeros(n, n);
        let mut track_sum = vec![0.0; n];
        for step in 1..=p.horizon_steps {
            let b = knots.basis(step as f64 * p.h_s);
            for l in 0..n {
                track_sum[l] += b[l];
                for m in 0..n {
                    track_outer[(l, m)] += b[l] * b[m];
                }
            }
        }
        let Reach { greville, pos_reach, vel_reach } = reach(&knots, &m1, &m2)?;
        // Schoenberg-Whitney: collocation at the Greville abscissae is never singular.
        let colloc_greville = DMatrix::from_fn(n, n, |m, l| knots.basis(greville[m])[l]);
        let acc_of_samples = m2.transpose()
            * colloc_greville
                .try_inverse()
                .ok_or_else(|| SplineError::InvalidArgument("singular Greville collocation".into()))?;
        let c = m1.column(m1.ncols() - 1);
        let vel_end_outer = c * c.transpose();
        let deg = p.degree;
        let colloc = DMatrix::from_fn(deg + 1, deg + 1, |m, j| bernstein(deg, j, m as f64 / deg as f64));
        let colloc_inv = colloc
            .try_inverse()
            .ok_or_else(|| SplineError::InvalidArgument("singular Bernstein collocation".into()))?;
        Ok(Self {
            knots,
            n,
            p1_gain,
            m1,
            m2,
            track_outer,
            track_sum,
            energy,
            vel_end_outer,
            greville,
            pos_reach,
            vel_reach,
            colloc_inv,
            bezier: BezierExtractor::new(deg)?,
            acc_of_samples,
        })
    }

    /// Bezier points of a polynomial of the plans' degree on `[a, b]`, from `f` at the
    /// collocation times `a + (b - a) m / degree`.
    pub(crate) fn bezier_through<T>(&self, (a, b): (f64, f64), f: impl Fn(f64) -> T) -> Vec<T>
    where
        T: Copy + std::ops::Mul<f64, Output = T> + std::iter::Sum,
    {
        let deg = self.colloc_inv.nrows() - 1;
        let samples: [Option<T>; MAX_DEGREE + 1] =
            std::array::from_fn(|m| (m <= deg).then(|| f(a + (b - a) * m as f64 / deg as f64)));
        (0..=deg)
            .map(|m| samples.iter().flatten().enumerate().map(|(q, &v)| v * self.colloc_inv[(m, q)]).sum())
            .collect()
    }

    /// Acceleration control points, per axis, of `track` over this horizon, exact when it is
    /// a spline on this horizon's knots (a recursively feasible plan shifted by a round).
    pub(crate) fn acc_of(&self, track: &Track<'_>) -> [Vec<f64>; 3] {
        let samples: Vec<Vec3> = self.greville.iter().map(|&s| track.position(s)).collect();
        std::array::from_fn(|d| {
            (0..self.acc_of_samples.nrows())
                .map(|j| (0..self.n).map(|m| self.acc_of_samples[(j, m)] * samples[m][d]).sum())
                .collect()
        })
    }

    /// Number of free control points per axis (all but the two pinned by the state).
    pub fn n_free(&self) -> usize {
        self.n - 2
    }
}

/// See the fields of the same names in [`Horizon`].
struct Reach {
    greville: Vec<f64>,
    pos_reach: Vec<f64>,
    vel_reach: Vec<f64>,
}

/// Greville abscissae and the reach of position and velocity control points under unit
/// input bounds, from the inverse of the input map restricted to the free control points.
fn reach(knots: &Knots, m1: &DMatrix<f64>, m2: &DMatrix<f64>) -> Result<Reach, SplineError> {
    let (n, p, k) = (knots.n_ctrl(), knots.degree(), knots.as_slice());
    let greville = (0..n).map(|l| k[l + 1..=l + p].iter().sum::<f64>() / p as f64).collect();
    // With P_0 = P_1 = 0, input control points a = M2_free^T x, so x = (M2_free^T)^-1 a.
    let m2_free_t = m2.rows(2, n - 2).transpose();
    let inv = m2_free_t.try_inverse().ok_or_else(|| SplineError::InvalidArgument("singular input map".into()))?;
    let pos_reach = (0..n).map(|l| if l < 2 { 0.0 } else { inv.row(l - 2).iter().map(|v| v.abs()).sum() }).collect();
    let vel_of_a = m1.rows(2, n - 2).transpose() * &inv;
    let vel_reach = (0..m1.ncols()).map(|j| vel_of_a.row(j).iter().map(|v| v.abs()).sum()).collect();
    Ok(Reach { greville, pos_reach, vel_reach })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reach_bounds_hold_for_extreme_inputs() {
        let p = DmpcParams::default();
        let h = Horizon::new(&p).unwrap();
        let n = h.n;
        // Random-sign extreme inputs: compute control points and check the bounds.
        for mask in 0..(1u32 << (n - 2)) {
            let a: Vec<f64> = (0..n - 2).map(|m| if mask >> m & 1 == 1 { 1.0 } else { -1.0 }).collect();
            let (p0, v0) = (0.3, -0.7);
            let m2f = h.m2.rows(2, n - 2).transpose();
            let fixed = [p0, p0 + h.p1_gain * v0];
            // a = M2_fixed^T f + M2_free^T x
            let rhs: Vec<f64> =
                (0..n - 2).map(|j| a[j] - (h.m2[(0, j)] * fixed[0] + h.m2[(1, j)] * fixed[1])).collect();
            let x = m2f.lu().solve(&nalgebra::DVector::from_vec(rhs)).unwrap();
            let ctrl: Vec<f64> = fixed.iter().copied().chain(x.iter().copied()).collect();
            for (l, c) in ctrl.iter().enumerate().skip(2) {
                let dev = c - p0 - v0 * h.greville[l];
                assert!(dev.abs() <= h.pos_reach[l] + 1e-9, "l={l}: {dev} > {}", h.pos_reach[l]);
            }
            for j in 0..h.m1.ncols() {
                let v: f64 = (0..n).map(|l| h.m1[(l, j)] * ctrl[l]).sum();
                assert!((v - v0).abs() <= h.vel_reach[j] + 1e-9);
            }
        }
    }
}
