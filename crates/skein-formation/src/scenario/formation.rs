//! Formation geometry (Table 4.1) and the neighbour graph, generalised to `M` followers.
//!
//! Agent 0 is the leader, agents `1..=M` the followers `f_1..f_M`. A formation is given by
//! each follower's slot `s_i`, its desired position relative to the leader (`x_i - x_L`). The
//! desired relative displacement of neighbour `j` seen from agent `i` (eq. 3.7's
//! `dx_ref,ij`, the `x_j - x_i` of eq. 3.3) is then `s_j - s_i` with `s_L = 0`.
//!
//! Table 4.1 lists "F1 w.r.t. L [-1 -0.5 -0.5]", "F2 w.r.t. L [-1 0.5 -0.5]" and
//! "F1 w.r.t. F2 [0 -1 0]", read as `x_F1 - x_L`, `x_F2 - x_L`, `x_F1 - x_F2`: consistent, since
//! `s_1 - s_2 = [0, -1, 0]`. The relative yaws are all 0 rad.

use serde::{Deserialize, Serialize};
use skein_types::Vec3;

use super::ScenarioError;

/// Frame in which slots are written.
///
/// The report's `{n}` frame is not stated. Eq. 2.2 writes the thrust as `F = [0, 0, F_z]` "aligned
/// with the body's z-axis" with `F_z` the (positive) MPC input, i.e. a z-up body; we therefore
/// read `{n}` as z-up and use Table 4.1 verbatim (`ZUp`, the default): the followers fly 1 m
/// behind (-x), 0.5 m to either side and 0.5 m *below* the leader. `ZDown` reads slots as
/// x-forward, y-right, z-down (NED/FRD) and maps them by a rotation of pi about x,
/// `(x, y, z) -> (x, -y, -z)`: followers 0.5 m above, F1 on the left.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SlotFrame {
    /// x forward, y left, z up: our world frame; values used as they are.
    #[default]
    ZUp,
    /// x forward, y right, z down; mapped to z-up by `(x, -y, -z)`.
    ZDown,
}

impl SlotFrame {
    /// A slot written in this frame, in the z-up world convention.
    pub fn to_z_up(self, v: [f64; 3]) -> Vec3 {
        match self {
            Self::ZUp => Vec3::from(v),
            Self::ZDown => Vec3::new(v[0], -v[1], -v[2]),
        }
    }
}

/// Whether the desired displacements are fixed in the world or turn with the leader.
///
/// Eq. 3.7 uses a constant `dx_ref,ij` (default `World`); eq. 4.1 allows `dx^d_ij(k)` to vary,
/// which `LeaderHeading` provides: slots rotated about z by the reference heading (x = travel
/// direction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OffsetFrame {
    /// Slots are world-frame offsets.
    #[default]
    World,
    /// Slots are offsets in the leader's heading frame.
    LeaderHeading,
}

/// Who senses and talks to whom.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum GraphSpec {
    /// Everyone is everyone's neighbour (the report: `N_L = {f1, f2}`, `N_f1 = {L, f2}`, ...).
    #[default]
    Complete,
    /// Explicit neighbour lists `neighbours[i]` for each agent (0 = leader).
    Explicit {
        /// Neighbours of each agent, `M + 1` lists.
        neighbours: Vec<Vec<usize>>,
    },
}

/// A formation as written in a config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationSpec {
    /// Frame of `slots_m`.
    #[serde(default)]
    pub frame: SlotFrame,
    /// World-fixed or heading-relative slots.
    #[serde(default)]
    pub offset_frame: OffsetFrame,
    /// Slot of each follower `f_1..f_M`: desired `x_i - x_L` (m).
    pub slots_m: Vec<[f64; 3]>,
    /// Neighbour graph.
    #[serde(default)]
    pub graph: GraphSpec,
}

impl FormationSpec {
    /// Table 4.1: one leader, two followers, complete graph, world-fixed slots.
    pub fn table_4_1() -> Self {
        Self {
            frame: SlotFrame::ZUp,
            offset_frame: OffsetFrame::World,
            slots_m: vec![[-1.0, -0.5, -0.5], [-1.0, 0.5, -0.5]],
            graph: GraphSpec::Complete,
        }
    }

    /// Table 4.1's wedge extended to `m` followers: follower `i` (1-based) in row
    /// `r = ceil(i / 2)` at `[-r, -+0.5 r, -0.5]`, odd followers on -y like F1. `m = 2` is Table 4.1.
    pub fn wedge(m: usize) -> Self {
        let slots_m = (1..=m)
            .map(|i| {
                let r = i.div_ceil(2) as f64;
                let side = if i % 2 == 1 { -1.0 } else { 1.0 };
                [-r, side * 0.5 * r, -0.5]
            })
            .collect();
        Self { slots_m, ..Self::table_4_1() }
    }
}

