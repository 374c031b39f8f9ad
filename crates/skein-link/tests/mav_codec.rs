//! MavCodec: framing, stream resync, signing accept/refuse, and proptest round trips.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use mavlink::{MAVLinkV1MessageRaw, MavHeader as RawHeader};
use proptest::prelude::*;
use skein_link::mav::{
    Endpoint, LandedState, MavCmd, MavCodec, MavError, MavHeader, MavMessage, command_long, extended_sys_state,
    heartbeat_gcs, odometry, setpoint_local_ned, signing_timestamp, sys_status, vision_position_estimate,
};
use skein_types::{Setpoint, UnitQuaternion, Vec3};

const KEY: [u8; 32] = [7; 32];
const LANDED: [LandedState; 5] =
    [LandedState::Undefined, LandedState::OnGround, LandedState::InAir, LandedState::Takeoff, LandedState::Landing];
const T0: u64 = 1_750_000_000_000_000_000; // 2025, Unix ns

fn vehicle() -> Endpoint {
    Endpoint::autopilot(3)
}

fn sample_messages() -> Vec<MavMessage> {
    let sp = Setpoint::new(Vec3::new(1.0, 2.0, 3.0), Vec3::new(0.1, 0.2, 0.3), Vec3::new(0.0, 0.5, -0.5), 0.7).unwrap();
    let q = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
    vec![
        heartbeat_gcs(),
        setpoint_local_ned(&sp, vehicle(), 1234),
        odometry(Vec3::new(1.0, -2.0, 0.5), q, Some(Vec3::new(0.3, 0.0, -0.1)), 99),
        vision_position_estimate(Vec3::new(1.0, -2.0, 0.5), q, 99),
        command_long(vehicle(), MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0),
        sys_status(12.3, Some(80)),
    ]
}

fn ok(r: Vec<Result<(MavHeader, MavMessage), MavError>>) -> Vec<(MavHeader, MavMessage)> {
    r.into_iter().map(|x| x.expect("decoded")).collect()
}

/// MavMessage holds NaN (covariances): compare the encodings instead of the values.
fn same(a: &MavMessage, b: &MavMessage) -> bool {
    let mut ca = MavCodec::new(Endpoint::GCS, None);
    let mut cb = MavCodec::new(Endpoint::GCS, None);
    ca.encode(a, 0).unwrap() == cb.encode(b, 0).unwrap()
}

#[test]
fn unsigned_round_trip_and_sequence() {
    let mut tx = MavCodec::new(Endpoint::GCS, None);
    let mut rx = MavCodec::new(vehicle(), None);
    for (i, m) in sample_messages().iter().enumerate() {
        let bytes = tx.encode(m, T0).unwrap();
        assert_eq!(bytes[0], 0xFD, "MAVLink 2");
        assert_eq!(bytes[2] & 1, 0, "not signed");
        let got = ok(rx.decode(&bytes));
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].0, MavHeader { system_id: 255, component_id: 190, sequence: i as u8 });
        assert!(same(&got[0].1, m));
    }
    assert_eq!(rx.stats().rx_lost, 0);
    assert_eq!(rx.stats().rx_frames, 6);
}

#[test]
fn lost_frames_are_counted_from_sequence_gaps() {
    let mut tx = MavCodec::new(Endpoint::GCS, None);
    let mut rx = MavCodec::new(vehicle(), None);
    let frames: Vec<_> = (0..5).map(|_| tx.encode(&heartbeat_gcs(), T0).unwrap()).collect();
    rx.decode(&frames[0]);
    rx.decode(&frames[3]);
    assert_eq!(rx.stats().rx_lost, 2);
}

#[test]
fn stream_split_across_chunks() {
    let mut tx = MavCodec::new(Endpoint::GCS, None);
    let mut rx = MavCodec::new(vehicle(), None);
    let stream: Vec<u8> = sample_messages().iter().flat_map(|m| tx.encode(m, T0).unwrap()).collect();
    for chunk in [1usize, 3, 7, 50] {
        let mut rx = rx.clone();
        let mut got = Vec::new();
        for c in stream.chunks(chunk) {
            got.extend(ok(rx.decode(c)));
        }
        assert_eq!(got.len(), 6, "chunk {chunk}");
        assert_eq!(rx.pending_len(), 0);
    }
    // Half a frame is kept for the next call.
    let first = tx.encode(&heartbeat_gcs(), T0).unwrap();
    assert!(rx.decode(&first[..5]).is_empty());
    assert_eq!(rx.pending_len(), 5);
    assert_eq!(ok(rx.decode(&first[5..])).len(), 1);
}

