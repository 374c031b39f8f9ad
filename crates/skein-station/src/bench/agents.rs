//! `skein bench agents`: the drones' controllers as agent processes over Zenoh
//! (`docs/agents.md`), at several swarm sizes, free-running and in lockstep.
//!
//! N drones hover on a grid 1.2 m × 1.2 m × 0.6 m apart, at the density of Luis & Schoellig's
//! 100-agent run (100 agents in 6 × 6 × 3 m), and fly to a seeded shuffle of the same grid with
//! the poster's controller settings. Each flight is a real `skein sim --bus zenoh`: the station
//! is a Zenoh router on loopback and each drone's controller a `skein agent` process. Reported:
//! the plan round trip (station to agent and back, the solve included), what went over Zenoh per
//! drone and round, and how the flight went on ground truth.

use std::path::{Path, PathBuf};

use rand::{SeedableRng, rngs::Xoshiro256PlusPlus, seq::SliceRandom};
use serde::Serialize;

use crate::{
    FlightConfig,
    bus::WireStats,
    remote::{BusRuntime, ZenohBus},
    sim::{SimOptions, run_sim_with},
};

/// Grid spacing: horizontal, vertical (m).
const SPACING_M: (f64, f64) = (1.2, 0.6);

/// How the agents plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Against the newest plans that reached them (the robust controller).
    FreeRunning,
    /// Against exactly the plans the in-process bus would deliver (the synchronous one).
    Lockstep,
}

/// A median and a 99th percentile (ms).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Quantiles {
    /// Median.
    pub median: f64,
    /// 99th percentile.
    pub p99: f64,
}

/// One flight of the benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct AgentsCase {
    /// Drones (and agent processes).
    pub agents: usize,
    /// How they planned.
    pub mode: Mode,
    /// Station to agent and back, the agent's solve included (ms).
    pub round_trip_ms: Quantiles,
    /// Rounds an agent did not answer in time.
    pub missed_rounds: u64,
    /// Per drone and round: messages and kB the station sent each agent.
    pub station_to_agent: (f64, f64),
    /// Per drone and round: messages and kB an agent sent the station (its plan and step).
    pub agent_to_station: (f64, f64),
    /// Per drone and round: messages and kB an agent sent each other agent (its plan).
    pub agent_to_agent: (f64, f64),
    /// Drones that arrived.
    pub reached: usize,
    /// Pairs closer than r_min.
    pub collisions: usize,
    /// Closest approach (m).
    pub min_distance_m: f64,
    /// When the last drone arrived (s), if all did.
    pub transition_time_s: Option<f64>,
    /// Simulated time (s).
    pub sim_time_s: f64,
    /// Wall time (s).
    pub wall_time_s: f64,
}

/// The benchmark's config for `n` drones (TOML), its goals shuffled by `seed`.
pub fn grid_config(n: usize, seed: u64, mode: Mode) -> String {
    let nz = ((n as f64).cbrt() * 0.86).round().max(1.0) as usize;
    let nxy = ((n as f64 / nz as f64).sqrt()).ceil() as usize;
    let (dxy, dz) = SPACING_M;
    let half = (nxy - 1) as f64 * dxy / 2.0;
    let mut points = Vec::with_capacity(nxy * nxy * nz);
    for x in 0..nxy {
        for y in 0..nxy {
            for z in 0..nz {
                points.push([x as f64 * dxy - half, y as f64 * dxy - half, dz + z as f64 * dz]);
            }
        }
    }
    points.truncate(n);
    let mut goals = points.clone();
    goals.shuffle(&mut Xoshiro256PlusPlus::seed_from_u64(seed));
    let (lockstep, timeout) = match mode {
        Mode::FreeRunning => (false, 150),
        Mode::Lockstep => (true, 60_000),
    };
    let top = dz * nz as f64 + dz;
    let mut text = format!(
        "name = \"agents-{n}\"\n\n[workspace]\nmin = [{lo}, {lo}, 0.2]\nmax = [{hi}, {hi}, {top}]\n\n\
         [bus]\nlockstep = {lockstep}\nreply_timeout_ms = {timeout}\n\n[mission]\nmax_time_s = 60.0\n\n\
         [fly]\nstart = \"air\"\n\n",
        lo = -half - dxy / 2.0,
        hi = half + dxy / 2.0,
    );
    for (i, (s, g)) in points.iter().zip(&goals).enumerate() {
        let p = |v: &[f64; 3]| format!("[{:.3}, {:.3}, {:.3}]", v[0], v[1], v[2]);
        text.push_str(&format!(
            "[[drones]]\nname = \"d{}\"\nuri = \"sitl://d{}\"\nstart = {}\ngoal = {}\n\n",
            i + 1,
            i + 1,
            p(s),
            p(g)
        ));
    }
    text
}

