//! The station's `MavVehicleLink` against pymavlink playing a PX4 vehicle over loopback UDP
//! (`tests/python/mav_peer.py px4`): a whole flight lifecycle on wall time. Preflight streams
//! ground-hold setpoints and must send no command; `Command::Arm` engages offboard and arms;
//! the station climbs and descends with setpoints; then either `Command::StopMotors` disarms the
//! landed vehicle, or the vehicle disarms itself on the ground (COM_DISARM_LAND), and either way
//! the link ends in `Disarmed`. Telemetry on the way: EXTENDED_SYS_STATE and HEARTBEAT as
//! `Telemetry::Status`, SYS_STATUS battery with its remaining charge, and every vehicle frame
//! (also those we do not read) in `LinkStats::received`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use skein_link::mav::{MavCmd, MavResult, OffboardState};
use skein_link::{Command, Link, Telemetry};
use skein_transport::{MavHub, MavVehicleLink};
use skein_types::{Setpoint, UnitQuaternion, Vec3};

/// The Python of the test venv: `$SKEIN_PYTHON`, else `target/pyenv/bin/python`.
fn python() -> Option<PathBuf> {
    let from_env = std::env::var_os("SKEIN_PYTHON").map(PathBuf::from);
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/pyenv/bin/python");
    from_env.into_iter().chain([venv]).find(|p| p.exists())
}

/// How the flight ends.
#[derive(Clone, Copy, PartialEq)]
enum End {
    /// The station sends `StopMotors` once the vehicle reports ON_GROUND.
    StopMotors,
    /// The vehicle disarms itself 0.5 s after landing (the station keeps streaming).
    AutoDisarm,
}

/// The station's side of one flight, on wall time.
struct Station {
    link: MavVehicleLink,
    start: Instant,
    telemetry: Vec<Telemetry>,
    /// Longest time `received + acked` stood still (ns).
    max_silence_ns: u64,
    last_growth: (u64, u64),
}

impl Station {
    fn now_ns(&self) -> u64 {
        u64::try_from(self.start.elapsed().as_nanos()).unwrap()
    }

    /// One 20 ms tick: poll, then send `cmd` (if any).
    fn tick(&mut self, cmd: Option<Command>) {
        let t = self.now_ns();
        self.link.poll(t, &mut self.telemetry).unwrap();
        let s = self.link.stats();
        let alive = s.received + s.acked;
        if alive > self.last_growth.1 {
            self.last_growth = (t, alive);
        } else if self.last_growth.1 > 0 {
            self.max_silence_ns = self.max_silence_ns.max(t - self.last_growth.0);
        }
        if let Some(cmd) = cmd {
            self.link.send(t, &cmd).unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    }

    /// Tick with `cmd` until `done` holds or `timeout_s` passes; false on timeout.
    fn until(&mut self, timeout_s: f64, cmd: Option<Command>, done: impl Fn(&Station) -> bool) -> bool {
        let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
        while Instant::now() < deadline {
            if done(self) {
                return true;
            }
            self.tick(cmd);
        }
        done(self)
    }

    fn statuses(&self) -> Vec<(Option<bool>, Option<bool>)> {
        self.telemetry
            .iter()
            .filter_map(|t| match t {
                Telemetry::Status { armed, landed, .. } => Some((*armed, *landed)),
                _ => None,
            })
            .collect()
    }

    fn landed_after_flight(&self) -> bool {
        let s = self.statuses();
        let flew = s.iter().position(|x| x.1 == Some(false));
        flew.is_some_and(|i| s[i..].iter().any(|x| x.1 == Some(true)))
    }
}

fn hold(z: f64) -> Option<Command> {
    Some(Command::Setpoint(Setpoint::hover(Vec3::new(0.0, 0.0, z)).unwrap()))
}

fn wait_output(mut child: Child) -> Value {
    let deadline = Instant::now() + Duration::from_secs(30);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let (mut out, mut err) = (String::new(), String::new());
    child.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("bad JSON from the PX4 peer ({e}): {out}\n{err}"))
}

/// The signing key of the signed flights.
const KEY: [u8; 32] = *b"skein-signing-test-key-32-bytes!";

