//! Telemetry in: the vehicle messages we read, decoded into ENU/SI [`VehicleReport`]s.

use mavlink::dialects::common::{MavAutopilot, MavCmd, MavLandedState, MavModeFlag, MavResult, MavType};
use skein_types::{State, Vec3};

use super::MavMessage;
use super::frames::ned_to_enu;

/// PX4 main mode MANUAL (`px4_custom_mode.h`).
pub const PX4_MAIN_MODE_MANUAL: u8 = 1;
/// PX4 main mode POSCTL (position hold with sticks centred).
pub const PX4_MAIN_MODE_POSCTL: u8 = 3;
/// PX4 main mode OFFBOARD.
pub const PX4_MAIN_MODE_OFFBOARD: u8 = 6;
/// ArduCopter flight mode STABILIZE (`ArduCopter/mode.h`).
pub const ARDUCOPTER_MODE_STABILIZE: u32 = 0;
/// ArduCopter flight mode GUIDED.
pub const ARDUCOPTER_MODE_GUIDED: u32 = 4;
/// ArduCopter flight mode LOITER (position hold).
pub const ARDUCOPTER_MODE_LOITER: u32 = 5;
/// ArduCopter flight mode LAND.
pub const ARDUCOPTER_MODE_LAND: u32 = 9;

/// PX4's HEARTBEAT `custom_mode` for a main mode (bits 16-23) and sub mode (bits 24-31).
pub fn px4_custom_mode(main_mode: u8, sub_mode: u8) -> u32 {
    (u32::from(main_mode) << 16) | (u32::from(sub_mode) << 24)
}

/// The PX4 main mode in a HEARTBEAT `custom_mode` (bits 16-23).
pub fn px4_main_mode(custom_mode: u32) -> u8 {
    ((custom_mode >> 16) & 0xff) as u8
}

/// Which flight stack a vehicle runs (from its HEARTBEAT).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Autopilot {
    /// PX4 (`MAV_AUTOPILOT_PX4`).
    Px4,
    /// ArduPilot (`MAV_AUTOPILOT_ARDUPILOTMEGA`); modes are read with ArduCopter's numbering.
    ArduPilot,
    /// Anything else.
    Other,
}

/// Where a vehicle says it is (EXTENDED_SYS_STATE `landed_state`, `MAV_LANDED_STATE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LandedState {
    /// `MAV_LANDED_STATE_UNDEFINED` (0): the vehicle does not know.
    Undefined,
    /// `MAV_LANDED_STATE_ON_GROUND` (1): landed (PX4: its land detector's `landed`; ArduCopter:
    /// `land_complete`).
    OnGround,
    /// `MAV_LANDED_STATE_IN_AIR` (2).
    InAir,
    /// `MAV_LANDED_STATE_TAKEOFF` (3): taking off in an automatic mode.
    Takeoff,
    /// `MAV_LANDED_STATE_LANDING` (4): landing in an automatic mode.
    Landing,
}

impl LandedState {
    /// On the ground (`Some(true)`), off it (`Some(false)`: in the air, taking off or landing),
    /// or unknown (`None`).
    pub fn on_ground(self) -> Option<bool> {
        match self {
            LandedState::Undefined => None,
            LandedState::OnGround => Some(true),
            LandedState::InAir | LandedState::Takeoff | LandedState::Landing => Some(false),
        }
    }

    /// Off the ground: in the air, taking off or landing.
    pub fn airborne(self) -> bool {
        self.on_ground() == Some(false)
    }

    /// The wire value.
    pub fn to_mav(self) -> MavLandedState {
        match self {
            LandedState::Undefined => MavLandedState::MAV_LANDED_STATE_UNDEFINED,
            LandedState::OnGround => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
            LandedState::InAir => MavLandedState::MAV_LANDED_STATE_IN_AIR,
            LandedState::Takeoff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
            LandedState::Landing => MavLandedState::MAV_LANDED_STATE_LANDING,
        }
    }

