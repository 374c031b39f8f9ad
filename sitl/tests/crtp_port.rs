//! The SITL CRTP port over real loopback UDP: answers, arming, the high-level commander and
//! link faults, with the station's codec on the other side.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{net::UdpSocket, sync::Arc, time::Duration};

use skein_link::crtp::{self, CrtpMessage};
use skein_sitl::{
    LinkFault, MocapSim, Sitl, SitlConfig, SitlWorld, Spawn,
    crazyflie::supervisor::SupervisorState,
    net::{NetSitl, Vehicle},
};
use skein_types::Vec3;

const MS: u64 = 1_000_000;

struct Rig {
    host: NetSitl,
    station: UdpSocket,
    t: u64,
}

impl Rig {
    fn new(link_faults: Vec<LinkFault>) -> Self {
        let cfg = SitlConfig { gust_n: 0.0, link_faults, ..SitlConfig::default() };
        let mocap = MocapSim { rate_hz: 100.0, noise_m: 0.0 };
        let world = SitlWorld::new(
            cfg,
            mocap,
            &[(Arc::from("cf1"), Vec3::new(0.3, 0.4, 1.0))],
            1,
            Spawn::OnGround { floor_z_m: 0.0 },
        )
        .unwrap();
        let host =
            NetSitl::bind(Sitl::new(world), &[Vehicle::Crazyflie { bind: ([127, 0, 0, 1], 0).into() }], None).unwrap();
        let station = UdpSocket::bind(("127.0.0.1", 0)).unwrap();
        station.connect(host.local_addr(0).unwrap()).unwrap();
        station.set_read_timeout(Some(Duration::from_millis(500))).unwrap();
        Self { host, station, t: 0 }
    }

    /// Send `packet`, let the SITL handle it, return its answer.
    fn ask(&mut self, packet: &[u8]) -> Vec<u8> {
        self.station.send(packet).unwrap();
        std::thread::sleep(Duration::from_millis(2));
        self.advance(2);
        let mut buf = [0u8; 64];
        let n = self.station.recv(&mut buf).expect("an answer");
        buf[..n].to_vec()
    }

    fn send(&mut self, msg: &CrtpMessage) -> Vec<u8> {
        self.ask(&crtp::encode(msg).unwrap())
    }

    fn advance(&mut self, ms: u64) {
        self.t += ms * MS;
        self.host.advance_to(self.t);
    }

    fn z(&self) -> f64 {
        self.host.sitl().world().drones()[0].state.pos_world.z
    }
}

#[test]
fn every_packet_is_answered_and_the_lifecycle_flies_over_the_wire() {
    let mut rig = Rig::new(Vec::new());
    assert_eq!(rig.ask(&crtp::NULL_PACKET), crtp::NULL_PACKET);
    let take_off =
        CrtpMessage::Takeoff { group_mask: 0, height_m: 1.0, yaw_rad: 0.0, use_current_yaw: true, duration_s: 2.0 };
    let busy = rig.send(&take_off);
    assert_eq!((busy.len(), busy[1], busy[3]), (4, 7, 16), "EBUSY before arming: {busy:?}");
    let armed = rig.send(&CrtpMessage::Arm(true));
    assert_eq!(armed[1..], [0x81, 1, 1]);
    rig.advance(10);
    let info = rig.ask(&[crtp::header(9, 0), 0x0C]);
    assert_eq!((info[1], u16::from_le_bytes([info[2], info[3]]) & 0x0b), (0x8C, 0x0a), "armed, can fly: {info:?}");
    assert_eq!(rig.send(&take_off)[3], 0);
    rig.advance(3000);
    assert!((rig.z() - 1.0).abs() < 0.01, "{}", rig.z());
    let go_to = CrtpMessage::GoTo {
        group_mask: 0,
        relative: true,
        linear: false,
        pos: Vec3::new(0.5, 0.0, 0.0),
        yaw_rad: 0.0,
        duration_s: 1.0,
    };
    assert_eq!(rig.send(&go_to)[3], 0);
    rig.advance(2000);
    let p = rig.host.sitl().world().drones()[0].state.pos_world;
    assert!((p - Vec3::new(0.8, 0.4, 1.0)).norm() < 0.01, "{p:?}");
    assert_eq!(
        rig.send(&CrtpMessage::Land {
            group_mask: 0,
            height_m: 0.0,
            yaw_rad: 0.0,
            use_current_yaw: true,
            duration_s: 2.0
        })[3],
        0
    );
    rig.advance(2500);
    assert!(rig.z() < 0.01);
    rig.advance(5500);
    let world = rig.host.sitl().world();
    let cf = &world.drones()[0];
    assert!(!cf.is_armed() && !cf.motors_on() && world.crashes().is_empty());
    assert_eq!(cf.supervisor_state(), SupervisorState::PreFlChecksPassed);
    let stats = rig.host.crtp_stats(0).unwrap();
    assert_eq!((stats.received, stats.answered, stats.high_level, stats.rejected), (7, 7, 4, 0), "{stats:?}");
}

#[test]
fn a_stop_setpoint_mid_air_over_the_wire_is_a_crash_and_a_zero_rpyt_is_a_stop() {
    let mut rig = Rig::new(Vec::new());
    rig.send(&CrtpMessage::Arm(true));
    rig.advance(10);
    let take_off =
        CrtpMessage::Takeoff { group_mask: 0, height_m: 0.6, yaw_rad: 0.0, use_current_yaw: true, duration_s: 1.0 };
    assert_eq!(rig.send(&take_off)[3], 0);
    rig.advance(2000);
    // cflib's close_link: commander.send_setpoint(0, 0, 0, 0) on the legacy RPYT port.
    let mut rpyt = vec![crtp::header(3, 0)];
    rpyt.extend_from_slice(&[0; 14]);
    assert_eq!(rig.ask(&rpyt), crtp::NULL_PACKET);
    rig.advance(1000);
    let world = rig.host.sitl().world();
    let [c] = world.crashes() else { panic!("{:?}", world.crashes()) };
    assert_eq!(c.cause, skein_sitl::CrashCause::StopSetpoint);
}

#[test]
fn inside_a_link_fault_datagrams_are_dropped_both_ways() {
    let mut rig = Rig::new(vec![LinkFault { body: "cf1".into(), at_s: 0.1, duration_s: 0.5 }]);
    assert_eq!(rig.ask(&crtp::NULL_PACKET), crtp::NULL_PACKET);
    rig.advance(200);
    rig.station.send(&crtp::encode(&CrtpMessage::Arm(true)).unwrap()).unwrap();
    std::thread::sleep(Duration::from_millis(2));
    rig.advance(2);
    let mut buf = [0u8; 64];
    rig.station.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    assert!(rig.station.recv(&mut buf).is_err(), "no answer inside the window");
    assert!(!rig.host.sitl().world().drones()[0].is_armed(), "the arm request was lost");
    rig.advance(500);
    rig.station.set_read_timeout(Some(Duration::from_millis(500))).unwrap();
    assert_eq!(rig.send(&CrtpMessage::Arm(true))[1..], [0x81, 1, 1]);
    let stats = rig.host.crtp_stats(0).unwrap();
    assert_eq!((stats.dropped, stats.received), (1, 2), "{stats:?}");
}
