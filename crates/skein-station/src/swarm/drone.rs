//! One drone of a flight as the station runs it: its link, its supervisor, the plan it flies,
//! and what the station does in each of the supervisor's states.

use std::sync::Arc;

use skein_estimate::Estimate;
use skein_link::{Command, Link, LinkUri, Telemetry};
use skein_mpc::{Intent, Plan, PlanSample};
use skein_supervisor::{BatteryLevel, DroneState, Maneuver, Observation, Reason, Supervisor, Transition};
use skein_types::{Setpoint, State, Vec3, s_to_ns};
use tokio::sync::mpsc;

use super::round::{RoundOutput, TaskMsg};
use crate::config::{FlightConfig, StartOn};

/// What flies the drone: it decides how take-offs, landings and motor stops are sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Airframe {
    /// A Crazyflie (CRTP over radio or UDP, or the in-process SITL).
    Crazyflie,
    /// A PX4 or ArduPilot vehicle over MAVLink.
    Mavlink,
}

impl Airframe {
    fn of(uri: &LinkUri) -> Self {
        match uri {
            LinkUri::MavlinkUdp { .. } | LinkUri::MavlinkSerial { .. } => Self::Mavlink,
            _ => Self::Crazyflie,
        }
    }
}

/// A normal motor stop goes out this many times to a Crazyflie (it cannot confirm one) ...
const CRAZYFLIE_STOPS: u32 = 3;
/// ... and is repeated this often to a MAVLink vehicle until it reports disarmed (ns).
const MAVLINK_STOP_PERIOD_NS: u64 = 500_000_000;
/// An emergency stop goes out this many times.
const EMERGENCY_STOPS: u32 = 3;
/// Measurements rejected in a row after which the estimate is not trusted.
const INCONSISTENT_REJECTS: u32 = 3;
/// Shortest landing (s).
const MIN_LANDING_S: f64 = 0.5;
/// A streamed MAVLink landing aims this far below the floor (m).
const PRESS_DOWN_M: f64 = 0.05;
/// Slower than this (m/s), a landing descends at once; faster, it stops first.
const STILL_MPS: f64 = 0.05;

/// How long a descent from `from` to `spot` takes at the landing speed (s).
fn descent_s(from: Vec3, spot: Vec3, lc: &Lifecycle) -> f64 {
    skein_supervisor::transfer_duration_s((from - spot).norm(), lc.landing_speed_mps).max(MIN_LANDING_S)
}

/// The lifecycle settings of a flight, from its config.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Lifecycle {
    pub takeoff_speed_mps: f64,
    pub landing_speed_mps: f64,
    pub onboard_takeoff: bool,
    pub acc_max_mps2: Vec3,
    /// A drone further than this from its plan (m) is where its estimate says, not its plan.
    pub tracking_tol_m: f64,
}

impl Lifecycle {
    pub fn of(cfg: &FlightConfig) -> Self {
        Self {
            takeoff_speed_mps: cfg.fly.takeoff_speed_mps,
            landing_speed_mps: cfg.fly.landing_speed_mps,
            onboard_takeoff: cfg.fly.onboard_takeoff,
            acc_max_mps2: cfg.mpc.acc_max_mps2,
            tracking_tol_m: cfg.mpc.replan_pos_m,
        }
    }
}

/// One drone at run time.
pub(crate) struct Drone {
    pub name: String,
    pub airframe: Airframe,
    pub start_world: Vec3,
    pub link: Box<dyn Link>,
    pub tx: mpsc::Sender<TaskMsg>,
    pub rx: mpsc::Receiver<RoundOutput>,
    pub sup: Supervisor,
    /// The plan it flies (the controller's while flying, a take-off, hold or landing otherwise).
    pub plan: Option<Arc<Plan>>,
    /// The plan its controller holds as its own: its last output, or the plan it was seeded with.
    pub ctrl_plan: Option<Arc<Plan>>,
    /// The take-off or landing in progress.
    pub maneuver: Option<Maneuver>,
    /// The firmware flies `plan` itself (Crazyflie high-level commander): nothing is streamed.
    pub onboard: bool,
    pub last_setpoint: Option<Setpoint>,
    heard: u64,
    heard_ns: u64,
    pub battery: Option<(f64, Option<f64>)>,
    pub battery_level: BatteryLevel,
    /// The last link quality the drone reported (%, dBm).
    pub link_quality: Option<(Option<f64>, Option<f64>)>,
    pub reports_armed: Option<bool>,
    pub reports_landed: Option<bool>,
    stops_sent: u32,
    last_stop_ns: u64,
    pub solver_failures: u32,
    pub too_close: bool,
    pub link_failure_reported: bool,
    /// Whether the link's compromise was reported as an event.
    pub link_compromise_reported: bool,
    /// A landing that stops first: when its descent starts (ns) and where it touches down.
    descent_at: Option<(u64, Vec3)>,
    /// The last link error since the swarm last reported one.
    pub link_error: Option<String>,
}

