//! Flight metrics, one implementation for `skein sim`, `skein bench` and `skein report`.
//!
//! [`FlightMetrics`] is fed trajectory samples (ground truth in SITL, mocap in the lab) and
//! controller step times, and produces the [`Summary`] printed and written as JSON.

use serde::{Deserialize, Serialize};
use skein_types::{Vec3, ellipsoidal_distance, ns_to_s};

/// What the metrics compare against.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsConfig {
    /// Goal of each drone (m).
    pub goals_world: Vec<Vec3>,
    /// Safety distance (m): closer pairs are collisions.
    pub r_min_m: f64,
    /// Ellipsoid z scale of the collision metric (1 = sphere).
    pub z_scale: f64,
    /// A drone has reached its goal within this distance (m) ...
    pub goal_tol_m: f64,
    /// ... and below this speed (m/s).
    pub goal_vel_tol_mps: f64,
    /// Workspace lower corner (m).
    pub workspace_min: Vec3,
    /// Workspace upper corner (m).
    pub workspace_max: Vec3,
}

/// QP (controller step) timing statistics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QpStats {
    /// Number of controller steps.
    pub count: u64,
    /// Median time (us).
    pub median_us: f64,
    /// 99th percentile (us).
    pub p99_us: f64,
    /// Largest (us).
    pub max_us: f64,
}

impl QpStats {
    /// Statistics of a set of durations (us); nearest-rank percentiles.
    pub fn from_samples(samples_us: &[f64]) -> Self {
        let mut v: Vec<f64> = samples_us.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        Self {
            count: v.len() as u64,
            median_us: percentile(&v, 50.0),
            p99_us: percentile(&v, 99.0),
            max_us: v.last().copied().unwrap_or(0.0),
        }
    }
}

