//! The per-drone QP (poster's DMPC problem), assembled dense, and its solution.
//!
//! Variables: the free position control points `P_2..P_{N-1}` per axis (`P_0`, `P_1` are
//! pinned by the initial position and velocity), a near-term and a far slack per neighbour
//! in conflict, and one workspace slack. Cost, per axis d: `Q_d sum_k (z_d(k h) - g_d)^2 +
//! q_a R_d P_d^(2) G P_d^(2)T`, plus `w (eta s^2 + slack_linear s)` per slack, w =
//! `slack_near_weight` for near-term and workspace slacks and 1 for far ones. Constraints: input and velocity
//! boxes (hard) and workspace box on control points, hence on the whole continuous curve,
//! and the collision rows (soft; hard, without slack variables, in a recursively feasible
//! round's first try, [`Softness::HARD`]). The workspace box is hard, unless that makes the problem
//! infeasible: a box on control points is stricter than one on the curve, and a drone pushed
//! towards a wall by its neighbours can have a stoppable curve whose control points poke
//! out. The controller then solves again with the workspace slack free ([`Softness::ALL`]).
//!
//! The QP goes to skein-qp's dense dual active-set solver ([`SolverKind::ActiveSet`], the
//! default) or to clarabel ([`SolverKind::Clarabel`], the reference): the same problem, the
//! same optimum (`docs/qp.md`).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use skein_types::{State, Vec3};

use crate::{DmpcParams, SolverKind, collision::Conflict, horizon::Horizon};

/// How a QP solve ended, clarabel's `SolverStatus` folded into what the controller needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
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
    /// Near-term slack per conflict (m).
    pub slacks: Vec<f64>,
    /// Far slack per conflict (m): the part of the horizon that is not flown before replanning.
    pub far_slacks: Vec<f64>,
    /// Workspace slack (m): how far control points lie outside the (shrunk) workspace.
    pub wall_slack: f64,
    pub iterations: u32,
    /// The QP as solved, when `solver.record` is set.
    pub qp: Option<skein_qp::DenseQp>,
}

/// The QP as it is assembled: dense `H` (both triangles), `g`, and rows `a x <= b`
/// (row-major). Both solvers take it as a [`skein_qp::DenseQp`]; clarabel gets its nonzeros.
struct Builder {
    n_var: usize,
    h: Vec<f64>,
    q: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
}

impl Builder {
    /// A builder for `n_var` variables and at most `max_rows` rows (space reserved once).
    fn new(n_var: usize, max_rows: usize) -> Self {
        let (h, q, a) = (vec![0.0; n_var * n_var], vec![0.0; n_var], Vec::with_capacity(max_rows * n_var));
        Self { n_var, h, q, a, b: Vec::with_capacity(max_rows) }
    }

    /// Add `v` to `H[i, j]` and `H[j, i]` (`i <= j`: the upper-triangle entry).
    fn hess(&mut self, i: usize, j: usize, v: f64) {
        self.h[i * self.n_var + j] += v;
        if i != j {
            self.h[j * self.n_var + i] += v;
        }
    }

    /// Add `sum coef_i x_i <= rhs`.
    fn row(&mut self, coefs: impl IntoIterator<Item = (usize, f64)>, rhs: f64) {
        let at = self.a.len();
        self.a.resize(at + self.n_var, 0.0);
        for (i, v) in coefs {
            self.a[at + i] += v;
        }
        self.b.push(rhs);
    }

    /// Add `lo <= sum coef_i x_i + c0 <= hi` as two rows.
    fn boxed(&mut self, coefs: &[(usize, f64)], c0: f64, lo: f64, hi: f64) {
        self.row(coefs.iter().copied(), hi - c0);
        self.row(coefs.iter().map(|&(i, v)| (i, -v)), c0 - lo);
    }

    fn into_dense(self) -> skein_qp::DenseQp {
        skein_qp::DenseQp { n: self.n_var, h: self.h, g: self.q, a: self.a, b: self.b }
    }
}

fn to_csc(n_rows: usize, cols: Vec<Vec<(usize, f64)>>) -> CscMatrix<f64> {
    let mut colptr = vec![0];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for col in &cols {
        for &(r, v) in col {
            rowval.push(r);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n_rows, cols.len(), colptr, rowval, nzval)
}

/// Which constraints of the QP a slack may relax.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Softness {
    /// Collision rows share a near and a far slack per neighbour; hard otherwise (no slack
    /// variables at all).
    pub collisions: bool,
    /// The workspace slack is free, penalised like a collision slack; pinned to zero otherwise.
    pub walls: bool,
}

