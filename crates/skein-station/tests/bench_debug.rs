use skein_station::{FlightConfig, bench::{TransitionSpec, random_drones}, run_sim};

#[test]
#[ignore]
fn one_trial() {
    let n: usize = std::env::var("N").unwrap_or("12".into()).parse().unwrap();
    let trial: u64 = std::env::var("TRIAL").unwrap_or("0".into()).parse().unwrap();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/bench/transitions.toml");
    let mut cfg = FlightConfig::load_template(&path).unwrap();
    let spec = TransitionSpec::default();
    let half = spec.side_m / 2.0;
    cfg.mpc.workspace_min = skein_types::Vec3::new(-half, -half, spec.floor_m);
    cfg.mpc.workspace_max = skein_types::Vec3::new(half, half, spec.floor_m + spec.side_m);
    cfg.mission.goal_tol_m = 0.01;
    cfg.mission.max_time_s = 20.0;
    let seed = 1 ^ ((n as u64) << 32) ^ trial;
    let flight = cfg.with_drones(random_drones(&cfg, &spec, n, seed).unwrap()).unwrap();
    let out = run_sim(&flight, seed, None).unwrap();
    for (i, (p, d)) in out.final_pos_world.iter().zip(&flight.drones).enumerate() {
        let e = (p - d.goal_world).norm();
        if e > 0.01 {
            eprintln!("drone {i} at {:.2?} goal {:.2?} err {e:.3}", p.as_slice(), d.goal_world.as_slice());
            for (j, (q, dj)) in out.final_pos_world.iter().zip(&flight.drones).enumerate() {
                let ds = skein_types::ellipsoidal_distance(&(p - q), 2.0);
                if j != i && ds < 0.8 { eprintln!("   near {j} at {:.2?} scaled {ds:.3} (its goal err {:.3}); goal-to-goal {:.3}", q.as_slice(), (q - dj.goal_world).norm(), skein_types::ellipsoidal_distance(&(d.goal_world - dj.goal_world), 2.0)); }
            }
        }
    }
    eprintln!("{:?}\n{:?} slack {} ws {} coll {} minscaled {}", out.summary, out.report.outcomes, out.report.max_slack_m, out.metrics.workspace_violations(), out.metrics.collisions(), out.metrics.min_scaled_distance_m());
}
