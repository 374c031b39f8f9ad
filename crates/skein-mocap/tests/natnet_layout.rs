//! NatNet layouts checked against bytes built by hand from the sources (the SDK's packet
//! client 4.0/4.1 and Python client, libmotioncapture's `optitrack.cpp`, the `natnet` and
//! `new-natnet-client` packages): every section of a frame, populated, is walked over and
//! counted; a model definition with every description type decodes, and re-encodes to the
//! same bytes; what the Python peers send decodes.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_mocap::natnet::{
    Connect, DecodeError, Description, FrameOfData, FrameSuffix, Message, RigidBodyData, SkippedCounts, Version,
    decode, encode,
};

/// Hand-written little-endian bytes.
#[derive(Default)]
struct B(Vec<u8>);

impl B {
    fn i32(&mut self, v: i32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f32s(&mut self, v: &[f32]) -> &mut Self {
        v.iter().for_each(|x| self.0.extend_from_slice(&x.to_le_bytes()));
        self
    }
    fn raw(&mut self, b: &[u8]) -> &mut Self {
        self.0.extend_from_slice(b);
        self
    }
    fn cstr(&mut self, s: &str) -> &mut Self {
        self.raw(s.as_bytes()).raw(&[0])
    }
    /// A section: count, the 4.1+ byte size, elements.
    fn section(&mut self, v: Version, count: i32, elements: &B) -> &mut Self {
        self.i32(count);
        if v.has_byte_sizes() {
            self.i32(i32::try_from(elements.0.len()).unwrap());
        }
        self.raw(&elements.0)
    }
    /// A datagram with this payload.
    fn message(&self, id: u16) -> Vec<u8> {
        let mut out = id.to_le_bytes().to_vec();
        out.extend_from_slice(&u16::try_from(self.0.len()).unwrap().to_le_bytes());
        out.extend_from_slice(&self.0);
        out
    }
}

fn body(id: i32, tracked: bool) -> RigidBodyData {
    RigidBodyData {
        id,
        position: [0.5, -1.25, 2.0],
        orientation: [0.0, 0.0, 0.6, 0.8],
        mean_error: 0.0002,
        params: i16::from(tracked),
    }
}

fn body_bytes(b: &RigidBodyData) -> B {
    let mut x = B::default();
    x.i32(b.id).f32s(&b.position).f32s(&b.orientation).f32s(&[b.mean_error]).raw(&b.params.to_le_bytes());
    x
}

fn suffix(v: Version) -> FrameSuffix {
    let p = v.has_byte_sizes();
    FrameSuffix {
        timecode: 0x0102_0304,
        timecode_sub: 7,
        timestamp: 12.5,
        stamp_camera_mid_exposure: 1_000,
        stamp_data_received: 2_000,
        stamp_transmit: 3_000,
        precision_timestamp_secs: if p { 42 } else { 0 },
        precision_timestamp_frac_secs: if p { 43 } else { 0 },
        params: FrameSuffix::MODELS_CHANGED,
    }
}

fn suffix_bytes(s: &FrameSuffix, v: Version) -> B {
    let mut x = B::default();
    x.raw(&s.timecode.to_le_bytes()).raw(&s.timecode_sub.to_le_bytes()).raw(&s.timestamp.to_le_bytes());
    for t in [s.stamp_camera_mid_exposure, s.stamp_data_received, s.stamp_transmit] {
        x.raw(&t.to_le_bytes());
    }
    if v.has_byte_sizes() {
        x.raw(&s.precision_timestamp_secs.to_le_bytes()).raw(&s.precision_timestamp_frac_secs.to_le_bytes());
    }
    x.raw(&s.params.to_le_bytes()).i32(0); // params, end-of-data tag
    x
}

/// A frame with every section populated, laid out as `PacketClient.cpp` reads it.
fn full_frame(v: Version) -> Vec<u8> {
    let bodies = [body(3, true), body(9, false)];
    let mut marker_sets = B::default();
    marker_sets.cstr("cf1").i32(2).f32s(&[1.0; 6]).cstr("all").i32(1).f32s(&[2.0; 3]);
    let mut unlabeled = B::default();
    unlabeled.f32s(&[3.0; 6]);
    let mut rbs = B::default();
    for b in &bodies {
        rbs.raw(&body_bytes(b).0);
    }
    let mut skeletons = B::default();
    skeletons.i32(1).i32(2).raw(&body_bytes(&body(65537, true)).0).raw(&body_bytes(&body(65538, true)).0);
    let marker = |x: &mut B, id: i32| {
        x.i32(id).f32s(&[0.1, 0.2, 0.3, 0.014]).raw(&0x12i16.to_le_bytes()).f32s(&[0.0005]);
    };
    let mut assets = B::default();
    assets.i32(5).i32(1).raw(&body_bytes(&body(6, true)).0).i32(1);
    marker(&mut assets, 77);
    let mut labeled = B::default();
    marker(&mut labeled, 1);
    marker(&mut labeled, 2);
    marker(&mut labeled, 3);
    let mut plates = B::default();
    plates.i32(1).i32(2).i32(3).f32s(&[1.0, 2.0, 3.0]).i32(0);
    let mut devices = B::default();
    devices.i32(8).i32(1).i32(2).f32s(&[4.0, 5.0]).i32(9).i32(0);
    let mut f = B::default();
    f.i32(123_456).section(v, 2, &marker_sets).section(v, 2, &unlabeled).section(v, 2, &rbs).section(v, 1, &skeletons);
    if v.has_byte_sizes() {
        f.section(v, 1, &assets);
    }
    f.section(v, 3, &labeled).section(v, 1, &plates).section(v, 2, &devices).raw(&suffix_bytes(&suffix(v), v).0);
    f.message(7)
}

#[test]
fn every_frame_section_is_walked_over_and_counted() {
    for v in [Version::V3_0, Version::V3_1, Version::V4_0, Version::V4_1, Version::V4_2] {
        let Message::FrameOfData(f) = decode(&full_frame(v), v).unwrap() else { panic!("a frame") };
        assert_eq!(f.frame_number, 123_456, "{v}");
        assert_eq!(f.rigid_bodies, vec![body(3, true), body(9, false)], "{v}");
        assert!(f.rigid_bodies[0].tracking_valid() && !f.rigid_bodies[1].tracking_valid());
        let assets = usize::from(v.has_byte_sizes());
        let skipped = SkippedCounts {
            marker_sets: 2,
            unlabeled_markers: 2,
            skeletons: 1,
            assets,
            labeled_markers: 3,
            force_plates: 1,
            devices: 2,
        };
        assert_eq!(f.skipped, skipped, "{v}");
        assert_eq!(f.suffix, suffix(v), "{v}");
    }
}

#[test]
fn a_frame_in_the_wrong_version_does_not_decode_as_rigid_bodies() {
    let f41 = full_frame(Version::V4_1);
    assert!(decode(&f41, Version::V3_1).is_err(), "a 4.1 frame read as 3.1");
    assert!(decode(&full_frame(Version::V3_1), Version::V4_1).is_err(), "a 3.1 frame read as 4.1");
}

#[test]
fn encoded_frames_are_laid_out_as_the_sdk_reads_them() {
    for v in [Version::V3_1, Version::V4_0, Version::V4_1, Version::V4_2] {
        let frame = FrameOfData {
            frame_number: 77,
            rigid_bodies: vec![body(1, true), body(2, false)],
            skipped: SkippedCounts::default(),
            suffix: suffix(v),
        };
        let empty = B::default();
        let mut rbs = B::default();
        for b in &frame.rigid_bodies {
            rbs.raw(&body_bytes(b).0);
        }
        let mut want = B::default();
        want.i32(77).section(v, 0, &empty).section(v, 0, &empty).section(v, 2, &rbs).section(v, 0, &empty);
        if v.has_byte_sizes() {
            want.section(v, 0, &empty);
        }
        want.section(v, 0, &empty).section(v, 0, &empty).section(v, 0, &empty).raw(&suffix_bytes(&frame.suffix, v).0);
        assert_eq!(encode(&Message::FrameOfData(frame), v).unwrap(), want.message(7), "{v}");
    }
}

/// A model definition with one description of every type, as the SDK lays them out.
fn full_model_def(v: Version) -> Vec<u8> {
    let rb = |x: &mut B, name: &str, id: i32| {
        x.cstr(name).i32(id).i32(-1).f32s(&[0.01, 0.02, 0.03]);
        if v.has_description_orientation() {
            x.f32s(&[0.0, 0.0, 0.0, 1.0]);
        }
        x.i32(2).f32s(&[0.1, 0.0, 0.0, 0.0, 0.1, 0.0]).i32(0).i32(5);
        if v.has_marker_names() {
            x.cstr("m1").cstr("m2");
        }
    };
    let mut descs: Vec<(i32, B)> = Vec::new();
    let mut ms = B::default();
    ms.cstr("cf1").i32(2).cstr("a").cstr("b");
    descs.push((0, ms));
    let mut b = B::default();
    rb(&mut b, "cf1", 7);
    descs.push((1, b));
    let mut sk = B::default();
    sk.cstr("skel").i32(3).i32(1);
    rb(&mut sk, "hip", 65537);
    descs.push((2, sk));
    let mut fp = B::default();
    fp.i32(1).cstr("FP-1").f32s(&[0.5; 2 + 3 + 144 + 12]).i32(2).i32(0).i32(2).cstr("Fx").cstr("Fy");
    descs.push((3, fp));
    let mut dev = B::default();
    dev.i32(4).cstr("NIDAQ").cstr("SN1").i32(1).i32(0).i32(1).cstr("ai0");
    descs.push((4, dev));
    let mut cam = B::default();
    cam.cstr("Prime 13").f32s(&[1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]);
    descs.push((5, cam));
    let mut out = B::default();
    out.i32(i32::try_from(descs.len()).unwrap());
    for (kind, d) in &descs {
        out.i32(*kind);
        if v.has_byte_sizes() {
            out.i32(i32::try_from(d.0.len()).unwrap());
        }
        out.raw(&d.0);
    }
    out.message(5)
}

#[test]
fn model_definitions_decode_every_description_and_re_encode_byte_for_byte() {
    for v in [Version::V3_0, Version::V3_1, Version::V4_0, Version::V4_1, Version::V4_2] {
        let bytes = full_model_def(v);
        let Message::ModelDef(m) = decode(&bytes, v).unwrap() else { panic!("a model def") };
        let kinds: Vec<i32> = m
            .descriptions
            .iter()
            .map(|d| match d {
                Description::RigidBody(_) => 1,
                Description::Other { kind, .. } => *kind,
            })
            .collect();
        assert_eq!(kinds, [0, 1, 2, 3, 4, 5], "{v}");
        let rb: Vec<_> = m.bodies().collect();
        assert_eq!((rb[0].name.as_str(), rb[0].id, rb[0].parent_id), ("cf1", 7, -1), "{v}");
        assert_eq!(rb[0].offset, [0.01, 0.02, 0.03]);
        assert_eq!(rb[0].markers.len(), 2);
        assert_eq!((rb[0].markers[0].active_label, rb[0].markers[1].active_label), (0, 5));
        let names = if v.has_marker_names() { ["m1", "m2"] } else { ["", ""] };
        assert_eq!([rb[0].markers[0].name.as_str(), rb[0].markers[1].name.as_str()], names, "{v}");
        assert_eq!(encode(&Message::ModelDef(m), v).unwrap(), bytes, "{v}");
    }
}

#[test]
fn server_info_is_laid_out_as_libmotioncapture_reads_it() {
    let mut p = B::default();
    p.raw(&[b"Motive".as_slice(), &[0u8; 250]].concat()).raw(&[3, 2, 0, 0]).raw(&[4, 1, 0, 0]);
    p.raw(&10_000_000u64.to_le_bytes()).raw(&1511u16.to_le_bytes()).raw(&[1, 239, 255, 42, 99]);
    let bytes = p.message(1);
    assert_eq!(bytes.len(), 4 + 279, "sizeof(sResponse) in optitrack.cpp");
    let msg = decode(&bytes, Version::default()).unwrap();
    let Message::ServerInfo(info) = &msg else { panic!("server info") };
    assert_eq!((info.sender.name.as_str(), info.sender.natnet_version), ("Motive", Version::V4_1));
    let c = info.connection.unwrap();
    assert_eq!((c.clock_frequency, c.data_port, c.multicast), (10_000_000, 1511, true));
    assert_eq!(c.multicast_group, skein_mocap::natnet::DEFAULT_MULTICAST_GROUP);
    assert_eq!(encode(&msg, Version::default()).unwrap(), bytes);
}

#[test]
fn what_the_python_peers_and_sdk_clients_send_decodes() {
    let v = Version::V4_1;
    // libmotioncapture: {NAT_CONNECT, 0}; natnet 0.3.0: "Ping\0".
    assert_eq!(decode(&[0, 0, 0, 0], v).unwrap(), Message::Connect(Connect::Empty));
    assert_eq!(decode(b"\0\0\x05\0Ping\0", v).unwrap(), Message::Connect(Connect::Raw(b"Ping\0".to_vec())));
    // new-natnet-client and the SDK's NatNetClient.py: "Ping" padded, bitstream version at 265.
    let mut payload = [b"Ping".as_slice(), &[0u8; 261], &[4, 1, 0, 0, 0]].concat();
    payload.push(0);
    let mut b = B::default();
    b.raw(&payload);
    let Message::Connect(c) = decode(&b.message(0), v).unwrap() else { panic!("connect") };
    assert_eq!(c.requested_version(), Some(Version::V4_1));
    // Requests with a NUL after an empty (or NUL) payload.
    assert_eq!(decode(&[4, 0, 0, 0, 0], v).unwrap(), Message::RequestModelDef);
    assert_eq!(decode(&[4, 0, 1, 0, 0], v).unwrap(), Message::RequestModelDef);
    assert_eq!(decode(&[10, 0, 0, 0, 0], v).unwrap(), Message::KeepAlive);
    assert_eq!(decode(&[10, 0, 1, 0, 0], v).unwrap(), Message::KeepAlive);
}

#[test]
fn versioned_messages_refuse_unsupported_versions_and_short_datagrams_are_truncated() {
    let frame = full_frame(Version::V3_1);
    let v2 = Version::new(2, 10);
    assert_eq!(decode(&frame, v2), Err(DecodeError::UnsupportedVersion(v2)));
    assert!(encode(&Message::FrameOfData(FrameOfData::default()), v2).is_err());
    assert!(matches!(decode(&frame[..frame.len() - 30], Version::V3_1), Err(DecodeError::Truncated { .. })));
    assert!(matches!(decode(&[7, 0], Version::V3_1), Err(DecodeError::Truncated { .. })));
    // Unversioned messages decode whatever the version.
    assert_eq!(decode(&[10, 0, 0, 0], v2), Ok(Message::KeepAlive));
}
