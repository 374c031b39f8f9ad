//! One simulated Crazyflie: its firmware where the flight lifecycle meets it, the onboard
//! cascaded position controller, and the quadrotor plant on a floor.
//!
//! Rules and where they come from (bitcraze/crazyflie-firmware, `src/modules/src/`):
//! - `supervisor.c`, `supervisor_state_machine.c` ([`supervisor`]): arming (a drone spawned on
//!   the ground is disarmed; setpoints are not flown, and counted, until the arm request),
//!   the setpoint watchdog (500 ms level out, 2 s motors off and locked, only while flying),
//!   the emergency stop (locked until reboot) and its 1 s keep-alive watchdog, landed -> reset -> disarmed 3 s after thrust
//!   went idle, the 30 s pre-flight timeout, and the info bitfield.
//! - `stabilizer.c`: each step the high-level commander proposes a setpoint when the drone may
//!   fly; setpoints are zeroed while it may not; the supervisor overrides them (level out,
//!   null) and motors run only in the armed states.
//! - `commander.c`: priorities (disabled 0 < high-level 1 < CRTP 2): a setpoint is taken if
//!   its priority is at least the current one, and one above the high-level commander's stops
//!   the planner; `commanderRelaxPriority` drops to the high-level commander's priority.
//! - `crtp_commander.c`: notify-setpoints-stop relaxes the priority at once: its
//!   `remain_valid_ms` is ignored ("an artifact of the old pull-based high-level commander").
//! - `crtp_commander_generic.c`: the stop setpoint (type 0) is a zero setpoint: motors off,
//!   fresh, at CRTP priority (the drone is not locked; the next setpoint spins them again).
//! - `crtp_commander_high_level.c`, `planner.c`, `pptraj.c` ([`planner`]): take-off, land,
//!   go-to and stop; commands are refused (`EBUSY`) while the drone may not fly; take-off only
//!   from an idle planner, land unless already landing; the planner's start is its last
//!   setpoint while flying a trajectory, else the state estimate; an idle planner asks for
//!   motors off (a null setpoint at high-level priority), so a landing ends with the motors
//!   off and a notify-setpoints-stop with nothing planned drops the drone.
//!
//! - `pm_stm32f4.c` ([`power`]): the power state from the battery; the parameters a drone
//!   serves and which of them take effect; [`tables`]: the log and parameter TOCs.
//!
//! The high-level commander and supervisor run every physics step (the firmware: 100 Hz).

pub mod planner;
pub mod supervisor;
pub mod tables;

mod control;
mod power;
#[cfg(test)]
mod tests;

pub use control::OnboardGains;
pub use power::{CRITICAL_LOW_VOLTAGE_V, LOW_TIMEOUT_NS, LOW_VOLTAGE_V, ParamRefused, PmState};

use skein_dynamics::{Quadrotor, QuadrotorParams, QuadrotorState};
use skein_types::{NonFinite, Setpoint, Vec3};

use crate::{
    battery::Battery,
    crash::{CRASH_HEIGHT_M, CRASH_IMPACT_MPS, CrashCause},
};
use control::{Controller, Demand};
use planner::{HlEval, HlTrajectory};
use supervisor::{Supervisor, SupervisorState};

pub use supervisor::{WATCHDOG_LEVEL_NS, WATCHDOG_SHUTDOWN_NS};

/// `COMMANDER_PRIORITY_DISABLE`, `_HIGHLEVEL` (= `_LOWEST`), `_CRTP`.
const PRIORITY_DISABLE: u8 = 0;
const PRIORITY_HIGHLEVEL: u8 = 1;
const PRIORITY_CRTP: u8 = 2;
/// `EBUSY`: the answer of a high-level command while the drone may not fly.
const EBUSY: u8 = 16;
/// `DEFAULT_EMERGENCY_STOP_WATCHDOG_TIMEOUT` (ns).
const ESTOP_WATCHDOG_NS: u64 = 1_000_000_000;

/// How a simulated drone starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Spawn {
    /// In the air at its start position, armed, motors on, holding it (the floor at z = 0).
    Hovering,
    /// At rest on the floor at height `floor_z_m` under its start (x, y), motors off, disarmed.
    OnGround {
        /// Height of the floor (m).
        floor_z_m: f64,
    },
}

/// What drives the motors of a drone whose autopilot is modelled elsewhere (a MAVLink vehicle
/// of `px4::Px4Model` on this airframe): the Crazyflie firmware is then bypassed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// Motors off (disarmed).
    MotorsOff,
    /// Fly this setpoint with the onboard position controller.
    Track(Setpoint),
}