impl Drone {
    /// Drone `i` of `cfg` on `link`, its controller task behind `tx`/`rx`.
    pub fn new(
        cfg: &FlightConfig,
        i: usize,
        link: Box<dyn Link>,
        (tx, rx): (mpsc::Sender<TaskMsg>, mpsc::Receiver<RoundOutput>),
        t_ns: u64,
    ) -> Self {
        let d = &cfg.drones[i];
        let initial = if cfg.fly.start == StartOn::Air { DroneState::Flying } else { DroneState::Preflight };
        let fence = (cfg.mpc.workspace_min, cfg.mpc.workspace_max);
        Self {
            name: d.name.clone(),
            airframe: Airframe::of(&d.uri),
            start_world: d.start_world,
            link,
            tx,
            rx,
            sup: Supervisor::new(cfg.safety, fence, cfg.fly.floor_z_m, initial, t_ns),
            plan: None,
            ctrl_plan: None,
            maneuver: None,
            onboard: false,
            last_setpoint: None,
            heard: 0,
            heard_ns: t_ns,
            battery: None,
            battery_level: BatteryLevel::Unknown,
            link_quality: None,
            reports_armed: None,
            reports_landed: None,
            stops_sent: 0,
            last_stop_ns: 0,
            solver_failures: 0,
            too_close: false,
            link_failure_reported: false,
            link_compromise_reported: false,
            descent_at: None,
            link_error: None,
        }
    }

    /// True once the link has heard anything from the drone.
    pub fn ever_heard(&self) -> bool {
        self.heard > 0
    }

    /// Time since the link last heard from the drone (s).
    pub fn silent_s(&self, t_ns: u64) -> f64 {
        t_ns.saturating_sub(self.heard_ns) as f64 * 1e-9
    }

    /// Take in the link's telemetry; notes when the drone was last heard (acks included).
    pub fn take_telemetry(&mut self, t_ns: u64, telemetry: &[Telemetry], cfg: &FlightConfig) {
        let s = self.link.stats();
        let heard = s.received + s.acked;
        if heard != self.heard {
            self.heard = heard;
            self.heard_ns = t_ns;
        }
        for tm in telemetry {
            match *tm {
                Telemetry::Battery { volts, remaining_pct, .. } => {
                    self.battery = Some((volts, remaining_pct));
                    let cells = (self.airframe == Airframe::Crazyflie).then_some(1);
                    self.battery_level = cfg.safety.battery.level(volts, remaining_pct, cells);
                }
                Telemetry::Status { armed, landed, .. } => {
                    self.reports_armed = armed.or(self.reports_armed);
                    self.reports_landed = landed.or(self.reports_landed);
                }
                Telemetry::LinkQuality { quality_pct, rssi_dbm, .. } => {
                    self.link_quality = Some((quality_pct, rssi_dbm));
                }
                Telemetry::State { .. } | Telemetry::Mode { .. } | Telemetry::Text { .. } => {}
            }
        }
    }

    /// What the supervisor is told at `t_ns`.
    pub fn observe(&self, t_ns: u64, est: Option<&Estimate>) -> Observation {
        Observation {
            mocap_age_s: est.map(|e| e.age_s),
            estimate_ok: est.is_some_and(|e| e.state.is_finite() && e.rejected_in_row < INCONSISTENT_REJECTS),
            pos_world: est.map(|e| e.state.pos_world),
            vel_world: est.map_or(Vec3::zeros(), |e| e.state.vel_world),
            link_silent_s: self.silent_s(t_ns),
            link_ready: self.link.ready(),
            link_failed: self.link.failure().is_some(),
            link_compromised: self.link.compromised().is_some(),
            too_close: self.too_close,
            solver_failures: self.solver_failures,
            battery: self.battery_level,
            reports_landed: self.reports_landed,
            motors_stopped: self.motors_stopped(),
            maneuver: self.maneuver,
        }
    }

