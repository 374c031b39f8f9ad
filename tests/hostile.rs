//! Flights with an attacker on the network: SITL PX4 vehicles behind real loopback sockets, the
//! station's MAVLink socket shared by all of them, and someone else sending to it from another
//! port, on the flight's simulated time (the attacker acts from an observer, so the flight stays
//! reproducible).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::{SocketAddr, UdpSocket};

use skein_link::mav::{self, Autopilot, Endpoint, MavCodec, px4_custom_mode};
use skein_station::{FlightConfig, SimOutcome, SimTransport, SitlRig, observer::FlightObserver};
use skein_supervisor::{DroneState as S, Reason as R, Transition};
use skein_types::{Setpoint, State};

const S_NS: u64 = 1_000_000_000;

/// When the attacker starts.
#[derive(Clone, Copy)]
enum Start {
    /// When drone 0 first enters this state.
    On(S),
    /// This long after the first link tick (ns).
    After(u64),
}

/// Sends `frame(t)` to the station's MAVLink socket every 5th link tick for 3 s from `from`.
struct Attacker {
    socket: UdpSocket,
    station: SocketAddr,
    from: Start,
    start_ns: Option<u64>,
    ticks: u64,
    sent: u64,
    frame: Box<dyn FnMut(u64) -> Vec<u8> + Send>,
    events: Vec<String>,
}

impl Attacker {
    fn new(rig: &SitlRig, from: Start, frame: Box<dyn FnMut(u64) -> Vec<u8> + Send>) -> Self {
        let station = rig.station_sockets.iter().find(|(k, _)| *k == "mavlink").unwrap().1;
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        Self { socket, station, from, start_ns: None, ticks: 0, sent: 0, frame, events: Vec::new() }
    }

    /// What the station sent to the attacker (it should send nothing).
    fn drawn(&self) -> usize {
        self.socket.set_nonblocking(true).unwrap();
        let mut buf = [0u8; 2048];
        std::iter::from_fn(|| self.socket.recv(&mut buf).ok()).count()
    }
}

impl FlightObserver for Attacker {
    fn on_transition(&mut self, drone: usize, tr: &Transition) {
        if drone == 0 && matches!(self.from, Start::On(s) if s == tr.to) && self.start_ns.is_none() {
            self.start_ns = Some(tr.t_ns);
        }
    }

    fn on_tick(&mut self, t_ns: u64, _: &[Option<Setpoint>], _: &[Option<State>]) {
        if let Start::After(ns) = self.from {
            self.start_ns.get_or_insert(t_ns + ns);
        }
        if !self.start_ns.is_some_and(|s| t_ns >= s && t_ns < s + 3 * S_NS) {
            return;
        }
        self.ticks += 1;
        if self.ticks % 5 == 1 {
            let bytes = (self.frame)(t_ns);
            self.socket.send_to(&bytes, self.station).unwrap();
            self.sent += 1;
        }
    }

    fn on_event(&mut self, _: u64, _: skein_station::observer::EventLevel, _: &str, message: &str) {
        self.events.push(message.to_string());
    }
}

/// A PX4 HEARTBEAT of system 1 saying disarmed, in position control (unsigned, or signed
/// with `key`).
fn lie(key: Option<[u8; 32]>) -> Box<dyn FnMut(u64) -> Vec<u8> + Send> {
    let mut codec = MavCodec::new(Endpoint::autopilot(1), key);
    let hb = mav::heartbeat_vehicle(Autopilot::Px4, false, px4_custom_mode(3, 0));
    Box::new(move |t_ns| codec.encode(&hb, 1_750_000_000 * S_NS + t_ns).unwrap())
}

fn fly(cfg: &FlightConfig, attacker: impl FnOnce(&SitlRig) -> Attacker) -> (SimOutcome, Attacker) {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).build().unwrap();
    rt.block_on(async {
        let rig = SitlRig::with_transport(cfg, 1, SimTransport::Mavlink).unwrap();
        let mut a = attacker(&rig);
        let out = rig.fly_observed(cfg, 1, &mut a).await.unwrap();
        (out, a)
    })
}

fn path(out: &SimOutcome, i: usize) -> Vec<(S, R)> {
    out.report.transitions.iter().filter(|(j, _)| *j == i).map(|(_, t)| (t.to, t.reason)).collect()
}

/// `configs/sim/lab-4.toml` (four drones on the floor swap corners) with in-process mocap.
fn lab() -> FlightConfig {
    let text = std::fs::read_to_string(skein_e2e::root().join("configs/sim/lab-4.toml")).unwrap();
    let text = text
        .replacen("kind = \"natnet\"", "kind = \"sitl\"", 1)
        .replacen("server = \"127.0.0.1:0\"", "", 1)
        .replacen("up = \"y\"", "", 1)
        .replacen("multicast = false", "", 1);
    FlightConfig::parse(&text, "lab.toml", "lab").unwrap()
}

