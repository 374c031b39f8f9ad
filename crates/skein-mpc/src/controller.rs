//! The per-drone controller: one call to [`DmpcController::step`] per round.

use skein_spline::{Knots, Spline3};
use skein_types::{DroneId, State, Vec3, s_to_ns};

use crate::{
    DmpcParams, ParamError, Plan,
    collision::{self, Track},
    deadlock::Deadlock,
    give_way::GiveWay,
    horizon::Horizon,
    neighbourhood::in_neighbourhood,
    plan::Intent,
    qp::{self, QpStatus, Softness},
};

/// A neighbour's latest plan as received over the bus.
#[derive(Debug, Clone, Copy)]
pub struct Neighbour<'a> {
    /// Who shared it.
    pub id: DroneId,
    /// The shared plan (possibly several rounds old).
    pub plan: &'a Plan,
}

/// Inputs of one round.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// Round time (ns): the new plan starts here.
    pub t_ns: u64,
    /// Estimated state of the drone at `t_ns`.
    pub measured: State,
    /// Neighbours' plans (entries with our own id are ignored).
    pub neighbours: &'a [Neighbour<'a>],
}

/// What the controller did when the QP gave no usable solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum FallbackAction {
    /// Kept following the previous plan (it still covers the next round).
    KeepPrevious,
    /// Started braking to rest at the acceleration limits.
    Brake,
}

/// Outcome of a round.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Outcome {
    /// A new optimal plan.
    Optimal,
    /// A new plan, solved to clarabel's reduced accuracy.
    ReducedAccuracy,
    /// No usable solution: the QP status and the fallback taken.
    Fallback {
        /// Why the QP failed.
        status: QpStatus,
        /// What was done instead.
        action: FallbackAction,
    },
}

/// Collision constraints added against one neighbour in a round.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveConstraint {
    /// The neighbour.
    pub neighbour: DroneId,
    /// Smallest distance predicted by the check (m, ellipsoidal metric).
    pub predicted_min_m: f64,
    /// Slack used in the near term, the part flown before the next plans (m).
    pub slack_m: f64,
    /// Slack used further out in the horizon (m).
    pub far_slack_m: f64,
}

/// Result of one round.
#[derive(Debug, Clone)]
pub struct StepOutput {
    /// The plan to follow from `t_ns` and to share.
    pub plan: Plan,
    /// How it was obtained.
    pub outcome: Outcome,
    /// Neighbours that got collision constraints this round.
    pub constraints: Vec<ActiveConstraint>,
    /// Largest near-term collision slack used (m); 0 when every collision constraint on the
    /// part of the plan flown before the next round's plans holds.
    pub max_slack_m: f64,
    /// Workspace slack used (m): how far the plan's control points poke out of the
    /// workspace (shrunk by its margin); 0 normally.
    pub wall_slack_m: f64,
    /// Interior-point iterations of the solve.
    pub iterations: u32,
    /// True while the drone detours round a deadlock (aims beside its goal).
    pub detouring: bool,
    /// True while the drone steps out of a blocked neighbour's way (aims beside its goal).
    pub giving_way: bool,
    /// True when the initial state came from the measurement (the drone had drifted from
    /// its plan, or there was none) rather than from the previous plan.
    pub reset: bool,
    /// Every QP solved this round, when `params.solver.record` is set (else empty).
    pub qps: Vec<skein_qp::DenseQp>,
}

