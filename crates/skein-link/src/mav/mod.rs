//! MAVLink 2 codec for PX4 and ArduPilot vehicles: pure, no I/O, no clock reads.
//!
//! Layers, bottom up (see `docs/mavlink.md`):
//! - [`MavCodec`] (`frame.rs`): bytes <-> frames, sequence numbers, CRC + CRC_EXTRA, MAVLink 2
//!   signing with a replay window, stream resync. The caller owns the socket or serial port.
//! - `frames.rs`: the world frame of skein is z-up ENU with FLU bodies; MAVLink local frames are
//!   NED with FRD bodies. Every conversion lives there, both directions.
//! - `messages.rs`: builders of the messages we send (and the vehicle side, for the SITL), and
//!   [`setpoint_from_message`] reading a setpoint back.
//! - `telemetry.rs`: [`vehicle_report`] decodes what a vehicle sends into ENU/SI reports.
//! - `statustext.rs`: [`StatusTextAssembler`] joins chunked STATUSTEXTs, [`TextRepeats`] folds
//!   repeated texts into one line a second.
//! - `offboard.rs`: [`OffboardSequencer`], the pure state machine that brings a vehicle into
//!   PX4 offboard or ArduCopter GUIDED and arms it.

mod frame;
mod frames;
mod messages;
mod offboard;
mod statustext;
mod telemetry;

pub use frame::{
    CodecStats, FUTURE_WINDOW, MAX_SIGNED_STREAMS, MAX_TRACKED_SENDERS, MavCodec, SIGNING_EPOCH_UNIX_S,
    signing_timestamp,
};
pub use frames::{
    enu_to_ned, enu_yaw_to_ned, ned_to_enu, ned_yaw_to_enu, quat_enu_flu_to_ned_frd, quat_from_wxyz,
    quat_ned_frd_to_enu_flu, quat_to_wxyz, wrap_angle,
};
pub use messages::{
    SETPOINT_TYPE_MASK, battery_status, command_ack, command_long, extended_sys_state, heartbeat_gcs,
    heartbeat_vehicle, local_position_ned, odometry, radio_status, setpoint_from_message, setpoint_local_ned,
    statustext, sys_status, vision_position_estimate,
};
pub use offboard::{OffboardConfig, OffboardFailure, OffboardSequencer, OffboardState};
pub use statustext::{
    STATUSTEXT_MAX_CHUNKS, STATUSTEXT_TIMEOUT_NS, StatusText, StatusTextAssembler, TEXT_REPEAT_MEMORY,
    TEXT_REPEAT_WINDOW_NS, TextRepeats,
};
pub use telemetry::{
    ARDUCOPTER_MODE_GUIDED, ARDUCOPTER_MODE_LAND, ARDUCOPTER_MODE_LOITER, ARDUCOPTER_MODE_STABILIZE, Autopilot,
    BatteryStatus, COMP_ID_TELEMETRY_RADIO, LandedState, PX4_MAIN_MODE_MANUAL, PX4_MAIN_MODE_OFFBOARD,
    PX4_MAIN_MODE_POSCTL, RadioStatus, SIK_RADIO_SYSID, STATUSTEXT_CHUNK_LEN, StatusTextChunk, VehicleReport,
    px4_custom_mode, px4_main_mode, sik_rssi_dbm, vehicle_report,
};

/// The `mavlink` crate itself (0.21, common dialect), for code without a direct dependency.
pub use mavlink;
/// The generated `common` dialect (message structs and enums), re-exported so that crates
/// without a direct `mavlink` dependency (the SITL) can name them.
pub use mavlink::dialects::common;
pub use mavlink::dialects::common::{MavCmd, MavMessage, MavResult};
pub use mavlink::{MavHeader, Message};

/// Who we are when sending: the system and component id in every frame's header, or the
/// target of a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Endpoint {
    /// MAVLink system id (a vehicle: 1..; a ground station: 255 by convention).
    pub sysid: u8,
    /// MAVLink component id (autopilot 1, mission planner / GCS 190).
    pub compid: u8,
}

