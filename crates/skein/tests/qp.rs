//! skein-qp's dual active-set solver against clarabel on QPs recorded from real flights of the
//! transition benchmark: `skein bench qp` flies them and writes the fixture (an MCAP file read
//! back here by skein-log's reader); every recorded QP is then solved by both solvers here.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::{scratch, skein};

#[test]
fn the_active_set_solver_matches_clarabel_on_ten_thousand_recorded_qps() {
    let fixture = scratch("qp-fixture.mcap");
    let f = fixture.to_str().unwrap();
    let out =
        skein(&["bench", "qp", "--fixture", f, "--agents", "20,30", "--trials", "3", "--seed", "3", "--record-only"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("recorded ") && !stdout.contains("median us"), "{stdout}");
    let qps = skein_station::bench::qp::read(&fixture).unwrap();
    assert!(qps.len() >= 10_000, "{} QPs recorded", qps.len());
    let (mut solved, mut infeasible, mut compared, mut same, mut resolved) = (0, 0, 0, 0, 0);
    for (k, qp) in qps.iter().enumerate() {
        let ours = skein_qp::solve(qp, &skein_qp::Settings::default());
        let theirs = skein_mpc::clarabel_dense(qp);
        let (mine, (x, z)) = match (ours, theirs) {
            (Ok(mine), Ok(xz)) => (mine, xz),
            (Err(skein_qp::QpError::Infeasible), Err(skein_mpc::QpStatus::Infeasible)) => {
                infeasible += 1;
                continue;
            }
            (o, t) => panic!("QP {k}: the solvers disagree on its status: {:?} vs {:?}", o.err(), t.err()),
        };
        solved += 1;
        let mut a = skein_station::bench::qp::compare_solutions(qp, &mine, &x, &z);
        if a.objective_rel > 1e-6 {
            // Clarabel's default tolerance (1e-8) can leave it short of the optimum by more than
            // that (QP 8325 of this fixture: 1.05e-6 above ours; at 1e-10 it agrees to 1e-12):
            // judge such a QP against clarabel solved tighter.
            let tight = skein_mpc::SolverParams { tol: 1e-10, max_iter: 500, ..skein_mpc::SolverParams::reference() };
            let (x, z) = skein_mpc::clarabel_dense_with(qp, &tight).unwrap();
            a = skein_station::bench::qp::compare_solutions(qp, &mine, &x, &z);
            resolved += 1;
        }
        assert!(a.objective_rel <= 1e-6, "QP {k}: objective off by {:e} (relative)", a.objective_rel);
        assert!(a.violation <= 1e-7, "QP {k}: a constraint violated by {:e}", a.violation);
        if let Some(s) = a.same_active_set {
            compared += 1;
            same += usize::from(s);
            assert!(s, "QP {k}: another active set on a non-degenerate problem");
        }
    }
    // The rest have a row too close to call at clarabel's accuracy (see bench_qp::agreement).
    assert!(compared >= solved / 2, "{compared} of {solved} non-degenerate");
    assert_eq!(same, compared);
    assert!(infeasible < qps.len() / 100, "{infeasible} infeasible");
    assert!(resolved < qps.len() / 100, "{resolved} QPs needed clarabel solved tighter");
}
