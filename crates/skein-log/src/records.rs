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

/// Which plan a drone had from a neighbour: the neighbour, the plan's start time, and the
/// round the message was sent in when it carried one (robust sharing).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanRef {
    /// Neighbour index.
    pub drone: u32,
    /// The plan's `t0_ns`.
    pub t0_ns: u64,
    /// The round the neighbour sent it in (robust sharing only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sent_round: Option<u64>,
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
    /// Per drone flying its mission, in config order.
    pub drones: Vec<DroneRound>,
    /// Plans shared for the other drones (take-offs, holds, landings: obstacles).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shared: Vec<SharedPlan>,
    /// Plans controllers were seeded with before this round (a mission (re)starting).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub seeds: Vec<SharedPlan>,
}

/// A drone's plan that no controller made this round: shared as an obstacle, or seeded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SharedPlan {
    /// Drone index.
    pub drone: u32,
    /// The plan (exact).
    pub plan: Plan,
}

/// `skein.Supervisor` on `/supervisor`: every drone's supervisor state at a round.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SupervisorRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Round time (ns).
    pub t_ns: u64,
    /// Per drone, in config order.
    pub drones: Vec<SupervisorEntry>,
}

/// One drone in a [`SupervisorRecord`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SupervisorEntry {
    /// Drone name.
    pub drone: String,
    /// State (`flying`, `holding`, ...).
    pub state: String,
    /// Why (`mocap_stale`, ...).
    pub reason: String,
    /// Since when (ns).
    pub since_ns: u64,
    /// Age of the last accepted mocap measurement (s).
    pub mocap_age_s: Option<f64>,
    /// Time since the link last heard from the drone (s).
    pub link_silent_s: f64,
    /// Battery voltage (V), as reported.
    pub battery_v: Option<f64>,
    /// Battery level (`unknown`, `ok`, `warning`, `critical`).
    pub battery: String,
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
    /// SITL ground truth: whose motors run (separation is judged between those); empty for the
    /// station's estimates and older logs (everyone's).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub motors_on: Vec<bool>,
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

/// `skein.Telemetry` on `/drones/<name>/battery`, `/link_quality`, `/status` and `/onboard`:
/// what a drone reported, as it came. Fields a report does not carry are absent.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TelemetryRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Reception time (ns).
    pub t_ns: u64,
    /// Battery voltage (V).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub volts: Option<f64>,
    /// Remaining charge (%).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remaining_pct: Option<f64>,
    /// Share of packets through (%).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality_pct: Option<f64>,
    /// Signal strength (dBm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rssi_dbm: Option<f64>,
    /// Armed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub armed: Option<bool>,
    /// On the ground.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub landed: Option<bool>,
    /// The drone's own position estimate (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pos: Option<[f64; 3]>,
    /// The drone's own velocity estimate (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vel: Option<[f64; 3]>,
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

/// `skein.End` on `/end`: how the flight ended, with the live summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EndRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// End of the flight (ns).
    pub t_ns: u64,
    /// Every drone arrived and settled before the time limit.
    pub completed: bool,
    /// When the last drone finished its take-off (ns), for flights that start on the floor:
    /// transition times count from here.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission_start_ns: Option<u64>,
    /// When the mission ended and the landing began (ns): arrival is judged there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission_end_ns: Option<u64>,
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

/// `skein.FormationReference` on `/formation/reference`: the leader's reference at one step of
/// a formation flight (`t = (k + 1) dt`, when the step's states and errors are taken).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FormationReferenceRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Time (ns).
    pub t_ns: u64,
    /// Step `k`.
    pub k: u64,
    /// Reference time (s).
    pub t_s: f64,
    /// Position `p_ref` (m).
    pub pos: [f64; 3],
    /// Velocity `v_ref` (m/s).
    pub vel: [f64; 3],
    /// Feed-forward acceleration (m/s^2).
    pub acc: [f64; 3],
    /// Direction of travel (rad, 0 = +x).
    pub heading_rad: f64,
}

/// One agent's true state in a [`FormationStateRecord`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentStateEntry {
    /// `leader`, `f1`, `f2`, ...
    pub name: String,
    /// Position (m).
    pub pos: [f64; 3],
    /// Velocity (m/s).
    pub vel: [f64; 3],
    /// Roll, pitch, yaw (rad, ZYX).
    pub att_rad: [f64; 3],
    /// Body rates (rad/s, body frame).
    pub rate_body_rad_s: [f64; 3],
}

