//! A pure model (no I/O, no clock reads) of how a PX4 or ArduCopter vehicle behaves on MAVLink,
//! for the SITL: modes, arming, the offboard setpoint stream and its loss failsafe, ArduCopter's
//! GUIDED takeoff. The plant (physics) is elsewhere: it asks [`Px4Model::active_setpoint`] what
//! to track and feeds the true state back with [`Px4Model::set_state`].
//!
//! Modelled (sources: PX4 `px4_custom_mode.h`, `commander_params.c`, docs.px4.io offboard page;
//! ArduCopter `mode.h`, `mode_guided.cpp`, `takeoff.cpp`; MAVLink `common.xml`):
//! - PX4 accepts DO_SET_MODE OFFBOARD (param2 = 6) only after >= 1 s of setpoints at > 2 Hz
//!   (else `TEMPORARILY_REJECTED`); in offboard, no setpoint for `COM_OF_LOSS_T` = 1 s switches
//!   to position hold (POSCTL), our reading of the `COM_OBL_RC_ACT` default "Position mode";
//!   [`Px4Model::offboard_losses`] counts those failsafes. Re-entering offboard needs a new
//!   DO_SET_MODE.
//! - ArduCopter: GUIDED (custom mode 4), arm, NAV_TAKEOFF (param7 = altitude above the arming
//!   point). While landed it ignores position targets, and one received before lift-off cancels
//!   the takeoff (the vehicle stays on the ground). Once airborne (0.2 m above home) targets are
//!   tracked; after `GUID_TIMEOUT` = 3 s without one, the velocity and acceleration feed-forward
//!   are zeroed and the last position is held. No stream failsafe.
//! - `None` from [`Px4Model::active_setpoint`] means hold: stay where you are (on the ground when
//!   disarmed or landed). Not modelled: PX4 takeoff/land modes, auto-disarm, RC, GCS link loss,
//!   pre-arm checks, partial type masks (ignored fields read as 0).

use skein_link::mav::{
    self, ARDUCOPTER_MODE_GUIDED, ARDUCOPTER_MODE_LOITER, ARDUCOPTER_MODE_STABILIZE, Autopilot, Endpoint, MavCmd,
    MavHeader, MavMessage, MavResult, Message, PX4_MAIN_MODE_MANUAL, PX4_MAIN_MODE_OFFBOARD, PX4_MAIN_MODE_POSCTL,
};
use skein_types::{Setpoint, State, Vec3};

/// PX4 `COM_OF_LOSS_T`: offboard setpoint loss timeout (ns).
pub const COM_OF_LOSS_T_NS: u64 = 1_000_000_000;
/// PX4: setpoints must stream this long before offboard is accepted (ns).
pub const OFFBOARD_WARMUP_NS: u64 = 1_000_000_000;
/// PX4: a larger gap between setpoints breaks the stream (> 2 Hz) (ns).
pub const OFFBOARD_MAX_GAP_NS: u64 = 500_000_000;
/// ArduCopter `GUID_TIMEOUT`: feed-forward dropped after this long without a target (ns).
pub const GUID_TIMEOUT_NS: u64 = 3_000_000_000;
/// ArduCopter counts as airborne this high above home (m).
pub const AIRBORNE_M: f64 = 0.2;

/// The vehicle's flight mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlightMode {
    /// PX4 MANUAL / ArduCopter STABILIZE (the boot mode).
    Manual,
    /// Position hold: PX4 POSCTL (also the offboard-loss failsafe) / ArduCopter LOITER.
    Hold,
    /// PX4 OFFBOARD.
    Offboard,
    /// ArduCopter GUIDED.
    Guided,
}

/// The MAVLink face of one simulated PX4 or ArduCopter vehicle.
#[derive(Debug, Clone)]
pub struct Px4Model {
    autopilot: Autopilot,
    me: Endpoint,
    armed: bool,
    mode: FlightMode,
    stream_start_ns: Option<u64>,
    last_setpoint_ns: Option<u64>,
    setpoint: Option<Setpoint>,
    offboard_losses: u32,
    external_poses: u64,
    state: Option<State>,
    home_z: Option<f64>,
    takeoff: Option<Setpoint>,
    airborne: bool,
}

