//! The sequencer's timing, states and failures.

use std::fmt;

use mavlink::dialects::common::{MavCmd, MavResult};

/// Timing and limits of the sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffboardConfig {
    /// Unbroken setpoint stream needed before asking PX4 for offboard (ns; PX4: > 1 s).
    pub warmup_ns: u64,
    /// Largest gap between setpoints that still counts as streaming (ns; PX4: above 2 Hz).
    pub max_setpoint_gap_ns: u64,
    /// Retransmission interval of an unacknowledged command (ns).
    pub retry_ns: u64,
    /// Transmissions of one command before giving up.
    pub max_tries: u32,
    /// No HEARTBEAT for this long means the vehicle is gone (ns). A disarm the vehicle accepted
    /// waits this long for a HEARTBEAT that shows it disarmed, then is sent again.
    pub heartbeat_timeout_ns: u64,
    /// After a mode or arming change (or a disarm) is accepted, HEARTBEATs younger than this
    /// may predate it and do not count as contradicting it (ns).
    pub confirm_grace_ns: u64,
    /// ArduCopter takeoff altitude (m above home, NAV_TAKEOFF param7).
    pub takeoff_alt_m: f32,
    /// ArduCopter: the climb must reach 80 % of the takeoff altitude within this (ns).
    pub takeoff_timeout_ns: u64,
}

impl Default for OffboardConfig {
    fn default() -> Self {
        OffboardConfig {
            warmup_ns: 1_000_000_000,
            max_setpoint_gap_ns: 500_000_000,
            retry_ns: 500_000_000,
            max_tries: 5,
            heartbeat_timeout_ns: 3_000_000_000,
            confirm_grace_ns: 1_000_000_000,
            takeoff_alt_m: 1.0,
            takeoff_timeout_ns: 15_000_000_000,
        }
    }
}

/// Why the sequence failed.
#[derive(Debug, Clone, PartialEq)]
pub enum OffboardFailure {
    /// A command went unanswered `tries` times.
    NoAck {
        /// The command.
        command: MavCmd,
        /// Transmissions.
        tries: u32,
    },
    /// A command was refused on every try; `result` is the last answer.
    Rejected {
        /// The command.
        command: MavCmd,
        /// Last result received.
        result: MavResult,
    },
    /// The setpoint stream stopped (PX4 would fall out of offboard).
    StreamStopped,
    /// The vehicle's HEARTBEAT stopped.
    HeartbeatLost,
    /// The vehicle is neither PX4 nor ArduPilot.
    UnsupportedAutopilot,
    /// After the mode was confirmed the vehicle reported another mode.
    LeftMode,
    /// After arming was confirmed the vehicle reported disarmed, unasked, while it did not
    /// report being on the ground (in the air, or no landed state known).
    Disarmed,
    /// The vehicle disarmed itself on the ground before it was ever seen in the air (PX4's
    /// COM_DISARM_PRFLT, ArduCopter's DISARM_DELAY): the flight did not happen.
    DisarmedBeforeTakeoff,
    /// ArduCopter did not climb to the takeoff altitude in time.
    TakeoffTimeout,
    /// The station's emergency stop: the forced disarm was confirmed by a HEARTBEAT.
    EmergencyStop,
}

impl fmt::Display for OffboardFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OffboardFailure::NoAck { command, tries } => write!(f, "{command:?} unacknowledged after {tries} tries"),
            OffboardFailure::Rejected { command, result } => write!(f, "{command:?} rejected: {result:?}"),
            OffboardFailure::StreamStopped => write!(f, "setpoint stream stopped"),
            OffboardFailure::HeartbeatLost => write!(f, "heartbeat lost"),
            OffboardFailure::UnsupportedAutopilot => write!(f, "autopilot is neither PX4 nor ArduPilot"),
            OffboardFailure::LeftMode => write!(f, "vehicle left offboard/guided"),
            OffboardFailure::Disarmed => write!(f, "vehicle disarmed while not reported on the ground"),
            OffboardFailure::DisarmedBeforeTakeoff => {
                write!(f, "vehicle disarmed itself on the ground before take-off")
            }
            OffboardFailure::TakeoffTimeout => write!(f, "takeoff did not reach altitude"),
            OffboardFailure::EmergencyStop => write!(f, "emergency stop: vehicle force-disarmed"),
        }
    }
}

/// Where the sequence is.
#[derive(Debug, Clone, PartialEq)]
pub enum OffboardState {
    /// No HEARTBEAT from the vehicle yet.
    WaitingForHeartbeat,
    /// The vehicle is known (autopilot, stream and landed state are tracked), but nothing is
    /// sent until [`OffboardSequencer::engage`](super::OffboardSequencer::engage).
    Standby,
    /// PX4: engaged by the station, waiting for the setpoint stream to be old enough.
    WarmingUp,
    /// DO_SET_MODE sent, awaiting acceptance.
    RequestingMode,
    /// Arming (ArduCopter: and taking off).
    Arming,
    /// The vehicle flies our setpoints.
    Engaged,
    /// A disarm (or the emergency stop's forced disarm) is being sent until a HEARTBEAT shows
    /// the vehicle disarmed.
    Disarming,
    /// The normal end: the vehicle disarmed when asked, or by itself on the ground after it had
    /// been in the air. Terminal: the sequencer never arms it again.
    Disarmed,
    /// Gave up; the station should not fly this vehicle.
    Failed(OffboardFailure),
}
