//! `VrpnSource` against a VRPN server written here with our encoder, over loopback TCP (no VRPN
//! peer is installable here; the encoder is checked against a hand-made fixture from vrpn's
//! source in skein-mocap's `vrpn_fixture.rs`): cookies, descriptions, poses grouped by server
//! timestamp, unsubscribed trackers and other types skipped, bad messages counted, refusals.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{
    collections::BTreeMap,
    io::{Read, Write},
    net::{TcpListener, TcpStream},
    sync::{
        Arc,
        atomic::{AtomicU64, Ordering},
    },
    thread,
    time::{Duration, Instant},
};

use skein_mocap::{
    MocapError, MocapFrame, MocapSource, MocapTimeline, TimelineConfig, UpAxis,
    vrpn::{
        COOKIE_LEN, Cookie, Header, POS_QUAT_TYPE, PosQuat, SENDER_DESCRIPTION, TYPE_DESCRIPTION, decode_message,
        decode_name, encode_message, encode_name,
    },
};
use skein_transport::mocap::vrpn::{VrpnError, VrpnSource};
use skein_types::{BoxFuture, Clock, UnitQuaternion, Vec3};

struct TickClock(AtomicU64);

impl Clock for TickClock {
    fn now_ns(&self) -> u64 {
        self.0.fetch_add(1000, Ordering::SeqCst)
    }
    fn sleep_until(&self, _t_ns: u64) -> BoxFuture<'_, ()> {
        Box::pin(std::future::ready(()))
    }
}

fn clock() -> Arc<dyn Clock> {
    Arc::new(TickClock(AtomicU64::new(5_000_000_000)))
}

fn listen() -> (TcpListener, String) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    (listener, addr)
}

fn accept(listener: &TcpListener) -> TcpStream {
    let (stream, _) = listener.accept().unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    stream
}

/// Read the client's cookie and its `count` descriptions (its trackers, the pose type). A
/// server must read them: closing on unread bytes resets the connection.
fn read_client_hello(stream: &mut TcpStream, count: usize) -> Vec<(i32, i32, String)> {
    let mut buf = vec![0; COOKIE_LEN];
    stream.read_exact(&mut buf).unwrap();
    assert_eq!(Cookie::decode(&buf), Ok(Cookie::CURRENT));
    let (mut got, mut buf) = (Vec::new(), Vec::new());
    while got.len() < count {
        if let Some((m, used)) = decode_message(&buf).unwrap() {
            buf.drain(..used);
            got.push((m.header.msg_type, m.header.sender, decode_name(&m.payload).unwrap()));
            continue;
        }
        let mut chunk = [0; 256];
        let n = stream.read(&mut chunk).unwrap();
        assert!(n > 0);
        buf.extend_from_slice(&chunk[..n]);
    }
    got
}

fn message(out: &mut Vec<u8>, sec: u32, sender: i32, msg_type: i32, payload: &[u8]) {
    let header = Header { sec, usec: 500, sender, msg_type, sequence: out.len() as u32 };
    encode_message(&header, payload, out).unwrap();
}

fn yaw(deg: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vec3::z_axis(), deg.to_radians())
}

/// What a server with trackers `Tracker0`, `cf1` and `cf2` sends over three frames.
fn server_stream() -> Vec<u8> {
    let mut out = Vec::new();
    for (id, name) in [(0, "VRPN Control"), (1, "Tracker0"), (2, "cf1"), (3, "cf2")] {
        message(&mut out, 1000, id, SENDER_DESCRIPTION, &encode_name(name).unwrap());
    }
    let types = [
        "VRPN_Connection_Got_First_Connection",
        "VRPN_Connection_Got_Connection",
        "VRPN_Connection_Dropped_Connection",
    ];
    for (id, name) in types.iter().chain(&[POS_QUAT_TYPE, "vrpn_Tracker Velocity"]).enumerate() {
        message(&mut out, 1000, id as i32 + 1, TYPE_DESCRIPTION, &encode_name(name).unwrap());
    }
    let (pos_quat, velocity) = (4, 5);
    for k in 1..=3u32 {
        let sec = 1000 + k;
        let x = 0.1 * f64::from(k);
        let cf1 = PosQuat::from_pose(0, &Vec3::new(x, 0.0, 1.0), &yaw(30.0));
        message(&mut out, sec, 2, pos_quat, &cf1.encode());
        if k == 2 {
            message(&mut out, sec, 3, pos_quat, &[0; 56]); // too short: counted, dropped
        } else {
            message(&mut out, sec, 3, pos_quat, &PosQuat::from_pose(0, &Vec3::new(0.0, x, 1.0), &yaw(0.0)).encode());
        }
        message(&mut out, sec, 1, pos_quat, &PosQuat::from_pose(0, &Vec3::zeros(), &yaw(0.0)).encode());
        message(&mut out, sec, 2, velocity, &[0; 64]);
        if k == 3 {
            let nan = PosQuat { sensor: 1, pos: [f64::NAN; 3], quat_xyzw: [0.0, 0.0, 0.0, 1.0] };
            message(&mut out, sec, 2, pos_quat, &nan.encode());
        }
    }
    out
}

