//! Plans: the time-stamped trajectory a controller commits to and shares with neighbours.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use skein_spline::{Knots, Spline3};
use skein_types::{NonFinite, Setpoint, Vec3, s_to_ns};

/// A drone's planned trajectory, starting at `t0_ns`; it holds its end point after its end.
///
/// Serialises to [`PlanRecord`] (flight logs store plans exactly, so a replay can compare
/// them bit for bit: JSON numbers round-trip `f64` exactly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "PlanRecord", try_from = "PlanRecord")]
pub struct Plan {
    /// Start time of the plan on the station clock (ns).
    pub t0_ns: u64,
    traj: Trajectory,
    intent: Option<Intent>,
    proposals: Option<Arc<Proposals>>,
}

/// What a drone flying the robust controller shares along with the plan it has committed
/// to: the round it sent this in, and the plans it has proposed but not yet committed to
/// (see `robust.rs`).
#[derive(Debug, Clone, PartialEq)]
pub struct Proposals {
    /// The round this message was sent in.
    pub sent_round: u64,
    /// Outstanding proposals, oldest first: the round each was made in, and the plan (it
    /// starts when it would be committed).
    pub pending: Vec<(u64, Plan)>,
}

/// What a drone tells its neighbours along with its plan: where it is going and whether it
/// is blocked on the way (see `give_way.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intent {
    /// The drone's goal (m).
    pub goal_world: Vec3,
    /// True while the drone is blocked far from its goal, and for the deadlock rule's hold
    /// after it (its detour, where it has one).
    pub stuck: bool,
    /// `Some(extra_m)`: the drone will not move aside for anyone (it is taking off, landing,
    /// holding or lost). Neighbours then keep the whole `r_plan + extra_m` from this plan
    /// themselves, instead of sharing the avoidance half and half.
    pub obstacle_m: Option<f64>,
}

#[derive(Debug, Clone, PartialEq)]
enum Trajectory {
    /// Position spline and its derivative curves.
    Spline { pos: Spline3, vel: Spline3, acc: Spline3 },
    /// Straight-line braking at constant deceleration until rest.
    Brake { p0: Vec3, v0: Vec3, acc: Vec3, t_stop_s: f64 },
}

/// The stored form of a [`Plan`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PlanRecord {
    /// A position B-spline.
    Spline {
        /// Start time (ns).
        t0_ns: u64,
        /// Goal and stuck flag shared with the plan.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        intent: Option<IntentRecord>,
        /// Proposals shared with the plan (robust sharing).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        proposals: Option<ProposalsRecord>,
        /// Degree.
        degree: usize,
        /// Knots (local time, s).
        knots: Vec<f64>,
        /// Control points (m).
        ctrl: Vec<[f64; 3]>,
    },
    /// A braking manoeuvre.
    Brake {
        /// Start time (ns).
        t0_ns: u64,
        /// Goal and stuck flag shared with the plan.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        intent: Option<IntentRecord>,
        /// Proposals shared with the plan (robust sharing).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        proposals: Option<ProposalsRecord>,
        /// Start position (m).
        p0: [f64; 3],
        /// Start velocity (m/s).
        v0: [f64; 3],
        /// Constant acceleration until the stop (m/s^2).
        acc: [f64; 3],
        /// Time of the stop (s).
        t_stop_s: f64,
    },
}

/// The stored form of [`Proposals`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProposalsRecord {
    /// The round the message was sent in.
    pub sent_round: u64,
    /// `(round made, plan)`, oldest first.
    pub pending: Vec<(u64, PlanRecord)>,
}

/// The stored form of an [`Intent`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntentRecord {
    /// Goal (m).
    pub goal: [f64; 3],
    /// Stuck.
    pub stuck: bool,
    /// Not cooperating: the extra room neighbours keep (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obstacle_m: Option<f64>,
}

impl PlanRecord {
    /// Start time (ns).
    pub fn t0_ns(&self) -> u64 {
        match self {
            PlanRecord::Spline { t0_ns, .. } | PlanRecord::Brake { t0_ns, .. } => *t0_ns,
        }
    }
}

