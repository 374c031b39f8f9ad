//! `skein.Qp` on `/qp`: a QP a controller solved, recorded by `skein bench qp --record` as a
//! fixture for validating solvers (`docs/qp.md`). Sparse: only nonzeros of `H` (upper
//! triangle) and `A`.

use serde::{Deserialize, Serialize};

/// `min 1/2 x' H x + g' x  s.t.  A x <= b`, as one controller built it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QpRecord {
    /// When (ns, the flight's clock).
    pub t_ns: u64,
    /// Which drone's controller.
    pub drone: u32,
    /// Variables.
    pub n: u32,
    /// Nonzeros of `H` on and above the diagonal: `(row, column, value)`.
    pub h: Vec<(u32, u32, f64)>,
    /// `g`.
    pub g: Vec<f64>,
    /// Nonzeros of `A`: `(row, column, value)`.
    pub a: Vec<(u32, u32, f64)>,
    /// `b` (its length is the number of rows).
    pub b: Vec<f64>,
}
