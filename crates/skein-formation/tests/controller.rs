//! Velocity-sharing DMPC: the QP against closed forms, SQP convergence, and closed loop.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{DMatrix, DVector};
use skein_formation::closed_loop::{ClosedLoopConfig, Feedback, run};
use skein_formation::controller::{QpCache, QpSettings, TrackingQp, hold_shared_velocity};
use skein_formation::scenario::ReferenceSample;
use skein_formation::{
    ChannelParams, ControlError, ControlInput, DmpcParams, EkfParams, FollowerMpc, FollowerState, FormationController,
    LeaderMpc, LeaderState, PredictionModel, PredictionParams,
};
use skein_types::Vec3;

fn dv(v: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(v)
}

/// A 3-step, time-varying, 2-state 1-input problem with loose bounds.
fn small_qp() -> TrackingQp {
    let n = 3;
    let a: Vec<_> = (0..n).map(|k| DMatrix::from_row_slice(2, 2, &[1.0, 0.1 + 0.01 * k as f64, 0.0, 0.98])).collect();
    let b: Vec<_> = (0..n).map(|k| DMatrix::from_row_slice(2, 1, &[0.005, 0.1 + 0.02 * k as f64])).collect();
    TrackingQp {
        a,
        b,
        x_bar: vec![dv(&[0.0, 0.0]), dv(&[0.1, 0.2]), dv(&[0.3, 0.1]), dv(&[0.35, -0.1])],
        u_bar: vec![dv(&[0.5]), dv(&[-0.2]), dv(&[0.1])],
        c: DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.5, 1.0]),
        targets: vec![dv(&[1.0, 0.0]), dv(&[1.2, -0.5]), dv(&[1.5, 0.3])],
        w_stage: dv(&[3.0, 0.5]),
        w_terminal: dv(&[10.0, 2.0]),
        u_ref: dv(&[0.2]),
        r_input: dv(&[0.1]),
        u_prev: vec![dv(&[0.4]), dv(&[0.0]), dv(&[0.0])],
        r_rate: dv(&[0.05]),
        u_min: dv(&[-100.0]),
        u_max: dv(&[100.0]),
    }
}

#[test]
fn unconstrained_qp_matches_the_condensed_normal_equations() {
    let qp = small_qp();
    let step = qp.solve(&QpSettings::default()).unwrap();
    // dx_k = sum_{m<k} A_{k-1}..A_{m+1} B_m du_m: G_k rows of the condensed map.
    let n = qp.horizon();
    let mut g = vec![DMatrix::<f64>::zeros(2, n)];
    for k in 0..n {
        let mut next = &qp.a[k] * &g[k];
        next.column_mut(k).copy_from(&qp.b[k].column(0));
        g.push(next);
    }
    let mut h = DMatrix::<f64>::zeros(n, n);
    let mut rhs = DVector::<f64>::zeros(n);
    for (k, gk) in g.iter().enumerate().skip(1) {
        let w = DMatrix::from_diagonal(if k == n { &qp.w_terminal } else { &qp.w_stage });
        let cg = &qp.c * gk;
        h += cg.transpose() * &w * &cg;
        rhs -= cg.transpose() * &w * (&qp.c * &qp.x_bar[k] - &qp.targets[k - 1]);
    }
    for m in 0..n {
        h[(m, m)] += qp.r_input[0] + qp.r_rate[0];
        rhs[m] -= qp.r_input[0] * (qp.u_bar[m][0] - qp.u_ref[0]) + qp.r_rate[0] * (qp.u_bar[m][0] - qp.u_prev[m][0]);
    }
    let du = h.lu().solve(&rhs).unwrap();
    for m in 0..n {
        assert!((step.du[m][0] - du[m]).abs() < 1e-6, "du[{m}] {} vs {}", step.du[m][0], du[m]);
    }
    for (k, (gk, dxk)) in g.iter().zip(&step.dx).enumerate() {
        assert!((dxk - gk * &du).norm() < 1e-6, "dx[{k}]");
    }
}

#[test]
fn a_reused_solver_gives_the_fresh_solvers_answers() {
    let settings = QpSettings::default();
    let mut cache = QpCache::default();
    let mut qp = small_qp();
    for round in 0..4 {
        // New values, same pattern (then, in round 3, a bound that binds).
        qp.targets[1][0] += 0.3;
        qp.a[2][(0, 1)] *= 1.1;
        if round == 3 {
            qp.u_max = dv(&[0.3]);
        }
        let (fresh, reused) = (qp.solve(&settings).unwrap(), qp.solve_cached(&settings, &mut cache).unwrap());
        for (a, b) in fresh.du.iter().zip(&reused.du) {
            assert!((a - b).norm() < 1e-6, "round {round}: {a} vs {b}");
        }
    }
    // A different pattern (a zero in B) rebuilds the solver and still agrees.
    qp.b[0][(0, 0)] = 0.0;
    let (fresh, reused) = (qp.solve(&settings).unwrap(), qp.solve_cached(&settings, &mut cache).unwrap());
    assert!((&fresh.du[0] - &reused.du[0]).norm() < 1e-6);
}

