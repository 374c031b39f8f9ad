//! Supervisor, port 9 channel 1 (`crtp_supervisor.c`/`.h` and `supervisor.c` in the firmware;
//! `supervisor.py` in cflib 0.1.34), and the platform port's legacy arming request (port 13
//! channel 0, `platformservice.py`), which cflib sends to firmware before protocol 12.
//!
//! Byte 0 = command: 1 arm `[01][u8 do_arm]`; 3 emergency stop `[03]`; 4 emergency-stop
//! watchdog `[04]`. (2, crash recovery, and the info channel 0 are not implemented.)

use super::{
    CrtpError, CrtpMessage, PORT_PLATFORM, PORT_SUPERVISOR, split_kind,
    wire::{Reader, Writer},
};

/// Supervisor channel of commands.
const COMMAND_CHANNEL: u8 = 1;
/// Platform channel of commands.
const PLATFORM_COMMAND_CHANNEL: u8 = 0;

/// Command: arm or disarm (supervisor and legacy platform alike).
const CMD_ARM_SYSTEM: u8 = 0x01;
/// Command: emergency stop.
const CMD_EMERGENCY_STOP: u8 = 0x03;
/// Command: emergency-stop watchdog keep-alive.
const CMD_EMERGENCY_STOP_WATCHDOG: u8 = 0x04;

/// Payload length of an arming request.
const LEN_ARM: usize = 2;

/// Arming request on the supervisor port.
pub(super) fn arm(do_arm: bool) -> Vec<u8> {
    let mut w = Writer::new(PORT_SUPERVISOR, COMMAND_CHANNEL);
    w.u8(CMD_ARM_SYSTEM);
    w.bool(do_arm);
    w.finish()
}

/// Arming request on the platform port (firmware before protocol 12).
pub(super) fn arm_legacy(do_arm: bool) -> Vec<u8> {
    let mut w = Writer::new(PORT_PLATFORM, PLATFORM_COMMAND_CHANNEL);
    w.u8(CMD_ARM_SYSTEM);
    w.bool(do_arm);
    w.finish()
}

/// Emergency stop on the supervisor port.
pub(super) fn emergency_stop() -> Vec<u8> {
    let mut w = Writer::new(PORT_SUPERVISOR, COMMAND_CHANNEL);
    w.u8(CMD_EMERGENCY_STOP);
    w.finish()
}

/// Emergency-stop watchdog keep-alive on the supervisor port.
pub(super) fn emergency_stop_watchdog() -> Vec<u8> {
    let mut w = Writer::new(PORT_SUPERVISOR, COMMAND_CHANNEL);
    w.u8(CMD_EMERGENCY_STOP_WATCHDOG);
    w.finish()
}

/// An arming request's payload.
fn decode_arm(payload: &[u8]) -> Result<CrtpMessage, CrtpError> {
    let mut r = Reader::exact(payload, LEN_ARM)?;
    r.u8()?;
    Ok(CrtpMessage::Arm(r.bool("do_arm")?))
}

/// Decode the payload of a port-9 packet on `channel`.
pub(super) fn decode(channel: u8, payload: &[u8]) -> Result<CrtpMessage, CrtpError> {
    if channel != COMMAND_CHANNEL {
        return Err(CrtpError::UnknownChannel { port: PORT_SUPERVISOR, channel });
    }
    let (kind, _) = split_kind(payload)?;
    match kind {
        CMD_ARM_SYSTEM => decode_arm(payload),
        CMD_EMERGENCY_STOP => Reader::exact(payload, 1).map(|_| CrtpMessage::EmergencyStop),
        CMD_EMERGENCY_STOP_WATCHDOG => Reader::exact(payload, 1).map(|_| CrtpMessage::EmergencyStopWatchdog),
        _ => Err(CrtpError::UnknownType { port: PORT_SUPERVISOR, channel, kind }),
    }
}

/// Decode the payload of a port-13 packet on `channel`: only the legacy arming request.
pub(super) fn decode_platform(channel: u8, payload: &[u8]) -> Result<CrtpMessage, CrtpError> {
    if channel != PLATFORM_COMMAND_CHANNEL {
        return Err(CrtpError::UnknownChannel { port: PORT_PLATFORM, channel });
    }
    let (kind, _) = split_kind(payload)?;
    match kind {
        CMD_ARM_SYSTEM => decode_arm(payload),
        _ => Err(CrtpError::UnknownType { port: PORT_PLATFORM, channel, kind }),
    }
}

#[cfg(test)]
mod tests {
    use super::super::{SUPERVISOR_PROTOCOL_VERSION, decode as decode_packet, encode, encode_for_protocol};
    use super::*;

    #[test]
    fn supervisor_layouts() {
        assert_eq!(encode(&CrtpMessage::Arm(true)).unwrap(), vec![0x9D, 1, 1]);
        assert_eq!(encode(&CrtpMessage::Arm(false)).unwrap(), vec![0x9D, 1, 0]);
        assert_eq!(encode(&CrtpMessage::EmergencyStop).unwrap(), vec![0x9D, 3]);
        assert_eq!(encode(&CrtpMessage::EmergencyStopWatchdog).unwrap(), vec![0x9D, 4]);
        for m in [CrtpMessage::Arm(true), CrtpMessage::EmergencyStop, CrtpMessage::EmergencyStopWatchdog] {
            assert_eq!(decode_packet(&encode(&m).unwrap()), Ok(m));
        }
    }

    #[test]
    fn before_protocol_12_the_legacy_ports_are_used() {
        let v = SUPERVISOR_PROTOCOL_VERSION - 1;
        assert_eq!(encode_for_protocol(&CrtpMessage::Arm(true), v).unwrap(), vec![0xDC, 1, 1]);
        assert_eq!(encode_for_protocol(&CrtpMessage::EmergencyStop, v).unwrap(), vec![0x6D, 3]);
        assert_eq!(encode_for_protocol(&CrtpMessage::EmergencyStopWatchdog, v).unwrap(), vec![0x6D, 4]);
        assert_eq!(encode_for_protocol(&CrtpMessage::Stop, v), encode(&CrtpMessage::Stop));
        assert_eq!(
            encode_for_protocol(&CrtpMessage::EmergencyStop, SUPERVISOR_PROTOCOL_VERSION),
            encode(&CrtpMessage::EmergencyStop)
        );
        assert_eq!(encode_for_protocol(&CrtpMessage::Stop, 8), Err(CrtpError::UnsupportedProtocol { version: 8 }));
        assert_eq!(decode_packet(&[0xDC, 1, 0]), Ok(CrtpMessage::Arm(false)));
    }

    #[test]
    fn other_commands_and_channels_are_refused() {
        assert_eq!(decode_packet(&[0x9D, 2]), Err(CrtpError::UnknownType { port: 9, channel: 1, kind: 2 }));
        assert_eq!(decode_packet(&[0x9C, 0x0C]), Err(CrtpError::UnknownChannel { port: 9, channel: 0 }));
        assert_eq!(decode_packet(&[0x9D, 1, 7]), Err(CrtpError::BadBool { field: "do_arm", value: 7 }));
        assert_eq!(decode_packet(&[0xDC, 3]), Err(CrtpError::UnknownType { port: 13, channel: 0, kind: 3 }));
    }
}
