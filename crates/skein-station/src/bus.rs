//! The in-process prediction bus: how drone tasks share plans, with delay and loss.
//!
//! Channel model of the report (eq. 4.6): a message sent in round k arrives in round
//! `k + 1 + d` (the synchronous algorithm's own one-round lag plus a delay `d`) or is lost
//! with probability `drop_prob`, independently per message (sender, receiver, round). The
//! delay is `delay_rounds`, plus Gaussian jitter of `delay_std_rounds` (rounded, never
//! negative), so messages can overtake each other. Loss and jitter draws come from a hash of
//! `(seed, round, sender, receiver)`, so the outcome does not depend on the order tasks
//! finish in. Each receiver keeps the most recently *sent* message from each sender.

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

/// What went over a networked bus (agents over Zenoh), from the station's side.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WireStats {
    /// Round requests sent to agents.
    pub rounds: u64,
    /// Of those, rounds an agent did not answer in time.
    pub missed: u64,
    /// Request-to-plan round trips (us), one per answered round.
    pub round_trip_us: Vec<f64>,
    /// Messages and payload bytes the station published (inputs, obstacles).
    pub sent: (u64, u64),
    /// Messages and payload bytes of the agents' plans to their neighbours (each reaches every
    /// other agent).
    pub plans: (u64, u64),
    /// Messages and payload bytes of the agents' plans with their steps, to the station.
    pub steps: (u64, u64),
    /// Messages that did not decode.
    pub bad: u64,
}

/// A queued message: due round, its [`Stamp`], sender, receiver ([`EVERYONE`] on a
/// broadcast bus), payload.
type Queued<M> = (u64, Stamp, usize, usize, Arc<M>);

/// The receiver of a message that every other drone receives alike.
const EVERYONE: usize = usize::MAX;

/// When a message was sent: `(round, sequence number)`; the larger is the newer.
type Stamp = (u64, u64);

/// What a receiver holds from one sender.
type Held<M> = Option<(Stamp, Arc<M>)>;

/// Delayed, lossy, deterministic all-to-all bus carrying `M` (plans; assignment claims).
///
/// Without loss and jitter every receiver gets a sender's message in the same round, so
/// then the bus keeps one slot per sender instead of one per pair: N messages a round
/// instead of N^2, for the same deliveries.
#[derive(Debug)]
pub struct Bus<M = Plan> {
    cfg: BusConfig,
    seed: u64,
    seq: u64,
    n: usize,
    pending: VecDeque<Queued<M>>,
    /// Per receiver, per sender (lossy or jittered bus).
    latest: Vec<Vec<Held<M>>>,
    /// Per sender, what every other drone holds (broadcast bus).
    shared: Vec<Held<M>>,
    stats: BusStats,
}

impl<M> Bus<M> {
    /// Bus for `n` drones.
    pub fn new(n: usize, cfg: BusConfig, seed: u64) -> Self {
        let broadcast = cfg.drop_prob <= 0.0 && cfg.delay_std_rounds <= 0.0;
        let held = |k: usize| (0..k).map(|_| None).collect::<Vec<_>>();
        let (latest, shared) =
            if broadcast { (Vec::new(), held(n)) } else { ((0..n).map(|_| held(n)).collect(), Vec::new()) };
        Self { cfg, seed, seq: 0, n, pending: VecDeque::new(), latest, shared, stats: BusStats::default() }
    }

    fn broadcast(&self) -> bool {
        self.latest.is_empty()
    }

    /// What `to` holds from `from`.
    fn held(&self, to: usize, from: usize) -> Option<&(Stamp, Arc<M>)> {
        if to == from || to >= self.n {
            return None;
        }
        let slot = if self.broadcast() { self.shared.get(from) } else { self.latest[to].get(from) };
        slot.and_then(|m| m.as_ref())
    }

    /// Queue a message, in order of due rounds.
    fn queue(&mut self, m: Queued<M>) {
        let at = self.pending.partition_point(|q| q.0 <= m.0);
        self.pending.insert(at, m);
    }

    /// Send `from`'s message of round `round` to every other drone.
    pub fn publish(&mut self, round: u64, from: usize, plan: Arc<M>) {
        self.seq += 1;
        let stamp = (round, self.seq);
        if self.broadcast() {
            self.stats.sent += self.n.saturating_sub(1) as u64;
            let due = due_round(&self.cfg, self.seed, round, from, EVERYONE);
            self.queue((due, stamp, from, EVERYONE, plan));
            return;
        }
        for to in 0..self.n {
            if to == from {
                continue;
            }
            self.stats.sent += 1;
            if lost(&self.cfg, self.seed, round, from, to) {
                self.stats.dropped += 1;
                continue;
            }
            let due = due_round(&self.cfg, self.seed, round, from, to);
            self.queue((due, stamp, from, to, plan.clone()));
        }
    }

    /// Put `from`'s message in every other inbox now, bypassing delay and loss (initial state).
    pub fn seed(&mut self, from: usize, plan: Arc<M>) {
        self.seq += 1;
        let held = Some(((0, self.seq), plan));
        if self.broadcast() {
            if let Some(slot) = self.shared.get_mut(from) {
                *slot = held;
            }
            return;
        }
        for (to, inbox) in self.latest.iter_mut().enumerate() {
            if to != from {
                inbox[from] = held.clone();
            }
        }
    }

