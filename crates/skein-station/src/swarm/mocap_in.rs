//! The station's mocap input: the source, the tracker behind it, and what they counted.

use std::{collections::HashMap, sync::Arc};

use skein_estimate::{Estimate, Measurement, TrackEvent, Tracker, TrackerConfig};
use skein_mocap::{MocapError, MocapFrame, MocapSource, MocapTimeline, TimedFrame, TimelineConfig, TimelineStats};

use crate::{
    config::FlightConfig,
    observer::{BodyMocapStats, MocapCounters},
};

/// A measurement the tracker accepted in this poll, to forward to its drone.
pub(crate) type Accepted = (usize, skein_types::Vec3, skein_types::UnitQuaternion<f64>);

/// Mocap source, timeline, tracker and counters of a flight: frames go through the timeline
/// (source clock to station clock, duplicates dropped, reordering undone) and the tracker's
/// dynamics run on their capture times.
pub(crate) struct MocapIn {
    source: Box<dyn MocapSource>,
    timeline: MocapTimeline,
    /// `Some` once the source failed: it is not polled again and every estimate goes stale.
    pub failed: Option<MocapError>,
    tracker: Tracker,
    body_index: HashMap<Arc<str>, usize>,
    /// Tracker events not yet reported, with the frame time (ns).
    pub events: Vec<(u64, TrackEvent)>,
    latency_ms: Vec<Option<f64>>,
    accepted_at_round: Vec<u64>,
    /// Frames received.
    pub frames: u64,
    /// Body measurements rejected.
    pub rejected: u64,
    /// Names of every rigid body the source has streamed (for preflight's messages).
    pub seen_names: Vec<Arc<str>>,
}

impl MocapIn {
    /// Track `cfg`'s rigid bodies from `source`.
    pub fn new(cfg: &FlightConfig, source: Box<dyn MocapSource>) -> Self {
        let n = cfg.drones.len();
        Self {
            source,
            timeline: MocapTimeline::new(TimelineConfig::default()),
            failed: None,
            tracker: Tracker::new(TrackerConfig::for_rate(cfg.mocap.rate_hz, cfg.mocap.noise_m), n),
            body_index: cfg.drones.iter().enumerate().map(|(i, d)| (d.rigid_body.clone(), i)).collect(),
            events: Vec::new(),
            latency_ms: vec![None; n],
            accepted_at_round: vec![0; n],
            frames: 0,
            rejected: 0,
            seen_names: Vec::new(),
        }
    }

    /// Drone `i`'s estimate predicted to `t_ns`.
    pub fn estimate(&self, i: usize, t_ns: u64) -> Option<Estimate> {
        self.tracker.estimate(i, t_ns)
    }

    /// The tracker's counters of drone `i`.
    pub fn counters(&self, i: usize) -> skein_estimate::BodyCounters {
        self.tracker.counters(i).unwrap_or_default()
    }

    /// Read what the source has at `now_ns`; returns the measurements the tracker accepted.
    /// A failing source is reported once and never polled again: the estimates then go stale
    /// and the safety ladder brings every drone down.
    pub fn ingest(&mut self, now_ns: u64) -> Vec<Accepted> {
        let mut frames: Vec<MocapFrame> = Vec::new();
        if self.failed.is_none()
            && let Err(e) = self.source.poll(&mut frames)
        {
            self.failed = Some(e);
        }
        self.frames += frames.len() as u64;
        for frame in frames {
            self.timeline.push(frame);
        }
        let mut timed = Vec::new();
        self.timeline.release(now_ns, &mut timed);
        if timed.is_empty() {
            let events = self.tracker.tick(now_ns);
            self.events.extend(events.into_iter().map(|e| (now_ns, e)));
        }
        let mut accepted = Vec::new();
        for frame in &timed {
            self.fuse(frame, &mut accepted);
        }
        accepted
    }

    /// What the timeline counted (duplicates, late frames, reorders, clock resets).
    pub fn timeline_stats(&self) -> TimelineStats {
        self.timeline.stats()
    }

    fn fuse(&mut self, timed: &TimedFrame, accepted: &mut Vec<Accepted>) {
        let frame: &MocapFrame = &timed.frame;
        let latency_ms = timed.t_arrival_ns.saturating_sub(timed.t_capture_ns) as f64 * 1e-6;
        let n = self.accepted_at_round.len();
        let mut measured: Vec<Measurement> = vec![None; n];
        for body in &frame.bodies {
            if !self.seen_names.contains(&body.name) {
                self.seen_names.push(body.name.clone());
            }
            let Some(&i) = self.body_index.get(&body.name).filter(|_| body.tracked) else { continue };
            measured[i] = Some((body.pos_world, body.quat_world_body));
            self.latency_ms[i] = Some(latency_ms);
        }
        let before: Vec<skein_estimate::BodyCounters> = (0..n).map(|i| self.counters(i)).collect();
        let events = self.tracker.update(timed.t_capture_ns, &measured);
        self.events.extend(events.into_iter().map(|e| (timed.t_capture_ns, e)));
        for (i, m) in measured.iter().enumerate() {
            let now = self.counters(i);
            self.rejected += now.rejected - before[i].rejected;
            if let (Some((p, q)), true) = (m, now.accepted > before[i].accepted) {
                accepted.push((i, *p, *q));
            }
        }
    }

    /// Counters for the observer; per-body rates over `h_s` since the last call.
    pub fn stats(&mut self, h_s: f64) -> MocapCounters {
        let bodies = (0..self.accepted_at_round.len())
            .map(|i| {
                let counters = self.counters(i);
                let before = std::mem::replace(&mut self.accepted_at_round[i], counters.accepted);
                let rate_hz = (counters.accepted - before) as f64 / h_s;
                BodyMocapStats { counters, rate_hz, latency_ms: self.latency_ms[i] }
            })
            .collect();
        MocapCounters { frames: self.frames, rejected: self.rejected, bodies }
    }
}

/// The body a tracker event is about, and what happened, for people.
pub(crate) fn describe(e: &TrackEvent) -> (usize, String) {
    match *e {
        TrackEvent::Jump { body, dist_m } => (body, format!("jump of {dist_m:.3} m rejected")),
        TrackEvent::AttitudeJump { body, angle_rad } => (body, format!("attitude jump of {angle_rad:.2} rad rejected")),
        TrackEvent::Swapped { a, b } => (a, format!("identities of bodies {a} and {b} swapped; re-assigned")),
        TrackEvent::Merged { body, onto } => (body, format!("measured on top of body {onto}; rejected")),
        TrackEvent::Reacquired { body, frames } => (body, format!("re-acquired after {frames} rejected frames")),
        TrackEvent::Stale { body } => (body, "no fresh pose: holding the estimate".into()),
        TrackEvent::Fresh { body } => (body, "tracked again".into()),
    }
}
