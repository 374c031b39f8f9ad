//! `skein report` on a real log written by `skein sim`, and on its truncated and damaged
//! copies: what the log holds, and the verdict as the exit code of sim and fly
//! (`crates/skein/src/verdict.rs`): 0 clean, 1 nothing to judge, 5 incomplete.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::{root, scratch, skein};
use std::path::{Path, PathBuf};

use serde_json::Value;

/// `skein report LOG --json JSON`: exit code, stdout, stderr and the JSON written (if any).
fn report(log: &Path) -> (Option<i32>, String, String, Option<Value>) {
    let json = log.with_extension("json");
    std::fs::remove_file(&json).ok();
    let out = skein(&["report", log.to_str().unwrap(), "--json", json.to_str().unwrap()]);
    let written = std::fs::read_to_string(&json).ok().map(|t| serde_json::from_str(&t).unwrap());
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (out.status.code(), text(&out.stdout), text(&out.stderr), written)
}

/// The first `n` bytes of `log`, as a new file.
fn cut(log: &Path, n: usize, name: &str) -> PathBuf {
    let bytes = std::fs::read(log).unwrap();
    let path = scratch(name);
    std::fs::write(&path, &bytes[..n.min(bytes.len())]).unwrap();
    path
}

fn sim_log(name: &str) -> PathBuf {
    let log = scratch(name);
    let out = skein(&["sim", "--seed", "2", "--log", log.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    log
}

#[test]
fn a_complete_sitl_log_is_a_clean_flight_and_its_truncated_copies_are_untrusted() {
    let log = sim_log("full.mcap");
    let (code, stdout, stderr, _) = report(&log);
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(stdout.contains("a SITL swarm flight, complete:"), "{stdout}");
    assert!(stdout.contains("/end at "), "{stdout}");
    assert!(stdout.contains("separation   min 0."), "{stdout}");

    // The issue's case: the first 5,000 bytes were "a real flight", min 0.000 m, exit 0.
    let (code, stdout, stderr, json) = report(&cut(&log, 5_000, "head5k.mcap"));
    assert_eq!(code, Some(5), "{stdout}{stderr}");
    assert!(stdout.contains("INCOMPLETE"), "{stdout}");
    assert!(!stdout.contains("real swarm flight") && !stdout.contains("0.000 m"), "{stdout}");
    assert!(stderr.contains("the log is incomplete"), "{stderr}");
    assert!(json.is_none(), "no summary is made from nothing: {json:?}");

    // Cut before any sample: the config is there, the summary is all "no data".
    let (code, stdout, _, json) = report(&cut(&log, 20_000, "head20k.mcap"));
    assert_eq!(code, Some(5), "{stdout}");
    assert!(stdout.contains("poster-10 (10 drones)") && stdout.contains("a SITL swarm flight, INCOMPLETE"), "{stdout}");
    assert!(stdout.contains("separation   no data") && stdout.contains("reached      no data"), "{stdout}");
    let json = json.unwrap();
    assert_eq!(json["min_distance_m"], Value::Null, "{json}");
    assert_eq!(json["collisions"], Value::Null, "{json}");
    assert_eq!(json["log"]["kind"], "sitl_swarm", "{json}");

    // Cut mid-flight: what it holds is summarised, and said to be partial.
    let len = std::fs::metadata(&log).unwrap().len() as usize;
    let (code, stdout, stderr, json) = report(&cut(&log, len / 2, "half.mcap"));
    assert_eq!(code, Some(5), "{stdout}{stderr}");
    assert!(stdout.contains("no /end"), "{stdout}");
    assert!(stdout.contains("rounds, log time 0.01-"), "{stdout}");
    assert!(stdout.contains("colliding pairs, by the end of the log"), "{stdout}");
    assert!(stderr.contains("cut short at byte"), "{stderr}");
    let json = json.unwrap();
    assert!(json["min_distance_m"].as_f64().unwrap() > 0.2, "{json}");
    assert_eq!(json["wall_time_s"], Value::Null, "wall time is in /end, which the log lacks: {json}");
    assert!(json["log"]["rounds"].as_u64().unwrap() > 0, "{json}");

    // docs/logs.md's sample, the first 100 kB of a sim log: the same lines, in its order.
    let (_, stdout, _, _) = report(&cut(&log, 100_000, "head100k.mcap"));
    let doc = std::fs::read_to_string(root().join("docs/logs.md")).unwrap();
    let block = doc.split("### What the log holds").nth(1).unwrap().split("```text\n").nth(1).unwrap();
    let block = block.split("```").next().unwrap();
    let labels = |t: &str| -> Vec<String> {
        let lines = t.lines().filter(|l| !l.contains("summary written to"));
        lines.map(|l| l.split(|c: char| c.is_ascii_digit()).next().unwrap().trim().to_string()).collect()
    };
    assert_eq!(labels(block), labels(&stdout), "docs/logs.md's sample is stale; the command prints\n{stdout}");

    // Damaged in the middle (a run of bytes overwritten): read around, untrusted.
    let mut bytes = std::fs::read(&log).unwrap();
    bytes[len / 3..len / 3 + 64].fill(0xa5);
    let damaged = scratch("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let (code, stdout, stderr, _) = report(&damaged);
    assert_eq!(code, Some(5), "{stdout}{stderr}");
    assert!(stdout.contains("INCOMPLETE"), "{stdout}");
}

#[test]
fn a_lean_log_keeps_no_ground_truth_a_fifth_of_the_scene_and_still_reports_and_replays() {
    let (full, lean) = (sim_log("detail-full.mcap"), scratch("detail-lean.mcap"));
    let out = skein(&["sim", "--seed", "2", "--log", lean.to_str().unwrap(), "--log-detail", "lean"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let count = |log: &Path, topic: &str| {
        let reader = skein_log::LogReader::open(log).unwrap();
        reader.topic(topic).count()
    };
    let (scene_full, scene_lean) = (count(&full, skein_log::topics::SCENE), count(&lean, skein_log::topics::SCENE));
    assert!(count(&full, skein_log::topics::TRUTH) > 100 && count(&lean, skein_log::topics::TRUTH) == 0);
    assert!(
        scene_lean > 0 && scene_lean * 5 <= scene_full + 5 && scene_lean * 5 + 5 >= scene_full,
        "{scene_lean} {scene_full}"
    );
    assert_eq!(count(&full, skein_log::topics::ROUNDS), count(&lean, skein_log::topics::ROUNDS));
    assert!(std::fs::metadata(&lean).unwrap().len() < std::fs::metadata(&full).unwrap().len() * 3 / 4);
    let (code, stdout, stderr, json) = report(&lean);
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(stdout.contains("a SITL swarm flight logged lean (from the station's mocap estimates"), "{stdout}");
    assert!(stdout.contains("simulated in"), "{stdout}");
    assert_eq!(json.unwrap()["agents"], 10);
    let replay = skein(&["replay", lean.to_str().unwrap(), "--check"]);
    assert!(replay.status.success(), "{}", String::from_utf8_lossy(&replay.stderr));
    assert!(String::from_utf8_lossy(&replay.stdout).contains("reproduced bit for bit"));
}

#[test]
fn a_file_that_is_no_skein_log_is_nothing_to_judge() {
    let junk = scratch("junk.mcap");
    std::fs::write(&junk, b"not a flight log at all").unwrap();
    let (code, _, stderr, _) = report(&junk);
    assert_eq!(code, Some(1), "{stderr}");
    let (code, _, stderr, _) = report(&scratch("absent.mcap"));
    assert_eq!(code, Some(1), "{stderr}");
}

#[test]
fn a_truncated_formation_log_is_untrusted() {
    let dir = root().join("configs/formation");
    let text = std::fs::read_to_string(dir.join("velocity-sharing.toml")).unwrap();
    let scenario = dir.join("scenario-1.toml").canonicalize().unwrap();
    let text = text
        .replace("seed = 1\n", "seed = 1\nduration_s = 1.0\n")
        .replace("\"scenario-1.toml\"", &format!("{:?}", scenario.display().to_string()));
    let cfg = scratch("vs.toml");
    std::fs::write(&cfg, text).unwrap();
    let log = scratch("formation.mcap");
    let out = skein(&["sim", cfg.to_str().unwrap(), "--log", log.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (code, stdout, stderr, _) = report(&log);
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(stdout.contains("a formation flight, complete: "), "{stdout}");
    let len = std::fs::metadata(&log).unwrap().len() as usize;
    // A one-second flight is one chunk: cut inside it, no step is left to summarise.
    let (code, stdout, stderr, json) = report(&cut(&log, len / 3, "formation-cut.mcap"));
    assert_eq!(code, Some(5), "{stdout}{stderr}");
    assert!(stdout.contains("a formation flight, INCOMPLETE") && stdout.contains("0 of 20 steps"), "{stdout}");
    assert!(stdout.contains("summary      no data") && !stdout.contains("0 solves"), "{stdout}");
    let json = json.unwrap();
    for k in ["messages", "solve", "overall_error"] {
        assert_eq!(json[k], Value::Null, "{k} in {json}");
    }
    assert_eq!(json["log"]["planned_rounds"], 20, "{json}");
    // Cut in the summary section (indexes) after the data: every step and the end record are
    // there, so the flight is judged; the missing index is a note.
    let (code, stdout, stderr, _) = report(&cut(&log, len - 100, "formation-tail.mcap"));
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(
        stdout.contains("20 of 20 steps") && stdout.contains("summary section, after the data, is missing"),
        "{stdout}"
    );
}

#[test]
fn a_ground_flight_is_judged_by_the_lifecycle_in_its_log() {
    let log = scratch("lab.mcap");
    let out = skein(&["sim", "configs/sim/lab-4.toml", "--log", log.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (code, stdout, stderr, _) = report(&log);
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(stdout.contains("drone cf4      armed (armed) > taking_off (takeoff)"), "{stdout}");
    assert!(stdout.contains("> stopped (motors_stopped)"), "{stdout}");
}
