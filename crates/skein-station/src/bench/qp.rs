//! `skein bench qp`: record the QPs the controllers solve in the transition benchmark's
//! flights (a fixture: an MCAP file of `skein.Qp` on `/qp`), then solve every recorded QP with
//! both solvers, skein-qp's dual active set and clarabel, and compare them: solve times, and
//! whether they agree (objective, constraints, active set) (`docs/qp.md`).

use std::{path::Path, time::Instant};

use skein_log::{LogError, LogReader, LogWriter, SchemaId, qp::QpRecord, topics};
use skein_metrics::QpStats;
use skein_mpc::{DenseQp, clarabel_dense};

use crate::{
    FlightConfig, SimOptions,
    bench::{BenchError, TransitionSpec, bench_config, random_drones, trial_seed},
    observer::{FlightObserver, RoundView},
};

/// Writes every QP of every round into the fixture.
struct Recorder {
    writer: LogWriter,
    count: u64,
}

impl FlightObserver for Recorder {
    fn on_round(&mut self, view: &RoundView<'_>) {
        for d in view.drones {
            for qp in d.qps {
                let rec = to_record(view.t_ns, d.drone as u32, qp);
                self.writer.write(topics::QP, SchemaId::Qp, self.count, &rec);
                self.count += 1;
            }
        }
    }
}

/// The sparse record of a dense QP.
pub fn to_record(t_ns: u64, drone: u32, qp: &DenseQp) -> QpRecord {
    let n = qp.n;
    let nz = |v: f64| v != 0.0;
    let h = (0..n)
        .flat_map(|i| (i..n).map(move |j| (i, j)))
        .filter(|&(i, j)| nz(qp.h[i * n + j]))
        .map(|(i, j)| (i as u32, j as u32, qp.h[i * n + j]))
        .collect();
    let a = (0..qp.m())
        .flat_map(|r| (0..n).map(move |j| (r, j)))
        .filter(|&(r, j)| nz(qp.a[r * n + j]))
        .map(|(r, j)| (r as u32, j as u32, qp.a[r * n + j]))
        .collect();
    QpRecord { t_ns, drone, n: n as u32, h, g: qp.g.clone(), a, b: qp.b.clone() }
}

/// The dense QP of a record; `None` if an index is out of range.
pub fn from_record(r: &QpRecord) -> Option<DenseQp> {
    let (n, m) = (r.n as usize, r.b.len());
    if r.g.len() != n {
        return None;
    }
    let (mut h, mut a) = (vec![0.0; n * n], vec![0.0; m * n]);
    for &(i, j, v) in &r.h {
        let (i, j) = (i as usize, j as usize);
        if i >= n || j >= n {
            return None;
        }
        h[i * n + j] = v;
        h[j * n + i] = v;
    }
    for &(row, j, v) in &r.a {
        let (row, j) = (row as usize, j as usize);
        if row >= m || j >= n {
            return None;
        }
        a[row * n + j] = v;
    }
    Some(DenseQp { n, h, g: r.g.clone(), a, b: r.b.clone() })
}

/// Fly the transition benchmark (`agents` x `trials`, seeded as `skein bench transitions`)
/// recording every QP into the fixture at `path`; returns how many it holds.
pub fn record(
    template: &FlightConfig,
    spec: &TransitionSpec,
    agents: &[usize],
    trials: usize,
    seed: u64,
    path: &Path,
    mut progress: impl FnMut(usize, usize),
) -> Result<u64, BenchError> {
    let mut cfg = bench_config(template, spec);
    cfg.mpc.solver.record = true;
    let mut rec = Recorder { writer: LogWriter::create(path)?, count: 0 };
    let total = agents.len() * trials;
    for (a, &n) in agents.iter().enumerate() {
        for trial in 0..trials {
            let ts = trial_seed(seed, n, trial);
            let flight = cfg.with_drones(random_drones(&cfg, spec, n, ts)?)?;
            crate::run_sim_watched(&flight, ts, &SimOptions::default(), Some(&mut rec), None)?;
            progress(a * trials + trial + 1, total);
        }
    }
    let count = rec.count;
    rec.writer.finish()?;
    Ok(count)
}

