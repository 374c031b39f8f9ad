//! The flight lifecycle and the safety ladder flown in SITL (`configs/sim/lab-4.toml`: four
//! Crazyflies on the floor swap corners): one scenario per rung, each asserting what the drone
//! and its neighbours did, from the station's transitions and the SITL's ground truth.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::mpsc;

use skein_station::{FlightConfig, FlightError, OperatorCommand, SimOutcome, SitlRig, observer::FlightObserver};
use skein_supervisor::{DroneState as S, Reason as R, Request};
use skein_types::{Setpoint, State};

/// `configs/sim/lab-4.toml` with in-process mocap (NatNet when `natnet`), `sitl` added to its
/// `[sitl]` table.
fn lab(natnet: bool, sitl: &str) -> FlightConfig {
    let text = std::fs::read_to_string(skein_e2e::root().join("configs/sim/lab-4.toml")).unwrap();
    let text = if natnet {
        text
    } else {
        text.replacen("kind = \"natnet\"", "kind = \"sitl\"", 1)
            .replacen("server = \"127.0.0.1:0\"", "", 1)
            .replacen("up = \"y\"", "", 1)
            .replacen("multicast = false", "", 1)
    };
    let text = text.replacen("[sitl]\n", &format!("[sitl]\n{sitl}\n"), 1);
    FlightConfig::parse(&text, "lab.toml", "lab").unwrap()
}

/// Fly `cfg`, handing `commands` the channel's sender half first.
fn fly_with(
    cfg: &FlightConfig,
    obs: &mut dyn FlightObserver,
    rx: Option<mpsc::Receiver<OperatorCommand>>,
) -> Result<SimOutcome, skein_station::SimError> {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).build().unwrap();
    rt.block_on(async {
        let mut rig = SitlRig::new(cfg, 1)?;
        rig.commands = rx;
        rig.fly_observed(cfg, 1, obs).await
    })
}

fn fly(cfg: &FlightConfig) -> SimOutcome {
    fly_with(cfg, &mut skein_station::observer::NoObserver, None).unwrap()
}

/// Drone `i`'s path through the lifecycle: (state entered, why, when in s).
fn path(out: &SimOutcome, i: usize) -> Vec<(S, R, f64)> {
    out.report
        .transitions
        .iter()
        .filter(|(j, _)| *j == i)
        .map(|(_, t)| (t.to, t.reason, t.t_ns as f64 * 1e-9))
        .collect()
}

fn states(out: &SimOutcome, i: usize) -> Vec<(S, R)> {
    path(out, i).into_iter().map(|(s, r, _)| (s, r)).collect()
}

const NORMAL: [(S, R); 6] = [
    (S::Armed, R::Armed),
    (S::TakingOff, R::Takeoff),
    (S::Flying, R::TakeoffComplete),
    (S::Landing, R::MissionComplete),
    (S::Landed, R::Touchdown),
    (S::Stopped, R::MotorsStopped),
];

/// Every drone is down on the floor with its motors off, and none fell.
fn all_down(out: &SimOutcome) {
    for (i, p) in out.final_pos_world.iter().enumerate() {
        assert!(p.z < 0.02, "drone {i} ended at {p:?}");
        assert!(!out.final_motors_on[i], "drone {i}'s motors still run");
    }
}

#[test]
fn the_lab_lifecycle_takes_off_swaps_lands_and_stops_every_motor() {
    // As shipped: the mocap through the NatNet emulator, y-up, over loopback.
    let cfg = lab(true, "");
    let out = fly(&cfg);
    for i in 0..4 {
        assert_eq!(states(&out, i), NORMAL, "drone {i}");
    }
    let s = &out.summary;
    assert_eq!((s.reached, s.collisions), (4, 0), "{s:?}");
    assert!(s.min_distance_m >= cfg.mpc.r_min_m, "{s:?}");
    assert!(out.crashes.is_empty(), "{:?}", out.crashes);
    assert!(out.report.completed && out.report.aborted.is_none());
    all_down(&out);
    // Below their goals, where the mission ended.
    for (d, p) in cfg.drones.iter().zip(&out.final_pos_world) {
        assert!((p.xy() - d.goal_world.xy()).norm() < 0.05, "{} landed at {p:?}", d.name);
    }
}

