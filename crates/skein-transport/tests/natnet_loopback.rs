//! Our NatNet client against our Motive emulator over loopback, unicast and multicast, for
//! every layout version: named poses arrive in our z-up world, stamped on arrival by the
//! injected clock and with their capture time on the server's clock; unknown ids make the client ask for the model definitions again; garbage is
//! counted and dropped; keep-alives follow the clock; a client that goes away disconnects.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use skein_mocap::natnet::Version;
use skein_mocap::{MocapFrame, MocapSource, UpAxis};
use skein_sitl::natnet_server::{DataTarget, NatNetServer};
use skein_transport::mocap::natnet::{NatNetConfig, NatNetError, NatNetSource};
use skein_types::{BoxFuture, Clock, NS_PER_S, UnitQuaternion, Vec3};

/// A clock the test moves by hand.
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

type Pose = (i32, Vec3, UnitQuaternion<f64>, bool);

fn poses() -> Vec<Pose> {
    vec![
        (1, Vec3::new(0.5, 1.2, -0.3), UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3), true),
        (2, Vec3::new(-1.0, 0.8, 2.5), UnitQuaternion::from_euler_angles(-0.3, 0.0, 1.2), true),
        (3, Vec3::new(0.0, 0.0, 0.0), UnitQuaternion::identity(), false),
    ]
}

fn bodies() -> Vec<(String, i32)> {
    vec![("cf1".into(), 1), ("cf2".into(), 2), ("cf3".into(), 3)]
}

/// The emulator pumping and publishing on its own thread.
struct Running {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<NatNetServer>,
}

impl Running {
    fn start(mut server: NatNetServer, mut each: impl FnMut(&mut NatNetServer, u64) + Send + 'static) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            let deadline = Instant::now() + Duration::from_secs(10);
            let mut n = 0;
            while !flag.load(Ordering::SeqCst) && Instant::now() < deadline {
                server.pump().unwrap();
                each(&mut server, n);
                n += 1;
                std::thread::sleep(Duration::from_millis(2));
            }
            server
        });
        Self { stop, handle }
    }

    fn stop(self) -> NatNetServer {
        self.stop.store(true, Ordering::SeqCst);
        self.handle.join().unwrap()
    }
}

/// Frame `n`, exposed at (n + 1) × 10 ms and sent 4 ms later (server time).
fn publish_poses(server: &mut NatNetServer, n: u64) {
    let exposure_s = (n + 1) as f64 * 0.01;
    server.publish_stamped(n, exposure_s, exposure_s + 0.004, &poses()).unwrap();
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
        up: UpAxis::Y,
        timeout: Duration::from_secs(2),
        ..NatNetConfig::default()
    }
}

