//! A formation flight as written in a config file (`configs/formation/*.toml`), and its
//! translation into a [`ClosedLoopConfig`].
//!
//! ```toml
//! mode = "formation"
//! controller = "velocity_sharing"      # | "admm" | "pso" | "decentralized"
//! seed = 1
//! feedback = "ekf"                     # | "perfect"
//! scenario_file = "scenario-1.toml"    # or an inline [scenario] table (ScenarioSpec)
//! [channel]                            # eq. 4.6, every message of every architecture
//! delay = { kind = "constant", steps = 3 }
//! loss_probability = 0.05
//! [model]                              # eq. 2.3: attitude time constant and gain
//! tau_att_s = 0.1
//! gain_att = 1.0
//! [mpc]                                # weights, bounds, horizon (DmpcParams)
//! horizon = 15
//! [formation]                          # optional: replaces the scenario's formation
//! slots_m = [[-1, -0.5, -0.5], [-1, 0.5, -0.5], [-2, -1, -0.5]]
//! graph = { kind = "explicit", neighbours = [[1, 2], [0, 2, 3], [0, 1], [1]] }
//! ```
//!
//! Reading the scenario file is the caller's business (this crate does no I/O):
//! [`FormationFlightSpec::closed_loop`] takes the resolved [`ScenarioSpec`].

use serde::{Deserialize, Serialize};

use crate::channel::ChannelParams;
use crate::closed_loop::{Architecture, ClosedLoopConfig, Feedback};
use crate::controller::{AdmmParams, DmpcParams, PsoParams};
use crate::ekf::EkfParams;
use crate::model::PredictionParams;
use crate::scenario::{FormationSpec, ScenarioSpec};

/// The four architectures of chapter 3, by their config and benchmark names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Velocity-sharing DMPC (Algorithm 1).
    VelocitySharing,
    /// PSO-based DMPC (Algorithm 3).
    Pso,
    /// Decentralized MPC (section 3.4).
    Decentralized,
    /// ADMM-based DMPC (Algorithm 2).
    Admm,
}

impl ControllerKind {
    /// Every controller, in the column order of Table 4.2.
    pub const ALL: [ControllerKind; 4] = [Self::VelocitySharing, Self::Admm, Self::Pso, Self::Decentralized];

    /// The config / JSON name (`velocity_sharing`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Self::VelocitySharing => "velocity_sharing",
            Self::Pso => "pso",
            Self::Decentralized => "decentralized",
            Self::Admm => "admm",
        }
    }

    /// Parse a config / CLI name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// Where the controllers' state comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeedbackKind {
    /// One EKF per agent on Table 4.1's sensors (the report's setting).
    #[default]
    Ekf,
    /// The plant's true state.
    Perfect,
}

/// A formation flight config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationFlightSpec {
    /// Always `"formation"`: tells a formation config from a swarm config.
    pub mode: String,
    /// Which architecture every agent runs.
    pub controller: ControllerKind,
    /// Run seed (channels, sensors, PSO swarms).
    #[serde(default)]
    pub seed: u64,
    /// Simulated time (s); absent = the whole reference.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// State feedback.
    #[serde(default)]
    pub feedback: FeedbackKind,
    /// Scenario file, relative to this config.
    #[serde(default)]
    pub scenario_file: Option<String>,
    /// Inline scenario (instead of `scenario_file`).
    #[serde(default)]
    pub scenario: Option<ScenarioSpec>,
    /// Formation replacing the scenario's (M followers, neighbour graph).
    #[serde(default)]
    pub formation: Option<FormationSpec>,
    /// Eq. 4.6 channel of every link.
    #[serde(default)]
    pub channel: ChannelParams,
    /// Eq. 2.3 prediction model.
    #[serde(default)]
    pub model: PredictionParams,
    /// MPC weights, bounds and horizon.
    #[serde(default)]
    pub mpc: DmpcParams,
    /// PSO swarm settings (`controller = "pso"`).
    #[serde(default)]
    pub pso: PsoParams,
    /// ADMM settings (`controller = "admm"`).
    #[serde(default)]
    pub admm: AdmmParams,
}

/// Errors of a formation flight config.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlightSpecError {
    /// `mode` is not `"formation"`.
    #[error("mode: expected \"formation\", got {0:?}")]
    Mode(String),
    /// Neither or both of `scenario_file` and `[scenario]`.
    #[error("give exactly one of scenario_file and [scenario]")]
    Scenario,
    /// A bad duration.
    #[error("duration_s must be positive and finite")]
    Duration,
}

impl FormationFlightSpec {
    /// Check the fields that need no file: `mode`, the scenario source, the duration.
    pub fn validate(&self) -> Result<(), FlightSpecError> {
        if self.mode != "formation" {
            return Err(FlightSpecError::Mode(self.mode.clone()));
        }
        if self.scenario_file.is_some() == self.scenario.is_some() {
            return Err(FlightSpecError::Scenario);
        }
        if self.duration_s.is_some_and(|d| !(d.is_finite() && d > 0.0)) {
            return Err(FlightSpecError::Duration);
        }
        Ok(())
    }

    /// The closed-loop experiment for this config, given the resolved scenario (the inline one,
    /// or the file's contents).
    pub fn closed_loop(&self, mut scenario: ScenarioSpec) -> Result<ClosedLoopConfig, FlightSpecError> {
        self.validate()?;
        if let Some(f) = &self.formation {
            scenario.formation = f.clone();
        }
        let architecture = match self.controller {
            ControllerKind::VelocitySharing => Architecture::VelocitySharing,
            ControllerKind::Pso => Architecture::Pso(self.pso),
            ControllerKind::Decentralized => Architecture::Decentralized,
            ControllerKind::Admm => Architecture::Admm(self.admm),
        };
        let feedback = match self.feedback {
            FeedbackKind::Ekf => Feedback::Ekf(EkfParams::default()),
            FeedbackKind::Perfect => Feedback::PerfectState,
        };
        Ok(ClosedLoopConfig {
            scenario,
            params: self.mpc.clone(),
            model: self.model,
            channel: self.channel,
            seed: self.seed,
            duration_s: self.duration_s,
            feedback,
            architecture,
            record: false,
        })
    }
}
