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

/// Delayed, lossy, deterministic all-to-all bus.
#[derive(Debug)]
pub struct Bus {
    cfg: BusConfig,
    seed: u64,
    pending: VecDeque<(u64, usize, usize, Arc<Plan>)>,
    latest: Vec<Vec<Option<Arc<Plan>>>>,
    stats: BusStats,
}

impl Bus {
    /// Bus for `n` drones.
    pub fn new(n: usize, cfg: BusConfig, seed: u64) -> Self {
        Self { cfg, seed, pending: VecDeque::new(), latest: vec![vec![None; n]; n], stats: BusStats::default() }
    }

    /// Send `from`'s plan of round `round` to every other drone.
    pub fn publish(&mut self, round: u64, from: usize, plan: Arc<Plan>) {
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

    /// Put `from`'s plan in every other inbox now, bypassing delay and loss (initial state).
    pub fn seed(&mut self, from: usize, plan: Arc<Plan>) {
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

    /// The latest plan received by `to` from each other drone.
    pub fn inbox(&self, to: usize) -> Vec<(DroneId, Arc<Plan>)> {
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
        let mut bus = Bus::new(3, BusConfig { delay_rounds: 2, drop_prob: 0.0 }, 7);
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
            let mut bus = Bus::new(10, cfg, seed);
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
    fn keeps_the_latest_plan_per_sender() {
        let mut bus = Bus::new(2, BusConfig::default(), 0);
        bus.publish(0, 0, plan(0));
        bus.publish(1, 0, plan(1));
        bus.advance(2);
        assert_eq!(bus.inbox(1)[0].1.t0_ns, 1);
    }
}
