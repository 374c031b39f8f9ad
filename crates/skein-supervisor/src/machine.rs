//! The state machine of one drone.

use skein_types::Vec3;

use crate::{BatteryLevel, DroneState, Reason, SafetyConfig, Transition};

/// What the station knows about a drone at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Age of the last accepted mocap measurement (s); `None`: never tracked.
    pub mocap_age_s: Option<f64>,
    /// The tracker trusts the estimate (no run of rejected measurements).
    pub estimate_ok: bool,
    /// The position estimate (m), if any.
    pub pos_world: Option<Vec3>,
    /// The velocity estimate (m/s).
    pub vel_world: Vec3,
    /// Time since the link last heard from the drone (s).
    pub link_silent_s: f64,
    /// The link flies streamed setpoints (a PX4 in offboard and armed; a Crazyflie at once).
    pub link_ready: bool,
    /// The link will never fly (e.g. the vehicle refused offboard).
    pub link_failed: bool,
    /// Someone else speaks as the drone on its link: bring it down.
    pub link_compromised: bool,
    /// The estimate is closer than r_min to a neighbour's.
    pub too_close: bool,
    /// Controller rounds in a row without a usable solution.
    pub solver_failures: u32,
    /// Battery.
    pub battery: BatteryLevel,
    /// The drone's own landed state, where it reports one.
    pub reports_landed: Option<bool>,
    /// The motor stop is confirmed (MAVLink: disarmed) or delivered (Crazyflie).
    pub motors_stopped: bool,
    /// The take-off or landing being flown: when it ends (ns) and where (m).
    pub maneuver: Option<Maneuver>,
}

/// A take-off or landing in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Maneuver {
    /// End time (ns).
    pub end_ns: u64,
    /// Where it ends (m).
    pub target_world: Vec3,
}

impl Observation {
    /// A drone seen just now at `pos_world`, at rest, link fine, battery unknown.
    pub fn healthy(pos_world: Vec3) -> Self {
        Self {
            mocap_age_s: Some(0.0),
            estimate_ok: true,
            pos_world: Some(pos_world),
            vel_world: Vec3::zeros(),
            link_silent_s: 0.0,
            link_ready: true,
            link_failed: false,
            link_compromised: false,
            too_close: false,
            solver_failures: 0,
            battery: BatteryLevel::Unknown,
            reports_landed: None,
            motors_stopped: false,
            maneuver: None,
        }
    }
}

/// A lifecycle step the station (or an operator) asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// Preflight passed: allow the motors.
    Arm,
    /// Take off (every link is ready).
    Takeoff,
    /// Land (from the ground: just stop the motors).
    Land,
    /// Stop and hold in the air.
    Hold,
    /// Fly the mission again after a hold.
    Resume,
    /// Cut the motors now.
    EmergencyStop,
}

/// The supervisor of one drone.
#[derive(Debug, Clone)]
pub struct Supervisor {
    cfg: SafetyConfig,
    fence_min: Vec3,
    fence_max: Vec3,
    ground_z_m: f64,
    state: DroneState,
    reason: Reason,
    since_ns: u64,
    last_good_ns: Option<u64>,
}

impl Supervisor {
    /// A supervisor starting in `initial` at `t_ns`, for a drone whose workspace is the box
    /// `fence_min..fence_max` and whose body rests at height `ground_z_m` on the floor.
    pub fn new(cfg: SafetyConfig, fence: (Vec3, Vec3), ground_z_m: f64, initial: DroneState, t_ns: u64) -> Self {
        let mut fence_min = fence.0;
        fence_min.z = fence_min.z.min(ground_z_m);
        Self {
            cfg,
            fence_min,
            fence_max: fence.1,
            ground_z_m,
            state: initial,
            reason: Reason::Start,
            since_ns: t_ns,
            last_good_ns: None,
        }
    }

    /// Current state.
    pub fn state(&self) -> DroneState {
        self.state
    }

    /// Why the drone is in its state.
    pub fn reason(&self) -> Reason {
        self.reason
    }

    /// When it entered it (ns).
    pub fn since_ns(&self) -> u64 {
        self.since_ns
    }

    /// The height its body rests at on the floor (m).
    pub fn ground_z_m(&self) -> f64 {
        self.ground_z_m
    }

    /// Set the height its body rests at (preflight measures it).
    pub fn set_ground_z_m(&mut self, ground_z_m: f64) {
        if ground_z_m.is_finite() {
            self.ground_z_m = ground_z_m;
            self.fence_min.z = self.fence_min.z.min(ground_z_m);
        }
    }

    /// The thresholds.
    pub fn config(&self) -> &SafetyConfig {
        &self.cfg
    }

    /// How long the mocap has not been trusted at `t_ns` (s; infinite if never).
    pub fn mocap_bad_s(&self, t_ns: u64) -> f64 {
        self.last_good_ns.map_or(f64::INFINITY, |g| t_ns.saturating_sub(g) as f64 * 1e-9)
    }

