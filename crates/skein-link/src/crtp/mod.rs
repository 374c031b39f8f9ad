//! CRTP codec (Crazyflie): pure, no I/O. See `docs/crtp.md`.
//!
//! [`encode`] turns a [`CrtpMessage`] into one complete CRTP packet (header byte + payload,
//! at most 31 bytes): exactly what cflib's `udp://` driver puts in one datagram, and what a
//! Crazyradio transport hands to the radio. [`decode`] is its inverse and is total: any byte
//! slice gives a message or a typed [`CrtpError`], never a panic.
//!
//! Units: every field is SI in our world frame (m, m/s, m/s², rad, s) as `f64`, except where
//! the field name says otherwise (`yaw_deg`, `yaw_rate_dps`, `remain_valid_ms`): those are
//! what the wire carries and are kept so that nothing is converted behind the caller's back.
//! Fields that travel as `i16` millimetres (full-state setpoint, packed poses) are rounded to
//! the nearest millimetre; values that do not fit are refused with [`CrtpError::OutOfRange`],
//! never clamped.
//!
//! Decoding is strict so that `decode` and `encode` are inverse on valid packets: exact
//! lengths, booleans only 0 or 1, finite floats, quaternions that some unit quaternion
//! compresses to. The link bits of the header (bits 3:2) are ignored.
//!
//! The log (port 5) and parameter (port 2) subsystems have codecs of their own, one per
//! direction ([`encode_log_request`], [`decode_log_response`], [`encode_param_request`], ...,
//! and their tables of contents, [`Toc`]), and [`telemetry::TelemetryClient`] is the pure
//! state machine that fetches the tables, starts log blocks, sets parameters and turns what
//! comes back into [`crate::Telemetry`].

mod header;
mod high_level;
mod localization;
mod logging;
mod param;
mod quat;
mod reply;
mod setpoint;
mod supervisor;
pub mod telemetry;
mod toc;
mod value;
mod wire;

pub use header::{
    NULL_PACKET, PORT_COMMANDER_GENERIC, PORT_HIGH_LEVEL, PORT_LINK, PORT_LOCALIZATION, PORT_LOG, PORT_PARAM,
    PORT_PLATFORM, PORT_SUPERVISOR, channel_of, header, is_null, port_of,
};
pub use localization::{MAX_PACKED_POSES, MAX_PACKED_POSITIONS, pack_poses, pack_positions};
pub use logging::{
    LOG_CMD_APPEND_V2, LOG_CMD_CREATE_V2, LOG_CMD_DELETE, LOG_CMD_RESET, LOG_CMD_START, LOG_CMD_START_MS, LOG_CMD_STOP,
    LOG_MAX_DATA, LOG_MAX_VARS_PER_PACKET, LOG_TIMESTAMP_MAX_MS, LogData, LogRequest, LogResponse, LogVarSetting,
    decode_log_request, decode_log_response, decode_log_values, encode_log_request, encode_log_response,
    encode_log_values,
};
pub use param::{
    PARAM_ENOENT, PARAM_EXTENDED_PERSISTENT, ParamRequest, ParamResponse, decode_param_request, decode_param_response,
    encode_param_request, encode_param_response,
};
pub use quat::{compress_quat, decompress_quat};
pub use reply::{Reply, reply};
pub use setpoint::full_state;
pub use toc::{PARAM_FLAG_CORE, PARAM_FLAG_EXTENDED, PARAM_FLAG_READ_ONLY, Toc, TocCache, TocError, TocItem, TocKind};
pub use value::{Value, ValueType, f32_from_fp16, fp16_from_f32};

use skein_types::{UnitQuaternion, Vec3};

/// Largest CRTP payload (bytes after the header byte), as `CRTP_MAX_DATA_SIZE` in the firmware
/// and `CRTPPacket.MAX_DATA_SIZE` in cflib.
pub const MAX_PAYLOAD: usize = 30;

/// Largest CRTP packet: header byte + [`MAX_PAYLOAD`].
pub const MAX_PACKET: usize = MAX_PAYLOAD + 1;

/// The first CRTP protocol version with the supervisor port (9) for arming and emergency stop;
/// older firmware takes those on the platform and localization ports (see
/// [`encode_for_protocol`]).
pub const SUPERVISOR_PROTOCOL_VERSION: u32 = 12;

/// The oldest CRTP protocol version [`encode_for_protocol`] can target: from 9 on, cflib 0.1.34
/// sends `velocity_world` as type 8 and `go_to` as `go_to_2`.
pub const MIN_PROTOCOL_VERSION: u32 = 9;