/// Every QP of a fixture.
pub fn read(path: &Path) -> Result<Vec<DenseQp>, LogError> {
    let log = LogReader::open(path)?;
    let records: Vec<QpRecord> = log.decode_all(topics::QP)?;
    records
        .iter()
        .map(|r| from_record(r).ok_or_else(|| LogError::Decode(topics::QP.into(), "index out of range".into())))
        .collect()
}

/// How one QP's two solutions compare.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agreement {
    /// `|f_as - f_cl| / max(|f_cl|, 1)`.
    pub objective_rel: f64,
    /// Largest constraint violation of the active-set solution (`max(A x - b, 0)`).
    pub violation: f64,
    /// Largest `|x_as - x_cl|`.
    pub x_diff: f64,
    /// The active sets: `Some(equal)` where the problem is not degenerate (every row either
    /// clearly active, multiplier > 1e-6, or clearly slack, > 1e-6), `None` where it is.
    pub same_active_set: Option<bool>,
}

/// True if the rows `rows` of `qp`'s `A` are linearly independent (modified Gram-Schmidt).
fn independent(qp: &DenseQp, rows: &[usize]) -> bool {
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(rows.len());
    for &r in rows {
        let mut v = qp.row(r).to_vec();
        let norm0 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        for b in &basis {
            let d: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
            v.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm <= 1e-9 * norm0.max(1e-300) {
            return false;
        }
        basis.push(v.into_iter().map(|x| x / norm).collect());
    }
    true
}

/// Solve `qp` with both solvers and compare; `None` when either fails. The active sets are
/// compared where the problem is not degenerate: every row clearly active or clearly inactive
/// by both answers (see the body) and independent active rows (their multipliers are then
/// unique).
pub fn agreement(qp: &DenseQp) -> Option<Agreement> {
    let mine = skein_qp::solve(qp, &skein_qp::Settings::default()).ok()?;
    let (x, z) = clarabel_dense(qp).ok()?;
    Some(compare_solutions(qp, &mine, &x, &z))
}

/// How skein-qp's solution `mine` and clarabel's `(x, z)` of `qp` compare ([`agreement`]).
pub fn compare_solutions(qp: &DenseQp, mine: &skein_qp::Solution, x: &[f64], z: &[f64]) -> Agreement {
    let (fa, fc) = (qp.objective(&mine.x), qp.objective(x));
    let x_diff = mine.x.iter().zip(x).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    let slack = |i: usize| qp.b[i] - qp.row(i).iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
    let z_max = z.iter().copied().fold(1.0, f64::max);
    let mut u = vec![0.0; qp.m()];
    for (&i, &ui) in mine.active.iter().zip(&mine.multipliers) {
        u[i] = ui;
    }
    let our_slack = |i: usize| qp.b[i] - qp.row(i).iter().zip(&mine.x).map(|(a, b)| a * b).sum::<f64>();
    // Each row, by each answer: clearly active (multiplier above 1e-4 of the largest, slack
    // under 1e-5), clearly inactive (multiplier under 1e-6 of it, slack over 1e-5), or neither.
    // Clarabel's interior-point answer is accurate to about 1e-4 in x here, so closer calls are
    // not a verdict on either solver: a QP with such a row is counted degenerate.
    let class = |mult: f64, slack: f64| match (mult > 1e-4 * z_max, slack < 1e-5) {
        (true, true) => Some(true),
        (false, false) if mult < 1e-6 * z_max => Some(false),
        _ => None,
    };
    let ours: Option<Vec<bool>> = (0..qp.m()).map(|i| class(u[i], our_slack(i))).collect();
    let theirs: Option<Vec<bool>> = (0..qp.m()).map(|i| class(z[i], slack(i))).collect();
    let same_active_set = match (ours, theirs) {
        (Some(o), Some(t)) => {
            let active: Vec<usize> = (0..qp.m()).filter(|&i| t[i]).collect();
            independent(qp, &active).then_some(o == t)
        }
        _ => None,
    };
    Agreement {
        objective_rel: (fa - fc).abs() / fc.abs().max(1.0),
        violation: qp.violation(&mine.x),
        x_diff,
        same_active_set,
    }
}

/// Both solvers on a fixture.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Comparison {
    /// QPs in the fixture.
    pub qps: usize,
    /// Variables and rows: median and largest.
    pub n_median: usize,
    /// ...
    pub n_max: usize,
    /// ...
    pub m_median: usize,
    /// ...
    pub m_max: usize,
    /// skein-qp's solve times (us).
    pub active_set: QpStats,
    /// clarabel's solve times (us), at the controller's settings.
    pub clarabel: QpStats,
    /// QPs both solved.
    pub both_solved: usize,
    /// QPs both found infeasible (the controller then softens its walls).
    pub both_infeasible: usize,
    /// QPs where one solver failed and the other did not (either way), by the active set's
    /// status.
    pub status_differs: usize,
    /// Largest objective difference (relative) and constraint violation.
    pub max_objective_rel: f64,
    /// ...
    pub max_violation: f64,
    /// Largest solution difference (m or slack units).
    pub max_x_diff: f64,
    /// Non-degenerate QPs, and of those, with the same active set.
    pub non_degenerate: usize,
    /// ...
    pub same_active_set: usize,
}

