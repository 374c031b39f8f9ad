//! The point of a small convex hull nearest the origin: the widest plane through the origin
//! that a set of relative Bezier points lies beyond (recursive feasibility, `docs/dmpc.md`).

use skein_types::Vec3;

/// The point of the convex hull of `points` nearest the origin, or `None` when the hull
/// holds the origin (or is empty). Its direction `x / |x|` maximises `min_k n . p_k` over
/// unit `n`, with that minimum `|x|`.
///
/// Exact by enumeration: the nearest point lies in the relative interior of a face spanned
/// by at most three of the points, so every subset of one to three points is solved on its
/// affine hull and the nearest candidate inside its face is kept. The arithmetic is odd in
/// the points: negated points give exactly the negated answer, so two drones looking at
/// each other from both sides agree to the bit.
pub(crate) fn nearest_to_origin(points: &[Vec3]) -> Option<Vec3> {
    let n = points.len();
    let mut best: Option<Vec3> = None;
    let mut keep = |x: Vec3| {
        if best.is_none_or(|b| x.norm_squared() < b.norm_squared()) {
            best = Some(x);
        }
    };
    for a in 0..n {
        keep(points[a]);
        for b in a + 1..n {
            if let Some(x) = on_face(&[points[a], points[b]]) {
                keep(x);
            }
            for c in b + 1..n {
                if let Some(x) = on_face(&[points[a], points[b], points[c]]) {
                    keep(x);
                }
            }
        }
    }
    // The nearest point x of the hull satisfies x . p >= |x|^2 for every point p; if the
    // best face point fails that, the origin lies inside the hull.
    let x = best?;
    let scale = points.iter().map(|p| p.norm_squared()).fold(0.0, f64::max);
    let ok = x.norm_squared() > 1e-18 * scale.max(1e-300)
        && points.iter().all(|p| x.dot(p) >= x.norm_squared() - 1e-12 * scale);
    ok.then_some(x)
}

/// The point of the face spanned by `face` (two or three points) nearest the origin, if
/// it lies inside the face (not on its boundary only, which smaller faces cover) and the
/// face is not degenerate.
fn on_face(face: &[Vec3]) -> Option<Vec3> {
    let p0 = face[0];
    let e: Vec<Vec3> = face[1..].iter().map(|p| p - p0).collect();
    // Minimise |p0 + sum mu_i e_i|^2: G mu = -E^T p0.
    let m = e.len();
    let g = |i: usize, j: usize| e[i].dot(&e[j]);
    let r: Vec<f64> = e.iter().map(|ei| -ei.dot(&p0)).collect();
    let mu = if m == 1 {
        let d = g(0, 0);
        if d <= 1e-18 {
            return None;
        }
        vec![r[0] / d]
    } else {
        let det = g(0, 0) * g(1, 1) - g(0, 1) * g(1, 0);
        if det.abs() <= 1e-18 * g(0, 0) * g(1, 1) || det == 0.0 {
            return None;
        }
        vec![(r[0] * g(1, 1) - g(0, 1) * r[1]) / det, (g(0, 0) * r[1] - g(1, 0) * r[0]) / det]
    };
    let lambda0 = 1.0 - mu.iter().sum::<f64>();
    if lambda0 < 0.0 || mu.iter().any(|&u| u < 0.0) {
        return None;
    }
    Some(e.iter().zip(&mu).fold(p0, |x, (ei, u)| x + ei * *u))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The nearest point by brute force: a fine grid over the simplex of weights.
    fn brute(points: &[Vec3]) -> f64 {
        let steps = 40;
        let mut best = f64::INFINITY;
        for i in 0..=steps {
            for j in 0..=steps - i {
                for k in 0..=steps - i - j {
                    let l = steps - i - j - k;
                    let w = [i, j, k, l].map(|w| w as f64 / steps as f64);
                    let x: Vec3 = points.iter().zip(w).map(|(p, w)| p * w).sum();
                    best = best.min(x.norm());
                }
            }
        }
        best
    }

    #[test]
    fn finds_the_nearest_vertex_edge_and_face() {
        let vertex = [Vec3::new(1.0, 0.0, 0.0), Vec3::new(2.0, 1.0, 0.0), Vec3::new(2.0, -1.0, 0.5)];
        assert_eq!(nearest_to_origin(&vertex), Some(Vec3::new(1.0, 0.0, 0.0)));
        let edge = [Vec3::new(1.0, -1.0, 0.0), Vec3::new(1.0, 1.0, 0.0), Vec3::new(3.0, 0.0, 0.0)];
        let x = nearest_to_origin(&edge).unwrap();
        assert!((x - Vec3::new(1.0, 0.0, 0.0)).norm() < 1e-12, "{x}");
        let face = [Vec3::new(1.0, -1.0, -1.0), Vec3::new(1.0, 1.0, -1.0), Vec3::new(1.0, 0.0, 1.0)];
        let x = nearest_to_origin(&face).unwrap();
        assert!((x - Vec3::new(1.0, 0.0, 0.0)).norm() < 1e-12, "{x}");
    }

    #[test]
    fn a_hull_round_the_origin_has_no_plane() {
        let tetra = [
            Vec3::new(1.0, 0.0, -0.5),
            Vec3::new(-1.0, 1.0, -0.5),
            Vec3::new(-1.0, -1.0, -0.5),
            Vec3::new(0.0, 0.0, 1.0),
        ];
        assert_eq!(nearest_to_origin(&tetra), None);
        // A segment through the origin, and nothing at all.
        assert_eq!(nearest_to_origin(&[Vec3::new(-1.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0)]), None);
        assert_eq!(nearest_to_origin(&[]), None);
    }

    #[test]
    fn matches_brute_force_and_is_odd() {
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200 {
            let shift = Vec3::new(next(), next(), next()) * 1.5;
            let pts: Vec<Vec3> = (0..4).map(|_| shift + Vec3::new(next(), next(), next()) * 0.6).collect();
            let neg: Vec<Vec3> = pts.iter().map(|p| -p).collect();
            let (x, y) = (nearest_to_origin(&pts), nearest_to_origin(&neg));
            assert_eq!(x.map(|x| -x), y, "not odd");
            let reference = brute(&pts);
            match x {
                Some(x) => {
                    assert!(x.norm() <= reference + 1e-9, "{} > {reference}", x.norm());
                    assert!(x.norm() >= reference - 0.05, "{} << {reference}", x.norm());
                    assert!(pts.iter().all(|p| x.dot(p) >= x.norm_squared() - 1e-9));
                }
                None => assert!(reference < 0.05, "no plane but the hull is {reference} away"),
            }
        }
    }
}