#[test]
fn resync_after_garbage_and_corruption() {
    let mut tx = MavCodec::new(Endpoint::GCS, None);
    let mut rx = MavCodec::new(vehicle(), None);
    let a = tx.encode(&heartbeat_gcs(), T0).unwrap();
    let b = tx.encode(&sample_messages()[1], T0).unwrap();
    let mut corrupt = tx.encode(&heartbeat_gcs(), T0).unwrap();
    corrupt[12] ^= 0xFF; // payload byte
    let mut stream = vec![0x00, 0x11, 0x22];
    stream.extend(&a);
    // Garbage with a false start of frame: an ARM command id (0x4C) with a bad CRC.
    stream.extend([0xFD, 0x02, 0x00, 0x00, 0x00, 0x01, 0x01, 0x4C, 0x00, 0x00, 0xAA, 0xBB, 0x12, 0x34]);
    stream.extend(&corrupt);
    stream.extend(&b);
    let out = rx.decode(&stream);
    let goods: Vec<_> = out.iter().filter_map(|r| r.as_ref().ok()).collect();
    assert_eq!(goods.len(), 2, "{out:?}");
    assert!(same(&goods[1].1, &sample_messages()[1]));
    assert!(out.iter().any(|r| matches!(r, Err(MavError::BadCrc { msg_id: 0 }))));
    assert!(out.iter().any(|r| matches!(r, Err(MavError::BadCrc { msg_id: 76 }))));
    assert!(rx.stats().garbage_bytes >= 3);
}

#[test]
fn datagram_cut_short_is_truncated() {
    let mut tx = MavCodec::new(Endpoint::GCS, None);
    let mut rx = MavCodec::new(vehicle(), None);
    let a = tx.encode(&heartbeat_gcs(), T0).unwrap();
    let out = rx.decode_datagram(&a[..a.len() - 1]);
    assert_eq!(out, vec![Err(MavError::Truncated)]);
    // A bogus marker cut short does not hide the real frame after it.
    let mut d = vec![0xFE, 0xFF];
    d.extend(&a);
    let out = rx.decode_datagram(&d);
    assert!(out.iter().any(|r| r.is_ok()), "{out:?}");
}

#[test]
fn unknown_message_is_typed() {
    let mut rx = MavCodec::new(vehicle(), None);
    // Message id 0xABCDEF does not exist in common.
    let f = [0xFD, 1, 0, 0, 0, 1, 1, 0xEF, 0xCD, 0xAB, 0x00, 0x00, 0x00];
    assert_eq!(rx.decode(&f), vec![Err(MavError::UnknownMessage(0xABCDEF))]);
}

fn v1_heartbeat() -> Vec<u8> {
    let mut raw = MAVLinkV1MessageRaw::new();
    raw.serialize_message(RawHeader { system_id: 1, component_id: 1, sequence: 0 }, &heartbeat_gcs());
    raw.raw_bytes().to_vec()
}

#[test]
fn mavlink1_accepted_without_key_refused_with_key() {
    let f = v1_heartbeat();
    assert_eq!(f[0], 0xFE);
    let mut plain = MavCodec::new(Endpoint::GCS, None);
    assert_eq!(ok(plain.decode(&f)).len(), 1);
    let mut signed = MavCodec::new(Endpoint::GCS, Some(KEY));
    assert_eq!(signed.decode(&f), vec![Err(MavError::Mavlink1Refused)]);
}