/// A validated formation.
#[derive(Debug, Clone, PartialEq)]
pub struct Formation {
    slots_world: Vec<Vec3>,
    neighbours: Vec<Vec<usize>>,
    offset_frame: OffsetFrame,
}

impl Formation {
    /// Validate a spec: at least one follower, finite slots, neighbour indices in range without
    /// self-loops or duplicates, distinct slots for every neighbour pair (eq. 4.1 divides by
    /// `||dx^d_ij||`), and every follower connected to the leader by neighbour links.
    pub fn from_spec(spec: &FormationSpec) -> Result<Self, ScenarioError> {
        let m = spec.slots_m.len();
        if m == 0 {
            return Err(ScenarioError::NoFollowers);
        }
        if spec.slots_m.iter().flatten().any(|v| !v.is_finite()) {
            return Err(ScenarioError::NonFinite("formation slot"));
        }
        let slots_world: Vec<Vec3> =
            std::iter::once(Vec3::zeros()).chain(spec.slots_m.iter().map(|s| spec.frame.to_z_up(*s))).collect();
        let neighbours = match &spec.graph {
            GraphSpec::Complete => (0..=m).map(|i| (0..=m).filter(|&j| j != i).collect()).collect(),
            GraphSpec::Explicit { neighbours } => neighbours.clone(),
        };
        if neighbours.len() != m + 1 {
            return Err(ScenarioError::Graph(format!("{} neighbour lists for {} agents", neighbours.len(), m + 1)));
        }
        for (i, list) in neighbours.iter().enumerate() {
            for (n, &j) in list.iter().enumerate() {
                if j > m || j == i || list[..n].contains(&j) {
                    return Err(ScenarioError::Graph(format!("agent {i}: bad neighbour {j}")));
                }
                if (slots_world[j] - slots_world[i]).norm() < 1e-9 {
                    return Err(ScenarioError::Graph(format!("agents {i} and {j} share a slot")));
                }
            }
        }
        let f = Self { slots_world, neighbours, offset_frame: spec.offset_frame };
        f.check_anchored()?;
        Ok(f)
    }

    /// Table 4.1.
    pub fn table_4_1() -> Self {
        Self {
            slots_world: vec![Vec3::zeros(), Vec3::new(-1.0, -0.5, -0.5), Vec3::new(-1.0, 0.5, -0.5)],
            neighbours: vec![vec![1, 2], vec![0, 2], vec![0, 1]],
            offset_frame: OffsetFrame::World,
        }
    }

    /// Number of agents, `M + 1`.
    pub fn agents(&self) -> usize {
        self.slots_world.len()
    }
    /// Number of followers `M`.
    pub fn followers(&self) -> usize {
        self.slots_world.len() - 1
    }
    /// Neighbours `N_i` of agent `i` (empty for an unknown agent).
    pub fn neighbours(&self, i: usize) -> &[usize] {
        self.neighbours.get(i).map_or(&[], Vec::as_slice)
    }
    /// Offset frame.
    pub fn offset_frame(&self) -> OffsetFrame {
        self.offset_frame
    }
    /// The (follower, neighbour) pairs over which eq. 4.1-4.2 sum, in order.
    pub fn follower_pairs(&self) -> Vec<(usize, usize)> {
        (1..self.agents()).flat_map(|i| self.neighbours(i).iter().map(move |&j| (i, j))).collect()
    }
    /// Desired `x_i - x_L` in the world for a leader heading (rad); zero for the leader.
    pub fn slot_world(&self, i: usize, heading_rad: f64) -> Vec3 {
        let s = self.slots_world.get(i).copied().unwrap_or_else(Vec3::zeros);
        match self.offset_frame {
            OffsetFrame::World => s,
            OffsetFrame::LeaderHeading => {
                let (sn, cs) = heading_rad.sin_cos();
                Vec3::new(cs * s.x - sn * s.y, sn * s.x + cs * s.y, s.z)
            }
        }
    }
    /// `dx_ref,ij = s_j - s_i`: desired position of `j` relative to `i` (eq. 3.7).
    pub fn desired_rel_world(&self, i: usize, j: usize, heading_rad: f64) -> Vec3 {
        self.slot_world(j, heading_rad) - self.slot_world(i, heading_rad)
    }

    fn check_anchored(&self) -> Result<(), ScenarioError> {
        // Agents that reach the leader through their neighbour lists, grown to a fixed point.
        let mut anchored = vec![false; self.agents()];
        anchored[0] = true;
        loop {
            let mut grew = false;
            for i in 1..self.agents() {
                if !anchored[i] && self.neighbours[i].iter().any(|&j| anchored[j]) {
                    anchored[i] = true;
                    grew = true;
                }
            }
            if !grew {
                break;
            }
        }
        match anchored.iter().position(|a| !a) {
            Some(i) => Err(ScenarioError::Graph(format!("follower {i} is not connected to the leader"))),
            None => Ok(()),
        }
    }
}
