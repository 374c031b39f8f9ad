//! Bertsekas' epsilon-auction, distributed: each drone is a [`Bidder`] that knows only its own
//! row of costs and the latest [`Claim`] it has received from each other drone.
//!
//! A round, at every drone: if another claim on its goal is higher (or equal, from a lower id),
//! it has been outbid; an outbid or unassigned drone takes prices as the highest claim it has
//! seen on each goal, picks the goal of best value `-(cost + price)`, and bids the price up by
//! the margin over its second best plus `epsilon`. Then every drone sends its claim to every
//! other, every round: a lost or late claim is superseded by the next one. Prices only rise, so
//! stale claims delay the auction but cannot undo it. On termination every drone holds a goal
//! within `epsilon` of its best (epsilon-complementary slackness), so the total cost is within
//! `n * epsilon` of the optimum (Bertsekas, 1988).
//!
//! More drones than goals: `drones - goals` "spare" slots, each costing every drone the same
//! (the largest real cost), are auctioned with the goals; a drone that wins one is a spare.
//! More goals than drones: prices start equal (zero) and a goal nobody bid on keeps price zero,
//! which keeps the forward auction optimal for the asymmetric problem.

use serde::{Deserialize, Serialize};

use crate::{Assignment, Costs};

/// A drone's latest bid: the slot it holds (a goal, or a spare slot from `goals` on), the
/// price it bid for it, and the epsilon-scaling phase it was made in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Claim {
    /// Slot index: goal `< goals`, spare from `goals` on.
    pub slot: u32,
    /// Price bid (m^2).
    pub price: f64,
    /// Phase of the [`Schedule`] it was bid in; a claim of an earlier phase no longer holds a
    /// slot, but its price still counts.
    pub phase: u32,
}

/// Epsilon-scaling (Bertsekas): phases of a fixed number of rounds bid with an increment that
/// shrinks by `theta` from `epsilon0` down to the final `epsilon`; the prices seen are kept
/// from phase to phase, so the last phase is an auction started from nearly right prices. A drone whose slot is still within the new
/// increment of its best keeps it (epsilon-complementary slackness holds for it), the others
/// bid again. Every drone knows the schedule and counts the same rounds, so no message is
/// needed to change phase.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    /// Final bid increment (m^2): the total is within `drones * epsilon` of the optimum.
    pub epsilon: f64,
    /// Increments of the warm-up phases: `epsilon0`, `epsilon0 / theta`, ... above `epsilon`.
    pub epsilon0: f64,
    /// Shrink factor between phases (> 1).
    pub theta: f64,
    /// Rounds of each warm-up phase.
    pub phase_rounds: u64,
}

impl Schedule {
    /// The usual schedule for `costs`: from a fifth of the largest cost, by 8, warm-up phases
    /// of a quarter as many rounds as drones (at least 16), plus four per round of delay
    /// (tuned on random scenes of 300 and 1000 drones: `docs/assignment.md`). With more goals than drones, a
    /// plain auction: a goal left free must keep price zero for the result to be optimal, and
    /// a warm-up would leave prices on goals nobody takes in the end. With more drones than
    /// goals, a plain auction too: warmed-up prices then let a drone that ends up a spare keep
    /// a goal from a cheaper one (the property test found 5 drones, 2 goals, 0.39 m^2 off).
    pub fn for_costs(costs: &Costs, epsilon: f64, delay_rounds: u64) -> Self {
        if costs.goals() != costs.drones() {
            return Self::plain(epsilon);
        }
        let phase_rounds = (costs.drones() as u64 / 4).max(16) + 4 * delay_rounds;
        Self { epsilon, epsilon0: costs.max() / 5.0, theta: 8.0, phase_rounds }
    }

    /// No warm-up: one plain auction at `epsilon`.
    pub fn plain(epsilon: f64) -> Self {
        Self { epsilon, epsilon0: epsilon, theta: 8.0, phase_rounds: 1 }
    }