#[test]
fn one_step_qp_saturates_at_the_bound_solved_by_hand() {
    // x1 = x_bar1 + du; min 1 (x1 - 10)^2 + 0.01 du^2 (u_bar = u_ref = u_prev): du* = 10/1.01
    // unconstrained; with u_max = 1, u_bar = 0.25 the bound du <= 0.75 is active.
    let one = |v: f64| dv(&[v]);
    let m1 = |v: f64| DMatrix::from_element(1, 1, v);
    let mut qp = TrackingQp {
        a: vec![m1(1.0)],
        b: vec![m1(1.0)],
        x_bar: vec![one(0.0), one(0.0)],
        u_bar: vec![one(0.25)],
        c: m1(1.0),
        targets: vec![one(10.0)],
        w_stage: one(0.0),
        w_terminal: one(1.0),
        u_ref: one(0.25),
        r_input: one(0.01),
        u_prev: vec![one(0.25)],
        r_rate: one(0.0),
        u_min: one(-1.0),
        u_max: one(100.0),
    };
    let free = qp.solve(&QpSettings::default()).unwrap();
    assert!((free.du[0][0] - 10.0 / 1.01).abs() < 1e-6, "{}", free.du[0][0]);
    qp.u_max = one(1.0);
    let bound = qp.solve(&QpSettings::default()).unwrap();
    assert!((bound.du[0][0] - 0.75).abs() < 1e-6, "{}", bound.du[0][0]);
    qp.targets = vec![one(-10.0)];
    let lower = qp.solve(&QpSettings::default()).unwrap();
    assert!((lower.du[0][0] + 1.25).abs() < 1e-6, "{}", lower.du[0][0]);
}

#[test]
fn mis_sized_qp_is_a_typed_error() {
    let mut qp = small_qp();
    qp.targets.pop();
    assert_eq!(qp.solve(&QpSettings::default()), Err(ControlError::Dimension("tracking QP")));
}

fn model() -> PredictionModel {
    PredictionModel::new(PredictionParams::default()).unwrap()
}

fn still(pos: Vec3) -> ReferenceSample {
    ReferenceSample { t_s: 0.0, pos_world: pos, vel_world: Vec3::zeros(), acc_world: Vec3::zeros(), heading_rad: 0.0 }
}

#[test]
fn sqp_converges_on_a_static_leader_problem() {
    let p = DmpcParams::default();
    let mut mpc = LeaderMpc::new(p.clone(), model()).unwrap();
    let state = LeaderState { pos_world: Vec3::new(0.0, 0.0, 1.0), vel_world: Vec3::zeros(), att_rad: Vec3::zeros() };
    let input = ControlInput::Leader { state, reference: vec![still(Vec3::new(0.4, -0.3, 1.2)); p.horizon + 1] };
    let norms: Vec<f64> = (0..12).map(|_| mpc.iterate(&input).unwrap().step_norm).collect();
    assert!(norms[0] > 0.1, "first step moves the plan: {norms:?}");
    assert!(norms[11] < 1e-6, "SQP steps must vanish: {norms:?}");
    assert!(norms[8] < norms[1] * 1e-2, "{norms:?}");
    // The converged first input heads for +x, -y (pitch > 0 tilts thrust to +x, roll > 0 to -y)
    // and climbs.
    let u = mpc.plan()[0];
    assert!(u.pitch_ref_rad > 0.0 && u.roll_ref_rad > 0.0 && u.thrust_n > model().hover_input().thrust_n, "{u:?}");
}

#[test]
fn sqp_converges_on_a_static_follower_problem_and_holds_a_perfect_slot() {
    let p = DmpcParams::default();
    let desired = vec![Vec3::new(1.0, 0.5, 0.5), Vec3::new(0.0, 1.0, 0.0)];
    let mut mpc = FollowerMpc::new(p.clone(), model(), desired.clone()).unwrap();
    let still_nb = vec![vec![Vec3::zeros(); p.horizon + 1]; 2];
    let off = FollowerState {
        vel_world: Vec3::zeros(),
        att_rad: Vec3::zeros(),
        rel_pos_world: desired.iter().map(|d| d + Vec3::new(0.2, 0.0, -0.1)).collect(),
    };
    let input = ControlInput::Follower { state: off, neighbour_vel_world: still_nb.clone() };
    let norms: Vec<f64> = (0..12).map(|_| mpc.iterate(&input).unwrap().step_norm).collect();
    assert!(norms[11] < 1e-6, "{norms:?}");
    // Neighbours 0.2 m further in +x: move +x (pitch > 0) and climb 0.1 m... i.e. dx shrinks.
    assert!(mpc.plan()[0].pitch_ref_rad > 0.0);
    // In the slot, at rest: the plan stays at hover.
    let mut at_slot = FollowerMpc::new(p, model(), desired.clone()).unwrap();
    let state = FollowerState { vel_world: Vec3::zeros(), att_rad: Vec3::zeros(), rel_pos_world: desired };
    let out = at_slot.step(0, &ControlInput::Follower { state, neighbour_vel_world: still_nb }).unwrap();
    assert!(out.step_norm < 1e-5 && (out.input.thrust_n - model().hover_input().thrust_n).abs() < 1e-5);
    assert!(out.predicted_vel_world.iter().all(|v| v.norm() < 1e-6));
}