impl Px4Model {
    /// A disarmed vehicle in manual mode. `autopilot` picks the flavour: `ArduPilot` models
    /// ArduCopter, anything else PX4. `me` is its system/component id.
    pub fn new(autopilot: Autopilot, me: Endpoint) -> Self {
        let autopilot = if autopilot == Autopilot::ArduPilot { Autopilot::ArduPilot } else { Autopilot::Px4 };
        Px4Model {
            autopilot,
            me,
            armed: false,
            mode: FlightMode::Manual,
            stream_start_ns: None,
            last_setpoint_ns: None,
            setpoint: None,
            offboard_losses: 0,
            external_poses: 0,
            state: None,
            home_z: None,
            takeoff: None,
            airborne: false,
        }
    }

    /// Flavour: `Px4` or `ArduPilot`.
    pub fn autopilot(&self) -> Autopilot {
        self.autopilot
    }
    /// Current flight mode.
    pub fn mode(&self) -> FlightMode {
        self.mode
    }
    /// Armed (motors may spin).
    pub fn armed(&self) -> bool {
        self.armed
    }
    /// PX4 offboard-loss failsafes so far.
    pub fn offboard_losses(&self) -> u32 {
        self.offboard_losses
    }
    /// ODOMETRY / VISION_POSITION_ESTIMATE messages received (the estimator is perfect: counted only).
    pub fn external_poses(&self) -> u64 {
        self.external_poses
    }

    /// The plant's true state (call every step; ArduCopter's takeoff and landed logic use it).
    pub fn set_state(&mut self, state: &State) {
        self.state = Some(*state);
        if let (Some(home), Some(_)) = (self.home_z, self.takeoff)
            && state.pos_world.z >= home + AIRBORNE_M
        {
            self.airborne = true;
        }
    }

    fn stream_ok(&self, t_ns: u64) -> bool {
        let fresh = self.last_setpoint_ns.is_some_and(|l| t_ns.saturating_sub(l) < OFFBOARD_MAX_GAP_NS);
        fresh && self.stream_start_ns.is_some_and(|s| t_ns.saturating_sub(s) >= OFFBOARD_WARMUP_NS)
    }

    fn for_me(&self, msg: &MavMessage) -> bool {
        let sys_ok = msg.target_system_id().is_none_or(|s| s == 0 || s == self.me.sysid);
        let comp_ok = msg.target_component_id().is_none_or(|c| c == 0 || c == self.me.compid);
        sys_ok && comp_ok
    }

    /// A message from `from` arrived at `t_ns`; returns the replies (COMMAND_ACKs).
    pub fn on_message(&mut self, t_ns: u64, from: &MavHeader, msg: &MavMessage) -> Vec<MavMessage> {
        if !self.for_me(msg) {
            return Vec::new();
        }
        match msg {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(_) => {
                self.on_setpoint(t_ns, msg);
                Vec::new()
            }
            MavMessage::ODOMETRY(_) | MavMessage::VISION_POSITION_ESTIMATE(_) => {
                self.external_poses += 1;
                Vec::new()
            }
            MavMessage::COMMAND_LONG(c) => {
                let params = [c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7];
                let result = self.on_command(t_ns, c.command, &params);
                let to = Endpoint { sysid: u8::try_from(from.system_id).unwrap_or(u8::MAX), compid: from.component_id };
                vec![mav::command_ack(c.command, result, to)]
            }
            _ => Vec::new(),
        }
    }

    fn on_setpoint(&mut self, t_ns: u64, msg: &MavMessage) {
        if self.last_setpoint_ns.is_none_or(|l| t_ns.saturating_sub(l) >= OFFBOARD_MAX_GAP_NS) {
            self.stream_start_ns = Some(t_ns);
        }
        self.last_setpoint_ns = Some(t_ns);
        let Some(Ok(sp)) = mav::setpoint_from_message(msg) else { return };
        if self.autopilot == Autopilot::ArduPilot {
            if self.mode != FlightMode::Guided {
                return;
            }
            if self.armed && !self.airborne {
                self.takeoff = None; // ground handling: the takeoff is cancelled
                return;
            }
            self.takeoff = None;
        }
        self.setpoint = Some(sp);
    }