    /// Deliver every message due by `round`; a message sent before the one a receiver
    /// already holds (it was overtaken) is delivered but not kept.
    pub fn advance(&mut self, round: u64) {
        while self.pending.front().is_some_and(|m| m.0 <= round) {
            if let Some((_, stamp, from, to, plan)) = self.pending.pop_front() {
                let (slot, count) = match to {
                    EVERYONE => (&mut self.shared[from], self.n.saturating_sub(1) as u64),
                    _ => (&mut self.latest[to][from], 1),
                };
                if slot.as_ref().is_none_or(|(held, _)| *held <= stamp) {
                    *slot = Some((stamp, plan));
                }
                self.stats.delivered += count;
            }
        }
    }

    /// The latest message received by `to` from each other drone.
    pub fn inbox(&self, to: usize) -> Vec<(DroneId, Arc<M>)> {
        (0..self.n).filter_map(|j| self.held(to, j).map(|(_, m)| (DroneId(j as u32), m.clone()))).collect()
    }

    /// The latest message received by `to` from each of `from` (ascending sender indices).
    pub fn inbox_from(&self, to: usize, from: &[usize]) -> Vec<(DroneId, Arc<M>)> {
        from.iter().filter_map(|&j| self.held(to, j).map(|(_, m)| (DroneId(j as u32), m.clone()))).collect()
    }

    /// What every other drone holds from `from`, when the bus neither delays nor loses
    /// messages (then they all hold the same): the message its next drone holds.
    pub fn held_from(&self, from: usize) -> Option<&M> {
        let to = (from + 1) % self.n.max(1);
        self.held(to, from).map(|(_, m)| m.as_ref())
    }

    /// Counters so far.
    pub fn stats(&self) -> BusStats {
        self.stats
    }

    /// The latest message received by `to` from each other drone, by sender index.
    pub fn latest(&self, to: usize) -> impl Iterator<Item = (usize, &M)> {
        (0..self.n).filter_map(move |from| self.held(to, from).map(|(_, m)| (from, m.as_ref())))
    }
}

/// Whether the message of `round` from `from` to `to` is lost.
pub(crate) fn lost(cfg: &BusConfig, seed: u64, round: u64, from: usize, to: usize) -> bool {
    cfg.drop_prob > 0.0 && unit_hash(seed, round, from, to) < cfg.drop_prob
}

/// The round the message of `round` from `from` to `to` arrives in (eq. 4.6).
pub(crate) fn due_round(cfg: &BusConfig, seed: u64, round: u64, from: usize, to: usize) -> u64 {
    let mut delay = f64::from(cfg.delay_rounds);
    if cfg.delay_std_rounds > 0.0 {
        // Box-Muller from two more draws on the same message.
        let u1 = unit_hash(seed ^ 0xD1B5_4A32_D192_ED03, round, from, to).max(1e-300);
        let u2 = unit_hash(seed ^ 0x8CB9_2BA7_2F3D_8DD7, round, from, to);
        let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        delay = (delay + cfg.delay_std_rounds * z).round().max(0.0);
    }
    round + 1 + delay as u64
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
        let jitter = (4.0 * self.cfg.delay_std_rounds).ceil() as u64;
        let keep = u64::from(self.cfg.delay_rounds) + jitter + 1 + LAZY_HISTORY;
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

    /// What `to` holds from `from` now: the most recently sent message that has arrived
    /// and was not lost on its way to `to` (the [`Bus`] would have kept exactly this one).
    pub fn latest(&self, to: usize, from: usize) -> Option<&M> {
        let (cfg, seed, now) = (&self.cfg, self.seed, self.round);
        self.sent[from]
            .iter()
            .rev()
            .filter(|(r, _)| due_round(cfg, seed, *r, from, to) <= now)
            .find(|(r, _)| !lost(cfg, seed, *r, from, to))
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
        let mut bus: Bus = Bus::new(3, BusConfig { delay_rounds: 2, drop_prob: 0.0, ..BusConfig::default() }, 7);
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
        let cfg = BusConfig { delay_rounds: 0, drop_prob: 0.05, ..BusConfig::default() };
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
        // Lossy (a slot per pair), and lossless (one broadcast slot per sender).
        for drop_prob in [0.4, 0.0] {
            lazy_matches(BusConfig { delay_rounds: 2, drop_prob, ..BusConfig::default() });
        }
    }

    fn lazy_matches(cfg: BusConfig) {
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
        bus.advance(1000);
        assert_eq!(bus.stats().delivered + bus.stats().dropped, bus.stats().sent, "every message arrives or is lost");
    }

    #[test]
    fn jittered_delays_follow_the_gaussian_and_the_newest_message_is_kept() {
        let cfg = BusConfig { delay_rounds: 2, delay_std_rounds: 1.0, drop_prob: 0.0, ..BusConfig::default() };
        let delays: Vec<f64> = (0..4000).map(|r| (due_round(&cfg, 5, r, 0, 1) - r - 1) as f64).collect();
        let mean = delays.iter().sum::<f64>() / delays.len() as f64;
        let var = delays.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / delays.len() as f64;
        // N(2, 1) rounded and clamped at 0: mean about 2.01, variance about 1.04.
        assert!((mean - 2.0).abs() < 0.08 && (var - 1.08).abs() < 0.15, "mean {mean}, variance {var}");
        assert!(delays.windows(2).any(|w| w[1] + 1.0 < w[0]), "some messages overtake others");
        let mut bus: Bus<u64> = Bus::new(2, cfg, 5);
        let mut lazy: LazyBus<u64> = LazyBus::new(2, cfg, 5);
        for round in 0..300 {
            bus.advance(round);
            lazy.advance(round);
            let held = bus.latest(1).next().map(|(_, m)| *m);
            assert_eq!(held, lazy.latest(1, 0).copied(), "round {round}");
            if let Some(m) = held {
                assert!(m < round, "round {round} holds {m}");
            }
            bus.publish(round, 0, Arc::new(round));
            lazy.publish(round, 0, round);
        }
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
