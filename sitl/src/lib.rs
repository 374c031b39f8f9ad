//! Software-in-the-loop plant driver.
//!
//! [`Sitl`] hosts simulated Crazyflies and stands in for the radio, the mocap system and the
//! wall clock at once: [`Sitl::link`] gives each drone a [`skein_link::Link`],
//! [`Sitl::mocap`] a [`skein_mocap::MocapSource`] of noisy poses, and [`Sitl::clock`] a
//! [`skein_types::Clock`] whose `sleep_until` advances the physics (at `physics_hz`, 500 Hz by
//! default), so a flight runs as fast as the computer allows and is deterministic for a seed.

pub mod battery;
mod crash;
pub mod crazyflie;
mod delivery;
mod faults;
pub mod natnet_server;
pub mod net;
pub mod px4;
mod seams;
mod world;

pub use battery::BatterySim;
pub use crash::{CRASH_HEIGHT_M, CRASH_IMPACT_MPS, Crash, CrashCause};
pub use crazyflie::{CrazyflieSim, Drive, HlError, OnboardGains, PlannerState, Spawn};
pub use delivery::{Delivery, DeliveryStats, MocapDelivery, axis_error};
pub use faults::{LinkFault, MocapFault, PushFault};
pub use seams::{Sitl, SitlClock, SitlLink, SitlMocap};
pub use world::{SitlError, SitlWorld, TruthSample};

use serde::{Deserialize, Serialize};

/// The simulated mocap system: frame rate (Hz) and position noise (m, standard deviation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapSim {
    /// Frames per second.
    pub rate_hz: f64,
    /// Position noise (m).
    pub noise_m: f64,
}

/// SITL settings (`[sitl]` in a config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SitlConfig {
    /// Physics integration rate (Hz), at least 500.
    pub physics_hz: f64,
    /// Ground-truth sampling rate for metrics and logs (Hz); divides `physics_hz`. At 100 Hz
    /// a closest approach between samples is missed by under a millimetre (the distance is
    /// quadratic near its minimum: error <= v_rel^2 dt^2 / (8 d)).
    pub truth_hz: f64,
    /// Standard deviation of the gust force on each drone (N), a first-order Gauss-Markov process.
    pub gust_n: f64,
    /// Correlation time of gusts (s).
    pub gust_tau_s: f64,
    /// Largest tilt the onboard controller commands (degrees).
    pub tilt_max_deg: f64,
    /// Mocap latency: a frame reaches the station this long after capture (s).
    pub mocap_latency_s: f64,
    /// Probability that a body is missing from a mocap frame.
    pub mocap_dropout_prob: f64,
    /// Scheduled mocap faults (dropouts, swaps, jumps), by rigid-body name.
    pub mocap_faults: Vec<MocapFault>,
    /// The drones' batteries.
    pub battery: BatterySim,
    /// Scheduled losses of the link to single drones, by rigid-body name.
    pub link_faults: Vec<LinkFault>,
    /// Scheduled pushes on single drones (external forces), by rigid-body name.
    pub push_faults: Vec<PushFault>,
    /// How frames reach the station: bursts, swaps, duplicates, jitter, the source clock's
    /// epoch (`[sitl.mocap_delivery]`; default: even delivery).
    pub mocap_delivery: MocapDelivery,
    /// The up axis the simulated mocap system really streams in (default: the config's
    /// `mocap.up`); set otherwise, it rehearses a wrongly configured up axis (see
    /// [`axis_error`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mocap_up: Option<skein_mocap::UpAxis>,
}

impl Default for SitlConfig {
    fn default() -> Self {
        Self {
            physics_hz: 500.0,
            truth_hz: 100.0,
            gust_n: 0.002,
            gust_tau_s: 1.0,
            tilt_max_deg: 25.0,
            mocap_latency_s: 0.0,
            mocap_dropout_prob: 0.0,
            mocap_faults: Vec::new(),
            battery: BatterySim::default(),
            link_faults: Vec::new(),
            push_faults: Vec::new(),
            mocap_delivery: MocapDelivery::default(),
            mocap_up: None,
        }
    }
}