/// Serve one client that names `trackers`.
fn serve(listener: TcpListener, trackers: &'static [&'static str]) -> thread::JoinHandle<()> {
    thread::spawn(move || {
        let mut stream = accept(&listener);
        stream.write_all(&Cookie::CURRENT.encode().unwrap()).unwrap();
        let hello = read_client_hello(&mut stream, trackers.len() + 1);
        let mut expected: Vec<_> =
            trackers.iter().enumerate().map(|(id, n)| (SENDER_DESCRIPTION, id as i32, n.to_string())).collect();
        expected.push((TYPE_DESCRIPTION, 0, POS_QUAT_TYPE.to_string()));
        assert_eq!(hello, expected);
        for (i, chunk) in server_stream().chunks(5).enumerate() {
            stream.write_all(chunk).unwrap();
            if i % 20 == 0 {
                thread::sleep(Duration::from_millis(1));
            }
        }
    })
}

fn drain(source: &mut VrpnSource) -> Vec<MocapFrame> {
    let (mut frames, deadline) = (Vec::new(), Instant::now() + Duration::from_secs(5));
    loop {
        match source.poll(&mut frames) {
            Ok(()) => assert!(Instant::now() < deadline, "source never closed"),
            Err(MocapError::Closed) => return frames,
            Err(e) => panic!("{e}"),
        }
        thread::sleep(Duration::from_millis(1));
    }
}

/// Bodies by frame number (a frame cut by a poll shows up twice with the same number).
fn by_frame(frames: &[MocapFrame]) -> BTreeMap<u64, Vec<(String, Vec3, bool)>> {
    let mut out: BTreeMap<u64, Vec<_>> = BTreeMap::new();
    for f in frames {
        out.entry(f.frame_number)
            .or_default()
            .extend(f.bodies.iter().map(|b| (b.name.to_string(), b.pos_world, b.tracked)));
    }
    out
}

#[test]
fn streams_tracker_poses_over_loopback() {
    let (listener, addr) = listen();
    let server = serve(listener, &["cf1", "cf2"]);
    let trackers = vec!["cf1@mocap-host".to_string(), "cf2".to_string()];
    let mut source = VrpnSource::connect(&addr, trackers, UpAxis::Z, clock()).unwrap();
    let frames = drain(&mut source);
    server.join().unwrap();

    let bodies = by_frame(&frames);
    assert_eq!(bodies.keys().copied().collect::<Vec<_>>(), [1, 2, 3]);
    let names = |k: u64| bodies[&k].iter().map(|(n, _, _)| n.as_str()).collect::<Vec<_>>();
    assert_eq!((names(1), names(2), names(3)), (vec!["cf1", "cf2"], vec!["cf1"], vec!["cf1", "cf2", "cf1:1"]));
    for (k, list) in &bodies {
        let x = 0.1 * *k as f64;
        assert!((list[0].1 - Vec3::new(x, 0.0, 1.0)).norm() < 1e-12);
        assert!(list[0].2);
    }
    assert!(!bodies[&3][2].2, "a NaN pose is not tracked");
    let q = frames[0].bodies[0].quat_world_body;
    assert!(q.angle_to(&yaw(30.0)) < 1e-12);
    // The server's timeval (1000 + k s, 500 us) is each frame's capture time on its clock.
    for f in &frames {
        assert_eq!(f.t_source_ns, Some((1000 + f.frame_number) * 1_000_000_000 + 500_000), "frame {}", f.frame_number);
    }
    let stats = source.stats();
    assert_eq!((stats.reports, stats.bad_messages, stats.resyncs), (6, 1, 0));
    assert_eq!(stats.frames, frames.len() as u64);
}