/// Why a high-level command was refused (its answer code on CRTP: [`HlError::code`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum HlError {
    /// The drone may not fly (not armed, locked, crashed): `EBUSY`.
    #[error("the drone may not fly")]
    Busy,
    /// The planner is in the wrong state (take-off while flying, land while landing).
    #[error("the planner refused the command in its current state")]
    Rejected,
}

impl HlError {
    /// The firmware's answer code (`EBUSY` = 16, or 1 from the planner).
    pub fn code(self) -> u8 {
        match self {
            Self::Busy => EBUSY,
            Self::Rejected => 1,
        }
    }
}

/// The high-level planner's state (`enum trajectory_state`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerState {
    /// Produces no setpoints.
    Disabled,
    /// Stopped: asks for motors off.
    Idle,
    /// Flying a take-off or go-to (holds its end when done).
    Flying,
    /// Landing: goes idle at the end.
    Landing,
}

/// Who wrote the commander's setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    Boot,
    Crtp,
    HighLevel,
}

/// The commander's setpoint queue of one (`None` = the null setpoint: motors off).
#[derive(Debug, Clone, Copy)]
struct Slot {
    sp: Option<Setpoint>,
    source: Source,
    t_ns: u64,
    priority: u8,
}

/// The high-level commander.
#[derive(Debug, Clone)]
struct HighLevel {
    state: PlannerState,
    traj: Option<HlTrajectory>,
    /// The "last setpoint" it plans from (`pos`, `vel`, `yaw` of the firmware).
    last: HlEval,
}

/// A simulated Crazyflie.
#[derive(Debug, Clone)]
pub struct CrazyflieSim {
    plant: Quadrotor,
    /// True state.
    pub state: QuadrotorState,
    ctrl: Controller,
    floor_z_m: f64,
    sup: Supervisor,
    slot: Slot,
    hl: HighLevel,
    external: Option<Drive>,
    thrust_n: f64,
    t_ns: u64,
    on_floor: bool,
    pending_crash: Option<CrashCause>,
    estop_watchdog_ns: Option<u64>,
    ignored_setpoints: u64,
    ext_poses: u64,
    battery: Battery,
    power: power::Power,
    params: Vec<skein_link::crtp::Value>,
}

/// A crash the drone had at one step: it met the floor (see [`crate::Crash`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrashEvent {
    /// When (ns).
    pub t_ns: u64,
    /// Speed at the floor (m/s).
    pub impact_mps: f64,
    /// Why.
    pub cause: CrashCause,
}

impl CrazyflieSim {
    /// A Crazyflie hovering at `pos_world` at time `t_ns`, holding that position.
    pub fn hovering(pos_world: Vec3, t_ns: u64, tilt_max_deg: f64) -> Result<Self, NonFinite> {
        Self::new(pos_world, Spawn::Hovering, t_ns, tilt_max_deg)
    }

    /// A Crazyflie spawned as `spawn` at `start_world` (on the ground: its x and y) at `t_ns`.
    pub fn new(start_world: Vec3, spawn: Spawn, t_ns: u64, tilt_max_deg: f64) -> Result<Self, NonFinite> {
        let zero = Vec3::zeros();
        let (pos_world, floor_z_m, sup, slot) = match spawn {
            Spawn::Hovering => {
                let slot = Slot {
                    sp: Some(Setpoint::hover(start_world)?),
                    source: Source::Crtp,
                    t_ns,
                    priority: PRIORITY_CRTP,
                };
                (start_world, 0.0, Supervisor::new(SupervisorState::Flying, true, Some(t_ns)), slot)
            }
            Spawn::OnGround { floor_z_m } => {
                if !floor_z_m.is_finite() {
                    return Err(NonFinite("floor height"));
                }
                let slot = Slot { sp: None, source: Source::Boot, t_ns: 0, priority: PRIORITY_DISABLE };
                let pos = Vec3::new(start_world.x, start_world.y, floor_z_m);
                (pos, floor_z_m, Supervisor::new(SupervisorState::PreFlChecksPassed, false, None), slot)
            }
        };
        if !skein_types::all_finite(&pos_world) {
            return Err(NonFinite("start position"));
        }
        Ok(Self {
            plant: Quadrotor { params: QuadrotorParams::crazyflie() },
            state: QuadrotorState { pos_world, vel_world: zero, rpy_rad: zero },
            ctrl: Controller::new(tilt_max_deg),
            floor_z_m,
            sup,
            slot,
            hl: HighLevel { state: PlannerState::Idle, traj: None, last: HlEval::at_rest(pos_world, 0.0) },
            external: None,
            thrust_n: if matches!(spawn, Spawn::Hovering) { 1.0 } else { 0.0 },
            t_ns,
            on_floor: pos_world.z <= floor_z_m,
            pending_crash: None,
            estop_watchdog_ns: None,
            ignored_setpoints: 0,
            ext_poses: 0,
            battery: Battery::default(),
            power: power::Power::default(),
            params: power::boot_params(),
        })
    }

