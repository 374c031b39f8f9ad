//! The station's `MavVehicleLink` reads telemetry built by pymavlink over loopback UDP
//! (`tests/python/mav_peer.py telemetry`): BATTERY_STATUS preferred to SYS_STATUS, the lowest
//! battery id, invalid voltages dropped; STATUSTEXT single, chunked and repeated (folded into one
//! "(x2)" line); RADIO_STATUS of a SiK radio on the same socket (MAVLink 1, its own system id)
//! as `LinkQuality` in dBm, with the share of vehicle frames that arrived, and not counted as the
//! vehicle being alive.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use skein_link::mav::sik_rssi_dbm;
use skein_link::{Link, Telemetry};
use skein_transport::MavHub;

fn python() -> Option<PathBuf> {
    let from_env = std::env::var_os("SKEIN_PYTHON").map(PathBuf::from);
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/pyenv/bin/python");
    from_env.into_iter().chain([venv]).find(|p| p.exists())
}

#[test]
fn pymavlink_battery_texts_and_a_sik_radio_reach_the_station() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let hub = MavHub::udp(([127, 0, 0, 1], 0).into(), false, None).unwrap();
    let mut link = hub.vehicle(1, 1).unwrap();
    let port = hub.local_addr().unwrap().port().to_string();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/mav_peer.py");
    let mut child = Process::new(py)
        .arg(script)
        .args(["telemetry", &port])
        .env("MAVLINK20", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python starts");
    let start = Instant::now();
    let now = || u64::try_from(start.elapsed().as_nanos()).unwrap();
    let mut telemetry = Vec::new();
    let mut exited_at = None;
    // Poll until 1.5 s after the peer is done, so the repeats' window closes.
    while exited_at.is_none_or(|t: Instant| t.elapsed() < Duration::from_millis(1500))
        && start.elapsed() < Duration::from_secs(30)
    {
        link.poll(now(), &mut telemetry).unwrap();
        if exited_at.is_none() && child.try_wait().unwrap().is_some() {
            exited_at = Some(Instant::now());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let _ = child.kill();
    let status = child.wait().unwrap();
    let (mut out, mut err) = (String::new(), String::new());
    child.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert!(exited_at.is_some() && status.success(), "the peer failed or hangs: {out}\n{err}");
    let report: Value = serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("bad JSON ({e}): {out}\n{err}"));

    let batteries: Vec<(f64, Option<f64>)> = telemetry
        .iter()
        .filter_map(|t| match t {
            Telemetry::Battery { volts, remaining_pct, .. } => Some((*volts, *remaining_pct)),
            _ => None,
        })
        .collect();
    assert_eq!(
        batteries,
        [(15.2, Some(64.0)), (16.4, Some(80.0)), (16.06, Some(70.0))],
        "SYS_STATUS until a BATTERY_STATUS, then battery 0 once seen; battery 1 again, SYS_STATUS and invalid \
         voltages are not passed on"
    );

    let texts: Vec<(u8, &str)> = telemetry
        .iter()
        .filter_map(|t| match t {
            Telemetry::Text { severity, text, .. } => Some((*severity, text.as_str())),
            _ => None,
        })
        .collect();
    let long_text = report["long_text"].as_str().unwrap().trim_end();
    assert_eq!(report["chunks"].as_array().unwrap().iter().filter(|c| c["id"] == 42).count(), 3, "{report}");
    assert_eq!(
        texts,
        [
            (6, "Armed by external command"),
            (4, long_text),
            (2, "Failsafe enabled: no offboard"),
            (2, "Failsafe enabled: no offboard (x2)"),
        ]
    );

    let quality: Vec<(Option<f64>, Option<f64>)> = telemetry
        .iter()
        .filter_map(|t| match t {
            Telemetry::LinkQuality { quality_pct, rssi_dbm, .. } => Some((*quality_pct, *rssi_dbm)),
            _ => None,
        })
        .collect();
    assert_eq!(quality.len(), 3, "{quality:?}");
    assert_eq!(quality[0], (Some(100.0), Some(sik_rssi_dbm(150))), "the weaker end, in dBm");
    let (lossy, rssi) = quality[1];
    assert!((lossy.unwrap() - 100.0 / 6.0).abs() < 1e-9, "1 frame arrived, 5 lost: {lossy:?}");
    assert_eq!(rssi, Some(sik_rssi_dbm(100)), "rssi unknown (255): the remote end only");
    assert_eq!(quality[2], (Some(100.0), None), "a vehicle's own RADIO_STATUS: device units, no dBm");

    let sent = &report["sent"];
    assert_eq!(link.stats().received, sent["vehicle"].as_u64().unwrap(), "the radio's frames do not count: {sent}");
    assert_eq!(link.stats().rejected, 0);
    let hub_stats = hub.stats();
    assert_eq!((hub_stats.radio, hub_stats.unknown_sysid, hub_stats.rejected), (2, 0, 0), "{hub_stats:?}");
}
