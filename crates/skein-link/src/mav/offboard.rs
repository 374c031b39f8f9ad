//! The offboard sequencer: a pure state machine (time passed in, messages returned) that brings
//! one vehicle from its first HEARTBEAT to flying our setpoints.
//!
//! - PX4: setpoints must already stream above 2 Hz for at least 1 s; then DO_SET_MODE (176,
//!   param1 = 1 custom, param2 = 6 OFFBOARD), await its COMMAND_ACK; then arm (400, param1 = 1).
//! - ArduCopter: DO_SET_MODE GUIDED (param2 = 4), arm, then NAV_TAKEOFF (22, param7 = altitude),
//!   and wait until LOCAL_POSITION_NED shows the climb: ArduCopter ignores position targets while
//!   landed (and a target received before lift-off cancels the takeoff), so
//!   [`OffboardSequencer::wants_setpoints`] is false until then. The takeoff sub-steps are part
//!   of [`OffboardState::Arming`].
//!
//! Each command is retransmitted every `retry_ns` (confirmation counting up) until acknowledged
//! or confirmed by a HEARTBEAT, at most `max_tries` times, then [`OffboardState::Failed`].

use std::fmt;

use mavlink::dialects::common::{MavCmd, MavResult};

use super::messages::command_long;
use super::telemetry::{ARDUCOPTER_MODE_GUIDED, Autopilot, PX4_MAIN_MODE_OFFBOARD, VehicleReport};
use super::{Endpoint, MavMessage};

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
    /// No HEARTBEAT for this long means the vehicle is gone (ns).
    pub heartbeat_timeout_ns: u64,
    /// After a mode or arming change is accepted, HEARTBEATs younger than this may predate it
    /// and do not count as the vehicle leaving the mode or disarming (ns).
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
    /// After arming was confirmed the vehicle reported disarmed.
    Disarmed,
    /// ArduCopter did not climb to the takeoff altitude in time.
    TakeoffTimeout,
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
            OffboardFailure::Disarmed => write!(f, "vehicle disarmed"),
            OffboardFailure::TakeoffTimeout => write!(f, "takeoff did not reach altitude"),
        }
    }
}

/// Where the sequence is.
#[derive(Debug, Clone, PartialEq)]
pub enum OffboardState {
    /// No HEARTBEAT from the vehicle yet.
    WaitingForHeartbeat,
    /// PX4: waiting for the setpoint stream to be old enough.
    WarmingUp,
    /// DO_SET_MODE sent, awaiting acceptance.
    RequestingMode,
    /// Arming (ArduCopter: and taking off).
    Arming,
    /// The vehicle flies our setpoints.
    Engaged,
    /// Gave up; the station should not fly this vehicle.
    Failed(OffboardFailure),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    Mode,
    Arm,
    Takeoff,
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    step: Step,
    tries: u32,
    last_sent_ns: Option<u64>,
    last_nack: Option<MavResult>,
}

/// The sequencer of one vehicle. Feed it every setpoint sent and every report received, and
/// call [`poll`](Self::poll) until it returns `None` after each.
#[derive(Debug, Clone)]
pub struct OffboardSequencer {
    target: Endpoint,
    cfg: OffboardConfig,
    state: OffboardState,
    autopilot: Option<Autopilot>,
    last_heartbeat_ns: Option<u64>,
    stream_start_ns: Option<u64>,
    last_setpoint_ns: Option<u64>,
    pending: Option<Pending>,
    mode_confirmed_ns: Option<u64>,
    armed_confirmed_ns: Option<u64>,
    last_z: Option<f64>,
    climb: Option<(u64, Option<f64>)>,
}

impl OffboardSequencer {
    /// A sequencer for the vehicle `target` with the default timing.
    pub fn new(target: Endpoint) -> Self {
        Self::with_config(target, OffboardConfig::default())
    }

    /// A sequencer with explicit timing.
    pub fn with_config(target: Endpoint, cfg: OffboardConfig) -> Self {
        OffboardSequencer {
            target,
            cfg,
            state: OffboardState::WaitingForHeartbeat,
            autopilot: None,
            last_heartbeat_ns: None,
            stream_start_ns: None,
            last_setpoint_ns: None,
            pending: None,
            mode_confirmed_ns: None,
            armed_confirmed_ns: None,
            last_z: None,
            climb: None,
        }
    }

