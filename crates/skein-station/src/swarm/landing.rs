//! Where a landing touches down: below the drone, unless another drone is, or will be, on the
//! floor there (a drone that landed in place at another's goal, say); then the nearest free
//! spot round it.

use skein_supervisor::DroneState;
use skein_types::Vec3;

use super::Swarm;

/// Rings of candidate spots round a blocked one: this many radii ...
const RINGS: usize = 4;
/// ... and this many points on each.
const POINTS_PER_RING: usize = 12;

impl Swarm {
    /// The floor spots other drones hold or are heading for (x, y), seen from drone `i`.
    fn taken_spots(&self, i: usize, t_ns: u64) -> Vec<Vec3> {
        use DroneState as S;
        let mut out = Vec::new();
        for (j, d) in self.drones.iter().enumerate().filter(|(j, _)| *j != i) {
            let spot = match d.sup.state() {
                S::Landing | S::EmergencyLanding => d.maneuver.map(|m| m.target_world),
                S::Preflight | S::Armed | S::TakingOff | S::Landed | S::Stopped | S::Lost => {
                    Some(d.below(t_ns, self.mocap.estimate(j, t_ns).as_ref(), &self.lifecycle))
                }
                S::Flying | S::Holding => None,
            };
            out.extend(spot);
        }
        out
    }

    /// Where drone `i` should touch down if it lands at `t_ns`.
    pub(super) fn landing_spot(&self, i: usize, t_ns: u64) -> Vec3 {
        let below = self.drones[i].below(t_ns, self.mocap.estimate(i, t_ns).as_ref(), &self.lifecycle);
        let taken = self.taken_spots(i, t_ns);
        let clear = self.cfg.mpc.r_plan_m() + self.cfg.mpc.margin_m;
        let free = |p: &Vec3| taken.iter().all(|q| (p.xy() - q.xy()).norm() >= clear);
        if free(&below) {
            return below;
        }
        let (lo, hi) = (self.cfg.mpc.workspace_min, self.cfg.mpc.workspace_max);
        let inside = |p: &Vec3| p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y;
        (1..=RINGS)
            .flat_map(|k| {
                (0..POINTS_PER_RING).map(move |a| {
                    let angle = std::f64::consts::TAU * a as f64 / POINTS_PER_RING as f64;
                    below + Vec3::new(angle.cos(), angle.sin(), 0.0) * (clear * k as f64)
                })
            })
            .find(|p| inside(p) && free(p))
            .unwrap_or(below)
    }
}
