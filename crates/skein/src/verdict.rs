//! One verdict, and its exit code, for `skein sim`, `skein fly` and `skein report`.
//!
//! | code | meaning |
//! |---|---|
//! | 0 | clean: every drone arrived, no pair closer than r_min, a ground flight landed every drone with its motors stopped, and a real flight's summary rests on fresh mocap |
//! | 1 | nothing to judge: a bad config, a refused preflight, an unreadable log, an I/O error |
//! | 2 | unsafe end: a drone lost, its motors cut, fallen (SITL), or the mission aborted |
//! | 3 | not every drone arrived |
//! | 4 | separation violated: a pair came closer than r_min |
//! | 5 | the verdict cannot be trusted: the log is incomplete, or a real flight's estimates rested on held or rejected mocap too long |
//!
//! When several apply, the code is the first of 4, 2, 5, 3; the message names them all.

use skein_metrics::Summary;
use skein_station::{
    FlightConfig, FlightReport,
    report::{FlightKind, SwarmReport},
};
use skein_supervisor::{DroneState, Reason, Transition};

/// Least share of a drone's time in the air on fresh mocap for a real flight's summary to count.
pub(crate) const COVERAGE_MIN: f64 = 0.9;

/// A flight (or log) that did not end clean: its exit code and why.
#[derive(Debug)]
pub(crate) struct Unclean {
    /// Exit code, 2 to 5.
    pub code: u8,
    /// Every finding, joined.
    pub why: String,
}

impl std::fmt::Display for Unclean {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.why)
    }
}

impl std::error::Error for Unclean {}

/// What was found wrong, by kind.
#[derive(Debug, Default)]
pub(crate) struct Findings {
    separation: Vec<String>,
    unsafe_end: Vec<String>,
    untrusted: Vec<String>,
    not_arrived: Vec<String>,
}

impl Findings {
    /// Nothing wrong yet.
    pub(crate) fn new() -> Self {
        Self::default()
    }

    /// A drone lost, cut, fallen, or the mission aborted (code 2).
    pub(crate) fn unsafe_end(&mut self, why: String) {
        self.unsafe_end.push(why);
    }

    /// The record cannot be trusted (code 5).
    pub(crate) fn untrusted(&mut self, why: String) {
        self.untrusted.push(why);
    }

    /// The log is incomplete (code 5), for each of `gaps`; nothing if there are none.
    pub(crate) fn incomplete(&mut self, gaps: &[String]) {
        if !gaps.is_empty() {
            self.untrusted(format!("the log is incomplete: {}", gaps.join("; ")));
        }
    }

    /// Not every drone arrived (code 3).
    pub(crate) fn not_arrived(&mut self, why: String) {
        self.not_arrived.push(why);
    }

    /// Arrival and separation from a summary (codes 3 and 4); `interrupted` flights (Ctrl-C)
    /// need not arrive.
    pub(crate) fn summary(&mut self, s: &Summary, r_min_m: f64, interrupted: bool) {
        self.separation_of(s.collisions, s.min_distance_m, r_min_m);
        self.arrival_of(s.reached, s.agents, interrupted);
    }

    fn separation_of(&mut self, collisions: usize, min_distance_m: f64, r_min_m: f64) {
        if collisions > 0 {
            self.separation
                .push(format!("{collisions} pair(s) came closer than r_min = {r_min_m} m (min {min_distance_m:.3} m)"));
        }
    }

    fn arrival_of(&mut self, reached: usize, agents: usize, interrupted: bool) {
        if reached < agents && !interrupted {
            self.not_arrived.push(format!("{reached} of {agents} drones arrived"));
        }
    }

    /// `skein report`: what the log cannot vouch for (`gaps`, code 5), separation from its
    /// samples wherever it has them (a collision in part of a flight is one), and arrival and
    /// lifecycle only from a complete log: a log cut short does not hold how the flight ended,
    /// except an abort it logged.
    pub(crate) fn logged(&mut self, cfg: &FlightConfig, r: &SwarmReport, gaps: &[String]) {
        let (s, life) = (&r.summary, &r.lifecycle);
        self.incomplete(gaps);
        if let (Some(n), Some(d)) = (s.collisions, s.min_distance_m) {
            self.separation_of(n, d, cfg.mpc.r_min_m);
        }
        if !gaps.is_empty() {
            if let Some(why) = &life.aborted {
                self.unsafe_end(format!("the station aborted the mission: {why}"));
            }
            return;
        }
        let interrupted = interrupted(&life.transitions);
        if let Some(reached) = s.reached {
            self.arrival_of(reached, s.agents, interrupted);
            let real = r.contents.kind == FlightKind::RealSwarm;
            if real && r.completed == Some(false) && !interrupted && reached == s.agents {
                self.not_arrived("the mission did not complete in time".into());
            }
        }
        self.end_states(cfg, &life.final_states, life.aborted.as_deref());
    }

