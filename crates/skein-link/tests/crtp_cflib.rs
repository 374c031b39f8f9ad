//! Our CRTP codec against the real peer: cflib 0.1.34 (installed into `target/pyenv` by
//! `tests/run.sh`). `tests/python/crtp_cflib.py` drives cflib's own Commander,
//! HighLevelCommander, Localization and Supervisor on a fake Crazyflie that captures the
//! packets; we build the same commands with our encoder and compare bytes (headers under mask
//! 0xF3), decode cflib's bytes with our decoder, and compare compressed quaternions.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
    process::Command,
};

use serde_json::Value;
use skein_link::crtp::{CrtpMessage, compress_quat, decode, encode, encode_for_protocol};
use skein_types::{UnitQuaternion, Vec3};

/// The Python of the test venv: `$SKEIN_PYTHON`, else `target/pyenv/bin/python`, whichever
/// exists.
fn python() -> Option<PathBuf> {
    let from_env = std::env::var_os("SKEIN_PYTHON").map(PathBuf::from);
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/pyenv/bin/python");
    from_env.into_iter().chain([venv]).find(|p| p.exists())
}

/// What cflib sent, per case, and its compressed quaternions.
struct Peer {
    packets: BTreeMap<String, Vec<u8>>,
    quats: BTreeMap<String, (UnitQuaternion<f64>, u32)>,
}

impl Peer {
    fn packet(&self, case: &str) -> &[u8] {
        self.packets.get(case).unwrap_or_else(|| panic!("cflib case {case} missing"))
    }

    fn quat(&self, name: &str) -> UnitQuaternion<f64> {
        self.quats[name].0
    }
}

/// The quaternion with exactly these components (cflib normalises it, and so do we).
fn quat_xyzw(x: f64, y: f64, z: f64, w: f64) -> UnitQuaternion<f64> {
    let mut q = UnitQuaternion::<f64>::identity().into_inner();
    q.coords.x = x;
    q.coords.y = y;
    q.coords.z = z;
    q.coords.w = w;
    UnitQuaternion::new_unchecked(q)
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

fn run_peer(py: &Path) -> Peer {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/crtp_cflib.py");
    let run = Command::new(py).arg(&script).output().expect("python runs");
    assert!(run.status.success(), "cflib script failed: {}", String::from_utf8_lossy(&run.stderr));
    let v: Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(v["cflib"], "0.1.34", "the pinned cflib");
    let packets =
        v["packets"].as_object().unwrap().iter().map(|(k, h)| (k.clone(), hex(h.as_str().unwrap()))).collect();
    let quats = v["quats"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, q)| {
            let b: Vec<f64> =
                q["xyzw_bits"].as_array().unwrap().iter().map(|x| f64::from_bits(x.as_u64().unwrap())).collect();
            let code = u32::try_from(q["compressed"].as_u64().unwrap()).unwrap();
            (k.clone(), (quat_xyzw(b[0], b[1], b[2], b[3]), code))
        })
        .collect();
    Peer { packets, quats }
}

/// `a` and `b` are the same packet under header mask 0xF3.
fn same_packet(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.first().map(|h| h & 0xF3) == b.first().map(|h| h & 0xF3) && a.get(1..) == b.get(1..)
}