impl From<Plan> for PlanRecord {
    fn from(p: Plan) -> Self {
        let intent =
            p.intent.map(|i| IntentRecord { goal: i.goal_world.into(), stuck: i.stuck, obstacle_m: i.obstacle_m });
        let proposals = p.proposals.map(|q| ProposalsRecord {
            sent_round: q.sent_round,
            pending: q.pending.iter().map(|(r, plan)| (*r, PlanRecord::from(plan.clone()))).collect(),
        });
        match p.traj {
            Trajectory::Spline { pos, .. } => PlanRecord::Spline {
                t0_ns: p.t0_ns,
                intent,
                proposals,
                degree: pos.knots().degree(),
                knots: pos.knots().as_slice().to_vec(),
                ctrl: pos.ctrl().iter().map(|c| [c.x, c.y, c.z]).collect(),
            },
            Trajectory::Brake { p0, v0, acc, t_stop_s } => PlanRecord::Brake {
                t0_ns: p.t0_ns,
                intent,
                proposals,
                p0: p0.into(),
                v0: v0.into(),
                acc: acc.into(),
                t_stop_s,
            },
        }
    }
}

impl TryFrom<PlanRecord> for Plan {
    type Error = skein_spline::SplineError;

    fn try_from(r: PlanRecord) -> Result<Self, Self::Error> {
        let to_intent = |i: Option<IntentRecord>| {
            i.map(|i| Intent {
                goal_world: i.goal.into(),
                stuck: i.stuck,
                obstacle_m: i.obstacle_m.filter(|m| m.is_finite() && *m >= 0.0),
            })
        };
        let to_proposals = |q: Option<ProposalsRecord>| -> Result<_, Self::Error> {
            let Some(q) = q else { return Ok(None) };
            let pending = q.pending.into_iter().map(|(r, p)| Ok((r, Plan::try_from(p)?))).collect::<Result<_, _>>()?;
            Ok(Some(Arc::new(Proposals { sent_round: q.sent_round, pending })))
        };
        match r {
            PlanRecord::Spline { t0_ns, intent, proposals, degree, knots, ctrl } => {
                let knots = Knots::new(degree, knots)?;
                let plan = Plan::from_spline(t0_ns, Spline3::new(knots, ctrl.into_iter().map(Vec3::from).collect())?)?;
                Ok(Plan { intent: to_intent(intent), proposals: to_proposals(proposals)?, ..plan })
            }
            PlanRecord::Brake { t0_ns, intent, proposals, p0, v0, acc, t_stop_s } => {
                let finite = p0.iter().chain(&v0).chain(&acc).chain([&t_stop_s]).all(|v| v.is_finite());
                if !finite || t_stop_s < 0.0 {
                    return Err(skein_spline::SplineError::InvalidArgument("brake plan must be finite".into()));
                }
                let traj = Trajectory::Brake { p0: p0.into(), v0: v0.into(), acc: acc.into(), t_stop_s };
                Ok(Plan { t0_ns, traj, intent: to_intent(intent), proposals: to_proposals(proposals)? })
            }
        }
    }
}

/// Shortest [`Plan::transfer`] (s).
const MIN_TRANSFER_S: f64 = 0.05;

/// Position, velocity and acceleration of a plan at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanSample {
    /// Position (m).
    pub pos_world: Vec3,
    /// Velocity (m/s).
    pub vel_world: Vec3,
    /// Acceleration (m/s^2).
    pub acc_world: Vec3,
}

impl Plan {
    /// A plan following the position spline `pos` (local time 0 at `t0_ns`).
    pub fn from_spline(t0_ns: u64, pos: Spline3) -> Result<Self, skein_spline::SplineError> {
        let vel = pos.derivative()?;
        let acc = vel.derivative()?;
        Ok(Self { t0_ns, traj: Trajectory::Spline { pos, vel, acc }, intent: None, proposals: None })
    }

    /// A plan that brakes from `(p0, v0)` along the velocity with per-axis deceleration
    /// at most `acc_max_mps2`, then holds the stop point.
    pub fn brake(t0_ns: u64, p0: Vec3, v0: Vec3, acc_max_mps2: Vec3) -> Self {
        let speed = v0.norm();
        if speed < 1e-9 || !speed.is_finite() {
            let p0 = if p0.iter().all(|v| v.is_finite()) { p0 } else { Vec3::zeros() };
            return Self {
                t0_ns,
                traj: Trajectory::Brake { p0, v0: Vec3::zeros(), acc: Vec3::zeros(), t_stop_s: 0.0 },
                intent: None,
                proposals: None,
            };
        }
        let dir = v0 / speed;
        // Largest deceleration along `dir` that respects every axis limit.
        let decel = (0..3)
            .filter(|&d| dir[d].abs() > 1e-12)
            .map(|d| acc_max_mps2[d] / dir[d].abs())
            .fold(f64::INFINITY, f64::min);
        let t_stop_s = speed / decel;
        Self { t0_ns, traj: Trajectory::Brake { p0, v0, acc: -dir * decel, t_stop_s }, intent: None, proposals: None }
    }

