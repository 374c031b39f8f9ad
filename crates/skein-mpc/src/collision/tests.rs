use super::*;
use crate::{DmpcController, StepInput};
use skein_spline::{Knots, Spline3};
use skein_types::{State, s_to_ns};

/// A plan moving at constant velocity: control points at the Greville abscissae.
fn line(t0_ns: u64, p0: Vec3, v: Vec3) -> Plan {
    let k = Knots::clamped_uniform(3, 5, 1.0).unwrap();
    let xi = [0.0, 0.5 / 3.0, 0.5, 2.5 / 3.0, 1.0];
    Plan::from_spline(t0_ns, Spline3::new(k, xi.iter().map(|s| p0 + v * *s).collect()).unwrap()).unwrap()
}

#[test]
fn anchor_range_is_antisymmetric_and_leaves_room_at_the_walls() {
    let p = DmpcParams::default();
    let w = Vec3::new(0.6, -0.8, 0.0);
    let (lo, hi) = anchor_range(&p, w, 0.125);
    let (nlo, nhi) = anchor_range(&p, -w, 0.125);
    assert!((lo + nhi).abs() < 1e-12 && (hi + nlo).abs() < 1e-12);
    // Along +x the shrunk box is [-1.97, 1.97]: the anchor keeps 0.125 m inside it.
    let (lo, hi) = anchor_range(&p, Vec3::x(), 0.125);
    assert!((lo + 1.845).abs() < 1e-12 && (hi - 1.845).abs() < 1e-12, "{lo} {hi}");
}

#[test]
fn the_coarse_pass_never_overestimates_the_grid_minimum_and_finds_it_below_a_radius() {
    // The skip is safe if the coarse minimum less the drift bound is a lower bound of
    // the full grid's: random plans (fast, slow, offset, braking) against each other.
    let p = DmpcParams::default();
    let k = Knots::clamped_uniform(p.degree, p.n_ctrl, p.horizon_s()).unwrap();
    let mut seed = 7_u64;
    let mut rnd = move || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let t_end = p.horizon_s();
    let n_grid = CHECK_SAMPLES_PER_STEP * p.horizon_steps;
    let grid: Vec<f64> = (0..=n_grid).map(|i| t_end * i as f64 / n_grid as f64).collect();
    let mut skips = 0;
    for case in 0..400 {
        let mut plan = || {
            let c0 = Vec3::new(rnd(), rnd(), 1.0 + 0.5 * rnd());
            if case % 7 == 0 {
                return Plan::brake(0, c0, Vec3::new(rnd(), rnd(), rnd()) * 2.0, Vec3::repeat(4.0));
            }
            let ctrl = (0..p.n_ctrl).map(|_| c0 + Vec3::new(rnd(), rnd(), rnd()) * 0.6).collect();
            Plan::from_spline(s_to_ns(0.2 * (case % 3) as f64), Spline3::new(k.clone(), ctrl).unwrap()).unwrap()
        };
        let (a, b) = (plan(), plan());
        let t_ns = s_to_ns(0.4);
        let (own, theirs) = (Track::of_plan(&a, t_ns), Track::of_plan(&b, t_ns));
        let own_grid: Vec<Vec3> = grid.iter().map(|&s| own.position(s)).collect();
        let coarse = Coarse::of(&theirs, &grid, &own_grid, own.speed_bound(p.z_scale), p.z_scale);
        let (bound, fine) = (coarse.lower_bound(), grid_min(&theirs, &grid, &own_grid, 1, p.z_scale));
        assert!(bound <= fine + 1e-12, "case {case}: {bound} > {fine}");
        // The windowed fine pass finds the grid's minimum wherever it is below r.
        for r in [0.2, 0.5, 1.0, 2.0] {
            let below = coarse.grid_min_below(&theirs, &grid, &own_grid, r, p.z_scale);
            if fine < r {
                assert_eq!(below, fine, "case {case}, r {r}");
            } else {
                assert!(below >= r, "case {case}: {below} < {r} <= {fine}");
            }
        }
        skips += usize::from(bound > 0.5);
    }
    assert!(skips > 40, "the coarse pass decides some cases: {skips}");
}