    /// Number of warm-up phases.
    pub fn warm_phases(&self) -> u32 {
        let (e, e0) = (self.epsilon.max(f64::MIN_POSITIVE), self.epsilon0);
        if e0 <= e || self.theta.is_nan() || self.theta <= 1.0 {
            0
        } else {
            ((e0 / e).ln() / self.theta.ln()).floor().min(30.0) as u32
        }
    }

    /// The phase of `round` and its bid increment.
    pub fn at(&self, round: u64) -> (u32, f64) {
        let warm = self.warm_phases();
        let phase = (round / self.phase_rounds.max(1)).min(u64::from(warm)) as u32;
        let eps = if phase == warm { self.epsilon } else { self.epsilon0 / self.theta.powi(phase as i32) };
        (phase, eps.max(self.epsilon))
    }
}

/// One drone's side of the auction.
#[derive(Debug, Clone)]
pub struct Bidder {
    id: usize,
    /// Cost of each slot: the goals', then the spare slots'.
    row: Vec<f64>,
    schedule: Schedule,
    claim: Option<Claim>,
    /// The highest price seen on each slot, in any phase.
    prices: Vec<f64>,
}

impl Bidder {
    /// Drone `id`'s bidder over `costs` bidding by `schedule`.
    pub fn new(id: usize, costs: &Costs, schedule: Schedule) -> Self {
        let spares = costs.drones().saturating_sub(costs.goals());
        let mut row = costs.row(id).to_vec();
        row.extend(std::iter::repeat_n(costs.max(), spares));
        let slots = row.len();
        let schedule = Schedule { epsilon: schedule.epsilon.max(f64::MIN_POSITIVE), ..schedule };
        Self { id, row, schedule, claim: None, prices: vec![0.0; slots] }
    }

    /// Its claim, once it has bid.
    pub fn claim(&self) -> Option<Claim> {
        self.claim
    }

    /// Round `round` with `others`, the latest claim received from each other drone (sender
    /// id, claim); true when it bid.
    pub fn round(&mut self, round: u64, others: &[(usize, Claim)]) -> bool {
        let (phase, epsilon) = self.schedule.at(round);
        for (_, o) in others {
            if let Some(p) = self.prices.get_mut(o.slot as usize) {
                *p = p.max(o.price);
            }
        }
        if let Some(c) = self.claim.filter(|c| c.phase < phase) {
            // A new phase: keep the slot only if it is within the new epsilon of the best.
            let own = -(self.row[c.slot as usize] + c.price);
            let best = self.row.iter().zip(&self.prices).map(|(c, p)| -(c + p)).fold(f64::NEG_INFINITY, f64::max);
            self.claim = (own >= best - epsilon).then_some(Claim { phase, ..c });
        }
        let beats = |k: usize, o: &Claim, c: &Claim| o.price > c.price || (o.price == c.price && k < self.id);
        if let Some(c) = self.claim
            && !others.iter().any(|(k, o)| o.phase == phase && o.slot == c.slot && beats(*k, o, &c))
        {
            return false;
        }
        let (mut best, mut v1, mut v2) = (0, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for (j, (c, p)) in self.row.iter().zip(&self.prices).enumerate() {
            let v = -(c + p);
            if v > v1 {
                (best, v1, v2) = (j, v, v1);
            } else if v > v2 {
                v2 = v;
            }
        }
        let margin = if v2.is_finite() { v1 - v2 } else { 0.0 };
        let price = self.prices[best] + margin + epsilon;
        self.prices[best] = price;
        self.claim = Some(Claim { slot: best as u32, price, phase });
        true
    }

    /// Whether its claim is of the schedule's last phase at `round`.
    fn final_at(&self, round: u64) -> bool {
        let (phase, _) = self.schedule.at(round);
        phase == self.schedule.warm_phases() && self.claim.is_some_and(|c| c.phase == phase)
    }
}

/// How claims travel between drones: every drone's claim, each round, to every other.
pub trait Exchange {
    /// Send `from`'s claim of `round` to every other drone.
    fn publish(&mut self, round: u64, from: usize, claim: Claim);
    /// Deliver every claim due by `round`.
    fn advance(&mut self, round: u64);
    /// The latest claim `to` has received from each other drone, into `out` (cleared first).
    fn inbox(&self, to: usize, out: &mut Vec<(usize, Claim)>);
    /// Messages sent so far (one per sender-receiver pair).
    fn messages(&self) -> u64;
}

/// Every claim arrives the next round, none lost.
#[derive(Debug, Clone, Default)]
pub struct PerfectExchange {
    latest: Vec<Option<Claim>>,
    next: Vec<Option<Claim>>,
    messages: u64,
}

impl PerfectExchange {
    /// For `n` drones.
    pub fn new(n: usize) -> Self {
        Self { latest: vec![None; n], next: vec![None; n], messages: 0 }
    }
}

impl Exchange for PerfectExchange {
    fn publish(&mut self, _round: u64, from: usize, claim: Claim) {
        self.next[from] = Some(claim);
        self.messages += self.latest.len().saturating_sub(1) as u64;
    }

