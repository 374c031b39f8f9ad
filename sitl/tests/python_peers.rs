//! Real peers fly SITL drones spawned on the floor through the lifecycle, over loopback UDP on
//! wall time: cflib's own `Crazyflie` (`tests/python/sitl_cflib.py`) and a pymavlink ground
//! station (`tests/python/sitl_mav.py`), which also reads the PX4 vehicle's STATUSTEXTs and
//! BATTERY_STATUS. Skipped without the Python peers (`./tests/run.sh`
//! installs them into `target/pyenv`; `SKEIN_PYTHON` overrides).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{
    net::{SocketAddr, UdpSocket},
    path::{Path, PathBuf},
    process::{Command, Stdio},
    sync::Arc,
    time::{Duration, Instant},
};

use skein_link::mav::Autopilot;
use skein_sitl::{
    CrashCause, MocapSim, Sitl, SitlConfig, SitlWorld, Spawn, TruthSample,
    net::{NetSitl, Vehicle},
};
use skein_types::Vec3;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SKEIN_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let venv = root().join("target/pyenv/bin/python");
    venv.exists().then_some(venv)
}

/// One drone at (0.3, -0.2) on the floor at z = 0, behind `vehicle`.
fn host(vehicle: Vehicle) -> NetSitl {
    let cfg = SitlConfig { gust_n: 0.0, ..SitlConfig::default() };
    let mocap = MocapSim { rate_hz: 100.0, noise_m: 0.0 };
    let drones = [(Arc::from("cf1"), Vec3::new(0.3, -0.2, 1.0))];
    let mut world = SitlWorld::new(cfg, mocap, &drones, 1, Spawn::OnGround { floor_z_m: 0.0 }).unwrap();
    world.record_truth();
    NetSitl::bind(Sitl::new(world), &[vehicle], None).unwrap()
}

/// Run `script ARGS` while the host advances on wall time; its JSON output and the truth.
fn run(host: &mut NetSitl, py: &Path, script: &str, args: &[String]) -> (serde_json::Value, Vec<TruthSample>) {
    let mut child = Command::new(py)
        .arg(root().join("tests/python").join(script))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let mut truth = Vec::new();
    while child.try_wait().unwrap().is_none() && started.elapsed() < Duration::from_secs(40) {
        host.advance_to(u64::try_from(started.elapsed().as_nanos()).unwrap());
        host.sitl().world().drain_truth(&mut truth);
        std::thread::sleep(Duration::from_millis(1));
    }
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{script}: {stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    (serde_json::from_str(stdout.trim()).unwrap(), truth)
}

#[test]
fn cflib_arms_takes_off_goes_to_lands_and_stops_a_ground_spawned_crazyflie() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let any: SocketAddr = ([127, 0, 0, 1], 0).into();
    let mut host = host(Vehicle::Crazyflie { bind: any });
    let port = host.local_addr(0).unwrap().port();
    let (out, truth) = run(&mut host, &py, "sitl_cflib.py", &[port.to_string()]);
    assert_eq!(out["protocol"], 12, "{out}");
    let z_max = truth.iter().map(|s| s.pos_world[0].z).fold(0.0, f64::max);
    assert!((z_max - 1.0).abs() < 0.03, "took off to 1 m: {z_max}");
    let x_max = truth.iter().map(|s| s.pos_world[0].x).fold(f64::MIN, f64::max);
    assert!((x_max - 0.8).abs() < 0.03, "went 0.5 m along x from 0.3: {x_max}");
    let world = host.sitl().world();
    let cf = &world.drones()[0];
    assert!(cf.on_floor() && !cf.motors_on() && !cf.is_locked(), "{:?}", cf.supervisor_state());
    assert!(world.crashes().is_empty(), "{:?}", world.crashes());
    assert_eq!(cf.ignored_setpoints(), 0);
    let stats = host.crtp_stats(0).unwrap();
    assert!(stats.high_level == 4 && stats.rejected == 0 && stats.answered == stats.received, "{stats:?}");
}

/// A PX4 vehicle sending to a free port; the port.
fn px4_host() -> (NetSitl, u16) {
    let station = UdpSocket::bind(("127.0.0.1", 0)).unwrap();
    let addr = station.local_addr().unwrap();
    drop(station);
    (host(Vehicle::Mavlink { station: addr, sysid: 1, autopilot: Autopilot::Px4 }), addr.port())
}

const ON_GROUND: u64 = 1;
const IN_AIR: u64 = 2;
const LANDING: u64 = 4;

