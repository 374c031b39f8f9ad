//! The Crazyflie supervisor's state machine (`supervisor.c`, `supervisor_state_machine.c` of
//! bitcraze/crazyflie-firmware), as far as the flight lifecycle meets it. Pure.
//!
//! Conditions are evaluated once per physics step; the first transition of the current
//! state's list whose triggers hold is taken, as in `findTransition`. Left out: tumble
//! detection by attitude, deck faults, the DSHOT RPM checks (without them `Arming` passes to `ReadyToFly`
//! at the next step, as `SUPERVISOR_CB_RPM_AT_ARMING_VALID` is always set), crash detection by
//! acceleration (the SITL reports crashes itself, see `Crash`, and counts each recorded crash as
//! a tumble), and auto-arming (we model
//! firmware built with `CONFIG_MOTORS_REQUIRE_ARMING`, as a brushless Crazyflie 2.1).

/// Thrust must have been at idle this long before the supervisor stops calling the drone
/// flying (`IS_FLYING_HYSTERESIS_THRESHOLD`, ns).
pub const IS_FLYING_HYSTERESIS_NS: u64 = 2_000_000_000;
/// A setpoint older than this levels the drone out (`COMMANDER_WDT_TIMEOUT_STABILIZE`, ns).
pub const WATCHDOG_LEVEL_NS: u64 = 500_000_000;
/// ... and older than this cuts the motors and locks the drone (`COMMANDER_WDT_TIMEOUT_SHUTDOWN`).
pub const WATCHDOG_SHUTDOWN_NS: u64 = 2_000_000_000;
/// Armed but not flying this long disarms (`PREFLIGHT_TIMEOUT_MS`, `platform_defaults.h`, ns).
pub const PREFLIGHT_TIMEOUT_NS: u64 = 30_000_000_000;
/// Landed this long resets the supervisor, which disarms (`LANDING_TIMEOUT_MS`, ns).
pub const LANDING_TIMEOUT_NS: u64 = 3_000_000_000;

/// The supervisor's states (`supervisorState_t`; `NotInitialized` is passed at boot).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SupervisorState {
    /// Checks not passed yet (passes at the next step unless an emergency stop is requested).
    PreFlChecksNotPassed,
    /// Disarmed and ready to be armed: setpoints are not flown.
    PreFlChecksPassed,
    /// Armed, motors spinning up.
    Arming,
    /// Armed, motors allowed, not flying yet.
    ReadyToFly,
    /// Flying (thrust above idle within the last 2 s).
    Flying,
    /// Back on the ground after flying (thrust at idle for 2 s).
    Landed,
    /// Passing back to the pre-flight checks (disarms).
    Reset,
    /// The setpoint watchdog's first stage: level attitude, height held.
    WarningLevelOut,
    /// Motors off at once (watchdog shutdown or emergency stop); then locked.
    ExceptFreeFall,
    /// Motors off until reboot.
    Locked,
    /// Crashed: motors off until a crash-recovery request.
    Crashed,
}

/// What the supervisor sees at one step (`supervisorConditionBits_t`, the modelled ones).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Conditions {
    /// The arming request is active (`SUPERVISOR_CB_ARMED`).
    pub armed: bool,
    /// Thrust above idle within the last 2 s (`SUPERVISOR_CB_IS_FLYING`).
    pub is_flying: bool,
    /// The setpoint is older than 500 ms (`SUPERVISOR_CB_COMMANDER_WDT_WARNING`).
    pub wdt_warning: bool,
    /// The setpoint is older than 2 s (`SUPERVISOR_CB_COMMANDER_WDT_TIMEOUT`).
    pub wdt_timeout: bool,
    /// An emergency stop was requested (`SUPERVISOR_CB_EMERGENCY_STOP`).
    pub emergency_stop: bool,
    /// The drone has crashed (`SUPERVISOR_CB_CRASHED`).
    pub crashed: bool,
    /// The drone is tumbled (`SUPERVISOR_CB_IS_TUMBLED`): here, the step a crash is recorded.
    pub tumbled: bool,
    /// `ReadyToFly` for longer than the pre-flight timeout.
    pub preflight_timeout: bool,
    /// Landed for longer than the landing timeout.
    pub landing_timeout: bool,
}

