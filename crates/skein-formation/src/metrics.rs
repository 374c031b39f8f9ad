//! Formation metrics of section 4.1, eq. 4.1-4.5.
//!
//! Sign convention. Eq. 4.1-4.3 write `x_i(k) - x_j(k) - dx^d_ij(k)`, while chapter 3 defines
//! `dx_ij = x_j - x_i` (eq. 3.1, 3.3). Reading eq. 4.3's `dx^d_ij` as chapter 3's `dx_ref,ij`
//! would score a perfect formation `2 ||dx_ref,ij||`, so eq. 4.3 must mean the desired
//! `x_i - x_j`, i.e. `dx^d_ij = -dx_ref,ij`. The functions here take `dx^d_ij` in eq. 4.3's sense;
//! [`FormationMetrics`] converts from a [`Formation`] (whose `desired_rel_world` is `dx_ref,ij`).
//! Either way the error is the norm of (actual - desired) relative position.
//!
//! Sums run exactly as written: eq. 4.2 sums over followers `i = 1..M` and *all* their
//! neighbours `j in N_i` (leader included) and divides by `M` only, not by the number of pairs.

use skein_types::Vec3;

use crate::scenario::Formation;

/// Eq. 4.3: formation maintenance error `e_ij(k) = ||x_i - x_j - dx^d_ij||` (m), with
/// `desired_i_minus_j = dx^d_ij` the desired `x_i - x_j`.
pub fn formation_maintenance_error_m(x_i: &Vec3, x_j: &Vec3, desired_i_minus_j: &Vec3) -> f64 {
    (x_i - x_j - desired_i_minus_j).norm()
}

/// One term of eq. 4.1/4.2: `e_ij(k) / ||dx^d_ij(k)||`. Infinite or NaN when the desired
/// displacement is zero ([`Formation`] rejects such pairs).
pub fn relative_formation_error(x_i: &Vec3, x_j: &Vec3, desired_i_minus_j: &Vec3) -> f64 {
    formation_maintenance_error_m(x_i, x_j, desired_i_minus_j) / desired_i_minus_j.norm()
}

/// Eq. 4.2 from per-pair relative errors of one time step: `e(k) = (1/M) sum_i sum_j r_ij(k)`.
pub fn average_relative_error(relative_errors: &[f64], followers: usize) -> f64 {
    relative_errors.iter().sum::<f64>() / followers as f64
}

/// Eq. 4.1 from the per-step errors `e(k)`, `k = 1..N`: `e = (1/N) sum_k e(k)`; `None` for `N = 0`.
pub fn overall_average_relative_error(e_k: &[f64]) -> Option<f64> {
    (!e_k.is_empty()).then(|| e_k.iter().sum::<f64>() / e_k.len() as f64)
}

/// Eq. 4.4-4.5: `P_ij(eps) = (1/N) sum_k X_k,eps` with `X_k,eps = 1` iff `e_ij(k) > eps`
/// (strictly); `None` for `N = 0`.
pub fn degradation_probability(e_ij_m: &[f64], eps_m: f64) -> Option<f64> {
    (!e_ij_m.is_empty()).then(|| e_ij_m.iter().filter(|&&e| e > eps_m).count() as f64 / e_ij_m.len() as f64)
}

/// Errors of [`FormationMetrics::record`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// One position per agent is needed.
    #[error("expected {expected} positions, got {got}")]
    Positions {
        /// Agents in the formation.
        expected: usize,
        /// Positions given.
        got: usize,
    },
}

/// Accumulates eq. 4.1-4.5 over a flight for a [`Formation`].
#[derive(Debug, Clone, PartialEq)]
pub struct FormationMetrics {
    formation: Formation,
    pairs: Vec<(usize, usize)>,
    e_ij_m: Vec<Vec<f64>>,
    e_k: Vec<f64>,
}

impl FormationMetrics {
    /// Empty metrics over the formation's follower pairs ([`Formation::follower_pairs`]).
    pub fn new(formation: Formation) -> Self {
        let pairs = formation.follower_pairs();
        let e_ij_m = vec![Vec::new(); pairs.len()];
        Self { formation, pairs, e_ij_m, e_k: Vec::new() }
    }

    /// Record time step `k`: every agent's position (index 0 = leader) and the leader reference
    /// heading (used only with heading-relative slots). Returns `e(k)` (eq. 4.2).
    pub fn record(&mut self, pos_world: &[Vec3], heading_rad: f64) -> Result<f64, MetricsError> {
        if pos_world.len() != self.formation.agents() {
            return Err(MetricsError::Positions { expected: self.formation.agents(), got: pos_world.len() });
        }
        let mut rel = Vec::with_capacity(self.pairs.len());
        for (n, &(i, j)) in self.pairs.iter().enumerate() {
            let d = -self.formation.desired_rel_world(i, j, heading_rad);
            self.e_ij_m[n].push(formation_maintenance_error_m(&pos_world[i], &pos_world[j], &d));
            rel.push(relative_formation_error(&pos_world[i], &pos_world[j], &d));
        }
        let e = average_relative_error(&rel, self.formation.followers());
        self.e_k.push(e);
        Ok(e)
    }

