//! Controllers flying each other with perfect tracking (the plant follows the plan exactly):
//! checks the DMPC on its own, before any SITL or runtime.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_mpc::{DmpcController, DmpcParams, Neighbour, Outcome, Plan, StepInput};
use skein_types::{DroneId, State, Vec3, ellipsoidal_distance, s_to_ns};

struct Run {
    min_dist: f64,
    reached_s: Option<f64>,
    fallbacks: usize,
    max_slack: f64,
}

fn fly(params: &DmpcParams, starts: &[Vec3], goals: &[Vec3], max_s: f64) -> Run {
    let mut ctrls: Vec<_> = goals
        .iter()
        .enumerate()
        .map(|(i, g)| DmpcController::new(DroneId(i as u32), params.clone(), *g).unwrap())
        .collect();
    let mut states: Vec<State> = starts.iter().map(|p| State::at_rest(*p)).collect();
    let mut shared: Vec<Option<Plan>> = vec![None; starts.len()];
    let h_ns = s_to_ns(params.h_s);
    let (mut min_dist, mut fallbacks, mut max_slack) = (f64::INFINITY, 0, 0.0f64);
    let rounds = (max_s / params.h_s) as u64;
    for k in 0..rounds {
        let t = k * h_ns;
        let nbs: Vec<Neighbour> = shared
            .iter()
            .enumerate()
            .filter_map(|(i, p)| p.as_ref().map(|plan| Neighbour { id: DroneId(i as u32), plan }))
            .collect();
        let outs: Vec<_> = ctrls
            .iter_mut()
            .zip(&states)
            .map(|(c, s)| c.step(&StepInput { t_ns: t, measured: *s, neighbours: &nbs }).unwrap())
            .collect();
        for o in &outs {
            fallbacks += matches!(o.outcome, Outcome::Fallback { .. }) as usize;
            max_slack = max_slack.max(o.max_slack_m);
        }
        // continuous check between rounds, 20 samples per step
        for sub in 0..=20 {
            let ts = t + h_ns * sub / 20;
            let pos: Vec<Vec3> = outs.iter().map(|o| o.plan.sample(ts).pos_world).collect();
            for i in 0..pos.len() {
                for j in i + 1..pos.len() {
                    min_dist = min_dist.min(ellipsoidal_distance(&(pos[i] - pos[j]), params.z_scale));
                }
            }
        }
        for (state, o) in states.iter_mut().zip(&outs) {
            let s = o.plan.sample(t + h_ns);
            *state = State { pos_world: s.pos_world, vel_world: s.vel_world };
        }
        shared = outs.into_iter().map(|o| Some(o.plan)).collect();
        let all = states.iter().zip(goals).all(|(s, g)| (s.pos_world - g).norm() < 0.05 && s.vel_world.norm() < 0.05);
        if all {
            return Run { min_dist, reached_s: Some((k + 1) as f64 * params.h_s), fallbacks, max_slack };
        }
    }
    Run { min_dist, reached_s: None, fallbacks, max_slack }
}

fn circle(n: usize, radius: f64, z: f64) -> (Vec<Vec3>, Vec<Vec3>) {
    let pts: Vec<Vec3> = (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            Vec3::new(radius * a.cos(), radius * a.sin(), z)
        })
        .collect();
    let goals = (0..n).map(|i| pts[(i + n / 2) % n]).collect();
    (pts, goals)
}

#[test]
fn single_drone_reaches_goal_within_limits() {
    let p = DmpcParams::default();
    let run = fly(&p, &[Vec3::new(-1.5, 0.0, 1.0)], &[Vec3::new(1.5, 0.5, 1.2)], 15.0);
    assert!(run.reached_s.is_some_and(|t| t < 4.0), "reached at {:?}", run.reached_s);
    assert_eq!(run.fallbacks, 0);
}

#[test]
fn head_on_pair_passes_without_coming_closer_than_r_min() {
    let p = DmpcParams::default();
    let (s, g) = circle(2, 1.5, 1.0);
    let run = fly(&p, &s, &g, 20.0);
    eprintln!("pair: min {:.3} reached {:?} slack {:.3}", run.min_dist, run.reached_s, run.max_slack);
    assert!(run.reached_s.is_some());
    assert!(run.min_dist >= p.r_plan_m() - 0.01, "min distance {}", run.min_dist);
}

#[test]
fn ten_drone_antipodal_swap_is_collision_free() {
    let p = DmpcParams::default();
    let (s, g) = circle(10, 1.5, 1.0);
    let run = fly(&p, &s, &g, 30.0);
    eprintln!(
        "ten: min {:.3} reached {:?} slack {:.3} fallbacks {}",
        run.min_dist, run.reached_s, run.max_slack, run.fallbacks
    );
    assert!(run.reached_s.is_some());
    assert!(run.min_dist >= p.r_min_m, "min distance {}", run.min_dist);
}
