//! VRPN over TCP, as far as a tracker client needs it: pure codec, no I/O.
//!
//! A VRPN connection starts with both sides writing a 24-byte cookie, `vrpn: ver. 07.35`, two
//! spaces, the remote-logging mode as one digit, NUL padding ([`Cookie`]). Then each side
//! sends messages, all integers and doubles big-endian, each 8-byte aligned: a 24-byte header
//! (`u32 length` = 24 + payload length, unpadded; `u32 tv_sec`, `u32 tv_usec`, `i32 sender`,
//! `i32 type`, `u32 sequence number`) and the payload padded with zeros to a multiple of 8
//! ([`Header`], [`encode_message`], [`split_message`]). Senders (devices such as `Tracker0`)
//! and message types are named at run time: a message of type -1 (sender description) or -2
//! (type description) whose sender field is the id being named carries `u32 length` (name plus
//! NUL) and the NUL-terminated name ([`encode_name`], [`decode_name`]). A tracker's pose is the
//! type `vrpn_Tracker Pos_Quat`: `i32 sensor`, 4 bytes of alignment (the sensor again in
//! vrpn_Tracker.C), 3 `f64` position and 4 `f64` quaternion x, y, z, w ([`PosQuat`]).
//!
//! Checked against vrpn/vrpn (`vrpn_Connection.C`: `write_vrpn_cookie`, `check_vrpn_cookie`,
//! `marshall_message`, `getOneTCPMessage`, `pack_sender_description`, `pack_type_description`;
//! `vrpn_Connection.h`: system type ids, `vrpn_ALIGN`, `cName`; `vrpn_Tracker.C`:
//! `register_types`, `encode_to`); no VRPN peer is installable here, so the tests use a
//! hand-checked byte fixture. See `docs/vrpn.md`.

mod cookie;
mod message;
mod tracker;

pub use cookie::{COOKIE_LEN, Cookie};
pub use message::{
    HEADER_LEN, Header, MAX_MESSAGE_LEN, Message, RawMessage, decode_message, encode_message, split_message,
};
pub use tracker::{MAX_NAME_LEN, PosQuat, decode_name, encode_name};

/// VRPN's default server port.
pub const DEFAULT_PORT: u16 = 3883;

/// Alignment of headers and payloads.
pub const ALIGN: usize = 8;

/// Type id of a sender description.
pub const SENDER_DESCRIPTION: i32 = -1;
/// Type id of a type description.
pub const TYPE_DESCRIPTION: i32 = -2;
/// Type id of a UDP description (host and port for the unreliable channel).
pub const UDP_DESCRIPTION: i32 = -3;
/// Type id of a log description.
pub const LOG_DESCRIPTION: i32 = -4;
/// Type id of a disconnect message.
pub const DISCONNECT_MESSAGE: i32 = -5;

/// Name of the tracker pose message type.
pub const POS_QUAT_TYPE: &str = "vrpn_Tracker Pos_Quat";

/// Errors decoding VRPN bytes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Not a VRPN cookie.
    #[error("not a VRPN cookie")]
    BadCookie,
    /// The length field is below the header length or above [`MAX_MESSAGE_LEN`]: the stream has
    /// lost its framing.
    #[error("message length {0} out of range")]
    BadLength(u32),
    /// A payload shorter than its content.
    #[error("{what} truncated: need {need} bytes, have {have}")]
    Truncated {
        /// What was being read.
        what: &'static str,
        /// Bytes needed.
        need: usize,
        /// Bytes available.
        have: usize,
    },
    /// A name whose length field is 0 or whose last byte is not its only NUL.
    #[error("malformed name")]
    BadName,
    /// A name that is not UTF-8.
    #[error("name is not UTF-8")]
    NotUtf8,
}

/// Errors encoding VRPN messages.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// A name with a NUL, or longer than [`MAX_NAME_LEN`] bytes.
    #[error("name must be at most {MAX_NAME_LEN} bytes, without NUL")]
    BadName,
    /// A payload longer than a message can carry.
    #[error("payload of {0} bytes is too long")]
    TooLong(usize),
    /// Cookie fields out of range (two-digit versions, log mode 0 to 3).
    #[error("cookie field out of range")]
    BadCookie,
}
