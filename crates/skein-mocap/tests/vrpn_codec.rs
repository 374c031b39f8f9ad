//! VRPN codec: every encoder/decoder pair round-trips, any bytes decode or fail without a panic,
//! and a stream cut anywhere decodes to the same messages.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use skein_mocap::vrpn::{
    COOKIE_LEN, Cookie, DecodeError, EncodeError, HEADER_LEN, Header, MAX_NAME_LEN, Message, PosQuat, decode_message,
    decode_name, encode_message, encode_name, split_message,
};
use skein_types::{UnitQuaternion, Vec3};

fn header() -> impl Strategy<Value = Header> {
    (any::<u32>(), any::<u32>(), any::<i32>(), any::<i32>(), any::<u32>())
        .prop_map(|(sec, usec, sender, msg_type, sequence)| Header { sec, usec, sender, msg_type, sequence })
}

fn message() -> impl Strategy<Value = Message> {
    (header(), prop::collection::vec(any::<u8>(), 0..100)).prop_map(|(header, payload)| Message { header, payload })
}

proptest! {
    #[test]
    fn cookies_round_trip(major in 0u8..100, minor in 0u8..100, log_mode in 0u8..4) {
        let c = Cookie { major, minor, log_mode };
        let bytes = c.encode().unwrap();
        prop_assert_eq!(Cookie::decode(&bytes), Ok(c));
    }

    #[test]
    fn messages_round_trip(m in message()) {
        let bytes = m.to_bytes().unwrap();
        prop_assert_eq!(bytes.len() % 8, 0);
        prop_assert_eq!(u32::from_be_bytes(bytes[..4].try_into().unwrap()) as usize, HEADER_LEN + m.payload.len());
        prop_assert_eq!(decode_message(&bytes), Ok(Some((m, bytes.len()))));
        prop_assert_eq!(decode_message(&bytes[..bytes.len() - 1]), Ok(None));
    }

    #[test]
    fn a_stream_cut_anywhere_decodes_to_the_same_messages(
        ms in prop::collection::vec(message(), 1..6),
        cuts in prop::collection::vec(any::<prop::sample::Index>(), 0..8),
    ) {
        let mut stream = Vec::new();
        for m in &ms {
            encode_message(&m.header, &m.payload, &mut stream).unwrap();
        }
        let mut cuts: Vec<usize> = cuts.iter().map(|i| i.index(stream.len() + 1)).collect();
        cuts.push(stream.len());
        cuts.sort_unstable();
        let (mut buf, mut got, mut fed) = (Vec::new(), Vec::new(), 0);
        for cut in cuts {
            buf.extend_from_slice(&stream[fed..cut]);
            fed = cut;
            while let Some((m, used)) = decode_message(&buf).unwrap() {
                got.push(m);
                buf.drain(..used);
            }
        }
        prop_assert!(buf.is_empty());
        prop_assert_eq!(got, ms);
    }

    #[test]
    fn names_round_trip(name in "[^\u{0}]{0,30}") {
        prop_assume!(name.len() <= MAX_NAME_LEN);
        prop_assert_eq!(decode_name(&encode_name(&name).unwrap()), Ok(name));
    }

    #[test]
    fn pos_quats_round_trip(sensor in any::<i32>(), v in prop::array::uniform7(any::<f64>())) {
        let p = PosQuat { sensor, pos: [v[0], v[1], v[2]], quat_xyzw: [v[3], v[4], v[5], v[6]] };
        let back = PosQuat::decode(&p.encode()).unwrap();
        prop_assert_eq!(back.sensor, sensor);
        let bits = |q: &PosQuat| q.pos.iter().chain(&q.quat_xyzw).map(|x| x.to_bits()).collect::<Vec<_>>();
        prop_assert_eq!(bits(&back), bits(&p));
    }

    #[test]
    fn poses_round_trip_through_reports(
        axis in prop::array::uniform3(-1.0f64..1.0),
        angle in -3.1f64..3.1,
        pos in prop::array::uniform3(-50.0f64..50.0),
    ) {
        let q = UnitQuaternion::from_scaled_axis(Vec3::from(axis).normalize() * angle);
        prop_assume!(q.coords.iter().all(|v| v.is_finite()));
        let (p, q2) = PosQuat::from_pose(3, &Vec3::from(pos), &q).pose().unwrap();
        prop_assert_eq!(p, Vec3::from(pos));
        prop_assert!(q2.angle_to(&q) < 1e-12);
    }

    #[test]
    fn any_bytes_decode_or_fail(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        let _ = Cookie::decode(&bytes);
        let _ = decode_name(&bytes);
        let _ = PosQuat::decode(&bytes);
        if let Ok(Some(raw)) = split_message(&bytes) {
            prop_assert!(raw.len <= bytes.len() && raw.len % 8 == 0);
            let (m, _) = decode_message(&bytes).unwrap().unwrap();
            let again = m.to_bytes().unwrap();
            prop_assert_eq!(decode_message(&again).unwrap().unwrap().0, m);
        }
    }
}

#[test]
fn typed_errors() {
    assert_eq!(split_message(&[0, 0, 0, 23].repeat(6)), Err(DecodeError::BadLength(23)));
    assert_eq!(Cookie::decode(b"vrpn: ver. 07.35  9\0\0\0\0\0"), Err(DecodeError::BadCookie));
    assert_eq!(Cookie::decode(b"vrpn"), Err(DecodeError::Truncated { what: "cookie", need: COOKIE_LEN, have: 4 }));
    assert_eq!(decode_name(&[0, 0, 0, 2, b'a', b'b']), Err(DecodeError::BadName));
    assert_eq!(decode_name(&[0, 0, 0, 0]), Err(DecodeError::BadName));
    assert_eq!(decode_name(&[0, 0, 0, 2, 0xff, 0]), Err(DecodeError::NotUtf8));
    assert_eq!(encode_name("a\0b"), Err(EncodeError::BadName));
    assert_eq!(encode_name(&"x".repeat(MAX_NAME_LEN + 1)), Err(EncodeError::BadName));
    assert_eq!(Cookie { major: 100, minor: 0, log_mode: 0 }.encode(), Err(EncodeError::BadCookie));
    assert!(!Cookie { major: 6, minor: 35, log_mode: 0 }.is_compatible());
    assert!(PosQuat { sensor: 0, pos: [0.0; 3], quat_xyzw: [0.0; 4] }.pose().is_none());
    assert!(PosQuat { sensor: 0, pos: [f64::NAN, 0.0, 0.0], quat_xyzw: [0.0, 0.0, 0.0, 1.0] }.pose().is_none());
}
