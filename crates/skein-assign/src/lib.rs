//! Goal assignment: who flies to which goal.
//!
//! The cost of drone `i` taking goal `j` is the squared distance from its position to the goal
//! (CAPT, Turpin, Michael & Kumar 2014: the assignment minimising the sum of squared distances
//! gives straight-line paths that do not collide when starts and goals are far enough apart).
//!
//! - [`hungarian`]: the optimum, centralised (pathfinding's Kuhn-Munkres on integer costs);
//! - [`auction`]: Bertsekas' epsilon-auction run by the drones themselves, one [`Bidder`] each,
//!   exchanging only their latest [`Claim`] over a lossy, delayed channel; within `n * epsilon`
//!   of the optimum.
//!
//! Unequal counts: with more goals than drones every drone gets a goal and the goals that cost
//! most to reach stay free; with more drones than goals every goal is taken and the drones left
//! over (those it would cost most to send) are spares, `None`, on standby for a goal whose drone
//! is taken out ([`Assignment::goal_of`]).
//!
//! Pure and deterministic: no I/O, no clocks, no threads.

pub mod auction;
mod hungarian;

pub use auction::{AuctionStats, Bidder, Claim, Exchange, PerfectExchange, Schedule, auction};
pub use hungarian::hungarian;
use serde::{Deserialize, Serialize};
use skein_types::Vec3;

/// How goals are given out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Each drone's own `goal` (no assignment).
    #[default]
    Fixed,
    /// The optimal assignment (Kuhn-Munkres), computed in one place.
    Hungarian,
    /// The drones' distributed epsilon-auction over the bus.
    Auction,
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Fixed => "fixed",
            Self::Hungarian => "hungarian",
            Self::Auction => "auction",
        })
    }
}

/// Why an assignment cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssignError {
    /// No drone or no goal.
    #[error("nothing to assign: {drones} drone(s), {goals} goal(s)")]
    Empty {
        /// Drones.
        drones: usize,
        /// Goals.
        goals: usize,
    },
    /// A position or cost is not finite, or a cost too large to count in micrometres squared.
    #[error("cost of drone {drone} to goal {goal} is {cost} (must be finite, in [0, 1e7] m^2)")]
    BadCost {
        /// Drone.
        drone: usize,
        /// Goal.
        goal: usize,
        /// The cost.
        cost: f64,
    },
}

/// Largest cost (m^2) taken: squared distances across a 3 km hall.
pub const MAX_COST_M2: f64 = 1e7;

/// Drone-by-goal costs, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Costs {
    drones: usize,
    goals: usize,
    c: Vec<f64>,
}

impl Costs {
    /// Squared distances from `from_world` (drones) to `goals_world`.
    pub fn squared_distances(from_world: &[Vec3], goals_world: &[Vec3]) -> Result<Self, AssignError> {
        let c = from_world.iter().flat_map(|p| goals_world.iter().map(move |g| (p - g).norm_squared())).collect();
        Self::new(from_world.len(), goals_world.len(), c)
    }

    /// Costs from a row-major `drones x goals` table.
    pub fn new(drones: usize, goals: usize, c: Vec<f64>) -> Result<Self, AssignError> {
        if drones == 0 || goals == 0 || c.len() != drones * goals {
            return Err(AssignError::Empty { drones, goals });
        }
        if let Some(k) = c.iter().position(|x| !(x.is_finite() && (0.0..=MAX_COST_M2).contains(x))) {
            return Err(AssignError::BadCost { drone: k / goals, goal: k % goals, cost: c[k] });
        }
        Ok(Self { drones, goals, c })
    }

    /// Number of drones (rows).
    pub fn drones(&self) -> usize {
        self.drones
    }

    /// Number of goals (columns).
    pub fn goals(&self) -> usize {
        self.goals
    }

    /// Cost of drone `i` to goal `j`.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.c[i * self.goals + j]
    }

    /// Drone `i`'s row.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.c[i * self.goals..(i + 1) * self.goals]
    }

    /// Largest cost.
    pub fn max(&self) -> f64 {
        self.c.iter().copied().fold(0.0, f64::max)
    }
}

/// Who takes which goal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Assignment {
    /// Per drone, its goal's index, `None` for a spare.
    pub goal_of: Vec<Option<usize>>,
    /// Sum of the costs of the assigned pairs (m^2).
    pub cost_m2: f64,
}

impl Assignment {
    /// From per-drone goals, its cost under `costs`.
    pub fn from_goals(goal_of: Vec<Option<usize>>, costs: &Costs) -> Self {
        let cost_m2 = goal_of.iter().enumerate().filter_map(|(i, g)| g.map(|j| costs.get(i, j))).sum();
        Self { goal_of, cost_m2 }
    }

    /// Every drone has at most one goal, every goal at most one drone, and as many pairs as the
    /// smaller count.
    pub fn is_complete(&self, goals: usize) -> bool {
        let mut taken = vec![false; goals];
        for j in self.goal_of.iter().flatten() {
            if *j >= goals || std::mem::replace(&mut taken[*j], true) {
                return false;
            }
        }
        taken.iter().filter(|t| **t).count() == goals.min(self.goal_of.len())
    }
}

#[cfg(test)]
mod tests;
