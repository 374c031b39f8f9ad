//! Clamped B-splines for trajectory parameterisation (poster eq. "z(t) = P B_p(t)").
//!
//! Pure maths, no I/O. Conventions: a spline of degree `p` with `n` control points has a
//! clamped knot vector of `n + p + 1` knots; control points are the columns of `P`, so the
//! derivative control points are `P^(r) = P M_r` with the derivative map `M_r` of size
//! `n x (n - r)` ([`derivative_map`]).

mod basis;
mod bezier;
mod curve;
mod quadrature;

pub use basis::{Knots, MAX_DEGREE, bernstein, derivative_map, gram};
pub use bezier::{BezierExtractor, BezierRow, BezierWindow, bezier_map};
pub use curve::Spline3;
pub use quadrature::gauss_legendre;

/// Errors from building knot vectors, splines or maps.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SplineError {
    /// The knot vector does not suit the degree (too short, decreasing, or not clamped).
    #[error("invalid knot vector: {0}")]
    InvalidKnots(String),
    /// An argument is out of its valid range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// The control points do not match the knot vector.
    #[error("expected {expected} control points, got {got}")]
    ControlPointCount {
        /// Number the knot vector needs.
        expected: usize,
        /// Number given.
        got: usize,
    },
}
