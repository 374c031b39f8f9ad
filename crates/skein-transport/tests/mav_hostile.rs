//! The MAVLink hub against an attacker on the same network (loopback, real UDP sockets, the
//! SITL's PX4 model as the vehicle): spoofed frames for a known system id from another address
//! are dropped, counted and make the link report itself compromised, while the vehicle keeps
//! its setpoints; a flood of garbage is read within a budget per pump and costs one CRC pass.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::time::Duration;

use skein_link::mav::{self, Autopilot, Endpoint, MavCodec, MavMessage, OffboardState, px4_custom_mode};
use skein_link::{Command, Link, Telemetry};
use skein_sitl::{
    MocapSim, Sitl, SitlConfig, SitlWorld, Spawn,
    net::{NetSitl, Vehicle},
};
use skein_transport::{MAX_BYTES_PER_PUMP, MAX_DATAGRAMS_PER_PUMP, MavHub, MavVehicleLink};
use skein_types::{Setpoint, UnitQuaternion, Vec3};

const TICK_NS: u64 = 20_000_000;

/// A PX4 SITL vehicle (system 1) hovering at (0, 0, 1), engaged in offboard by the station.
struct Rig {
    hub: MavHub,
    link: MavVehicleLink,
    host: NetSitl,
    t_ns: u64,
    telemetry: Vec<Telemetry>,
}

impl Rig {
    fn engaged() -> Rig {
        let hub = MavHub::udp(([127, 0, 0, 1], 0).into(), false, None).unwrap();
        let link = hub.vehicle(1, 1).unwrap();
        let station = hub.local_addr().unwrap();
        let drones = [(Arc::from("px1"), Vec3::new(0.0, 0.0, 1.0))];
        let cfg = SitlConfig { gust_n: 0.0, ..SitlConfig::default() };
        let world =
            SitlWorld::new(cfg, MocapSim { rate_hz: 100.0, noise_m: 0.0 }, &drones, 1, Spawn::Hovering).unwrap();
        let vehicle = Vehicle::Mavlink { station, sysid: 1, autopilot: Autopilot::Px4 };
        let host = NetSitl::bind(Sitl::new(world), &[vehicle], None).unwrap();
        let mut rig = Rig { hub, link, host, t_ns: 0, telemetry: Vec::new() };
        rig.link.send(0, &Command::Arm).unwrap();
        for _ in 0..250 {
            rig.tick(|_| {});
            if rig.link.ready() {
                return rig;
            }
        }
        panic!("not engaged: {:?}", rig.link.failure());
    }

    /// One link tick: `also` (the attacker's move), poll, a setpoint and a mocap pose, physics.
    fn tick(&mut self, also: impl FnOnce(u64)) {
        also(self.t_ns);
        std::thread::sleep(Duration::from_micros(200));
        self.link.poll(self.t_ns, &mut self.telemetry).unwrap();
        let sp = Setpoint::hover(Vec3::new(0.0, 0.0, 1.0)).unwrap();
        self.link.send(self.t_ns, &Command::Setpoint(sp)).unwrap();
        let pose =
            Command::ExternalPose { pos_world: Vec3::new(0.0, 0.0, 1.0), quat_world_body: UnitQuaternion::identity() };
        self.link.send(self.t_ns, &pose).unwrap();
        self.t_ns += TICK_NS;
        self.host.advance_to(self.t_ns);
    }

    fn station(&self) -> SocketAddr {
        self.hub.local_addr().unwrap()
    }
}

/// Everything the attacker's socket received, decoded.
fn received(socket: &UdpSocket) -> Vec<MavMessage> {
    socket.set_nonblocking(true).unwrap();
    let mut codec = MavCodec::new(Endpoint::autopilot(1), None);
    let mut buf = [0u8; 2048];
    let mut out = Vec::new();
    while let Ok(n) = socket.recv(&mut buf) {
        out.extend(codec.decode_datagram(&buf[..n]).into_iter().flatten().map(|(_, m)| m));
    }
    out
}

