//! Knot vectors, basis functions and the linear maps built on them.

use nalgebra::DMatrix;

use crate::{SplineError, gauss_legendre};

/// Largest supported degree (basis evaluation uses fixed-size stack buffers).
pub const MAX_DEGREE: usize = 7;

/// A clamped (open) knot vector for B-splines of a given degree.
#[derive(Debug, Clone, PartialEq)]
pub struct Knots {
    degree: usize,
    knots: Vec<f64>,
}

impl Knots {
    /// Clamped knot vector on `[0, t_end]` with uniformly spaced interior knots.
    pub fn clamped_uniform(degree: usize, n_ctrl: usize, t_end: f64) -> Result<Self, SplineError> {
        if n_ctrl < degree + 1 {
            return Err(SplineError::InvalidArgument(format!(
                "{n_ctrl} control points cannot carry degree {degree} (need at least {})",
                degree + 1
            )));
        }
        if !(t_end.is_finite() && t_end > 0.0) {
            return Err(SplineError::InvalidArgument(format!("t_end = {t_end} must be > 0")));
        }
        let spans = n_ctrl - degree;
        let mut knots = vec![0.0; degree + 1];
        knots.extend((1..spans).map(|i| t_end * i as f64 / spans as f64));
        knots.extend(std::iter::repeat_n(t_end, degree + 1));
        Self::new(degree, knots)
    }

    /// Knot vector from explicit knots; checks ordering and clamping.
    pub fn new(degree: usize, knots: Vec<f64>) -> Result<Self, SplineError> {
        if degree > MAX_DEGREE {
            return Err(SplineError::InvalidArgument(format!("degree {degree} exceeds {MAX_DEGREE}")));
        }
        if knots.len() < 2 * (degree + 1) {
            return Err(SplineError::InvalidKnots(format!(
                "{} knots for degree {degree}, need at least {}",
                knots.len(),
                2 * (degree + 1)
            )));
        }
        if knots.iter().any(|k| !k.is_finite()) || knots.windows(2).any(|w| w[1] < w[0]) {
            return Err(SplineError::InvalidKnots("knots must be finite and non-decreasing".into()));
        }
        let (first, last) = (knots[0], knots[knots.len() - 1]);
        let clamped = knots[..=degree].iter().all(|&k| k == first)
            && knots[knots.len() - degree - 1..].iter().all(|&k| k == last);
        if !clamped || last <= first {
            return Err(SplineError::InvalidKnots("knot vector must be clamped and non-empty".into()));
        }
        Ok(Self { degree, knots })
    }

    /// Degree `p` of the basis.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// The knots.
    pub fn as_slice(&self) -> &[f64] {
        &self.knots
    }

    /// Number of basis functions (control points).
    pub fn n_ctrl(&self) -> usize {
        self.knots.len() - self.degree - 1
    }

    /// Start of the parameter domain.
    pub fn t_start(&self) -> f64 {
        self.knots[0]
    }

    /// End of the parameter domain.
    pub fn t_end(&self) -> f64 {
        self.knots[self.knots.len() - 1]
    }

    /// Distinct knot values, i.e. the breakpoints of the piecewise polynomial.
    pub fn breakpoints(&self) -> Vec<f64> {
        let mut b: Vec<f64> = self.knots.clone();
        b.dedup();
        b
    }

    /// Knot vector of the derivative curve (degree `p - 1`): first and last knot removed.
    pub fn derivative(&self) -> Result<Self, SplineError> {
        if self.degree == 0 {
            return Err(SplineError::InvalidArgument("degree-0 spline has no derivative".into()));
        }
        Self::new(self.degree - 1, self.knots[1..self.knots.len() - 1].to_vec())
    }

