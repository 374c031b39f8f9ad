//! Our Motive emulator against real NatNet clients no one here wrote: the PyPI packages
//! `natnet` 0.3.0, `new-natnet-client` 4.1.2 and `motioncapture` 1.1 (libmotioncapture,
//! type "optitrack"), installed into `target/pyenv` by `tests/run.sh`. Each connects to the
//! emulator on loopback (`tests/python/natnet_peers.py`), decodes a frame of fixed poses and
//! prints them; they must equal what we sent, to f32 precision. `natnet` and
//! `new-natnet-client` also print the suffix timestamps of five frames: they must be the
//! source-clock stamps we sent (`motioncapture`'s bindings expose none), and `natnet` those of
//! the SITL world's frames delivered in bursts through `NetSitl`.
//!
//! Which peer runs how: `natnet` unicast (3.1, 4.2) and multicast (4.1); `new-natnet-client`
//! unicast 4.1 only (it picks its frame unpacker before the server info arrives, so it reads
//! every stream as 4.1); `motioncapture` multicast only (3.1, 4.1): in unicast it waits on the
//! server's data port, where Motive does not send, and sends no keep-alives.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Read;
use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::Value;
use skein_mocap::UpAxis;
use skein_mocap::natnet::Version;
use skein_sitl::natnet_server::{DataTarget, NatNetServer};
use skein_sitl::net::NetSitl;
use skein_sitl::{MocapDelivery, MocapSim, Sitl, SitlConfig, SitlWorld};
use skein_types::{Clock, UnitQuaternion, Vec3};

/// The Python of the test venv: `$SKEIN_PYTHON`, else `target/pyenv/bin/python`.
fn python() -> Option<PathBuf> {
    let from_env = std::env::var_os("SKEIN_PYTHON").map(PathBuf::from);
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/pyenv/bin/python");
    from_env.into_iter().chain([venv]).find(|p| p.exists())
}

type Pose = (i32, &'static str, Vec3, UnitQuaternion<f64>, bool);

fn poses() -> Vec<Pose> {
    vec![
        (1, "cf1", Vec3::new(0.123_456_789, 1.5, -2.25), UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3), true),
        (7, "cf7", Vec3::new(-3.0, 0.001, 10.0), UnitQuaternion::from_euler_angles(1.0, 0.5, -2.0), true),
        (42, "lost", Vec3::new(0.0, 0.0, 0.0), UnitQuaternion::identity(), false),
    ]
}

enum Mode {
    Unicast,
    Multicast(Ipv4Addr),
}

/// Runs `peer` against an emulator streaming `v`; returns the peer's JSON result.
fn run_peer(peer: &str, v: Version, mode: Mode, expect: usize) -> Option<Value> {
    let (target, extra) = match mode {
        Mode::Unicast => (DataTarget::Unicast, vec![]),
        Mode::Multicast(group) => {
            let port = UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
            let extra = vec!["--multicast".into(), format!("--group={group}"), format!("--data-port={port}")];
            (DataTarget::Multicast { group, port, iface: Ipv4Addr::LOCALHOST }, extra)
        }
    };
    let bodies = poses().iter().map(|(id, name, ..)| ((*name).to_string(), *id)).collect();
    let local: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let mut server = NatNetServer::bind(local, target, v, bodies).unwrap();
    let port = server.local_addr().unwrap().port();
    let frames: Vec<_> = poses().iter().map(|(id, _, p, q, t)| (*id, *p, *q, *t)).collect();
    let mut n = 0u64;
    run_script(peer, port, expect, extra, || {
        server.pump().unwrap();
        server.publish_stamped_ns(n, exposure_ns(n), exposure_ns(n) + 4_000_000, &frames).unwrap();
        n += 1;
    })
}

