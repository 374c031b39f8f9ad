//! Our flight logs read by a reader no one here wrote: the official Python `mcap` package
//! (installed into `target/pyenv` by `tests/run.sh`) opens them with CRC validation, decodes
//! every message of every channel, and reads back the poses we logged.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
    process::Command,
};

use serde_json::Value;
use skein_e2e::python;
use skein_log::{LogReader, foxglove::FrameTransform, topics};
use skein_station::{FlightConfig, SimOptions, run_sim_with};

/// Run the Python reader on `path` (with `--truncated` for a cut file).
fn python_read(py: &Path, path: &Path, truncated: bool) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/read_log.py");
    let mut cmd = Command::new(py);
    cmd.arg(&script).arg(path);
    if truncated {
        cmd.arg("--truncated");
    }
    let run = cmd.output().expect("python runs");
    assert!(run.status.success(), "python reader failed: {}", String::from_utf8_lossy(&run.stderr));
    serde_json::from_slice(&run.stdout).unwrap()
}

/// The default flight (`configs/sim/poster-10.toml`), logged to a scratch file.
fn default_flight_log(name: &str) -> PathBuf {
    let path = std::env::temp_dir().join(format!("skein-py-{}-{name}.mcap", std::process::id()));
    let cfg = FlightConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/sim/poster-10.toml")).unwrap();
    let out = run_sim_with(&cfg, 2, &SimOptions { log: Some(path.clone()), ..SimOptions::default() }).unwrap();
    assert!(out.log.as_ref().unwrap().1.is_ok());
    path
}

#[test]
fn the_python_mcap_reader_validates_and_decodes_our_log() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let path = default_flight_log("full");
    let py_view = python_read(&py, &path, false);

    let ours = LogReader::open(&path).unwrap();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    for m in &ours.messages {
        *counts.entry(m.topic.clone()).or_default() += 1;
    }
    let py_counts: BTreeMap<String, u64> =
        py_view["counts"].as_object().unwrap().iter().map(|(k, v)| (k.clone(), v.as_u64().unwrap())).collect();
    assert_eq!(py_counts, counts, "every message of every channel");
    assert_eq!(py_view["schemas"]["/tf"], "foxglove.FrameTransform");
    assert_eq!(py_view["schemas"]["/scene"], "foxglove.SceneUpdate");
    assert_eq!(py_view["metadata"]["config"]["name"], "poster-10");

    let tf: Vec<FrameTransform> = ours.decode_all(topics::TF).unwrap();
    let py_tf = py_view["tf"].as_array().unwrap();
    assert_eq!(py_tf.len(), tf.len());
    let logged_times: Vec<u64> = ours.topic(topics::TF).map(|m| m.t_ns).collect();
    for ((row, ours), t) in py_tf.iter().zip(&tf).zip(logged_times) {
        assert_eq!(row[0].as_u64().unwrap(), t);
        assert_eq!(row[1], ours.child_frame_id.as_str());
        assert_eq!(row[2].as_f64().unwrap(), ours.translation.x, "poses must be equal to the bit");
        assert_eq!(row[3].as_f64().unwrap(), ours.translation.y);
        assert_eq!(row[4].as_f64().unwrap(), ours.translation.z);
    }
}

#[test]
fn the_python_reader_reads_a_log_cut_short_up_to_its_last_complete_chunk() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let path = default_flight_log("cut");
    let bytes = std::fs::read(&path).unwrap();
    let cut = path.with_extension("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let ours = LogReader::open(&cut).unwrap();
    assert!(ours.truncated.is_some());
    let py_view = python_read(&py, &cut, true);
    assert!(py_view["error"].is_string(), "the cut tail should end the Python read");
    let py_total: u64 = py_view["counts"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
    assert!(py_total > 1000, "python read only {py_total} messages");
    // Python stops at the last complete chunk; ours also decodes what it can of the
    // partial one after it. What both read agrees.
    assert!(py_total <= ours.messages.len() as u64);
    let ours_tf: Vec<FrameTransform> = ours.decode_all(topics::TF).unwrap();
    let py_tf = py_view["tf"].as_array().unwrap();
    assert!(!py_tf.is_empty());
    for (row, o) in py_tf.iter().zip(&ours_tf) {
        assert_eq!(row[2].as_f64().unwrap(), o.translation.x);
        assert_eq!(row[1], o.child_frame_id.as_str());
    }
}