#[test]
fn a_short_mocap_loss_holds_the_drone_then_it_flies_on() {
    let cfg = lab(false, "mocap_faults = [{ kind = \"dropout\", body = \"cf2\", at_s = 6.5, duration_s = 0.3 }]");
    let out = fly(&cfg);
    let p = states(&out, 1);
    let hold = p.iter().position(|s| *s == (S::Holding, R::MocapStale)).expect("held");
    assert_eq!(p[hold + 1], (S::Flying, R::MocapRecovered), "{p:?}");
    let t_hold = path(&out, 1)[hold].2;
    assert!((6.55..6.65).contains(&t_hold), "held at {t_hold} s: 0.1 s after the last frame");
    for i in [0, 2, 3] {
        assert_eq!(states(&out, i), NORMAL, "drone {i}");
    }
    let s = &out.summary;
    assert_eq!((s.reached, s.collisions), (4, 0), "{s:?}");
    assert!(out.crashes.is_empty());
    all_down(&out);
}

#[test]
fn a_long_mocap_loss_lands_the_drone_blind_and_the_others_fly_round_it() {
    let cfg = lab(false, "mocap_faults = [{ kind = \"dropout\", body = \"cf2\", at_s = 6.5, duration_s = 3.0 }]");
    let out = fly(&cfg);
    let p = path(&out, 1);
    let rungs: Vec<(S, R)> = p.iter().map(|(s, r, _)| (*s, *r)).collect();
    assert_eq!(
        rungs[2..],
        [
            (S::Flying, R::TakeoffComplete),
            (S::Holding, R::MocapStale),
            (S::EmergencyLanding, R::MocapStale),
            (S::Landed, R::Touchdown),
            (S::Stopped, R::MotorsStopped)
        ],
        "{p:?}"
    );
    assert!((6.95..7.05).contains(&p[4].2), "landed blind at {} s: 0.5 s after the last frame", p[4].2);
    for i in [0, 2, 3] {
        assert_eq!(states(&out, i), NORMAL, "drone {i}");
    }
    let s = &out.summary;
    assert_eq!((s.reached, s.collisions), (3, 0), "{s:?}");
    assert!(s.min_distance_m >= cfg.mpc.r_min_m);
    assert!(out.crashes.is_empty(), "{:?}", out.crashes);
    all_down(&out);
}

#[test]
fn a_lost_link_is_marked_within_300_ms_its_firmware_acts_and_the_others_avoid_it() {
    // 1 s: the Crazyflie levels out (watchdog at 0.5 s), the link comes back, it is landed.
    let cfg = lab(false, "link_faults = [{ body = \"cf3\", at_s = 6.5, duration_s = 1.0 }]");
    let out = fly(&cfg);
    let p = path(&out, 2);
    let lost = p.iter().find(|(s, ..)| *s == S::Lost).expect("lost");
    assert!(lost.2 - 6.5 <= 0.3, "marked lost {} s after the link went", lost.2 - 6.5);
    let after: Vec<(S, R)> = p.iter().skip_while(|(s, ..)| *s != S::Lost).map(|(s, r, _)| (*s, *r)).collect();
    assert_eq!(after[1], (S::Landing, R::LinkRecovered), "{p:?}");
    assert_eq!(after.last(), Some(&(S::Stopped, R::MotorsStopped)));
    let s = &out.summary;
    assert_eq!(s.collisions, 0, "{s:?}");
    assert!(out.crashes.is_empty(), "{:?}", out.crashes);
    all_down(&out);

    // 3 s: the watchdog cuts its motors after 2 s; the fall is a crash, reported.
    let cfg = lab(false, "link_faults = [{ body = \"cf3\", at_s = 6.5, duration_s = 3.0 }]");
    let out = fly(&cfg);
    assert_eq!(out.crashes.len(), 1, "{:?}", out.crashes);
    let c = &out.crashes[0];
    assert_eq!((c.drone, c.cause), (2, skein_sitl::CrashCause::Watchdog));
    assert!(
        (8.5..9.2).contains(&(c.t_ns as f64 * 1e-9)),
        "watchdog 2 s after the last setpoint, then a 1 m fall: {c:?}"
    );
    assert_eq!(out.summary.collisions, 0, "{:?}", out.summary);
    for i in [0, 1, 3] {
        assert_eq!(out.report.final_states[i], (S::Stopped, R::MotorsStopped), "drone {i}");
    }
    all_down(&out);
}

