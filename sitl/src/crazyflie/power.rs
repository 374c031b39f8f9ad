//! The simulated firmware's power management and parameter store.
//!
//! Power (`pm_stm32f4.c`, `platform_defaults_cf2.h`): on battery (`pm.state` 0), no USB
//! charging; low power (3) once the voltage has stayed at or below `pm.lowVoltage` (3.2 V)
//! for more than 5 s (`PM_BAT_LOW_TIMEOUT`), back on battery when it rises above. The
//! firmware powers off after 5 s below `pm.criticalLowVoltage` in low power; that shutdown
//! is not modelled (the SITL battery stops draining at its `min_v`).
//!
//! Parameters ([`super::tables::PARAMS`]): written values are stored; where the model has
//! them they take effect: `stabilizer.stop` nonzero is an emergency stop (the supervisor's
//! `paramEmergencyStop` condition), `pm.lowVoltage` and `pm.criticalLowVoltage` move the power
//! thresholds. The others (estimator, controller, ...) are only stored: the simulated
//! estimator is perfect and there is one controller.

use skein_link::crtp::Value;

use super::{CrazyflieSim, tables::PARAMS};

/// `DEFAULT_BAT_LOW_VOLTAGE` of the Crazyflie 2.x (V).
pub const LOW_VOLTAGE_V: f64 = 3.2;
/// `DEFAULT_BAT_CRITICAL_LOW_VOLTAGE` (V).
pub const CRITICAL_LOW_VOLTAGE_V: f64 = 3.0;
/// `PM_BAT_LOW_TIMEOUT`: low for longer than this is low power (ns).
pub const LOW_TIMEOUT_NS: u64 = 5_000_000_000;

/// `PMStates` (`pm.h`), the ones the model reaches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PmState {
    /// On battery.
    Battery,
    /// Battery low for more than 5 s.
    LowPower,
}

impl PmState {
    /// Its value in `pm.state`.
    pub fn code(self) -> i8 {
        match self {
            Self::Battery => 0,
            Self::LowPower => 3,
        }
    }
}

/// The power manager's state.
#[derive(Debug, Clone)]
pub(super) struct Power {
    low_v: f64,
    /// Since when the voltage is at or below `low_v` (ns).
    low_since_ns: Option<u64>,
    state: PmState,
}

impl Default for Power {
    fn default() -> Self {
        Self { low_v: LOW_VOLTAGE_V, low_since_ns: None, state: PmState::Battery }
    }
}

impl Power {
    /// One step of `pmTask` at `t_ns` with the battery at `vbat` V.
    pub(super) fn update(&mut self, t_ns: u64, vbat: f64) {
        if vbat > self.low_v {
            self.low_since_ns = None;
        } else {
            self.low_since_ns.get_or_insert(t_ns);
        }
        let low_long = self.low_since_ns.is_some_and(|s| t_ns.saturating_sub(s) > LOW_TIMEOUT_NS);
        self.state = if low_long { PmState::LowPower } else { PmState::Battery };
    }
}

/// Why a parameter write was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ParamRefused {
    /// No parameter with this id.
    #[error("no such parameter")]
    Unknown,
    /// A read-only parameter.
    #[error("read-only")]
    ReadOnly,
    /// A value of another type.
    #[error("wrong type")]
    WrongType,
}

/// Every parameter at its boot value.
pub(super) fn boot_params() -> Vec<Value> {
    PARAMS.iter().map(|p| Value::from_f64(p.ty, p.default).unwrap_or(Value::U8(0))).collect()
}

impl CrazyflieSim {
    /// The power manager's state (`pm.state`).
    pub fn pm_state(&self) -> PmState {
        self.power.state
    }

    /// Parameter `id` (its index in [`PARAMS`]).
    pub fn param(&self, id: u16) -> Option<Value> {
        self.params.get(usize::from(id)).copied()
    }

    /// Parameter `group.name`.
    pub fn param_named(&self, full_name: &str) -> Option<Value> {
        let id = PARAMS.iter().position(|p| p.full_name() == full_name)?;
        self.params.get(id).copied()
    }

    /// Write parameter `id` at `t_ns` (a CRTP write or a set-by-name); takes effect where the
    /// model has it (see the module documentation).
    ///
    /// # Errors
    /// [`ParamRefused`]: unknown, read-only, or `value` of another type.
    pub fn set_param(&mut self, id: u16, value: Value) -> Result<(), ParamRefused> {
        let def = PARAMS.get(usize::from(id)).ok_or(ParamRefused::Unknown)?;
        if def.read_only {
            return Err(ParamRefused::ReadOnly);
        }
        if value.ty() != def.ty {
            return Err(ParamRefused::WrongType);
        }
        if let Some(slot) = self.params.get_mut(usize::from(id)) {
            *slot = value;
        }
        match (def.group, def.name) {
            ("stabilizer", "stop") if value.as_f64() != 0.0 => self.emergency_stop(),
            ("pm", "lowVoltage") => self.power.low_v = value.as_f64(),
            _ => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_types::Vec3;

    const S: u64 = 1_000_000_000;

    #[test]
    fn low_power_after_five_seconds_low() {
        let mut p = Power::default();
        p.update(0, 3.3);
        p.update(S, 3.2);
        p.update(6 * S, 3.2);
        assert_eq!(p.state, PmState::Battery, "exactly 5 s");
        p.update(6 * S + 1, 3.1);
        assert_eq!(p.state, PmState::LowPower);
        p.update(7 * S, 3.25);
        assert_eq!(p.state, PmState::Battery);
    }

    #[test]
    fn parameters_are_stored_and_some_take_effect() {
        let mut cf = CrazyflieSim::hovering(Vec3::new(0.0, 0.0, 1.0), 0, 25.0).unwrap();
        assert_eq!(cf.param_named("stabilizer.estimator"), Some(Value::U8(1)));
        let id = |name: &str| u16::try_from(PARAMS.iter().position(|p| p.full_name() == name).unwrap()).unwrap();
        cf.set_param(id("stabilizer.estimator"), Value::U8(2)).unwrap();
        assert_eq!(cf.param_named("stabilizer.estimator"), Some(Value::U8(2)));
        assert_eq!(cf.set_param(id("stabilizer.estimator"), Value::F32(2.0)), Err(ParamRefused::WrongType));
        assert_eq!(cf.set_param(id("firmware.modified"), Value::U8(1)), Err(ParamRefused::ReadOnly));
        assert_eq!(cf.set_param(999, Value::U8(1)), Err(ParamRefused::Unknown));
        cf.set_param(id("pm.lowVoltage"), Value::F32(4.2)).unwrap();
        assert_eq!(cf.power.low_v, f64::from(4.2f32));
        cf.set_param(id("stabilizer.stop"), Value::U8(1)).unwrap();
        for step in 1..5 {
            cf.step(step * 2_000_000, 0.002, &Vec3::zeros());
        }
        assert!(cf.is_locked(), "stabilizer.stop is an emergency stop");
    }
}
