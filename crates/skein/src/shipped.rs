//! The shipped configs, built into the binary: `skein sim` and the benchmarks find their
//! default configs from any directory. A file on disk at the same path wins.

use std::path::Path;

use skein_station::{ConfigError, FlightConfig};

/// The default flight (`skein sim`).
pub(crate) const DEFAULT_CONFIG: &str = "configs/sim/poster-10.toml";
/// Template of the transitions benchmark.
pub(crate) const BENCH_CONFIG: &str = "configs/bench/transitions.toml";
/// The lab lifecycle in SITL (`skein bench faults`).
pub(crate) const LAB_CONFIG: &str = "configs/sim/lab-4.toml";

const SHIPPED: [(&str, &str); 3] = [
    (DEFAULT_CONFIG, include_str!("../../../configs/sim/poster-10.toml")),
    (BENCH_CONFIG, include_str!("../../../configs/bench/transitions.toml")),
    (LAB_CONFIG, include_str!("../../../configs/sim/lab-4.toml")),
];

/// The built-in text of a shipped config that is not on disk here.
fn built_in(path: &Path) -> Option<&'static str> {
    if path.exists() {
        return None;
    }
    SHIPPED.iter().find(|(p, _)| Path::new(p) == path).map(|(_, text)| *text)
}

fn stem(path: &Path) -> String {
    path.file_stem().map_or_else(|| "config".into(), |s| s.to_string_lossy().into_owned())
}

/// [`FlightConfig::load`], falling back to the built-in copy of a shipped config.
pub(crate) fn load(path: &Path) -> Result<FlightConfig, ConfigError> {
    match built_in(path) {
        Some(text) => FlightConfig::parse(text, &format!("{} (built in)", path.display()), &stem(path)),
        None => FlightConfig::load(path),
    }
}

/// [`FlightConfig::load_template`], falling back to the built-in copy of a shipped config.
pub(crate) fn load_template(path: &Path) -> Result<FlightConfig, ConfigError> {
    match built_in(path) {
        Some(text) => FlightConfig::parse_template(text, &format!("{} (built in)", path.display()), &stem(path)),
        None => FlightConfig::load_template(path),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_copies_are_the_shipped_files() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        for (path, text) in SHIPPED {
            assert_eq!(std::fs::read_to_string(root.join(path)).unwrap(), text, "{path}");
        }
    }
}
