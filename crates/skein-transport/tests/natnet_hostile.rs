//! The NatNet client against strangers on the network (loopback, real sockets, the real codec):
//! datagrams from anyone but the server are dropped and counted before they are read, a server
//! info after the handshake is ignored (even from the server), frames come from one address of
//! the server, and what does not decode is counted and told, while frames keep flowing.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use skein_mocap::natnet::{
    self, ConnectionInfo, FrameOfData, Message, ModelDef, RigidBodyData, RigidBodyDescription, Sender, ServerInfo,
    Version,
};
use skein_mocap::{MocapFrame, MocapSource, UpAxis};
use skein_sitl::natnet_server::{DataTarget, NatNetServer};
use skein_transport::mocap::natnet::{NatNetConfig, NatNetSource};
use skein_types::{BoxFuture, Clock, UnitQuaternion, Vec3};

const V: Version = Version::V4_1;

#[derive(Default)]
struct ManualClock(AtomicU64);

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.0.load(Ordering::SeqCst)
    }
    fn sleep_until(&self, t_ns: u64) -> BoxFuture<'_, ()> {
        self.0.fetch_max(t_ns, Ordering::SeqCst);
        Box::pin(std::future::ready(()))
    }
}

fn loopback() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

fn config(server: SocketAddr, multicast: bool) -> NatNetConfig {
    NatNetConfig {
        server: server.ip(),
        local: Ipv4Addr::LOCALHOST.into(),
        multicast,
        command_port: server.port(),
        up: UpAxis::Z,
        timeout: Duration::from_secs(2),
        ..NatNetConfig::default()
    }
}

fn server_info(v: Version) -> Vec<u8> {
    let connection = ConnectionInfo {
        clock_frequency: 10_000_000,
        data_port: natnet::DEFAULT_DATA_PORT,
        multicast: false,
        multicast_group: natnet::DEFAULT_MULTICAST_GROUP,
    };
    let sender = Sender { name: "Motive".into(), version: [3, 1, 0, 0], natnet_version: v };
    natnet::encode(&Message::ServerInfo(ServerInfo { sender, connection: Some(connection) }), v).unwrap()
}

/// A frame of body 1 at (x, 0, 1).
fn frame(n: i32, x: f64) -> Vec<u8> {
    let body = RigidBodyData::from_pose(1, &Vec3::new(x, 0.0, 1.0), &UnitQuaternion::identity(), true);
    let f = FrameOfData { frame_number: n, rigid_bodies: vec![body], ..FrameOfData::default() };
    natnet::encode(&Message::FrameOfData(f), V).unwrap()
}

/// A server written here with the real codec: answers the handshake (NatNet 4.1, unicast, one
/// body `cf1` with id 1), then hands its socket and the client's address back to the test.
fn fake_motive() -> (SocketAddr, JoinHandle<(UdpSocket, SocketAddr)>) {
    let socket = UdpSocket::bind(loopback()).unwrap();
    socket.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
    let addr = socket.local_addr().unwrap();
    let handle = std::thread::spawn(move || {
        let mut buf = vec![0u8; 65_536];
        loop {
            let (n, from) = socket.recv_from(&mut buf).unwrap();
            match natnet::decode(&buf[..n], V).unwrap() {
                Message::Connect(_) => {
                    socket.send_to(&server_info(V), from).unwrap();
                }
                Message::RequestModelDef => {
                    let cf1 = RigidBodyDescription {
                        name: "cf1".into(),
                        id: 1,
                        parent_id: -1,
                        offset: [0.0; 3],
                        orientation: natnet::IDENTITY_XYZW,
                        markers: Vec::new(),
                    };
                    let def = natnet::encode(&Message::ModelDef(ModelDef::rigid_bodies(vec![cf1])), V).unwrap();
                    socket.send_to(&def, from).unwrap();
                    return (socket, from);
                }
                _ => {}
            }
        }
    });
    (addr, handle)
}

/// Polls for about 100 ms of wall time (the source must never fail); the frames read.
fn drain(source: &mut NatNetSource, clock: &ManualClock) -> Vec<MocapFrame> {
    let mut out = Vec::new();
    let until = Instant::now() + Duration::from_millis(100);
    while Instant::now() < until {
        clock.0.fetch_add(1_000_000, Ordering::SeqCst);
        source.poll(&mut out).expect("a NatNet source never fails on what arrives");
        std::thread::sleep(Duration::from_millis(2));
    }
    out
}