/// One CRTP message we send to (or, in SITL, receive as) a Crazyflie.
#[derive(Debug, Clone, PartialEq)]
pub enum CrtpMessage {
    /// Generic setpoint type 0: stop the motors (the drone falls).
    Stop,
    /// Generic setpoint type 7: absolute position (m, f32) and yaw (degrees, f32).
    Position {
        /// Position (m).
        pos_world: Vec3,
        /// Yaw (degrees, as on the wire).
        yaw_deg: f64,
    },
    /// Generic setpoint type 8: world-frame velocity (m/s, f32) and yaw rate (deg/s, f32).
    VelocityWorld {
        /// Velocity (m/s).
        vel_world: Vec3,
        /// Yaw rate (degrees per second, as on the wire).
        yaw_rate_dps: f64,
    },
    /// Generic setpoint type 6: position (mm), velocity (mm/s), acceleration (mm/s²) as `i16`,
    /// a compressed attitude quaternion and body rates (mrad/s, `i16`).
    FullState {
        /// Position (m), sent in whole millimetres.
        pos_world: Vec3,
        /// Velocity (m/s), sent in whole mm/s.
        vel_world: Vec3,
        /// Acceleration (m/s²), sent in whole mm/s².
        acc_world: Vec3,
        /// Attitude, world from body; sent compressed (see [`compress_quat`]).
        quat: UnitQuaternion<f64>,
        /// Body rates roll, pitch, yaw (rad/s), sent in whole mrad/s.
        rates_rps: Vec3,
    },
    /// Generic commander meta command 0: stop streaming setpoints; the current one stays valid
    /// for `remain_valid_ms`, then the high-level commander may take over.
    NotifySetpointsStop {
        /// How long the last setpoint stays valid (ms).
        remain_valid_ms: u32,
    },
    /// High-level commander `takeoff_2` (command 7).
    Takeoff {
        /// Group mask (0 = all drones).
        group_mask: u8,
        /// Absolute target height (m).
        height_m: f64,
        /// Target yaw (rad); ignored if `use_current_yaw`.
        yaw_rad: f64,
        /// Keep the current yaw instead of `yaw_rad`.
        use_current_yaw: bool,
        /// Time to reach the height (s).
        duration_s: f64,
    },
    /// High-level commander `land_2` (command 8).
    Land {
        /// Group mask (0 = all drones).
        group_mask: u8,
        /// Absolute target height (m).
        height_m: f64,
        /// Target yaw (rad); ignored if `use_current_yaw`.
        yaw_rad: f64,
        /// Keep the current yaw instead of `yaw_rad`.
        use_current_yaw: bool,
        /// Time to reach the height (s).
        duration_s: f64,
    },
    /// High-level commander `go_to_2` (command 12), with the `linear` byte cflib 0.1.34 sends.
    GoTo {
        /// Group mask (0 = all drones).
        group_mask: u8,
        /// `pos` and `yaw_rad` are relative to the current setpoint.
        relative: bool,
        /// Straight-line interpolation instead of the smooth 7th-order polynomial.
        linear: bool,
        /// Target position (m).
        pos: Vec3,
        /// Target yaw (rad).
        yaw_rad: f64,
        /// Time to get there (s).
        duration_s: f64,
    },
    /// High-level commander stop (command 3): stop the trajectory and the motors.
    HighLevelStop {
        /// Group mask (0 = all drones).
        group_mask: u8,
    },
    /// Localization channel 0: external position (m, f32), e.g. from motion capture.
    ExtPosition {
        /// Measured position (m).
        pos_world: Vec3,
    },
    /// Localization generic channel, type 8: external pose (m and quaternion, f32).
    ExtPose {
        /// Measured position (m).
        pos_world: Vec3,
        /// Measured attitude, world from body. Decoded values are kept exactly as sent (not
        /// renormalised), so their norm may differ from 1 by up to 1e-3.
        quat: UnitQuaternion<f64>,
    },
    /// Localization generic channel, type 9: up to [`MAX_PACKED_POSES`] poses for the broadcast
    /// address; each drone picks the entry with its `id`.
    ExtPosePacked(Vec<PackedPose>),
    /// Localization channel 2: up to [`MAX_PACKED_POSITIONS`] positions for the broadcast address.
    ExtPositionPacked(Vec<PackedPosition>),
    /// Supervisor arm (`true`) or disarm (`false`) request.
    Arm(bool),
    /// Supervisor emergency stop: motors off, drone locked until reboot.
    EmergencyStop,
    /// Supervisor emergency-stop watchdog keep-alive: once sent, it must be repeated within
    /// 1000 ms or the drone stops as for [`CrtpMessage::EmergencyStop`].
    EmergencyStopWatchdog,
}

/// One body of an [`CrtpMessage::ExtPosePacked`] packet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PackedPose {
    /// Last byte of the drone's radio address.
    pub id: u8,
    /// Position (m), sent in whole millimetres.
    pub pos_world: Vec3,
    /// Attitude, sent compressed (see [`compress_quat`]).
    pub quat: UnitQuaternion<f64>,
}