    fn motors_stopped(&self) -> bool {
        match self.airframe {
            Airframe::Crazyflie => self.stops_sent >= CRAZYFLIE_STOPS,
            Airframe::Mavlink => self.reports_armed == Some(false),
        }
    }

    /// Send `cmd`; a failure is kept for the swarm to report as an event (de-duplicated by
    /// whoever watches, not printed per tick).
    pub fn send(&mut self, t_ns: u64, cmd: &Command) {
        if let Err(e) = self.link.send(t_ns, cmd) {
            self.link_error = Some(format!("command not sent: {e}"));
        }
    }

    /// Where the drone is at `t_ns`: its plan while it tracks it (within `tracking_tol_m` of
    /// a trusted estimate, or without one), else its estimate.
    fn now_sample(&self, t_ns: u64, est: Option<&Estimate>, lc: &Lifecycle) -> PlanSample {
        let z = Vec3::zeros();
        let trusted = est.filter(|e| e.age_s <= self.sup.config().mocap_hold_s && e.state.is_finite());
        let at_estimate =
            |e: &Estimate, v: Vec3| PlanSample { pos_world: e.state.pos_world, vel_world: v, acc_world: z };
        match (&self.plan, trusted) {
            (Some(p), Some(e)) => {
                let s = p.sample(t_ns);
                let tracks = (s.pos_world - e.state.pos_world).norm() <= lc.tracking_tol_m;
                if tracks { s } else { at_estimate(e, e.state.vel_world) }
            }
            (Some(p), None) => p.sample(t_ns),
            (None, Some(e)) => at_estimate(e, z),
            (None, None) => PlanSample { pos_world: self.start_world, vel_world: z, acc_world: z },
        }
    }

    /// Where the drone would touch down if it landed now: below where it is.
    pub fn below(&self, t_ns: u64, est: Option<&Estimate>, lc: &Lifecycle) -> Vec3 {
        let p = self.now_sample(t_ns, est, lc).pos_world;
        Vec3::new(p.x, p.y, self.sup.ground_z_m())
    }

    /// A lost drone's obstacle follows its trusted estimate (its own failsafe flies it).
    pub fn follow_estimate(&mut self, t_ns: u64, est: Option<&Estimate>, lc: &Lifecycle) {
        let hold_s = self.sup.config().mocap_hold_s;
        let Some(e) = est.filter(|e| e.age_s <= hold_s && e.state.is_finite()) else { return };
        let plan = Plan::brake(t_ns, e.state.pos_world, e.state.vel_world, lc.acc_max_mps2);
        let goal = plan.sample(plan.end_ns()).pos_world;
        let intent = Intent { goal_world: goal, stuck: false, obstacle_m: Some(0.0) };
        self.plan = Some(Arc::new(plan.with_intent(intent)));
    }

