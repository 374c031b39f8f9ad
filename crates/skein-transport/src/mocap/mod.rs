//! Mocap clients: the station's side of NatNet, Qualisys RT and VRPN, behind `MocapSource`.

pub mod natnet;
pub mod qualisys;
pub mod vrpn;

use std::net::{SocketAddr, ToSocketAddrs};

/// `host`, `host:port` or `ip:port`; `default_port` when none is given.
pub(crate) fn resolve(addr: &str, default_port: u16) -> std::io::Result<SocketAddr> {
    let found = addr.to_socket_addrs().or_else(|_| (addr, default_port).to_socket_addrs())?.next();
    found.ok_or_else(|| std::io::Error::new(std::io::ErrorKind::NotFound, "address resolves to nothing"))
}
