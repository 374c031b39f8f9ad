//! What the console shows, and the flight observer that keeps it up to date.

use std::io::Write as _;
use std::sync::{Arc, Mutex, MutexGuard};

use skein_metrics::percentile;
use skein_station::observer::{EventLevel, FlightObserver, RoundView};
use skein_supervisor::{BatteryLevel, DroneState, Reason, Transition};
use skein_types::{Setpoint, State, Vec3, ellipsoidal_distance};

use crate::events::{EventLog, Level};

/// Controller step times kept for the swarm line's percentiles.
const SOLVE_WINDOW: usize = 2000;
/// Event kinds kept.
const EVENT_KINDS: usize = 200;
/// A repeated event is shown again with its count this often (ns).
const EVENT_SUMMARY_NS: u64 = 5_000_000_000;
/// Warnings are counted over this window for the drone rows (ns).
const WARNING_WINDOW_NS: u64 = 10_000_000_000;

/// One drone's row.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneRow {
    /// Name.
    pub name: String,
    /// Supervisor state and why.
    pub state: (DroneState, Reason),
    /// Estimated position (m).
    pub pos_world: Option<Vec3>,
    /// Distance from the estimate to the setpoint streamed (m).
    pub plan_dist_m: Option<f64>,
    /// Accepted mocap measurements per second over the last round (Hz).
    pub mocap_rate_hz: f64,
    /// Age of the last accepted measurement (s).
    pub mocap_age_s: Option<f64>,
    /// Link quality the drone reports (%).
    pub link_quality_pct: Option<f64>,
    /// Packets known lost over packets sent (%).
    pub link_loss_pct: f64,
    /// Last measured round trip (ms).
    pub rtt_ms: Option<f64>,
    /// Battery voltage (V) and remaining charge (%).
    pub battery: Option<(f64, Option<f64>)>,
    /// Battery level.
    pub battery_level: BatteryLevel,
    /// Last controller step (us), while it flies its mission.
    pub solve_us: Option<f64>,
    /// Warnings and errors about it in the last 10 s.
    pub warnings: u64,
}

/// The swarm line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SwarmLine {
    /// Rounds run.
    pub round: u64,
    /// Flight time (s).
    pub t_s: f64,
    /// The closest pair of drones in the air and their distance (m, collision metric).
    pub closest: Option<(usize, usize, f64)>,
    /// Controller step median and 99th percentile (us), recent steps.
    pub solve_median_us: f64,
    /// 99th percentile (us).
    pub solve_p99_us: f64,
}

/// A question the operator must answer before a command goes out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Confirm {
    /// Cut every motor.
    StopAll,
    /// Cut one drone's motors.
    Stop(usize),
}

/// Everything the console shows.
#[derive(Debug, Clone)]
pub struct ConsoleState {
    /// The config's name.
    pub title: String,
    /// Safety distance (m).
    pub r_min_m: f64,
    /// Collision metric's z scale.
    pub z_scale: f64,
    /// One row per drone.
    pub rows: Vec<DroneRow>,
    /// The swarm line.
    pub swarm: SwarmLine,
    /// Events, de-duplicated.
    pub events: EventLog,
    /// Start of the flight (ns).
    pub t0_ns: u64,
    /// Latest time seen (ns).
    pub t_ns: u64,
    /// The drone the per-drone keys act on.
    pub selected: usize,
    /// A pending confirmation.
    pub confirm: Option<Confirm>,
    /// Ctrl-C presses so far.
    pub interrupts: u32,
    /// The operator asked to quit (land all, then exit).
    pub quitting: bool,
    /// The flight is over.
    pub done: bool,
    solves_us: Vec<f64>,
}