    /// Do what entering `tr.to` asks; returns the plan to seed the controller with when the
    /// drone (re)starts flying its mission. A landing touches down at `spot` (the swarm picks
    /// it: below the drone unless another drone is, or will be, on the floor there).
    pub fn enter(
        &mut self,
        tr: &Transition,
        t_ns: u64,
        est: Option<&Estimate>,
        lc: &Lifecycle,
        spot: Vec3,
    ) -> Option<Arc<Plan>> {
        use DroneState as S;
        let obstacle = |plan: Plan, goal: Vec3| {
            Arc::new(plan.with_intent(Intent { goal_world: goal, stuck: false, obstacle_m: Some(0.0) }))
        };
        match tr.to {
            S::Preflight => {}
            S::Armed => self.send(t_ns, &Command::Arm),
            S::TakingOff => {
                let from = self.now_sample(t_ns, est, lc);
                let to = Vec3::new(from.pos_world.x, from.pos_world.y, self.start_world.z);
                let duration_s = skein_supervisor::transfer_duration_s(to.z - from.pos_world.z, lc.takeoff_speed_mps);
                self.fly_move(t_ns, from, to, duration_s, lc);
                if self.onboard {
                    self.send(t_ns, &Command::Takeoff { height_m: to.z, duration_s });
                }
            }
            S::Flying => {
                self.maneuver = None;
                self.onboard = false;
                return self.plan.clone();
            }
            S::Holding => {
                // Without a trusted estimate (or a solution, or a controller) there is nothing
                // to replan from: hold on the committed plan, which the neighbours planned round
                // (the robust controller's ends at rest). An operator's hold, or two drones too
                // close, stop the drone where it is.
                let blind = matches!(
                    tr.reason,
                    Reason::MocapStale | Reason::EstimateInconsistent | Reason::SolverFailing | Reason::ControllerLost
                );
                let committed = self.plan.as_ref().is_some_and(|p| p.end_ns() > t_ns && !self.onboard);
                if !(blind && committed) {
                    let s = self.now_sample(t_ns, est, lc);
                    let brake = Plan::brake(t_ns, s.pos_world, s.vel_world, lc.acc_max_mps2);
                    self.plan = Some(obstacle(brake, s.pos_world));
                }
                self.maneuver = None;
                self.onboard = false;
            }
            S::EmergencyLanding if tr.from == S::Landing => {} // the same descent, now blind
            S::Landing | S::EmergencyLanding => {
                let from = self.now_sample(t_ns, est, lc);
                if from.vel_world.norm() <= STILL_MPS {
                    self.descend(t_ns, from.pos_world, spot, lc);
                } else {
                    // Stop first (streamed), then descend from where it stopped.
                    let brake = Plan::brake(t_ns, from.pos_world, from.vel_world, lc.acc_max_mps2);
                    let (t_go, stop) = (brake.end_ns(), brake.sample(brake.end_ns()).pos_world);
                    self.plan = Some(obstacle(brake, stop));
                    self.onboard = false;
                    self.descent_at = Some((t_go, spot));
                    let end_ns = t_go + s_to_ns(descent_s(stop, spot, lc));
                    self.maneuver = Some(Maneuver { end_ns, target_world: spot });
                }
            }
            S::Landed => {
                let s = self.now_sample(t_ns, est, lc);
                self.plan = Some(obstacle(Plan::brake(t_ns, s.pos_world, Vec3::zeros(), lc.acc_max_mps2), s.pos_world));
                self.maneuver = None;
                self.onboard = false;
                self.stops_sent = 0;
                self.stop_motors(t_ns);
            }
            S::Stopped => {
                self.maneuver = None;
                self.onboard = false;
                if tr.reason != Reason::MotorsStopped {
                    for _ in 0..EMERGENCY_STOPS {
                        self.send(t_ns, &Command::EmergencyStop);
                    }
                }
            }
            S::Lost => {
                let s = self.now_sample(t_ns, est, lc);
                let p = est.map_or(s.pos_world, |e| e.state.pos_world);
                self.plan = Some(obstacle(Plan::brake(t_ns, p, Vec3::zeros(), lc.acc_max_mps2), p));
                self.maneuver = None;
                self.onboard = false;
            }
        }
        None
    }

    /// Descend from rest at `from` to `spot`: on board for a Crazyflie when configured and
    /// straight down (its high-level commander lands vertically), streamed otherwise.
    fn descend(&mut self, t_ns: u64, from: Vec3, spot: Vec3, lc: &Lifecycle) {
        // A PX4 or ArduPilot vehicle lands (its land detector, then a disarm it accepts) only
        // once it sits on the floor: aim a little below it, as PX4's offboard docs advise.
        let spot = if self.airframe == Airframe::Mavlink { spot - Vec3::new(0.0, 0.0, PRESS_DOWN_M) } else { spot };
        let duration_s = descent_s(from, spot, lc);
        let rest = PlanSample { pos_world: from, vel_world: Vec3::zeros(), acc_world: Vec3::zeros() };
        self.fly_move(t_ns, rest, spot, duration_s, lc);
        self.onboard &= (from.xy() - spot.xy()).norm() < 0.01;
        if self.onboard {
            self.send(t_ns, &Command::NotifyStop);
            self.send(t_ns, &Command::Land { height_m: spot.z, duration_s });
        }
    }

