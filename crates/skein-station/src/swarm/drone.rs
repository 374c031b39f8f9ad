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

/// The lifecycle settings of a flight, from its config.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Lifecycle {
    pub takeoff_speed_mps: f64,
    pub landing_speed_mps: f64,
    pub onboard_takeoff: bool,
    pub acc_max_mps2: Vec3,
}

impl Lifecycle {
    pub fn of(cfg: &FlightConfig) -> Self {
        Self {
            takeoff_speed_mps: cfg.fly.takeoff_speed_mps,
            landing_speed_mps: cfg.fly.landing_speed_mps,
            onboard_takeoff: cfg.fly.onboard_takeoff,
            acc_max_mps2: cfg.mpc.acc_max_mps2,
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
    /// The take-off or landing in progress.
    pub maneuver: Option<Maneuver>,
    /// The firmware flies `plan` itself (Crazyflie high-level commander): nothing is streamed.
    pub onboard: bool,
    pub last_setpoint: Option<Setpoint>,
    heard: u64,
    heard_ns: u64,
    pub battery: Option<(f64, Option<f64>)>,
    pub battery_level: BatteryLevel,
    pub reports_armed: Option<bool>,
    pub reports_landed: Option<bool>,
    stops_sent: u32,
    last_stop_ns: u64,
    pub solver_failures: u32,
    pub too_close: bool,
    pub link_failure_reported: bool,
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
            maneuver: None,
            onboard: false,
            last_setpoint: None,
            heard: 0,
            heard_ns: t_ns,
            battery: None,
            battery_level: BatteryLevel::Unknown,
            reports_armed: None,
            reports_landed: None,
            stops_sent: 0,
            last_stop_ns: 0,
            solver_failures: 0,
            too_close: false,
            link_failure_reported: false,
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
                Telemetry::State { .. } | Telemetry::Mode { .. } => {}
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

    fn send(&mut self, t_ns: u64, cmd: &Command) {
        if let Err(e) = self.link.send(t_ns, cmd) {
            tracing::warn!(drone = %self.name, error = %e, "command not sent");
        }
    }

    /// Where the drone is meant to be at `t_ns`: its plan, else its estimate at rest.
    fn now_sample(&self, t_ns: u64, est: Option<&Estimate>) -> PlanSample {
        match (&self.plan, est) {
            (Some(p), _) => p.sample(t_ns),
            (None, Some(e)) => {
                PlanSample { pos_world: e.state.pos_world, vel_world: Vec3::zeros(), acc_world: Vec3::zeros() }
            }
            (None, None) => {
                PlanSample { pos_world: self.start_world, vel_world: Vec3::zeros(), acc_world: Vec3::zeros() }
            }
        }
    }

    /// Do what entering `tr.to` asks; returns the plan to seed the controller with when the
    /// drone (re)starts flying its mission.
    pub fn enter(&mut self, tr: &Transition, t_ns: u64, est: Option<&Estimate>, lc: &Lifecycle) -> Option<Arc<Plan>> {
        use DroneState as S;
        let obstacle = |plan: Plan, goal: Vec3| {
            Arc::new(plan.with_intent(Intent { goal_world: goal, stuck: false, obstacle_m: Some(0.0) }))
        };
        match tr.to {
            S::Preflight => {}
            S::Armed => self.send(t_ns, &Command::Arm),
            S::TakingOff => {
                let from = self.now_sample(t_ns, est);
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
                let s = self.now_sample(t_ns, est);
                self.plan = Some(obstacle(Plan::brake(t_ns, s.pos_world, s.vel_world, lc.acc_max_mps2), s.pos_world));
                self.maneuver = None;
                self.onboard = false;
            }
            S::EmergencyLanding if tr.from == S::Landing => {} // the same descent, now blind
            S::Landing | S::EmergencyLanding => {
                let from = self.now_sample(t_ns, est);
                let to = Vec3::new(from.pos_world.x, from.pos_world.y, self.sup.ground_z_m());
                let d = skein_supervisor::transfer_duration_s(from.pos_world.z - to.z, lc.landing_speed_mps);
                let duration_s = d.max(MIN_LANDING_S);
                self.fly_move(t_ns, from, to, duration_s, lc);
                if self.onboard {
                    self.send(t_ns, &Command::NotifyStop);
                    self.send(t_ns, &Command::Land { height_m: to.z, duration_s });
                }
            }
            S::Landed => {
                let s = self.now_sample(t_ns, est);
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
                let s = self.now_sample(t_ns, est);
                let p = est.map_or(s.pos_world, |e| e.state.pos_world);
                self.plan = Some(obstacle(Plan::brake(t_ns, p, Vec3::zeros(), lc.acc_max_mps2), p));
                self.maneuver = None;
                self.onboard = false;
            }
        }
        None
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
    pub fn stream(&mut self, t_ns: u64, est: Option<&Estimate>, non_finite: &mut u64) -> Option<Setpoint> {
        use DroneState as S;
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
        self.plan = Some(plan);
    }

    /// The estimate as the controller sees it: the tracker's, else at rest at the plan.
    pub fn measured(&self, t_ns: u64, est: Option<&Estimate>) -> State {
        est.map_or_else(|| State::at_rest(self.now_sample(t_ns, None).pos_world), |e| e.state)
    }
}
