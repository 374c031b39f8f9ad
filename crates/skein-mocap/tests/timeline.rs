//! Properties of `MocapTimeline`: whatever the delivery (bursts, jitter, swaps, duplicates),
//! evenly captured frames come out evenly spaced, on the source clock mapped to the station's;
//! clock offsets of ±1e9 s and drifts of ±100 ppm are followed; garbage never panics.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use skein_mocap::{BodyPose, MocapFrame, MocapTimeline, TimedFrame, TimelineConfig};
use skein_types::{UnitQuaternion, Vec3};

const MS: u64 = 1_000_000;

fn body(name: &str) -> BodyPose {
    BodyPose { name: name.into(), pos_world: Vec3::zeros(), quat_world_body: UnitQuaternion::identity(), tracked: true }
}

fn frame(n: u64, arrival_ns: u64, source_ns: u64, latency_ns: Option<u64>) -> MocapFrame {
    MocapFrame {
        t_ns: arrival_ns,
        frame_number: n,
        t_source_ns: Some(source_ns),
        latency_ns,
        bodies: vec![body("cf1")],
    }
}

/// Push each frame, releasing at its arrival, then once more a hold later.
fn run(cfg: TimelineConfig, frames: impl IntoIterator<Item = MocapFrame>) -> (Vec<TimedFrame>, MocapTimeline) {
    let mut tl = MocapTimeline::new(cfg);
    let mut out = Vec::new();
    let mut now = 0;
    for f in frames {
        now = f.t_ns;
        tl.push(f);
        tl.release(now, &mut out);
    }
    tl.release(now.saturating_add(cfg.max_hold_ns), &mut out);
    (out, tl)
}

fn key(out: &[TimedFrame]) -> Vec<(u64, u64)> {
    out.iter().map(|t| (t.frame.frame_number, t.t_capture_ns)).collect()
}

/// A stream captured every `period_ns` from station time `station0_ns` (source time
/// `source0_ns`), with a reported latency.
#[derive(Debug, Clone, Copy)]
struct Stream {
    station0_ns: u64,
    source0_ns: u64,
    period_ns: u64,
    latency_ns: Option<u64>,
}

impl Stream {
    fn capture(&self, k: u64) -> u64 {
        self.station0_ns + k * self.period_ns
    }

    /// Frame `k` arriving at `arrival_ns`.
    fn frame(&self, k: u64, arrival_ns: u64) -> MocapFrame {
        frame(k, arrival_ns, self.source0_ns + k * self.period_ns, self.latency_ns)
    }

    /// Frame `k` delayed `delay_ns` beyond its reported latency.
    fn delayed(&self, k: u64, delay_ns: u64) -> MocapFrame {
        self.frame(k, self.capture(k) + self.latency_ns.unwrap_or(0) + delay_ns)
    }
}

