//! On-demand collision constraints (poster steps 1-2), with a continuous-time guarantee.
//!
//! For each neighbour, our previous plan and the neighbour's latest shared plan are compared
//! on a dense grid over the horizon. Only a neighbour predicted to come closer than
//! [`DmpcParams::r_detect_at_m`] (`r_plan + detect_margin`; growing over the horizon with
//! recursive feasibility, and then only on the pieces where it is that close) gets
//! constraints. The horizon is cut at every knot of the three
//! trajectories involved (our new plan, our previous plan, the neighbour's plan), so that on
//! each piece all are single polynomials. On each piece the two drones are split by a plane
//! that moves with the midpoint of their previous predictions, with normal `n` along their
//! current separation (turned by the right-hand-rule angle); each drone keeps every Bezier
//! control point of its new plan, relative to the midpoint's, at least `r_plan / 2` on its
//! own side. Both
//! drones compute the same plane from the same shared data (with opposite sign), so when
//! both meet their constraints the new plans are at least `r_plan` apart at every instant,
//! by the convex-hull property, however much each changes its plan. The current separation is
//! used for `n` because it is always well defined, whereas the predicted separation can
//! pass through zero when the previous plans overlap (and then points anywhere).
//! Rows share one slack variable per neighbour.
//!
//! A neighbour whose plan says it will not move aside ([`crate::Intent::obstacle_m`]: taking
//! off, landing, holding, lost) is an obstacle instead: the plane is anchored on its own
//! trajectory rather than on the midpoint, and we keep the whole `r_plan + obstacle_m` on
//! our side, so the same convex-hull argument holds with the neighbour's plan fixed.

use skein_spline::{BezierRow, BezierWindow, SplineError};
use skein_types::{DroneId, Vec3, ellipsoidal_distance};

use crate::{DmpcParams, Neighbour, Plan, feasible::PieceHull, horizon::Horizon, separation::box_distance};

/// One linear collision row: `sum_l e_l (w . P_l) + slack >= rhs`.
#[derive(Debug, Clone)]
pub(crate) struct CollisionRow {
    /// Bezier extraction coefficients `e_l` over our control points (a row of a piece's map).
    pub e: BezierRow,
    /// Scaled plane normal `diag(1, 1, 1/z_scale) n`.
    pub w: Vec3,
    /// `r_plan / 2 + w . M_m`, `M_m` the matching Bezier point of the midpoint.
    pub rhs: f64,
    /// True for pieces starting within `slack_near_s`: they share the near-term slack.
    pub near: bool,
}

/// The constraints against one neighbour in conflict.
#[derive(Debug, Clone)]
pub(crate) struct Conflict {
    /// The neighbour.
    pub id: DroneId,
    /// Smallest predicted (ellipsoidal) distance found by the check (m).
    pub predicted_min_m: f64,
    /// Rows, all sharing one slack variable.
    pub rows: Vec<CollisionRow>,
}

/// Samples per round step for the dense conflict check.
const CHECK_SAMPLES_PER_STEP: usize = 10;
/// The coarse pass of the check takes every `COARSE_STRIDE`-th sample (the last one too: it
/// divides [`CHECK_SAMPLES_PER_STEP`]).
const COARSE_STRIDE: usize = 5;
const _: () = assert!(CHECK_SAMPLES_PER_STEP.is_multiple_of(COARSE_STRIDE));
/// Every sample is at most this many samples from a coarse one.
const COARSE_REACH: usize = COARSE_STRIDE / 2;

/// A trajectory known over the horizon, as a function of local time `s` from the round.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Track<'a> {
    /// A shared plan; `offset_s` = round time minus plan start (s); `end` its position and
    /// velocity just before its end, which it goes on with.
    Plan { plan: &'a Plan, offset_s: f64, end: (Vec3, Vec3) },
    /// Constant-velocity extrapolation of a state (no plan yet).
    ConstVel { pos_world: Vec3, vel_world: Vec3 },
}

