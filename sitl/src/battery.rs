//! Simulated batteries: one cell's voltage drains while the motors produce thrust.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// PX4's empty cell voltage (`BAT1_V_EMPTY` default, `battery_params.c`, V).
pub const PX4_V_EMPTY: f64 = 3.5;
/// PX4's full cell voltage (`BAT1_V_CHARGED` default, V).
pub const PX4_V_CHARGED: f64 = 4.05;

/// The simulated batteries (`[sitl.battery]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BatterySim {
    /// Cell voltage at the start (V).
    pub start_v: f64,
    /// Cell voltage lost per second of thrust (V/s).
    pub drain_v_per_s: f64,
    /// The voltage stops falling here (V).
    pub min_v: f64,
    /// Start voltages of single drones, by rigid-body name (V), e.g. `{ cf3 = 3.45 }`.
    pub start_v_by_body: BTreeMap<String, f64>,
}

impl Default for BatterySim {
    fn default() -> Self {
        // About 7 minutes of flight from 4.15 V to 3.1 V, as a Crazyflie 2.1's 250 mAh cell.
        Self { start_v: 4.15, drain_v_per_s: 0.0025, min_v: 3.0, start_v_by_body: BTreeMap::new() }
    }
}

impl BatterySim {
    /// Check the settings; the first problem is returned, naming its key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let mut c = skein_types::checks::Checks::new();
        self.check(&mut c);
        c.first().map_err(|p| (p.key, p.reason))
    }

    /// Check every key against its documented range (keys as in `[sitl.battery]`).
    pub fn check(&self, c: &mut skein_types::checks::Checks) {
        c.range("min_v", self.min_v, 2.5, 4.2);
        c.range("start_v", self.start_v, 2.5, 4.4);
        c.require("start_v", self.start_v >= self.min_v, "must be >= min_v");
        c.range("drain_v_per_s", self.drain_v_per_s, 0.0, 1.0);
        for (body, v) in &self.start_v_by_body {
            let key = format!("start_v_by_body.{body}");
            c.range(&key, *v, 2.5, 4.4);
            c.require(&key, *v >= self.min_v, "must be >= min_v");
        }
    }

    /// The battery of the drone with rigid body `body`.
    pub fn battery(&self, body: &str) -> Battery {
        let cell_v = self.start_v_by_body.get(body).copied().unwrap_or(self.start_v);
        Battery { cell_v, drain_v_per_s: self.drain_v_per_s, min_v: self.min_v }
    }
}

/// One drone's battery.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Battery {
    cell_v: f64,
    drain_v_per_s: f64,
    min_v: f64,
}

impl Default for Battery {
    fn default() -> Self {
        BatterySim::default().battery("")
    }
}

impl Battery {
    /// Cell voltage now (V).
    pub fn cell_v(&self) -> f64 {
        self.cell_v
    }

    /// The motors produced thrust for `dt_s`.
    pub fn drain(&mut self, dt_s: f64) {
        self.cell_v = (self.cell_v - self.drain_v_per_s * dt_s).max(self.min_v);
    }
}

/// PX4's voltage-based charge estimate (%): linear in the cell voltage between `BAT1_V_EMPTY`
/// (0 %) and `BAT1_V_CHARGED` (100 %), clamped.
pub fn remaining_pct(cell_v: f64) -> f64 {
    ((cell_v - PX4_V_EMPTY) / (PX4_V_CHARGED - PX4_V_EMPTY) * 100.0).clamp(0.0, 100.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drains_with_thrust_time_down_to_the_floor_and_overrides_apply() {
        let sim = BatterySim { start_v_by_body: [("cf3".to_string(), 3.45)].into(), ..BatterySim::default() };
        let mut b = sim.battery("cf1");
        b.drain(100.0);
        assert!((b.cell_v() - 3.9).abs() < 1e-12, "{}", b.cell_v());
        b.drain(1000.0);
        assert_eq!(b.cell_v(), 3.0);
        assert_eq!(sim.battery("cf3").cell_v(), 3.45);
    }

    #[test]
    fn remaining_follows_px4s_linear_curve() {
        assert_eq!(remaining_pct(4.15), 100.0);
        assert!((remaining_pct(3.775) - 50.0).abs() < 1e-9);
        assert_eq!(remaining_pct(3.2), 0.0);
    }

    #[test]
    fn bad_settings_name_their_key() {
        let bad = BatterySim { drain_v_per_s: -1.0, ..BatterySim::default() };
        assert_eq!(bad.validate().unwrap_err().0, "drain_v_per_s");
        let bad = BatterySim { start_v_by_body: [("cf2".to_string(), 9.0)].into(), ..BatterySim::default() };
        assert_eq!(bad.validate().unwrap_err().0, "start_v_by_body.cf2");
        assert!(BatterySim::default().validate().is_ok());
    }
}