#[test]
fn spoofed_heartbeats_for_an_engaged_vehicle_draw_nothing_and_compromise_the_link() {
    let mut rig = Rig::engaged();
    assert_eq!(rig.link.compromised(), None);
    rig.telemetry.clear();
    let attacker = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut codec = MavCodec::new(Endpoint::autopilot(1), None);
    // Disarmed, in position control: what would take the vehicle out of offboard at the station.
    let lie = mav::heartbeat_vehicle(Autopilot::Px4, false, px4_custom_mode(3, 0));
    let station = rig.station();
    let mut sent = 0;
    for i in 0..150 {
        // Three seconds of spoofed heartbeats at 10 Hz, from another port.
        rig.tick(|t| {
            if i % 5 == 0 {
                attacker.send_to(&codec.encode(&lie, t).unwrap(), station).unwrap();
                sent += 1;
            }
        });
    }
    let stolen = received(&attacker);
    assert!(stolen.is_empty(), "the attacker drew {} frames, e.g. {:?}", stolen.len(), stolen.first());
    assert_eq!(rig.link.offboard_state(), OffboardState::Engaged, "{:?}", rig.link.failure());
    let model = rig.host.mav_model(0).unwrap();
    assert!(model.armed() && model.mode() == skein_sitl::px4::FlightMode::Offboard, "the vehicle left offboard");
    assert_eq!(rig.hub.stats().spoofed, sent, "{:?}", rig.hub.stats());
    let why = rig.link.compromised().expect("the link knows it is compromised");
    assert!(why.contains(&attacker.local_addr().unwrap().to_string()), "{why}");
    let modes =
        rig.telemetry.iter().filter(|t| matches!(t, Telemetry::Mode { mode, .. } if mode.contains("not offboard")));
    assert_eq!(modes.count(), 0, "the lie reached the link");
}

#[test]
fn with_connect_the_configured_address_is_the_vehicles_from_the_start() {
    let vehicle = UdpSocket::bind("127.0.0.1:0").unwrap();
    let hub = MavHub::udp(vehicle.local_addr().unwrap(), true, None).unwrap();
    let mut link = hub.vehicle(1, 1).unwrap();
    let station = hub.local_addr().unwrap();
    let attacker = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut codec = MavCodec::new(Endpoint::autopilot(1), None);
    let hb = mav::heartbeat_vehicle(Autopilot::Px4, false, px4_custom_mode(3, 0));
    // The attacker speaks first: it is still not the vehicle.
    attacker.send_to(&codec.encode(&hb, 1).unwrap(), station).unwrap();
    vehicle.send_to(&codec.encode(&hb, 2).unwrap(), station).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    link.poll(0, &mut Vec::new()).unwrap();
    assert_eq!(link.stats().received, 1);
    assert_eq!(hub.stats().spoofed, 1);
    assert!(link.compromised().is_some());
}

#[test]
fn a_flood_of_garbage_is_read_within_a_budget_and_costs_one_pass() {
    let hub = MavHub::udp(([127, 0, 0, 1], 0).into(), false, None).unwrap();
    let mut link = hub.vehicle(1, 1).unwrap();
    let station = hub.local_addr().unwrap();
    let attacker = UdpSocket::bind("127.0.0.1:0").unwrap();
    let garbage = [0xFEu8; 4096];
    for _ in 0..200 {
        // Some may be dropped by the kernel when its buffer is full: that is fine.
        let _ = attacker.send_to(&garbage, station);
    }
    std::thread::sleep(Duration::from_millis(20));
    link.poll(0, &mut Vec::new()).unwrap();
    let stats = hub.stats();
    let per_pump = (MAX_DATAGRAMS_PER_PUMP * garbage.len()).min(MAX_BYTES_PER_PUMP + garbage.len());
    assert!(stats.garbage_bytes as usize <= per_pump, "one poll read {} bytes: {stats:?}", stats.garbage_bytes);
    assert_eq!(stats.budget_hits, 1, "{stats:?}");
    // What is left is read by the next polls; a vehicle's frame after the flood still counts.
    let vehicle = UdpSocket::bind("127.0.0.1:0").unwrap();
    let hb = mav::heartbeat_vehicle(Autopilot::Px4, false, px4_custom_mode(3, 0));
    vehicle.send_to(&MavCodec::new(Endpoint::autopilot(1), None).encode(&hb, 1).unwrap(), station).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    for t in 1..100 {
        link.poll(t, &mut Vec::new()).unwrap();
    }
    assert_eq!(link.stats().received, 1);
    let codec = hub.codec_stats();
    assert!(codec.crc_bytes <= codec.garbage_bytes + 64, "{codec:?}");
    // 0xFE garbage holds no frame: at most the cut header at its end is an error.
    let datagrams = codec.garbage_bytes / garbage.len() as u64;
    assert!(hub.stats().rejected <= datagrams, "{:?}", hub.stats());
}
