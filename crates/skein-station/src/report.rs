//! `skein report`: a flight's metrics and plots, recomputed from its log alone, with what the
//! log holds ([`LogContents`]) and its lifecycle ([`LoggedLifecycle`]) for the verdict.

mod contents;
mod lifecycle;

use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
};

use skein_log::{
    LogError, LogReader,
    plots::{PlotData, write_plots},
    records::{EndRecord, RoundRecord, StartRecord, TelemetryRecord, TruthRecord},
    topics,
};
use skein_metrics::{FlightMetrics, Summary, percentile};
use skein_types::{Vec3, ellipsoidal_distance, ns_to_s};

pub(crate) use contents::Counts;
pub use contents::{FlightKind, LogContents, ReportSummary};
pub use lifecycle::LoggedLifecycle;

use crate::{
    config::{ConfigError, FlightConfig, StartOn},
    formation_log::{LoggedFormation, is_formation_log},
    sim::metrics_config,
};

/// Errors reading a flight back.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The log could not be read.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The config stored in the log is invalid.
    #[error("config stored in the log is invalid")]
    Config(#[from] ConfigError),
    /// A skein log cut short or damaged before its config: nothing in it can be reported.
    #[error("a skein log with nothing to report: {0}")]
    Incomplete(String),
}

/// The `config` metadata of a log. Its absence from a skein log (by its header) that was cut
/// short or damaged is [`ReportError::Incomplete`]; from any other file, [`LogError::Missing`].
pub(crate) fn config_metadata(log: &LogReader) -> Result<&BTreeMap<String, String>, ReportError> {
    let meta = log.metadata.get(topics::META_CONFIG).filter(|m| m.contains_key("toml"));
    if let Some(meta) = meta {
        return Ok(meta);
    }
    if log.profile.as_deref() == Some("skein") && !log.is_intact() {
        let why = log.truncated.as_ref().map(|t| format!("cut short {t}"));
        let why = why.or_else(|| log.damaged.first().map(|d| format!("damaged at {d}"))).unwrap_or_default();
        return Err(ReportError::Incomplete(format!("its config is not in what could be read ({why})")));
    }
    Err(LogError::Missing("config metadata (not a skein flight log?)".into()).into())
}

/// A flight log of either kind.
#[derive(Debug, Clone)]
pub enum AnyLog {
    /// A swarm flight (`skein sim`, `skein fly` on a swarm config).
    Swarm(Box<LoggedFlight>),
    /// A formation flight (`skein sim` on a formation config).
    Formation(Box<LoggedFormation>),
}

/// Read a log of either kind.
pub fn open_any(path: &Path) -> Result<AnyLog, ReportError> {
    let log = LogReader::open(path)?;
    if is_formation_log(&log) {
        return Ok(AnyLog::Formation(Box::new(LoggedFormation::from_log(&log, path)?)));
    }
    Ok(AnyLog::Swarm(Box::new(LoggedFlight::from_log(log, path)?)))
}

/// A swarm flight's report (`skein report`).
#[derive(Debug, Clone, PartialEq)]
pub struct SwarmReport {
    /// What the log holds.
    pub contents: LogContents,
    /// The summary of what it holds.
    pub summary: ReportSummary,
    /// The drones' lifecycle as the log holds it.
    pub lifecycle: LoggedLifecycle,
    /// `/end`'s `completed`: every drone arrived and settled before the time limit; `None`
    /// without `/end`.
    pub completed: Option<bool>,
}

/// A swarm log's metrics and what they were computed from.
struct Measured {
    metrics: FlightMetrics,
    steps: Vec<f64>,
    end: Option<EndRecord>,
    rounds: usize,
}

/// A flight log with its config.
#[derive(Debug, Clone)]
pub struct LoggedFlight {
    /// The config the flight flew.
    pub cfg: FlightConfig,
    /// Everything readable in the log.
    pub log: LogReader,
}

