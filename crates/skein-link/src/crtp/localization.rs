//! Localization service, port 6 (`crtp_localization_service.c` in the firmware;
//! `localization.py` in cflib 0.1.34, which has no packed senders).
//!
//! Channel 0: external position x y z (m, f32), 12 bytes, no type byte. Channel 1, byte 0 =
//! type: 8 external pose `[08]` x y z (m) qx qy qz qw as f32 (29 bytes); 9 packed poses `[09]` +
//! up to 2 × `{u8 id, i16 x y z (mm), u32 compressed quaternion}` (11 bytes each); 3 and 4 the
//! legacy emergency stop and its watchdog `[03]`, `[04]` (what cflib sends to firmware before
//! protocol 12). Channel 2: packed positions, up to 4 × `{u8 id, i16 x y z (mm)}` (7 bytes each),
//! no type byte. Packed packets go to the broadcast address; each drone takes the entry whose
//! `id` is the last byte of its radio address and hands the others to peer localization.

use skein_types::{UnitQuaternion, Vec3};

use super::{
    CrtpError, CrtpMessage, MAX_PAYLOAD, PORT_LOCALIZATION, PackedPose, PackedPosition,
    quat::{compress_quat, decode_compressed, quat_unchecked},
    split_kind,
    wire::{Reader, Writer},
};

/// Channel of external positions.
const POSITION_CHANNEL: u8 = 0;
/// Generic channel (typed messages).
const GENERIC_CHANNEL: u8 = 1;
/// Channel of packed external positions.
const POSITION_PACKED_CHANNEL: u8 = 2;

/// Generic type: emergency stop (legacy, before the supervisor port).
const TYPE_EMERGENCY_STOP: u8 = 3;
/// Generic type: emergency-stop watchdog (legacy).
const TYPE_EMERGENCY_STOP_WATCHDOG: u8 = 4;
/// Generic type: external pose.
const TYPE_EXT_POSE: u8 = 8;
/// Generic type: packed external poses.
const TYPE_EXT_POSE_PACKED: u8 = 9;

/// Payload length of an external position.
const LEN_POSITION: usize = 3 * 4;
/// Payload length of an external pose.
const LEN_POSE: usize = 1 + 7 * 4;
/// Bytes of one packed pose.
const ITEM_POSE: usize = 1 + 3 * 2 + 4;
/// Bytes of one packed position.
const ITEM_POSITION: usize = 1 + 3 * 2;

/// Most bodies in one [`CrtpMessage::ExtPosePacked`]: `(30 - 1) / 11`.
pub const MAX_PACKED_POSES: usize = (MAX_PAYLOAD - 1) / ITEM_POSE;
/// Most bodies in one [`CrtpMessage::ExtPositionPacked`]: `30 / 7`.
pub const MAX_PACKED_POSITIONS: usize = MAX_PAYLOAD / ITEM_POSITION;

/// How far from 1 the norm of a decoded external-pose quaternion may be.
const POSE_NORM_TOLERANCE: f64 = 1e-3;

/// As many [`CrtpMessage::ExtPosePacked`] messages as `bodies` need, in order, each full but
/// the last. No bodies, no messages.
pub fn pack_poses(bodies: &[PackedPose]) -> Vec<CrtpMessage> {
    bodies.chunks(MAX_PACKED_POSES).map(|c| CrtpMessage::ExtPosePacked(c.to_vec())).collect()
}

/// As many [`CrtpMessage::ExtPositionPacked`] messages as `bodies` need, in order.
pub fn pack_positions(bodies: &[PackedPosition]) -> Vec<CrtpMessage> {
    bodies.chunks(MAX_PACKED_POSITIONS).map(|c| CrtpMessage::ExtPositionPacked(c.to_vec())).collect()
}

/// External-position packet.
pub(super) fn ext_position(pos_world: &Vec3) -> Result<Vec<u8>, CrtpError> {
    let mut w = Writer::new(PORT_LOCALIZATION, POSITION_CHANNEL);
    w.vec_f32("pos_world", pos_world)?;
    Ok(w.finish())
}

/// External-pose packet.
pub(super) fn ext_pose(pos_world: &Vec3, quat: &UnitQuaternion<f64>) -> Result<Vec<u8>, CrtpError> {
    let mut w = Writer::new(PORT_LOCALIZATION, GENERIC_CHANNEL);
    w.u8(TYPE_EXT_POSE);
    w.vec_f32("pos_world", pos_world)?;
    for c in quat.coords.iter() {
        w.f32("quat", *c)?;
    }
    Ok(w.finish())
}

/// Packed-poses packet.
pub(super) fn ext_pose_packed(bodies: &[PackedPose]) -> Result<Vec<u8>, CrtpError> {
    if bodies.len() > MAX_PACKED_POSES {
        return Err(CrtpError::TooManyBodies { max: MAX_PACKED_POSES, got: bodies.len() });
    }
    let mut w = Writer::new(PORT_LOCALIZATION, GENERIC_CHANNEL);
    w.u8(TYPE_EXT_POSE_PACKED);
    for b in bodies {
        if !b.quat.coords.iter().all(|c| c.is_finite()) {
            return Err(CrtpError::NonFinite { field: "quat" });
        }
        w.u8(b.id);
        w.vec_milli("pos_world", &b.pos_world)?;
        w.u32(compress_quat(&b.quat));
    }
    Ok(w.finish())
}

