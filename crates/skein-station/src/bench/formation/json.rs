//! The JSON of `skein bench formation --json`, and the report's reference numbers.
//!
//! ```json
//! { "constant_delay": { "<controller>": { "<delay>": { "mean": e, "std": s } } },
//!   "gaussian_delay": { ...the same shape... },
//!   "solve_us": { "<controller>": { "median": m, "p99": p } },
//!   "wall_s_per_run": { "<controller>": s },
//!   "report": { ...the report's numbers... },
//!   "config": { ...what was run... } }
//! ```
//!
//! Keys keep the order of the options (controllers, then delays as given).

use serde::{
    Serialize, Serializer,
    ser::{SerializeMap, SerializeStruct},
};

use super::{Cell, ErrorTable, FormationBenchResult, SolveTimes};

/// The controllers of [`REPORT_TABLE_4_2`]'s columns: ACADO velocity sharing is ours
/// (`velocity_sharing`, RTI-SQP like ACADO); fmincon velocity sharing has no counterpart here.
pub const REPORT_TABLE_4_2_COLUMNS: [&str; 4] = ["velocity_sharing", "velocity_sharing_fmincon", "admm", "pso"];

/// The report's Table 4.2: mean overall error `e` of five runs per constant delay (steps), for
/// Vel-share (ACADO), Vel-share (fmincon), ADMM-based and PSO-based (scenario 1, 5 % loss).
pub const REPORT_TABLE_4_2: [(u32, [f64; 4]); 7] = [
    (0, [0.1164, 0.1834, 0.1554, 0.2125]),
    (3, [0.1273, 0.1764, 0.1923, 0.2155]),
    (5, [0.1404, 0.1784, 0.2398, 0.2056]),
    (7, [0.1565, 0.1823, 0.2794, 0.2042]),
    (10, [0.1911, 0.1928, 0.3512, 0.2100]),
    (13, [0.2131, 0.2093, 0.4153, 0.2309]),
    (15, [0.2387, 0.2175, 0.4602, 0.2376]),
];

/// The report's Table 4.3 (Webots, one run each): `(controller, Gaussian mean in steps, e)`.
/// The decentralized MPC sends nothing, so its one figure holds for every delay (`None`); the
/// report's "0 delay" run had perfect communication.
pub const REPORT_TABLE_4_3: [(&str, Option<u32>, f64); 4] = [
    ("decentralized", None, 0.0415),
    ("velocity_sharing", Some(0), 0.0261),
    ("velocity_sharing", Some(3), 0.0286),
    ("velocity_sharing", Some(10), 0.0334),
];

/// The report's mean computation time per step (s), section 4.2.2.
pub const REPORT_SOLVE_S: [(&str, f64); 3] =
    [("velocity_sharing_acado", 0.0013), ("velocity_sharing_fmincon", 0.1597), ("admm_fmincon", 0.6191)];

/// The report's `e` for a controller name (as [`skein_formation::ControllerKind::name`]) at a
/// delay: Table 4.2 for constant delays, Table 4.3 for Gaussian ones.
pub fn report_value(gaussian: bool, controller: &str, delay_steps: f64) -> Option<f64> {
    if gaussian {
        REPORT_TABLE_4_3
            .iter()
            .find(|(c, d, _)| *c == controller && d.is_none_or(|d| f64::from(d) == delay_steps))
            .map(|r| r.2)
    } else {
        let col = REPORT_TABLE_4_2_COLUMNS.iter().position(|c| *c == controller)?;
        REPORT_TABLE_4_2.iter().find(|(d, _)| f64::from(*d) == delay_steps).map(|(_, row)| row[col])
    }
}

/// `{"mean": .., "std": ..}`.
#[derive(Serialize)]
struct MeanStd {
    mean: f64,
    std: f64,
}

struct Cells<'a>(&'a [Cell]);

impl Serialize for Cells<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for c in self.0 {
            m.serialize_entry(&c.key(), &MeanStd { mean: c.mean, std: c.std })?;
        }
        m.end()
    }
}

impl Serialize for ErrorTable {
    /// `{"<controller>": {"<delay>": {"mean": e, "std": s}}}`.
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.columns.len()))?;
        for c in &self.columns {
            m.serialize_entry(c.controller.name(), &Cells(&c.cells))?;
        }
        m.end()
    }
}

/// `{"<controller>": {"median": m, "p99": p}}`.
struct Solve<'a>(&'a [SolveTimes]);

impl Serialize for Solve<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct MedianP99 {
            median: f64,
            p99: f64,
        }
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for t in self.0 {
            m.serialize_entry(t.controller.name(), &MedianP99 { median: t.median_us, p99: t.p99_us })?;
        }
        m.end()
    }
}

/// `{"<controller>": seconds}` for controllers with constant-delay runs.
struct Wall<'a>(&'a [SolveTimes]);

impl Serialize for Wall<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        for t in self.0 {
            if let Some(w) = t.wall_s_per_run {
                m.serialize_entry(t.controller.name(), &w)?;
            }
        }
        m.end()
    }
}

/// The report's numbers, keyed like ours.
struct Report;