    /// Give the drone this battery.
    pub fn with_battery(mut self, battery: Battery) -> Self {
        self.battery = battery;
        self
    }

    /// `commanderSetSetpoint`: taken if `priority` is at least the current one.
    fn commander_set(&mut self, t_ns: u64, sp: Option<Setpoint>, priority: u8, source: Source) {
        if priority < self.slot.priority {
            return;
        }
        self.slot = Slot { sp, source, t_ns, priority };
        if priority > PRIORITY_HIGHLEVEL {
            self.hl.state = PlannerState::Idle;
        }
    }

    /// A streamed setpoint (CRTP generic commander) received at `t_ns`.
    pub fn set_setpoint(&mut self, t_ns: u64, sp: Setpoint) {
        if !self.sup.state.can_fly() {
            self.ignored_setpoints += 1;
        }
        self.commander_set(t_ns, Some(sp), PRIORITY_CRTP, Source::Crtp);
    }

    /// The stop setpoint (generic type 0): motors off at CRTP priority.
    pub fn stop_setpoint(&mut self, t_ns: u64) {
        self.commander_set(t_ns, None, PRIORITY_CRTP, Source::Crtp);
    }

    /// Notify-setpoints-stop: control goes back to the high-level commander at once
    /// (`commanderRelaxPriority`; the firmware ignores `remain_valid_ms`).
    pub fn notify_setpoints_stop(&mut self) {
        self.hl.last = self.estimate();
        self.slot.priority = PRIORITY_HIGHLEVEL;
    }

    /// The supervisor's arm (or disarm) request; true when accepted.
    pub fn request_arming(&mut self, do_arm: bool) -> bool {
        self.sup.request_arming(do_arm)
    }

    /// The supervisor's crash-recovery request; true when accepted.
    pub fn request_crash_recovery(&mut self) -> bool {
        self.sup.request_crash_recovery()
    }

    /// Emergency stop: motors off, locked until reboot.
    pub fn emergency_stop(&mut self) {
        self.sup.emergency_stop = true;
    }

    /// The emergency-stop watchdog's keep-alive: once sent, a gap of 1 s stops the drone as an
    /// emergency stop does (`checkEmergencyStopWatchdog`, `supervisor.c`).
    pub fn emergency_stop_watchdog(&mut self, t_ns: u64) {
        self.estop_watchdog_ns = Some(t_ns);
    }

    fn estimate(&self) -> HlEval {
        HlEval { vel_world: self.state.vel_world, ..HlEval::at_rest(self.state.pos_world, self.state.rpy_rad.z) }
    }

    fn hl_blocked(&self) -> Result<(), HlError> {
        if self.sup.state.can_fly() { Ok(()) } else { Err(HlError::Busy) }
    }

    /// High-level take-off to the absolute height `height_m` in `duration_s`; `yaw_rad`
    /// `None` keeps the current yaw.
    pub fn hl_takeoff(
        &mut self,
        t_ns: u64,
        height_m: f64,
        yaw_rad: Option<f64>,
        duration_s: f64,
    ) -> Result<(), HlError> {
        self.hl_blocked()?;
        if self.hl.state != PlannerState::Idle {
            return Err(HlError::Rejected);
        }
        let last = self.hl.last;
        let yaw = yaw_rad.unwrap_or(last.yaw_rad);
        self.hl.traj = Some(HlTrajectory::vertical(t_ns, last.pos_world, last.yaw_rad, height_m, yaw, duration_s));
        self.hl.state = PlannerState::Flying;
        Ok(())
    }

