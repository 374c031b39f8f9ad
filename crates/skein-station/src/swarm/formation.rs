//! A formation flown by the flight loop ([`crate::formation_station`]): the formation starts
//! when every drone has finished its take-off to its slot, steps once a round, and ends with
//! the scenario; the swarm then lands as after any mission. A formation with a hole is no
//! formation: when a drone leaves it (landing, lost, stopped) while it flies, every drone lands.

use std::sync::Arc;

use skein_mpc::Outcome;
use skein_supervisor::{DroneState, Reason, Request};
use skein_types::{State, Vec3};

use super::{Swarm, round::Solved};
use crate::{
    formation_station::mission::AgentEstimate,
    observer::{EventLevel, FlightObserver},
};

/// What a formation flown through the station did.
#[derive(Debug, Clone, Default)]
pub struct FormationReport {
    /// One record of each kind per step flown (the log's `/formation` topics).
    pub records: crate::formation_log::FormationRecords,
    /// Messages between the agents.
    pub messages: skein_log::records::MessageCounters,
    /// Steps the scenario has.
    pub planned_steps: usize,
}

impl Swarm {
    /// Drone `i`'s state for the formation: the mocap estimate, else at rest where its plan is.
    fn agent_estimate(&self, i: usize, t_ns: u64) -> AgentEstimate {
        match self.mocap.estimate(i, t_ns) {
            Some(e) => {
                let (roll, pitch, yaw) = e.quat_world_body.euler_angles();
                AgentEstimate {
                    pos_world: e.state.pos_world,
                    vel_world: e.state.vel_world,
                    att_rad: Vec3::new(roll, pitch, yaw),
                }
            }
            None => AgentEstimate {
                pos_world: self.drones[i].measured(t_ns, None).pos_world,
                vel_world: Vec3::zeros(),
                att_rad: Vec3::zeros(),
            },
        }
    }

    /// The first drone that has left a formation in flight, if one has.
    fn formation_hole(&self) -> Option<usize> {
        use DroneState as S;
        self.drones
            .iter()
            .position(|d| matches!(d.sup.state(), S::Landing | S::EmergencyLanding | S::Lost | S::Stopped | S::Landed))
    }

    /// The formation's round at `t_ns`: start it once every drone flies, step it, hand each
    /// flying drone its plan; land everyone if a drone left it or a controller failed.
    pub(super) fn formation_round(&mut self, t_ns: u64, obs: &mut dyn FlightObserver) -> Vec<Solved> {
        let Some(mission) = self.formation.as_mut() else { return Vec::new() };
        if self.formation_ended || mission.finished() {
            return Vec::new();
        }
        let flying: Vec<bool> = self.drones.iter().map(|d| d.sup.state() == DroneState::Flying).collect();
        if !mission.started() {
            if !flying.iter().all(|f| *f) {
                return Vec::new();
            }
            mission.start();
            obs.on_event(t_ns, EventLevel::Info, "station", "formation flight starts");
        }
        if let Some(i) = self.formation_hole() {
            let why = format!(
                "{} left the formation ({}): landing every drone",
                self.drones[i].name,
                self.drones[i].sup.state()
            );
            self.end_formation(t_ns, i, &why, obs);
            return Vec::new();
        }
        let est: Vec<AgentEstimate> = (0..self.drones.len()).map(|i| self.agent_estimate(i, t_ns)).collect();
        let Some(mission) = self.formation.as_mut() else { return Vec::new() };
        let step = match mission.step(t_ns, &est) {
            None => return Vec::new(),
            Some(Ok(step)) => step,
            Some(Err(e)) => {
                self.end_formation(t_ns, 0, &format!("formation controllers failed: {e}; landing every drone"), obs);
                return Vec::new();
            }
        };
        obs.on_formation(mission.records());
        step.plans
            .into_iter()
            .zip(&step.outputs)
            .enumerate()
            .filter(|(i, _)| flying[*i])
            .map(|(i, (plan, out))| {
                let measured = State { pos_world: est[i].pos_world, vel_world: est[i].vel_world };
                (
                    i,
                    measured,
                    Vec::new(),
                    (Arc::new(plan), Outcome::Optimal, Vec::new(), 0.0, Vec::new()),
                    out.solve_us as f64,
                )
            })
            .collect()
    }

    /// End the formation early because of drone `i`: say why and land every drone.
    fn end_formation(&mut self, t_ns: u64, i: usize, why: &str, obs: &mut dyn FlightObserver) {
        self.formation_ended = true;
        self.event(t_ns, EventLevel::Error, i, why, obs);
        self.request_all(t_ns, Request::Land, Reason::Aborted, obs);
    }
}
