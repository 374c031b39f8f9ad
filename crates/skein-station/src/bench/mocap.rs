//! `skein bench mocap`: the station's ingest-to-forward latency.
//!
//! A NatNet emulator on its own thread publishes N bodies at R Hz over loopback UDP (wall time).
//! The station side is the flight loop's mocap path: the NatNet client reads what has arrived
//! every millisecond (the loop's mocap poll period), the tracker gates each body, and each accepted
//! pose goes out as a CRTP external pose to that drone's UDP socket. Two latencies per forwarded
//! pose, median and p99:
//! - **read → sent**: from the client reading the frame off the socket (its arrival stamp) to the
//!   external pose handed to the kernel: decoding, tracking, encoding, sending;
//! - **wire → sent**: from the emulator's `sendto` to the external pose's, which adds the wait in
//!   the socket until the next poll.

use std::{
    net::{SocketAddr, UdpSocket},
    sync::{
        Arc, Mutex,
        atomic::{AtomicBool, Ordering},
    },
    time::{Duration, Instant},
};

use serde::Serialize;
use skein_estimate::{Measurement, Tracker, TrackerConfig};
use skein_link::{Command, Link, LinkUri};
use skein_mocap::{MocapFrame, MocapSource, UpAxis};
use skein_sitl::natnet_server::{DataTarget, NatNetServer};
use skein_transport::{
    TransportOptions, Transports,
    mocap::natnet::{NatNetConfig, NatNetSource},
};
use skein_types::{Clock, UnitQuaternion, Vec3};

use crate::{clock::WallClock, swarm::MOCAP_POLL_NS};

/// Results of one (rate, bodies) case.
#[derive(Debug, Clone, Serialize)]
pub struct MocapLatency {
    /// Frame rate (Hz).
    pub rate_hz: f64,
    /// Bodies per frame.
    pub bodies: usize,
    /// Frames the station received.
    pub frames: u64,
    /// Poses forwarded.
    pub forwarded: u64,
    /// Read → sent, median (us).
    pub read_median_us: f64,
    /// Read → sent, p99 (us).
    pub read_p99_us: f64,
    /// Wire → sent, median (us).
    pub wire_median_us: f64,
    /// Wire → sent, p99 (us).
    pub wire_p99_us: f64,
}

