//! Recursive feasibility's part of the conflict check (`docs/dmpc.md`, steps 3 and 5): which
//! pieces of a pair's horizon need collision rows, and planes the previous plans already meet.
//!
//! Both are decided on the Bezier hull of the pair's previous plans' difference on a piece
//! (scaled space `diag(1, 1, 1/z_scale)`), not on samples: the next round's witness (the
//! previous plans, shifted) meets a plane only if every Bezier point lies beyond it.

use skein_types::Vec3;

use crate::{DmpcParams, collision::Track, horizon::Horizon, hull};

/// The Bezier hull of `own - theirs` on one piece of the horizon, where both are single
/// polynomials.
#[derive(Debug, Clone)]
pub(crate) struct PieceHull {
    /// Bezier points of the difference, scaled space.
    bezier: Vec<Vec3>,
    /// The hull's point nearest the origin (`None`: the hull holds the origin), found when
    /// first needed.
    nearest: std::cell::OnceCell<Option<Vec3>>,
}

impl PieceHull {
    /// The hull of `own - theirs` on local times `[a, b]`.
    pub fn of(h: &Horizon, p: &DmpcParams, span: (f64, f64), (own, theirs): (&Track<'_>, &Track<'_>)) -> Self {
        let bezier = h.bezier_through(span, |s| {
            let d = own.position(s) - theirs.position(s);
            Vec3::new(d.x, d.y, d.z / p.z_scale)
        });
        Self { bezier, nearest: std::cell::OnceCell::new() }
    }

    fn nearest(&self) -> Option<Vec3> {
        *self.nearest.get_or_init(|| hull::nearest_to_origin(&self.bezier))
    }

    /// Distance of the hull from the origin (m, ellipsoidal metric; 0 if it holds it).
    pub fn distance_m(&self) -> f64 {
        self.nearest().map_or(0.0, |x| x.norm())
    }

    /// A lower bound of [`Self::distance_m`] without the hull: how far every Bezier point
    /// lies along the direction of their mean (the hull lies beyond that plane too).
    fn distance_lower_bound_m(&self) -> f64 {
        let mean: Vec3 = self.bezier.iter().sum();
        let norm = mean.norm();
        if norm <= 0.0 {
            return 0.0;
        }
        self.bezier.iter().map(|d| d.dot(&mean) / norm).fold(f64::INFINITY, f64::min).max(0.0)
    }

    /// Whether a piece ending at local time `end_s` needs rows: its hull lies within the
    /// conflict radius there ([`DmpcParams::r_detect_at_m`]). On a span ending at `b`, a
    /// plan whose acceleration stays within `δa` of the previous one's, from the same state,
    /// moves each Bezier point by at most `δa b² / 2` per axis, so a pair's hull comes at
    /// most `|S δa| b²` closer: a piece without rows keeps the new plans' hull `r_plan` away.
    pub fn needs_rows(&self, p: &DmpcParams, end_s: f64) -> bool {
        let r_detect = p.r_detect_at_m(end_s);
        self.distance_lower_bound_m() < r_detect && self.distance_m() < r_detect
    }

