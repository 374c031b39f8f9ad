//! The formation inside the flight loop: every round is one step `k` of the scenario
//! (`h = dt_s`). Once every drone has finished its take-off to its slot, each round:
//!
//! 1. every agent's state comes from the station's mocap estimates at the round's time: the
//!    leader's `[x, v, t]`, each follower's `[v, t]` and the relative positions `x_j - x_i` of
//!    its neighbours (with [`Sensing::Table41`], plus Table 4.1's relative-localisation noise,
//!    0.025 m per axis, drawn afresh each step); attitudes are the
//!    tracked bodies' (ZYX Euler of the mocap quaternion);
//! 2. the team of the config's architecture steps (skein-formation's [`FormationTeam`]: the
//!    same controllers as the pure closed loop, their messages over the same eq. 4.6 channels,
//!    with the config's delay, loss and seed);
//! 3. each agent's MPC prediction becomes the plan its drone streams until the next round: the
//!    cubic Hermite spline through the predicted velocities `v_bar_i[k+n|k]`, integrated from
//!    the agent's estimated position (position, velocity and acceleration setpoints for the
//!    drone's own position controller, which stands in for the report's attitude loop). Each
//!    plan starts at the estimate, not where the previous plan is: continuing the plan lets
//!    the drone's controller correct its lag too, on top of the MPC, and the double correction
//!    overshoots (scenario 1: e 0.074 instead of 0.030; docs/formation.md);
//! 4. eq. 4.2's `e(k)` and every `e_ij(k)` are computed from the same estimates, against the
//!    reference at step `k`, and kept as the log's `/formation` records.

use rand::{SeedableRng, rngs::Xoshiro256PlusPlus};
use rand_distr::{Distribution, StandardNormal};
use skein_formation::{
    ControlOutput, FollowerState, FormationMetrics, LeaderState, Scenario, SensorNoise,
    closed_loop::{ClosedLoopError, FollowerObservation, FormationTeam, Observation},
};
use skein_log::{
    foxglove::Time,
    records::{
        AgentCommandEntry, AgentStateEntry, FormationCommandsRecord, FormationReferenceRecord, FormationStateRecord,
        FormationStepRecord, MessageCounters, PairErrorEntry,
    },
};
use skein_mpc::Plan;
use skein_spline::{Knots, Spline3};
use skein_types::Vec3;

use super::Sensing;
use crate::{config::ConfigError, formation_log::FormationRecords, formation_sim::FormationConfig};

/// One agent's state as the station estimates it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentEstimate {
    /// Position (m).
    pub pos_world: Vec3,
    /// Velocity (m/s).
    pub vel_world: Vec3,
    /// Roll, pitch, yaw (rad), ZYX.
    pub att_rad: Vec3,
}

/// What one step produced.
#[derive(Debug, Clone)]
pub struct FormationStep {
    /// Step index `k`.
    pub k: usize,
    /// Every agent's controller output (index 0 = leader).
    pub outputs: Vec<ControlOutput>,
    /// Every agent's plan from the round's time on.
    pub plans: Vec<Plan>,
    /// Eq. 4.2's `e(k)`.
    pub error: f64,
}

/// The formation of a flight through the station.
pub struct FormationMission {
    team: FormationTeam,
    scenario: Scenario,
    steps: usize,
    /// The next step; `None` until the formation starts.
    next: Option<usize>,
    names: Vec<String>,
    metrics: FormationMetrics,
    noise: Option<(SensorNoise, Xoshiro256PlusPlus)>,
    records: FormationRecords,
}

/// Salt separating the sensing noise from the channel and sensor seeds.
const SENSING_SEED_SALT: u64 = 0x5e45_1e55_0f57_a710;

impl FormationMission {
    /// The mission of `cfg`, with `sensing`; `seed` seeds its noise (the channels keep the
    /// config's own seed, as in the pure closed loop).
    pub fn new(cfg: &FormationConfig, sensing: Sensing, seed: u64) -> Result<Self, ConfigError> {
        let (scenario, steps) = super::flown_scenario(cfg)?;
        let cl = cfg.closed_loop()?;
        let team = FormationTeam::new(&cl).map_err(|e| ConfigError::new(&cfg.name, "", e.to_string()))?;
        let noise = (sensing == Sensing::Table41)
            .then(|| (SensorNoise::table_4_1(), Xoshiro256PlusPlus::seed_from_u64(seed ^ SENSING_SEED_SALT)));
        Ok(Self {
            team,
            metrics: FormationMetrics::new(scenario.formation.clone()),
            scenario,
            steps,
            next: None,
            names: cfg.agent_names(),
            noise,
            records: FormationRecords::default(),
        })
    }

