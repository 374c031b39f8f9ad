//! What a Crazyflie answers to our commands: the supervisor's replies (port 9: arming, state
//! queries; the command byte with bit 7 set, `crtp_supervisor.c`) and the high-level
//! commander's result of each command (port 8: the command, the group mask and a result, 0 or
//! an errno, `crtp_commander_high_level.c`).

use super::{PORT_HIGH_LEVEL, PORT_SUPERVISOR, port_of};

/// Bit 7 of a supervisor reply's command byte.
const SUPERVISOR_RESPONSE: u8 = 0x80;
/// Length of a high-level commander result: header, command, group mask, result.
const HIGH_LEVEL_RESULT_LEN: usize = 4;

/// An answer from a Crazyflie to one of our commands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reply {
    /// A supervisor reply: the command answered (bit 7 cleared) and what follows it.
    Supervisor {
        /// The command answered.
        command: u8,
        /// Its data (e.g. arming: accepted, armed).
        data: Vec<u8>,
    },
    /// A high-level command's result.
    HighLevel {
        /// The command (7 take-off, 8 land, ...).
        command: u8,
        /// 0: accepted; else the firmware's errno (16 `EBUSY`: the drone may not fly).
        result: u8,
    },
}

/// The reply `packet` is, if it is one.
pub fn reply(packet: &[u8]) -> Option<Reply> {
    let (&hdr, payload) = packet.split_first()?;
    match port_of(hdr) {
        PORT_SUPERVISOR => {
            let (&cmd, data) = payload.split_first()?;
            (cmd & SUPERVISOR_RESPONSE != 0)
                .then(|| Reply::Supervisor { command: cmd & !SUPERVISOR_RESPONSE, data: data.to_vec() })
        }
        PORT_HIGH_LEVEL if packet.len() == HIGH_LEVEL_RESULT_LEN => {
            Some(Reply::HighLevel { command: payload[0], result: payload[2] })
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crtp::header;

    #[test]
    fn supervisor_and_high_level_replies_are_told_from_requests() {
        let arm_reply = [header(PORT_SUPERVISOR, 1), 0x81, 1, 1];
        assert_eq!(reply(&arm_reply), Some(Reply::Supervisor { command: 1, data: vec![1, 1] }));
        let arm_request = [header(PORT_SUPERVISOR, 1), 0x01, 1];
        assert_eq!(reply(&arm_request), None);
        let busy = [header(PORT_HIGH_LEVEL, 0), 7, 0, 16];
        assert_eq!(reply(&busy), Some(Reply::HighLevel { command: 7, result: 16 }));
        let stop_request = [header(PORT_HIGH_LEVEL, 0), 3, 0];
        assert_eq!(reply(&stop_request), None);
        assert_eq!(reply(&[]), None);
        assert_eq!(reply(&[header(PORT_SUPERVISOR, 0)]), None);
    }
}
