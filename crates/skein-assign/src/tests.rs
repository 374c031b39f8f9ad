use proptest::prelude::*;

use super::*;

/// The optimum by trying every injection of the smaller side into the larger.
fn brute_force(costs: &Costs) -> f64 {
    fn go(costs: &Costs, i: usize, used: &mut Vec<bool>, spares_left: usize) -> f64 {
        if i == costs.drones() {
            return 0.0;
        }
        let mut best = f64::INFINITY;
        if spares_left > 0 {
            best = go(costs, i + 1, used, spares_left - 1);
        }
        for j in 0..costs.goals() {
            if !used[j] {
                used[j] = true;
                best = best.min(costs.get(i, j) + go(costs, i + 1, used, spares_left));
                used[j] = false;
            }
        }
        best
    }
    let spares = costs.drones().saturating_sub(costs.goals());
    go(costs, 0, &mut vec![false; costs.goals()], spares)
}

/// Claims delivered `delay` rounds late, each lost with probability `loss` (a fixed hash).
struct LossyExchange {
    delay: u64,
    loss: f64,
    pending: std::collections::VecDeque<(u64, usize, usize, Claim)>,
    latest: Vec<Vec<Option<Claim>>>,
    messages: u64,
}

impl Exchange for LossyExchange {
    fn publish(&mut self, round: u64, from: usize, claim: Claim) {
        for to in (0..self.latest.len()).filter(|&t| t != from) {
            self.messages += 1;
            let h = (round.wrapping_mul(2_654_435_761) ^ (from as u64 * 97 + to as u64 * 31)) % 1000;
            if (h as f64) >= self.loss * 1000.0 {
                self.pending.push_back((round + 1 + self.delay, from, to, claim));
            }
        }
    }
    fn advance(&mut self, round: u64) {
        while self.pending.front().is_some_and(|m| m.0 <= round) {
            let (_, from, to, c) = self.pending.pop_front().expect("front");
            self.latest[to][from] = Some(c);
        }
    }
    fn inbox(&self, to: usize, out: &mut Vec<(usize, Claim)>) {
        out.clear();
        out.extend(self.latest[to].iter().enumerate().filter_map(|(k, c)| c.map(|c| (k, c))));
    }
    fn messages(&self) -> u64 {
        self.messages
    }
}

fn grid(n: usize, spacing: f64, z: f64) -> Vec<Vec3> {
    let side = (n as f64).sqrt().ceil() as usize;
    (0..n).map(|i| Vec3::new((i % side) as f64 * spacing, (i / side) as f64 * spacing, z)).collect()
}

#[test]
fn a_swap_of_two_drones_is_undone() {
    let costs = Costs::squared_distances(
        &[Vec3::zeros(), Vec3::new(1.0, 0.0, 0.0)],
        &[Vec3::new(1.0, 0.0, 0.0), Vec3::zeros()],
    )
    .unwrap();
    let h = hungarian(&costs);
    assert_eq!((h.goal_of.clone(), h.cost_m2), (vec![Some(1), Some(0)], 0.0));
    let (a, s) = auction(&costs, Schedule::for_costs(&costs, 1e-3, 0), &mut PerfectExchange::new(2), 2, 1000);
    assert!(s.converged);
    assert_eq!(a.goal_of, h.goal_of);
}

#[test]
fn unequal_counts_leave_the_costliest_free() {
    let drones = [Vec3::zeros(), Vec3::new(5.0, 0.0, 0.0)];
    let goals = [Vec3::new(0.5, 0.0, 0.0), Vec3::new(9.0, 0.0, 0.0), Vec3::new(5.5, 0.0, 0.0)];
    let more_goals = Costs::squared_distances(&drones, &goals).unwrap();
    let h = hungarian(&more_goals);
    assert_eq!(h.goal_of, vec![Some(0), Some(2)], "goal 1 is the costliest");
    let (a, _) =
        auction(&more_goals, Schedule::for_costs(&more_goals, 1e-4, 0), &mut PerfectExchange::new(2), 2, 10_000);
    assert_eq!(a.goal_of, h.goal_of);
    // The reverse: three drones, two goals; the drone furthest from both is the spare.
    let more_drones = Costs::squared_distances(&goals, &drones).unwrap();
    let h = hungarian(&more_drones);
    assert_eq!(h.goal_of, vec![Some(0), None, Some(1)]);
    let (a, s) = auction(&more_drones, Schedule::plain(1e-4), &mut PerfectExchange::new(3), 2, 10_000);
    assert!(s.converged && a.is_complete(2), "{s:?}");
    assert_eq!(a.goal_of, h.goal_of);
}

#[test]
fn bad_costs_are_typed_errors() {
    assert_eq!(Costs::new(0, 3, vec![]), Err(AssignError::Empty { drones: 0, goals: 3 }));
    assert!(matches!(Costs::new(1, 2, vec![1.0, f64::NAN]), Err(AssignError::BadCost { drone: 0, goal: 1, .. })));
    assert!(matches!(Costs::new(1, 1, vec![-1.0]), Err(AssignError::BadCost { .. })));
    assert!(Costs::squared_distances(&[Vec3::new(f64::INFINITY, 0.0, 0.0)], &[Vec3::zeros()]).is_err());
}

#[test]
fn a_delayed_lossy_auction_reaches_the_optimum_of_a_grid_reversal() {
    let starts = grid(25, 0.6, 1.0);
    let goals: Vec<Vec3> = starts.iter().rev().map(|p| p + Vec3::new(0.3, 0.0, 0.0)).collect();
    let costs = Costs::squared_distances(&starts, &goals).unwrap();
    let best = hungarian(&costs);
    for (delay, loss) in [(0, 0.0), (2, 0.0), (1, 0.3), (3, 0.3)] {
        let mut ex =
            LossyExchange { delay, loss, pending: Default::default(), latest: vec![vec![None; 25]; 25], messages: 0 };
        let eps = 1e-4;
        let (a, s) = auction(&costs, Schedule::for_costs(&costs, eps, delay), &mut ex, delay + 2, 100_000);
        assert!(s.converged && a.is_complete(25), "delay {delay} loss {loss}: {s:?}");
        assert!(
            a.cost_m2 <= best.cost_m2 + 25.0 * eps + 1e-9,
            "delay {delay} loss {loss}: {} vs {}",
            a.cost_m2,
            best.cost_m2
        );
        assert_eq!(s.messages, s.rounds * 25 * 24);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn hungarian_is_optimal_and_the_auction_within_n_epsilon(
        n in 1usize..6, m in 1usize..6, seed in proptest::collection::vec(0.0f64..25.0, 36)
    ) {
        let costs = Costs::new(n, m, seed[..n * m].to_vec()).unwrap();
        let opt = brute_force(&costs);
        let h = hungarian(&costs);
        prop_assert!(h.is_complete(m));
        prop_assert!((h.cost_m2 - opt).abs() < 1e-5, "hungarian {} vs {}", h.cost_m2, opt);
        let eps = 1e-3;
        for schedule in [Schedule::plain(eps), Schedule::for_costs(&costs, eps, 0)] {
            let (a, s) = auction(&costs, schedule, &mut PerfectExchange::new(n), 2, 1_000_000);
            prop_assert!(s.converged && a.is_complete(m), "{:?}", s);
            prop_assert!(a.cost_m2 <= opt + n as f64 * eps + 1e-9, "auction {} vs {} ({:?})", a.cost_m2, opt, schedule);
        }
    }
}
