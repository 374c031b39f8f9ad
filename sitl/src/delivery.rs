//! How the SITL mocap system's frames reach the station: bursts, swaps, duplicates, jitter, a
//! source clock with its own epoch, and a wrongly configured up axis (`[sitl.mocap_delivery]`,
//! `[sitl] mocap_up`).
//!
//! The world hands every captured frame to a [`Delivery`], which stamps it on the mocap
//! system's clock (`t_source = capture + source_clock_offset_s`), decides when it arrives
//! (`t_ns`) and in which order, and queues it; the in-process mocap source and the NatNet
//! emulator both take frames from that queue once they have arrived, so a burst really goes
//! over the wire back to back. Randomness comes from the delivery's own generator, seeded from
//! the world's seed: flights stay deterministic, and an even delivery (the default) draws
//! nothing and leaves every frame as the world made it.
//!
//! A wrongly configured up axis: the NatNet emulator streams in the axes it is given
//! (`NetSitl::with_natnet(server, mocap_up.unwrap_or(mocap.up))`), and the station's client
//! converts with its own `mocap.up`. In-process, where no conversion happens, the world applies
//! [`axis_error`]`(streamed, assumed)` to every pose instead (`SitlWorld::set_axis_error`).

use std::collections::VecDeque;

use rand::{RngExt as _, SeedableRng, rngs::Xoshiro256PlusPlus};
use serde::{Deserialize, Serialize};
use skein_mocap::{MocapFrame, UpAxis};
use skein_types::{UnitQuaternion, s_to_ns};

/// Largest burst: 1000 frames.
const MAX_BURST: u32 = 1000;
/// Largest source-clock epoch offset (s): about 31 years.
const MAX_OFFSET_S: f64 = 1e9;
/// Largest jitter (s).
const MAX_JITTER_S: f64 = 1.0;
/// Mixed into the world's seed for the delivery's generator.
const SEED_SALT: u64 = 0x6d6f_6361_705f_646c;

/// How the simulated mocap system's frames reach the station (`[sitl.mocap_delivery]`); the
/// default is an even delivery, each frame `mocap_latency_s` after its capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MocapDelivery {
    /// Frames come in bursts of this many, back to back when the last of them is sent (1: no
    /// bursts). 5 at 100 Hz: 5 frames every 50 ms, the first 40 ms late.
    pub burst_frames: u32,
    /// Probability that a frame is swapped with the next (arrives just after it).
    pub reorder_prob: f64,
    /// Probability that a frame arrives twice (the copy right after it).
    pub duplicate_prob: f64,
    /// The mocap system's clock counts from another epoch (s): `t_source = capture + offset`.
    pub source_clock_offset_s: f64,
    /// Random extra delay of each frame, uniform in `[0, jitter_s]` (s); frames stay in order.
    pub jitter_s: f64,
}

impl Default for MocapDelivery {
    fn default() -> Self {
        Self { burst_frames: 1, reorder_prob: 0.0, duplicate_prob: 0.0, source_clock_offset_s: 0.0, jitter_s: 0.0 }
    }
}

impl MocapDelivery {
    /// Check the settings; the first problem is returned, naming its key (under
    /// `mocap_delivery`).
    pub fn validate(&self) -> Result<(), (String, String)> {
        let mut c = skein_types::checks::Checks::new();
        c.section("mocap_delivery", |c| self.check(c));
        c.first().map_err(|p| (p.key, p.reason))
    }

    /// Check every key against its documented range (keys as in `[sitl.mocap_delivery]`).
    pub fn check(&self, c: &mut skein_types::checks::Checks) {
        c.count("burst_frames", u64::from(self.burst_frames), 1, u64::from(MAX_BURST));
        c.range("reorder_prob", self.reorder_prob, 0.0, 1.0);
        c.range("duplicate_prob", self.duplicate_prob, 0.0, 1.0);
        c.range("source_clock_offset_s", self.source_clock_offset_s, 0.0, MAX_OFFSET_S);
        c.range("jitter_s", self.jitter_s, 0.0, MAX_JITTER_S);
    }
}

/// The rotation a station that takes a stream in `streamed` axes for `assumed` axes puts on
/// every world pose (identity when they agree).
pub fn axis_error(streamed: UpAxis, assumed: UpAxis) -> UnitQuaternion<f64> {
    assumed.rotation() * streamed.rotation().inverse()
}

/// Counters of a [`Delivery`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeliveryStats {
    /// Frames captured and handed over.
    pub frames: u64,
    /// Frames delivered after the next one.
    pub swapped: u64,
    /// Frames delivered twice.
    pub duplicated: u64,
}

/// Applies a [`MocapDelivery`] to the frames of the simulated mocap system, in capture order.
#[derive(Debug, Clone)]
pub struct Delivery {
    burst_frames: u64,
    reorder_prob: f64,
    duplicate_prob: f64,
    period_ns: u64,
    offset_ns: u64,
    jitter_ns: u64,
    rng: Xoshiro256PlusPlus,
    last_arrival_ns: u64,
    /// A frame waiting to be delivered after the next one.
    swapped: Option<MocapFrame>,
    axis_error: Option<UnitQuaternion<f64>>,
    stats: DeliveryStats,
}