    /// Every drone of a ground flight landed with its motors stopped; the mission not aborted.
    pub(crate) fn lifecycle(&mut self, cfg: &FlightConfig, r: &FlightReport) {
        let states: Vec<Option<(DroneState, Reason)>> = r.final_states.iter().copied().map(Some).collect();
        self.end_states(cfg, &states, r.aborted.as_deref());
    }

    /// [`Self::lifecycle`] from each drone's final state, `None` where it is not known.
    fn end_states(&mut self, cfg: &FlightConfig, states: &[Option<(DroneState, Reason)>], aborted: Option<&str>) {
        let ground = cfg.fly.start == skein_station::config::StartOn::Ground;
        for (d, end) in cfg.drones.iter().zip(states.iter().chain(std::iter::repeat(&None))) {
            match end {
                Some((state, reason)) => {
                    let landed = *state == DroneState::Stopped && *reason == Reason::MotorsStopped;
                    if ground && !landed {
                        self.unsafe_end(format!("{} ended {state} ({reason})", d.name));
                    }
                }
                None if ground => self.untrusted(format!("how {} ended is not in the log", d.name)),
                None => {}
            }
        }
        if let Some(why) = aborted {
            self.unsafe_end(format!("the station aborted the mission: {why}"));
        }
    }

    /// A real flight's summary comes from the station's estimates: each drone must have been on
    /// fresh mocap for at least [`COVERAGE_MIN`] of its time in the air.
    pub(crate) fn coverage(&mut self, cfg: &FlightConfig, r: &FlightReport) {
        let poor: Vec<String> = cfg
            .drones
            .iter()
            .zip(&r.mocap_coverage)
            .filter_map(|(d, c)| {
                c.fraction().filter(|f| *f < COVERAGE_MIN).map(|f| format!("{} {:.1} %", d.name, f * 100.0))
            })
            .collect();
        if !poor.is_empty() {
            self.untrusted(format!(
                "the summary rests on held or rejected mocap: fresh mocap for only {} of the time in the air (needs {:.0} %)",
                poor.join(", "),
                COVERAGE_MIN * 100.0
            ));
        }
    }

    /// `Ok` when clean, else the verdict with every finding.
    pub(crate) fn verdict(self) -> Result<(), Unclean> {
        let groups = [(4, self.separation), (2, self.unsafe_end), (5, self.untrusted), (3, self.not_arrived)];
        let code = groups.iter().find(|(_, v)| !v.is_empty()).map(|(c, _)| *c);
        let why: Vec<String> = groups.into_iter().flat_map(|(_, v)| v).collect();
        match code {
            None => Ok(()),
            Some(code) => Err(Unclean { code, why: why.join("; ") }),
        }
    }
}

/// The operator (Ctrl-C, SIGTERM, a console land or stop) ended the mission early: not arriving
/// is not a fault then.
pub(crate) fn interrupted(transitions: &[(usize, Transition)]) -> bool {
    transitions.iter().any(|(_, t)| {
        t.reason == Reason::Shutdown
            || (t.reason == Reason::Operator && matches!(t.to, DroneState::Landing | DroneState::Stopped))
    })
}

