//! A dense, strictly convex QP solver: the dual active-set method of Goldfarb and Idnani (1983,
//! "A numerically stable dual method for solving strictly convex quadratic programs", Math.
//! Programming 27), for the per-drone MPC's small dense problems (`docs/qp.md`):
//!
//! ```text
//! minimise  1/2 x' H x + g' x   subject to   A x <= b
//! ```
//!
//! `H` symmetric positive definite (`n x n`), `A` (`m x n`). The method starts at the
//! unconstrained minimum `-H^-1 g` and adds, one at a time, the most violated constraint,
//! dropping active ones whose multiplier would turn negative; every iterate is dual feasible,
//! so it ends either optimal or with a proof of infeasibility. It keeps `J = L^-T Q` and the
//! upper-triangular `R` of the active constraints' `QR` factors (`H = L L'`), updated by Givens
//! rotations. Pure, deterministic, no allocation beyond the problem's size.
//!
//! [`solve_warm`] starts from a guessed active set (the previous round's): each guessed row is
//! added first, in order, as long as it keeps the multipliers non-negative; the method then goes
//! on as from a cold start, so the answer is the same QP optimum either way. Both first add,
//! the same way, the violated bounds on variables that `H` does not couple (the MPC's slacks):
//! each costs `O(n)` and no scan of the rows.

mod factor;
#[cfg(test)]
mod tests;

use factor::Factor;

/// A dense QP `min 1/2 x' H x + g' x  s.t.  A x <= b` (row-major matrices).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DenseQp {
    /// Variables.
    pub n: usize,
    /// `H`, `n x n`, row-major (symmetric).
    pub h: Vec<f64>,
    /// `g`, `n`.
    pub g: Vec<f64>,
    /// `A`, `m x n`, row-major.
    pub a: Vec<f64>,
    /// `b`, `m`.
    pub b: Vec<f64>,
}

impl DenseQp {
    /// Constraint rows.
    pub fn m(&self) -> usize {
        self.b.len()
    }

    /// Row `i` of `A`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.a[i * self.n..(i + 1) * self.n]
    }

    /// `1/2 x' H x + g' x`.
    pub fn objective(&self, x: &[f64]) -> f64 {
        let n = self.n;
        let mut f = 0.0;
        for i in 0..n {
            let hx: f64 = (0..n).map(|j| self.h[i * n + j] * x[j]).sum();
            f += x[i] * (0.5 * hx + self.g[i]);
        }
        f
    }

    /// Largest violation `max(A x - b, 0)`.
    pub fn violation(&self, x: &[f64]) -> f64 {
        (0..self.m()).map(|i| dot(self.row(i), x) - self.b[i]).fold(0.0, f64::max)
    }

    fn check(&self) -> Result<(), QpError> {
        let n = self.n;
        if self.h.len() != n * n || self.g.len() != n || self.a.len() != self.m() * n {
            return Err(QpError::Dimension);
        }
        // `A` is checked as its nonzeros are collected (`Solver::new`).
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !(finite(&self.h) && finite(&self.g) && finite(&self.b)) {
            return Err(QpError::NonFinite);
        }
        Ok(())
    }
}

/// Settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// A constraint counts as violated when `a' x - b` exceeds this (absolute).
    pub tol: f64,
    /// Most active-set changes (each add or drop) before giving up.
    pub max_iter: u32,
}

impl Default for Settings {
    fn default() -> Self {
        Self { tol: 1e-9, max_iter: 1000 }
    }
}

/// Why there is no solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum QpError {
    /// Matrix sizes disagree.
    #[error("dimensions disagree")]
    Dimension,
    /// A non-finite entry in the data.
    #[error("non-finite problem data")]
    NonFinite,
    /// `H` is not positive definite (Cholesky failed).
    #[error("H is not positive definite")]
    NotConvex,
    /// The constraints cannot all hold (the dual is unbounded).
    #[error("infeasible")]
    Infeasible,
    /// The iteration limit was reached.
    #[error("iteration limit")]
    MaxIterations,
    /// The iterates stopped being finite, or an active set turned degenerate.
    #[error("numerical failure")]
    Numerical,
}

/// The optimum.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// `x*`.
    pub x: Vec<f64>,
    /// The optimal active set: row indices, in the order they entered.
    pub active: Vec<usize>,
    /// Their multipliers (`>= 0`), in the same order.
    pub multipliers: Vec<f64>,
    /// `1/2 x' H x + g' x` at `x*`.
    pub objective: f64,
    /// Active-set changes made.
    pub iterations: u32,
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Solve `qp` from the unconstrained minimum.
pub fn solve(qp: &DenseQp, settings: &Settings) -> Result<Solution, QpError> {
    solve_warm(qp, &[], settings)
}