/// One body of an [`CrtpMessage::ExtPositionPacked`] packet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PackedPosition {
    /// Last byte of the drone's radio address.
    pub id: u8,
    /// Position (m), sent in whole millimetres.
    pub pos_world: Vec3,
}

/// Why a message could not be encoded or a packet decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CrtpError {
    /// The packet has no header byte.
    #[error("empty CRTP packet")]
    Empty,
    /// The packet is longer than a header byte and [`MAX_PAYLOAD`] bytes.
    #[error("CRTP packet of {len} bytes (at most {MAX_PACKET})")]
    TooLong {
        /// Length of the packet (bytes, header included).
        len: usize,
    },
    /// A port we do not decode.
    #[error("unknown CRTP port {port}")]
    UnknownPort {
        /// The port.
        port: u8,
    },
    /// A channel we do not decode on a known port.
    #[error("unknown channel {channel} on CRTP port {port}")]
    UnknownChannel {
        /// The port.
        port: u8,
        /// The channel.
        channel: u8,
    },
    /// A message type (first payload byte) we do not decode on a known port and channel.
    #[error("unknown message type {kind} on CRTP port {port} channel {channel}")]
    UnknownType {
        /// The port.
        port: u8,
        /// The channel.
        channel: u8,
        /// The type or command byte.
        kind: u8,
    },
    /// The payload length does not match the message type.
    #[error("payload of {got} bytes, expected {expected}")]
    BadLength {
        /// Expected payload length (bytes after the header); for packed messages, the nearest
        /// valid length.
        expected: usize,
        /// Actual payload length.
        got: usize,
    },
    /// A value to encode, or a decoded `f32`, is NaN or infinite.
    #[error("non-finite {field}")]
    NonFinite {
        /// The field.
        field: &'static str,
    },
    /// A finite value does not fit its wire type (`i16` millimetres, or `f32`).
    #[error("{field} = {value} does not fit its wire type")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// The value, in the message's units.
        value: f64,
    },
    /// More bodies than fit one packed packet.
    #[error("{got} bodies in one packed packet (at most {max})")]
    TooManyBodies {
        /// Bodies that fit.
        max: usize,
        /// Bodies given.
        got: usize,
    },
    /// A boolean byte other than 0 or 1.
    #[error("boolean {field} = {value} (must be 0 or 1)")]
    BadBool {
        /// The field.
        field: &'static str,
        /// The byte received.
        value: u8,
    },
    /// A quaternion that is not (close to) unit, or a compressed one that no unit quaternion
    /// compresses to.
    #[error("invalid quaternion in {field}")]
    BadQuaternion {
        /// The field.
        field: &'static str,
    },
    /// A name that cannot travel: a NUL or a character beyond ISO-8859-1 to encode, a missing
    /// terminator or an extra string to decode.
    #[error("invalid text in {field}")]
    BadText {
        /// The field.
        field: &'static str,
    },
    /// More items (log variables) than one packet carries.
    #[error("{got} items in one packet (at most {max})")]
    TooManyItems {
        /// Items that fit.
        max: usize,
        /// Items given.
        got: usize,
    },
    /// Something the firmware has that this codec does not implement (memory log variables,
    /// logging a 64-bit value).
    #[error("not supported: {what}")]
    Unsupported {
        /// What.
        what: &'static str,
    },
    /// [`encode_for_protocol`] cannot target this protocol version.
    #[error("CRTP protocol version {version} is not supported (at least {MIN_PROTOCOL_VERSION})")]
    UnsupportedProtocol {
        /// The version asked for.
        version: u32,
    },
}

