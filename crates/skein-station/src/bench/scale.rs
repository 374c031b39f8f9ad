//! `skein bench scale`: random transitions from ten to a thousand drones, in rooms that keep
//! the density of Luis & Schoellig's 100-agent C++ run (100 drones in 6 x 6 x 3 m): round
//! compute, real-time factor, arrival, separation and peak memory per swarm size.
//!
//! Each size is one SITL flight of the transition benchmark's controller (its template),
//! judged on the plant's ground truth like the other benchmarks. The round compute is the
//! wall time from handing every flying drone its inputs to the last drone's plan, with the
//! controllers running in parallel on the runtime's workers; the real-time factor is the
//! simulated flight time over the wall time of the whole flight (plant, mocap, links,
//! station and controllers, unpaced).

use serde::Serialize;
use skein_metrics::QpStats;

use crate::{
    bench::{BenchError, TransitionSpec, bench_config, random_drones, trial_seed},
    config::FlightConfig,
    flightlog::LogDetail,
    sim::{SimOptions, run_sim_with},
};

/// The room of the reference run (m) and how many drones it held.
pub const BASE_ROOM_M: [f64; 3] = [6.0, 6.0, 3.0];
/// Drones in [`BASE_ROOM_M`].
pub const BASE_AGENTS: usize = 100;
/// Height of the room's floor (m).
pub const FLOOR_M: f64 = 0.2;

/// Results for one swarm size.
#[derive(Debug, Clone, Serialize)]
pub struct ScaleResult {
    /// Room size (m).
    pub room_m: [f64; 3],
    /// Round compute (ms): `median`, `p99`, `max`.
    pub round_ms: Percentiles,
    /// Controller steps (us) over every drone and round.
    pub step_us: QpStats,
    /// Simulated flight time over wall time.
    pub realtime_factor: f64,
    /// Simulated flight time (s).
    pub sim_time_s: f64,
    /// Wall time of the flight (s).
    pub wall_time_s: f64,
    /// Fraction of drones at their goals at the end.
    pub success_rate: f64,
    /// When the last drone arrived (s); null if not all did before the deadline.
    pub transition_time_s: Option<f64>,
    /// Pairs that came closer than r_min (downwash ellipsoid).
    pub collisions: usize,
    /// Smallest centre-to-centre distance (m).
    pub min_distance_m: f64,
    /// Smallest distance in the downwash metric, the one r_min is judged in (m).
    pub min_scaled_distance_m: f64,
    /// Peak resident memory of the process during this flight (MB); null where the OS
    /// does not tell (`VmHWM` in `/proc/self/status`, reset before each flight).
    pub peak_rss_mb: Option<f64>,
    /// The flight log, when one was written: its path, size and size per drone-minute.
    pub log: Option<ScaleLog>,
}

/// A flight log written by the benchmark (lean: [`crate::flightlog::LogDetail::Lean`]).
#[derive(Debug, Clone, Serialize)]
pub struct ScaleLog {
    /// Where.
    pub path: std::path::PathBuf,
    /// Size (MB, 10^6 bytes).
    pub mb: f64,
    /// Size per drone-minute of flight (MB).
    pub mb_per_drone_minute: f64,
}

/// Median, 99th percentile and maximum.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Percentiles {
    /// Median.
    pub median: f64,
    /// 99th percentile (nearest rank).
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

impl Percentiles {
    fn of(samples: &[f64]) -> Self {
        let s = QpStats::from_samples(samples);
        Self { median: s.median_us, p99: s.p99_us, max: s.max_us }
    }
}

/// The room for `n` drones at the reference density (m).
pub fn room_m(n: usize) -> [f64; 3] {
    let k = (n.max(1) as f64 / BASE_AGENTS as f64).cbrt();
    BASE_ROOM_M.map(|side| side * k)
}

/// The transition benchmark's setting in the room for `n` drones.
fn room_spec(n: usize, deadline_s: f64) -> TransitionSpec {
    TransitionSpec { room_m: room_m(n), floor_m: FLOOR_M, deadline_s, ..TransitionSpec::default() }
}

