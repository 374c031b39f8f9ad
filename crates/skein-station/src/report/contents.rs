//! What a flight log holds (which kind of flight, how much of it, what is missing) and how
//! much of it a summary rests on: a summary is never made from nothing.

use serde::Serialize;
use skein_log::LogReader;
use skein_metrics::QpStats;
use skein_types::ns_to_s;

/// The kind of flight a log records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightKind {
    /// A swarm flown in SITL (`skein sim`): the log holds ground truth (`/sitl/truth`).
    SitlSwarm,
    /// A swarm flown in SITL and logged lean (`--log-detail lean`): no ground truth, so the
    /// summary rests on the station's mocap estimates, as for a real flight.
    SitlSwarmLean,
    /// A swarm flown for real (`skein fly`): the station's mocap estimates only.
    RealSwarm,
    /// A leader-follower formation (`skein sim` on a formation config).
    Formation,
    /// A swarm flight whose log cannot tell SITL from real: no `flight` metadata (logs older
    /// than it) and no trajectory samples.
    Swarm,
}

impl FlightKind {
    /// In words, as the report prints it.
    pub fn describe(self) -> &'static str {
        match self {
            Self::SitlSwarm => "a SITL swarm flight",
            Self::SitlSwarmLean => {
                "a SITL swarm flight logged lean (from the station's mocap estimates, no ground truth)"
            }
            Self::RealSwarm => "a real swarm flight (from the station's mocap estimates, not ground truth)",
            Self::Formation => "a formation flight",
            Self::Swarm => "a swarm flight (SITL or real: the log holds nothing to tell)",
        }
    }

    /// The record a complete log of this kind ends with.
    pub fn end_topic(self) -> &'static str {
        match self {
            Self::SitlSwarm | Self::SitlSwarmLean | Self::RealSwarm | Self::Swarm => skein_log::topics::END,
            Self::Formation => skein_log::topics::FORMATION_SUMMARY,
        }
    }

    /// What its trajectory samples are.
    fn samples_name(self) -> &'static str {
        match self {
            Self::SitlSwarm => "ground truth",
            Self::RealSwarm | Self::SitlSwarmLean => "state estimates",
            Self::Formation => "formation states",
            Self::Swarm => "trajectory samples (ground truth or estimates)",
        }
    }
}

/// What a log holds and how much of its flight it covers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogContents {
    /// The kind of flight.
    pub kind: FlightKind,
    /// Size of the file (bytes).
    pub file_bytes: u64,
    /// Messages read.
    pub messages: usize,
    /// Log time of the first and the last message read (s), if any was.
    pub log_time_s: Option<[f64; 2]>,
    /// The longest the mission could last (s): `mission.max_time_s` from the take-off for a
    /// swarm, the scenario's duration for a formation.
    pub mission_s: f64,
    /// Controller rounds (swarm, `/rounds`) or steps (formation, `/formation`) read.
    pub rounds: usize,
    /// The steps the flight was to have (formation: the scenario's); unknown for a swarm,
    /// whose take-off and landing take as long as they take.
    pub planned_rounds: Option<usize>,
    /// Trajectory samples read: ground truth, estimates or formation states.
    pub samples: usize,
    /// Log time of the end record (`/end`, `/formation/summary`) (s), if it is there.
    pub end_s: Option<f64>,
    /// Where and why reading stopped early, if it did.
    pub truncated: Option<String>,
    /// Damaged parts skipped.
    pub damaged: Vec<String>,
    /// True if the file ends with its summary section and footer intact.
    pub summary_intact: bool,
}

/// The counts a flight's reader takes from its log.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Counts {
    pub kind: FlightKind,
    pub mission_s: f64,
    pub rounds: usize,
    pub planned_rounds: Option<usize>,
    pub samples: usize,
    pub end_ns: Option<u64>,
}

impl LogContents {
    /// The contents of `log`, with what the flight's reader counted in it.
    pub(crate) fn new(log: &LogReader, c: Counts) -> Self {
        let span = log.first_t_ns().zip(log.last_t_ns()).map(|(a, b)| [ns_to_s(a), ns_to_s(b)]);
        Self {
            kind: c.kind,
            file_bytes: log.file_bytes,
            messages: log.messages.len(),
            log_time_s: span,
            mission_s: c.mission_s,
            rounds: c.rounds,
            planned_rounds: c.planned_rounds,
            samples: c.samples,
            end_s: c.end_ns.map(ns_to_s),
            truncated: log.truncated.as_ref().map(ToString::to_string),
            damaged: log.damaged.iter().map(ToString::to_string).collect(),
            summary_intact: log.summary_intact,
        }
    }

    /// What makes the log incomplete, one reason each; empty if it is complete.
    pub fn gaps(&self) -> Vec<String> {
        let mut out = Vec::new();
        if let Some(t) = &self.truncated {
            out.push(format!("cut short {t}"));
        }
        for d in &self.damaged {
            out.push(format!("damaged at {d}"));
        }
        if self.end_s.is_none() {
            out.push(format!("no {}: the flight's end is not in the log", self.kind.end_topic()));
        }
        if self.rounds == 0 {
            let what = if self.kind == FlightKind::Formation { "steps" } else { "controller rounds" };
            out.push(format!("no {what}"));
        }
        if self.samples == 0 {
            out.push(format!("no {}", self.kind.samples_name()));
        }
        out
    }

    /// True if nothing is missing: read to its end, undamaged, with rounds, samples and its
    /// end record.
    pub fn is_complete(&self) -> bool {
        self.gaps().is_empty()
    }

    /// One line: the kind, complete or not, and how much of the flight the log holds.
    pub fn describe(&self) -> String {
        let state = if self.is_complete() { "complete" } else { "INCOMPLETE" };
        let rounds = match (self.kind, self.planned_rounds) {
            (FlightKind::Formation, Some(n)) => format!("{} of {n} steps", self.rounds),
            (FlightKind::Formation, None) => format!("{} steps", self.rounds),
            _ => format!("{} rounds", self.rounds),
        };
        let span = self.log_time_s.map_or("no log time".into(), |[a, b]| format!("log time {a:.2}-{b:.2} s"));
        let end = self.kind.end_topic();
        let end = self.end_s.map_or(format!("no {end}"), |t| format!("{end} at {t:.2} s"));
        format!(
            "{}, {state}: {} messages, {rounds}, {span} (mission up to {:.1} s), {end}",
            self.kind.describe(),
            self.messages,
            self.mission_s
        )
    }
}

/// A swarm flight's summary as recomputed from its log: the fields and order of
/// `skein_metrics::Summary`, so a complete log's JSON equals `skein sim --summary-json`,
/// but a metric the log holds no data for is `null`, never 0. An incomplete log's adds `log`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReportSummary {
    /// Number of drones (from the config).
    pub agents: usize,
    /// Drones at their goal at the end (of the mission, or of what the log holds).
    pub reached: Option<usize>,
    /// When the last drone reached its goal for good (s); null if not all did.
    pub transition_time_s: Option<f64>,
    /// Smallest distance between two drones (m); null without samples of two drones.
    pub min_distance_m: Option<f64>,
    /// Pairs that came closer than r_min.
    pub collisions: Option<usize>,
    /// Controller step timing; null without rounds.
    pub qp: Option<QpStats>,
    /// Time covered by the samples (s).
    pub sim_time_s: Option<f64>,
    /// Wall-clock time of the run (s), from `/end`.
    pub wall_time_s: Option<f64>,
    /// What the log holds, if it is incomplete.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log: Option<LogContents>,
}