/// Encode `msg` as one complete CRTP packet (header + payload, at most [`MAX_PACKET`] bytes),
/// in the form cflib 0.1.34 sends to current firmware (CRTP protocol 12). Link bits are set to
/// `0b11` as cflib does.
///
/// # Errors
/// [`CrtpError::NonFinite`] for a NaN or infinite field, [`CrtpError::OutOfRange`] for a value
/// that does not fit its wire type, [`CrtpError::TooManyBodies`] for an overfull packed message.
pub fn encode(msg: &CrtpMessage) -> Result<Vec<u8>, CrtpError> {
    match msg {
        CrtpMessage::Stop => Ok(setpoint::stop()),
        CrtpMessage::Position { pos_world, yaw_deg } => setpoint::position(pos_world, *yaw_deg),
        CrtpMessage::VelocityWorld { vel_world, yaw_rate_dps } => setpoint::velocity_world(vel_world, *yaw_rate_dps),
        CrtpMessage::FullState { pos_world, vel_world, acc_world, quat, rates_rps } => {
            setpoint::full_state_packet(pos_world, vel_world, acc_world, quat, rates_rps)
        }
        CrtpMessage::NotifySetpointsStop { remain_valid_ms } => Ok(setpoint::notify_setpoints_stop(*remain_valid_ms)),
        CrtpMessage::Takeoff { group_mask, height_m, yaw_rad, use_current_yaw, duration_s } => {
            high_level::takeoff_or_land(
                high_level::Vertical::Takeoff,
                *group_mask,
                *height_m,
                *yaw_rad,
                *use_current_yaw,
                *duration_s,
            )
        }
        CrtpMessage::Land { group_mask, height_m, yaw_rad, use_current_yaw, duration_s } => {
            high_level::takeoff_or_land(
                high_level::Vertical::Land,
                *group_mask,
                *height_m,
                *yaw_rad,
                *use_current_yaw,
                *duration_s,
            )
        }
        CrtpMessage::GoTo { group_mask, relative, linear, pos, yaw_rad, duration_s } => {
            high_level::go_to(*group_mask, *relative, *linear, pos, *yaw_rad, *duration_s)
        }
        CrtpMessage::HighLevelStop { group_mask } => Ok(high_level::stop(*group_mask)),
        CrtpMessage::ExtPosition { pos_world } => localization::ext_position(pos_world),
        CrtpMessage::ExtPose { pos_world, quat } => localization::ext_pose(pos_world, quat),
        CrtpMessage::ExtPosePacked(bodies) => localization::ext_pose_packed(bodies),
        CrtpMessage::ExtPositionPacked(bodies) => localization::ext_position_packed(bodies),
        CrtpMessage::Arm(arm) => Ok(supervisor::arm(*arm)),
        CrtpMessage::EmergencyStop => Ok(supervisor::emergency_stop()),
        CrtpMessage::EmergencyStopWatchdog => Ok(supervisor::emergency_stop_watchdog()),
    }
}

/// Encode `msg` for firmware that reports CRTP protocol `version`, as cflib 0.1.34 does: from
/// [`SUPERVISOR_PROTOCOL_VERSION`] on this is [`encode`]; before it, arming goes to the
/// platform port (13, channel 0) and the emergency stop and its watchdog to the localization
/// generic channel (6/1, types 3 and 4). [`decode`] accepts both forms.
///
/// # Errors
/// As [`encode`], and [`CrtpError::UnsupportedProtocol`] below [`MIN_PROTOCOL_VERSION`].
pub fn encode_for_protocol(msg: &CrtpMessage, version: u32) -> Result<Vec<u8>, CrtpError> {
    if version < MIN_PROTOCOL_VERSION {
        return Err(CrtpError::UnsupportedProtocol { version });
    }
    if version >= SUPERVISOR_PROTOCOL_VERSION {
        return encode(msg);
    }
    match msg {
        CrtpMessage::Arm(arm) => Ok(supervisor::arm_legacy(*arm)),
        CrtpMessage::EmergencyStop => Ok(localization::emergency_stop_legacy()),
        CrtpMessage::EmergencyStopWatchdog => Ok(localization::emergency_stop_watchdog_legacy()),
        _ => encode(msg),
    }
}

/// Decode one complete CRTP packet (header + payload). Total: never panics. The header is read
/// under mask `0xF3` (link bits ignored).
///
/// # Errors
/// [`CrtpError::Empty`], [`CrtpError::TooLong`], [`CrtpError::UnknownPort`] (including the link
/// port 15 and so null packets: check [`is_null`] first), [`CrtpError::UnknownChannel`],
/// [`CrtpError::UnknownType`], [`CrtpError::BadLength`], and for invalid field values
/// [`CrtpError::NonFinite`], [`CrtpError::BadBool`], [`CrtpError::BadQuaternion`].
pub fn decode(packet: &[u8]) -> Result<CrtpMessage, CrtpError> {
    let Some((&hdr, payload)) = packet.split_first() else {
        return Err(CrtpError::Empty);
    };
    if packet.len() > MAX_PACKET {
        return Err(CrtpError::TooLong { len: packet.len() });
    }
    let (port, channel) = (port_of(hdr), channel_of(hdr));
    match port {
        PORT_COMMANDER_GENERIC => setpoint::decode(channel, payload),
        PORT_HIGH_LEVEL => high_level::decode(channel, payload),
        PORT_LOCALIZATION => localization::decode(channel, payload),
        PORT_SUPERVISOR => supervisor::decode(channel, payload),
        PORT_PLATFORM => supervisor::decode_platform(channel, payload),
        _ => Err(CrtpError::UnknownPort { port }),
    }
}

/// Split a payload into its first byte (message type or command) and the rest.
fn split_kind(payload: &[u8]) -> Result<(u8, &[u8]), CrtpError> {
    payload.split_first().map(|(&k, rest)| (k, rest)).ok_or(CrtpError::BadLength { expected: 1, got: 0 })
}