/// `skein.FormationState` on `/formation/state`: the plant's true state of every agent after
/// step `k`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FormationStateRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Time (ns).
    pub t_ns: u64,
    /// Step `k`.
    pub k: u64,
    /// Every agent, leader first.
    pub agents: Vec<AgentStateEntry>,
}

/// One follower-neighbour pair's eq. 4.3 error in a [`FormationStepRecord`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairErrorEntry {
    /// `<follower>-<neighbour>`, e.g. `f1-leader`.
    pub name: String,
    /// Follower index `i` (1..=M).
    pub i: u32,
    /// Neighbour index `j` (0 = leader).
    pub j: u32,
    /// `e_ij(k) = ||x_i - x_j - dx^d_ij||` (m).
    pub e_m: f64,
}

/// `skein.FormationStep` on `/formation`: the formation errors after step `k`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FormationStepRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Time (ns).
    pub t_ns: u64,
    /// Step `k`.
    pub k: u64,
    /// Eq. 4.2's `e(k)`: relative errors summed over every pair, divided by `M`.
    pub error: f64,
    /// Eq. 4.3's `e_ij(k)` of every follower-neighbour pair.
    pub pairs: Vec<PairErrorEntry>,
}

/// One agent's command in a [`FormationCommandsRecord`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentCommandEntry {
    /// `leader`, `f1`, `f2`, ...
    pub name: String,
    /// Roll reference (rad).
    pub roll_ref_rad: f64,
    /// Pitch reference (rad).
    pub pitch_ref_rad: f64,
    /// Yaw reference (rad).
    pub yaw_ref_rad: f64,
    /// Collective thrust (N).
    pub thrust_n: f64,
    /// Wall time of the agent's solve this step (us).
    pub solve_us: u64,
}

/// `skein.FormationCommands` on `/formation/commands`: the attitude command every agent applied
/// during step `k`, and its solve time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FormationCommandsRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Time (ns).
    pub t_ns: u64,
    /// Step `k`.
    pub k: u64,
    /// Every agent, leader first.
    pub agents: Vec<AgentCommandEntry>,
}

/// Messages over every inter-agent link of a formation flight, summed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct MessageCounters {
    /// Messages sent.
    pub sent: u64,
    /// Messages lost.
    pub dropped: u64,
    /// Messages delivered.
    pub delivered: u64,
}

/// One follower-neighbour pair over a whole formation flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairSummary {
    /// `<follower>-<neighbour>`, e.g. `f1-leader`.
    pub name: String,
    /// Follower index.
    pub i: u32,
    /// Neighbour index.
    pub j: u32,
    /// Mean `e_ij(k)` (m).
    pub mean_e_m: f64,
    /// Largest `e_ij(k)` (m).
    pub max_e_m: f64,
    /// Eq. 4.4's `P_ij(eps)` at [`FormationSummary::degradation_eps_m`]: the share of steps
    /// with `e_ij(k) > eps`.
    pub p_degraded: f64,
}

/// The summary of a formation flight (`skein sim --summary-json` on a formation config, and
/// `skein report --json` on its log); field names are a stable interface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FormationSummary {
    /// Always `formation`.
    pub mode: String,
    /// Config name (file stem).
    pub name: String,
    /// Controller (`velocity_sharing`, `pso`, ...).
    pub controller: String,
    /// State feedback (`ekf` or `perfect`).
    pub feedback: String,
    /// Run seed.
    pub seed: u64,
    /// The eq. 4.6 channel of every link, as configured.
    pub channel: Value,
    /// Agent names, leader first.
    pub agents: Vec<String>,
    /// Steps simulated `N`.
    pub steps: usize,
    /// Simulated time (s).
    pub sim_time_s: f64,
    /// Eq. 4.1's overall average relative formation error `e`, the mean of `e(k)`.
    pub overall_error: Option<f64>,
    /// Largest `e(k)`.
    pub max_step_error: Option<f64>,
    /// When the largest `e(k)` was reached (s).
    pub max_step_error_t_s: Option<f64>,
    /// `e(k)` of the last step.
    pub final_step_error: Option<f64>,
    /// The `eps` of every [`PairSummary::p_degraded`] (m).
    pub degradation_eps_m: f64,
    /// Every follower-neighbour pair, in the order of `/formation`.
    pub pairs: Vec<PairSummary>,
    /// Mean distance of the leader from its reference (m).
    pub leader_tracking_mean_m: Option<f64>,
    /// Largest distance of the leader from its reference (m).
    pub leader_tracking_max_m: Option<f64>,
    /// Solve times of every agent and step.
    pub solve: skein_metrics::QpStats,
    /// Messages over every link.
    pub messages: MessageCounters,
    /// Wall time of the run (s).
    pub wall_time_s: f64,
}