/// Packed-positions packet.
pub(super) fn ext_position_packed(bodies: &[PackedPosition]) -> Result<Vec<u8>, CrtpError> {
    if bodies.len() > MAX_PACKED_POSITIONS {
        return Err(CrtpError::TooManyBodies { max: MAX_PACKED_POSITIONS, got: bodies.len() });
    }
    let mut w = Writer::new(PORT_LOCALIZATION, POSITION_PACKED_CHANNEL);
    for b in bodies {
        w.u8(b.id);
        w.vec_milli("pos_world", &b.pos_world)?;
    }
    Ok(w.finish())
}

/// Legacy emergency-stop packet (firmware before protocol 12).
pub(super) fn emergency_stop_legacy() -> Vec<u8> {
    let mut w = Writer::new(PORT_LOCALIZATION, GENERIC_CHANNEL);
    w.u8(TYPE_EMERGENCY_STOP);
    w.finish()
}

/// Legacy emergency-stop-watchdog packet (firmware before protocol 12).
pub(super) fn emergency_stop_watchdog_legacy() -> Vec<u8> {
    let mut w = Writer::new(PORT_LOCALIZATION, GENERIC_CHANNEL);
    w.u8(TYPE_EMERGENCY_STOP_WATCHDOG);
    w.finish()
}

/// The valid length nearest `got` for a header of `head` bytes and items of `item` bytes.
fn nearest_packed_length(head: usize, item: usize, max: usize, got: usize) -> usize {
    (0..=max).map(|n| head + n * item).min_by_key(|len| len.abs_diff(got)).unwrap_or(head)
}

/// `payload` split into items of `item` bytes after a header of `head` bytes.
fn packed_items(payload: &[u8], head: usize, item: usize, max: usize) -> Result<std::slice::Chunks<'_, u8>, CrtpError> {
    let got = payload.len();
    match payload.get(head..) {
        Some(items) if items.len() % item == 0 && items.len() / item <= max => Ok(items.chunks(item)),
        _ => Err(CrtpError::BadLength { expected: nearest_packed_length(head, item, max, got), got }),
    }
}

/// Decode the payload of a port-6 packet on `channel`.
pub(super) fn decode(channel: u8, payload: &[u8]) -> Result<CrtpMessage, CrtpError> {
    match channel {
        POSITION_CHANNEL => {
            let mut r = Reader::exact(payload, LEN_POSITION)?;
            Ok(CrtpMessage::ExtPosition { pos_world: r.vec_f32("pos_world")? })
        }
        GENERIC_CHANNEL => decode_generic(payload),
        POSITION_PACKED_CHANNEL => {
            let mut bodies = Vec::new();
            for item in packed_items(payload, 0, ITEM_POSITION, MAX_PACKED_POSITIONS)? {
                let mut r = Reader::exact(item, ITEM_POSITION)?;
                bodies.push(PackedPosition { id: r.u8()?, pos_world: r.vec_milli()? });
            }
            Ok(CrtpMessage::ExtPositionPacked(bodies))
        }
        _ => Err(CrtpError::UnknownChannel { port: PORT_LOCALIZATION, channel }),
    }
}

/// Decode the payload of the generic channel.
fn decode_generic(payload: &[u8]) -> Result<CrtpMessage, CrtpError> {
    let (kind, _) = split_kind(payload)?;
    match kind {
        TYPE_EXT_POSE => {
            let mut r = Reader::exact(payload, LEN_POSE)?;
            r.u8()?;
            let pos_world = r.vec_f32("pos_world")?;
            let (x, y, z, w) = (r.f32("quat")?, r.f32("quat")?, r.f32("quat")?, r.f32("quat")?);
            let norm = (x * x + y * y + z * z + w * w).sqrt();
            if (norm - 1.0).abs() > POSE_NORM_TOLERANCE {
                return Err(CrtpError::BadQuaternion { field: "quat" });
            }
            Ok(CrtpMessage::ExtPose { pos_world, quat: quat_unchecked(x, y, z, w) })
        }
        TYPE_EXT_POSE_PACKED => {
            let mut bodies = Vec::new();
            for item in packed_items(payload, 1, ITEM_POSE, MAX_PACKED_POSES)? {
                let mut r = Reader::exact(item, ITEM_POSE)?;
                let id = r.u8()?;
                let pos_world = r.vec_milli()?;
                let quat = decode_compressed(r.u32()?).ok_or(CrtpError::BadQuaternion { field: "quat" })?;
                bodies.push(PackedPose { id, pos_world, quat });
            }
            Ok(CrtpMessage::ExtPosePacked(bodies))
        }
        TYPE_EMERGENCY_STOP => Reader::exact(payload, 1).map(|_| CrtpMessage::EmergencyStop),
        TYPE_EMERGENCY_STOP_WATCHDOG => Reader::exact(payload, 1).map(|_| CrtpMessage::EmergencyStopWatchdog),
        _ => Err(CrtpError::UnknownType { port: PORT_LOCALIZATION, channel: GENERIC_CHANNEL, kind }),
    }
}

