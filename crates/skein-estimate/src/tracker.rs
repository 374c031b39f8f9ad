//! The mocap tracker: from raw rigid-body poses to trusted per-drone estimates.
//!
//! Each body gets an [`AlphaBeta`] filter behind gates, checked in this order for every frame:
//! 1. not tracked or missing: counted as a dropout, the estimate is held (predicted);
//! 2. a measurement far from its own prediction but on a neighbour's, while the neighbour's
//!    measurement sits on this one's prediction: the two identities are **swapped** — both are
//!    re-assigned to the tracks they match, and the swap is reported;
//! 3. a measurement on a neighbour's prediction while that neighbour is measured where it should
//!    be: a **merged** identity (the mocap system put this body onto its neighbour) — rejected;
//! 4. further from the prediction than the gate, or implying more than `max_speed_mps`, or an
//!    attitude jump: rejected as a **jump**, unless `reacquire_frames` rejected measurements in a
//!    row agree with each other, in which case the body really is there: the track restarts.
//!
//! The gate grows with the time since the last accepted measurement (`gate_m + a t^2 / 2`), as
//! does the reported position uncertainty, so a body seen again after a dropout is re-acquired
//! where it could have flown. A body unseen for `stale_s` is reported stale, and fresh again
//! when a measurement is accepted; that measurement restarts its filter (after a long gap one
//! alpha-beta step would leave the estimate far from it). An unseen body's estimate follows its
//! last velocity for at most `predict_max_s`, then holds: a drone without mocap is commanded
//! to stop, not to fly on.

use skein_types::{State, UnitQuaternion, Vec3};

use crate::AlphaBeta;

/// Tracker settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Mocap frame rate (Hz), for the filter gains.
    pub rate_hz: f64,
    /// Measurement noise, standard deviation (m).
    pub noise_m: f64,
    /// Innovation gate right after an accepted measurement (m).
    pub gate_m: f64,
    /// Largest acceleration a drone can do (m/s^2): growth of gate and uncertainty when unseen.
    pub accel_max_mps2: f64,
    /// Largest plausible speed (m/s).
    pub max_speed_mps: f64,
    /// Largest plausible attitude change per frame plus per second (rad, rad/s): `a + b dt`.
    pub max_turn_rad: f64,
    /// Largest plausible angular rate (rad/s).
    pub max_rate_rps: f64,
    /// Unseen for this long: stale (s).
    pub stale_s: f64,
    /// Rejected measurements in a row that agree with each other, after which the track restarts.
    pub reacquire_frames: u32,
    /// An unseen body's estimate follows its last velocity this long, then holds (s).
    pub predict_max_s: f64,
}

impl TrackerConfig {
    /// Settings for a system at `rate_hz` with noise `noise_m`.
    pub fn for_rate(rate_hz: f64, noise_m: f64) -> Self {
        Self {
            rate_hz,
            noise_m,
            gate_m: 0.1,
            accel_max_mps2: 5.0,
            max_speed_mps: 5.0,
            max_turn_rad: 0.5,
            max_rate_rps: 20.0,
            stale_s: (5.0 / rate_hz).max(0.1),
            reacquire_frames: 10,
            predict_max_s: 0.2,
        }
    }
}

/// Something the tracker noticed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrackEvent {
    /// A measurement was rejected: `dist_m` from the prediction.
    Jump {
        /// Body index.
        body: usize,
        /// Distance from the prediction (m).
        dist_m: f64,
    },
    /// A measurement's attitude turned faster than plausible (rad).
    AttitudeJump {
        /// Body index.
        body: usize,
        /// Angle from the last attitude (rad).
        angle_rad: f64,
    },
    /// Bodies `a` and `b` came in with each other's identity; re-assigned.
    Swapped {
        /// One body.
        a: usize,
        /// The other.
        b: usize,
    },
    /// `body` was measured on top of `onto`, which is where it should be: rejected.
    Merged {
        /// The body with the wrong measurement.
        body: usize,
        /// The neighbour it landed on.
        onto: usize,
    },
    /// The track restarted at a measurement the gate had rejected `frames` times in a row.
    Reacquired {
        /// Body index.
        body: usize,
        /// Frames rejected before.
        frames: u32,
    },
    /// Unseen for `stale_s`.
    Stale {
        /// Body index.
        body: usize,
    },
    /// Seen again after being stale.
    Fresh {
        /// Body index.
        body: usize,
    },
}

/// Per-body counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BodyCounters {
    /// Measurements accepted.
    pub accepted: u64,
    /// Measurements rejected (jumps, merges, attitude).
    pub rejected: u64,
    /// Frames in which the body was missing or untracked.
    pub dropouts: u64,
    /// Swaps it took part in.
    pub swaps: u64,
    /// Measurements older than one already used (a timing artefact, not a disagreement: not
    /// counted as rejected).
    pub late: u64,
}

