//! One real-time-iteration QP of a tracking MPC, solved with clarabel.
//!
//! The nonlinear problem `min sum_n ||C x_n - r_n||_W^2 + ||u_n - u_ref||_R^2 + ||u_n - u_prev,n||_Rd^2`
//! s.t. `x_{n+1} = f_n(x_n, u_n)`, `u_min <= u_n <= u_max` is linearised along a trajectory
//! `(x_bar, u_bar)` that the caller obtained by simulating `u_bar` from the current state `x_0`
//! (so `x_bar_0 = x_0` and the model defects are zero). In the deviations `du_n = u_n - u_bar_n`,
//! `dx_n = x_n - x_bar_n` the QP is
//!
//! ```text
//! min  sum_{n=1..N} ||C (x_bar_n + dx_n) - r_n||_{W_n}^2
//!    + sum_{n=0..N-1} ||u_bar_n + du_n - u_ref||_R^2 + ||u_bar_n + du_n - u_prev,n||_Rd^2
//! s.t. dx_0 = 0,  dx_{n+1} = A_n dx_n + B_n du_n,  u_min - u_bar_n <= du_n <= u_max - u_bar_n
//! ```
//!
//! with `W_n = W` for `n < N` and `W_N = W_terminal`, all weights diagonal. Sparse (multiple
//! shooting) layout: variables `[du_0 .. du_{N-1}, dx_1 .. dx_N]`, dynamics as a zero cone, input
//! boxes as a non-negative cone.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};

use super::ControlError;

/// A linearised tracking problem over a horizon of `N = a.len()` steps.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingQp {
    /// `A_n = d f_n / d x` at `(x_bar_n, u_bar_n)`, `n = 0..N-1`.
    pub a: Vec<DMatrix<f64>>,
    /// `B_n = d f_n / d u`, `n = 0..N-1`.
    pub b: Vec<DMatrix<f64>>,
    /// Linearisation states `x_bar_0 .. x_bar_N` (`N + 1`).
    pub x_bar: Vec<DVector<f64>>,
    /// Linearisation inputs `u_bar_0 .. u_bar_{N-1}`.
    pub u_bar: Vec<DVector<f64>>,
    /// Output map `C` (`ny x nx`).
    pub c: DMatrix<f64>,
    /// Output targets `r_1 .. r_N`.
    pub targets: Vec<DVector<f64>>,
    /// Diagonal output weights `W` for `n = 1..N-1`.
    pub w_stage: DVector<f64>,
    /// Diagonal output weights `W_N` at `n = N`.
    pub w_terminal: DVector<f64>,
    /// Input reference `u_ref` of the input penalty.
    pub u_ref: DVector<f64>,
    /// Diagonal input weights `R`.
    pub r_input: DVector<f64>,
    /// Previous plan `u_prev,0 .. u_prev,N-1` for the rate penalty (eq. 3.6's `Delta u`).
    pub u_prev: Vec<DVector<f64>>,
    /// Diagonal weights `Rd` of `u - u_prev`.
    pub r_rate: DVector<f64>,
    /// Lower input bound.
    pub u_min: DVector<f64>,
    /// Upper input bound.
    pub u_max: DVector<f64>,
}

/// The QP's solution.
#[derive(Debug, Clone, PartialEq)]
pub struct QpStep {
    /// `du_0 .. du_{N-1}`.
    pub du: Vec<DVector<f64>>,
    /// `dx_0 (= 0) .. dx_N`.
    pub dx: Vec<DVector<f64>>,
    /// Interior-point iterations.
    pub iterations: u32,
    /// True when clarabel reached only its reduced tolerance (`AlmostSolved`).
    pub almost: bool,
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QpSettings {
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Gap and feasibility tolerance.
    pub tol: f64,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self { max_iter: 50, tol: 1e-7 }
    }
}

impl TrackingQp {
    /// Horizon `N`.
    pub fn horizon(&self) -> usize {
        self.a.len()
    }