#[test]
fn a_push_out_of_the_workspace_lands_the_drone_and_past_the_hard_fence_cuts_it() {
    // cf1 climbs at (1, 1); a 0.9 s push of 0.2 N carries it past x = 2.3 (the workspace's
    // 2.0 plus the 0.3 m margin) to 2.8, not past the hard fence at 3.0: it lands.
    let push = |f: f64, s: f64| {
        format!("push_faults = [{{ body = \"cf1\", force_n = [{f}, 0.0, 0.0], at_s = 4.0, duration_s = {s} }}]")
    };
    let out = fly(&lab(false, &push(0.2, 0.9)));
    let p = states(&out, 0);
    assert!(p.contains(&(S::Landing, R::Geofence)), "{p:?}");
    assert_eq!(p.last(), Some(&(S::Stopped, R::MotorsStopped)), "{p:?}");
    assert_eq!(out.summary.collisions, 0);
    assert!(out.crashes.is_empty(), "{:?}", out.crashes);
    all_down(&out);
    // Twice as hard: past the hard fence its motors are cut, and its fall is on record.
    let out = fly(&lab(false, &push(0.4, 1.0)));
    let p = states(&out, 0);
    assert_eq!(p.last(), Some(&(S::Stopped, R::HardFence)), "{p:?}");
    let crashes: Vec<_> = out.crashes.iter().map(|c| (c.drone, c.cause)).collect();
    assert_eq!(crashes, [(0, skein_sitl::CrashCause::EmergencyStop)]);
    assert_eq!(out.summary.collisions, 0);
}

#[test]
fn a_critical_battery_lands_the_drone() {
    // cf4's battery passes preflight (above 3.6 V) and falls below 3.3 V mid-transition.
    let cfg = lab(false, "battery = { drain_v_per_s = 0.05, start_v_by_body = { cf4 = 3.62 } }");
    let out = fly(&cfg);
    let p = path(&out, 3);
    let land =
        p.iter().find(|(s, r, _)| (*s, *r) == (S::Landing, R::BatteryCritical)).unwrap_or_else(|| panic!("{p:?}"));
    assert!((6.0..9.0).contains(&land.2), "{p:?}");
    assert_eq!(out.report.final_states[3], (S::Stopped, R::MotorsStopped));
    assert_eq!(out.summary.collisions, 0);
    all_down(&out);
}

fn preflight_failures(cfg: &FlightConfig) -> Vec<skein_station::PreflightFailure> {
    match fly_with(cfg, &mut skein_station::observer::NoObserver, None) {
        Err(skein_station::SimError::Flight(FlightError::Preflight(f))) => f,
        Err(e) => panic!("{e}"),
        Ok(out) => panic!("flew: {:?}", out.report.final_states),
    }
}

