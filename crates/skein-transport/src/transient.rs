//! Which socket errors a UDP transport lives through.

/// Socket errors that say nothing about our own socket: an ICMP answer to an earlier datagram
/// (refused, reset), a route or host unreachable for now. A UDP transport counts them and goes
/// on; the next datagram may well get through.
pub(crate) fn is_transient(e: &std::io::Error) -> bool {
    use std::io::ErrorKind as K;
    matches!(
        e.kind(),
        K::ConnectionRefused
            | K::ConnectionReset
            | K::HostUnreachable
            | K::NetworkUnreachable
            | K::NetworkDown
            | K::AddrNotAvailable
            | K::Interrupted
            | K::TimedOut
    )
}

#[cfg(test)]
mod tests {
    use std::io::{Error, ErrorKind};

    use super::is_transient;

    #[test]
    fn network_weather_is_transient_and_a_broken_socket_is_not() {
        for kind in [ErrorKind::ConnectionRefused, ErrorKind::HostUnreachable, ErrorKind::NetworkUnreachable] {
            assert!(is_transient(&Error::from(kind)), "{kind:?}");
        }
        for kind in [ErrorKind::InvalidInput, ErrorKind::PermissionDenied, ErrorKind::Other] {
            assert!(!is_transient(&Error::from(kind)), "{kind:?}");
        }
    }
}
