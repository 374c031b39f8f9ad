//! Every transition of the supervisor, with time as an argument.

use skein_types::Vec3;

use crate::{BatteryLevel, DroneState as S, Maneuver, Observation, Reason, Request, SafetyConfig, Supervisor};

const MS: u64 = 1_000_000;
const FENCE: (Vec3, Vec3) = (Vec3::new(-2.0, -2.0, 0.2), Vec3::new(2.0, 2.0, 2.0));

fn at(x: f64, y: f64, z: f64) -> Observation {
    Observation::healthy(Vec3::new(x, y, z))
}

fn sup(initial: S) -> Supervisor {
    Supervisor::new(SafetyConfig::default(), FENCE, 0.02, initial, 0)
}

/// A supervisor flying at (0, 0, 1) since t = 0, having seen mocap at t = 0.
fn flying() -> Supervisor {
    let mut s = sup(S::Flying);
    assert_eq!(s.update(0, &at(0.0, 0.0, 1.0)), None);
    s
}

fn step(s: &mut Supervisor, t_ms: u64, obs: &Observation) -> Option<(S, Reason)> {
    s.update(t_ms * MS, obs).map(|tr| {
        assert_eq!(tr.to, s.state());
        assert_eq!(tr.t_ns, t_ms * MS);
        (tr.to, tr.reason)
    })
}

fn stale(obs: Observation, age_s: f64) -> Observation {
    Observation { mocap_age_s: Some(age_s), ..obs }
}

#[test]
fn the_whole_lifecycle() {
    let mut s = sup(S::Preflight);
    let ground = at(1.0, 0.0, 0.02);
    assert_eq!(step(&mut s, 0, &ground), None);
    assert_eq!(s.request(10 * MS, Request::Takeoff, Reason::Takeoff), None, "not armed yet");
    assert_eq!(s.request(10 * MS, Request::Arm, Reason::Armed).map(|t| t.to), Some(S::Armed));
    assert_eq!(
        s.request(20 * MS, Request::Takeoff, Reason::Takeoff).map(|t| (t.from, t.to)),
        Some((S::Armed, S::TakingOff))
    );
    let climb = Maneuver { end_ns: 2000 * MS, target_world: Vec3::new(1.0, 0.0, 1.0) };
    let rising = Observation { maneuver: Some(climb), ..at(1.0, 0.0, 0.5) };
    assert_eq!(step(&mut s, 1000, &rising), None);
    let up = Observation { maneuver: Some(climb), ..at(1.0, 0.0, 0.95) };
    assert_eq!(step(&mut s, 1990, &up), None, "not before its time");
    assert_eq!(step(&mut s, 2000, &up), Some((S::Flying, Reason::TakeoffComplete)));
    assert_eq!(s.request(5000 * MS, Request::Land, Reason::MissionComplete).map(|t| t.to), Some(S::Landing));
    let descent = Maneuver { end_ns: 8000 * MS, target_world: Vec3::new(-1.0, 0.0, 0.02) };
    let falling = Observation { maneuver: Some(descent), vel_world: Vec3::new(0.0, 0.0, -0.3), ..at(-1.0, 0.0, 0.05) };
    assert_eq!(step(&mut s, 7900, &falling), None, "still moving");
    let down = Observation { maneuver: Some(descent), ..at(-1.0, 0.0, 0.03) };
    assert_eq!(step(&mut s, 8000, &down), Some((S::Landed, Reason::Touchdown)));
    assert_eq!(step(&mut s, 8020, &down), None);
    let stopped = Observation { motors_stopped: true, ..down };
    assert_eq!(step(&mut s, 8040, &stopped), Some((S::Stopped, Reason::MotorsStopped)));
    assert_eq!(step(&mut s, 9000, &stopped), None);
    assert!(s.state().is_final());
    assert_eq!(s.request(9000 * MS, Request::EmergencyStop, Reason::Operator), None);
}

