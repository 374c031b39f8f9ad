//! Frames in source order, their capture times on the station clock.
//!
//! A mocap system stamps each frame with its capture time `s` on its own clock (NatNet's
//! camera mid-exposure, QTM's timestamp, VRPN's timeval, the SITL's capture time:
//! [`MocapFrame::t_source_ns`]); the station stamps it on arrival `a` with its clock
//! ([`MocapFrame::t_ns`]). Dynamics must use the capture time: frames that arrive in bursts, out
//! of order or twice carry the same motion as evenly delivered ones, and only the source clock
//! knows when they were taken. [`MocapTimeline`] maps `s` onto the station clock and releases
//! frames in source order. It is pure: time is an argument, nothing is read from a clock.
//!
//! # The clock offset
//!
//! Write `station = source + c`. A frame cannot arrive before it was captured and sent, so each
//! frame gives an upper bound on `c` at its source time:
//!
//! ```text
//! d_i = a_i - (s_i + L_i) >= c(s_i)        L_i: the latency the system reports (0 if none)
//! ```
//!
//! The estimate is the lower envelope of these bounds. A bound holds unchanged for `window_ns`
//! of source time; after that it may drift upwards by `drift_ppm` of elapsed source time, so a
//! station clock running faster than the source's (c growing) is followed when no fresh bound is
//! low enough (a slower one, c shrinking, is followed by the fresh bounds themselves):
//!
//! ```text
//! c_hat(s) = min_i ( d_i + rho * max(0, s - s_i - W) )        rho = drift_ppm * 1e-6
//! t_capture = min( s + c_hat(s), a - L )
//! ```
//!
//! If the network adds a delay `delta_i >= 0` on top of `L_i`, then `d_i = c + delta_i` and,
//! once the least delayed frame of the window has arrived, `c_hat = c + min(delta)`: every
//! capture time is the true one plus the same constant, whatever the delays in between (bursts,
//! jitter) were: exactly the sequence an even delivery gives. With a clock-rate difference
//! `eps` (|eps| < rho), the rising case lags by at most `eps * W`, a constant to within `eps`
//! per frame period.
//!
//! A source clock that jumps is learned anew (counted in [`TimelineStats::clock_resets`]): a
//! frame captured more than `jump_ns` before the newest one, or whose bound lies more than
//! `jump_ns` below the estimate (the source clock ran ahead of the arrivals), or that is both
//! older than the newest frame and more than `jump_ns` above the estimate (a restarted Motive
//! or QTM counting from zero again). Frames without a source time fall back to `a - L` and are
//! released at once.
//!
//! # Order
//!
//! Frames are released in source-time order. A frame whose frame number follows a gap (more
//! than one stride after the last released frame; the stride is learned, some systems count by
//! 2) is held up to `max_hold_ns` after its arrival for the missing ones, then released anyway;
//! frames in order are released at once, so nothing is delayed when nothing is out of order.
//! A frame with the frame number or source time of a recent or held frame is a duplicate and is
//! dropped, unless it has the same number and source time and none of the same bodies (a frame
//! cut in two on its way, as VRPN's per-tracker reports can be): that part is released too. A
//! frame captured before the last released one is dropped as late. The first frame after a
//! start or a reset is released at once: nothing is known to wait for.

mod envelope;

use std::collections::VecDeque;
use std::sync::Arc;

use crate::MocapFrame;
use envelope::Envelope;

/// Most frames held at once; beyond it the oldest is released (a stream that never fills its
/// gaps cannot grow the buffer).
const MAX_HELD: usize = 1024;
/// Recent frames remembered to recognise duplicates.
const RECENT: usize = 64;
/// Largest frame-number step taken as a stride.
const MAX_STRIDE: u64 = 16;
/// A frame-number step above this many strides is a renumbering, not a gap to wait for.
const MAX_GAP_STRIDES: u64 = 1000;

/// Settings of a [`MocapTimeline`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimelineConfig {
    /// Longest a frame after a gap in frame numbers waits for the missing ones (ns).
    pub max_hold_ns: u64,
    /// How fast an offset bound may drift upwards once it is older than `window_ns` (parts per
    /// million of elapsed source time); negative or not finite counts as 0.
    pub drift_ppm: f64,
    /// How long an offset bound holds unchanged (ns of source time).
    pub window_ns: u64,
    /// A source-clock step larger than this (ns) is a reset of the source clock.
    pub jump_ns: u64,
}

