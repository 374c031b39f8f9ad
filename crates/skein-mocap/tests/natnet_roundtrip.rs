//! NatNet codec properties, for every message and every layout version (3.0, 3.1, 4.0, 4.1,
//! 4.2 and other 3.x/4.x): encode→decode gives the message back exactly; decode of arbitrary
//! bytes (and of valid datagrams cut short or with flipped bits) never panics, and what decodes
//! re-encodes to a fixed point.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::Ipv4Addr;

use proptest::prelude::*;
use skein_mocap::natnet::{
    Connect, ConnectionInfo, ConnectionOptions, DESCRIPTION_CAMERA, DESCRIPTION_MARKER_SET, DESCRIPTION_RIGID_BODY,
    Description, FrameOfData, FrameSuffix, IDENTITY_XYZW, Message, ModelDef, Response, RigidBodyData,
    RigidBodyDescription, RigidBodyMarker, SENDER_LEN, Sender, ServerInfo, Version, decode, encode,
};

fn version() -> impl Strategy<Value = Version> {
    prop_oneof![
        Just(Version::V3_0),
        Just(Version::V3_1),
        Just(Version::V4_0),
        Just(Version::V4_1),
        Just(Version::V4_2),
        (3u8..=4, any::<u8>(), any::<u8>(), any::<u8>()).prop_map(|(major, minor, build, revision)| Version {
            major,
            minor,
            build,
            revision
        }),
    ]
}

/// Names without NUL, ASCII and not.
fn name() -> impl Strategy<Value = String> {
    prop_oneof!["[A-Za-z0-9_ .-]{0,24}", "\\PC{0,8}".prop_filter("no NUL", |s| !s.contains('\0'))]
}

fn f() -> impl Strategy<Value = f32> {
    -1.0e4f32..1.0e4
}

fn f3() -> impl Strategy<Value = [f32; 3]> {
    [f(), f(), f()]
}

fn f4() -> impl Strategy<Value = [f32; 4]> {
    [f(), f(), f(), f()]
}

fn rigid_body() -> impl Strategy<Value = RigidBodyData> {
    (any::<i32>(), f3(), f4(), f(), any::<i16>()).prop_map(|(id, position, orientation, mean_error, params)| {
        RigidBodyData { id, position, orientation, mean_error, params }
    })
}

fn suffix(v: Version) -> impl Strategy<Value = FrameSuffix> {
    let stamps = (any::<u64>(), any::<u64>(), any::<u64>(), any::<u32>(), any::<u32>());
    (any::<u32>(), any::<u32>(), -1.0e9f64..1.0e9, stamps, any::<i16>()).prop_map(
        move |(timecode, timecode_sub, timestamp, (mid, received, transmit, secs, frac), params)| FrameSuffix {
            timecode,
            timecode_sub,
            timestamp,
            stamp_camera_mid_exposure: mid,
            stamp_data_received: received,
            stamp_transmit: transmit,
            precision_timestamp_secs: if v.has_byte_sizes() { secs } else { 0 },
            precision_timestamp_frac_secs: if v.has_byte_sizes() { frac } else { 0 },
            params,
        },
    )
}

fn frame(v: Version) -> impl Strategy<Value = FrameOfData> {
    (any::<i32>(), prop::collection::vec(rigid_body(), 0..24), suffix(v)).prop_map(
        |(frame_number, rigid_bodies, suffix)| FrameOfData {
            frame_number,
            rigid_bodies,
            skipped: Default::default(),
            suffix,
        },
    )
}

fn description(v: Version) -> impl Strategy<Value = RigidBodyDescription> {
    let marker = (f3(), any::<i32>(), name()).prop_map(move |(position, active_label, name)| RigidBodyMarker {
        position,
        active_label,
        name: if v.has_marker_names() { name } else { String::new() },
    });
    (name(), any::<i32>(), any::<i32>(), f3(), f4(), prop::collection::vec(marker, 0..5)).prop_map(
        move |(name, id, parent_id, offset, orientation, markers)| RigidBodyDescription {
            name,
            id,
            parent_id,
            offset,
            orientation: if v.has_description_orientation() { orientation } else { IDENTITY_XYZW },
            markers,
        },
    )
}

/// A description the codec keeps raw: any bytes from 4.1 (they carry a size), otherwise a
/// camera or marker set laid out as the SDK does.
fn other_description(v: Version) -> impl Strategy<Value = Description> {
    let camera = (name(), f3(), f4()).prop_map(|(n, p, q)| {
        let mut bytes = [n.as_bytes(), &[0]].concat();
        p.iter().chain(&q).for_each(|x| bytes.extend_from_slice(&x.to_le_bytes()));
        Description::Other { kind: DESCRIPTION_CAMERA, bytes }
    });
    let marker_set = (name(), prop::collection::vec(name(), 0..4)).prop_map(|(n, markers)| {
        let mut bytes = [n.as_bytes(), &[0]].concat();
        bytes.extend_from_slice(&i32::try_from(markers.len()).unwrap().to_le_bytes());
        markers.iter().for_each(|m| bytes.extend_from_slice(&[m.as_bytes(), &[0]].concat()));
        Description::Other { kind: DESCRIPTION_MARKER_SET, bytes }
    });
    let raw = (
        any::<i32>().prop_filter("not a rigid body", |k| *k != DESCRIPTION_RIGID_BODY),
        prop::collection::vec(any::<u8>(), 0..64),
    )
        .prop_map(|(kind, bytes)| Description::Other { kind, bytes });
    if v.has_byte_sizes() {
        prop_oneof![camera, marker_set, raw].boxed()
    } else {
        prop_oneof![camera, marker_set].boxed()
    }
}