    /// Agents (leader and followers).
    pub fn agents(&self) -> usize {
        self.names.len()
    }

    /// True once the formation has started.
    pub fn started(&self) -> bool {
        self.next.is_some()
    }

    /// True once every step has been flown.
    pub fn finished(&self) -> bool {
        self.next.is_some_and(|k| k >= self.steps)
    }

    /// Start the formation at step 0 (every drone is at its slot).
    pub fn start(&mut self) {
        self.next.get_or_insert(0);
    }

    /// Steps the scenario has (as flown: `duration_s` may cut it).
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The scenario's step (s).
    pub fn dt_s(&self) -> f64 {
        self.scenario.dt_s
    }

    /// The records so far (one per step).
    pub fn records(&self) -> &FormationRecords {
        &self.records
    }

    /// Messages between the agents so far.
    pub fn messages(&self) -> MessageCounters {
        let m = self.team.messages();
        MessageCounters { sent: m.sent, dropped: m.dropped, delivered: m.delivered }
    }

    fn gauss(rng: &mut Xoshiro256PlusPlus, std: f64) -> Vec3 {
        let mut draw = || -> f64 { StandardNormal.sample(rng) };
        Vec3::new(draw(), draw(), draw()) * std
    }

    /// What every agent knows, from the estimates (and the sensing noise, if any).
    fn observe(&mut self, k: usize, est: &[AgentEstimate]) -> Observation {
        let f = &self.scenario.formation;
        let l = &est[0];
        let leader = LeaderState { pos_world: l.pos_world, vel_world: l.vel_world, att_rad: l.att_rad };
        let reference = (0..=self.team.horizon()).map(|n| self.scenario.reference_at_step(k + n)).collect();
        let mut followers = Vec::with_capacity(f.followers());
        for i in 1..f.agents() {
            let mut rel = Vec::new();
            let nbs = f.neighbours(i);
            for &j in nbs {
                rel.push(est[j].pos_world - est[i].pos_world);
            }
            if let Some((noise, rng)) = self.noise.as_mut() {
                for r in &mut rel {
                    *r += Self::gauss(rng, noise.rel_pos_m);
                }
            }
            followers.push(FollowerObservation {
                state: FollowerState { vel_world: est[i].vel_world, att_rad: est[i].att_rad, rel_pos_world: rel },
                neighbour_vel_world: nbs.iter().map(|&j| est[j].vel_world).collect(),
            });
        }
        Observation { leader, reference, followers }
    }

    /// Step `k` at `t_ns` from the agents' estimates: every controller, the plans, `e(k)`.
    /// `None` before the start and after the end.
    pub fn step(&mut self, t_ns: u64, est: &[AgentEstimate]) -> Option<Result<FormationStep, ClosedLoopError>> {
        let k = self.next.filter(|k| *k < self.steps)?;
        let obs = self.observe(k, est);
        let outputs = match self.team.control(k as u64, &obs) {
            Ok(o) => o,
            Err(e) => return Some(Err(e)),
        };
        let dt = self.scenario.dt_s;
        let plans =
            outputs.iter().zip(est).map(|(o, e)| prediction_plan(t_ns, e, &o.predicted_vel_world, dt)).collect();
        let pos: Vec<Vec3> = est.iter().map(|e| e.pos_world).collect();
        let r = self.scenario.reference_at_step(k);
        let error = match self.metrics.record(&pos, r.heading_rad) {
            Ok(e) => e,
            Err(e) => return Some(Err(e.into())),
        };
        self.keep_records(t_ns, k, est, &outputs, error);
        self.next = Some(k + 1);
        Some(Ok(FormationStep { k, outputs, plans, error }))
    }