impl SupervisorState {
    /// The next state under `c` (the transition lists of `supervisor_state_machine.c`).
    pub fn next(self, c: &Conditions) -> Self {
        use SupervisorState as S;
        match self {
            S::PreFlChecksNotPassed if c.emergency_stop => S::ExceptFreeFall,
            S::PreFlChecksNotPassed if !c.tumbled => S::PreFlChecksPassed,
            S::PreFlChecksPassed if c.emergency_stop => S::ExceptFreeFall,
            S::PreFlChecksPassed if c.tumbled => S::PreFlChecksNotPassed,
            S::PreFlChecksPassed if c.armed => S::Arming,
            S::Arming if c.emergency_stop => S::ExceptFreeFall,
            S::Arming if c.tumbled || !c.armed => S::PreFlChecksNotPassed,
            S::Arming => S::ReadyToFly,
            S::ReadyToFly if c.emergency_stop => S::ExceptFreeFall,
            S::ReadyToFly if c.tumbled || c.preflight_timeout || !c.armed => S::PreFlChecksNotPassed,
            S::ReadyToFly if c.is_flying => S::Flying,
            S::Flying if c.wdt_timeout || c.emergency_stop => S::ExceptFreeFall,
            S::Flying if c.tumbled => S::Crashed,
            S::Flying if !c.armed => S::Reset,
            S::Flying if c.wdt_warning => S::WarningLevelOut,
            S::Flying if !c.is_flying => S::Landed,
            S::Landed if c.landing_timeout || !c.armed => S::Reset,
            S::Landed if c.is_flying => S::Flying,
            S::Reset => S::PreFlChecksNotPassed,
            S::WarningLevelOut if c.wdt_timeout || c.tumbled || c.emergency_stop => S::ExceptFreeFall,
            S::WarningLevelOut if !c.wdt_warning => S::Flying,
            S::ExceptFreeFall => S::Locked,
            S::Crashed if !c.crashed && !c.tumbled => S::PreFlChecksNotPassed,
            S::Crashed if c.emergency_stop => S::Locked,
            s => s,
        }
    }

    /// Setpoints are flown (`supervisorCanFly`).
    pub fn can_fly(self) -> bool {
        matches!(self, Self::ReadyToFly | Self::Flying | Self::WarningLevelOut | Self::Landed)
    }

    /// Motors may run (`supervisorAreMotorsAllowedToRun`).
    pub fn motors_allowed(self) -> bool {
        self == Self::Arming || self.can_fly()
    }

    /// Entering this state drops the arming request (`postTransitionActions`).
    pub fn disarms(self) -> bool {
        !self.motors_allowed()
    }

    /// Flying as the supervisor reports it (`isFlying`).
    pub fn is_flying(self) -> bool {
        matches!(self, Self::Flying | Self::WarningLevelOut)
    }
}

/// The supervisor of one Crazyflie.
#[derive(Debug, Clone)]
pub struct Supervisor {
    /// Current state.
    pub state: SupervisorState,
    /// The arming request (`isArmingActivated`).
    pub armed: bool,
    /// Emergency stop requested (latched until reboot).
    pub emergency_stop: bool,
    /// Crashed (`isCrashed`), until a recovery request.
    pub crashed: bool,
    /// Tumbled at the next update (set when the SITL records a crash).
    pub tumbled: bool,
    latest_thrust_ns: Option<u64>,
    latest_arming_ns: u64,
    latest_landing_ns: Option<u64>,
}

