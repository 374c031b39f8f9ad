//! Qualisys Track Manager real-time protocol (QTM RT): pure codec, no I/O.
//!
//! A QTM RT connection is TCP to port 22223 (the base port 22222 plus one), which speaks
//! little-endian from its first byte; 22224 is the big-endian twin and 22222 itself speaks the
//! legacy version 1.0 (not implemented). Every packet is `u32 size` (header included),
//! `u32 type`, then the body (see [`PacketType`]). String packets (commands, XML, errors) are
//! NUL-terminated. A data packet (type 3) carries `u64 timestamp (µs)`, `u32 frame number`,
//! `u32 component count` and components, each `u32 size` (its 8-byte header included),
//! `u32 type`, body. The 6D component (type 5) is `u32 body count`, `u16 2D drop rate`,
//! `u16 2D out-of-sync rate`, then per body 3 `f32` position (mm) and a 3x3 `f32` rotation
//! matrix in column-major order; 6D residual (type 11) adds one `f32` residual per body.
//! An untracked body is all NaN.
//!
//! Layouts checked against qualisys/qualisys_python_sdk (`qtm_rt/packet.py`, `receiver.py`,
//! `protocol.py`; PyPI `qtm-rt` 3.1.0) and qualisys/qualisys_cpp_sdk (`RTPacket.cpp`,
//! `RTProtocol.cpp`); see `docs/qualisys.md`.

mod command;
mod data;
mod packet;
mod pose;
mod wire;
mod xml;

pub use command::{
    ClientCommand, GET_PARAMETERS_6D, STREAM_FRAMES_STOP, StreamRate, WELCOME, parse_command, parse_version_set,
    stream_frames, version_command,
};
pub use data::{Body6d, Body6dResidual, Component, DataPacket, SixD, SixDResidual};
pub use packet::{Packet, PacketType, RawPacket, decode_packet, encode_packet, split_packet};
pub use xml::{XmlError, body_names, six_d_parameters_xml};

/// QTM's little-endian RT port (base port 22222 + 1).
pub const DEFAULT_PORT: u16 = 22223;

/// Size of the packet header (`u32 size, u32 type`).
pub const HEADER_LEN: usize = 8;

/// Largest packet the decoder accepts (QTM sends far smaller 6D packets; images can be large,
/// but this codec never asks for them).
pub const MAX_PACKET_LEN: usize = 1 << 24;

/// Component type of 6D data (position and rotation matrix).
pub const COMPONENT_6D: u32 = 5;

/// Component type of 6D data with residuals.
pub const COMPONENT_6D_RESIDUAL: u32 = 11;

/// Errors decoding QTM RT bytes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The size field is smaller than the header or larger than [`MAX_PACKET_LEN`]: the stream
    /// has lost its framing.
    #[error("packet size {0} out of range")]
    BadSize(u32),
    /// A structure ends before its declared end.
    #[error("{what} truncated: need {need} bytes, have {have}")]
    Truncated {
        /// What was being read.
        what: &'static str,
        /// Bytes needed.
        need: usize,
        /// Bytes available.
        have: usize,
    },
    /// A component's size does not match its content.
    #[error("component type {kind}: size {size} does not fit its content ({expected} expected)")]
    ComponentSize {
        /// Component type.
        kind: u32,
        /// Declared size (header included).
        size: u32,
        /// Size its counts imply, or the room left.
        expected: u64,
    },
    /// Bytes left over after the declared components.
    #[error("{0} bytes after the last component")]
    TrailingBytes(usize),
    /// A string packet is not UTF-8.
    #[error("string packet is not UTF-8")]
    NotUtf8,
    /// A string packet has a NUL before its end.
    #[error("string packet has an interior NUL")]
    InteriorNul,
    /// An event packet whose body is not one byte.
    #[error("event packet of {0} bytes (1 expected)")]
    BadEvent(usize),
}

/// Errors encoding QTM RT packets.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// A string to send contains a NUL (QTM strings are NUL-terminated).
    #[error("string contains a NUL")]
    Nul,
    /// The packet would exceed [`MAX_PACKET_LEN`].
    #[error("packet of {0} bytes is too large")]
    TooLarge(usize),
    /// [`Packet::Other`] or [`Component::Other`] with a type this codec encodes itself.
    #[error("type {0} has its own variant")]
    ReservedType(u32),
}
