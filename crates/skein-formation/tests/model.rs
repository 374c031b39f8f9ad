//! The models of eq. 2.2, 2.3 and 3.3: Jacobians against finite differences, equilibria, and
//! the prediction model against the rigid body it abstracts.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{DMatrix, DVector, SVector, Vector3};
use proptest::prelude::*;
use skein_formation::model::{
    AttitudeCommand, FollowerState, LEADER_DIM, LeaderState, MpcInput, PredictionModel, PredictionParams, RigidBody,
    RigidBodyState,
};
use skein_types::Vec3;

const DT_S: f64 = 0.05;

fn model() -> PredictionModel {
    PredictionModel::new(PredictionParams::default()).unwrap()
}

fn leader(v: &[f64; 9]) -> LeaderState {
    LeaderState::from_vector(&SVector::<f64, LEADER_DIM>::from_column_slice(v))
}

/// Central differences of the leader step with respect to state and input.
fn fd_leader(m: &PredictionModel, x: &LeaderState, u: &MpcInput, yaw_ref: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let h = 1e-6;
    let x0 = x.to_vector();
    let u0 = u.to_vector();
    let mut a = DMatrix::zeros(9, 9);
    let mut b = DMatrix::zeros(9, 3);
    for k in 0..9 {
        let (mut p, mut n) = (x0, x0);
        p[k] += h;
        n[k] -= h;
        let d = m.step(&LeaderState::from_vector(&p), u, yaw_ref, DT_S).to_vector()
            - m.step(&LeaderState::from_vector(&n), u, yaw_ref, DT_S).to_vector();
        a.set_column(k, &DVector::from_column_slice((d / (2.0 * h)).as_slice()));
    }
    for k in 0..3 {
        let (mut p, mut n) = (u0, u0);
        p[k] += h;
        n[k] -= h;
        let d = m.step(x, &MpcInput::from_vector(&p), yaw_ref, DT_S).to_vector()
            - m.step(x, &MpcInput::from_vector(&n), yaw_ref, DT_S).to_vector();
        b.set_column(k, &DVector::from_column_slice((d / (2.0 * h)).as_slice()));
    }
    (a, b)
}

fn dyn_of<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

#[test]
fn leader_jacobians_match_finite_differences() {
    let m = model();
    let x = leader(&[1.0, -2.0, 3.0, 0.5, -0.3, 0.2, 0.2, -0.15, 0.7]);
    let u = MpcInput { roll_ref_rad: -0.1, pitch_ref_rad: 0.25, thrust_n: 15.0 };
    let lin = m.linearise(&x, &u, 0.4, DT_S);
    let (a_fd, b_fd) = fd_leader(&m, &x, &u, 0.4);
    assert!((dyn_of(&lin.a) - a_fd).amax() < 1e-7, "A");
    assert!((dyn_of(&lin.b) - b_fd).amax() < 1e-7, "B");
    assert_eq!(lin.next, m.step(&x, &u, 0.4, DT_S));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn leader_jacobians_match_finite_differences_anywhere(
        v in prop::array::uniform9(-1.0f64..1.0),
        u in prop::array::uniform3(-0.5f64..0.5),
        thrust in 0.0f64..30.0,
        yaw_ref in -3.0f64..3.0,
    ) {
        let m = model();
        let x = leader(&v);
        let u = MpcInput { roll_ref_rad: u[0], pitch_ref_rad: u[1], thrust_n: thrust };
        let lin = m.linearise(&x, &u, yaw_ref, DT_S);
        let (a_fd, b_fd) = fd_leader(&m, &x, &u, yaw_ref);
        prop_assert!((dyn_of(&lin.a) - a_fd).amax() < 1e-6);
        prop_assert!((dyn_of(&lin.b) - b_fd).amax() < 1e-6);
    }
}