    fn on_command(&mut self, t_ns: u64, cmd: MavCmd, p: &[f32; 7]) -> MavResult {
        match cmd {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                if !p[1].is_finite() || (p[0] as u32) & 1 == 0 {
                    return MavResult::MAV_RESULT_DENIED;
                }
                let wanted = match (self.autopilot, p[1] as u32) {
                    (Autopilot::ArduPilot, ARDUCOPTER_MODE_STABILIZE) => FlightMode::Manual,
                    (Autopilot::ArduPilot, ARDUCOPTER_MODE_LOITER) => FlightMode::Hold,
                    (Autopilot::ArduPilot, ARDUCOPTER_MODE_GUIDED) => FlightMode::Guided,
                    (Autopilot::ArduPilot, _) => return MavResult::MAV_RESULT_UNSUPPORTED,
                    (_, m) if m == u32::from(PX4_MAIN_MODE_MANUAL) => FlightMode::Manual,
                    (_, m) if m == u32::from(PX4_MAIN_MODE_POSCTL) => FlightMode::Hold,
                    (_, m) if m == u32::from(PX4_MAIN_MODE_OFFBOARD) => {
                        if !self.stream_ok(t_ns) {
                            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
                        }
                        FlightMode::Offboard
                    }
                    _ => return MavResult::MAV_RESULT_UNSUPPORTED,
                };
                self.mode = wanted;
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if p[0] == 1.0 => {
                if self.mode == FlightMode::Offboard && !self.stream_ok(t_ns) {
                    return MavResult::MAV_RESULT_DENIED;
                }
                if !self.armed {
                    self.armed = true;
                    self.home_z = self.state.map(|s| s.pos_world.z);
                    self.takeoff = None;
                    self.airborne = false;
                }
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if p[0] == 0.0 => {
                self.armed = false;
                self.takeoff = None;
                self.airborne = false;
                self.setpoint = None;
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF if self.autopilot == Autopilot::ArduPilot => self.on_takeoff(p[6]),
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    fn on_takeoff(&mut self, alt_m: f32) -> MavResult {
        if !self.armed || self.mode != FlightMode::Guided {
            return MavResult::MAV_RESULT_DENIED;
        }
        let (Some(state), Some(home)) = (self.state, self.home_z) else { return MavResult::MAV_RESULT_FAILED };
        if self.airborne || !(alt_m.is_finite() && alt_m > 0.0) {
            return MavResult::MAV_RESULT_FAILED;
        }
        let target = Vec3::new(state.pos_world.x, state.pos_world.y, home + f64::from(alt_m));
        match Setpoint::hover(target) {
            Ok(sp) => {
                self.takeoff = Some(sp);
                MavResult::MAV_RESULT_ACCEPTED
            }
            Err(_) => MavResult::MAV_RESULT_FAILED,
        }
    }

    /// Time passes: PX4's offboard-loss failsafe (`COM_OF_LOSS_T`).
    pub fn tick(&mut self, t_ns: u64) {
        let lost = self.last_setpoint_ns.is_none_or(|l| t_ns.saturating_sub(l) >= COM_OF_LOSS_T_NS);
        if self.mode == FlightMode::Offboard && lost {
            self.mode = FlightMode::Hold;
            self.offboard_losses += 1;
        }
    }

    /// What the vehicle tracks at `t_ns`; `None` means hold where it is (or stay on the ground).
    pub fn active_setpoint(&self, t_ns: u64) -> Option<Setpoint> {
        if !self.armed {
            return None;
        }
        let age = self.last_setpoint_ns.map_or(u64::MAX, |l| t_ns.saturating_sub(l));
        match (self.autopilot, self.mode) {
            (Autopilot::ArduPilot, FlightMode::Guided) => {
                if let Some(sp) = self.takeoff {
                    return Some(sp);
                }
                let sp = self.setpoint.filter(|_| self.airborne)?;
                if age >= GUID_TIMEOUT_NS {
                    Setpoint::new(sp.pos_world(), Vec3::zeros(), Vec3::zeros(), sp.yaw_rad()).ok()
                } else {
                    Some(sp)
                }
            }
            (Autopilot::ArduPilot, _) => None,
            (_, FlightMode::Offboard) if age < COM_OF_LOSS_T_NS => self.setpoint,
            _ => None,
        }
    }

    /// The vehicle's `custom_mode`: PX4 main mode in bits 16-23; ArduCopter mode number.
    pub fn custom_mode(&self) -> u32 {
        match (self.autopilot, self.mode) {
            (Autopilot::ArduPilot, FlightMode::Manual) => ARDUCOPTER_MODE_STABILIZE,
            (Autopilot::ArduPilot, FlightMode::Hold) => ARDUCOPTER_MODE_LOITER,
            (Autopilot::ArduPilot, _) => ARDUCOPTER_MODE_GUIDED,
            (_, FlightMode::Manual) => mav::px4_custom_mode(PX4_MAIN_MODE_MANUAL, 0),
            (_, FlightMode::Offboard) => mav::px4_custom_mode(PX4_MAIN_MODE_OFFBOARD, 0),
            (_, _) => mav::px4_custom_mode(PX4_MAIN_MODE_POSCTL, 0),
        }
    }

    /// HEARTBEAT (send at 1 Hz): quadrotor, base_mode custom-mode flag + armed flag, custom_mode.
    pub fn heartbeat(&self) -> MavMessage {
        mav::heartbeat_vehicle(self.autopilot, self.armed, self.custom_mode())
    }

    /// LOCAL_POSITION_NED of `state` (ENU in, NED on the wire).
    pub fn local_position(&self, state: &State, time_boot_ms: u32) -> MavMessage {
        mav::local_position_ned(state, time_boot_ms)
    }

    /// SYS_STATUS with the battery voltage (V); remaining charge unknown.
    pub fn sys_status(&self, volts: f64) -> MavMessage {
        mav::sys_status(volts, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_link::mav::{MavCodec, OffboardSequencer, OffboardState, VehicleReport, vehicle_report};

    const MS: u64 = 1_000_000;
    const GCS: MavHeader = MavHeader { system_id: 255, component_id: 190, sequence: 0 };

    fn sp(z: f64) -> Setpoint {
        Setpoint::new(Vec3::new(1.0, 2.0, z), Vec3::new(0.5, 0.0, 0.0), Vec3::zeros(), std::f64::consts::FRAC_PI_2)
            .unwrap()
    }

    fn send_sp(m: &mut Px4Model, t: u64, z: f64) {
        let msg = mav::setpoint_local_ned(&sp(z), Endpoint::autopilot(1), 0);
        assert!(m.on_message(t, &GCS, &msg).is_empty());
    }

    fn command(m: &mut Px4Model, t: u64, cmd: MavCmd, p: [f32; 7]) -> MavResult {
        let replies = m.on_message(t, &GCS, &mav::command_long(Endpoint::autopilot(1), cmd, p, 0));
        match replies.as_slice() {
            [MavMessage::COMMAND_ACK(a)] => {
                assert_eq!((a.command, a.target_system, a.target_component), (cmd, 255, 190));
                a.result
            }
            other => panic!("{other:?}"),
        }
    }

    const OFFBOARD: [f32; 7] = [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    const ARM: [f32; 7] = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

    #[test]
    fn px4_offboard_needs_a_warm_stream() {
        let mut m = Px4Model::new(Autopilot::Px4, Endpoint::autopilot(1));
        assert_eq!(
            command(&mut m, 0, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        for t in (0..=900).step_by(100) {
            send_sp(&mut m, t * MS, 1.0);
        }
        assert_eq!(
            command(&mut m, 900 * MS, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        send_sp(&mut m, 1000 * MS, 1.0);
        assert_eq!(command(&mut m, 1000 * MS, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(m.mode(), FlightMode::Offboard);
        assert_eq!(m.active_setpoint(1000 * MS), None, "disarmed");
        assert_eq!(
            command(&mut m, 1000 * MS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(m.active_setpoint(1000 * MS), Some(sp(1.0)));
        let MavMessage::HEARTBEAT(h) = m.heartbeat() else { panic!() };
        assert_eq!((h.custom_mode >> 16) & 0xff, 6);
        assert!(h.base_mode.bits() & 0x80 != 0, "armed flag");
    }

    #[test]
    fn px4_offboard_loss_falls_back_to_hold() {
        let mut m = Px4Model::new(Autopilot::Px4, Endpoint::autopilot(1));
        for t in (0..=1000).step_by(100) {
            send_sp(&mut m, t * MS, 1.0);
        }
        command(&mut m, 1000 * MS, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD);
        command(&mut m, 1000 * MS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        m.tick(1900 * MS);
        assert_eq!(m.mode(), FlightMode::Offboard);
        assert!(m.active_setpoint(1900 * MS).is_some());
        m.tick(2000 * MS);
        assert_eq!((m.mode(), m.offboard_losses()), (FlightMode::Hold, 1));
        assert_eq!(m.active_setpoint(2000 * MS), None);
        assert!(m.armed());
        let MavMessage::HEARTBEAT(h) = m.heartbeat() else { panic!() };
        assert_eq!((h.custom_mode >> 16) & 0xff, 3, "POSCTL");
    }

    #[test]
    fn commands_for_others_and_bad_params_are_handled() {
        let mut m = Px4Model::new(Autopilot::Px4, Endpoint::autopilot(1));
        let other = mav::command_long(Endpoint::autopilot(2), MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM, 0);
        assert!(m.on_message(0, &GCS, &other).is_empty());
        assert!(!m.armed());
        let nan = [f32::NAN; 7];
        assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_DO_SET_MODE, nan), MavResult::MAV_RESULT_DENIED);
        assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, nan), MavResult::MAV_RESULT_UNSUPPORTED);
        assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_NAV_TAKEOFF, nan), MavResult::MAV_RESULT_UNSUPPORTED);
        assert!(m.on_message(0, &GCS, &mav::heartbeat_gcs()).is_empty());
    }

    fn ardu_ready(m: &mut Px4Model) {
        m.set_state(&State::at_rest(Vec3::new(1.0, 2.0, 0.0)));
        assert_eq!(
            command(m, 0, MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(command(m, 0, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(m.custom_mode(), 4);
    }

    #[test]
    fn ardupilot_takeoff_then_targets_then_guid_timeout() {
        let mut m = Px4Model::new(Autopilot::ArduPilot, Endpoint::autopilot(1));
        ardu_ready(&mut m);
        assert_eq!(m.active_setpoint(0), None, "landed: hold on the ground");
        let takeoff = [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, 1.5];
        assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff), MavResult::MAV_RESULT_ACCEPTED);
        let target = m.active_setpoint(0).unwrap();
        assert_eq!(target.pos_world(), Vec3::new(1.0, 2.0, 1.5));
        m.set_state(&State::at_rest(Vec3::new(1.0, 2.0, 0.5)));
        send_sp(&mut m, 100 * MS, 2.0);
        assert_eq!(m.active_setpoint(100 * MS), Some(sp(2.0)));
        let held = m.active_setpoint(3100 * MS).unwrap();
        assert_eq!((held.pos_world(), held.vel_world()), (sp(2.0).pos_world(), Vec3::zeros()));
        assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff), MavResult::MAV_RESULT_FAILED);
    }

    #[test]
    fn ardupilot_target_on_the_ground_cancels_takeoff() {
        let mut m = Px4Model::new(Autopilot::ArduPilot, Endpoint::autopilot(1));
        ardu_ready(&mut m);
        command(&mut m, 0, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        send_sp(&mut m, 50 * MS, 1.0);
        assert_eq!(m.active_setpoint(50 * MS), None);
    }

    /// The station's sequencer against this model, through real frames.
    fn fly(autopilot: Autopilot) -> (OffboardState, Px4Model) {
        let (me, gcs) = (Endpoint::autopilot(1), Endpoint::GCS);
        let mut model = Px4Model::new(autopilot, me);
        let mut seq = OffboardSequencer::new(me);
        seq.engage(0);
        let (mut up, mut down) = (MavCodec::new(gcs, Some([3; 32])), MavCodec::new(me, Some([3; 32])));
        let mut state = State::at_rest(Vec3::zeros());
        for step in 0..200u64 {
            let t = step * 50 * MS;
            let mut to_vehicle = Vec::new();
            if seq.wants_setpoints() {
                to_vehicle.push(mav::setpoint_local_ned(&sp(1.0), me, 0));
                seq.on_setpoint_sent(t);
            }
            while let Some(m) = seq.poll(t) {
                to_vehicle.push(m);
            }
            let mut to_gcs = Vec::new();
            for m in &to_vehicle {
                for (h, m) in down.decode(&up.encode(m, t).unwrap()).into_iter().map(Result::unwrap) {
                    to_gcs.extend(model.on_message(t, &h, &m));
                }
            }
            model.tick(t);
            if let Some(target) = model.active_setpoint(t) {
                state.pos_world += (target.pos_world() - state.pos_world) * 0.2; // a crude plant
            }
            model.set_state(&state);
            if step.is_multiple_of(10) {
                to_gcs.push(model.heartbeat());
            }
            to_gcs.push(model.local_position(&state, 0));
            for m in &to_gcs {
                for (_, m) in up.decode(&down.encode(m, t).unwrap()).into_iter().map(Result::unwrap) {
                    if let Some(r) = vehicle_report(&m) {
                        seq.on_report(t, &r);
                    }
                }
            }
        }
        (seq.state(), model)
    }

    #[test]
    fn sequencer_engages_the_px4_model() {
        let (state, model) = fly(Autopilot::Px4);
        assert_eq!(state, OffboardState::Engaged);
        assert_eq!((model.mode(), model.armed()), (FlightMode::Offboard, true));
    }

    #[test]
    fn sequencer_engages_the_ardupilot_model() {
        let (state, model) = fly(Autopilot::ArduPilot);
        assert_eq!(state, OffboardState::Engaged);
        assert_eq!((model.mode(), model.armed()), (FlightMode::Guided, true));
        assert!(model.active_setpoint(9_950 * MS).is_some());
        let _ = VehicleReport::Battery { volts: 0.0, remaining_pct: None };
    }
}
