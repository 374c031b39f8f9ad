//! Scenarios of the timeline: bursts, swaps, gaps, strides, duplicates, cut frames, clock jumps.

use super::*;
use crate::BodyPose;
use skein_types::{UnitQuaternion, Vec3};

const MS: u64 = 1_000_000;
const PERIOD: u64 = 10 * MS;
/// Source clock minus station clock in these scenarios.
const SOURCE_AHEAD: u64 = 5_000_000 * MS;
const LATENCY: u64 = 2 * MS;

fn body(name: &str) -> BodyPose {
    BodyPose { name: name.into(), pos_world: Vec3::zeros(), quat_world_body: UnitQuaternion::identity(), tracked: true }
}

/// Frame `n` captured at station time `capture_ns`, arriving at `arrival_ns`.
fn frame(n: u64, capture_ns: u64, arrival_ns: u64) -> MocapFrame {
    MocapFrame {
        t_ns: arrival_ns,
        frame_number: n,
        t_source_ns: Some(capture_ns + SOURCE_AHEAD),
        latency_ns: Some(LATENCY),
        bodies: vec![body("cf1")],
    }
}

/// Frame `n` of a 100 Hz stream from t = 1 s, arriving `delay_ns` after latency.
fn nth(n: u64, delay_ns: u64) -> MocapFrame {
    let capture = 1000 * MS + n * PERIOD;
    frame(n, capture, capture + LATENCY + delay_ns)
}

/// Push each frame, releasing at its arrival; returns everything released.
fn run(tl: &mut MocapTimeline, frames: impl IntoIterator<Item = MocapFrame>) -> Vec<TimedFrame> {
    let mut out = Vec::new();
    for f in frames {
        let now = f.t_ns;
        tl.push(f);
        tl.release(now, &mut out);
    }
    out
}

fn numbers(out: &[TimedFrame]) -> Vec<u64> {
    out.iter().map(|t| t.frame.frame_number).collect()
}

fn capture(n: u64) -> u64 {
    1000 * MS + n * PERIOD
}

#[test]
fn even_delivery_maps_capture_times_exactly_and_holds_nothing() {
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let out = run(&mut tl, (0..200).map(|n| nth(n, 3 * MS)));
    assert_eq!(numbers(&out), (0..200).collect::<Vec<_>>());
    for t in &out {
        assert_eq!(t.t_capture_ns, capture(t.frame.frame_number) + 3 * MS);
    }
    let s = tl.stats();
    assert_eq!((s.released, s.max_hold_ns, s.duplicates, s.late, s.reordered), (200, 0, 0, 0, 0));
    assert_eq!(s.offset_ns, Some(3_000_000 - SOURCE_AHEAD as i64));
    assert_eq!(s.stride, Some(1));
}

#[test]
fn bursts_of_five_give_the_evenly_spaced_sequence() {
    // 5 frames back to back every 50 ms, as a busy mocap PC delivers them: delays 40 ... 0 ms.
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let out = run(&mut tl, (0..1000).map(|n| nth(n, (4 - n % 5) * PERIOD + MS)));
    assert_eq!(out.len(), 1000);
    for t in &out {
        let truth = capture(t.frame.frame_number) + MS;
        assert!(t.t_capture_ns >= truth, "never earlier than the least delayed frame allows");
        if t.frame.frame_number >= 4 {
            assert_eq!(t.t_capture_ns, truth, "frame {}", t.frame.frame_number);
        }
    }
    assert!(out[4..].windows(2).all(|w| w[1].t_capture_ns - w[0].t_capture_ns == PERIOD));
    assert_eq!(tl.stats().max_hold_ns, 0, "bursts in order are not held");
}

#[test]
fn a_swap_is_put_back_in_order_without_waiting() {
    let mut frames: Vec<_> = (0..10).map(|n| nth(n, 0)).collect();
    frames.swap(4, 5);
    frames[5].t_ns = frames[4].t_ns; // frame 4 arrives just after frame 5
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let out = run(&mut tl, frames);
    assert_eq!(numbers(&out), (0..10).collect::<Vec<_>>());
    assert!(out.iter().all(|t| t.t_capture_ns == capture(t.frame.frame_number)));
    let s = tl.stats();
    assert_eq!((s.reordered, s.gap_timeouts, s.late, s.max_hold_ns), (1, 0, 0, 0));
}

#[test]
fn a_frame_after_a_gap_waits_at_most_max_hold() {
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let mut out = run(&mut tl, (0..3).map(|n| nth(n, 0)));
    // Frame 3 is lost; 4 and 5 wait for it, each no longer than 10 ms after arriving.
    let (f4, f5) = (nth(4, 0), nth(5, 0));
    let a4 = f4.t_ns;
    tl.push(f4);
    tl.release(a4 + 9 * MS, &mut out);
    assert_eq!(out.len(), 3, "still waiting for frame 3");
    tl.push(f5);
    tl.release(a4 + 10 * MS, &mut out);
    assert_eq!(numbers(&out), [0, 1, 2, 4, 5], "4's hold is over; 5 follows it in order");
    let s = tl.stats();
    assert_eq!((s.gap_timeouts, s.max_hold_ns), (1, 10 * MS));
    // The lost frame turning up now is late.
    tl.push(nth(3, 20 * MS));
    tl.release(a4 + 20 * MS, &mut out);
    assert_eq!((out.len(), tl.stats().late), (5, 1));
}

