//! NatNet (OptiTrack Motive) wire format: pure codec, no I/O. See `docs/natnet.md`.
//!
//! Every message is `u16` id, `u16` payload length, payload, little-endian; one message per
//! UDP datagram. [`encode`] builds a datagram and [`decode`] is its inverse; `decode` is
//! total: any bytes give a [`Message`] or a typed [`DecodeError`], never a panic. Model
//! definitions and frames are laid out differently per [`Version`] (3.0 to 4.x are handled),
//! so both functions take one explicitly; a client learns it from the [`ServerInfo`].
//!
//! Frames keep their rigid bodies and suffix; the other sections are walked over and counted
//! ([`SkippedCounts`]), and encoded empty. Positions are metres, orientations quaternions
//! `x y z w`, both in the server's axes (Motive streams y-up unless set to z-up; see
//! [`crate::UpAxis`]).
//!
//! Layouts follow the NatNet SDK's packet client (`PacketClient.cpp`, 4.0 and 4.1) and Python
//! client (`NatNetClient.py`, 4.x), libmotioncapture's `src/optitrack.cpp`, and the PyPI
//! clients `natnet` 0.3.0 and `new-natnet-client` 4.1.2.

mod error;
mod frame;
mod message;
mod model;
mod server_info;
mod version;
mod wire;

pub use error::{DecodeError, EncodeError};
pub use frame::{FrameOfData, FrameSuffix, RigidBodyData, SkippedCounts};
pub use message::{
    HEADER_LEN, ID_CONNECT, ID_DISCONNECT, ID_FRAME_OF_DATA, ID_KEEP_ALIVE, ID_MESSAGE_STRING, ID_MODEL_DEF,
    ID_REQUEST, ID_REQUEST_FRAME_OF_DATA, ID_REQUEST_MODEL_DEF, ID_RESPONSE, ID_SERVER_INFO, ID_UNRECOGNIZED_REQUEST,
    MAX_PAYLOAD, Message, Response, decode, encode, peek_id,
};
pub use model::{
    DESCRIPTION_ASSET, DESCRIPTION_CAMERA, DESCRIPTION_DEVICE, DESCRIPTION_FORCE_PLATE, DESCRIPTION_MARKER_SET,
    DESCRIPTION_RIGID_BODY, DESCRIPTION_SKELETON, Description, IDENTITY_XYZW, ModelDef, RigidBodyDescription,
    RigidBodyMarker,
};
pub use server_info::{
    Connect, ConnectionInfo, ConnectionOptions, NAME_LEN, SENDER_LEN, SERVER_INFO_LEN, Sender, ServerInfo,
};
pub use version::Version;

use std::net::Ipv4Addr;

/// Motive's default command port (connect, requests, and unicast frames).
pub const DEFAULT_COMMAND_PORT: u16 = 1510;
/// Motive's default data port (multicast frames).
pub const DEFAULT_DATA_PORT: u16 = 1511;
/// Motive's default multicast group.
pub const DEFAULT_MULTICAST_GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 42, 99);