#[test]
fn wrong_input_kind_is_rejected() {
    let p = DmpcParams::default();
    let mut leader = LeaderMpc::new(p.clone(), model()).unwrap();
    let fs = FollowerState { vel_world: Vec3::zeros(), att_rad: Vec3::zeros(), rel_pos_world: vec![Vec3::x()] };
    let input = ControlInput::Follower { state: fs, neighbour_vel_world: vec![vec![Vec3::zeros(); p.horizon + 1]] };
    assert_eq!(leader.step(0, &input), Err(ControlError::WrongInput));
    let mut follower = FollowerMpc::new(p.clone(), model(), vec![Vec3::x()]).unwrap();
    let bad = ControlInput::Follower {
        state: FollowerState { vel_world: Vec3::zeros(), att_rad: Vec3::zeros(), rel_pos_world: vec![Vec3::x()] },
        neighbour_vel_world: vec![vec![Vec3::zeros(); 3]],
    };
    assert_eq!(follower.step(0, &bad), Err(ControlError::Dimension("follower neighbours")));
    assert!(LeaderMpc::new(DmpcParams { horizon: 0, ..p }, model()).is_err());
}

#[test]
fn shared_velocity_is_shifted_and_held_as_eq_3_8() {
    let msg: Vec<Vec3> = (0..=4).map(|m| Vec3::new(m as f64, 0.0, 0.0)).collect(); // sent at s = 9, N = 4
    let x = |v: Vec<Vec3>| v.iter().map(|v| v.x).collect::<Vec<_>>();
    assert_eq!(x(hold_shared_velocity(&msg, 9, 10, 4)), vec![1.0, 2.0, 3.0, 4.0, 4.0]);
    assert_eq!(x(hold_shared_velocity(&msg, 9, 12, 4)), vec![3.0, 4.0, 4.0, 4.0, 4.0]);
    assert_eq!(x(hold_shared_velocity(&[], 0, 12, 4)), vec![0.0; 5]);
}

fn first_8_s(channel: ChannelParams, seed: u64) -> ClosedLoopConfig {
    ClosedLoopConfig { channel, seed, duration_s: Some(8.0), ..ClosedLoopConfig::scenario_1() }
}

#[test]
fn closed_loop_scenario_1_keeps_the_formation_without_delay() {
    let res = run(&first_8_s(ChannelParams::default(), 0)).unwrap();
    let e = res.overall_error.unwrap();
    let worst_leader = res.leader_tracking_error_m.iter().fold(0.0_f64, |a, &b| a.max(b));
    let mut us = res.solve_us.clone();
    us.sort_unstable();
    println!(
        "scenario 1, 8 s, tau 0, theta 0: e = {e:.4}, max e(k) = {:.4}, leader max err {worst_leader:.3} m, \
         solve median {} us p99 {} us",
        res.metrics.step_errors().iter().fold(0.0_f64, |a, &b| a.max(b)),
        us[us.len() / 2],
        us[us.len() * 99 / 100]
    );
    assert_eq!(res.steps, 160);
    assert_eq!(res.solve_us.len(), 3 * 160);
    assert!(e < E_BOUND_NO_DELAY, "e = {e}");
    assert!(worst_leader < 0.5, "leader tracking {worst_leader} m");
}

/// Measured e = 0.0103 over these 8 s (perfect state, no sensor noise, perfect channel); the
/// bound is twice that, and well below the report's 0.1164 (ACADO, EKF, whole flight).
const E_BOUND_NO_DELAY: f64 = 0.02;

#[test]
fn closed_loop_scenario_1_with_ekf_feedback_stays_near_the_reports_error() {
    let cfg = ClosedLoopConfig {
        feedback: Feedback::Ekf(EkfParams::default()),
        duration_s: Some(4.0),
        ..first_8_s(ChannelParams::default(), 1)
    };
    let res = run(&cfg).unwrap();
    let e = res.overall_error.unwrap();
    println!("scenario 1, 4 s, EKF, tau 0, theta 0, seed 1: e = {e:.4} over {} steps", res.steps);
    // Measured over these 4 s: 0.0936 (seed 1), 0.1141 (seed 2); over the whole flight 0.108 / 0.122
    // (report: 0.1164). The bound is ~1.5x the worst: sensor noise, not the controller, dominates.
    assert!(e < 0.18, "e = {e}");
}

#[test]
fn closed_loop_is_deterministic_under_delay_and_loss() {
    let cfg = ClosedLoopConfig { duration_s: Some(1.5), ..first_8_s(ChannelParams::matlab(3), 7) };
    let a = run(&cfg).unwrap();
    let b = run(&cfg).unwrap();
    assert_eq!(a.metrics, b.metrics);
    assert!(a.overall_error.unwrap().is_finite());
}
