//! The per-agent EKF: Jacobians, NEES/NIS consistency over many seeds, and tracking of the
//! 6-DoF plant with simulated Table 4.1 sensors.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, StandardNormal};
use skein_formation::ekf::{
    Ekf, EkfError, EkfLayout, EkfParams, InitialUncertainty, MeasurementModel, ProcessInput, SensorSim, measurement,
    process,
};
use skein_formation::model::{AttitudeCommand, RigidBody, RigidBodyState};
use skein_types::Vec3;

const DT_S: f64 = 0.05;

/// A measurement model as a function of the state.
type Sensor<'a> = Box<dyn Fn(&DVector<f64>) -> MeasurementModel + 'a>;

fn sample_state(layout: &EkfLayout) -> DVector<f64> {
    let mut x = DVector::from_fn(layout.dim(), |i, _| 0.3 * ((i as f64) * 1.7).sin());
    x.fixed_rows_mut::<3>(layout.att()).copy_from(&Vec3::new(0.1, -0.2, 2.5));
    x
}

fn fd_jacobian(f: impl Fn(&DVector<f64>) -> DVector<f64>, x: &DVector<f64>, rows: usize) -> DMatrix<f64> {
    let h = 1e-6;
    let mut j = DMatrix::zeros(rows, x.len());
    for k in 0..x.len() {
        let (mut p, mut n) = (x.clone(), x.clone());
        p[k] += h;
        n[k] -= h;
        j.set_column(k, &((f(&p) - f(&n)) / (2.0 * h)));
    }
    j
}

#[test]
fn process_and_measurement_jacobians_match_finite_differences() {
    let params = EkfParams::default();
    let input = ProcessInput { thrust_n: 14.5, gyro_rad_s: Vec3::new(0.3, -0.5, 0.8) };
    for layout in [EkfLayout::leader(), EkfLayout::follower(2), EkfLayout::new(true, 1)] {
        let x = sample_state(&layout);
        let f = |v: &DVector<f64>| process::propagate(&layout, &params, v, &input, DT_S).unwrap();
        let analytic = process::jacobian(&layout, &params, &x, &input, DT_S).unwrap();
        assert!((analytic - fd_jacobian(f, &x, layout.dim())).amax() < 1e-7, "process {layout:?}");
        let models: Vec<Sensor<'_>> = vec![
            Box::new(|v| measurement::optic_flow(&layout, &params.noise, v)),
            Box::new(|v| measurement::attitude(&layout, &params.noise, v)),
        ];
        for m in &models {
            let rows = m(&x).h.len();
            assert!((m(&x).jac - fd_jacobian(|v| m(v).h, &x, rows)).amax() < 1e-7);
        }
        for j in 0..layout.neighbours() {
            let m = |v: &DVector<f64>| measurement::neighbour(&layout, &params.noise, v, j).unwrap();
            assert!((m(&x).jac - fd_jacobian(|v| m(v).h, &x, 4)).amax() < 1e-7, "neighbour {j}");
        }
        let q = process::process_noise(&layout, &params, &x, DT_S).unwrap();
        assert!((&q - q.transpose()).amax() < 1e-15);
        assert!(q.symmetric_eigenvalues().min() > -1e-15, "Q is PSD");
    }
    let follower = EkfLayout::follower(2);
    let x = sample_state(&follower);
    assert_eq!(measurement::absolute_position(&follower, &params.noise, &x), Err(EkfError::NoAbsolutePosition));
    assert!(matches!(measurement::neighbour(&follower, &params.noise, &x, 2), Err(EkfError::UnknownNeighbour { .. })));
}

/// `p`-quantile of chi-square with `dof` degrees of freedom (Wilson-Hilferty).
fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let c = 2.0 / (9.0 * dof);
    dof * (1.0 - c + z * c.sqrt()).powi(3)
}

struct Rng(Xoshiro256PlusPlus);
impl Rng {
    fn n(&mut self) -> f64 {
        StandardNormal.sample(&mut self.0)
    }
}

