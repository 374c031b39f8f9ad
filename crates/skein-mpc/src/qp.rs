//! The per-drone QP (poster's DMPC problem) assembled for clarabel, and its solution.
//!
//! Variables: the free position control points `P_2..P_{N-1}` per axis (`P_0`, `P_1` are
//! pinned by the initial position and velocity), then one slack per neighbour in conflict.
//! Cost, per axis d: `Q_d sum_k (z_d(k h) - g_d)^2 + R_d P_d^(2) G P_d^(2)T`, plus
//! `eta s^2 + slack_linear s` per slack. Constraints: input, velocity and workspace boxes on
//! control points (hence on the whole continuous curve) and the collision rows.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use skein_types::{State, Vec3};

use crate::{DmpcParams, collision::Conflict, horizon::Horizon};

/// How a QP solve ended, clarabel's `SolverStatus` folded into what the controller needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// Solved to the requested tolerance.
    Solved,
    /// Solved to clarabel's reduced tolerance.
    AlmostSolved,
    /// The constraints cannot be met (hard boxes conflict with the initial state).
    Infeasible,
    /// Iteration limit reached.
    MaxIterations,
    /// Numerical trouble, lack of progress, or another non-solution status.
    NumericalError,
    /// The problem could not be set up (dimensions or settings rejected).
    SetupError,
}

impl QpStatus {
    /// True when the solution may be used.
    pub fn is_usable(self) -> bool {
        matches!(self, Self::Solved | Self::AlmostSolved)
    }

    fn from_clarabel(s: SolverStatus) -> Self {
        match s {
            SolverStatus::Solved => Self::Solved,
            SolverStatus::AlmostSolved => Self::AlmostSolved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Self::Infeasible,
            SolverStatus::MaxIterations | SolverStatus::MaxTime => Self::MaxIterations,
            _ => Self::NumericalError,
        }
    }
}

/// A solved (or failed) QP.
#[derive(Debug, Clone)]
pub(crate) struct QpSolution {
    pub status: QpStatus,
    /// Position control points per axis, pinned ones included (`[axis][l]`).
    pub ctrl: [Vec<f64>; 3],
    /// Slack values per conflict.
    pub slacks: Vec<f64>,
    pub iterations: u32,
}

/// Dense rows `a x <= b` and a dense upper-triangular cost, converted to CSC at the end.
struct Builder {
    n_var: usize,
    hess: Vec<(usize, usize, f64)>,
    q: Vec<f64>,
    a_cols: Vec<Vec<(usize, f64)>>,
    b: Vec<f64>,
}

impl Builder {
    fn new(n_var: usize) -> Self {
        Self { n_var, hess: Vec::new(), q: vec![0.0; n_var], a_cols: vec![Vec::new(); n_var], b: Vec::new() }
    }

    /// Add `sum coef_i x_i <= rhs` (zero coefficients skipped).
    fn row(&mut self, coefs: impl IntoIterator<Item = (usize, f64)>, rhs: f64) {
        let r = self.b.len();
        for (i, v) in coefs {
            if v != 0.0 {
                self.a_cols[i].push((r, v));
            }
        }
        self.b.push(rhs);
    }

    /// Add `lo <= sum coef_i x_i + c0 <= hi` as two rows.
    fn boxed(&mut self, coefs: &[(usize, f64)], c0: f64, lo: f64, hi: f64) {
        self.row(coefs.iter().copied(), hi - c0);
        self.row(coefs.iter().map(|&(i, v)| (i, -v)), c0 - lo);
    }

    fn csc_upper(&self) -> CscMatrix<f64> {
        let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); self.n_var];
        for &(i, j, v) in &self.hess {
            cols[j].push((i, v));
        }
        to_csc(self.n_var, cols)
    }
}

