//! Preflight: before any motor spins, check that the world matches the config.
//!
//! For `fly.preflight_s` (and up to 2 s more while a link or a rigid body is still missing)
//! the station reads the mocap and the links without sending a setpoint. Then every drone
//! must: have a link that answered (a Crazyflie acks, a MAVLink vehicle sends its heartbeat)
//! and did not fail; have its rigid body tracked at no less than `fly.mocap_rate_min` of
//! `mocap.rate_hz`; sit within `fly.start_tol_m` of its `start` in x and y and within
//! `fly.floor_tol_m` of the floor (a wrong `mocap.up` or a swapped body fails here); be at
//! least r_min from every other drone; and report a battery above its warning level, where it
//! reports one. Each failure names the drone and the check.

use std::fmt;

use skein_supervisor::{BatteryLevel, Reason, Request};
use skein_types::{Vec3, s_to_ns};

use super::{FlightError, FlightReport, Swarm};
use crate::observer::{EventLevel, FlightObserver};

/// Extra time preflight waits for a missing link or body (s).
const PREFLIGHT_GRACE_S: f64 = 2.0;
/// How often preflight reads mocap and links (ns).
const PREFLIGHT_POLL_NS: u64 = 10_000_000;

/// One failed preflight check.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PreflightFailure {
    /// The drone.
    pub drone: String,
    /// The check: `link`, `mocap`, `position`, `floor`, `separation` or `battery`.
    pub check: &'static str,
    /// What was found.
    pub detail: String,
}

impl fmt::Display for PreflightFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}: {}", self.drone, self.check, self.detail)
    }
}

fn xyz(v: Vec3) -> String {
    format!("({:.3}, {:.3}, {:.3})", v.x, v.y, v.z)
}

impl Swarm {
    /// Watch, then check; returns the time the flight starts.
    pub(super) async fn preflight(&mut self, obs: &mut dyn FlightObserver) -> Result<u64, FlightError> {
        let start = self.clock.now_ns();
        let window_ns = s_to_ns(self.cfg.fly.preflight_s);
        let mut scratch = FlightReport::default();
        let accepted0: Vec<u64> = (0..self.drones.len()).map(|i| self.mocap.counters(i).accepted).collect();
        let mut t = start;
        loop {
            self.clock.sleep_until(t).await;
            self.ingest_mocap(t, &mut scratch);
            self.poll_links(t, &mut scratch, obs);
            if self.cancelled() {
                return Err(FlightError::Cancelled);
            }
            let elapsed = t - start;
            let complete =
                (0..self.drones.len()).all(|i| self.drones[i].ever_heard() && self.mocap.estimate(i, t).is_some());
            if elapsed >= window_ns && (complete || elapsed >= window_ns + s_to_ns(PREFLIGHT_GRACE_S)) {
                break;
            }
            t += PREFLIGHT_POLL_NS;
        }
        let window_s = (t - start) as f64 * 1e-9;
        let failures = self.preflight_failures(t, window_s, &accepted0);
        for f in &failures {
            obs.on_event(t, EventLevel::Error, &f.drone, &format!("preflight: {}: {}", f.check, f.detail));
        }
        if !failures.is_empty() {
            return Err(FlightError::Preflight(failures));
        }
        for i in 0..self.drones.len() {
            if let Some(e) = self.mocap.estimate(i, t) {
                self.drones[i].sup.set_ground_z_m(e.state.pos_world.z);
            }
        }
        obs.on_event(t, EventLevel::Info, "station", "preflight passed");
        Ok(t)
    }

    /// Whether an operator (or Ctrl-C) asked to stop before anything spun.
    fn cancelled(&mut self) -> bool {
        let Some(rx) = self.commands.as_ref() else { return false };
        rx.try_iter()
            .any(|c| matches!(c.request, Request::Land | Request::EmergencyStop) || c.reason == Reason::Shutdown)
    }