/// Truth propagated by the documented process model with its noise sampled from the
/// continuous-time description (not from the filter's Q), measurements with Table 4.1 noise.
/// Returns per-step NEES summed over runs and NIS sums/dofs.
fn monte_carlo(layout: EkfLayout, runs: u64, steps: usize) -> (Vec<f64>, f64, f64) {
    let params = EkfParams::default();
    let noise = params.noise;
    let mut nees_sum = vec![0.0; steps];
    let (mut nis_sum, mut nis_dof) = (0.0, 0.0);
    for seed in 0..runs {
        let mut rng = Rng(Xoshiro256PlusPlus::seed_from_u64(1000 + seed));
        let p0 = InitialUncertainty::default().covariance(&layout);
        let mut truth = sample_state(&layout);
        truth.fixed_rows_mut::<3>(layout.att()).copy_from(&Vec3::new(0.02, -0.03, 0.5));
        let x0 = &truth + DVector::from_fn(layout.dim(), |i, _| p0[(i, i)].sqrt() * rng.n());
        let mut ekf = Ekf::new(layout, params, x0, p0).unwrap();
        let mut sensors: Vec<Sensor<'_>> = vec![
            Box::new(move |x| measurement::optic_flow(&layout, &noise, x)),
            Box::new(move |x| measurement::attitude(&layout, &noise, x)),
        ];
        if layout.has_absolute_position() {
            sensors.push(Box::new(move |x| measurement::absolute_position(&layout, &noise, x).unwrap()));
        }
        for j in 0..layout.neighbours() {
            sensors.push(Box::new(move |x| measurement::neighbour(&layout, &noise, x, j).unwrap()));
        }
        for (k, nees) in nees_sum.iter_mut().enumerate() {
            let t = k as f64 * DT_S;
            let rates = Vec3::new(0.2 * (1.1 * t).sin(), 0.3 * (0.7 * t).cos(), 0.1 * (0.5 * t).sin());
            let input = ProcessInput { thrust_n: 1.02 * params.mass_kg * params.g_mps2, gyro_rad_s: rates };
            truth = process::propagate(&layout, &params, &truth, &input, DT_S).unwrap();
            add_process_noise(&mut truth, &layout, &params, &mut rng);
            let gyro = rates + Vec3::new(rng.n(), rng.n(), rng.n()) * noise.gyro_rad_s;
            ekf.predict(&ProcessInput { gyro_rad_s: gyro, ..input }, DT_S).unwrap();
            for sensor in &sensors {
                let m = sensor(&truth);
                let z = &m.h + DVector::from_fn(m.h.len(), |i, _| m.noise_cov[(i, i)].sqrt() * rng.n());
                // The filter linearises at its own estimate; the truth only makes the reading.
                let innov = ekf.update(&sensor(ekf.state()), &z).unwrap();
                nis_sum += innov.nis;
                nis_dof += innov.dim as f64;
            }
            let e = layout.difference(&truth, ekf.state());
            let pinv = ekf.covariance().clone().cholesky().unwrap();
            *nees += e.dot(&pinv.solve(&e));
        }
    }
    (nees_sum, nis_sum, nis_dof)
}

fn add_process_noise(x: &mut DVector<f64>, layout: &EkfLayout, params: &EkfParams, rng: &mut Rng) {
    // A white acceleration of density q over dt: (dp, dv) with covariance q [[dt^3/3, dt^2/2], [dt^2/2, dt]].
    let chain = |q: f64, rng: &mut Rng| {
        let (a, b) = (rng.n(), rng.n());
        let dv = (q * DT_S).sqrt() * a;
        let dp = (q * DT_S.powi(3)).sqrt() * (a / 2.0 + b / 12f64.sqrt());
        (dp, dv)
    };
    for axis in 0..3 {
        let (dp, dv) = chain(params.accel_psd_m2_s3, rng);
        x[layout.vel() + axis] += dv;
        if let Some(p) = layout.pos() {
            x[p + axis] += dp;
        }
        for j in 0..layout.neighbours() {
            x[layout.rel_pos(j) + axis] -= dp;
        }
        for j in 0..layout.neighbours() {
            let (dp, dv) = chain(params.neighbour_accel_psd_m2_s3, rng);
            x[layout.rel_pos(j) + axis] += dp;
            x[layout.neighbour_vel(j) + axis] += dv;
        }
    }
    for j in 0..layout.neighbours() {
        x[layout.rel_yaw(j)] += (params.neighbour_yaw_rate_psd_rad2_s * DT_S).sqrt() * rng.n();
    }
}