#[test]
fn follower_jacobians_match_finite_differences() {
    let m = model();
    let x = FollowerState {
        vel_world: Vec3::new(1.0, 0.5, -0.2),
        att_rad: Vec3::new(0.1, 0.2, -0.4),
        rel_pos_world: vec![Vec3::new(1.0, 0.5, 0.5), Vec3::new(0.0, 1.0, 0.0)],
    };
    let u = MpcInput { roll_ref_rad: 0.05, pitch_ref_rad: -0.2, thrust_n: 14.0 };
    let vj = [Vec3::new(2.0, 0.0, 0.1), Vec3::new(1.5, -0.5, 0.0)];
    let lin = m.linearise_follower(&x, &u, 0.1, &vj, DT_S).unwrap();
    let step = |xv: &DVector<f64>, uv: &Vector3<f64>, w: &DVector<f64>| {
        let xs = FollowerState::from_vector(xv).unwrap();
        let nb: Vec<Vec3> = (0..2).map(|n| w.fixed_rows::<3>(3 * n).into_owned()).collect();
        m.follower_step(&xs, &MpcInput::from_vector(uv), 0.1, &nb, DT_S).unwrap().to_vector()
    };
    let (x0, u0) = (x.to_vector(), u.to_vector());
    let w0 = DVector::from_iterator(6, vj.iter().flat_map(|v| v.iter().copied()));
    let h = 1e-6;
    for k in 0..x0.len() {
        let (mut p, mut n) = (x0.clone(), x0.clone());
        p[k] += h;
        n[k] -= h;
        let col = (step(&p, &u0, &w0) - step(&n, &u0, &w0)) / (2.0 * h);
        assert!((lin.a.column(k) - col).amax() < 1e-7, "A column {k}");
    }
    for k in 0..3 {
        let (mut p, mut n) = (u0, u0);
        p[k] += h;
        n[k] -= h;
        let col = (step(&x0, &p, &w0) - step(&x0, &n, &w0)) / (2.0 * h);
        assert!((lin.b.column(k) - col).amax() < 1e-7, "B column {k}");
    }
    for k in 0..6 {
        let (mut p, mut n) = (w0.clone(), w0.clone());
        p[k] += h;
        n[k] -= h;
        let col = (step(&x0, &u0, &p) - step(&x0, &u0, &n)) / (2.0 * h);
        assert!((lin.e.column(k) - col).amax() < 1e-7, "E column {k}");
    }
    assert!(m.follower_step(&x, &u, 0.1, &vj[..1], DT_S).is_err());
}

#[test]
fn follower_relative_positions_match_two_leader_models() {
    // Eq. 3.3 is the difference of two eq. 2.3 models when the neighbour keeps its velocity.
    let m = model();
    let own = leader(&[0.0, 0.0, 1.0, 1.0, 0.2, 0.0, 0.05, 0.1, 0.0]);
    let nb = LeaderState {
        pos_world: Vec3::new(1.0, -0.5, 1.5),
        vel_world: Vec3::new(2.0, 0.0, 0.0),
        att_rad: Vec3::zeros(),
    };
    let u = MpcInput { roll_ref_rad: 0.1, pitch_ref_rad: 0.0, thrust_n: 13.0 };
    let x = FollowerState {
        vel_world: own.vel_world,
        att_rad: own.att_rad,
        rel_pos_world: vec![nb.pos_world - own.pos_world],
    };
    let next = m.follower_step(&x, &u, 0.0, &[nb.vel_world], DT_S).unwrap();
    let own_next = m.step(&own, &u, 0.0, DT_S);
    let nb_next = nb.pos_world + nb.vel_world * DT_S;
    assert!((next.rel_pos_world[0] - (nb_next - own_next.pos_world)).norm() < 1e-14);
    assert!((next.vel_world - own_next.vel_world).norm() < 1e-15);
}

#[test]
fn hover_is_an_equilibrium_and_parameters_are_validated() {
    let m = model();
    let x = leader(&[1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let next = m.step(&x, &m.hover_input(), 0.0, DT_S);
    assert!((next.to_vector() - x.to_vector()).norm() < 1e-14);
    let bad = PredictionParams { tau_att_s: 0.0, ..PredictionParams::default() };
    assert!(PredictionModel::new(bad).is_err());
    assert!(PredictionModel::new(PredictionParams { substeps: 0, ..PredictionParams::default() }).is_err());
}

#[test]
fn prediction_model_tracks_the_rigid_body_it_abstracts() {
    // Same inputs into eq. 2.2 (through the attitude controller) and eq. 2.3 for 2 s: the
    // first-order model with tau = 2 zeta / w_n stays close to the 6-DoF plant.
    let body = RigidBody::report();
    let m = PredictionModel::new(PredictionParams {
        tau_att_s: body.gains.equivalent_time_constant_s(),
        ..PredictionParams::default()
    })
    .unwrap();
    let mut plant = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 1.0));
    let mut pred = LeaderState { pos_world: plant.pos_world, vel_world: Vec3::zeros(), att_rad: Vec3::zeros() };
    let mut worst_pos_m: f64 = 0.0;
    let mut worst_att_rad: f64 = 0.0;
    for k in 0..40 {
        let t = f64::from(k) * DT_S;
        let u = MpcInput { roll_ref_rad: 0.1 * (2.0 * t).sin(), pitch_ref_rad: 0.15 * (1.3 * t).cos(), thrust_n: 13.8 };
        let cmd = AttitudeCommand {
            roll_ref_rad: u.roll_ref_rad,
            pitch_ref_rad: u.pitch_ref_rad,
            yaw_ref_rad: 0.0,
            thrust_n: u.thrust_n,
        };
        plant = body.step(&plant, &cmd, DT_S).unwrap().0;
        pred = m.step(&pred, &u, 0.0, DT_S);
        worst_pos_m = worst_pos_m.max((plant.pos_world - pred.pos_world).norm());
        worst_att_rad = worst_att_rad.max((plant.att_rad - pred.att_rad).norm());
    }
    assert!(worst_pos_m < 0.05, "position mismatch {worst_pos_m} m");
    assert!(worst_att_rad < 0.02, "attitude mismatch {worst_att_rad} rad");
}
