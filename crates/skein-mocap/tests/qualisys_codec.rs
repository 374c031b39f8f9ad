//! QTM RT codec: every encoder/decoder pair round-trips, any bytes decode or fail without a
//! panic, and a stream cut anywhere decodes to the same packets.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use skein_mocap::qualisys::{
    Body6d, Body6dResidual, Component, DataPacket, DecodeError, EncodeError, Packet, SixD, SixDResidual, decode_packet,
    encode_packet, split_packet,
};

fn body() -> impl Strategy<Value = Body6d> {
    (prop::array::uniform3(any::<f32>()), prop::array::uniform9(any::<f32>()))
        .prop_map(|(position_mm, rotation)| Body6d { position_mm, rotation })
}

fn component() -> impl Strategy<Value = Component> {
    prop_oneof![
        (any::<u16>(), any::<u16>(), prop::collection::vec(body(), 0..6))
            .prop_map(|(d, o, bodies)| { Component::SixD(SixD { drop_rate_2d: d, out_of_sync_2d: o, bodies }) }),
        (any::<u16>(), any::<u16>(), prop::collection::vec((body(), any::<f32>()), 0..6)).prop_map(|(d, o, b)| {
            let bodies = b.into_iter().map(|(body, residual)| Body6dResidual { body, residual }).collect();
            Component::SixDResidual(SixDResidual { drop_rate_2d: d, out_of_sync_2d: o, bodies })
        }),
        (any::<u32>().prop_filter("typed", |k| *k != 5 && *k != 11), prop::collection::vec(any::<u8>(), 0..40))
            .prop_map(|(kind, body)| Component::Other { kind, body }),
    ]
}

fn text() -> impl Strategy<Value = String> {
    "[^\u{0}]{0,40}"
}

fn packet() -> impl Strategy<Value = Packet> {
    prop_oneof![
        text().prop_map(Packet::Error),
        text().prop_map(Packet::Command),
        text().prop_map(Packet::Xml),
        (any::<u64>(), any::<u32>(), prop::collection::vec(component(), 0..4)).prop_map(|(t, f, components)| {
            Packet::Data(DataPacket { timestamp_us: t, frame_number: f, components })
        }),
        Just(Packet::NoMoreData),
        any::<u8>().prop_map(Packet::Event),
        (7u32..1000, prop::collection::vec(any::<u8>(), 0..40)).prop_map(|(kind, body)| Packet::Other { kind, body }),
    ]
}

/// Equal as QTM would see them: same bytes on the wire (floats compared bit for bit, NaN too).
fn same(a: &Packet, b: &Packet) -> bool {
    a.to_bytes().unwrap() == b.to_bytes().unwrap()
}

proptest! {
    #[test]
    fn packets_round_trip(p in packet()) {
        let bytes = p.to_bytes().unwrap();
        let (back, used) = decode_packet(&bytes).unwrap().unwrap();
        prop_assert_eq!(used, bytes.len());
        prop_assert!(same(&p, &back), "{:?} != {:?}", p, back);
        prop_assert_eq!(u32::from_le_bytes(bytes[..4].try_into().unwrap()) as usize, bytes.len());
    }

    #[test]
    fn a_stream_cut_anywhere_decodes_to_the_same_packets(
        ps in prop::collection::vec(packet(), 1..6),
        cuts in prop::collection::vec(any::<prop::sample::Index>(), 0..8),
    ) {
        let mut stream = Vec::new();
        for p in &ps {
            encode_packet(p, &mut stream).unwrap();
        }
        let mut cuts: Vec<usize> = cuts.iter().map(|i| i.index(stream.len() + 1)).collect();
        cuts.push(stream.len());
        cuts.sort_unstable();
        let (mut buf, mut got, mut fed) = (Vec::new(), Vec::new(), 0);
        for cut in cuts {
            buf.extend_from_slice(&stream[fed..cut]);
            fed = cut;
            while let Some((p, used)) = decode_packet(&buf).unwrap() {
                got.push(p);
                buf.drain(..used);
            }
        }
        prop_assert!(buf.is_empty());
        prop_assert_eq!(got.len(), ps.len());
        for (a, b) in ps.iter().zip(&got) {
            prop_assert!(same(a, b));
        }
    }

    #[test]
    fn any_bytes_decode_or_fail_and_what_decodes_re_encodes(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let _ = split_packet(&bytes);
        if let Ok(Some((p, used))) = decode_packet(&bytes) {
            prop_assert!(used <= bytes.len());
            let again = p.to_bytes().unwrap();
            let (q, _) = decode_packet(&again).unwrap().unwrap();
            prop_assert!(same(&p, &q));
        }
        for kind in [0, 1, 2, 3, 4, 6, 9] {
            let _ = Packet::decode(kind, &bytes);
        }
    }

    #[test]
    fn corrupted_packets_never_panic(p in packet(), at in any::<prop::sample::Index>(), byte in any::<u8>()) {
        let mut bytes = p.to_bytes().unwrap();
        let i = at.index(bytes.len());
        bytes[i] = byte;
        let _ = decode_packet(&bytes);
        bytes.truncate(i);
        let _ = decode_packet(&bytes);
    }
}

