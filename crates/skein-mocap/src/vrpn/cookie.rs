//! The connection cookie both sides write first (`write_vrpn_cookie` in vrpn_Connection.C).

use super::{DecodeError, EncodeError};

/// Bytes of a cookie on the wire (`vrpn_MAGICLEN` 16 + `vrpn_ALIGN` 8).
pub const COOKIE_LEN: usize = 24;

const PREFIX: &[u8] = b"vrpn: ver. ";

/// A VRPN cookie: `vrpn: ver. MM.mm  L` and NUL padding to [`COOKIE_LEN`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cookie {
    /// Major version (07 today; peers must agree on it).
    pub major: u8,
    /// Minor version (35 today; a mismatch is only a warning in VRPN).
    pub minor: u8,
    /// Remote-logging mode the writer asks of its peer (0 none, 1 incoming, 2 outgoing, 3 both).
    pub log_mode: u8,
}

impl Cookie {
    /// The cookie of VRPN 07.35, asking for no remote logging.
    pub const CURRENT: Self = Self { major: 7, minor: 35, log_mode: 0 };

    /// True when VRPN would connect to this peer (same major version).
    pub fn is_compatible(&self) -> bool {
        self.major == Self::CURRENT.major
    }

    /// The cookie's bytes.
    pub fn encode(&self) -> Result<[u8; COOKIE_LEN], EncodeError> {
        if self.major > 99 || self.minor > 99 || self.log_mode > 3 {
            return Err(EncodeError::BadCookie);
        }
        let text = format!("vrpn: ver. {:02}.{:02}  {}", self.major, self.minor, self.log_mode);
        let mut out = [0; COOKIE_LEN];
        out[..text.len()].copy_from_slice(text.as_bytes());
        Ok(out)
    }

    /// Read a cookie from the first [`COOKIE_LEN`] bytes of `buf` (the bytes after the log
    /// mode digit are not checked, as in VRPN).
    pub fn decode(buf: &[u8]) -> Result<Self, DecodeError> {
        let b = buf.get(..COOKIE_LEN).ok_or(DecodeError::Truncated {
            what: "cookie",
            need: COOKIE_LEN,
            have: buf.len(),
        })?;
        if !b.starts_with(PREFIX) || b[13] != b'.' || &b[16..18] != b"  " {
            return Err(DecodeError::BadCookie);
        }
        let digits = |hi: u8, lo: u8| match (hi, lo) {
            (b'0'..=b'9', b'0'..=b'9') => Ok((hi - b'0') * 10 + (lo - b'0')),
            _ => Err(DecodeError::BadCookie),
        };
        let log_mode = match b[18] {
            m @ b'0'..=b'3' => m - b'0',
            _ => return Err(DecodeError::BadCookie),
        };
        Ok(Self { major: digits(b[11], b[12])?, minor: digits(b[14], b[15])?, log_mode })
    }
}
