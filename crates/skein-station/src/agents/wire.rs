//! What travels over Zenoh, as JSON (plans exactly: `f64` round-trips): the station's
//! messages to an agent, and the plans everyone shares.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use skein_mpc::{ActiveConstraint, Outcome, Plan};
use skein_types::DroneId;

/// Which plan: the sender, its start, the round it was sent in (robust sharing) and whether
/// the station shared it as an obstacle. The key replays use too (`replay.rs`). On the wire a
/// 4-tuple, `[drone, t0_ns, sent_round, obstacle]` (a lockstep inbox holds N - 1 of them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(from = "KeyTuple", into = "KeyTuple")]
pub struct PlanKey {
    /// Whose plan.
    pub drone: u32,
    /// Its start (ns).
    pub t0_ns: u64,
    /// The round it was sent in (robust sharing only).
    pub sent_round: Option<u64>,
    /// Shared by the station for a drone not flying its mission.
    pub obstacle: bool,
}

/// [`PlanKey`] on the wire.
type KeyTuple = (u32, u64, Option<u64>, bool);

impl From<KeyTuple> for PlanKey {
    fn from((drone, t0_ns, sent_round, obstacle): KeyTuple) -> Self {
        Self { drone, t0_ns, sent_round, obstacle }
    }
}

impl From<PlanKey> for KeyTuple {
    fn from(k: PlanKey) -> Self {
        (k.drone, k.t0_ns, k.sent_round, k.obstacle)
    }
}

impl PlanKey {
    /// The key of `drone`'s `plan`.
    pub fn of(drone: u32, plan: &Plan) -> Self {
        Self {
            drone,
            t0_ns: plan.t0_ns,
            sent_round: plan.proposals().map(|q| q.sent_round),
            obstacle: plan.intent().is_some_and(|i| i.obstacle_m.is_some()),
        }
    }
}

/// Who shared a plan, in the order a receiver prefers them when they carry the same round:
/// a seed (before the first round) < an agent's plan < the station's obstacle (which it
/// shares at the start of a round, stamped with the round before).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The station, before the first round.
    Seed,
    /// The drone's own agent.
    Agent,
    /// The station, for a drone taking off, holding, landing or lost.
    Obstacle,
}

/// A plan shared on `skein/<swarm>/<drone>/plan` (an agent, to its neighbours), `.../step` (an
/// agent, to the station, with its step) or `.../obstacle` (the station).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SharedPlan {
    /// Whose plan.
    pub drone: u32,
    /// The bus round it is stamped with.
    pub round: u64,
    /// Who shared it.
    pub source: Source,
    /// The plan.
    pub plan: Arc<Plan>,
    /// An agent's round, to the station: how its step went.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<StepReport>,
}

/// How an agent's step went.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StepReport {
    /// The controller's outcome.
    pub outcome: Outcome,
    /// Largest near-term slack (m).
    pub max_slack_m: f64,
    /// The step's wall time in the agent (us).
    pub step_us: f64,
    /// Collision constraints: neighbour, predicted minimum, near slack, far slack (m).
    pub constraints: Vec<(u32, f64, f64, f64)>,
    /// The neighbour plans it planned against (free-running; in lockstep the station named them).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub used: Vec<PlanKey>,
    /// The size of the plan message it shared with its neighbours (bytes).
    #[serde(default)]
    pub shared_bytes: u64,
}

impl StepReport {
    /// The constraints, decoded.
    pub fn active_constraints(&self) -> Vec<ActiveConstraint> {
        let c = |&(n, predicted_min_m, slack_m, far_slack_m): &(u32, f64, f64, f64)| ActiveConstraint {
            neighbour: DroneId(n),
            predicted_min_m,
            slack_m,
            far_slack_m,
        };
        self.constraints.iter().map(c).collect()
    }
}

/// What the station tells an agent on `skein/<swarm>/<drone>/input`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ToAgent {
    /// Adopt this plan as the controller's own.
    Seed {
        /// The plan.
        plan: Arc<Plan>,
    },
    /// Fly to this goal from now on (m).
    Goal {
        /// The goal.
        goal_world: [f64; 3],
    },
    /// Plan round `round` at `t_ns` from the measured state.
    Round {
        /// The round.
        round: u64,
        /// Its time (ns).
        t_ns: u64,
        /// Measured position (m).
        pos_world: [f64; 3],
        /// Measured velocity (m/s).
        vel_world: [f64; 3],
        /// Lockstep: exactly these neighbour plans. `None`: the newest that arrived.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        inbox: Option<Vec<PlanKey>>,
    },
}

/// Encode a message (JSON).
pub fn encode<T: Serialize>(m: &T) -> Vec<u8> {
    // Serialising these types cannot fail: no maps with non-string keys, no custom errors.
    serde_json::to_vec(m).unwrap_or_default()
}

/// Decode a message, or say why not.
pub fn decode<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, serde_json::Error> {
    serde_json::from_slice(bytes)
}