impl Delivery {
    /// A delivery of frames captured every `period_ns`, its randomness seeded by `seed`.
    pub fn new(cfg: &MocapDelivery, period_ns: u64, seed: u64) -> Self {
        Self {
            burst_frames: u64::from(cfg.burst_frames.max(1)),
            reorder_prob: cfg.reorder_prob,
            duplicate_prob: cfg.duplicate_prob,
            period_ns,
            offset_ns: s_to_ns(cfg.source_clock_offset_s),
            jitter_ns: s_to_ns(cfg.jitter_s),
            rng: Xoshiro256PlusPlus::seed_from_u64(seed ^ SEED_SALT),
            last_arrival_ns: 0,
            swapped: None,
            axis_error: None,
            stats: DeliveryStats::default(),
        }
    }

    /// Turn every pose by `rotation` from now on (a wrongly configured up axis: see
    /// [`axis_error`]); `None` leaves poses alone.
    pub fn set_axis_error(&mut self, rotation: Option<UnitQuaternion<f64>>) {
        self.axis_error = rotation.filter(|r| r.angle() > 0.0);
    }

    /// Counters.
    pub fn stats(&self) -> DeliveryStats {
        self.stats
    }

    /// Queue a frame just captured: its `t_source_ns` is the capture time on the station
    /// clock, its `t_ns` the even arrival (capture + latency). `queue` stays in arrival order.
    pub fn deliver(&mut self, mut frame: MocapFrame, queue: &mut VecDeque<MocapFrame>) {
        self.stats.frames += 1;
        if let Some(r) = self.axis_error {
            for b in &mut frame.bodies {
                b.pos_world = r * b.pos_world;
                b.quat_world_body = r * b.quat_world_body;
            }
        }
        frame.t_source_ns = frame.t_source_ns.map(|t| t.saturating_add(self.offset_ns));
        // The last frame of a burst goes at once, the others wait for it.
        let burst_wait_ns = (self.burst_frames - 1 - frame.frame_number % self.burst_frames) * self.period_ns;
        let jitter_ns = if self.jitter_ns > 0 { (self.rng.random::<f64>() * self.jitter_ns as f64) as u64 } else { 0 };
        let arrival_ns = frame.t_ns.saturating_add(burst_wait_ns).saturating_add(jitter_ns);
        self.last_arrival_ns = arrival_ns.max(self.last_arrival_ns);
        frame.t_ns = self.last_arrival_ns;
        if let Some(mut earlier) = self.swapped.take() {
            earlier.t_ns = frame.t_ns;
            self.queue(frame, queue);
            self.queue(earlier, queue);
        } else if self.reorder_prob > 0.0 && self.rng.random::<f64>() < self.reorder_prob {
            self.stats.swapped += 1;
            self.swapped = Some(frame);
        } else {
            self.queue(frame, queue);
        }
    }