impl Track<'_> {
    /// A plan seen from a round at `t_ns`.
    pub fn of_plan(plan: &Plan, t_ns: u64) -> Track<'_> {
        let e = plan.sample_local(plan.duration_s() - 1e-9);
        Track::Plan { plan, offset_s: (t_ns as f64 - plan.t0_ns as f64) * 1e-9, end: (e.pos_world, e.vel_world) }
    }

    /// Position at local time `s` (s). Past the end of a plan the trajectory goes on at the
    /// plan's final velocity: a neighbour still moving when its horizon ends is assumed to
    /// keep moving, not to stop dead.
    pub fn position(&self, s: f64) -> Vec3 {
        self.position_from(s, &mut { usize::MAX })
    }

    /// [`Self::position`] with a piece hint: faster along ascending times (a grid).
    pub fn position_from(&self, s: f64, hint: &mut usize) -> Vec3 {
        match self {
            Track::Plan { plan, offset_s, end: (end_pos, end_vel) } => {
                let local = s + offset_s;
                let end = plan.duration_s();
                if local > end { end_pos + end_vel * (local - end) } else { plan.position_local_from(local, hint) }
            }
            Track::ConstVel { pos_world, vel_world } => pos_world + vel_world * s,
        }
    }

    /// An upper bound on the speed (ellipsoid-scaled metric, m/s) over the whole track.
    pub(crate) fn speed_bound(&self, z_scale: f64) -> f64 {
        match self {
            // Before its start a plan holds; past its end it goes on at its end velocity,
            // which lies in the velocity hull too.
            Track::Plan { plan, .. } => plan.speed_bound(z_scale),
            Track::ConstVel { vel_world, .. } => ellipsoidal_distance(vel_world, z_scale),
        }
    }

    /// A box (world frame) holding the track over local times `[0, t_end]`: the plan's
    /// control-point hull (its hold included) and its extrapolation past the end.
    pub(crate) fn bounds(&self, t_end: f64) -> (Vec3, Vec3) {
        let (lo, hi, tail) = match self {
            Track::Plan { plan, offset_s, .. } => {
                let (lo, hi) = plan.bounds_world();
                (lo, hi, (t_end + offset_s > plan.duration_s()).then(|| self.position(t_end)))
            }
            Track::ConstVel { pos_world, .. } => (*pos_world, *pos_world, Some(self.position(t_end))),
        };
        tail.map_or((lo, hi), |e| (lo.inf(&e), hi.sup(&e)))
    }

    /// Local times where the trajectory changes polynomial piece.
    fn breakpoints(&self) -> Vec<f64> {
        match self {
            Track::Plan { plan, offset_s, .. } => plan.breakpoints_s().iter().map(|b| b - offset_s).collect(),
            Track::ConstVel { .. } => Vec::new(),
        }
    }
}

