//! The per-drone supervisor: a pure state machine that owns one drone's flight lifecycle and
//! its safety ladder. Time is an argument; nothing here reads a clock or does I/O.
//!
//! ```text
//!  Preflight ─arm─▶ Armed ─takeoff─▶ TakingOff ─done─▶ Flying ─land─▶ Landing ─touchdown─▶ Landed ─motors off─▶ Stopped
//!                                        │               │  ▲              ▲                                        ▲
//!                                        └──── mocap ───▶ Holding          │                            hard fence, e-stop
//!                                                          │ mocap still bad ─▶ EmergencyLanding ─touchdown/limit─┘
//!  any state ─link silent─▶ Lost ─link back─▶ Landing
//!  Armed ─link compromised─▶ Landed;  TakingOff, Flying, Holding ─link compromised─▶ Landing
//! ```
//!
//! The station feeds every drone's [`Supervisor`] an [`Observation`] at each link tick and
//! asks it for lifecycle steps with [`Supervisor::request`]; the supervisor answers with the
//! [`Transition`]s it makes. What the station sends in each state (setpoints of which plan,
//! motor stop, emergency stop) is the station's business; the state says which. See
//! `docs/safety.md` for the ladder and its thresholds ([`SafetyConfig`]).

mod battery;
mod config;
mod machine;

pub use battery::{BatteryLevel, BatteryThresholds};
pub use config::{ConfigError, SafetyConfig};
pub use machine::{Maneuver, Observation, Request, Supervisor};

use serde::{Deserialize, Serialize};

/// Where a drone is in its lifecycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DroneState {
    /// On the ground, motors off, being checked.
    Preflight,
    /// On the ground, allowed to spin its motors; waiting for the swarm's take-off.
    Armed,
    /// Climbing to its start.
    TakingOff,
    /// Flying its mission under the MPC.
    Flying,
    /// Stopped in the air on its hold plan (a fault, an operator, a neighbour too close).
    Holding,
    /// Descending to the floor with trusted mocap.
    Landing,
    /// Descending in place without trusted mocap: timed, not confirmed.
    EmergencyLanding,
    /// On the floor, motors being stopped.
    Landed,
    /// Motors stopped (after landing, or cut on purpose): nothing more to do.
    Stopped,
    /// The link is silent: the drone's own failsafe flies it.
    Lost,
}

impl DroneState {
    /// May be in the air (a lost drone may be).
    pub fn airborne(self) -> bool {
        matches!(
            self,
            Self::TakingOff | Self::Flying | Self::Holding | Self::Landing | Self::EmergencyLanding | Self::Lost
        )
    }

    /// Nothing more will happen to this drone in this flight.
    pub fn is_final(self) -> bool {
        self == Self::Stopped
    }

    /// The state's name as logged (`taking_off`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Preflight => "preflight",
            Self::Armed => "armed",
            Self::TakingOff => "taking_off",
            Self::Flying => "flying",
            Self::Holding => "holding",
            Self::Landing => "landing",
            Self::EmergencyLanding => "emergency_landing",
            Self::Landed => "landed",
            Self::Stopped => "stopped",
            Self::Lost => "lost",
        }
    }
}

impl std::fmt::Display for DroneState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a transition happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    /// The state the flight started in.
    Start,
    /// Preflight passed; the station armed the drone.
    Armed,
    /// The swarm's take-off started.
    Takeoff,
    /// The take-off reached its height.
    TakeoffComplete,
    /// The take-off did not reach its height in time.
    TakeoffTimeout,
    /// Every drone arrived: the mission is done.
    MissionComplete,
    /// The mission's time limit passed.
    MissionTimeout,
    /// An operator's command.
    Operator,
    /// The station is shutting down (Ctrl-C, SIGTERM).
    Shutdown,
    /// The station hit an error and brings the swarm down.
    Aborted,
    /// No fresh mocap for the drone.
    MocapStale,
    /// The estimate disagrees with the measurements or with physics.
    EstimateInconsistent,
    /// Trusted mocap again.
    MocapRecovered,
    /// The link went silent.
    LinkLost,
    /// The link answers again.
    LinkRecovered,
    /// The vehicle refused to fly our setpoints (e.g. offboard refused).
    LinkFailed,
    /// Someone else speaks as the drone on its link (e.g. MAVLink frames with its system id
    /// from another address): it is brought down while the link still works.
    LinkCompromised,
    /// Out of the workspace plus its margin.
    Geofence,
    /// Beyond the hard fence.
    HardFence,
    /// Closer than r_min to a neighbour.
    Separation,
    /// The controller failed several rounds in a row.
    SolverFailing,
    /// The drone's controller (an agent process) went away or stopped answering.
    ControllerLost,
    /// The drone's controller answers again.
    ControllerBack,
    /// Battery critical.
    BatteryCritical,
    /// Down on the floor.
    Touchdown,
    /// The landing took its whole time limit without a confirmed touchdown.
    LandingTimeLimit,
    /// The motors are confirmed stopped.
    MotorsStopped,
    /// The motors did not confirm a normal stop in time: cut.
    StopTimeout,
    /// Emergency stop.
    EmergencyStop,
}

