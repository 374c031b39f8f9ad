//! The offboard sequencer: a pure state machine (time passed in, messages returned) that brings
//! one vehicle from its first HEARTBEAT to flying our setpoints, and back to disarmed.
//!
//! - Nothing is sent before [`OffboardSequencer::engage`] (the station's `Command::Arm`): until
//!   then the sequencer only tracks the vehicle (autopilot, heartbeats, landed state) and the
//!   setpoint stream, so no mode change or arming happens during the station's preflight.
//! - PX4: setpoints must already stream above 2 Hz for at least 1 s; then DO_SET_MODE (176,
//!   param1 = 1 custom, param2 = 6 OFFBOARD), await its COMMAND_ACK; then arm (400, param1 = 1).
//! - ArduCopter: DO_SET_MODE GUIDED (param2 = 4), arm, then NAV_TAKEOFF (22, param7 = altitude),
//!   and wait until LOCAL_POSITION_NED shows the climb: ArduCopter ignores position targets while
//!   landed (and a target received before lift-off cancels the takeoff), so
//!   [`OffboardSequencer::wants_setpoints`] is false until then. The takeoff sub-steps are part
//!   of [`OffboardState::Arming`].
//! - [`OffboardSequencer::disarm`] (`Command::StopMotors`): 400 with param1 = 0 until a HEARTBEAT
//!   shows the vehicle disarmed -> [`OffboardState::Disarmed`]. A vehicle that disarms by itself
//!   while it reports ON_GROUND after having been in the air (PX4's COM_DISARM_LAND auto-disarm)
//!   ends there too; disarmed in the air is `Failed(Disarmed)`, on the ground before ever taking
//!   off `Failed(DisarmedBeforeTakeoff)`. [`OffboardSequencer::emergency_stop`] sends the forced
//!   disarm (param2 = 21196) the same way and ends in `Failed(EmergencyStop)`. Both work in every
//!   state (motors must always be stoppable), and after either the sequencer never arms again.
//!
//! Each command is retransmitted every `retry_ns` (confirmation counting up) until acknowledged
//! or confirmed by a HEARTBEAT, at most `max_tries` times, then [`OffboardState::Failed`].

mod types;

pub use types::{OffboardConfig, OffboardFailure, OffboardState};

use mavlink::dialects::common::{MavCmd, MavResult};

use super::messages::command_long;
use super::telemetry::{ARDUCOPTER_MODE_GUIDED, Autopilot, LandedState, PX4_MAIN_MODE_OFFBOARD, VehicleReport};
use super::{Endpoint, MavMessage};

/// COMPONENT_ARM_DISARM param2 that forces a disarm (PX4 `Commander.cpp`, ArduPilot `GCS.h`).
const FORCE_DISARM_MAGIC: f32 = 21196.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    Mode,
    Arm,
    Takeoff,
    /// Disarm; `forced` with the magic param2 (emergency stop).
    Disarm {
        forced: bool,
    },
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    step: Step,
    tries: u32,
    last_sent_ns: Option<u64>,
    last_nack: Option<MavResult>,
    /// A disarm the vehicle accepted at this time; awaiting the HEARTBEAT that confirms it.
    accepted_ns: Option<u64>,
}

/// A requested stop of the motors.
#[derive(Debug, Clone, Copy)]
struct Stop {
    since_ns: u64,
    forced: bool,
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
    engage_ns: Option<u64>,
    stop: Option<Stop>,
    mode_confirmed_ns: Option<u64>,
    armed_confirmed_ns: Option<u64>,
    last_armed: Option<bool>,
    landed: Option<LandedState>,
    airborne_seen: bool,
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
            engage_ns: None,
            stop: None,
            mode_confirmed_ns: None,
            armed_confirmed_ns: None,
            last_armed: None,
            landed: None,
            airborne_seen: false,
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

    /// The last landed state the vehicle reported (EXTENDED_SYS_STATE), if any.
    pub fn landed_state(&self) -> Option<LandedState> {
        self.landed
    }

    /// When [`engage`](Self::engage) took effect (ns), if it did.
    pub fn engaged_at_ns(&self) -> Option<u64> {
        self.engage_ns
    }

    /// Whether the station should stream setpoints now: always for PX4 (the stream must precede
    /// offboard), only once engaged for ArduCopter (targets on the ground cancel its takeoff).
    pub fn wants_setpoints(&self) -> bool {
        self.autopilot != Some(Autopilot::ArduPilot) || self.state == OffboardState::Engaged
    }

