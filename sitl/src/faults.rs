//! Mocap faults injected by the SITL mocap system, to test the station's tracker.

use serde::{Deserialize, Serialize};

/// One fault of the simulated mocap system over a time window (`[sitl.mocap_faults]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "lowercase")]
pub enum MocapFault {
    /// `body` is not tracked from `at_s` for `duration_s`.
    Dropout {
        /// Rigid-body name.
        body: String,
        /// Start (s of simulated time).
        at_s: f64,
        /// Length (s).
        duration_s: f64,
    },
    /// Bodies `a` and `b` come in with each other's pose.
    Swap {
        /// One rigid body.
        a: String,
        /// The other.
        b: String,
        /// Start (s).
        at_s: f64,
        /// Length (s).
        duration_s: f64,
    },
    /// `body`'s position is off by `offset_m`.
    Jump {
        /// Rigid-body name.
        body: String,
        /// Offset added to the position (m).
        offset_m: [f64; 3],
        /// Start (s).
        at_s: f64,
        /// Length (s).
        duration_s: f64,
    },
}

impl MocapFault {
    /// Whether the fault is on at `t_s`.
    pub fn active(&self, t_s: f64) -> bool {
        let (Self::Dropout { at_s, duration_s, .. }
        | Self::Swap { at_s, duration_s, .. }
        | Self::Jump { at_s, duration_s, .. }) = self;
        t_s >= *at_s && t_s < at_s + duration_s
    }

    /// The rigid bodies it names.
    pub fn bodies(&self) -> Vec<&str> {
        match self {
            Self::Dropout { body, .. } | Self::Jump { body, .. } => vec![body.as_str()],
            Self::Swap { a, b, .. } => vec![a.as_str(), b.as_str()],
        }
    }

    /// Check times and offsets; the error says what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let mut c = skein_types::checks::Checks::new();
        self.check(&mut c);
        c.first().map_err(|p| p.to_string())
    }

    /// Check every key against its documented range.
    pub fn check(&self, c: &mut skein_types::checks::Checks) {
        let (Self::Dropout { at_s, duration_s, .. }
        | Self::Swap { at_s, duration_s, .. }
        | Self::Jump { at_s, duration_s, .. }) = self;
        check_window(c, *at_s, *duration_s);
        if let Self::Jump { offset_m, .. } = self {
            c.range3("offset_m", *offset_m, -100.0, 100.0);
        }
        if let Self::Swap { a, b, .. } = self {
            c.require("b", a != b, format!("a swap needs two bodies, got `{a}` twice"));
        }
    }
}

/// A scheduled loss of the link to one drone (`[[sitl.link_faults]]`): nothing passes between
/// the station and it, either way, from `at_s` for `duration_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkFault {
    /// Rigid-body name of the drone.
    pub body: String,
    /// Start (s of simulated time).
    pub at_s: f64,
    /// Length (s).
    pub duration_s: f64,
}

impl LinkFault {
    /// Whether the link is down at `t_s`.
    pub fn active(&self, t_s: f64) -> bool {
        t_s >= self.at_s && t_s < self.at_s + self.duration_s
    }

    /// Check the times; the error says what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let mut c = skein_types::checks::Checks::new();
        self.check(&mut c);
        c.first().map_err(|p| p.to_string())
    }

    /// Check every key against its documented range.
    pub fn check(&self, c: &mut skein_types::checks::Checks) {
        check_window(c, self.at_s, self.duration_s);
    }
}

/// A scheduled push on one drone (`[[sitl.push_faults]]`): an external force (a hand, a
/// draught) of `force_n` (N, world frame) from `at_s` for `duration_s`, on top of the gusts.
/// Stronger than the drone's tilt-limited thrust can fight, it moves the drone: a geofence
/// rehearsal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PushFault {
    /// Rigid-body name of the drone.
    pub body: String,
    /// The force (N, world frame).
    pub force_n: [f64; 3],
    /// Start (s of simulated time).
    pub at_s: f64,
    /// Length (s).
    pub duration_s: f64,
}

impl PushFault {
    /// The force at `t_s` (N).
    pub fn force_at(&self, t_s: f64) -> skein_types::Vec3 {
        let on = t_s >= self.at_s && t_s < self.at_s + self.duration_s;
        if on { skein_types::Vec3::from(self.force_n) } else { skein_types::Vec3::zeros() }
    }

    /// Check times and force; the error says what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let mut c = skein_types::checks::Checks::new();
        self.check(&mut c);
        c.first().map_err(|p| p.to_string())
    }

    /// Check every key against its documented range.
    pub fn check(&self, c: &mut skein_types::checks::Checks) {
        check_window(c, self.at_s, self.duration_s);
        c.range3("force_n", self.force_n, -10.0, 10.0);
    }
}

/// A fault's window: starts within the first hour, lasts up to an hour.
fn check_window(c: &mut skein_types::checks::Checks, at_s: f64, duration_s: f64) {
    c.range("at_s", at_s, 0.0, 3600.0);
    c.above("duration_s", duration_s, 0.0, 3600.0);
}
