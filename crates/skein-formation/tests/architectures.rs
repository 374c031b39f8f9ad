//! Decentralized MPC (section 3.4) and PSO-based DMPC (Algorithm 3): static problems, short
//! closed loops of scenario 1, determinism.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_formation::closed_loop::{Architecture, ClosedLoopConfig, ClosedLoopResult, Feedback, run};
use skein_formation::controller::hold_constant_velocity;
use skein_formation::{
    ControlInput, DecentralizedFollowerMpc, DmpcParams, EkfParams, FollowerMpc, FollowerState, FormationController,
    PredictionModel, PredictionParams, PsoMpc, PsoParams,
};
use skein_types::Vec3;

fn model() -> PredictionModel {
    PredictionModel::new(PredictionParams::default()).unwrap()
}

fn summary(name: &str, res: &ClosedLoopResult) -> f64 {
    let e = res.overall_error.unwrap();
    let mut us = res.solve_us.clone();
    us.sort_unstable();
    let worst = res.metrics.step_errors().iter().fold(0.0_f64, |a, &b| a.max(b));
    println!(
        "{name}: e = {e:.4}, max e(k) = {worst:.4}, steps {}, solve median {} us p99 {} us",
        res.steps,
        us[us.len() / 2],
        us[us.len() * 99 / 100]
    );
    e
}

fn off_slot() -> (Vec<Vec3>, FollowerState) {
    let desired = vec![Vec3::new(1.0, 0.5, 0.5), Vec3::new(0.0, 1.0, 0.0)];
    let state = FollowerState {
        vel_world: Vec3::zeros(),
        att_rad: Vec3::zeros(),
        rel_pos_world: desired.iter().map(|d| d + Vec3::new(0.3, -0.2, -0.1)).collect(),
    };
    (desired, state)
}

#[test]
fn decentralized_follower_is_the_velocity_sharing_follower_with_held_velocities() {
    let p = DmpcParams::default();
    let (desired, state) = off_slot();
    let current = vec![Vec3::new(0.5, 0.1, 0.0), Vec3::new(0.4, 0.0, -0.1)];
    let mut dec = DecentralizedFollowerMpc::new(p.clone(), model(), desired.clone()).unwrap();
    let mut vs = FollowerMpc::new(p.clone(), model(), desired).unwrap();
    // A received-looking trajectory after the first entry must be ignored.
    let noisy: Vec<Vec<Vec3>> = current.iter().map(|v| vec![*v, Vec3::x() * 9.0, Vec3::y() * 9.0]).collect();
    let a = dec.step(0, &ControlInput::Follower { state: state.clone(), neighbour_vel_world: noisy }).unwrap();
    let held = hold_constant_velocity(&current, p.horizon);
    assert!(held.iter().all(|t| t.len() == p.horizon + 1 && t.iter().all(|v| v == &t[0])));
    let b = vs.step(0, &ControlInput::Follower { state, neighbour_vel_world: held }).unwrap();
    assert_eq!(a.input, b.input);
    assert_eq!(a.predicted_vel_world, b.predicted_vel_world);
}

fn first_4_s_ekf(architecture: Architecture, seed: u64) -> ClosedLoopConfig {
    ClosedLoopConfig {
        duration_s: Some(4.0),
        seed,
        feedback: Feedback::Ekf(EkfParams::default()),
        architecture,
        ..ClosedLoopConfig::scenario_1()
    }
}

#[test]
fn decentralized_keeps_the_formation_on_the_first_4_s_with_the_ekf() {
    let cfg = first_4_s_ekf(Architecture::Decentralized, 1);
    let res = run(&cfg).unwrap();
    let e = summary("decentralized, scenario 1, 4 s, EKF, seed 1", &res);
    let vs = summary("velocity sharing, same run", &run(&first_4_s_ekf(Architecture::VelocitySharing, 1)).unwrap());
    println!("decentralized / velocity sharing = {:.3}", e / vs);
    assert_eq!(res.steps, 80);
    assert!(e < E_BOUND_DECENTRALIZED, "e = {e}");
    assert_eq!(run(&cfg).unwrap().metrics, res.metrics, "deterministic for a seed");
}

/// Measured over these 4 s with the EKF: e = 0.1477 / 0.1537 / 0.1503 (seeds 1 / 2 / 3), against
/// 0.0936 for velocity sharing on seed 1 (x1.6: the constant-velocity guess lags the accelerating
/// neighbours, as the report's decentralized controller lost to velocity sharing). The bound is
/// ~1.6x the worst seed: it fails on a lost formation, not on sensor noise.
const E_BOUND_DECENTRALIZED: f64 = 0.25;

#[test]
fn pso_improves_on_its_initial_swarm_on_a_static_problem() {
    let p = DmpcParams::default();
    let (desired, state) = off_slot();
    let input = ControlInput::Follower { state, neighbour_vel_world: vec![vec![Vec3::zeros(); p.horizon + 1]; 2] };
    let mut pso = PsoMpc::follower(p.clone(), PsoParams::default(), model(), desired.clone(), 3).unwrap();
    let out = pso.step(0, &input).unwrap();
    let st = pso.stats().unwrap();
    println!("static PSO: {st:?}, first input {:?}, {} us", out.input, out.solve_us);
    // Measured: 86.1 -> 51.4 (0.60) in 40 iterations; the initial swarm holds hover and the warm
    // start, so this is the swarm's own progress.
    assert!(st.best_cost < 0.8 * st.initial_best_cost, "{st:?}");
    // Neighbours 0.3 m further in +x: move +x (pitch > 0).
    assert!(out.input.pitch_ref_rad > 0.0, "{:?}", out.input);
    let mut again = PsoMpc::follower(p, PsoParams::default(), model(), desired, 3).unwrap();
    assert_eq!(again.step(0, &input).unwrap().input, out.input, "deterministic for a seed");
}

#[test]
fn pso_keeps_the_formation_loosely_on_a_short_run() {
    let cfg = ClosedLoopConfig {
        duration_s: Some(2.0),
        seed: 5,
        architecture: Architecture::Pso(PsoParams::default()),
        ..ClosedLoopConfig::scenario_1()
    };
    let res = run(&cfg).unwrap();
    let e = summary("PSO, scenario 1, 2 s, perfect state, seed 5", &res);
    let vs = ClosedLoopConfig { architecture: Architecture::VelocitySharing, ..cfg.clone() };
    summary("velocity sharing, same run", &run(&vs).unwrap());
    assert!(e < E_BOUND_PSO, "e = {e}");
    assert_eq!(run(&cfg).unwrap().metrics, res.metrics, "deterministic for a seed");
}

/// Measured over these 2 s (perfect state and channel): e = 0.0340 / 0.0321 / 0.0344 (seeds
/// 5 / 6 / 7; 0.0351 over 8 s, seed 5) against 0.0158 for velocity sharing: PSO loses, as in the
/// report. The bound is ~1.75x the worst seed: "loosely kept", still far below a broken formation.
const E_BOUND_PSO: f64 = 0.06;
