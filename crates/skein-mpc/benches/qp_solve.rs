//! One controller step (conflict check + QP build + solve) at the poster's size: 10 drones on
//! a circle swapping antipodally, measured at a round with active conflicts, with each QP
//! solver side by side (skein-qp's active set, clarabel).
//! Run: `cargo bench -p skein-mpc --bench qp_solve`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use skein_mpc::{DmpcController, DmpcParams, Neighbour, Plan, SolverKind, StepInput};
use skein_types::{DroneId, State, Vec3, s_to_ns};

/// Fly the ideal swarm to `rounds` and return the controllers and shared plans.
fn swarm_at(rounds: u64, kind: SolverKind) -> (Vec<DmpcController>, Vec<Plan>, Vec<State>) {
    let mut p = DmpcParams::default();
    p.solver.kind = kind;
    let n = 10;
    let pts: Vec<Vec3> = (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            Vec3::new(1.5 * a.cos(), 1.5 * a.sin(), 1.0)
        })
        .collect();
    let mut ctrls: Vec<_> =
        (0..n).map(|i| DmpcController::new(DroneId(i as u32), p.clone(), pts[(i + n / 2) % n]).unwrap()).collect();
    let mut states: Vec<State> = pts.iter().map(|p| State::at_rest(*p)).collect();
    let mut plans: Vec<Plan> = Vec::new();
    for k in 0..rounds {
        let t = k * s_to_ns(p.h_s);
        let nbs: Vec<Neighbour> =
            plans.iter().enumerate().map(|(i, plan)| Neighbour { id: DroneId(i as u32), plan }).collect();
        let outs: Vec<_> = ctrls
            .iter_mut()
            .zip(&states)
            .map(|(c, s)| c.step(&StepInput { t_ns: t, measured: *s, neighbours: &nbs }).unwrap())
            .collect();
        plans = outs.into_iter().map(|o| o.plan).collect();
        states = plans
            .iter()
            .map(|pl| {
                let s = pl.sample(t + s_to_ns(p.h_s));
                State { pos_world: s.pos_world, vel_world: s.vel_world }
            })
            .collect();
    }
    (ctrls, plans, states)
}

fn bench(c: &mut Criterion) {
    let rounds = 8;
    let t = rounds * s_to_ns(0.2);
    let mut g = c.benchmark_group("dmpc_step");
    for (name, kind) in [("active_set", SolverKind::ActiveSet), ("clarabel", SolverKind::Clarabel)] {
        let (ctrls, plans, states) = swarm_at(rounds, kind);
        let nbs: Vec<Neighbour> =
            plans.iter().enumerate().map(|(i, plan)| Neighbour { id: DroneId(i as u32), plan }).collect();
        // Each step starts from the same controller state: the copy is made outside the timing.
        let fresh = || ctrls[0].clone();
        g.bench_function(format!("{name}/poster_10_drones_with_conflicts"), |b| {
            b.iter_batched_ref(
                fresh,
                |ctrl| ctrl.step(&StepInput { t_ns: t, measured: states[0], neighbours: &nbs }).unwrap(),
                BatchSize::SmallInput,
            )
        });
        g.bench_function(format!("{name}/poster_no_neighbours"), |b| {
            b.iter_batched_ref(
                fresh,
                |ctrl| ctrl.step(&StepInput { t_ns: t, measured: states[0], neighbours: &[] }).unwrap(),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
