//! The station's `CrtpUdpLink` against a simulated Crazyflie behind a real loopback socket
//! (`skein_sitl::net`), on simulated time in 20 ms link ticks: the log and parameter TOCs
//! fetched once, then taken from the cache by a second connection (also through the files of
//! a persistent store, as the next run would); battery, state, status and link quality from
//! the model; parameters set and read back on the drone; log blocks set up again after a
//! link fault made the drone reset its logging.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{sync::Arc, time::Instant};

use skein_link::{
    Command, Link, Telemetry,
    crtp::{Value, telemetry::TelemetryConfig},
};
use skein_sitl::{
    LinkFault, MocapSim, Sitl, SitlConfig, SitlWorld, Spawn,
    crazyflie::tables::{log_table, param_table},
    net::{NetSitl, Vehicle},
};
use skein_transport::{CrtpUdpLink, TocStore};
use skein_types::Vec3;

const MS: u64 = 1_000_000;
const TICK_NS: u64 = 20 * MS;

/// One Crazyflie on the floor at (0.3, -0.2), behind a loopback socket.
fn host(link_faults: Vec<LinkFault>) -> NetSitl {
    let cfg = SitlConfig { gust_n: 0.0, link_faults, ..SitlConfig::default() };
    let mocap = MocapSim { rate_hz: 100.0, noise_m: 0.0 };
    let drones = [(Arc::from("cf1"), Vec3::new(0.3, -0.2, 1.0))];
    let world = SitlWorld::new(cfg, mocap, &drones, 1, Spawn::OnGround { floor_z_m: 0.0 }).unwrap();
    NetSitl::bind(Sitl::new(world), &[Vehicle::Crazyflie { bind: ([127, 0, 0, 1], 0).into() }], None).unwrap()
}

/// Poll `link` every tick from `from_ns` for `ticks` ticks, the SITL advancing in between;
/// `cmd` is sent at the first tick.
fn fly(host: &mut NetSitl, link: &mut CrtpUdpLink, from_ns: u64, ticks: u64, cmd: Option<Command>) -> Vec<Telemetry> {
    let mut out = Vec::new();
    for k in 0..ticks {
        let t = from_ns + k * TICK_NS;
        if let (0, Some(c)) = (k, cmd) {
            link.send(t, &c).unwrap();
        }
        link.poll(t, &mut out).unwrap();
        std::thread::sleep(std::time::Duration::from_micros(200));
        host.advance_to(t + TICK_NS);
    }
    out
}

fn config() -> TelemetryConfig {
    TelemetryConfig {
        params: vec![("stabilizer.estimator".into(), 2.0), ("commander.enHighLevel".into(), 1.0)],
        ..TelemetryConfig::default()
    }
}

fn texts(t: &[Telemetry]) -> Vec<String> {
    t.iter().filter_map(|t| if let Telemetry::Text { text, .. } = t { Some(text.clone()) } else { None }).collect()
}

