//! Generic commander, port 7 (`crtp_commander_generic.c` and `crtp_commander.c` in the
//! firmware; `commander.py` in cflib 0.1.34).
//!
//! Channel 0, byte 0 = setpoint type: 0 stop `[00]`; 6 full state `[06]` + 9 × i16 (position mm,
//! velocity mm/s, acceleration mm/s²) + u32 compressed quaternion + 3 × i16 body rates (mrad/s),
//! 29 bytes; 7 position `[07]` x y z (m) yaw (deg) as f32, 17 bytes; 8 velocity world `[08]`
//! vx vy vz (m/s) yaw rate (deg/s) as f32, 17 bytes. Channel 1 (meta commands): 0
//! notify-setpoints-stop `[00][u32 remain_valid_ms]`, 5 bytes.

use skein_types::{Setpoint, UnitQuaternion, Vec3};

use super::{
    CrtpError, CrtpMessage, PORT_COMMANDER_GENERIC,
    quat::{compress_quat, decode_compressed},
    split_kind,
    wire::{Reader, Writer},
};

/// Channel of setpoints.
const SETPOINT_CHANNEL: u8 = 0;
/// Channel of meta commands.
const META_CHANNEL: u8 = 1;

/// Setpoint type: stop.
const TYPE_STOP: u8 = 0;
/// Setpoint type: full state.
const TYPE_FULL_STATE: u8 = 6;
/// Setpoint type: position.
const TYPE_POSITION: u8 = 7;
/// Setpoint type: velocity in the world frame (protocol 9 and later; type 1 before).
const TYPE_VELOCITY_WORLD: u8 = 8;
/// Meta command: notify setpoints stop.
const META_NOTIFY_SETPOINTS_STOP: u8 = 0;

/// Payload length of a stop setpoint.
const LEN_STOP: usize = 1;
/// Payload length of a type byte and four f32s.
const LEN_FOUR_F32: usize = 1 + 4 * 4;
/// Payload length of a full-state setpoint.
const LEN_FULL_STATE: usize = 1 + 9 * 2 + 4 + 3 * 2;
/// Payload length of notify-setpoints-stop.
const LEN_NOTIFY: usize = 1 + 4;

/// The full-state setpoint of `sp`: its position, velocity and acceleration, attitude from its
/// yaw alone (roll and pitch are the controller's business), zero body rates.
pub fn full_state(sp: &Setpoint) -> CrtpMessage {
    CrtpMessage::FullState {
        pos_world: sp.pos_world(),
        vel_world: sp.vel_world(),
        acc_world: sp.acc_world(),
        quat: UnitQuaternion::from_euler_angles(0.0, 0.0, sp.yaw_rad()),
        rates_rps: Vec3::zeros(),
    }
}

/// Stop setpoint packet.
pub(super) fn stop() -> Vec<u8> {
    let mut w = Writer::new(PORT_COMMANDER_GENERIC, SETPOINT_CHANNEL);
    w.u8(TYPE_STOP);
    w.finish()
}

/// Position setpoint packet.
pub(super) fn position(pos_world: &Vec3, yaw_deg: f64) -> Result<Vec<u8>, CrtpError> {
    let mut w = Writer::new(PORT_COMMANDER_GENERIC, SETPOINT_CHANNEL);
    w.u8(TYPE_POSITION);
    w.vec_f32("pos_world", pos_world)?;
    w.f32("yaw_deg", yaw_deg)?;
    Ok(w.finish())
}

/// Velocity-world setpoint packet.
pub(super) fn velocity_world(vel_world: &Vec3, yaw_rate_dps: f64) -> Result<Vec<u8>, CrtpError> {
    let mut w = Writer::new(PORT_COMMANDER_GENERIC, SETPOINT_CHANNEL);
    w.u8(TYPE_VELOCITY_WORLD);
    w.vec_f32("vel_world", vel_world)?;
    w.f32("yaw_rate_dps", yaw_rate_dps)?;
    Ok(w.finish())
}