    fn queue(&mut self, frame: MocapFrame, queue: &mut VecDeque<MocapFrame>) {
        if self.duplicate_prob > 0.0 && self.rng.random::<f64>() < self.duplicate_prob {
            self.stats.duplicated += 1;
            queue.push_back(frame.clone());
        }
        queue.push_back(frame);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use skein_mocap::BodyPose;
    use skein_types::Vec3;

    const PERIOD: u64 = 10_000_000;
    const LATENCY: u64 = 3_000_000;

    /// Frames 0..n captured every 10 ms, as the world makes them, through `cfg`.
    fn delivered(cfg: &MocapDelivery, n: u64, seed: u64) -> (Vec<MocapFrame>, DeliveryStats) {
        let mut d = Delivery::new(cfg, PERIOD, seed);
        let mut queue = VecDeque::new();
        for k in 0..n {
            let body = BodyPose {
                name: "cf1".into(),
                pos_world: Vec3::new(0.0, 0.0, 1.0),
                quat_world_body: UnitQuaternion::identity(),
                tracked: true,
            };
            let capture = k * PERIOD;
            let frame = MocapFrame {
                t_ns: capture + LATENCY,
                frame_number: k,
                t_source_ns: Some(capture),
                latency_ns: Some(LATENCY),
                bodies: vec![body],
            };
            d.deliver(frame, &mut queue);
        }
        (queue.into(), d.stats())
    }

    #[test]
    fn the_default_delivers_every_frame_as_it_was_made() {
        let (frames, stats) = delivered(&MocapDelivery::default(), 100, 1);
        for (k, f) in frames.iter().enumerate() {
            let capture = k as u64 * PERIOD;
            assert_eq!((f.frame_number, f.t_ns, f.t_source_ns), (k as u64, capture + LATENCY, Some(capture)));
        }
        assert_eq!(stats, DeliveryStats { frames: 100, swapped: 0, duplicated: 0 });
        assert!(MocapDelivery::default().validate().is_ok());
    }

    #[test]
    fn bursts_arrive_back_to_back_with_evenly_spaced_source_times() {
        let cfg = MocapDelivery { burst_frames: 5, source_clock_offset_s: 1234.5, ..MocapDelivery::default() };
        let (frames, _) = delivered(&cfg, 100, 1);
        for burst in frames.chunks(5) {
            let last_capture = burst[4].frame_number * PERIOD;
            assert!(burst.iter().all(|f| f.t_ns == last_capture + LATENCY), "5 frames every 50 ms");
        }
        let offset = 1_234_500_000_000;
        assert!(frames.iter().all(|f| f.t_source_ns == Some(f.frame_number * PERIOD + offset)));
    }

    #[test]
    fn swaps_and_duplicates_happen_at_their_rates() {
        let cfg = MocapDelivery { reorder_prob: 0.1, duplicate_prob: 0.05, ..MocapDelivery::default() };
        let n = 20_000;
        let (frames, stats) = delivered(&cfg, n, 7);
        let swapped = frames.windows(2).filter(|w| w[1].frame_number < w[0].frame_number).count() as u64;
        let duplicated = frames.windows(2).filter(|w| w[1] == w[0]).count() as u64;
        assert_eq!((swapped, duplicated), (stats.swapped, stats.duplicated));
        assert_eq!(frames.len() as u64, n + duplicated);
        // A frame can be swapped only if the one before it was not: rate p / (1 + p).
        let within = |count: u64, p: f64| (count as f64 - n as f64 * p).abs() < 4.0 * (n as f64 * p).sqrt();
        assert!(within(swapped, 0.1 / 1.1), "{swapped} swaps");
        assert!(within(duplicated, 0.05), "{duplicated} duplicates");
        assert!(frames.windows(2).all(|w| w[0].t_ns <= w[1].t_ns), "the queue stays in arrival order");
        let swapped_late = frames.windows(2).filter(|w| w[1].frame_number < w[0].frame_number);
        assert!(swapped_late.into_iter().all(|w| w[0].t_ns == w[1].t_ns), "a swapped frame arrives just after");
        assert_eq!(delivered(&cfg, 500, 7).0, delivered(&cfg, 500, 7).0, "seeded");
        assert_ne!(delivered(&cfg, 500, 7).0, delivered(&cfg, 500, 8).0);
    }

    #[test]
    fn jitter_delays_frames_in_order() {
        let cfg = MocapDelivery { jitter_s: 0.02, ..MocapDelivery::default() };
        let (frames, _) = delivered(&cfg, 10_000, 3);
        assert!(frames.windows(2).all(|w| w[0].t_ns <= w[1].t_ns && w[0].frame_number < w[1].frame_number));
        let extra: Vec<u64> = frames.iter().map(|f| f.t_ns - f.frame_number * PERIOD - LATENCY).collect();
        assert!(extra.iter().all(|&e| e <= 30_000_000), "at most the jitter and the frame ahead");
        let mean = extra.iter().sum::<u64>() as f64 / extra.len() as f64;
        assert!(mean > 9e6 && mean < 14e6, "mean extra delay {mean} ns");
    }

    #[test]
    fn a_wrong_up_axis_turns_the_world() {
        let (y, z) = (UpAxis::Y, UpAxis::Z);
        assert_eq!(axis_error(y, y), UnitQuaternion::identity());
        // Motive streams y-up, the station takes it for z-up: 1 m up reads as 1 m along y.
        let r = axis_error(y, z);
        assert!((r * Vec3::new(0.0, 0.0, 1.0) - Vec3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
        let mut d = Delivery::new(&MocapDelivery::default(), PERIOD, 1);
        d.set_axis_error(Some(r));
        let (mut queue, body) = (VecDeque::new(), delivered(&MocapDelivery::default(), 1, 1).0.remove(0));
        d.deliver(body, &mut queue);
        assert!((queue[0].bodies[0].pos_world - Vec3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
        assert!(queue[0].bodies[0].quat_world_body.angle_to(&r) < 1e-12);
    }

    #[test]
    fn out_of_range_settings_are_refused_by_name() {
        let bad = [
            MocapDelivery { burst_frames: 0, ..MocapDelivery::default() },
            MocapDelivery { reorder_prob: 1.5, ..MocapDelivery::default() },
            MocapDelivery { duplicate_prob: f64::NAN, ..MocapDelivery::default() },
            MocapDelivery { source_clock_offset_s: -1.0, ..MocapDelivery::default() },
            MocapDelivery { jitter_s: f64::INFINITY, ..MocapDelivery::default() },
        ];
        let names: Vec<_> = bad.iter().map(|b| b.validate().unwrap_err().0).collect();
        let keys = ["burst_frames", "reorder_prob", "duplicate_prob", "source_clock_offset_s", "jitter_s"];
        assert_eq!(names, keys.map(|k| format!("mocap_delivery.{k}")));
    }
}