    fn preflight_failures(&self, t: u64, window_s: f64, accepted0: &[u64]) -> Vec<PreflightFailure> {
        let mut out = Vec::new();
        let fail = |out: &mut Vec<PreflightFailure>, i: usize, check, detail: String| {
            out.push(PreflightFailure { drone: self.drones[i].name.clone(), check, detail });
        };
        let fly = &self.cfg.fly;
        for (i, (d, c)) in self.drones.iter().zip(&self.cfg.drones).enumerate() {
            if let Some(why) = d.link.failure() {
                fail(&mut out, i, "link", why);
            } else if let Some(why) = d.link.compromised() {
                fail(&mut out, i, "link", format!("compromised: {why}"));
            } else if !d.ever_heard() {
                fail(&mut out, i, "link", format!("no answer from {} in {window_s:.1} s", c.uri));
            }
            let Some(est) = self.mocap.estimate(i, t) else {
                let seen: Vec<&str> = self.mocap.seen_names.iter().map(|n| n.as_ref()).collect();
                let has = if seen.is_empty() { "no rigid body at all".to_string() } else { seen.join(", ") };
                fail(
                    &mut out,
                    i,
                    "mocap",
                    format!("rigid body `{}` is not in the stream (it has: {has})", c.rigid_body),
                );
                continue;
            };
            let rate_hz = (self.mocap.counters(i).accepted - accepted0[i]) as f64 / window_s;
            let need_hz = fly.mocap_rate_min * self.cfg.mocap.rate_hz;
            if rate_hz < need_hz {
                let detail = format!("rigid body `{}` tracked at {rate_hz:.0} Hz, needs {need_hz:.0} Hz", c.rigid_body);
                fail(&mut out, i, "mocap", detail);
            }
            let p = est.state.pos_world;
            let off = ((p.x - c.start_world.x).powi(2) + (p.y - c.start_world.y).powi(2)).sqrt();
            if off > fly.start_tol_m {
                let near = self.cfg.drones.iter().enumerate().find(|(j, o)| {
                    *j != i
                        && ((p.x - o.start_world.x).powi(2) + (p.y - o.start_world.y).powi(2)).sqrt() <= fly.start_tol_m
                });
                let hint =
                    near.map_or(String::new(), |(_, o)| format!(", where {} should be: swapped bodies?", o.name));
                let detail = format!(
                    "rigid body `{}` is at {}, {off:.2} m from its start {} in x/y (tolerance {} m){hint}",
                    c.rigid_body,
                    xyz(p),
                    xyz(c.start_world),
                    fly.start_tol_m
                );
                fail(&mut out, i, "position", detail);
            }
            if (p.z - fly.floor_z_m).abs() > fly.floor_tol_m {
                let detail = format!(
                    "rigid body `{}` is at height {:.3} m, not on the floor (z = {} m within {} m): a wrong `mocap.up`?",
                    c.rigid_body, p.z, fly.floor_z_m, fly.floor_tol_m
                );
                fail(&mut out, i, "floor", detail);
            }
            for j in i + 1..self.drones.len() {
                let Some(other) = self.mocap.estimate(j, t) else { continue };
                let dist = skein_types::ellipsoidal_distance(&(p - other.state.pos_world), self.cfg.mpc.z_scale);
                if dist < self.cfg.mpc.r_min_m {
                    let detail =
                        format!("only {dist:.3} m from {} (r_min {} m)", self.drones[j].name, self.cfg.mpc.r_min_m);
                    fail(&mut out, i, "separation", detail);
                }
            }
            if matches!(d.battery_level, BatteryLevel::Warning | BatteryLevel::Critical) {
                let (v, pct) = d.battery.unwrap_or((f64::NAN, None));
                let pct = pct.map_or(String::new(), |p| format!(", {p:.0} %"));
                fail(&mut out, i, "battery", format!("{v:.2} V{pct}: below the warning level"));
            }
        }
        out
    }
}