/// Runs `peer` against the emulator on command port `port`, calling `tick` every 10 ms until
/// the peer exits; returns its JSON result (`None`: no Python peers here).
fn run_script(peer: &str, port: u16, expect: usize, extra: Vec<String>, mut tick: impl FnMut()) -> Option<Value> {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return None;
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/natnet_peers.py");
    let mut child = Command::new(py)
        .arg(script)
        .arg(peer)
        .arg(format!("--port={port}"))
        .arg(format!("--expect={expect}"))
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let readers = [child.stdout.take().map(drain), child.stderr.take().map(drain)].map(Option::unwrap);
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break Some(status);
        }
        if Instant::now() > deadline {
            child.kill().unwrap();
            child.wait().unwrap();
            break None;
        }
        tick();
        std::thread::sleep(Duration::from_millis(10));
    };
    let [out, err] = readers.map(|r| r.join().unwrap());
    assert!(status.is_some_and(|s| s.success()), "{peer} failed ({status:?}):\n{out}\n{err}");
    let line = out.lines().find_map(|l| l.strip_prefix("RESULT ")).unwrap_or_else(|| panic!("no result:\n{out}"));
    Some(serde_json::from_str(line).unwrap())
}

/// Frame `n`'s mid-exposure on the emulated Motive's clock: 1000 s since it started, 100 Hz
/// (the SITL world's frame `n` with `source_clock_offset_s = 1000`).
fn exposure_ns(n: u64) -> u64 {
    1_000_000_000_000 + n * 10_000_000
}

/// The peer read our source-clock stamps: the timestamp in seconds, the mid-exposure and
/// transmit in 10 MHz ticks, one frame period apart from frame to frame.
fn assert_stamps(result: &Value) {
    let stamps = result["stamps"].as_array().unwrap();
    assert_eq!(stamps.len(), 5, "{result}");
    let int = |v: &Value| v.as_u64().unwrap();
    let mut last = None;
    for s in stamps {
        let (n, timestamp_s, mid, transmit) = (int(&s[0]), s[1].as_f64().unwrap(), int(&s[2]), int(&s[3]));
        assert_eq!(timestamp_s, skein_types::ns_to_s(exposure_ns(n)), "{s}");
        assert_eq!((mid, transmit - mid), (exposure_ns(n) / 100, 40_000), "{s}");
        if let Some((n0, mid0)) = last {
            assert_eq!(mid - mid0, (n - n0) * 100_000, "one period (100 000 ticks) per frame: {result}");
        }
        last = Some((n, mid));
    }
}

/// Reads a pipe to its end on a thread (so that a chatty child never blocks on it).
fn drain(mut pipe: impl Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut s = String::new();
        let _ = pipe.read_to_string(&mut s);
        s
    })
}

fn f32s(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

/// Equal to what we sent once rounded to f32 (Python floats hold f32 values exactly).
fn assert_f32_eq(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}");
    for (g, w) in got.iter().zip(want) {
        assert!((g - f64::from(*w as f32)).abs() <= 1e-7 * w.abs().max(1.0), "{what}: {got:?} vs {want:?}");
    }
}

/// The peer decoded our poses: by id (and name when it reads model definitions), or by name.
fn assert_decoded(result: &Value, tracked_only: bool) {
    let bodies = result["bodies"].as_array().unwrap();
    let sent: Vec<Pose> = poses().into_iter().filter(|p| p.4 || !tracked_only).collect();
    assert_eq!(bodies.len(), sent.len(), "{result}");
    for (id, name, p, q, tracked) in sent {
        let b = bodies
            .iter()
            .find(|b| b["id"].as_i64() == Some(i64::from(id)) || b["name"].as_str() == Some(name))
            .unwrap_or_else(|| panic!("body {id} ({name}) missing from {result}"));
        if let Some(got) = b["name"].as_str() {
            assert_eq!(got, name);
        }
        assert_f32_eq(&f32s(&b["pos"]), &[p.x, p.y, p.z], name);
        assert_f32_eq(&f32s(&b["quat"]), &[q.i, q.j, q.k, q.w], name);
        assert_eq!(b["tracked"].as_bool(), Some(tracked), "{name}");
    }
}