/// Find the neighbours in conflict with `own_prev` (our previous plan) and build their
/// constraint rows for a round at `t_ns`.
pub(crate) fn conflicts(
    h: &Horizon,
    p: &DmpcParams,
    me: DroneId,
    t_ns: u64,
    own_prev: &Track<'_>,
    neighbours: &[Neighbour<'_>],
) -> Result<Vec<Conflict>, SplineError> {
    let t_end = p.horizon_s();
    let n_grid = CHECK_SAMPLES_PER_STEP * p.horizon_steps;
    let grid: Vec<f64> = (0..=n_grid).map(|i| t_end * i as f64 / n_grid as f64).collect();
    let r_detect = p.r_detect_m();
    // Relative positions change by at most 2 v_max T over the horizon.
    let reach = 2.0 * t_end * p.vel_max_mps.norm() * (1.0 / p.z_scale).max(1.0);
    let mut out = Vec::new();
    // Our previous plan on the grid, evaluated once for every neighbour that needs it.
    let mut own: Option<Vec<Vec3>> = None;
    let mut own_box = None;
    let mut own_speed = None;
    // Bezier extraction maps by piece: neighbours' plans share breakpoints (they start on
    // rounds), so most pieces repeat from one neighbour to the next.
    let mut maps: Vec<((u64, u64), BezierWindow)> = Vec::new();
    for nb in neighbours.iter().filter(|nb| nb.id != me) {
        let theirs = Track::of_plan(nb.plan, t_ns);
        let obstacle = nb.plan.intent().and_then(|i| i.obstacle_m).map(|m| m.max(0.0));
        let extra = obstacle.unwrap_or(0.0);
        let r_detect = r_detect + extra;
        if ellipsoidal_distance(&(own_prev.position(0.0) - theirs.position(0.0)), p.z_scale) > r_detect + reach + 0.5 {
            continue;
        }
        // Every grid sample lies in the tracks' boxes: boxes r_detect apart cannot conflict.
        let own_box = own_box.get_or_insert_with(|| own_prev.bounds(t_end));
        if box_distance(*own_box, theirs.bounds(t_end), p.z_scale) >= r_detect {
            continue;
        }
        let own = own.get_or_insert_with(|| {
            let mut hint = 0;
            grid.iter().map(|&s| own_prev.position_from(s, &mut hint)).collect()
        });
        let own_speed = *own_speed.get_or_insert_with(|| own_prev.speed_bound(p.z_scale));
        // Recursive feasibility decides piece by piece, on Bezier hulls (samples alone cannot
        // rule a piece out there); otherwise on the grid, for the whole horizon.
        let rf = p.recursive_feasibility && obstacle.is_none();
        // On a quadratic or cubic piece of duration L (at most a round here), every Bezier
        // point of the pair's difference lies within (1 + 1/degree) L V of any point of the
        // curve there (V the pair's speed bound: the inner points lie L/degree V from the
        // ends), and the curve within half a sample of the grid: the coarse bound less both
        // bounds the hulls too. Sound, if loose; a tighter skip would need the pieces.
        let speed = own_speed + theirs.speed_bound(p.z_scale);
        let hull_reach = match (rf, p.degree) {
            (false, _) => Some(0.0),
            (true, 2 | 3) => Some(((1.0 + 1.0 / p.degree as f64) * p.h_s + 0.5 * (grid[1] - grid[0])) * speed),
            (true, _) => None,
        };
        let coarse = Coarse::of(&theirs, &grid, own, own_speed, p.z_scale);
        if hull_reach.is_some_and(|reach| coarse.lower_bound() - reach > r_detect + 1e-9) {
            continue;
        }
        // Beyond the skip only a conflict's closest approach matters (it is logged); the
        // recursively feasible mode judges pieces on hulls and logs the whole grid's.
        let predicted_min_m = match rf {
            true => grid_min(&theirs, &grid, own, 1, p.z_scale),
            false => coarse.grid_min_below(&theirs, &grid, own, r_detect, p.z_scale),
        };
        if !rf && predicted_min_m >= r_detect {
            continue;
        }
        let cuts = piece_bounds(h, t_end, theirs.breakpoints().into_iter().chain(own_prev.breakpoints()));
        let hulls: Option<Vec<PieceHull>> =
            rf.then(|| cuts.windows(2).map(|c| PieceHull::of(h, p, (c[0], c[1]), (own_prev, &theirs))).collect());
        let need: Vec<bool> = match &hulls {
            Some(hulls) => hulls.iter().zip(cuts.windows(2)).map(|(hull, c)| hull.needs_rows(p, c[1])).collect(),
            None => vec![true; cuts.len().saturating_sub(1)],
        };
        if !need.contains(&true) {
            continue;
        }
        let pair = Pair { ids: (me, nb.id), own: own_prev, theirs: &theirs, obstacle };
        let rows = pair_rows(h, p, &pair, (&cuts, &need, hulls.as_deref()), &mut maps)?;
        out.push(Conflict { id: nb.id, predicted_min_m, rows });
    }
    Ok(out)
}

/// A drone and a neighbour in conflict, as their rows see them.
struct Pair<'a> {
    /// Our id and the neighbour's.
    ids: (DroneId, DroneId),
    /// Our previous plan and the neighbour's latest.
    own: &'a Track<'a>,
    theirs: &'a Track<'a>,
    /// The neighbour's obstacle extra (m), if it will not move aside.
    obstacle: Option<f64>,
}

