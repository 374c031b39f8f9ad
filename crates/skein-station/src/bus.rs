//! The in-process prediction bus: how drone tasks share plans, with delay and loss.
//!
//! Channel model of the report (eq. 4.6): a message sent in round k arrives in round
//! `k + 1 + delay` (the synchronous algorithm's own one-round lag plus `delay` rounds) or is
//! lost with probability `drop_prob`, independently per message (sender, receiver, round).
//! Loss draws come from a hash of `(seed, round, sender, receiver)`, so the outcome does not
//! depend on the order tasks finish in. Each receiver keeps the latest plan from each sender.

use std::{collections::VecDeque, sync::Arc};

use skein_mpc::Plan;
use skein_types::DroneId;

use crate::config::BusConfig;

/// Message counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BusStats {
    /// Messages sent (one per sender-receiver pair per round).
    pub sent: u64,
    /// Messages lost.
    pub dropped: u64,
    /// Messages delivered.
    pub delivered: u64,
}

/// Delayed, lossy, deterministic all-to-all bus carrying `M` (plans; assignment claims).
#[derive(Debug)]
pub struct Bus<M = Plan> {
    cfg: BusConfig,
    seed: u64,
    pending: VecDeque<(u64, usize, usize, Arc<M>)>,
    latest: Vec<Vec<Option<Arc<M>>>>,
    stats: BusStats,
}

impl<M> Bus<M> {
    /// Bus for `n` drones.
    pub fn new(n: usize, cfg: BusConfig, seed: u64) -> Self {
        Self { cfg, seed, pending: VecDeque::new(), latest: vec![vec![None; n]; n], stats: BusStats::default() }
    }

    /// Send `from`'s message of round `round` to every other drone.
    pub fn publish(&mut self, round: u64, from: usize, plan: Arc<M>) {
        let due = round + 1 + u64::from(self.cfg.delay_rounds);
        for to in 0..self.latest.len() {
            if to == from {
                continue;
            }
            self.stats.sent += 1;
            if self.cfg.drop_prob > 0.0 && unit_hash(self.seed, round, from, to) < self.cfg.drop_prob {
                self.stats.dropped += 1;
                continue;
            }
            self.pending.push_back((due, from, to, plan.clone()));
        }
    }

    /// Put `from`'s message in every other inbox now, bypassing delay and loss (initial state).
    pub fn seed(&mut self, from: usize, plan: Arc<M>) {
        for (to, inbox) in self.latest.iter_mut().enumerate() {
            if to != from {
                inbox[from] = Some(plan.clone());
            }
        }
    }

    /// Deliver every message due by `round`.
    pub fn advance(&mut self, round: u64) {
        while self.pending.front().is_some_and(|m| m.0 <= round) {
            if let Some((_, from, to, plan)) = self.pending.pop_front() {
                self.latest[to][from] = Some(plan);
                self.stats.delivered += 1;
            }
        }
    }

    /// The latest message received by `to` from each other drone.
    pub fn inbox(&self, to: usize) -> Vec<(DroneId, Arc<M>)> {
        self.latest[to]
            .iter()
            .enumerate()
            .filter_map(|(from, p)| p.as_ref().map(|p| (DroneId(from as u32), p.clone())))
            .collect()
    }

    /// Counters so far.
    pub fn stats(&self) -> BusStats {
        self.stats
    }

    /// The latest message received by `to` from each other drone, by sender index.
    pub fn latest(&self, to: usize) -> impl Iterator<Item = (usize, &M)> {
        self.latest[to].iter().enumerate().filter_map(|(from, m)| m.as_deref().map(|m| (from, m)))
    }
}

/// The [`Bus`]'s channel for small messages that every drone sends every round (assignment
/// claims): the same delays and the same losses, message by message, but worked out when a
/// drone reads its inbox instead of queued per receiver, so that N drones cost O(N^2) hash
/// look-ups a round rather than N^2 queued messages.
#[derive(Debug)]
pub struct LazyBus<M> {
    cfg: BusConfig,
    seed: u64,
    round: u64,
    /// Per sender, its last messages with their rounds, oldest first.
    sent: Vec<VecDeque<(u64, M)>>,
    stats: BusStats,
}

/// Rounds of a sender's messages a [`LazyBus`] keeps beyond the delay: a receiver that lost
/// all of them (probability `drop_prob^64`) keeps the older message it had.
const LAZY_HISTORY: u64 = 64;

impl<M: Copy> LazyBus<M> {
    /// For `n` drones.
    pub fn new(n: usize, cfg: BusConfig, seed: u64) -> Self {
        Self { cfg, seed, round: 0, sent: (0..n).map(|_| VecDeque::new()).collect(), stats: BusStats::default() }
    }

    /// `from` sends `m` in `round` to every other drone.
    pub fn publish(&mut self, round: u64, from: usize, m: M) {
        let keep = u64::from(self.cfg.delay_rounds) + 1 + LAZY_HISTORY;
        let q = &mut self.sent[from];
        q.push_back((round, m));
        while q.front().is_some_and(|(r, _)| r + keep < round) {
            q.pop_front();
        }
        self.stats.sent += self.sent.len().saturating_sub(1) as u64;
    }