    /// From the wire value.
    pub fn from_mav(state: MavLandedState) -> Self {
        match state {
            MavLandedState::MAV_LANDED_STATE_UNDEFINED => LandedState::Undefined,
            MavLandedState::MAV_LANDED_STATE_ON_GROUND => LandedState::OnGround,
            MavLandedState::MAV_LANDED_STATE_IN_AIR => LandedState::InAir,
            MavLandedState::MAV_LANDED_STATE_TAKEOFF => LandedState::Takeoff,
            MavLandedState::MAV_LANDED_STATE_LANDING => LandedState::Landing,
        }
    }
}

/// Telemetry from a vehicle, decoded (ENU world, SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VehicleReport {
    /// HEARTBEAT of a vehicle (not of a ground station).
    Heartbeat {
        /// Flight stack.
        autopilot: Autopilot,
        /// `MAV_MODE_FLAG_SAFETY_ARMED` set.
        armed: bool,
        /// The autopilot-specific mode, raw.
        custom_mode: u32,
        /// PX4 main mode OFFBOARD, or ArduCopter GUIDED.
        offboard_or_guided: bool,
    },
    /// LOCAL_POSITION_NED, converted to ENU.
    LocalPosition {
        /// Position and velocity in the world frame.
        state: State,
        /// The vehicle's time since boot (ms).
        time_boot_ms: u32,
    },
    /// COMMAND_ACK.
    CommandAck {
        /// The command acknowledged.
        command: MavCmd,
        /// Its result.
        result: MavResult,
    },
    /// SYS_STATUS battery fields (sent only when the voltage is known).
    Battery {
        /// Battery voltage (V).
        volts: f64,
        /// Remaining charge (%), when the vehicle knows it.
        remaining_pct: Option<u8>,
    },
    /// EXTENDED_SYS_STATE: whether the vehicle is on the ground (its VTOL state is not read).
    ExtendedSysState {
        /// The landed state.
        landed: LandedState,
    },
}

/// Decodes the vehicle messages we use (HEARTBEAT, LOCAL_POSITION_NED, COMMAND_ACK, SYS_STATUS,
/// EXTENDED_SYS_STATE); `None` for anything else, for a ground station's
/// HEARTBEAT, for non-finite positions and for an unknown battery voltage.
pub fn vehicle_report(msg: &MavMessage) -> Option<VehicleReport> {
    match msg {
        MavMessage::HEARTBEAT(h) => {
            if h.mavtype == MavType::MAV_TYPE_GCS || h.autopilot == MavAutopilot::MAV_AUTOPILOT_INVALID {
                return None;
            }
            let autopilot = match h.autopilot {
                MavAutopilot::MAV_AUTOPILOT_PX4 => Autopilot::Px4,
                MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Autopilot::ArduPilot,
                _ => Autopilot::Other,
            };
            let offboard_or_guided = match autopilot {
                Autopilot::Px4 => px4_main_mode(h.custom_mode) == PX4_MAIN_MODE_OFFBOARD,
                Autopilot::ArduPilot => h.custom_mode == ARDUCOPTER_MODE_GUIDED,
                Autopilot::Other => false,
            };
            Some(VehicleReport::Heartbeat {
                autopilot,
                armed: h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                custom_mode: h.custom_mode,
                offboard_or_guided,
            })
        }
        MavMessage::LOCAL_POSITION_NED(p) => {
            let pos = ned_to_enu(Vec3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z)));
            let vel = ned_to_enu(Vec3::new(f64::from(p.vx), f64::from(p.vy), f64::from(p.vz)));
            let state = State { pos_world: pos, vel_world: vel };
            state.is_finite().then_some(VehicleReport::LocalPosition { state, time_boot_ms: p.time_boot_ms })
        }
        MavMessage::COMMAND_ACK(a) => Some(VehicleReport::CommandAck { command: a.command, result: a.result }),
        MavMessage::SYS_STATUS(s) => (s.voltage_battery != u16::MAX).then(|| VehicleReport::Battery {
            volts: f64::from(s.voltage_battery) / 1000.0,
            remaining_pct: u8::try_from(s.battery_remaining).ok().map(|p| p.min(100)),
        }),
        MavMessage::EXTENDED_SYS_STATE(e) => {
            Some(VehicleReport::ExtendedSysState { landed: LandedState::from_mav(e.landed_state) })
        }
        _ => None,
    }
}
