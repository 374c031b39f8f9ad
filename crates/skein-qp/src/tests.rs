use proptest::prelude::*;

use super::*;

/// A QP with a known optimum `x` (KKT by construction): `H = M M' + I`, the rows of `active`
/// tight at `x` with multipliers `lambda > 0`, every other row slack by `gap > 0`.
fn known(n: usize, m_rows: &[f64], active: &[bool], lambda: &[f64], gap: &[f64], x: &[f64], mm: &[f64]) -> DenseQp {
    let m = active.len();
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            h[i * n + j] = (0..n).map(|k| mm[i * n + k] * mm[j * n + k]).sum::<f64>() + if i == j { 1.0 } else { 0.0 };
        }
    }
    let a = m_rows[..m * n].to_vec();
    let mut g: Vec<f64> = (0..n).map(|i| -(0..n).map(|j| h[i * n + j] * x[j]).sum::<f64>()).collect();
    let mut b = vec![0.0; m];
    for r in 0..m {
        let ax = dot(&a[r * n..(r + 1) * n], x);
        if active[r] {
            b[r] = ax;
            for i in 0..n {
                g[i] -= lambda[r] * a[r * n + i];
            }
        } else {
            b[r] = ax + gap[r];
        }
    }
    DenseQp { n, h, g, a, b }
}

fn clarabel_solve(qp: &DenseQp) -> Vec<f64> {
    use clarabel::{algebra::CscMatrix, solver::*};
    let n = qp.n;
    let dense_to_csc = |rows: usize, cols: usize, v: &[f64], upper: bool| {
        let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
        for c in 0..cols {
            for r in 0..rows {
                let x = v[r * cols + c];
                if x != 0.0 && (!upper || r <= c) {
                    rowval.push(r);
                    nzval.push(x);
                }
            }
            colptr.push(rowval.len());
        }
        CscMatrix::new(rows, cols, colptr, rowval, nzval)
    };
    let p = dense_to_csc(n, n, &qp.h, true);
    let a = dense_to_csc(qp.m(), n, &qp.a, false);
    let settings = DefaultSettingsBuilder::default().verbose(false).build().unwrap();
    let cones = [SupportedConeT::NonnegativeConeT(qp.m())];
    let mut s = DefaultSolver::new(&p, &qp.g, &a, &qp.b, &cones, settings).unwrap();
    s.solve();
    s.solution.x.clone()
}

fn qp_strategy() -> impl Strategy<Value = (DenseQp, Vec<f64>, Vec<bool>)> {
    (2usize..12, 1usize..30).prop_flat_map(|(n, m)| {
        (
            prop::collection::vec(-1.0..1.0f64, 30 * 12),
            prop::collection::vec(prop::bool::weighted(0.3), m),
            prop::collection::vec(0.1..5.0f64, m),
            prop::collection::vec(0.01..2.0f64, m),
            prop::collection::vec(-3.0..3.0f64, n),
            prop::collection::vec(-1.0..1.0f64, n * n),
        )
            .prop_map(move |(rows, mut active, lambda, gap, x, mm)| {
                // At most n rows active (independent in general position).
                let mut count = 0;
                for a in active.iter_mut() {
                    if *a {
                        count += 1;
                        *a = count <= n;
                    }
                }
                (known(n, &rows, &active, &lambda, &gap, &x, &mm), x, active)
            })
    })
}

/// The MPC's shape: `nc` coupled variables, then `ns` that `H` does not couple (slacks), the
/// general rows using all of them and a lower bound on each slack (`-s <= 0` where active,
/// `-s <= gap - s*` below the optimum `s*` elsewhere).
fn slack_qp_strategy() -> impl Strategy<Value = (DenseQp, Vec<f64>, Vec<bool>)> {
    (1usize..8, 1usize..6, 1usize..20).prop_flat_map(|(nc, ns, mg)| {
        let (n, m) = (nc + ns, mg + ns);
        (
            prop::collection::vec(-1.0..1.0f64, mg * n),
            prop::collection::vec(prop::bool::weighted(0.4), m),
            prop::collection::vec(0.1..5.0f64, m),
            prop::collection::vec(0.01..2.0f64, m),
            prop::collection::vec(-3.0..3.0f64, n),
            prop::collection::vec(-1.0..1.0f64, n * n),
        )
            .prop_map(move |(mut rows, mut active, lambda, gap, mut x, mut mm)| {
                for s in nc..n {
                    mm[s * n..(s + 1) * n].fill(0.0);
                    let mut bound = vec![0.0; n];
                    bound[s] = -1.0;
                    rows.extend(bound);
                }
                let mut count = 0;
                for (r, a) in active.iter_mut().enumerate() {
                    if *a {
                        count += 1;
                        *a = count <= n;
                    }
                    // An active slack bound puts its slack at 0; an inactive one above 0.
                    if r >= mg {
                        x[nc + r - mg] = if *a { 0.0 } else { x[nc + r - mg].abs() + 0.1 };
                    }
                }
                (known(n, &rows, &active, &lambda, &gap, &x, &mm), x, active)
            })
    })
}