/// Polls until a frame with `n` bodies arrives (3 s at most).
fn frame_with(source: &mut NatNetSource, clock: &ManualClock, n: usize) -> MocapFrame {
    let deadline = Instant::now() + Duration::from_secs(3);
    let mut out = Vec::new();
    while Instant::now() < deadline {
        clock.0.fetch_add(1_000_000, Ordering::SeqCst);
        source.poll(&mut out).unwrap();
        if let Some(f) = out.drain(..).rev().find(|f| f.bodies.len() == n) {
            return f;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    panic!("no frame with {n} bodies; stats {:?}", source.stats());
}

/// The frame holds `poses()` named and turned from Motive's y-up axes into our z-up world.
fn assert_poses(f: &MocapFrame) {
    for ((id, p, q, tracked), b) in poses().iter().zip(&f.bodies) {
        assert_eq!(&*b.name, format!("cf{id}"));
        let p32 = p.map(|x| f64::from(x as f32));
        assert!((b.pos_world - UpAxis::Y.position(p32)).norm() < 1e-12, "{b:?}");
        assert!(b.quat_world_body.angle_to(&UpAxis::Y.orientation(q)) < 1e-6, "{b:?}");
        assert_eq!(b.tracked, *tracked);
    }
}

#[test]
fn unicast_frames_arrive_named_in_our_world_in_every_version() {
    for v in [Version::V3_0, Version::V3_1, Version::V4_0, Version::V4_1, Version::V4_2] {
        let server = NatNetServer::bind(loopback(), DataTarget::Unicast, v, bodies()).unwrap();
        let addr = server.local_addr().unwrap();
        let run = Running::start(server, publish_poses);
        let clock = Arc::new(ManualClock::default());
        let mut source = NatNetSource::connect(config(addr, false), clock.clone()).unwrap();
        assert_eq!(source.version(), v);
        assert_eq!(source.names().len(), 3, "model definitions during connect");
        let f = frame_with(&mut source, &clock, 3);
        assert_poses(&f);
        assert_eq!(f.t_ns, clock.now_ns(), "stamped on arrival with the injected clock");
        let latency_ns = f.latency_ns.unwrap();
        assert!(latency_ns.abs_diff(4_000_000) <= 200, "mid-exposure to transmit: {latency_ns} ns, {v}");
        // Captured on the server's clock: mid-exposure (n + 1) x 10 ms, exact to the 100 ns tick.
        assert_eq!(f.t_source_ns, Some((f.frame_number + 1) * 10_000_000), "{v}");
        let g = frame_with(&mut source, &clock, 3);
        assert!(g.frame_number > f.frame_number && g.t_ns > f.t_ns);
        let advanced = g.t_source_ns.zip(f.t_source_ns).map(|(g, f)| g - f);
        assert_eq!(advanced, Some((g.frame_number - f.frame_number) * 10_000_000), "one period per frame");
        // Keep-alives follow the injected clock: one per second.
        let before = source.stats().keep_alives;
        clock.0.fetch_add(NS_PER_S, Ordering::SeqCst);
        source.poll(&mut Vec::new()).unwrap();
        assert_eq!(source.stats().keep_alives, before + 1);
        drop(source);
        std::thread::sleep(Duration::from_millis(20));
        let server = run.stop();
        assert!(server.clients().is_empty(), "the client disconnected on drop ({v})");
        assert!(server.stats().keep_alives >= 1);
    }
}

#[test]
fn an_unknown_id_makes_the_client_ask_for_the_model_definitions_again() {
    let only_two = vec![("cf1".into(), 1), ("cf2".into(), 2)];
    let server = NatNetServer::bind(loopback(), DataTarget::Unicast, Version::V4_1, only_two).unwrap();
    let addr = server.local_addr().unwrap();
    let run = Running::start(server, |server, n| {
        if n == 50 {
            server.set_bodies(bodies()); // Motive learns a third body
        }
        publish_poses(server, n);
    });
    let clock = Arc::new(ManualClock::default());
    let mut source = NatNetSource::connect(config(addr, false), clock.clone()).unwrap();
    let first = frame_with(&mut source, &clock, 2);
    assert_eq!(first.bodies.iter().map(|b| &*b.name).collect::<Vec<_>>(), ["cf1", "cf2"]);
    // Re-requests are rate limited on the clock: let it run.
    let deadline = Instant::now() + Duration::from_secs(3);
    let mut out = Vec::new();
    while source.names().len() < 3 && Instant::now() < deadline {
        clock.0.fetch_add(NS_PER_S / 10, Ordering::SeqCst);
        source.poll(&mut out).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_poses(&frame_with(&mut source, &clock, 3));
    let stats = source.stats();
    assert!(stats.unknown_ids > 0 && stats.model_requests >= 2 && stats.model_defs >= 2, "{stats:?}");
    run.stop();
}

#[test]
fn a_strangers_garbage_is_dropped_unread_and_the_stream_goes_on() {
    let server = NatNetServer::bind(loopback(), DataTarget::Unicast, Version::V3_1, bodies()).unwrap();
    let addr = server.local_addr().unwrap();
    let run = Running::start(server, publish_poses);
    let clock = Arc::new(ManualClock::default());
    let mut source = NatNetSource::connect(config(addr, false), clock.clone()).unwrap();
    let rogue = UdpSocket::bind(loopback()).unwrap();
    let to = source.local_addr().unwrap();
    for garbage in
        [&[7u8, 0, 60, 0, 1, 2, 3][..], &[7, 0], &[7, 0, 4, 0, 1, 0, 0, 0], &[5, 0, 4, 0, 255, 255, 255, 255]]
    {
        rogue.send_to(garbage, to).unwrap();
    }
    frame_with(&mut source, &clock, 3);
    let deadline = Instant::now() + Duration::from_secs(2);
    while source.stats().foreign < 4 && Instant::now() < deadline {
        source.poll(&mut Vec::new()).unwrap();
    }
    // Not the server's address: not even read (garbage from the server: natnet_hostile.rs).
    assert_eq!((source.stats().foreign, source.stats().bad_packets), (4, 0));
    assert_poses(&frame_with(&mut source, &clock, 3));
    run.stop();
}

#[test]
fn multicast_frames_arrive_through_the_group_on_loopback() {
    let group = Ipv4Addr::new(239, 255, 42, 96);
    let probe = UdpSocket::bind((Ipv4Addr::UNSPECIFIED, 0)).unwrap();
    if let Err(e) = probe.join_multicast_v4(&group, &Ipv4Addr::LOCALHOST) {
        eprintln!("SKIPPED: no multicast on loopback here ({e})");
        return;
    }
    let port = probe.local_addr().unwrap().port();
    drop(probe);
    let target = DataTarget::Multicast { group, port, iface: Ipv4Addr::LOCALHOST };
    let server = NatNetServer::bind(loopback(), target, Version::V4_1, bodies()).unwrap();
    let addr = server.local_addr().unwrap();
    let run = Running::start(server, publish_poses);
    let clock = Arc::new(ManualClock::default());
    // The config's group and port are wrong on purpose: the server info's win.
    let cfg = NatNetConfig { data_port: 9, multicast_group: Ipv4Addr::new(239, 1, 1, 1), ..config(addr, true) };
    let mut source = NatNetSource::connect(cfg, clock.clone()).unwrap();
    assert_poses(&frame_with(&mut source, &clock, 3));
    assert_eq!(source.stats().keep_alives, 0, "multicast clients send no keep-alives");
    let server = run.stop();
    assert!(server.clients().is_empty());
}

#[test]
fn connect_fails_without_a_server_and_on_a_mode_mismatch() {
    let silent = UdpSocket::bind(loopback()).unwrap();
    let cfg = NatNetConfig { timeout: Duration::from_millis(200), ..config(silent.local_addr().unwrap(), false) };
    let clock: Arc<dyn Clock> = Arc::new(ManualClock::default());
    assert!(matches!(NatNetSource::connect(cfg, clock.clone()), Err(NatNetError::NoServer { .. })));
    let server = NatNetServer::bind(loopback(), DataTarget::Unicast, Version::V4_1, bodies()).unwrap();
    let addr = server.local_addr().unwrap();
    let run = Running::start(server, |_, _| {});
    let err = NatNetSource::connect(config(addr, true), clock).unwrap_err();
    assert!(matches!(err, NatNetError::ModeMismatch { server: "unicast", .. }), "{err}");
    run.stop();
}
