//! ADMM-based DMPC (Algorithm 2): on a static problem (states frozen, no receding horizon),
//! repeated ADMM iterations converge to the optimum of the centralised follower problem of
//! eq. 3.20, solved here independently by Gauss-Newton on the stacked inputs; the slack step
//! alone is exact; short closed loops fly and are deterministic.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use nalgebra::{DMatrix, DVector};
use skein_formation::channel::Delivered;
use skein_formation::closed_loop::{Architecture, ClosedLoopConfig, Feedback, run};
use skein_formation::{
    AdmmFollower, AdmmParams, ChannelParams, Consensus, DmpcParams, EkfParams, FollowerState, Formation, LeaderState,
    MpcInput, PredictionModel, PredictionParams,
};
use skein_types::Vec3;

const N: usize = 8;

fn params() -> DmpcParams {
    DmpcParams { horizon: N, r_rate: [0.0; 3], ..DmpcParams::default() }
}

fn model() -> PredictionModel {
    PredictionModel::new(PredictionParams::default()).unwrap()
}

/// Two followers of Table 4.1 (agents 1, 2), each with neighbours `[0, other]`, moving and off
/// their slots; the leader's shared velocity is fixed.
struct Static {
    f: Formation,
    states: [FollowerState; 2],
    leader_vel: Vec<Vec3>,
}

fn problem() -> Static {
    let f = Formation::table_4_1();
    let rel = |i: usize, j: usize, off: Vec3| f.desired_rel_world(i, j, 0.0) + off;
    let states = [
        FollowerState {
            vel_world: Vec3::new(0.3, 0.0, 0.05),
            att_rad: Vec3::new(0.02, -0.03, 0.0),
            rel_pos_world: vec![rel(1, 0, Vec3::new(0.10, 0.0, -0.05)), rel(1, 2, Vec3::new(0.0, 0.08, 0.0))],
        },
        FollowerState {
            vel_world: Vec3::new(0.1, 0.2, 0.0),
            att_rad: Vec3::zeros(),
            rel_pos_world: vec![rel(2, 0, Vec3::new(-0.06, 0.04, 0.02)), rel(2, 1, Vec3::new(0.0, -0.08, 0.0))],
        },
    ];
    let leader_vel = (0..=N).map(|n| Vec3::new(0.5, 0.02 * n as f64, 0.0)).collect();
    Static { f, states, leader_vel }
}

fn delivered<T>(msg: T) -> Delivered<T> {
    Delivered { sent_step: 0, arrival_step: 0, msg }
}

/// `iterations` ADMM iterations at step 0: each follower's `(v, plan)` at the end.
fn admm(p: &Static, rho: f64, iterations: usize) -> Vec<(Vec<Vec3>, Vec<MpcInput>)> {
    let mut fs: Vec<AdmmFollower> = (1..=2)
        .map(|i| {
            let rel = p.f.neighbours(i).iter().map(|&j| p.f.desired_rel_world(i, j, 0.0)).collect();
            AdmmFollower::new(params(), AdmmParams { rho }, model(), rel, vec![true, false]).unwrap()
        })
        .collect();
    let mut consensus: [Option<Delivered<Consensus>>; 2] = [None, None]; // consensus[i]: for follower i
    let mut vel = vec![Vec::new(); 2];
    let leader = delivered(p.leader_vel.clone());
    for _ in 0..iterations {
        for (idx, fo) in fs.iter_mut().enumerate() {
            let incoming: Vec<_> = consensus[idx].iter().collect();
            vel[idx] = fo.primal_iterate(0, &p.states[idx], &incoming).unwrap().predicted_vel_world;
        }
        for (idx, fo) in fs.iter_mut().enumerate() {
            let other = delivered(vel[1 - idx].clone());
            let sends = fo.update(0, &p.states[idx].rel_pos_world, &[Some(&leader), Some(&other)]).unwrap();
            assert!(sends[0].is_none(), "no consensus message to the leader");
            consensus[1 - idx] = Some(delivered(sends[1].clone().unwrap()));
        }
    }
    fs.iter().zip(vel).map(|(f, v)| (v, f.plan())).collect()
}

/// Velocities `v_1..v_N` of one follower's plan and their Jacobian w.r.t. the stacked inputs.
fn simulate(m: &PredictionModel, s: &FollowerState, u: &[f64]) -> (Vec<Vec3>, DMatrix<f64>) {
    let mut x = LeaderState { pos_world: Vec3::zeros(), vel_world: s.vel_world, att_rad: s.att_rad };
    let mut sens = DMatrix::<f64>::zeros(9, 3 * N); // d x_n / d u
    let (mut v, mut jac) = (Vec::new(), DMatrix::zeros(3 * N, 3 * N));
    for n in 0..N {
        let un = MpcInput { roll_ref_rad: u[3 * n], pitch_ref_rad: u[3 * n + 1], thrust_n: u[3 * n + 2] };
        let l = m.linearise(&x, &un, 0.0, 0.05);
        let a = DMatrix::from_column_slice(9, 9, l.a.as_slice());
        let b = DMatrix::from_column_slice(9, 3, l.b.as_slice());
        sens = &a * sens;
        sens.view_mut((0, 3 * n), (9, 3)).copy_from(&b);
        x = l.next;
        v.push(x.vel_world);
        jac.view_mut((3 * n, 0), (3, 3 * N)).copy_from(&sens.view((3, 0), (3, 3 * N)));
    }
    (v, jac)
}