#[test]
fn mocap_loss_holds_then_resumes() {
    let mut s = flying();
    let obs = at(0.0, 0.0, 1.0);
    assert_eq!(step(&mut s, 90, &stale(obs, 0.09)), None);
    let tr = s.update(110 * MS, &stale(obs, 0.11)).unwrap();
    assert_eq!((tr.to, tr.reason, tr.trigger_ns), (S::Holding, Reason::MocapStale, 100 * MS), "0.1 s after t = 0");
    assert_eq!(step(&mut s, 300, &stale(obs, 0.3)), None, "holding");
    assert_eq!(step(&mut s, 320, &stale(obs, 0.005)), Some((S::Flying, Reason::MocapRecovered)));
}

#[test]
fn long_mocap_loss_lands_blind_and_stops_after_the_limit() {
    let mut s = flying();
    let obs = at(0.0, 0.0, 1.0);
    step(&mut s, 110, &stale(obs, 0.11));
    assert_eq!(step(&mut s, 490, &stale(obs, 0.49)), None);
    assert_eq!(step(&mut s, 510, &stale(obs, 0.51)), Some((S::EmergencyLanding, Reason::MocapStale)));
    let descent = Maneuver { end_ns: 5000 * MS, target_world: Vec3::new(0.0, 0.0, 0.02) };
    let blind = Observation { maneuver: Some(descent), ..stale(at(0.0, 0.0, 0.02), 4.0) };
    assert_eq!(step(&mut s, 6900, &blind), None, "no touchdown without mocap: wait for the limit");
    assert_eq!(step(&mut s, 7100, &blind), Some((S::Landed, Reason::LandingTimeLimit)));
    assert_eq!(step(&mut s, 10_000, &blind), None);
    assert_eq!(step(&mut s, 10_200, &blind), Some((S::Stopped, Reason::StopTimeout)));
}

#[test]
fn an_inconsistent_estimate_counts_as_mocap_loss() {
    let mut s = flying();
    let wild = Observation { vel_world: Vec3::new(40.0, 0.0, 0.0), ..at(0.0, 0.0, 1.0) };
    assert_eq!(step(&mut s, 50, &wild), None, "the hold rung waits its time");
    assert_eq!(step(&mut s, 120, &wild), Some((S::Holding, Reason::EstimateInconsistent)));
    let rejected = Observation { estimate_ok: false, ..at(0.0, 0.0, 1.0) };
    assert_eq!(step(&mut s, 600, &rejected), Some((S::EmergencyLanding, Reason::EstimateInconsistent)));
}

#[test]
fn a_mocap_loss_during_landing_turns_it_blind() {
    let mut s = flying();
    s.request(0, Request::Land, Reason::MissionComplete);
    let obs = at(0.0, 0.0, 0.6);
    assert_eq!(step(&mut s, 400, &stale(obs, 0.4)), None);
    assert_eq!(step(&mut s, 600, &stale(obs, 0.6)), Some((S::EmergencyLanding, Reason::MocapStale)));
}

#[test]
fn a_silent_link_is_lost_and_a_recovered_one_lands() {
    let mut s = flying();
    let obs = at(0.0, 0.0, 1.0);
    assert_eq!(step(&mut s, 240, &Observation { link_silent_s: 0.24, ..obs }), None);
    let tr = s.update(260 * MS, &Observation { link_silent_s: 0.26, ..obs }).unwrap();
    assert_eq!((tr.to, tr.reason), (S::Lost, Reason::LinkLost));
    assert!((tr.trigger_ns as i64 - 250 * MS as i64).abs() < 1000, "silent 0.25 s at {}", tr.trigger_ns);
    assert_eq!(step(&mut s, 900, &Observation { link_silent_s: 0.9, ..obs }), None);
    assert_eq!(step(&mut s, 920, &obs), Some((S::Landing, Reason::LinkRecovered)));
    // Recovered on the floor (the firmware cut its motors): just stop.
    let mut s = flying();
    step(&mut s, 300, &Observation { link_silent_s: 0.3, ..obs });
    assert_eq!(step(&mut s, 3000, &at(0.0, 0.0, 0.02)), Some((S::Landed, Reason::LinkRecovered)));
    // Recovered without mocap: a blind landing.
    let mut s = flying();
    step(&mut s, 300, &Observation { link_silent_s: 0.3, ..obs });
    assert_eq!(step(&mut s, 3000, &stale(obs, 2.0)), Some((S::EmergencyLanding, Reason::LinkRecovered)));
}

