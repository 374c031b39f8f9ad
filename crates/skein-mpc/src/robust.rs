//! Robust sharing: propose, wait, check, commit. Collision-free under any delay and loss.
//!
//! Every drone flies a *committed* plan that ends at rest and is held for ever after. Each
//! round `k` it *proposes* a new plan that branches off its newest proposal (or its committed
//! plan) at the round `k + L` in which it will be committed, `L = delay bound + loss wait +
//! 1`, and shares its committed plan with every outstanding proposal, stamped with round `k`.
//! Its QP avoids each neighbour's newest plan, and all of them when that is not enough.
//! In round `k + L` it commits the proposal of round `k` only if, for every neighbour `j`:
//! - it has heard `j` in a message sent in round `k` or later (`k - 1` or later if `j` has
//!   the larger id), or `j` cannot come near whatever it may have done since it was last
//!   heard (a reach bound); and
//! - the proposal keeps the pair radius (`r_min + margin / 2`) at every instant, for ever,
//!   from `j`'s committed plan in that message and from each of `j`'s proposals made before round `k` (and in
//!   round `k` itself when `j` has the smaller id: ties go to the smaller id).
//!
//! A rejected proposal is dropped with every later one (they branch off it); the drone flies
//! on its committed plan, which ends at rest. Why this is safe: of any two plans two drones
//! commit, the one proposed later (or, proposed in the same round, by the larger id) was
//! checked against the other, because its drone had heard the round the other was proposed
//! in. `docs/dmpc.md` gives the argument and its assumptions.

use std::collections::VecDeque;

use skein_types::{DroneId, State, Vec3, s_to_ns};

use crate::{
    DmpcController, DmpcParams, FallbackAction, Intent, Neighbour, Outcome, Plan, Proposals, StepError, StepInput,
    StepOutput,
    separation::{box_distance, separated},
};
use skein_types::ellipsoidal_distance;

/// Settings of robust sharing (`[mpc.robust]`, its unset rounds worked out from `[bus]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RobustParams {
    /// Delay (rounds beyond the synchronous one) that a proposal waits for before it is
    /// committed. Later messages only make proposals wait or fail, never unsafe.
    pub delay_bound_rounds: u32,
    /// Extra rounds a proposal waits, so that a neighbour's lost message can be made up for
    /// by a later one (each message carries every outstanding proposal).
    pub loss_wait_rounds: u32,
    /// Horizon of the plans (steps of `h_s`).
    pub horizon_steps: usize,
    /// Control points of the plans.
    pub n_ctrl: usize,
}

impl RobustParams {
    /// Rounds from a proposal to its commit: `delay_bound + loss_wait + 1`.
    pub fn lead_rounds(&self) -> u64 {
        u64::from(self.delay_bound_rounds) + u64::from(self.loss_wait_rounds) + 1
    }
}

/// A pair first heard closer than `r_c` plus this keeps a smaller radius (m).
const FIRST_SIGHT_MARGIN_M: f64 = 0.02;

/// Solves per proposal at most (see [`RobustDmpc::step`]).
const RESOLVES: u32 = 3;

/// What happened to proposals so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RobustStats {
    /// Proposals made.
    pub proposed: u64,
    /// Proposals committed.
    pub committed: u64,
    /// Proposals rejected because they conflicted with a neighbour's plan.
    pub conflicts: u64,
    /// Proposals rejected because a neighbour that might come near was not heard in time.
    pub unheard: u64,
    /// Rounds in which no proposal could be solved.
    pub unsolved: u64,
    /// Proposals not made because the solution came too close to a known plan.
    pub precheck: u64,
}

/// One drone's robust controller (see the module docs).
#[derive(Debug, Clone)]
pub struct RobustDmpc {
    inner: DmpcController,
    robust: RobustParams,
    committed: Option<Plan>,
    pending: VecDeque<(u64, Plan)>,
    /// The distance kept from each neighbour: `r_c`, or less for a pair that started closer.
    radii: Vec<(DroneId, f64)>,
    stats: RobustStats,
}

