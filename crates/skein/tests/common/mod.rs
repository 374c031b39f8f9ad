//! What the `skein` binary's test files share: the repository root, running the binary from
//! it, and a scratch directory per test binary and process.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::{
    path::{Path, PathBuf},
    process::{Command, Output},
};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `skein ARGS`, run from the repository root.
pub fn skein(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skein")).args(args).current_dir(root()).output().expect("skein runs")
}

/// `name` in this test binary's scratch directory (created).
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skein-{}-{}", env!("CARGO_CRATE_NAME"), std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A flight summary without the fields that measure this machine rather than the flight.
pub fn flight_part(mut v: serde_json::Value) -> serde_json::Value {
    let o = v.as_object_mut().unwrap();
    o.remove("wall_time_s");
    let qp = o["qp"].as_object_mut().unwrap();
    for k in ["median_us", "p99_us", "max_us"] {
        qp.remove(k);
    }
    v
}
