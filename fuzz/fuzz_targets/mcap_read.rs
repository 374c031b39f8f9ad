//! Any bytes given to the flight-log reader yield messages or an error, never a panic.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = skein_log::LogReader::from_bytes(data);
});
