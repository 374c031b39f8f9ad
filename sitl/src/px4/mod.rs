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
//! - `None` from [`Px4Model::active_setpoint`] means hold: stay where you are (motors off when
//!   disarmed).
//!
//! On the ground (PX4 `land_detector/MulticopterLandDetector.cpp`, `land_detector_params_mc`,
//! `commander/Commander.cpp`; ArduCopter `land_detector.cpp`, `mode_land.cpp`,
//! `AP_Arming_Copter.cpp`):
//! - land detector: disarmed is landed; armed, landed once resting on the floor for
//!   `LNDMC_TRIG_TIME` = 1 s (PX4: three stages of a third each; ArduCopter
//!   `LAND_DETECTOR_TRIGGER_SEC` = 1 s), in the air as soon as it leaves the floor. Its thrust
//!   and rotation criteria are not modelled: floor contact stands for them.
//! - PX4 auto-disarm (`handleAutoDisarm`): landed for `COM_DISARM_LAND` = 2 s after having
//!   taken off since arming, or `COM_DISARM_PRFLT` = 10 s after arming without taking off.
//! - a normal disarm (COMPONENT_ARM_DISARM param1 = 0) only when landed or on the floor (PX4
//!   `landed || maybe_landed`, else TEMPORARILY_REJECTED; ArduCopter `land_complete`, else
//!   FAILED); param2 = 21196 forces it anywhere: motors off, the vehicle falls.
//! - MAV_CMD_NAV_LAND (21), or DO_SET_MODE to ArduCopter LAND (9): land where you are, PX4
//!   AUTO_LAND descending at `MPC_LAND_SPEED` = 0.7 m/s then auto-disarming, ArduCopter LAND
//!   at `LAND_SPEED` = 0.5 m/s disarming as soon as landed.
//! - EXTENDED_SYS_STATE: ON_GROUND when landed, LANDING in a land mode, TAKEOFF during
//!   ArduCopter's NAV_TAKEOFF, else IN_AIR.
//! - STATUSTEXT when it arms, disarms (and why), refuses a disarm, takes off, lands and loses the
//!   offboard stream, in the autopilot's words ([`news`], with the sources read);
//!   BATTERY_STATUS of a 4S pack (PX4 `mavlink/streams/BATTERY_STATUS.hpp`: cells in
//!   `voltages`, unused ones UINT16_MAX, `voltages_ext` 0, id 0 for the first battery).
//!
//! Read in the sources: PX4's land detector stages and `LNDMC_*` defaults, `Commander::disarm`
//! (landed or maybe landed unless forced) and the ARM_DISARM handler (21196, denial answered
//! TEMPORARILY_REJECTED), `handleAutoDisarm`, `BAT1_V_EMPTY` 3.5 V; ArduCopter's
//! `AP_Arming_Copter::disarm` (GCS disarm needs `land_complete` unless forced) and
//! `ModeLand::gps_run` (disarm once landed). From memory, not re-read: ArduCopter's
//! `LAND_SPEED` default (50 cm/s), `LAND_DETECTOR_TRIGGER_SEC` (1 s), its FAILED answer to a
//! refused disarm, PX4's `BAT1_V_CHARGED` default (4.05 V) and its AUTO/LAND custom mode
//! numbers (main 4, sub 6).
//!
//! Not modelled: RC, GCS link loss, pre-arm checks, ArduCopter's `DISARM_DELAY`, partial type
//! masks (ignored fields read as 0).

use skein_link::mav::{
    self, ARDUCOPTER_MODE_GUIDED, ARDUCOPTER_MODE_LAND, ARDUCOPTER_MODE_LOITER, ARDUCOPTER_MODE_STABILIZE, Autopilot,
    Endpoint, MavCmd, MavHeader, MavMessage, MavResult, Message, PX4_MAIN_MODE_MANUAL, PX4_MAIN_MODE_OFFBOARD,
    PX4_MAIN_MODE_POSCTL,
    common::{EXTENDED_SYS_STATE_DATA, MavLandedState, MavType, MavVtolState},
};
use skein_types::{Setpoint, State, Vec3};