#[test]
fn only_neighbours_predicted_close_get_constraints() {
    let p = DmpcParams::default();
    let h = Horizon::new(&p).unwrap();
    let own = Track::ConstVel { pos_world: Vec3::new(0.0, 0.0, 1.0), vel_world: Vec3::zeros() };
    let far = line(0, Vec3::new(1.5, 0.0, 1.0), Vec3::zeros());
    let coming = line(0, Vec3::new(1.5, 0.2, 1.0), Vec3::new(-1.5, 0.0, 0.0));
    let nbs = [Neighbour { id: DroneId(1), plan: &far }, Neighbour { id: DroneId(2), plan: &coming }];
    let c = conflicts(&h, &p, DroneId(0), 0, &own, &nbs).unwrap();
    assert_eq!(c.len(), 1);
    assert_eq!(c[0].id, DroneId(2));
    assert!(c[0].predicted_min_m < 0.25);
    // Cut at our knot and the neighbour's (same times here): 2 pieces of 4 rows each
    // (the plane turns as the neighbour goes by, so no row is shared).
    assert_eq!(c[0].rows.len(), 8);
    assert!(c[0].rows[..4].iter().all(|r| r.near) && c[0].rows[4..].iter().all(|r| !r.near));
    assert_ne!(c[0].rows[0].w, c[0].rows[4].w);
}

#[test]
fn recursively_feasible_radius_grows_over_the_horizon_and_rows_follow_it() {
    // The transition benchmark's cube: r_plan 0.38 m, z scale 2, 1 m/s, 0.5 m/s^2 per round.
    let rf = DmpcParams {
        recursive_feasibility: true,
        n_ctrl: 8,
        r_min_m: 0.35,
        margin_m: 0.03,
        detect_margin_m: 0.35,
        z_scale: 2.0,
        vel_max_mps: Vec3::repeat(1.0),
        acc_change_max_mps2: Vec3::repeat(0.5),
        ..DmpcParams::default()
    };
    // 0.38 + max(0.35, 1.5 * 0.5 * (1.0)^2) at the end; the floor early on.
    assert!((rf.r_detect_m() - (0.38 + 0.75)).abs() < 1e-12, "{}", rf.r_detect_m());
    assert!((rf.r_detect_at_m(0.0) - 0.73).abs() < 1e-12);
    let h = Horizon::new(&rf).unwrap();
    // Two drones at rest 1 m apart: beyond 0.73 m, within reach by the end of the horizon.
    let own = Track::ConstVel { pos_world: Vec3::new(0.0, 0.0, 1.0), vel_world: Vec3::zeros() };
    let other = line(0, Vec3::new(1.0, 0.0, 1.0), Vec3::zeros());
    let nbs = [Neighbour { id: DroneId(1), plan: &other }];
    let c = conflicts(&h, &rf, DroneId(0), 0, &own, &nbs).unwrap();
    // Only the last span (0.8-1 s), whose radius at its end passes 1 m, gets its 4 rows.
    assert_eq!(c.len(), 1);
    assert_eq!(c[0].rows.len(), 4, "{:?}", c[0].rows.iter().map(|r| r.e.first).collect::<Vec<_>>());
    assert!(c[0].rows.iter().all(|r| !r.near && r.e.first == h.n - 1 - rf.degree));
    // Without recursive feasibility the radius stays r_plan + detect_margin: no conflict.
    let plain = DmpcParams { recursive_feasibility: false, n_ctrl: 5, ..rf };
    let h = Horizon::new(&plain).unwrap();
    assert!(conflicts(&h, &plain, DroneId(0), 0, &own, &nbs).unwrap().is_empty());
}