    fn check(&self) -> Result<(usize, usize), ControlError> {
        let n = self.horizon();
        let nx = self.x_bar.first().map_or(0, DVector::len);
        let nu = self.u_min.len();
        let ny = self.c.nrows();
        let ok = n > 0
            && nx > 0
            && nu > 0
            && self.b.len() == n
            && self.x_bar.len() == n + 1
            && self.u_bar.len() == n
            && self.targets.len() == n
            && self.u_prev.len() == n
            && self.c.ncols() == nx
            && self.a.iter().all(|a| a.shape() == (nx, nx))
            && self.b.iter().all(|b| b.shape() == (nx, nu))
            && self.x_bar.iter().all(|x| x.len() == nx)
            && self.u_bar.iter().chain(&self.u_prev).all(|u| u.len() == nu)
            && self.targets.iter().all(|r| r.len() == ny)
            && [&self.w_stage, &self.w_terminal].iter().all(|w| w.len() == ny)
            && [&self.u_ref, &self.r_input, &self.r_rate, &self.u_max].iter().all(|v| v.len() == nu);
        if ok { Ok((nx, nu)) } else { Err(ControlError::Dimension("tracking QP")) }
    }

    /// Build and solve the QP with a fresh solver.
    pub fn solve(&self, settings: &QpSettings) -> Result<QpStep, ControlError> {
        self.solve_cached(settings, &mut QpCache::default())
    }

    /// Build and solve the QP, reusing the solver in `cache` (its symbolic factorisation and
    /// allocations) when the sparsity pattern is the one it was built for; the result is the
    /// same as [`TrackingQp::solve`] up to the solver tolerance.
    pub fn solve_cached(&self, settings: &QpSettings, cache: &mut QpCache) -> Result<QpStep, ControlError> {
        let (nx, nu) = self.check()?;
        let n = self.horizon();
        let n_var = n * (nu + nx);
        let iu = |k: usize, r: usize| k * nu + r;
        let ix = |k: usize, r: usize| n * nu + (k - 1) * nx + r; // state k in 1..=N
        let mut hess = Triplets::default();
        let mut q = vec![0.0; n_var];
        for k in 0..n {
            for r in 0..nu {
                let (wu, wd) = (self.r_input[r], self.r_rate[r]);
                hess.push(iu(k, r), iu(k, r), 2.0 * (wu + wd));
                q[iu(k, r)] =
                    2.0 * (wu * (self.u_bar[k][r] - self.u_ref[r]) + wd * (self.u_bar[k][r] - self.u_prev[k][r]));
            }
        }
        for k in 1..=n {
            let w = if k == n { &self.w_terminal } else { &self.w_stage };
            let cw = self.c.transpose() * DMatrix::from_diagonal(w);
            let p = &cw * &self.c * 2.0;
            let g = &cw * (&self.c * &self.x_bar[k] - &self.targets[k - 1]) * 2.0;
            for col in 0..nx {
                for row in 0..=col {
                    hess.push(ix(k, row), ix(k, col), p[(row, col)]);
                }
                q[ix(k, col)] = g[col];
            }
        }
        // Rows: N nx dynamics equalities, then 2 N nu input bounds.
        let n_eq = n * nx;
        let mut a_mat = Triplets::default();
        let mut rhs = vec![0.0; n_eq + 2 * n * nu];
        for k in 0..n {
            // dx_{k+1} - A_k dx_k - B_k du_k = 0
            for r in 0..nx {
                let row = k * nx + r;
                a_mat.push(row, ix(k + 1, r), 1.0);
                for c in 0..nu {
                    a_mat.push(row, iu(k, c), -self.b[k][(r, c)]);
                }
                if k > 0 {
                    for c in 0..nx {
                        a_mat.push(row, ix(k, c), -self.a[k][(r, c)]);
                    }
                }
            }
            for r in 0..nu {
                let row = n_eq + 2 * (k * nu + r);
                a_mat.push(row, iu(k, r), 1.0);
                rhs[row] = self.u_max[r] - self.u_bar[k][r];
                a_mat.push(row + 1, iu(k, r), -1.0);
                rhs[row + 1] = self.u_bar[k][r] - self.u_min[r];
            }
        }
        let p_csc = hess.into_csc(n_var, n_var);
        let a_csc = a_mat.into_csc(rhs.len(), n_var);
        let cones = [SupportedConeT::ZeroConeT(n_eq), SupportedConeT::NonnegativeConeT(2 * n * nu)];
        let solver = cache.solver_for(&p_csc, &q, &a_csc, &rhs, &cones, settings)?;
        solver.solve();
        let sol = &solver.solution;
        let almost = match sol.status {
            SolverStatus::Solved => false,
            SolverStatus::AlmostSolved => true,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(ControlError::Infeasible);
            }
            s => return Err(ControlError::Solver(format!("{s:?}"))),
        };
        if sol.x.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::NonFinite("QP solution"));
        }
        let du = (0..n).map(|k| DVector::from_column_slice(&sol.x[iu(k, 0)..iu(k, 0) + nu])).collect();
        let dx = std::iter::once(DVector::zeros(nx))
            .chain((1..=n).map(|k| DVector::from_column_slice(&sol.x[ix(k, 0)..ix(k, 0) + nx])))
            .collect();
        Ok(QpStep { du, dx, iterations: sol.iterations, almost })
    }
}