/// Full-state setpoint packet.
pub(super) fn full_state_packet(
    pos_world: &Vec3,
    vel_world: &Vec3,
    acc_world: &Vec3,
    quat: &UnitQuaternion<f64>,
    rates_rps: &Vec3,
) -> Result<Vec<u8>, CrtpError> {
    if !quat.coords.iter().all(|c| c.is_finite()) {
        return Err(CrtpError::NonFinite { field: "quat" });
    }
    let mut w = Writer::new(PORT_COMMANDER_GENERIC, SETPOINT_CHANNEL);
    w.u8(TYPE_FULL_STATE);
    w.vec_milli("pos_world", pos_world)?;
    w.vec_milli("vel_world", vel_world)?;
    w.vec_milli("acc_world", acc_world)?;
    w.u32(compress_quat(quat));
    w.vec_milli("rates_rps", rates_rps)?;
    Ok(w.finish())
}

/// Notify-setpoints-stop packet.
pub(super) fn notify_setpoints_stop(remain_valid_ms: u32) -> Vec<u8> {
    let mut w = Writer::new(PORT_COMMANDER_GENERIC, META_CHANNEL);
    w.u8(META_NOTIFY_SETPOINTS_STOP);
    w.u32(remain_valid_ms);
    w.finish()
}

/// Decode the payload of a port-7 packet on `channel`.
pub(super) fn decode(channel: u8, payload: &[u8]) -> Result<CrtpMessage, CrtpError> {
    let (kind, _) = split_kind(payload)?;
    let unknown = CrtpError::UnknownType { port: PORT_COMMANDER_GENERIC, channel, kind };
    match channel {
        SETPOINT_CHANNEL => match kind {
            TYPE_STOP => Reader::exact(payload, LEN_STOP).map(|_| CrtpMessage::Stop),
            TYPE_POSITION => {
                let mut r = Reader::exact(payload, LEN_FOUR_F32)?;
                r.u8()?;
                let pos_world = r.vec_f32("pos_world")?;
                Ok(CrtpMessage::Position { pos_world, yaw_deg: r.f32("yaw_deg")? })
            }
            TYPE_VELOCITY_WORLD => {
                let mut r = Reader::exact(payload, LEN_FOUR_F32)?;
                r.u8()?;
                let vel_world = r.vec_f32("vel_world")?;
                Ok(CrtpMessage::VelocityWorld { vel_world, yaw_rate_dps: r.f32("yaw_rate_dps")? })
            }
            TYPE_FULL_STATE => {
                let mut r = Reader::exact(payload, LEN_FULL_STATE)?;
                r.u8()?;
                let pos_world = r.vec_milli()?;
                let vel_world = r.vec_milli()?;
                let acc_world = r.vec_milli()?;
                let quat = decode_compressed(r.u32()?).ok_or(CrtpError::BadQuaternion { field: "quat" })?;
                let rates_rps = r.vec_milli()?;
                Ok(CrtpMessage::FullState { pos_world, vel_world, acc_world, quat, rates_rps })
            }
            _ => Err(unknown),
        },
        META_CHANNEL => match kind {
            META_NOTIFY_SETPOINTS_STOP => {
                let mut r = Reader::exact(payload, LEN_NOTIFY)?;
                r.u8()?;
                Ok(CrtpMessage::NotifySetpointsStop { remain_valid_ms: r.u32()? })
            }
            _ => Err(unknown),
        },
        _ => Err(CrtpError::UnknownChannel { port: PORT_COMMANDER_GENERIC, channel }),
    }
}

#[cfg(test)]
mod tests {
    use super::super::{decode as decode_packet, encode as encode_msg};
    use super::*;

    #[test]
    fn stop_is_one_type_byte_on_port_7_channel_0() {
        assert_eq!(encode_msg(&CrtpMessage::Stop).unwrap(), vec![0x7C, 0x00]);
        assert_eq!(decode_packet(&[0x70, 0x00]), Ok(CrtpMessage::Stop));
    }

    #[test]
    fn position_layout() {
        let msg = CrtpMessage::Position { pos_world: Vec3::new(1.0, -2.0, 0.5), yaw_deg: 90.0 };
        let bytes = encode_msg(&msg).unwrap();
        assert_eq!(bytes.len(), 18);
        assert_eq!(&bytes[..2], &[0x7C, 7]);
        assert_eq!(&bytes[2..6], &1.0f32.to_le_bytes());
        assert_eq!(&bytes[6..10], &(-2.0f32).to_le_bytes());
        assert_eq!(&bytes[10..14], &0.5f32.to_le_bytes());
        assert_eq!(&bytes[14..18], &90.0f32.to_le_bytes());
        assert_eq!(decode_packet(&bytes), Ok(msg));
    }

