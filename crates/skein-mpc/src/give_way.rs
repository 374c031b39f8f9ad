//! Giving way: a drone at (or near) its goal steps out of the path of a blocked neighbour.
//!
//! Separating planes only push apart; they never make a parked drone move out of the way of
//! one that needs to get past it. A drone far from its goal that the deadlock rule finds
//! blocked says so with its plan ([`crate::Intent::stuck`]), along with its goal. A drone
//! near its own goal whose position lies in the tube of radius `r_plan + give_way_clearance_m`
//! round the blocked neighbour's straight path ahead (from where it is to its goal, in the
//! ellipsoidal metric) aims at the nearest point outside that tube instead of its goal, for
//! as long as it stays in the tube and the neighbour was stuck within `give_way_hold_s`.
//! Once the neighbour has gone past, the path ahead no longer comes near and it returns.
//!
//! With plans that end at rest (recursively feasible, [`DmpcParams::recursive_feasibility`],
//! or the robust controller's) no drone can squeeze past another on slack, and stuck drones
//! far from their goals jam each other for good; so there a stuck drone, however far from
//! its goal, also gives way to a stuck neighbour with further to go (ties: the smaller id goes
//! first).

use skein_types::{DroneId, Vec3};

use crate::{DmpcParams, Neighbour, collision::Track};

/// Per-drone give-way state: when each neighbour was last seen stuck.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct GiveWay {
    last_stuck_ns: Vec<(DroneId, u64)>,
    active: bool,
}

impl GiveWay {
    /// The point to aim at instead of `target`, or `target` itself.
    pub fn target(
        &mut self,
        p: &DmpcParams,
        t_ns: u64,
        (me, pos): (DroneId, Vec3),
        (goal, target): (Vec3, Vec3),
        stuck: bool,
        neighbours: &[Neighbour<'_>],
    ) -> Vec3 {
        self.active = false;
        if p.give_way_hold_s <= 0.0 {
            return target;
        }
        for nb in neighbours.iter().filter(|nb| nb.id != me) {
            if nb.plan.intent().is_some_and(|i| i.stuck) {
                match self.last_stuck_ns.iter_mut().find(|(id, _)| *id == nb.id) {
                    Some(e) => e.1 = t_ns,
                    None => self.last_stuck_ns.push((nb.id, t_ns)),
                }
            }
        }
        // Plans that end at rest (recursively feasible, or the robust controller's) cannot
        // squeeze past each other on slack, so there a stuck drone, wherever it is, also gives
        // way to a stuck neighbour with further to go.
        let my_way = (goal - pos).norm();
        let by_priority = stuck && (p.recursive_feasibility || p.end_at_rest);
        if !by_priority && (stuck || my_way > p.give_way_near_m) {
            return target;
        }
        let hold_ns = (p.give_way_hold_s * 1e9) as u64;
        let scale = Vec3::new(1.0, 1.0, 1.0 / p.z_scale);
        let clearance = p.r_plan_m() + p.give_way_clearance_m;
        let y = pos.component_mul(&scale);
        let mut shift = Vec3::zeros();
        for nb in neighbours.iter().filter(|nb| nb.id != me) {
            let recent = self.last_stuck_ns.iter().any(|&(id, t)| id == nb.id && t_ns.saturating_sub(t) <= hold_ns);
            let Some(intent) = nb.plan.intent() else { continue };
            if !recent {
                continue;
            }
            let a_w = Track::of_plan(nb.plan, t_ns).position(0.0);
            let their_way = (intent.goal_world - a_w).norm();
            if their_way <= p.deadlock_dist_m {
                continue;
            }
            // Stuck ourselves, we give way only to a neighbour with further to go (ties: the
            // smaller id goes first), so that of two drones blocking each other one yields.
            let first = their_way > my_way || (their_way == my_way && nb.id < me);
            if stuck && !first {
                continue;
            }
            let (a, b) = (a_w.component_mul(&scale), intent.goal_world.component_mul(&scale));
            let ab = b - a;
            let u = (y - a).dot(&ab) / ab.norm_squared();
            if u <= 0.0 {
                continue; // behind it
            }
            let c = a + ab * u.min(1.0);
            let off = y - c;
            let dist = off.norm();
            if dist >= clearance {
                continue;
            }
            let dir = if dist > 1e-6 {
                off / dist
            } else {
                let side = ab.cross(&Vec3::z());
                if side.norm() > 1e-9 { side.normalize() } else { Vec3::x() }
            };
            shift += dir * (clearance - dist);
        }
        if shift == Vec3::zeros() {
            return target;
        }
        self.active = true;
        let shift_w = Vec3::new(shift.x, shift.y, shift.z * p.z_scale);
        let lo = p.workspace_min.add_scalar(p.workspace_margin_m);
        let hi = p.workspace_max.add_scalar(-p.workspace_margin_m);
        (pos + shift_w).zip_zip_map(&lo, &hi, |v, l, h| v.clamp(l, h))
    }

    /// True when the last call moved the target aside.
    pub fn active(&self) -> bool {
        self.active
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Intent, Plan};

    fn hold(pos: Vec3, goal: Vec3, stuck: bool) -> Plan {
        Plan::brake(0, pos, Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)).with_intent(Intent {
            goal_world: goal,
            stuck,
            obstacle_m: None,
        })
    }

