//! Flights through real sockets: the station's transports, the loopback network and the SITL
//! vehicles behind their own sockets, with real encoders and decoders on both sides.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{
    net::SocketAddr,
    process::Command,
    sync::Arc,
    time::{Duration, Instant},
};

use skein_e2e::{python, root};
use skein_link::{Command as LinkCommand, LinkUri, mav};
use skein_sitl::{
    MocapSim, Sitl, SitlConfig, SitlWorld, Spawn,
    net::{NetSitl, Vehicle},
};
use skein_station::{FlightConfig, SimOptions, SimTransport, run_sim_with};
use skein_transport::{TransportOptions, Transports};
use skein_types::{Setpoint, Vec3};

fn default_config() -> FlightConfig {
    FlightConfig::load(&root().join("configs/sim/poster-10.toml")).unwrap()
}

fn fly(transport: SimTransport) -> skein_station::SimOutcome {
    run_sim_with(&default_config(), 1, &SimOptions { transport, threads: Some(2), ..SimOptions::default() }).unwrap()
}

#[test]
fn the_default_scenario_over_crtp_udp_matches_in_process() {
    let (a, b) = (fly(SimTransport::InProcess), fly(SimTransport::Udp));
    for s in [&a.summary, &b.summary] {
        assert_eq!((s.reached, s.collisions), (10, 0), "{s:?}");
    }
    // The wire quantises setpoints to millimetres: close, not bit-identical.
    let (ta, tb) = (a.summary.transition_time_s.unwrap(), b.summary.transition_time_s.unwrap());
    assert!((ta - tb).abs() <= 0.1, "transition {ta} s in process, {tb} s over UDP");
    assert!((a.summary.min_distance_m - b.summary.min_distance_m).abs() < 0.01);
    for (i, l) in b.report.links.iter().enumerate() {
        // 50 Hz for every round, and mocap forwarded at 100 Hz: nothing lost on loopback.
        assert!(l.sent >= b.report.rounds * 10, "drone {i}: {l:?}");
        assert_eq!((l.lost, l.rejected), (0, 0), "drone {i}: {l:?}");
    }
    assert!(b.report.poses_forwarded >= 10 * b.report.rounds * 15, "{}", b.report.poses_forwarded);
}

#[test]
fn the_default_scenario_over_mavlink_engages_offboard_and_arrives() {
    let out = fly(SimTransport::Mavlink);
    let s = &out.summary;
    assert_eq!((s.reached, s.collisions), (10, 0), "{s:?}");
    assert!(s.transition_time_s.unwrap() < 6.0, "{s:?}");
    for (i, l) in out.report.links.iter().enumerate() {
        // DO_SET_MODE and arm, each acknowledged, with a measured round trip.
        assert!(l.acked >= 2 && l.rtt_us.is_some(), "drone {i}: {l:?}");
        assert!(l.received > 0 && l.rejected == 0, "drone {i}: {l:?}");
    }
    assert!(out.report.telemetry > 0);
}

/// One hovering drone at (0, 0, 1) in a world on simulated time.
fn one_drone() -> Sitl {
    let cfg = SitlConfig::default();
    let mocap = MocapSim { rate_hz: 100.0, noise_m: 0.0 };
    Sitl::new(SitlWorld::new(cfg, mocap, &[(Arc::from("cf1"), Vec3::new(0.0, 0.0, 1.0))], 1, Spawn::Hovering).unwrap())
}

/// Stream hover setpoints to a PX4 vehicle for `seconds` of simulated time; true once ready.
fn engage(vehicle_key: Option<[u8; 32]>, station_key: Option<[u8; 32]>, seconds: f64) -> (bool, NetSitl, Transports) {
    let e = engage_autopilot(mav::Autopilot::Px4, vehicle_key, station_key, seconds);
    (e.ready, e.host, e.transports)
}

/// A MAVLink vehicle after the engagement attempt.
struct Engaged {
    ready: bool,
    host: NetSitl,
    transports: Transports,
    link: Box<dyn skein_link::Link>,
    t_ns: u64,
}