/// Fly one random transition per size in `agents` (seeded by `seed`), `deadline_s` each,
/// with a lean flight log in `log_dir` if given; `progress(n)` before each flight.
pub fn run_scale(
    template: &FlightConfig,
    agents: &[usize],
    (seed, deadline_s): (u64, f64),
    log_dir: Option<&std::path::Path>,
    mut progress: impl FnMut(usize),
) -> Result<Vec<(usize, ScaleResult)>, BenchError> {
    let mut out = Vec::new();
    for &n in agents {
        progress(n);
        let room = room_m(n);
        let spec = room_spec(n, deadline_s);
        let cfg = bench_config(template, &spec);
        let flight_seed = trial_seed(seed, n, 0);
        let flight = cfg.with_drones(random_drones(&cfg, &spec, n, flight_seed)?)?;
        reset_peak_rss();
        let log = log_dir.map(|dir| dir.join(format!("scale-{n}.mcap")));
        let options = SimOptions { log: log.clone(), log_detail: LogDetail::Lean, ..SimOptions::default() };
        let sim = run_sim_with(&flight, flight_seed, &options)?;
        let (m, s) = (&sim.metrics, &sim.summary);
        let round_ms: Vec<f64> = sim.report.round_us.iter().map(|us| us * 1e-3).collect();
        out.push((
            n,
            ScaleResult {
                room_m: room,
                round_ms: Percentiles::of(&round_ms),
                step_us: QpStats::from_samples(&sim.report.step_us),
                realtime_factor: s.sim_time_s / s.wall_time_s.max(1e-9),
                sim_time_s: s.sim_time_s,
                wall_time_s: s.wall_time_s,
                success_rate: m.reached() as f64 / n.max(1) as f64,
                transition_time_s: m.transition_time_s(),
                collisions: m.collisions(),
                min_distance_m: m.min_distance_m(),
                min_scaled_distance_m: m.min_scaled_distance_m(),
                peak_rss_mb: peak_rss_mb(),
                log: log.and_then(|path| {
                    let mb = std::fs::metadata(&path).ok()?.len() as f64 / 1e6;
                    let mb_per_drone_minute = mb / (n as f64 * s.sim_time_s.max(1e-9) / 60.0);
                    Some(ScaleLog { path, mb, mb_per_drone_minute })
                }),
            },
        ));
    }
    Ok(out)
}

/// Reset the kernel's peak-RSS mark of this process (Linux: `5` into `clear_refs`).
fn reset_peak_rss() {
    // Where the OS has no such file the peak is simply not reported.
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// Peak resident memory since the last reset (MB), where the OS tells.
fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::sim::run_sim;

    #[test]
    fn rooms_keep_the_reference_density() {
        for n in [10, 100, 300, 1000] {
            let [x, y, z] = room_m(n);
            let per_m3 = n as f64 / (x * y * z);
            assert!((per_m3 - 100.0 / 108.0).abs() < 1e-9, "{n}: {per_m3}");
        }
        assert_eq!(room_m(100), BASE_ROOM_M);
    }

    #[test]
    fn the_neighbour_grid_changes_no_plan() {
        // 40 drones at the reference density (a 4.4 m room): a synchronous lossless bus
        // gives each drone only its neighbourhood, through the grid; a bus that could lose
        // a message (with probability 1e-12, so none is lost) gives every drone every plan.
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/bench/transitions.toml");
        let template = FlightConfig::load_template(std::path::Path::new(path)).unwrap();
        let spec = room_spec(40, 6.0);
        let cfg = bench_config(&template, &spec);
        let grid = cfg.with_drones(random_drones(&cfg, &spec, 40, 3).unwrap()).unwrap();
        let mut every = grid.clone();
        every.bus.drop_prob = 1e-12;
        every.mpc.robust.sharing = skein_mpc::Sharing::Synchronous;
        let far =
            grid.drones.iter().flat_map(|a| grid.drones.iter().map(move |b| (a.start_world - b.start_world).norm()));
        let radius = skein_mpc::neighbourhood_radius_m(&grid.mpc, 0.0);
        assert!(far.fold(0.0, f64::max) > radius + 1.0, "some drones must be out of each other's neighbourhood");
        let (a, b) = (run_sim(&grid, 3, Some(2)).unwrap(), run_sim(&every, 3, Some(2)).unwrap());
        assert_eq!(b.report.bus.dropped, 0);
        assert_eq!(a.report.step_us.len(), b.report.step_us.len());
        assert_eq!(a.report.outcomes, b.report.outcomes);
        assert_eq!(a.final_pos_world, b.final_pos_world, "the same flight, bit for bit");
        assert_eq!(a.metrics.min_scaled_distance_m(), b.metrics.min_scaled_distance_m());
    }
}