    #[test]
    fn of_two_stuck_drones_the_one_with_less_way_to_go_yields_when_plans_are_feasible() {
        let p = DmpcParams { recursive_feasibility: true, n_ctrl: 8, ..DmpcParams::default() };
        // Head on, both stuck and far from their goals: a has 1.4 m to go, b 1.0 m.
        let (a, b) = (Vec3::new(-0.2, 0.0, 1.0), Vec3::new(0.2, 0.01, 1.0));
        let (goal_a, goal_b) = (Vec3::new(1.2, 0.0, 1.0), Vec3::new(-0.8, 0.0, 1.0));
        let (plan_a, plan_b) = (hold(a, goal_a, true), hold(b, goal_b, true));
        let target = |p: &DmpcParams, me: (DroneId, Vec3), goal, them: (DroneId, &Plan)| {
            let nbs = [Neighbour { id: them.0, plan: them.1 }];
            GiveWay::default().target(p, 0, me, (goal, goal), true, &nbs)
        };
        assert_eq!(target(&p, (DroneId(0), a), goal_a, (DroneId(1), &plan_b)), goal_a);
        let aside = target(&p, (DroneId(1), b), goal_b, (DroneId(0), &plan_a));
        assert!((aside.y - (p.r_plan_m() + p.give_way_clearance_m)).abs() < 1e-9, "b steps aside: {aside:?}");
        // Plans that may squeeze past on slack keep the old rule: neither yields.
        let soft = DmpcParams::default();
        assert_eq!(target(&soft, (DroneId(1), b), goal_b, (DroneId(0), &plan_a)), goal_b);
    }

    #[test]
    fn a_parked_drone_steps_out_of_a_stuck_neighbours_path_and_only_then() {
        let p = DmpcParams { give_way_hold_s: 2.0, ..DmpcParams::default() };
        let me = Vec3::new(0.0, 0.05, 1.0);
        // The neighbour sits 0.3 m behind us (-x) and wants to go 1 m past us (+x).
        let stuck = hold(Vec3::new(-0.3, 0.0, 1.0), Vec3::new(1.0, 0.0, 1.0), true);
        let mut g = GiveWay::default();
        let nbs = [Neighbour { id: DroneId(1), plan: &stuck }];
        let t = g.target(&p, 0, (DroneId(0), me), (me, me), false, &nbs);
        assert!(g.active());
        assert!((t.y - (p.r_plan_m() + p.give_way_clearance_m)).abs() < 1e-9 && (t.x - me.x).abs() < 1e-9, "{t:?}");
        // Not stuck (and never seen stuck): stay.
        let moving = hold(Vec3::new(-0.3, 0.0, 1.0), Vec3::new(1.0, 0.0, 1.0), false);
        let nbs = [Neighbour { id: DroneId(2), plan: &moving }];
        assert_eq!(GiveWay::default().target(&p, 0, (DroneId(0), me), (me, me), false, &nbs), me);
        // Seen stuck recently, now moving again: keep out of its way for the hold time.
        assert_ne!(
            g.target(
                &p,
                1_000_000_000,
                (DroneId(0), me),
                (me, me),
                false,
                &[Neighbour { id: DroneId(1), plan: &moving }]
            ),
            me
        );
        assert_eq!(
            g.target(
                &p,
                3_000_000_000,
                (DroneId(0), me),
                (me, me),
                false,
                &[Neighbour { id: DroneId(1), plan: &moving }]
            ),
            me
        );
        // Behind it, or stuck ourselves: stay.
        let ahead = hold(Vec3::new(0.3, 0.0, 1.0), Vec3::new(1.0, 0.0, 1.0), true);
        let nbs = [Neighbour { id: DroneId(3), plan: &ahead }];
        assert_eq!(GiveWay::default().target(&p, 0, (DroneId(0), me), (me, me), false, &nbs), me);
        let nbs = [Neighbour { id: DroneId(1), plan: &stuck }];
        assert_eq!(GiveWay::default().target(&p, 0, (DroneId(0), me), (me, me), true, &nbs), me);
    }
}