fn engage_autopilot(
    autopilot: mav::Autopilot,
    vehicle_key: Option<[u8; 32]>,
    station_key: Option<[u8; 32]>,
    seconds: f64,
) -> Engaged {
    let uri = LinkUri::MavlinkUdp { addr: ([127, 0, 0, 1], 0).into(), sysid: 1, compid: 1, connect: false };
    let mut transports = Transports::new(TransportOptions { mavlink_key: station_key, ..TransportOptions::default() });
    let mut link = transports.open(&uri).unwrap();
    let station = transports.mavlink_local_addr(&uri).unwrap();
    let vehicles = [
        Vehicle::Mavlink { station, sysid: 1, autopilot },
        // A vehicle no drone is configured with: dropped and counted by the station.
        Vehicle::Mavlink { station, sysid: 7, autopilot: mav::Autopilot::Px4 },
    ];
    let world = SitlWorld::new(
        SitlConfig::default(),
        MocapSim { rate_hz: 100.0, noise_m: 0.0 },
        &[(Arc::from("a"), Vec3::new(0.0, 0.0, 1.0)), (Arc::from("b"), Vec3::new(1.0, 0.0, 1.0))],
        1,
        Spawn::Hovering,
    )
    .unwrap();
    let mut host = NetSitl::bind(Sitl::new(world), &vehicles, vehicle_key).unwrap();
    let sp = Setpoint::hover(Vec3::new(0.0, 0.0, 1.0)).unwrap();
    let mut t = 0;
    let mut telemetry = Vec::new();
    link.send(t, &LinkCommand::Arm).unwrap();
    while (t as f64) < seconds * 1e9 {
        link.poll(t, &mut telemetry).unwrap();
        if link.ready() {
            return Engaged { ready: true, host, transports, link, t_ns: t };
        }
        link.send(t, &LinkCommand::Setpoint(sp)).unwrap();
        t += 20_000_000;
        host.advance_to(t);
    }
    Engaged { ready: false, host, transports, link, t_ns: t }
}

#[test]
fn mavlink_signing_accepts_the_right_key_and_refuses_a_wrong_one() {
    let key = [7u8; 32];
    let (ready, host, transports) = engage(Some(key), Some(key), 5.0);
    assert!(ready, "signed link did not engage");
    let hub = transports.hub_stats()[0].1;
    assert!(hub.unknown_sysid > 0 && hub.rejected == 0, "{hub:?}");
    assert_eq!(host.mav_stats(0).unwrap().rejected, 0);

    let (ready, host, transports) = engage(Some([8u8; 32]), Some(key), 5.0);
    assert!(!ready, "a vehicle with another key must not be flown");
    assert!(transports.hub_stats()[0].1.rejected > 0);
    // Its frames were refused, so the station never learnt its address and sent it nothing.
    assert_eq!(host.mav_stats(0).unwrap().received, 0);

    // A station with a key refuses an unsigned vehicle.
    let (ready, _, transports) = engage(None, Some(key), 3.0);
    assert!(!ready);
    assert!(transports.hub_stats()[0].1.rejected > 0);
}

#[test]
fn an_ardupilot_vehicle_is_flown_in_guided_mode() {
    let Engaged { ready, mut host, mut link, t_ns, .. } = engage_autopilot(mav::Autopilot::ArduPilot, None, None, 15.0);
    assert!(ready, "ArduCopter did not engage GUIDED: {:?}", link.failure());
    // Now it flies our targets.
    let goal = Vec3::new(0.5, 0.3, 1.5);
    let sp = Setpoint::hover(goal).unwrap();
    let mut t = t_ns;
    for _ in 0..200 {
        link.poll(t, &mut Vec::new()).unwrap();
        link.send(t, &LinkCommand::Setpoint(sp)).unwrap();
        t += 20_000_000;
        host.advance_to(t);
    }
    let world = host.sitl().world();
    assert!((world.drones()[0].state.pos_world - goal).norm() < 0.05, "{:?}", world.drones()[0].state.pos_world);
}

#[test]
fn a_px4_that_loses_the_setpoint_stream_falls_back_to_hold_and_the_station_knows() {
    let Engaged { ready, mut host, mut link, t_ns, .. } = engage_autopilot(mav::Autopilot::Px4, None, None, 5.0);
    assert!(ready);
    // Silence for 1.5 s: longer than COM_OF_LOSS_T = 1 s.
    let mut t = t_ns;
    for _ in 0..75 {
        t += 20_000_000;
        host.advance_to(t);
        link.poll(t, &mut Vec::new()).unwrap();
    }
    let model = host.mav_model(0).unwrap();
    assert_eq!((model.mode(), model.offboard_losses()), (skein_sitl::px4::FlightMode::Hold, 1));
    assert!(!link.ready());
    assert!(link.failure().is_some_and(|f| f.contains("stream")), "{:?}", link.failure());
    let pos = host.sitl().world().drones()[0].state.pos_world;
    assert!((pos - Vec3::new(0.0, 0.0, 1.0)).norm() < 0.05, "it holds where it was: {pos:?}");
}

