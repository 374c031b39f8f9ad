//! The handshake: a client's connect request (id 0) and the server's info (id 1).
//!
//! Both start with the SDK's `sSender`: a 256-byte NUL-padded application name, the
//! application's version and its NatNet version (4 bytes each). From NatNet 3.0 the server adds
//! `sSender_Server`'s high-resolution clock frequency (`u64`), data port (`u16`), multicast flag
//! (`bool`, one byte) and multicast group (4 bytes): 279 bytes in all, as libmotioncapture's
//! `sResponse` reads them. SDK 4 clients append `sConnectionOptions` (`bool subscribedDataOnly`,
//! `u8 BitstreamVersion[4]`) to their sender; libmotioncapture sends an empty connect and the
//! `natnet` package sends `"Ping\0"`.

use std::net::Ipv4Addr;

use super::wire::{Reader, Writer};
use super::{DecodeError, EncodeError, Version};

/// Length of the name field of `sSender`.
pub const NAME_LEN: usize = 256;
/// Length of `sSender`: name and two versions.
pub const SENDER_LEN: usize = NAME_LEN + 8;
/// Length of a NatNet 3.0+ server info payload.
pub const SERVER_INFO_LEN: usize = SENDER_LEN + 8 + 2 + 1 + 4;

/// `sSender`: who is talking.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sender {
    /// Application name (at most 255 bytes of UTF-8).
    pub name: String,
    /// Application version, `[major, minor, build, revision]`.
    pub version: [u8; 4],
    /// NatNet version the application speaks.
    pub natnet_version: Version,
}

impl Sender {
    fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let name = r.fixed_str(NAME_LEN)?;
        let version = r.quad()?;
        let natnet_version = Version::from_bytes(r.quad()?);
        Ok(Self { name, version, natnet_version })
    }

    fn write(&self, w: &mut Writer) -> Result<(), EncodeError> {
        w.fixed_str("application name", &self.name, NAME_LEN)?;
        w.bytes(&self.version);
        w.bytes(&self.natnet_version.to_bytes());
        Ok(())
    }
}

/// `sConnectionOptions`, appended to the sender of an SDK 4 connect request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ConnectionOptions {
    /// Only stream what the client subscribed to.
    pub subscribed_data_only: bool,
    /// Bitstream version the client asks for (all zero: the server's own).
    pub bitstream_version: Version,
}

/// Payload of a connect request (id 0).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Connect {
    /// Nothing (libmotioncapture, the NatNet 3 packet client).
    Empty,
    /// An `sSender`, optionally `sConnectionOptions`, then whatever else the client appended.
    Sender {
        /// Who connects (SDK clients put `"Ping"` in the name).
        sender: Sender,
        /// The options, when the payload has at least their 5 bytes.
        options: Option<ConnectionOptions>,
        /// Bytes after the options (the SDK samples append a NUL or padding).
        tail: Vec<u8>,
    },
    /// Any other payload, kept as it is (the `natnet` package sends `"Ping\0"`; a payload
    /// whose first 256 bytes hold no NUL-terminated UTF-8 name is kept raw too).
    Raw(Vec<u8>),
}

impl Connect {
    /// The bitstream version the client asks for, if it asks for one.
    pub fn requested_version(&self) -> Option<Version> {
        match self {
            Self::Sender { options: Some(o), .. } if o.bitstream_version != Version::default() => {
                Some(o.bitstream_version)
            }
            _ => None,
        }
    }

    pub(super) fn decode(payload: &[u8]) -> Result<Self, DecodeError> {
        if payload.is_empty() {
            return Ok(Self::Empty);
        }
        if payload.len() < SENDER_LEN {
            return Ok(Self::Raw(payload.to_vec()));
        }
        let mut r = Reader::new(payload);
        let Ok(sender) = Sender::read(&mut r) else {
            return Ok(Self::Raw(payload.to_vec()));
        };
        let options = if r.remaining() >= 5 {
            let subscribed_data_only = r.u8()? != 0;
            Some(ConnectionOptions { subscribed_data_only, bitstream_version: Version::from_bytes(r.quad()?) })
        } else {
            None
        };
        Ok(Self::Sender { sender, options, tail: r.rest().to_vec() })
    }

    pub(super) fn encode(&self, w: &mut Writer) -> Result<(), EncodeError> {
        match self {
            Self::Empty => {}
            Self::Raw(b) => w.bytes(b),
            Self::Sender { sender, options, tail } => {
                sender.write(w)?;
                if let Some(o) = options {
                    w.u8(u8::from(o.subscribed_data_only));
                    w.bytes(&o.bitstream_version.to_bytes());
                }
                w.bytes(tail);
            }
        }
        Ok(())
    }
}

/// What a NatNet 3.0+ server adds to its info: clock and connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnectionInfo {
    /// Ticks per second of the frame suffix's high-resolution timestamps.
    pub clock_frequency: u64,
    /// Data port the server streams to (multicast) or reports (unicast).
    pub data_port: u16,
    /// Whether the server streams multicast; if false, clients connect unicast.
    pub multicast: bool,
    /// Multicast group.
    pub multicast_group: Ipv4Addr,
}

/// Payload of a server info (id 1), the answer to a connect request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServerInfo {
    /// The server application and the NatNet version it streams.
    pub sender: Sender,
    /// Clock and connection (NatNet 3.0+ servers; `None` from older ones).
    pub connection: Option<ConnectionInfo>,
}

impl ServerInfo {
    pub(super) fn decode(payload: &[u8]) -> Result<Self, DecodeError> {
        let len = payload.len();
        if len != SENDER_LEN && len < SERVER_INFO_LEN {
            return Err(DecodeError::BadLength { what: "server info", len });
        }
        let mut r = Reader::new(payload);
        let sender = Sender::read(&mut r)?;
        if len == SENDER_LEN {
            return Ok(Self { sender, connection: None });
        }
        let clock_frequency = r.u64()?;
        let data_port = r.u16()?;
        let multicast = r.u8()? != 0;
        let multicast_group = Ipv4Addr::from(r.quad()?);
        Ok(Self { sender, connection: Some(ConnectionInfo { clock_frequency, data_port, multicast, multicast_group }) })
    }

    pub(super) fn encode(&self, w: &mut Writer) -> Result<(), EncodeError> {
        self.sender.write(w)?;
        if let Some(c) = &self.connection {
            w.u64(c.clock_frequency);
            w.u16(c.data_port);
            w.u8(u8::from(c.multicast));
            w.bytes(&c.multicast_group.octets());
        }
        Ok(())
    }
}