    /// High-level landing to the absolute height `height_m` in `duration_s` (then motors off).
    pub fn hl_land(&mut self, t_ns: u64, height_m: f64, yaw_rad: Option<f64>, duration_s: f64) -> Result<(), HlError> {
        self.hl_blocked()?;
        if self.hl.state == PlannerState::Landing {
            return Err(HlError::Rejected);
        }
        let last = self.hl.last;
        let yaw = yaw_rad.unwrap_or(last.yaw_rad);
        self.hl.traj = Some(HlTrajectory::vertical(t_ns, last.pos_world, last.yaw_rad, height_m, yaw, duration_s));
        self.hl.state = PlannerState::Landing;
        Ok(())
    }

    /// High-level go-to (`go_to_2`).
    pub fn hl_go_to(
        &mut self,
        t_ns: u64,
        target_world: Vec3,
        yaw_rad: f64,
        duration_s: f64,
        relative: bool,
        linear: bool,
    ) -> Result<(), HlError> {
        self.hl_blocked()?;
        let from = match (self.hl.state, self.hl.traj) {
            (PlannerState::Flying | PlannerState::Landing, Some(traj)) => traj.eval(t_ns),
            _ => HlEval { acc_world: Vec3::zeros(), yaw_rate_rps: 0.0, ..self.hl.last },
        };
        self.hl.traj = Some(HlTrajectory::go_to(t_ns, &from, target_world, yaw_rad, duration_s, relative, linear));
        self.hl.state = PlannerState::Flying;
        Ok(())
    }

    /// High-level stop: the planner goes idle (and asks for motors off).
    pub fn hl_stop(&mut self) {
        self.hl.state = PlannerState::Idle;
    }

    /// Fly as told by an autopilot modelled elsewhere from now on (the firmware is bypassed).
    pub fn drive(&mut self, drive: Drive) {
        self.external = Some(drive);
    }

    /// An external pose arrived (mocap forwarded by the station). The simulated estimator is
    /// perfect, so the pose is only counted: tests check that forwarding reaches the drone.
    pub fn external_pose(&mut self) {
        self.ext_poses += 1;
    }

    /// External poses received so far.
    pub fn external_poses(&self) -> u64 {
        self.ext_poses
    }

    /// True once the motors are off until reboot (emergency stop or watchdog shutdown).
    pub fn is_locked(&self) -> bool {
        matches!(self.sup.state, SupervisorState::Locked | SupervisorState::ExceptFreeFall)
    }

    /// The arming request is active.
    pub fn is_armed(&self) -> bool {
        self.sup.armed
    }

    /// Flying as the supervisor sees it (thrust above idle within the last 2 s).
    pub fn is_flying(&self) -> bool {
        self.sup.state.is_flying()
    }

    /// Crashed (until a crash-recovery request).
    pub fn is_crashed(&self) -> bool {
        self.sup.crashed
    }

    /// The supervisor's state.
    pub fn supervisor_state(&self) -> SupervisorState {
        self.sup.state
    }

    /// The supervisor's info bitfield, as cflib's `Supervisor.read_bitfield` reads it.
    pub fn info_bitfield(&self) -> u16 {
        let mut hl = 0u16;
        if matches!(self.hl.state, PlannerState::Flying | PlannerState::Landing) {
            hl |= 0x100;
        }
        if self.hl.traj.is_some_and(|t| t.is_finished(self.t_ns)) {
            hl |= 0x200;
        }
        if self.hl.state == PlannerState::Disabled {
            hl |= 0x400;
        }
        self.sup.info_bitfield(hl)
    }

    /// The high-level planner's state.
    pub fn planner_state(&self) -> PlannerState {
        self.hl.state
    }

    /// The trajectory the high-level commander flies or last flew.
    pub fn hl_trajectory(&self) -> Option<&HlTrajectory> {
        self.hl.traj.as_ref()
    }

    /// Streamed setpoints received while the drone could not fly them (e.g. before arming).
    pub fn ignored_setpoints(&self) -> u64 {
        self.ignored_setpoints
    }

    /// The motors produced thrust at the last step.
    pub fn motors_on(&self) -> bool {
        self.thrust_n > 0.0
    }

    /// Resting on the floor at the last step.
    pub fn on_floor(&self) -> bool {
        self.on_floor
    }

    /// Height of the floor (m).
    pub fn floor_z_m(&self) -> f64 {
        self.floor_z_m
    }

    /// Battery cell voltage (V).
    pub fn battery_v(&self) -> f64 {
        self.battery.cell_v()
    }

