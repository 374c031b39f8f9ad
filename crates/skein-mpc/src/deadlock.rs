//! Deadlock resolution: the right-hand rule applied to the goal.
//!
//! Separating planes keep drones apart but can hold a drone still in front of another (or
//! behind one parked on its way), far from its goal. When a drone has been slow, away from
//! its goal and constrained by a neighbour for `deadlock_rounds` rounds, it aims at a point
//! beside its goal, to the right of its line of travel, for twice that many rounds: it
//! slides round the blocker, as two people meeting in a corridor both step to their right.

use skein_types::{State, Vec3};

use crate::DmpcParams;

/// Per-drone deadlock state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Deadlock {
    blocked_rounds: u32,
    detour_rounds: u32,
    blocked: bool,
}

impl Deadlock {
    /// The point to track this round, given the state, the goal and whether any collision
    /// constraint is active.
    pub fn target(&mut self, p: &DmpcParams, x0: &State, goal: Vec3, constrained: bool) -> Vec3 {
        let to_goal = goal - x0.pos_world;
        let blocked = constrained && x0.vel_world.norm() < p.deadlock_speed_mps && to_goal.norm() > p.deadlock_dist_m;
        self.blocked = blocked;
        self.blocked_rounds = if blocked { self.blocked_rounds + 1 } else { 0 };
        if self.blocked_rounds >= p.deadlock_rounds {
            self.detour_rounds = 2 * p.deadlock_rounds;
            self.blocked_rounds = 0;
        }
        if self.detour_rounds == 0 || p.deadlock_rounds == 0 {
            return goal;
        }
        self.detour_rounds -= 1;
        let horiz = Vec3::new(to_goal.x, to_goal.y, 0.0);
        let right = if horiz.norm() > 1e-3 { Vec3::new(horiz.y, -horiz.x, 0.0) / horiz.norm() } else { Vec3::x() };
        goal + right * p.deadlock_offset_m.min(to_goal.norm())
    }

    /// True when blocked in the last round or detouring: the drone needs room.
    pub fn stuck(&self) -> bool {
        self.blocked || self.detour_rounds > 0
    }

    /// True while detouring.
    pub fn detouring(&self) -> bool {
        self.detour_rounds > 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detours_to_the_right_after_being_blocked() {
        let p = DmpcParams::default();
        let mut d = Deadlock::default();
        let x0 = State::at_rest(Vec3::zeros());
        let goal = Vec3::new(2.0, 0.0, 0.0);
        for _ in 1..p.deadlock_rounds {
            assert_eq!(d.target(&p, &x0, goal, true), goal);
        }
        let t = d.target(&p, &x0, goal, true);
        assert!(t.y < -0.1 && (t.x - 2.0).abs() < 1e-12, "heading +x, right is -y: {t:?}");
        assert!(d.detouring());
        for _ in 0..2 * p.deadlock_rounds {
            d.target(&p, &x0, goal, false);
        }
        assert_eq!(d.target(&p, &x0, goal, false), goal);
    }

    #[test]
    fn no_detour_when_free_or_moving() {
        let p = DmpcParams::default();
        let mut d = Deadlock::default();
        let moving = State { pos_world: Vec3::zeros(), vel_world: Vec3::new(0.5, 0.0, 0.0) };
        for _ in 0..3 * p.deadlock_rounds {
            assert_eq!(d.target(&p, &moving, Vec3::new(2.0, 0.0, 0.0), true), Vec3::new(2.0, 0.0, 0.0));
            assert_eq!(
                d.target(&p, &State::at_rest(Vec3::zeros()), Vec3::new(2.0, 0.0, 0.0), false),
                Vec3::new(2.0, 0.0, 0.0)
            );
        }
    }
}
