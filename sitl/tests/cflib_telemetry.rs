//! cflib's own `Crazyflie` (`SyncCrazyflie`, `LogConfig` through `SyncLogger`,
//! `Param.set_value`) against a SITL Crazyflie over `udp://` on wall time:
//! `tests/python/sitl_cflib_telemetry.py` connects, reads the tables, logs `pm.vbat`,
//! `pm.state`, `supervisor.info` and `stateEstimate.z` at 100 ms and sets
//! `stabilizer.estimator`. Skipped without the Python peers (`./tests/run.sh` installs them
//! into `target/pyenv`; `SKEIN_PYTHON` overrides).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{
    path::{Path, PathBuf},
    process::{Command, Stdio},
    sync::Arc,
    time::{Duration, Instant},
};

use skein_link::crtp::Value;
use skein_sitl::{
    BatterySim, MocapSim, Sitl, SitlConfig, SitlWorld, Spawn,
    crazyflie::tables::{LOG_VARS, PARAMS},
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

#[test]
fn cflib_logs_the_battery_and_sets_a_parameter_of_a_sitl_crazyflie() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let battery = BatterySim { start_v: 3.95, ..BatterySim::default() };
    let cfg = SitlConfig { gust_n: 0.0, battery, ..SitlConfig::default() };
    let mocap = MocapSim { rate_hz: 100.0, noise_m: 0.0 };
    let drones = [(Arc::from("cf1"), Vec3::new(0.3, -0.2, 1.0))];
    let world = SitlWorld::new(cfg, mocap, &drones, 1, Spawn::OnGround { floor_z_m: 0.0 }).unwrap();
    let any = ([127, 0, 0, 1], 0).into();
    let mut host = NetSitl::bind(Sitl::new(world), &[Vehicle::Crazyflie { bind: any }], None).unwrap();
    let port = host.local_addr(0).unwrap().port();
    let mut child = Command::new(&py)
        .arg(root().join("tests/python/sitl_cflib_telemetry.py"))
        .args([port.to_string(), "10".into()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() && started.elapsed() < Duration::from_secs(40) {
        host.advance_to(u64::try_from(started.elapsed().as_nanos()).unwrap());
        std::thread::sleep(Duration::from_millis(1));
    }
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();

    // cflib read our tables as the firmware's names.
    assert_eq!(v["log_toc"].as_array().unwrap().len(), LOG_VARS.len());
    assert_eq!(v["param_toc"].as_array().unwrap().len(), PARAMS.len());
    for name in ["pm.vbat", "pm.state", "supervisor.info", "radio.rssi", "stateEstimate.z"] {
        assert!(v["log_toc"].as_array().unwrap().iter().any(|n| n == name), "{name}");
    }
    assert_eq!(v["persistent"], true, "pm.lowVoltage's extended type");
    // The parameter: read, set, acknowledged, read back, and set on the drone.
    assert_eq!(
        (&v["estimator_before"], &v["estimator_updated"], &v["estimator_after"]),
        (&"1".into(), &true.into(), &"2".into()),
        "{v}"
    );
    let world = host.sitl().world();
    let cf = &world.drones()[0];
    assert_eq!(cf.param_named("stabilizer.estimator"), Some(Value::U8(2)));
    // The log block: 10 samples 100 ms apart on the drone's clock, of the model's values.
    let samples = v["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 10, "{v}");
    let stamps: Vec<u64> = samples.iter().map(|s| s["timestamp"].as_u64().unwrap()).collect();
    assert!(stamps.windows(2).all(|w| w[1] - w[0] == 100), "{stamps:?}");
    for s in samples {
        let vals = &s["values"];
        assert_eq!(vals["pm.vbat"].as_f64().unwrap(), f64::from(3.95f32), "on the floor the battery does not drain");
        assert_eq!((vals["pm.state"].as_i64(), vals["stateEstimate.z"].as_f64()), (Some(0), Some(0.0)));
        assert_eq!(vals["supervisor.info"].as_u64().unwrap() & 0x03, 0x01, "can be armed, not armed");
    }
}