pub mod news;
use news::{DisarmReason, News, Outbox};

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
/// Resting on the floor this long is landed (PX4 `LNDMC_TRIG_TIME`; ArduCopter
/// `LAND_DETECTOR_TRIGGER_SEC`) (ns).
pub const LAND_TRIGGER_NS: u64 = 1_000_000_000;
/// PX4 `COM_DISARM_LAND`: landed this long after a flight disarms (ns).
pub const COM_DISARM_LAND_NS: u64 = 2_000_000_000;
/// PX4 `COM_DISARM_PRFLT`: armed this long without taking off disarms (ns).
pub const COM_DISARM_PRFLT_NS: u64 = 10_000_000_000;
/// PX4 `MPC_LAND_SPEED` (m/s).
pub const PX4_LAND_SPEED_MPS: f64 = 0.7;
/// ArduCopter `LAND_SPEED` (m/s).
pub const ARDUCOPTER_LAND_SPEED_MPS: f64 = 0.5;
/// The magic param2 of COMPONENT_ARM_DISARM that forces a disarm in the air.
pub const FORCE_DISARM_MAGIC: f32 = 21196.0;
/// Cells of a simulated MAVLink vehicle's pack (4S).
pub const PACK_CELLS: f64 = 4.0;
/// PX4 main mode AUTO and its sub mode LAND (`px4_custom_mode.h`).
const PX4_MAIN_MODE_AUTO: u8 = 4;
const PX4_SUB_MODE_AUTO_LAND: u8 = 6;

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
    /// Landing where it is: PX4 AUTO_LAND / ArduCopter LAND.
    Land,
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
    ground: Ground,
    land_from: Option<(u64, Vec3)>,
    outbox: Outbox,
}

