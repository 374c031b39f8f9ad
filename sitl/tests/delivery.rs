//! `[sitl.mocap_delivery]` through the simulated world, as the station's in-process mocap source
//! reads it every millisecond: bursts arrive back to back with evenly spaced source stamps,
//! swaps and duplicates at their rates, and a `MocapTimeline` turns it all back into the even
//! sequence of capture times; the default delivery changes nothing.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::Arc;

use skein_mocap::{MocapFrame, MocapSource, MocapTimeline, TimedFrame, TimelineConfig, UpAxis};
use skein_sitl::{MocapDelivery, MocapSim, Sitl, SitlConfig, SitlWorld, Spawn, axis_error};
use skein_types::{Clock, Vec3};

const MS: u64 = 1_000_000;
const PERIOD: u64 = 10 * MS;
const LATENCY: u64 = 4 * MS;

fn sitl(delivery: MocapDelivery) -> Sitl {
    let cfg = SitlConfig { mocap_latency_s: 0.004, mocap_delivery: delivery, ..SitlConfig::default() };
    let drones: Vec<(Arc<str>, Vec3)> = vec![("cf1".into(), Vec3::new(0.0, 0.0, 1.0)), ("cf2".into(), Vec3::zeros())];
    Sitl::new(SitlWorld::new(cfg, MocapSim { rate_hz: 100.0, noise_m: 0.0 }, &drones, 1, Spawn::Hovering).unwrap())
}

/// Fly `seconds`, polling the in-process mocap every millisecond: each frame with the time
/// it was read.
fn read(sitl: &Sitl, seconds: u64) -> Vec<(u64, MocapFrame)> {
    let (clock, mut mocap) = (sitl.clock(), sitl.mocap());
    let mut out = Vec::new();
    for t in (0..=seconds * 1000).map(|ms| ms * MS) {
        drop(clock.sleep_until(t));
        let mut frames = Vec::new();
        mocap.poll(&mut frames).unwrap();
        out.extend(frames.into_iter().map(|f| (clock.now_ns(), f)));
    }
    out
}

/// The frames through a timeline as a flight loop feeds it: every frame of a poll pushed, then
/// what is ready released.
fn timeline(frames: &[(u64, MocapFrame)]) -> (Vec<TimedFrame>, MocapTimeline) {
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let mut out = Vec::new();
    for (i, (read_ns, f)) in frames.iter().enumerate() {
        tl.push(f.clone());
        if frames.get(i + 1).is_none_or(|(next_ns, _)| next_ns != read_ns) {
            tl.release(*read_ns, &mut out);
        }
    }
    (out, tl)
}

#[test]
fn the_default_delivers_each_frame_a_latency_after_its_capture() {
    let frames = read(&sitl(MocapDelivery::default()), 1);
    assert_eq!(frames.len(), 100);
    for (k, (read_ns, f)) in frames.iter().enumerate() {
        let capture = k as u64 * PERIOD;
        assert_eq!((f.frame_number, f.t_source_ns, f.t_ns), (k as u64, Some(capture), capture + LATENCY));
        assert_eq!(*read_ns, f.t_ns);
    }
}

#[test]
fn bursts_come_back_to_back_with_evenly_spaced_source_stamps() {
    let delivery = MocapDelivery { burst_frames: 5, source_clock_offset_s: 3600.0, ..MocapDelivery::default() };
    let frames = read(&sitl(delivery), 2);
    assert_eq!(frames.len(), 200);
    let offset = 3600 * 1000 * MS;
    for (burst, group) in frames.chunks(5).enumerate() {
        let sent = (burst as u64 * 5 + 4) * PERIOD + LATENCY;
        assert!(group.iter().all(|(read_ns, f)| *read_ns == sent && f.t_ns == sent), "burst {burst}: {group:?}");
    }
    let sources: Vec<_> = frames.iter().map(|(_, f)| f.t_source_ns.unwrap() - offset).collect();
    assert_eq!(sources, (0..200).map(|k| k * PERIOD).collect::<Vec<_>>());
    let (out, tl) = timeline(&frames);
    let captures: Vec<_> = out.iter().map(|t| t.t_capture_ns).collect();
    assert_eq!(captures, (0..200).map(|k| k * PERIOD).collect::<Vec<_>>(), "the station clock's capture times");
    assert_eq!(tl.offset_ns(), Some(-(offset as i64)));
}

