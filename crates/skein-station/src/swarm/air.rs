//! Flights that start in the air (SITL benchmarks): no preflight, no take-off; wait for the
//! mocap, arm, and stream hovers until every link is ready.

use skein_link::Command;
use skein_types::{Setpoint, s_to_ns};

use super::{FlightError, FlightReport, LINK_WAIT_S, MOCAP_WAIT_S, Swarm};
use crate::observer::FlightObserver;

impl Swarm {
    /// Flights that start in the air: poll mocap until every rigid body has been seen.
    pub(super) async fn wait_for_mocap(&mut self) -> Result<u64, FlightError> {
        let start = self.clock.now_ns();
        let mut scratch = FlightReport::default();
        loop {
            let now = self.clock.now_ns();
            self.ingest_mocap(now, &mut scratch);
            if let Some(e) = self.mocap.failed.clone() {
                return Err(FlightError::Mocap(e));
            }
            let missing: Vec<String> = (0..self.drones.len())
                .filter(|&i| self.mocap.estimate(i, now).is_none())
                .map(|i| self.cfg.drones[i].rigid_body.to_string())
                .collect();
            if missing.is_empty() {
                return Ok(now);
            }
            if now - start > s_to_ns(MOCAP_WAIT_S) {
                return Err(FlightError::NoMocap(missing, MOCAP_WAIT_S));
            }
            self.clock.sleep_until(now + 10_000_000).await;
        }
    }

    /// Flights that start in the air: arm, and stream hover setpoints where each drone is
    /// until every link is ready (a PX4 engages offboard only under a setpoint stream).
    pub(super) async fn wait_for_links(&mut self, obs: &mut dyn FlightObserver) -> Result<u64, FlightError> {
        let start = self.clock.now_ns();
        let tick_ns = s_to_ns(1.0 / self.cfg.link.setpoint_rate_hz);
        let mut scratch = FlightReport::default();
        for d in &mut self.drones {
            if let Err(e) = d.link.send(start, &Command::Arm) {
                tracing::warn!(drone = %d.name, error = %e, "arm not sent");
            }
        }
        let mut t = start;
        loop {
            self.poll_links(t, &mut scratch, obs);
            let waiting = self.links_not_ready();
            if waiting.is_empty() {
                return Ok(t);
            }
            if self.drones.iter().any(|d| d.link.failure().is_some()) || t - start > s_to_ns(LINK_WAIT_S) {
                return Err(FlightError::LinksNotReady(waiting, LINK_WAIT_S));
            }
            self.ingest_mocap(t, &mut scratch);
            for i in 0..self.drones.len() {
                let pos = self.mocap.estimate(i, t).map_or(self.cfg.drones[i].start_world, |e| e.state.pos_world);
                if let Ok(sp) = Setpoint::hover(pos) {
                    let d = &mut self.drones[i];
                    if let Err(e) = d.link.send(t, &Command::Setpoint(sp)) {
                        tracing::warn!(drone = %d.name, error = %e, "hold setpoint not sent");
                    }
                }
            }
            t += tick_ns;
            self.clock.sleep_until(t).await;
        }
    }
}
