//! Recursive feasibility (`[mpc] recursive_feasibility`): in a dense cube flown with perfect
//! tracking, no step ever needs collision slack, and the flown plans stay r_plan apart at
//! every sampled instant; the same swarm without it plans through each other's radius.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_mpc::{DmpcController, DmpcParams, Neighbour, Plan, StepInput};
use skein_types::{DroneId, State, Vec3, ellipsoidal_distance, s_to_ns};

/// The transition benchmark's controller in Luis & Schoellig's 4 m^3 cube.
fn cube_params(recursive: bool) -> DmpcParams {
    DmpcParams {
        r_min_m: 0.35,
        z_scale: 2.0,
        acc_max_mps2: Vec3::new(1.0, 1.0, 1.0),
        vel_max_mps: Vec3::new(1.0, 1.0, 1.0),
        margin_m: 0.03,
        detect_margin_m: 0.35,
        right_hand_deg: 0.0,
        acc_change_max_mps2: Vec3::repeat(0.5),
        deadlock_speed_mps: 0.2,
        deadlock_rounds: 3,
        workspace_min: Vec3::new(-0.7937, -0.7937, 0.2),
        workspace_max: Vec3::new(0.7937, 0.7937, 1.7874),
        n_ctrl: if recursive { 8 } else { 5 },
        recursive_feasibility: recursive,
        ..DmpcParams::default()
    }
}

/// `n` points in the cube, pairwise more than `sep` apart (ellipsoidal), from a fixed LCG.
fn points(seed: &mut u64, p: &DmpcParams, n: usize, sep: f64) -> Vec<Vec3> {
    let mut next = || {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let (lo, hi) = (p.workspace_min.add_scalar(0.1), p.workspace_max.add_scalar(-0.1));
    let mut out: Vec<Vec3> = Vec::new();
    while out.len() < n {
        let q = Vec3::new(lo.x + (hi.x - lo.x) * next(), lo.y + (hi.y - lo.y) * next(), lo.z + (hi.z - lo.z) * next());
        if out.iter().all(|o| ellipsoidal_distance(&(o - q), p.z_scale) > sep) {
            out.push(q);
        }
    }
    out
}

/// Fly `n` drones for `rounds` rounds, each starting where its plan said; returns the
/// largest collision slack of any step, the closest sampled approach of flown plans, and
/// how far any new plan moved from the previous one beyond the bound of `docs/dmpc.md`
/// (`acc_change_max_mps2 s^2 / 2` per axis at local time s; at most 0 when it holds).
fn fly(p: &DmpcParams, n: usize, rounds: u64, seed: u64) -> (f64, f64, f64) {
    let mut seed = seed;
    let starts = points(&mut seed, p, n, p.r_plan_m() + 0.01);
    let goals = points(&mut seed, p, n, p.r_plan_m() + 0.01);
    let mut ctrls: Vec<DmpcController> =
        (0..n).map(|i| DmpcController::new(DroneId(i as u32), p.clone(), goals[i]).unwrap()).collect();
    let mut states: Vec<State> = starts.iter().map(|s| State::at_rest(*s)).collect();
    let h_ns = s_to_ns(p.h_s);
    let mut plans: Vec<Plan> = starts.iter().map(|s| Plan::brake(0, *s, Vec3::zeros(), p.acc_max_mps2)).collect();
    // As the runtime does: every drone starts from its hold, shared with the others too.
    for (c, plan) in ctrls.iter_mut().zip(&plans) {
        c.seed(plan.clone());
    }
    let (mut slack, mut closest, mut excess) = (0.0f64, f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..rounds {
        let t = k * h_ns;
        let nbs: Vec<Neighbour> =
            plans.iter().enumerate().map(|(i, plan)| Neighbour { id: DroneId(i as u32), plan }).collect();
        let outs: Vec<_> = ctrls
            .iter_mut()
            .zip(&states)
            .map(|(c, s)| c.step(&StepInput { t_ns: t, measured: *s, neighbours: &nbs }).unwrap())
            .collect();
        for (old, new) in plans.iter().zip(outs.iter().map(|o| &o.plan)) {
            for i in 0..=40u64 {
                let s = p.horizon_s() * i as f64 / 40.0;
                let at = t + s_to_ns(s);
                let moved = (new.sample(at).pos_world - old.sample(at).pos_world).abs();
                let bound = p.acc_change_max_mps2 * (0.5 * s * s);
                excess = excess.max((moved - bound).max());
            }
        }
        plans = outs.iter().map(|o| o.plan.clone()).collect();
        slack = outs.iter().map(|o| o.max_slack_m).fold(slack, f64::max);
        for i in 0..=20u64 {
            let at: Vec<Vec3> = plans.iter().map(|pl| pl.sample(t + i * h_ns / 20).pos_world).collect();
            for a in 0..n {
                for b in a + 1..n {
                    closest = closest.min(ellipsoidal_distance(&(at[a] - at[b]), p.z_scale));
                }
            }
        }
        states = plans
            .iter()
            .map(|pl| {
                let s = pl.sample(t + h_ns);
                State { pos_world: s.pos_world, vel_world: s.vel_world }
            })
            .collect();
    }
    (slack, closest, excess)
}

#[test]
fn a_recursively_feasible_swarm_never_needs_slack() {
    let p = cube_params(true);
    p.validate().unwrap();
    for seed in 1..=3 {
        let (slack, closest, excess) = fly(&p, 20, 100, seed);
        assert!(slack < 1e-5, "seed {seed}: slack {slack} m");
        // So a pair the conflict check lets go cannot come within r_plan in one round.
        assert!(excess < 1e-6, "seed {seed}: a plan moved {excess} m beyond its bound");
        assert!(closest >= p.r_plan_m() - 1e-4, "seed {seed}: closest {closest} m (r_plan {})", p.r_plan_m());
    }
}

#[test]
fn without_it_the_same_swarm_plans_into_the_radius() {
    let p = cube_params(false);
    // Measured: slack 12.6 and 23.5 mm; the second pair comes 0.370 m close (r_plan 0.38 m).
    let [(s4, ..), (s5, c5, _)] = [4, 5].map(|seed| fly(&p, 20, 100, seed));
    assert!(s4.max(s5) > 0.01, "largest slack {} m", s4.max(s5));
    assert!(c5 < p.r_plan_m() - 0.005, "closest {c5} m");
}