impl SitlConfig {
    /// Check the settings; the first problem is returned, naming its key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let mut c = skein_types::checks::Checks::new();
        self.check(&mut c);
        c.first().map_err(|p| (p.key, p.reason))
    }

    /// Check every key against its documented range (keys as in `[sitl]`).
    pub fn check(&self, c: &mut skein_types::checks::Checks) {
        c.range("physics_hz", self.physics_hz, 500.0, 10_000.0);
        c.range("truth_hz", self.truth_hz, 50.0, 10_000.0);
        let ratio = self.physics_hz / self.truth_hz;
        let divides = ratio.is_finite() && ratio >= 1.0 && (ratio - ratio.round()).abs() < 1e-9;
        c.require("truth_hz", divides, "must divide physics_hz");
        c.range("gust_n", self.gust_n, 0.0, 1.0);
        c.above("gust_tau_s", self.gust_tau_s, 0.0, 100.0);
        c.above("tilt_max_deg", self.tilt_max_deg, 0.0, 59.0);
        c.range("mocap_latency_s", self.mocap_latency_s, 0.0, 0.5);
        c.range("mocap_dropout_prob", self.mocap_dropout_prob, 0.0, 1.0);
        c.section("mocap_delivery", |c| self.mocap_delivery.check(c));
        for (k, f) in self.mocap_faults.iter().enumerate() {
            c.section(&format!("mocap_faults[{k}]"), |c| f.check(c));
        }
        for (k, f) in self.push_faults.iter().enumerate() {
            c.section(&format!("push_faults[{k}]"), |c| f.check(c));
        }
        for (k, f) in self.link_faults.iter().enumerate() {
            c.section(&format!("link_faults[{k}]"), |c| f.check(c));
        }
        c.section("battery", |c| self.battery.check(c));
    }

    /// Every rigid-body name the settings refer to, with its key (`mocap_faults[0]`,
    /// `link_faults[1]`, `battery.start_v_by_body`): each must be a drone's.
    pub fn named_bodies(&self) -> Vec<(String, &str)> {
        let mut out = Vec::new();
        for (k, f) in self.mocap_faults.iter().enumerate() {
            out.extend(f.bodies().into_iter().map(|b| (format!("mocap_faults[{k}]"), b)));
        }
        for (k, f) in self.push_faults.iter().enumerate() {
            out.push((format!("push_faults[{k}]"), f.body.as_str()));
        }
        for (k, f) in self.link_faults.iter().enumerate() {
            out.push((format!("link_faults[{k}]"), f.body.as_str()));
        }
        out.extend(self.battery.start_v_by_body.keys().map(|b| ("battery.start_v_by_body".to_string(), b.as_str())));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_faults_and_batteries_are_validated_with_their_key() {
        let bad = SitlConfig {
            link_faults: vec![LinkFault { body: "cf2".into(), at_s: 1.0, duration_s: 0.0 }],
            ..SitlConfig::default()
        };
        assert_eq!(bad.validate().unwrap_err().0, "link_faults[0].duration_s");
        let bad = SitlConfig { battery: BatterySim { min_v: 5.0, ..BatterySim::default() }, ..SitlConfig::default() };
        let (key, why) = bad.validate().unwrap_err();
        assert!(key == "battery.min_v" && why.starts_with("must be in"), "{key}: {why}");
        let ok = SitlConfig {
            link_faults: vec![LinkFault { body: "cf2".into(), at_s: 1.0, duration_s: 2.0 }],
            ..SitlConfig::default()
        };
        assert!(ok.validate().is_ok());
        assert_eq!(ok.named_bodies(), [("link_faults[0]".to_string(), "cf2")]);
        assert!(!ok.link_faults[0].active(0.99) && ok.link_faults[0].active(1.0) && !ok.link_faults[0].active(3.0));
    }
}