fn assert_consistent(layout: EkfLayout) {
    let (runs, steps) = (50, 200);
    let (nees, nis_sum, nis_dof) = monte_carlo(layout, runs, steps);
    let dof = (runs as f64) * layout.dim() as f64;
    let (lo, hi) = (chi2_quantile(dof, -1.959_964), chi2_quantile(dof, 1.959_964));
    let inside = nees.iter().filter(|&&s| s >= lo && s <= hi).count();
    let mean_nees = nees.iter().sum::<f64>() / (steps as f64 * runs as f64);
    eprintln!(
        "{layout:?}: {inside}/{steps} steps inside [{lo:.0}, {hi:.0}], mean NEES {mean_nees:.2} (dim {})",
        layout.dim()
    );
    assert!(inside as f64 >= 0.9 * steps as f64, "NEES outside the 95% band too often: {inside}/{steps}");
    assert!((mean_nees / layout.dim() as f64 - 1.0).abs() < 0.05, "mean NEES {mean_nees}");
    let nis_ratio = nis_sum / nis_dof;
    eprintln!("  mean NIS per dof {nis_ratio:.3}");
    assert!((nis_ratio - 1.0).abs() < 0.03, "NIS per degree of freedom {nis_ratio}");
}

#[test]
fn leader_filter_is_consistent_nees_and_nis() {
    assert_consistent(EkfLayout::leader());
}

#[test]
fn follower_filter_is_consistent_nees_and_nis() {
    assert_consistent(EkfLayout::follower(2));
}

