//! Real links behind the [`Link`] seam: the station's side of every transport.
//!
//! - `udp://IP:PORT`: [`CrtpUdpLink`], one Crazyflie as raw CRTP datagrams (cflib's `udp://`
//!   driver, CrazySim, `skein sitl`).
//! - `mavlink+udp://` and `mavlink+serial://`: a [`MavHub`] per socket or port, shared by every
//!   vehicle configured on it and told apart by system id; each vehicle gets a [`MavVehicleLink`]
//!   that streams setpoints, forwards mocap as ODOMETRY and runs the offboard/GUIDED sequence.
//! - `radio://DEVICE/CHANNEL/2M/ADDRESS` (cargo feature `radio`): `RadioLink`, a Crazyflie over a
//!   Crazyradio through crazyflie-link, mocap as packed broadcasts when drones share a channel.
//!
//! Every link is non-blocking (sockets and ports are polled, never waited on), so the station's
//! loop is the only scheduler. The codecs are the pure ones of [`skein_link::crtp`] and
//! [`skein_link::mav`]; this crate only moves their bytes.

mod crtp_telemetry;
mod crtp_udp;
mod mav_hub;
mod mav_link;
pub mod mocap;
mod radio;
mod serial;
mod transient;

pub use crtp_telemetry::{CrtpOptions, TocStore};
pub use crtp_udp::CrtpUdpLink;
pub use mav_hub::{HubStats, MAX_BYTES_PER_PUMP, MAX_DATAGRAMS_PER_PUMP, MAX_QUEUED_FRAMES, MavHub, Spoofing};
pub use mav_link::MavVehicleLink;
pub use radio::RadioError;
#[cfg(feature = "radio")]
pub use radio::RadioLink;

use std::{collections::HashMap, net::SocketAddr};

use skein_link::{Link, LinkUri};

/// Errors opening a transport.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// A socket could not be bound or connected.
    #[error("{uri}: {source}")]
    Socket {
        /// The URI being opened.
        uri: String,
        /// Why.
        source: std::io::Error,
    },
    /// A serial port could not be opened.
    #[error("{uri}: {reason}")]
    Serial {
        /// The URI being opened.
        uri: String,
        /// Why.
        reason: String,
    },
    /// Two drones claim the same vehicle (same socket or port and system id).
    #[error("{0}: system id already used by another drone on this socket or port")]
    DuplicateSysid(String),
    /// A Crazyradio link could not be opened (no dongle, no USB permission, a config conflict).
    #[error("{uri}: {source}")]
    Radio {
        /// The URI being opened.
        uri: String,
        /// Why.
        source: RadioError,
    },
    /// The URI names a transport this build cannot open.
    #[error("{uri}: {reason}")]
    Unsupported {
        /// The URI.
        uri: String,
        /// Why.
        reason: String,
    },
}

/// Options shared by every link of a flight.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TransportOptions {
    /// MAVLink 2 signing key (32 bytes); with one, unsigned and MAVLink 1 frames are refused.
    pub mavlink_key: Option<[u8; 32]>,
    /// Crazyflie telemetry (log blocks, parameters set at connection) and where its tables
    /// of contents are kept.
    pub crtp: CrtpOptions,
}

/// Opens the links of a flight, sharing one [`MavHub`] per socket or serial port, and one
/// [`TocStore`] among its Crazyflies.
#[derive(Debug, Default)]
pub struct Transports {
    options: TransportOptions,
    tocs: TocStore,
    udp_hubs: HashMap<(SocketAddr, bool), MavHub>,
    serial_hubs: HashMap<String, MavHub>,
    #[cfg(feature = "radio")]
    radios: radio::RadioHubs,
}

impl Transports {
    /// No links open yet. With `options.crtp.toc_cache_dir`, the tables already kept there
    /// are loaded.
    pub fn new(options: TransportOptions) -> Self {
        let tocs = options.crtp.toc_cache_dir.as_ref().map_or_else(TocStore::in_memory, TocStore::persistent);
        Self { options, tocs, ..Self::default() }
    }

