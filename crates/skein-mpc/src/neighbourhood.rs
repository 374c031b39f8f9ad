//! Which neighbours a drone's round looks at, and a spatial grid that finds them without
//! going through the whole swarm.
//!
//! A round uses a neighbour's plan only if it can come near the drone's own over the
//! horizon: the conflict check skips a neighbour whose track box lies
//! [`DmpcParams::r_detect_m`] (plus its obstacle extra) away, and the give-way rule looks at most
//! [`NEIGHBOURHOOD_MARGIN_M`] beyond that. [`crate::DmpcController::step`] drops every plan
//! outside that neighbourhood itself, so a runtime may leave them out, for instance through
//! a [`NeighbourGrid`], without changing a single plan: the cost of a drone's round then
//! stays flat as the swarm grows at a given density.

use skein_types::Vec3;

use crate::{DmpcParams, Plan, separation::box_distance};

/// How far beyond the conflict radius the neighbourhood reaches (m): the give-way rule sees
/// blocked neighbours this much further out.
pub const NEIGHBOURHOOD_MARGIN_M: f64 = 1.0;

/// A box (world frame, m) that holds what the conflict check sees of `plan` in a round at
/// `t_ns` with a horizon of `horizon_s`: its control-point hull (its hold included), grown by
/// how far its speed bound carries it past its end (the check goes on at constant velocity).
pub fn reach_box(plan: &Plan, t_ns: u64, horizon_s: f64) -> (Vec3, Vec3) {
    let (lo, hi) = plan.bounds_world();
    let offset_s = (t_ns as f64 - plan.t0_ns as f64) * 1e-9;
    let overrun_s = (horizon_s + offset_s - plan.duration_s()).max(0.0);
    let grow = Vec3::repeat(plan.speed_bound(1.0) * overrun_s);
    (lo - grow, hi + grow)
}

/// The box distance (ellipsoidal metric, m) within which a neighbour sharing a plan with
/// obstacle extra `extra_m` is in the neighbourhood.
pub fn neighbourhood_radius_m(p: &DmpcParams, extra_m: f64) -> f64 {
    p.r_detect_m() + extra_m.max(0.0) + NEIGHBOURHOOD_MARGIN_M
}

/// Whether a neighbour's `plan` is in the neighbourhood of a drone whose own track lies in
/// `own_box` (world, m), in a round at `t_ns`.
pub fn in_neighbourhood(p: &DmpcParams, own_box: (Vec3, Vec3), plan: &Plan, t_ns: u64) -> bool {
    let extra = plan.intent().and_then(|i| i.obstacle_m).unwrap_or(0.0);
    box_distance(own_box, reach_box(plan, t_ns, p.horizon_s()), p.z_scale) < neighbourhood_radius_m(p, extra)
}

/// Boxes in a uniform grid of cubic cells, each box listed in every cell it overlaps (a
/// box over more than [`MAX_CELLS_PER_BOX`] cells, such as a stale plan extrapolated far,
/// is kept aside and tested by every query).
#[derive(Debug, Clone)]
pub struct NeighbourGrid {
    cell_m: f64,
    boxes: Vec<Option<(Vec3, Vec3)>>,
    /// (cell, box index), sorted.
    cells: Vec<((i64, i64, i64), usize)>,
    large: Vec<usize>,
}

/// Boxes over more cells than this are tested by every query instead.
pub const MAX_CELLS_PER_BOX: i64 = 64;

type Cell = (i64, i64, i64);

impl NeighbourGrid {
    /// A grid of cells of side `cell_m` (m) holding `boxes` (world, m; `None`: nothing to
    /// find), found again by their index. Non-finite boxes are left out.
    pub fn new(mut boxes: Vec<Option<(Vec3, Vec3)>>, cell_m: f64) -> Self {
        let cell_m = if cell_m.is_finite() && cell_m > 0.0 { cell_m } else { 1.0 };
        let (mut cells, mut large) = (Vec::with_capacity(8 * boxes.len()), Vec::new());
        for (i, slot) in boxes.iter_mut().enumerate() {
            let Some(b) = slot.filter(|(lo, hi)| lo.iter().chain(hi.iter()).all(|v| v.is_finite())) else {
                *slot = None;
                continue;
            };
            let (a, z) = span(cell_m, b);
            if (z.0 - a.0 + 1) * (z.1 - a.1 + 1) * (z.2 - a.2 + 1) > MAX_CELLS_PER_BOX {
                large.push(i);
            } else {
                cells.extend(cells_of(a, z).map(|c| (c, i)));
            }
        }
        cells.sort_unstable();
        Self { cell_m, boxes, cells, large }
    }