/// The PX4 peer on `hub`'s port, signing with [`KEY`] on a `clock` (`now`, `ahead`, `boot`)
/// when `signed_clock` is given.
fn spawn_peer(py: &Path, hub: &MavHub, end: End, signed_clock: Option<&str>) -> Child {
    let port = hub.local_addr().unwrap().port().to_string();
    let disarm_land_s = if end == End::AutoDisarm { "0.5" } else { "-1" };
    let key_hex: String = KEY.iter().map(|b| format!("{b:02x}")).collect();
    let signing = signed_clock.map(|c| vec![key_hex, c.to_string()]).unwrap_or_default();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/mav_peer.py");
    Process::new(py)
        .arg(script)
        .args(["px4", &port, disarm_land_s])
        .args(signing)
        .env("MAVLINK20", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python starts")
}

/// Fly one lifecycle against the peer; returns the station and the peer's report.
fn fly(py: &Path, end: End) -> (Station, Value) {
    fly_signed(py, end, None)
}

/// [`fly`], both ends signing with [`KEY`] when `signed_clock` is given (the peer's clock).
fn fly_signed(py: &Path, end: End, signed_clock: Option<&str>) -> (Station, Value) {
    let key = signed_clock.map(|_| KEY);
    let hub = MavHub::udp(([127, 0, 0, 1], 0).into(), false, key).unwrap();
    let link = hub.vehicle(1, 1).unwrap();
    let child = spawn_peer(py, &hub, end, signed_clock);
    let mut st = Station { link, start: Instant::now(), telemetry: Vec::new(), max_silence_ns: 0, last_growth: (0, 0) };

    // Preflight: ground-hold setpoints (PX4 needs the stream before offboard) for 1.5 s and
    // until the vehicle has been heard (Python may take a while to start).
    let heard = |s: &Station| s.start.elapsed() >= Duration::from_millis(1500) && s.link.stats().received > 0;
    assert!(st.until(15.0, hold(0.0), heard), "the PX4 peer never spoke");
    assert_eq!(st.link.offboard_state(), OffboardState::Standby, "heard the vehicle, sent nothing");
    assert_eq!(st.link.stats().acked, 0, "no command before Arm");
    // A marker on the wire for the peer's event log, then the go-ahead.
    let pose = Command::ExternalPose { pos_world: Vec3::zeros(), quat_world_body: UnitQuaternion::identity() };
    st.tick(Some(pose));
    st.tick(Some(Command::Arm));
    assert!(st.until(3.0, hold(0.0), |s| s.link.ready()), "not engaged: {:?}", st.link.offboard_state());
    // Take off to 1 m and come back down.
    assert!(st.until(4.0, hold(1.0), |s| s.statuses().iter().any(|x| x.1 == Some(false))), "never in the air");
    st.until(1.0, hold(1.0), |_| false);
    assert!(st.until(5.0, hold(0.0), Station::landed_after_flight), "never landed: {:?}", st.statuses());
    match end {
        End::StopMotors => {
            st.tick(Some(Command::StopMotors));
            // Nothing streams any more: a disarming vehicle needs no setpoints.
            st.until(4.0, None, |s| s.link.offboard_state() == OffboardState::Disarmed);
        }
        End::AutoDisarm => {
            st.until(4.0, hold(0.0), |s| s.link.offboard_state() == OffboardState::Disarmed);
        }
    }
    assert_eq!(st.link.offboard_state(), OffboardState::Disarmed, "{:?}", st.link.failure());
    let report = wait_output(child);
    st.tick(None); // drain what the peer sent last
    (st, report)
}

/// What every flight must show, whatever its end.
fn check_common(st: &Station, report: &Value) -> Vec<Value> {
    let events: Vec<&str> = report["events"].as_array().unwrap().iter().map(|e| e.as_str().unwrap()).collect();
    let marker = events.iter().position(|e| *e == "ODOMETRY").expect("the marker reached the peer");
    let first_command = events.iter().position(|e| *e == "COMMAND_LONG").expect("commands reached the peer");
    assert!(first_command > marker, "a command before Arm: {events:?}");
    assert_eq!(events[0], "SET_POSITION_TARGET_LOCAL_NED", "{events:?}");

    let commands = report["commands"].as_array().unwrap().clone();
    let first = &commands[0];
    assert_eq!((first["command"].as_u64(), first["param2"].as_f64()), (Some(176), Some(6.0)), "DO_SET_MODE OFFBOARD");
    assert_eq!(first["result"].as_u64(), Some(MavResult::MAV_RESULT_ACCEPTED as u64), "after >= 1 s of setpoints");
    let stream_start = report["stream_starts"][0].as_f64().unwrap();
    let waited_s = first["t"].as_f64().unwrap() - stream_start;
    assert!(waited_s >= 0.95, "offboard asked {waited_s} s into the stream the vehicle saw");
    let arm = &commands[1];
    assert_eq!((arm["command"].as_u64(), arm["param1"].as_f64()), (Some(400), Some(1.0)));
    assert!(commands[2..].iter().all(|c| c["param1"].as_f64() != Some(1.0)), "armed once only: {commands:?}");

    assert!(st.telemetry.iter().any(|t| matches!(t,
        Telemetry::Battery { volts, remaining_pct: Some(pct), .. } if (*volts - 15.2).abs() < 1e-9 && *pct == 64.0)));
    let statuses = st.statuses();
    let want = [
        (Some(false), Some(true)),
        (Some(true), Some(true)),
        (Some(true), Some(false)),
        (Some(true), Some(true)),
        (Some(false), Some(true)),
    ];
    let mut it = statuses.iter();
    assert!(want.iter().all(|w| it.any(|s| s == w)), "status sequence {statuses:?}");

    // Every frame the vehicle sent counts, also ATTITUDE, which we do not read.
    let sent = report["sent"].as_object().unwrap();
    let total: u64 = sent.values().map(|v| v.as_u64().unwrap()).sum();
    assert!(sent["ATTITUDE"].as_u64().unwrap() > 20);
    assert_eq!(st.link.stats().received, total, "{sent:?}");
    assert!(st.max_silence_ns < 300_000_000, "received + acked stood still for {} ms", st.max_silence_ns / 1_000_000);
    assert_eq!(report["bad_data"], 0);
    assert_eq!(report["final"]["armed"], false);
    commands
}

#[test]
fn px4_peer_disarm_after_landing_is_confirmed() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let (st, report) = fly(&py, End::StopMotors);
    let commands = check_common(&st, &report);
    let disarm = commands.last().unwrap();
    assert_eq!(
        (disarm["command"].as_u64(), disarm["param1"].as_f64(), disarm["param2"].as_f64()),
        (Some(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM as u64), Some(0.0), Some(0.0))
    );
    assert_eq!(disarm["result"].as_u64(), Some(MavResult::MAV_RESULT_ACCEPTED as u64));
    assert_eq!(commands.len(), 3, "mode, arm, one disarm: {commands:?}");
}