impl Supervisor {
    /// A supervisor in `state` with the arming request `armed`; `flying_since_ns` is the last
    /// time thrust was above idle (for a drone that starts in the air).
    pub fn new(state: SupervisorState, armed: bool, flying_since_ns: Option<u64>) -> Self {
        Self {
            state,
            armed,
            emergency_stop: false,
            crashed: false,
            tumbled: false,
            latest_thrust_ns: flying_since_ns,
            latest_arming_ns: 0,
            latest_landing_ns: None,
        }
    }

    /// `supervisorRequestArming`: disarming always succeeds; arming only from
    /// `PreFlChecksPassed`. True on success.
    pub fn request_arming(&mut self, do_arm: bool) -> bool {
        if do_arm == self.armed {
            return true;
        }
        if do_arm && self.state != SupervisorState::PreFlChecksPassed {
            return false;
        }
        self.armed = do_arm;
        true
    }

    /// `supervisorRequestCrashRecovery(true)`: clears the crash. True on success.
    pub fn request_crash_recovery(&mut self) -> bool {
        self.crashed = false;
        true
    }

    /// The drone met the floor hard: a tumble at the next update (a flying drone goes to
    /// `Crashed`, one leveling out to `ExceptFreeFall`).
    pub fn on_crash(&mut self) {
        self.tumbled = true;
    }

    /// One supervisor update at `t_ns`: `thrust_over_idle` is the motors' output of the last
    /// step, `setpoint_age_ns` the age of the commander's setpoint.
    pub fn update(&mut self, t_ns: u64, thrust_over_idle: bool, setpoint_age_ns: u64) {
        if thrust_over_idle {
            self.latest_thrust_ns = Some(t_ns);
        }
        let c = Conditions {
            armed: self.armed,
            is_flying: self.latest_thrust_ns.is_some_and(|l| t_ns.saturating_sub(l) < IS_FLYING_HYSTERESIS_NS),
            wdt_warning: setpoint_age_ns > WATCHDOG_LEVEL_NS,
            wdt_timeout: setpoint_age_ns > WATCHDOG_SHUTDOWN_NS,
            emergency_stop: self.emergency_stop,
            crashed: self.crashed,
            tumbled: std::mem::take(&mut self.tumbled),
            preflight_timeout: self.state == SupervisorState::ReadyToFly
                && t_ns.saturating_sub(self.latest_arming_ns) > PREFLIGHT_TIMEOUT_NS,
            landing_timeout: self.latest_landing_ns.is_some_and(|l| t_ns.saturating_sub(l) > LANDING_TIMEOUT_NS),
        };
        let next = self.state.next(&c);
        if next == self.state {
            return;
        }
        self.state = next;
        match next {
            SupervisorState::ReadyToFly => self.latest_arming_ns = t_ns,
            SupervisorState::Landed => self.latest_landing_ns = Some(t_ns),
            SupervisorState::Crashed => self.crashed = true,
            _ => {}
        }
        if next.disarms() {
            self.armed = false;
        }
    }

