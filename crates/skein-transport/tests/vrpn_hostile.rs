//! `VrpnSource` against a server naming ever-new trackers and sensors, over loopback TCP: what
//! it keeps stays bounded, and the subscribed tracker's poses keep coming.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{
    io::{Read, Write},
    net::TcpListener,
    sync::{
        Arc,
        atomic::{AtomicU64, Ordering},
    },
    thread,
    time::{Duration, Instant},
};

use skein_mocap::{
    MocapError, MocapFrame, MocapSource, UpAxis,
    vrpn::{
        COOKIE_LEN, Cookie, Header, POS_QUAT_TYPE, PosQuat, SENDER_DESCRIPTION, TYPE_DESCRIPTION, encode_message,
        encode_name,
    },
};
use skein_transport::mocap::vrpn::{MAX_SENDERS, MAX_SENSORS, VrpnSource};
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

fn message(out: &mut Vec<u8>, sec: u32, sender: i32, msg_type: i32, payload: &[u8]) {
    let header = Header { sec, usec: 0, sender, msg_type, sequence: 0 };
    encode_message(&header, payload, out).unwrap();
}

fn pose(sensor: i32, x: f64) -> Vec<u8> {
    PosQuat::from_pose(sensor, &Vec3::new(x, 0.0, 1.0), &UnitQuaternion::identity()).encode().to_vec()
}

/// Sender 1 is `cf1`; senders 2.. are `t2`, `t3`, ... and every one reports; `cf1` reports
/// `sensors` distinct sensor ids, then sensor 0 once more at x = 0.7.
fn hostile_stream(senders: i32, sensors: i32) -> Vec<u8> {
    let mut out = Vec::new();
    message(&mut out, 1, 0, TYPE_DESCRIPTION, &encode_name(POS_QUAT_TYPE).unwrap());
    message(&mut out, 1, 1, SENDER_DESCRIPTION, &encode_name("cf1").unwrap());
    for id in 2..senders + 2 {
        message(&mut out, 2, id, SENDER_DESCRIPTION, &encode_name(&format!("t{id}")).unwrap());
        message(&mut out, 2, id, 0, &pose(0, 0.0));
    }
    for sensor in 1..=sensors {
        message(&mut out, 3 + sensor as u32, 1, 0, &pose(sensor, 0.1));
    }
    message(&mut out, 1_000_000, 1, 0, &pose(0, 0.7));
    out
}

/// Serve `stream` to one client, reading what it sends, then close.
fn serve(listener: TcpListener, stream: Vec<u8>) -> thread::JoinHandle<()> {
    thread::spawn(move || {
        let (mut s, _) = listener.accept().unwrap();
        s.write_all(&Cookie::CURRENT.encode().unwrap()).unwrap();
        let mut cookie = vec![0; COOKIE_LEN];
        s.read_exact(&mut cookie).unwrap();
        s.write_all(&stream).unwrap();
        // Read the client's descriptions, so that closing does not reset the connection.
        s.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
        let _ = s.read(&mut [0; 4096]);
    })
}

/// Poll until the server closes; the frames read.
fn drain(source: &mut VrpnSource) -> Vec<MocapFrame> {
    let (mut frames, deadline) = (Vec::new(), Instant::now() + Duration::from_secs(10));
    loop {
        match source.poll(&mut frames) {
            Ok(()) => assert!(Instant::now() < deadline, "source never closed"),
            Err(MocapError::Closed) => return frames,
            Err(e) => panic!("{e}"),
        }
        thread::sleep(Duration::from_millis(1));
    }
}

fn fly(trackers: &[&str], senders: i32, sensors: i32) -> (VrpnSource, Vec<MocapFrame>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let server = serve(listener, hostile_stream(senders, sensors));
    let clock: Arc<dyn Clock> = Arc::new(TickClock(AtomicU64::new(1)));
    let trackers = trackers.iter().map(|t| t.to_string()).collect();
    let mut source = VrpnSource::connect(&addr, trackers, UpAxis::Z, clock).unwrap();
    let frames = drain(&mut source);
    server.join().unwrap();
    (source, frames)
}

#[test]
fn thousands_of_new_sensors_and_trackers_leave_the_tables_bounded() {
    let (source, frames) = fly(&["cf1"], 3000, 5000);
    let (senders, bodies) = source.known();
    assert_eq!(senders, 1, "only the subscribed tracker is kept");
    assert_eq!(bodies, MAX_SENSORS + 1, "cf1's sensors up to the cap, and sensor 0");
    let stats = source.stats();
    assert_eq!(stats.capped, 5000 - MAX_SENSORS as u64, "{stats:?}");
    assert_eq!(source.health().capped, stats.capped);
    let last = frames.last().unwrap();
    assert_eq!(last.bodies[0].name.as_ref(), "cf1");
    assert!((last.bodies[0].pos_world.x - 0.7).abs() < 1e-12, "cf1 still flies");
}

#[test]
fn subscribing_to_every_tracker_keeps_at_most_max_senders() {
    let (source, frames) = fly(&[], 3000, 10);
    let (senders, bodies) = source.known();
    assert_eq!(senders, MAX_SENDERS, "cf1 and the first t*");
    assert_eq!(bodies, MAX_SENDERS - 1 + 11, "each t* sensor 0, and cf1's 0 to 10");
    assert_eq!(source.stats().capped, 3000 - (MAX_SENDERS as u64 - 1));
    assert!(frames.iter().any(|f| f.bodies.iter().any(|b| b.name.as_ref() == "cf1" && b.pos_world.x > 0.6)));
}
