//! The station's lifecycle commands over `CrtpUdpLink`, byte for byte against cflib 0.1.34's own
//! senders (`tests/python/crtp_cflib.py` captures what cflib sends to current firmware,
//! protocol 12, and to older firmware, protocol 11): what goes on the wire for `Arm`,
//! `StopMotors`, `Takeoff`, `Land`, `NotifyStop` and `EmergencyStop`, datagram by datagram.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::Command as Process;
use std::time::Duration;

use serde_json::Value;
use skein_link::{Command, Link};
use skein_transport::CrtpUdpLink;

/// The Python of the test venv: `$SKEIN_PYTHON`, else `target/pyenv/bin/python`.
fn python() -> Option<PathBuf> {
    let from_env = std::env::var_os("SKEIN_PYTHON").map(PathBuf::from);
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/pyenv/bin/python");
    from_env.into_iter().chain([venv]).find(|p| p.exists())
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

/// cflib's packet per case.
fn cflib_packets(py: &Path) -> BTreeMap<String, Vec<u8>> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/crtp_cflib.py");
    let run = Process::new(py).arg(&script).output().expect("python runs");
    assert!(run.status.success(), "cflib script failed: {}", String::from_utf8_lossy(&run.stderr));
    let v: Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(v["cflib"], "0.1.34");
    v["packets"].as_object().unwrap().iter().map(|(k, h)| (k.clone(), hex(h.as_str().unwrap()))).collect()
}

/// Same packet under header mask 0xF3 (cflib sets the link bits, so do we; compare anyway).
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.first().map(|h| h & 0xF3) == b.first().map(|h| h & 0xF3) && a.get(1..) == b.get(1..)
}

#[test]
fn lifecycle_commands_on_the_wire_equal_cflibs_packets() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let cflib = cflib_packets(&py);
    let drone = UdpSocket::bind("127.0.0.1:0").unwrap();
    drone.set_read_timeout(Some(Duration::from_millis(500))).unwrap();
    let mut link = CrtpUdpLink::connect(drone.local_addr().unwrap()).unwrap();
    let cases: [(Command, &[&str]); 6] = [
        (Command::Arm, &["legacy_arm", "arm"]),
        (Command::Takeoff { height_m: 0.5, duration_s: 2.0 }, &["station_takeoff"]),
        (Command::NotifyStop, &["station_notify_stop"]),
        (Command::Land { height_m: 0.0, duration_s: 3.0 }, &["station_notify_stop", "station_land"]),
        (Command::StopMotors, &["stop", "station_notify_stop", "legacy_disarm", "disarm"]),
        (Command::EmergencyStop, &["legacy_emergency_stop", "emergency_stop"]),
    ];
    let mut buf = [0u8; 64];
    for (i, (cmd, want)) in cases.iter().enumerate() {
        // Ten seconds apart on the station clock, so the link's idle null packet never interleaves.
        link.send(i as u64 * 10_000_000_000, cmd).unwrap();
        for case in *want {
            let n = drone.recv(&mut buf).unwrap_or_else(|e| panic!("{cmd:?}: no datagram for {case} ({e})"));
            let theirs = &cflib[*case];
            assert!(same(&buf[..n], theirs), "{cmd:?} / {case}: ours {:02x?}, cflib {theirs:02x?}", &buf[..n]);
        }
    }
    drone.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    assert!(drone.recv(&mut buf).is_err(), "nothing else went out");
    assert_eq!(link.stats().sent, cases.iter().map(|c| c.1.len() as u64).sum::<u64>());
}
