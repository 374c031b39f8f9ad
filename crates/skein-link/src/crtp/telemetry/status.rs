//! What the status block's values mean (`pm_stm32f4.c` `PMStates`; `supervisor.c` the
//! `supervisor.info` bitfield), and which changes are worth a [`Telemetry::Text`].

use crate::Telemetry;

/// `supervisor.info` bit 1: the system is armed.
pub const INFO_ARMED: u16 = 1 << 1;
/// `supervisor.info` bit 4: the supervisor thinks the drone is flying (thrust above idle
/// within the last 2 s).
pub const INFO_FLYING: u16 = 1 << 4;
/// `supervisor.info` bit 5: tumbled (upside down).
pub const INFO_TUMBLED: u16 = 1 << 5;
/// `supervisor.info` bit 6: locked, must be restarted.
pub const INFO_LOCKED: u16 = 1 << 6;
/// `supervisor.info` bit 7: crashed.
pub const INFO_CRASHED: u16 = 1 << 7;

/// Severity of a [`Telemetry::Text`] (MAVLink's scale).
pub(super) mod severity {
    /// Action needed at once.
    pub const CRITICAL: u8 = 2;
    /// An error.
    pub const ERROR: u8 = 3;
    /// A warning.
    pub const WARNING: u8 = 4;
    /// Worth noting.
    pub const NOTICE: u8 = 5;
    /// Informational.
    pub const INFO: u8 = 6;
}

/// Rising bits of `supervisor.info` that are told, with their severity and text.
const INFO_NEWS: [(u16, &str); 3] = [
    (INFO_TUMBLED, "supervisor: tumbled"),
    (INFO_LOCKED, "supervisor: locked (emergency stop or watchdog; restart the drone)"),
    (INFO_CRASHED, "supervisor: crashed"),
];

/// The last status seen, to report changes.
#[derive(Debug, Default)]
pub(super) struct StatusTracker {
    pm_state: Option<i64>,
    info: Option<u16>,
}

/// What `pm.state` = `state` is called, and how serious entering it is.
fn pm_news(state: i64) -> (&'static str, u8) {
    match state {
        0 => ("on battery", severity::INFO),
        1 => ("charging", severity::NOTICE),
        2 => ("charged", severity::NOTICE),
        3 => ("low power: land now", severity::WARNING),
        4 => ("shutting down", severity::CRITICAL),
        _ => ("in an unknown state", severity::WARNING),
    }
}

impl StatusTracker {
    /// A `pm.state` sample: a text when it changes (and at the first sample unless it is
    /// "on battery").
    pub(super) fn pm_state(&mut self, t_ns: u64, value: f64, out: &mut Vec<Telemetry>) {
        #[allow(clippy::cast_possible_truncation)] // an int8 log variable
        let state = value as i64;
        let before = self.pm_state.replace(state);
        if before == Some(state) || (before.is_none() && state == 0) {
            return;
        }
        let (what, severity) = pm_news(state);
        out.push(Telemetry::Text { t_ns, severity, text: format!("power: {what} (pm.state {state})") });
    }

    /// A `supervisor.info` sample: [`Telemetry::Status`] when the armed bit (or, with
    /// `report_landed`, the flying bit) changes, a text when tumbled, locked or crashed is set.
    pub(super) fn info(&mut self, t_ns: u64, value: f64, report_landed: bool, out: &mut Vec<Telemetry>) {
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // a uint16 log variable
        let bits = value as u16;
        let before = self.info.replace(bits);
        let watched = INFO_ARMED | if report_landed { INFO_FLYING } else { 0 };
        if before.is_none_or(|b| (b ^ bits) & watched != 0) {
            let landed = report_landed.then_some(bits & INFO_FLYING == 0);
            out.push(Telemetry::Status { t_ns, armed: Some(bits & INFO_ARMED != 0), landed });
        }
        for (bit, text) in INFO_NEWS {
            if bits & bit != 0 && before.is_none_or(|b| b & bit == 0) {
                out.push(Telemetry::Text { t_ns, severity: severity::CRITICAL, text: text.into() });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_states_are_told_when_they_change() {
        let mut s = StatusTracker::default();
        let mut out = Vec::new();
        s.pm_state(1, 0.0, &mut out);
        s.pm_state(2, 0.0, &mut out);
        assert!(out.is_empty(), "on battery at first: nothing to tell");
        s.pm_state(3, 3.0, &mut out);
        s.pm_state(4, 3.0, &mut out);
        assert!(matches!(&out[..], [Telemetry::Text { t_ns: 3, severity: 4, text }] if text.contains("low power")));
        let mut charging = StatusTracker::default();
        let mut out = Vec::new();
        charging.pm_state(1, 1.0, &mut out);
        assert!(matches!(&out[..], [Telemetry::Text { severity: 5, .. }]));
    }

    #[test]
    fn arming_is_a_status_and_locks_are_news() {
        let mut s = StatusTracker::default();
        let mut out = Vec::new();
        s.info(1, f64::from(0x0001u16), false, &mut out);
        assert_eq!(out, [Telemetry::Status { t_ns: 1, armed: Some(false), landed: None }]);
        out.clear();
        s.info(2, f64::from(0x0001u16), false, &mut out);
        s.info(3, f64::from(INFO_ARMED | INFO_FLYING), false, &mut out);
        assert_eq!(out, [Telemetry::Status { t_ns: 3, armed: Some(true), landed: None }], "flying alone is no news");
        out.clear();
        s.info(4, f64::from(INFO_LOCKED), false, &mut out);
        assert!(
            matches!(&out[..], [Telemetry::Status { armed: Some(false), .. }, Telemetry::Text { severity: 2, text, .. }] if text.contains("locked"))
        );
        out.clear();
        s.info(5, f64::from(INFO_LOCKED), false, &mut out);
        assert!(out.is_empty());
        let mut with_landed = StatusTracker::default();
        with_landed.info(1, f64::from(INFO_ARMED | INFO_FLYING), true, &mut out);
        with_landed.info(2, f64::from(INFO_ARMED), true, &mut out);
        assert_eq!(out[1], Telemetry::Status { t_ns: 2, armed: Some(true), landed: Some(true) });
    }
}