    /// The tables of contents its Crazyflie links share.
    pub fn toc_store(&self) -> &TocStore {
        &self.tocs
    }

    /// Open the link a URI names. `sitl://` is not a transport (the SITL rig makes those links).
    pub fn open(&mut self, uri: &LinkUri) -> Result<Box<dyn Link>, TransportError> {
        let name = uri.to_string();
        let key = self.options.mavlink_key;
        match uri {
            LinkUri::CrtpUdp { addr } => {
                let telemetry = self.options.crtp.telemetry.clone();
                let link = CrtpUdpLink::connect_with(*addr, telemetry, self.tocs.clone())
                    .map_err(|source| TransportError::Socket { uri: name, source })?;
                Ok(Box::new(link))
            }
            LinkUri::MavlinkUdp { addr, sysid, compid, connect } => {
                let hub = match self.udp_hubs.entry((*addr, *connect)) {
                    std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                    std::collections::hash_map::Entry::Vacant(v) => {
                        let hub = MavHub::udp(*addr, *connect, key)
                            .map_err(|source| TransportError::Socket { uri: name.clone(), source })?;
                        v.insert(hub)
                    }
                };
                let link = hub.vehicle(*sysid, *compid).ok_or(TransportError::DuplicateSysid(name))?;
                Ok(Box::new(link))
            }
            LinkUri::MavlinkSerial { path, baud, sysid, compid } => {
                let hub = match self.serial_hubs.entry(path.clone()) {
                    std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                    std::collections::hash_map::Entry::Vacant(v) => {
                        let hub = MavHub::serial(path, *baud, key)
                            .map_err(|reason| TransportError::Serial { uri: name.clone(), reason })?;
                        v.insert(hub)
                    }
                };
                let link = hub.vehicle(*sysid, *compid).ok_or(TransportError::DuplicateSysid(name))?;
                Ok(Box::new(link))
            }
            LinkUri::Radio { .. } => self.open_radio(uri, name),
            LinkUri::Sitl { .. } => Err(TransportError::Unsupported {
                uri: name,
                reason: "sitl:// drones are flown by `skein sim`, not through a transport".into(),
            }),
        }
    }

    /// Open a Crazyflie over a Crazyradio, sharing the dongle with the drones already on it.
    #[cfg(feature = "radio")]
    fn open_radio(&mut self, uri: &LinkUri, name: String) -> Result<Box<dyn Link>, TransportError> {
        let telemetry = self.options.crtp.telemetry.clone();
        let link = self
            .radios
            .open(uri, telemetry, self.tocs.clone())
            .map_err(|source| TransportError::Radio { uri: name, source })?;
        Ok(Box::new(link))
    }

    /// This build cannot open a Crazyradio: say how to get one that can.
    #[cfg(not(feature = "radio"))]
    fn open_radio(&mut self, _uri: &LinkUri, name: String) -> Result<Box<dyn Link>, TransportError> {
        Err(TransportError::Unsupported {
            uri: name,
            reason: "this build has no Crazyradio support: rebuild with `--features radio` \
                     (e.g. `cargo run --release -p skein --features radio -- ...`, see docs/links.md)"
                .into(),
        })
    }

    /// The local address of the MAVLink UDP socket opened for `uri` (useful with port 0).
    pub fn mavlink_local_addr(&self, uri: &LinkUri) -> Option<SocketAddr> {
        match uri {
            LinkUri::MavlinkUdp { addr, connect, .. } => self.udp_hubs.get(&(*addr, *connect))?.local_addr(),
            _ => None,
        }
    }

    /// Counters of every MAVLink hub (unknown system ids dropped, frames rejected).
    pub fn hub_stats(&self) -> Vec<(String, HubStats)> {
        let udp = self.udp_hubs.iter().map(|((a, _), h)| (format!("udp {a}"), h.stats()));
        let serial = self.serial_hubs.iter().map(|(p, h)| (format!("serial {p}"), h.stats()));
        udp.chain(serial).collect()
    }
}