#[test]
fn a_vehicle_spoofed_in_flight_is_landed_as_link_compromised_and_the_others_fly_on() {
    let cfg = lab();
    let (out, attacker) = fly(&cfg, |rig| Attacker::new(rig, Start::On(S::Flying), lie(None)));
    assert!(attacker.sent >= 25, "three seconds of spoofed heartbeats: {}", attacker.sent);
    assert_eq!(attacker.drawn(), 0, "the station sent the attacker setpoints or mocap");
    let p0 = path(&out, 0);
    assert!(p0.contains(&(S::Landing, R::LinkCompromised)), "{p0:?}");
    assert_eq!(p0.last(), Some(&(S::Stopped, R::MotorsStopped)), "{p0:?}");
    assert!(attacker.events.iter().any(|e| e.starts_with("link compromised") && e.contains("127.0.0.1")));
    for i in 1..cfg.drones.len() {
        let p = path(&out, i);
        assert!(p.contains(&(S::Landing, R::MissionComplete)), "drone {i}: {p:?}");
    }
    assert!(out.crashes.is_empty(), "{:?}", out.crashes);
    assert!(out.final_pos_world.iter().all(|p| p.z < 0.05) && out.final_motors_on.iter().all(|m| !m));
}

#[test]
fn spoofing_before_preflight_ends_keeps_every_drone_on_the_ground() {
    let cfg = lab();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).build().unwrap();
    let err = rt.block_on(async {
        let rig = SitlRig::with_transport(&cfg, 1, SimTransport::Mavlink).unwrap();
        let mut a = Attacker::new(&rig, Start::After(0), lie(None));
        // The attacker speaks before the vehicle's first frame: it is pinned, and the vehicle's
        // own frames are what look spoofed. Either way two senders claim system 1.
        a.socket.send_to(&(a.frame)(0), a.station).unwrap();
        rig.fly_observed(&cfg, 1, &mut a).await.map(|_| ()).unwrap_err()
    });
    let shown = err.to_string();
    assert!(matches!(err, skein_station::SimError::Flight(skein_station::FlightError::Preflight(_))), "{shown}");
    assert!(shown.contains("compromised") && shown.contains("system 1"), "{shown}");
}

/// `configs/sim/poster-10.toml` signed with a key from a file next to the config.
fn signed_poster() -> (FlightConfig, [u8; 32]) {
    let dir = std::env::temp_dir().join(format!("skein-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key = [0x5au8; 32];
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    std::fs::write(dir.join("fleet.key"), hex).unwrap();
    let text = std::fs::read_to_string(skein_e2e::root().join("configs/sim/poster-10.toml")).unwrap();
    let text = text.replacen("[link]\n", "[link]\nmavlink_key_file = \"fleet.key\"\n", 1);
    let path = dir.join("poster-signed.toml");
    std::fs::write(&path, text).unwrap();
    (FlightConfig::load(&path).unwrap(), key)
}

#[test]
fn a_signed_flight_takes_its_key_from_the_config_and_refuses_unsigned_and_replayed_frames() {
    let (cfg, key) = signed_poster();
    assert_eq!(cfg.mavlink_key().unwrap(), Some(key));
    // The attacker has no key: unsigned heartbeats for system 1 from the first tick on.
    let (out, attacker) = fly(&cfg, |rig| Attacker::new(rig, Start::After(0), lie(None)));
    let s = &out.summary;
    assert_eq!((s.reached, s.collisions), (10, 0), "{s:?}");
    assert_eq!(attacker.drawn(), 0);
    assert!(path(&out, 0).iter().all(|(_, r)| *r != R::LinkCompromised), "{:?}", path(&out, 0));
    for (i, l) in out.report.links.iter().enumerate() {
        // Both sides signed: the vehicles engaged (acked) and the station decoded them.
        assert!(l.acked >= 2 && l.received > 0, "drone {i}: {l:?}");
    }
    // A signed frame recorded long ago, played back once the vehicles are heard: a replay.
    let (out, attacker) = fly(&cfg, |rig| {
        let mut codec = MavCodec::new(Endpoint::autopilot(1), Some(key));
        let hb = mav::heartbeat_vehicle(Autopilot::Px4, false, px4_custom_mode(3, 0));
        let recorded = codec.encode(&hb, 1).unwrap(); // signed in 2015: far behind the flight
        Attacker::new(rig, Start::After(2 * S_NS), Box::new(move |_| recorded.clone()))
    });
    assert_eq!(out.summary.reached, 10, "{:?}", out.summary);
    assert_eq!(attacker.drawn(), 0);
    assert!(path(&out, 0).iter().all(|(_, r)| *r != R::LinkCompromised), "{:?}", path(&out, 0));
}
