//! Any bytes given to the VRPN decoders (cookie, message framing, names, tracker poses) yield a
//! value or an error, never a panic; what decodes re-encodes to bytes that decode the same.
#![no_main]

use skein_mocap::vrpn::{Cookie, PosQuat, decode_message, decode_name, encode_name};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(cookie) = Cookie::decode(data) {
        let bytes = cookie.encode().expect("a decoded cookie re-encodes");
        assert_eq!(Cookie::decode(&bytes), Ok(cookie));
    }
    if let Ok(Some((message, used))) = decode_message(data) {
        assert!(used <= data.len() && used % 8 == 0);
        let again = message.to_bytes().expect("a decoded message re-encodes");
        assert_eq!(decode_message(&again), Ok(Some((message.clone(), again.len()))));
        if let Ok(name) = decode_name(&message.payload)
            && let Ok(payload) = encode_name(&name)
        {
            assert_eq!(decode_name(&payload), Ok(name));
        }
        if let Ok(report) = PosQuat::decode(&message.payload) {
            let _ = report.pose();
            assert_eq!(PosQuat::decode(&report.encode()).map(|r| r.encode()), Ok(report.encode()));
        }
    }
});