#[test]
fn layout_matches_qtm_rt() {
    // One 6D body at (1, 2, 3) mm with the identity: 8 header + 16 data prefix + 16 component
    // prefix + 48 body = 88 bytes, all little-endian.
    let body = Body6d { position_mm: [1.0, 2.0, 3.0], rotation: [1., 0., 0., 0., 1., 0., 0., 0., 1.] };
    let six_d = SixD { drop_rate_2d: 7, out_of_sync_2d: 9, bodies: vec![body] };
    let p =
        Packet::Data(DataPacket { timestamp_us: 0x0102, frame_number: 42, components: vec![Component::SixD(six_d)] });
    let b = p.to_bytes().unwrap();
    assert_eq!(b.len(), 88);
    assert_eq!(&b[..8], &[88, 0, 0, 0, 3, 0, 0, 0]);
    assert_eq!(&b[8..16], &[2, 1, 0, 0, 0, 0, 0, 0]);
    assert_eq!(&b[16..24], &[42, 0, 0, 0, 1, 0, 0, 0]);
    assert_eq!(&b[24..40], &[64, 0, 0, 0, 5, 0, 0, 0, 1, 0, 0, 0, 7, 0, 9, 0]);
    assert_eq!(&b[40..44], &1.0f32.to_le_bytes());
    assert_eq!(Packet::Command("Version 1.25".into()).to_bytes().unwrap()[..8], [21, 0, 0, 0, 1, 0, 0, 0]);
}

#[test]
fn typed_errors() {
    assert_eq!(split_packet(&[4, 0, 0, 0, 1, 0, 0, 0]), Err(DecodeError::BadSize(4)));
    assert_eq!(split_packet(&[9, 0, 0, 0, 1, 0, 0, 0]), Ok(None));
    assert_eq!(Packet::decode(1, b"a\0b\0"), Err(DecodeError::InteriorNul));
    assert_eq!(Packet::decode(1, &[0xff, 0]), Err(DecodeError::NotUtf8));
    assert_eq!(Packet::decode(6, &[1, 2]), Err(DecodeError::BadEvent(2)));
    assert_eq!(Packet::Command("a\0".into()).to_bytes(), Err(EncodeError::Nul));
    assert_eq!(Packet::Other { kind: 3, body: vec![] }.to_bytes(), Err(EncodeError::ReservedType(3)));
    // A 6D component claiming two bodies but sized for one.
    let mut bad = Packet::Data(DataPacket {
        timestamp_us: 0,
        frame_number: 0,
        components: vec![Component::SixD(SixD { drop_rate_2d: 0, out_of_sync_2d: 0, bodies: vec![Body6d::UNTRACKED] })],
    })
    .to_bytes()
    .unwrap();
    bad[32] = 2;
    assert!(matches!(decode_packet(&bad), Err(DecodeError::ComponentSize { kind: 5, .. })));
}