impl Softness {
    /// Every row hard: a recursively feasible round's first try.
    pub const HARD: Self = Self { collisions: false, walls: false };
    /// Soft collision rows, hard walls: the usual QP.
    pub const COLLISIONS: Self = Self { collisions: true, walls: false };
    /// Soft collision rows and walls: when hard walls make the QP infeasible.
    pub const ALL: Self = Self { collisions: true, walls: true };
}

/// Build and solve the QP for initial state `x0` and goal `goal`; `acc_ref`, per axis, the
/// acceleration control points the new plan's may move at most `acc_change_max_mps2` from
/// (recursive feasibility: the previous plan's, shifted), if any.
pub(crate) fn solve(
    h: &Horizon,
    p: &DmpcParams,
    (x0, acc_ref): (&State, Option<&[Vec<f64>; 3]>),
    goal: &Vec3,
    conflicts: &[Conflict],
    soft: Softness,
) -> QpSolution {
    let nf = h.n_free();
    // Slack variables per kind (near, far): one per conflict, none when collisions are hard.
    let nc = if soft.collisions { conflicts.len() } else { 0 };
    // Variables: free control points, near slacks, far slacks, workspace slack.
    let wall = 3 * nf + 2 * nc;
    let var = |d: usize, l: usize| d * nf + (l - 2);
    // Per axis at most a pair of rows per acceleration, velocity and position control point.
    let max_rows = 18 * h.n + wall + 1 + conflicts.iter().map(|c| c.rows.len()).sum::<usize>();
    let mut bld = Builder::new(wall + 1, max_rows);
    let mut fixed = [[0.0; 2]; 3];
    for d in 0..3 {
        fixed[d] = [x0.pos_world[d], x0.pos_world[d] + h.p1_gain * x0.vel_world[d]];
        // Hard walls: the workspace rows leave the slack out, and its own cost holds it at 0.
        let wall_col = soft.walls.then_some(wall);
        let start = (&fixed[d], x0.vel_world[d], acc_ref.map(|r| &r[d][..]));
        axis_terms(h, p, d, start, goal[d], (&var, wall_col), &mut bld);
    }
    for s in 3 * nf..=wall {
        let far = s >= 3 * nf + nc && s < wall;
        let weight = if far { 1.0 } else { p.slack_near_weight };
        bld.hess(s, s, 2.0 * p.eta * weight);
        bld.q[s] = p.slack_linear * weight;
        bld.row([(s, -1.0)], 0.0);
    }
    for (c, conflict) in conflicts.iter().enumerate() {
        for row in &conflict.rows {
            let s = soft.collisions.then(|| if row.near { 3 * nf + c } else { 3 * nf + nc + c });
            // sum_l e_l (w . P_l) + s >= rhs  <=>  -sum_free ... - s <= fixed part - rhs
            let fixed_part: f64 =
                (0..3).map(|d| row.w[d] * (row.e.coef(0) * fixed[d][0] + row.e.coef(1) * fixed[d][1])).sum();
            let window = row.e.first.max(2)..(row.e.first + p.degree + 1).min(h.n);
            let coefs = (0..3)
                .flat_map(|d| window.clone().map(move |l| (d, l)))
                .map(|(d, l)| (var(d, l), -row.e.coef(l) * row.w[d]))
                .filter(|&(_, v)| v.abs() > 1e-12);
            if coefs.clone().next().is_none() {
                continue; // fixed by the current state: nothing the plan can change
            }
            bld.row(coefs.chain(s.map(|s| (s, -1.0))), fixed_part - row.rhs);
        }
    }
    let qp = bld.into_dense();
    let mut sol = match p.solver.kind {
        SolverKind::Clarabel => run_clarabel(h, p, &qp, &fixed, 2 * nc),
        SolverKind::ActiveSet => run_active_set(h, &qp, &fixed, 2 * nc),
    };
    if p.solver.record {
        sol.qp = Some(qp);
    }
    if sol.slacks.len() == 2 * nc {
        sol.far_slacks = sol.slacks.split_off(nc);
    }
    if !soft.collisions && sol.status.is_usable() {
        (sol.slacks, sol.far_slacks) = (vec![0.0; conflicts.len()], vec![0.0; conflicts.len()]);
    }
    sol
}