/// Errors of the benchmark.
#[derive(Debug, thiserror::Error)]
pub enum AgentsBenchError {
    /// A config could not be written or read.
    #[error("config {0}: {1}")]
    Config(PathBuf, String),
    /// A flight failed.
    #[error(transparent)]
    Sim(#[from] crate::SimError),
}

/// Fly `n` drones as agents (started from `exe`, configs written into `dir`) in `mode`.
pub fn run_case(n: usize, mode: Mode, seed: u64, exe: &Path, dir: &Path) -> Result<AgentsCase, AgentsBenchError> {
    let path = dir.join(format!("agents-{n}-{}.toml", if mode == Mode::Lockstep { "lockstep" } else { "free" }));
    let err = |e: String| AgentsBenchError::Config(path.clone(), e);
    std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
    std::fs::write(&path, grid_config(n, seed, mode)).map_err(|e| err(e.to_string()))?;
    let cfg = FlightConfig::load(&path).map_err(|e| err(e.to_string()))?;
    let bus = BusRuntime::Zenoh(ZenohBus {
        listen: None,
        spawn: Some(exe.to_path_buf()),
        join_timeout: std::time::Duration::from_secs(120),
        min_reply_timeout: std::time::Duration::ZERO,
    });
    let out = run_sim_with(&cfg, seed, &SimOptions { bus, ..SimOptions::default() })?;
    let w = out.wire.unwrap_or_default();
    let s = &out.summary;
    Ok(AgentsCase {
        agents: n,
        mode,
        round_trip_ms: quantiles(&w),
        missed_rounds: w.missed,
        station_to_agent: per_round(&w, w.sent),
        agent_to_station: per_round(&w, w.steps),
        agent_to_agent: per_round(&w, w.plans),
        reached: s.reached,
        collisions: s.collisions,
        min_distance_m: s.min_distance_m,
        transition_time_s: s.transition_time_s,
        sim_time_s: s.sim_time_s,
        wall_time_s: s.wall_time_s,
    })
}

fn quantiles(w: &WireStats) -> Quantiles {
    let mut v: Vec<f64> = w.round_trip_us.iter().map(|us| us * 1e-3).collect();
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v.get(((v.len() as f64 - 1.0) * p).round() as usize).copied().unwrap_or(f64::NAN);
    Quantiles { median: q(0.5), p99: q(0.99) }
}

/// Messages and kB per drone and round.
fn per_round(w: &WireStats, (msgs, bytes): (u64, u64)) -> (f64, f64) {
    let rounds = w.rounds.max(1) as f64;
    (msgs as f64 / rounds, bytes as f64 * 1e-3 / rounds)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn grid_configs_are_valid_and_keep_the_density_of_the_100_agent_run() {
        for n in [10, 100, 300] {
            for mode in [Mode::FreeRunning, Mode::Lockstep] {
                let cfg = FlightConfig::parse(&grid_config(n, 3, mode), "grid.toml", "grid").unwrap();
                assert_eq!(cfg.drones.len(), n);
                assert_eq!(cfg.bus.lockstep, mode == Mode::Lockstep);
                let mut goals: Vec<String> = cfg.drones.iter().map(|d| format!("{:?}", d.goal_world)).collect();
                goals.sort();
                goals.dedup();
                assert_eq!(goals.len(), n, "every goal its own");
            }
        }
        let cfg = FlightConfig::parse(&grid_config(100, 3, Mode::FreeRunning), "g.toml", "g").unwrap();
        let size = cfg.mpc.workspace_max - cfg.mpc.workspace_min;
        assert!((size.x - 6.0).abs() < 1e-9 && (size.z - 2.8).abs() < 1e-9, "{size:?}");
    }
}