#[test]
fn an_obstacle_is_passed_at_the_whole_radius_plus_its_extra() {
    use crate::Intent;
    use skein_types::s_to_ns;
    let p = DmpcParams::default();
    let extra = 0.1;
    // A drone holding at the origin (it will not move), and one flying straight at it.
    let hold = Vec3::new(0.0, 0.0, 1.0);
    let obstacle = Plan::brake(0, hold, Vec3::zeros(), p.acc_max_mps2).with_intent(Intent {
        goal_world: hold,
        stuck: false,
        obstacle_m: Some(extra),
    });
    let goal = Vec3::new(1.2, 0.0, 1.0);
    let mut c = DmpcController::new(DroneId(0), p.clone(), goal).unwrap();
    let mut state = State::at_rest(Vec3::new(-1.2, 0.03, 1.0));
    let nbs = [Neighbour { id: DroneId(1), plan: &obstacle }];
    let (mut closest, mut slack) = (f64::INFINITY, 0.0f64);
    let h_ns = s_to_ns(p.h_s);
    for k in 0..60u64 {
        let t = k * h_ns;
        let out = c.step(&StepInput { t_ns: t, measured: state, neighbours: &nbs }).unwrap();
        slack = slack.max(out.max_slack_m);
        for i in 0..=100u64 {
            let s = out.plan.sample(t + i * h_ns / 100);
            closest = closest.min((s.pos_world - hold).norm());
        }
        let s = out.plan.sample(t + h_ns);
        state = State { pos_world: s.pos_world, vel_world: s.vel_world };
    }
    assert!((state.pos_world - goal).norm() < 0.05, "did not get past: {:?}", state.pos_world);
    assert!(closest >= p.r_plan_m() + extra - slack - 1e-6, "closest {closest} (slack {slack})");
    assert!(slack < 1e-3, "slack {slack}");
    // The same neighbour, cooperating, would only be given half of the room.
    let coop = Plan::brake(0, hold, Vec3::zeros(), p.acc_max_mps2);
    let own = Track::ConstVel { pos_world: Vec3::new(-0.3, 0.0, 1.0), vel_world: Vec3::new(1.0, 0.0, 0.0) };
    let h = Horizon::new(&p).unwrap();
    let rhs = |plan: &Plan| {
        let c = conflicts(&h, &p, DroneId(0), 0, &own, &[Neighbour { id: DroneId(1), plan }]).unwrap();
        c[0].rows[0].rhs
    };
    // Ours at x = -0.3: the plane sits r_plan + extra off the obstacle, r_plan / 2 off the midpoint.
    assert!(rhs(&obstacle) > rhs(&coop) + 0.05, "{} vs {}", rhs(&obstacle), rhs(&coop));
}

#[test]
fn both_drones_replanning_at_once_stay_apart_between_samples() {
    let p = DmpcParams::default();
    let (a0, b0) = (Vec3::new(-0.5, 0.02, 1.0), Vec3::new(0.5, -0.02, 1.0));
    let (va, vb) = (Vec3::new(1.0, 0.0, 0.0), Vec3::new(-1.0, 0.0, 0.0));
    // Previous plans fly straight through each other.
    let (prev_a, prev_b) = (line(0, a0, va), line(0, b0, vb));
    let mut ca = DmpcController::new(DroneId(0), p.clone(), Vec3::new(1.5, 0.0, 1.0)).unwrap();
    let mut cb = DmpcController::new(DroneId(1), p.clone(), Vec3::new(-1.5, 0.0, 1.0)).unwrap();
    let nb_of_a = [Neighbour { id: DroneId(1), plan: &prev_b }];
    let nb_of_b = [Neighbour { id: DroneId(0), plan: &prev_a }];
    let sa = State { pos_world: a0, vel_world: va };
    let sb = State { pos_world: b0, vel_world: vb };
    let oa = ca.step(&StepInput { t_ns: 0, measured: sa, neighbours: &nb_of_a }).unwrap();
    let ob = cb.step(&StepInput { t_ns: 0, measured: sb, neighbours: &nb_of_b }).unwrap();
    assert_eq!(oa.constraints.len(), 1);
    let slack = oa.max_slack_m.max(ob.max_slack_m);
    let min = (0..=1000)
        .map(|i| i as u64 * 1_000_000)
        .map(|t| (oa.plan.sample(t).pos_world - ob.plan.sample(t).pos_world).norm())
        .fold(f64::INFINITY, f64::min);
    assert!(min >= p.r_plan_m() - 2.0 * slack - 1e-6, "closest {min} (slack {slack})");
    assert!(slack < 1e-3, "slack {slack}");
}
