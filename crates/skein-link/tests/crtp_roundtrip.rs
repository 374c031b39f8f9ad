//! CRTP codec properties: encode→decode gives every value back within its quantisation,
//! decode→encode reproduces valid packets byte for byte (headers under mask 0xF3), and decode
//! of arbitrary bytes never panics and yields only messages that re-encode and decode equal.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use skein_link::crtp::{
    CrtpError, CrtpMessage, MAX_PACKED_POSES, MAX_PACKED_POSITIONS, MAX_PACKET, PackedPose, PackedPosition,
    compress_quat, decode, decompress_quat, encode, encode_for_protocol, header, is_null, pack_poses, pack_positions,
};
use skein_types::{UnitQuaternion, Vec3};

/// Half a millimetre, plus rounding slack.
const MM_TOL: f64 = 0.5e-3 + 1e-9;
/// Bound on the rotation error of a compressed quaternion (rad). Each of the three sent
/// components is off by at most half a 9-bit step of sqrt(1/2)/511 (about 7e-4), or by up to a
/// whole step where the decoder moves them to keep the largest component largest (two
/// components of nearly equal magnitude); the largest component absorbs the rest.
const QUAT_TOL_RAD: f64 = 0.01;

fn vec3(lim: f64) -> impl Strategy<Value = Vec3> {
    (-lim..lim, -lim..lim, -lim..lim).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// Any rotation, with the awkward ones (multiples of 90°, where two components tie) often.
fn quat() -> impl Strategy<Value = UnitQuaternion<f64>> {
    let angle = prop_oneof![
        -std::f64::consts::PI..std::f64::consts::PI,
        (-4i32..=4).prop_map(|k| f64::from(k) * std::f64::consts::FRAC_PI_2),
    ];
    (angle.clone(), angle.clone(), angle).prop_map(|(r, p, y)| UnitQuaternion::from_euler_angles(r, p, y))
}

fn packed_pose() -> impl Strategy<Value = PackedPose> {
    (any::<u8>(), vec3(32.0), quat()).prop_map(|(id, pos_world, quat)| PackedPose { id, pos_world, quat })
}

fn packed_position() -> impl Strategy<Value = PackedPosition> {
    (any::<u8>(), vec3(32.0)).prop_map(|(id, pos_world)| PackedPosition { id, pos_world })
}

/// Every message, with values in range.
fn message() -> impl Strategy<Value = CrtpMessage> {
    let f = || -1e4f64..1e4;
    prop_oneof![
        Just(CrtpMessage::Stop),
        (vec3(100.0), f()).prop_map(|(pos_world, yaw_deg)| CrtpMessage::Position { pos_world, yaw_deg }),
        (vec3(10.0), f()).prop_map(|(vel_world, yaw_rate_dps)| CrtpMessage::VelocityWorld { vel_world, yaw_rate_dps }),
        (vec3(32.0), vec3(32.0), vec3(32.0), quat(), vec3(32.0)).prop_map(
            |(pos_world, vel_world, acc_world, quat, rates_rps)| CrtpMessage::FullState {
                pos_world,
                vel_world,
                acc_world,
                quat,
                rates_rps
            }
        ),
        any::<u32>().prop_map(|remain_valid_ms| CrtpMessage::NotifySetpointsStop { remain_valid_ms }),
        (any::<u8>(), f(), f(), any::<bool>(), f(), any::<bool>()).prop_map(|(g, h, y, c, d, takeoff)| if takeoff {
            CrtpMessage::Takeoff { group_mask: g, height_m: h, yaw_rad: y, use_current_yaw: c, duration_s: d }
        } else {
            CrtpMessage::Land { group_mask: g, height_m: h, yaw_rad: y, use_current_yaw: c, duration_s: d }
        }),
        (any::<u8>(), any::<bool>(), any::<bool>(), vec3(100.0), f(), f()).prop_map(
            |(group_mask, relative, linear, pos, yaw_rad, duration_s)| CrtpMessage::GoTo {
                group_mask,
                relative,
                linear,
                pos,
                yaw_rad,
                duration_s
            }
        ),
        any::<u8>().prop_map(|group_mask| CrtpMessage::HighLevelStop { group_mask }),
        vec3(100.0).prop_map(|pos_world| CrtpMessage::ExtPosition { pos_world }),
        (vec3(100.0), quat()).prop_map(|(pos_world, quat)| CrtpMessage::ExtPose { pos_world, quat }),
        proptest::collection::vec(packed_pose(), 0..=MAX_PACKED_POSES).prop_map(CrtpMessage::ExtPosePacked),
        proptest::collection::vec(packed_position(), 0..=MAX_PACKED_POSITIONS).prop_map(CrtpMessage::ExtPositionPacked),
        any::<bool>().prop_map(CrtpMessage::Arm),
        Just(CrtpMessage::EmergencyStop),
        Just(CrtpMessage::EmergencyStopWatchdog),
    ]
}

/// `b` within `f32` rounding of `a`.
fn close_f32(a: f64, b: f64) -> bool {
    (a - b).abs() <= a.abs() * f64::from(f32::EPSILON)
}

fn close_f32_vec(a: &Vec3, b: &Vec3) -> bool {
    a.iter().zip(b.iter()).all(|(x, y)| close_f32(*x, *y))
}

fn close_mm(a: &Vec3, b: &Vec3) -> bool {
    (a - b).amax() <= MM_TOL
}

fn close_quat(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> bool {
    a.angle_to(b) <= QUAT_TOL_RAD
}

/// `got` is `sent` within the quantisation of its wire format.
fn within_quantisation(sent: &CrtpMessage, got: &CrtpMessage) -> bool {
    use CrtpMessage as M;
    match (sent, got) {
        (M::Position { pos_world: p, yaw_deg: y }, M::Position { pos_world: q, yaw_deg: z }) => {
            close_f32_vec(p, q) && close_f32(*y, *z)
        }
        (M::VelocityWorld { vel_world: v, yaw_rate_dps: y }, M::VelocityWorld { vel_world: w, yaw_rate_dps: z }) => {
            close_f32_vec(v, w) && close_f32(*y, *z)
        }
        (
            M::FullState { pos_world: p, vel_world: v, acc_world: a, quat: q, rates_rps: r },
            M::FullState { pos_world: p2, vel_world: v2, acc_world: a2, quat: q2, rates_rps: r2 },
        ) => close_mm(p, p2) && close_mm(v, v2) && close_mm(a, a2) && close_mm(r, r2) && close_quat(q, q2),
        (
            M::Takeoff { group_mask: g, height_m: h, yaw_rad: y, use_current_yaw: c, duration_s: d },
            M::Takeoff { group_mask: g2, height_m: h2, yaw_rad: y2, use_current_yaw: c2, duration_s: d2 },
        )
        | (
            M::Land { group_mask: g, height_m: h, yaw_rad: y, use_current_yaw: c, duration_s: d },
            M::Land { group_mask: g2, height_m: h2, yaw_rad: y2, use_current_yaw: c2, duration_s: d2 },
        ) => g == g2 && c == c2 && close_f32(*h, *h2) && close_f32(*y, *y2) && close_f32(*d, *d2),
        (
            M::GoTo { group_mask: g, relative: r, linear: l, pos: p, yaw_rad: y, duration_s: d },
            M::GoTo { group_mask: g2, relative: r2, linear: l2, pos: p2, yaw_rad: y2, duration_s: d2 },
        ) => g == g2 && r == r2 && l == l2 && close_f32_vec(p, p2) && close_f32(*y, *y2) && close_f32(*d, *d2),
        (M::ExtPosition { pos_world: p }, M::ExtPosition { pos_world: q }) => close_f32_vec(p, q),
        (M::ExtPose { pos_world: p, quat: q }, M::ExtPose { pos_world: p2, quat: q2 }) => {
            close_f32_vec(p, p2) && q.angle_to(q2) < 1e-6
        }
        (M::ExtPosePacked(a), M::ExtPosePacked(b)) => {
            a.len() == b.len()
                && a.iter()
                    .zip(b)
                    .all(|(x, y)| x.id == y.id && close_mm(&x.pos_world, &y.pos_world) && close_quat(&x.quat, &y.quat))
        }
        (M::ExtPositionPacked(a), M::ExtPositionPacked(b)) => {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.id == y.id && close_mm(&x.pos_world, &y.pos_world))
        }
        (a, b) => a == b,
    }
}

/// `a` and `b` are the same packet under header mask 0xF3.
fn same_packet(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.first().map(|h| h & 0xF3) == b.first().map(|h| h & 0xF3) && a.get(1..) == b.get(1..)
}

/// Packets that get past the port/channel/type dispatch: a known header, a known type byte,
/// then random bytes of a plausible length.
fn plausible_packet() -> impl Strategy<Value = Vec<u8>> {
    let headers = prop::sample::select(vec![0x70u8, 0x71, 0x80, 0x60, 0x61, 0x62, 0x91, 0xD0]);
    let kinds = prop::sample::select(vec![0u8, 1, 3, 4, 6, 7, 8, 9, 12]);
    (headers, 0u8..4, kinds, proptest::collection::vec(any::<u8>(), 0..=29)).prop_map(|(h, link, k, tail)| {
        let mut p = vec![h | link << 2];
        if h != 0x60 && h != 0x62 {
            p.push(k);
        }
        p.extend(tail);
        p.truncate(MAX_PACKET);
        p
    })
}

/// The property of the fuzz target: a decoded message re-encodes, decodes equal, and (in the
/// current or the pre-supervisor form) reproduces the packet.
fn decode_is_inverse_of_encode(bytes: &[u8]) -> Result<(), TestCaseError> {
    if let Ok(msg) = decode(bytes) {
        let again = encode(&msg).expect("a decoded message re-encodes");
        prop_assert_eq!(decode(&again), Ok(msg.clone()));
        let legacy = encode_for_protocol(&msg, 11).unwrap();
        prop_assert!(
            same_packet(&again, bytes) || same_packet(&legacy, bytes),
            "{bytes:02x?} -> {msg:?} -> {again:02x?}"
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn encode_then_decode_is_within_quantisation(msg in message()) {
        let bytes = encode(&msg).unwrap();
        prop_assert!(bytes.len() <= MAX_PACKET);
        prop_assert!(!is_null(&bytes));
        let got = decode(&bytes).unwrap();
        prop_assert!(within_quantisation(&msg, &got), "{msg:?}\n -> {got:?}");
    }

    #[test]
    fn decode_then_encode_reproduces_valid_packets(msg in message(), link in 0u8..4) {
        let bytes = encode(&msg).unwrap();
        prop_assert_eq!(encode(&decode(&bytes).unwrap()).unwrap(), bytes.clone());
        let mut relinked = bytes.clone();
        relinked[0] = (relinked[0] & 0xF3) | link << 2;
        let again = encode(&decode(&relinked).unwrap()).unwrap();
        prop_assert!(same_packet(&again, &relinked));
        for version in [9, 11] {
            let old = encode_for_protocol(&msg, version).unwrap();
            prop_assert_eq!(encode_for_protocol(&decode(&old).unwrap(), version).unwrap(), old);
        }
    }

    #[test]
    fn decode_of_arbitrary_bytes_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..40)) {
        decode_is_inverse_of_encode(&bytes)?;
    }

    #[test]
    fn decode_of_plausible_packets_is_inverse_of_encode(bytes in plausible_packet()) {
        decode_is_inverse_of_encode(&bytes)?;
    }

    #[test]
    fn any_compressed_quaternion_decodes_to_one_that_compresses_back(code in any::<u32>()) {
        let mut p = vec![header(7, 0), 6];
        p.extend_from_slice(&[0; 18]);
        p.extend_from_slice(&code.to_le_bytes());
        p.extend_from_slice(&[0; 6]);
        match decode(&p) {
            Ok(CrtpMessage::FullState { quat, .. }) => {
                prop_assert_eq!(compress_quat(&quat), code);
                prop_assert!(close_quat(&quat, &decompress_quat(code)));
            }
            Err(CrtpError::BadQuaternion { .. }) => {}
            other => prop_assert!(false, "{other:?}"),
        }
    }

    #[test]
    fn compressed_quaternions_of_rotations_always_decode(q in quat()) {
        let c = compress_quat(&q);
        prop_assert!(close_quat(&q, &decompress_quat(c)));
        let bodies = vec![PackedPose { id: 1, pos_world: Vec3::zeros(), quat: q }];
        let got = decode(&encode(&CrtpMessage::ExtPosePacked(bodies)).unwrap()).unwrap();
        let CrtpMessage::ExtPosePacked(got) = got else { unreachable!() };
        prop_assert_eq!(compress_quat(&got[0].quat), c);
    }

    #[test]
    fn millimetre_fields_refuse_what_does_not_fit(v in prop_oneof![32.7676f64..1e6, -1e6f64..-32.7686]) {
        let msg = CrtpMessage::ExtPositionPacked(vec![PackedPosition { id: 0, pos_world: Vec3::new(0.0, v, 0.0) }]);
        prop_assert_eq!(encode(&msg), Err(CrtpError::OutOfRange { field: "pos_world", value: v }));
    }

    #[test]
    fn packing_splits_bodies_in_order(poses in proptest::collection::vec(packed_pose(), 0..9),
                                      positions in proptest::collection::vec(packed_position(), 0..13)) {
        let msgs = pack_poses(&poses);
        prop_assert_eq!(msgs.len(), poses.len().div_ceil(MAX_PACKED_POSES));
        let mut flat = Vec::new();
        for m in &msgs {
            prop_assert!(encode(m).is_ok());
            let CrtpMessage::ExtPosePacked(b) = m else { unreachable!() };
            flat.extend_from_slice(b);
        }
        prop_assert_eq!(flat, poses);
        let msgs = pack_positions(&positions);
        prop_assert_eq!(msgs.len(), positions.len().div_ceil(MAX_PACKED_POSITIONS));
        prop_assert!(msgs.iter().all(|m| encode(m).is_ok()));
    }
}

#[test]
fn empty_and_overlong_packets_are_typed_errors() {
    assert_eq!(decode(&[]), Err(CrtpError::Empty));
    assert_eq!(decode(&[0x7C; 32]), Err(CrtpError::TooLong { len: 32 }));
    assert_eq!(decode(&[0xFF]), Err(CrtpError::UnknownPort { port: 15 }));
    assert_eq!(decode(&[0x0C, 1]), Err(CrtpError::UnknownPort { port: 0 }));
}
