//! Telemetry in: the vehicle messages we read, decoded into ENU/SI [`VehicleReport`]s.
//!
//! Invalid values on the wire (common.xml's `invalid` attributes: UINT16_MAX voltages, -1
//! remaining charge or current, UINT8_MAX signal strengths) decode to `None`, never to a number.

use mavlink::dialects::common::{
    BATTERY_STATUS_DATA, MavAutopilot, MavCmd, MavLandedState, MavModeFlag, MavResult, MavType, RADIO_STATUS_DATA,
    STATUSTEXT_DATA,
};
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

/// `MAV_COMP_ID_TELEMETRY_RADIO` (68, ASCII `'D'`): the component id of a telemetry radio.
pub const COMP_ID_TELEMETRY_RADIO: u8 = 68;
/// The system id a SiK radio sends its RADIO_STATUS with (ASCII `'3'`, of "3D Radio"; SiK
/// `Firmware/radio/mavlink.c` `RADIO_SOURCE_SYSTEM`).
pub const SIK_RADIO_SYSID: u8 = b'3';
/// Bytes of a STATUSTEXT chunk's text field (`char[50]`).
pub const STATUSTEXT_CHUNK_LEN: usize = 50;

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
        /// Remaining charge (%), when the vehicle knows it (0..=100; anything else is `None`).
        remaining_pct: Option<u8>,
    },
    /// BATTERY_STATUS of one battery.
    BatteryStatus(BatteryStatus),
    /// One STATUSTEXT chunk; [`super::StatusTextAssembler`] joins chunked texts.
    StatusText(StatusTextChunk),
    /// RADIO_STATUS of a telemetry radio (or of the vehicle forwarding its radio's).
    RadioStatus(RadioStatus),
    /// EXTENDED_SYS_STATE: whether the vehicle is on the ground (its VTOL state is not read).
    ExtendedSysState {
        /// The landed state.
        landed: LandedState,
    },
}

/// BATTERY_STATUS (147) of one battery, decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryStatus {
    /// The battery's `id` (PX4 numbers its first battery 0).
    pub id: u8,
    /// Pack voltage (V): the sum of the valid entries of `voltages` (not UINT16_MAX) and
    /// `voltages_ext` (not 0). That is the sum of the cells, or the total when the sender puts it
    /// in cell 0 (cells unknown), also when it is split over several entries above 65.534 V.
    /// `None` when no entry is valid.
    pub volts: Option<f64>,
    /// Valid entries summed into `volts` (the cell count when the sender reports cells).
    pub cells: u8,
    /// Remaining charge (%): `battery_remaining` in 0..=100, else (-1: not estimated) `None`.
    pub remaining_pct: Option<u8>,
    /// Current drawn (A): `current_battery` (cA), `None` for -1 (not measured).
    pub current_a: Option<f64>,
}

/// One STATUSTEXT (253) chunk as it came: the text field up to its first NUL.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StatusTextChunk {
    /// `MAV_SEVERITY` (0 emergency ... 7 debug).
    pub severity: u8,
    /// The message id chunks share; 0: a text of one chunk, to be shown at once.
    pub id: u16,
    /// This chunk's index in its message, from 0.
    pub chunk_seq: u8,
    text: [u8; STATUSTEXT_CHUNK_LEN],
    len: u8,
}

impl StatusTextChunk {
    /// A chunk of `bytes` (at most [`STATUSTEXT_CHUNK_LEN`] are kept, up to the first NUL).
    pub fn new(severity: u8, id: u16, chunk_seq: u8, bytes: &[u8]) -> Self {
        let mut text = [0u8; STATUSTEXT_CHUNK_LEN];
        let n = bytes.iter().take(STATUSTEXT_CHUNK_LEN).position(|&b| b == 0).unwrap_or(bytes.len());
        let n = n.min(STATUSTEXT_CHUNK_LEN);
        text[..n].copy_from_slice(&bytes[..n]);
        StatusTextChunk { severity, id, chunk_seq, text, len: n as u8 }
    }

    /// The text bytes before the first NUL (UTF-8 as sent; a chunk may end inside a character).
    pub fn bytes(&self) -> &[u8] {
        &self.text[..usize::from(self.len)]
    }

    /// The text field held a NUL: per common.xml the last chunk of its message.
    pub fn ends_message(&self) -> bool {
        usize::from(self.len) < STATUSTEXT_CHUNK_LEN
    }
}