impl Serialize for Report {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        struct Table42;
        impl Serialize for Table42 {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                struct Col(usize);
                impl Serialize for Col {
                    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                        let mut m = s.serialize_map(Some(REPORT_TABLE_4_2.len()))?;
                        for (d, row) in REPORT_TABLE_4_2 {
                            m.serialize_entry(&d.to_string(), &row[self.0])?;
                        }
                        m.end()
                    }
                }
                let mut m = s.serialize_map(Some(REPORT_TABLE_4_2_COLUMNS.len()))?;
                for (i, c) in REPORT_TABLE_4_2_COLUMNS.iter().enumerate() {
                    m.serialize_entry(c, &Col(i))?;
                }
                m.end()
            }
        }
        struct Table43;
        impl Serialize for Table43 {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                struct VelShare;
                impl Serialize for VelShare {
                    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                        let mut m = s.serialize_map(None)?;
                        for (_, d, e) in REPORT_TABLE_4_3.iter().filter(|r| r.0 == "velocity_sharing") {
                            m.serialize_entry(&d.map_or_else(String::new, |d| d.to_string()), e)?;
                        }
                        m.end()
                    }
                }
                let mut m = s.serialize_map(Some(2))?;
                m.serialize_entry("decentralized", &REPORT_TABLE_4_3[0].2)?;
                m.serialize_entry("velocity_sharing", &VelShare)?;
                m.end()
            }
        }
        struct SolveS;
        impl Serialize for SolveS {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut m = s.serialize_map(Some(REPORT_SOLVE_S.len()))?;
                for (k, v) in REPORT_SOLVE_S {
                    m.serialize_entry(k, &v)?;
                }
                m.end()
            }
        }
        let mut m = s.serialize_struct("Report", 3)?;
        m.serialize_field("table_4_2", &Table42)?;
        m.serialize_field("table_4_3", &Table43)?;
        m.serialize_field("solve_s_per_step", &SolveS)?;
        m.end()
    }
}

/// What was run.
#[derive(Serialize)]
struct Config {
    seeds: Vec<u64>,
    loss_probability: f64,
    duration_s: Option<f64>,
    threads: usize,
    feedback: &'static str,
    constant_delay_scenario: &'static str,
    gaussian_delay_scenario: super::ScenarioChoice,
    gaussian_sigma_steps: f64,
    steps_per_run: [usize; 2],
    std: &'static str,
    solve_us: &'static str,
}

impl Serialize for FormationBenchResult {
    /// The `--json` document (see the module docs).
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let o = &self.options;
        let config = Config {
            seeds: (1..=o.seeds).collect(),
            loss_probability: o.loss_probability,
            duration_s: o.duration_s,
            threads: o.threads,
            feedback: "ekf",
            constant_delay_scenario: "scenario_1",
            gaussian_delay_scenario: o.gaussian_scenario,
            gaussian_sigma_steps: 1.0,
            steps_per_run: [self.steps.0, self.steps.1],
            std: "sample standard deviation across seeds (n - 1), 0 for one seed",
            solve_us: "wall time of every solve of every run, all agents, with `threads` runs at once",
        };
        let mut m = s.serialize_map(Some(6))?;
        m.serialize_entry("constant_delay", &self.constant_delay)?;
        m.serialize_entry("gaussian_delay", &self.gaussian_delay)?;
        m.serialize_entry("solve_us", &Solve(&self.solve_us))?;
        m.serialize_entry("wall_s_per_run", &Wall(&self.solve_us))?;
        m.serialize_entry("report", &Report)?;
        m.serialize_entry("config", &config)?;
        m.end()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::super::key_f64;
    use super::*;

    #[test]
    fn report_values_by_name_and_delay() {
        assert_eq!(report_value(false, "velocity_sharing", 0.0), Some(0.1164));
        assert_eq!(report_value(false, "velocity_sharing", 15.0), Some(0.2387));
        assert_eq!(report_value(false, "pso", 7.0), Some(0.2042));
        assert_eq!(report_value(false, "admm", 10.0), Some(0.3512));
        assert_eq!(report_value(false, "decentralized", 0.0), None);
        assert_eq!(report_value(false, "velocity_sharing", 4.0), None);
        assert_eq!(report_value(true, "velocity_sharing", 3.0), Some(0.0286));
        assert_eq!(report_value(true, "decentralized", 10.0), Some(0.0415));
        assert_eq!(report_value(true, "pso", 0.0), None);
    }

    #[test]
    fn report_json_has_every_table() {
        let v = serde_json::to_value(Report).unwrap();
        assert_eq!(v["table_4_2"]["velocity_sharing"]["0"], 0.1164);
        assert_eq!(v["table_4_2"]["pso"]["15"], 0.2376);
        assert_eq!(v["table_4_3"]["velocity_sharing"]["10"], 0.0334);
        assert_eq!(v["table_4_3"]["decentralized"], 0.0415);
        assert_eq!(v["solve_s_per_step"]["admm_fmincon"], 0.6191);
        assert_eq!(key_f64(2.5), "2.5");
    }
}
