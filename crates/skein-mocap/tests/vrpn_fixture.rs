//! A VRPN byte fixture written by hand from vrpn/vrpn's source (no VRPN peer can be installed
//! here): what a `vrpn_Tracker` server sends on a TCP connection to a client subscribing to
//! `Tracker0`. Each line is checked against the function that writes it:
//!
//! - cookie: `write_vrpn_cookie` (`"%s  %c"` of `vrpn_MAGIC` and the log mode), sent as
//!   `vrpn_cookie_size()` = 16 + `vrpn_ALIGN` = 24 bytes from a zeroed buffer;
//! - headers: `marshall_message` writes `htonl` of `header_len + len` (24 + unpadded payload),
//!   `tv_sec`, `tv_usec`, sender, type and the sequence number, then the payload padded to 8;
//! - descriptions: `pack_sender_description` / `pack_type_description` (type -1 / -2, the
//!   described id as sender, payload `htonl(strlen + 1)`, the name and its NUL);
//! - pose: `vrpn_Tracker::encode_to` (sensor, sensor again for alignment, 7 `vrpn_htond`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_mocap::vrpn::{
    Cookie, Header, POS_QUAT_TYPE, PosQuat, SENDER_DESCRIPTION, TYPE_DESCRIPTION, decode_message, decode_name,
    encode_message, encode_name,
};

/// `vrpn: ver. 07.35  0`, then NULs to 24 bytes.
const COOKIE: [u8; 24] = [
    0x76, 0x72, 0x70, 0x6e, 0x3a, 0x20, 0x76, 0x65, 0x72, 0x2e, 0x20, 0x30, 0x37, 0x2e, 0x33,
    0x35, // "vrpn: ver. 07.35"
    0x20, 0x20, 0x30, 0x00, 0x00, 0x00, 0x00, 0x00, // "  0" and padding
];

/// Sender 1 is named `Tracker0` (time 1700000000.250000 s, sequence 3).
const SENDER: [u8; 40] = [
    0x00, 0x00, 0x00, 0x25, // length 24 + 13
    0x65, 0x53, 0xf1, 0x00, // tv_sec 1700000000
    0x00, 0x03, 0xd0, 0x90, // tv_usec 250000
    0x00, 0x00, 0x00, 0x01, // sender: the id described
    0xff, 0xff, 0xff, 0xff, // type -1: sender description
    0x00, 0x00, 0x00, 0x03, // sequence number
    0x00, 0x00, 0x00, 0x09, // name length with its NUL
    b'T', b'r', b'a', b'c', b'k', b'e', b'r', b'0', 0x00, // name, NUL
    0x00, 0x00, 0x00, // padding to 16
];

/// Type 4 is named `vrpn_Tracker Pos_Quat` (sequence 4).
const TYPE: [u8; 56] = [
    0x00, 0x00, 0x00, 0x32, // length 24 + 26
    0x65, 0x53, 0xf1, 0x00, 0x00, 0x03, 0xd0, 0x90, // time
    0x00, 0x00, 0x00, 0x04, // the type id described
    0xff, 0xff, 0xff, 0xfe, // type -2: type description
    0x00, 0x00, 0x00, 0x04, // sequence number
    0x00, 0x00, 0x00, 0x16, // name length 21 + 1
    b'v', b'r', b'p', b'n', b'_', b'T', b'r', b'a', b'c', b'k', b'e', b'r', b' ', b'P', b'o', b's', b'_', b'Q', b'u',
    b'a', b't', 0x00, // name, NUL
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // padding to 32
];

/// Sender 1, type 4: sensor 0 at (1.5, -0.25, 2.0), quaternion (0, 0, 0.6, 0.8) (sequence 5).
const POSE: [u8; 88] = [
    0x00, 0x00, 0x00, 0x58, // length 24 + 64
    0x65, 0x53, 0xf1, 0x00, 0x00, 0x03, 0xd0, 0x90, // time
    0x00, 0x00, 0x00, 0x01, // sender Tracker0
    0x00, 0x00, 0x00, 0x04, // type vrpn_Tracker Pos_Quat
    0x00, 0x00, 0x00, 0x05, // sequence number
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // sensor 0, sensor again
    0x3f, 0xf8, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // x 1.5
    0xbf, 0xd0, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // y -0.25
    0x40, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // z 2.0
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // qx 0
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // qy 0
    0x3f, 0xe3, 0x33, 0x33, 0x33, 0x33, 0x33, 0x33, // qz 0.6
    0x3f, 0xe9, 0x99, 0x99, 0x99, 0x99, 0x99, 0x9a, // qw 0.8
];

fn header(sender: i32, msg_type: i32, sequence: u32) -> Header {
    Header { sec: 1_700_000_000, usec: 250_000, sender, msg_type, sequence }
}

const POSE_REPORT: PosQuat = PosQuat { sensor: 0, pos: [1.5, -0.25, 2.0], quat_xyzw: [0.0, 0.0, 0.6, 0.8] };

#[test]
fn our_encoder_writes_the_fixture() {
    assert_eq!(Cookie::CURRENT.encode().unwrap(), COOKIE);
    let mut out = Vec::new();
    encode_message(&header(1, SENDER_DESCRIPTION, 3), &encode_name("Tracker0").unwrap(), &mut out).unwrap();
    assert_eq!(out, SENDER);
    out.clear();
    encode_message(&header(4, TYPE_DESCRIPTION, 4), &encode_name(POS_QUAT_TYPE).unwrap(), &mut out).unwrap();
    assert_eq!(out, TYPE);
    out.clear();
    encode_message(&header(1, 4, 5), &POSE_REPORT.encode(), &mut out).unwrap();
    assert_eq!(out, POSE);
}

#[test]
fn our_decoder_reads_the_fixture_as_one_stream() {
    assert_eq!(Cookie::decode(&COOKIE), Ok(Cookie::CURRENT));
    let stream = [&SENDER[..], &TYPE[..], &POSE[..]].concat();
    let (m, used) = decode_message(&stream).unwrap().unwrap();
    assert_eq!((m.header, decode_name(&m.payload).unwrap().as_str(), used), (header(1, -1, 3), "Tracker0", 40));
    let (m, used2) = decode_message(&stream[used..]).unwrap().unwrap();
    assert_eq!((m.header, decode_name(&m.payload).unwrap().as_str()), (header(4, -2, 4), POS_QUAT_TYPE));
    let (m, used3) = decode_message(&stream[used + used2..]).unwrap().unwrap();
    assert_eq!(m.header, header(1, 4, 5));
    assert_eq!(PosQuat::decode(&m.payload), Ok(POSE_REPORT));
    assert_eq!(used + used2 + used3, stream.len());
}