/// The commands of the script, as we build them: (case, message, CRTP protocol version).
fn our_commands(peer: &Peer) -> Vec<(&'static str, CrtpMessage, u32)> {
    let pos = Vec3::new(1.5, -2.25, 0.75);
    let tilted = peer.quat("tilted");
    vec![
        ("stop", CrtpMessage::Stop, 12),
        ("position", CrtpMessage::Position { pos_world: pos, yaw_deg: 45.0 }, 12),
        (
            "velocity_world",
            CrtpMessage::VelocityWorld { vel_world: Vec3::new(0.5, -0.25, 0.125), yaw_rate_dps: 30.0 },
            12,
        ),
        (
            "full_state",
            CrtpMessage::FullState {
                pos_world: pos,
                vel_world: Vec3::new(0.25, -0.5, 0.125),
                acc_world: Vec3::new(0.0, 0.5, -9.75),
                quat: tilted,
                rates_rps: Vec3::new(0.25, -0.5, 1.0),
            },
            12,
        ),
        ("notify_setpoint_stop", CrtpMessage::NotifySetpointsStop { remain_valid_ms: 250 }, 12),
        ("notify_setpoint_stop_default", CrtpMessage::NotifySetpointsStop { remain_valid_ms: 0 }, 12),
        (
            "takeoff",
            CrtpMessage::Takeoff {
                group_mask: 0b101,
                height_m: 1.0,
                yaw_rad: 0.5,
                use_current_yaw: false,
                duration_s: 2.5,
            },
            12,
        ),
        (
            "takeoff_current_yaw",
            CrtpMessage::Takeoff {
                group_mask: 0,
                height_m: 0.75,
                yaw_rad: 0.0,
                use_current_yaw: true,
                duration_s: 2.0,
            },
            12,
        ),
        (
            "land",
            CrtpMessage::Land { group_mask: 2, height_m: 0.0, yaw_rad: -1.25, use_current_yaw: false, duration_s: 3.0 },
            12,
        ),
        (
            "go_to_relative",
            CrtpMessage::GoTo {
                group_mask: 4,
                relative: true,
                linear: false,
                pos: Vec3::new(1.0, -0.5, 1.25),
                yaw_rad: 1.5,
                duration_s: 4.0,
            },
            12,
        ),
        (
            "go_to_linear",
            CrtpMessage::GoTo {
                group_mask: 0,
                relative: false,
                linear: true,
                pos: Vec3::new(-1.0, 0.5, 0.25),
                yaw_rad: -3.0,
                duration_s: 2.0,
            },
            12,
        ),
        ("high_level_stop", CrtpMessage::HighLevelStop { group_mask: 3 }, 12),
        ("high_level_stop_all", CrtpMessage::HighLevelStop { group_mask: 0 }, 12),
        ("extpos", CrtpMessage::ExtPosition { pos_world: pos }, 12),
        ("extpose", CrtpMessage::ExtPose { pos_world: pos, quat: tilted }, 12),
        ("arm", CrtpMessage::Arm(true), 12),
        ("disarm", CrtpMessage::Arm(false), 12),
        ("emergency_stop", CrtpMessage::EmergencyStop, 12),
        ("emergency_stop_watchdog", CrtpMessage::EmergencyStopWatchdog, 12),
        ("localization_emergency_stop", CrtpMessage::EmergencyStop, 12),
        ("localization_emergency_stop_watchdog", CrtpMessage::EmergencyStopWatchdog, 12),
        ("legacy_emergency_stop", CrtpMessage::EmergencyStop, 11),
        ("legacy_emergency_stop_watchdog", CrtpMessage::EmergencyStopWatchdog, 11),
        ("legacy_localization_emergency_stop", CrtpMessage::EmergencyStop, 11),
        ("legacy_arm", CrtpMessage::Arm(true), 11),
        ("legacy_disarm", CrtpMessage::Arm(false), 11),
        (
            "station_takeoff",
            CrtpMessage::Takeoff { group_mask: 0, height_m: 0.5, yaw_rad: 0.0, use_current_yaw: true, duration_s: 2.0 },
            12,
        ),
        (
            "station_land",
            CrtpMessage::Land { group_mask: 0, height_m: 0.0, yaw_rad: 0.0, use_current_yaw: true, duration_s: 3.0 },
            12,
        ),
        ("station_notify_stop", CrtpMessage::NotifySetpointsStop { remain_valid_ms: 100 }, 12),
    ]
}