    /// A smooth move from the state `from` (position, velocity, acceleration) to rest at
    /// `to_world` in `duration_s`: one 7th-order Bezier piece whose start matches `from` up
    /// to the acceleration with zero jerk, and whose end has zero velocity, acceleration and
    /// jerk. From rest it is the smooth step `35s^4 - 84s^5 + 70s^6 - 20s^7`, whose peak speed
    /// is 35/16 of the mean (see `skein_supervisor::transfer_duration_s`). Take-offs and
    /// landings fly it.
    pub fn transfer(
        t0_ns: u64,
        from: PlanSample,
        to_world: Vec3,
        duration_s: f64,
    ) -> Result<Self, skein_spline::SplineError> {
        const DEGREE: usize = 7;
        let t = duration_s.max(MIN_TRANSFER_S);
        let (p0, v0, a0) = (from.pos_world, from.vel_world, from.acc_world);
        let p1 = p0 + v0 * (t / DEGREE as f64);
        let p2 = p1 * 2.0 - p0 + a0 * (t * t / (DEGREE * (DEGREE - 1)) as f64);
        let p3 = p2 * 3.0 - p1 * 3.0 + p0;
        let ctrl = vec![p0, p1, p2, p3, to_world, to_world, to_world, to_world];
        let knots = Knots::new(DEGREE, [vec![0.0; DEGREE + 1], vec![t; DEGREE + 1]].concat())?;
        Plan::from_spline(t0_ns, Spline3::new(knots, ctrl)?)
    }

    /// This plan, carrying `intent`.
    pub fn with_intent(mut self, intent: Intent) -> Self {
        self.intent = Some(intent);
        self
    }

    /// The intent shared with this plan, if any.
    pub fn intent(&self) -> Option<&Intent> {
        self.intent.as_ref()
    }

    /// This plan, sharing `proposals` (robust sharing).
    pub fn with_proposals(mut self, proposals: Proposals) -> Self {
        self.proposals = Some(Arc::new(proposals));
        self
    }

    /// The proposals shared with this plan, if its drone flies the robust controller.
    pub fn proposals(&self) -> Option<&Proposals> {
        self.proposals.as_deref()
    }

    /// This plan without its proposals.
    pub fn without_proposals(mut self) -> Self {
        self.proposals = None;
        self
    }

    /// A box (world frame, m) that holds the whole trajectory, its hold after the end
    /// included (the convex hull of the control points).
    pub fn bounds_world(&self) -> (Vec3, Vec3) {
        let hull = |pts: &[Vec3]| {
            let lo = pts.iter().fold(Vec3::repeat(f64::INFINITY), |a, p| a.inf(p));
            let hi = pts.iter().fold(Vec3::repeat(f64::NEG_INFINITY), |a, p| a.sup(p));
            (lo, hi)
        };
        match &self.traj {
            Trajectory::Spline { pos, .. } => hull(pos.ctrl()),
            Trajectory::Brake { .. } => {
                hull(&[self.sample_local(0.0).pos_world, self.sample_local(f64::MAX).pos_world])
            }
        }
    }

    /// An upper bound on the speed in the ellipsoid-scaled metric `diag(1, 1, 1/z_scale)`
    /// (m/s): the largest velocity control point.
    pub fn speed_bound(&self, z_scale: f64) -> f64 {
        let scaled = |v: &Vec3| skein_types::ellipsoidal_distance(v, z_scale);
        match &self.traj {
            Trajectory::Spline { vel, .. } => vel.ctrl().iter().map(scaled).fold(0.0, f64::max),
            Trajectory::Brake { v0, .. } => scaled(v0),
        }
    }

    /// Local time (s) of `t_ns`, clamped at 0.
    fn local_s(&self, t_ns: u64) -> f64 {
        t_ns.saturating_sub(self.t0_ns) as f64 * 1e-9
    }