#[test]
fn signing_accept_and_refuse() {
    let mut tx = MavCodec::new(vehicle(), Some(KEY)).with_link_id(2);
    let f1 = tx.encode(&heartbeat_gcs(), T0).unwrap();
    let f2 = tx.encode(&heartbeat_gcs(), T0).unwrap(); // same t: timestamp still increases
    assert_eq!(f1[2] & 1, 1, "signed flag");
    assert_eq!(f1.len(), 12 + 9 + 13);
    assert_eq!(f1[f1.len() - 13], 2, "link id");
    let ts = |f: &[u8]| {
        let n = f.len();
        let mut b = [0u8; 8];
        b[..6].copy_from_slice(&f[n - 12..n - 6]);
        u64::from_le_bytes(b)
    };
    assert_eq!(ts(&f1), signing_timestamp(T0));
    assert_eq!(ts(&f2), signing_timestamp(T0) + 1);

    // Right key: accepted; the same frame again is a replay; older is a replay too.
    let mut rx = MavCodec::new(Endpoint::GCS, Some(KEY));
    assert_eq!(ok(rx.decode(&f2)).len(), 1);
    assert!(matches!(rx.decode(&f2)[..], [Err(MavError::Replay { .. })]));
    assert!(matches!(rx.decode(&f1)[..], [Err(MavError::Replay { .. })]));
    // Wrong key: bad signature.
    let mut wrong = MavCodec::new(Endpoint::GCS, Some([8; 32]));
    assert_eq!(wrong.decode(&f1), vec![Err(MavError::BadSignature)]);
    // Tampered payload with a fixed CRC would still fail the signature; here: flip a signature byte.
    let mut bad = f1.clone();
    let n = bad.len();
    bad[n - 1] ^= 1;
    let mut rx2 = MavCodec::new(Endpoint::GCS, Some(KEY));
    assert_eq!(rx2.decode(&bad), vec![Err(MavError::BadSignature)]);
    // Unsigned frames are refused when a key is set.
    let mut plain_tx = MavCodec::new(vehicle(), None);
    let u = plain_tx.encode(&heartbeat_gcs(), T0).unwrap();
    assert_eq!(rx2.decode(&u), vec![Err(MavError::Unsigned)]);
    // Without a key, signed frames are accepted (signature ignored).
    let mut nokey = MavCodec::new(Endpoint::GCS, None);
    assert_eq!(ok(nokey.decode(&f1)).len(), 1);
}

#[test]
fn replay_window_is_per_stream_and_new_streams_must_be_recent() {
    let mut a = MavCodec::new(Endpoint::autopilot(1), Some(KEY));
    let mut b = MavCodec::new(Endpoint::autopilot(2), Some(KEY));
    let mut rx = MavCodec::new(Endpoint::GCS, Some(KEY));
    let fa = a.encode(&heartbeat_gcs(), T0 + 10_000_000_000).unwrap();
    // Another system's stream slightly older than the newest seen: accepted (own window).
    let fb = b.encode(&heartbeat_gcs(), T0).unwrap();
    assert_eq!(ok(rx.decode(&fa)).len(), 1);
    assert_eq!(ok(rx.decode(&fb)).len(), 1);
    // A new stream more than a minute behind the newest timestamp: refused.
    let mut c = MavCodec::new(Endpoint::autopilot(3), Some(KEY));
    let fc = c.encode(&heartbeat_gcs(), T0 - 120_000_000_000).unwrap();
    assert!(matches!(rx.decode(&fc)[..], [Err(MavError::Replay { .. })]));
}

#[test]
fn timestamp_overflow_is_an_error() {
    let mut tx = MavCodec::new(vehicle(), Some(KEY));
    assert_eq!(tx.encode(&heartbeat_gcs(), u64::MAX), Err(MavError::TimestampOverflow));
}