    /// Index `mu` of the span `[k_mu, k_mu+1)` holding `t` (clamped to the domain; the end
    /// point belongs to the last non-empty span).
    pub fn span(&self, t: f64) -> usize {
        let p = self.degree;
        let n = self.n_ctrl();
        if t >= self.knots[n] {
            return n - 1;
        }
        if t <= self.knots[p] {
            return p;
        }
        // knots[p] < t < knots[n]: binary search for knots[mu] <= t < knots[mu + 1].
        let (mut lo, mut hi) = (p, n);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if t < self.knots[mid] { hi = mid } else { lo = mid }
        }
        lo
    }

    /// The `p + 1` basis functions that are non-zero on span `mu`, evaluated at `t`
    /// (Cox-de Boor recursion, "The NURBS Book" A2.2). Entry `r` is `B_{mu-p+r}(t)`.
    pub fn nonzero_basis(&self, mu: usize, t: f64) -> Vec<f64> {
        let mut out = [0.0; MAX_DEGREE + 1];
        self.nonzero_basis_into(mu, t, &mut out);
        out[..=self.degree].to_vec()
    }

    /// [`Self::nonzero_basis`] without allocation: fills `out[..=p]`.
    pub fn nonzero_basis_into(&self, mu: usize, t: f64, out: &mut [f64; MAX_DEGREE + 1]) {
        self.nonzero_basis_of_degree(self.degree, mu, t, out);
    }

    /// [`Self::nonzero_basis_into`] for degree `p <= self.degree()` on the same knots: the
    /// basis that the `degree - p`-th derivative's control points go with.
    pub(crate) fn nonzero_basis_of_degree(&self, p: usize, mu: usize, t: f64, out: &mut [f64; MAX_DEGREE + 1]) {
        let k = &self.knots;
        let mut left = [0.0; MAX_DEGREE + 1];
        let mut right = [0.0; MAX_DEGREE + 1];
        out[0] = 1.0;
        for j in 1..=p {
            left[j] = t - k[mu + 1 - j];
            right[j] = k[mu + j] - t;
            let mut saved = 0.0;
            for r in 0..j {
                let denom = right[r + 1] + left[j - r];
                let temp = if denom == 0.0 { 0.0 } else { out[r] / denom };
                out[r] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            out[j] = saved;
        }
    }

    /// All `n_ctrl` basis function values at `t` (zeros outside the local support).
    pub fn basis(&self, t: f64) -> Vec<f64> {
        let mu = self.span(t);
        let mut out = vec![0.0; self.n_ctrl()];
        for (r, v) in self.nonzero_basis(mu, t).into_iter().enumerate() {
            out[mu - self.degree + r] = v;
        }
        out
    }
}

/// The derivative map `M_r` (`n x (n - r)`) with `P^(r) = P M_r`: the control points of the
/// `r`-th derivative, a spline of degree `p - r` on the knots with `r` removed at each end.
pub fn derivative_map(knots: &Knots, r: usize) -> Result<DMatrix<f64>, SplineError> {
    if r > knots.degree() {
        return Err(SplineError::InvalidArgument(format!("derivative order {r} exceeds degree {}", knots.degree())));
    }
    let mut map = DMatrix::identity(knots.n_ctrl(), knots.n_ctrl());
    let mut cur = knots.clone();
    for _ in 0..r {
        map *= first_derivative_map(&cur);
        cur = cur.derivative()?;
    }
    Ok(map)
}

/// `M_1` of one knot vector: column `i` is `c_i (e_{i+1} - e_i)`, `c_i = p / (k_{i+p+1} - k_{i+1})`.
fn first_derivative_map(knots: &Knots) -> DMatrix<f64> {
    let (p, n, k) = (knots.degree(), knots.n_ctrl(), knots.as_slice());
    let mut m = DMatrix::zeros(n, n - 1);
    for i in 0..n - 1 {
        let dk = k[i + p + 1] - k[i + 1];
        let c = if dk > 0.0 { p as f64 / dk } else { 0.0 };
        m[(i, i)] = -c;
        m[(i + 1, i)] = c;
    }
    m
}

/// Gram matrix `G_lm = integral of B_l(t) B_m(t) dt` over the whole domain, computed exactly
/// with a Gauss-Legendre rule of `p + 1` points per knot span (exact for degree `2p + 1`).
pub fn gram(knots: &Knots) -> DMatrix<f64> {
    let (p, n) = (knots.degree(), knots.n_ctrl());
    let (nodes, weights) = gauss_legendre(p + 1);
    let mut g = DMatrix::zeros(n, n);
    let k = knots.as_slice();
    for mu in p..n {
        let (a, b) = (k[mu], k[mu + 1]);
        if b <= a {
            continue;
        }
        let half = 0.5 * (b - a);
        for (x, w) in nodes.iter().zip(&weights) {
            let t = a + half * (x + 1.0);
            let vals = knots.nonzero_basis(mu, t);
            for (r, vr) in vals.iter().enumerate() {
                for (s, vs) in vals.iter().enumerate() {
                    g[(mu - p + r, mu - p + s)] += w * half * vr * vs;
                }
            }
        }
    }
    g
}

/// Bernstein polynomial `b_{j,p}(u) = C(p, j) u^j (1 - u)^(p - j)`.
pub fn bernstein(p: usize, j: usize, u: f64) -> f64 {
    binomial(p, j) * u.powi(j as i32) * (1.0 - u).powi((p - j) as i32)
}

fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn knots() -> Knots {
        Knots::clamped_uniform(3, 5, 1.0).unwrap()
    }

    #[test]
    fn uniform_knots_are_clamped() {
        let k = knots();
        assert_eq!(k.as_slice(), &[0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 1.0]);
        assert_eq!(k.n_ctrl(), 5);
        assert_eq!(k.breakpoints(), vec![0.0, 0.5, 1.0]);
    }

    #[test]
    fn bad_knots_are_rejected() {
        assert!(Knots::new(3, vec![0.0, 0.0, 1.0, 1.0]).is_err());
        assert!(Knots::new(1, vec![0.0, 1.0, 0.5, 1.0]).is_err());
        assert!(Knots::new(1, vec![0.0, 0.2, 1.0, 1.0]).is_err());
        assert!(Knots::clamped_uniform(3, 3, 1.0).is_err());
        assert!(Knots::clamped_uniform(3, 5, f64::NAN).is_err());
    }

    #[test]
    fn basis_is_a_partition_of_unity_and_nonnegative() {
        for k in [knots(), Knots::clamped_uniform(2, 7, 3.0).unwrap(), Knots::clamped_uniform(1, 3, 1.0).unwrap()] {
            for i in 0..=200 {
                let t = k.t_end() * i as f64 / 200.0;
                let b = k.basis(t);
                let sum: f64 = b.iter().sum();
                assert!((sum - 1.0).abs() < 1e-12, "t={t}: sum {sum}");
                assert!(b.iter().all(|&v| v >= -1e-15));
            }
            let end = k.basis(k.t_end());
            assert!((end[k.n_ctrl() - 1] - 1.0).abs() < 1e-15);
            assert!((k.basis(0.0)[0] - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn derivative_map_matches_finite_differences() {
        let k = knots();
        let ctrl = [0.3, -1.2, 2.0, 0.7, 1.5];
        for r in 1..=3 {
            let m = derivative_map(&k, r).unwrap();
            let mut kd = k.clone();
            for _ in 0..r {
                kd = kd.derivative().unwrap();
            }
            let dctrl: Vec<f64> = (0..m.ncols()).map(|c| (0..5).map(|l| ctrl[l] * m[(l, c)]).sum()).collect();
            for i in 1..20 {
                let t = i as f64 / 20.0 + 0.013;
                if (t - 0.5).abs() < 0.02 || t >= 1.0 {
                    continue;
                }
                let analytic: f64 = kd.basis(t).iter().zip(&dctrl).map(|(b, c)| b * c).sum();
                let fd = finite_difference(&|s| eval(&k, &ctrl, s), t, r);
                assert!((analytic - fd).abs() < 1e-4 * (1.0 + fd.abs()), "r={r} t={t}: {analytic} vs {fd}");
            }
        }
    }

    fn eval(k: &Knots, ctrl: &[f64], t: f64) -> f64 {
        k.basis(t).iter().zip(ctrl).map(|(b, c)| b * c).sum()
    }

    fn finite_difference(f: &dyn Fn(f64) -> f64, t: f64, r: usize) -> f64 {
        let h = 1e-3;
        match r {
            1 => (f(t + h) - f(t - h)) / (2.0 * h),
            2 => (f(t + h) - 2.0 * f(t) + f(t - h)) / (h * h),
            _ => (f(t + 2.0 * h) - 2.0 * f(t + h) + 2.0 * f(t - h) - f(t - 2.0 * h)) / (2.0 * h * h * h),
        }
    }

    #[test]
    fn gram_matches_fine_quadrature() {
        for k in
            [knots(), knots().derivative().unwrap().derivative().unwrap(), Knots::clamped_uniform(4, 9, 2.0).unwrap()]
        {
            let g = gram(&k);
            let n = k.n_ctrl();
            // Composite Simpson with 20000 panels: error ~1e-12 on piecewise polynomials
            // because panel edges are aligned with the (uniform) knots.
            let panels = 20_000;
            let h = k.t_end() / panels as f64;
            let mut q = DMatrix::<f64>::zeros(n, n);
            for i in 0..panels {
                let (a, m, b) = (i as f64 * h, (i as f64 + 0.5) * h, (i as f64 + 1.0) * h);
                let (ba, bm, bb) = (k.basis(a + 1e-15), k.basis(m), k.basis(b - 1e-15));
                for l in 0..n {
                    for j in 0..n {
                        q[(l, j)] += h / 6.0 * (ba[l] * ba[j] + 4.0 * bm[l] * bm[j] + bb[l] * bb[j]);
                    }
                }
            }
            assert!((&g - &q).abs().max() < 1e-9, "gram differs: {}", (&g - &q).abs().max());
            assert!((&g - g.transpose()).abs().max() < 1e-15);
            // Integral of the partition of unity is the domain length.
            assert!((g.sum() - k.t_end()).abs() < 1e-12);
        }
    }
}
