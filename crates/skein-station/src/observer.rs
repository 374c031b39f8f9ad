//! What the flight loop tells the outside world (the flight log, a live view).

use std::sync::Arc;

use skein_link::LinkStats;
use skein_mpc::{ActiveConstraint, Outcome, Plan};
use skein_supervisor::{BatteryLevel, DroneState, Reason, Transition};
use skein_types::{DroneId, Setpoint, State};

use crate::{formation_log::FormationRecords, swarm::FlightReport};

/// One drone's part of a round, as the observer sees it (drones flying their mission only).
#[derive(Debug, Clone, Copy)]
pub struct DroneRoundView<'a> {
    /// Which drone (index in the config).
    pub drone: usize,
    /// State estimate handed to the controller.
    pub measured: State,
    /// Neighbour plans it was given.
    pub inbox: &'a [(DroneId, Arc<Plan>)],
    /// The plan it returned.
    pub plan: &'a Plan,
    /// How.
    pub outcome: Outcome,
    /// Controller step wall time (us).
    pub step_us: f64,
    /// Active collision constraints.
    pub constraints: &'a [ActiveConstraint],
    /// The QPs it solved, when the flight records them (`mpc.solver.record`; else empty).
    pub qps: &'a [skein_mpc::DenseQp],
}

/// A round as the observer sees it.
#[derive(Debug, Clone, Copy)]
pub struct RoundView<'a> {
    /// Round number.
    pub round: u64,
    /// Round time (ns).
    pub t_ns: u64,
    /// The controllers that ran (drones flying their mission).
    pub drones: &'a [DroneRoundView<'a>],
    /// Plans shared for the other drones (take-offs, holds, landings: obstacles), by drone.
    pub shared: &'a [(usize, Arc<Plan>)],
    /// Plans controllers were seeded with since the last round (a drone starting its
    /// mission after its take-off or a hold), by drone.
    pub seeds: &'a [(usize, Arc<Plan>)],
    /// Link counters so far, every drone.
    pub links: &'a [LinkStats],
    /// Mocap counters so far.
    pub mocap: &'a MocapCounters,
    /// Every drone's supervisor.
    pub supervisors: &'a [SupervisorView],
}

/// One drone's supervisor and health at a round.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorView {
    /// State.
    pub state: DroneState,
    /// Why it is in it.
    pub reason: Reason,
    /// Since when (ns).
    pub since_ns: u64,
    /// Age of its last accepted mocap measurement (s).
    pub mocap_age_s: Option<f64>,
    /// Time since its link last heard from it (s).
    pub link_silent_s: f64,
    /// Battery voltage as reported (V) and remaining charge (%).
    pub battery: Option<(f64, Option<f64>)>,
    /// Battery level.
    pub battery_level: BatteryLevel,
    /// The link quality the drone last reported: share of packets through (%), signal (dBm).
    pub link_quality: Option<(Option<f64>, Option<f64>)>,
}

/// Mocap counters of a flight so far.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MocapCounters {
    /// Frames received.
    pub frames: u64,
    /// Body measurements the tracker rejected.
    pub rejected: u64,
    /// Per drone's rigid body, in config order.
    pub bodies: Vec<BodyMocapStats>,
}

/// One rigid body's mocap statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BodyMocapStats {
    /// The tracker's counters so far (accepted, rejected, dropouts, swaps).
    pub counters: skein_estimate::BodyCounters,
    /// Accepted measurements per second over the last round (Hz).
    pub rate_hz: f64,
    /// Last capture-to-arrival latency on the station clock (ms): the system's own latency
    /// plus the network's, from the mocap timeline.
    pub latency_ms: Option<f64>,
}

/// Severity of a flight event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventLevel {
    /// Routine.
    Info,
    /// Something went wrong and was handled.
    Warning,
    /// Something failed.
    Error,
}

/// Callbacks from [`crate::Swarm::run_observed`]; every method has an empty default.
/// Observers must be quick: they run inside the flight loop.
pub trait FlightObserver: Send {
    /// The flight starts at `t0_ns`; every drone holds `hold_plans[i]`.
    fn on_start(&mut self, _t0_ns: u64, _hold_plans: &[Arc<Plan>]) {}
    /// A round finished.
    fn on_round(&mut self, _round: &RoundView<'_>) {}
    /// A drone's supervisor changed state.
    fn on_transition(&mut self, _drone: usize, _transition: &Transition) {}
    /// A drone reported something.
    fn on_telemetry(&mut self, _drone: usize, _telemetry: &skein_link::Telemetry) {}
    /// Setpoints were streamed at `t_ns`; `estimates` are the station's state estimates.
    fn on_tick(&mut self, _t_ns: u64, _setpoints: &[Option<Setpoint>], _estimates: &[Option<State>]) {}
    /// Something worth telling a reviewer happened.
    fn on_event(&mut self, _t_ns: u64, _level: EventLevel, _source: &str, _message: &str) {}
    /// Drone `drone` flies to `goal_world` from `t_ns` on (a goal re-assigned in flight);
    /// `None`: it was taken out of the mission and others took its goal.
    fn on_goal(&mut self, _t_ns: u64, _drone: usize, _goal_world: Option<skein_types::Vec3>) {}
    /// A formation step was flown (formation flights through the station): its records so
    /// far, the newest last.
    fn on_formation(&mut self, _records: &FormationRecords) {}
    /// The flight ended.
    fn on_end(&mut self, _report: &FlightReport) {}
}

/// An observer that ignores everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoObserver;

impl FlightObserver for NoObserver {}

/// Two observers as one: every call goes to `.0`, then to `.1` (the flight log and a console).
pub struct Tee<'a>(pub &'a mut dyn FlightObserver, pub &'a mut dyn FlightObserver);

impl FlightObserver for Tee<'_> {
    fn on_start(&mut self, t0_ns: u64, hold_plans: &[Arc<Plan>]) {
        self.0.on_start(t0_ns, hold_plans);
        self.1.on_start(t0_ns, hold_plans);
    }
    fn on_round(&mut self, round: &RoundView<'_>) {
        self.0.on_round(round);
        self.1.on_round(round);
    }
    fn on_transition(&mut self, drone: usize, transition: &Transition) {
        self.0.on_transition(drone, transition);
        self.1.on_transition(drone, transition);
    }
    fn on_telemetry(&mut self, drone: usize, telemetry: &skein_link::Telemetry) {
        self.0.on_telemetry(drone, telemetry);
        self.1.on_telemetry(drone, telemetry);
    }
    fn on_tick(&mut self, t_ns: u64, setpoints: &[Option<Setpoint>], estimates: &[Option<State>]) {
        self.0.on_tick(t_ns, setpoints, estimates);
        self.1.on_tick(t_ns, setpoints, estimates);
    }
    fn on_event(&mut self, t_ns: u64, level: EventLevel, source: &str, message: &str) {
        self.0.on_event(t_ns, level, source, message);
        self.1.on_event(t_ns, level, source, message);
    }
    fn on_goal(&mut self, t_ns: u64, drone: usize, goal_world: Option<skein_types::Vec3>) {
        self.0.on_goal(t_ns, drone, goal_world);
        self.1.on_goal(t_ns, drone, goal_world);
    }
    fn on_formation(&mut self, records: &FormationRecords) {
        self.0.on_formation(records);
        self.1.on_formation(records);
    }
    fn on_end(&mut self, report: &FlightReport) {
        self.0.on_end(report);
        self.1.on_end(report);
    }
}