    /// The high-level commander's step: a setpoint for the commander, if it has one.
    fn hl_tick(&mut self, t_ns: u64) -> Option<Option<Setpoint>> {
        match (self.hl.state, self.hl.traj) {
            (PlannerState::Flying | PlannerState::Landing, Some(traj)) => {
                if self.hl.state == PlannerState::Landing && traj.is_finished(t_ns) {
                    self.hl.state = PlannerState::Idle;
                }
                let ev = traj.eval(t_ns);
                self.hl.last = ev;
                match Setpoint::new(ev.pos_world, ev.vel_world, ev.acc_world, ev.yaw_rad) {
                    Ok(sp) => Some(Some(sp)),
                    Err(_) => {
                        self.hl.state = PlannerState::Disabled;
                        None
                    }
                }
            }
            (PlannerState::Idle, _) => {
                self.hl.last = self.estimate();
                Some(None)
            }
            _ => {
                self.hl.last = self.estimate();
                None
            }
        }
    }

    /// The stabilizer's step of the firmware: what the motors are asked for.
    fn firmware_demand(&mut self, t_ns: u64) -> Demand {
        if self.estop_watchdog_ns.is_some_and(|l| t_ns >= l + ESTOP_WATCHDOG_NS) {
            self.sup.emergency_stop = true;
        }
        let can_fly = self.sup.state.can_fly();
        if can_fly && let Some(sp) = self.hl_tick(t_ns) {
            self.commander_set(t_ns, sp, PRIORITY_HIGHLEVEL, Source::HighLevel);
        }
        let age_ns = if can_fly { t_ns.saturating_sub(self.slot.t_ns) } else { t_ns };
        self.sup.update(t_ns, self.thrust_n > 0.0, age_ns);
        let state = self.sup.state;
        match (can_fly && state.motors_allowed(), self.slot.sp) {
            (true, Some(sp)) if state == SupervisorState::WarningLevelOut => Demand::LevelOut(sp),
            (true, Some(sp)) => Demand::Track(sp),
            _ => Demand::Off,
        }
    }

    /// Why the motors stopped at this step.
    fn stop_cause(&self) -> CrashCause {
        if self.external.is_some() {
            return CrashCause::Disarmed;
        }
        match self.sup.state {
            SupervisorState::Locked | SupervisorState::ExceptFreeFall if self.sup.emergency_stop => {
                CrashCause::EmergencyStop
            }
            SupervisorState::Locked | SupervisorState::ExceptFreeFall => CrashCause::Watchdog,
            s if !s.motors_allowed() => CrashCause::Disarmed,
            _ => match self.slot.source {
                Source::Crtp => CrashCause::StopSetpoint,
                Source::HighLevel => CrashCause::HighLevelStop,
                Source::Boot => CrashCause::Disarmed,
            },
        }
    }

    /// Advance by `dt_s` ending at `t_ns` under external force `f_ext_world` (N); returns the
    /// crash, if the drone met the floor as one.
    pub fn step(&mut self, t_ns: u64, dt_s: f64, f_ext_world: &Vec3) -> Option<CrashEvent> {
        self.t_ns = t_ns;
        let demand = match self.external {
            Some(Drive::MotorsOff) => Demand::Off,
            Some(Drive::Track(sp)) => Demand::Track(sp),
            None => self.firmware_demand(t_ns),
        };
        let u = self.ctrl.output(&self.plant.params, &self.state, &demand, dt_s);
        let height_m = self.state.pos_world.z - self.floor_z_m;
        if self.thrust_n > 0.0 && u.thrust_n <= 0.0 && height_m > CRASH_HEIGHT_M {
            self.pending_crash = Some(self.stop_cause());
        } else if u.thrust_n > 0.0 {
            self.pending_crash = None;
            self.battery.drain(dt_s);
        }
        self.thrust_n = u.thrust_n;
        self.power.update(t_ns, self.battery.cell_v());
        let before = self.state.pos_world;
        self.plant.step(&mut self.state, &u, f_ext_world, dt_s);
        let touching = self.state.pos_world.z <= self.floor_z_m;
        let arrived = touching && !self.on_floor;
        let impact_mps = -self.state.vel_world.z;
        if touching {
            // Static friction: a drone on the floor does not slide.
            self.state.pos_world = Vec3::new(before.x, before.y, self.floor_z_m);
            self.state.vel_world = Vec3::zeros();
        }
        self.on_floor = touching;
        if !arrived || (self.pending_crash.is_none() && impact_mps <= CRASH_IMPACT_MPS) {
            return None;
        }
        let cause = self.pending_crash.take().unwrap_or(CrashCause::Impact);
        if self.external.is_none() {
            self.sup.on_crash();
        }
        Some(CrashEvent { t_ns, impact_mps, cause })
    }
}