    /// The station's go-ahead at `t_ns` (`Command::Arm`): from now on the sequencer may switch
    /// the mode and arm (PX4 still only after 1 s of setpoints). Before the first HEARTBEAT it
    /// takes effect at that HEARTBEAT. Repeated calls change nothing; after a disarm, an
    /// emergency stop or a failure it is ignored.
    pub fn engage(&mut self, t_ns: u64) {
        let waiting = matches!(self.state, OffboardState::WaitingForHeartbeat | OffboardState::Standby);
        if self.engage_ns.is_some() || !waiting {
            return;
        }
        self.engage_ns = Some(t_ns);
        if self.state == OffboardState::Standby {
            self.leave_standby();
        }
    }

    /// Stop the motors (`Command::StopMotors`, for a vehicle on the ground): from `t_ns` on, send
    /// COMPONENT_ARM_DISARM param1 = 0 until a HEARTBEAT shows the vehicle disarmed. Cancels any
    /// step in progress; works in every state. Ignored while disarming already, and once
    /// stopped ([`OffboardState::Disarmed`], or `Failed(EmergencyStop)`) unless the vehicle has
    /// been armed again since.
    pub fn disarm(&mut self, t_ns: u64) {
        let stopped =
            matches!(self.state, OffboardState::Disarmed | OffboardState::Failed(OffboardFailure::EmergencyStop));
        if self.state == OffboardState::Disarming || (stopped && !self.armed_now()) {
            return;
        }
        self.begin_stop(t_ns, false);
    }

    /// Emergency stop (`Command::EmergencyStop`): from `t_ns` on, send the forced disarm
    /// (param2 = 21196, honoured in the air) until a HEARTBEAT shows the vehicle disarmed, then
    /// `Failed(EmergencyStop)`. Overrides a plain disarm in progress; repeated calls change
    /// nothing until it is confirmed.
    pub fn emergency_stop(&mut self, t_ns: u64) {
        if self.stop.is_some_and(|s| s.forced) && (self.state == OffboardState::Disarming || !self.armed_now()) {
            return;
        }
        self.begin_stop(t_ns, true);
    }

    /// A setpoint was sent at `t_ns`.
    pub fn on_setpoint_sent(&mut self, t_ns: u64) {
        let broken = self.last_setpoint_ns.is_none_or(|l| t_ns.saturating_sub(l) >= self.cfg.max_setpoint_gap_ns);
        if broken {
            self.stream_start_ns = Some(t_ns);
        }
        self.last_setpoint_ns = Some(t_ns);
    }

    /// A report from the vehicle arrived at `t_ns`.
    pub fn on_report(&mut self, t_ns: u64, r: &VehicleReport) {
        match *r {
            VehicleReport::Heartbeat { autopilot, armed, offboard_or_guided, .. } => {
                self.on_heartbeat(t_ns, autopilot, armed, offboard_or_guided);
            }
            VehicleReport::CommandAck { command, result } => self.on_ack(t_ns, command, result),
            VehicleReport::LocalPosition { state, .. } => self.on_height(state.pos_world.z),
            VehicleReport::ExtendedSysState { landed } => {
                self.landed = Some(landed);
                self.airborne_seen |= landed.airborne();
            }
            VehicleReport::Battery { .. }
            | VehicleReport::BatteryStatus(_)
            | VehicleReport::StatusText(_)
            | VehicleReport::RadioStatus(_) => {}
        }
    }

