//! End-to-end: a small swarm flown through the station's runtime and the SITL plant.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_station::{FlightConfig, run_sim};

const PAIR: &str = r#"
    [fly]
    start = "air"
    [workspace]
    min = [-2.0, -2.0, 0.2]
    max = [2.0, 2.0, 2.0]
    [[drones]]
    name = "a"
    uri = "sitl://a"
    start = [-1.0, 0.0, 1.0]
    goal = [1.0, 0.0, 1.0]
    [[drones]]
    name = "b"
    uri = "sitl://b"
    start = [1.0, 0.0, 1.0]
    goal = [-1.0, 0.0, 1.0]
"#;

#[test]
fn head_on_pair_swaps_in_sitl() {
    let cfg = FlightConfig::parse(PAIR, "pair.toml", "pair").unwrap();
    let out = run_sim(&cfg, 1, None).unwrap();
    eprintln!("{:?}\n{:?}", out.summary, out.report.outcomes);
    assert_eq!(out.summary.reached, 2);
    assert_eq!(out.summary.collisions, 0);
    assert!(out.summary.min_distance_m >= cfg.mpc.r_min_m);
    assert!(out.report.completed);
}

#[test]
fn poster_config_flies() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sim/poster-10.toml");
    let cfg = FlightConfig::load(&path).unwrap();
    let out = run_sim(&cfg, 1, None).unwrap();
    eprintln!("{:?}\n{:?} slack {}", out.summary, out.report.outcomes, out.report.max_slack_m);
}
