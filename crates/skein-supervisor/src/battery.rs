//! Battery levels from what a drone reports: a Crazyflie its cell voltage (`pm.vbat`), a
//! PX4/ArduPilot vehicle its pack voltage and remaining charge (SYS_STATUS).

use serde::{Deserialize, Serialize};
use skein_types::checks::Checks;

use crate::ConfigError;

/// How much flight a battery has left.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BatteryLevel {
    /// The drone does not report its battery.
    #[default]
    Unknown,
    /// Enough.
    Ok,
    /// Low: take off no more; finish and land soon.
    Warning,
    /// Land now.
    Critical,
}

/// Warning and critical levels (`[safety.battery]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BatteryThresholds {
    /// Cell voltage below which the battery is low (V).
    pub warn_cell_v: f64,
    /// Cell voltage below which it is critical (V).
    pub critical_cell_v: f64,
    /// Remaining charge below which it is low (%), where the drone estimates it.
    pub warn_pct: f64,
    /// Remaining charge below which it is critical (%).
    pub critical_pct: f64,
}

impl Default for BatteryThresholds {
    fn default() -> Self {
        Self { warn_cell_v: 3.6, critical_cell_v: 3.3, warn_pct: 30.0, critical_pct: 15.0 }
    }
}

/// Nominal voltage of a full LiPo cell (V): the cell count of a pack is estimated from it.
const FULL_CELL_V: f64 = 4.35;

impl BatteryThresholds {
    /// The level of a battery at `volts` with `remaining_pct` (if reported) and `cells` cells
    /// (`None`: estimated from the voltage as `ceil(volts / 4.35 V)`, right for any LiPo
    /// pack above 3.3 V per cell). The remaining charge wins where the drone reports it.
    pub fn level(&self, volts: f64, remaining_pct: Option<f64>, cells: Option<u32>) -> BatteryLevel {
        if let Some(pct) = remaining_pct.filter(|p| p.is_finite() && (0.0..=100.0).contains(p)) {
            return self.classify(pct, self.warn_pct, self.critical_pct);
        }
        if !(volts.is_finite() && volts > 0.0) {
            return BatteryLevel::Unknown;
        }
        let cells = cells.filter(|c| *c > 0).unwrap_or_else(|| (volts / FULL_CELL_V).ceil().max(1.0) as u32);
        self.classify(volts / f64::from(cells), self.warn_cell_v, self.critical_cell_v)
    }

    fn classify(&self, v: f64, warn: f64, critical: f64) -> BatteryLevel {
        if v < critical {
            BatteryLevel::Critical
        } else if v < warn {
            BatteryLevel::Warning
        } else {
            BatteryLevel::Ok
        }
    }

    /// Check the ranges (`critical < warn`); the first problem is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let mut c = Checks::new();
        c.section("battery", |c| self.check(c));
        c.first().map_err(|p| ConfigError { key: p.key, reason: p.reason })
    }

    /// Check every key against its documented range (keys as in `battery`).
    pub fn check(&self, c: &mut Checks) {
        c.range("warn_cell_v", self.warn_cell_v, 2.5, 4.4);
        c.range("critical_cell_v", self.critical_cell_v, 2.5, 4.4);
        c.require("warn_cell_v", self.critical_cell_v < self.warn_cell_v, "must be above critical_cell_v");
        c.range("warn_pct", self.warn_pct, 0.0, 100.0);
        c.range("critical_pct", self.critical_pct, 0.0, 100.0);
        c.require("warn_pct", self.critical_pct < self.warn_pct, "must be above critical_pct");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crazyflie_cells_and_px4_packs() {
        let t = BatteryThresholds::default();
        assert_eq!(t.level(4.1, None, None), BatteryLevel::Ok);
        assert_eq!(t.level(3.5, None, None), BatteryLevel::Warning);
        assert_eq!(t.level(3.2, None, None), BatteryLevel::Critical);
        // A 4S pack: 16.4 V full, 14.0 V is 3.5 V a cell.
        assert_eq!(t.level(16.4, None, None), BatteryLevel::Ok);
        assert_eq!(t.level(14.0, None, None), BatteryLevel::Warning);
        assert_eq!(t.level(13.0, None, Some(4)), BatteryLevel::Critical);
        // The drone's own estimate wins.
        assert_eq!(t.level(16.4, Some(10.0), None), BatteryLevel::Critical);
        assert_eq!(t.level(14.0, Some(80.0), None), BatteryLevel::Ok);
        assert_eq!(t.level(f64::NAN, None, None), BatteryLevel::Unknown);
        assert_eq!(t.level(0.0, Some(f64::NAN), None), BatteryLevel::Unknown);
    }

    #[test]
    fn thresholds_must_be_ordered() {
        assert!(BatteryThresholds::default().validate().is_ok());
        let bad = BatteryThresholds { critical_cell_v: 3.7, ..BatteryThresholds::default() };
        assert_eq!(bad.validate().unwrap_err().key, "battery.warn_cell_v");
        let bad = BatteryThresholds { warn_pct: 101.0, ..BatteryThresholds::default() };
        assert_eq!(bad.validate().unwrap_err().key, "battery.warn_pct");
    }
}