    /// `normal` if the previous plans already meet the piece's plane with it (every Bezier
    /// point at least `r` along it), otherwise the normal that leaves them the most room (the
    /// direction of the hull's point nearest the origin), which both drones compute alike.
    /// With spans one round long the previous plans, shifted by a round, are single
    /// polynomials on each piece, so the previous plan meets its rows whenever the pair's
    /// hull was `r` away: the QP stays feasible without slack.
    pub fn feasible_normal(&self, r: f64, normal: Vec3) -> Vec3 {
        if self.bezier.iter().all(|d| normal.dot(d) >= r) {
            return normal;
        }
        match self.nearest() {
            Some(x) => x / x.norm(),
            None => normal,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feasible_normal(
        h: &Horizon,
        p: &DmpcParams,
        r: f64,
        span: (f64, f64),
        tracks: (&Track<'_>, &Track<'_>),
        normal: Vec3,
    ) -> Vec3 {
        PieceHull::of(h, p, span, tracks).feasible_normal(r, normal)
    }

    #[test]
    fn a_plane_the_previous_plans_miss_gives_way_to_the_widest_one() {
        let p = DmpcParams { recursive_feasibility: true, n_ctrl: 8, ..DmpcParams::default() };
        let h = Horizon::new(&p).unwrap();
        let r = 0.38;
        // They pass us 0.5 m to the side: d(s) = (0.5 - s, 0.5, 0).
        let own = Track::ConstVel { pos_world: Vec3::new(0.0, 0.0, 1.0), vel_world: Vec3::zeros() };
        let theirs = Track::ConstVel { pos_world: Vec3::new(-0.5, -0.5, 1.0), vel_world: Vec3::x() };
        let now = Vec3::new(1.0, 1.0, 0.0).normalize();
        // Early on the current separation still clears r: kept.
        assert_eq!(feasible_normal(&h, &p, r, (0.0, 0.2), (&own, &theirs), now), now);
        // Abreast, it clears only 0.28 m: replaced by the widest plane, straight across.
        let n = feasible_normal(&h, &p, r, (0.4, 0.6), (&own, &theirs), now);
        assert!((n - Vec3::y()).norm() < 1e-9, "{n}");
        // The neighbour, looking from the other side, gets exactly the opposite plane.
        assert_eq!(feasible_normal(&h, &p, r, (0.4, 0.6), (&theirs, &own), -now), -n);
        // Plans through each other leave no plane to find: the given one is kept.
        let through = Track::ConstVel { pos_world: Vec3::new(-0.5, 0.0, 1.0), vel_world: Vec3::x() };
        assert_eq!(feasible_normal(&h, &p, r, (0.4, 0.6), (&own, &through), now), now);
    }

    #[test]
    fn a_piece_is_cleared_by_its_hull_not_by_its_samples() {
        let p = DmpcParams { recursive_feasibility: true, n_ctrl: 8, ..DmpcParams::default() };
        let h = Horizon::new(&p).unwrap();
        // A pair 1 m apart at rest: hull distance 1 m on every piece.
        let own = Track::ConstVel { pos_world: Vec3::new(0.0, 0.0, 1.0), vel_world: Vec3::zeros() };
        let apart = Track::ConstVel { pos_world: Vec3::new(1.0, 0.0, 1.0), vel_world: Vec3::zeros() };
        let hull = PieceHull::of(&h, &p, (0.0, 0.2), (&own, &apart));
        assert!((hull.distance_m() - 1.0).abs() < 1e-12);
        assert!(!hull.needs_rows(&p, 0.2));
        // At the horizon's end the radius has grown past 1 m (poster defaults: r_plan 0.25 m,
        // |S δa| = 1.5 m/s², so 0.25 + 1.5 at 1 s).
        assert!(PieceHull::of(&h, &p, (0.8, 1.0), (&own, &apart)).needs_rows(&p, 1.0));
        assert!(hull.distance_lower_bound_m() <= hull.distance_m() + 1e-12);
        // Through each other: the hull holds the origin.
        let through = Track::ConstVel { pos_world: Vec3::new(0.1, 0.0, 1.0), vel_world: Vec3::new(-1.0, 0.0, 0.0) };
        assert_eq!(PieceHull::of(&h, &p, (0.0, 0.2), (&own, &through)).distance_m(), 0.0);
    }

    #[test]
    fn the_quick_bound_never_exceeds_the_hull_distance() {
        let mut seed = 11_u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut decided = 0;
        for _ in 0..500 {
            let centre = Vec3::new(rnd(), rnd(), rnd()) * 1.5;
            let bezier: Vec<Vec3> = (0..4).map(|_| centre + Vec3::new(rnd(), rnd(), rnd()) * 0.4).collect();
            let hull = PieceHull { bezier, nearest: std::cell::OnceCell::new() };
            let (bound, exact) = (hull.distance_lower_bound_m(), hull.distance_m());
            assert!(bound <= exact + 1e-12, "{bound} > {exact}");
            decided += usize::from(bound > 0.5 * exact);
        }
        assert!(decided > 100, "the bound is useful: {decided}");
    }
}