    /// Duration of the plan (s); after it the plan holds its end point.
    pub fn duration_s(&self) -> f64 {
        match &self.traj {
            Trajectory::Spline { pos, .. } => pos.knots().t_end(),
            Trajectory::Brake { t_stop_s, .. } => *t_stop_s,
        }
    }

    /// End time of the plan (ns).
    pub fn end_ns(&self) -> u64 {
        self.t0_ns + s_to_ns(self.duration_s())
    }

    /// True when this plan is a braking manoeuvre (a fallback), not an optimised spline.
    pub fn is_brake(&self) -> bool {
        matches!(self.traj, Trajectory::Brake { .. })
    }

    /// Control points of the position spline, if the plan is one.
    pub fn spline(&self) -> Option<&Spline3> {
        match &self.traj {
            Trajectory::Spline { pos, .. } => Some(pos),
            Trajectory::Brake { .. } => None,
        }
    }

    /// Sample at `t_ns` (before `t0_ns`: the start; after the end: hold at rest).
    pub fn sample(&self, t_ns: u64) -> PlanSample {
        self.sample_local(self.local_s(t_ns))
    }

    /// Sample at local time `s` seconds after `t0_ns`.
    pub fn sample_local(&self, s: f64) -> PlanSample {
        let s = s.max(0.0);
        match &self.traj {
            Trajectory::Spline { pos, vel, acc } => {
                let end = pos.knots().t_end();
                if s >= end {
                    let z = Vec3::zeros();
                    return PlanSample { pos_world: pos.eval(end), vel_world: z, acc_world: z };
                }
                PlanSample { pos_world: pos.eval(s), vel_world: vel.eval(s), acc_world: acc.eval(s) }
            }
            Trajectory::Brake { p0, v0, acc, t_stop_s } => {
                let t = s.min(*t_stop_s);
                let moving = s < *t_stop_s;
                PlanSample {
                    pos_world: p0 + v0 * t + acc * (0.5 * t * t),
                    vel_world: if moving { v0 + acc * t } else { Vec3::zeros() },
                    acc_world: if moving { *acc } else { Vec3::zeros() },
                }
            }
        }
    }

    /// Position at `t_ns` (before the start: the start; after the end: the end point).
    pub fn position(&self, t_ns: u64) -> Vec3 {
        let s = self.local_s(t_ns);
        match &self.traj {
            Trajectory::Spline { pos, .. } => pos.eval(s.min(pos.knots().t_end())),
            Trajectory::Brake { .. } => self.sample_local(s).pos_world,
        }
    }

    /// Position at local time `s` (s); cheaper than a full sample.
    pub fn position_local(&self, s: f64) -> Vec3 {
        self.position_local_from(s, &mut { usize::MAX })
    }

    /// [`Self::position_local`] with a piece hint (see [`Spline3::eval_from`]): faster along
    /// ascending times.
    pub fn position_local_from(&self, s: f64, hint: &mut usize) -> Vec3 {
        match &self.traj {
            Trajectory::Spline { pos, .. } => pos.eval_from(s.max(0.0), hint),
            Trajectory::Brake { .. } => self.sample_local(s).pos_world,
        }
    }

    /// Local times (s) where the trajectory changes polynomial piece, end included.
    pub fn breakpoints_s(&self) -> Vec<f64> {
        match &self.traj {
            Trajectory::Spline { pos, .. } => pos.knots().breakpoints(),
            Trajectory::Brake { t_stop_s, .. } => vec![0.0, *t_stop_s],
        }
    }

