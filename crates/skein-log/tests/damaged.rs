//! Damaged logs written by our writer: every one reads to what is left or to a typed error,
//! never to an abort or a panic, and what reads as intact is exactly what was written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "support/mutate.rs"]
mod mutate;

use std::{collections::BTreeMap, io::Read};

use skein_log::{
    LogReader, LogWriter, SchemaId,
    foxglove::{Log, Time},
    records::TruthRecord,
    topics,
};

fn scratch(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("skein-log-damaged-{}-{name}", std::process::id()))
}

/// A log of 24 chunks (one closed every 25 messages), with config and software metadata.
fn base_log() -> Vec<u8> {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let path = scratch(&format!("base-{}.mcap", N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)));
    let mut w = LogWriter::create(&path).unwrap();
    w.metadata(topics::META_CONFIG, BTreeMap::from([("toml".to_string(), "name = \"base\"".to_string())]));
    w.metadata(topics::META_SOFTWARE, BTreeMap::from([("seed".to_string(), "1".to_string())]));
    for i in 0..600u64 {
        let t_ns = i * 10_000_000;
        let truth = TruthRecord {
            timestamp: Time::from_ns(t_ns),
            t_ns,
            pos: vec![[i as f64 * 0.01, 1.0 / 3.0, 1.0], [0.5, -0.25, 1.0]],
            vel: vec![[0.1, 0.0, 0.0], [0.0; 3]],
            motors_on: vec![true, i < 300],
        };
        w.write(topics::TRUTH, SchemaId::Truth, t_ns, &truth);
        if i % 50 == 0 {
            let log = Log { timestamp: Time::from_ns(t_ns), level: 2, message: format!("event {i}"), ..event() };
            w.write(topics::EVENTS, SchemaId::Log, t_ns, &log);
        }
        if i % 25 == 24 {
            w.flush();
        }
    }
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    bytes
}

fn event() -> Log {
    Log {
        timestamp: Time::from_ns(0),
        level: 2,
        message: String::new(),
        name: "cf1".into(),
        file: String::new(),
        line: 0,
    }
}

#[test]
fn the_reader_reads_what_the_mcap_crate_reads() {
    let base = base_log();
    let ours = LogReader::from_bytes(&base).unwrap();
    assert!(ours.is_intact(), "{:?} {:?}", ours.truncated, ours.damaged);
    assert_eq!(ours.profile.as_deref(), Some("skein"));
    let theirs: Vec<(String, u64, Vec<u8>)> = mcap::MessageStream::new(&base)
        .unwrap()
        .map(|m| m.unwrap())
        .map(|m| (m.channel.topic.clone(), m.log_time, m.data.into_owned()))
        .collect();
    let ours_: Vec<(String, u64, Vec<u8>)> =
        ours.messages.iter().map(|m| (m.topic.clone(), m.t_ns, m.data.clone())).collect();
    assert_eq!(ours_, theirs);
    assert_eq!(ours.topic(topics::EVENTS).next().unwrap().schema, "foxglove.Log");
    assert_eq!(ours.metadata["config"]["toml"], "name = \"base\"");
    assert_eq!(mutate::layout(&base).iter().filter(|r| r.op == 0x06).count(), 24);
}

/// The first chunk, decompressed, with its last record's length set to `len`, recompressed
/// with a CRC that matches: what made `mcap` reserve exabytes and abort.
fn with_inner_length(base: &[u8], len: u64) -> Vec<u8> {
    let c = mutate::layout(base).into_iter().find(|r| r.op == 0x06).unwrap();
    let body = &base[c.start + 9..c.end];
    let comp_len = u32::from_le_bytes(body[28..32].try_into().unwrap()) as usize;
    let mut records = Vec::new();
    zstd::stream::read::Decoder::new(&body[32 + comp_len + 8..]).unwrap().read_to_end(&mut records).unwrap();
    let (mut at, mut last) = (0, 0);
    while at < records.len() {
        last = at;
        at += 9 + u64::from_le_bytes(records[at + 1..at + 9].try_into().unwrap()) as usize;
    }
    records[last + 1..last + 9].copy_from_slice(&len.to_le_bytes());
    let packed = zstd::stream::encode_all(&records[..], 3).unwrap();
    let mut new_body = body[..32 + comp_len].to_vec();
    new_body[24..28].copy_from_slice(&crc32fast::hash(&records).to_le_bytes());
    new_body.extend_from_slice(&(packed.len() as u64).to_le_bytes());
    new_body.extend_from_slice(&packed);
    let mut out = base[..c.start].to_vec();
    out.push(0x06);
    out.extend_from_slice(&(new_body.len() as u64).to_le_bytes());
    out.extend_from_slice(&new_body);
    out.extend_from_slice(&base[c.end..]);
    out
}