#[test]
fn mavlink_over_a_serial_port() {
    use serialport::SerialPort as _;
    let (mut vehicle_end, station_end) = serialport::TTYPort::pair().expect("pseudo-terminal pair");
    let path = station_end.name().unwrap();
    let uri: LinkUri = format!("mavlink+serial://{path}:57600?sysid=3").parse().unwrap();
    let mut transports = Transports::new(TransportOptions::default());
    let mut link = transports.open(&uri).unwrap();
    // The vehicle's heartbeat and position, cut into two writes mid-frame as a UART delivers.
    let mut vehicle = mav::MavCodec::new(mav::Endpoint { sysid: 3, compid: 1 }, None);
    let hb = vehicle.encode(&mav::heartbeat_vehicle(mav::Autopilot::Px4, true, mav::px4_custom_mode(6, 0)), 1).unwrap();
    let state = skein_types::State { pos_world: Vec3::new(1.0, 2.0, 3.0), vel_world: Vec3::zeros() };
    let pos = vehicle.encode(&mav::local_position_ned(&state, 10), 2).unwrap();
    let bytes = [hb, pos].concat();
    std::io::Write::write_all(&mut vehicle_end, &bytes[..7]).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    std::io::Write::write_all(&mut vehicle_end, &bytes[7..]).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    let mut telemetry = Vec::new();
    link.poll(0, &mut telemetry).unwrap();
    let got = telemetry.iter().find_map(|t| match t {
        skein_link::Telemetry::State { state, .. } => Some(state.pos_world),
        _ => None,
    });
    assert!((got.expect("position telemetry") - state.pos_world).norm() < 1e-5, "{telemetry:?}");
    // A setpoint goes out on the wire and decodes on the vehicle's side.
    let sp = Setpoint::new(Vec3::new(0.5, -0.5, 1.5), Vec3::new(0.1, 0.0, 0.0), Vec3::zeros(), 0.3).unwrap();
    link.send(1_000_000, &LinkCommand::Setpoint(sp)).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    let mut buf = vec![0u8; 1024];
    let n = std::io::Read::read(&mut vehicle_end, &mut buf).unwrap();
    let decoded: Vec<_> = vehicle.decode(&buf[..n]).into_iter().filter_map(Result::ok).collect();
    let back = decoded.iter().find_map(|(_, m)| mav::setpoint_from_message(m)).expect("a setpoint").unwrap();
    assert!((back.pos_world() - sp.pos_world()).norm() < 1e-5 && (back.yaw_rad() - 0.3).abs() < 1e-5);
}

#[test]
fn cflib_flies_a_sitl_crazyflie_over_udp() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let any: SocketAddr = ([127, 0, 0, 1], 0).into();
    let mut host = NetSitl::bind(one_drone(), &[Vehicle::Crazyflie { bind: any }], None).unwrap();
    let port = host.local_addr(0).unwrap().port();
    let script = root().join("tests/python/cflib_fly.py");
    let mut child = Command::new(py)
        .arg(script)
        .args([port.to_string(), "0.4".into(), "-0.2".into(), "1.2".into(), "2.5".into()])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() && started.elapsed() < Duration::from_secs(20) {
        host.advance_to(u64::try_from(started.elapsed().as_nanos()).unwrap());
        std::thread::sleep(Duration::from_millis(1));
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    let stats = host.crtp_stats(0).unwrap();
    assert!(stats.setpoints > 50 && stats.rejected == 0, "{stats:?}");
    let world = host.sitl().world();
    let cf = &world.drones()[0];
    assert!(cf.external_poses() > 50, "{}", cf.external_poses());
    assert!((cf.state.pos_world - Vec3::new(0.4, -0.2, 1.2)).norm() < 0.05, "{:?}", cf.state.pos_world);
}