#[test]
fn a_frame_filling_the_gap_releases_the_held_ones() {
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let mut frames: Vec<_> = (0..8).map(|n| nth(n, 0)).collect();
    let three = frames.remove(3);
    let mut out = run(&mut tl, frames.drain(..4)); // 0 1 2 4: 4 is held
    assert_eq!(numbers(&out), [0, 1, 2]);
    let now = three.t_ns + 15 * MS;
    tl.push(MocapFrame { t_ns: now, ..three }); // 3 arrives 15 ms late, within 4's hold
    tl.release(now, &mut out);
    out.extend(run(&mut tl, frames));
    assert_eq!(numbers(&out), (0..8).collect::<Vec<_>>());
    assert!(out.iter().all(|t| t.t_capture_ns == capture(t.frame.frame_number)));
    assert_eq!(tl.stats().max_hold_ns, 5 * MS);
}

#[test]
fn a_stride_of_two_is_learned_after_one_hold() {
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let mut out = Vec::new();
    for n in 0..50 {
        let f = MocapFrame { frame_number: 2 * n, ..nth(n, 0) };
        let now = f.t_ns;
        tl.push(f);
        tl.release(now, &mut out);
        tl.release(now + 10 * MS, &mut out); // the next poll, before the next frame is pushed
    }
    assert_eq!(out.len(), 50);
    let s = tl.stats();
    assert_eq!((s.stride, s.gap_timeouts), (Some(2), 1), "only the second frame waited");
}

#[test]
fn duplicates_by_number_or_by_source_time_are_dropped() {
    let mut frames: Vec<_> = (0..10).map(|n| nth(n, 0)).collect();
    let copy = MocapFrame { t_ns: frames[6].t_ns, ..frames[3].clone() };
    let renumbered = MocapFrame { frame_number: 99, t_ns: frames[7].t_ns, ..frames[5].clone() };
    let same_number =
        MocapFrame { t_source_ns: frames[8].t_source_ns.map(|s| s + 1), t_ns: frames[8].t_ns, ..frames[8].clone() };
    frames.insert(7, copy);
    frames.insert(9, renumbered);
    frames.insert(11, same_number);
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let out = run(&mut tl, frames);
    assert_eq!(numbers(&out), (0..10).collect::<Vec<_>>());
    assert_eq!((tl.stats().duplicates, tl.stats().late), (3, 0));
}

#[test]
fn the_second_part_of_a_cut_frame_is_released_its_copy_is_not() {
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let mut out = run(&mut tl, (0..3).map(|n| nth(n, 0)));
    let part = |name: &str| MocapFrame { bodies: vec![body(name)], ..nth(3, 0) };
    for f in [part("cf1"), part("cf2"), part("cf2"), part("cf1")] {
        tl.push(f);
    }
    tl.release(nth(3, 0).t_ns, &mut out);
    let names: Vec<_> = out[3..].iter().map(|t| (t.frame.frame_number, &*t.frame.bodies[0].name)).collect();
    assert_eq!(names, [(3, "cf1"), (3, "cf2")]);
    assert_eq!(out[3].t_capture_ns, out[4].t_capture_ns);
    assert_eq!((tl.stats().continuations, tl.stats().duplicates), (1, 2));
    // A part of a frame still held goes out with it.
    let (f5, f5b) = (nth(5, 0), MocapFrame { bodies: vec![body("cf2")], ..nth(5, 0) });
    let now = f5.t_ns;
    tl.push(f5);
    tl.push(f5b);
    tl.release(now + 10 * MS, &mut out);
    assert_eq!(numbers(&out[5..]), [5, 5]);
}

#[test]
fn a_restarted_source_clock_is_learned_anew() {
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let mut out = run(&mut tl, (0..300).map(|n| nth(n, MS)));
    // The system restarts: frame numbers and its clock count from zero again, 2 s later.
    let restart = capture(300) + 2000 * MS;
    let again = (0..100).map(|k| {
        let capture = restart + k * PERIOD;
        MocapFrame { t_source_ns: Some(k * PERIOD), ..frame(k, capture, capture + LATENCY + MS) }
    });
    out.extend(run(&mut tl, again));
    assert_eq!(out.len(), 400);
    assert_eq!(tl.stats().clock_resets, 1);
    for (k, t) in out[300..].iter().enumerate() {
        assert_eq!(t.t_capture_ns, restart + k as u64 * PERIOD + MS);
    }
    // Then it jumps 1000 s ahead (a new epoch): learned anew again.
    let ahead = (100..150).map(|k| {
        let capture = restart + k * PERIOD;
        MocapFrame { t_source_ns: Some(k * PERIOD + 1_000_000 * MS), ..frame(k, capture, capture + LATENCY + MS) }
    });
    out.extend(run(&mut tl, ahead));
    assert_eq!((out.len(), tl.stats().clock_resets), (450, 2));
    assert_eq!(out[449].t_capture_ns, restart + 149 * PERIOD + MS);
}

#[test]
fn frames_without_a_source_time_fall_back_to_arrival_minus_latency() {
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let frames = (0..5).map(|n| MocapFrame { t_source_ns: None, ..nth(n, (4 - n) * PERIOD) });
    let mut frames: Vec<_> = frames.collect();
    frames.push(frames[2].clone());
    let out = run(&mut tl, frames);
    assert_eq!(numbers(&out), [0, 1, 2, 3, 4]);
    assert!(out.iter().all(|t| t.t_capture_ns == t.t_arrival_ns - LATENCY));
    assert_eq!((tl.stats().without_source, tl.stats().duplicates), (5, 1));
}

#[test]
fn a_bound_older_than_the_window_drifts_upwards() {
    // 3 s without the least delayed frames: the 1 ms bound drifts 200 ppm of 2 s, 400 us.
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let mut out = run(&mut tl, (0..10).map(|n| nth(n, MS)));
    out.extend(run(&mut tl, (10..310).map(|n| nth(n, 5 * MS))));
    let last = out.last().map(|t| t.t_capture_ns - capture(309));
    assert_eq!(last, Some(MS + 200 * (capture(309) - capture(9) - 1000 * MS) / 1_000_000));
}