impl LoggedFlight {
    /// Read a log and the config inside it.
    pub fn open(path: &Path) -> Result<Self, ReportError> {
        Self::from_log(LogReader::open(path)?, path)
    }

    /// The flight of a log already read (`path` names it in errors).
    pub fn from_log(log: LogReader, path: &Path) -> Result<Self, ReportError> {
        let meta = config_metadata(&log)?;
        let toml = meta.get("toml").map_or("", String::as_str);
        let name = meta.get("name").cloned().unwrap_or_else(|| "flight".into());
        let cfg = FlightConfig::parse(toml, &format!("{} (config)", path.display()), &name)?;
        Ok(Self { cfg, log })
    }

    /// True if this is a formation flight through the station (its config metadata holds the
    /// formation).
    pub fn is_formation(&self) -> bool {
        let meta = self.log.metadata.get(skein_log::topics::META_CONFIG);
        meta.is_some_and(|m| m.contains_key(crate::flightlog::FORMATION_TOML_KEY))
    }

    /// The formation of a formation flight through the station, if this is one.
    pub fn formation(&self) -> Result<Option<LoggedFormation>, ReportError> {
        LoggedFormation::of_station_log(&self.log, Path::new(&self.cfg.file))
    }

    /// The logged rounds.
    pub fn rounds(&self) -> Result<Vec<RoundRecord>, LogError> {
        self.log.decode_all(topics::ROUNDS)
    }

    /// True if the log holds SITL ground truth (a simulated flight); a real flight's log
    /// holds the station's estimates only.
    pub fn has_truth(&self) -> bool {
        self.log.topic(topics::TRUTH).next().is_some()
    }

    /// The trajectory samples the metrics and plots use: SITL ground truth if the log has it,
    /// else the station's estimates (`/estimates`; in logs older than it, `/tf` with velocities
    /// by finite differences between ticks).
    pub fn trajectory(&self) -> Result<Vec<TruthRecord>, LogError> {
        if self.has_truth() {
            return self.log.decode_all(topics::TRUTH);
        }
        if self.log.topic(topics::ESTIMATES).next().is_some() {
            return self.log.decode_all(topics::ESTIMATES);
        }
        let n = self.cfg.drones.len();
        let index: std::collections::HashMap<&str, usize> =
            self.cfg.drones.iter().enumerate().map(|(i, d)| (d.name.as_str(), i)).collect();
        let mut ticks: std::collections::BTreeMap<u64, Vec<Option<[f64; 3]>>> = std::collections::BTreeMap::new();
        for m in self.log.topic(topics::TF) {
            let tf: skein_log::foxglove::FrameTransform = m.decode()?;
            if let Some(&i) = index.get(tf.child_frame_id.as_str()) {
                let t_ns = tf.timestamp.to_ns();
                ticks.entry(t_ns).or_insert_with(|| vec![None; n])[i] =
                    Some([tf.translation.x, tf.translation.y, tf.translation.z]);
            }
        }
        let mut out: Vec<TruthRecord> = Vec::with_capacity(ticks.len());
        for (t_ns, pos) in ticks {
            let Some(pos) = pos.into_iter().collect::<Option<Vec<[f64; 3]>>>() else { continue };
            let vel = match out.last() {
                Some(prev) if t_ns > prev.t_ns => {
                    let dt = ns_to_s(t_ns - prev.t_ns);
                    pos.iter().zip(&prev.pos).map(|(p, q)| ((Vec3::from(*p) - Vec3::from(*q)) / dt).into()).collect()
                }
                _ => vec![[0.0; 3]; n],
            };
            let timestamp = skein_log::foxglove::Time::from_ns(t_ns);
            out.push(TruthRecord { timestamp, t_ns, pos, vel, motors_on: Vec::new() });
        }
        Ok(out)
    }