/// RADIO_STATUS (109) as sent, in the radio's own units; `None` for UINT8_MAX (unknown).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RadioStatus {
    /// Signal strength at the sender (device units; SiK: see [`sik_rssi_dbm`]).
    pub rssi: Option<u8>,
    /// Signal strength at the remote end.
    pub remrssi: Option<u8>,
    /// Background noise at the sender (device units; SiK: about 2 per dB).
    pub noise: Option<u8>,
    /// Background noise at the remote end.
    pub remnoise: Option<u8>,
    /// Free transmit buffer (%).
    pub txbuf_pct: u8,
    /// Radio packets received with errors, since boot.
    pub rxerrors: u16,
    /// Radio packets whose errors were corrected, since boot.
    pub fixed: u16,
}

impl RadioStatus {
    /// The weaker of the two signal strengths in dBm, for a SiK radio (its RADIO_STATUS comes
    /// from [`SIK_RADIO_SYSID`] / [`COMP_ID_TELEMETRY_RADIO`]); `None` if neither is known.
    pub fn sik_weakest_dbm(&self) -> Option<f64> {
        let dbm = [self.rssi, self.remrssi].into_iter().flatten().map(sik_rssi_dbm);
        dbm.reduce(f64::min)
    }
}

/// A SiK radio's RSSI register value in dBm: `raw / 1.9 - 127` (the Si1000 datasheet's
/// relation), limited to [-120, 0] dBm as QGroundControl does.
pub fn sik_rssi_dbm(raw: u8) -> f64 {
    (f64::from(raw) / 1.9 - 127.0).clamp(-120.0, 0.0)
}

/// A remaining-charge field (%): 0..=100, anything else (-1: unknown) `None`.
fn remaining(pct: i8) -> Option<u8> {
    u8::try_from(pct).ok().filter(|p| *p <= 100)
}

fn battery_status(b: &BATTERY_STATUS_DATA) -> BatteryStatus {
    let cells = b.voltages.iter().filter(|&&mv| mv != u16::MAX);
    let ext = b.voltages_ext.iter().filter(|&&mv| mv != 0);
    let valid: Vec<u16> = cells.chain(ext).copied().collect();
    let mv: u32 = valid.iter().map(|&v| u32::from(v)).sum();
    BatteryStatus {
        id: b.id,
        volts: (!valid.is_empty()).then(|| f64::from(mv) / 1000.0),
        cells: valid.len() as u8,
        remaining_pct: remaining(b.battery_remaining),
        current_a: (b.current_battery != -1).then(|| f64::from(b.current_battery) / 100.0),
    }
}

fn status_text(s: &STATUSTEXT_DATA) -> StatusTextChunk {
    StatusTextChunk::new(s.severity as u8, s.id, s.chunk_seq, &s.text[..])
}

fn radio_status(r: &RADIO_STATUS_DATA) -> RadioStatus {
    let known = |v: u8| (v != u8::MAX).then_some(v);
    RadioStatus {
        rssi: known(r.rssi),
        remrssi: known(r.remrssi),
        noise: known(r.noise),
        remnoise: known(r.remnoise),
        txbuf_pct: r.txbuf,
        rxerrors: r.rxerrors,
        fixed: r.fixed,
    }
}

/// Decodes the vehicle messages we use (HEARTBEAT, LOCAL_POSITION_NED, COMMAND_ACK, SYS_STATUS,
/// EXTENDED_SYS_STATE, BATTERY_STATUS, STATUSTEXT, RADIO_STATUS); `None` for anything else, for a
/// ground station's HEARTBEAT, for non-finite positions and for an unknown SYS_STATUS voltage.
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
            remaining_pct: remaining(s.battery_remaining),
        }),
        MavMessage::BATTERY_STATUS(b) => Some(VehicleReport::BatteryStatus(battery_status(b))),
        MavMessage::STATUSTEXT(s) => Some(VehicleReport::StatusText(status_text(s))),
        MavMessage::RADIO_STATUS(r) => Some(VehicleReport::RadioStatus(radio_status(r))),
        MavMessage::EXTENDED_SYS_STATE(e) => {
            Some(VehicleReport::ExtendedSysState { landed: LandedState::from_mav(e.landed_state) })
        }
        _ => None,
    }
}