    fn go(&mut self, t_ns: u64, to: DroneState, reason: Reason) -> Option<Transition> {
        self.go_since(t_ns, t_ns, to, reason)
    }

    /// [`Self::go`] for a cause that became true at `trigger_ns`.
    fn go_since(&mut self, t_ns: u64, trigger_ns: u64, to: DroneState, reason: Reason) -> Option<Transition> {
        let from = std::mem::replace(&mut self.state, to);
        self.reason = reason;
        self.since_ns = t_ns;
        Some(Transition { t_ns, trigger_ns: trigger_ns.min(t_ns), from, to, reason })
    }

    /// When the mocap had been untrusted for `after_s` (ns).
    fn mocap_bad_at(&self, after_s: f64) -> u64 {
        self.last_good_ns.map_or(0, |g| g.saturating_add((after_s * 1e9) as u64))
    }

    /// Ask for a lifecycle step; `None` when it does not apply in the current state.
    pub fn request(&mut self, t_ns: u64, request: Request, reason: Reason) -> Option<Transition> {
        use DroneState as S;
        match (request, self.state) {
            (_, S::Stopped) => None,
            (Request::EmergencyStop, _) => self.go(t_ns, S::Stopped, reason),
            (Request::Arm, S::Preflight) => self.go(t_ns, S::Armed, reason),
            (Request::Takeoff, S::Armed) => self.go(t_ns, S::TakingOff, reason),
            (Request::Land, S::Preflight | S::Armed) => self.go(t_ns, S::Landed, reason),
            (Request::Land, S::TakingOff | S::Flying | S::Holding) => self.go(t_ns, S::Landing, reason),
            (Request::Hold, S::TakingOff | S::Flying) => self.go(t_ns, S::Holding, reason),
            (Request::Resume, S::Holding) if self.mocap_bad_s(t_ns) <= self.cfg.mocap_hold_s => {
                self.go(t_ns, S::Flying, reason)
            }
            _ => None,
        }
    }

    /// Take in what the station observed at `t_ns`; returns the transition it makes, if any.
    pub fn update(&mut self, t_ns: u64, obs: &Observation) -> Option<Transition> {
        if self.state.is_final() {
            return None;
        }
        let speed_ok = obs.vel_world.norm() <= self.cfg.estimate_speed_max_mps;
        if let Some(age) = obs.mocap_age_s.filter(|a| a.is_finite() && *a <= self.cfg.mocap_hold_s)
            && obs.estimate_ok
            && speed_ok
        {
            self.last_good_ns = Some(t_ns.saturating_sub((age * 1e9) as u64));
        }
        let mocap_reason = if obs.estimate_ok && speed_ok { Reason::MocapStale } else { Reason::EstimateInconsistent };
        self.link(t_ns, obs)
            .or_else(|| self.fences(t_ns, obs))
            .or_else(|| self.battery(t_ns, obs))
            .or_else(|| self.progress(t_ns, obs, mocap_reason))
    }

    /// A trusted position, if the mocap is trusted now.
    fn trusted_pos(&self, t_ns: u64, obs: &Observation) -> Option<Vec3> {
        obs.pos_world.filter(|_| self.mocap_bad_s(t_ns) <= self.cfg.mocap_hold_s)
    }

    /// Down on the floor: as the drone itself reports it where it does (a PX4 refuses to
    /// disarm before its land detector agrees), else as the mocap sees it.
    fn on_ground(&self, t_ns: u64, obs: &Observation) -> bool {
        let seen_down = self.trusted_pos(t_ns, obs).is_some_and(|p| {
            p.z <= self.ground_z_m + self.cfg.touchdown_height_m && obs.vel_world.norm() <= self.cfg.touchdown_speed_mps
        });
        obs.reports_landed.unwrap_or(seen_down)
    }

    fn link(&mut self, t_ns: u64, obs: &Observation) -> Option<Transition> {
        use DroneState as S;
        let silent = obs.link_silent_s > self.cfg.link_timeout_s;
        match self.state {
            S::Preflight | S::Stopped => None,
            S::Lost if silent => None,
            S::Lost if self.on_ground(t_ns, obs) => self.go(t_ns, S::Landed, Reason::LinkRecovered),
            S::Lost if self.trusted_pos(t_ns, obs).is_some() => self.go(t_ns, S::Landing, Reason::LinkRecovered),
            S::Lost => self.go(t_ns, S::EmergencyLanding, Reason::LinkRecovered),
            _ if silent => {
                let over_ns = ((obs.link_silent_s - self.cfg.link_timeout_s) * 1e9) as u64;
                self.go_since(t_ns, t_ns.saturating_sub(over_ns), S::Lost, Reason::LinkLost)
            }
            // Land while the link still carries our setpoints; never take off.
            S::Armed if obs.link_compromised => self.go(t_ns, S::Landed, Reason::LinkCompromised),
            S::TakingOff | S::Flying | S::Holding if obs.link_compromised => {
                self.go(t_ns, S::Landing, Reason::LinkCompromised)
            }
            _ => None,
        }
    }