/// `got` decoded from cflib equals what we meant: exactly, but for quaternions that travel
/// compressed (compare their codes) or as `f32` (compare within `f32` rounding).
fn same_command(meant: &CrtpMessage, got: &CrtpMessage) -> bool {
    match (meant, got) {
        (CrtpMessage::FullState { quat: q, .. }, CrtpMessage::FullState { quat: q2, .. }) => {
            let strip = |m: &CrtpMessage| match m {
                CrtpMessage::FullState { pos_world, vel_world, acc_world, rates_rps, .. } => {
                    (*pos_world, *vel_world, *acc_world, *rates_rps)
                }
                _ => unreachable!(),
            };
            strip(meant) == strip(got) && compress_quat(q) == compress_quat(q2)
        }
        (CrtpMessage::ExtPose { pos_world: p, quat: q }, CrtpMessage::ExtPose { pos_world: p2, quat: q2 }) => {
            p == p2 && q.angle_to(q2) < 1e-6
        }
        (a, b) => a == b,
    }
}

#[test]
fn our_packets_are_byte_equal_to_cflib_and_we_decode_cflib() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let peer = run_peer(&py);
    let commands = our_commands(&peer);
    let covered: Vec<&str> = commands.iter().map(|c| c.0).chain(["full_state_sub_mm"]).collect();
    for case in peer.packets.keys() {
        assert!(covered.contains(&case.as_str()), "cflib case {case} not compared");
    }
    for (case, msg, version) in &commands {
        let theirs = peer.packet(case);
        let ours = encode_for_protocol(msg, *version).unwrap();
        assert!(same_packet(&ours, theirs), "{case}: ours {ours:02x?}, cflib {theirs:02x?}");
        let decoded = decode(theirs).unwrap_or_else(|e| panic!("{case}: {e}"));
        assert!(same_command(msg, &decoded), "{case}: decoded {decoded:?}, meant {msg:?}");
        assert!(same_packet(&encode_for_protocol(&decoded, *version).unwrap(), theirs), "{case}: re-encoded");
    }
}

#[test]
fn below_a_millimetre_cflib_truncates_and_we_round() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let peer = run_peer(&py);
    let theirs = peer.packet("full_state_sub_mm");
    let meant = Vec3::new(0.0016, -0.0016, 1.2346);
    let msg = CrtpMessage::FullState {
        pos_world: meant,
        vel_world: Vec3::zeros(),
        acc_world: Vec3::zeros(),
        quat: UnitQuaternion::identity(),
        rates_rps: Vec3::zeros(),
    };
    let ours = encode(&msg).unwrap();
    let i16s = |p: &[u8]| -> Vec<i16> { (2..8).step_by(2).map(|o| i16::from_le_bytes([p[o], p[o + 1]])).collect() };
    assert_eq!(i16s(theirs), vec![1, -1, 1234], "int(): towards zero");
    assert_eq!(i16s(&ours), vec![2, -2, 1235], "nearest");
    assert_eq!(ours[8..], theirs[8..]);
    let CrtpMessage::FullState { pos_world, .. } = decode(theirs).unwrap() else { panic!() };
    assert!((pos_world - meant).amax() < 1e-3);
}

#[test]
fn our_compressed_quaternions_equal_cflibs() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let peer = run_peer(&py);
    assert!(peer.quats.len() >= 10);
    for (name, (q, theirs)) in &peer.quats {
        assert_eq!(compress_quat(q), *theirs, "{name}: ours {:#010x}, cflib {theirs:#010x}", compress_quat(q));
        // cflib's code decodes (as part of a full-state packet) and compresses back to itself.
        let mut p = vec![0x7C, 6];
        p.extend_from_slice(&[0; 18]);
        p.extend_from_slice(&theirs.to_le_bytes());
        p.extend_from_slice(&[0; 6]);
        let Ok(CrtpMessage::FullState { quat, .. }) = decode(&p) else { panic!("{name}: {:?}", decode(&p)) };
        assert_eq!(compress_quat(&quat), *theirs, "{name}");
        assert!(quat.angle_to(q) < 0.01, "{name}");
    }
}