/// Three 6-DoF bodies, the follower's EKF fed by the sensor simulator.
#[test]
fn follower_filter_tracks_the_rigid_body_plant() {
    let body = RigidBody::report();
    let layout = EkfLayout::follower(2);
    // Tuned to this plant: no wind, so little unmodelled own acceleration; neighbours accelerate
    // by up to ~1.2 m/s^2.
    let params = EkfParams { accel_psd_m2_s3: 0.05, neighbour_accel_psd_m2_s3: 0.5, ..EkfParams::default() };
    let mut agents = [
        RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.0)),
        RigidBodyState::at_rest(Vec3::new(-1.0, -0.5, 1.5)),
        RigidBodyState::at_rest(Vec3::new(-1.0, 0.5, 1.5)),
    ];
    let mut sensors = SensorSim::new(params.noise, 7);
    let truth0 = layout.vector_from_truth(&agents[1], &[agents[0], agents[2]]);
    let p0 = InitialUncertainty::default().covariance(&layout);
    let x0 = &truth0 + DVector::from_fn(layout.dim(), |i, _| 0.5 * p0[(i, i)].sqrt());
    let mut ekf = Ekf::new(layout, params, x0, p0).unwrap();
    let hover = body.params.hover_thrust_n();
    let (mut se_rel, mut se_vel, mut se_nvel, mut se_att, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 0..300 {
        let t = f64::from(k) * DT_S;
        let mut cmds = [0.0, 0.4, 0.8].map(|phase: f64| AttitudeCommand {
            roll_ref_rad: 0.08 * (0.9 * t + phase).sin(),
            pitch_ref_rad: 0.12 * (0.6 * t + phase).cos(),
            yaw_ref_rad: 0.3 * (0.2 * t).sin(),
            thrust_n: hover * (1.0 + 0.03 * (0.5 * t + phase).sin()),
        });
        cmds[1].yaw_ref_rad += 0.1;
        let before = agents[1];
        for (a, c) in agents.iter_mut().zip(&cmds) {
            *a = body.step(a, c, DT_S).unwrap().0;
        }
        // The gyro reading stands for the IMU samples of the step: the mean of the end rates.
        let mean_rate =
            RigidBodyState { rate_body_rad_s: (before.rate_body_rad_s + agents[1].rate_body_rad_s) / 2.0, ..before };
        let gyro = sensors.gyro(&mean_rate);
        ekf.predict(&ProcessInput { thrust_n: cmds[1].thrust_n, gyro_rad_s: gyro }, DT_S).unwrap();
        ekf.update_optic_flow(&sensors.optic_flow(&agents[1])).unwrap();
        ekf.update_attitude(&sensors.attitude(&agents[1])).unwrap();
        for (slot, nb) in [0, 2].into_iter().enumerate() {
            let z = sensors.relative(&agents[1], &agents[nb]);
            ekf.update_neighbour(slot, &z).unwrap();
        }
        if k >= 40 {
            let truth = layout.vector_from_truth(&agents[1], &[agents[0], agents[2]]);
            let e = layout.difference(&truth, ekf.state());
            let b3 = |i: usize| e.fixed_rows::<3>(i).norm_squared();
            se_rel += (b3(layout.rel_pos(0)) + b3(layout.rel_pos(1))) / 2.0;
            se_nvel += (b3(layout.neighbour_vel(0)) + b3(layout.neighbour_vel(1))) / 2.0;
            se_vel += b3(layout.vel());
            se_att += b3(layout.att());

            n += 1.0;
        }
    }
    let rms = |s: f64| (s / n).sqrt();
    eprintln!(
        "rms: rel pos {:.4} m, vel {:.4} m/s, neighbour vel {:.4} m/s, att {:.6} rad",
        rms(se_rel),
        rms(se_vel),
        rms(se_nvel),
        rms(se_att)
    );
    // Relative positions beat one reading (0.025 m per axis = 0.043 m per vector).
    assert!(rms(se_rel) < 0.035, "relative position");
    // Own velocity beats one optic-flow reading (0.43 m/s per vector) by far.
    assert!(rms(se_vel) < 0.2, "velocity");
    // Neighbour velocities are never measured, only inferred from relative positions.
    assert!(rms(se_nvel) < 0.4, "neighbour velocity");
    assert!(rms(se_att) < 3.0 * params.noise.attitude_rad, "attitude");
    let mpc = ekf.follower_mpc_state();
    assert_eq!(mpc.rel_pos_world.len(), 2);
}

#[test]
fn leader_filter_tracks_with_absolute_position() {
    let body = RigidBody::report();
    let layout = EkfLayout::leader();
    let params = EkfParams::default();
    let mut x = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 1.0));
    let mut sensors = SensorSim::new(params.noise, 11);
    let p0 = InitialUncertainty::default().covariance(&layout);
    let mut ekf = Ekf::new(layout, params, layout.vector_from_truth(&x, &[]), p0).unwrap();
    let mut se = 0.0;
    for k in 0..200 {
        let t = f64::from(k) * DT_S;
        let cmd = AttitudeCommand {
            roll_ref_rad: 0.1 * (t).sin(),
            pitch_ref_rad: 0.1,
            yaw_ref_rad: 0.0,
            thrust_n: body.params.hover_thrust_n() / (0.1f64.cos() * (0.1 * t.sin()).cos()),
        };
        let before = x;
        x = body.step(&x, &cmd, DT_S).unwrap().0;
        let mean_rate =
            RigidBodyState { rate_body_rad_s: (before.rate_body_rad_s + x.rate_body_rad_s) / 2.0, ..before };
        ekf.predict(&ProcessInput { thrust_n: cmd.thrust_n, gyro_rad_s: sensors.gyro(&mean_rate) }, DT_S).unwrap();
        ekf.update_optic_flow(&sensors.optic_flow(&x)).unwrap();
        ekf.update_attitude(&sensors.attitude(&x)).unwrap();
        ekf.update_absolute_position(&sensors.absolute_position(&x)).unwrap();
        se += (ekf.pos_world().unwrap() - x.pos_world).norm_squared();
    }
    let rms = (se / 200.0).sqrt();
    eprintln!("leader rms position {rms:.4} m; final speed {:.2} m/s", x.vel_world.norm());
    assert!(rms < 0.05, "{rms}");
    assert!(ekf.leader_mpc_state().is_some());
}