/// A clarabel solver kept between the QPs of one agent, with the sparsity pattern it was built
/// for. Clarabel does not warm-start the interior-point iterates; reuse saves the ordering
/// (AMD), the symbolic factorisation and the allocations. Presolve is off so data updates are
/// always allowed.
#[derive(Default)]
pub struct QpCache {
    built: Option<CachedSolver>,
}

struct CachedSolver {
    pattern: [Vec<usize>; 4],
    settings: QpSettings,
    solver: DefaultSolver<f64>,
}

impl QpCache {
    fn solver_for(
        &mut self,
        p: &CscMatrix<f64>,
        q: &[f64],
        a: &CscMatrix<f64>,
        b: &[f64],
        cones: &[SupportedConeT<f64>],
        settings: &QpSettings,
    ) -> Result<&mut DefaultSolver<f64>, ControlError> {
        let pattern = [p.colptr.clone(), p.rowval.clone(), a.colptr.clone(), a.rowval.clone()];
        let reusable = self.built.as_ref().is_some_and(|c| c.pattern == pattern && c.settings == *settings);
        if reusable
            && let Some(c) = self.built.as_mut()
            && c.solver.update_data(&p.nzval, &q.to_vec(), &a.nzval, &b.to_vec()).is_ok()
        {
            return Ok(&mut self.built.as_mut().ok_or(ControlError::SolverSetup)?.solver);
        }
        let s = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .max_iter(settings.max_iter)
            .tol_gap_abs(settings.tol)
            .tol_gap_rel(settings.tol)
            .tol_feas(settings.tol)
            .build()
            .map_err(|_| ControlError::SolverSetup)?;
        let solver = DefaultSolver::new(p, q, a, b, cones, s).map_err(|_| ControlError::SolverSetup)?;
        let built = self.built.insert(CachedSolver { pattern, settings: *settings, solver });
        Ok(&mut built.solver)
    }
}

impl Clone for QpCache {
    /// A clone starts without a solver (it is rebuilt on first use).
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl PartialEq for QpCache {
    /// Caches never make two controllers differ.
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for QpCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpCache").field("built", &self.built.is_some()).finish()
    }
}

/// Non-zero entries `(row, col, value)` of a sparse matrix under construction; exact zeros are
/// skipped, so the pattern is the structural one (what [`QpCache`] compares).
#[derive(Default)]
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, row: usize, col: usize, v: f64) {
        if v != 0.0 {
            self.rows.push(row);
            self.cols.push(col);
            self.vals.push(v);
        }
    }

    /// The `m x n` CSC matrix (clarabel sorts the entries by column, then row).
    fn into_csc(self, m: usize, n: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(m, n, self.rows, self.cols, self.vals)
    }
}
