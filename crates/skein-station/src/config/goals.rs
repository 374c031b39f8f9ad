//! `[mission] goals` given out to the drones at validation, so that every reader of the config
//! (the flight, its log, `report`, `replay`) sees the same goals.

use skein_assign::Method;
use skein_mpc::DmpcParams;
use skein_types::{Vec3, checks::Checks, ellipsoidal_distance};

use super::{BusConfig, DroneConfig, MissionConfig};
use crate::assign::{AssignmentOutcome, assign};

/// The auction's losses are drawn from this seed, not the flight's: `validate`, `sim --seed N`
/// and `replay` then agree on who flies where.
pub const AUCTION_SEED: u64 = 0x5EED_A55E;

/// Check `mission.goals` and give them out to `drones` (all `raw_count` of them valid): each
/// drone's `goal_world` becomes its goal, a spare's its start.
pub(super) fn assign_goals(
    mission: &MissionConfig,
    bus: &BusConfig,
    p: &DmpcParams,
    drones: &mut [DroneConfig],
    raw_count: usize,
    c: &mut Checks,
) -> Option<AssignmentOutcome> {
    if mission.assignment == Method::Fixed || mission.goals.is_empty() {
        return None;
    }
    let before = c.problems().len();
    let goals: Vec<Vec3> = mission.goals.iter().map(|g| Vec3::from(*g)).collect();
    for (j, g) in goals.iter().enumerate() {
        let key = format!("mission.goals[{j}]");
        if !(0..3).all(|a| g[a].is_finite() && g[a] >= p.workspace_min[a] && g[a] <= p.workspace_max[a]) {
            c.fail(&key, format!("({:.3}, {:.3}, {:.3}) is outside the workspace", g.x, g.y, g.z));
        }
        if let Some((k, d)) = goals[..j]
            .iter()
            .map(|o| ellipsoidal_distance(&(g - o), p.z_scale))
            .enumerate()
            .find(|(_, d)| *d < p.r_plan_m())
        {
            c.fail(&key, format!("only {d:.3} m from mission.goals[{k}] (needs {} m)", p.r_plan_m()));
        }
    }
    if c.problems().len() > before || drones.len() != raw_count || drones.is_empty() {
        return None;
    }
    let starts: Vec<Vec3> = drones.iter().map(|d| d.start_world).collect();
    let outcome = match assign(mission.assignment, &starts, &goals, mission.auction_epsilon_m2, *bus, AUCTION_SEED) {
        Ok(o) => o,
        Err(e) => {
            c.fail("mission.goals", e.to_string());
            return None;
        }
    };
    for (d, g) in drones.iter_mut().zip(&outcome.goal_of) {
        d.goal_world = g.map_or(d.start_world, |j| goals[j]);
    }
    spares_clear_of_goals(drones, &outcome, p, c);
    Some(outcome)
}

/// A spare hovers at its start: no other drone's goal may be within the planning radius of it.
fn spares_clear_of_goals(drones: &[DroneConfig], o: &AssignmentOutcome, p: &DmpcParams, c: &mut Checks) {
    for (i, d) in drones.iter().enumerate().filter(|(i, _)| o.goal_of[*i].is_none()) {
        for (_, other) in drones.iter().enumerate().filter(|(k, _)| *k != i && o.goal_of[*k].is_some()) {
            let dist = ellipsoidal_distance(&(d.start_world - other.goal_world), p.z_scale);
            if dist < p.r_plan_m() {
                let why = format!(
                    "a spare waits at its start, {dist:.3} m from {}'s goal (needs {} m)",
                    other.name,
                    p.r_plan_m()
                );
                c.fail(&format!("drones[{i}].start"), why);
            }
        }
    }
}