impl RobustDmpc {
    /// Controller for drone `id` flying to `goal_world`; its plans always end at rest, and a
    /// blocked drone does not detour: a detour would aim `L` rounds late and pull against the
    /// give-way rule, which the deadlock rule still feeds (`docs/dmpc.md`).
    pub fn new(id: DroneId, params: DmpcParams, goal_world: Vec3, robust: RobustParams) -> Result<Self, StepError> {
        let params = DmpcParams {
            end_at_rest: true,
            deadlock_offset_m: 0.0,
            recursive_feasibility: false,
            horizon_steps: robust.horizon_steps,
            n_ctrl: robust.n_ctrl,
            ..params
        };
        let inner = DmpcController::new(id, params, goal_world)?;
        Ok(Self {
            inner,
            robust,
            committed: None,
            pending: VecDeque::new(),
            radii: Vec::new(),
            stats: RobustStats::default(),
        })
    }

    /// Change the goal; proposals from the next round on aim at it.
    pub fn set_goal(&mut self, goal_world: Vec3) {
        self.inner.set_goal(goal_world);
    }

    /// Commit to `plan` now (the initial hold, or the take-off flown before the mission);
    /// outstanding proposals are dropped.
    pub fn seed(&mut self, plan: Plan) {
        let plan = plan.without_proposals();
        self.inner.seed(plan.clone());
        self.committed = Some(plan);
        self.pending.clear();
    }

    /// The committed plan.
    pub fn plan(&self) -> Option<&Plan> {
        self.committed.as_ref()
    }

    /// Counters so far.
    pub fn stats(&self) -> RobustStats {
        self.stats
    }

    /// Round `round` at `input.t_ns`: commit the proposal due now if it is safe, propose the
    /// next one. The output's plan is the committed plan, carrying the proposals to share.
    pub fn step(&mut self, round: u64, input: &StepInput<'_>) -> Result<StepOutput, StepError> {
        let p = self.inner.params().clone();
        let committed = match self.committed.take() {
            Some(plan) => plan,
            None if input.measured.is_finite() => {
                Plan::brake(input.t_ns, input.measured.pos_world, input.measured.vel_world, p.acc_max_mps2)
            }
            None => return Err(StepError::NonFiniteState),
        };
        self.note_neighbours(input, &committed);
        let committed = self.decide(round, input, committed);
        let head = self.pending.back().map_or(&committed, |(_, plan)| plan).clone();
        let t_branch = input.t_ns + self.robust.lead_rounds() * s_to_ns(p.h_s);
        let at = head.sample(t_branch);
        let measured = State { pos_world: at.pos_world, vel_world: at.vel_world };
        let (mut out, clear) = self.propose(t_branch, measured, head, input.neighbours)?;
        match out.outcome {
            Outcome::Optimal | Outcome::ReducedAccuracy if clear => {
                self.pending.push_back((round, out.plan.clone()));
                self.stats.proposed += 1;
            }
            Outcome::Optimal | Outcome::ReducedAccuracy => self.stats.precheck += 1,
            Outcome::Fallback { status, .. } => {
                self.stats.unsolved += 1;
                out.outcome = Outcome::Fallback { status, action: FallbackAction::KeepPrevious };
            }
        }
        let proposals = Proposals { sent_round: round, pending: self.pending.iter().cloned().collect() };
        out.plan = committed.clone().with_proposals(proposals);
        self.committed = Some(committed);
        Ok(out)
    }

