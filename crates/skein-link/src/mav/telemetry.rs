//! Telemetry in: the vehicle messages we read, decoded into ENU/SI [`VehicleReport`]s.

use mavlink::dialects::common::{MavAutopilot, MavCmd, MavModeFlag, MavResult, MavType};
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
}

/// Decodes the vehicle messages we use; `None` for anything else, for a ground station's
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
        _ => None,
    }
}