#[test]
fn a_wrong_up_axis_is_refused_before_any_motor_spins() {
    // Motive streams z-up while the config says y-up.
    let cfg = lab(true, "mocap_up = \"z\"");
    let failures = preflight_failures(&cfg);
    assert!(failures.iter().any(|f| f.check == "floor" && f.detail.contains("mocap.up")), "{failures:?}");
    assert!(failures.iter().all(|f| ["floor", "position"].contains(&f.check)), "{failures:?}");
    let rig = SitlRig::new(&cfg, 1).unwrap();
    assert!(rig.sitl.world().drones().iter().all(|d| !d.is_armed() && !d.motors_on()));
}

#[test]
fn swapped_bodies_are_refused_and_named() {
    let cfg =
        lab(false, "mocap_faults = [{ kind = \"swap\", a = \"cf1\", b = \"cf2\", at_s = 0.0, duration_s = 100.0 }]");
    let failures = preflight_failures(&cfg);
    let names: Vec<&str> = failures.iter().map(|f| f.drone.as_str()).collect();
    assert_eq!(names, ["cf1", "cf2"], "{failures:?}");
    assert!(failures.iter().all(|f| f.check == "position" && f.detail.contains("swapped bodies?")), "{failures:?}");
}

/// Sends `commands` into the flight when the simulated clock passes their times.
struct Script {
    tx: mpsc::Sender<OperatorCommand>,
    at: Vec<(u64, Request)>,
}

impl FlightObserver for Script {
    fn on_tick(&mut self, t_ns: u64, _setpoints: &[Option<Setpoint>], _estimates: &[Option<State>]) {
        while self.at.first().is_some_and(|(t, _)| t_ns >= *t) {
            let (_, request) = self.at.remove(0);
            self.tx.send(OperatorCommand { drone: None, request, reason: R::Shutdown }).unwrap();
        }
    }
}

#[test]
fn a_shutdown_mid_transition_lands_every_drone() {
    let cfg = lab(false, "");
    let (tx, rx) = mpsc::channel();
    let mut script = Script { tx, at: vec![(7_000_000_000, Request::Land)] };
    let out = fly_with(&cfg, &mut script, Some(rx)).unwrap();
    for i in 0..4 {
        let p = states(&out, i);
        assert_eq!(p[3], (S::Landing, R::Shutdown), "drone {i}: {p:?}");
        assert_eq!(p.last(), Some(&(S::Stopped, R::MotorsStopped)), "drone {i}: {p:?}");
    }
    assert_eq!(out.summary.collisions, 0);
    assert!(out.crashes.is_empty(), "{:?}", out.crashes);
    all_down(&out);
}

#[test]
fn a_second_shutdown_cuts_every_motor() {
    let cfg = lab(false, "");
    let (tx, rx) = mpsc::channel();
    let mut script = Script { tx, at: vec![(7_000_000_000, Request::Land), (7_500_000_000, Request::EmergencyStop)] };
    let out = fly_with(&cfg, &mut script, Some(rx)).unwrap();
    assert_eq!(out.report.final_states, vec![(S::Stopped, R::Shutdown); 4]);
    assert_eq!(out.report.cut(), vec![0, 1, 2, 3]);
    // Cut in the air, they fell: every fall is a crash on record.
    assert_eq!(out.crashes.len(), 4, "{:?}", out.crashes);
    assert!(out.crashes.iter().all(|c| c.cause == skein_sitl::CrashCause::EmergencyStop));
    assert!(out.final_motors_on.iter().all(|on| !on));
}

/// Compares the station's estimates with the SITL's truth at every link tick in the air.
struct EstimateError {
    sitl: skein_sitl::Sitl,
    worst_m: f64,
    ticks: u64,
}

impl FlightObserver for EstimateError {
    fn on_tick(&mut self, _t_ns: u64, _setpoints: &[Option<Setpoint>], estimates: &[Option<State>]) {
        let w = self.sitl.world();
        for (est, d) in estimates.iter().zip(w.drones()) {
            if let (Some(e), true) = (est, d.state.pos_world.z > 0.1) {
                self.worst_m = self.worst_m.max((e.pos_world - d.state.pos_world).norm());
                self.ticks += 1;
            }
        }
    }
}