/// The centralised optimum of eq. 3.20 over both followers' inputs (leader fixed), by
/// Gauss-Newton on `sum r_u (u - hover)^2 + sum_ij sum_n w_n (dx_ij[n] - dx_ref,ij)^2`.
fn centralised(p: &Static) -> [Vec<f64>; 2] {
    let (m, prm) = (model(), params());
    let hover = m.hover_input().to_vector();
    let mut u: [Vec<f64>; 2] = std::array::from_fn(|_| (0..N).flat_map(|_| hover.iter().copied()).collect());
    for _ in 0..30 {
        let sims: Vec<_> = (0..2).map(|i| simulate(&m, &p.states[i], &u[i])).collect();
        let (mut rows, mut res, mut w) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..2 {
            for c in 0..3 * N {
                let mut row = DVector::zeros(6 * N);
                row[3 * N * i + c] = 1.0;
                rows.push(row);
                res.push(u[i][c] - hover[c % 3]);
                w.push(prm.r_input[c % 3]);
            }
        }
        for i in 0..2 {
            let agent = i + 1;
            for (slot, &j) in p.f.neighbours(agent).iter().enumerate() {
                let desired = p.f.desired_rel_world(agent, j, 0.0);
                let vj = |n: usize| -> Vec3 {
                    match j {
                        0 => p.leader_vel[n],
                        _ if n == 0 => p.states[j - 1].vel_world,
                        _ => sims[j - 1].0[n - 1],
                    }
                };
                let vi = |n: usize| if n == 0 { p.states[i].vel_world } else { sims[i].0[n - 1] };
                for axis in 0..3 {
                    let (mut dx, mut row) = (p.states[i].rel_pos_world[slot][axis], DVector::zeros(6 * N));
                    for n in 1..=N {
                        dx += 0.025 * ((vj(n - 1) + vj(n) - vi(n - 1) - vi(n))[axis]);
                        // dx[n] = dx[n-1] + dt/2 (v_j[n-1] + v_j[n] - v_i[n-1] - v_i[n]).
                        for (t, c) in [(n - 1, 0.025), (n, 0.025)] {
                            if t == 0 {
                                continue;
                            }
                            let r = 3 * (t - 1) + axis;
                            for col in 0..3 * N {
                                row[3 * N * i + col] -= c * sims[i].1[(r, col)];
                                if j > 0 {
                                    row[3 * N * (j - 1) + col] += c * sims[j - 1].1[(r, col)];
                                }
                            }
                        }
                        rows.push(row.clone());
                        res.push(dx - desired[axis]);
                        w.push(if n == N { prm.q_rel_pos * prm.terminal_factor } else { prm.q_rel_pos });
                    }
                }
            }
        }
        let mut h = DMatrix::zeros(6 * N, 6 * N);
        let mut g = DVector::zeros(6 * N);
        for ((row, r), w) in rows.iter().zip(&res).zip(&w) {
            h.ger(*w, row, row, 1.0);
            g.axpy(*w * r, row, 1.0);
        }
        let du = h.cholesky().unwrap().solve(&(-g));
        for i in 0..2 {
            for c in 0..3 * N {
                u[i][c] += du[3 * N * i + c];
            }
        }
        if du.norm() < 1e-12 {
            break;
        }
    }
    u
}

#[test]
fn admm_converges_to_the_centralised_optimum() {
    let p = problem();
    let reference = centralised(&p);
    let hover = model().hover_input().to_vector();
    let gap = |iterations: usize| -> f64 {
        let out = admm(&p, 2.0, iterations);
        let mut worst: f64 = 0.0;
        for (i, (_, plan)) in out.iter().enumerate() {
            for (n, u) in plan.iter().enumerate() {
                let d = u.to_vector() - nalgebra::Vector3::from_column_slice(&reference[i][3 * n..3 * n + 3]);
                // Thrust in units of hover thrust, so all three components weigh alike.
                worst = worst.max(d.x.abs()).max(d.y.abs()).max(d.z.abs() / hover.z);
            }
        }
        worst
    };
    let (early, late) = (gap(5), gap(400));
    // The centralised inputs move by tens of mrad from hover; ADMM reaches them.
    let moved = reference[0].iter().zip(hover.iter().cycle()).map(|(u, h)| (u - h).abs()).fold(0.0, f64::max);
    assert!(moved > 0.01, "the static problem is not trivial ({moved})");
    assert!(late < 1e-4, "ADMM after 400 iterations is {late} from the centralised optimum");
    assert!(late < early / 10.0, "ADMM converges ({early} after 5, {late} after 400)");
}

#[test]
fn admm_flies_the_start_of_scenario_1_over_a_lossy_channel_deterministically() {
    let cfg = ClosedLoopConfig {
        channel: ChannelParams::matlab(3),
        seed: 4,
        duration_s: Some(3.0),
        feedback: Feedback::Ekf(EkfParams::default()),
        architecture: Architecture::Admm(AdmmParams::default()),
        ..ClosedLoopConfig::scenario_1()
    };
    let (a, b) = (run(&cfg).unwrap(), run(&cfg).unwrap());
    assert_eq!(a.overall_error, b.overall_error, "deterministic");
    let e = a.overall_error.unwrap();
    assert!(e < 0.12, "e = {e}");
    // Per step: 4 velocity links (L->f1, f2->f1, L->f2, f1->f2) and 2 consensus links.
    assert_eq!(a.messages.sent, 6 * a.steps as u64);
    assert!(a.messages.dropped > 0 && a.messages.dropped < a.messages.sent / 10, "{:?}", a.messages);
    let vs = run(&ClosedLoopConfig { architecture: Architecture::VelocitySharing, ..cfg }).unwrap();
    assert_eq!(vs.messages.sent, 4 * vs.steps as u64, "velocity sharing has one exchange");
}
