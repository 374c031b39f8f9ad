//! Write a log, read it back with the real MCAP reader, also after cutting it short.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;

use skein_log::{
    LogReader, LogWriter, SchemaId,
    foxglove::{Log, Time},
    records::TruthRecord,
    topics,
};

fn scratch(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("skein-log-{}-{name}", std::process::id()))
}

fn truth(i: u64) -> TruthRecord {
    let t_ns = i * 2_000_000;
    TruthRecord {
        timestamp: Time::from_ns(t_ns),
        t_ns,
        pos: vec![[i as f64 * 0.1, 1.0 / 3.0, 2.0]],
        vel: vec![[0.0; 3]],
        motors_on: vec![true],
    }
}

#[test]
fn messages_and_metadata_round_trip() {
    let path = scratch("rt.mcap");
    let mut w = LogWriter::create(&path).unwrap();
    w.metadata("config", BTreeMap::from([("toml".to_string(), "name = \"x\"".to_string())]));
    for i in 0..100 {
        w.write(topics::TRUTH, SchemaId::Truth, i * 2_000_000, &truth(i));
    }
    let log = Log {
        timestamp: Time::from_ns(5),
        level: 2,
        message: "hi".into(),
        name: "cf1".into(),
        file: String::new(),
        line: 0,
    };
    w.write(topics::EVENTS, SchemaId::Log, 5, &log);
    assert_eq!(w.finish().unwrap(), 101);
    let r = LogReader::open(&path).unwrap();
    assert!(r.truncated.is_none(), "{:?}", r.truncated);
    let back: Vec<TruthRecord> = r.decode_all(topics::TRUTH).unwrap();
    assert_eq!(back, (0..100).map(truth).collect::<Vec<_>>());
    assert_eq!(r.topic(topics::EVENTS).next().unwrap().schema, "foxglove.Log");
    assert_eq!(r.metadata["config"]["toml"], "name = \"x\"");
}

#[test]
fn a_log_cut_short_is_readable_up_to_its_last_flushed_chunk() {
    let path = scratch("cut.mcap");
    let mut w = LogWriter::create(&path).unwrap();
    for i in 0..50 {
        w.write(topics::TRUTH, SchemaId::Truth, i, &truth(i));
    }
    w.flush();
    let flushed = std::fs::metadata(&path).unwrap().len();
    for i in 50..100 {
        w.write(topics::TRUTH, SchemaId::Truth, i, &truth(i));
    }
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // Cut in the middle of what came after the flush, as a SIGKILL would.
    let cut = &bytes[..(flushed as usize + 40).min(bytes.len() - 1)];
    let r = LogReader::from_bytes(cut).unwrap();
    assert!(r.truncated.is_some());
    let back: Vec<TruthRecord> = r.decode_all(topics::TRUTH).unwrap();
    assert_eq!(back.len(), 50);
    assert_eq!(back[49], truth(49));
}

#[test]
fn garbage_is_an_error_not_a_panic() {
    assert!(LogReader::from_bytes(b"not an mcap file at all").is_err());
    assert!(LogReader::from_bytes(b"").is_err());
    // The magic and then garbage: nothing readable, and it says why.
    let r = LogReader::from_bytes(&[0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n', 1, 2, 3]).unwrap();
    assert!(r.messages.is_empty());
    assert!(r.truncated.is_some());
}