    /// Start a take-off or landing from `from` to `to` over `duration_s`: on board for a
    /// Crazyflie when configured, streamed otherwise. Neighbours see the move either way.
    fn fly_move(&mut self, t_ns: u64, from: PlanSample, to: Vec3, duration_s: f64, lc: &Lifecycle) {
        let plan = Plan::transfer(t_ns, from, to, duration_s)
            .unwrap_or_else(|_| Plan::brake(t_ns, from.pos_world, Vec3::zeros(), lc.acc_max_mps2))
            .with_intent(Intent { goal_world: to, stuck: false, obstacle_m: Some(0.0) });
        self.maneuver = Some(Maneuver { end_ns: t_ns + s_to_ns(duration_s), target_world: to });
        self.plan = Some(Arc::new(plan));
        self.onboard = lc.onboard_takeoff && self.airframe == Airframe::Crazyflie;
    }

    fn stop_motors(&mut self, t_ns: u64) {
        self.send(t_ns, &Command::StopMotors);
        self.stops_sent += 1;
        self.last_stop_ns = t_ns;
    }

    /// What to send at the link tick `t_ns`; returns the setpoint streamed, if any.
    pub fn stream(
        &mut self,
        t_ns: u64,
        est: Option<&Estimate>,
        lc: &Lifecycle,
        non_finite: &mut u64,
    ) -> Option<Setpoint> {
        use DroneState as S;
        let landing = matches!(self.sup.state(), S::Landing | S::EmergencyLanding);
        match self.descent_at.take() {
            Some((t_go, spot)) if landing && t_ns >= t_go => {
                let stop = self.plan.as_ref().map_or(spot, |p| p.sample(t_ns).pos_world);
                self.descend(t_ns, stop, spot, lc);
            }
            Some(pending) if landing => self.descent_at = Some(pending),
            _ => {}
        }
        match self.sup.state() {
            S::Armed if self.airframe == Airframe::Mavlink => {
                // PX4 engages offboard only under a stream: hold where it sits.
                let p = est.map_or(self.start_world, |e| e.state.pos_world);
                let sp = Setpoint::hover(Vec3::new(p.x, p.y, self.sup.ground_z_m())).ok()?;
                self.send(t_ns, &Command::Setpoint(sp));
                Some(sp)
            }
            S::TakingOff | S::Flying | S::Holding | S::Landing | S::EmergencyLanding if !self.onboard => {
                let plan = self.plan.as_ref()?;
                let sp = match plan.setpoint(t_ns) {
                    Ok(sp) => sp,
                    Err(_) => {
                        *non_finite += 1;
                        self.last_setpoint?
                    }
                };
                self.last_setpoint = Some(sp);
                self.send(t_ns, &Command::Setpoint(sp));
                Some(sp)
            }
            S::Landed if !self.motors_stopped() => {
                let due = match self.airframe {
                    Airframe::Crazyflie => true,
                    Airframe::Mavlink => t_ns.saturating_sub(self.last_stop_ns) >= MAVLINK_STOP_PERIOD_NS,
                };
                if due {
                    self.stop_motors(t_ns);
                }
                None
            }
            _ => None,
        }
    }

    /// The plan neighbours see for a drone that is not flying its mission: its take-off,
    /// hold or landing, marked as an obstacle with room for how far it may have drifted.
    pub fn obstacle_plan(&self, extra_m: f64) -> Option<Arc<Plan>> {
        let plan = self.plan.as_ref()?;
        let mut intent = plan.intent().copied().unwrap_or(Intent {
            goal_world: plan.sample(plan.end_ns()).pos_world,
            stuck: false,
            obstacle_m: None,
        });
        intent.obstacle_m = Some(extra_m);
        Some(Arc::new(plan.as_ref().clone().with_intent(intent)))
    }

    /// Record the outcome of a controller round.
    pub fn on_solve(&mut self, plan: Arc<Plan>, failed: bool) {
        self.solver_failures = if failed { self.solver_failures + 1 } else { 0 };
        self.ctrl_plan = Some(plan.clone());
        self.plan = Some(plan);
    }

    /// The estimate as the controller sees it: the tracker's, else at rest at the plan.
    pub fn measured(&self, t_ns: u64, est: Option<&Estimate>) -> State {
        let planned = || self.plan.as_ref().map_or(self.start_world, |p| p.sample(t_ns).pos_world);
        est.map_or_else(|| State::at_rest(planned()), |e| e.state)
    }
}