fn stream() -> impl Strategy<Value = Stream> {
    (0u64..4_000_000_000_000_000_000, 0u64..4_000_000_000_000_000_000, 1u64..20, prop::option::of(0u64..5 * MS))
        .prop_map(|(station0_ns, source0_ns, ms, latency_ns)| Stream {
            station0_ns,
            source0_ns,
            period_ns: ms * MS,
            latency_ns,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Frames in order with arbitrary delays (bursts, jitter): every capture time is the truth
    /// plus the least delay seen so far, so from the least delayed frame on the sequence is
    /// exactly the even one.
    #[test]
    fn in_order_delays_give_the_truth_plus_the_least_delay(
        s in stream(),
        delays in prop::collection::vec(0u64..60 * MS, 2..120),
    ) {
        let cfg = TimelineConfig { window_ns: 10_000 * MS, ..TimelineConfig::default() };
        let latency = s.latency_ns.unwrap_or(0);
        let mut arrivals: Vec<u64> = Vec::new();
        for (k, d) in delays.iter().enumerate() {
            let a = s.capture(k as u64) + latency + d;
            arrivals.push(arrivals.last().map_or(a, |&prev| prev.max(a)));
        }
        let frames = arrivals.iter().enumerate().map(|(k, &a)| s.frame(k as u64, a));
        let (out, tl) = run(cfg, frames);
        prop_assert_eq!(out.len(), delays.len());
        let mut least = u64::MAX;
        for (k, t) in out.iter().enumerate() {
            least = least.min(arrivals[k] - latency - s.capture(k as u64));
            prop_assert_eq!(t.frame.frame_number, k as u64);
            prop_assert_eq!(t.t_capture_ns, s.capture(k as u64) + least);
        }
        let offset = i128::from(s.station0_ns) - i128::from(s.source0_ns) + i128::from(least);
        prop_assert_eq!(tl.offset_ns().map(i128::from), Some(offset));
        let st = tl.stats();
        prop_assert_eq!((st.max_hold_ns, st.duplicates, st.late, st.clock_resets), (0, 0, 0, 0));
    }

    /// Adjacent swaps (the earlier frame arriving just after the later one) and duplicates
    /// (arriving up to 3 periods after the original) give the even delivery's sequence.
    #[test]
    fn swaps_and_duplicates_give_the_even_sequence(
        s in stream(),
        n in 3usize..150,
        delay_ns in 0u64..20 * MS,
        swaps in prop::collection::vec(prop::bool::weighted(0.2), 150),
        dups in prop::collection::vec((0usize..150, 0u64..3), 0..20),
    ) {
        let cfg = TimelineConfig::default();
        let even: Vec<_> = (0..n as u64).map(|k| s.delayed(k, delay_ns)).collect();
        let (want, _) = run(cfg, even.clone());
        let mut arriving = even.clone();
        let mut k = 1;
        while k + 1 < n {
            if swaps[k] {
                arriving.swap(k, k + 1);
                arriving[k + 1].t_ns = arriving[k].t_ns;
                k += 1;
            }
            k += 1;
        }
        let copies: Vec<_> = dups.iter().filter(|(i, _)| *i < n).map(|&(i, periods)| {
            MocapFrame { t_ns: even[i].t_ns + periods * s.period_ns, ..even[i].clone() }
        }).collect();
        arriving.extend(copies.iter().cloned());
        arriving.sort_by_key(|f| f.t_ns); // stable: a copy comes after what arrives with it
        let (got, tl) = run(cfg, arriving);
        prop_assert_eq!(key(&got), key(&want));
        let st = tl.stats();
        prop_assert_eq!((st.duplicates, st.late, st.gap_timeouts), (copies.len() as u64, 0, 0));
    }

    /// The station clock runs `ppm` faster than the source's, from an offset of up to ±1e9 s;
    /// delays of 0-5 ms, every tenth frame undelayed: capture times stay within the drift
    /// over the window of the truth, and their spacing within the drift of the period.
    #[test]
    fn offsets_and_drifts_are_followed(
        offset_ns in -1_000_000_000_000_000_000i64..1_000_000_000_000_000_000,
        ppm in -100.0f64..100.0,
        delays in prop::collection::vec(0u64..5 * MS, 3000),
    ) {
        let cfg = TimelineConfig::default();
        let (source0, period) = (2_000_000_000_000_000_000u64, 10 * MS);
        let eps = ppm * 1e-6;
        let truth = |k: u64| {
            let elapsed = (k * period) as f64;
            (i128::from(source0) + i128::from(offset_ns) + (elapsed + eps * elapsed).round() as i128) as u64
        };
        let frames = (0..3000u64).map(|k| {
            let delay = if k % 10 == 0 { 0 } else { delays[k as usize] };
            frame(k, truth(k) + 3 * MS + delay, source0 + k * period, Some(3 * MS))
        });
        let (out, tl) = run(cfg, frames);
        prop_assert_eq!(out.len(), 3000);
        let lag = eps.abs() * 1.1e9 + 10.0;
        let step = eps.abs() * (1e8 + period as f64) + 10.0;
        for (k, t) in out.iter().enumerate().skip(1) {
            let err = (i128::from(t.t_capture_ns) - i128::from(truth(k as u64))) as f64;
            prop_assert!(err.abs() <= lag, "frame {k}: {err} ns off (bound {lag})");
            let spacing = (i128::from(t.t_capture_ns) - i128::from(out[k - 1].t_capture_ns)) as f64;
            prop_assert!((spacing - period as f64).abs() <= step, "frame {k}: spaced {spacing} ns");
        }
        prop_assert_eq!(tl.stats().clock_resets, 0);
    }
}

/// Times and counters weighted towards the extremes.
fn extreme() -> impl Strategy<Value = u64> {
    prop_oneof![Just(0), Just(u64::MAX), Just(u64::MAX - 1), 0u64..1000, any::<u64>()]
}

#[derive(Debug, Clone)]
enum Op {
    Push(MocapFrame),
    Release(u64),
}

fn op() -> impl Strategy<Value = Op> {
    let names = prop::collection::vec(prop::sample::select(vec!["a", "b", "c"]), 0..3);
    let push = (extreme(), extreme(), prop::option::of(extreme()), prop::option::of(extreme()), names).prop_map(
        |(t_ns, frame_number, t_source_ns, latency_ns, names)| {
            Op::Push(MocapFrame {
                t_ns,
                frame_number,
                t_source_ns,
                latency_ns,
                bodies: names.into_iter().map(body).collect(),
            })
        },
    );
    prop_oneof![3 => push, 1 => extreme().prop_map(Op::Release)]
}

fn config() -> impl Strategy<Value = TimelineConfig> {
    let ppm = prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(-1.0), 0.0f64..1e6];
    (extreme(), ppm, extreme(), extreme()).prop_map(|(max_hold_ns, drift_ppm, window_ns, jump_ns)| TimelineConfig {
        max_hold_ns,
        drift_ppm,
        window_ns,
        jump_ns,
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Any frames, any times, any settings: no panic, no frame lost or invented, no capture
    /// after its arrival.
    #[test]
    fn garbage_never_panics_and_every_frame_is_accounted_for(
        cfg in prop_oneof![Just(TimelineConfig::default()), config()],
        ops in prop::collection::vec(op(), 0..200),
    ) {
        let mut tl = MocapTimeline::new(cfg);
        let (mut out, mut pushed) = (Vec::new(), 0u64);
        for op in ops {
            match op {
                Op::Push(f) => {
                    pushed += 1;
                    tl.push(f);
                }
                Op::Release(now) => tl.release(now, &mut out),
            }
        }
        tl.release(u64::MAX, &mut out);
        let st = tl.stats();
        prop_assert_eq!(st.released, out.len() as u64);
        prop_assert_eq!(pushed, st.released + st.duplicates + st.late + tl.pending() as u64);
        prop_assert!(out.iter().all(|t| t.t_capture_ns <= t.t_arrival_ns));
    }
}

#[test]
fn extreme_times_and_a_zero_frame_number_are_survived() {
    let mut tl = MocapTimeline::new(TimelineConfig::default());
    let mut out = Vec::new();
    for (t, n, s) in [(u64::MAX, 0, u64::MAX), (0, 0, 0), (u64::MAX, u64::MAX, 0), (0, 1, u64::MAX), (5, 0, 5)] {
        tl.push(MocapFrame { latency_ns: Some(u64::MAX), ..frame(n, t, s, None) });
        tl.release(t, &mut out);
    }
    tl.release(u64::MAX, &mut out);
    assert!(tl.stats().clock_resets >= 1);
    assert!(out.iter().all(|t| t.t_capture_ns <= t.t_arrival_ns));
}