/// Solve `qp`, first trying the rows of `guess` as the active set (see the crate docs).
pub fn solve_warm(qp: &DenseQp, guess: &[usize], settings: &Settings) -> Result<Solution, QpError> {
    qp.check()?;
    let mut s = Solver::new(qp, settings)?;
    for p in s.decoupled_bounds() {
        s.try_warm(p)?;
    }
    for &p in guess.iter().filter(|&&p| p < qp.m()) {
        s.try_warm(p)?;
    }
    s.run()?;
    s.finish()
}

/// The state of one solve.
struct Solver<'a> {
    qp: &'a DenseQp,
    settings: &'a Settings,
    f: Factor,
    x: Vec<f64>,
    /// `1 / |a_i|` per row (0 for a zero row).
    inv_norm: Vec<f64>,
    /// `A` by rows, nonzeros only: row `i` is `nz[start[i]..start[i + 1]]` (column, value).
    start: Vec<usize>,
    nz: Vec<(usize, f64)>,
    /// Active rows and their multipliers; `is_active` marks the rows of `active`.
    active: Vec<usize>,
    is_active: Vec<bool>,
    u: Vec<f64>,
    iterations: u32,
    /// Scratch: `J' a_p`, the primal and dual directions.
    d: Vec<f64>,
    z: Vec<f64>,
    r: Vec<f64>,
}

impl<'a> Solver<'a> {
    fn new(qp: &'a DenseQp, settings: &'a Settings) -> Result<Self, QpError> {
        let n = qp.n;
        // A by rows, nonzeros only, checked finite on the way (one pass over A).
        // The MPC's rows have up to 8 nonzeros or so; `nz` grows if a problem has more.
        let (mut start, mut nz) = (Vec::with_capacity(qp.m() + 1), Vec::with_capacity((8 * qp.m()).min(qp.a.len())));
        let mut inv_norm = Vec::with_capacity(qp.m());
        let mut finite = true;
        start.push(0);
        for i in 0..qp.m() {
            let mut norm2 = 0.0;
            for (j, &v) in qp.row(i).iter().enumerate() {
                finite &= v.is_finite();
                if v != 0.0 {
                    nz.push((j, v));
                    norm2 += v * v;
                }
            }
            inv_norm.push(if norm2 > 0.0 { 1.0 / norm2.sqrt() } else { 0.0 });
            start.push(nz.len());
        }
        if !finite {
            return Err(QpError::NonFinite);
        }
        let f = Factor::new(&qp.h, n).ok_or(QpError::NotConvex)?;
        // x = -H^-1 g = -J J' g.
        let (mut jg, mut x) = (vec![0.0; n], vec![0.0; n]);
        f.jt_times_into(&qp.g, -1.0, &mut jg);
        f.j_tail_times_into(&jg, 0, &mut x);
        Ok(Self {
            qp,
            settings,
            f,
            x,
            inv_norm,
            start,
            nz,
            active: Vec::with_capacity(n),
            is_active: vec![false; qp.m()],
            u: Vec::with_capacity(n),
            iterations: 0,
            d: vec![0.0; n],
            z: vec![0.0; n],
            r: vec![0.0; n],
        })
    }

    /// Rows that bound a single variable which `H` does not couple to any other: at the
    /// unconstrained minimum only that variable moves when such a row is added, and its
    /// direction has a single nonzero, so adding it is cheap (see `Factor::add_column`).
    fn decoupled_bounds(&self) -> Vec<usize> {
        let n = self.qp.n;
        let coupled = |c: usize| (0..n).any(|k| k != c && self.qp.h[c * n + k] != 0.0);
        (0..self.qp.m())
            .filter(|&i| match &self.nz[self.start[i]..self.start[i + 1]] {
                [(c, _)] => !coupled(*c),
                _ => false,
            })
            .collect()
    }

    /// Slack of row `i` at `x`: `b_i - a_i' x` (negative: violated).
    fn slack(&self, i: usize) -> f64 {
        let ax: f64 = self.nz[self.start[i]..self.start[i + 1]].iter().map(|&(j, v)| v * self.x[j]).sum();
        self.qp.b[i] - ax
    }

