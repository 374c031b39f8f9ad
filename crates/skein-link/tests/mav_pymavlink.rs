//! Interop with pymavlink (a real third-party MAVLink peer) over loopback UDP: it decodes our
//! frames (checking CRC, CRC_EXTRA and signatures) and reports the fields back as JSON; we
//! decode its telemetry. Plain and signed links. Every socket read has a timeout.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Read;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::Value;
use skein_link::mav::{
    Autopilot, Endpoint, MavCmd, MavCodec, MavError, MavMessage, MavResult, VehicleReport, command_long, enu_to_ned,
    enu_yaw_to_ned, heartbeat_gcs, odometry, quat_enu_flu_to_ned_frd, quat_to_wxyz, setpoint_local_ned, vehicle_report,
};
use skein_types::{Setpoint, State, UnitQuaternion, Vec3};

const KEY: [u8; 32] = *b"skein-test-key-0123456789abcdef!";

fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SKEIN_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/pyenv/bin/python");
    venv.exists().then_some(venv)
}

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

struct Peer {
    child: Child,
    sock: UdpSocket,
}

impl Peer {
    fn spawn(py: &Path, args: &[&str]) -> Peer {
        let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let port = sock.local_addr().unwrap().port().to_string();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/mav_peer.py");
        let child = Command::new(py)
            .arg(script)
            .arg(args[0])
            .arg(&port)
            .args(&args[1..])
            .env("MAVLINK20", "1")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("python starts");
        Peer { child, sock }
    }

    /// Receive `n` datagrams (5 s timeout each); returns them and the peer's address.
    fn recv(&mut self, n: usize) -> (Vec<Vec<u8>>, SocketAddr) {
        let mut out = Vec::new();
        let mut from = None;
        let mut buf = [0u8; 2048];
        while out.len() < n {
            match self.sock.recv_from(&mut buf) {
                Ok((len, addr)) => {
                    out.push(buf[..len].to_vec());
                    from = Some(addr);
                }
                Err(e) => {
                    let _ = self.child.kill();
                    let (_, err) = self.finish_output();
                    panic!("no datagram from pymavlink ({e}); its stderr:\n{err}");
                }
            }
        }
        (out, from.unwrap())
    }