    /// The log's records of step `k` (the same shape as the pure closed loop's).
    fn keep_records(&mut self, t_ns: u64, k: usize, est: &[AgentEstimate], outputs: &[ControlOutput], error: f64) {
        let (timestamp, kk) = (Time::from_ns(t_ns), k as u64);
        let r = self.scenario.reference_at_step(k);
        let name = |i: usize| self.names.get(i).cloned().unwrap_or_else(|| format!("agent{i}"));
        self.records.references.push(FormationReferenceRecord {
            timestamp,
            t_ns,
            k: kk,
            t_s: r.t_s,
            pos: r.pos_world.into(),
            vel: r.vel_world.into(),
            acc: r.acc_world.into(),
            heading_rad: r.heading_rad,
        });
        let agents = est
            .iter()
            .enumerate()
            .map(|(i, e)| AgentStateEntry {
                name: name(i),
                pos: e.pos_world.into(),
                vel: e.vel_world.into(),
                att_rad: e.att_rad.into(),
                rate_body_rad_s: [0.0; 3],
            })
            .collect();
        self.records.states.push(FormationStateRecord { timestamp, t_ns, k: kk, agents });
        let pairs = self
            .metrics
            .pairs()
            .iter()
            .map(|&(i, j)| PairErrorEntry {
                name: format!("{}-{}", name(i), name(j)),
                i: i as u32,
                j: j as u32,
                e_m: self.metrics.pair_errors_m(i, j).and_then(|e| e.last()).copied().unwrap_or(0.0),
            })
            .collect();
        self.records.steps.push(FormationStepRecord { timestamp, t_ns, k: kk, error, pairs });
        let agents = outputs
            .iter()
            .enumerate()
            .map(|(i, o)| AgentCommandEntry {
                name: name(i),
                roll_ref_rad: o.input.roll_ref_rad,
                pitch_ref_rad: o.input.pitch_ref_rad,
                yaw_ref_rad: o.yaw_ref_rad,
                thrust_n: o.input.thrust_n,
                solve_us: o.solve_us,
            })
            .collect();
        self.records.commands.push(FormationCommandsRecord { timestamp, t_ns, k: kk, agents });
    }
}

/// The plan of one agent's prediction: from its estimated position, the cubic Hermite spline
/// through the predicted velocities `vel[n]` at `n dt` (positions integrated by the trapezoid
/// rule), one Bezier piece per step; after the horizon it holds its end. A prediction too
/// short or not finite gives a plan braking from the estimate.
pub fn prediction_plan(t_ns: u64, est: &AgentEstimate, vel: &[Vec3], dt_s: f64) -> Plan {
    let brake = || Plan::brake(t_ns, est.pos_world, est.vel_world, Vec3::repeat(2.0));
    let finite = vel.iter().all(|v| v.iter().all(|x| x.is_finite()));
    if vel.len() < 2 || !finite || !est.pos_world.iter().all(|x| x.is_finite()) {
        return brake();
    }
    let (pieces, third) = (vel.len() - 1, dt_s / 3.0);
    let mut ctrl = Vec::with_capacity(3 * pieces + 1);
    let mut p = est.pos_world;
    ctrl.push(p);
    for n in 0..pieces {
        let next = p + (vel[n] + vel[n + 1]) * (dt_s / 2.0);
        ctrl.extend([p + vel[n] * third, next - vel[n + 1] * third, next]);
        p = next;
    }
    let mut knots = vec![0.0; 4];
    for n in 1..pieces {
        knots.extend([n as f64 * dt_s; 3]);
    }
    knots.extend([pieces as f64 * dt_s; 4]);
    Knots::new(3, knots)
        .and_then(|k| Spline3::new(k, ctrl))
        .and_then(|s| Plan::from_spline(t_ns, s))
        .unwrap_or_else(|_| brake())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prediction_plan_passes_through_the_predicted_states() {
        let est =
            AgentEstimate { pos_world: Vec3::new(1.0, 2.0, 1.5), vel_world: Vec3::zeros(), att_rad: Vec3::zeros() };
        let vel: Vec<Vec3> = (0..=15).map(|n| Vec3::new(0.1 * n as f64, 0.0, -0.05)).collect();
        let plan = prediction_plan(1_000_000_000, &est, &vel, 0.05);
        let mut p = est.pos_world;
        for n in 0..=15 {
            let s = plan.sample_local(n as f64 * 0.05 - if n == 15 { 1e-9 } else { 0.0 });
            assert!((s.pos_world - p).norm() < 1e-6, "step {n}: {:?} vs {p:?}", s.pos_world);
            assert!((s.vel_world - vel[n]).norm() < 1e-6, "step {n}");
            if n < 15 {
                p += (vel[n] + vel[n + 1]) * 0.025;
            }
        }
        assert!((plan.duration_s() - 0.75).abs() < 1e-12);
    }

    #[test]
    fn a_bad_prediction_brakes_from_the_estimate() {
        let est = AgentEstimate { pos_world: Vec3::new(0.0, 0.0, 1.0), vel_world: Vec3::x(), att_rad: Vec3::zeros() };
        let nan = vec![Vec3::zeros(), Vec3::new(f64::NAN, 0.0, 0.0)];
        assert!(prediction_plan(0, &est, &nan, 0.05).is_brake());
        assert!(prediction_plan(0, &est, &[Vec3::zeros()], 0.05).is_brake());
    }
}
