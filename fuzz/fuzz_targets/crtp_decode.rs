//! Any bytes given to the CRTP decoders yield a message or an error, never a panic; a decoded
//! message re-encodes, and the re-encoded packet decodes to the same message. Covers the
//! commander/localization/supervisor decoder and both directions of the log and parameter
//! subsystems.
#![no_main]

use skein_link::crtp;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(msg) = crtp::decode(data) {
        let again = crtp::encode(&msg).expect("a decoded message re-encodes");
        assert_eq!(crtp::decode(&again), Ok(msg), "decode(encode(decode(x))) == decode(x)");
    }
    if let Ok(req) = crtp::decode_log_request(data) {
        let again = crtp::encode_log_request(&req).expect("a decoded log request re-encodes");
        assert_eq!(crtp::decode_log_request(&again), Ok(req));
    }
    if let Ok(resp) = crtp::decode_log_response(data) {
        let again = crtp::encode_log_response(&resp).expect("a decoded log response re-encodes");
        assert_eq!(crtp::decode_log_response(&again), Ok(resp));
    }
    if let Ok(req) = crtp::decode_param_request(data) {
        let again = crtp::encode_param_request(&req).expect("a decoded param request re-encodes");
        assert_eq!(crtp::decode_param_request(&again), Ok(req));
    }
    if let Ok(resp) = crtp::decode_param_response(data) {
        let again = crtp::encode_param_response(&resp).expect("a decoded param response re-encodes");
        assert_eq!(crtp::decode_param_response(&again), Ok(resp));
    }
});