    fn finish_output(&mut self) -> (String, String) {
        let deadline = Instant::now() + Duration::from_secs(15);
        while self.child.try_wait().ok().flatten().is_none() {
            if Instant::now() > deadline {
                let _ = self.child.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.wait();
        let (mut out, mut err) = (String::new(), String::new());
        if let Some(s) = self.child.stdout.as_mut() {
            let _ = s.read_to_string(&mut out);
        }
        if let Some(s) = self.child.stderr.as_mut() {
            let _ = s.read_to_string(&mut err);
        }
        (out, err)
    }

    fn report(&mut self) -> Value {
        let (out, err) = self.finish_output();
        serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("bad JSON from pymavlink ({e}): {out}\n{err}"))
    }
}

fn sample_setpoint() -> Setpoint {
    Setpoint::new(Vec3::new(1.0, 2.0, 3.0), Vec3::new(0.5, -0.5, 0.25), Vec3::new(0.1, 0.2, -0.3), 0.4).unwrap()
}

fn our_messages() -> Vec<MavMessage> {
    let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
    vec![
        heartbeat_gcs(),
        setpoint_local_ned(&sample_setpoint(), Endpoint::autopilot(1), 4321),
        odometry(Vec3::new(-1.0, 4.0, 1.5), q, Some(Vec3::new(0.2, 0.1, 0.0)), 987_654),
        command_long(Endpoint::autopilot(1), MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0),
    ]
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn near(v: &Value, want: f64) {
    assert!((f(v) - want).abs() < 1e-5, "{v} != {want}");
}

/// What pymavlink decoded from our four messages.
fn check_pymavlink_view(got: &Value, signed: bool) {
    let hb = &got["HEARTBEAT"];
    assert_eq!(hb["type"], 6);
    assert_eq!(hb["autopilot"], 8);
    assert_eq!(hb["_src"], serde_json::json!([255, 190]));
    let sp = &got["SET_POSITION_TARGET_LOCAL_NED"];
    let s = sample_setpoint();
    let (p, v, a) = (enu_to_ned(s.pos_world()), enu_to_ned(s.vel_world()), enu_to_ned(s.acc_world()));
    for (k, want) in [("x", p.x), ("y", p.y), ("z", p.z), ("vx", v.x), ("vy", v.y), ("vz", v.z)] {
        near(&sp[k], want);
    }
    for (k, want) in [("afx", a.x), ("afy", a.y), ("afz", a.z), ("yaw", enu_yaw_to_ned(0.4))] {
        near(&sp[k], want);
    }
    assert_eq!(sp["type_mask"], 0x0800);
    assert_eq!(sp["coordinate_frame"], 1);
    assert_eq!((sp["target_system"].clone(), sp["target_component"].clone()), (1.into(), 1.into()));
    assert_eq!(sp["time_boot_ms"], 4321);
    let od = &got["ODOMETRY"];
    let pn = enu_to_ned(Vec3::new(-1.0, 4.0, 1.5));
    near(&od["x"], pn.x);
    near(&od["y"], pn.y);
    near(&od["z"], pn.z);
    let q = quat_to_wxyz(&quat_enu_flu_to_ned_frd(&UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3)));
    for (i, want) in q.iter().enumerate() {
        near(&od["q"][i], *want);
    }
    assert_eq!(od["frame_id"], 20, "MAV_FRAME_LOCAL_FRD");
    assert_eq!(od["child_frame_id"], 12, "MAV_FRAME_BODY_FRD");
    assert_eq!(od["estimator_type"], 6, "MOCAP");
    assert_eq!(od["pose_covariance"][0], "NaN");
    assert_eq!(od["time_usec"], 987_654);
    let cl = &got["COMMAND_LONG"];
    assert_eq!(cl["command"], 176);
    near(&cl["param1"], 1.0);
    near(&cl["param2"], 6.0);
    assert_eq!(cl["target_system"], 1);
    for m in ["HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED", "ODOMETRY", "COMMAND_LONG"] {
        assert_eq!(got[m]["_signed"], signed, "{m}");
    }
}

/// Our view of pymavlink's four telemetry messages.
fn check_our_view(msgs: &[MavMessage]) {
    let reports: Vec<VehicleReport> = msgs.iter().filter_map(vehicle_report).collect();
    assert_eq!(
        reports,
        vec![
            VehicleReport::Heartbeat {
                autopilot: Autopilot::Px4,
                armed: true,
                custom_mode: 6 << 16,
                offboard_or_guided: true
            },
            VehicleReport::LocalPosition {
                state: State { pos_world: Vec3::new(2.0, 1.0, 3.0), vel_world: Vec3::new(-0.25, 0.5, -0.125) },
                time_boot_ms: 1234
            },
            VehicleReport::CommandAck { command: MavCmd::MAV_CMD_DO_SET_MODE, result: MavResult::MAV_RESULT_ACCEPTED },
            VehicleReport::Battery { volts: 12.345, remaining_pct: Some(77) },
        ]
    );
}

#[test]
fn pymavlink_plain_link_both_ways() {
    let Some(py) = python() else {
        println!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let mut peer = Peer::spawn(&py, &["plain"]);
    let (datagrams, from) = peer.recv(4);
    let mut codec = MavCodec::new(Endpoint::GCS, None);
    let mut msgs = Vec::new();
    for d in &datagrams {
        for r in codec.decode_datagram(d) {
            let (h, m) = r.expect("pymavlink frame decodes");
            assert_eq!((h.system_id, h.component_id), (1, 1));
            msgs.push(m);
        }
    }
    check_our_view(&msgs);
    for m in our_messages() {
        peer.sock.send_to(&codec.encode(&m, now_ns()).unwrap(), from).unwrap();
    }
    let view = peer.report();
    check_pymavlink_view(&view["got"], false);
    assert_eq!(view["bad_data"], 0);
}

#[test]
fn pymavlink_signed_link_both_ways() {
    let Some(py) = python() else {
        println!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let key_hex: String = KEY.iter().map(|b| format!("{b:02x}")).collect();
    let mut peer = Peer::spawn(&py, &["signed", &key_hex]);
    let (datagrams, from) = peer.recv(4);

    // Wrong key: every frame refused. Right key: accepted. The same frames again: replays.
    let mut wrong = MavCodec::new(Endpoint::GCS, Some([0x55; 32]));
    let mut right = MavCodec::new(Endpoint::GCS, Some(KEY));
    let mut msgs = Vec::new();
    for d in &datagrams {
        assert_eq!(d[2] & 1, 1, "pymavlink signs");
        assert_eq!(d[d.len() - 13], 5, "its link id");
        assert_eq!(wrong.decode_datagram(d), vec![Err(MavError::BadSignature)]);
        for r in right.decode_datagram(d) {
            msgs.push(r.expect("signed pymavlink frame accepted").1);
        }
    }
    check_our_view(&msgs);
    for d in &datagrams {
        assert!(matches!(right.decode_datagram(d)[..], [Err(MavError::Replay { .. })]));
    }

    // To pymavlink: a frame signed with the wrong key, an unsigned one, then our signed four.
    let t = now_ns();
    let mut bad_tx = MavCodec::new(Endpoint::GCS, Some([0x55; 32])).with_link_id(9);
    let mut plain_tx = MavCodec::new(Endpoint::GCS, None);
    peer.sock.send_to(&bad_tx.encode(&heartbeat_gcs(), t).unwrap(), from).unwrap();
    peer.sock.send_to(&plain_tx.encode(&heartbeat_gcs(), t).unwrap(), from).unwrap();
    let mut tx = MavCodec::new(Endpoint::GCS, Some(KEY)).with_link_id(3);
    for m in our_messages() {
        peer.sock.send_to(&tx.encode(&m, t + 1_000_000).unwrap(), from).unwrap();
    }
    let view = peer.report();
    check_pymavlink_view(&view["got"], true);
    assert_eq!(view["got"]["HEARTBEAT"]["_link_id"], 3);
    assert_eq!(view["goodsig"], 4);
    assert_eq!(view["badsig"], 1);
    assert_eq!(view["bad_data"], 2, "wrong key and unsigned refused");
}