    /// The setpoint to stream at `t_ns` (yaw held at 0). Errors only if the plan is not
    /// finite, which the controller never produces; the streamer then keeps the last one.
    pub fn setpoint(&self, t_ns: u64) -> Result<Setpoint, NonFinite> {
        let s = self.sample(t_ns);
        Setpoint::new(s.pos_world, s.vel_world, s.acc_world, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brake_stops_within_limits_and_holds() {
        let p = Plan::brake(1_000, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.5, 0.0), Vec3::new(1.0, 1.0, 1.0));
        let s0 = p.sample(1_000);
        assert_eq!(s0.vel_world, Vec3::new(1.0, 0.5, 0.0));
        assert!(s0.acc_world.x.abs() <= 1.0 + 1e-12 && s0.acc_world.y.abs() <= 1.0 + 1e-12);
        let end = p.sample(p.end_ns() + 10);
        assert_eq!(end.vel_world, Vec3::zeros());
        let later = p.sample(p.end_ns() + 1_000_000_000);
        assert!((later.pos_world - end.pos_world).norm() < 1e-12);
        // distance v^2 / (2 a) along the direction of motion
        let a = p.sample(1_000).acc_world.norm();
        let d = 1.25 / (2.0 * a);
        assert!(((end.pos_world - s0.pos_world).norm() - d).abs() < 1e-6);
    }

    #[test]
    fn plans_round_trip_through_json_bit_for_bit() {
        let k = Knots::clamped_uniform(3, 5, 1.0).unwrap();
        let ctrl = (0..5).map(|i| Vec3::new(0.1 * i as f64, 1.0 / 3.0, -2.0f64.sqrt() * i as f64)).collect();
        let plans = [
            Plan::from_spline(42, Spline3::new(k, ctrl).unwrap()).unwrap(),
            Plan::brake(7, Vec3::new(1.0, 2.0, 3.0), Vec3::new(0.3, -0.1, 0.7), Vec3::new(2.0, 2.0, 1.0))
                .with_intent(Intent { goal_world: Vec3::new(0.5, 0.25, 1.0), stuck: true, obstacle_m: None }),
            Plan::brake(9, Vec3::new(1.0, 2.0, 0.0), Vec3::zeros(), Vec3::new(2.0, 2.0, 1.0)).with_intent(Intent {
                goal_world: Vec3::new(1.0, 2.0, 0.0),
                stuck: false,
                obstacle_m: Some(0.125),
            }),
        ];
        for p in plans {
            let json = serde_json::to_string(&p).unwrap();
            let back: Plan = serde_json::from_str(&json).unwrap();
            assert_eq!(back, p, "{json}");
        }
        assert!(
            serde_json::from_str::<Plan>(r#"{"kind":"spline","t0_ns":0,"degree":3,"knots":[0,1],"ctrl":[]}"#).is_err()
        );
    }

    #[test]
    fn transfers_start_from_the_state_and_end_at_rest() {
        let from = PlanSample {
            pos_world: Vec3::new(1.0, 0.0, 1.0),
            vel_world: Vec3::new(0.4, 0.0, -0.1),
            acc_world: Vec3::new(-0.5, 0.2, 0.0),
        };
        let to = Vec3::new(1.2, 0.1, 0.02);
        let p = Plan::transfer(1_000, from, to, 3.0).unwrap();
        let s0 = p.sample(1_000);
        assert!((s0.pos_world - from.pos_world).norm() < 1e-12);
        assert!((s0.vel_world - from.vel_world).norm() < 1e-9, "{:?}", s0.vel_world);
        assert!((s0.acc_world - from.acc_world).norm() < 1e-9, "{:?}", s0.acc_world);
        let end = p.sample(p.end_ns() - 1);
        assert!((end.pos_world - to).norm() < 1e-9 && end.vel_world.norm() < 1e-6);
        assert_eq!(p.sample(p.end_ns() + 5).pos_world, to);
        // From rest: the smooth step, whose peak speed is 35/16 of the mean, at half time.
        let rest = PlanSample { vel_world: Vec3::zeros(), acc_world: Vec3::zeros(), ..from };
        let up = Plan::transfer(0, rest, from.pos_world + Vec3::new(0.0, 0.0, 1.0), 4.375).unwrap();
        let peak = up.sample(s_to_ns(4.375 / 2.0)).vel_world.z;
        assert!((peak - 0.5).abs() < 1e-9, "peak {peak}");
        let speeds = (0..=100).map(|i| up.sample(s_to_ns(4.375 * i as f64 / 100.0)).vel_world.norm());
        assert!(speeds.fold(0.0, f64::max) <= 0.5 + 1e-9);
        assert!(Plan::transfer(0, rest, Vec3::new(f64::NAN, 0.0, 0.0), 1.0).is_err());
    }

    #[test]
    fn brake_from_rest_and_from_garbage_is_finite() {
        let p = Plan::brake(0, Vec3::new(1.0, 2.0, 3.0), Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0));
        assert_eq!(p.sample(5).pos_world, Vec3::new(1.0, 2.0, 3.0));
        let p = Plan::brake(0, Vec3::new(f64::NAN, 0.0, 0.0), Vec3::new(f64::NAN, 0.0, 0.0), Vec3::new(1.0, 1.0, 1.0));
        assert!(p.setpoint(0).is_ok());
    }
}