    /// The flight's summary, computed from the log with the code `skein sim` uses: ground
    /// truth from `/sitl/truth` (or, for a real flight, the station's estimates: see
    /// [`Self::trajectory`]), step times from `/rounds`, wall time from `/end` (0 if the log was
    /// cut short before it; [`Self::report`] says what is missing instead).
    pub fn summary(&self) -> Result<Summary, LogError> {
        let m = self.measure()?;
        Ok(m.metrics.summary(&m.steps, m.end.as_ref().map_or(0.0, |e| e.summary.wall_time_s)))
    }

    /// The report: what the log holds, the summary of what it holds (no data: `None`, never 0)
    /// and the drones' lifecycle, for the verdict.
    pub fn report(&self) -> Result<SwarmReport, LogError> {
        let m = self.measure()?;
        let samples = m.metrics.samples() as usize;
        let counts = contents::Counts {
            kind: self.kind(samples),
            mission_s: self.cfg.mission.max_time_s,
            rounds: m.rounds,
            planned_rounds: None,
            samples,
            end_ns: m.end.as_ref().map(|e| e.t_ns),
        };
        let contents = LogContents::new(&self.log, counts);
        let s = m.metrics.summary(&m.steps, 0.0);
        let has = samples > 0;
        let summary = ReportSummary {
            agents: s.agents,
            reached: has.then_some(s.reached),
            transition_time_s: s.transition_time_s.filter(|_| has),
            min_distance_m: m.metrics.min_distance_m().is_finite().then_some(s.min_distance_m),
            collisions: has.then_some(s.collisions),
            qp: (!m.steps.is_empty()).then_some(s.qp),
            sim_time_s: has.then_some(s.sim_time_s),
            wall_time_s: m.end.as_ref().map(|e| e.summary.wall_time_s),
            log: (!contents.is_complete()).then(|| contents.clone()),
        };
        let names: Vec<String> = self.cfg.drones.iter().map(|d| d.name.clone()).collect();
        let lifecycle = LoggedLifecycle::read(&self.log, &names)?;
        Ok(SwarmReport { contents, summary, lifecycle, completed: m.end.as_ref().map(|e| e.completed) })
    }

    /// SITL (logged lean or not) or real: from the `software` metadata's `flight` and
    /// `detail`, else from the samples (ground truth or estimates); unknown without either.
    fn kind(&self, samples: usize) -> FlightKind {
        let software = self.log.metadata.get(topics::META_SOFTWARE);
        let flight = software.and_then(|m| m.get("flight"));
        let lean = software.and_then(|m| m.get("detail")).is_some_and(|d| d == "lean");
        match flight.map(String::as_str) {
            Some("sitl") if lean && !self.has_truth() => FlightKind::SitlSwarmLean,
            Some("sitl") => FlightKind::SitlSwarm,
            Some("real") => FlightKind::RealSwarm,
            _ if self.has_truth() => FlightKind::SitlSwarm,
            _ if samples > 0 => FlightKind::RealSwarm,
            _ => FlightKind::Swarm,
        }
    }

    /// The metrics over the log's trajectory, as the station judged them live: from the
    /// take-off, arrival at the mission's end.
    fn measure(&self) -> Result<Measured, LogError> {
        let mut metrics = FlightMetrics::new(metrics_config(&self.cfg));
        // Goals given out again in flight, applied when they were.
        let goals: Vec<skein_log::assignment::GoalRecord> = self.log.decode_all(topics::ASSIGNMENT)?;
        let mut goals = goals.into_iter().peekable();
        for t in self.trajectory()? {
            while let Some(g) = goals.next_if(|g| g.t_ns <= t.t_ns) {
                metrics.set_goal(g.drone as usize, g.goal.map(Vec3::from));
            }
            let pos: Vec<Vec3> = t.pos.iter().map(|p| Vec3::from(*p)).collect();
            let vel: Vec<Vec3> = t.vel.iter().map(|v| Vec3::from(*v)).collect();
            if pos.len() == self.cfg.drones.len() && vel.len() == pos.len() {
                metrics.observe_flying(t.t_ns, &pos, &vel, &t.motors_on);
            }
        }
        let start: Option<StartRecord> = self.log.topic(topics::START).next().map(|m| m.decode()).transpose()?;
        let end: Option<EndRecord> = self.log.topic(topics::END).next().map(|m| m.decode()).transpose()?;
        if let Some(t) = end.as_ref().and_then(|e| e.mission_start_ns).or(start.map(|s| s.t0_ns)) {
            metrics.set_start_ns(t);
        }
        if let Some(t) = end.as_ref().and_then(|e| e.mission_end_ns).filter(|_| self.cfg.fly.start == StartOn::Ground) {
            metrics.set_mission_end_ns(t);
        }
        let rounds = self.rounds()?;
        let steps: Vec<f64> = rounds.iter().flat_map(|r| r.drones.iter().map(|d| d.step_us)).collect();
        Ok(Measured { metrics, steps, end, rounds: rounds.len() })
    }