/// The rows against `pair` on the pieces between `cuts` that `need` them, with recursive
/// feasibility's `hulls` of those pieces if any; `maps` caches Bezier windows by piece.
fn pair_rows(
    h: &Horizon,
    p: &DmpcParams,
    pair: &Pair<'_>,
    (cuts, need, hulls): (&[f64], &[bool], Option<&[PieceHull]>),
    maps: &mut Vec<((u64, u64), BezierWindow)>,
) -> Result<Vec<CollisionRow>, SplineError> {
    let (own, theirs) = (pair.own, pair.theirs);
    let mut rows = Vec::with_capacity(cuts.len() * (p.degree + 1));
    // Cooperative: each keeps half of r_plan from the midpoint. Obstacle: we keep it all.
    let r_need = p.r_plan_m() + pair.obstacle.unwrap_or(0.0);
    let half = if pair.obstacle.is_some() { r_need } else { 0.5 * r_need };
    let mut sep = own.position(0.0) - theirs.position(0.0);
    let mut last_w = None;
    let cos_turn_max = p.normal_turn_max_deg.to_radians().cos();
    for (q, c) in cuts.windows(2).enumerate() {
        sep = piece_separation(p, (r_need, cos_turn_max), (c[0], c[1]), (own, theirs), sep);
        if !need[q] {
            last_w = None;
            continue;
        }
        let mut normal = separating_normal(p, r_need, pair.ids, sep);
        if let Some(hulls) = hulls {
            normal = hulls[q].feasible_normal(r_need, normal);
        }
        let w = Vec3::new(normal.x, normal.y, normal.z / p.z_scale);
        let key = (c[0].to_bits(), c[1].to_bits());
        let e = match maps.iter().position(|(k, _)| *k == key) {
            Some(i) => maps[i].1,
            None => {
                let e = h.bezier.window(&h.knots, c[0], c[1])?;
                maps.push((key, e));
                e
            }
        };
        let mid = match pair.obstacle {
            Some(_) => anchor_bezier(h, w, (c[0], c[1]), UNCLAMPED, |s| theirs.position(s)),
            None => {
                let range = anchor_range(p, w, half);
                let midpoint = |s| (own.position(s) + theirs.position(s)) * 0.5;
                anchor_bezier(h, w, (c[0], c[1]), range, midpoint)
            }
        };
        // Both curves are continuous, so with the same plane a piece's first Bezier
        // point repeats the previous piece's last one: skip it.
        let first = usize::from(q > 0 && last_w == Some(w));
        last_w = Some(w);
        let near = c[0] < p.slack_near_s - 1e-9;
        rows.extend((first..=p.degree).map(|m| CollisionRow { e: e.row(m), w, rhs: half + mid[m], near }));
    }
    Ok(rows)
}

/// The coarse pass of the check: the squared distance at every [`COARSE_STRIDE`]-th
/// sample, and how far any sample can lie below its nearest coarse one.
struct Coarse {
    sq: Vec<f64>,
    /// Every sample lies within [`COARSE_REACH`] samples of a coarse one, and the distance
    /// changes at most as fast as the two tracks' speed bounds together.
    drift: f64,
}

impl Coarse {
    /// The coarse pass of `theirs` against our samples `own` (`own_speed` our speed bound).
    fn of(theirs: &Track<'_>, grid: &[f64], own: &[Vec3], own_speed: f64, z_scale: f64) -> Self {
        let dt = match grid {
            [a, b, ..] => b - a,
            _ => 0.0,
        };
        let drift = COARSE_REACH as f64 * dt * (own_speed + theirs.speed_bound(z_scale));
        let (inv_z2, mut hint) = (1.0 / (z_scale * z_scale), 0);
        let sq = grid
            .iter()
            .zip(own)
            .step_by(COARSE_STRIDE)
            .map(|(&s, o)| {
                let d = o - theirs.position_from(s, &mut hint);
                d.x * d.x + d.y * d.y + d.z * d.z * inv_z2
            })
            .collect();
        Self { sq, drift }
    }

    /// A lower bound of [`grid_min`] over the whole grid.
    fn lower_bound(&self) -> f64 {
        self.sq.iter().copied().fold(f64::INFINITY, f64::min).sqrt() - self.drift
    }

    /// [`grid_min`] where that is below `r`, and at least `r` otherwise: the other samples
    /// are evaluated only near coarse ones whose bound lets them fall below `r`.
    fn grid_min_below(&self, theirs: &Track<'_>, grid: &[f64], own: &[Vec3], r: f64, z_scale: f64) -> f64 {
        let inv_z2 = 1.0 / (z_scale * z_scale);
        let (mut best, mut hint, mut next) = (f64::INFINITY, 0, 0);
        for (c, &sq) in self.sq.iter().enumerate() {
            best = best.min(sq);
            if sq.sqrt() - self.drift >= r {
                continue;
            }
            let i = c * COARSE_STRIDE;
            let to = (i + COARSE_REACH).min(grid.len() - 1);
            for k in i.saturating_sub(COARSE_REACH).max(next)..=to {
                let d = own[k] - theirs.position_from(grid[k], &mut hint);
                best = best.min(d.x * d.x + d.y * d.y + d.z * d.z * inv_z2);
            }
            next = to + 1;
        }
        best.sqrt()
    }
}

