//! High-level commander, port 8 channel 0 (`crtp_commander_high_level.c` in the firmware;
//! `high_level_commander.py` in cflib 0.1.34, which sends `go_to_2` with its `linear` byte to
//! firmware of protocol 8 and later).
//!
//! Byte 0 = command, byte 1 = group mask (0 = all):
//! 3 stop `[03][grp]` (2 bytes); 7 `takeoff_2` / 8 `land_2` `[07|08][grp]` height (m, f32),
//! yaw (rad, f32), `use_current_yaw` (u8), duration (s, f32) (15 bytes); 12 `go_to_2`
//! `[0C][grp][relative][linear]` x y z (m) yaw (rad) duration (s) as f32 (24 bytes).

use skein_types::Vec3;

use super::{
    CrtpError, CrtpMessage, PORT_HIGH_LEVEL, split_kind,
    wire::{Reader, Writer},
};

/// The only channel cflib uses on this port.
const CHANNEL: u8 = 0;

/// Command: stop.
const COMMAND_STOP: u8 = 3;
/// Command: `takeoff_2`.
const COMMAND_TAKEOFF_2: u8 = 7;
/// Command: `land_2`.
const COMMAND_LAND_2: u8 = 8;
/// Command: `go_to_2`.
const COMMAND_GO_TO_2: u8 = 12;

/// Payload length of stop.
const LEN_STOP: usize = 2;
/// Payload length of `takeoff_2` and `land_2`.
const LEN_VERTICAL: usize = 2 + 4 + 4 + 1 + 4;
/// Payload length of `go_to_2`.
const LEN_GO_TO_2: usize = 4 + 5 * 4;

/// Take-off or landing: the two share a layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Vertical {
    /// `takeoff_2`.
    Takeoff,
    /// `land_2`.
    Land,
}

/// `takeoff_2` or `land_2` packet.
pub(super) fn takeoff_or_land(
    which: Vertical,
    group_mask: u8,
    height_m: f64,
    yaw_rad: f64,
    use_current_yaw: bool,
    duration_s: f64,
) -> Result<Vec<u8>, CrtpError> {
    let mut w = Writer::new(PORT_HIGH_LEVEL, CHANNEL);
    w.u8(match which {
        Vertical::Takeoff => COMMAND_TAKEOFF_2,
        Vertical::Land => COMMAND_LAND_2,
    });
    w.u8(group_mask);
    w.f32("height_m", height_m)?;
    w.f32("yaw_rad", yaw_rad)?;
    w.bool(use_current_yaw);
    w.f32("duration_s", duration_s)?;
    Ok(w.finish())
}

/// `go_to_2` packet.
pub(super) fn go_to(
    group_mask: u8,
    relative: bool,
    linear: bool,
    pos: &Vec3,
    yaw_rad: f64,
    duration_s: f64,
) -> Result<Vec<u8>, CrtpError> {
    let mut w = Writer::new(PORT_HIGH_LEVEL, CHANNEL);
    w.u8(COMMAND_GO_TO_2);
    w.u8(group_mask);
    w.bool(relative);
    w.bool(linear);
    w.vec_f32("pos", pos)?;
    w.f32("yaw_rad", yaw_rad)?;
    w.f32("duration_s", duration_s)?;
    Ok(w.finish())
}

/// Stop packet.
pub(super) fn stop(group_mask: u8) -> Vec<u8> {
    let mut w = Writer::new(PORT_HIGH_LEVEL, CHANNEL);
    w.u8(COMMAND_STOP);
    w.u8(group_mask);
    w.finish()
}

/// Decode the payload of a port-8 packet on `channel`.
pub(super) fn decode(channel: u8, payload: &[u8]) -> Result<CrtpMessage, CrtpError> {
    if channel != CHANNEL {
        return Err(CrtpError::UnknownChannel { port: PORT_HIGH_LEVEL, channel });
    }
    let (kind, _) = split_kind(payload)?;
    match kind {
        COMMAND_STOP => {
            let mut r = Reader::exact(payload, LEN_STOP)?;
            r.u8()?;
            Ok(CrtpMessage::HighLevelStop { group_mask: r.u8()? })
        }
        COMMAND_TAKEOFF_2 | COMMAND_LAND_2 => {
            let mut r = Reader::exact(payload, LEN_VERTICAL)?;
            r.u8()?;
            let group_mask = r.u8()?;
            let height_m = r.f32("height_m")?;
            let yaw_rad = r.f32("yaw_rad")?;
            let use_current_yaw = r.bool("use_current_yaw")?;
            let duration_s = r.f32("duration_s")?;
            Ok(if kind == COMMAND_TAKEOFF_2 {
                CrtpMessage::Takeoff { group_mask, height_m, yaw_rad, use_current_yaw, duration_s }
            } else {
                CrtpMessage::Land { group_mask, height_m, yaw_rad, use_current_yaw, duration_s }
            })
        }
        COMMAND_GO_TO_2 => {
            let mut r = Reader::exact(payload, LEN_GO_TO_2)?;
            r.u8()?;
            let group_mask = r.u8()?;
            let relative = r.bool("relative")?;
            let linear = r.bool("linear")?;
            let pos = r.vec_f32("pos")?;
            let yaw_rad = r.f32("yaw_rad")?;
            let duration_s = r.f32("duration_s")?;
            Ok(CrtpMessage::GoTo { group_mask, relative, linear, pos, yaw_rad, duration_s })
        }
        _ => Err(CrtpError::UnknownType { port: PORT_HIGH_LEVEL, channel, kind }),
    }
}