    fn advance(&mut self, _round: u64) {
        self.latest.clone_from(&self.next);
    }

    fn inbox(&self, to: usize, out: &mut Vec<(usize, Claim)>) {
        out.clear();
        out.extend(self.latest.iter().enumerate().filter(|(k, _)| *k != to).filter_map(|(k, c)| c.map(|c| (k, c))));
    }

    fn messages(&self) -> u64 {
        self.messages
    }
}

/// How an auction went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct AuctionStats {
    /// Rounds run.
    pub rounds: u64,
    /// Bids made.
    pub bids: u64,
    /// Messages sent.
    pub messages: u64,
    /// Every drone held a distinct slot and nobody bid for the stable rounds.
    pub converged: bool,
}

/// Run every drone's [`Bidder`] over `exchange` until, in the schedule's last phase, nobody
/// has bid for `stable_rounds` rounds and the claims are on distinct slots (give
/// `stable_rounds` at least the channel's delay plus one, so that claims still in flight are
/// in), or `max_rounds`.
pub fn auction(
    costs: &Costs,
    schedule: Schedule,
    exchange: &mut dyn Exchange,
    stable_rounds: u64,
    max_rounds: u64,
) -> (Assignment, AuctionStats) {
    let n = costs.drones();
    let mut bidders: Vec<Bidder> = (0..n).map(|i| Bidder::new(i, costs, schedule)).collect();
    let (mut stats, mut quiet, mut inbox) = (AuctionStats::default(), 0, Vec::with_capacity(n));
    let mut held = vec![false; n.max(costs.goals())];
    while stats.rounds < max_rounds {
        let round = stats.rounds;
        exchange.advance(round);
        let mut bid = false;
        for (i, b) in bidders.iter_mut().enumerate() {
            exchange.inbox(i, &mut inbox);
            if b.round(round, &inbox) {
                stats.bids += 1;
                bid = true;
            }
        }
        for (i, b) in bidders.iter().enumerate() {
            if let Some(c) = b.claim() {
                exchange.publish(round, i, c);
            }
        }
        stats.rounds += 1;
        quiet = if bid { 0 } else { quiet + 1 };
        held.iter_mut().for_each(|h| *h = false);
        let distinct = bidders.iter().all(|b| {
            b.final_at(round) && b.claim().is_some_and(|c| !std::mem::replace(&mut held[c.slot as usize], true))
        });
        if quiet >= stable_rounds.max(1) && distinct {
            stats.converged = true;
            break;
        }
    }
    stats.messages = exchange.messages();
    let goals = costs.goals();
    let goal_of = bidders.iter().map(|b| b.claim().map(|c| c.slot as usize).filter(|&j| j < goals)).collect();
    (Assignment::from_goals(goal_of, costs), stats)
}
