//! Helpers for skein's end-to-end tests.

use std::path::PathBuf;

use skein_station::FlightConfig;

/// The Python of the test venv: `$SKEIN_PYTHON`, else `target/pyenv/bin/python`.
pub fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SKEIN_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let venv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/pyenv/bin/python");
    venv.exists().then_some(venv)
}

/// The repository's root (configs are found from here).
pub fn root() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A config of `n` drones on a circle of `radius` (m) at 1 m height, each flying to the
/// antipodal point, with `extra` TOML prepended (sections such as `[bus]`).
pub fn circle_config(n: usize, radius: f64, extra: &str) -> FlightConfig {
    let fly = if extra.contains("[fly]") { "" } else { "[fly]\nstart = \"air\"\n" };
    let mut text = format!("{extra}\n{fly}[workspace]\nmin = [-2.0, -2.0, 0.2]\nmax = [2.0, 2.0, 2.0]\n");
    for i in 0..n {
        let a = std::f64::consts::TAU * i as f64 / n as f64;
        let b = a + std::f64::consts::PI;
        text.push_str(&format!(
            "[[drones]]\nname = \"cf{i}\"\nuri = \"sitl://cf{i}\"\nstart = [{:.4}, {:.4}, 1.0]\ngoal = [{:.4}, {:.4}, 1.0]\n",
            radius * a.cos(),
            radius * a.sin(),
            radius * b.cos(),
            radius * b.sin()
        ));
    }
    match FlightConfig::parse(&text, "circle.toml", "circle") {
        Ok(cfg) => cfg,
        Err(e) => panic!("test config invalid: {e}"),
    }
}
