//! Mocap clients: the station's side of NatNet, Qualisys RT and VRPN, behind `MocapSource`.

pub mod natnet;
pub mod qualisys;
pub mod vrpn;

use std::net::{SocketAddr, ToSocketAddrs};
use std::time::{Duration, Instant};

/// Shortest time between two warnings of one kind of problem of a source.
pub(crate) const WARN_EVERY: Duration = Duration::from_secs(5);

/// De-duplicates the warnings of one kind of problem: the first is told, then at most one
/// every [`WARN_EVERY`], with how many happened since.
#[derive(Debug, Default)]
pub(crate) struct Warner {
    last: Option<Instant>,
    since: u64,
}

impl Warner {
    /// One more occurrence: `Some(occurrences since the last warning)` when it is time to warn.
    pub(crate) fn tick(&mut self) -> Option<u64> {
        self.since += 1;
        if self.last.is_some_and(|t| t.elapsed() < WARN_EVERY) {
            return None;
        }
        self.last = Some(Instant::now());
        Some(std::mem::take(&mut self.since))
    }
}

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

/// What one `recv_from` gave.
#[derive(Debug)]
pub(crate) enum Outcome {
    /// A datagram of this length, from there.
    Datagram(usize, SocketAddr),
    /// Nothing waiting (or the read timed out, in the handshake).
    Nothing,
    /// A transient error (counted in `errors`): an ICMP answer, a route gone.
    Transient(std::io::Error),
}

/// Sorts what `recv_from` gave; only a broken socket is an error.
pub(crate) fn received(r: std::io::Result<(usize, SocketAddr)>, errors: &mut u64) -> std::io::Result<Outcome> {
    match r {
        Ok((n, from)) => Ok(Outcome::Datagram(n, from)),
        Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
            Ok(Outcome::Nothing)
        }
        Err(e) if crate::transient::is_transient(&e) => {
            *errors += 1;
            Ok(Outcome::Transient(e))
        }
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use std::io::ErrorKind;

    use super::{Outcome, Warner, received};

    #[test]
    fn transient_socket_errors_are_counted_and_a_broken_socket_is_not() {
        let mut errors = 0;
        for kind in [ErrorKind::HostUnreachable, ErrorKind::ConnectionRefused, ErrorKind::NetworkUnreachable] {
            assert!(matches!(received(Err(kind.into()), &mut errors), Ok(Outcome::Transient(_))), "{kind:?}");
        }
        for kind in [ErrorKind::WouldBlock, ErrorKind::TimedOut] {
            assert!(matches!(received(Err(kind.into()), &mut errors), Ok(Outcome::Nothing)), "{kind:?}");
        }
        assert_eq!(errors, 3);
        assert!(received(Err(ErrorKind::InvalidInput.into()), &mut errors).is_err());
    }

    #[test]
    fn a_kind_of_problem_is_told_once_then_counted() {
        let mut w = Warner::default();
        assert_eq!(w.tick(), Some(1));
        assert_eq!((0..100).filter_map(|_| w.tick()).count(), 0, "within WARN_EVERY");
        w.last = w.last.and_then(|t| t.checked_sub(super::WARN_EVERY));
        assert_eq!(w.tick(), Some(101));
    }
}