/// The coverage line of a summary: the share of the time in the air on fresh mocap, over every
/// drone and the lowest.
pub(crate) fn coverage_line(cfg: &FlightConfig, r: &FlightReport) -> Option<String> {
    let (air, fresh) = r.mocap_coverage.iter().fold((0, 0), |(a, f), c| (a + c.airborne_ticks, f + c.fresh_ticks));
    if air == 0 {
        return None;
    }
    let lowest = cfg
        .drones
        .iter()
        .zip(&r.mocap_coverage)
        .filter_map(|(d, c)| c.fraction().map(|f| (d.name.as_str(), f)))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    Some(format!(
        "  mocap        {:.1} % of the time in the air on fresh mocap (lowest {} {:.1} %)",
        fresh as f64 / air as f64 * 100.0,
        lowest.0,
        lowest.1 * 100.0
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(reached: usize, collisions: usize) -> Summary {
        let qp = skein_metrics::QpStats { count: 0, median_us: 0.0, p99_us: 0.0, max_us: 0.0 };
        Summary {
            agents: 4,
            reached,
            transition_time_s: None,
            min_distance_m: 0.1,
            collisions,
            qp,
            sim_time_s: 1.0,
            wall_time_s: 1.0,
        }
    }

    #[test]
    fn the_code_is_the_gravest_finding_and_the_message_names_them_all() {
        let mut f = Findings::new();
        f.summary(&summary(4, 0), 0.2, false);
        assert!(f.verdict().is_ok());
        let mut f = Findings::new();
        f.summary(&summary(2, 0), 0.2, false);
        assert_eq!(f.verdict().unwrap_err().code, 3);
        let mut f = Findings::new();
        f.summary(&summary(2, 0), 0.2, true);
        assert!(f.verdict().is_ok(), "an interrupted flight need not arrive");
        let mut f = Findings::new();
        f.summary(&summary(2, 1), 0.2, false);
        f.unsafe_end("cf1 ended lost".into());
        f.untrusted("log truncated".into());
        let e = f.verdict().unwrap_err();
        assert_eq!(e.code, 4);
        assert!(e.why.contains("closer than r_min") && e.why.contains("cf1 ended lost") && e.why.contains("2 of 4"));
        let mut f = Findings::new();
        f.summary(&summary(2, 0), 0.2, false);
        f.untrusted("log truncated".into());
        assert_eq!(f.verdict().unwrap_err().code, 5);
    }

    /// A complete log of lab-4 (a ground flight) as `skein report` reads it, every drone landed.
    fn logged() -> (FlightConfig, SwarmReport) {
        use skein_station::report::{LogContents, LoggedLifecycle, ReportSummary};
        let text = include_str!("../../../configs/sim/lab-4.toml");
        let cfg = FlightConfig::parse(text, "lab-4.toml", "lab-4").unwrap();
        let n = cfg.drones.len();
        let contents = LogContents {
            kind: FlightKind::SitlSwarm,
            file_bytes: 1,
            messages: 1,
            log_time_s: Some([0.0, 16.0]),
            mission_s: 30.0,
            rounds: 75,
            planned_rounds: None,
            samples: 100,
            end_s: Some(16.0),
            truncated: None,
            damaged: vec![],
            summary_intact: true,
        };
        let summary = ReportSummary {
            agents: n,
            reached: Some(n),
            transition_time_s: Some(3.5),
            min_distance_m: Some(0.3),
            collisions: Some(0),
            qp: None,
            sim_time_s: Some(10.0),
            wall_time_s: Some(1.0),
            log: None,
        };
        let lifecycle = LoggedLifecycle {
            transitions: vec![],
            final_states: vec![Some((DroneState::Stopped, Reason::MotorsStopped)); n],
            aborted: None,
        };
        (cfg, SwarmReport { contents, summary, lifecycle, completed: Some(true) })
    }

    fn code(cfg: &FlightConfig, r: &SwarmReport) -> Option<u8> {
        let mut f = Findings::new();
        f.logged(cfg, r, &r.contents.gaps());
        f.verdict().err().map(|u| u.code)
    }

    #[test]
    fn a_log_is_judged_as_sim_and_fly_judge_the_flight() {
        let (cfg, clean) = logged();
        assert_eq!(code(&cfg, &clean), None);
        let mut r = clean.clone();
        r.summary.reached = Some(3);
        assert_eq!(code(&cfg, &r), Some(3), "not every drone arrived");
        let mut r = clean.clone();
        r.lifecycle.final_states[1] = Some((DroneState::Lost, Reason::LinkLost));
        assert_eq!(code(&cfg, &r), Some(2), "a drone ended lost");
        let mut r = clean.clone();
        r.lifecycle.final_states[1] = None;
        assert_eq!(code(&cfg, &r), Some(5), "how a drone ended is not in the log");
        let mut r = clean.clone();
        r.contents.end_s = None;
        r.summary.reached = Some(0);
        r.lifecycle.final_states[0] = Some((DroneState::Flying, Reason::TakeoffComplete));
        assert_eq!(code(&cfg, &r), Some(5), "cut short: neither arrival nor the end can be judged");
        r.lifecycle.aborted = Some("geofence".into());
        assert_eq!(code(&cfg, &r), Some(2), "an abort the log holds counts");
        r.summary.collisions = Some(1);
        assert_eq!(code(&cfg, &r), Some(4), "a collision in part of a flight is one");
        r.contents.samples = 0;
        r.summary.min_distance_m = None;
        r.summary.collisions = None;
        r.lifecycle.aborted = None;
        assert_eq!(code(&cfg, &r), Some(5), "no samples: nothing but untrusted");
    }
}