/// Smallest ellipsoidal distance between `theirs` and our samples `own` over every
/// `stride`-th point of `grid` (the last one included when `stride` divides the grid).
fn grid_min(theirs: &Track<'_>, grid: &[f64], own: &[Vec3], stride: usize, z_scale: f64) -> f64 {
    let inv_z2 = 1.0 / (z_scale * z_scale);
    let mut hint = 0;
    grid.iter()
        .zip(own)
        .step_by(stride)
        .map(|(&s, o)| {
            let d = o - theirs.position_from(s, &mut hint);
            d.x * d.x + d.y * d.y + d.z * d.z * inv_z2
        })
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

/// The separation (world frame, from them to us) whose direction gives a piece its plane
/// normal: the predicted separation at the middle of the piece, if the predictions are at
/// least `r` (the radius planned for) apart there and it turns by at most
/// `normal_turn_max_deg` (its cosine `cos_turn_max`) from the previous piece's (`prev`, the current separation for the
/// first piece); `prev` otherwise. Planes then follow the drones round each other over the
/// horizon, smoothly enough to be feasible, and never flip where predictions cross.
fn piece_separation(
    p: &DmpcParams,
    (r, cos_turn_max): (f64, f64),
    (a, b): (f64, f64),
    (own, theirs): (&Track<'_>, &Track<'_>),
    prev: Vec3,
) -> Vec3 {
    let t = 0.5 * (a + b);
    let d = own.position(t) - theirs.position(t);
    let scale = |v: Vec3| Vec3::new(v.x, v.y, v.z / p.z_scale);
    let (ds, ps) = (scale(d), scale(prev));
    let turn_ok = ds.dot(&ps) >= cos_turn_max * ds.norm() * ps.norm();
    if ds.norm() >= r && turn_ok { d } else { prev }
}

/// Sorted, de-duplicated cut points in `[0, t_end]`: our knots and the neighbour's.
fn piece_bounds(h: &Horizon, t_end: f64, theirs: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut cuts: Vec<f64> = h.knots.breakpoints();
    cuts.extend(theirs.filter(|&b| b > 0.0 && b < t_end));
    cuts.sort_by(f64::total_cmp);
    cuts.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    cuts
}

/// No clamping of an anchor (obstacles: their trajectory is what it is).
const UNCLAMPED: (f64, f64) = (f64::NEG_INFINITY, f64::INFINITY);

/// `w . M_m` for the Bezier points `M_m` of the anchor curve (the midpoint of the two
/// tracks, or an obstacle's own track) on `[a, b]` (a single polynomial there, as `[a, b]`
/// crosses no knot of either), its samples clamped into `[lo, hi]` (see [`anchor_range`]).
fn anchor_bezier(
    h: &Horizon,
    w: Vec3,
    span: (f64, f64),
    (lo, hi): (f64, f64),
    anchor: impl Fn(f64) -> Vec3,
) -> Vec<f64> {
    h.bezier_through(span, |s| w.dot(&anchor(s)).clamp(lo, hi))
}

/// Range of `w . M` that leaves both drones room inside the workspace (shrunk by its
/// margin): we need `w . x >= w . M + half` and the neighbour `w . x <= w . M - half` for
/// some `x` in the box. Without it the moving midpoint can push a drone at a wall into the
/// wall; the hard workspace box then wins and the collision row takes the slack. The range
/// is symmetric (the neighbour, with `-w`, gets the negated range), so both drones still
/// compute the same plane, and the clamped midpoint is still a single polynomial per piece
/// (the one through the clamped samples), so the continuous-time guarantee is unchanged.
fn anchor_range(p: &DmpcParams, w: Vec3, half: f64) -> (f64, f64) {
    let (mut sup, mut inf) = (0.0, 0.0);
    for d in 0..3 {
        let (lo, hi) = (p.workspace_min[d] + p.workspace_margin_m, p.workspace_max[d] - p.workspace_margin_m);
        sup += (w[d] * lo).max(w[d] * hi);
        inf += (w[d] * lo).min(w[d] * hi);
    }
    let (lo, hi) = (inf + half, sup - half);
    if lo <= hi { (lo, hi) } else { (f64::NEG_INFINITY, f64::INFINITY) }
}

/// Unit normal (scaled space) along the current separation `d_world` (from them to us),
/// turned about +z by the right-hand-rule angle. Antisymmetric: the neighbour gets `-n`.
///
/// The turn is reduced when the drones are close, so that `n . d >= r` (the radius planned
/// for) still holds where it holds for `d` itself: turning must never make the current state
/// infeasible.
fn separating_normal(p: &DmpcParams, r: f64, (me, them): (DroneId, DroneId), d_world: Vec3) -> Vec3 {
    let d = Vec3::new(d_world.x, d_world.y, d_world.z / p.z_scale);
    let dist = d.norm();
    let n = if dist > 1e-9 {
        d / dist
    } else {
        // Coincident drones: a fixed, antisymmetric choice so both agree.
        Vec3::new(if me < them { 1.0 } else { -1.0 }, 0.0, 0.0)
    };
    if p.right_hand_deg == 0.0 {
        return n;
    }
    // Turning about z by t changes n . d by the factor cos(t) only in the horizontal part.
    let horiz = (n.x * n.x + n.y * n.y).sqrt();
    let max_turn = if dist * horiz > 1e-9 {
        // n_t . d = dist (n_z^2 + horiz^2 cos t) >= r_plan
        let c_min = ((r / dist - n.z * n.z) / (horiz * horiz)).clamp(-1.0, 1.0);
        c_min.acos()
    } else {
        0.0
    };
    let turn = p.right_hand_deg.to_radians().clamp(-max_turn, max_turn);
    let (s, c) = turn.sin_cos();
    Vec3::new(c * n.x - s * n.y, s * n.x + c * n.y, n.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DmpcController, StepInput};
    use skein_spline::{Knots, Spline3};
    use skein_types::{State, s_to_ns};

    /// A plan moving at constant velocity: control points at the Greville abscissae.
    fn line(t0_ns: u64, p0: Vec3, v: Vec3) -> Plan {
        let k = Knots::clamped_uniform(3, 5, 1.0).unwrap();
        let xi = [0.0, 0.5 / 3.0, 0.5, 2.5 / 3.0, 1.0];
        Plan::from_spline(t0_ns, Spline3::new(k, xi.iter().map(|s| p0 + v * *s).collect()).unwrap()).unwrap()
    }

    #[test]
    fn anchor_range_is_antisymmetric_and_leaves_room_at_the_walls() {
        let p = DmpcParams::default();
        let w = Vec3::new(0.6, -0.8, 0.0);
        let (lo, hi) = anchor_range(&p, w, 0.125);
        let (nlo, nhi) = anchor_range(&p, -w, 0.125);
        assert!((lo + nhi).abs() < 1e-12 && (hi + nlo).abs() < 1e-12);
        // Along +x the shrunk box is [-1.97, 1.97]: the anchor keeps 0.125 m inside it.
        let (lo, hi) = anchor_range(&p, Vec3::x(), 0.125);
        assert!((lo + 1.845).abs() < 1e-12 && (hi - 1.845).abs() < 1e-12, "{lo} {hi}");
    }

    #[test]
    fn the_coarse_pass_never_overestimates_the_grid_minimum_and_finds_it_below_a_radius() {
        // The skip is safe if the coarse minimum less the drift bound is a lower bound of
        // the full grid's: random plans (fast, slow, offset, braking) against each other.
        let p = DmpcParams::default();
        let k = Knots::clamped_uniform(p.degree, p.n_ctrl, p.horizon_s()).unwrap();
        let mut seed = 7_u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let t_end = p.horizon_s();
        let n_grid = CHECK_SAMPLES_PER_STEP * p.horizon_steps;
        let grid: Vec<f64> = (0..=n_grid).map(|i| t_end * i as f64 / n_grid as f64).collect();
        let mut skips = 0;
        for case in 0..400 {
            let mut plan = || {
                let c0 = Vec3::new(rnd(), rnd(), 1.0 + 0.5 * rnd());
                if case % 7 == 0 {
                    return Plan::brake(0, c0, Vec3::new(rnd(), rnd(), rnd()) * 2.0, Vec3::repeat(4.0));
                }
                let ctrl = (0..p.n_ctrl).map(|_| c0 + Vec3::new(rnd(), rnd(), rnd()) * 0.6).collect();
                Plan::from_spline(s_to_ns(0.2 * (case % 3) as f64), Spline3::new(k.clone(), ctrl).unwrap()).unwrap()
            };
            let (a, b) = (plan(), plan());
            let t_ns = s_to_ns(0.4);
            let (own, theirs) = (Track::of_plan(&a, t_ns), Track::of_plan(&b, t_ns));
            let own_grid: Vec<Vec3> = grid.iter().map(|&s| own.position(s)).collect();
            let coarse = Coarse::of(&theirs, &grid, &own_grid, own.speed_bound(p.z_scale), p.z_scale);
            let (bound, fine) = (coarse.lower_bound(), grid_min(&theirs, &grid, &own_grid, 1, p.z_scale));
            assert!(bound <= fine + 1e-12, "case {case}: {bound} > {fine}");
            // The windowed fine pass finds the grid's minimum wherever it is below r.
            for r in [0.2, 0.5, 1.0, 2.0] {
                let below = coarse.grid_min_below(&theirs, &grid, &own_grid, r, p.z_scale);
                match fine < r {
                    true => assert_eq!(below, fine, "case {case}, r {r}"),
                    false => assert!(below >= r, "case {case}: {below} < {r} <= {fine}"),
                }
            }
            skips += usize::from(bound > 0.5);
        }
        assert!(skips > 40, "the coarse pass decides some cases: {skips}");
    }

    #[test]
    fn only_neighbours_predicted_close_get_constraints() {
        let p = DmpcParams::default();
        let h = Horizon::new(&p).unwrap();
        let own = Track::ConstVel { pos_world: Vec3::new(0.0, 0.0, 1.0), vel_world: Vec3::zeros() };
        let far = line(0, Vec3::new(1.5, 0.0, 1.0), Vec3::zeros());
        let coming = line(0, Vec3::new(1.5, 0.2, 1.0), Vec3::new(-1.5, 0.0, 0.0));
        let nbs = [Neighbour { id: DroneId(1), plan: &far }, Neighbour { id: DroneId(2), plan: &coming }];
        let c = conflicts(&h, &p, DroneId(0), 0, &own, &nbs).unwrap();
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].id, DroneId(2));
        assert!(c[0].predicted_min_m < 0.25);
        // Cut at our knot and the neighbour's (same times here): 2 pieces of 4 rows each
        // (the plane turns as the neighbour goes by, so no row is shared).
        assert_eq!(c[0].rows.len(), 8);
        assert!(c[0].rows[..4].iter().all(|r| r.near) && c[0].rows[4..].iter().all(|r| !r.near));
        assert_ne!(c[0].rows[0].w, c[0].rows[4].w);
    }

    #[test]
    fn recursively_feasible_radius_grows_over_the_horizon_and_rows_follow_it() {
        // The transition benchmark's cube: r_plan 0.38 m, z scale 2, 1 m/s, 0.5 m/s^2 per round.
        let rf = DmpcParams {
            recursive_feasibility: true,
            n_ctrl: 8,
            r_min_m: 0.35,
            margin_m: 0.03,
            detect_margin_m: 0.35,
            z_scale: 2.0,
            vel_max_mps: Vec3::repeat(1.0),
            acc_change_max_mps2: Vec3::repeat(0.5),
            ..DmpcParams::default()
        };
        // 0.38 + max(0.35, 1.5 * 0.5 * (1.0)^2) at the end; the floor early on.
        assert!((rf.r_detect_m() - (0.38 + 0.75)).abs() < 1e-12, "{}", rf.r_detect_m());
        assert!((rf.r_detect_at_m(0.0) - 0.73).abs() < 1e-12);
        let h = Horizon::new(&rf).unwrap();
        // Two drones at rest 1 m apart: beyond 0.73 m, within reach by the end of the horizon.
        let own = Track::ConstVel { pos_world: Vec3::new(0.0, 0.0, 1.0), vel_world: Vec3::zeros() };
        let other = line(0, Vec3::new(1.0, 0.0, 1.0), Vec3::zeros());
        let nbs = [Neighbour { id: DroneId(1), plan: &other }];
        let c = conflicts(&h, &rf, DroneId(0), 0, &own, &nbs).unwrap();
        // Only the last span (0.8-1 s), whose radius at its end passes 1 m, gets its 4 rows.
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].rows.len(), 4, "{:?}", c[0].rows.iter().map(|r| r.e.first).collect::<Vec<_>>());
        assert!(c[0].rows.iter().all(|r| !r.near && r.e.first == h.n - 1 - rf.degree));
        // Without recursive feasibility the radius stays r_plan + detect_margin: no conflict.
        let plain = DmpcParams { recursive_feasibility: false, n_ctrl: 5, ..rf };
        let h = Horizon::new(&plain).unwrap();
        assert!(conflicts(&h, &plain, DroneId(0), 0, &own, &nbs).unwrap().is_empty());
    }

    #[test]
    fn an_obstacle_is_passed_at_the_whole_radius_plus_its_extra() {
        use crate::Intent;
        use skein_types::s_to_ns;
        let p = DmpcParams::default();
        let extra = 0.1;
        // A drone holding at the origin (it will not move), and one flying straight at it.
        let hold = Vec3::new(0.0, 0.0, 1.0);
        let obstacle = Plan::brake(0, hold, Vec3::zeros(), p.acc_max_mps2).with_intent(Intent {
            goal_world: hold,
            stuck: false,
            obstacle_m: Some(extra),
        });
        let goal = Vec3::new(1.2, 0.0, 1.0);
        let mut c = DmpcController::new(DroneId(0), p.clone(), goal).unwrap();
        let mut state = State::at_rest(Vec3::new(-1.2, 0.03, 1.0));
        let nbs = [Neighbour { id: DroneId(1), plan: &obstacle }];
        let (mut closest, mut slack) = (f64::INFINITY, 0.0f64);
        let h_ns = s_to_ns(p.h_s);
        for k in 0..60u64 {
            let t = k * h_ns;
            let out = c.step(&StepInput { t_ns: t, measured: state, neighbours: &nbs }).unwrap();
            slack = slack.max(out.max_slack_m);
            for i in 0..=100u64 {
                let s = out.plan.sample(t + i * h_ns / 100);
                closest = closest.min((s.pos_world - hold).norm());
            }
            let s = out.plan.sample(t + h_ns);
            state = State { pos_world: s.pos_world, vel_world: s.vel_world };
        }
        assert!((state.pos_world - goal).norm() < 0.05, "did not get past: {:?}", state.pos_world);
        assert!(closest >= p.r_plan_m() + extra - slack - 1e-6, "closest {closest} (slack {slack})");
        assert!(slack < 1e-3, "slack {slack}");
        // The same neighbour, cooperating, would only be given half of the room.
        let coop = Plan::brake(0, hold, Vec3::zeros(), p.acc_max_mps2);
        let own = Track::ConstVel { pos_world: Vec3::new(-0.3, 0.0, 1.0), vel_world: Vec3::new(1.0, 0.0, 0.0) };
        let h = Horizon::new(&p).unwrap();
        let rhs = |plan: &Plan| {
            let c = conflicts(&h, &p, DroneId(0), 0, &own, &[Neighbour { id: DroneId(1), plan }]).unwrap();
            c[0].rows[0].rhs
        };
        // Ours at x = -0.3: the plane sits r_plan + extra off the obstacle, r_plan / 2 off the midpoint.
        assert!(rhs(&obstacle) > rhs(&coop) + 0.05, "{} vs {}", rhs(&obstacle), rhs(&coop));
    }

    #[test]
    fn both_drones_replanning_at_once_stay_apart_between_samples() {
        let p = DmpcParams::default();
        let (a0, b0) = (Vec3::new(-0.5, 0.02, 1.0), Vec3::new(0.5, -0.02, 1.0));
        let (va, vb) = (Vec3::new(1.0, 0.0, 0.0), Vec3::new(-1.0, 0.0, 0.0));
        // Previous plans fly straight through each other.
        let (prev_a, prev_b) = (line(0, a0, va), line(0, b0, vb));
        let mut ca = DmpcController::new(DroneId(0), p.clone(), Vec3::new(1.5, 0.0, 1.0)).unwrap();
        let mut cb = DmpcController::new(DroneId(1), p.clone(), Vec3::new(-1.5, 0.0, 1.0)).unwrap();
        let nb_of_a = [Neighbour { id: DroneId(1), plan: &prev_b }];
        let nb_of_b = [Neighbour { id: DroneId(0), plan: &prev_a }];
        let sa = State { pos_world: a0, vel_world: va };
        let sb = State { pos_world: b0, vel_world: vb };
        let oa = ca.step(&StepInput { t_ns: 0, measured: sa, neighbours: &nb_of_a }).unwrap();
        let ob = cb.step(&StepInput { t_ns: 0, measured: sb, neighbours: &nb_of_b }).unwrap();
        assert_eq!(oa.constraints.len(), 1);
        let slack = oa.max_slack_m.max(ob.max_slack_m);
        let min = (0..=1000)
            .map(|i| i as u64 * 1_000_000)
            .map(|t| (oa.plan.sample(t).pos_world - ob.plan.sample(t).pos_world).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(min >= p.r_plan_m() - 2.0 * slack - 1e-6, "closest {min} (slack {slack})");
        assert!(slack < 1e-3, "slack {slack}");
    }
}