#[test]
fn swaps_and_duplicates_come_at_their_rates_and_a_timeline_undoes_them() {
    let delivery = MocapDelivery { reorder_prob: 0.1, duplicate_prob: 0.05, ..MocapDelivery::default() };
    let s = sitl(delivery);
    let frames = read(&s, 20);
    let stats = s.world().mocap_delivery_stats();
    let swapped = frames.windows(2).filter(|w| w[1].1.frame_number < w[0].1.frame_number).count() as u64;
    let duplicated = frames.windows(2).filter(|w| w[1].1 == w[0].1).count() as u64;
    // The last frame may still be waiting to be swapped with one not captured yet.
    let waiting = stats.frames + duplicated - frames.len() as u64;
    assert_eq!((swapped + waiting, duplicated), (stats.swapped, stats.duplicated));
    let n = stats.frames as f64;
    let near = |count: u64, p: f64| (count as f64 - n * p).abs() < 4.0 * (n * p).sqrt();
    assert!(near(swapped, 0.1 / 1.1) && near(duplicated, 0.05), "{stats:?}");
    let (out, tl) = timeline(&frames);
    // At the end a frame may wait in the timeline for the one still being swapped.
    assert!(out.len() as u64 + waiting + 1 >= stats.frames, "{} of {} frames", out.len(), stats.frames);
    let even: Vec<_> = (0..out.len() as u64).map(|k| (k, k * PERIOD)).collect();
    assert_eq!(out.iter().map(|t| (t.frame.frame_number, t.t_capture_ns)).collect::<Vec<_>>(), even);
    let ts = tl.stats();
    assert_eq!((ts.duplicates, ts.reordered, ts.late, ts.gap_timeouts), (duplicated, swapped, 0, 0));
}

#[test]
fn jitter_keeps_frames_in_order_and_the_timeline_takes_it_out() {
    let delivery = MocapDelivery { jitter_s: 0.008, ..MocapDelivery::default() };
    let frames = read(&sitl(delivery), 10);
    assert!(frames.windows(2).all(|w| w[0].1.frame_number < w[1].1.frame_number));
    let spread = |t: &[u64]| t.windows(2).map(|w| (w[1] - w[0]).abs_diff(PERIOD)).max().unwrap();
    let arrivals: Vec<_> = frames.iter().map(|(_, f)| f.t_ns).collect();
    assert!(spread(&arrivals) > 4 * MS, "arrivals {} ns off their period", spread(&arrivals));
    let (out, _) = timeline(&frames);
    // Never before the truth (no frame arrives early), never later than its own arrival allows;
    // after the first second, evenly spaced to within the least jitter of a second's frames.
    assert!(out.iter().all(|t| (0..=8 * MS).contains(&(t.t_capture_ns - t.frame.frame_number * PERIOD))));
    let captures: Vec<_> = out[100..].iter().map(|t| t.t_capture_ns).collect();
    assert!(spread(&captures) < MS / 2, "captures {} ns off their period", spread(&captures));
}

#[test]
fn a_wrong_up_axis_turns_the_in_process_poses() {
    let s = sitl(MocapDelivery::default());
    s.world().set_axis_error(Some(axis_error(UpAxis::Y, UpAxis::Z)));
    let frames = read(&s, 1);
    // cf1 hovers 1 m up; a y-up stream taken for z-up puts it 1 m along y, on the floor.
    let cf1 = &frames[0].1.bodies[0];
    assert!((cf1.pos_world - Vec3::new(0.0, 1.0, 0.0)).norm() < 1e-9, "{:?}", cf1.pos_world);
}