fn arb_vec() -> impl Strategy<Value = Vec3> {
    (-1e3f64..1e3, -1e3f64..1e3, -1e3f64..1e3).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn arb_message() -> impl Strategy<Value = MavMessage> {
    (arb_vec(), arb_vec(), arb_vec(), -3.2f64..3.2, any::<u32>(), any::<u8>(), (-3.0f64..3.0, -1.5f64..1.5)).prop_map(
        |(p, v, a, yaw, t, pick, (r, pt))| {
            let q = UnitQuaternion::from_euler_angles(r, pt, yaw);
            match pick % 7 {
                0 => setpoint_local_ned(&Setpoint::new(p, v, a, yaw).unwrap(), vehicle(), t),
                1 => odometry(p, q, if t.is_multiple_of(2) { Some(v) } else { None }, u64::from(t)),
                2 => vision_position_estimate(p, q, u64::from(t)),
                3 => command_long(vehicle(), MavCmd::MAV_CMD_DO_SET_MODE, [p.x as f32; 7], pick),
                4 => sys_status(a.x.abs(), Some(pick)),
                5 => extended_sys_state(LANDED[usize::from(pick) % LANDED.len()]),
                _ => heartbeat_gcs(),
            }
        },
    )
}

/// A MAVLink 2 frame with a valid CRC around an arbitrary payload (reaches the payload parser).
fn frame_with_crc(msg_id: u32, payload: &[u8]) -> Vec<u8> {
    use skein_link::mav::Message;
    let len = payload.len().min(255);
    let id = msg_id.to_le_bytes();
    let mut f = vec![0xFD, len as u8, 0, 0, 9, 1, 1, id[0], id[1], id[2]];
    f.extend(&payload[..len]);
    let crc = mavlink::calculate_crc(&f[1..], MavMessage::extra_crc(msg_id));
    f.extend(crc.to_le_bytes());
    f
}

proptest! {
    #[test]
    fn valid_crc_arbitrary_payload_never_panics(
        id in prop_oneof![Just(0u32), Just(1), Just(32), Just(76), Just(77), Just(84), Just(102), Just(331), 0u32..500, 10_000u32..13_000],
        payload in proptest::collection::vec(any::<u8>(), 0..255),
    ) {
        let f = frame_with_crc(id, &payload);
        let mut rx = MavCodec::new(vehicle(), None);
        let out = rx.decode(&f);
        prop_assert_eq!(out.len(), 1);
        match &out[0] {
            Err(e) => prop_assert!(matches!(e, MavError::UnknownMessage(_) | MavError::Malformed { .. }), "{e:?}"),
            // What decodes re-encodes, and the re-encoding is a fixed point.
            Ok((_, m)) => {
                let mut tx = MavCodec::new(vehicle(), None);
                let once = tx.encode(m, 0).unwrap();
                let (_, again) = rx.decode(&once).pop().unwrap().unwrap();
                let mut tx2 = MavCodec::new(vehicle(), None);
                prop_assert_eq!(tx2.encode(&again, 0).unwrap(), once);
            }
        }
        let mut signed = MavCodec::new(vehicle(), Some(KEY));
        prop_assert_eq!(signed.decode(&f).len(), 1);
    }

    #[test]
    fn encode_decode_round_trip(msgs in proptest::collection::vec(arb_message(), 1..8), key in any::<Option<[u8; 32]>>(),
                                chunk in 1usize..64, t in T0..T0 + 1_000_000_000_000) {
        let mut tx = MavCodec::new(Endpoint::GCS, key);
        let mut rx = MavCodec::new(vehicle(), key);
        let stream: Vec<u8> = msgs.iter().flat_map(|m| tx.encode(m, t).unwrap()).collect();
        let mut got = Vec::new();
        for c in stream.chunks(chunk) {
            got.extend(ok(rx.decode(c)));
        }
        prop_assert_eq!(got.len(), msgs.len());
        for (g, m) in got.iter().zip(&msgs) {
            prop_assert!(same(&g.1, m));
        }
    }

    #[test]
    fn garbage_without_markers_then_frames(garbage in proptest::collection::vec(any::<u8>().prop_filter("no marker", |b| *b != 0xFD && *b != 0xFE), 0..300),
                                           msgs in proptest::collection::vec(arb_message(), 1..4)) {
        let mut tx = MavCodec::new(Endpoint::GCS, None);
        let mut rx = MavCodec::new(vehicle(), None);
        let mut stream = garbage.clone();
        for m in &msgs {
            stream.extend(tx.encode(m, T0).unwrap());
        }
        let out = rx.decode(&stream);
        prop_assert_eq!(ok(out).len(), msgs.len());
        prop_assert_eq!(rx.stats().garbage_bytes, garbage.len() as u64);
    }

    #[test]
    fn arbitrary_bytes_never_panic(chunks in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..600), 0..6)) {
        for key in [None, Some(KEY)] {
            let mut rx = MavCodec::new(vehicle(), key);
            for c in &chunks {
                let _ = rx.decode(c);
                let _ = rx.decode_datagram(c);
                prop_assert!(rx.pending_len() < 300);
            }
        }
    }

    #[test]
    fn arbitrary_bytes_after_a_valid_marker_never_panic(body in proptest::collection::vec(any::<u8>(), 0..300), v2 in any::<bool>()) {
        let mut b = vec![if v2 { 0xFD } else { 0xFE }];
        b.extend(body);
        for key in [None, Some(KEY)] {
            let mut rx = MavCodec::new(vehicle(), key);
            let _ = rx.decode(&b);
            let _ = rx.decode_datagram(&b);
        }
    }
}
