//! Drone URIs: the scheme picks the transport. Grammar (see `docs/links.md`):
//!
//! ```text
//! sitl://NAME                                  in-process simulated drone
//! udp://IP:PORT                                Crazyflie as raw CRTP datagrams (cflib udp://, CrazySim)
//! radio://DEVICE/CHANNEL/RATE/ADDRESS          Crazyflie over a Crazyradio: RATE 250K|1M|2M, ADDRESS 10 hex digits
//! mavlink+udp://IP:PORT?sysid=N[&compid=C][&connect]   PX4/ArduPilot over UDP
//! mavlink+serial://PATH:BAUD?sysid=N[&compid=C]        PX4/ArduPilot over a serial port
//! ```
//!
//! `mavlink+udp` listens on IP:PORT (as a ground station does: PX4 SITL sends its offboard
//! link to 127.0.0.1:14540) and answers whoever speaks as system N; with `&connect` it sends
//! to IP:PORT from an ephemeral port instead. `localhost` is accepted for 127.0.0.1.

use std::{fmt, net::SocketAddr};

/// Radio data rate of a Crazyradio.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RadioRate {
    /// 250 kbit/s.
    R250K,
    /// 1 Mbit/s.
    R1M,
    /// 2 Mbit/s.
    R2M,
}

impl RadioRate {
    /// As written in a URI (`250K`, `1M`, `2M`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::R250K => "250K",
            Self::R1M => "1M",
            Self::R2M => "2M",
        }
    }
}

/// A parsed drone URI.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum LinkUri {
    /// `sitl://NAME`: the in-process simulated drone NAME.
    Sitl {
        /// Name of the simulated vehicle.
        name: String,
    },
    /// `udp://IP:PORT`: a Crazyflie spoken to as raw CRTP datagrams.
    CrtpUdp {
        /// Where the Crazyflie (or CrazySim, or `skein sitl`) listens.
        addr: SocketAddr,
    },
    /// `radio://DEVICE/CHANNEL/RATE/ADDRESS`: a Crazyflie over a Crazyradio.
    Radio {
        /// Crazyradio index on this computer.
        device: u8,
        /// Radio channel, 0..=125.
        channel: u8,
        /// Data rate.
        rate: RadioRate,
        /// 5-byte radio address; its last byte is the drone's id in packed mocap packets.
        address: [u8; 5],
    },
    /// `mavlink+udp://IP:PORT?sysid=N`: a PX4 or ArduPilot vehicle over UDP.
    MavlinkUdp {
        /// Address we listen on (or send to, with `connect`).
        addr: SocketAddr,
        /// The vehicle's MAVLink system id.
        sysid: u8,
        /// The vehicle's component id (1, the autopilot, by default).
        compid: u8,
        /// Send to `addr` instead of listening on it.
        connect: bool,
    },
    /// `mavlink+serial://PATH:BAUD?sysid=N`: a PX4 or ArduPilot vehicle over a serial port.
    MavlinkSerial {
        /// Device path, e.g. `/dev/ttyUSB0`.
        path: String,
        /// Baud rate.
        baud: u32,
        /// The vehicle's MAVLink system id.
        sysid: u8,
        /// The vehicle's component id.
        compid: u8,
    },
}

/// Why a URI was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UriError {
    /// No `scheme://`.
    #[error("`{0}` is not a URI (expected scheme://...)")]
    NoScheme(String),
    /// A scheme nobody knows.
    #[error("unknown URI scheme `{0}` (supported: sitl, udp, radio, mavlink+udp, mavlink+serial)")]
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

fn bad(uri: &str, reason: impl Into<String>) -> UriError {
    UriError::Malformed { uri: uri.to_string(), reason: reason.into() }
}

fn socket_addr(uri: &str, s: &str) -> Result<SocketAddr, UriError> {
    let s = s.strip_prefix("localhost:").map_or_else(|| s.to_string(), |port| format!("127.0.0.1:{port}"));
    s.parse().map_err(|_| bad(uri, format!("`{s}` is not IP:PORT")))
}

