//! `QualisysSource` against a QTM written here with our encoder, over loopback TCP: the
//! handshake, 6D frames in metres with names, partial reads, bad packets counted and dropped,
//! lost framing recovered, names fetched again when bodies change, and refusals.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{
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
    MocapError, MocapFrame, MocapSource, UpAxis,
    qualisys::{
        Body6d, ClientCommand, Component, DataPacket, Packet, SixD, StreamRate, WELCOME, decode_packet, parse_command,
        six_d_parameters_xml,
    },
};
use skein_transport::mocap::qualisys::{QualisysError, QualisysOptions, QualisysSource};
use skein_types::{BoxFuture, Clock, UnitQuaternion, Vec3};

/// A clock that advances 1 µs per reading.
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
    Arc::new(TickClock(AtomicU64::new(1_000_000)))
}

/// The QTM side of one connection.
struct Qtm {
    stream: TcpStream,
    buf: Vec<u8>,
}

impl Qtm {
    fn accept(listener: &TcpListener) -> Self {
        let (stream, _) = listener.accept().unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        Self { stream, buf: Vec::new() }
    }

    fn send(&mut self, p: &Packet) {
        self.stream.write_all(&p.to_bytes().unwrap()).unwrap();
    }

    /// The next command the client sends.
    fn command(&mut self) -> ClientCommand {
        loop {
            if let Some((p, used)) = decode_packet(&self.buf).unwrap() {
                self.buf.drain(..used);
                let Packet::Command(c) = p else { panic!("client sent {p:?}") };
                return parse_command(&c);
            }
            let mut chunk = [0; 512];
            let n = self.stream.read(&mut chunk).expect("a command within 5 s");
            assert!(n > 0, "client closed");
            self.buf.extend_from_slice(&chunk[..n]);
        }
    }

    /// Welcome, version 1.25, the 6D names, then the stream request.
    fn handshake(&mut self, names: &[&str]) {
        self.send(&Packet::Command(WELCOME.into()));
        assert_eq!(self.command(), ClientCommand::Version(1, 25));
        self.send(&Packet::Command("Version set to 1.25".into()));
        self.params(names);
        let stream = ClientCommand::StreamFrames { rate: Some(StreamRate::AllFrames), components: vec!["6d".into()] };
        assert_eq!(self.command(), stream);
    }

    fn params(&mut self, names: &[&str]) {
        assert_eq!(self.command(), ClientCommand::GetParameters(vec!["6d".into()]));
        self.send(&Packet::Xml(six_d_parameters_xml((1, 25), names)));
    }

    /// Write `bytes` a few at a time, so the client sees packets cut anywhere.
    fn trickle(&mut self, bytes: &[u8]) {
        for (i, chunk) in bytes.chunks(7).enumerate() {
            self.stream.write_all(chunk).unwrap();
            if i % 16 == 0 {
                thread::sleep(Duration::from_millis(1));
            }
        }
    }
}

fn data(frame_number: u32, bodies: Vec<Body6d>) -> Packet {
    let six_d = SixD { drop_rate_2d: 0, out_of_sync_2d: 0, bodies };
    Packet::Data(DataPacket {
        timestamp_us: 1000 * u64::from(frame_number),
        frame_number,
        components: vec![Component::SixD(six_d)],
    })
}

fn yaw(deg: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vec3::z_axis(), deg.to_radians())
}

/// Poll until the source closes (at most 5 s).
fn drain(source: &mut QualisysSource) -> Vec<MocapFrame> {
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

fn listen() -> (TcpListener, String) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    (listener, addr)
}

#[test]
fn streams_named_6d_frames_in_metres_over_loopback() {
    let (listener, addr) = listen();
    let server = thread::spawn(move || {
        let mut qtm = Qtm::accept(&listener);
        qtm.handshake(&["cf1", "cf2"]);
        let mut stream = Vec::new();
        stream.extend(Packet::Event(3).to_bytes().unwrap());
        stream.extend(Packet::NoMoreData.to_bytes().unwrap());
        for f in 1..=5u32 {
            let cf1 = Body6d::from_pose(&Vec3::new(1.0 + 0.01 * f64::from(f), 2.0, 0.5), &yaw(90.0));
            let cf2 = if f == 3 { Body6d::UNTRACKED } else { Body6d::from_pose(&Vec3::new(-0.5, 0.0, 1.0), &yaw(0.0)) };
            stream.extend(data(f, vec![cf1, cf2]).to_bytes().unwrap());
            if f == 2 {
                // Framed right, but its 6D component claims 9 bodies in the room of 2.
                let mut bad = data(99, vec![cf1, cf2]).to_bytes().unwrap();
                bad[32] = 9;
                stream.extend(bad);
            }
        }
        qtm.trickle(&stream);
        // "Capture started" makes the client ask for the names again; the server answers (and
        // reads the request: closing on unread bytes would reset the connection).
        qtm.params(&["cf1", "cf2"]);
    });
    let mut source = QualisysSource::connect(&addr, UpAxis::Z, clock()).unwrap();
    assert_eq!(source.body_names().iter().map(|n| &**n).collect::<Vec<_>>(), ["cf1", "cf2"]);
    assert_eq!(source.version(), (1, 25));
    let frames = drain(&mut source);
    server.join().unwrap();

    assert_eq!(frames.iter().map(|f| f.frame_number).collect::<Vec<_>>(), [1, 2, 3, 4, 5]);
    assert!(frames.windows(2).all(|w| w[0].t_ns <= w[1].t_ns), "stamped on arrival, in order");
    // QTM's timestamps (1 ms per frame here) are the capture times on the source clock.
    let sources: Vec<_> = frames.iter().map(|f| f.t_source_ns).collect();
    assert_eq!(sources, (1..=5).map(|f| Some(f * 1_000_000)).collect::<Vec<_>>());
    for (i, f) in frames.iter().enumerate() {
        let [cf1, cf2] = &f.bodies[..] else { panic!("two bodies") };
        assert_eq!((&*cf1.name, &*cf2.name), ("cf1", "cf2"));
        assert!(cf1.tracked);
        let expected = Vec3::new(1.0 + 0.01 * (i + 1) as f64, 2.0, 0.5);
        assert!((cf1.pos_world - expected).norm() < 1e-6, "{} vs {expected}", cf1.pos_world);
        assert!(cf1.quat_world_body.angle_to(&yaw(90.0)) < 1e-6);
        assert_eq!(cf2.tracked, f.frame_number != 3);
    }
    let stats = source.stats();
    assert_eq!((stats.frames, stats.bad_packets, stats.resyncs, stats.name_refreshes), (5, 1, 0, 1));
}

