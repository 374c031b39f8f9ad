//! Small swarms flown end to end: station runtime, prediction bus, SITL plant, metrics.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_e2e::circle_config;
use skein_station::run_sim;

#[test]
fn four_drones_cross_with_delay_and_packet_loss() {
    let cfg = circle_config(4, 1.2, "[bus]\ndelay_rounds = 2\ndrop_prob = 0.2\n");
    let out = run_sim(&cfg, 3, Some(2)).unwrap();
    let s = &out.summary;
    assert_eq!(s.reached, 4, "{s:?}");
    assert_eq!(s.collisions, 0, "{s:?}");
    assert!(s.min_distance_m >= cfg.mpc.r_min_m, "{s:?}");
    let bus = out.report.bus;
    let loss = bus.dropped as f64 / bus.sent as f64;
    assert!((0.1..0.3).contains(&loss), "loss rate {loss} ({bus:?})");
}

#[test]
fn the_plant_is_checked_between_control_instants() {
    let cfg = circle_config(2, 1.0, "");
    let out = run_sim(&cfg, 1, Some(1)).unwrap();
    // 500 Hz physics over h = 0.2 s: 100 ground-truth samples per control step.
    let per_step = out.metrics.samples() as f64 / out.report.rounds as f64;
    assert!(per_step >= 10.0, "{per_step} samples per control step");
    assert!(out.report.completed);
}

#[test]
fn same_seed_same_flight_other_seed_other_noise() {
    let cfg = circle_config(3, 1.0, "");
    let a = run_sim(&cfg, 5, Some(2)).unwrap();
    let b = run_sim(&cfg, 5, Some(1)).unwrap();
    let c = run_sim(&cfg, 6, Some(2)).unwrap();
    // Thread count must not matter: rounds are barriers and the bus is order-free.
    assert_eq!(a.final_pos_world, b.final_pos_world);
    assert_eq!(a.summary.min_distance_m, b.summary.min_distance_m);
    assert_eq!(a.summary.transition_time_s, b.summary.transition_time_s);
    assert_ne!(a.final_pos_world, c.final_pos_world);
}

#[test]
fn a_full_disk_stops_the_log_not_the_flight() {
    // /dev/full accepts the file but fails every write with ENOSPC.
    let cfg = circle_config(2, 1.0, "");
    let opts = skein_station::SimOptions { log: Some("/dev/full".into()), ..Default::default() };
    let out = skein_station::run_sim_with(&cfg, 1, &opts).unwrap();
    assert_eq!(out.summary.reached, 2, "the flight must go on");
    let (_, written) = out.log.unwrap();
    assert!(written.is_err(), "the write error must be reported");
}

#[test]
fn the_poster_flight_is_the_same_with_either_qp_solver() {
    // The poster's ten drones swapping across a circle, with skein-qp's active set (the
    // default) and with clarabel: the same problem to 1e-7, so the same flight.
    let text = std::fs::read_to_string(skein_e2e::root().join("configs/sim/poster-10.toml")).unwrap();
    let active = skein_station::FlightConfig::parse(&text, "poster-10.toml", "poster-10").unwrap();
    assert_eq!(active.mpc.solver.kind, skein_mpc::SolverKind::ActiveSet);
    let mut clarabel = active.clone();
    clarabel.mpc.solver.kind = skein_mpc::SolverKind::Clarabel;
    let (a, c) = (run_sim(&active, 1, Some(2)).unwrap().summary, run_sim(&clarabel, 1, Some(2)).unwrap().summary);
    assert_eq!((a.reached, c.reached), (10, 10));
    assert_eq!((a.collisions, c.collisions), (0, 0));
    let (ta, tc) = (a.transition_time_s.unwrap(), c.transition_time_s.unwrap());
    assert!((ta - tc).abs() <= 0.011, "transition {ta} s vs {tc} s");
    assert!((a.min_distance_m - c.min_distance_m).abs() < 2e-3, "{} vs {}", a.min_distance_m, c.min_distance_m);
}

/// The poster's swap over a bus with `bus` (a `[bus]` table's body), `extra` appended.
fn poster_over(bus: &str, extra: &str) -> skein_station::FlightConfig {
    let text = std::fs::read_to_string(skein_e2e::root().join("configs/sim/poster-10.toml")).unwrap();
    let text = text
        .replace("delay_rounds = 0          # plans shared in round k are used in round k + 1\ndrop_prob = 0.0", bus);
    assert!(text.contains(bus), "the poster config's [bus] table moved");
    skein_station::FlightConfig::parse(&format!("{text}\n{extra}"), "poster-10.toml", "poster-10").unwrap()
}

#[test]
fn the_poster_swap_stays_clear_under_jittered_delay_and_loss_and_replays_bit_for_bit() {
    // Two rounds of delay, Gaussian jitter of one round (messages overtake each other), 30 %
    // loss: the robust controller (the default for such a bus) keeps every pair clear.
    let bus = "delay_rounds = 2\ndelay_std_rounds = 1.0\ndrop_prob = 0.3";
    let cfg = poster_over(bus, "");
    assert!(cfg.bus.robust_params(&cfg.mpc.robust).is_some());
    let path = std::env::temp_dir().join(format!("skein-robust-{}.mcap", std::process::id()));
    let options = skein_station::SimOptions { log: Some(path.clone()), threads: Some(2), ..Default::default() };
    let out = skein_station::run_sim_with(&cfg, 2, &options).unwrap();
    let s = &out.summary;
    assert_eq!((s.reached, s.collisions), (10, 0), "{s:?}");
    assert!(out.metrics.min_scaled_distance_m() >= cfg.mpc.r_min_m, "{s:?}");
    let counts = out.report.bus;
    assert!((0.25..0.35).contains(&(counts.dropped as f64 / counts.sent as f64)), "{counts:?}");
    // The log carries every proposal and the round it was sent in: a replay remakes every plan.
    let flight = skein_station::report::LoggedFlight::open(&path).unwrap();
    let (checked, divergence) = skein_station::replay::check(&flight, &cfg).unwrap();
    assert_eq!(divergence, None);
    assert!(checked > 100, "{checked} plans checked");
    let _ = std::fs::remove_file(&path);
    // The synchronous controller over the same bus lets drones meet: the test can fail.
    let sync = poster_over(bus, "[mpc.robust]\nsharing = \"synchronous\"\n");
    let out = run_sim(&sync, 2, Some(2)).unwrap();
    assert!(out.summary.collisions > 0, "{:?}", out.summary);
}
