//! Drone URIs: the scheme picks the transport.

use std::fmt;

/// A parsed drone URI.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum LinkUri {
    /// `sitl://NAME`: the in-process simulated drone NAME.
    Sitl {
        /// Name of the simulated vehicle.
        name: String,
    },
}

/// Why a URI was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UriError {
    /// No `scheme://`.
    #[error("`{0}` is not a URI (expected scheme://...)")]
    NoScheme(String),
    /// A scheme skein knows of but this build cannot fly yet.
    #[error("transport `{scheme}` is not available in this build (supported: sitl://)")]
    Unsupported {
        /// The scheme.
        scheme: String,
    },
    /// A scheme nobody knows.
    #[error("unknown URI scheme `{0}` (supported: sitl://)")]
    UnknownScheme(String),
    /// A malformed part.
    #[error("bad URI `{uri}`: {reason}")]
    Malformed {
        /// The URI.
        uri: String,
        /// What is wrong.
        reason: String,
    },
}

impl std::str::FromStr for LinkUri {
    type Err = UriError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (scheme, rest) = s.split_once("://").ok_or_else(|| UriError::NoScheme(s.to_string()))?;
        match scheme {
            "sitl" => {
                let ok = !rest.is_empty() && rest.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
                if !ok {
                    return Err(UriError::Malformed {
                        uri: s.to_string(),
                        reason: "sitl:// needs a name of letters, digits, '_' or '-'".into(),
                    });
                }
                Ok(Self::Sitl { name: rest.to_string() })
            }
            "radio" | "udp" | "usb" | "mavlink+udp" | "mavlink+serial" => {
                Err(UriError::Unsupported { scheme: scheme.to_string() })
            }
            other => Err(UriError::UnknownScheme(other.to_string())),
        }
    }
}

impl fmt::Display for LinkUri {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Sitl { name } => write!(f, "sitl://{name}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_prints_sitl_uris() {
        let u: LinkUri = "sitl://cf3".parse().unwrap();
        assert_eq!(u, LinkUri::Sitl { name: "cf3".into() });
        assert_eq!(u.to_string(), "sitl://cf3");
    }

    #[test]
    fn rejects_malformed_uris_with_reasons() {
        assert!(matches!("cf3".parse::<LinkUri>(), Err(UriError::NoScheme(_))));
        assert!(matches!("sitl://".parse::<LinkUri>(), Err(UriError::Malformed { .. })));
        assert!(matches!("sitl://a b".parse::<LinkUri>(), Err(UriError::Malformed { .. })));
        assert!(matches!("radio://0/80/2M/E7E7E7E7E7".parse::<LinkUri>(), Err(UriError::Unsupported { .. })));
        assert!(matches!("ftp://x".parse::<LinkUri>(), Err(UriError::UnknownScheme(_))));
    }
}