#[test]
fn the_preflight_link_check_is_the_stations() {
    let mut s = sup(S::Preflight);
    assert_eq!(step(&mut s, 5000, &Observation { link_silent_s: 5.0, ..at(0.0, 0.0, 0.02) }), None);
}

#[test]
fn fences_land_then_stop() {
    let mut s = flying();
    assert_eq!(step(&mut s, 20, &at(2.25, 0.0, 1.0)), None, "inside the margin");
    assert_eq!(step(&mut s, 40, &at(2.35, 0.0, 1.0)), Some((S::Landing, Reason::Geofence)));
    assert_eq!(step(&mut s, 60, &at(2.8, 0.0, 1.0)), None, "landing: only the hard fence acts");
    assert_eq!(step(&mut s, 80, &at(3.1, 0.0, 1.0)), Some((S::Stopped, Reason::HardFence)));
    // The floor is inside the fence while taking off.
    let mut s = sup(S::Armed);
    s.update(0, &at(0.0, 0.0, 0.02));
    s.request(0, Request::Takeoff, Reason::Takeoff);
    assert_eq!(step(&mut s, 20, &at(0.0, 0.0, 0.02)), None);
    assert_eq!(step(&mut s, 40, &at(0.0, 0.0, -1.5)), Some((S::Stopped, Reason::HardFence)));
}

#[test]
fn separation_and_solver_failures_hold() {
    let mut s = flying();
    let close = Observation { too_close: true, ..at(0.0, 0.0, 1.0) };
    assert_eq!(step(&mut s, 20, &close), Some((S::Holding, Reason::Separation)));
    assert_eq!(step(&mut s, 5000, &at(0.0, 0.0, 1.0)), None, "only an operator resumes");
    assert_eq!(s.request(5000 * MS, Request::Resume, Reason::Operator).map(|t| t.to), Some(S::Flying));

    let mut s = flying();
    let failing = |n| Observation { solver_failures: n, ..at(0.0, 0.0, 1.0) };
    assert_eq!(step(&mut s, 200, &failing(2)), None);
    assert_eq!(step(&mut s, 400, &failing(3)), Some((S::Holding, Reason::SolverFailing)));
    assert_eq!(step(&mut s, 1300, &failing(3)), None);
    assert_eq!(step(&mut s, 1420, &failing(3)), Some((S::Landing, Reason::SolverFailing)));
}

#[test]
fn a_critical_battery_lands() {
    let mut s = flying();
    let low = Observation { battery: BatteryLevel::Warning, ..at(0.0, 0.0, 1.0) };
    assert_eq!(step(&mut s, 20, &low), None);
    let empty = Observation { battery: BatteryLevel::Critical, ..at(0.0, 0.0, 1.0) };
    assert_eq!(step(&mut s, 40, &empty), Some((S::Landing, Reason::BatteryCritical)));
    assert_eq!(step(&mut s, 60, &empty), None, "already landing");
}

#[test]
fn takeoff_that_never_arrives_lands() {
    let mut s = sup(S::Armed);
    s.update(0, &at(0.0, 0.0, 0.02));
    s.request(0, Request::Takeoff, Reason::Takeoff);
    let climb = Maneuver { end_ns: 2000 * MS, target_world: Vec3::new(0.0, 0.0, 1.0) };
    let low = |t| Observation { maneuver: Some(climb), ..at(0.0, 0.0, t) };
    assert_eq!(step(&mut s, 4900, &low(0.4)), None);
    assert_eq!(step(&mut s, 5100, &low(0.4)), Some((S::Landing, Reason::TakeoffTimeout)));
}