/// The land detector and auto-disarm's memory.
#[derive(Debug, Clone, Copy, Default)]
struct Ground {
    on_floor: bool,
    floor_since_ns: Option<u64>,
    landed: bool,
    landed_since_ns: Option<u64>,
    armed_at_ns: u64,
    taken_off: bool,
    auto_disarms: u32,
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
            ground: Ground { landed: true, ..Ground::default() },
            land_from: None,
            outbox: Outbox::default(),
        }
    }

    /// Everything the vehicle has said so far (`t_ns`, what), whether sent yet or not.
    pub fn news(&self) -> &[(u64, News)] {
        self.outbox.said()
    }

    /// STATUSTEXT frames to send now: what was said and not yet sent, once a ground station has
    /// been heard (PX4: a GCS HEARTBEAT; ArduPilot: any frame), texts older than 5 s dropped.
    pub fn status_texts(&mut self, t_ns: u64) -> Vec<MavMessage> {
        self.outbox.take(t_ns, self.autopilot)
    }

    fn say(&mut self, t_ns: u64, news: News) {
        self.outbox.say(t_ns, self.autopilot, news);
    }

    /// The land detector's verdict: on the ground (always when disarmed).
    pub fn landed(&self) -> bool {
        self.ground.landed
    }

    /// Auto-disarms so far (PX4 `COM_DISARM_LAND` / `COM_DISARM_PRFLT`, ArduCopter LAND).
    pub fn auto_disarms(&self) -> u32 {
        self.ground.auto_disarms
    }

    /// Whether the plant rests on the floor now (call every step, before [`Self::tick`]).
    pub fn set_on_floor(&mut self, on_floor: bool) {
        self.ground.on_floor = on_floor;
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
        let gcs = matches!(msg, MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_GCS);
        if gcs || self.autopilot == Autopilot::ArduPilot {
            self.outbox.connect();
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
                    (Autopilot::ArduPilot, ARDUCOPTER_MODE_LAND) => {
                        self.enter_land(t_ns);
                        return MavResult::MAV_RESULT_ACCEPTED;
                    }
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
                    self.say(t_ns, News::Armed);
                    self.armed = true;
                    self.home_z = self.state.map(|s| s.pos_world.z);
                    self.takeoff = None;
                    self.airborne = false;
                    self.ground.armed_at_ns = t_ns;
                    self.ground.taken_off = false;
                }
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if p[0] == 0.0 => {
                let forced = p[1].round() == FORCE_DISARM_MAGIC;
                if !forced && self.armed && !(self.ground.landed || self.ground.on_floor) {
                    self.say(t_ns, News::DisarmDenied);
                    return match self.autopilot {
                        Autopilot::ArduPilot => MavResult::MAV_RESULT_FAILED,
                        _ => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                    };
                }
                if self.armed {
                    self.say(t_ns, News::Disarmed(DisarmReason::Command));
                }
                self.disarm();
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_NAV_LAND => {
                self.enter_land(t_ns);
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF if self.autopilot == Autopilot::ArduPilot => self.on_takeoff(p[6]),
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    fn disarm(&mut self) {
        self.armed = false;
        self.takeoff = None;
        self.airborne = false;
        self.setpoint = None;
        self.land_from = None;
        self.ground.landed = true;
    }

    fn enter_land(&mut self, t_ns: u64) {
        self.mode = FlightMode::Land;
        self.land_from = self.state.map(|s| (t_ns, s.pos_world));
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

    /// Time passes: PX4's offboard-loss failsafe (`COM_OF_LOSS_T`), the land detector and
    /// auto-disarm.
    pub fn tick(&mut self, t_ns: u64) {
        let lost = self.last_setpoint_ns.is_none_or(|l| t_ns.saturating_sub(l) >= COM_OF_LOSS_T_NS);
        if self.mode == FlightMode::Offboard && lost {
            self.mode = FlightMode::Hold;
            self.offboard_losses += 1;
            if self.armed {
                self.say(t_ns, News::OffboardLost);
            }
        }
        let was_landed = self.ground.landed;
        self.detect_land(t_ns);
        if self.armed && self.ground.landed != was_landed {
            self.say(t_ns, if self.ground.landed { News::Landing } else { News::Takeoff });
        }
        if self.armed && self.auto_disarm_due(t_ns) {
            let why = if self.ground.taken_off { DisarmReason::Landing } else { DisarmReason::Preflight };
            self.say(t_ns, News::Disarmed(why));
            self.disarm();
            self.ground.auto_disarms += 1;
        }
    }

    fn detect_land(&mut self, t_ns: u64) {
        let g = &mut self.ground;
        g.floor_since_ns = if g.on_floor { Some(g.floor_since_ns.unwrap_or(t_ns)) } else { None };
        let was = g.landed;
        g.landed = !self.armed
            || (g.on_floor && (was || g.floor_since_ns.is_some_and(|s| t_ns.saturating_sub(s) >= LAND_TRIGGER_NS)));
        if !g.landed {
            g.taken_off = true;
        }
        if g.landed != was || g.landed_since_ns.is_none() {
            g.landed_since_ns = Some(t_ns);
        }
    }

    fn auto_disarm_due(&self, t_ns: u64) -> bool {
        let g = &self.ground;
        let landed_for = g.landed_since_ns.filter(|_| g.landed).map_or(0, |s| t_ns.saturating_sub(s));
        match self.autopilot {
            Autopilot::ArduPilot => self.mode == FlightMode::Land && g.landed,
            _ if g.taken_off => g.landed && landed_for >= COM_DISARM_LAND_NS,
            _ => t_ns.saturating_sub(g.armed_at_ns) >= COM_DISARM_PRFLT_NS,
        }
    }

    /// The land mode's descent: straight down from where it started, at the land speed.
    fn land_setpoint(&self, t_ns: u64) -> Option<Setpoint> {
        let (t0, from) = self.land_from?;
        let speed = if self.autopilot == Autopilot::ArduPilot { ARDUCOPTER_LAND_SPEED_MPS } else { PX4_LAND_SPEED_MPS };
        let z = from.z - speed * t_ns.saturating_sub(t0) as f64 * 1e-9;
        Setpoint::new(Vec3::new(from.x, from.y, z), Vec3::new(0.0, 0.0, -speed), Vec3::zeros(), 0.0).ok()
    }

    /// EXTENDED_SYS_STATE (send at a few Hz): the landed state; not a VTOL.
    pub fn extended_sys_state(&self) -> MavMessage {
        let landed_state = if self.ground.landed {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        } else if self.mode == FlightMode::Land {
            MavLandedState::MAV_LANDED_STATE_LANDING
        } else if self.takeoff.is_some() {
            MavLandedState::MAV_LANDED_STATE_TAKEOFF
        } else {
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        };
        MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state,
        })
    }

    /// What the vehicle tracks at `t_ns`; `None` means hold where it is (or stay on the ground).
    pub fn active_setpoint(&self, t_ns: u64) -> Option<Setpoint> {
        if !self.armed {
            return None;
        }
        let age = self.last_setpoint_ns.map_or(u64::MAX, |l| t_ns.saturating_sub(l));
        match (self.autopilot, self.mode) {
            (_, FlightMode::Land) => self.land_setpoint(t_ns),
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
            (Autopilot::ArduPilot, FlightMode::Land) => ARDUCOPTER_MODE_LAND,
            (Autopilot::ArduPilot, _) => ARDUCOPTER_MODE_GUIDED,
            (_, FlightMode::Land) => mav::px4_custom_mode(PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LAND),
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

    /// SYS_STATUS of a 4S pack of cells at `cell_v` (V): pack voltage and remaining charge
    /// (PX4's linear estimate, [`crate::battery::remaining_pct`]).
    pub fn sys_status(&self, cell_v: f64) -> MavMessage {
        mav::sys_status(PACK_CELLS * cell_v, Self::remaining(cell_v))
    }

    /// BATTERY_STATUS of the same 4S pack: battery 0, four cells at `cell_v` (V; the world's
    /// battery model drains them alike), the same remaining charge, current not measured.
    pub fn battery_status(&self, cell_v: f64) -> MavMessage {
        mav::battery_status(0, &[cell_v; PACK_CELLS as usize], Self::remaining(cell_v), None)
    }

    fn remaining(cell_v: f64) -> Option<u8> {
        cell_v.is_finite().then(|| crate::battery::remaining_pct(cell_v).round() as u8)
    }
}

#[cfg(test)]
mod tests;