    /// The next message to send at `t_ns`, if any (call until `None`). Also detects timeouts.
    pub fn poll(&mut self, t_ns: u64) -> Option<MavMessage> {
        match self.state {
            OffboardState::Failed(_) | OffboardState::Disarmed | OffboardState::WaitingForHeartbeat => return None,
            OffboardState::Disarming => return self.poll_stop(t_ns),
            _ => {}
        }
        if self.last_heartbeat_ns.is_some_and(|h| t_ns.saturating_sub(h) >= self.cfg.heartbeat_timeout_ns) {
            self.fail(OffboardFailure::HeartbeatLost);
            return None;
        }
        if self.state == OffboardState::Standby {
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
        self.transmit(t_ns)
    }

    fn stream_alive(&self, t_ns: u64) -> bool {
        self.last_setpoint_ns.is_some_and(|l| t_ns.saturating_sub(l) < self.cfg.max_setpoint_gap_ns)
    }

    /// The last HEARTBEAT showed the vehicle armed (unknown counts as armed: stop anyway).
    fn armed_now(&self) -> bool {
        self.last_armed != Some(false)
    }

    fn fail(&mut self, why: OffboardFailure) {
        self.pending = None;
        self.state = OffboardState::Failed(why);
    }

    fn start(&mut self, step: Step) {
        self.state = match step {
            Step::Mode => OffboardState::RequestingMode,
            Step::Arm | Step::Takeoff => OffboardState::Arming,
            Step::Disarm { .. } => OffboardState::Disarming,
        };
        self.pending = Some(Pending { step, tries: 0, last_sent_ns: None, last_nack: None, accepted_ns: None });
    }

    /// Standby -> the first step of the engagement for the detected autopilot.
    fn leave_standby(&mut self) {
        match self.autopilot {
            Some(Autopilot::Px4) => self.state = OffboardState::WarmingUp,
            Some(Autopilot::ArduPilot) => self.start(Step::Mode),
            Some(Autopilot::Other) | None => {}
        }
    }

    fn begin_stop(&mut self, t_ns: u64, forced: bool) {
        self.stop = Some(Stop { since_ns: t_ns, forced });
        self.climb = None;
        self.start(Step::Disarm { forced });
    }

    /// A HEARTBEAT received at or after the stop request shows the vehicle disarmed.
    fn stop_confirmed(&mut self) {
        self.pending = None;
        self.state = match self.stop {
            Some(Stop { forced: true, .. }) => OffboardState::Failed(OffboardFailure::EmergencyStop),
            _ => OffboardState::Disarmed,
        };
    }

    /// The current engagement step succeeded at `t_ns` (acknowledged or confirmed by a HEARTBEAT).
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
            Step::Disarm { .. } => self.stop_confirmed(),
        }
    }

    fn on_heartbeat(&mut self, t_ns: u64, autopilot: Autopilot, armed: bool, offboard_or_guided: bool) {
        self.last_heartbeat_ns = Some(t_ns);
        self.last_armed = Some(armed);
        self.autopilot.get_or_insert(autopilot);
        let stopped_since = |s: Option<Stop>| s.is_some_and(|s| t_ns >= s.since_ns);
        match self.state {
            OffboardState::WaitingForHeartbeat => {
                if autopilot == Autopilot::Other {
                    return self.fail(OffboardFailure::UnsupportedAutopilot);
                }
                self.state = OffboardState::Standby;
                if self.engage_ns.is_some() {
                    self.leave_standby();
                }
            }
            OffboardState::Disarming if !armed && stopped_since(self.stop) => self.stop_confirmed(),
            OffboardState::Disarming => self.disarm_contradicted(t_ns),
            // A stop whose retries ran out, done after all (PX4 refuses a disarm until its land
            // detector is sure, then disarms by itself): still the end that was asked for.
            OffboardState::Failed(_) if !armed && stopped_since(self.stop) => self.stop_confirmed(),
            OffboardState::Standby | OffboardState::Disarmed | OffboardState::Failed(_) => {}
            OffboardState::WarmingUp
            | OffboardState::RequestingMode
            | OffboardState::Arming
            | OffboardState::Engaged => {
                self.engagement_heartbeat(t_ns, armed, offboard_or_guided);
            }
        }
    }

    /// A HEARTBEAT while engaging or engaged.
    fn engagement_heartbeat(&mut self, t_ns: u64, armed: bool, offboard_or_guided: bool) {
        let after = |since: Option<u64>| since.is_some_and(|s| t_ns >= s.saturating_add(self.cfg.confirm_grace_ns));
        // Disarmed first: PX4 may also change mode when it disarms after landing.
        if after(self.armed_confirmed_ns) && !armed {
            return self.disarmed_by_vehicle();
        }
        if after(self.mode_confirmed_ns) && !offboard_or_guided {
            return self.fail(OffboardFailure::LeftMode);
        }
        match self.pending.map(|p| p.step) {
            Some(Step::Mode) if offboard_or_guided => self.step_done(t_ns, Step::Mode),
            Some(Step::Arm) if armed => self.step_done(t_ns, Step::Arm),
            _ => {}
        }
    }

    /// The vehicle disarmed without being asked: the normal end if it reports ON_GROUND after
    /// having been in the air; otherwise a failure.
    fn disarmed_by_vehicle(&mut self) {
        match (self.landed, self.airborne_seen) {
            (Some(LandedState::OnGround), true) => {
                self.pending = None;
                self.climb = None;
                self.state = OffboardState::Disarmed;
            }
            (Some(LandedState::OnGround), false) => self.fail(OffboardFailure::DisarmedBeforeTakeoff),
            _ => self.fail(OffboardFailure::Disarmed),
        }
    }

    /// Still armed while disarming: an acceptance older than the grace did not take effect, so
    /// the disarm is sent again.
    fn disarm_contradicted(&mut self, t_ns: u64) {
        let grace = self.cfg.confirm_grace_ns;
        if let Some(p) = self.pending.as_mut()
            && p.accepted_ns.is_some_and(|a| t_ns >= a.saturating_add(grace))
        {
            p.accepted_ns = None;
        }
    }

    fn on_ack(&mut self, t_ns: u64, command: MavCmd, result: MavResult) {
        let Some(p) = self.pending.as_mut() else { return };
        if command != command_of(p.step) {
            return;
        }
        match result {
            // A disarm counts once a HEARTBEAT shows it; the acceptance only stops the resends.
            MavResult::MAV_RESULT_ACCEPTED if matches!(p.step, Step::Disarm { .. }) => p.accepted_ns = Some(t_ns),
            MavResult::MAV_RESULT_ACCEPTED => {
                let step = p.step;
                self.step_done(t_ns, step);
            }
            // Still working: wait a full retry interval before resending.
            MavResult::MAV_RESULT_IN_PROGRESS => p.last_sent_ns = Some(t_ns),
            other => p.last_nack = Some(other),
        }
    }

    fn on_height(&mut self, z_m: f64) {
        self.last_z = Some(z_m);
        if let Some((t0, z0)) = self.climb {
            let z0 = z0.unwrap_or(z_m);
            self.climb = Some((t0, Some(z0)));
            if z_m - z0 >= 0.8 * f64::from(self.cfg.takeoff_alt_m) {
                self.climb = None;
                self.state = OffboardState::Engaged;
            }
        }
    }

    /// While disarming: resend until confirmed; an accepted disarm waits for its HEARTBEAT up to
    /// the heartbeat timeout. Heartbeat loss does not stop the resends (the uplink may work).
    fn poll_stop(&mut self, t_ns: u64) -> Option<MavMessage> {
        let timeout = self.cfg.heartbeat_timeout_ns;
        let p = self.pending.as_mut()?;
        if let Some(accepted) = p.accepted_ns {
            if t_ns.saturating_sub(accepted) < timeout {
                return None;
            }
            p.accepted_ns = None;
        }
        self.transmit(t_ns)
    }

    /// The pending command, when its retry interval is over; gives up after `max_tries`.
    fn transmit(&mut self, t_ns: u64) -> Option<MavMessage> {
        let mut p = self.pending?;
        if p.last_sent_ns.is_some_and(|l| t_ns.saturating_sub(l) < self.cfg.retry_ns) {
            return None;
        }
        if p.tries >= self.cfg.max_tries {
            self.give_up(t_ns, &p);
            return None;
        }
        let confirmation = u8::try_from(p.tries).unwrap_or(u8::MAX);
        p.tries += 1;
        p.last_sent_ns = Some(t_ns);
        self.pending = Some(p);
        Some(command_long(self.target, command_of(p.step), self.params(p.step), confirmation))
    }

    fn give_up(&mut self, t_ns: u64, p: &Pending) {
        let command = command_of(p.step);
        let silent = self.last_heartbeat_ns.is_none_or(|h| t_ns.saturating_sub(h) >= self.cfg.heartbeat_timeout_ns);
        self.fail(match p.last_nack {
            Some(result) => OffboardFailure::Rejected { command, result },
            None if silent && matches!(p.step, Step::Disarm { .. }) => OffboardFailure::HeartbeatLost,
            None => OffboardFailure::NoAck { command, tries: p.tries },
        });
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
            Step::Disarm { forced } => {
                let magic = if forced { FORCE_DISARM_MAGIC } else { 0.0 };
                [0.0, magic, 0.0, 0.0, 0.0, 0.0, 0.0]
            }
        }
    }
}

fn command_of(step: Step) -> MavCmd {
    match step {
        Step::Mode => MavCmd::MAV_CMD_DO_SET_MODE,
        Step::Arm | Step::Disarm { .. } => MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        Step::Takeoff => MavCmd::MAV_CMD_NAV_TAKEOFF,
    }
}
