//! The optimal assignment: Kuhn-Munkres from the `pathfinding` crate.

use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;

use crate::{Assignment, Costs};

/// Costs are solved in integer micrometres squared (1 m^2 = 1e6): exact sums, no float ties
/// that Kuhn-Munkres could loop on. [`crate::MAX_COST_M2`] keeps a sum of 1000 of them in i64.
const SCALE: f64 = 1e6;

/// The assignment minimising the sum of costs (rows are drones, columns goals); with more
/// drones than goals the drones left over are spares (`None`).
pub fn hungarian(costs: &Costs) -> Assignment {
    let (n, m) = (costs.drones(), costs.goals());
    let q = |i: usize, j: usize| (costs.get(i, j) * SCALE).round() as i64;
    let goal_of = if n <= m {
        let w = Matrix::from_fn(n, m, |(i, j)| q(i, j));
        kuhn_munkres_min(&w).1.into_iter().map(Some).collect()
    } else {
        // Goals as rows: each goal picks a drone, the drones no goal picked are spares.
        let w = Matrix::from_fn(m, n, |(j, i)| q(i, j));
        let mut goal_of = vec![None; n];
        for (j, i) in kuhn_munkres_min(&w).1.into_iter().enumerate() {
            goal_of[i] = Some(j);
        }
        goal_of
    };
    Assignment::from_goals(goal_of, costs)
}