impl ConsoleState {
    /// A console for drones `names`.
    pub fn new(title: &str, names: &[String], r_min_m: f64, z_scale: f64) -> Self {
        let row = |name: &String| DroneRow {
            name: name.clone(),
            state: (DroneState::Preflight, Reason::Start),
            pos_world: None,
            plan_dist_m: None,
            mocap_rate_hz: 0.0,
            mocap_age_s: None,
            link_quality_pct: None,
            link_loss_pct: 0.0,
            rtt_ms: None,
            battery: None,
            battery_level: BatteryLevel::Unknown,
            solve_us: None,
            warnings: 0,
        };
        Self {
            title: title.to_string(),
            r_min_m,
            z_scale,
            rows: names.iter().map(row).collect(),
            swarm: SwarmLine::default(),
            events: EventLog::new(EVENT_KINDS, EVENT_SUMMARY_NS),
            t0_ns: 0,
            t_ns: 0,
            selected: 0,
            confirm: None,
            interrupts: 0,
            quitting: false,
            done: false,
            solves_us: Vec::new(),
        }
    }

    fn on_round(&mut self, v: &RoundView<'_>) {
        self.swarm.round = v.round;
        self.t_ns = self.t_ns.max(v.t_ns);
        for (i, row) in self.rows.iter_mut().enumerate() {
            if let Some(s) = v.supervisors.get(i) {
                row.state = (s.state, s.reason);
                row.mocap_age_s = s.mocap_age_s.filter(|a| a.is_finite());
                row.battery = s.battery;
                row.battery_level = s.battery_level;
                row.link_quality_pct = s.link_quality.and_then(|q| q.0);
            }
            if let Some(l) = v.links.get(i) {
                row.link_loss_pct = if l.sent > 0 { 100.0 * l.lost as f64 / l.sent as f64 } else { 0.0 };
                row.rtt_ms = l.rtt_us.map(|us| f64::from(us) * 1e-3);
            }
            if let Some(b) = v.mocap.bodies.get(i) {
                row.mocap_rate_hz = b.rate_hz;
            }
            row.solve_us = v.drones.iter().find(|d| d.drone == i).map(|d| d.step_us);
            row.warnings = self.events.warnings_of(&row.name, self.t_ns.saturating_sub(WARNING_WINDOW_NS));
        }
        self.solves_us.extend(v.drones.iter().map(|d| d.step_us));
        let drop = self.solves_us.len().saturating_sub(SOLVE_WINDOW);
        self.solves_us.drain(..drop);
        let mut sorted = self.solves_us.clone();
        sorted.sort_by(f64::total_cmp);
        self.swarm.solve_median_us = percentile(&sorted, 50.0);
        self.swarm.solve_p99_us = percentile(&sorted, 99.0);
    }

    fn on_tick(&mut self, t_ns: u64, setpoints: &[Option<Setpoint>], estimates: &[Option<State>]) {
        self.t_ns = self.t_ns.max(t_ns);
        self.swarm.t_s = t_ns.saturating_sub(self.t0_ns) as f64 * 1e-9;
        for (i, row) in self.rows.iter_mut().enumerate() {
            let est = estimates.get(i).copied().flatten();
            row.pos_world = est.map(|e| e.pos_world);
            let sp = setpoints.get(i).copied().flatten();
            row.plan_dist_m = est.zip(sp).map(|(e, s)| (e.pos_world - s.pos_world()).norm());
        }
        let mut closest: Option<(usize, usize, f64)> = None;
        for i in 0..self.rows.len() {
            for j in i + 1..self.rows.len() {
                let up = |k: usize| self.rows[k].state.0.airborne();
                let (Some(a), Some(b), true) = (self.rows[i].pos_world, self.rows[j].pos_world, up(i) || up(j)) else {
                    continue;
                };
                let d = ellipsoidal_distance(&(a - b), self.z_scale);
                if closest.is_none_or(|c| d < c.2) {
                    closest = Some((i, j, d));
                }
            }
        }
        self.swarm.closest = closest;
    }
}

/// Shared console state, and the observer that writes it from the flight loop.
#[derive(Debug, Clone)]
pub struct ConsoleFeed(Arc<Mutex<ConsoleState>>);