/// `key=value` pairs after `?`; flags without `=` get an empty value. Unknown keys are errors.
fn query<'a>(uri: &str, q: Option<&'a str>, known: &[&str]) -> Result<Vec<(&'a str, &'a str)>, UriError> {
    let Some(q) = q else { return Ok(Vec::new()) };
    q.split('&')
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (k, v) = p.split_once('=').unwrap_or((p, ""));
            if known.contains(&k) {
                Ok((k, v))
            } else {
                Err(bad(uri, format!("unknown parameter `{k}` (known: {})", known.join(", "))))
            }
        })
        .collect()
}

fn ids(uri: &str, params: &[(&str, &str)]) -> Result<(u8, u8), UriError> {
    let get = |key: &str| params.iter().find(|(k, _)| *k == key).map(|(_, v)| *v);
    let sysid = get("sysid").ok_or_else(|| bad(uri, "needs ?sysid=N (the vehicle's MAVLink system id)"))?;
    let sysid: u8 = sysid.parse().ok().filter(|&n| n > 0).ok_or_else(|| bad(uri, "sysid must be 1..=255"))?;
    let compid = match get("compid") {
        Some(c) => c.parse().ok().filter(|&n: &u8| n > 0).ok_or_else(|| bad(uri, "compid must be 1..=255"))?,
        None => 1,
    };
    Ok((sysid, compid))
}

fn radio(uri: &str, rest: &str) -> Result<LinkUri, UriError> {
    let parts: Vec<&str> = rest.split('/').collect();
    let [device, channel, rate, address] = parts[..] else {
        return Err(bad(uri, "expected radio://DEVICE/CHANNEL/RATE/ADDRESS, e.g. radio://0/80/2M/E7E7E7E7E7"));
    };
    let device = device.parse().map_err(|_| bad(uri, "DEVICE must be a number"))?;
    let channel = channel.parse().ok().filter(|&c: &u8| c <= 125).ok_or_else(|| bad(uri, "CHANNEL must be 0..=125"))?;
    let rate = match rate {
        "250K" => RadioRate::R250K,
        "1M" => RadioRate::R1M,
        "2M" => RadioRate::R2M,
        _ => return Err(bad(uri, "RATE must be 250K, 1M or 2M")),
    };
    if address.len() != 10 {
        return Err(bad(uri, "ADDRESS must be 10 hex digits"));
    }
    let mut bytes = [0u8; 5];
    for (i, b) in bytes.iter_mut().enumerate() {
        *b = u8::from_str_radix(address.get(2 * i..2 * i + 2).unwrap_or(""), 16)
            .map_err(|_| bad(uri, "ADDRESS must be 10 hex digits"))?;
    }
    Ok(LinkUri::Radio { device, channel, rate, address: bytes })
}

impl std::str::FromStr for LinkUri {
    type Err = UriError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (scheme, rest) = s.split_once("://").ok_or_else(|| UriError::NoScheme(s.to_string()))?;
        let (rest, q) = match rest.split_once('?') {
            Some((r, q)) => (r, Some(q)),
            None => (rest, None),
        };
        match scheme {
            "sitl" => {
                let ok = !rest.is_empty() && rest.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
                if !ok || q.is_some() {
                    return Err(bad(s, "sitl:// needs a name of letters, digits, '_' or '-'"));
                }
                Ok(Self::Sitl { name: rest.to_string() })
            }
            "udp" => {
                query(s, q, &[])?;
                Ok(Self::CrtpUdp { addr: socket_addr(s, rest)? })
            }
            "radio" => {
                query(s, q, &[])?;
                radio(s, rest)
            }
            "mavlink+udp" => {
                let params = query(s, q, &["sysid", "compid", "connect"])?;
                let (sysid, compid) = ids(s, &params)?;
                let connect = params.iter().any(|(k, _)| *k == "connect");
                Ok(Self::MavlinkUdp { addr: socket_addr(s, rest)?, sysid, compid, connect })
            }
            "mavlink+serial" => {
                let params = query(s, q, &["sysid", "compid"])?;
                let (sysid, compid) = ids(s, &params)?;
                let (path, baud) = rest.rsplit_once(':').ok_or_else(|| bad(s, "expected PATH:BAUD"))?;
                let baud = baud.parse().ok().filter(|&b: &u32| b > 0).ok_or_else(|| bad(s, "BAUD must be a number"))?;
                if path.is_empty() {
                    return Err(bad(s, "empty device path"));
                }
                Ok(Self::MavlinkSerial { path: path.to_string(), baud, sysid, compid })
            }
            other => Err(UriError::UnknownScheme(other.to_string())),
        }
    }
}

