//! Which plans each drone's round is given: every plan its bus delivered, or, when the
//! swarm shares synchronously without loss, only its neighbourhood's, found through a
//! spatial grid (`skein_mpc::NeighbourGrid`), so that a round's cost per drone stays flat
//! as the swarm grows. The controller ignores every plan outside its neighbourhood itself
//! (`skein_mpc::in_neighbourhood`), so the grid changes no plan; the grid's query covers
//! what the controller may take as its own track (the plan it holds, or a constant-velocity
//! track from its estimate when it drifted off it).

use std::sync::Arc;

use skein_mpc::{NeighbourGrid, Plan, neighbourhood_radius_m, reach_box};
use skein_types::{DroneId, State};

use super::Swarm;

/// The grid of the plans every drone holds, and the radius to query it with.
pub(super) struct Neighbourhoods {
    grid: NeighbourGrid,
    radius_m: f64,
}

impl Swarm {
    /// The grid for a round at `t_ns`, or `None` when every drone is to get every plan:
    /// the bus delays or loses messages (drones then hold different plans of a neighbour;
    /// the robust controller also judges who it has heard), or controllers run elsewhere.
    pub(super) fn neighbourhoods(&self, t_ns: u64) -> Option<Neighbourhoods> {
        if self.remote.is_some() || self.cfg.bus.is_lossy_or_late() {
            return None;
        }
        if self.cfg.bus.robust_params(&self.cfg.mpc.robust).is_some() {
            return None;
        }
        let p = &self.cfg.mpc;
        let horizon_s = p.horizon_s();
        let held: Vec<Option<&Plan>> = (0..self.drones.len()).map(|j| self.bus.held_from(j)).collect();
        let extra =
            held.iter().flatten().filter_map(|plan| plan.intent().and_then(|i| i.obstacle_m)).fold(0.0, f64::max);
        let radius_m = neighbourhood_radius_m(p, extra);
        let boxes = held.iter().map(|plan| plan.map(|plan| reach_box(plan, t_ns, horizon_s))).collect();
        Some(Neighbourhoods { grid: NeighbourGrid::new(boxes, radius_m), radius_m })
    }

    /// The plans drone `i` is given in a round at `t_ns`, estimated at `measured`.
    pub(super) fn inbox(
        &self,
        i: usize,
        t_ns: u64,
        measured: &State,
        near: Option<&Neighbourhoods>,
    ) -> Vec<(DroneId, Arc<Plan>)> {
        let Some(near) = near else { return self.bus.inbox(i) };
        let horizon_s = self.cfg.mpc.horizon_s();
        let (pos, vel) = (measured.pos_world, measured.vel_world);
        let drifted = (pos.inf(&(pos + vel * horizon_s)), pos.sup(&(pos + vel * horizon_s)));
        let own = self.drones[i].ctrl_plan.as_deref().map_or(drifted, |plan| {
            let (lo, hi) = reach_box(plan, t_ns, horizon_s);
            (lo.inf(&drifted.0), hi.sup(&drifted.1))
        });
        let ids: Vec<usize> =
            near.grid.near(own, near.radius_m, self.cfg.mpc.z_scale).into_iter().filter(|&j| j != i).collect();
        self.bus.inbox_from(i, &ids)
    }
}