/// `f()` and its wall time (us).
fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let out = f();
    (out, t.elapsed().as_secs_f64() * 1e6)
}

/// Time both solvers on every QP and compare their solutions.
pub fn compare(qps: &[DenseQp], mut progress: impl FnMut(usize, usize)) -> Comparison {
    let median = |mut v: Vec<usize>| {
        v.sort_unstable();
        v.get(v.len() / 2).copied().unwrap_or(0)
    };
    let (ns, ms): (Vec<usize>, Vec<usize>) = qps.iter().map(|q| (q.n, q.m())).unzip();
    let (mut mine, mut theirs) = (Vec::with_capacity(qps.len()), Vec::with_capacity(qps.len()));
    let settings = skein_mpc::SolverParams::default();
    let mut c = Comparison {
        qps: qps.len(),
        n_median: median(ns.clone()),
        n_max: ns.iter().copied().max().unwrap_or(0),
        m_median: median(ms.clone()),
        m_max: ms.iter().copied().max().unwrap_or(0),
        active_set: QpStats::from_samples(&[]),
        clarabel: QpStats::from_samples(&[]),
        both_solved: 0,
        both_infeasible: 0,
        status_differs: 0,
        max_objective_rel: 0.0,
        max_violation: 0.0,
        max_x_diff: 0.0,
        non_degenerate: 0,
        same_active_set: 0,
    };
    for (k, qp) in qps.iter().enumerate() {
        let (ours, t) = timed(|| skein_qp::solve(qp, &skein_qp::Settings::default()));
        mine.push(t);
        theirs.push(timed(|| skein_mpc::clarabel_dense_with(qp, &settings)).1);
        match (&ours, &clarabel_dense(qp)) {
            (Ok(m), Ok((x, z))) => {
                let a = compare_solutions(qp, m, x, z);
                c.both_solved += 1;
                c.max_objective_rel = c.max_objective_rel.max(a.objective_rel);
                c.max_violation = c.max_violation.max(a.violation);
                c.max_x_diff = c.max_x_diff.max(a.x_diff);
                if let Some(same) = a.same_active_set {
                    c.non_degenerate += 1;
                    c.same_active_set += usize::from(same);
                }
            }
            (Err(skein_qp::QpError::Infeasible), Err(skein_mpc::QpStatus::Infeasible)) => c.both_infeasible += 1,
            _ => c.status_differs += 1,
        }
        progress(k + 1, qps.len());
    }
    c.active_set = QpStats::from_samples(&mine);
    c.clarabel = QpStats::from_samples(&theirs);
    c
}
