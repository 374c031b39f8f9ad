//! The answers a Crazyflie's firmware gives on CRTP that do not touch flight: enough of the
//! link, platform and memory services for cflib's `Crazyflie.open_link` (and so
//! `SyncCrazyflie`) to connect to a simulated drone that has no memories. The log and
//! parameter subsystems are [`super::crtp_log`] and [`super::crtp_param`]. Pure: bytes in,
//! bytes out.
//!
//! Sources (bitcraze/crazyflie-firmware `src/modules/src/`, cflib 0.1.34 `cflib/crazyflie/`):
//! - `crtpservice.c`: link port 15, channel 0 echoes; channel 1 ("source") answers 30 bytes
//!   starting "Bitcraze Crazyflie" (cflib's `platformservice.py` checks it before asking for
//!   the protocol version).
//! - `platformservice.c`: port 13 channel 1, command 0 answers the protocol version as a
//!   32-bit integer (`CRTP_PROTOCOL_VERSION` 12, `crtp.h`).
//! - `mem.c` / cflib `mem/__init__.py`: port 4 channel 0 command 1 answers `[1, count]`: zero.

use skein_link::crtp;

/// The CRTP protocol version the simulated firmware reports (`CRTP_PROTOCOL_VERSION`).
pub const PROTOCOL_VERSION: u8 = 12;

const PORT_MEM: u8 = 4;
const PORT_PLATFORM: u8 = 13;
const PORT_LINK: u8 = 15;

/// A packet with `port`/`channel` and `payload`.
pub(crate) fn packet(port: u8, channel: u8, payload: &[u8]) -> Vec<u8> {
    let mut p = Vec::with_capacity(1 + payload.len());
    p.push(crtp::header(port, channel));
    p.extend_from_slice(payload);
    p
}

/// The firmware's answer to an information request, if `request` is one.
pub fn reply(request: &[u8]) -> Option<Vec<u8>> {
    let (&hdr, data) = request.split_first()?;
    let (port, channel) = (crtp::port_of(hdr), crtp::channel_of(hdr));
    let cmd = data.first().copied();
    match (port, channel, cmd) {
        (PORT_LINK, 0, _) => Some(request.to_vec()),
        (PORT_LINK, 1, _) => {
            let mut magic = [0u8; 30];
            magic[..18].copy_from_slice(b"Bitcraze Crazyflie");
            Some(packet(PORT_LINK, 1, &magic))
        }
        (PORT_PLATFORM, 1, Some(0)) => Some(packet(PORT_PLATFORM, 1, &[0, PROTOCOL_VERSION, 0, 0, 0])),
        (PORT_MEM, 0, Some(1)) => Some(packet(PORT_MEM, 0, &[1, 0])),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_the_requests_of_cflibs_connection_setup() {
        let source = reply(&[crtp::header(15, 1), 0]).unwrap();
        assert_eq!((source.len(), &source[1..19]), (31, &b"Bitcraze Crazyflie"[..]));
        assert_eq!(reply(&[crtp::header(13, 1), 0]).unwrap()[1..], [0, 12, 0, 0, 0]);
        assert_eq!(reply(&[crtp::header(5, 1), 5]), None, "the log subsystem is crtp_log's");
        assert_eq!(reply(&[crtp::header(4, 0), 1]).unwrap()[1..], [1, 0], "no memories");
        let echo = [crtp::header(15, 0), 1, 2, 3];
        assert_eq!(reply(&echo).unwrap(), echo);
        assert_eq!(reply(&[crtp::header(7, 0), 0]), None, "flight commands are not information");
        assert_eq!(reply(&[]), None);
    }
}