/// Errors of the benchmark.
#[derive(Debug, thiserror::Error)]
pub enum MocapBenchError {
    /// A socket failed.
    #[error("socket: {0}")]
    Io(#[from] std::io::Error),
    /// The client could not connect.
    #[error("NatNet client: {0}")]
    Client(String),
}

/// Measure `seconds` of streaming `bodies` bodies at `rate_hz`.
pub fn run_mocap(rate_hz: f64, bodies: usize, seconds: f64) -> Result<MocapLatency, MocapBenchError> {
    let clock = WallClock::new();
    let local: SocketAddr = ([127, 0, 0, 1], 0).into();
    let names: Vec<(String, i32)> = (0..bodies).map(|i| (format!("cf{}", i + 1), i as i32 + 1)).collect();
    let mut server = NatNetServer::bind(local, DataTarget::Unicast, skein_mocap::natnet::Version::V4_1, names)?;
    let addr = server.local_addr()?;
    let sent_at: Arc<Mutex<Vec<Instant>>> = Arc::default();
    let stop = Arc::new(AtomicBool::new(false));
    let publisher = {
        let (sent_at, stop) = (sent_at.clone(), stop.clone());
        std::thread::spawn(move || publish(&mut server, rate_hz, bodies, &sent_at, &stop))
    };
    let cfg = NatNetConfig {
        server: addr.ip(),
        command_port: addr.port(),
        multicast: false,
        up: UpAxis::Z,
        ..NatNetConfig::default()
    };
    let connected = NatNetSource::connect(cfg, Arc::new(clock));
    let result = connected
        .map_err(|e| MocapBenchError::Client(e.to_string()))
        .and_then(|source| station(source, clock, rate_hz, bodies, seconds, &sent_at));
    stop.store(true, Ordering::Relaxed);
    let _ = publisher.join();
    result
}

/// The emulator's thread: answer the client, publish a frame every period, note when it left.
fn publish(server: &mut NatNetServer, rate_hz: f64, bodies: usize, sent_at: &Mutex<Vec<Instant>>, stop: &AtomicBool) {
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let start = Instant::now();
    let mut k: u64 = 0;
    while !stop.load(Ordering::Relaxed) {
        let _ = server.pump();
        let due = start + period * u32::try_from(k).unwrap_or(u32::MAX);
        if Instant::now() < due {
            std::thread::sleep(Duration::from_micros(100).min(due - Instant::now()));
            continue;
        }
        let t = k as f64 / rate_hz;
        let poses: Vec<_> = (0..bodies)
            .map(|i| (i as i32 + 1, Vec3::new(i as f64 * 0.3, 0.1 * t, 1.0), UnitQuaternion::identity(), true))
            .collect();
        if let Ok(mut s) = sent_at.lock() {
            s.push(Instant::now());
        }
        let _ = server.publish(k, t, &poses);
        k += 1;
    }
}

/// The station's mocap path, polled every millisecond for `seconds`.
fn station(
    mut source: NatNetSource,
    clock: WallClock,
    rate_hz: f64,
    bodies: usize,
    seconds: f64,
    sent_at: &Mutex<Vec<Instant>>,
) -> Result<MocapLatency, MocapBenchError> {
    let mut transports = Transports::new(TransportOptions::default());
    let sinks: Vec<UdpSocket> = (0..bodies).map(|_| UdpSocket::bind(("127.0.0.1", 0))).collect::<Result<_, _>>()?;
    let mut links: Vec<Box<dyn Link>> = Vec::with_capacity(bodies);
    for s in &sinks {
        let link = transports.open(&LinkUri::CrtpUdp { addr: s.local_addr()? });
        links.push(link.map_err(|e| MocapBenchError::Client(e.to_string()))?);
    }
    let index: std::collections::HashMap<String, usize> = (0..bodies).map(|i| (format!("cf{}", i + 1), i)).collect();
    let mut tracker = Tracker::new(TrackerConfig::for_rate(rate_hz, 0.0005), bodies);
    let (mut read_us, mut wire_us) = (Vec::new(), Vec::new());
    let (mut frames, mut next) = (Vec::<MocapFrame>::new(), clock.now_ns());
    let end = clock.now_ns() + (seconds * 1e9) as u64;
    let mut received = 0;
    while clock.now_ns() < end {
        next += MOCAP_POLL_NS;
        std::thread::sleep(clock.instant(next).saturating_duration_since(Instant::now()));
        frames.clear();
        source.poll(&mut frames).map_err(|e| MocapBenchError::Client(e.to_string()))?;
        for f in &frames {
            received += 1;
            let mut m: Vec<Measurement> = vec![None; bodies];
            for b in f.bodies.iter().filter(|b| b.tracked) {
                if let Some(&i) = index.get(b.name.as_ref()) {
                    m[i] = Some((b.pos_world, b.quat_world_body));
                }
            }
            tracker.update(f.t_ns, &m);
            let left =
                sent_at.lock().ok().and_then(|s| s.get(usize::try_from(f.frame_number).unwrap_or(usize::MAX)).copied());
            for (i, pose) in m.iter().enumerate() {
                let Some((pos_world, quat_world_body)) = pose else { continue };
                let cmd = Command::ExternalPose { pos_world: *pos_world, quat_world_body: *quat_world_body };
                if links[i].send(clock.now_ns(), &cmd).is_ok() {
                    let now = clock.now_ns();
                    read_us.push(now.saturating_sub(f.t_ns) as f64 * 1e-3);
                    if let Some(left) = left {
                        wire_us.push(clock.instant(now).saturating_duration_since(left).as_secs_f64() * 1e6);
                    }
                }
            }
        }
    }
    read_us.sort_by(f64::total_cmp);
    wire_us.sort_by(f64::total_cmp);
    let q = |v: &mut Vec<f64>, p: f64| skein_metrics::percentile(v, p);
    Ok(MocapLatency {
        rate_hz,
        bodies,
        frames: received,
        forwarded: read_us.len() as u64,
        read_median_us: q(&mut read_us, 50.0),
        read_p99_us: q(&mut read_us, 99.0),
        wire_median_us: q(&mut wire_us, 50.0),
        wire_p99_us: q(&mut wire_us, 99.0),
    })
}