impl Endpoint {
    /// The ground station: system 255, component 190 (`MAV_COMP_ID_MISSIONPLANNER`).
    pub const GCS: Endpoint = Endpoint { sysid: 255, compid: 190 };

    /// The autopilot (component 1) of vehicle `sysid`.
    pub const fn autopilot(sysid: u8) -> Self {
        Endpoint { sysid, compid: 1 }
    }
}

/// Errors of the MAVLink codec and of the message readers. Every decode failure is typed;
/// none of them panics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MavError {
    /// The frame's checksum (CRC-16/MCRF4XX over header, payload and the message's CRC_EXTRA)
    /// does not match: corrupted bytes, or a false start of frame in garbage.
    #[error("bad CRC in frame of message {msg_id}")]
    BadCrc {
        /// Message id read from the (suspect) header.
        msg_id: u32,
    },
    /// The message id is not in the common dialect (its CRC cannot be checked).
    #[error("unknown message id {0}")]
    UnknownMessage(u32),
    /// The payload does not parse (e.g. an enum value the dialect does not define).
    #[error("malformed payload of message {msg_id}: {reason}")]
    Malformed {
        /// Message id.
        msg_id: u32,
        /// What the parser reported.
        reason: String,
    },
    /// A signing key is set and the frame is not signed.
    #[error("unsigned frame refused (signing is configured)")]
    Unsigned,
    /// The frame's signature does not match our key.
    #[error("bad signature")]
    BadSignature,
    /// The signature is valid but its timestamp is not newer than the last one accepted from
    /// the same (system, component, link), or a new stream is more than a minute old.
    #[error("replayed or stale signed frame (timestamp {timestamp}, newest accepted {newest})")]
    Replay {
        /// Timestamp of the refused frame (10 us units since 2015-01-01).
        timestamp: u64,
        /// Newest timestamp accepted for that stream (or overall, for a new stream).
        newest: u64,
    },
    /// The signature is valid but its timestamp is more than [`FUTURE_WINDOW`] (a minute) ahead
    /// of the newest timestamp known (accepted, or our own last sent).
    #[error("signed frame from the future (timestamp {timestamp}, newest known {newest})")]
    FutureTimestamp {
        /// Timestamp of the refused frame (10 us units since 2015-01-01).
        timestamp: u64,
        /// Newest timestamp known.
        newest: u64,
    },
    /// The signature is valid but [`MAX_SIGNED_STREAMS`] streams are known already.
    #[error("too many signed streams")]
    TooManyStreams,
    /// A signing key is set and the frame is MAVLink 1 (which cannot be signed).
    #[error("MAVLink 1 frame refused (signing is configured)")]
    Mavlink1Refused,
    /// The frame sets incompatibility flags we do not implement (only 0x01 "signed" is).
    #[error("unsupported incompatibility flags {0:#04x}")]
    UnsupportedIncompatFlags(u8),
    /// A datagram ended in the middle of a frame.
    #[error("truncated frame")]
    Truncated,
    /// A field that must be finite is not.
    #[error("non-finite {0}")]
    NonFinite(&'static str),
    /// A setpoint in a coordinate frame we do not read (only `MAV_FRAME_LOCAL_NED`).
    #[error("unsupported coordinate frame {0}")]
    UnsupportedFrame(u8),
    /// A setpoint type mask we do not read (force instead of acceleration).
    #[error("unsupported type mask {0:#06x}")]
    UnsupportedTypeMask(u16),
    /// The signing timestamp no longer fits in 48 bits (year 2104).
    #[error("signing timestamp overflow")]
    TimestampOverflow,
}

impl From<skein_types::NonFinite> for MavError {
    fn from(e: skein_types::NonFinite) -> Self {
        MavError::NonFinite(e.0)
    }
}