#[test]
fn the_station_reads_a_sitl_crazyflies_telemetry_and_caches_its_tables() {
    let dir = std::env::temp_dir().join(format!("skein-toc-sitl-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut host = host(Vec::new());
    let addr = host.local_addr(0).unwrap();
    let mut link = CrtpUdpLink::connect_with(addr, Some(config()), TocStore::persistent(&dir)).unwrap();
    let wall = Instant::now();
    let t = fly(&mut host, &mut link, 0, 150, None);
    let first_wall = wall.elapsed();
    let first = link.telemetry().unwrap().stats();
    let tables = log_table().items.len() + param_table().items.len();
    assert_eq!((first.toc_items_fetched, first.toc_cache_hits), (tables as u64, 0), "{first:?}");
    assert!(first.ready_ns.is_some(), "{first:?}");
    // What the model reports, through the firmware's variables.
    let (vbat, pos) = {
        let world = host.sitl().world();
        let cf = &world.drones()[0];
        assert_eq!(cf.param_named("stabilizer.estimator"), Some(Value::U8(2)), "set on the drone");
        assert_eq!(cf.param_named("commander.enHighLevel"), Some(Value::U8(1)));
        (cf.battery_v(), cf.state.pos_world)
    };
    let battery =
        t.iter().rev().find_map(|t| if let Telemetry::Battery { volts, .. } = t { Some(*volts) } else { None });
    assert!((battery.expect("battery") - vbat).abs() < 1e-6, "{battery:?} vs {vbat}");
    let state = t.iter().rev().find_map(|t| if let Telemetry::State { state, .. } = t { Some(*state) } else { None });
    assert!((state.expect("state").pos_world - pos).norm() < 1e-6);
    assert!(t.iter().any(|t| matches!(t, Telemetry::Status { armed: Some(false), .. })), "disarmed on the floor");
    let rssi = t.iter().find_map(|t| if let Telemetry::LinkQuality { rssi_dbm, .. } = t { *rssi_dbm } else { None });
    assert_eq!(rssi, Some(-31.0), "-40 dBm at 1 m, 0.36 m away");
    let x = texts(&t);
    assert!(x.iter().any(|x| x.contains("stabilizer.estimator = 2")), "{x:?}");
    assert!(!x.iter().any(|x| x.contains("skipped")), "every variable and parameter exists: {x:?}");
    let states = t.iter().filter(|t| matches!(t, Telemetry::State { .. })).count();
    let batteries = t.iter().filter(|t| matches!(t, Telemetry::Battery { .. })).count();
    assert!((40..=60).contains(&states) && (10..=15).contains(&batteries), "{states} states, {batteries} batteries");
    // Arming shows in the status.
    let t = fly(&mut host, &mut link, 150 * TICK_NS, 20, Some(Command::Arm));
    assert!(t.iter().any(|t| matches!(t, Telemetry::Status { armed: Some(true), .. })), "{t:?}");
    assert_eq!(link.stats().rejected, 0);

    // A second connection (the next run: a fresh store on the same directory).
    let mut second = CrtpUdpLink::connect_with(addr, Some(config()), TocStore::persistent(&dir)).unwrap();
    let wall = Instant::now();
    let t = fly(&mut host, &mut second, 170 * TICK_NS, 100, None);
    let second_wall = wall.elapsed();
    let again = second.telemetry().unwrap().stats();
    assert_eq!((again.toc_items_fetched, again.toc_cache_hits, again.toc_packets_sent), (0, 2, 2), "{again:?}");
    let ready = |s: skein_link::crtp::telemetry::TelemetryStats| s.ready_ns.unwrap() - s.started_ns.unwrap();
    assert!(ready(again) < ready(first), "{} vs {} ms", ready(again) / MS, ready(first) / MS);
    assert!(t.iter().any(|t| matches!(t, Telemetry::Battery { .. })));
    eprintln!(
        "TOC fetch over loopback UDP at a 20 ms link tick: first connection {} TOC packets ({} items), \
         ready after {} ms of link time ({} ms wall for 3 s); from the cache {} TOC packets, ready after {} ms \
         ({} ms wall for 2 s); {} packets sent in all the first time, {} the second",
        first.toc_packets_sent,
        first.toc_items_fetched,
        ready(first) / MS,
        first_wall.as_millis(),
        again.toc_packets_sent,
        ready(again) / MS,
        second_wall.as_millis(),
        first.packets_sent,
        again.packets_sent,
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn log_blocks_come_back_after_a_link_fault() {
    let fault = LinkFault { body: "cf1".into(), at_s: 2.0, duration_s: 1.5 };
    let mut host = host(vec![fault]);
    let mut link = CrtpUdpLink::connect(host.local_addr(0).unwrap()).unwrap();
    let t = fly(&mut host, &mut link, 0, 300, None);
    let s = link.telemetry().unwrap().stats();
    assert_eq!(s.restarts, 1, "{s:?}");
    assert!(texts(&t).iter().any(|x| x.contains("set up again")));
    let after = t.iter().filter(|t| matches!(t, Telemetry::State { t_ns, .. } if *t_ns > 4_500 * MS)).count();
    assert!(after > 20, "state flows again after the fault: {after}");
    let during = t
        .iter()
        .filter(|t| matches!(t, Telemetry::State { t_ns, .. } if (2_100 * MS..3_500 * MS).contains(t_ns)))
        .count();
    assert_eq!(during, 0);
}
