//! The robust controller flying itself with perfect tracking over a delayed, lossy channel:
//! the poster's ten-drone swap, every combination of the delays and losses.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::VecDeque;

use skein_mpc::{Controller, DmpcParams, Neighbour, Plan, RobustParams, StepInput};
use skein_types::{DroneId, State, Vec3, ellipsoidal_distance, s_to_ns};

struct Run {
    min_dist: f64,
    reached_s: Option<f64>,
}

/// A uniform number in [0, 1) from the message's identity.
fn unit(seed: u64, round: u64, from: usize, to: usize) -> f64 {
    let mut z = seed ^ round.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ ((from * 131 + to) as u64).wrapping_mul(0xC2B2_AE3D);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

fn circle(n: usize, radius: f64) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            Vec3::new(radius * a.cos(), radius * a.sin(), 1.0)
        })
        .collect()
}

/// Fly the swap; messages of round k arrive in round k + 1 + delay unless lost.
fn fly(robust: Option<RobustParams>, delay: u64, loss: f64, seed: u64) -> Run {
    fly_with(DmpcParams::default(), robust, delay, loss, seed)
}

fn fly_with(p: DmpcParams, robust: Option<RobustParams>, delay: u64, loss: f64, seed: u64) -> Run {
    let n = 10;
    let starts = circle(n, 1.5);
    let goals: Vec<Vec3> = (0..n).map(|i| starts[(i + n / 2) % n]).collect();
    let mut ctrls: Vec<Controller> =
        (0..n).map(|i| Controller::new(DroneId(i as u32), p.clone(), goals[i], robust).unwrap()).collect();
    let h_ns = s_to_ns(p.h_s);
    let mut flown: Vec<Plan> =
        starts.iter().map(|s| Plan::brake(0, *s, Vec3::zeros(), p.acc_max_mps2)).collect::<Vec<_>>();
    for (c, plan) in ctrls.iter_mut().zip(&flown) {
        c.seed(plan.clone());
    }
    let mut inbox: Vec<Vec<Option<(u64, Plan)>>> = vec![flown.iter().map(|f| Some((0, f.clone()))).collect(); n];
    let mut queue: VecDeque<(u64, u64, usize, usize, Plan)> = VecDeque::new();
    let mut min_dist = f64::INFINITY;
    for k in 0..150u64 {
        let t = k * h_ns;
        while queue.front().is_some_and(|m| m.0 <= k) {
            let (_, sent, from, to, plan) = queue.pop_front().unwrap();
            if inbox[to][from].as_ref().is_none_or(|(r, _)| *r <= sent) {
                inbox[to][from] = Some((sent, plan));
            }
        }
        let mut shared = Vec::new();
        for i in 0..n {
            let nbs: Vec<Neighbour> = inbox[i]
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .filter_map(|(j, m)| m.as_ref().map(|(_, plan)| Neighbour { id: DroneId(j as u32), plan }))
                .collect();
            let s = flown[i].sample(t);
            let measured = State { pos_world: s.pos_world, vel_world: s.vel_world };
            let out = ctrls[i].step(k, &StepInput { t_ns: t, measured, neighbours: &nbs }).unwrap();
            flown[i] = out.plan.clone();
            shared.push(out.plan);
        }
        for (from, plan) in shared.into_iter().enumerate() {
            for to in (0..n).filter(|&to| to != from) {
                if unit(seed, k, from, to) >= loss {
                    queue.push_back((k + 1 + delay, k, from, to, plan.clone()));
                }
            }
        }
        for sub in 0..20 {
            let ts = t + h_ns * sub / 20;
            let pos: Vec<Vec3> = flown.iter().map(|f| f.position(ts)).collect();
            for i in 0..n {
                for j in i + 1..n {
                    min_dist = min_dist.min(ellipsoidal_distance(&(pos[i] - pos[j]), p.z_scale));
                }
            }
        }
        let at = |i: usize| flown[i].sample(t + h_ns);
        if (0..n).all(|i| (at(i).pos_world - goals[i]).norm() < 0.05 && at(i).vel_world.norm() < 0.05) {
            stats(&ctrls);
            return Run { min_dist, reached_s: Some((k + 1) as f64 * p.h_s) };
        }
    }
    stats(&ctrls);
    for i in 0..n {
        if let Controller::Robust(r) = &ctrls[i] {
            println!("  {:?}", r.stats());
        }
        let s = flown[i].sample(150 * h_ns);
        println!(
            "  drone {i}: at {:.2?} goal dist {:.2} speed {:.2}",
            s.pos_world.as_slice(),
            (s.pos_world - goals[i]).norm(),
            s.vel_world.norm()
        );
    }
    Run { min_dist, reached_s: None }
}

fn stats(ctrls: &[Controller]) {
    let mut tot = [0u64; 6];
    for c in ctrls {
        if let Controller::Robust(r) = c {
            let s = r.stats();
            for (t, v) in tot.iter_mut().zip([s.proposed, s.committed, s.conflicts, s.unheard, s.unsolved, s.precheck])
            {
                *t += v;
            }
        }
    }
    println!(
        "proposed {} committed {} conflicts {} unheard {} unsolved {} precheck {}",
        tot[0], tot[1], tot[2], tot[3], tot[4], tot[5]
    );
}

fn params_for(delay: u64, loss: f64) -> RobustParams {
    let wait = if loss > 0.2 {
        3
    } else if loss > 0.0 {
        2
    } else {
        0
    };
    RobustParams { delay_bound_rounds: delay as u32, loss_wait_rounds: wait, horizon_steps: 8, n_ctrl: 6 }
}

#[test]
fn the_robust_swap_keeps_its_distance_and_arrives_under_every_delay_and_loss() {
    let mut lines = Vec::new();
    for delay in [0, 1, 2, 3] {
        for loss in [0.0, 0.1, 0.3] {
            for seed in 1..=2 {
                let run = fly(Some(params_for(delay, loss)), delay, loss, seed);
                lines.push(format!(
                    "delay {delay} loss {loss} seed {seed}: min {:.3} m, reached {:?}",
                    run.min_dist, run.reached_s
                ));
                // Committed plans keep r_min + margin / 2 (0.225 m) at every instant.
                assert!(run.min_dist >= 0.225 - 1e-6, "{}", lines.last().unwrap());
                assert!(run.reached_s.is_some(), "{}", lines.last().unwrap());
            }
        }
    }
    println!("{}", lines.join("\n"));
}

#[test]
fn the_synchronous_controller_is_not_safe_under_one_round_of_delay() {
    let run = fly(None, 1, 0.0, 1);
    assert!(run.min_dist < 0.2, "min {}", run.min_dist);
}
