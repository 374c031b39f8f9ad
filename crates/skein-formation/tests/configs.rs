//! The formation configs shipped in `configs/formation/` parse, validate and describe what
//! their comments say.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use skein_formation::{ControllerKind, FormationFlightSpec, Scenario, ScenarioSpec};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/formation")
}

fn read<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let text = std::fs::read_to_string(dir().join(name)).expect("config readable");
    toml::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn scenario_files_are_the_documented_references() {
    for (file, spec) in
        [("scenario-1.toml", ScenarioSpec::scenario_1()), ("scenario-2.toml", ScenarioSpec::scenario_2())]
    {
        let from_file = Scenario::from_spec(&read::<ScenarioSpec>(file)).expect("valid");
        let built = Scenario::from_spec(&spec).expect("valid");
        assert_eq!(from_file.formation, built.formation, "{file}");
        assert_eq!(from_file.steps(), built.steps(), "{file}");
        for k in (0..built.steps()).step_by(7) {
            let (a, b) = (from_file.reference_at_step(k), built.reference_at_step(k));
            assert!((a.pos_world - b.pos_world).norm() < 1e-6, "{file} step {k}");
            assert!((a.vel_world - b.vel_world).norm() < 1e-6, "{file} step {k}");
        }
    }
}

#[test]
fn every_controller_has_a_flight_config() {
    let scenario: ScenarioSpec = read("scenario-1.toml");
    for c in ControllerKind::ALL {
        let file = format!("{}.toml", c.name().replace('_', "-"));
        let spec: FormationFlightSpec = read(&file);
        assert_eq!(spec.controller, c, "{file}");
        assert_eq!(spec.scenario_file.as_deref(), Some("scenario-1.toml"), "{file}");
        let cfg = spec.closed_loop(scenario.clone()).expect("valid");
        assert_eq!(cfg.params.horizon, 15);
    }
}

#[test]
fn wedge_config_has_four_followers_on_its_own_graph() {
    let spec: FormationFlightSpec = read("wedge-4.toml");
    let cfg = spec.closed_loop(read("scenario-1.toml")).expect("valid");
    let s = Scenario::from_spec(&cfg.scenario).expect("valid");
    assert_eq!(s.formation.followers(), 4);
    assert_eq!(s.formation.neighbours(3), &[1, 4]);
}

#[test]
fn bad_flight_configs_are_refused() {
    let scenario: ScenarioSpec = read("scenario-1.toml");
    let mut spec: FormationFlightSpec = read("velocity-sharing.toml");
    spec.scenario = Some(scenario.clone());
    assert!(spec.closed_loop(scenario.clone()).is_err(), "both scenario sources");
    spec.scenario = None;
    spec.mode = "swarm".into();
    assert!(spec.closed_loop(scenario.clone()).is_err(), "wrong mode");
    let unknown = "mode = \"formation\"\ncontroller = \"velocity_sharing\"\nscenario_file = \"x\"\nrho = 1\n";
    assert!(toml::from_str::<FormationFlightSpec>(unknown).is_err(), "unknown key");
    let bad_ctrl = "mode = \"formation\"\ncontroller = \"lqr\"\nscenario_file = \"x\"\n";
    assert!(toml::from_str::<FormationFlightSpec>(bad_ctrl).is_err(), "unknown controller");
}
