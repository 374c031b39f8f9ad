//! Formation configs flown through the station (`skein sim CONFIG --transport ...`): SITL
//! Crazyflies on the floor, the lifecycle, the supervisor, mocap estimates for every agent's
//! state, the formation's messages over its eq. 4.6 channel; e, e_ij and P_ij read back from
//! the log.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use skein_e2e::root;
use skein_log::{LogReader, foxglove, topics};
use skein_station::{FormationConfig, SimOptions, SimOutcome, SimTransport, formation_station, report::LoggedFlight};
use skein_supervisor::{DroneState, Reason};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skein-e2e-formation-station-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// The shipped lab formation with `extra` TOML appended (more `[station.*]` tables).
fn lab(extra: &str) -> FormationConfig {
    let dir = root().join("configs/formation");
    let text = std::fs::read_to_string(dir.join("lab-circle.toml")).unwrap() + extra;
    FormationConfig::parse(&text, "lab-circle.toml", &dir, "lab-circle").unwrap()
}

fn fly(cfg: &FormationConfig, seed: u64, transport: SimTransport, log: Option<PathBuf>) -> SimOutcome {
    let flight = formation_station::flight_config(cfg, "lab-circle.toml").unwrap();
    skein_station::run_sim_with(&flight, seed, &SimOptions { transport, log, ..SimOptions::default() }).unwrap()
}

fn e(out: &SimOutcome) -> f64 {
    let r = out.report.formation.as_ref().unwrap();
    let n = r.records.steps.len() as f64;
    r.records.steps.iter().map(|s| s.error).sum::<f64>() / n
}

/// Every drone landed and stopped its motors, nothing fell.
fn all_landed(out: &SimOutcome) {
    for (i, (state, reason)) in out.report.final_states.iter().enumerate() {
        assert_eq!((*state, *reason), (DroneState::Stopped, Reason::MotorsStopped), "drone {i}");
    }
    assert!(out.crashes.is_empty(), "{:?}", out.crashes);
    assert!(out.final_motors_on.iter().all(|on| !on));
}

#[test]
fn a_formation_takes_off_flies_its_reference_through_the_station_and_lands() {
    let cfg = lab("");
    let log = scratch("lab.mcap");
    let out = fly(&cfg, 1, SimTransport::InProcess, Some(log.clone()));
    all_landed(&out);
    let r = out.report.formation.as_ref().unwrap();
    assert_eq!(r.records.steps.len(), r.planned_steps, "every step flown");
    assert_eq!(r.planned_steps, 337);
    // One round per step of 0.05 s, on the station's clock, from the end of the take-off.
    let t: Vec<u64> = r.records.steps.iter().map(|s| s.t_ns).collect();
    assert!(t.windows(2).all(|w| w[1] - w[0] == 50_000_000), "rounds of dt");
    assert!(t[0] >= out.report.mission_start_ns.unwrap());
    // Mocap states beat the pure loop's EKF on Table 4.1's sensors (0.033 on this seed).
    let e = e(&out);
    assert!(e < 0.025, "e = {e}");
    // The messages went over the config's lossy channel: 5 % of them lost.
    assert!(r.messages.sent > 1000 && r.messages.dropped > 20 && r.messages.dropped < 120, "{:?}", r.messages);
    // The log holds the formation, and `report` recomputes its summary exactly.
    let logged = LoggedFlight::open(&log).unwrap();
    let f = logged.formation().unwrap().expect("a formation flight");
    let s = f.summary();
    assert_eq!(s.overall_error, Some(e));
    assert_eq!(s.steps, 337);
    assert_eq!(s.feedback, "mocap");
    assert_eq!(s.pairs.len(), 4, "{:?}", s.pairs);
    assert!(s.pairs.iter().all(|p| p.max_e_m < 0.1 && p.p_degraded == 0.0), "{:?}", s.pairs);
    assert!(f.end.is_some(), "/formation/summary");
    // Landed below their last slots.
    let goals = formation_station::flight_config(&cfg, "x").unwrap().drones;
    for (p, d) in out.final_pos_world.iter().zip(&goals) {
        assert!((p.xy() - d.goal_world.xy()).norm() < 0.15 && p.z < 0.05, "{} at {p:?}", d.name);
    }
}

#[test]
fn the_same_seed_repeats_a_formation_flight_and_table41_noise_degrades_it() {
    let a = fly(&lab(""), 2, SimTransport::InProcess, None);
    let b = fly(&lab(""), 2, SimTransport::InProcess, None);
    assert_eq!(e(&a), e(&b), "deterministic on simulated time");
    let mut table41 = lab("");
    table41.station.as_mut().unwrap().insert("sensing".into(), "table41".into());
    let noisy = fly(&table41, 2, SimTransport::InProcess, None);
    all_landed(&noisy);
    assert!(e(&noisy) > 1.3 * e(&a), "Table 4.1's relative noise: {} vs {}", e(&noisy), e(&a));
}

#[test]
fn a_drone_that_leaves_the_formation_lands_every_drone() {
    // f1's body vanishes from the mocap 6 s into the flight (mid-circle) for good: held, then
    // landed blind; the formation has a hole, so the others land too.
    let fault =
        "\n[station.sitl]\nmocap_faults = [{ kind = \"dropout\", body = \"f1\", at_s = 9.0, duration_s = 60.0 }]\n";
    let log = scratch("hole.mcap");
    let out = fly(&lab(fault), 1, SimTransport::InProcess, Some(log.clone()));
    let r = out.report.formation.as_ref().unwrap();
    assert!(r.records.steps.len() < r.planned_steps, "ended early: {} steps", r.records.steps.len());
    let landed_for = |i: usize, reason: Reason| {
        out.report.transitions.iter().any(|(d, t)| *d == i && t.to == DroneState::Landing && t.reason == reason)
    };
    assert!(landed_for(0, Reason::Aborted) && landed_for(2, Reason::Aborted), "{:?}", out.report.transitions);
    assert!(out.report.transitions.iter().any(|(d, t)| *d == 1 && t.to == DroneState::EmergencyLanding));
    for (i, (state, _)) in out.report.final_states.iter().enumerate() {
        assert_eq!(*state, DroneState::Stopped, "drone {i}");
    }
    let events: Vec<foxglove::Log> = LogReader::open(&log).unwrap().decode_all(topics::EVENTS).unwrap();
    assert!(events.iter().any(|e| e.message.contains("f1 left the formation")), "{events:?}");
}
