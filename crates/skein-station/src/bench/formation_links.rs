//! `skein bench formation-links`: one formation config flown every way skein can fly it, side
//! by side, over seeds: the pure closed loop (the report's 6-DoF plant, with perfect state and
//! with the config's feedback, e.g. the EKF on Table 4.1's sensors) and through the station
//! (SITL Crazyflies under their own position controllers, mocap estimates, the lifecycle), in
//! process, behind CRTP sockets and as PX4 vehicles over MAVLink, with mocap states and with
//! Table 4.1's relative-sensing noise on top.

use skein_formation::FeedbackKind;
use skein_log::records::FormationSummary;

use crate::{
    FormationConfig, FormationOptions, SimOptions, SimTransport, formation_sim,
    formation_station::{self, Sensing},
};

/// One way of flying a formation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Way {
    /// The pure closed loop with the plant's true state.
    PurePerfect,
    /// The pure closed loop with the config's feedback.
    Pure,
    /// Through the station: SITL drones reached by `transport`, states by `sensing`.
    Station {
        /// How the station reaches the drones.
        #[serde(serialize_with = "transport_name")]
        transport: SimTransport,
        /// How followers sense their neighbours.
        sensing: Sensing,
    },
}

fn transport_name<S: serde::Serializer>(t: &SimTransport, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(match t {
        SimTransport::InProcess => "in_process",
        SimTransport::Udp => "udp",
        SimTransport::Mavlink => "mavlink",
    })
}

impl Way {
    /// A row label.
    pub fn label(&self, feedback: &str) -> String {
        match self {
            Self::PurePerfect => "closed loop, perfect state".into(),
            Self::Pure => format!("closed loop, {feedback}"),
            Self::Station { transport, sensing } => {
                let t = match transport {
                    SimTransport::InProcess => "in-process",
                    SimTransport::Udp => "udp (CRTP)",
                    SimTransport::Mavlink => "mavlink (PX4)",
                };
                let s = if *sensing == Sensing::Table41 { "mocap + T4.1 noise" } else { "mocap" };
                format!("station {t}, {s}")
            }
        }
    }
}

/// The ways a benchmark flies: both pure loops, then the station over every transport with
/// mocap states, and in process with Table 4.1's noise.
pub fn ways(transports: &[SimTransport]) -> Vec<Way> {
    let mut out = vec![Way::PurePerfect, Way::Pure];
    out.extend(transports.iter().map(|&transport| Way::Station { transport, sensing: Sensing::Mocap }));
    out.push(Way::Station { transport: SimTransport::InProcess, sensing: Sensing::Table41 });
    out
}

/// What one way did, over the seeds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct WayResult {
    /// How it flew.
    pub way: Way,
    /// Row label.
    pub label: String,
    /// Eq. 4.1's `e` per seed.
    pub e: Vec<f64>,
    /// Mean of `e` over the seeds.
    pub e_mean: f64,
    /// Largest `e(k)` of any seed.
    pub max_step_error: f64,
    /// Largest `P_ij(0.1 m)` of any pair and seed.
    pub p_degraded_max: f64,
    /// Mean and largest distance of the leader from its reference (m), over the seeds.
    pub leader_tracking_mean_m: f64,
    /// ...
    pub leader_tracking_max_m: f64,
    /// Flights through the station that ended with every drone landed and stopped, every
    /// step flown and no crash (`None` for the pure loop).
    pub clean_flights: Option<usize>,
}

/// A formation config's benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FormationLinksResult {
    /// Config name.
    pub config: String,
    /// Its controller.
    pub controller: String,
    /// Seeds `1..=seeds`.
    pub seeds: u64,
    /// Steps of the formation.
    pub steps: usize,
    /// One row per way.
    pub ways: Vec<WayResult>,
}