#[test]
fn lost_framing_is_found_again() {
    let (listener, addr) = listen();
    let server = thread::spawn(move || {
        let mut qtm = Qtm::accept(&listener);
        qtm.handshake(&["a"]);
        let body = Body6d::from_pose(&Vec3::new(0.0, 0.0, 1.0), &yaw(0.0));
        let mut stream = data(1, vec![body]).to_bytes().unwrap();
        stream.extend([0xff; 13]);
        stream.extend(data(2, vec![body]).to_bytes().unwrap());
        qtm.trickle(&stream);
    });
    let mut source = QualisysSource::connect(&addr, UpAxis::Z, clock()).unwrap();
    let frames = drain(&mut source);
    server.join().unwrap();
    assert_eq!(frames.iter().map(|f| f.frame_number).collect::<Vec<_>>(), [1, 2]);
    assert_eq!(source.stats().resyncs, 1);
}

#[test]
fn names_are_fetched_again_when_bodies_change() {
    let (listener, addr) = listen();
    let server = thread::spawn(move || {
        let mut qtm = Qtm::accept(&listener);
        qtm.handshake(&["a"]);
        let body = Body6d::from_pose(&Vec3::new(0.0, 0.0, 1.0), &yaw(0.0));
        qtm.send(&data(1, vec![body]));
        qtm.send(&data(2, vec![body, body]));
        qtm.params(&["a", "b"]);
        qtm.send(&data(3, vec![body, body]));
    });
    let mut source = QualisysSource::connect(&addr, UpAxis::Z, clock()).unwrap();
    let frames = drain(&mut source);
    server.join().unwrap();
    let names: Vec<Vec<&str>> = frames.iter().map(|f| f.bodies.iter().map(|b| &*b.name).collect()).collect();
    assert_eq!(names, [vec!["a"], vec!["a", "body1"], vec!["a", "b"]]);
    assert_eq!(source.stats().name_refreshes, 1);
}

#[test]
fn the_version_is_negotiated_down_to_what_qtm_accepts() {
    let (listener, addr) = listen();
    let server = thread::spawn(move || {
        let mut qtm = Qtm::accept(&listener);
        qtm.send(&Packet::Command(WELCOME.into()));
        loop {
            match qtm.command() {
                ClientCommand::Version(1, m) if m > 21 => qtm.send(&Packet::Error("Version NOT supported".into())),
                ClientCommand::Version(1, 21) => break qtm.send(&Packet::Command("Version set to 1.21".into())),
                other => panic!("{other:?}"),
            }
        }
        qtm.params(&["a"]);
        assert!(matches!(qtm.command(), ClientCommand::StreamFrames { .. }));
    });
    let source = QualisysSource::connect(&addr, UpAxis::Y, clock()).unwrap();
    assert_eq!(source.version(), (1, 21));
    server.join().unwrap();
}

#[test]
fn peers_that_are_not_qtm_are_refused_in_time() {
    let options = QualisysOptions { timeout: Duration::from_millis(300), ..QualisysOptions::default() };
    let (listener, addr) = listen();
    let server = thread::spawn(move || {
        let mut refusing = Qtm::accept(&listener);
        refusing.send(&Packet::Error("The server is busy".into()));
        let silent = Qtm::accept(&listener);
        thread::sleep(Duration::from_millis(600));
        drop((refusing, silent));
    });
    let refused = QualisysSource::connect_with(&addr, UpAxis::Z, clock(), &options).unwrap_err();
    assert!(matches!(&refused, QualisysError::Refused(m) if m == "The server is busy"), "{refused}");
    let started = Instant::now();
    let silent = QualisysSource::connect_with(&addr, UpAxis::Z, clock(), &options).unwrap_err();
    assert!(matches!(silent, QualisysError::Timeout(_)), "{silent}");
    assert!(started.elapsed() < Duration::from_secs(2));
    server.join().unwrap();
    let nobody = QualisysSource::connect_with("127.0.0.1:1", UpAxis::Z, clock(), &options).unwrap_err();
    assert!(matches!(nobody, QualisysError::Io { .. }), "{nobody}");
}
