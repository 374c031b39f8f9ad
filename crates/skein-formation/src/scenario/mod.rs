//! The benchmark scenarios (section 4.2.1 and 4.3.1): formation geometry, neighbour graph and
//! the leader's reference trajectory, describable in a TOML config.
//!
//! The report gives the trajectories only as figures; the geometry below is ours, matched to
//! every number the text gives (speeds, leg times) and documented in [`ScenarioSpec::scenario_1`]
//! and [`ScenarioSpec::scenario_2`].

mod formation;
mod trajectory;

use serde::{Deserialize, Serialize};
use skein_types::Vec3;

pub use formation::{Formation, FormationSpec, GraphSpec, OffsetFrame, SlotFrame};
pub use trajectory::{ReferenceSample, SegmentSpec, Trajectory, TrajectorySpec};

/// The report's time step (Table 4.1), s.
pub const REPORT_DT_S: f64 = 0.05;

/// Errors of scenario descriptions.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// A formation needs at least one follower.
    #[error("formation without followers")]
    NoFollowers,
    /// A non-finite number (named).
    #[error("non-finite {0}")]
    NonFinite(&'static str),
    /// A bad neighbour graph.
    #[error("neighbour graph: {0}")]
    Graph(String),
    /// A bad trajectory.
    #[error("trajectory: {0}")]
    Trajectory(String),
    /// A bad time step.
    #[error("dt_s must be positive and finite")]
    TimeStep,
}

/// A scenario as written in a config:
///
/// ```toml
/// dt_s = 0.05
/// [formation]
/// slots_m = [[-1.0, -0.5, -0.5], [-1.0, 0.5, -0.5]]   # x_fi - x_L; frame = "z_up" | "z_down"
/// graph = { kind = "complete" }                         # or { kind = "explicit", neighbours = [[1, 2], [0, 2], [0, 1]] }
/// [trajectory]
/// kind = "waypoints"
/// waypoints_m = [[0, 0, 2], [10, 0, 2], [10, 10, 3], [0, 10, 3]]
/// durations_s = [5, 12, 12, 12]
/// closed = true
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// Controller time step (s); default 0.05 (Table 4.1).
    #[serde(default = "default_dt")]
    pub dt_s: f64,
    /// Formation.
    pub formation: FormationSpec,
    /// Leader reference.
    pub trajectory: TrajectorySpec,
}

fn default_dt() -> f64 {
    REPORT_DT_S
}

impl ScenarioSpec {
    /// Scenario 1, the MATLAB reference of Figure 4.1 (A start, B straight at 2 m/s, C agile turn
    /// with a climb, D spiral at 1.88 m/s, E destination). Our geometry, heading +x from
    /// A = (0, 0, 2) m:
    ///
    /// 1. accelerate 0 -> 2 m/s over 2 m (1 m/s^2), then 10 m straight at 2 m/s (A-B);
    /// 2. agile left turn of 90 deg on a 1 m radius at 2 m/s, climbing 1 m (B-C; 4 m/s^2 lateral);
    /// 3. 3 m straight, slowing to 1.88 m/s;
    /// 4. spiral: 1.5 left turns of radius 3 m at 1.88 m/s, climbing 1 m (D; 1.88 m/s is
    ///    one turn of radius 3 m per 10 s);
    /// 5. brake to rest at 1 m/s^2 (1.77 m) and hover 2 s at E.
    pub fn scenario_1() -> Self {
        let v_spiral = 1.88;
        let segments = vec![
            SegmentSpec::Line { length_m: 2.0, speed_start_mps: 0.0, speed_end_mps: 2.0, climb_m: 0.0 },
            SegmentSpec::Line { length_m: 10.0, speed_start_mps: 2.0, speed_end_mps: 2.0, climb_m: 0.0 },
            SegmentSpec::Arc { radius_m: 1.0, turn_deg: 90.0, speed_mps: 2.0, climb_m: 1.0 },
            SegmentSpec::Line { length_m: 3.0, speed_start_mps: 2.0, speed_end_mps: v_spiral, climb_m: 0.0 },
            SegmentSpec::Arc { radius_m: 3.0, turn_deg: 540.0, speed_mps: v_spiral, climb_m: 1.0 },
            SegmentSpec::Line {
                length_m: v_spiral * v_spiral / 2.0,
                speed_start_mps: v_spiral,
                speed_end_mps: 0.0,
                climb_m: 0.0,
            },
            SegmentSpec::Hold { duration_s: 2.0 },
        ];
        Self {
            dt_s: REPORT_DT_S,
            formation: FormationSpec::table_4_1(),
            trajectory: TrajectorySpec::Segments { start_m: [0.0, 0.0, 2.0], heading_deg: 0.0, segments },
        }
    }

    /// Scenario 2, the Webots way-point loop of Figure 4.7: A -> B in 5 s, every other leg 12 s,
    /// back to A. Our way-points: A (0, 0, 2), B (10, 0, 2) (2 m/s), C (10, 10, 3), D (0, 10, 3) m,
    /// constant velocity per leg (the turns at the way-points are sudden). A 3 s hover before
    /// the start puts the arrival at B at t = 8 s, where the report sees the agile turn; 2 s
    /// hover at the end.
    pub fn scenario_2() -> Self {
        Self {
            dt_s: REPORT_DT_S,
            formation: FormationSpec::table_4_1(),
            trajectory: TrajectorySpec::Waypoints {
                waypoints_m: vec![[0.0, 0.0, 2.0], [10.0, 0.0, 2.0], [10.0, 10.0, 3.0], [0.0, 10.0, 3.0]],
                durations_s: vec![5.0, 12.0, 12.0, 12.0],
                closed: true,
                hold_start_s: 3.0,
                hold_end_s: 2.0,
            },
        }
    }
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Formation and graph.
    pub formation: Formation,
    /// Leader reference.
    pub trajectory: Trajectory,
    /// Time step (s).
    pub dt_s: f64,
}

impl Scenario {
    /// Validate and build a spec.
    pub fn from_spec(spec: &ScenarioSpec) -> Result<Self, ScenarioError> {
        if !(spec.dt_s.is_finite() && spec.dt_s > 0.0) {
            return Err(ScenarioError::TimeStep);
        }
        Ok(Self {
            formation: Formation::from_spec(&spec.formation)?,
            trajectory: Trajectory::from_spec(&spec.trajectory)?,
            dt_s: spec.dt_s,
        })
    }

    /// Number of time steps `N` covering the trajectory, `ceil(duration / dt)`.
    pub fn steps(&self) -> usize {
        (self.trajectory.duration_s() / self.dt_s).ceil() as usize
    }

    /// The leader reference at step `k` (`t = k dt`).
    pub fn reference_at_step(&self, k: usize) -> ReferenceSample {
        self.trajectory.sample(k as f64 * self.dt_s)
    }

    /// Where every agent should be for a leader reference sample: `p_ref + slot_i`.
    pub fn desired_positions_world(&self, r: &ReferenceSample) -> Vec<Vec3> {
        (0..self.formation.agents()).map(|i| r.pos_world + self.formation.slot_world(i, r.heading_rad)).collect()
    }
}