#[test]
fn pymavlink_lands_a_px4_vehicle_that_then_disarms_itself() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let (mut host, port) = px4_host();
    let (out, truth) = run(&mut host, &py, "sitl_mav.py", &[port.to_string(), "land".into()]);
    assert_eq!((&out["armed_at_start"], &out["landed_state_at_start"]), (&false.into(), &ON_GROUND.into()), "{out}");
    assert_eq!((&out["armed_in_air"], &out["landed_state_in_air"]), (&true.into(), &IN_AIR.into()), "{out}");
    // COMMAND_ACK results: offboard accepted (0), arm accepted, the disarm in the air
    // temporarily rejected (1), then NAV_LAND accepted.
    assert_eq!(out["acks"]["176"], serde_json::json!([0]), "{out}");
    assert_eq!(out["acks"]["400"], serde_json::json!([0, 1]), "{out}");
    assert_eq!(out["acks"]["21"], serde_json::json!([0]), "{out}");
    let seen: Vec<u64> = out["landed_states"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    assert_eq!(seen, [ON_GROUND, IN_AIR, LANDING, ON_GROUND], "{out}");
    assert_eq!(out["armed_at_end"], false, "auto-disarmed: {out}");
    let z_max = truth.iter().map(|s| s.pos_world[0].z).fold(0.0, f64::max);
    assert!((z_max - 1.0).abs() < 0.05, "{z_max}");
    let world = host.sitl().world();
    assert!(world.crashes().is_empty(), "{:?}", world.crashes());
    assert!(world.drones()[0].on_floor());
    let model = host.mav_model(0).unwrap();
    assert_eq!((model.armed(), model.auto_disarms()), (false, 1));
    assert_eq!(
        texts(&out),
        [
            (6, "Armed by external command\t"),
            (6, "Takeoff detected\t"),
            (2, "Disarming denied: not landed\t"),
            (6, "Landing detected\t"),
            (6, "Disarmed by landing\t"),
        ],
        "{out}"
    );
    check_texts_numbered_from_zero(&out);
    check_batteries(&out, world.battery_v(0).unwrap());
}

/// (severity, text) of every STATUSTEXT pymavlink read.
fn texts(out: &serde_json::Value) -> Vec<(u64, &str)> {
    let texts = out["texts"].as_array().unwrap();
    texts.iter().map(|t| (t["severity"].as_u64().unwrap(), t["text"].as_str().unwrap())).collect()
}

/// PX4 gives every text an id of its own, counting from 0; each fits one chunk.
fn check_texts_numbered_from_zero(out: &serde_json::Value) {
    let texts = out["texts"].as_array().unwrap();
    for (i, t) in texts.iter().enumerate() {
        assert_eq!((t["id"].as_u64(), t["chunk_seq"].as_u64()), (Some(i as u64), Some(0)), "{t}");
    }
}

/// BATTERY_STATUS as PX4 fills it for a 4S pack: four equal cells from the world's battery, the
/// other cells unused, charge from PX4's linear estimate, current not measured.
fn check_batteries(out: &serde_json::Value, cell_v_now: f64) {
    let batteries = out["batteries"].as_array().unwrap();
    assert!(batteries.len() >= 5, "1 Hz over the flight: {}", batteries.len());
    for b in batteries {
        let v: Vec<u64> = b["voltages"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect();
        assert!(v[..4].iter().all(|c| *c == v[0]) && v[4..].iter().all(|c| *c == 65535), "{b}");
        assert!((4000..=4150).contains(&v[0]), "{b}");
        assert_eq!(b["voltages_ext"], serde_json::json!([0, 0, 0, 0]), "{b}");
        let pct = skein_sitl::battery::remaining_pct(v[0] as f64 / 1000.0).round() as i64;
        assert!((b["remaining"].as_i64().unwrap() - pct).abs() <= 1, "{b}");
        assert_eq!((b["current"].as_i64(), b["id"].as_u64()), (Some(-1), Some(0)), "{b}");
    }
    let last = batteries.last().unwrap()["voltages"][0].as_u64().unwrap() as f64 / 1000.0;
    assert!((last - cell_v_now).abs() < 0.005, "the last report {last} V, the world's cell now {cell_v_now} V");
}

#[test]
fn pymavlink_force_disarms_a_px4_vehicle_in_the_air_and_the_fall_is_a_crash() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let (mut host, port) = px4_host();
    let (out, _) = run(&mut host, &py, "sitl_mav.py", &[port.to_string(), "kill".into()]);
    assert_eq!(out["acks"]["400"], serde_json::json!([0, 0]), "arm and forced disarm accepted: {out}");
    assert_eq!(out["armed_at_end"], false, "{out}");
    let world = host.sitl().world();
    let [c] = world.crashes() else { panic!("{:?}", world.crashes()) };
    assert_eq!(c.cause, CrashCause::Disarmed);
    assert!(c.impact_mps > 3.0, "a fall from 1 m: {}", c.impact_mps);
    assert_eq!(
        texts(&out),
        [(6, "Armed by external command\t"), (6, "Takeoff detected\t"), (6, "Disarmed by external command\t")],
        "a forced disarm is one by external command: {out}"
    );
    check_texts_numbered_from_zero(&out);
}
