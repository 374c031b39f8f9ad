//! Any bytes given to the NatNet decoder, in every layout version, yield a message or an
//! error, never a panic; a decoded message re-encodes, and re-encoding reaches a fixed point
//! (sections a frame walked over are encoded empty, so the first re-encoding may differ from
//! the input, the second may not). The first byte picks the version, the rest is the datagram.
#![no_main]

use skein_mocap::natnet::{Version, decode, encode};

const VERSIONS: [Version; 6] =
    [Version::V3_0, Version::V3_1, Version::V4_0, Version::V4_1, Version::V4_2, Version::new(4, 9)];

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&pick, datagram)) = data.split_first() else { return };
    let v = VERSIONS[usize::from(pick) % VERSIONS.len()];
    for v in [v, Version::new(2, 9)] {
        if let Ok(msg) = decode(datagram, v) {
            let once = encode(&msg, v).expect("a decoded message re-encodes");
            let again = decode(&once, v).expect("a re-encoded message decodes");
            let twice = encode(&again, v).expect("and re-encodes again");
            assert_eq!(once, twice, "encode(decode(x)) is a fixed point");
        }
    }
});
