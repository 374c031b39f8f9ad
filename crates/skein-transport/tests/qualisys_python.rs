//! Our QTM RT encoder read by a decoder no one here wrote: PyPI `qtm-rt` (Qualisys' Python SDK,
//! installed into `target/pyenv` by `tests/run.sh`) runs its own client against a loopback server
//! that answers with packets built by our encoder (`tests/python/qtm_stream.py`). Its decoded
//! names and 6D / 6D residual bodies must equal what we encoded, to the bit of each `f32`; the commands
//! qtm-rt builds are read by our decoder on the way.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{
    io::{Read, Write},
    net::TcpListener,
    path::{Path, PathBuf},
    process::{Command, Stdio},
    thread,
    time::{Duration, Instant},
};

use serde_json::Value;
use skein_mocap::qualisys::{
    Body6d, Body6dResidual, ClientCommand, Component, DataPacket, Packet, SixD, SixDResidual, StreamRate, WELCOME,
    decode_packet, parse_command, six_d_parameters_xml,
};
use skein_types::{UnitQuaternion, Vec3};

const NAMES: [&str; 3] = ["cf1", "R&D <2>", "ghost"];
const FRAMES: u32 = 4;

/// `SKEIN_PYTHON`, else the venv `tests/run.sh` makes.
fn python() -> Option<PathBuf> {
    let env = std::env::var_os("SKEIN_PYTHON").map(PathBuf::from).filter(|p| p.exists());
    env.or_else(|| {
        Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/pyenv/bin/python")).filter(|p| p.exists())
    })
}

fn packet(k: u32) -> DataPacket {
    let f = f64::from(k);
    let q = UnitQuaternion::from_euler_angles(0.1 * f, -0.2, 0.3 * f);
    let cf1 = Body6d::from_pose(&Vec3::new(1.234_567 * f, -0.5, 0.75), &q);
    let two = Body6d::from_pose(&Vec3::new(-2.0, 3.0 + 0.001 * f, 0.1), &q.inverse());
    let bodies = vec![cf1, two, Body6d::UNTRACKED];
    let residual = bodies.iter().zip([0.25, 1.5, f32::NAN]).map(|(b, r)| Body6dResidual { body: *b, residual: r });
    DataPacket {
        timestamp_us: 10_000 * u64::from(k),
        frame_number: 100 + k,
        components: vec![
            Component::SixD(SixD { drop_rate_2d: 3, out_of_sync_2d: 4, bodies: bodies.clone() }),
            Component::SixDResidual(SixDResidual { drop_rate_2d: 5, out_of_sync_2d: 6, bodies: residual.collect() }),
        ],
    }
}

/// Serve one qtm-rt client: every command it sends is decoded by our decoder.
fn serve(listener: TcpListener) {
    let (mut stream, _) = listener.accept().unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut buf = Vec::new();
    let mut next_command = |stream: &mut std::net::TcpStream| loop {
        if let Some((p, used)) = decode_packet(&buf).unwrap() {
            buf.drain(..used);
            let Packet::Command(c) = p else { panic!("qtm-rt sent {p:?}") };
            return parse_command(&c);
        }
        let mut chunk = [0; 512];
        let n = stream.read(&mut chunk).unwrap();
        assert!(n > 0, "qtm-rt closed early");
        buf.extend_from_slice(&chunk[..n]);
    };
    let send = |stream: &mut std::net::TcpStream, p: Packet| stream.write_all(&p.to_bytes().unwrap()).unwrap();
    send(&mut stream, Packet::Command(WELCOME.into()));
    assert_eq!(next_command(&mut stream), ClientCommand::Version(1, 25));
    send(&mut stream, Packet::Command("Version set to 1.25".into()));
    assert_eq!(next_command(&mut stream), ClientCommand::GetParameters(vec!["6d".into()]));
    send(&mut stream, Packet::Xml(six_d_parameters_xml((1, 25), &NAMES)));
    let components = vec!["6d".to_string(), "6dres".to_string()];
    assert_eq!(
        next_command(&mut stream),
        ClientCommand::StreamFrames { rate: Some(StreamRate::AllFrames), components }
    );
    for k in 1..=FRAMES {
        send(&mut stream, Packet::Data(packet(k)));
    }
    let mut rest = Vec::new();
    let _ = stream.read_to_end(&mut rest); // until qtm-rt disconnects
}

/// `v` (an `f32` we encoded) as qtm-rt printed it: the same `f32` (Python prints the exact
/// double; serde_json may read it back 1 ulp off in f64, never in f32), or null for NaN.
fn check(json: &Value, v: f32, what: &str) {
    match json.as_f64() {
        Some(x) => assert_eq!((x as f32).to_bits(), v.to_bits(), "{what}: {x} vs {v}"),
        None => assert!(json.is_null() && v.is_nan(), "{what}: {json} vs {v}"),
    }
}

fn check_body(row: &Value, b: &Body6d, residual: Option<f32>, what: &str) {
    let row = row.as_array().unwrap();
    let expected: Vec<f32> = b.position_mm.iter().chain(&b.rotation).copied().chain(residual).collect();
    assert_eq!(row.len(), expected.len(), "{what}");
    for (i, (j, v)) in row.iter().zip(expected).enumerate() {
        check(j, v, &format!("{what}[{i}]"));
    }
}

#[test]
fn qtm_rt_decodes_what_we_encode() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let server = thread::spawn(move || serve(listener));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/qtm_stream.py");
    let mut child = Command::new(&py)
        .arg(&script)
        .args([port.to_string(), FRAMES.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python runs");
    let deadline = Instant::now() + Duration::from_secs(20);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            child.kill().unwrap();
            panic!("qtm-rt peer timed out");
        }
        thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "qtm-rt peer failed: {}", String::from_utf8_lossy(&out.stderr));
    server.join().unwrap();

    let got: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(got["names"], serde_json::json!(NAMES));
    let frames = got["frames"].as_array().unwrap();
    assert_eq!(frames.len(), FRAMES as usize);
    for (k, frame) in (1..=FRAMES).zip(frames) {
        let p = packet(k);
        assert_eq!(frame["frame"], p.frame_number);
        assert_eq!(frame["timestamp"], p.timestamp_us);
        let [Component::SixD(six_d), Component::SixDResidual(res)] = &p.components[..] else { unreachable!() };
        assert_eq!(frame["six_d"], serde_json::json!([3, 3, 4]));
        assert_eq!(frame["residual"], serde_json::json!([3, 5, 6]));
        for (i, b) in six_d.bodies.iter().enumerate() {
            check_body(&frame["bodies"][i], b, None, &format!("frame {k} body {i}"));
        }
        for (i, b) in res.bodies.iter().enumerate() {
            check_body(&frame["residual_bodies"][i], &b.body, Some(b.residual), &format!("frame {k} res {i}"));
        }
    }
}