    /// Data for the plots.
    pub fn plot_data(&self) -> Result<PlotData, LogError> {
        let truth: Vec<TruthRecord> = self.trajectory()?;
        let n = self.cfg.drones.len();
        let z = self.cfg.mpc.z_scale;
        let t0 = truth.first().map_or(0, |t| t.t_ns);
        let mut tracks = vec![Vec::new(); n];
        let mut min_distance = Vec::new();
        // Tracks at 100 Hz; the closest pair as the minimum over each 20 ms window.
        for chunk in truth.chunks(10) {
            let mut closest = f64::INFINITY;
            for t in chunk {
                for i in 0..t.pos.len().min(n) {
                    for j in i + 1..t.pos.len().min(n) {
                        let d = Vec3::from(t.pos[i]) - Vec3::from(t.pos[j]);
                        closest = closest.min(ellipsoidal_distance(&d, z));
                    }
                }
            }
            if let Some(first) = chunk.first() {
                for (track, p) in tracks.iter_mut().zip(&first.pos) {
                    track.push(*p);
                }
                if closest.is_finite() {
                    min_distance.push((ns_to_s(first.t_ns.saturating_sub(t0)), closest));
                }
            }
        }
        let step_us = self
            .rounds()?
            .iter()
            .map(|r| {
                let mut us: Vec<f64> = r.drones.iter().map(|d| d.step_us).collect();
                us.sort_by(f64::total_cmp);
                (ns_to_s(r.t_ns.saturating_sub(t0)), percentile(&us, 50.0), us.last().copied().unwrap_or(0.0))
            })
            .collect();
        let distance_label = if z == 1.0 { "Euclidean".to_string() } else { format!("ellipsoid, z scaled 1/{z}") };
        let series = |kind: &str,
                      value: fn(&TelemetryRecord) -> Option<f64>|
         -> Result<Vec<Vec<(f64, f64)>>, LogError> {
            self.cfg
                .drones
                .iter()
                .map(|d| {
                    let recs: Vec<TelemetryRecord> = self.log.decode_all(&topics::telemetry(&d.name, kind))?;
                    Ok(recs.iter().filter_map(|r| value(r).map(|v| (ns_to_s(r.t_ns.saturating_sub(t0)), v))).collect())
                })
                .collect()
        };
        let battery_v = series("battery", |r| r.volts)?;
        let link_quality_pct = series("link_quality", |r| r.quality_pct)?;
        Ok(PlotData {
            title: self.cfg.name.clone(),
            names: self.cfg.drones.iter().map(|d| d.name.clone()).collect(),
            tracks,
            starts: self.cfg.drones.iter().map(|d| d.start_world.into()).collect(),
            goals: self.cfg.drones.iter().map(|d| d.goal_world.into()).collect(),
            min_distance,
            r_min_m: self.cfg.mpc.r_min_m,
            distance_label,
            step_us,
            battery_v,
            link_quality_pct,
        })
    }

    /// Write the plots into `dir`.
    pub fn write_plots(&self, dir: &Path) -> Result<Vec<PathBuf>, LogError> {
        write_plots(&self.plot_data()?, dir)
    }
}