    /// How far `p` is outside the fence box (m; 0 inside).
    fn outside_m(&self, p: &Vec3) -> f64 {
        (0..3).map(|a| (self.fence_min[a] - p[a]).max(p[a] - self.fence_max[a]).max(0.0)).fold(0.0, f64::max)
    }

    fn fences(&mut self, t_ns: u64, obs: &Observation) -> Option<Transition> {
        use DroneState as S;
        if !self.state.airborne() || self.state == S::Lost {
            return None;
        }
        let out = self.outside_m(&self.trusted_pos(t_ns, obs)?);
        if out > self.cfg.hard_fence_margin_m {
            return self.go(t_ns, S::Stopped, Reason::HardFence);
        }
        let landing = matches!(self.state, S::Landing | S::EmergencyLanding);
        if out > self.cfg.geofence_margin_m && !landing {
            return self.go(t_ns, S::Landing, Reason::Geofence);
        }
        None
    }

    fn battery(&mut self, t_ns: u64, obs: &Observation) -> Option<Transition> {
        use DroneState as S;
        let flying = matches!(self.state, S::TakingOff | S::Flying | S::Holding);
        if flying && obs.battery == BatteryLevel::Critical {
            return self.go(t_ns, S::Landing, Reason::BatteryCritical);
        }
        None
    }

    /// The lifecycle's own progress and the per-state rungs of the ladder.
    fn progress(&mut self, t_ns: u64, obs: &Observation, mocap_reason: Reason) -> Option<Transition> {
        use DroneState as S;
        let bad_s = self.mocap_bad_s(t_ns);
        let in_state_s = t_ns.saturating_sub(self.since_ns) as f64 * 1e-9;
        let past_end_s = |m: &Option<Maneuver>| m.map(|m| t_ns as f64 * 1e-9 - m.end_ns as f64 * 1e-9);
        match self.state {
            S::Armed if obs.link_failed => self.go(t_ns, S::Landed, Reason::LinkFailed),
            S::TakingOff | S::Flying if bad_s > self.cfg.mocap_hold_s => {
                self.go_since(t_ns, self.mocap_bad_at(self.cfg.mocap_hold_s), S::Holding, mocap_reason)
            }
            S::TakingOff => {
                let late = past_end_s(&obs.maneuver)?;
                let target = obs.maneuver.map(|m| m.target_world)?;
                let there = obs.pos_world.is_some_and(|p| (p - target).norm() <= self.cfg.takeoff_tol_m);
                if late >= 0.0 && there {
                    self.go(t_ns, S::Flying, Reason::TakeoffComplete)
                } else if late > self.cfg.takeoff_timeout_s {
                    self.go(t_ns, S::Landing, Reason::TakeoffTimeout)
                } else {
                    None
                }
            }
            S::Flying if obs.too_close => self.go(t_ns, S::Holding, Reason::Separation),
            S::Flying if obs.solver_failures >= self.cfg.solver_hold_rounds => {
                self.go(t_ns, S::Holding, Reason::SolverFailing)
            }
            S::Holding if bad_s > self.cfg.mocap_land_s => {
                self.go_since(t_ns, self.mocap_bad_at(self.cfg.mocap_land_s), S::EmergencyLanding, mocap_reason)
            }
            S::Holding
                if matches!(self.reason, Reason::MocapStale | Reason::EstimateInconsistent)
                    && bad_s <= self.cfg.mocap_hold_s =>
            {
                self.go(t_ns, S::Flying, Reason::MocapRecovered)
            }
            S::Holding if self.reason == Reason::SolverFailing && in_state_s > self.cfg.solver_land_s => {
                self.go(t_ns, S::Landing, Reason::SolverFailing)
            }
            S::Landing if bad_s > self.cfg.mocap_land_s => {
                self.go_since(t_ns, self.mocap_bad_at(self.cfg.mocap_land_s), S::EmergencyLanding, mocap_reason)
            }
            S::Landing | S::EmergencyLanding if self.on_ground(t_ns, obs) => {
                self.go(t_ns, S::Landed, Reason::Touchdown)
            }
            S::Landing | S::EmergencyLanding => {
                let late = past_end_s(&obs.maneuver).unwrap_or(in_state_s);
                (late > self.cfg.landing_time_limit_s).then_some(())?;
                self.go(t_ns, S::Landed, Reason::LandingTimeLimit)
            }
            S::Landed if obs.motors_stopped => self.go(t_ns, S::Stopped, Reason::MotorsStopped),
            S::Landed if in_state_s > self.cfg.stop_timeout_s => self.go(t_ns, S::Stopped, Reason::StopTimeout),
            _ => None,
        }
    }
}
