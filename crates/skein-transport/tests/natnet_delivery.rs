//! `[sitl.mocap_delivery]` over the wire: the SITL world's frames, delivered in bursts, swapped
//! and doubled, published by the NatNet emulator on the mocap system's clock, read by our
//! `NatNetSource` over loopback on simulated time, and put back in order by a `MocapTimeline`:
//! the source stamps round-trip, bursts arrive back to back, and the capture times come out
//! evenly spaced, exactly the station-clock times the frames were captured at.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::Ipv4Addr;
use std::sync::Arc;
use std::time::Duration;

use skein_mocap::natnet::Version;
use skein_mocap::{MocapFrame, MocapSource, MocapTimeline, TimelineConfig, UpAxis};
use skein_sitl::natnet_server::{DataTarget, NatNetServer};
use skein_sitl::net::{NetClock, NetSitl};
use skein_sitl::{DeliveryStats, MocapDelivery, MocapSim, Sitl, SitlConfig, SitlWorld};
use skein_transport::mocap::natnet::{NatNetConfig, NatNetSource};
use skein_types::{Clock, Vec3};

const MS: u64 = 1_000_000;
const PERIOD: u64 = 10 * MS;
/// The emulated Motive's clock started an hour before the station's.
const SOURCE_AHEAD: u64 = 3_600_000 * MS;

/// A world served by the NatNet emulator, and our client connected to it.
fn connect(delivery: MocapDelivery) -> (Sitl, NetClock, NatNetSource) {
    let cfg = SitlConfig { mocap_latency_s: 0.004, mocap_delivery: delivery, ..SitlConfig::default() };
    let drones: Vec<(Arc<str>, Vec3)> = vec![("cf1".into(), Vec3::new(0.0, 0.0, 1.0)), ("cf2".into(), Vec3::zeros())];
    let sitl = Sitl::new(
        SitlWorld::new(cfg, MocapSim { rate_hz: 100.0, noise_m: 0.0 }, &drones, 1, skein_sitl::Spawn::Hovering)
            .unwrap(),
    );
    let bodies = vec![("cf1".to_string(), 1), ("cf2".to_string(), 2)];
    let server = NatNetServer::bind("127.0.0.1:0".parse().unwrap(), DataTarget::Unicast, Version::V4_1, bodies);
    let host = NetSitl::bind(sitl.clone(), &[], None).unwrap().with_natnet(server.unwrap(), UpAxis::Y);
    let addr = host.natnet_addr().unwrap();
    let clock = host.into_clock();
    let cfg = NatNetConfig {
        server: addr.ip(),
        local: Ipv4Addr::LOCALHOST.into(),
        multicast: false,
        command_port: addr.port(),
        up: UpAxis::Y,
        ..NatNetConfig::default()
    };
    let station_clock: Arc<dyn Clock> = Arc::new(clock.clone());
    let connecting = std::thread::spawn(move || NatNetSource::connect(cfg, station_clock));
    while !connecting.is_finished() {
        clock.host().pump_natnet();
        std::thread::sleep(Duration::from_millis(1));
    }
    (sitl, clock, connecting.join().unwrap().unwrap())
}

/// Fly `seconds`, polling the client every millisecond as the flight loop does.
fn fly(delivery: MocapDelivery, seconds: u64) -> (Vec<MocapFrame>, DeliveryStats) {
    let (sitl, clock, mut source) = connect(delivery);
    let mut frames = Vec::new();
    for t in (1..=seconds * 1000).map(|ms| ms * MS) {
        drop(clock.sleep_until(t));
        source.poll(&mut frames).unwrap();
    }
    let stats = sitl.world().mocap_delivery_stats();
    (frames, stats)
}

/// Every frame of a poll (one arrival stamp) pushed, then what is ready released.
fn timeline(frames: &[MocapFrame]) -> (Vec<(u64, u64)>, MocapTimeline) {
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let mut out = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        tl.push(f.clone());
        if frames.get(i + 1).is_none_or(|next| next.t_ns != f.t_ns) {
            tl.release(f.t_ns, &mut out);
        }
    }
    (out.iter().map(|t| (t.frame.frame_number, t.t_capture_ns)).collect(), tl)
}

fn offset_s() -> f64 {
    SOURCE_AHEAD as f64 / 1e9
}

#[test]
fn bursts_cross_the_wire_back_to_back_and_come_out_evenly_spaced() {
    let delivery = MocapDelivery { burst_frames: 5, source_clock_offset_s: offset_s(), ..MocapDelivery::default() };
    let (frames, _) = fly(delivery, 2);
    assert_eq!(frames.len(), 200, "every frame of 2 s, none lost");
    for (k, f) in frames.iter().enumerate() {
        let k = k as u64;
        assert_eq!((f.frame_number, f.t_source_ns), (k, Some(k * PERIOD + SOURCE_AHEAD)), "source stamp of {k}");
        assert_eq!(f.latency_ns, Some(4 * MS), "mid-exposure to transmit");
        let sent = (k / 5 * 5 + 4) * PERIOD + 4 * MS;
        assert_eq!(f.t_ns, sent, "frame {k} read with the rest of its burst");
    }
    let (out, tl) = timeline(&frames);
    assert_eq!(out, (0..200).map(|k| (k, k * PERIOD)).collect::<Vec<_>>());
    assert_eq!(tl.offset_ns(), Some(-(SOURCE_AHEAD as i64)));
}

#[test]
fn swapped_and_doubled_frames_cross_the_wire_and_come_out_in_order() {
    let delivery = MocapDelivery {
        burst_frames: 5,
        reorder_prob: 0.1,
        duplicate_prob: 0.05,
        source_clock_offset_s: offset_s(),
        ..MocapDelivery::default()
    };
    let (frames, stats) = fly(delivery, 5);
    let swapped = frames.windows(2).filter(|w| w[1].frame_number < w[0].frame_number).count() as u64;
    let doubled = frames.windows(2).filter(|w| w[1] == w[0]).count() as u64;
    assert!(swapped > 0 && doubled > 0, "{stats:?}");
    assert!(
        stats.swapped - swapped <= 1 && doubled == stats.duplicated,
        "{stats:?}: {swapped} swaps, {doubled} doubles"
    );
    assert!(frames.iter().all(|f| f.t_source_ns == Some(f.frame_number * PERIOD + SOURCE_AHEAD)));
    let (out, tl) = timeline(&frames);
    assert!(out.len() as u64 >= stats.frames - 2, "{} of {} frames", out.len(), stats.frames);
    assert_eq!(out, (0..out.len() as u64).map(|k| (k, k * PERIOD)).collect::<Vec<_>>());
    let ts = tl.stats();
    assert_eq!((ts.duplicates, ts.reordered, ts.late, ts.gap_timeouts), (doubled, swapped, 0, 0));
}
