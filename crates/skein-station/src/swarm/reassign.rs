//! Online re-assignment: when the supervisor takes a drone out of its mission (lost, landing
//! for its battery, its mocap or its solver), the goals of `[mission] goals` are given out again
//! among the drones still flying their mission, from where they are, by the config's method.

use skein_supervisor::{DroneState, Reason, Transition};
use skein_types::Vec3;

use super::Swarm;
use crate::{
    assign::give_out,
    config::AUCTION_SEED,
    observer::{EventLevel, FlightObserver},
};

/// Reasons that end the mission for everyone (or are the operator's choice): no re-assignment.
fn ends_the_mission(reason: Reason) -> bool {
    matches!(
        reason,
        Reason::MissionComplete
            | Reason::MissionTimeout
            | Reason::Shutdown
            | Reason::Aborted
            | Reason::StopTimeout
            | Reason::Operator
    )
}

impl Swarm {
    /// Drone `out` made `tr`: if that takes it out of a mission with assigned goals, give the
    /// goals out again among the drones still flying it.
    pub(super) fn reassign(&mut self, out: usize, tr: &Transition, obs: &mut dyn FlightObserver) {
        let on_mission = matches!(tr.from, DroneState::TakingOff | DroneState::Flying | DroneState::Holding);
        let left = matches!(
            tr.to,
            DroneState::Landing | DroneState::EmergencyLanding | DroneState::Lost | DroneState::Stopped
        );
        let Some(outcome) = self.cfg.assignment.as_ref() else { return };
        if !(on_mission && left) || ends_the_mission(tr.reason) {
            return;
        }
        let method = outcome.method;
        let flying: Vec<usize> = (0..self.drones.len())
            .filter(|&k| {
                let state = self.drones[k].sup.state();
                k != out && matches!(state, DroneState::TakingOff | DroneState::Flying | DroneState::Holding)
            })
            .collect();
        if flying.is_empty() {
            return;
        }
        let at: Vec<Vec3> = flying.iter().map(|&k| self.position(k, tr.t_ns)).collect();
        let goals: Vec<Vec3> = self.cfg.mission.goals.iter().map(|g| Vec3::from(*g)).collect();
        let m = &self.cfg.mission;
        let seed = AUCTION_SEED ^ tr.t_ns;
        let name = self.drones[out].name.clone();
        let given = skein_assign::Costs::squared_distances(&at, &goals)
            .map_err(Into::into)
            .and_then(|costs| give_out(method, &costs, m.auction_epsilon_m2, self.cfg.bus, seed));
        let (goal_of, stats) = match given {
            Ok(g) => g,
            Err(e) => {
                let msg = format!("{name} is out ({}); its goal could not be given out again: {e}", tr.reason);
                self.event(tr.t_ns, EventLevel::Warning, out, &msg, obs);
                return;
            }
        };
        let rounds = stats.map_or(String::new(), |s| format!(", {} rounds, {} messages", s.rounds, s.messages));
        let mut changes = Vec::new();
        for (idx, (&k, g)) in flying.iter().zip(&goal_of).enumerate() {
            // A drone left without a goal keeps waiting where it waited (a spare), or waits
            // where it is.
            let current = self.cfg.drones[k].goal_world;
            let was_spare = !goals.iter().any(|q| (q - current).norm() < 1e-9);
            let goal = match g {
                Some(j) => goals[*j],
                None if was_spare => current,
                None => at[idx],
            };
            if (goal - self.cfg.drones[k].goal_world).norm() > 1e-9 {
                self.cfg.drones[k].goal_world = goal;
                self.pending_goals.push((k, goal));
                obs.on_goal(tr.t_ns, k, Some(goal));
                let which = g.map_or("no goal: waits where it is".into(), |j| format!("goal {j}"));
                changes.push(format!(
                    "{} takes {which} ({:.2}, {:.2}, {:.2})",
                    self.drones[k].name, goal.x, goal.y, goal.z
                ));
            }
        }
        // Judged no more on arrival only if somebody took its goal over.
        let its_goal = self.cfg.drones[out].goal_world;
        if flying.iter().any(|&k| (self.cfg.drones[k].goal_world - its_goal).norm() < 1e-9) {
            obs.on_goal(tr.t_ns, out, None);
        }
        let what = if changes.is_empty() { "nobody's goal changes".to_string() } else { changes.join("; ") };
        let msg = format!("{name} is out ({}): goals given out again by {method}{rounds}: {what}", tr.reason);
        self.event(tr.t_ns, EventLevel::Warning, out, &msg, obs);
    }

    /// Where drone `k` is at `t_ns`: its estimate, else its plan, else its goal.
    fn position(&self, k: usize, t_ns: u64) -> Vec3 {
        self.mocap
            .estimate(k, t_ns)
            .map(|e| e.state.pos_world)
            .or_else(|| self.drones[k].plan.as_ref().map(|p| p.sample(t_ns).pos_world))
            .unwrap_or(self.cfg.drones[k].goal_world)
    }
}