#[test]
fn a_compromised_link_lands_the_drone_and_keeps_it_on_the_ground() {
    let compromised = |o: Observation| Observation { link_compromised: true, ..o };
    for from in [S::TakingOff, S::Flying, S::Holding] {
        let mut s = sup(from);
        assert_eq!(step(&mut s, 20, &compromised(at(0.0, 0.0, 1.0))), Some((S::Landing, Reason::LinkCompromised)));
        assert_eq!(step(&mut s, 40, &compromised(at(0.0, 0.0, 0.9))), None, "it goes on landing");
    }
    let mut s = sup(S::Armed);
    assert_eq!(step(&mut s, 20, &compromised(at(0.0, 0.0, 0.02))), Some((S::Landed, Reason::LinkCompromised)));
    assert_eq!(s.request(40, Request::Takeoff, Reason::Takeoff), None, "no take-off after it");
    // A silent link is lost first: its drone's own failsafe flies it.
    let mut s = sup(S::Flying);
    let silent = Observation { link_silent_s: 1.0, ..compromised(at(0.0, 0.0, 1.0)) };
    assert_eq!(step(&mut s, 20, &silent).map(|t| t.1), Some(Reason::LinkLost));
    assert_eq!(Reason::LinkCompromised.as_str(), "link_compromised");
    assert_eq!(Reason::LinkCompromised.severity(), crate::Severity::Critical);
}

#[test]
fn a_vehicle_that_refuses_to_engage_is_stopped_on_the_ground() {
    let mut s = sup(S::Armed);
    let refused = Observation { link_failed: true, link_ready: false, ..at(0.0, 0.0, 0.02) };
    assert_eq!(step(&mut s, 20, &refused), Some((S::Landed, Reason::LinkFailed)));
    let disarmed = Observation { motors_stopped: true, ..refused };
    assert_eq!(step(&mut s, 40, &disarmed), Some((S::Stopped, Reason::MotorsStopped)));
}

#[test]
fn the_vehicles_own_landed_state_counts() {
    let mut s = flying();
    s.request(0, Request::Land, Reason::Operator);
    // Seen on the floor while the vehicle's land detector has not agreed yet: not down.
    let not_yet = Observation { reports_landed: Some(false), ..at(0.0, 0.0, 0.02) };
    assert_eq!(step(&mut s, 20, &not_yet), None);
    let px4 = Observation { reports_landed: Some(true), ..at(0.0, 0.0, 0.3) };
    assert_eq!(step(&mut s, 40, &px4), Some((S::Landed, Reason::Touchdown)));
}

#[test]
fn requests_apply_only_where_they_make_sense() {
    let mut s = sup(S::Armed);
    assert_eq!(s.request(0, Request::Land, Reason::Shutdown).map(|t| t.to), Some(S::Landed), "on the ground: stop");
    let mut s = flying();
    assert_eq!(s.request(0, Request::Arm, Reason::Armed), None);
    assert_eq!(s.request(0, Request::Resume, Reason::Operator), None);
    assert_eq!(s.request(0, Request::Hold, Reason::Operator).map(|t| t.to), Some(S::Holding));
    assert_eq!(s.request(0, Request::Hold, Reason::Operator), None);
    // No resume without trusted mocap.
    assert_eq!(s.request(500 * MS, Request::Resume, Reason::Operator), None);
    s.update(500 * MS, &at(0.0, 0.0, 1.0));
    assert_eq!(s.request(500 * MS, Request::Resume, Reason::Operator).map(|t| t.to), Some(S::Flying));
    let stop = s.request(600 * MS, Request::EmergencyStop, Reason::Operator).unwrap();
    assert_eq!((stop.from, stop.to, stop.reason), (S::Flying, S::Stopped, Reason::Operator));
}

#[test]
fn durations_of_smooth_transfers() {
    assert!((crate::transfer_duration_s(1.0, 0.5) - 4.375).abs() < 1e-12);
    assert_eq!(crate::transfer_duration_s(1.0, 0.0), 0.0);
    assert_eq!(crate::transfer_duration_s(f64::NAN, 1.0), 0.0);
}

#[test]
fn the_shipped_thresholds_are_valid_and_checked() {
    assert!(SafetyConfig::default().validate().is_ok());
    let bad = SafetyConfig { mocap_land_s: 0.05, ..SafetyConfig::default() };
    assert_eq!(bad.validate().unwrap_err().key, "mocap_land_s");
    let bad = SafetyConfig { link_timeout_s: f64::NAN, ..SafetyConfig::default() };
    assert_eq!(bad.validate().unwrap_err().key, "link_timeout_s");
}