/// Nearest-rank percentile of sorted values (0 for an empty set).
pub fn percentile(sorted: &[f64], pct: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((pct / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// The flight summary (`skein sim --summary-json`); field names are a stable interface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Number of drones.
    pub agents: usize,
    /// Drones within tolerance of their goal (and slow) at the end.
    pub reached: usize,
    /// When the last drone reached its goal for good (s); null if not all did.
    pub transition_time_s: Option<f64>,
    /// Smallest centre-to-centre distance between any two drones over the flight (m).
    pub min_distance_m: f64,
    /// Pairs that came closer than r_min (collision metric, ellipsoidal if configured).
    pub collisions: usize,
    /// Controller step timing.
    pub qp: QpStats,
    /// Flight duration (simulated or wall-clock) (s).
    pub sim_time_s: f64,
    /// Wall-clock time the run took (s).
    pub wall_time_s: f64,
}

/// Accumulates metrics over a flight.
#[derive(Debug, Clone)]
pub struct FlightMetrics {
    cfg: MetricsConfig,
    t0_ns: Option<u64>,
    last_ns: u64,
    min_distance_m: f64,
    min_scaled_m: f64,
    collided: Vec<bool>,
    /// Per drone, the intervals it spent at its goal: (from, until), the last maybe open.
    at_goal: Vec<Vec<(u64, Option<u64>)>>,
    mission_end_ns: Option<u64>,
    outside_workspace: Vec<bool>,
    samples: u64,
    /// Per drone, the path flown so far (m) and where it was last.
    path_m: Vec<(f64, Option<Vec3>)>,
    /// Drones taken out of the mission, whose goals others took: not judged on arrival.
    released: Vec<bool>,
}

impl FlightMetrics {
    /// Metrics for `cfg.goals_world.len()` drones.
    pub fn new(cfg: MetricsConfig) -> Self {
        let n = cfg.goals_world.len();
        Self {
            t0_ns: None,
            last_ns: 0,
            min_distance_m: f64::INFINITY,
            min_scaled_m: f64::INFINITY,
            collided: vec![false; n * n.saturating_sub(1) / 2],
            at_goal: vec![Vec::new(); n],
            mission_end_ns: None,
            outside_workspace: vec![false; n],
            samples: 0,
            path_m: vec![(0.0, None); n],
            released: vec![false; n],
            cfg,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &MetricsConfig {
        &self.cfg
    }

    /// Add one sample of every drone's position and velocity at `t_ns`.
    pub fn observe(&mut self, t_ns: u64, pos_world: &[Vec3], vel_world: &[Vec3]) {
        self.observe_flying(t_ns, pos_world, vel_world, &[]);
    }

    /// [`observe`](Self::observe), with separation judged only between drones whose motors run
    /// (`flying[i]`; empty = all): a drone whose motors were cut falls where it falls, and that
    /// is reported as its crash, not as a separation the controller failed to keep.
    pub fn observe_flying(&mut self, t_ns: u64, pos_world: &[Vec3], vel_world: &[Vec3], flying: &[bool]) {
        let n = self.cfg.goals_world.len();
        let is_flying = |i: usize| flying.get(i).copied().unwrap_or(true);
        debug_assert!(pos_world.len() == n && vel_world.len() == n);
        self.t0_ns.get_or_insert(t_ns);
        self.last_ns = t_ns;
        self.samples += 1;
        // Sweep along x: a pair further apart in x than the closest distances so far and
        // r_min changes neither (both metrics are at least |dx|), so it is not looked at.
        let mut by_x: Vec<usize> = (0..n).filter(|&i| is_flying(i)).collect();
        by_x.sort_unstable_by(|&a, &b| pos_world[a].x.total_cmp(&pos_world[b].x));
        for (k, &a) in by_x.iter().enumerate() {
            for &b in &by_x[k + 1..] {
                let reach = self.min_distance_m.max(self.min_scaled_m).max(self.cfg.r_min_m);
                if pos_world[b].x - pos_world[a].x >= reach {
                    break;
                }
                let d = pos_world[a] - pos_world[b];
                let dist = d.norm();
                let scaled = ellipsoidal_distance(&d, self.cfg.z_scale);
                self.min_distance_m = self.min_distance_m.min(dist);
                self.min_scaled_m = self.min_scaled_m.min(scaled);
                let (i, j) = (a.min(b), a.max(b));
                self.collided[i * n - i * (i + 1) / 2 + (j - i - 1)] |= scaled < self.cfg.r_min_m;
            }
        }
        for i in 0..n {
            let at_goal = (pos_world[i] - self.cfg.goals_world[i]).norm() < self.cfg.goal_tol_m
                && vel_world[i].norm() < self.cfg.goal_vel_tol_mps;
            let visits = &mut self.at_goal[i];
            match visits.last_mut() {
                Some((_, until @ None)) if !at_goal => *until = Some(t_ns),
                Some((_, None)) => {}
                _ if at_goal => visits.push((t_ns, None)),
                _ => {}
            }
            let p = pos_world[i];
            let (len, last) = &mut self.path_m[i];
            *len += last.map_or(0.0, |q| (p - q).norm());
            *last = Some(p);
            let inside = (0..3).all(|d| p[d] >= self.cfg.workspace_min[d] && p[d] <= self.cfg.workspace_max[d]);
            self.outside_workspace[i] |= !inside;
        }
    }

    /// Drone `i` flies to `goal_world` from now on (a goal re-assigned in flight): its arrival
    /// is judged against the new goal, its earlier stays at the old one forgotten. `None`: it
    /// was taken out of the mission and its goal given to others; it is no longer judged on
    /// arrival (nor counted among the drones that must arrive).
    pub fn set_goal(&mut self, i: usize, goal_world: Option<Vec3>) {
        let (Some(g), Some(visits), Some(out)) =
            (self.cfg.goals_world.get_mut(i), self.at_goal.get_mut(i), self.released.get_mut(i))
        else {
            return;
        };
        match goal_world {
            Some(goal) => {
                *g = goal;
                visits.clear();
                *out = false;
            }
            None => *out = true,
        }
    }

    /// Drones still judged on arrival.
    pub fn judged(&self) -> usize {
        self.released.iter().filter(|r| !**r).count()
    }

    /// Measure the transition time from `t0_ns` (the flight's first round) instead of the first
    /// sample: a flight may hover before it starts (e.g. while PX4 vehicles engage offboard).
    pub fn set_start_ns(&mut self, t0_ns: u64) {
        self.t0_ns = Some(t0_ns);
    }

    /// Judge arrival at `t_ns`, the end of the mission, instead of at the last sample: a
    /// flight that lands afterwards ends with every drone on the floor below its goal.
    pub fn set_mission_end_ns(&mut self, t_ns: u64) {
        self.mission_end_ns = Some(t_ns);
    }

    /// When drone `i`'s stay at its goal that covers the judging instant began.
    fn arrived_ns(&self, i: usize) -> Option<u64> {
        let at = self.mission_end_ns.unwrap_or(self.last_ns);
        let covers = |&&(from, until): &&(u64, Option<u64>)| from <= at && until.is_none_or(|u| u > at);
        self.at_goal[i].iter().rev().find(covers).map(|v| v.0)
    }

    /// Number of samples observed.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Drones at their goal at the end (of the mission, if set; else of the samples).
    pub fn reached(&self) -> usize {
        (0..self.at_goal.len()).filter(|&i| !self.released[i] && self.arrived_ns(i).is_some()).count()
    }

    /// Time (s, from the start) at which the last drone reached its goal for good.
    pub fn transition_time_s(&self) -> Option<f64> {
        let t0 = self.t0_ns?;
        let mut latest = 0;
        for i in (0..self.at_goal.len()).filter(|&i| !self.released[i]) {
            latest = latest.max(self.arrived_ns(i)?);
        }
        Some(ns_to_s(latest.saturating_sub(t0)))
    }

    /// Length of the path every drone flew, summed over the drones (m).
    pub fn total_distance_m(&self) -> f64 {
        self.path_m.iter().map(|p| p.0).sum()
    }

    /// Smallest Euclidean distance between two drones (m).
    pub fn min_distance_m(&self) -> f64 {
        self.min_distance_m
    }

    /// Smallest distance under the collision metric (m).
    pub fn min_scaled_distance_m(&self) -> f64 {
        self.min_scaled_m
    }

    /// Pairs that came closer than r_min.
    pub fn collisions(&self) -> usize {
        self.collided.iter().filter(|c| **c).count()
    }

    /// Drones that left the workspace at some point.
    pub fn workspace_violations(&self) -> usize {
        self.outside_workspace.iter().filter(|c| **c).count()
    }

    /// Time covered by the samples (s).
    pub fn duration_s(&self) -> f64 {
        self.t0_ns.map_or(0.0, |t0| ns_to_s(self.last_ns.saturating_sub(t0)))
    }

    /// The summary, with controller step times `step_us` and the run's wall time.
    pub fn summary(&self, step_us: &[f64], wall_time_s: f64) -> Summary {
        Summary {
            agents: self.judged(),
            reached: self.reached(),
            transition_time_s: self.transition_time_s(),
            min_distance_m: if self.min_distance_m.is_finite() { self.min_distance_m } else { 0.0 },
            collisions: self.collisions(),
            qp: QpStats::from_samples(step_us),
            sim_time_s: self.duration_s(),
            wall_time_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(goals: Vec<Vec3>) -> MetricsConfig {
        MetricsConfig {
            goals_world: goals,
            r_min_m: 0.2,
            z_scale: 2.0,
            goal_tol_m: 0.05,
            goal_vel_tol_mps: 0.05,
            workspace_min: Vec3::new(-1.0, -1.0, 0.0),
            workspace_max: Vec3::new(1.0, 1.0, 2.0),
        }
    }

    #[test]
    fn counts_collisions_per_pair_with_the_ellipsoid() {
        let mut m = FlightMetrics::new(cfg(vec![Vec3::zeros(); 3]));
        let z = [Vec3::zeros(); 3];
        // 0-1 vertically 0.3 apart: Euclidean 0.3 > r_min but scaled 0.15 < r_min.
        let p = [Vec3::new(0.0, 0.0, 0.5), Vec3::new(0.0, 0.0, 0.8), Vec3::new(0.9, 0.0, 0.5)];
        m.observe(0, &p, &z);
        m.observe(1, &p, &z);
        assert_eq!(m.collisions(), 1);
        assert!((m.min_distance_m() - 0.3).abs() < 1e-12);
        assert!((m.min_scaled_distance_m() - 0.15).abs() < 1e-12);
    }

    #[test]
    fn a_drone_whose_motors_are_cut_is_out_of_the_separation() {
        let mut m = FlightMetrics::new(cfg(vec![Vec3::zeros(); 3]));
        let z = [Vec3::zeros(); 3];
        let p = [Vec3::new(0.0, 0.0, 0.5), Vec3::new(0.05, 0.0, 0.5), Vec3::new(0.5, 0.0, 0.5)];
        m.observe_flying(0, &p, &z, &[true, false, true]);
        assert_eq!((m.collisions(), m.min_distance_m()), (0, 0.5));
        m.observe_flying(1, &p, &z, &[true, true, true]);
        assert_eq!(m.collisions(), 1);
        m.observe(2, &[p[0] + Vec3::new(0.0, 0.0, 0.5), p[1], p[2] - Vec3::new(0.3, 0.0, 0.0)], &z);
        assert!((m.total_distance_m() - 0.8).abs() < 1e-12, "paths add up");
    }

    #[test]
    fn the_sweep_finds_the_closest_pairs_and_every_collision_a_full_scan_finds() {
        // 60 drones drifting on a pseudo-random walk in a 3 m box, some pairs meeting.
        let n = 60;
        let mut m = FlightMetrics::new(cfg(vec![Vec3::zeros(); n]));
        let z = vec![Vec3::zeros(); n];
        let (mut min_d, mut min_s) = (f64::INFINITY, f64::INFINITY);
        let mut collided = std::collections::BTreeSet::new();
        let mut seed = 7_u64;
        let mut unit = || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pos: Vec<Vec3> = (0..n).map(|_| Vec3::new(3.0 * unit(), 3.0 * unit(), 2.0 * unit())).collect();
        for t in 0..40 {
            for p in &mut pos {
                *p += Vec3::new(unit() - 0.5, unit() - 0.5, unit() - 0.5) * 0.2;
            }
            m.observe(t, &pos, &z);
            for i in 0..n {
                for j in i + 1..n {
                    let d = pos[i] - pos[j];
                    min_d = min_d.min(d.norm());
                    let scaled = ellipsoidal_distance(&d, 2.0);
                    min_s = min_s.min(scaled);
                    if scaled < 0.2 {
                        collided.insert((i, j));
                    }
                }
            }
        }
        assert!(!collided.is_empty(), "the walk should bring some pairs within r_min");
        assert_eq!((m.min_distance_m(), m.min_scaled_distance_m()), (min_d, min_s));
        assert_eq!(m.collisions(), collided.len());
    }

    #[test]
    fn transition_time_is_the_last_entry_that_lasted() {
        let g = vec![Vec3::new(0.5, 0.0, 1.0), Vec3::new(-0.5, 0.0, 1.0)];
        let mut m = FlightMetrics::new(cfg(g.clone()));
        let z = [Vec3::zeros(); 2];
        m.observe(0, &[Vec3::zeros(), Vec3::new(0.0, 0.5, 1.0)], &z);
        m.observe(1_000_000_000, &[g[0], Vec3::new(0.0, 0.5, 1.0)], &z);
        assert_eq!(m.transition_time_s(), None);
        m.observe(2_000_000_000, &[Vec3::zeros(), g[1]], &z); // drone 0 leaves again
        m.observe(3_000_000_000, &[g[0], g[1]], &z);
        m.observe(4_000_000_000, &[g[0], g[1]], &z);
        assert_eq!(m.transition_time_s(), Some(3.0));
        assert_eq!(m.reached(), 2);
        assert_eq!(m.workspace_violations(), 0);
        // The swarm lands afterwards: arrival is judged at the end of the mission.
        m.observe(5_000_000_000, &[g[0] - Vec3::new(0.0, 0.0, 1.0), g[1] - Vec3::new(0.0, 0.0, 1.0)], &z);
        assert_eq!(m.reached(), 0);
        m.set_mission_end_ns(4_000_000_000);
        assert_eq!((m.reached(), m.transition_time_s()), (2, Some(3.0)));
        m.set_mission_end_ns(2_500_000_000);
        assert_eq!((m.reached(), m.transition_time_s()), (1, None));
    }

    #[test]
    fn percentiles_use_nearest_rank() {
        let s = QpStats::from_samples(&[5.0, 1.0, 3.0, 2.0, 4.0]);
        assert_eq!((s.count, s.median_us, s.p99_us, s.max_us), (5, 3.0, 5.0, 5.0));
        assert_eq!(QpStats::from_samples(&[]).count, 0);
    }

    #[test]
    fn summary_serialises_with_the_documented_field_names() {
        let m = FlightMetrics::new(cfg(vec![Vec3::zeros(); 2]));
        let json = serde_json::to_string(&m.summary(&[1.0], 0.5)).unwrap();
        let keys = [
            "agents",
            "reached",
            "transition_time_s",
            "min_distance_m",
            "collisions",
            "qp",
            "sim_time_s",
            "wall_time_s",
        ];
        let mut at = 0;
        for k in keys {
            let pos = json.find(&format!("\"{k}\"")).unwrap();
            assert!(pos >= at, "{k} out of order in {json}");
            at = pos;
        }
        assert!(json.contains("\"count\":1") && json.contains("\"median_us\"") && json.contains("\"p99_us\""));
    }
}