/// A body's estimate at some instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Position and velocity, predicted to the instant asked for.
    pub state: State,
    /// Last accepted attitude.
    pub quat_world_body: UnitQuaternion<f64>,
    /// Position uncertainty, one standard deviation (m); grows while unseen.
    pub sigma_m: f64,
    /// Time since the last accepted measurement (s).
    pub age_s: f64,
    /// True once unseen for `stale_s`.
    pub stale: bool,
    /// Measurements rejected in a row since the last accepted one (jumps, merges, attitude):
    /// a run means the estimate and the measurements disagree.
    pub rejected_in_row: u32,
}

#[derive(Debug, Clone)]
struct Track {
    filter: AlphaBeta,
    quat: UnitQuaternion<f64>,
    stale: bool,
    candidate: Option<(Vec3, u64, u32)>,
    counters: BodyCounters,
    rejected_in_row: u32,
}

/// The tracker of every body of a swarm.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    tracks: Vec<Track>,
    /// The latest time staleness was judged at: frames (capture times) and ticks (now) come
    /// from two clocks of different lag, and staleness must not flicker between them.
    judged_ns: u64,
}

/// One body's pose in a frame, by body index (`None`: missing or untracked).
pub type Measurement = Option<(Vec3, UnitQuaternion<f64>)>;

impl Tracker {
    /// A tracker for `bodies` bodies.
    pub fn new(cfg: TrackerConfig, bodies: usize) -> Self {
        let track = Track {
            // The filter's own gate is off: the tracker gates with its growing gate.
            filter: AlphaBeta::for_tracking(cfg.rate_hz, cfg.noise_m, 2.0, f64::INFINITY),
            quat: UnitQuaternion::identity(),
            stale: false,
            candidate: None,
            counters: BodyCounters::default(),
            rejected_in_row: 0,
        };
        Self { cfg, tracks: vec![track; bodies], judged_ns: 0 }
    }

    /// The settings.
    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// Counters of body `i`.
    pub fn counters(&self, i: usize) -> Option<BodyCounters> {
        self.tracks.get(i).map(|t| t.counters)
    }

    /// Body `i`'s filter predicted to `t_ns`, following its velocity for at most `predict_max_s`.
    fn predict(&self, i: usize, t_ns: u64) -> Option<State> {
        let f = &self.tracks.get(i)?.filter;
        let last = f.last_t_ns()?;
        let cap_ns = (self.cfg.predict_max_s.max(0.0) * 1e9) as u64;
        if t_ns.saturating_sub(last) <= cap_ns {
            return f.predict(t_ns);
        }
        f.predict(last.saturating_add(cap_ns)).map(|s| State::at_rest(s.pos_world))
    }

    /// Body `i`'s estimate predicted to `t_ns` (`None` until first seen).
    pub fn estimate(&self, i: usize, t_ns: u64) -> Option<Estimate> {
        let tr = self.tracks.get(i)?;
        let state = self.predict(i, t_ns)?;
        let age_s = tr.filter.last_t_ns().map_or(0.0, |t| t_ns.saturating_sub(t) as f64 * 1e-9);
        let sigma_m = self.cfg.noise_m + 0.5 * self.cfg.accel_max_mps2 * age_s * age_s;
        Some(Estimate {
            state,
            quat_world_body: tr.quat,
            sigma_m,
            age_s,
            stale: tr.stale,
            rejected_in_row: tr.rejected_in_row,
        })
    }

    /// The gate of body `i` at `t_ns` (m).
    fn gate(&self, i: usize, t_ns: u64) -> f64 {
        let age = self.tracks[i].filter.last_t_ns().map_or(0.0, |t| t_ns.saturating_sub(t) as f64 * 1e-9);
        self.cfg.gate_m + 0.5 * self.cfg.accel_max_mps2 * age * age
    }

    /// Distance of `m` from body `i`'s prediction at `t_ns` (infinite if never seen).
    fn miss(&self, i: usize, t_ns: u64, m: &Vec3) -> f64 {
        self.predict(i, t_ns).map_or(f64::INFINITY, |s| (s.pos_world - m).norm())
    }

    fn fits(&self, i: usize, t_ns: u64, m: &Vec3) -> bool {
        self.miss(i, t_ns, m) <= self.gate(i, t_ns)
    }

    /// Fuse one frame at `t_ns`: `measured[i]` is body `i`'s pose. Returns what was noticed.
    pub fn update(&mut self, t_ns: u64, measured: &[Measurement]) -> Vec<TrackEvent> {
        let mut events = Vec::new();
        let n = self.tracks.len();
        let mut assigned: Vec<Measurement> = measured.iter().copied().chain(std::iter::repeat(None)).take(n).collect();
        self.resolve_identities(t_ns, &mut assigned, &mut events);
        for (i, m) in assigned.iter().enumerate() {
            match m {
                Some((p, q)) if p.iter().all(|v| v.is_finite()) => self.fuse(i, t_ns, *p, *q, &mut events),
                Some(_) => {
                    // Not a number: a broken frame, treated as the body missing from it.
                    self.tracks[i].counters.rejected += 1;
                    self.tracks[i].counters.dropouts += 1;
                }
                None => self.tracks[i].counters.dropouts += 1,
            }
        }
        self.check_stale(t_ns, &mut events);
        events
    }