fn model_def(v: Version) -> impl Strategy<Value = ModelDef> {
    let d = prop_oneof![description(v).prop_map(Description::RigidBody), other_description(v)];
    prop::collection::vec(d, 0..8).prop_map(|descriptions| ModelDef { descriptions })
}

fn sender() -> impl Strategy<Value = Sender> {
    ("[A-Za-z0-9 ]{0,255}", any::<[u8; 4]>(), any::<[u8; 4]>()).prop_map(|(name, version, nn)| Sender {
        name,
        version,
        natnet_version: Version::from_bytes(nn),
    })
}

fn server_info() -> impl Strategy<Value = ServerInfo> {
    let connection = (any::<u64>(), any::<u16>(), any::<bool>(), any::<[u8; 4]>()).prop_map(|(f, port, m, g)| {
        ConnectionInfo { clock_frequency: f, data_port: port, multicast: m, multicast_group: Ipv4Addr::from(g) }
    });
    (sender(), prop::option::of(connection)).prop_map(|(sender, connection)| ServerInfo { sender, connection })
}

fn connect() -> impl Strategy<Value = Connect> {
    let options = (any::<bool>(), any::<[u8; 4]>())
        .prop_map(|(s, b)| ConnectionOptions { subscribed_data_only: s, bitstream_version: Version::from_bytes(b) });
    prop_oneof![
        Just(Connect::Empty),
        prop::collection::vec(any::<u8>(), 1..SENDER_LEN).prop_map(Connect::Raw),
        (sender(), options, prop::collection::vec(any::<u8>(), 0..8)).prop_map(|(sender, o, tail)| Connect::Sender {
            sender,
            options: Some(o),
            tail
        }),
        (sender(), prop::collection::vec(any::<u8>(), 0..5)).prop_map(|(sender, tail)| Connect::Sender {
            sender,
            options: None,
            tail
        }),
    ]
}

fn text() -> impl Strategy<Value = String> {
    "[ -~]{0,40}"
}

fn message(v: Version) -> impl Strategy<Value = Message> {
    let known = [0u16, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 100];
    prop_oneof![
        connect().prop_map(Message::Connect),
        server_info().prop_map(Message::ServerInfo),
        text().prop_map(Message::Request),
        any::<i32>().prop_map(|c| Message::Response(Response::Code(c))),
        text().prop_map(|t| Message::Response(Response::Text(t))),
        Just(Message::RequestModelDef),
        model_def(v).prop_map(Message::ModelDef),
        Just(Message::RequestFrameOfData),
        frame(v).prop_map(Message::FrameOfData),
        text().prop_map(Message::MessageString),
        Just(Message::Disconnect),
        Just(Message::KeepAlive),
        Just(Message::UnrecognizedRequest),
        (
            any::<u16>().prop_filter("unknown id", move |id| !known.contains(id)),
            prop::collection::vec(any::<u8>(), 0..64)
        )
            .prop_map(|(id, payload)| Message::Other { id, payload }),
    ]
}

fn versioned_message() -> impl Strategy<Value = (Version, Message)> {
    version().prop_flat_map(|v| (Just(v), message(v)))
}

/// decode→encode→decode→encode is stable: what decodes re-encodes to a fixed point.
fn assert_fixed_point(bytes: &[u8], v: Version) {
    if let Ok(m1) = decode(bytes, v) {
        let b1 = encode(&m1, v).expect("a decoded message re-encodes");
        let m2 = decode(&b1, v).expect("a re-encoded message decodes");
        let b2 = encode(&m2, v).expect("and re-encodes again");
        assert_eq!(b1, b2, "re-encoding reaches a fixed point");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn every_message_round_trips_in_every_version((v, msg) in versioned_message()) {
        let bytes = encode(&msg, v).unwrap();
        prop_assert_eq!(usize::from(u16::from_le_bytes([bytes[2], bytes[3]])), bytes.len() - 4);
        prop_assert_eq!(decode(&bytes, v).unwrap(), msg);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512), v in version()) {
        assert_fixed_point(&bytes, v);
    }

    #[test]
    fn arbitrary_payloads_of_each_id_never_panic(
        id in prop_oneof![0u16..=10, Just(100u16)],
        payload in prop::collection::vec(any::<u8>(), 0..400),
        v in version(),
    ) {
        let mut bytes = id.to_le_bytes().to_vec();
        bytes.extend_from_slice(&u16::try_from(payload.len()).unwrap().to_le_bytes());
        bytes.extend_from_slice(&payload);
        assert_fixed_point(&bytes, v);
    }

    #[test]
    fn damaged_datagrams_never_panic((v, msg) in versioned_message(), cut in any::<prop::sample::Index>(),
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..4), other in version()) {
        let mut bytes = encode(&msg, v).unwrap();
        for (at, x) in flips {
            let i = at.index(bytes.len());
            bytes[i] ^= x;
        }
        assert_fixed_point(&bytes, v);
        assert_fixed_point(&bytes, other);
        bytes.truncate(cut.index(bytes.len() + 1));
        assert_fixed_point(&bytes, v);
    }
}
