//! `[safety]`: the thresholds of the safety ladder.

use serde::{Deserialize, Serialize};
use skein_types::checks::Checks;

use crate::BatteryThresholds;

/// Thresholds of the safety ladder (`[safety]` in a config); every key has a default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Mocap older than this (s) holds the drone on its plan ...
    pub mocap_hold_s: f64,
    /// ... and this old (s) lands it in place, blind.
    pub mocap_land_s: f64,
    /// An estimate faster than this (m/s) is not physical: treated as mocap loss.
    pub estimate_speed_max_mps: f64,
    /// A link silent this long (s) marks the drone lost.
    pub link_timeout_s: f64,
    /// Leaving the workspace by more than this (m) lands the drone (the floor counts as the
    /// workspace's lower side while taking off and landing).
    pub geofence_margin_m: f64,
    /// Leaving it by more than this (m) stops the motors.
    pub hard_fence_margin_m: f64,
    /// Failed controller rounds in a row that hold the drone ...
    pub solver_hold_rounds: u32,
    /// ... and the hold time (s) after which it lands.
    pub solver_land_s: f64,
    /// A take-off is done within this distance (m) of its target once its time is up ...
    pub takeoff_tol_m: f64,
    /// ... and has this long (s) beyond its planned duration before the drone lands instead.
    pub takeoff_timeout_s: f64,
    /// Below this height (m) above its ground and ...
    pub touchdown_height_m: f64,
    /// ... slower than this (m/s), a landing drone is down.
    pub touchdown_speed_mps: f64,
    /// A landing gets this long (s) beyond its planned duration before the drone counts as
    /// down anyway (blind landings always take it).
    pub landing_time_limit_s: f64,
    /// A normal motor stop must be confirmed within this (s), or the motors are cut.
    pub stop_timeout_s: f64,
    /// Battery warning and critical levels.
    pub battery: BatteryThresholds,
    /// Neighbours keep this much more room (m) round a lost drone ...
    pub lost_margin_m: f64,
    /// ... and round any drone whose estimate is old, `a t^2 / 2` with this `a` (m/s^2) ...
    pub drift_accel_mps2: f64,
    /// ... up to this much (m).
    pub drift_radius_max_m: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            mocap_hold_s: 0.1,
            mocap_land_s: 0.5,
            estimate_speed_max_mps: 4.0,
            link_timeout_s: 0.25,
            geofence_margin_m: 0.3,
            hard_fence_margin_m: 1.0,
            solver_hold_rounds: 3,
            solver_land_s: 1.0,
            takeoff_tol_m: 0.15,
            takeoff_timeout_s: 3.0,
            touchdown_height_m: 0.03,
            touchdown_speed_mps: 0.1,
            landing_time_limit_s: 2.0,
            stop_timeout_s: 3.0,
            battery: BatteryThresholds::default(),
            lost_margin_m: 0.1,
            drift_accel_mps2: 0.3,
            drift_radius_max_m: 1.0,
        }
    }
}

/// A `[safety]` key out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct ConfigError {
    /// The key (`mocap_land_s`).
    pub key: String,
    /// Why.
    pub reason: String,
}

impl SafetyConfig {
    /// Check every key's documented range; the first problem is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let mut c = Checks::new();
        self.check(&mut c);
        c.first().map_err(|p| ConfigError { key: p.key, reason: p.reason })
    }

    /// Check every key against its documented range (keys as in `[safety]`).
    pub fn check(&self, c: &mut Checks) {
        c.range("mocap_hold_s", self.mocap_hold_s, 0.01, 5.0);
        c.range("mocap_land_s", self.mocap_land_s, 0.01, 10.0);
        c.require("mocap_land_s", self.mocap_land_s >= self.mocap_hold_s, "must be >= mocap_hold_s");
        c.range("estimate_speed_max_mps", self.estimate_speed_max_mps, 0.5, 50.0);
        c.range("link_timeout_s", self.link_timeout_s, 0.05, 10.0);
        c.range("geofence_margin_m", self.geofence_margin_m, 0.0, 10.0);
        c.range("hard_fence_margin_m", self.hard_fence_margin_m, 0.0, 20.0);
        let fences = self.hard_fence_margin_m >= self.geofence_margin_m;
        c.require("hard_fence_margin_m", fences, "must be >= geofence_margin_m");
        c.count("solver_hold_rounds", u64::from(self.solver_hold_rounds), 1, 1000);
        c.range("solver_land_s", self.solver_land_s, 0.0, 60.0);
        c.range("takeoff_tol_m", self.takeoff_tol_m, 0.01, 2.0);
        c.range("takeoff_timeout_s", self.takeoff_timeout_s, 0.0, 60.0);
        c.range("touchdown_height_m", self.touchdown_height_m, 0.0, 1.0);
        c.range("touchdown_speed_mps", self.touchdown_speed_mps, 0.0, 2.0);
        c.range("landing_time_limit_s", self.landing_time_limit_s, 0.0, 60.0);
        c.range("stop_timeout_s", self.stop_timeout_s, 0.1, 60.0);
        c.range("lost_margin_m", self.lost_margin_m, 0.0, 5.0);
        c.range("drift_accel_mps2", self.drift_accel_mps2, 0.0, 20.0);
        c.range("drift_radius_max_m", self.drift_radius_max_m, 0.0, 10.0);
        c.section("battery", |c| self.battery.check(c));
    }
}