    /// The row not in the active set that `x` violates most, by distance to its hyperplane
    /// (`(a' x - b) / |a|`: rows of every scale compete fairly), if any row is violated beyond
    /// the tolerance.
    fn most_violated(&self) -> Option<usize> {
        // Branch-free on which rows are violated (their pattern is not predictable): a row
        // that does not compete gets an infinite distance; the first smallest one wins.
        let tol = self.settings.tol;
        let (mut best, mut best_dist) = (None, f64::INFINITY);
        for i in 0..self.qp.m() {
            let s = self.slack(i);
            let dist = if s < -tol && !self.is_active[i] { s * self.inv_norm[i] } else { f64::INFINITY };
            if dist < best_dist {
                (best, best_dist) = (Some(i), dist);
            }
        }
        best
    }

    /// Directions for adding row `p` (written as `-a_p' x >= -b_p`): primal `z`, dual `r`.
    fn directions(&mut self, p: usize) {
        let q = self.active.len();
        let row = &self.nz[self.start[p]..self.start[p + 1]];
        self.f.jt_times_sparse_into(row, -1.0, &mut self.d);
        self.f.j_tail_times_into(&self.d, q, &mut self.z);
        // A row the active ones do not touch through `J` (a bound on a variable `H` does not
        // couple) leaves their multipliers alone.
        if self.d[..q].iter().all(|&v| v == 0.0) {
            self.r[..q].fill(0.0);
        } else {
            self.f.r_solve_into(&self.d, q, &mut self.r);
        }
    }

    /// Bring row `p` into the active set, stepping as Goldfarb-Idnani's step 2 does until it
    /// is in (`Ok(true)`), or report that it cannot be (`warm`: stop instead of dropping rows).
    fn add(&mut self, p: usize, warm: bool) -> Result<bool, QpError> {
        let mut u_p = 0.0;
        loop {
            self.iterations += 1;
            if self.iterations > self.settings.max_iter {
                return Err(QpError::MaxIterations);
            }
            self.directions(p);
            let q = self.active.len();
            // Partial step: the largest that keeps every active multiplier non-negative.
            let mut t1 = f64::INFINITY;
            let mut drop = None;
            for j in 0..q {
                if self.r[j] > 0.0 {
                    let t = self.u[j] / self.r[j];
                    if t < t1 {
                        t1 = t;
                        drop = Some(j);
                    }
                }
            }
            // Full step: the one that makes row p hold with equality.
            let zz = dot(&self.z, &self.z);
            let s_p = self.slack(p);
            let zn: f64 = -self.nz[self.start[p]..self.start[p + 1]].iter().map(|&(j, v)| self.z[j] * v).sum::<f64>();
            let t2 = if zz <= 1e-30 || zn <= 0.0 { f64::INFINITY } else { (-s_p / zn).max(0.0) };
            let t = t1.min(t2);
            if !t.is_finite() {
                return if warm { Ok(false) } else { Err(QpError::Infeasible) };
            }
            if warm && t1 < t2 {
                return Ok(false);
            }
            if t2.is_finite() {
                for (xi, zi) in self.x.iter_mut().zip(&self.z) {
                    *xi += t * zi;
                }
            }
            for j in 0..q {
                self.u[j] -= t * self.r[j];
            }
            u_p += t;
            if t2 <= t1 {
                if !self.f.add_column(&mut self.d, q) {
                    return Err(QpError::Numerical);
                }
                self.active.push(p);
                self.is_active[p] = true;
                self.u.push(u_p);
                return Ok(true);
            }
            if let Some(j) = drop {
                self.drop_row(j);
            }
            if self.x.iter().any(|v| !v.is_finite()) {
                return Err(QpError::Numerical);
            }
        }
    }

    fn drop_row(&mut self, j: usize) {
        self.is_active[self.active.remove(j)] = false;
        self.u.remove(j);
        self.f.delete_column(j, self.active.len() + 1);
    }

    /// Add guessed row `p` if it is violated or tight and adding it needs no drop (`add`
    /// in warm mode changes nothing unless it adds the row).
    fn try_warm(&mut self, p: usize) -> Result<(), QpError> {
        if self.is_active[p] || self.slack(p) > self.settings.tol {
            return Ok(());
        }
        self.add(p, true).map(drop)
    }

    fn run(&mut self) -> Result<(), QpError> {
        while let Some(p) = self.most_violated() {
            self.add(p, false)?;
        }
        Ok(())
    }

    fn finish(self) -> Result<Solution, QpError> {
        if self.x.iter().any(|v| !v.is_finite()) {
            return Err(QpError::Numerical);
        }
        let objective = self.qp.objective(&self.x);
        Ok(Solution { objective, x: self.x, active: self.active, multipliers: self.u, iterations: self.iterations })
    }
}
