//! Any bytes given to the QTM RT decoder yield a packet or an error, never a panic; a decoded
//! packet re-encodes, and the re-encoded packet decodes to the same packet (bit for bit: floats
//! may be NaN). Text also goes through the 6D XML parser and the command parser.
#![no_main]

use skein_mocap::qualisys::{Packet, body_names, decode_packet, parse_command};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(Some((packet, used))) = decode_packet(data) {
        assert!(used <= data.len());
        let again = packet.to_bytes().expect("a decoded packet re-encodes");
        let (back, n) = decode_packet(&again).expect("re-encoded bytes decode").expect("and are complete");
        assert_eq!(n, again.len());
        assert_eq!(back.to_bytes().expect("re-encodes"), again, "decode(encode(decode(x))) == decode(x)");
        match &packet {
            Packet::Xml(xml) => {
                let _ = body_names(xml);
            }
            Packet::Data(d) => {
                for b in d.six_d_bodies().into_iter().flatten() {
                    let _ = b.pose();
                }
            }
            _ => {}
        }
    }
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = body_names(text);
        let _ = parse_command(text);
    }
});
