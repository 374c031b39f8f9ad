//! The answers a Crazyflie's firmware gives on CRTP that do not touch flight: enough of the
//! link, platform, log, memory and parameter services for cflib's `Crazyflie.open_link` (and
//! so `SyncCrazyflie`) to connect to a simulated drone that has no log variables, parameters
//! or memories. Pure: bytes in, bytes out.
//!
//! Sources (bitcraze/crazyflie-firmware `src/modules/src/`, cflib 0.1.34 `cflib/crazyflie/`):
//! - `crtpservice.c`: link port 15, channel 0 echoes; channel 1 ("source") answers 30 bytes
//!   starting "Bitcraze Crazyflie" (cflib's `platformservice.py` checks it before asking for
//!   the protocol version).
//! - `platformservice.c`: port 13 channel 1, command 0 answers the protocol version as a
//!   32-bit integer (`CRTP_PROTOCOL_VERSION` 12, `crtp.h`).
//! - `log.c` / cflib `log.py`, `toc.py`: port 5 channel 1 command 5 (reset) answers
//!   `[5, id, 0]`; port 5 channel 0 command 3 (TOC info v2) answers `[3, u16 count, u32 crc,
//!   max blocks, max ops]`: here zero variables.
//! - `param_logic.c` / cflib `param.py`: port 2 channel 0 command 3 answers `[3, u16 count,
//!   u32 crc]`: zero parameters.
//! - `mem.c` / cflib `mem/__init__.py`: port 4 channel 0 command 1 answers `[1, count]`: zero.

use skein_link::crtp;

/// The CRTP protocol version the simulated firmware reports (`CRTP_PROTOCOL_VERSION`).
pub const PROTOCOL_VERSION: u8 = 12;

const PORT_PARAM: u8 = 2;
const PORT_MEM: u8 = 4;
const PORT_LOG: u8 = 5;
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
        (PORT_LOG, 1, Some(5)) => Some(packet(PORT_LOG, 1, &[5, 0, 0])),
        (PORT_LOG, 0, Some(3)) => Some(packet(PORT_LOG, 0, &[3, 0, 0, 0, 0, 0, 0, 16, 128])),
        (PORT_PARAM, 0, Some(3)) => Some(packet(PORT_PARAM, 0, &[3, 0, 0, 0, 0, 0, 0])),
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
        assert_eq!(reply(&[crtp::header(5, 1), 5]).unwrap()[1..4], [5, 0, 0]);
        assert_eq!(reply(&[crtp::header(5, 0), 3]).unwrap()[1..4], [3, 0, 0], "no log variables");
        assert_eq!(reply(&[crtp::header(2, 0), 3]).unwrap()[1..4], [3, 0, 0], "no parameters");
        assert_eq!(reply(&[crtp::header(4, 0), 1]).unwrap()[1..], [1, 0], "no memories");
        let echo = [crtp::header(15, 0), 1, 2, 3];
        assert_eq!(reply(&echo).unwrap(), echo);
        assert_eq!(reply(&[crtp::header(7, 0), 0]), None, "flight commands are not information");
        assert_eq!(reply(&[]), None);
    }
}