#[test]
fn px4_peer_auto_disarm_on_the_ground_is_a_clean_end() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let (st, report) = fly(&py, End::AutoDisarm);
    let commands = check_common(&st, &report);
    assert_eq!(commands.len(), 2, "no disarm sent, the vehicle disarmed itself: {commands:?}");
    assert_eq!(st.link.failure(), None);
}

#[test]
fn a_signed_px4_peer_flies_the_lifecycle_and_pymavlink_checks_every_signature() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let (st, report) = fly_signed(&py, End::StopMotors, Some("now"));
    check_common(&st, &report);
    let signing = &report["signing"];
    assert!(signing["goodsig"].as_u64().unwrap() > 100, "pymavlink verified our frames: {signing}");
    assert_eq!((signing["badsig"].as_u64(), signing["unsigned"].as_u64()), (Some(0), Some(0)), "{signing}");
}

#[test]
fn a_px4_peer_without_a_clock_is_accepted_from_its_first_signed_frame() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    // pymavlink stamps its first frames 2015-01-01 + 1 s: far behind the station's clock.
    let (st, report) = fly_signed(&py, End::StopMotors, Some("boot"));
    check_common(&st, &report);
    assert_eq!(report["signing"]["badsig"].as_u64(), Some(0));
}

#[test]
fn a_px4_peer_signing_an_hour_ahead_is_refused() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let hub = MavHub::udp(([127, 0, 0, 1], 0).into(), false, Some(KEY)).unwrap();
    let link = hub.vehicle(1, 1).unwrap();
    let mut child = spawn_peer(&py, &hub, End::StopMotors, Some("ahead"));
    let mut st = Station { link, start: Instant::now(), telemetry: Vec::new(), max_silence_ns: 0, last_growth: (0, 0) };
    // Wait for its frames (Python may take a while to start), then a little more.
    let refused = |_: &Station| hub.stats().rejected > 0;
    let heard_from = st.until(15.0, hold(0.0), refused);
    st.until(0.5, hold(0.0), |_| false);
    let _ = child.kill();
    let _ = child.wait();
    assert!(heard_from, "no frame from the peer: {:?}", hub.stats());
    assert_eq!(st.link.stats().received, 0, "a frame from an hour ahead got through");
    assert_eq!(st.link.stats().sent, 0, "its address was learnt from a refused frame");
}