    /// Indices of the boxes closer than `radius_m` (ellipsoidal box distance with `z_scale`)
    /// to `query`, ascending.
    pub fn near(&self, query: (Vec3, Vec3), radius_m: f64, z_scale: f64) -> Vec<usize> {
        let grow = Vec3::new(radius_m, radius_m, radius_m * z_scale);
        let reach = (query.0 - grow, query.1 + grow);
        let mut out: Vec<usize> = Vec::new();
        if !reach.0.iter().chain(reach.1.iter()).all(|v| v.is_finite()) {
            return out;
        }
        let close = |i: &usize| self.boxes[*i].is_some_and(|b| box_distance(query, b, z_scale) < radius_m);
        let (a, z) = span(self.cell_m, reach);
        if (z.0 - a.0 + 1).saturating_mul(z.1 - a.1 + 1).saturating_mul(z.2 - a.2 + 1) > self.boxes.len() as i64 {
            // A query over more cells than there are boxes: look at every box instead.
            return (0..self.boxes.len()).filter(close).collect();
        }
        for cell in cells_of(a, z) {
            let from = self.cells.partition_point(|(c, _)| *c < cell);
            let here = self.cells[from..].iter().take_while(|(c, _)| *c == cell).map(|(_, i)| *i);
            out.extend(here.filter(close));
        }
        out.extend(self.large.iter().copied().filter(close));
        out.sort_unstable();
        out.dedup();
        out
    }
}

/// The first and last cells a box overlaps, saturated far out (a box that large is kept
/// aside anyway).
fn span(cell_m: f64, (lo, hi): (Vec3, Vec3)) -> (Cell, Cell) {
    let at = |v: f64| (v / cell_m).floor().clamp(-1e12, 1e12) as i64;
    ((at(lo.x), at(lo.y), at(lo.z)), (at(hi.x), at(hi.y), at(hi.z)))
}

fn cells_of(a: Cell, z: Cell) -> impl Iterator<Item = Cell> {
    (a.0..=z.0).flat_map(move |x| (a.1..=z.1).flat_map(move |y| (a.2..=z.2).map(move |w| (x, y, w))))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64, z: f64) -> Option<(Vec3, Vec3)> {
        let p = Vec3::new(x, y, z);
        Some((p, p + Vec3::repeat(0.1)))
    }

    #[test]
    fn the_grid_finds_exactly_the_boxes_a_full_scan_finds() {
        // Boxes on a jittered lattice, queried with several radii and cell sizes.
        let boxes: Vec<_> = (0..400)
            .map(|i| {
                let f = i as f64;
                at((f * 0.37) % 7.0 - 3.0, (f * 0.61) % 5.0, (f * 0.23) % 3.0)
            })
            .chain([None])
            .collect();
        for cell in [0.5, 1.3, 4.0] {
            let grid = NeighbourGrid::new(boxes.clone(), cell);
            for (q, r) in [(0, 0.3), (17, 1.0), (250, 2.5)] {
                let query = boxes[q].unwrap();
                let scan: Vec<usize> =
                    (0..boxes.len()).filter(|&i| boxes[i].is_some_and(|b| box_distance(query, b, 2.0) < r)).collect();
                assert!(!scan.is_empty());
                assert_eq!(grid.near(query, r, 2.0), scan, "cell {cell} query {q} radius {r}");
            }
        }
    }

    #[test]
    fn a_box_over_many_cells_is_still_found() {
        let huge = (Vec3::new(-100.0, -100.0, 0.0), Vec3::new(100.0, 100.0, 3.0));
        let grid = NeighbourGrid::new(vec![at(50.0, 50.0, 1.0), Some(huge), at(0.0, 0.0, 1.0)], 1.0);
        assert_eq!(grid.near(at(0.0, 0.0, 1.0).unwrap(), 0.5, 2.0), vec![1, 2]);
        assert_eq!(grid.near(at(50.0, 50.0, 1.0).unwrap(), 0.5, 2.0), vec![0, 1]);
        assert_eq!(grid.near(huge, 0.5, 2.0), vec![0, 1, 2], "a huge query scans every box");
    }

    #[test]
    fn non_finite_boxes_are_never_found_and_never_panic() {
        let nan = Vec3::new(f64::NAN, 0.0, 0.0);
        let grid = NeighbourGrid::new(vec![Some((nan, nan)), at(0.0, 0.0, 1.0)], 1.0);
        assert_eq!(grid.near(at(0.0, 0.0, 1.0).unwrap(), 0.5, 2.0), vec![1]);
        assert!(grid.near((nan, nan), 0.5, 2.0).is_empty());
    }

    #[test]
    fn a_plan_past_its_end_reaches_as_far_as_its_speed_carries_it() {
        use skein_spline::{Knots, Spline3};
        // A 1 s plan at 1 m/s along x, seen 0.5 s after its start with a 1 s horizon.
        let k = Knots::clamped_uniform(3, 5, 1.0).unwrap();
        let xi = [0.0, 1.0 / 6.0, 0.5, 5.0 / 6.0, 1.0];
        let plan = Plan::from_spline(0, Spline3::new(k, xi.iter().map(|s| Vec3::new(*s, 0.0, 1.0)).collect()).unwrap())
            .unwrap();
        let (lo, hi) = reach_box(&plan, 500_000_000, 1.0);
        assert!((hi.x - 1.5).abs() < 1e-9 && (lo.x + 0.5).abs() < 1e-9, "{lo:?} {hi:?}");
        let p = DmpcParams::default();
        let far = ((Vec3::new(0.0, 3.0, 1.0)), Vec3::new(0.0, 3.0, 1.0));
        assert!(!in_neighbourhood(&p, far, &plan, 500_000_000));
        let near = ((Vec3::new(0.0, 1.0, 1.0)), Vec3::new(0.0, 1.0, 1.0));
        assert!(in_neighbourhood(&p, near, &plan, 500_000_000));
    }
}