    /// Current state.
    pub fn state(&self) -> OffboardState {
        self.state.clone()
    }

    /// The autopilot detected from the first HEARTBEAT.
    pub fn autopilot(&self) -> Option<Autopilot> {
        self.autopilot
    }

    /// Whether the station should stream setpoints now: always for PX4 (the stream must precede
    /// offboard), only once engaged for ArduCopter (targets on the ground cancel its takeoff).
    pub fn wants_setpoints(&self) -> bool {
        self.autopilot != Some(Autopilot::ArduPilot) || self.state == OffboardState::Engaged
    }

    /// A setpoint was sent at `t_ns`.
    pub fn on_setpoint_sent(&mut self, t_ns: u64) {
        let broken = self.last_setpoint_ns.is_none_or(|l| t_ns.saturating_sub(l) >= self.cfg.max_setpoint_gap_ns);
        if broken {
            self.stream_start_ns = Some(t_ns);
        }
        self.last_setpoint_ns = Some(t_ns);
    }

    fn stream_alive(&self, t_ns: u64) -> bool {
        self.last_setpoint_ns.is_some_and(|l| t_ns.saturating_sub(l) < self.cfg.max_setpoint_gap_ns)
    }

    fn fail(&mut self, why: OffboardFailure) {
        self.pending = None;
        self.state = OffboardState::Failed(why);
    }

    fn start(&mut self, step: Step) {
        self.state = if step == Step::Mode { OffboardState::RequestingMode } else { OffboardState::Arming };
        self.pending = Some(Pending { step, tries: 0, last_sent_ns: None, last_nack: None });
    }

    /// The current step succeeded at `t_ns` (acknowledged or confirmed by a HEARTBEAT).
    fn step_done(&mut self, t_ns: u64, step: Step) {
        match step {
            Step::Mode => {
                self.mode_confirmed_ns = Some(t_ns);
                self.start(Step::Arm);
            }
            Step::Arm => {
                self.armed_confirmed_ns = Some(t_ns);
                if self.autopilot == Some(Autopilot::ArduPilot) {
                    self.start(Step::Takeoff);
                } else {
                    self.pending = None;
                    self.state = OffboardState::Engaged;
                }
            }
            Step::Takeoff => {
                self.pending = None;
                self.climb = Some((t_ns, self.last_z));
            }
        }
    }

    /// A report from the vehicle arrived at `t_ns`.
    pub fn on_report(&mut self, t_ns: u64, r: &VehicleReport) {
        if matches!(self.state, OffboardState::Failed(_)) {
            return;
        }
        match *r {
            VehicleReport::Heartbeat { autopilot, armed, offboard_or_guided, .. } => {
                self.last_heartbeat_ns = Some(t_ns);
                if self.state == OffboardState::WaitingForHeartbeat {
                    self.autopilot = Some(autopilot);
                    match autopilot {
                        Autopilot::Px4 => self.state = OffboardState::WarmingUp,
                        Autopilot::ArduPilot => self.start(Step::Mode),
                        Autopilot::Other => return self.fail(OffboardFailure::UnsupportedAutopilot),
                    }
                }
                let after =
                    |since: Option<u64>| since.is_some_and(|s| t_ns >= s.saturating_add(self.cfg.confirm_grace_ns));
                if after(self.mode_confirmed_ns) && !offboard_or_guided {
                    return self.fail(OffboardFailure::LeftMode);
                }
                if after(self.armed_confirmed_ns) && !armed {
                    return self.fail(OffboardFailure::Disarmed);
                }
                match self.pending.map(|p| p.step) {
                    Some(Step::Mode) if offboard_or_guided => self.step_done(t_ns, Step::Mode),
                    Some(Step::Arm) if armed => self.step_done(t_ns, Step::Arm),
                    _ => {}
                }
            }
            VehicleReport::CommandAck { command, result } => {
                let Some(p) = self.pending.as_mut() else { return };
                if command != command_of(p.step) {
                    return;
                }
                match result {
                    MavResult::MAV_RESULT_ACCEPTED => {
                        let step = p.step;
                        self.step_done(t_ns, step);
                    }
                    // Still working: wait a full retry interval before resending.
                    MavResult::MAV_RESULT_IN_PROGRESS => p.last_sent_ns = Some(t_ns),
                    other => p.last_nack = Some(other),
                }
            }
            VehicleReport::LocalPosition { state, .. } => {
                self.last_z = Some(state.pos_world.z);
                if let Some((t0, z0)) = self.climb {
                    let z0 = z0.unwrap_or(state.pos_world.z);
                    self.climb = Some((t0, Some(z0)));
                    if state.pos_world.z - z0 >= 0.8 * f64::from(self.cfg.takeoff_alt_m) {
                        self.climb = None;
                        self.state = OffboardState::Engaged;
                    }
                }
            }
            VehicleReport::Battery { .. } => {}
        }
    }

