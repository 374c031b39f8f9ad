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

/// Append what one read of `stream` gives to `buf`.
pub(crate) fn read_some(stream: &mut impl std::io::Read, buf: &mut Vec<u8>) -> std::io::Result<usize> {
    let mut chunk = [0; 8192];
    let n = stream.read(&mut chunk)?;
    buf.extend_from_slice(&chunk[..n]);
    Ok(n)
}

/// Read what a non-blocking `stream` has (at most `max` bytes) into `buf`; true when the peer
/// closed the connection or it failed (logged with `what` and `addr`).
pub(crate) fn fill(
    stream: &mut impl std::io::Read,
    buf: &mut Vec<u8>,
    max: usize,
    addr: &impl std::fmt::Display,
    what: &str,
) -> bool {
    let mut total = 0;
    while total < max {
        match read_some(stream, buf) {
            Ok(0) => return true,
            Ok(n) => total += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return false,
            Err(e) => {
                tracing::warn!(%addr, error = %e, "{what} connection failed");
                return true;
            }
        }
    }
    false
}
