//! Typed errors of the NatNet codec.

use super::Version;

/// Why bytes are not a NatNet message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Fewer bytes than the layout needs.
    #[error("truncated: {needed} more bytes needed at offset {at}")]
    Truncated {
        /// Offset in the payload where the read started.
        at: usize,
        /// Bytes missing.
        needed: usize,
    },
    /// A count field is negative.
    #[error("negative {what} count {count}")]
    NegativeCount {
        /// Which count.
        what: &'static str,
        /// The value read.
        count: i32,
    },
    /// A string has no terminating NUL inside its field or the payload.
    #[error("unterminated string at offset {0}")]
    Unterminated(usize),
    /// A string is not UTF-8.
    #[error("string at offset {0} is not UTF-8")]
    InvalidUtf8(usize),
    /// A data description type this version cannot skip (before 4.1 there is no byte size).
    #[error("unknown data description type {0}")]
    UnknownDescription(i32),
    /// A 4.1+ size field is negative or runs past the payload.
    #[error("bad byte size {size} at offset {at}")]
    BadSize {
        /// Offset of the size field.
        at: usize,
        /// The value read.
        size: i32,
    },
    /// A payload whose length no layout of its message has.
    #[error("{what} payload of {len} bytes")]
    BadLength {
        /// The message.
        what: &'static str,
        /// Its payload length.
        len: usize,
    },
    /// The layout of this message depends on the version, and the version is not 3.0 to 4.x.
    #[error("NatNet {0} is not supported (3.0 to 4.x are)")]
    UnsupportedVersion(Version),
}

/// Why a message cannot be encoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// The payload is longer than the `u16` length field allows.
    #[error("payload of {0} bytes exceeds 65535")]
    TooLong(usize),
    /// A string does not fit its fixed-size field (at most 255 bytes and the NUL).
    #[error("{what} is {len} bytes, at most {max} fit")]
    StringTooLong {
        /// The field.
        what: &'static str,
        /// Its length in bytes.
        len: usize,
        /// The longest that fits.
        max: usize,
    },
    /// A string contains a NUL byte (the wire terminates strings with one).
    #[error("{0} contains a NUL byte")]
    NulInString(&'static str),
    /// More elements than an `i32` count holds.
    #[error("too many {0}")]
    TooMany(&'static str),
    /// The layout of this message depends on the version, and the version is not 3.0 to 4.x.
    #[error("NatNet {0} is not supported (3.0 to 4.x are)")]
    UnsupportedVersion(Version),
}