#[test]
fn server_infos_after_the_handshake_and_strangers_datagrams_change_nothing() {
    let (addr, motive) = fake_motive();
    let clock = Arc::new(ManualClock::default());
    let mut source = NatNetSource::connect(config(addr, false), clock.clone()).unwrap();
    let (server, client) = motive.join().unwrap();
    let stranger = UdpSocket::bind(loopback()).unwrap();
    // A stranger's server infos: 2.9 used to abort the flight, 3.0 to stop every frame decoding.
    stranger.send_to(&server_info(Version::new(2, 9)), client).unwrap();
    stranger.send_to(&server_info(Version::V3_0), client).unwrap();
    // Its frame, putting the body 9 m away.
    stranger.send_to(&frame(1000, 9.0), client).unwrap();
    // The server itself says 3.0 after the handshake: ignored too.
    server.send_to(&server_info(Version::V3_0), client).unwrap();
    for n in 0..5 {
        server.send_to(&frame(n, 0.5), client).unwrap();
    }
    let frames = drain(&mut source, &clock);
    let xs: Vec<f64> = frames.iter().flat_map(|f| f.bodies.iter().map(|b| b.pos_world.x)).collect();
    assert_eq!(xs.len(), 5, "{xs:?}");
    assert!(xs.iter().all(|x| (x - 0.5).abs() < 1e-6), "{xs:?}");
    assert_eq!(source.version(), V);
    let s = source.stats();
    assert_eq!((s.foreign, s.late_server_infos, s.bad_packets), (3, 1, 0), "{s:?}");
    let h = source.health();
    assert_eq!((h.foreign, h.ignored, h.undecodable), (3, 1, 0), "{h:?}");
}

#[test]
fn what_does_not_decode_is_counted_and_told_and_frames_go_on() {
    let (addr, motive) = fake_motive();
    let clock = Arc::new(ManualClock::default());
    let mut source = NatNetSource::connect(config(addr, false), clock.clone()).unwrap();
    let (server, client) = motive.join().unwrap();
    for garbage in [&[7u8, 0, 60, 0, 1, 2, 3][..], &[7, 0], &[5, 0, 4, 0, 255, 255, 255, 255]] {
        server.send_to(garbage, client).unwrap();
    }
    server.send_to(&frame(1, 0.5), client).unwrap();
    let frames = drain(&mut source, &clock);
    assert_eq!(frames.len(), 1);
    let h = source.health();
    assert_eq!(h.undecodable, 3, "{h:?}");
    assert!(h.last.as_deref().is_some_and(|l| l.contains("did not decode")), "{h:?}");
}

#[test]
fn multicast_frames_come_from_one_address_of_the_server() {
    let group = Ipv4Addr::new(239, 255, 42, 95);
    let probe = UdpSocket::bind((Ipv4Addr::UNSPECIFIED, 0)).unwrap();
    if let Err(e) = probe.join_multicast_v4(&group, &Ipv4Addr::LOCALHOST) {
        eprintln!("SKIPPED: no multicast on loopback here ({e})");
        return;
    }
    let port = probe.local_addr().unwrap().port();
    drop(probe);
    let target = DataTarget::Multicast { group, port, iface: Ipv4Addr::LOCALHOST };
    let bodies = vec![("cf1".to_string(), 1)];
    let mut server = NatNetServer::bind(loopback(), target, V, bodies).unwrap();
    let addr = server.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let running = std::thread::spawn(move || {
        let mut n = 0;
        while !flag.load(Ordering::SeqCst) {
            server.pump().unwrap();
            let pose = (1, Vec3::new(0.5, 0.0, 1.0), UnitQuaternion::identity(), true);
            server.publish(n, n as f64 * 0.01, &[pose]).unwrap();
            n += 1;
            std::thread::sleep(Duration::from_millis(2));
        }
    });
    let clock = Arc::new(ManualClock::default());
    let mut source = NatNetSource::connect(config(addr, true), clock.clone()).unwrap();
    drain(&mut source, &clock);
    // Another socket on the server's own host sends frames to the group's port.
    let stranger = UdpSocket::bind(loopback()).unwrap();
    for n in 0..10 {
        stranger.send_to(&frame(10_000 + n, 9.0), (Ipv4Addr::LOCALHOST, port)).unwrap();
    }
    let frames = drain(&mut source, &clock);
    stop.store(true, Ordering::SeqCst);
    running.join().unwrap();
    assert!(!frames.is_empty());
    assert!(frames.iter().all(|f| f.bodies.iter().all(|b| (b.pos_world.x - 0.5).abs() < 1e-6)), "a stranger's frame");
    assert_eq!(source.stats().foreign, 10, "{:?}", source.stats());
}