    #[test]
    fn full_state_layout() {
        let msg = CrtpMessage::FullState {
            pos_world: Vec3::new(1.0, 2.0, 3.0),
            vel_world: Vec3::new(-0.001, 0.0, 0.25),
            acc_world: Vec3::new(0.0, 0.0, -9.81),
            quat: UnitQuaternion::identity(),
            rates_rps: Vec3::new(0.0, 0.0, 1.0),
        };
        let b = encode_msg(&msg).unwrap();
        assert_eq!(b.len(), 30);
        assert_eq!(&b[..2], &[0x7C, 6]);
        let i16_at = |o: usize| i16::from_le_bytes([b[o], b[o + 1]]);
        assert_eq!([i16_at(2), i16_at(4), i16_at(6)], [1000, 2000, 3000]);
        assert_eq!([i16_at(8), i16_at(10), i16_at(12)], [-1, 0, 250]);
        assert_eq!([i16_at(14), i16_at(16), i16_at(18)], [0, 0, -9810]);
        assert_eq!(u32::from_le_bytes([b[20], b[21], b[22], b[23]]), 0xC000_0000);
        assert_eq!([i16_at(24), i16_at(26), i16_at(28)], [0, 0, 1000]);
    }

    #[test]
    fn full_state_refuses_what_does_not_fit_i16_millimetres() {
        let msg = |p: Vec3| CrtpMessage::FullState {
            pos_world: p,
            vel_world: Vec3::zeros(),
            acc_world: Vec3::zeros(),
            quat: UnitQuaternion::identity(),
            rates_rps: Vec3::zeros(),
        };
        assert_eq!(
            encode_msg(&msg(Vec3::new(0.0, 40.0, 0.0))),
            Err(CrtpError::OutOfRange { field: "pos_world", value: 40.0 })
        );
        assert_eq!(encode_msg(&msg(Vec3::new(f64::NAN, 0.0, 0.0))), Err(CrtpError::NonFinite { field: "pos_world" }));
    }

    #[test]
    fn full_state_of_a_setpoint_takes_attitude_from_yaw() {
        let sp = Setpoint::new(Vec3::new(1.0, 2.0, 1.5), Vec3::new(0.5, 0.0, 0.0), Vec3::zeros(), 0.7).unwrap();
        let CrtpMessage::FullState { pos_world, quat, rates_rps, .. } = full_state(&sp) else { panic!() };
        assert_eq!(pos_world, sp.pos_world());
        assert!((quat.euler_angles().2 - 0.7).abs() < 1e-12);
        assert_eq!(rates_rps, Vec3::zeros());
    }

    #[test]
    fn notify_setpoints_stop_is_on_the_meta_channel() {
        let msg = CrtpMessage::NotifySetpointsStop { remain_valid_ms: 0x0102_0304 };
        assert_eq!(encode_msg(&msg).unwrap(), vec![0x7D, 0, 4, 3, 2, 1]);
        assert_eq!(decode_packet(&[0x71, 0, 4, 3, 2, 1]), Ok(msg));
    }

    #[test]
    fn wrong_lengths_types_and_channels_are_typed_errors() {
        assert_eq!(decode_packet(&[0x7C]), Err(CrtpError::BadLength { expected: 1, got: 0 }));
        assert_eq!(decode_packet(&[0x7C, 0, 0]), Err(CrtpError::BadLength { expected: 1, got: 2 }));
        assert_eq!(decode_packet(&[0x7C, 7, 0]), Err(CrtpError::BadLength { expected: 17, got: 2 }));
        assert_eq!(decode_packet(&[0x7C, 10, 0]), Err(CrtpError::UnknownType { port: 7, channel: 0, kind: 10 }));
        assert_eq!(decode_packet(&[0x7E, 0]), Err(CrtpError::UnknownChannel { port: 7, channel: 2 }));
        assert_eq!(decode_packet(&[0x7D, 1]), Err(CrtpError::UnknownType { port: 7, channel: 1, kind: 1 }));
    }
}