    /// Solve the proposal that starts at `t_branch` from `measured`, `head` its prediction;
    /// also whether it keeps clear of every plan the neighbours have shared.
    ///
    /// The first solve avoids only each neighbour's newest plan, the one it is most likely
    /// to fly by then: avoiding every plan it may fly, each in full, jammed dense swarms. A
    /// solution that does not keep clear of the others is solved again against all of them,
    /// with itself as the conflict check's prediction (so the check sees where it now goes).
    fn propose(
        &mut self,
        t_branch: u64,
        measured: State,
        head: Plan,
        shared: &[Neighbour<'_>],
    ) -> Result<(StepOutput, bool), StepError> {
        let me = self.inner.id();
        let newest = obstacle_plans(me, shared, Obstacles::Newest);
        let mut all = None;
        let state = self.inner.round_state();
        let mut guess = head;
        let mut tries = 0;
        loop {
            tries += 1;
            let obstacles = match tries {
                1 => &newest,
                _ => all.get_or_insert_with(|| obstacle_plans(me, shared, Obstacles::All)),
            };
            let neighbours: Vec<Neighbour<'_>> =
                obstacles.iter().map(|(id, plan)| Neighbour { id: *id, plan }).collect();
            if tries > 1 {
                // A round solved again counts once for the deadlock and give-way rules.
                self.inner.restore_round_state(state.clone());
            }
            self.inner.seed(guess.clone());
            let out = self.inner.step(&StepInput { t_ns: t_branch, measured, neighbours: &neighbours })?;
            let usable = matches!(out.outcome, Outcome::Optimal | Outcome::ReducedAccuracy);
            let clear = usable && self.clear_of_known(&out.plan, shared);
            if clear || tries == RESOLVES || (!usable && tries > 1) {
                return Ok((out, clear));
            }
            if usable {
                guess = out.plan;
            }
        }
    }

    /// The plan flown from this round on: the proposal due now if it passes the check,
    /// else `committed` (and every outstanding proposal is dropped).
    fn decide(&mut self, round: u64, input: &StepInput<'_>, committed: Plan) -> Plan {
        let lead = self.robust.lead_rounds();
        let Some(&(made, _)) = self.pending.front() else { return committed };
        if made + lead < round {
            self.pending.clear(); // a round was skipped: the chain no longer branches in time
            return committed;
        }
        if made + lead > round {
            return committed;
        }
        let Some((made, proposal)) = self.pending.pop_front() else { return committed };
        let rejected = match self.check(made, &proposal, input) {
            Ok(()) => {
                self.stats.committed += 1;
                return proposal;
            }
            Err(Rejection::Conflict) => &mut self.stats.conflicts,
            Err(Rejection::Unheard) => &mut self.stats.unheard,
        };
        *rejected += 1;
        self.pending.clear();
        committed
    }

    /// The commit check of the proposal made in round `made`, against every neighbour.
    fn check(&self, made: u64, proposal: &Plan, input: &StepInput<'_>) -> Result<(), Rejection> {
        let p = self.inner.params();
        let (me, z) = (self.inner.id(), p.z_scale);
        let from = proposal.t0_ns;
        for nb in input.neighbours.iter().filter(|nb| nb.id != me) {
            let r = self.radius(nb.id);
            let clear = |other: &Plan| separated(proposal, other, from, r, z);
            let obstacle = nb.plan.intent().and_then(|i| i.obstacle_m);
            match (nb.plan.proposals(), obstacle) {
                // Not in the protocol: a take-off, hold or landing the supervisor flies.
                (None, Some(extra)) => {
                    if !separated(proposal, nb.plan, from, r + extra.max(0.0), z) {
                        return Err(Rejection::Conflict);
                    }
                }
                // A message sent in round s holds every proposal made up to round s: one of
                // round `made - 1` holds all we need from a neighbour with the larger id,
                // whose proposal of round `made` is its own to check against ours.
                (Some(q), _) if q.sent_round >= made || (q.sent_round + 1 == made && nb.id > me) => {
                    let before = |(k, _): &&(u64, Plan)| *k < made || (*k == made && nb.id < me);
                    if !clear(nb.plan) || !q.pending.iter().filter(before).all(|(_, plan)| clear(plan)) {
                        return Err(Rejection::Conflict);
                    }
                }
                (q, _) => {
                    let heard = q.map(|q| q.sent_round);
                    if self.may_come_near(made, proposal, nb.plan, heard) {
                        return Err(Rejection::Unheard);
                    }
                }
            }
        }
        Ok(())
    }

    /// Give every neighbour heard for the first time its pair radius: `r_c`, or, for a pair
    /// that is closer than `r_c + 2 cm` when first heard (drones may start `r_min` apart),
    /// halfway between `r_min` and that distance, so that the pair may move apart.
    fn note_neighbours(&mut self, input: &StepInput<'_>, committed: &Plan) {
        let p = self.inner.params();
        let (r_c, r_min) = (check_radius_m(p), p.r_min_m);
        for nb in input.neighbours.iter().filter(|nb| nb.id != self.inner.id()) {
            if self.radii.iter().any(|(id, _)| *id == nb.id) {
                continue;
            }
            let d0 = ellipsoidal_distance(&(committed.position(input.t_ns) - nb.plan.position(input.t_ns)), p.z_scale);
            let r = if d0 >= r_c + FIRST_SIGHT_MARGIN_M { r_c } else { (0.5 * (r_min + d0)).min(r_c) };
            self.radii.push((nb.id, r));
        }
    }

    /// The distance kept from neighbour `id` (m, ellipsoidal).
    fn radius(&self, id: DroneId) -> f64 {
        self.radii.iter().find(|(n, _)| *n == id).map_or_else(|| check_radius_m(self.inner.params()), |(_, r)| *r)
    }

    /// Whether `plan` keeps clear of every plan the neighbours have shared (a proposal that
    /// does not would only fail its commit check, and take its successors with it).
    fn clear_of_known(&self, plan: &Plan, neighbours: &[Neighbour<'_>]) -> bool {
        let p = self.inner.params();
        let (me, z) = (self.inner.id(), p.z_scale);
        neighbours.iter().filter(|nb| nb.id != me).all(|nb| {
            let r = self.radius(nb.id);
            let extra = nb.plan.intent().and_then(|i| i.obstacle_m).unwrap_or(0.0).max(0.0);
            separated(plan, nb.plan, plan.t0_ns, r + extra, z)
                && pending(nb.plan).iter().all(|(_, other)| separated(plan, other, plan.t0_ns, r, z))
        })
    }

    /// Whether a neighbour last heard in round `heard` (`None`: never, in this protocol)
    /// could come within `r_plan` of `proposal` with what it may have proposed since: each
    /// of its plans moves at most `|v_max|` and lasts the horizon, branching off the plans
    /// it had shared, so it stays within that reach of their bounding box.
    fn may_come_near(&self, made: u64, proposal: &Plan, shared: &Plan, heard: Option<u64>) -> bool {
        let Some(heard) = heard else { return true };
        let p = self.inner.params();
        let v = ellipsoidal_distance(&p.vel_max_mps, p.z_scale);
        let unknown = made.saturating_sub(heard) as f64;
        let reach = v * (unknown * p.h_s + p.horizon_s());
        let mut plans = std::iter::once(shared).chain(pending(shared).iter().map(|(_, plan)| plan));
        plans.any(|plan| box_distance(proposal.bounds_world(), plan.bounds_world(), p.z_scale) < p.r_plan_m() + reach)
    }
}

/// The distance committed plans keep (m): `r_min` plus half the tracking margin. Proposals
/// are planned `r_plan = r_min + margin` clear, so the check passes on plans that touch their
/// constraints; the other half of the margin is left for tracking error.
fn check_radius_m(p: &DmpcParams) -> f64 {
    p.r_min_m + 0.5 * p.margin_m
}

/// The outstanding proposals a shared plan carries (none outside the protocol).
fn pending(shared: &Plan) -> &[(u64, Plan)] {
    shared.proposals().map_or(&[], |q| &q.pending)
}

/// Why a proposal was not committed.
enum Rejection {
    /// It conflicts with a plan a neighbour has committed or may commit first.
    Conflict,
    /// A neighbour that may come near was not heard from recently enough.
    Unheard,
}

/// Which of a neighbour's shared plans a proposal's QP avoids.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Obstacles {
    /// Its newest: its newest outstanding proposal, else its committed plan.
    Newest,
    /// Every plan it may fly: its committed plan and each outstanding proposal.
    All,
}

/// The neighbours' plans a proposal's QP avoids, each as an obstacle kept `r_plan` away in
/// full: which plan a neighbour will fly is not known yet, so the avoidance cannot be shared
/// half and half.
fn obstacle_plans(me: DroneId, neighbours: &[Neighbour<'_>], which: Obstacles) -> Vec<(DroneId, Plan)> {
    let as_obstacle = |plan: &Plan| {
        let intent =
            plan.intent().copied().unwrap_or(Intent { goal_world: plan.position(0), stuck: false, obstacle_m: None });
        let extra = intent.obstacle_m.unwrap_or(0.0).max(0.0);
        plan.clone().without_proposals().with_intent(Intent { obstacle_m: Some(extra), ..intent })
    };
    let mut out = Vec::new();
    for nb in neighbours.iter().filter(|nb| nb.id != me) {
        let mut proposals = pending(nb.plan).iter().map(|(_, plan)| plan);
        match which {
            Obstacles::Newest => out.push((nb.id, as_obstacle(proposals.next_back().unwrap_or(nb.plan)))),
            Obstacles::All => out.extend(std::iter::once(nb.plan).chain(proposals).map(|p| (nb.id, as_obstacle(p)))),
        }
    }
    out
}

/// A drone's controller: the poster's synchronous one, or the robust one.
#[derive(Debug, Clone)]
pub enum Controller {
    /// [`DmpcController`]: safe when plans are shared every round without loss.
    Synchronous(Box<DmpcController>),
    /// [`RobustDmpc`]: safe under any delay and loss.
    Robust(Box<RobustDmpc>),
}

impl Controller {
    /// A controller for drone `id`: robust when `robust` is given.
    pub fn new(
        id: DroneId,
        params: DmpcParams,
        goal_world: Vec3,
        robust: Option<RobustParams>,
    ) -> Result<Self, StepError> {
        Ok(match robust {
            None => Controller::Synchronous(Box::new(DmpcController::new(id, params, goal_world)?)),
            Some(r) => Controller::Robust(Box::new(RobustDmpc::new(id, params, goal_world, r)?)),
        })
    }

    /// Run round `round` (see [`DmpcController::step`] and [`RobustDmpc::step`]).
    pub fn step(&mut self, round: u64, input: &StepInput<'_>) -> Result<StepOutput, StepError> {
        match self {
            Controller::Synchronous(c) => c.step(input),
            Controller::Robust(c) => c.step(round, input),
        }
    }

    /// Adopt `plan` as the controller's own.
    pub fn seed(&mut self, plan: Plan) {
        match self {
            Controller::Synchronous(c) => c.seed(plan),
            Controller::Robust(c) => c.seed(plan),
        }
    }

    /// Change the goal.
    pub fn set_goal(&mut self, goal_world: Vec3) {
        match self {
            Controller::Synchronous(c) => c.set_goal(goal_world),
            Controller::Robust(c) => c.set_goal(goal_world),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;

    const H_NS: u64 = 200_000_000;

    fn hold(at: Vec3) -> Plan {
        Plan::brake(0, at, Vec3::zeros(), Vec3::new(2.0, 2.0, 1.0))
    }

    fn drone(robust: RobustParams) -> RobustDmpc {
        drone_with_id(0, robust)
    }

    /// A drone of id `id` (the neighbour of [`fly`] is drone 1).
    fn drone_with_id(id: u32, robust: RobustParams) -> RobustDmpc {
        let mut c = RobustDmpc::new(DroneId(id), DmpcParams::default(), Vec3::new(1.5, 0.0, 1.0), robust).unwrap();
        c.seed(hold(Vec3::new(-1.5, 0.0, 1.0)));
        c
    }

    const PARAMS: RobustParams =
        RobustParams { delay_bound_rounds: 1, loss_wait_rounds: 1, horizon_steps: 8, n_ctrl: 6 };

    /// Step `c` for `rounds` rounds against one neighbour sharing `neighbour(round)`.
    fn fly(c: &mut RobustDmpc, rounds: u64, neighbour: impl Fn(u64) -> Plan) {
        for round in 0..rounds {
            let shared = neighbour(round);
            let nbs = [Neighbour { id: DroneId(1), plan: &shared }];
            let measured = State::at_rest(c.plan().unwrap().position(round * H_NS));
            c.step(round, &StepInput { t_ns: round * H_NS, measured, neighbours: &nbs }).unwrap();
        }
    }

    fn heard(at: Vec3, sent_round: u64) -> Plan {
        hold(at).with_proposals(Proposals { sent_round, pending: vec![] })
    }

    #[test]
    fn a_near_neighbour_not_heard_since_the_proposal_blocks_its_commit() {
        // Heard once, in round 0, 1 m away, by drone 2: its proposal of round 0 was checked
        // against that message and commits; every later one could meet what the neighbour
        // may have proposed since.
        let mut c = drone_with_id(2, PARAMS);
        fly(&mut c, 12, |_| heard(Vec3::new(-0.5, 1.0, 1.0), 0));
        let s = c.stats();
        assert_eq!(s.committed, 1, "{s:?}");
        assert!(s.unheard >= 2, "{s:?}");
        assert_eq!(c.plan().unwrap().t0_ns, PARAMS.lead_rounds() * H_NS, "the proposal of round 0");
        // Drone 0 needs one round less: the neighbour's proposal of round 1 (the larger id)
        // is the neighbour's to check against drone 0's of round 1, and the message of
        // round 0 held every earlier one.
        let mut c = drone_with_id(0, PARAMS);
        fly(&mut c, 12, |_| heard(Vec3::new(-0.5, 1.0, 1.0), 0));
        let s = c.stats();
        assert_eq!(s.committed, 2, "{s:?}");
        assert_eq!(c.plan().unwrap().t0_ns, (PARAMS.lead_rounds() + 1) * H_NS, "the proposal of round 1");
        // Heard every round: it holds still, out of the way, and every proposal commits.
        let mut c = drone(PARAMS);
        fly(&mut c, 12, |round| heard(Vec3::new(-0.5, 1.0, 1.0), round.saturating_sub(2)));
        let s = c.stats();
        assert!(s.committed >= 8 && s.unheard == 0 && s.conflicts == 0, "{s:?}");
        assert!(c.plan().unwrap().position(12 * H_NS).x > -1.0, "it moved towards its goal");
    }

    #[test]
    fn a_neighbour_far_out_of_reach_does_not_block_even_unheard() {
        let mut c = drone(PARAMS);
        fly(&mut c, 12, |_| heard(Vec3::new(0.0, 30.0, 1.0), 0));
        let s = c.stats();
        assert!(s.committed >= 8 && s.unheard == 0, "{s:?}");
        // A plan without proposals and without an obstacle's intent was never heard in the
        // protocol at all: it blocks at any distance short of infinity.
        let mut c = drone(PARAMS);
        fly(&mut c, 12, |_| hold(Vec3::new(0.0, 30.0, 1.0)));
        assert_eq!(c.stats().committed, 0, "{:?}", c.stats());
    }

    #[test]
    fn proposals_wait_the_lead_and_the_committed_plan_ends_at_rest() {
        let mut c = drone(PARAMS);
        let lead = PARAMS.lead_rounds();
        assert_eq!(lead, 3);
        let far = |round: u64| heard(Vec3::new(0.0, 30.0, 1.0), round.saturating_sub(2));
        fly(&mut c, lead, far);
        assert_eq!(c.stats().committed, 0, "nothing is due before round L");
        fly_from(&mut c, lead, 1, far);
        assert_eq!(c.stats().committed, 1);
        let plan = c.plan().unwrap();
        assert_eq!(plan.t0_ns, lead * H_NS, "the proposal of round 0 starts at round L");
        assert!(plan.sample(plan.end_ns()).vel_world.norm() < 1e-5);
        assert!(plan.sample(plan.end_ns() - 1).vel_world.norm() < 1e-3);
    }

    #[test]
    fn the_first_solve_avoids_each_neighbours_newest_plan_and_the_retry_all() {
        let committed = hold(Vec3::new(0.0, 1.0, 1.0));
        let older = hold(Vec3::new(0.5, 1.0, 1.0));
        let newest = hold(Vec3::new(1.0, 1.0, 1.0));
        let shared =
            committed.with_proposals(Proposals { sent_round: 4, pending: vec![(3, older), (4, newest.clone())] });
        let nbs = [Neighbour { id: DroneId(1), plan: &shared }, Neighbour { id: DroneId(0), plan: &shared }];
        let first = obstacle_plans(DroneId(0), &nbs, Obstacles::Newest);
        assert_eq!(first.len(), 1, "one plan per neighbour, none of our own");
        assert_eq!((first[0].0, first[0].1.position(0)), (DroneId(1), newest.position(0)));
        let all = obstacle_plans(DroneId(0), &nbs, Obstacles::All);
        let xs: Vec<f64> = all.iter().map(|(_, plan)| plan.position(0).x).collect();
        assert_eq!(xs, [0.0, 0.5, 1.0]);
        for (_, plan) in first.iter().chain(&all) {
            assert!(plan.proposals().is_none() && plan.intent().and_then(|i| i.obstacle_m) == Some(0.0));
        }
    }

    fn fly_from(c: &mut RobustDmpc, first: u64, rounds: u64, neighbour: impl Fn(u64) -> Plan) {
        for round in first..first + rounds {
            let shared = neighbour(round);
            let nbs = [Neighbour { id: DroneId(1), plan: &shared }];
            let measured = State::at_rest(c.plan().unwrap().position(round * H_NS));
            c.step(round, &StepInput { t_ns: round * H_NS, measured, neighbours: &nbs }).unwrap();
        }
    }
}
