//! Flight logs: one MCAP file per flight, readable in Foxglove with no set-up.
//!
//! JSON message encoding throughout: Foxglove's well-known schemas where one fits
//! ([`foxglove`]), skein's own `skein.*` records otherwise ([`records`]); all documented in
//! `docs/logs.md`. [`LogWriter`] writes (zstd chunks with CRCs, closed at least once a second,
//! so a crash loses at most a second); [`LogReader`] reads back, tolerating a truncated tail
//! and damage (bounded by the file's own size, never by lengths it claims).

pub mod assignment;
pub mod formation_plots;
pub mod foxglove;
pub mod plots;
pub mod qp;
mod reader;
pub mod records;
mod scan;
pub mod topics;
mod writer;

pub use reader::{Damage, LogMessage, LogReader, Truncation};
pub use writer::{FLUSH_EVERY, LogWriter};

use serde_json::Value;

/// Errors of logging and log reading.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LogError {
    /// A file could not be created, read or written.
    #[error("{0}: {1}")]
    Io(String, String),
    /// The MCAP layer failed.
    #[error("mcap: {0}")]
    Mcap(String),
    /// A message could not be encoded.
    #[error("encoding {0}: {1}")]
    Encode(String, String),
    /// A message could not be decoded.
    #[error("decoding {0}: {1}")]
    Decode(String, String),
    /// The log lacks something a reader needs.
    #[error("log has no {0}")]
    Missing(String),
}

/// The schemas skein writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SchemaId {
    /// `foxglove.FrameTransform`.
    FrameTransform,
    /// `foxglove.PoseInFrame`.
    PoseInFrame,
    /// `foxglove.SceneUpdate`.
    SceneUpdate,
    /// `foxglove.Log`.
    Log,
    /// `skein.Round`.
    Round,
    /// `skein.Start`.
    Start,
    /// `skein.Truth`.
    Truth,
    /// `skein.Setpoints`.
    Setpoints,
    /// `skein.Estimates`.
    Estimates,
    /// `skein.LinkStats`.
    LinkStats,
    /// `skein.MocapStats`.
    MocapStats,
    /// `skein.End`.
    End,
    /// `skein.FormationReference`.
    FormationReference,
    /// `skein.FormationState`.
    FormationState,
    /// `skein.FormationStep`.
    FormationStep,
    /// `skein.FormationCommands`.
    FormationCommands,
    /// `skein.FormationSummary`.
    FormationSummary,
    /// `skein.Supervisor`.
    Supervisor,
    /// `skein.Telemetry`.
    Telemetry,
    /// `skein.Goal`.
    Goal,
    /// `skein.Qp`.
    Qp,
}

impl SchemaId {
    /// Schema name as Foxglove knows it.
    pub fn name(self) -> &'static str {
        match self {
            Self::FrameTransform => "foxglove.FrameTransform",
            Self::PoseInFrame => "foxglove.PoseInFrame",
            Self::SceneUpdate => "foxglove.SceneUpdate",
            Self::Log => "foxglove.Log",
            Self::Round => "skein.Round",
            Self::Start => "skein.Start",
            Self::Truth => "skein.Truth",
            Self::Setpoints => "skein.Setpoints",
            Self::Estimates => "skein.Estimates",
            Self::LinkStats => "skein.LinkStats",
            Self::MocapStats => "skein.MocapStats",
            Self::End => "skein.End",
            Self::FormationReference => "skein.FormationReference",
            Self::FormationState => "skein.FormationState",
            Self::FormationStep => "skein.FormationStep",
            Self::FormationCommands => "skein.FormationCommands",
            Self::FormationSummary => "skein.FormationSummary",
            Self::Supervisor => "skein.Supervisor",
            Self::Telemetry => "skein.Telemetry",
            Self::Goal => "skein.Goal",
            Self::Qp => "skein.Qp",
        }
    }

    /// The JSON schema.
    pub fn json_schema(self) -> Value {
        use records::skein_schema as s;
        match self {
            Self::FrameTransform => foxglove::frame_transform_schema(),
            Self::PoseInFrame => foxglove::pose_in_frame_schema(),
            Self::SceneUpdate => foxglove::scene_update_schema(),
            Self::Log => foxglove::log_schema(),
            Self::Round => s(
                "skein.Round",
                "One DMPC round: inputs and plan of every drone",
                &["timestamp", "t_ns", "round", "drones"],
            ),
            Self::Start => s("skein.Start", "Initial hold plan of every drone", &["timestamp", "t0_ns", "plans"]),
            Self::Truth => {
                s("skein.Truth", "SITL ground truth at one physics step", &["timestamp", "t_ns", "pos", "vel"])
            }
            Self::Setpoints => {
                s("skein.Setpoints", "Setpoints streamed at one link tick", &["timestamp", "t_ns", "drones"])
            }
            Self::Estimates => s(
                "skein.Estimates",
                "The station's state estimate of every drone at one link tick",
                &["timestamp", "t_ns", "pos", "vel"],
            ),
            Self::LinkStats => s("skein.LinkStats", "Link counters per drone", &["timestamp", "links"]),
            Self::MocapStats => s("skein.MocapStats", "Mocap counters", &["timestamp", "frames", "rejected"]),
            Self::End => s(
                "skein.End",
                "How the flight ended, with the live summary",
                &["timestamp", "t_ns", "completed", "summary"],
            ),
            Self::FormationReference => records::formation_reference_schema(),
            Self::FormationState => records::formation_state_schema(),
            Self::FormationStep => records::formation_step_schema(),
            Self::FormationCommands => records::formation_commands_schema(),
            Self::FormationSummary => records::formation_summary_schema(),
            Self::Telemetry => s(
                "skein.Telemetry",
                "What a drone reported: battery, link quality, armed/landed state or its own estimate",
                &["timestamp", "t_ns"],
            ),
            Self::Supervisor => s(
                "skein.Supervisor",
                "Every drone's supervisor state and health at one round",
                &["timestamp", "t_ns", "drones"],
            ),
            Self::Goal => s(
                "skein.Goal",
                "A goal given to a drone in flight (null: taken out, its goal flown by another)",
                &["timestamp", "t_ns", "drone", "name", "goal"],
            ),
            Self::Qp => s(
                "skein.Qp",
                "A controller's QP, min 1/2 x'Hx + g'x s.t. Ax <= b, sparse (skein bench qp --record)",
                &["t_ns", "drone", "n", "h", "g", "a", "b"],
            ),
        }
    }
}