/// `skein.FormationSummary` on `/formation/summary`: written once, at the end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FormationEndRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// Time of the last step (ns).
    pub t_ns: u64,
    /// The summary printed by `skein sim`.
    pub summary: FormationSummary,
}

fn schema_types() -> (Value, Value, Value, Value) {
    let num = json!({ "type": "number" });
    let int = json!({ "type": "integer", "minimum": 0 });
    let v3 = json!({ "type": "array", "items": num, "minItems": 3, "maxItems": 3 });
    (num, int, json!({ "type": "string" }), v3)
}

/// A typed JSON schema of a formation record, so Foxglove's plot panel offers its fields:
/// `timestamp` and `t_ns`, then `fields`.
fn formation_schema(title: &str, description: &str, fields: &[(&str, Value)]) -> Value {
    let (_, int, _, _) = schema_types();
    let mut props = serde_json::Map::new();
    props.insert("timestamp".into(), json!({ "type": "object", "properties": { "sec": int, "nsec": int } }));
    props.insert("t_ns".into(), int);
    props.extend(fields.iter().map(|(k, v)| (k.to_string(), v.clone())));
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
    })
}

fn array_of(fields: &[(&str, Value)]) -> Value {
    let props: serde_json::Map<String, Value> = fields.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
    json!({ "type": "array", "items": { "type": "object", "properties": props } })
}

/// JSON schema of `skein.FormationReference`.
pub fn formation_reference_schema() -> Value {
    let (num, int, _, v3) = schema_types();
    formation_schema(
        "skein.FormationReference",
        "The leader's reference at one step of a formation flight",
        &[
            ("k", int),
            ("t_s", num.clone()),
            ("pos", v3.clone()),
            ("vel", v3.clone()),
            ("acc", v3),
            ("heading_rad", num),
        ],
    )
}

/// JSON schema of `skein.FormationState`.
pub fn formation_state_schema() -> Value {
    let (_, int, s, v3) = schema_types();
    let agents = array_of(&[
        ("name", s),
        ("pos", v3.clone()),
        ("vel", v3.clone()),
        ("att_rad", v3.clone()),
        ("rate_body_rad_s", v3),
    ]);
    formation_schema(
        "skein.FormationState",
        "True state of every agent after one step",
        &[("k", int), ("agents", agents)],
    )
}

/// JSON schema of `skein.FormationStep`.
pub fn formation_step_schema() -> Value {
    let (num, int, s, _) = schema_types();
    let pairs = array_of(&[("name", s), ("i", int.clone()), ("j", int.clone()), ("e_m", num.clone())]);
    formation_schema(
        "skein.FormationStep",
        "Formation errors after one step: e(k) (eq. 4.2) and e_ij(k) of every pair (eq. 4.3)",
        &[("k", int), ("error", num), ("pairs", pairs)],
    )
}

/// JSON schema of `skein.FormationCommands`.
pub fn formation_commands_schema() -> Value {
    let (num, int, s, _) = schema_types();
    let agents = array_of(&[
        ("name", s),
        ("roll_ref_rad", num.clone()),
        ("pitch_ref_rad", num.clone()),
        ("yaw_ref_rad", num.clone()),
        ("thrust_n", num),
        ("solve_us", int.clone()),
    ]);
    formation_schema(
        "skein.FormationCommands",
        "Attitude command and solve time of every agent at one step",
        &[("k", int), ("agents", agents)],
    )
}

/// JSON schema of `skein.FormationSummary`.
pub fn formation_summary_schema() -> Value {
    formation_schema(
        "skein.FormationSummary",
        "How a formation flight ended, with the summary skein sim printed",
        &[("summary", json!({ "type": "object" }))],
    )
}
