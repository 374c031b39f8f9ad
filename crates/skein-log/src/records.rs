//! skein's own log records (JSON encoding, `skein.*` schemas documented in `docs/logs.md`).

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use skein_metrics::Summary;
use skein_mpc::Plan;

use crate::foxglove::Time;

/// A state estimate or truth sample: position (m) and velocity (m/s), world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateRecord {
    /// Position.
    pub pos: [f64; 3],
    /// Velocity.
    pub vel: [f64; 3],
}

/// Which plan a drone had from a neighbour: the neighbour and the plan's start time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanRef {
    /// Neighbour index.
    pub drone: u32,
    /// The plan's `t0_ns`.
    pub t0_ns: u64,
}

/// A collision constraint active in a round.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConstraintRecord {
    /// Neighbour index.
    pub neighbour: u32,
    /// Smallest predicted distance (m).
    pub predicted_min_m: f64,
    /// Near-term slack (m).
    pub slack_m: f64,
    /// Far slack (m).
    pub far_slack_m: f64,
}

/// One drone's part of a round: its inputs and what its controller made of them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DroneRound {
    /// Drone index.
    pub drone: u32,
    /// State estimate handed to the controller.
    pub measured: StateRecord,
    /// Neighbour plans in its inbox.
    pub inbox: Vec<PlanRef>,
    /// The plan it returned (exact).
    pub plan: Plan,
    /// `optimal`, `reduced_accuracy`, `keep_previous:<status>` or `brake:<status>`.
    pub outcome: String,
    /// Controller step wall time (us).
    pub step_us: f64,
    /// Active collision constraints.
    pub constraints: Vec<ConstraintRecord>,
}

/// `skein.Round` on `/rounds`: everything a round did, enough to replay it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Round time (ns).
    pub t_ns: u64,
    /// Round number.
    pub round: u64,
    /// Per drone, in config order.
    pub drones: Vec<DroneRound>,
}

/// `skein.Start` on `/start`: the plans every drone starts from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Start of the first round (ns).
    pub t0_ns: u64,
    /// Initial hold plan of each drone.
    pub plans: Vec<Plan>,
}

/// `skein.Truth` on `/sitl/truth`: SITL ground truth of every drone at one physics step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Time (ns).
    pub t_ns: u64,
    /// Positions (m).
    pub pos: Vec<[f64; 3]>,
    /// Velocities (m/s).
    pub vel: Vec<[f64; 3]>,
}

/// One drone's setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SetpointEntry {
    /// Drone index.
    pub drone: u32,
    /// Position (m).
    pub pos: [f64; 3],
    /// Velocity (m/s).
    pub vel: [f64; 3],
    /// Acceleration (m/s^2).
    pub acc: [f64; 3],
    /// Yaw (rad).
    pub yaw: f64,
}

/// `skein.Setpoints` on `/setpoints`: what was streamed at one link tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetpointsRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Time (ns).
    pub t_ns: u64,
    /// Per drone.
    pub drones: Vec<SetpointEntry>,
}

/// One link's counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkStatsEntry {
    /// Drone index.
    pub drone: u32,
    /// Packets sent.
    pub sent: u64,
    /// Packets acknowledged.
    pub acked: u64,
    /// Packets lost.
    pub lost: u64,
    /// Packets received.
    pub received: u64,
    /// Received packets that did not decode.
    #[serde(default)]
    pub rejected: u64,
    /// Last measured command round trip (us), if the transport can measure one.
    #[serde(default)]
    pub rtt_us: Option<u32>,
}

/// `skein.LinkStats` on `/link_stats`, once per round.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkStatsRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Per drone.
    pub links: Vec<LinkStatsEntry>,
}

/// `skein.MocapStats` on `/mocap_stats`, once per round.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MocapStatsRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Frames received so far.
    pub frames: u64,
    /// Body measurements the tracker rejected so far.
    pub rejected: u64,
    /// Per rigid body (in config order).
    #[serde(default)]
    pub bodies: Vec<BodyMocapEntry>,
}

/// One rigid body's mocap statistics in a [`MocapStatsRecord`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyMocapEntry {
    /// The drone whose rigid body this is.
    pub drone: String,
    /// Measurements accepted so far.
    pub accepted: u64,
    /// Measurements rejected so far (jumps, merges, attitude, non-finite, out of order).
    pub rejected: u64,
    /// Frames without this body so far.
    pub dropouts: u64,
    /// Identity swaps so far.
    pub swaps: u64,
    /// Accepted measurements per second over the last round (Hz).
    pub rate_hz: f64,
    /// Last reported capture-to-arrival latency (ms).
    pub latency_ms: Option<f64>,
}

/// `skein.RawPacket` on `/links/<drone>/raw`: bytes that crossed a link.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RawPacket {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// `tx` (station to drone) or `rx`.
    pub direction: String,
    /// The bytes, lower-case hex.
    pub data_hex: String,
}

/// `skein.End` on `/end`: how the flight ended, with the live summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EndRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// End of the flight (ns).
    pub t_ns: u64,
    /// Every drone arrived and settled before the time limit.
    pub completed: bool,
    /// The summary printed by the station.
    pub summary: Summary,
}

/// A generic JSON schema for a skein record: its title, description and top-level fields.
pub fn skein_schema(title: &str, description: &str, fields: &[&str]) -> Value {
    let props: serde_json::Map<String, Value> = fields.iter().map(|f| (f.to_string(), json!({}))).collect();
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
    })
}
