//! The factors of Goldfarb-Idnani's method: `J = L^-T Q` (`H = L L'`, `Q` orthogonal) and the
//! upper-triangular `R` with `J' N = [R; 0]`, `N` the active constraints' normals as columns.
//! Adding or deleting a column keeps that identity with Givens rotations.

/// `J` (`n x n`, column-major: the method rotates its columns and multiplies by them) and
/// `R` (`n x n`, row-major; its leading `q x q` block is used).
#[derive(Debug, Clone)]
pub(crate) struct Factor {
    n: usize,
    j: Vec<f64>,
    r: Vec<f64>,
    /// Largest |diagonal| of `R` so far, for the dependence test.
    r_norm: f64,
}

/// Rotation `(c, s, h)` taking `(a, b)` to `(h, 0)`; `None` if both are zero.
fn givens(a: f64, b: f64) -> Option<(f64, f64, f64)> {
    // Not `hypot`: the entries are far from overflow, and the plain root is several times faster.
    let h = (a * a + b * b).sqrt();
    (h > 0.0).then(|| (a / h, b / h, h))
}

impl Factor {
    /// Factor `h` (`n x n`, symmetric); `None` unless it is positive definite.
    ///
    /// Zeros left of each row's first nonzero (its envelope) stay zero in `L` and in
    /// `L^-1`, and both loops skip them: a block-diagonal `H` (the MPC's three axes and
    /// diagonal slacks) factors in the time of its blocks.
    pub(crate) fn new(h: &[f64], n: usize) -> Option<Self> {
        // first[i]: the first nonzero column of row i (at most i).
        let first: Vec<usize> = (0..n).map(|i| (0..i).find(|&k| h[i * n + k] != 0.0).unwrap_or(i)).collect();
        // Cholesky H = L L' (lower, row-major).
        let mut l = vec![0.0; n * n];
        for i in 0..n {
            for k in first[i]..=i {
                let from = first[i].max(first[k]);
                let s: f64 = h[i * n + k] - (from..k).map(|m| l[i * n + m] * l[k * n + m]).sum::<f64>();
                if i == k {
                    if !(s > 0.0 && s.is_finite()) {
                        return None;
                    }
                    l[i * n + i] = s.sqrt();
                } else {
                    l[i * n + k] = s / l[k * n + k];
                }
            }
        }
        // J = L^-T, so J[i][c] = (L^-1)[c][i]: column c of L^-1 (by forward substitution on
        // L y = e_c, nonzero from row c on) is row c of J. Row i of L starts at first[i], so
        // y[i] is zero where first[i] lies past every nonzero of y so far.
        let mut j = vec![0.0; n * n];
        let mut y = vec![0.0; n];
        for c in 0..n {
            y.fill(0.0);
            let mut last_nonzero = c;
            for i in c..n {
                let from = first[i].max(c);
                if i > c && from > last_nonzero {
                    continue;
                }
                let rhs = if i == c { 1.0 } else { 0.0 };
                let s: f64 = l[i * n + from..i * n + i].iter().zip(&y[from..i]).map(|(a, b)| a * b).sum();
                y[i] = (rhs - s) / l[i * n + i];
                if y[i] != 0.0 {
                    last_nonzero = i;
                }
            }
            for (i, yi) in y.iter().enumerate().skip(c) {
                j[i * n + c] = *yi;
            }
        }
        Some(Self { n, j, r: vec![0.0; n * n], r_norm: 1.0 })
    }

    /// Column `k` of `J`.
    fn col(&self, k: usize) -> &[f64] {
        &self.j[k * self.n..(k + 1) * self.n]
    }

