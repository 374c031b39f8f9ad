//! Matrices of the horizon that do not change from round to round.

use nalgebra::DMatrix;
use skein_spline::{Knots, SplineError, bernstein, derivative_map, gram};

use crate::DmpcParams;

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
    /// Inverse Bernstein collocation at `u_m = m / p`: samples -> Bezier points.
    pub colloc_inv: DMatrix<f64>,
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
        let c = m1.column(m1.ncols() - 1);
        let vel_end_outer = c * c.transpose();
        let deg = p.degree;
        let colloc = DMatrix::from_fn(deg + 1, deg + 1, |m, j| bernstein(deg, j, m as f64 / deg as f64));
        let colloc_inv = colloc
            .try_inverse()
            .ok_or_else(|| SplineError::InvalidArgument("singular Bernstein collocation".into()))?;
        Ok(Self { knots, n, p1_gain, m1, m2, track_outer, track_sum, energy, vel_end_outer, colloc_inv })
    }

    /// Number of free control points per axis (all but the two pinned by the state).
    pub fn n_free(&self) -> usize {
        self.n - 2
    }
}