impl Default for TimelineConfig {
    fn default() -> Self {
        Self { max_hold_ns: 10_000_000, drift_ppm: 200.0, window_ns: 1_000_000_000, jump_ns: 1_000_000_000 }
    }
}

/// A released frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedFrame {
    /// Capture time on the station clock (ns): use it for dynamics.
    pub t_capture_ns: u64,
    /// Arrival time on the station clock (ns): for latency and staleness.
    pub t_arrival_ns: u64,
    /// The frame as it arrived.
    pub frame: MocapFrame,
}

/// Counters of a [`MocapTimeline`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TimelineStats {
    /// Frames released.
    pub released: u64,
    /// Frames dropped as duplicates (same frame number or source time as a recent frame).
    pub duplicates: u64,
    /// Frames dropped because a later-captured frame had already been released.
    pub late: u64,
    /// Frames that arrived after a later-captured one and were put back in order.
    pub reordered: u64,
    /// Times the source clock jumped and the offset was learned anew.
    pub clock_resets: u64,
    /// Frames released after waiting the whole hold for missing ones.
    pub gap_timeouts: u64,
    /// Parts of frames cut in two (same number and source time, other bodies), released.
    pub continuations: u64,
    /// Frames released without a source time (capture = arrival - latency).
    pub without_source: u64,
    /// Longest time from a frame's arrival to its release (ns).
    pub max_hold_ns: u64,
    /// The current offset estimate, station minus source (ns).
    pub offset_ns: Option<i64>,
    /// The learned frame-number stride.
    pub stride: Option<u64>,
}

/// A frame waiting for its release.
#[derive(Debug, Clone)]
struct Held {
    t_source_ns: u64,
    frame: MocapFrame,
}

/// The last frame released with a source time.
#[derive(Debug, Clone)]
struct Last {
    frame_number: u64,
    t_source_ns: u64,
    /// Bodies released under this frame number (to tell a cut frame's second part).
    names: Vec<Arc<str>>,
}

/// What a pushed frame is.
enum Kind {
    Fresh,
    Duplicate,
    Late,
    /// Another part of the held frame at this index.
    PartOfHeld(usize),
    /// Another part of the last released frame.
    PartOfLast,
}

/// Orders mocap frames by their source clock and maps their capture times onto the station
/// clock (see the module docs). Never panics, whatever the frames carry.
#[derive(Debug, Clone)]
pub struct MocapTimeline {
    cfg: TimelineConfig,
    envelope: Envelope,
    /// Frames with a source time, waiting, by source time.
    held: Vec<Held>,
    /// Frames to release first (no source time, parts of released frames, flushed on a reset).
    ready: VecDeque<TimedFrame>,
    last: Option<Last>,
    /// `(frame number, source time)` of recently released frames.
    recent: VecDeque<(u64, u64)>,
    /// Frame numbers of recent frames without a source time.
    recent_unsourced: VecDeque<u64>,
    /// Largest source time pushed since the last reset.
    newest_source_ns: Option<u64>,
    stride: Option<u64>,
    stats: TimelineStats,
}

impl MocapTimeline {
    /// An empty timeline.
    pub fn new(cfg: TimelineConfig) -> Self {
        Self {
            cfg,
            envelope: Envelope::new(cfg.window_ns, cfg.drift_ppm),
            held: Vec::new(),
            ready: VecDeque::new(),
            last: None,
            recent: VecDeque::new(),
            recent_unsourced: VecDeque::new(),
            newest_source_ns: None,
            stride: None,
            stats: TimelineStats::default(),
        }
    }

