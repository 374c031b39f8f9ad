//! The lower envelope of clock-offset samples (see the module docs of `timeline`).
//!
//! A sample `(s_i, d_i)` is a source time and `d_i = arrival - (s_i + latency)`, an upper bound
//! on the offset `station - source` at `s_i`. The estimate at source time `s` is
//!
//! ```text
//! est(s) = min_i ( d_i + rho * max(0, s - s_i - W) )
//! ```
//!
//! with `W` the window (a bound holds unchanged this long) and `rho` the drift allowance. Samples
//! younger than the window are kept in a staircase (source time and offset both increasing:
//! a sample that is older and higher than another can never be the minimum again); the best of
//! the expired ones is kept alone, since they all creep at the same rate.

use std::collections::VecDeque;

/// One offset sample: source time (ns) and `arrival - source - latency` (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Sample {
    t_source_ns: u64,
    offset_ns: i128,
}

/// The online lower envelope of offset samples.
#[derive(Debug, Clone)]
pub(crate) struct Envelope {
    window_ns: u64,
    drift_ppm: f64,
    /// Samples younger than the window, not dominated: source time and offset increasing.
    young: VecDeque<Sample>,
    /// The best expired sample (lowest once both have started to creep).
    old: Option<Sample>,
    /// Largest source time added.
    newest_ns: u64,
}

impl Envelope {
    /// An empty envelope; `drift_ppm` below zero or not finite counts as zero.
    pub(crate) fn new(window_ns: u64, drift_ppm: f64) -> Self {
        let ppm = if drift_ppm.is_finite() { drift_ppm.max(0.0) } else { 0.0 };
        Self { window_ns, drift_ppm: ppm, young: VecDeque::new(), old: None, newest_ns: 0 }
    }

    /// Forget every sample (the source clock was reset).
    pub(crate) fn clear(&mut self) {
        self.young.clear();
        self.old = None;
        self.newest_ns = 0;
    }

    /// Add the sample `offset_ns` taken at source time `t_source_ns`.
    pub(crate) fn add(&mut self, t_source_ns: u64, offset_ns: i128) {
        let sample = Sample { t_source_ns, offset_ns };
        self.newest_ns = self.newest_ns.max(t_source_ns);
        self.expire();
        if self.expired(t_source_ns) {
            self.fold_old(sample);
            return;
        }
        // First entry at or after this source time: if it is no higher, the sample is dominated.
        let at = self.young.partition_point(|y| y.t_source_ns < t_source_ns);
        if self.young.range(at..).any(|y| y.offset_ns <= offset_ns) {
            return;
        }
        // Older entries that are no lower are dominated by the sample.
        let mut start = at;
        while start > 0 && self.young[start - 1].offset_ns >= offset_ns {
            start -= 1;
        }
        self.young.drain(start..at);
        // Later entries are all higher (checked above); an equal source time is replaced.
        if self.young.get(start).is_some_and(|y| y.t_source_ns == t_source_ns) {
            self.young[start] = sample;
        } else {
            self.young.insert(start, sample);
        }
    }

    /// The offset estimate at source time `t_source_ns` (ns); `None` before any sample.
    pub(crate) fn estimate(&self, t_source_ns: u64) -> Option<i128> {
        let young = self.young.front().map(|y| y.offset_ns);
        let old = self.old.map(|o| self.value_at(o, t_source_ns));
        match (young, old) {
            (Some(y), Some(o)) => Some(y.min(o)),
            (y, o) => y.or(o),
        }
    }

    fn expired(&self, t_source_ns: u64) -> bool {
        t_source_ns.saturating_add(self.window_ns) < self.newest_ns
    }

    fn expire(&mut self) {
        while let Some(front) = self.young.front().copied() {
            if !self.expired(front.t_source_ns) {
                break;
            }
            self.young.pop_front();
            self.fold_old(front);
        }
    }

    fn fold_old(&mut self, sample: Sample) {
        self.old = Some(match self.old {
            None => sample,
            Some(o) => {
                // Compare where both creep: the order is the same at every later time.
                let t = o.t_source_ns.max(sample.t_source_ns).saturating_add(self.window_ns);
                if self.value_at(sample, t) <= self.value_at(o, t) { sample } else { o }
            }
        });
    }

    /// The bound a sample puts on the offset at `t_ns`: flat for the window, then creeping.
    fn value_at(&self, s: Sample, t_ns: u64) -> i128 {
        let creeping_ns = t_ns.saturating_sub(s.t_source_ns.saturating_add(self.window_ns));
        // Saturating float-to-integer conversion, rounded down; exact below 2^53 ns (104 days).
        let creep = (creeping_ns as f64 * self.drift_ppm / 1e6) as i128;
        s.offset_ns.saturating_add(creep)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_minimum_of_the_window_is_the_estimate() {
        let mut e = Envelope::new(1000 * MS, 200.0);
        assert_eq!(e.estimate(0), None);
        for (t, d) in [(0, 50), (10, 30), (20, 40), (30, 35)] {
            e.add(t * MS, d);
        }
        assert_eq!(e.estimate(30 * MS), Some(30));
        assert_eq!(e.young.iter().map(|y| y.offset_ns).collect::<Vec<_>>(), [30, 35]);
        e.add(25 * MS, 10); // out of order, lower: dominates everything older
        assert_eq!(e.estimate(30 * MS), Some(10));
        assert_eq!(e.young.iter().map(|y| y.offset_ns).collect::<Vec<_>>(), [10, 35], "35 outlives 10");
    }

    #[test]
    fn an_expired_bound_creeps_at_the_drift_allowance() {
        let mut e = Envelope::new(100 * MS, 200.0);
        e.add(0, 1_000);
        e.add(1000 * MS, 500_000); // much higher, 1 s later: the first bound has crept by 180 us
        assert_eq!(e.estimate(1000 * MS), Some(1_000 + 180_000));
        e.add(1500 * MS, 100);
        assert_eq!(e.estimate(1500 * MS), Some(100));
    }

    #[test]
    fn extremes_saturate() {
        let mut e = Envelope::new(u64::MAX, f64::NAN);
        e.add(u64::MAX, i128::from(u64::MAX));
        e.add(0, -i128::from(u64::MAX));
        assert_eq!(e.estimate(u64::MAX), Some(-i128::from(u64::MAX)));
        let mut e = Envelope::new(0, f64::INFINITY);
        e.add(0, 0);
        e.add(u64::MAX, 0);
        assert_eq!(e.estimate(u64::MAX), Some(0));
        e.clear();
        assert_eq!(e.estimate(0), None);
    }
}
