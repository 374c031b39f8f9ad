//! Exact separation checks between two plans, for all time.
//!
//! Plans hold their end point after their end, so two plans are checked from a start time
//! to the later of their ends and are then known for ever. The (ellipsoidal) distance between
//! them changes at most at the sum `v` of their speed bounds, so a distance `d >= r` at one
//! instant proves at least `r` for the next `(d - r) / v` seconds: the check steps by exactly
//! that (sphere tracing) and certifies every instant, not only samples. It gives up, reporting
//! a conflict, where the plans come within `v * 0.1 ms` of `r` (0.2 mm at 2 m/s).

use skein_types::{Vec3, ellipsoidal_distance};

use crate::Plan;

/// Shortest step of [`separated`] (s): closer to `r` than `v` times this is a conflict.
const MIN_STEP_S: f64 = 1e-4;

/// The distance between two axis-aligned boxes in the metric `diag(1, 1, 1/z_scale)`.
pub fn box_distance((alo, ahi): (Vec3, Vec3), (blo, bhi): (Vec3, Vec3), z_scale: f64) -> f64 {
    let gap = |d: usize| (blo[d] - ahi[d]).max(alo[d] - bhi[d]).max(0.0);
    ellipsoidal_distance(&Vec3::new(gap(0), gap(1), gap(2)), z_scale)
}

/// True when plans `a` and `b` stay at least `r_m` apart (ellipsoidal metric) at every
/// instant from `from_ns` on (from the later start, when a plan starts after `from_ns`:
/// before its start, a plan is not flown).
pub fn separated(a: &Plan, b: &Plan, from_ns: u64, r_m: f64, z_scale: f64) -> bool {
    if box_distance(a.bounds_world(), b.bounds_world(), z_scale) >= r_m {
        return true;
    }
    let from = from_ns.max(a.t0_ns).max(b.t0_ns);
    let end = a.end_ns().max(b.end_ns()).max(from);
    let v = a.speed_bound(z_scale) + b.speed_bound(z_scale);
    if !v.is_finite() {
        return false;
    }
    let mut t = from;
    loop {
        let d = ellipsoidal_distance(&(a.position(t) - b.position(t)), z_scale);
        if t >= end {
            return d >= r_m;
        }
        // Certified up to r_m for the next (d - r_m) / v seconds.
        let step_s = if v > 0.0 { (d - r_m) / v } else { f64::INFINITY };
        if step_s < MIN_STEP_S {
            return false;
        }
        t = t.saturating_add((step_s * 1e9).min(1e18) as u64).min(end);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PlanSample;

    fn at_rest(p: Vec3) -> PlanSample {
        PlanSample { pos_world: p, vel_world: Vec3::zeros(), acc_world: Vec3::zeros() }
    }

    fn transfer(t0_ns: u64, from: Vec3, to: Vec3, s: f64) -> Plan {
        Plan::transfer(t0_ns, at_rest(from), to, s).unwrap()
    }

    /// The smallest distance on a 0.1 ms grid: the truth the check is held to.
    fn min_distance(a: &Plan, b: &Plan, from_ns: u64) -> f64 {
        let end = a.end_ns().max(b.end_ns());
        (from_ns..=end).step_by(100_000).map(|t| (a.position(t) - b.position(t)).norm()).fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn crossing_paths_are_caught_between_samples_and_parallel_ones_pass() {
        // Two drones crossing the same point 1 ms apart in time: no sample needs to land
        // on the crossing for the check to see it.
        let a = transfer(0, Vec3::new(-1.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 1.0), 2.0);
        let b = transfer(1_000_000, Vec3::new(0.0, -1.0, 1.0), Vec3::new(0.0, 1.0, 1.0), 2.0);
        assert!(min_distance(&a, &b, 0) < 0.01);
        assert!(!separated(&a, &b, 0, 0.25, 1.0));
        let c = transfer(0, Vec3::new(-1.0, 0.5, 1.0), Vec3::new(1.0, 0.5, 1.0), 2.0);
        assert!(separated(&a, &c, 0, 0.25, 1.0));
        assert!(!separated(&a, &c, 0, 0.55, 1.0));
    }

    #[test]
    fn a_pass_is_never_closer_than_r_and_a_plan_not_yet_started_is_ignored_before_its_start() {
        // Random-ish pairs: whenever the check passes, the fine-grid minimum is at least r.
        let mut passed = 0;
        for k in 0..200u64 {
            let f = |i: u64| ((k * 7919 + i * 104_729) % 1000) as f64 / 1000.0 * 2.0 - 1.0;
            let a = transfer(0, Vec3::new(f(1), f(2), 1.0), Vec3::new(f(3), f(4), 1.0), 1.0 + f(5).abs());
            let b = transfer(k * 1_000_000, Vec3::new(f(6), f(7), 1.0), Vec3::new(f(8), f(9), 1.0), 1.0);
            if separated(&a, &b, 0, 0.3, 1.0) {
                passed += 1;
                assert!(min_distance(&a, &b, b.t0_ns) >= 0.3, "pair {k}");
            }
        }
        assert!(passed > 20, "only {passed} pairs passed");
        // b sits on a's start until it starts, after a has left.
        let a = transfer(0, Vec3::new(0.0, 0.0, 1.0), Vec3::new(2.0, 0.0, 1.0), 1.0);
        let b = transfer(2_000_000_000, Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 1.0, 1.0), 1.0);
        assert!(separated(&a, &b, 0, 0.25, 1.0));
        let b_now = transfer(0, Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 1.0, 1.0), 1.0);
        assert!(!separated(&a, &b_now, 0, 0.25, 1.0));
    }

    #[test]
    fn the_z_scale_stretches_vertical_distance() {
        let a = transfer(0, Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, 1.0), 1.0);
        let b = transfer(0, Vec3::new(0.0, 0.0, 1.4), Vec3::new(0.0, 0.0, 1.4), 1.0);
        assert!(separated(&a, &b, 0, 0.3, 1.0));
        assert!(!separated(&a, &b, 0, 0.3, 2.0));
        let d = box_distance(a.bounds_world(), b.bounds_world(), 2.0);
        assert!((d - 0.2).abs() < 1e-9, "{d}");
    }
}