    /// Take a frame as it arrives; `frame.t_ns` is its arrival on the station clock.
    pub fn push(&mut self, frame: MocapFrame) {
        let Some(s) = frame.t_source_ns else { return self.push_unsourced(frame) };
        let bound = bound_ns(&frame, s);
        if self.is_jump(s, bound) {
            self.reset_clock();
        }
        match self.classify(&frame, s) {
            Kind::Duplicate => self.stats.duplicates += 1,
            Kind::Late => self.stats.late += 1,
            Kind::PartOfHeld(i) => {
                self.stats.continuations += 1;
                self.held.insert(i + 1, Held { t_source_ns: s, frame });
            }
            Kind::PartOfLast => {
                self.stats.continuations += 1;
                if let Some(last) = self.last.as_mut() {
                    last.names.extend(frame.bodies.iter().map(|b| b.name.clone()));
                }
                let timed = self.timed(s, frame);
                self.ready.push_back(timed);
            }
            Kind::Fresh => self.insert(s, bound, frame),
        }
    }

    /// Move the frames ready by `now_ns` to `out`, oldest first.
    pub fn release(&mut self, now_ns: u64, out: &mut Vec<TimedFrame>) {
        while let Some(t) = self.ready.pop_front() {
            self.emit(now_ns, t, out);
        }
        // Everything up to the last frame whose hold is over goes, gap or not.
        let expired = self.held.iter().rposition(|h| now_ns.saturating_sub(h.frame.t_ns) >= self.cfg.max_hold_ns);
        let mut forced = expired.map_or(0, |i| i + 1);
        while !self.held.is_empty() {
            let gap = self.follows_gap(self.held[0].frame.frame_number);
            if forced == 0 && gap {
                break;
            }
            forced = forced.saturating_sub(1);
            self.stats.gap_timeouts += u64::from(gap);
            let h = self.held.remove(0);
            let timed = self.release_held(h);
            self.emit(now_ns, timed, out);
        }
    }

    /// The offset estimate, station minus source clock (ns), if any frame has given one.
    pub fn offset_ns(&self) -> Option<i64> {
        let newest = self.newest_source_ns?;
        self.envelope.estimate(newest).map(clamp_i64)
    }

    /// Counters.
    pub fn stats(&self) -> TimelineStats {
        TimelineStats { offset_ns: self.offset_ns(), stride: self.stride, ..self.stats }
    }

    /// Frames taken but not released yet.
    pub fn pending(&self) -> usize {
        self.held.len() + self.ready.len()
    }

    fn push_unsourced(&mut self, frame: MocapFrame) {
        if self.recent_unsourced.contains(&frame.frame_number) {
            self.stats.duplicates += 1;
            return;
        }
        remember(&mut self.recent_unsourced, frame.frame_number);
        self.stats.without_source += 1;
        let t_capture_ns = frame.t_ns.saturating_sub(frame.latency_ns.unwrap_or(0));
        self.ready.push_back(TimedFrame { t_capture_ns, t_arrival_ns: frame.t_ns, frame });
    }

    /// Whether a frame at source time `s` with offset bound `bound` says the source clock jumped.
    fn is_jump(&self, s: u64, bound: i128) -> bool {
        let Some(newest) = self.newest_source_ns else { return false };
        let jump = i128::from(self.cfg.jump_ns);
        let back = s.saturating_add(self.cfg.jump_ns) < newest;
        let est = self.envelope.estimate(s);
        let ahead = est.is_some_and(|e| bound.saturating_add(jump) < e);
        let restarted = s < newest && est.is_some_and(|e| bound > e.saturating_add(jump));
        back || ahead || restarted
    }

    /// Learn the source clock anew; held frames go out with the old mapping first.
    fn reset_clock(&mut self) {
        self.stats.clock_resets += 1;
        for h in std::mem::take(&mut self.held) {
            let timed = self.timed(h.t_source_ns, h.frame);
            self.ready.push_back(timed);
        }
        self.envelope.clear();
        self.last = None;
        self.recent.clear();
        self.newest_source_ns = None;
        self.stride = None;
    }

    fn classify(&self, frame: &MocapFrame, s: u64) -> Kind {
        let n = frame.frame_number;
        if let Some(i) = self.held.iter().rposition(|h| h.frame.frame_number == n || h.t_source_ns == s) {
            let same = |h: &Held| h.frame.frame_number == n && h.t_source_ns == s;
            let parts = self.held.iter().filter(|h| same(h)).flat_map(|h| h.frame.bodies.iter().map(|b| &b.name));
            let part = same(&self.held[i]) && !shares_body(frame, parts);
            return if part { Kind::PartOfHeld(i) } else { Kind::Duplicate };
        }
        if let Some(last) = &self.last
            && last.frame_number == n
            && last.t_source_ns == s
        {
            return if shares_body(frame, last.names.iter()) { Kind::Duplicate } else { Kind::PartOfLast };
        }
        if self.recent.iter().any(|&(rn, rs)| rn == n || rs == s) {
            return Kind::Duplicate;
        }
        match &self.last {
            Some(last) if s <= last.t_source_ns => Kind::Late,
            _ => Kind::Fresh,
        }
    }