#[test]
fn natnet_decodes_our_unicast_stream_in_3_1() {
    if let Some(r) = run_peer("natnet", Version::V3_1, Mode::Unicast, 3) {
        assert_eq!(r["version"], "3.1.0.0");
        assert_decoded(&r, false);
        assert_stamps(&r);
    }
}

#[test]
fn natnet_decodes_our_unicast_stream_in_4_2() {
    if let Some(r) = run_peer("natnet", Version::V4_2, Mode::Unicast, 3) {
        assert_eq!(r["version"], "4.2.0.0");
        assert_decoded(&r, false);
        assert_stamps(&r);
    }
}

#[test]
fn natnet_decodes_our_multicast_stream_in_4_1() {
    if let Some(r) = run_peer("natnet", Version::V4_1, Mode::Multicast(Ipv4Addr::new(239, 255, 42, 91)), 3) {
        assert_decoded(&r, false);
        assert_stamps(&r);
    }
}

#[test]
fn new_natnet_client_decodes_our_unicast_stream_in_4_1() {
    if let Some(r) = run_peer("new_natnet_client", Version::V4_1, Mode::Unicast, 3) {
        assert_eq!(r["version"], "4.1");
        assert_decoded(&r, false);
        assert_stamps(&r);
    }
}

#[test]
fn motioncapture_decodes_our_multicast_stream_in_3_1() {
    if let Some(r) = run_peer("motioncapture", Version::V3_1, Mode::Multicast(Ipv4Addr::new(239, 255, 42, 92)), 2) {
        assert_decoded(&r, true);
    }
}

#[test]
fn motioncapture_decodes_our_multicast_stream_in_4_1() {
    if let Some(r) = run_peer("motioncapture", Version::V4_1, Mode::Multicast(Ipv4Addr::new(239, 255, 42, 93)), 2) {
        assert_decoded(&r, true);
    }
}

/// The SITL world behind the emulator, its frames in bursts of 5 on a clock 1000 s ahead, flown
/// on simulated time at wall-clock pace: `natnet` reads the world's source stamps.
#[test]
fn natnet_reads_the_sitl_worlds_source_stamps_through_bursts() {
    let delivery = MocapDelivery { burst_frames: 5, source_clock_offset_s: 1000.0, ..MocapDelivery::default() };
    let cfg = SitlConfig { mocap_latency_s: 0.004, mocap_delivery: delivery, ..SitlConfig::default() };
    let drones: Vec<(Arc<str>, Vec3)> = vec![("cf1".into(), Vec3::new(0.0, 0.0, 1.0)), ("cf2".into(), Vec3::zeros())];
    let world = SitlWorld::new(cfg, MocapSim { rate_hz: 100.0, noise_m: 0.0 }, &drones, 1, skein_sitl::Spawn::Hovering)
        .unwrap();
    let bodies = vec![("cf1".to_string(), 1), ("cf2".to_string(), 2)];
    let local: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let server = NatNetServer::bind(local, DataTarget::Unicast, Version::V4_1, bodies).unwrap();
    let host = NetSitl::bind(Sitl::new(world), &[], None).unwrap().with_natnet(server, UpAxis::Y);
    let port = host.natnet_addr().unwrap().port();
    let clock = host.into_clock();
    let mut t_ns = 0;
    let r = run_script("natnet", port, 2, vec![], || {
        t_ns += 10_000_000;
        drop(clock.sleep_until(t_ns));
    });
    if let Some(r) = r {
        let names: Vec<_> = r["bodies"].as_array().unwrap().iter().map(|b| b["name"].as_str().unwrap()).collect();
        assert_eq!(names, ["cf1", "cf2"]);
        assert_stamps(&r);
    }
}