#[test]
fn construction_checks_sizes() {
    let layout = EkfLayout::follower(1);
    let p = InitialUncertainty::default().covariance(&layout);
    assert!(Ekf::new(layout, EkfParams::default(), DVector::zeros(5), p.clone()).is_err());
    assert_eq!(layout.dim(), 13);
    assert!(Ekf::new(layout, EkfParams::default(), DVector::zeros(13), p).is_ok());
}

/// On the closed loop the truth is the 6-DoF plant, not the filter's process model: the own
/// velocity NEES shows whether the process noise covers what the model leaves out. Chi-square
/// with 3 degrees of freedom has mean 3; the default filter must not be overconfident (mean well
/// above 3), and a filter that trusts its model 100x more must be caught by the same bound.
#[test]
fn closed_loop_velocity_nees_shows_the_default_filter_is_not_overconfident() {
    use skein_formation::closed_loop::{ClosedLoopConfig, Feedback, run};
    let nees = |params: EkfParams| {
        let cfg = ClosedLoopConfig {
            duration_s: Some(4.0),
            seed: 3,
            feedback: Feedback::Ekf(params),
            ..ClosedLoopConfig::scenario_1()
        };
        run(&cfg).unwrap().ekf_velocity_nees
    };
    let default = nees(EkfParams::default());
    println!("own-velocity NEES per agent, default filter: {default:?}");
    assert_eq!(default.len(), 3);
    assert!(default.iter().all(|&n| n > 0.3 && n < 4.5), "{default:?}");
    let p = EkfParams::default();
    let overconfident = nees(EkfParams { accel_psd_m2_s3: p.accel_psd_m2_s3 / 100.0, ..p });
    println!("own-velocity NEES per agent, PSD / 100: {overconfident:?}");
    assert!(overconfident.iter().any(|&n| n > 4.5), "{overconfident:?}");
}

#[test]
fn a_shared_velocity_pulls_the_neighbour_velocity_state_and_shrinks_its_variance() {
    let layout = EkfLayout::follower(2);
    let p0 = InitialUncertainty::default().covariance(&layout);
    let mut ekf = Ekf::new(layout, EkfParams::default(), DVector::zeros(layout.dim()), p0).unwrap();
    let i = layout.neighbour_vel(1);
    let var_before = ekf.covariance()[(i, i)];
    let z = Vec3::new(1.0, -0.5, 0.2);
    ekf.update_shared_velocity(1, &z, 0.1).unwrap();
    let v = ekf.neighbour_vel_world(1).unwrap();
    // Prior std 0.2 m/s, measurement 0.1 m/s: the estimate moves 4/5 of the way.
    assert!((v - z * 0.8).norm() < 1e-9, "{v}");
    assert!(ekf.covariance()[(i, i)] < var_before / 4.0);
    assert_eq!(ekf.neighbour_vel_world(0), Some(Vec3::zeros()), "the other slot is untouched");
    assert!(ekf.update_shared_velocity(1, &z, 0.0).is_err());
    assert!(ekf.update_shared_velocity(1, &z, f64::NAN).is_err());
    assert!(ekf.update_shared_velocity(2, &z, 0.1).is_err(), "unknown slot");
}

#[test]
fn fusing_shared_velocities_lowers_the_closed_loop_formation_error() {
    use skein_formation::closed_loop::{ClosedLoopConfig, Feedback, run};
    let e = |params: EkfParams| {
        let cfg = ClosedLoopConfig {
            duration_s: Some(6.0),
            seed: 2,
            feedback: Feedback::Ekf(params),
            ..ClosedLoopConfig::scenario_1()
        };
        run(&cfg).unwrap().overall_error.unwrap()
    };
    let (with, without) =
        (e(EkfParams::default()), e(EkfParams { shared_velocity_std_mps: None, ..EkfParams::default() }));
    println!("e with shared velocities fused {with:.4}, without {without:.4}");
    assert!(with < 0.9 * without, "{with} vs {without}");
}