    /// The next message to send at `t_ns`, if any (call until `None`). Also detects timeouts.
    pub fn poll(&mut self, t_ns: u64) -> Option<MavMessage> {
        if matches!(self.state, OffboardState::Failed(_) | OffboardState::WaitingForHeartbeat) {
            return None;
        }
        if self.last_heartbeat_ns.is_some_and(|h| t_ns.saturating_sub(h) >= self.cfg.heartbeat_timeout_ns) {
            self.fail(OffboardFailure::HeartbeatLost);
            return None;
        }
        let px4 = self.autopilot == Some(Autopilot::Px4);
        if px4 && self.state != OffboardState::WarmingUp && !self.stream_alive(t_ns) {
            self.fail(OffboardFailure::StreamStopped);
            return None;
        }
        if self.state == OffboardState::WarmingUp {
            let warm = self.stream_alive(t_ns)
                && self.stream_start_ns.is_some_and(|s| t_ns.saturating_sub(s) >= self.cfg.warmup_ns);
            if !warm {
                return None;
            }
            self.start(Step::Mode);
        }
        if let Some((t0, _)) = self.climb
            && t_ns.saturating_sub(t0) >= self.cfg.takeoff_timeout_ns
        {
            self.climb = None;
            self.fail(OffboardFailure::TakeoffTimeout);
            return None;
        }
        let mut p = self.pending?;
        if p.last_sent_ns.is_some_and(|l| t_ns.saturating_sub(l) < self.cfg.retry_ns) {
            return None;
        }
        if p.tries >= self.cfg.max_tries {
            let command = command_of(p.step);
            self.fail(match p.last_nack {
                Some(result) => OffboardFailure::Rejected { command, result },
                None => OffboardFailure::NoAck { command, tries: p.tries },
            });
            return None;
        }
        let confirmation = u8::try_from(p.tries).unwrap_or(u8::MAX);
        p.tries += 1;
        p.last_sent_ns = Some(t_ns);
        self.pending = Some(p);
        Some(command_long(self.target, command_of(p.step), self.params(p.step), confirmation))
    }

    fn params(&self, step: Step) -> [f32; 7] {
        match step {
            Step::Mode => {
                let mode = if self.autopilot == Some(Autopilot::ArduPilot) {
                    ARDUCOPTER_MODE_GUIDED as f32
                } else {
                    f32::from(PX4_MAIN_MODE_OFFBOARD)
                };
                // param1: MAV_MODE_FLAG_CUSTOM_MODE_ENABLED; param2: custom (main) mode.
                [1.0, mode, 0.0, 0.0, 0.0, 0.0, 0.0]
            }
            Step::Arm => [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            // Pitch, empty, empty, yaw (NaN: keep), latitude, longitude (0: here), altitude.
            Step::Takeoff => [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, self.cfg.takeoff_alt_m],
        }
    }
}

fn command_of(step: Step) -> MavCmd {
    match step {
        Step::Mode => MavCmd::MAV_CMD_DO_SET_MODE,
        Step::Arm => MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        Step::Takeoff => MavCmd::MAV_CMD_NAV_TAKEOFF,
    }
}