/// Solve `qp` and check it against its known optimum `x_star` and active set: `x`, the rows
/// held, the multipliers' signs, and the same optimum warm-started from the right set or from
/// every row. Returns the solution.
fn reaches_known_optimum(qp: &DenseQp, x_star: &[f64], active: &[bool]) -> Result<Solution, TestCaseError> {
    let s = solve(qp, &Settings::default()).unwrap();
    let err = s.x.iter().zip(x_star).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    prop_assert!(err < 1e-6, "x off by {err}");
    prop_assert!(qp.violation(&s.x) < 1e-8);
    let mut want: Vec<usize> = (0..active.len()).filter(|&i| active[i]).collect();
    let mut got = s.active.clone();
    want.sort_unstable();
    got.sort_unstable();
    prop_assert_eq!(got, want);
    prop_assert!(s.multipliers.iter().all(|&u| u >= -1e-12));
    for guess in [s.active.clone(), (0..qp.m()).collect::<Vec<_>>()] {
        let w = solve_warm(qp, &guess, &Settings::default()).unwrap();
        let d = w.x.iter().zip(&s.x).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        prop_assert!(d < 1e-8, "warm start off by {d}");
    }
    Ok(s)
}

/// `s`'s objective equals clarabel's on `qp` to 1e-6 (relative).
fn agrees_with_clarabel(qp: &DenseQp, s: &Solution) -> Result<(), TestCaseError> {
    let c = clarabel_solve(qp);
    let (fa, fc) = (qp.objective(&s.x), qp.objective(&c));
    prop_assert!((fa - fc).abs() <= 1e-6 * fc.abs().max(1.0), "{fa} vs {fc}");
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn slack_shaped_qps_reach_their_known_optimum((qp, x_star, active) in slack_qp_strategy()) {
        // The slacks' bounds go in first, at O(n) each (`Solver::decoupled_bounds`), before
        // any guess.
        let s = reaches_known_optimum(&qp, &x_star, &active)?;
        agrees_with_clarabel(&qp, &s)?;
    }

    #[test]
    fn random_qps_reach_their_known_optimum((qp, x_star, active) in qp_strategy()) {
        reaches_known_optimum(&qp, &x_star, &active)?;
    }

    #[test]
    fn random_qps_agree_with_clarabel((qp, _x, _a) in qp_strategy()) {
        let s = solve(&qp, &Settings::default()).unwrap();
        prop_assert!(s.multipliers.iter().all(|&u| u >= -1e-12));
        agrees_with_clarabel(&qp, &s)?;
    }
}

#[test]
fn infeasible_degenerate_and_bad_problems_give_a_status() {
    let one = |a: Vec<f64>, b: Vec<f64>| DenseQp { n: 1, h: vec![1.0], g: vec![0.0], a, b };
    // x <= 0 and x >= 1.
    assert_eq!(solve(&one(vec![1.0, -1.0], vec![0.0, -1.0]), &Settings::default()), Err(QpError::Infeasible));
    // The same row three times, and a redundant one: degenerate, still solved.
    let s = solve(&one(vec![-1.0, -1.0, -1.0, -2.0], vec![-1.0, -1.0, -1.0, -2.0]), &Settings::default()).unwrap();
    assert!((s.x[0] - 1.0).abs() < 1e-12 && s.active.len() == 1, "{s:?}");
    // Not convex, not finite, mis-sized.
    let mut bad = one(vec![1.0], vec![1.0]);
    bad.h = vec![-1.0];
    assert_eq!(solve(&bad, &Settings::default()), Err(QpError::NotConvex));
    bad.h = vec![f64::NAN];
    assert_eq!(solve(&bad, &Settings::default()), Err(QpError::NonFinite));
    bad.h = vec![1.0, 0.0];
    assert_eq!(solve(&bad, &Settings::default()), Err(QpError::Dimension));
    // No constraints: the unconstrained minimum.
    let free = DenseQp { n: 2, h: vec![2.0, 0.0, 0.0, 4.0], g: vec![-2.0, 4.0], a: vec![], b: vec![] };
    let s = solve(&free, &Settings::default()).unwrap();
    assert!((s.x[0] - 1.0).abs() < 1e-12 && (s.x[1] + 1.0).abs() < 1e-12);
    // An iteration limit is a status too.
    let many = DenseQp {
        n: 2,
        h: vec![1.0, 0.0, 0.0, 1.0],
        g: vec![-5.0, -5.0],
        a: vec![1.0, 0.0, 0.0, 1.0],
        b: vec![1.0, 1.0],
    };
    assert_eq!(solve(&many, &Settings { max_iter: 1, ..Settings::default() }), Err(QpError::MaxIterations));
}