    fn insert(&mut self, s: u64, bound: i128, frame: MocapFrame) {
        self.envelope.add(s, bound);
        if self.newest_source_ns.is_some_and(|newest| s < newest) {
            self.stats.reordered += 1;
        }
        self.newest_source_ns = Some(self.newest_source_ns.map_or(s, |newest| newest.max(s)));
        let at = self.held.partition_point(|h| h.t_source_ns <= s);
        self.held.insert(at, Held { t_source_ns: s, frame });
        if self.held.len() > MAX_HELD {
            let h = self.held.remove(0);
            let timed = self.release_held(h);
            self.ready.push_back(timed);
        }
    }

    /// Whether frame number `n` follows a gap after the last released frame.
    fn follows_gap(&self, n: u64) -> bool {
        let Some(last) = &self.last else { return false };
        let step = n.wrapping_sub(last.frame_number);
        let stride = self.stride.unwrap_or(1);
        step > stride && step <= stride.saturating_mul(MAX_GAP_STRIDES)
    }

    /// A held frame leaves: learn the stride, remember it, map it.
    fn release_held(&mut self, h: Held) -> TimedFrame {
        let n = h.frame.frame_number;
        let names = h.frame.bodies.iter().map(|b| b.name.clone()).collect();
        if let Some(last) = &self.last {
            let step = n.wrapping_sub(last.frame_number);
            if (1..=MAX_STRIDE).contains(&step) {
                self.stride = Some(self.stride.map_or(step, |s| s.min(step)));
            }
        }
        match self.last.as_mut() {
            Some(last) if last.frame_number == n && last.t_source_ns == h.t_source_ns => last.names.extend(names),
            _ => {
                remember(&mut self.recent, (n, h.t_source_ns));
                self.last = Some(Last { frame_number: n, t_source_ns: h.t_source_ns, names });
            }
        }
        self.timed(h.t_source_ns, h.frame)
    }

    /// The frame with its capture time mapped by the current estimate.
    fn timed(&self, s: u64, frame: MocapFrame) -> TimedFrame {
        let latest = frame.t_ns.saturating_sub(frame.latency_ns.unwrap_or(0));
        let mapped = self.envelope.estimate(s).map_or(latest, |c| clamp_u64(i128::from(s).saturating_add(c)));
        TimedFrame { t_capture_ns: mapped.min(latest), t_arrival_ns: frame.t_ns, frame }
    }

    fn emit(&mut self, now_ns: u64, timed: TimedFrame, out: &mut Vec<TimedFrame>) {
        self.stats.released += 1;
        self.stats.max_hold_ns = self.stats.max_hold_ns.max(now_ns.saturating_sub(timed.t_arrival_ns));
        out.push(timed);
    }
}

/// The offset bound a frame gives: arrival minus (source time plus reported latency).
fn bound_ns(frame: &MocapFrame, s: u64) -> i128 {
    i128::from(frame.t_ns) - i128::from(s) - i128::from(frame.latency_ns.unwrap_or(0))
}

/// Whether `frame` has a body named in `names`.
fn shares_body<'a>(frame: &MocapFrame, names: impl Iterator<Item = &'a Arc<str>>) -> bool {
    let names: Vec<_> = names.collect();
    frame.bodies.iter().any(|b| names.contains(&&b.name))
}

fn remember<T>(ring: &mut VecDeque<T>, item: T) {
    if ring.len() == RECENT {
        ring.pop_front();
    }
    ring.push_back(item);
}

fn clamp_u64(v: i128) -> u64 {
    u64::try_from(v.max(0)).unwrap_or(u64::MAX)
}

fn clamp_i64(v: i128) -> i64 {
    i64::try_from(v.clamp(i128::from(i64::MIN), i128::from(i64::MAX))).unwrap_or_default()
}

#[cfg(test)]
mod tests;