    /// Swaps are re-assigned, merges dropped (step 2 and 3 of the module doc).
    fn resolve_identities(&mut self, t_ns: u64, m: &mut [Measurement], events: &mut Vec<TrackEvent>) {
        let n = m.len();
        for i in 0..n {
            let Some((pi, _)) = m[i].filter(|(p, _)| p.iter().all(|v| v.is_finite())) else { continue };
            if self.tracks[i].filter.predict(t_ns).is_none() || self.fits(i, t_ns, &pi) {
                continue;
            }
            // A neighbour claims this measurement only if it is where that neighbour was just seen
            // (its base gate, not one grown by a dropout).
            let near = |j: usize| self.miss(j, t_ns, &pi) <= self.cfg.gate_m;
            let Some(j) = (0..n).find(|&j| j != i && near(j)) else { continue };
            match m[j] {
                Some((pj, _)) if self.fits(i, t_ns, &pj) && !self.fits(j, t_ns, &pj) => {
                    m.swap(i, j);
                    self.tracks[i].counters.swaps += 1;
                    self.tracks[j].counters.swaps += 1;
                    events.push(TrackEvent::Swapped { a: i.min(j), b: i.max(j) });
                }
                Some((pj, _)) if self.fits(j, t_ns, &pj) => {
                    m[i] = None;
                    self.tracks[i].counters.rejected += 1;
                    self.tracks[i].rejected_in_row += 1;
                    events.push(TrackEvent::Merged { body: i, onto: j });
                }
                // The neighbour is unseen or elsewhere: an ordinary jump, gated below.
                _ => {}
            }
        }
    }

    fn fuse(&mut self, i: usize, t_ns: u64, p: Vec3, q: UnitQuaternion<f64>, events: &mut Vec<TrackEvent>) {
        let cfg = self.cfg;
        let gate = self.gate(i, t_ns);
        let predicted = self.predict(i, t_ns);
        let tr = &mut self.tracks[i];
        if tr.filter.last_t_ns().is_some_and(|last| t_ns <= last) {
            tr.counters.late += 1;
            return;
        }
        let Some(pred) = predicted else {
            if tr.filter.update(t_ns, p).is_ok() {
                tr.quat = q;
                tr.counters.accepted += 1;
                tr.rejected_in_row = 0;
            }
            return;
        };
        let dt = tr.filter.last_t_ns().map_or(0.0, |t| t_ns.saturating_sub(t) as f64 * 1e-9).max(1e-6);
        let dist = (p - pred.pos_world).norm();
        let turn = tr.quat.angle_to(&q);
        let spun = turn > cfg.max_turn_rad + cfg.max_rate_rps * dt;
        if dist <= gate && !spun {
            if tr.stale {
                // Seen again after a long gap: start afresh where it is.
                tr.filter = AlphaBeta::for_tracking(cfg.rate_hz, cfg.noise_m, 2.0, f64::INFINITY);
            }
            if tr.filter.update(t_ns, p).is_ok() {
                tr.quat = q;
                tr.candidate = None;
                tr.counters.accepted += 1;
                tr.rejected_in_row = 0;
            }
            return;
        }
        tr.counters.rejected += 1;
        tr.rejected_in_row += 1;
        events.push(if spun {
            TrackEvent::AttitudeJump { body: i, angle_rad: turn }
        } else {
            TrackEvent::Jump { body: i, dist_m: dist }
        });
        // Consistent rejections: the body is really there (e.g. carried by hand): restart.
        let (start, t0, k) = tr.candidate.unwrap_or((p, t_ns, 0));
        let span_s = t_ns.saturating_sub(t0) as f64 * 1e-9;
        let agrees = (p - start).norm() <= cfg.gate_m + cfg.max_speed_mps * span_s;
        tr.candidate = Some(if agrees { (start, t0, k + 1) } else { (p, t_ns, 1) });
        if agrees && k + 1 >= cfg.reacquire_frames {
            let mut filter = AlphaBeta::for_tracking(cfg.rate_hz, cfg.noise_m, 2.0, f64::INFINITY);
            if filter.update(t_ns, p).is_ok() {
                tr.filter = filter;
                tr.quat = q;
                tr.candidate = None;
                tr.rejected_in_row = 0;
                events.push(TrackEvent::Reacquired { body: i, frames: k + 1 });
            }
        }
    }

    fn check_stale(&mut self, t_ns: u64, events: &mut Vec<TrackEvent>) {
        self.judged_ns = self.judged_ns.max(t_ns);
        let t_ns = self.judged_ns;
        for (i, tr) in self.tracks.iter_mut().enumerate() {
            let Some(last) = tr.filter.last_t_ns() else { continue };
            let stale = t_ns.saturating_sub(last) as f64 * 1e-9 > self.cfg.stale_s;
            if stale != tr.stale {
                tr.stale = stale;
                events.push(if stale { TrackEvent::Stale { body: i } } else { TrackEvent::Fresh { body: i } });
            }
        }
    }

    /// Report staleness at `t_ns` without a frame (mocap silent altogether).
    pub fn tick(&mut self, t_ns: u64) -> Vec<TrackEvent> {
        let mut events = Vec::new();
        self.check_stale(t_ns, &mut events);
        events
    }
}