/// Errors of the benchmark.
#[derive(Debug, thiserror::Error)]
pub enum FormationLinksError {
    /// The config cannot be flown.
    #[error(transparent)]
    Config(#[from] crate::ConfigError),
    /// A pure flight failed.
    #[error("closed loop")]
    Formation(#[from] crate::FormationError),
    /// A flight through the station failed.
    #[error("through the station")]
    Sim(#[from] crate::SimError),
}

/// One flight of `cfg` with `seed`, `way`: its summary, and for the station whether it ended
/// clean.
fn fly_once(
    cfg: &FormationConfig,
    seed: u64,
    way: Way,
) -> Result<(FormationSummary, Option<bool>), FormationLinksError> {
    let mut cfg = cfg.clone();
    cfg.spec.seed = seed;
    match way {
        Way::PurePerfect | Way::Pure => {
            if way == Way::PurePerfect {
                cfg.spec.feedback = FeedbackKind::Perfect;
            }
            Ok((formation_sim::fly(&cfg, &FormationOptions::default())?.summary, None))
        }
        Way::Station { transport, sensing } => {
            let station = cfg.station.get_or_insert_with(toml::Table::new);
            let name = if sensing == Sensing::Table41 { "table41" } else { "mocap" };
            station.insert("sensing".into(), name.into());
            let flight = formation_station::flight_config(&cfg, &cfg.name)?;
            let out = crate::run_sim_with(&flight, seed, &SimOptions { transport, ..SimOptions::default() })?;
            let fr = out.report.formation.clone().unwrap_or_default();
            let s = formation_station::summary(&cfg, &fr.records, fr.messages, out.summary.wall_time_s);
            let landed = out.report.cut().is_empty() && out.report.lost().is_empty() && out.report.aborted.is_none();
            let clean = landed && out.crashes.is_empty() && fr.records.steps.len() == fr.planned_steps;
            Ok((s, Some(clean)))
        }
    }
}

/// Fly `cfg` every way of `ways` with seeds `1..=seeds`; `progress(done, total)` after each.
pub fn run(
    cfg: &FormationConfig,
    ways: &[Way],
    seeds: u64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<FormationLinksResult, FormationLinksError> {
    let total = ways.len() * seeds as usize;
    let feedback = serde_json::to_value(cfg.spec.feedback).ok().and_then(|v| v.as_str().map(String::from));
    let mut rows = Vec::with_capacity(ways.len());
    let mut steps = 0;
    for (w, &way) in ways.iter().enumerate() {
        let mut flights = Vec::with_capacity(seeds as usize);
        for seed in 1..=seeds {
            flights.push(fly_once(cfg, seed, way)?);
            progress(w * seeds as usize + seed as usize, total);
        }
        steps = steps.max(flights.iter().map(|(s, _)| s.steps).max().unwrap_or(0));
        rows.push(row(way, &flights, feedback.as_deref().unwrap_or("feedback")));
    }
    Ok(FormationLinksResult {
        config: cfg.name.clone(),
        controller: cfg.spec.controller.name().into(),
        seeds,
        steps,
        ways: rows,
    })
}

fn row(way: Way, flights: &[(FormationSummary, Option<bool>)], feedback: &str) -> WayResult {
    let e: Vec<f64> = flights.iter().map(|(s, _)| s.overall_error.unwrap_or(f64::NAN)).collect();
    let max = |f: &dyn Fn(&FormationSummary) -> f64| flights.iter().map(|(s, _)| f(s)).fold(0.0, f64::max);
    let n = flights.len().max(1) as f64;
    WayResult {
        way,
        label: way.label(feedback),
        e_mean: e.iter().sum::<f64>() / n,
        e,
        max_step_error: max(&|s| s.max_step_error.unwrap_or(0.0)),
        p_degraded_max: max(&|s| s.pairs.iter().map(|p| p.p_degraded).fold(0.0, f64::max)),
        leader_tracking_mean_m: flights.iter().map(|(s, _)| s.leader_tracking_mean_m.unwrap_or(0.0)).sum::<f64>() / n,
        leader_tracking_max_m: max(&|s| s.leader_tracking_max_m.unwrap_or(0.0)),
        clean_flights: flights.iter().map(|(_, c)| c.map(usize::from)).sum::<Option<usize>>(),
    }
}
