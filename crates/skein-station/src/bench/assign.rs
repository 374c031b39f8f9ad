//! `skein bench assignment`: the Hungarian optimum against the drones' auction, and what
//! assignment does to a flight.
//!
//! Assignment part: N random starts and N random goals in a cube whose side grows with N (a
//! drone per 0.5 m^3, points more than 0.3 m apart); the cost is the sum of squared distances,
//! the auction's over a bus with `[bus]`-like delay and loss. Flight part: the poster's
//! scenario and Luis & Schoellig's random transitions flown with the listed goals (`fixed`)
//! and with the goals given out by each method; transition time and total path on the SITL
//! plant's ground truth.

use std::collections::BTreeMap;

use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use serde::Serialize;
use skein_assign::Method;
use skein_types::Vec3;

use crate::{
    assign::{AssignmentError, AssignmentOutcome, assign},
    bench::{BenchError, TransitionSpec, bench_config, random_drones, trial_seed},
    config::{BusConfig, FlightConfig},
    sim::run_sim,
};

/// Volume per drone of the assignment part's cube (m^3).
pub const VOLUME_PER_DRONE_M3: f64 = 0.5;

/// One method at one size.
#[derive(Debug, Clone, Serialize)]
pub struct MethodResult {
    /// Cost over the optimum's.
    pub cost_ratio: f64,
    /// Wall time (ms).
    pub wall_ms: f64,
    /// Auction rounds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rounds: Option<u64>,
    /// Auction messages.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub messages: Option<u64>,
}

impl From<&AssignmentOutcome> for MethodResult {
    fn from(o: &AssignmentOutcome) -> Self {
        Self {
            cost_ratio: o.cost_ratio(),
            wall_ms: o.wall_ms,
            rounds: o.auction.map(|a| a.rounds),
            messages: o.auction.map(|a| a.messages),
        }
    }
}

/// A flight scenario under one method.
#[derive(Debug, Clone, Serialize)]
pub struct FlightResult {
    /// Scenario (`poster-10`, `random-N`).
    pub scenario: String,
    /// `fixed`, `hungarian`, `auction`.
    pub method: Method,
    /// Trials flown.
    pub trials: usize,
    /// Trials where every drone arrived without a collision.
    pub success: usize,
    /// Mean transition time of those (s).
    pub transition_time_s: Option<f64>,
    /// Mean total path length over every drone, all trials (m).
    pub total_distance_m: f64,
}

/// The whole benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct AssignmentBench {
    /// Per size, per method.
    pub agents: BTreeMap<String, BTreeMap<String, MethodResult>>,
    /// The auction's channel.
    pub bus: BusConfig,
    /// The auction's bid increment (m^2).
    pub epsilon_m2: f64,
    /// Flights with and without assignment.
    pub flights: Vec<FlightResult>,
}

/// `n` points in a cube of side `side_m` from the origin, pairwise more than `sep_m` apart.
fn scatter(rng: &mut Xoshiro256PlusPlus, n: usize, side_m: f64, sep_m: f64) -> Vec<Vec3> {
    let mut pts: Vec<Vec3> = Vec::with_capacity(n);
    while pts.len() < n {
        let p = Vec3::new(rng.random::<f64>(), rng.random::<f64>(), rng.random::<f64>()) * side_m;
        if pts.iter().all(|q| (p - q).norm() > sep_m) {
            pts.push(p);
        }
    }
    pts
}

/// The assignment part for each size of `agents`.
pub fn run_sizes(
    agents: &[usize],
    bus: BusConfig,
    epsilon_m2: f64,
    seed: u64,
    mut progress: impl FnMut(usize),
) -> Result<BTreeMap<String, BTreeMap<String, MethodResult>>, AssignmentError> {
    let mut out = BTreeMap::new();
    for &n in agents {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ n as u64);
        let side = (n as f64 * VOLUME_PER_DRONE_M3).cbrt();
        let (starts, goals) = (scatter(&mut rng, n, side, 0.3), scatter(&mut rng, n, side, 0.3));
        let mut row = BTreeMap::new();
        for method in [Method::Hungarian, Method::Auction] {
            let o = assign(method, &starts, &goals, epsilon_m2, bus, seed)?;
            row.insert(method.to_string(), MethodResult::from(&o));
            progress(n);
        }
        out.insert(n.to_string(), row);
    }
    Ok(out)
}

/// `flights` (each with its seed) flown with each method: the goals of their drones given out
/// from their starts.
pub fn fly_methods(
    flights: &[(FlightConfig, u64)],
    scenario: &str,
    epsilon_m2: f64,
    mut progress: impl FnMut(),
) -> Result<Vec<FlightResult>, BenchError> {
    let mut out = Vec::new();
    for method in [Method::Fixed, Method::Hungarian, Method::Auction] {
        let (mut success, mut times, mut distance_m) = (0, Vec::new(), 0.0);
        for (cfg, seed) in flights {
            let flight = with_method(cfg, method, epsilon_m2, *seed)?;
            let m = run_sim(&flight, *seed, None)?.metrics;
            distance_m += m.total_distance_m();
            if m.reached() == flight.drones.len() && m.collisions() == 0 {
                success += 1;
                times.extend(m.transition_time_s());
            }
            progress();
        }
        let trials = flights.len();
        out.push(FlightResult {
            scenario: scenario.into(),
            method,
            trials,
            success,
            transition_time_s: (!times.is_empty()).then(|| times.iter().sum::<f64>() / times.len() as f64),
            total_distance_m: distance_m / trials.max(1) as f64,
        });
    }
    Ok(out)
}

/// `cfg` with its drones' goals given out by `method` from their starts.
fn with_method(cfg: &FlightConfig, method: Method, epsilon_m2: f64, seed: u64) -> Result<FlightConfig, BenchError> {
    let starts: Vec<Vec3> = cfg.drones.iter().map(|d| d.start_world).collect();
    let goals: Vec<Vec3> = cfg.drones.iter().map(|d| d.goal_world).collect();
    let o =
        assign(method, &starts, &goals, epsilon_m2, cfg.bus, seed).map_err(|e| BenchError::Assign(e.to_string()))?;
    let mut drones = cfg.drones.clone();
    for (d, g) in drones.iter_mut().zip(&o.goal_of) {
        d.goal_world = g.map_or(d.start_world, |j| goals[j]);
    }
    Ok(cfg.with_drones(drones)?)
}

/// The random-transition scenario of `n` drones, `trials` of them from `seed`.
pub fn random_transitions(
    template: &FlightConfig,
    n: usize,
    trials: usize,
    seed: u64,
    epsilon_m2: f64,
    progress: impl FnMut(),
) -> Result<Vec<FlightResult>, BenchError> {
    let spec = TransitionSpec::default();
    let cfg = bench_config(template, &spec);
    let flights = (0..trials)
        .map(|trial| {
            let s = trial_seed(seed, n, trial);
            Ok((cfg.with_drones(random_drones(&cfg, &spec, n, s)?)?, s))
        })
        .collect::<Result<Vec<_>, BenchError>>()?;
    fly_methods(&flights, &format!("random-{n}"), epsilon_m2, progress)
}
