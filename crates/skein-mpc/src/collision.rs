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
        let predicted_min_m = if rf {
            grid_min(&theirs, &grid, own, 1, p.z_scale)
        } else {
            coarse.grid_min_below(&theirs, &grid, own, r_detect, p.z_scale)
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
            // A margin for rounding: the bound holds exactly only in real arithmetic.
            if sq.sqrt() - self.drift > r + 1e-9 {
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
/// `normal_turn_max_deg` (its cosine `cos_turn_max`) from the previous piece's (`prev`, the
/// current separation for the first piece); `prev` otherwise. Planes then follow the drones round each other over the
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
mod tests;
