//! MavCodec against a hostile peer: garbage costs linear time (counted in CRC bytes, not
//! timed), and signing refuses frames from the future while its replay window starts at the
//! first signed frame seen.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use skein_link::mav::{Endpoint, FUTURE_WINDOW, MavCodec, MavError, heartbeat_gcs, heartbeat_vehicle};

const KEY: [u8; 32] = [7; 32];
const T0: u64 = 1_750_000_000_000_000_000; // 2025, Unix ns
const S: u64 = 1_000_000_000;

fn heartbeat(sysid: u8, t_ns: u64) -> Vec<u8> {
    MavCodec::new(Endpoint::autopilot(sysid), None).encode(&heartbeat_gcs(), t_ns).unwrap()
}

/// A MAVLink 2 header of a known message (ATTITUDE, 28 bytes) with a CRC that never matches:
/// the costliest garbage for a parser that re-scans after a bad CRC.
fn false_start() -> Vec<u8> {
    let mut f = vec![0xFD, 28, 0, 0, 0, 1, 1, 30, 0, 0];
    f.extend([0xFD; 28]);
    f.extend([0x00, 0x00]);
    f
}

/// Kinds of garbage that cost the old scanner a CRC per byte.
fn garbage(kind: u8, len: usize) -> Vec<u8> {
    match kind {
        0 => vec![0xFE; len],
        1 => vec![0xFD; len],
        _ => false_start().into_iter().cycle().take(len).collect(),
    }
}

#[test]
fn a_datagram_of_0xfe_is_one_pass_and_no_storm_of_errors() {
    let mut rx = MavCodec::new(Endpoint::GCS, None);
    let out = rx.decode_datagram(&[0xFE; 4096]);
    // The old scanner found 3,800 "frames" of 262 bytes with a bad CRC, one per byte.
    assert!(out.len() <= 1, "{} errors for one datagram", out.len());
    let stats = rx.stats();
    assert!(stats.crc_bytes <= 4096, "{stats:?}");
    assert_eq!(stats.garbage_bytes, 4096);
}

#[test]
fn garbage_of_every_kind_is_linear_as_datagrams_and_as_a_stream() {
    for kind in 0..3 {
        let bytes = garbage(kind, 64 * 1024);
        let mut datagrams = MavCodec::new(Endpoint::GCS, None);
        let mut errors = 0;
        for d in bytes.chunks(4096) {
            errors += datagrams.decode_datagram(d).len();
        }
        assert!(datagrams.stats().crc_bytes <= bytes.len() as u64, "kind {kind}: {:?}", datagrams.stats());
        // At most one error per frame-sized piece (the smallest frame is 12 bytes).
        assert!(errors <= bytes.len() / 12, "kind {kind}: {errors} errors");
        for chunk in [1, 7, 300, 4096] {
            let mut stream = MavCodec::new(Endpoint::GCS, None);
            for c in bytes.chunks(chunk) {
                stream.decode(c);
            }
            // After the garbage real frames are found again; a false start cut by the end of
            // the garbage may swallow up to one frame's length (280 bytes) of them.
            let tail: Vec<u8> = (0..16).flat_map(|_| heartbeat(1, T0)).collect();
            let got: Vec<_> = stream.decode(&tail).into_iter().flatten().collect();
            assert!(got.len() >= 16 - 280 / 21 - 1, "kind {kind}, chunks of {chunk}: {} frames", got.len());
            let total = (bytes.len() + tail.len()) as u64;
            assert!(stream.stats().crc_bytes <= total, "kind {kind}, chunks of {chunk}: {:?}", stream.stats());
        }
    }
}

#[test]
fn a_corrupted_frame_in_a_stream_costs_only_itself() {
    let mut rx = MavCodec::new(Endpoint::GCS, None);
    let mut bad = heartbeat(1, T0);
    bad[12] ^= 0xFF;
    let good = heartbeat(2, T0);
    let out = rx.decode(&[bad, good].concat());
    assert!(matches!(out[..], [Err(MavError::BadCrc { msg_id: 0 }), Ok(_)]), "{out:?}");
}

proptest! {
    #[test]
    fn any_bytes_cost_at_most_one_crc_pass(
        bytes in proptest::collection::vec(prop_oneof![Just(0xFDu8), Just(0xFE), Just(0), Just(1), Just(30), any::<u8>()], 0..3000),
        chunk in 1usize..600,
    ) {
        let mut datagram = MavCodec::new(Endpoint::GCS, None);
        datagram.decode_datagram(&bytes);
        prop_assert!(datagram.stats().crc_bytes <= bytes.len() as u64);
        let mut stream = MavCodec::new(Endpoint::GCS, Some(KEY));
        for c in bytes.chunks(chunk) {
            stream.decode(c);
        }
        prop_assert!(stream.stats().crc_bytes <= bytes.len() as u64);
    }
}

/// A signed heartbeat of `sysid` stamped `t_ns`.
fn signed(sysid: u8, t_ns: u64) -> Vec<u8> {
    let msg = heartbeat_vehicle(skein_link::mav::Autopilot::Px4, false, 0);
    MavCodec::new(Endpoint::autopilot(sysid), Some(KEY)).encode(&msg, t_ns).unwrap()
}

#[test]
fn signed_frames_more_than_a_minute_ahead_are_refused() {
    let mut station = MavCodec::new(Endpoint::GCS, Some(KEY));
    station.encode(&heartbeat_gcs(), T0).unwrap(); // the station's clock says T0
    let ahead = |s: u64| T0 + s * S;
    assert!(station.decode(&signed(1, ahead(50)))[0].is_ok(), "50 s ahead is within the window");
    let out = station.decode(&signed(2, ahead(50 + 61)));
    assert!(matches!(out[..], [Err(MavError::FutureTimestamp { .. })]), "{out:?}");
    assert_eq!(FUTURE_WINDOW, 60 * 100_000, "a minute in 10 us units");
}

#[test]
fn the_replay_window_starts_at_the_first_signed_frame_seen() {
    // A vehicle without a clock signs with timestamps from its boot, far behind the station.
    let mut station = MavCodec::new(Endpoint::GCS, Some(KEY));
    station.encode(&heartbeat_gcs(), T0).unwrap();
    let boot = T0 - 3600 * 24 * S;
    assert!(station.decode(&signed(1, boot))[0].is_ok(), "the first signed frame starts the window");
    assert!(station.decode(&signed(1, boot + S))[0].is_ok());
    assert!(matches!(station.decode(&signed(1, boot + S))[..], [Err(MavError::Replay { .. })]));
    // A new stream more than a minute behind the newest accepted is still a replay.
    let out = station.decode(&signed(2, boot - 120 * S));
    assert!(matches!(out[..], [Err(MavError::Replay { .. })]), "{out:?}");
    // MAVLink 1 and unsigned frames stay refused.
    assert_eq!(station.decode(&heartbeat(3, T0)), vec![Err(MavError::Unsigned)]);
}
