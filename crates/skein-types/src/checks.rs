//! Range checks for configuration values: every problem is kept (not only the first), each
//! with its dotted key, and every range checked is recorded, so the documented ranges come
//! from the code that enforces them.

use std::fmt;

/// One value out of range, or two values that disagree.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// Dotted key (`mpc.h_s`, `drones[2].goal`).
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}`: {}", self.key, self.reason)
    }
}

/// A key's documented range, as checked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Range {
    /// Dotted key.
    pub key: String,
    /// The range, e.g. `[0.01, 5]` or `(0, 10]` or `integer in [1, 100]`.
    pub range: String,
}

/// Collects the problems of a config and the ranges it was checked against.
#[derive(Debug, Clone, Default)]
pub struct Checks {
    prefix: String,
    problems: Vec<Problem>,
    ranges: Vec<Range>,
}

impl Checks {
    /// No problems yet.
    pub fn new() -> Self {
        Self::default()
    }

    fn full(&self, key: &str) -> String {
        match (self.prefix.is_empty(), key.is_empty()) {
            (true, _) => key.to_string(),
            (false, true) => self.prefix.clone(),
            (false, false) if key.starts_with('[') => format!("{}{key}", self.prefix),
            (false, false) => format!("{}.{key}", self.prefix),
        }
    }

    /// Check the keys of a sub-table: `section("mpc", ..)` names them `mpc.<key>`.
    pub fn section(&mut self, name: &str, f: impl FnOnce(&mut Self)) {
        let outer = std::mem::take(&mut self.prefix);
        self.prefix = if outer.is_empty() {
            name.to_string()
        } else if name.starts_with('[') {
            format!("{outer}{name}")
        } else {
            format!("{outer}.{name}")
        };
        f(self);
        self.prefix = outer;
    }

    /// A problem at `key`.
    pub fn fail(&mut self, key: &str, reason: impl Into<String>) {
        let key = self.full(key);
        self.problems.push(Problem { key, reason: reason.into() });
    }

    /// A problem at `key` unless `ok`.
    pub fn require(&mut self, key: &str, ok: bool, reason: impl Into<String>) {
        if !ok {
            self.fail(key, reason);
        }
    }

    fn record(&mut self, key: &str, range: String) {
        let key = self.full(key);
        if !self.ranges.iter().any(|r| r.key == key) {
            self.ranges.push(Range { key, range });
        }
    }

    /// `v` finite and in `[lo, hi]`.
    pub fn range(&mut self, key: &str, v: f64, lo: f64, hi: f64) {
        self.record(key, format!("[{lo}, {hi}]"));
        if !(v.is_finite() && v >= lo && v <= hi) {
            self.fail(key, format!("must be in [{lo}, {hi}], got {v}"));
        }
    }

    /// `v` finite and in `(lo, hi]`.
    pub fn above(&mut self, key: &str, v: f64, lo: f64, hi: f64) {
        self.record(key, format!("({lo}, {hi}]"));
        if !(v.is_finite() && v > lo && v <= hi) {
            self.fail(key, format!("must be in ({lo}, {hi}], got {v}"));
        }
    }

    /// Every component finite and in `[lo, hi]`.
    pub fn range3(&mut self, key: &str, v: [f64; 3], lo: f64, hi: f64) {
        self.record(key, format!("each in [{lo}, {hi}]"));
        if !v.iter().all(|x| x.is_finite() && *x >= lo && *x <= hi) {
            self.fail(key, format!("each component must be in [{lo}, {hi}], got {v:?}"));
        }
    }

    /// Every component finite and in `(lo, hi]`.
    pub fn above3(&mut self, key: &str, v: [f64; 3], lo: f64, hi: f64) {
        self.record(key, format!("each in ({lo}, {hi}]"));
        if !v.iter().all(|x| x.is_finite() && *x > lo && *x <= hi) {
            self.fail(key, format!("each component must be in ({lo}, {hi}], got {v:?}"));
        }
    }

    /// An integer in `[lo, hi]`.
    pub fn count(&mut self, key: &str, v: u64, lo: u64, hi: u64) {
        self.record(key, format!("integer in [{lo}, {hi}]"));
        if !(lo..=hi).contains(&v) {
            self.fail(key, format!("must be an integer in [{lo}, {hi}], got {v}"));
        }
    }

    /// The problems found, in the order they were checked.
    pub fn problems(&self) -> &[Problem] {
        &self.problems
    }

    /// The problems found, taken.
    pub fn into_problems(self) -> Vec<Problem> {
        self.problems
    }

    /// Every range checked, in order.
    pub fn ranges(&self) -> &[Range] {
        &self.ranges
    }

    /// `Ok` when nothing was wrong, else the first problem.
    pub fn first(self) -> Result<(), Problem> {
        self.problems.into_iter().next().map_or(Ok(()), Err)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_problem_is_kept_with_its_dotted_key() {
        let mut c = Checks::new();
        c.section("mpc", |c| {
            c.range("h_s", -1.0, 0.01, 1.0);
            c.count("n_ctrl", 4_000_000_000, 3, 50);
            c.section("solver", |c| c.above("tol", f64::NAN, 0.0, 1.0));
        });
        c.section("drones", |c| c.section("[2]", |c| c.fail("goal", "outside")));
        c.range("ok", 0.5, 0.0, 1.0);
        let keys: Vec<_> = c.problems().iter().map(|p| p.key.as_str()).collect();
        assert_eq!(keys, ["mpc.h_s", "mpc.n_ctrl", "mpc.solver.tol", "drones[2].goal"]);
        assert_eq!(c.ranges().len(), 4);
        assert_eq!(c.ranges()[1].range, "integer in [3, 50]");
        assert!(c.first().unwrap_err().reason.contains("got -1"));
    }

    #[test]
    fn bounds_are_inclusive_or_open_as_named() {
        let mut c = Checks::new();
        c.range("a", 0.0, 0.0, 1.0);
        c.range("b", 1.0, 0.0, 1.0);
        c.above("c", 0.0, 0.0, 1.0);
        c.range3("d", [0.0, 1.0, f64::INFINITY], 0.0, 1.0);
        c.above3("e", [0.5, 0.5, 0.5], 0.0, 1.0);
        let keys: Vec<_> = c.problems().iter().map(|p| p.key.as_str()).collect();
        assert_eq!(keys, ["c", "d"]);
    }
}