/// Errors of [`DmpcController`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// Invalid parameters.
    #[error("invalid MPC parameter")]
    Params(#[from] ParamError),
    /// The spline machinery rejected the configuration.
    #[error("spline setup failed")]
    Spline(#[from] skein_spline::SplineError),
    /// The state estimate is not finite and there is no plan to fall back on.
    #[error("non-finite state estimate and no previous plan")]
    NonFiniteState,
}

/// Point-to-point DMPC controller of one drone.
#[derive(Debug, Clone)]
pub struct DmpcController {
    id: DroneId,
    params: DmpcParams,
    horizon: Horizon,
    goal_world: Vec3,
    prev: Option<Plan>,
    deadlock: Deadlock,
    give_way: GiveWay,
}

impl DmpcController {
    /// Controller for drone `id` flying to `goal_world`.
    pub fn new(id: DroneId, params: DmpcParams, goal_world: Vec3) -> Result<Self, StepError> {
        params.validate()?;
        let horizon = Horizon::new(&params)?;
        Ok(Self {
            id,
            params,
            horizon,
            goal_world,
            prev: None,
            deadlock: Deadlock::default(),
            give_way: GiveWay::default(),
        })
    }

    /// The drone this controller flies.
    pub fn id(&self) -> DroneId {
        self.id
    }

    /// Parameters.
    pub fn params(&self) -> &DmpcParams {
        &self.params
    }

    /// Current goal (m).
    pub fn goal_world(&self) -> Vec3 {
        self.goal_world
    }

    /// Change the goal; the next round plans towards it.
    pub fn set_goal(&mut self, goal_world: Vec3) {
        self.goal_world = goal_world;
    }

    /// The last plan returned by [`Self::step`].
    pub fn plan(&self) -> Option<&Plan> {
        self.prev.as_ref()
    }

    /// Start from `plan` as if this controller had made it (the runtime seeds every drone
    /// with a plan of holding its start position, shared with the neighbours too).
    pub fn seed(&mut self, plan: Plan) {
        self.prev = Some(plan);
    }

    /// The state the deadlock and give-way rules carry from round to round.
    pub(crate) fn round_state(&self) -> (Deadlock, GiveWay) {
        (self.deadlock, self.give_way.clone())
    }

    /// Put back a [`Self::round_state`]: a round solved again counts once.
    pub(crate) fn restore_round_state(&mut self, (deadlock, give_way): (Deadlock, GiveWay)) {
        self.deadlock = deadlock;
        self.give_way = give_way;
    }

    /// Run one round: check conflicts, solve, and return the new plan.
    pub fn step(&mut self, input: &StepInput<'_>) -> Result<StepOutput, StepError> {
        let t = input.t_ns;
        let (x0, reset) = self.initial_state(t, &input.measured)?;
        let own_prev = match self.prev.as_ref() {
            Some(plan) if !reset => Track::of_plan(plan, t),
            _ => Track::ConstVel { pos_world: x0.pos_world, vel_world: x0.vel_world },
        };
        // Only the neighbourhood counts (so a runtime may leave the rest of the swarm out).
        let own_box = own_prev.bounds(self.params.horizon_s());
        let near: Vec<Neighbour<'_>> = input
            .neighbours
            .iter()
            .filter(|nb| nb.id != self.id && in_neighbourhood(&self.params, own_box, nb.plan, t))
            .copied()
            .collect();
        let conflicts = collision::conflicts(&self.horizon, &self.params, self.id, t, &own_prev, &near)?;
        let target = self.deadlock.target(&self.params, &x0, self.goal_world, !conflicts.is_empty());
        let stuck = self.deadlock.stuck();
        let target =
            self.give_way.target(&self.params, t, (self.id, x0.pos_world), (self.goal_world, target), stuck, &near);
        // Recursive feasibility: the previous plan's accelerations bound the new plan's.
        let acc_ref = (self.params.recursive_feasibility && !reset).then(|| self.horizon.acc_of(&own_prev));
        let (sol, qps) = self.solve((&x0, acc_ref.as_ref()), &target, &conflicts);
        let max_slack_m = sol.slacks.iter().copied().fold(0.0, f64::max);
        let constraints = conflicts
            .iter()
            .enumerate()
            .map(|(i, c)| ActiveConstraint {
                neighbour: c.id,
                predicted_min_m: c.predicted_min_m,
                slack_m: sol.slacks.get(i).copied().unwrap_or(0.0),
                far_slack_m: sol.far_slacks.get(i).copied().unwrap_or(0.0),
            })
            .collect();
        let (plan, outcome) = match self.plan_from(t, &sol.ctrl, sol.status) {
            Some(plan) => {
                let outcome = if sol.status == QpStatus::Solved { Outcome::Optimal } else { Outcome::ReducedAccuracy };
                (plan, outcome)
            }
            None => self.fallback(t, &x0, sol.status),
        };
        let plan = plan.with_intent(Intent { goal_world: self.goal_world, stuck, obstacle_m: None });
        self.prev = Some(plan.clone());
        // With no offset (the robust controller) a blocked drone only says it is stuck.
        let detouring = self.deadlock.detouring() && self.params.deadlock_offset_m > 0.0;
        Ok(StepOutput {
            plan,
            outcome,
            constraints,
            max_slack_m,
            wall_slack_m: sol.wall_slack,
            iterations: sol.iterations,
            detouring,
            giving_way: self.give_way.active(),
            reset,
            qps,
        })
    }

    /// Solve the round's QP, relaxing it step by step: soft walls after hard ones when
    /// infeasible, and, for recursively feasible plans, which meet every collision row unless
    /// the claim's premise fails (`docs/dmpc.md`), hard collision rows first, then soft ones
    /// on any failure (the exact penalty gives the same plan when the hard QP is feasible and
    /// its multipliers are below the slack's linear weight). Returns the last solution and
    /// every QP solved, when recorded.
    fn solve(
        &self,
        start: (&State, Option<&[Vec<f64>; 3]>),
        target: &Vec3,
        conflicts: &[collision::Conflict],
    ) -> (qp::QpSolution, Vec<skein_qp::DenseQp>) {
        // Hard collision rows only where there are any (else the same QP as the next try).
        let hard_first = self.params.recursive_feasibility && !conflicts.is_empty();
        let mut qps = Vec::new();
        let mut solve = |soft| {
            let mut sol = qp::solve(&self.horizon, &self.params, start, target, conflicts, soft);
            qps.extend(sol.qp.take());
            sol
        };
        let mut sol = if hard_first { solve(Softness::HARD) } else { solve(Softness::COLLISIONS) };
        // A barely feasible hard QP may also end in numerical trouble: relax on any failure.
        if hard_first && !sol.status.is_usable() {
            sol = solve(Softness::COLLISIONS);
        }
        if sol.status == QpStatus::Infeasible {
            sol = solve(Softness::ALL);
        }
        (sol, qps)
    }

    /// Start from the previous plan while the drone tracks it; otherwise from the estimate.
    fn initial_state(&self, t: u64, measured: &State) -> Result<(State, bool), StepError> {
        let planned = self.prev.as_ref().map(|p| p.sample(t));
        match (planned, measured.is_finite()) {
            (Some(s), true) => {
                let close = (s.pos_world - measured.pos_world).norm() <= self.params.replan_pos_m
                    && (s.vel_world - measured.vel_world).norm() <= self.params.replan_vel_mps;
                if close {
                    Ok((State { pos_world: s.pos_world, vel_world: s.vel_world }, false))
                } else {
                    Ok((*measured, true))
                }
            }
            (Some(s), false) => Ok((State { pos_world: s.pos_world, vel_world: s.vel_world }, false)),
            (None, true) => Ok((*measured, true)),
            (None, false) => Err(StepError::NonFiniteState),
        }
    }

    fn plan_from(&self, t: u64, ctrl: &[Vec<f64>; 3], status: QpStatus) -> Option<Plan> {
        if !status.is_usable() {
            return None;
        }
        let pts = (0..self.horizon.n).map(|l| Vec3::new(ctrl[0][l], ctrl[1][l], ctrl[2][l])).collect();
        let knots: Knots = self.horizon.knots.clone();
        Spline3::new(knots, pts).ok().and_then(|s| Plan::from_spline(t, s).ok())
    }

    fn fallback(&self, t: u64, x0: &State, status: QpStatus) -> (Plan, Outcome) {
        let next_round = t + s_to_ns(self.params.h_s);
        match &self.prev {
            Some(prev) if prev.end_ns() >= next_round => {
                (prev.clone(), Outcome::Fallback { status, action: FallbackAction::KeepPrevious })
            }
            _ => (
                Plan::brake(t, x0.pos_world, x0.vel_world, self.params.acc_max_mps2),
                Outcome::Fallback { status, action: FallbackAction::Brake },
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Neighbour, SolverParams};

    /// Ten drones swapping across a circle, flown with perfect tracking; calls `f` with
    /// each controller's inputs at each round before stepping it.
    fn circle_rounds(rounds: u64, mut f: impl FnMut(&DmpcController, &StepInput<'_>)) {
        let p = DmpcParams::default();
        let n = 10;
        let pts: Vec<Vec3> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                Vec3::new(1.5 * a.cos(), 1.5 * a.sin(), 1.0)
            })
            .collect();
        let mut ctrls: Vec<_> =
            (0..n).map(|i| DmpcController::new(DroneId(i as u32), p.clone(), pts[(i + 5) % n]).unwrap()).collect();
        let mut states: Vec<State> = pts.iter().map(|p| State::at_rest(*p)).collect();
        let mut plans: Vec<Plan> = vec![];
        for k in 0..rounds {
            let t = k * s_to_ns(p.h_s);
            let nbs: Vec<Neighbour> =
                plans.iter().enumerate().map(|(i, plan)| Neighbour { id: DroneId(i as u32), plan }).collect();
            let mut outs = Vec::new();
            for (c, s) in ctrls.iter_mut().zip(&states) {
                let input = StepInput { t_ns: t, measured: *s, neighbours: &nbs };
                f(c, &input);
                outs.push(c.step(&input).unwrap());
            }
            plans = outs.into_iter().map(|o| o.plan).collect();
            states = plans
                .iter()
                .map(|pl| {
                    let s = pl.sample(t + s_to_ns(p.h_s));
                    State { pos_world: s.pos_world, vel_world: s.vel_world }
                })
                .collect();
        }
    }

    #[test]
    fn tuned_solver_settings_keep_plans_within_half_a_millimetre() {
        let (mut worst, mut solved) = (0.0f64, 0);
        circle_rounds(30, |c, input| {
            let (x0, reset) = c.initial_state(input.t_ns, &input.measured).unwrap();
            let own = match c.prev.as_ref() {
                Some(plan) if !reset => Track::of_plan(plan, input.t_ns),
                _ => Track::ConstVel { pos_world: x0.pos_world, vel_world: x0.vel_world },
            };
            let conf = collision::conflicts(&c.horizon, &c.params, c.id, input.t_ns, &own, input.neighbours).unwrap();
            let tuned = qp::solve(&c.horizon, &c.params, (&x0, None), &c.goal_world, &conf, Softness::ALL);
            let reference_params = DmpcParams { solver: SolverParams::reference(), ..c.params.clone() };
            let reference = qp::solve(&c.horizon, &reference_params, (&x0, None), &c.goal_world, &conf, Softness::ALL);
            assert_eq!(reference.status, QpStatus::Solved);
            assert!(tuned.status.is_usable(), "tuned settings failed: {:?}", tuned.status);
            for d in 0..3 {
                for (a, b) in tuned.ctrl[d].iter().zip(&reference.ctrl[d]) {
                    worst = worst.max((a - b).abs());
                }
            }
            solved += 1;
        });
        assert!(solved > 100);
        assert!(worst < 5e-4, "largest control-point difference {worst} m");
    }
}
