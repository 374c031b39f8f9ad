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

/// What a handshake read before a deadline gave.
pub(crate) enum Handshake {
    /// Bytes arrived (or the read was interrupted): look at the buffer, then read again.
    More,
    /// The peer closed the connection.
    Closed,
    /// The deadline passed.
    TimedOut,
}

/// One blocking read into `buf` that gives up at `deadline` (handshakes, before streaming).
pub(crate) fn read_before(
    stream: &mut std::net::TcpStream,
    buf: &mut Vec<u8>,
    deadline: std::time::Instant,
) -> std::io::Result<Handshake> {
    let left = deadline.saturating_duration_since(std::time::Instant::now());
    if left.is_zero() {
        return Ok(Handshake::TimedOut);
    }
    stream.set_read_timeout(Some(left))?;
    match read_some(stream, buf) {
        Ok(0) => Ok(Handshake::Closed),
        Ok(_) => Ok(Handshake::More),
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted
            ) =>
        {
            Ok(Handshake::More)
        }
        Err(e) => Err(e),
    }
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