impl Reason {
    /// The reason's name as logged (`mocap_stale`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Start => "start",
            Self::Armed => "armed",
            Self::Takeoff => "takeoff",
            Self::TakeoffComplete => "takeoff_complete",
            Self::TakeoffTimeout => "takeoff_timeout",
            Self::MissionComplete => "mission_complete",
            Self::MissionTimeout => "mission_timeout",
            Self::Operator => "operator",
            Self::Shutdown => "shutdown",
            Self::Aborted => "aborted",
            Self::MocapStale => "mocap_stale",
            Self::EstimateInconsistent => "estimate_inconsistent",
            Self::MocapRecovered => "mocap_recovered",
            Self::LinkLost => "link_lost",
            Self::LinkRecovered => "link_recovered",
            Self::LinkFailed => "link_failed",
            Self::LinkCompromised => "link_compromised",
            Self::Geofence => "geofence",
            Self::HardFence => "hard_fence",
            Self::Separation => "separation",
            Self::SolverFailing => "solver_failing",
            Self::ControllerLost => "controller_lost",
            Self::ControllerBack => "controller_back",
            Self::BatteryCritical => "battery_critical",
            Self::Touchdown => "touchdown",
            Self::LandingTimeLimit => "landing_time_limit",
            Self::MotorsStopped => "motors_stopped",
            Self::StopTimeout => "stop_timeout",
            Self::EmergencyStop => "emergency_stop",
        }
    }

    /// How serious the reason is for the event log and the console.
    pub fn severity(self) -> Severity {
        match self {
            Self::HardFence
            | Self::Separation
            | Self::StopTimeout
            | Self::EmergencyStop
            | Self::LinkLost
            | Self::LinkCompromised => Severity::Critical,
            Self::MocapStale
            | Self::EstimateInconsistent
            | Self::LinkFailed
            | Self::Geofence
            | Self::SolverFailing
            | Self::ControllerLost
            | Self::BatteryCritical
            | Self::TakeoffTimeout
            | Self::LandingTimeLimit
            | Self::MissionTimeout
            | Self::Aborted => Severity::Warning,
            _ => Severity::Info,
        }
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// How serious an event is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// Routine.
    Info,
    /// Handled by the ladder.
    Warning,
    /// Needs a human's attention.
    Critical,
}

/// One change of state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Transition {
    /// When (ns, station clock).
    pub t_ns: u64,
    /// When its cause became true (ns): the threshold crossing of a rung (mocap this old, the
    /// link this silent), else `t_ns`. `t_ns - trigger_ns` is how long the station took.
    pub trigger_ns: u64,
    /// From.
    pub from: DroneState,
    /// To.
    pub to: DroneState,
    /// Why.
    pub reason: Reason,
}

impl std::fmt::Display for Transition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} -> {} ({})", self.from, self.to, self.reason)
    }
}

/// Duration (s) of a rest-to-rest move of `dist_m` whose peak speed is `speed_mps`, along
/// the 7th-order smooth step `35s^4 - 84s^5 + 70s^6 - 20s^7` (zero velocity, acceleration
/// and jerk at both ends; peak speed 35/16 times the mean). Take-offs and landings use it.
pub fn transfer_duration_s(dist_m: f64, speed_mps: f64) -> f64 {
    const PEAK_OVER_MEAN: f64 = 35.0 / 16.0;
    if !(dist_m.is_finite() && speed_mps.is_finite() && speed_mps > 0.0) {
        return 0.0;
    }
    PEAK_OVER_MEAN * dist_m.abs() / speed_mps
}

#[cfg(test)]
mod tests;