    /// `out = scale J' v`.
    pub(crate) fn jt_times_into(&self, v: &[f64], scale: f64, out: &mut [f64]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = scale * self.col(k).iter().zip(v).map(|(a, b)| a * b).sum::<f64>();
        }
    }

    /// `out = scale J' v` for a sparse `v` (its nonzeros `(index, value)`, ascending): the
    /// same sums as [`Self::jt_times_into`] without the zero terms.
    pub(crate) fn jt_times_sparse_into(&self, v: &[(usize, f64)], scale: f64, out: &mut [f64]) {
        for (k, o) in out.iter_mut().enumerate() {
            let col = self.col(k);
            *o = scale * v.iter().map(|&(i, x)| col[i] * x).sum::<f64>();
        }
    }

    /// `out = sum_{k >= q} J[:, k] w_k`: the step in the null space of the `q` active normals.
    pub(crate) fn j_tail_times_into(&self, w: &[f64], q: usize, out: &mut [f64]) {
        out.fill(0.0);
        for (k, wk) in w.iter().enumerate().skip(q) {
            if *wk != 0.0 {
                for (o, jik) in out.iter_mut().zip(self.col(k)) {
                    *o += jik * wk;
                }
            }
        }
    }

    /// `out[..q] = R^-1 d[..q]` (back substitution on the leading `q x q` block).
    pub(crate) fn r_solve_into(&self, d: &[f64], q: usize, out: &mut [f64]) {
        let n = self.n;
        for i in (0..q).rev() {
            let row = &self.r[i * n + i + 1..i * n + q];
            let s: f64 = row.iter().zip(&out[i + 1..q]).map(|(a, b)| a * b).sum();
            out[i] = (d[i] - s) / self.r[i * n + i];
        }
    }

    /// Rotate columns `a < b` of `J` by `(c, s)`.
    fn rotate_j(&mut self, a: usize, b: usize, c: f64, s: f64) {
        let n = self.n;
        let (head, tail) = self.j.split_at_mut(b * n);
        for (x, y) in head[a * n..(a + 1) * n].iter_mut().zip(&mut tail[..n]) {
            (*x, *y) = (c * *x + s * *y, -s * *x + c * *y);
        }
    }

    /// Append the column whose `J' a` is `d` as the `q`-th active one: zero `d[q+1..]` by
    /// rotations (applied to `J`), then `R[..=q, q] = d[..=q]`. False if it depends on the
    /// active columns.
    ///
    /// Entries of `d` that are already zero need no rotation, and when `d[q..]` starts with
    /// zeros its first nonzero is swapped into place (a permutation of the null-space
    /// columns, which any order spans): a bound on a variable that `H` does not couple, whose
    /// `d` has a single nonzero, is added in `O(n)` instead of `O(n^2)`.
    pub(crate) fn add_column(&mut self, d: &mut [f64], q: usize) -> bool {
        let n = self.n;
        if let Some(f) = (q..n).find(|&k| d[k] != 0.0).filter(|&f| f > q) {
            d.swap(q, f);
            let (head, tail) = self.j.split_at_mut(f * n);
            head[q * n..(q + 1) * n].swap_with_slice(&mut tail[..n]);
        }
        for k in (q + 1..n).rev() {
            if d[k] == 0.0 {
                continue;
            }
            let Some((c, s, h)) = givens(d[k - 1], d[k]) else { continue };
            d[k - 1] = h;
            d[k] = 0.0;
            self.rotate_j(k - 1, k, c, s);
        }
        if d[q].abs() <= 1e-13 * self.r_norm {
            return false;
        }
        for (i, di) in d.iter().enumerate().take(q + 1) {
            self.r[i * n + q] = *di;
        }
        self.r_norm = self.r_norm.max(d[q].abs());
        true
    }

    /// Delete active column `l` of `q` (shift the later ones left, restore the triangle by
    /// rotations on rows of `R`, applied to `J`'s columns too).
    pub(crate) fn delete_column(&mut self, l: usize, q: usize) {
        let n = self.n;
        for col in l..q - 1 {
            for i in 0..q {
                self.r[i * n + col] = self.r[i * n + col + 1];
            }
        }
        for i in 0..q {
            self.r[i * n + q - 1] = 0.0;
        }
        for k in l..q - 1 {
            let Some((c, s, h)) = givens(self.r[k * n + k], self.r[(k + 1) * n + k]) else { continue };
            self.r[k * n + k] = h;
            self.r[(k + 1) * n + k] = 0.0;
            for col in k + 1..q - 1 {
                let (x, y) = (self.r[k * n + col], self.r[(k + 1) * n + col]);
                self.r[k * n + col] = c * x + s * y;
                self.r[(k + 1) * n + col] = -s * x + c * y;
            }
            self.rotate_j(k, k + 1, c, s);
        }
    }
}