impl ConsoleFeed {
    /// A feed of `state`.
    pub fn new(state: ConsoleState) -> Self {
        Self(Arc::new(Mutex::new(state)))
    }

    /// The state (a poisoned lock is recovered: the state has no invariants a panic could break).
    pub fn state(&self) -> MutexGuard<'_, ConsoleState> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A writer whose lines become events from `log` (for the process's log output, which a
    /// full-screen console cannot let through to the terminal). Levels are read from the line
    /// (`WARN`, `ERROR`), else info.
    pub fn log_writer(&self) -> LogWriter {
        LogWriter { feed: self.clone(), partial: Vec::new() }
    }
}

/// See [`ConsoleFeed::log_writer`].
#[derive(Debug)]
pub struct LogWriter {
    feed: ConsoleFeed,
    partial: Vec<u8>,
}

impl std::io::Write for LogWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.partial.extend_from_slice(buf);
        while let Some(end) = self.partial.iter().position(|b| *b == b'\n') {
            let line: Vec<u8> = self.partial.drain(..=end).collect();
            let text = String::from_utf8_lossy(&line).trim().to_string();
            let lvl = if text.contains("ERROR") {
                Level::Error
            } else if text.contains("WARN") {
                Level::Warning
            } else {
                Level::Info
            };
            let mut s = self.feed.state();
            let t = s.t_ns;
            s.events.push(t, lvl, "log", &text);
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn level(l: EventLevel) -> Level {
    match l {
        EventLevel::Info => Level::Info,
        EventLevel::Warning => Level::Warning,
        EventLevel::Error => Level::Error,
    }
}

impl FlightObserver for ConsoleFeed {
    fn on_start(&mut self, t0_ns: u64, _hold_plans: &[Arc<skein_mpc::Plan>]) {
        let mut s = self.state();
        s.t0_ns = t0_ns;
        s.t_ns = t0_ns;
    }

    fn on_round(&mut self, round: &RoundView<'_>) {
        self.state().on_round(round);
    }

    fn on_transition(&mut self, drone: usize, transition: &Transition) {
        if let Some(row) = self.state().rows.get_mut(drone) {
            row.state = (transition.to, transition.reason);
        }
    }

    fn on_tick(&mut self, t_ns: u64, setpoints: &[Option<Setpoint>], estimates: &[Option<State>]) {
        self.state().on_tick(t_ns, setpoints, estimates);
    }

    fn on_event(&mut self, t_ns: u64, lvl: EventLevel, source: &str, message: &str) {
        let mut s = self.state();
        s.t_ns = s.t_ns.max(t_ns);
        s.events.push(t_ns, level(lvl), source, message);
    }

    fn on_end(&mut self, _report: &skein_station::FlightReport) {
        self.state().done = true;
    }
}

/// Events printed to a plain terminal or a file (standard error), de-duplicated as the
/// console does, from `min_level` up.
#[derive(Debug)]
pub struct PlainEvents {
    log: EventLog,
    t0_ns: Option<u64>,
    min_level: Level,
}

impl PlainEvents {
    /// Print events of `min_level` and above.
    pub fn new(min_level: Level) -> Self {
        Self { log: EventLog::new(EVENT_KINDS, EVENT_SUMMARY_NS), t0_ns: None, min_level }
    }
}

impl FlightObserver for PlainEvents {
    fn on_start(&mut self, t0_ns: u64, _hold_plans: &[Arc<skein_mpc::Plan>]) {
        self.t0_ns = Some(t0_ns);
    }

    fn on_event(&mut self, t_ns: u64, lvl: EventLevel, source: &str, message: &str) {
        let t0 = *self.t0_ns.get_or_insert(t_ns);
        if level(lvl) < self.min_level {
            return;
        }
        if let Some(line) = self.log.push(t_ns, level(lvl), source, message) {
            // Never panics: standard error may be a closed pipe.
            let _ = writeln!(std::io::stderr(), "{:8.2} s  {line}", t_ns.saturating_sub(t0) as f64 * 1e-9);
        }
    }
}