fn to_csc(n_rows: usize, mut cols: Vec<Vec<(usize, f64)>>) -> CscMatrix<f64> {
    let mut colptr = vec![0];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for col in &mut cols {
        col.sort_by_key(|e| e.0);
        for &(r, v) in col.iter() {
            rowval.push(r);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n_rows, cols.len(), colptr, rowval, nzval)
}

/// Build and solve the QP for initial state `x0` and goal `goal`.
pub(crate) fn solve(h: &Horizon, p: &DmpcParams, x0: &State, goal: &Vec3, conflicts: &[Conflict]) -> QpSolution {
    let nf = h.n_free();
    let n_var = 3 * nf + conflicts.len();
    let var = |d: usize, l: usize| d * nf + (l - 2);
    let mut bld = Builder::new(n_var);
    let mut fixed = [[0.0; 2]; 3];
    for d in 0..3 {
        fixed[d] = [x0.pos_world[d], x0.pos_world[d] + h.p1_gain * x0.vel_world[d]];
        axis_terms(h, p, d, &fixed[d], goal[d], x0.vel_world[d], &var, &mut bld);
    }
    for (c, conflict) in conflicts.iter().enumerate() {
        let s = 3 * nf + c;
        bld.hess.push((s, s, 2.0 * p.eta));
        bld.q[s] = p.slack_linear;
        bld.row([(s, -1.0)], 0.0);
        for row in &conflict.rows {
            // sum_l e_l (w . P_l) + s >= rhs  <=>  -sum_free ... - s <= fixed part - rhs
            let fixed_part: f64 = (0..3).map(|d| row.w[d] * (row.e[0] * fixed[d][0] + row.e[1] * fixed[d][1])).sum();
            let coefs: Vec<(usize, f64)> = (0..3)
                .flat_map(|d| (2..h.n).map(move |l| (d, l)))
                .map(|(d, l)| (var(d, l), -row.e[l] * row.w[d]))
                .filter(|&(_, v)| v.abs() > 1e-12)
                .collect();
            if coefs.is_empty() {
                continue; // fixed by the current state: nothing the plan can change
            }
            bld.row(coefs.into_iter().chain([(s, -1.0)]), fixed_part - row.rhs);
        }
    }
    run_clarabel(h, p, &bld, &fixed, conflicts.len())
}

/// Cost and box constraints of one axis.
#[allow(clippy::too_many_arguments)]
fn axis_terms(
    h: &Horizon,
    p: &DmpcParams,
    d: usize,
    fixed: &[f64; 2],
    goal: f64,
    v0: f64,
    var: &dyn Fn(usize, usize) -> usize,
    bld: &mut Builder,
) {
    let n = h.n;
    let w = &h.track_outer * p.q_pos[d] + &h.energy * (p.q_acc * p.r_acc[d]) + &h.vel_end_outer * p.q_vel_end;
    for l in 2..n {
        for m in l..n {
            bld.hess.push((var(d, l), var(d, m), 2.0 * w[(l, m)]));
        }
        let cross: f64 = (0..2).map(|f| w[(l, f)] * fixed[f]).sum();
        bld.q[var(d, l)] = 2.0 * cross - 2.0 * p.q_pos[d] * goal * h.track_sum[l];
    }
    // Derivative control points: c_j = sum_l M[l, j] P_l, split into fixed and free parts.
    let split = |m: &nalgebra::DMatrix<f64>, j: usize| {
        let c0: f64 = (0..2).map(|l| m[(l, j)] * fixed[l]).sum();
        let coefs: Vec<(usize, f64)> = (2..n).map(|l| (var(d, l), m[(l, j)])).collect();
        (coefs, c0)
    };
    let a_max = p.acc_max_mps2[d];
    for j in 0..h.m2.ncols() {
        let (coefs, c0) = split(&h.m2, j);
        bld.boxed(&coefs, c0, -a_max, a_max);
    }
    // Velocity control point 0 is v0 itself; tolerate an initial overspeed while braking.
    // Rows the input bounds already imply are left out: they cannot bind.
    let v_max = p.vel_max_mps[d].max(v0.abs());
    for j in 1..h.m1.ncols() {
        let bound = if j == 1 { v_max } else { p.vel_max_mps[d] };
        if v0.abs() + a_max * h.vel_reach[j] > bound {
            let (coefs, c0) = split(&h.m1, j);
            bld.boxed(&coefs, c0, -bound, bound);
        }
    }
    let (lo, hi) = (p.workspace_min[d] + p.workspace_margin_m, p.workspace_max[d] - p.workspace_margin_m);
    for l in 2..n {
        let centre = fixed[0] + v0 * h.greville[l];
        let reach = a_max * h.pos_reach[l];
        if centre - reach < lo || centre + reach > hi {
            bld.boxed(&[(var(d, l), 1.0)], 0.0, lo, hi);
        }
    }
}

fn run_clarabel(h: &Horizon, p: &DmpcParams, bld: &Builder, fixed: &[[f64; 2]; 3], n_slack: usize) -> QpSolution {
    let nf = h.n_free();
    let failed = |status| QpSolution { status, ctrl: [vec![], vec![], vec![]], slacks: vec![], iterations: 0 };
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(p.solver.max_iter)
        .tol_gap_abs(p.solver.tol)
        .tol_gap_rel(p.solver.tol)
        .tol_feas(p.solver.tol)
        .iterative_refinement_enable(p.solver.refine)
        .build();
    let Ok(settings) = settings else { return failed(QpStatus::SetupError) };
    let a = to_csc(bld.b.len(), bld.a_cols.clone());
    let cones = [SupportedConeT::NonnegativeConeT(bld.b.len())];
    let Ok(mut solver) = DefaultSolver::new(&bld.csc_upper(), &bld.q, &a, &bld.b, &cones, settings) else {
        return failed(QpStatus::SetupError);
    };
    solver.solve();
    let sol = &solver.solution;
    let mut status = QpStatus::from_clarabel(sol.status);
    if status.is_usable() && sol.x.iter().any(|v| !v.is_finite()) {
        status = QpStatus::NumericalError;
    }
    if !status.is_usable() {
        return QpSolution { iterations: sol.iterations, ..failed(status) };
    }
    let ctrl = std::array::from_fn(|d| {
        let mut c = fixed[d].to_vec();
        c.extend_from_slice(&sol.x[d * nf..(d + 1) * nf]);
        c
    });
    let slacks = sol.x[3 * nf..3 * nf + n_slack].iter().map(|s| s.max(0.0)).collect();
    QpSolution { status, ctrl, slacks, iterations: sol.iterations }
}