impl fmt::Display for LinkUri {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Sitl { name } => write!(f, "sitl://{name}"),
            Self::CrtpUdp { addr } => write!(f, "udp://{addr}"),
            Self::Radio { device, channel, rate, address } => {
                write!(f, "radio://{device}/{channel}/{}/", rate.as_str())?;
                address.iter().try_for_each(|b| write!(f, "{b:02X}"))
            }
            Self::MavlinkUdp { addr, sysid, compid, connect } => {
                write!(f, "mavlink+udp://{addr}?sysid={sysid}")?;
                if *compid != 1 {
                    write!(f, "&compid={compid}")?;
                }
                if *connect { write!(f, "&connect") } else { Ok(()) }
            }
            Self::MavlinkSerial { path, baud, sysid, compid } => {
                write!(f, "mavlink+serial://{path}:{baud}?sysid={sysid}")?;
                if *compid != 1 { write!(f, "&compid={compid}") } else { Ok(()) }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> Result<LinkUri, UriError> {
        s.parse()
    }

    #[test]
    fn parses_every_transport_and_prints_it_back() {
        for s in [
            "sitl://cf3",
            "udp://127.0.0.1:19850",
            "radio://0/80/2M/E7E7E7E7E7",
            "radio://1/125/250K/E7E7E7E701",
            "mavlink+udp://127.0.0.1:14540?sysid=1",
            "mavlink+udp://0.0.0.0:14550?sysid=2&compid=3&connect",
            "mavlink+serial:///dev/ttyUSB0:57600?sysid=1",
        ] {
            let u = p(s).unwrap();
            assert_eq!(u.to_string(), s);
            assert_eq!(p(&u.to_string()).unwrap(), u);
        }
        assert_eq!(
            p("radio://0/80/2M/E7E7E7E7E7").unwrap(),
            LinkUri::Radio { device: 0, channel: 80, rate: RadioRate::R2M, address: [0xE7; 5] }
        );
        assert_eq!(p("udp://localhost:1234").unwrap(), LinkUri::CrtpUdp { addr: "127.0.0.1:1234".parse().unwrap() });
        let LinkUri::MavlinkSerial { path, baud, .. } = p("mavlink+serial:///dev/ttyACM0:921600?sysid=7").unwrap()
        else {
            panic!()
        };
        assert_eq!((path.as_str(), baud), ("/dev/ttyACM0", 921_600));
    }

    #[test]
    fn rejects_malformed_uris_with_reasons() {
        assert!(matches!(p("cf3"), Err(UriError::NoScheme(_))));
        assert!(matches!(p("ftp://x"), Err(UriError::UnknownScheme(_))));
        for (s, why) in [
            ("sitl://", "name"),
            ("sitl://a b", "name"),
            ("udp://127.0.0.1", "IP:PORT"),
            ("udp://host:80", "IP:PORT"),
            ("radio://0/80/2M", "DEVICE/CHANNEL/RATE/ADDRESS"),
            ("radio://0/126/2M/E7E7E7E7E7", "CHANNEL"),
            ("radio://0/80/3M/E7E7E7E7E7", "RATE"),
            ("radio://0/80/2M/E7E7E7E7", "ADDRESS"),
            ("radio://0/80/2M/E7E7E7E7EZ", "ADDRESS"),
            ("mavlink+udp://127.0.0.1:14540", "sysid"),
            ("mavlink+udp://127.0.0.1:14540?sysid=0", "sysid"),
            ("mavlink+udp://127.0.0.1:14540?sysid=1&baud=3", "unknown parameter"),
            ("mavlink+serial:///dev/ttyUSB0?sysid=1", "BAUD"),
        ] {
            let e = p(s).unwrap_err().to_string();
            assert!(e.contains(why), "{s}: {e}");
        }
    }
}
