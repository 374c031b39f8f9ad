//! The swarm-level lifecycle after each round: take-off together, the mission's end, landing
//! everything when the station has to give up.

use skein_supervisor::{DroneState, Reason, Request};
use skein_types::s_to_ns;

use super::{FlightReport, LANDING_BUDGET_S, Swarm};
use crate::{
    config::StartOn,
    observer::{EventLevel, FlightObserver},
};

impl Swarm {
    /// The swarm-level lifecycle after a round ending at `t_ns`: take-off once every link is
    /// ready, landing at the mission's end. Returns true when the flight is over.
    pub(super) fn mission_step(
        &mut self,
        t0: u64,
        t_ns: u64,
        settled: bool,
        report: &mut FlightReport,
        obs: &mut dyn FlightObserver,
    ) -> bool {
        let states: Vec<DroneState> = self.drones.iter().map(|d| d.sup.state()).collect();
        let max_ns = s_to_ns(self.cfg.mission.max_time_s);
        if self.cfg.fly.start == StartOn::Air {
            report.completed |= settled;
            if self.mocap.failed.is_some() || states.iter().all(|s| !s.airborne() || *s == DroneState::Lost) {
                report.mission_end_ns.get_or_insert(t_ns);
                return states.iter().all(|s| matches!(s, DroneState::Stopped | DroneState::Lost));
            }
            let moving =
                states.iter().any(|s| !matches!(s, DroneState::Flying | DroneState::Stopped | DroneState::Lost));
            if (settled && !moving) || t_ns >= t0 + max_ns {
                report.mission_end_ns = Some(t_ns);
                return true;
            }
            return false;
        }
        let grounded = |s: &DroneState| matches!(s, DroneState::Landed | DroneState::Stopped);
        if report.takeoff_ns.is_none() && states.contains(&DroneState::Armed) && states.iter().any(grounded) {
            // A drone that will not fly (its link failed or is compromised) while the others
            // wait to take off together: nobody takes off.
            let out: Vec<String> = (0..states.len())
                .filter(|&i| grounded(&states[i]))
                .map(|i| format!("{} ({})", self.drones[i].name, self.drones[i].sup.reason()))
                .collect();
            self.abort(t_ns, format!("drones that will not fly: {}", out.join(", ")), report, obs);
        }
        if report.takeoff_ns.is_none() && states.iter().all(|s| *s == DroneState::Armed) {
            if self.drones.iter().all(|d| d.link.ready()) {
                report.takeoff_ns = Some(t_ns);
                self.request_all(t_ns, Request::Takeoff, Reason::Takeoff, obs);
            } else if t_ns - t0 >= s_to_ns(self.cfg.fly.engage_timeout_s)
                || self.drones.iter().any(|d| d.link.failure().is_some())
            {
                let waiting = self.links_not_ready();
                self.abort(
                    t_ns,
                    format!("links not ready within {} s: {}", self.cfg.fly.engage_timeout_s, waiting.join(", ")),
                    report,
                    obs,
                );
            }
        }
        if let Some(why) = self.mocap.failed.clone() {
            self.abort(t_ns, format!("mocap source failed: {why}"), report, obs);
        }
        let taken_off = report.takeoff_ns;
        let climbing = states.iter().any(|s| matches!(s, DroneState::Armed | DroneState::TakingOff));
        if taken_off.is_some() && report.mission_start_ns.is_none() && !climbing {
            let done =
                self.transitions.iter().filter(|(_, t)| t.reason == Reason::TakeoffComplete).map(|(_, t)| t.t_ns);
            report.mission_start_ns = Some(done.max().unwrap_or(t_ns));
        }
        if report.mission_end_ns.is_none()
            && let Some(t_up) = taken_off
        {
            let flying = states.contains(&DroneState::Flying);
            if settled && flying && !climbing {
                report.completed = true;
                report.mission_end_ns = Some(t_ns);
                self.request_all(t_ns, Request::Land, Reason::MissionComplete, obs);
            } else if t_ns >= t_up + max_ns {
                report.mission_end_ns = Some(t_ns);
                self.request_all(t_ns, Request::Land, Reason::MissionTimeout, obs);
            }
        }
        if taken_off.is_some_and(|t| t_ns >= t + max_ns + s_to_ns(LANDING_BUDGET_S)) {
            self.request_all(t_ns, Request::EmergencyStop, Reason::StopTimeout, obs);
        }
        let states: Vec<DroneState> = self.drones.iter().map(|d| d.sup.state()).collect();
        states.iter().all(|s| matches!(s, DroneState::Stopped | DroneState::Lost))
    }

    /// Bring the swarm down because of `why` (once): land everything that flies.
    fn abort(&mut self, t_ns: u64, why: String, report: &mut FlightReport, obs: &mut dyn FlightObserver) {
        if report.aborted.is_some() {
            return;
        }
        obs.on_event(t_ns, EventLevel::Error, "station", &format!("{why}: landing every drone"));
        report.aborted = Some(why);
        report.mission_end_ns.get_or_insert(t_ns);
        self.request_all(t_ns, Request::Land, Reason::Aborted, obs);
    }

    /// Every drone flying its mission is within tolerance of its goal, and its plan has come
    /// to rest there (the plan's velocity, not the estimate's: with many drones, one noisy
    /// velocity estimate over the threshold would otherwise keep resetting the settle timer).
    pub(super) fn all_arrived(&self, t_ns: u64) -> bool {
        let m = &self.cfg.mission;
        let flying: Vec<usize> =
            (0..self.drones.len()).filter(|&i| self.drones[i].sup.state() == DroneState::Flying).collect();
        !flying.is_empty()
            && flying.iter().all(|&i| {
                let goal = self.cfg.drones[i].goal_world;
                let near =
                    self.mocap.estimate(i, t_ns).is_some_and(|e| (e.state.pos_world - goal).norm() < m.goal_tol_m);
                let plan = self.drones[i].plan.as_ref();
                near && plan.is_some_and(|p| p.sample(t_ns).vel_world.norm() < m.goal_vel_tol_mps)
            })
    }

    /// Drones whose link is not ready, with the link's reason where it has one.
    pub(super) fn links_not_ready(&self) -> Vec<String> {
        self.drones
            .iter()
            .filter(|d| !d.link.ready())
            .map(|d| d.link.failure().map_or_else(|| d.name.clone(), |why| format!("{}: {why}", d.name)))
            .collect()
    }
}
