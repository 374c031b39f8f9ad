//! Any bytes given to the MAVLink codec, unsigned or signed, as a serial stream in chunks or as
//! one datagram, yield frames or typed errors, never a panic. The bytes are also wrapped in a
//! frame with a valid CRC (first two bytes pick the message id) so that the payload parsers are
//! reached; what decodes re-encodes to a fixed point.
#![no_main]

use skein_link::mav::{Endpoint, MavCodec, MavMessage, Message, mavlink};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    for key in [None, Some([0x42u8; 32])] {
        let mut codec = MavCodec::new(Endpoint::GCS, key);
        let chunk = data.first().map_or(1, |b| usize::from(*b % 64) + 1);
        for c in data.chunks(chunk) {
            let _ = codec.decode(c);
        }
        let _ = codec.decode_datagram(data);
    }
    if data.len() < 2 {
        return;
    }
    let msg_id = u32::from(u16::from_le_bytes([data[0], data[1]])) % 13_000;
    let payload = &data[2..data.len().min(2 + 255)];
    let id = msg_id.to_le_bytes();
    let mut frame = vec![0xFD, payload.len() as u8, 0, 0, 0, 1, 1, id[0], id[1], id[2]];
    frame.extend_from_slice(payload);
    let crc = mavlink::calculate_crc(&frame[1..], MavMessage::extra_crc(msg_id));
    frame.extend_from_slice(&crc.to_le_bytes());
    let mut rx = MavCodec::new(Endpoint::GCS, None);
    for r in rx.decode(&frame) {
        if let Ok((_, msg)) = r {
            let mut tx = MavCodec::new(Endpoint::GCS, None);
            let once = tx.encode(&msg, 0).expect("unsigned encoding cannot fail");
            let again = rx.decode(&once).pop().and_then(Result::ok).expect("our own frame decodes").1;
            let mut tx2 = MavCodec::new(Endpoint::GCS, None);
            assert_eq!(tx2.encode(&again, 0).ok(), Some(once), "re-encoding is a fixed point");
        }
    }
});