    /// Number of recorded steps `N`.
    pub fn steps(&self) -> usize {
        self.e_k.len()
    }
    /// The pairs `(i, j)` in the order of the per-pair series.
    pub fn pairs(&self) -> &[(usize, usize)] {
        &self.pairs
    }
    /// `e(k)` for every recorded step (eq. 4.2).
    pub fn step_errors(&self) -> &[f64] {
        &self.e_k
    }
    /// Eq. 4.1 over the recorded steps.
    pub fn overall(&self) -> Option<f64> {
        overall_average_relative_error(&self.e_k)
    }
    /// `e_ij(k)` series (eq. 4.3) of a pair, if it is one of [`FormationMetrics::pairs`].
    pub fn pair_errors_m(&self, i: usize, j: usize) -> Option<&[f64]> {
        self.pairs.iter().position(|&p| p == (i, j)).map(|n| self.e_ij_m[n].as_slice())
    }
    /// `P_ij(eps)` (eq. 4.4) of a pair.
    pub fn degradation(&self, i: usize, j: usize, eps_m: f64) -> Option<f64> {
        degradation_probability(self.pair_errors_m(i, j)?, eps_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Formation, FormationSpec, OffsetFrame};

    fn table() -> Formation {
        Formation::table_4_1()
    }

    #[test]
    fn perfect_formation_scores_zero() {
        let mut m = FormationMetrics::new(table());
        let l = Vec3::new(3.0, 4.0, 5.0);
        let pos = [l, l + Vec3::new(-1.0, -0.5, -0.5), l + Vec3::new(-1.0, 0.5, -0.5)];
        assert_eq!(m.record(&pos, 0.0).unwrap(), 0.0);
        assert_eq!(m.overall(), Some(0.0));
        assert_eq!(m.degradation(1, 0, 0.0), Some(0.0));
    }

    #[test]
    fn hand_computed_step() {
        // Leader at 0, F1 displaced by +0.3 in x from its slot, F2 in its slot.
        let mut m = FormationMetrics::new(table());
        let pos = [Vec3::zeros(), Vec3::new(-0.7, -0.5, -0.5), Vec3::new(-1.0, 0.5, -0.5)];
        let e = m.record(&pos, 0.0).unwrap();
        // e_ij: (f1,L) 0.3, (f1,f2) 0.3, (f2,L) 0, (f2,f1) 0.3.
        assert!((m.pair_errors_m(1, 0).unwrap()[0] - 0.3).abs() < 1e-12);
        assert!((m.pair_errors_m(1, 2).unwrap()[0] - 0.3).abs() < 1e-12);
        assert!(m.pair_errors_m(2, 0).unwrap()[0].abs() < 1e-12);
        assert!((m.pair_errors_m(2, 1).unwrap()[0] - 0.3).abs() < 1e-12);
        // ||dx^d||: L-F = sqrt(1 + 0.25 + 0.25) = sqrt(1.5), F-F = 1.
        // e(k) = (0.3/sqrt(1.5) + 0.3/1 + 0 + 0.3/1) / 2.
        let expected = (0.3 / 1.5f64.sqrt() + 0.6) / 2.0;
        assert!((e - expected).abs() < 1e-12, "{e} vs {expected}");
        assert!(m.pair_errors_m(0, 1).is_none(), "the leader's row is not summed");
    }

    #[test]
    fn overall_and_degradation_over_steps() {
        let mut m = FormationMetrics::new(table());
        let slots = [Vec3::zeros(), Vec3::new(-1.0, -0.5, -0.5), Vec3::new(-1.0, 0.5, -0.5)];
        // Step k: F2 moved up by 0.1 k; e_(2,0)(k) = 0.1 k, e_(2,1)(k) = 0.1 k, e_(1,2)(k) = 0.1 k.
        for k in 0..4 {
            let mut p = slots;
            p[2].z += 0.1 * f64::from(k);
            m.record(&p, 0.0).unwrap();
        }
        let per_step = |k: f64| (0.1 * k / 1.5f64.sqrt() + 0.2 * k) / 2.0;
        let expected = (0..4).map(|k| per_step(f64::from(k))).sum::<f64>() / 4.0;
        assert!((m.overall().unwrap() - expected).abs() < 1e-12);
        // e_(2,0) = 0, 0.1, 0.2, 0.3: above 0.15 at 2 of 4 steps; strictly above 0.1 at 2 of 4.
        assert_eq!(m.degradation(2, 0, 0.15), Some(0.5));
        assert_eq!(m.degradation(2, 0, 0.1 + 1e-12), Some(0.5));
        assert_eq!(m.degradation(1, 0, 0.0), Some(0.0));
        assert_eq!(m.steps(), 4);
    }

    #[test]
    fn free_functions_follow_the_equations() {
        let (xi, xj, d) = (Vec3::new(1.0, 0.0, 0.0), Vec3::zeros(), Vec3::new(2.0, 0.0, 0.0));
        assert_eq!(formation_maintenance_error_m(&xi, &xj, &d), 1.0);
        assert_eq!(relative_formation_error(&xi, &xj, &d), 0.5);
        assert_eq!(average_relative_error(&[0.5, 0.25, 0.25], 2), 0.5);
        assert_eq!(overall_average_relative_error(&[]), None);
        assert_eq!(overall_average_relative_error(&[0.1, 0.3]), Some(0.2));
        assert_eq!(degradation_probability(&[0.1, 0.2, 0.3, 0.4], 0.2), Some(0.5));
        assert_eq!(degradation_probability(&[], 0.2), None);
    }

    #[test]
    fn heading_relative_slots_and_bad_input() {
        let f = Formation::from_spec(&FormationSpec {
            offset_frame: OffsetFrame::LeaderHeading,
            ..FormationSpec::table_4_1()
        })
        .unwrap();
        let mut m = FormationMetrics::new(f.clone());
        let h = 1.0;
        let pos: Vec<Vec3> = (0..3).map(|i| Vec3::new(5.0, 5.0, 2.0) + f.slot_world(i, h)).collect();
        assert!(m.record(&pos, h).unwrap() < 1e-12);
        assert!(m.record(&pos, 0.0).unwrap() > 0.1, "wrong heading scores an error");
        assert_eq!(m.record(&pos[..2], h), Err(MetricsError::Positions { expected: 3, got: 2 }));
    }
}