    /// The supervisor's info bitfield (`updateLogData`, read by cflib's
    /// `Supervisor.read_bitfield`): bit 0 can be armed, 1 is armed, 2 auto-armed (never here),
    /// 3 can fly, 4 is flying, 5 tumbled (never here), 6 locked, 7 crashed; `hl_bits` are bits
    /// 8-10 from the high-level commander.
    pub fn info_bitfield(&self, hl_bits: u16) -> u16 {
        let bits = [
            self.state == SupervisorState::PreFlChecksPassed,
            self.armed,
            false,
            self.state.can_fly(),
            self.state.is_flying(),
            false,
            self.state == SupervisorState::Locked,
            self.crashed,
        ];
        bits.iter().enumerate().fold(hl_bits & 0x0700, |acc, (i, b)| if *b { acc | (1 << i) } else { acc })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use SupervisorState as S;

    const MS: u64 = 1_000_000;

    #[test]
    fn arming_only_from_preflight_checks_passed_then_ready_then_flying() {
        let mut s = Supervisor::new(S::PreFlChecksNotPassed, false, None);
        assert!(!s.request_arming(true), "not yet through the checks");
        s.update(2 * MS, false, u64::MAX);
        assert_eq!(s.state, S::PreFlChecksPassed);
        assert!(s.request_arming(true));
        s.update(4 * MS, false, u64::MAX);
        s.update(6 * MS, false, u64::MAX);
        assert_eq!(s.state, S::ReadyToFly);
        s.update(8 * MS, true, 0);
        assert_eq!(s.state, S::Flying);
    }

    #[test]
    fn flying_landed_then_reset_disarms_after_the_landing_timeout() {
        let mut s = Supervisor::new(S::Flying, true, Some(0));
        s.update(1999 * MS, false, 0);
        assert_eq!(s.state, S::Flying);
        s.update(2000 * MS, false, 0);
        assert_eq!(s.state, S::Landed);
        s.update(5000 * MS, false, 0);
        assert_eq!(s.state, S::Landed);
        s.update(5001 * MS, false, 0);
        assert_eq!((s.state, s.armed), (S::Reset, false));
    }

    #[test]
    fn watchdog_levels_out_then_locks_and_a_setpoint_recovers_from_level_out() {
        let mut s = Supervisor::new(S::Flying, true, Some(0));
        s.update(600 * MS, true, 600 * MS);
        assert_eq!(s.state, S::WarningLevelOut);
        s.update(700 * MS, true, 0);
        assert_eq!(s.state, S::Flying);
        s.update(3000 * MS, true, 2001 * MS);
        assert_eq!(s.state, S::ExceptFreeFall);
        s.update(3002 * MS, true, 0);
        assert_eq!((s.state, s.armed), (S::Locked, false));
        assert!(!s.request_arming(true));
        assert_eq!(s.info_bitfield(0) & 0x40, 0x40);
    }

    #[test]
    fn emergency_stop_locks_from_every_armed_state() {
        for start in [S::PreFlChecksPassed, S::ReadyToFly, S::Flying, S::WarningLevelOut] {
            let mut s = Supervisor::new(start, start != S::PreFlChecksPassed, Some(0));
            s.emergency_stop = true;
            s.update(MS, true, 0);
            s.update(2 * MS, true, 0);
            assert_eq!(s.state, S::Locked, "from {start:?}");
        }
    }

    #[test]
    fn disarm_in_flight_resets_and_the_bitfield_follows() {
        let mut s = Supervisor::new(S::Flying, true, Some(0));
        assert_eq!(s.info_bitfield(0x100), 0x100 | 0x02 | 0x08 | 0x10);
        assert!(s.request_arming(false));
        s.update(MS, true, 0);
        assert_eq!(s.state, S::Reset);
        s.update(2 * MS, true, 0);
        s.update(3 * MS, true, 0);
        assert_eq!((s.state, s.info_bitfield(0)), (S::PreFlChecksPassed, 0x01));
    }

    #[test]
    fn a_crash_in_flight_needs_a_recovery_request() {
        let mut s = Supervisor::new(S::Flying, true, Some(0));
        s.on_crash();
        s.update(MS, true, 0);
        assert_eq!((s.state, s.armed, s.crashed), (S::Crashed, false, true));
        s.update(2 * MS, false, 0);
        assert_eq!(s.state, S::Crashed);
        assert!(s.request_crash_recovery());
        s.update(3 * MS, false, 0);
        s.update(4 * MS, false, 0);
        assert_eq!(s.state, S::PreFlChecksPassed);
    }

    #[test]
    fn ready_to_fly_times_out_without_flying() {
        let mut s = Supervisor::new(S::PreFlChecksPassed, false, None);
        s.request_arming(true);
        s.update(0, false, 0);
        s.update(MS, false, 0);
        assert_eq!(s.state, S::ReadyToFly);
        s.update(30_002 * MS, false, 0);
        assert_eq!((s.state, s.armed), (S::PreFlChecksNotPassed, false));
    }
}
