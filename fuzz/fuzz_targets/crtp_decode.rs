//! Any bytes given to the CRTP decoder yield a message or an error, never a panic; a decoded
//! message re-encodes, and the re-encoded packet decodes to the same message.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(msg) = skein_link::crtp::decode(data) {
        let again = skein_link::crtp::encode(&msg).expect("a decoded message re-encodes");
        assert_eq!(skein_link::crtp::decode(&again), Ok(msg), "decode(encode(decode(x))) == decode(x)");
    }
});