#[cfg(test)]
mod tests {
    use super::super::{decode as decode_packet, encode};
    use super::*;

    #[test]
    fn takeoff_layout() {
        let msg = CrtpMessage::Takeoff {
            group_mask: 0b10,
            height_m: 1.0,
            yaw_rad: 0.5,
            use_current_yaw: true,
            duration_s: 2.0,
        };
        let b = encode(&msg).unwrap();
        assert_eq!(b.len(), 16);
        assert_eq!(&b[..3], &[0x8C, 7, 0b10]);
        assert_eq!(&b[3..7], &1.0f32.to_le_bytes());
        assert_eq!(&b[7..11], &0.5f32.to_le_bytes());
        assert_eq!(b[11], 1);
        assert_eq!(&b[12..16], &2.0f32.to_le_bytes());
        assert_eq!(decode_packet(&b), Ok(msg));
    }

    #[test]
    fn land_differs_from_takeoff_only_in_the_command() {
        let t = CrtpMessage::Takeoff {
            group_mask: 0,
            height_m: 1.0,
            yaw_rad: 0.0,
            use_current_yaw: false,
            duration_s: 2.0,
        };
        let l =
            CrtpMessage::Land { group_mask: 0, height_m: 1.0, yaw_rad: 0.0, use_current_yaw: false, duration_s: 2.0 };
        let (bt, bl) = (encode(&t).unwrap(), encode(&l).unwrap());
        assert_eq!(bl[1], 8);
        assert_eq!(bt[2..], bl[2..]);
        assert_eq!(decode_packet(&bl), Ok(l));
    }

    #[test]
    fn go_to_layout_has_the_linear_byte() {
        let msg = CrtpMessage::GoTo {
            group_mask: 3,
            relative: true,
            linear: false,
            pos: Vec3::new(1.0, 2.0, 3.0),
            yaw_rad: -1.0,
            duration_s: 4.0,
        };
        let b = encode(&msg).unwrap();
        assert_eq!(b.len(), 25);
        assert_eq!(&b[..5], &[0x8C, 12, 3, 1, 0]);
        assert_eq!(&b[5..9], &1.0f32.to_le_bytes());
        assert_eq!(&b[17..21], &(-1.0f32).to_le_bytes());
        assert_eq!(&b[21..25], &4.0f32.to_le_bytes());
        assert_eq!(decode_packet(&b), Ok(msg));
    }

    #[test]
    fn stop_layout() {
        assert_eq!(encode(&CrtpMessage::HighLevelStop { group_mask: 5 }).unwrap(), vec![0x8C, 3, 5]);
    }

    #[test]
    fn invalid_booleans_and_other_commands_are_refused() {
        let mut b = encode(&CrtpMessage::GoTo {
            group_mask: 0,
            relative: false,
            linear: true,
            pos: Vec3::zeros(),
            yaw_rad: 0.0,
            duration_s: 1.0,
        })
        .unwrap();
        b[4] = 2;
        assert_eq!(decode_packet(&b), Err(CrtpError::BadBool { field: "linear", value: 2 }));
        assert_eq!(decode_packet(&[0x8C, 5, 0]), Err(CrtpError::UnknownType { port: 8, channel: 0, kind: 5 }));
        assert_eq!(decode_packet(&[0x8D, 3, 0]), Err(CrtpError::UnknownChannel { port: 8, channel: 1 }));
    }

    #[test]
    fn non_finite_duration_is_refused() {
        let msg = CrtpMessage::Land {
            group_mask: 0,
            height_m: 0.0,
            yaw_rad: 0.0,
            use_current_yaw: false,
            duration_s: f64::INFINITY,
        };
        assert_eq!(encode(&msg), Err(CrtpError::NonFinite { field: "duration_s" }));
    }
}