    /// Now is `round`.
    pub fn advance(&mut self, round: u64) {
        self.round = round;
    }

    /// What `to` holds from `from` now: the latest message sent by `round - 1 - delay` that
    /// was not lost on its way to `to` (the [`Bus`] would have delivered exactly this one).
    pub fn latest(&self, to: usize, from: usize) -> Option<&M> {
        let due = self.round.checked_sub(1 + u64::from(self.cfg.delay_rounds))?;
        self.sent[from]
            .iter()
            .rev()
            .filter(|(r, _)| *r <= due)
            .find(|(r, _)| !(self.cfg.drop_prob > 0.0 && unit_hash(self.seed, *r, from, to) < self.cfg.drop_prob))
            .map(|(_, m)| m)
    }

    /// Messages sent so far (per sender-receiver pair).
    pub fn stats(&self) -> BusStats {
        self.stats
    }
}

impl skein_assign::Exchange for LazyBus<skein_assign::Claim> {
    fn publish(&mut self, round: u64, from: usize, claim: skein_assign::Claim) {
        LazyBus::publish(self, round, from, claim);
    }

    fn advance(&mut self, round: u64) {
        LazyBus::advance(self, round);
    }

    fn inbox(&self, to: usize, out: &mut Vec<(usize, skein_assign::Claim)>) {
        out.clear();
        out.extend((0..self.sent.len()).filter(|&k| k != to).filter_map(|k| self.latest(to, k).map(|c| (k, *c))));
    }

    fn messages(&self) -> u64 {
        self.stats.sent
    }
}

/// A uniform number in [0, 1) from `(seed, round, from, to)` (SplitMix64 finaliser).
fn unit_hash(seed: u64, round: u64, from: usize, to: usize) -> f64 {
    let mut z = seed
        ^ round.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (from as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (to as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_types::Vec3;

    fn plan(t: u64) -> Arc<Plan> {
        Arc::new(Plan::brake(t, Vec3::zeros(), Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)))
    }

    #[test]
    fn delivers_after_one_round_plus_the_delay() {
        let mut bus: Bus = Bus::new(3, BusConfig { delay_rounds: 2, drop_prob: 0.0 }, 7);
        bus.publish(0, 1, plan(0));
        for r in 0..3 {
            bus.advance(r);
            assert!(bus.inbox(0).is_empty(), "round {r}");
        }
        bus.advance(3);
        let inbox = bus.inbox(0);
        assert_eq!(inbox.len(), 1);
        assert_eq!(inbox[0].0, DroneId(1));
        assert!(bus.inbox(1).is_empty(), "no message to oneself");
    }

    #[test]
    fn loss_rate_matches_the_probability_and_is_reproducible() {
        let cfg = BusConfig { delay_rounds: 0, drop_prob: 0.05 };
        let run = |seed| {
            let mut bus: Bus = Bus::new(10, cfg, seed);
            for r in 0..2000 {
                for i in 0..10 {
                    bus.publish(r, i, plan(r));
                }
            }
            bus.stats()
        };
        let s = run(3);
        let rate = s.dropped as f64 / s.sent as f64;
        // 180 000 Bernoulli(0.05) draws: std of the rate is 5e-4.
        assert!((rate - 0.05).abs() < 0.003, "loss rate {rate}");
        assert_eq!(s, run(3));
        assert_ne!(s.dropped, run(4).dropped);
    }

    #[test]
    fn the_lazy_bus_delivers_what_the_bus_delivers() {
        let cfg = BusConfig { delay_rounds: 2, drop_prob: 0.4 };
        let (mut bus, mut lazy) = (Bus::<u64>::new(5, cfg, 9), LazyBus::<u64>::new(5, cfg, 9));
        for round in 0..200 {
            bus.advance(round);
            lazy.advance(round);
            for to in 0..5 {
                let expected: Vec<(usize, u64)> = bus.latest(to).map(|(k, m)| (k, *m)).collect();
                let got: Vec<(usize, u64)> =
                    (0..5).filter(|&k| k != to).filter_map(|k| lazy.latest(to, k).map(|m| (k, *m))).collect();
                assert_eq!(got, expected, "round {round}, drone {to}");
            }
            for from in 0..5 {
                bus.publish(round, from, Arc::new(round * 10 + from as u64));
                lazy.publish(round, from, round * 10 + from as u64);
            }
        }
        assert_eq!(bus.stats().sent, lazy.stats().sent);
    }

    #[test]
    fn keeps_the_latest_plan_per_sender() {
        let mut bus: Bus = Bus::new(2, BusConfig::default(), 0);
        bus.publish(0, 0, plan(0));
        bus.publish(1, 0, plan(1));
        bus.advance(2);
        assert_eq!(bus.inbox(1)[0].1.t0_ns, 1);
    }
}