/// Cost and box constraints of one axis; `(fixed, v0, acc_ref)` are the pinned control
/// points, the initial velocity and the reference acceleration control points, `(var, wall)`
/// the variable index map and the workspace slack (`None`: hard walls).
fn axis_terms(
    h: &Horizon,
    p: &DmpcParams,
    d: usize,
    (fixed, v0, acc_ref): (&[f64; 2], f64, Option<&[f64]>),
    goal: f64,
    (var, wall): (&dyn Fn(usize, usize) -> usize, Option<usize>),
    bld: &mut Builder,
) {
    let n = h.n;
    let w = &h.track_outer * p.q_pos[d] + &h.energy * (p.q_acc * p.r_acc[d]) + &h.vel_end_outer * p.q_vel_end;
    for l in 2..n {
        for m in l..n {
            bld.hess(var(d, l), var(d, m), 2.0 * w[(l, m)]);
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
    // Recursive feasibility: the plan also ends without acceleration, so that it can be
    // shifted by a round and held (last three control points equal).
    let last_acc = h.m2.ncols() - 1;
    for j in 0..h.m2.ncols() {
        let (coefs, c0) = split(&h.m2, j);
        let bound = if p.recursive_feasibility && j == last_acc { END_REST_MPS2 } else { a_max };
        // Bounded change round the reference, clamped into the bounds first: a reference that
        // is only a projection (after a brake) may overshoot them, and the interval must
        // never be empty.
        let (lo, hi) = match acc_ref.and_then(|r| r.get(j)) {
            Some(&a) => {
                let (a, da) = (a.clamp(-bound, bound), p.acc_change_max_mps2[d]);
                ((a - da).max(-bound), (a + da).min(bound))
            }
            None => (-bound, bound),
        };
        bld.boxed(&coefs, c0, lo, hi);
    }
    // Velocity control point 0 is v0 itself; tolerate an initial overspeed while braking.
    // Rows the input bounds already imply are left out: they cannot bind.
    let v_max = p.vel_max_mps[d].max(v0.abs());
    let last = h.m1.ncols() - 1;
    for j in 1..h.m1.ncols() {
        let bound = if j == 1 { v_max } else { p.vel_max_mps[d] };
        // Ending at rest: the last velocity control point is the end velocity.
        let rest = p.end_at_rest || p.recursive_feasibility;
        let (bound, always) = if rest && j == last { (END_REST_MPS, true) } else { (bound, false) };
        if always || v0.abs() + a_max * h.vel_reach[j] > bound {
            let (coefs, c0) = split(&h.m1, j);
            bld.boxed(&coefs, c0, -bound, bound);
        }
    }
    let (lo, hi) = (p.workspace_min[d] + p.workspace_margin_m, p.workspace_max[d] - p.workspace_margin_m);
    for l in 2..n {
        let centre = fixed[0] + v0 * h.greville[l];
        let reach = a_max * h.pos_reach[l];
        if centre - reach < lo || centre + reach > hi {
            let slack = wall.map(|w| (w, -1.0));
            bld.row([(var(d, l), 1.0)].into_iter().chain(slack), hi);
            bld.row([(var(d, l), -1.0)].into_iter().chain(slack), -lo);
        }
    }
}

/// How slow a plan that ends at rest may still move at its end (m/s).
const END_REST_MPS: f64 = 1e-6;
/// How much acceleration a recursively feasible plan may keep at its end (m/s^2).
const END_REST_MPS2: f64 = 1e-6;

/// A solve that gave nothing usable.
fn failed(status: QpStatus, iterations: u32) -> QpSolution {
    QpSolution {
        status,
        ctrl: [vec![], vec![], vec![]],
        slacks: vec![],
        far_slacks: vec![],
        wall_slack: 0.0,
        iterations,
        qp: None,
    }
}

/// The controller's solution from the QP's `x`.
fn solution(
    h: &Horizon,
    x: &[f64],
    fixed: &[[f64; 2]; 3],
    n_slack: usize,
    status: QpStatus,
    iterations: u32,
) -> QpSolution {
    let nf = h.n_free();
    let ctrl = std::array::from_fn(|d| {
        let mut c = fixed[d].to_vec();
        c.extend_from_slice(&x[d * nf..(d + 1) * nf]);
        c
    });
    let slacks = x[3 * nf..3 * nf + n_slack].iter().map(|s| s.max(0.0)).collect();
    let wall_slack = x[3 * nf + n_slack].max(0.0);
    QpSolution { status, ctrl, slacks, far_slacks: vec![], wall_slack, iterations, qp: None }
}

/// Solve with skein-qp's dual active-set method.
fn run_active_set(h: &Horizon, qp: &skein_qp::DenseQp, fixed: &[[f64; 2]; 3], n_slack: usize) -> QpSolution {
    use skein_qp::QpError;
    let settings = skein_qp::Settings { tol: 1e-9, max_iter: 50 * (qp.n as u32 + qp.m() as u32) };
    match skein_qp::solve(qp, &settings) {
        Ok(s) => solution(h, &s.x, fixed, n_slack, QpStatus::Solved, s.iterations),
        Err(QpError::Infeasible) => failed(QpStatus::Infeasible, 0),
        Err(QpError::MaxIterations) => failed(QpStatus::MaxIterations, settings.max_iter),
        Err(QpError::Dimension) => failed(QpStatus::SetupError, 0),
        Err(QpError::NotConvex | QpError::NonFinite | QpError::Numerical) => failed(QpStatus::NumericalError, 0),
    }
}

/// Solve a dense QP with clarabel at its reference settings (tolerance 1e-8, refinement on):
/// the primal `x` and the multipliers `z` of `A x <= b`, or the status it ended with. For
/// validating other solvers on recorded QPs (`skein bench qp`, `docs/qp.md`).
pub fn clarabel_dense(qp: &skein_qp::DenseQp) -> Result<(Vec<f64>, Vec<f64>), QpStatus> {
    clarabel_dense_with(qp, &crate::SolverParams::reference())
}

/// [`clarabel_dense`] at `settings` (the controller's own, for timing).
pub fn clarabel_dense_with(
    qp: &skein_qp::DenseQp,
    settings: &crate::SolverParams,
) -> Result<(Vec<f64>, Vec<f64>), QpStatus> {
    let solver = clarabel_solve(qp, settings)?;
    let status = QpStatus::from_clarabel(solver.solution.status);
    if !status.is_usable() {
        return Err(status);
    }
    Ok((solver.solution.x.clone(), solver.solution.z.clone()))
}

/// Solve `qp` with clarabel (its nonzeros: `H`'s upper triangle, `A`'s columns).
fn clarabel_solve(qp: &skein_qp::DenseQp, settings: &crate::SolverParams) -> Result<DefaultSolver<f64>, QpStatus> {
    let (n, m) = (qp.n, qp.m());
    let mut hcols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    let mut acols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for j in 0..n {
        for i in 0..=j {
            let v = qp.h[i * n + j];
            if v != 0.0 {
                hcols[j].push((i, v));
            }
        }
        for r in 0..m {
            let v = qp.a[r * n + j];
            if v != 0.0 {
                acols[j].push((r, v));
            }
        }
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(settings.max_iter)
        .tol_gap_abs(settings.tol)
        .tol_gap_rel(settings.tol)
        .tol_feas(settings.tol)
        .iterative_refinement_enable(settings.refine)
        .build()
        .map_err(|_| QpStatus::SetupError)?;
    let cones = [SupportedConeT::NonnegativeConeT(m)];
    let mut solver = DefaultSolver::new(&to_csc(n, hcols), &qp.g, &to_csc(m, acols), &qp.b, &cones, settings)
        .map_err(|_| QpStatus::SetupError)?;
    solver.solve();
    Ok(solver)
}

fn run_clarabel(
    h: &Horizon,
    p: &DmpcParams,
    qp: &skein_qp::DenseQp,
    fixed: &[[f64; 2]; 3],
    n_slack: usize,
) -> QpSolution {
    let solver = match clarabel_solve(qp, &p.solver) {
        Ok(solver) => solver,
        Err(status) => return failed(status, 0),
    };
    let sol = &solver.solution;
    let mut status = QpStatus::from_clarabel(sol.status);
    if status.is_usable() && sol.x.iter().any(|v| !v.is_finite()) {
        status = QpStatus::NumericalError;
    }
    if !status.is_usable() {
        return failed(status, sol.iterations);
    }
    solution(h, &sol.x, fixed, n_slack, status, sol.iterations)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    fn setup() -> (Horizon, DmpcParams) {
        let p = DmpcParams::default();
        (Horizon::new(&p).unwrap(), p)
    }

    #[test]
    fn unconstrained_solution_matches_the_normal_equations() {
        let (h, p) = setup();
        let x0 = State { pos_world: Vec3::new(0.1, -0.2, 1.0), vel_world: Vec3::new(0.02, 0.0, -0.01) };
        let goal = Vec3::new(0.14, -0.23, 1.02);
        let sol = solve(&h, &p, (&x0, None), &goal, &[], Softness::COLLISIONS);
        assert_eq!(sol.status, QpStatus::Solved);
        for d in 0..3 {
            // Minimise P W P^T - 2 Q g sum_k b_k^T P over the free control points.
            let w = &h.track_outer * p.q_pos[d] + &h.energy * (p.q_acc * p.r_acc[d]) + &h.vel_end_outer * p.q_vel_end;
            let f = [x0.pos_world[d], x0.pos_world[d] + h.p1_gain * x0.vel_world[d]];
            let n = h.n;
            let wxx = DMatrix::from_fn(n - 2, n - 2, |i, j| w[(i + 2, j + 2)]);
            let rhs = DVector::from_fn(n - 2, |i, _| {
                p.q_pos[d] * goal[d] * h.track_sum[i + 2] - (w[(i + 2, 0)] * f[0] + w[(i + 2, 1)] * f[1])
            });
            let x = wxx.lu().solve(&rhs).unwrap();
            for l in 2..n {
                assert!(
                    (sol.ctrl[d][l] - x[l - 2]).abs() < 1e-5,
                    "axis {d} point {l}: {} vs {}",
                    sol.ctrl[d][l],
                    x[l - 2]
                );
            }
            assert_eq!(sol.ctrl[d][0], f[0]);
            assert_eq!(sol.ctrl[d][1], f[1]);
        }
    }

    #[test]
    fn input_velocity_and_workspace_bounds_hold_on_the_control_points() {
        let (h, p) = setup();
        // Near the +x wall and moving towards it, with a goal far beyond it in y and below.
        let x0 = State { pos_world: Vec3::new(1.8, 0.0, 1.0), vel_world: Vec3::new(0.5, 0.0, 0.0) };
        let sol = solve(&h, &p, (&x0, None), &Vec3::new(5.0, -9.0, -3.0), &[], Softness::COLLISIONS);
        assert!(sol.status.is_usable(), "{:?}", sol.status);
        let tol = 1e-5;
        for d in 0..3 {
            let c = DVector::from_vec(sol.ctrl[d].clone());
            let acc = h.m2.transpose() * &c;
            let vel = h.m1.transpose() * &c;
            assert!(acc.iter().all(|a| a.abs() <= p.acc_max_mps2[d] + tol), "axis {d} acc {acc:?}");
            assert!(vel.iter().skip(1).all(|v| v.abs() <= p.vel_max_mps[d].max(x0.vel_world[d].abs()) + tol));
            let (lo, hi) = (p.workspace_min[d] + p.workspace_margin_m, p.workspace_max[d] - p.workspace_margin_m);
            assert!(c.iter().skip(2).all(|x| *x >= lo - tol && *x <= hi + tol), "axis {d} ctrl {c:?}");
        }
        assert!(sol.wall_slack < 1e-6);
    }

    #[test]
    fn a_drone_rushing_at_a_wall_still_gets_a_plan_that_stops_short_of_it() {
        let (h, p) = setup();
        // Control points cannot all stay inside, so the soft workspace box must bend.
        let x0 = State { pos_world: Vec3::new(1.8, 0.0, 1.0), vel_world: Vec3::new(0.8, 0.0, 0.0) };
        assert_eq!(
            solve(&h, &p, (&x0, None), &Vec3::new(1.9, 0.0, 1.0), &[], Softness::COLLISIONS).status,
            QpStatus::Infeasible
        );
        let sol = solve(&h, &p, (&x0, None), &Vec3::new(1.9, 0.0, 1.0), &[], Softness::ALL);
        assert!(sol.status.is_usable(), "{:?}", sol.status);
        assert!(sol.wall_slack > 0.0 && sol.wall_slack < 0.1, "wall slack {}", sol.wall_slack);
        let k = skein_spline::Knots::clamped_uniform(3, 5, p.horizon_s()).unwrap();
        let pts = (0..5).map(|l| Vec3::new(sol.ctrl[0][l], sol.ctrl[1][l], sol.ctrl[2][l])).collect();
        let curve = skein_spline::Spline3::new(k, pts).unwrap();
        let furthest = (0..=100).map(|i| curve.eval(i as f64 / 100.0).x).fold(f64::MIN, f64::max);
        assert!(furthest <= p.workspace_max.x, "curve reaches x = {furthest}");
    }
}
