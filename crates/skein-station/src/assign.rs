//! Goal assignment for a flight: `[mission] assignment = "hungarian" | "auction"` gives the
//! goals of `[mission] goals` out to the drones (`skein_assign`), the auction's claims over the
//! same bus model as the plans (`[bus]` delay and loss).

use serde::Serialize;
use skein_assign::{AssignError, AuctionStats, Costs, Method, Schedule, auction, hungarian};
use skein_types::Vec3;

use crate::bus::LazyBus;
use crate::config::BusConfig;

/// Most rounds an auction may take before it is called stuck.
pub const MAX_AUCTION_ROUNDS: u64 = 200_000;

/// Who got which goal, and what it took.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AssignmentOutcome {
    /// How.
    pub method: Method,
    /// Per drone, its goal's index in `[mission] goals`, `None` for a spare.
    pub goal_of: Vec<Option<usize>>,
    /// Sum of squared distances of the pairs (m^2).
    pub cost_m2: f64,
    /// The optimum's (Hungarian), for the ratio.
    pub optimal_cost_m2: f64,
    /// The auction's rounds and messages.
    pub auction: Option<AuctionStats>,
    /// Wall time of the assignment (ms).
    pub wall_ms: f64,
}

impl AssignmentOutcome {
    /// `cost / optimal cost` (1 when both are 0).
    pub fn cost_ratio(&self) -> f64 {
        if self.optimal_cost_m2 > 0.0 { self.cost_m2 / self.optimal_cost_m2 } else { 1.0 }
    }
}

/// Why no assignment came out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssignmentError {
    /// Bad positions or goals.
    #[error(transparent)]
    Costs(#[from] AssignError),
    /// The auction did not settle.
    #[error("the auction did not settle in {0} rounds")]
    Stuck(u64),
}

/// Assign `goals_world` to drones at `from_world` by `method` (`Fixed`: drone `i` keeps goal
/// `i`), with the optimum's cost beside it; the auction uses bid increment `epsilon_m2` and a
/// bus like `bus`, losses drawn from `seed`.
pub fn assign(
    method: Method,
    from_world: &[Vec3],
    goals_world: &[Vec3],
    epsilon_m2: f64,
    bus: BusConfig,
    seed: u64,
) -> Result<AssignmentOutcome, AssignmentError> {
    let started = std::time::Instant::now();
    let costs = Costs::squared_distances(from_world, goals_world)?;
    let (goal_of, stats) = give_out(method, &costs, epsilon_m2, bus, seed)?;
    let wall_ms = started.elapsed().as_secs_f64() * 1e3;
    let cost_m2 = skein_assign::Assignment::from_goals(goal_of.clone(), &costs).cost_m2;
    let optimal_cost_m2 = if method == Method::Hungarian { cost_m2 } else { hungarian(&costs).cost_m2 };
    Ok(AssignmentOutcome { method, goal_of, cost_m2, optimal_cost_m2, auction: stats, wall_ms })
}

/// Each drone's goal under `costs` by `method` (see [`assign`]), and the auction's figures.
pub fn give_out(
    method: Method,
    costs: &Costs,
    epsilon_m2: f64,
    bus: BusConfig,
    seed: u64,
) -> Result<(Vec<Option<usize>>, Option<AuctionStats>), AssignmentError> {
    Ok(match method {
        Method::Fixed => ((0..costs.drones()).map(|i| (i < costs.goals()).then_some(i)).collect(), None),
        Method::Hungarian => (hungarian(costs).goal_of, None),
        Method::Auction => {
            let mut exchange: LazyBus<skein_assign::Claim> = LazyBus::new(costs.drones(), bus, seed);
            let delay = u64::from(bus.delay_rounds);
            let schedule = Schedule::for_costs(costs, epsilon_m2, delay);
            let (a, stats) = auction(costs, schedule, &mut exchange, delay + 2, MAX_AUCTION_ROUNDS);
            if !stats.converged {
                return Err(AssignmentError::Stuck(stats.rounds));
            }
            (a.goal_of, Some(stats))
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_auction_over_a_lossy_delayed_bus_finds_the_optimum_of_a_swap() {
        let starts: Vec<Vec3> = (0..10).map(|i| Vec3::new(f64::from(i) * 0.5, 0.0, 1.0)).collect();
        let goals: Vec<Vec3> = starts.iter().rev().map(|p| p + Vec3::new(0.0, 1.0, 0.0)).collect();
        let bus = BusConfig { delay_rounds: 2, drop_prob: 0.3, ..BusConfig::default() };
        let a = assign(Method::Auction, &starts, &goals, 1e-4, bus, 7).unwrap();
        let stats = a.auction.unwrap();
        assert!(a.cost_ratio() <= 1.0 + 1e-3, "{a:?}");
        assert_eq!(a.goal_of, (0..10).rev().map(Some).collect::<Vec<_>>(), "each drone takes the goal in front of it");
        assert!(stats.rounds > 3 && stats.messages == stats.rounds * 90, "{stats:?}");
        let fixed = assign(Method::Fixed, &starts, &goals, 1e-4, bus, 7).unwrap();
        assert!(fixed.cost_ratio() > 2.0, "the listed order crosses the row: {fixed:?}");
    }
}