#[test]
fn frames_cut_by_a_poll_pass_a_timeline_as_parts_of_one_frame() {
    let (listener, addr) = listen();
    let server = thread::spawn(move || {
        let mut stream = accept(&listener);
        stream.write_all(&Cookie::CURRENT.encode().unwrap()).unwrap();
        read_client_hello(&mut stream, 2);
        let mut hello = Vec::new();
        for (id, name) in [(0, "cf1"), (1, "cf2")] {
            message(&mut hello, 1000, id, SENDER_DESCRIPTION, &encode_name(name).unwrap());
        }
        message(&mut hello, 1000, 7, TYPE_DESCRIPTION, &encode_name(POS_QUAT_TYPE).unwrap());
        stream.write_all(&hello).unwrap();
        for k in 1..=3u32 {
            // Each frame's two reports 50 ms apart: the client reads them in different polls.
            for id in [0, 1] {
                let mut report = Vec::new();
                let pose = PosQuat::from_pose(0, &Vec3::new(f64::from(k), f64::from(id), 1.0), &yaw(0.0));
                message(&mut report, 1000 + k, id, 7, &pose.encode());
                stream.write_all(&report).unwrap();
                thread::sleep(Duration::from_millis(50));
            }
        }
    });
    let mut source = VrpnSource::connect(&addr, vec!["cf1".into(), "cf2".into()], UpAxis::Z, clock()).unwrap();
    let frames = drain(&mut source);
    server.join().unwrap();
    let parts: Vec<_> = frames.iter().map(|f| (f.frame_number, f.bodies.len())).collect();
    assert_eq!(parts, [(1, 1), (1, 1), (2, 1), (2, 1), (3, 1), (3, 1)], "every frame cut in two");
    // Three seconds of source time in 300 ms of arrivals: a burst, not a clock jump.
    let cfg = TimelineConfig { jump_ns: 10_000_000_000, ..TimelineConfig::default() };
    let mut timeline = MocapTimeline::new(cfg);
    let mut out = Vec::new();
    for f in frames.iter().cloned() {
        let now = f.t_ns;
        timeline.push(f);
        timeline.release(now, &mut out);
    }
    let released: Vec<MocapFrame> = out.iter().map(|t| t.frame.clone()).collect();
    assert_eq!(released, frames, "both parts of each frame released, in order");
    assert!(out.chunks(2).all(|p| p[0].t_capture_ns == p[1].t_capture_ns), "one capture time per frame");
    let stats = timeline.stats();
    assert_eq!((stats.continuations, stats.duplicates, stats.late), (3, 0, 0));
}

#[test]
fn every_tracker_is_read_when_none_is_named_and_axes_are_converted() {
    let (listener, addr) = listen();
    let server = serve(listener, &[]);
    let mut source = VrpnSource::connect(&addr, Vec::new(), UpAxis::Y, clock()).unwrap();
    let frames = drain(&mut source);
    server.join().unwrap();
    let bodies = by_frame(&frames);
    let names: Vec<&str> = bodies[&1].iter().map(|(n, _, _)| n.as_str()).collect();
    assert_eq!(names, ["cf1", "cf2", "Tracker0"]);
    // y-up (x, y, z) is z-up (x, -z, y): cf1 at (0.1, 0, 1) in the tracker's frame.
    assert!((bodies[&1][0].1 - Vec3::new(0.1, -1.0, 0.0)).norm() < 1e-12);
}

#[test]
fn incompatible_or_silent_servers_are_refused_in_time() {
    let (listener, addr) = listen();
    let server = thread::spawn(move || {
        let mut old = accept(&listener);
        old.write_all(b"vrpn: ver. 06.00  0\0\0\0\0\0").unwrap();
        let mut http = accept(&listener);
        http.write_all(b"HTTP/1.1 400 Bad Request\r\n\r\n").unwrap();
        let silent = accept(&listener);
        thread::sleep(Duration::from_millis(600));
        drop((old, http, silent));
    });
    let connect = || VrpnSource::connect_timeout(&addr, Vec::new(), UpAxis::Z, clock(), Duration::from_millis(300));
    assert!(matches!(connect().unwrap_err(), VrpnError::Protocol(m) if m.contains("06.00")));
    assert!(matches!(connect().unwrap_err(), VrpnError::Protocol(m) if m.contains("bad cookie")));
    let started = Instant::now();
    assert!(matches!(connect().unwrap_err(), VrpnError::Timeout(_)));
    assert!(started.elapsed() < Duration::from_secs(2));
    server.join().unwrap();
}