#[cfg(test)]
mod tests {
    use super::super::{decode as decode_packet, encode};
    use super::*;

    fn pose(id: u8, x: f64) -> PackedPose {
        PackedPose { id, pos_world: Vec3::new(x, -x, 1.0), quat: UnitQuaternion::from_euler_angles(0.0, 0.1, x) }
    }

    #[test]
    fn packed_limits_match_the_firmware_structs() {
        assert_eq!(MAX_PACKED_POSES, 2);
        assert_eq!(MAX_PACKED_POSITIONS, 4);
    }

    #[test]
    fn ext_position_has_no_type_byte() {
        let msg = CrtpMessage::ExtPosition { pos_world: Vec3::new(1.0, 2.0, 3.0) };
        let b = encode(&msg).unwrap();
        assert_eq!(b.len(), 13);
        assert_eq!(b[0], 0x6C);
        assert_eq!(&b[1..5], &1.0f32.to_le_bytes());
        assert_eq!(decode_packet(&b), Ok(msg));
    }

    #[test]
    fn ext_pose_layout_is_xyzw() {
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, 1.0);
        let b = encode(&CrtpMessage::ExtPose { pos_world: Vec3::zeros(), quat: q }).unwrap();
        assert_eq!(b.len(), 30);
        assert_eq!(&b[..2], &[0x6D, 8]);
        #[allow(clippy::cast_possible_truncation)]
        let (z, w) = (q.coords.z as f32, q.coords.w as f32);
        assert_eq!(&b[22..26], &z.to_le_bytes());
        assert_eq!(&b[26..30], &w.to_le_bytes());
    }

    #[test]
    fn ext_pose_refuses_a_quaternion_far_from_unit() {
        let mut b = vec![0x6D, 8];
        for v in [0.0f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(decode_packet(&b), Err(CrtpError::BadQuaternion { field: "quat" }));
    }

    #[test]
    fn packed_poses_layout_and_chunking() {
        let bodies: Vec<_> = (0..5).map(|i| pose(i, f64::from(i) * 0.5)).collect();
        let msgs = pack_poses(&bodies);
        assert_eq!(msgs.len(), 3);
        let b = encode(&msgs[0]).unwrap();
        assert_eq!(b.len(), 1 + 1 + 2 * 11);
        assert_eq!(&b[..3], &[0x6D, 9, 0]);
        assert_eq!(b[13], 1, "second id");
        assert_eq!(i16::from_le_bytes([b[14], b[15]]), 500);
        assert_eq!(i16::from_le_bytes([b[16], b[17]]), -500);
        assert_eq!(u32::from_le_bytes([b[20], b[21], b[22], b[23]]), compress_quat(&bodies[1].quat));
        let CrtpMessage::ExtPosePacked(last) = &msgs[2] else { panic!() };
        assert_eq!(last.len(), 1);
        assert!(pack_poses(&[]).is_empty());
        let three = CrtpMessage::ExtPosePacked(bodies[..3].to_vec());
        assert_eq!(encode(&three), Err(CrtpError::TooManyBodies { max: 2, got: 3 }));
    }

    #[test]
    fn packed_positions_layout() {
        let bodies: Vec<_> =
            (0..4).map(|i| PackedPosition { id: 0xE0 + i, pos_world: Vec3::new(0.001, 0.0, -32.768) }).collect();
        let b = encode(&CrtpMessage::ExtPositionPacked(bodies.clone())).unwrap();
        assert_eq!(b.len(), 29);
        assert_eq!(b[0], 0x6E);
        assert_eq!(&b[1..8], &[0xE0, 1, 0, 0, 0, 0x00, 0x80]);
        assert_eq!(decode_packet(&b), Ok(CrtpMessage::ExtPositionPacked(bodies)));
        assert_eq!(pack_positions(&[PackedPosition { id: 1, pos_world: Vec3::zeros() }; 9]).len(), 3);
    }

    #[test]
    fn packed_lengths_must_be_whole_items() {
        assert_eq!(decode_packet(&[0x6E, 1, 2, 3]), Err(CrtpError::BadLength { expected: 0, got: 3 }));
        let mut b = encode(&CrtpMessage::ExtPosePacked(vec![pose(1, 0.0)])).unwrap();
        b.push(0);
        assert_eq!(decode_packet(&b), Err(CrtpError::BadLength { expected: 12, got: 13 }));
    }

    #[test]
    fn legacy_emergency_stop_decodes() {
        assert_eq!(decode_packet(&[0x6D, 3]), Ok(CrtpMessage::EmergencyStop));
        assert_eq!(decode_packet(&[0x6D, 4]), Ok(CrtpMessage::EmergencyStopWatchdog));
        assert_eq!(decode_packet(&[0x6D, 3, 0]), Err(CrtpError::BadLength { expected: 1, got: 2 }));
        assert_eq!(decode_packet(&[0x6D, 2]), Err(CrtpError::UnknownType { port: 6, channel: 1, kind: 2 }));
    }
}