#[test]
fn natnet_frames_in_bursts_out_of_order_and_twice_give_estimates_within_2_cm_and_a_safe_flight() {
    // Bursts of five every 50 ms, one frame in ten swapped with the next, one in twenty twice.
    let cfg = lab(true, "mocap_delivery = { burst_frames = 5, reorder_prob = 0.1, duplicate_prob = 0.05 }");
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).build().unwrap();
    let (out, err) = rt.block_on(async {
        let rig = SitlRig::new(&cfg, 1).unwrap();
        let mut obs = EstimateError { sitl: rig.sitl.clone(), worst_m: 0.0, ticks: 0 };
        let out = rig.fly_observed(&cfg, 1, &mut obs).await.unwrap();
        (out, (obs.worst_m, obs.ticks))
    });
    assert!(err.1 > 1000, "{err:?}");
    assert!(err.0 < 0.02, "estimates {} m from the truth", err.0);
    let s = &out.summary;
    assert_eq!((s.reached, s.collisions), (4, 0), "{s:?}");
    assert!(s.min_distance_m >= cfg.mpc.r_min_m);
    let tl = out.report.mocap_timeline;
    assert!(tl.released > 1000 && tl.reordered > 50 && tl.duplicates > 30, "{tl:?}");
    for i in 0..4 {
        assert_eq!(states(&out, i), NORMAL, "drone {i}");
    }
}

#[test]
fn a_lifecycle_flight_log_reports_the_live_summary_and_replays_bit_for_bit() {
    let cfg = lab(false, "mocap_faults = [{ kind = \"dropout\", body = \"cf2\", at_s = 6.5, duration_s = 0.3 }]");
    let path = std::env::temp_dir().join(format!("skein-lifecycle-{}.mcap", std::process::id()));
    let options = skein_station::SimOptions { log: Some(path.clone()), threads: Some(2), ..Default::default() };
    let live = skein_station::run_sim_with(&cfg, 1, &options).unwrap();
    let flight = skein_station::report::LoggedFlight::open(&path).unwrap();
    let logged = flight.summary().unwrap();
    assert_eq!((logged.reached, logged.transition_time_s), (live.summary.reached, live.summary.transition_time_s));
    assert_eq!((logged.collisions, logged.min_distance_m), (live.summary.collisions, live.summary.min_distance_m));
    // `skein report`'s lifecycle: every transition and final state, as the flight had them.
    let life = flight.report().unwrap().lifecycle;
    let want: Vec<_> = live.report.final_states.iter().copied().map(Some).collect();
    assert_eq!(life.final_states, want);
    let key = |(i, t): &(usize, skein_supervisor::Transition)| (*i, t.t_ns, t.from, t.to, t.reason);
    let logged_transitions: Vec<_> = life.transitions.iter().map(key).collect();
    assert_eq!(logged_transitions, live.report.transitions.iter().map(key).collect::<Vec<_>>());
    // Take-offs, the hold and the landings were shared as obstacles, the controllers reseeded:
    // every plan a controller made replays bit for bit.
    let (checked, divergence) = skein_station::replay::check(&flight, &cfg).unwrap();
    assert_eq!(divergence, None);
    assert!(checked > 50, "{checked} plans checked");
    // The drones' telemetry has channels of its own, and the report plots the batteries.
    let volts: Vec<skein_log::records::TelemetryRecord> =
        flight.log.decode_all(&skein_log::topics::telemetry("cf1", "battery")).unwrap();
    assert!(
        volts.len() >= 10 && volts.windows(2).all(|w| w[1].volts <= w[0].volts),
        "{} reports, draining",
        volts.len()
    );
    let dir = path.with_extension("plots");
    let files = flight.write_plots(&dir).unwrap();
    assert!(files.iter().any(|f| f.ends_with("battery.png")), "{files:?}");
    assert!(flight.log.topic(skein_log::topics::SUPERVISOR).count() > 50);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&path);
}