#[test]
fn a_chunk_whose_record_claims_exabytes_is_read_in_part_not_allocated() {
    let base = base_log();
    for len in [3_906_644_215_474_763_063, u64::MAX, u64::MAX - 8, 1 << 40] {
        let r = LogReader::from_bytes(&with_inner_length(&base, len)).unwrap();
        assert!(r.damaged.iter().any(|d| d.what.contains("runs past its end")), "{:?}", r.damaged);
        // Only the record with the damaged length is lost.
        assert_eq!(r.topic(topics::TRUTH).count(), 599, "{:?}", r.damaged);
    }
}

#[test]
fn a_cut_log_says_where_it_ends_and_keeps_every_whole_chunk() {
    let base = base_log();
    let recs = mutate::layout(&base);
    let third = recs.iter().filter(|r| r.op == 0x06).nth(2).unwrap();
    let r = LogReader::from_bytes(&base[..third.start + 100]).unwrap();
    let t = r.truncated.clone().unwrap();
    assert_eq!((t.at_byte, t.file_bytes), (third.start as u64, third.start as u64 + 100));
    assert!(t.to_string().contains("inside a chunk"), "{t}");
    assert!(r.topic(topics::TRUTH).count() >= 50, "two whole chunks of 25");
    assert!(r.damaged.is_empty(), "{:?}", r.damaged);
}

#[test]
fn a_duplicated_or_swapped_chunk_is_noted_and_the_messages_stay_in_order() {
    let base = base_log();
    let recs = mutate::layout(&base);
    let clean = LogReader::from_bytes(&base).unwrap();
    let c: Vec<_> = recs.iter().filter(|r| r.op == 0x06).collect();
    let mut dup = base[..c[3].end].to_vec();
    dup.extend_from_slice(&base[c[3].start..]);
    let r = LogReader::from_bytes(&dup).unwrap();
    assert!(r.damaged.iter().any(|d| d.what.contains("repeating")), "{:?}", r.damaged);
    assert_eq!(r.messages, clean.messages);
    let mut swapped = base[..c[1].start].to_vec();
    swapped.extend_from_slice(&base[c[2].start..c[2].end]);
    swapped.extend_from_slice(&base[c[1].end..c[2].start]);
    swapped.extend_from_slice(&base[c[1].start..c[1].end]);
    swapped.extend_from_slice(&base[c[2].end..]);
    let r = LogReader::from_bytes(&swapped).unwrap();
    assert!(r.damaged.iter().any(|d| d.what.contains("out of time order")), "{:?}", r.damaged);
    assert_eq!(r.messages, clean.messages);
}

/// What one damaged file read to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Outcome {
    /// Read as intact, and equal to the base.
    Intact,
    /// Read with damaged parts skipped.
    Damaged,
    /// Read up to a point.
    Truncated,
    /// Refused with a typed error.
    Error,
}

#[test]
fn twelve_hundred_damaged_logs_read_to_what_is_left_or_to_a_typed_error() {
    let base = base_log();
    let recs = mutate::layout(&base);
    let clean = LogReader::from_bytes(&base).unwrap();
    let mut seen: BTreeMap<(mutate::Kind, Outcome), usize> = BTreeMap::new();
    for seed in 0..1200 {
        let (kind, buf) = mutate::mutate(&base, &recs, seed);
        let outcome = match LogReader::from_bytes(&buf) {
            Err(e) => {
                assert!(matches!(e, skein_log::LogError::Mcap(_)), "seed {seed}: {e}");
                Outcome::Error
            }
            Ok(r) => {
                assert!(r.messages.len() <= clean.messages.len(), "seed {seed}: more messages than written");
                let bad: Vec<_> = r
                    .messages
                    .windows(2)
                    .filter(|w| w[0].t_ns > w[1].t_ns)
                    .map(|w| (w[0].t_ns, w[1].t_ns, w[0].topic.clone(), w[1].topic.clone()))
                    .take(3)
                    .collect();
                assert!(
                    bad.is_empty(),
                    "seed {seed} ({kind:?}): out of order {bad:?} damaged {:?} truncated {:?}",
                    r.damaged,
                    r.truncated
                );
                if r.is_intact() {
                    assert_eq!(r.messages, clean.messages, "seed {seed} ({kind:?}) reads as intact but differs");
                    assert_eq!(r.metadata, clean.metadata, "seed {seed} ({kind:?})");
                    Outcome::Intact
                } else if r.truncated.is_some() {
                    Outcome::Truncated
                } else {
                    Outcome::Damaged
                }
            }
        };
        *seen.entry((kind, outcome)).or_default() += 1;
    }
    eprintln!("outcomes by kind: {seen:?}");
    for outcome in [Outcome::Intact, Outcome::Damaged, Outcome::Truncated, Outcome::Error] {
        assert!(seen.keys().any(|k| k.1 == outcome), "no mutation gave {outcome:?}: {seen:?}");
    }
}
