//! Crashes: a drone that falls because its motors stopped in the air, or meets the floor too
//! fast, is recorded, never silently reset.

/// Motors that stop higher than this above the floor make a crash when the drone lands (m).
pub const CRASH_HEIGHT_M: f64 = 0.05;
/// Meeting the floor faster than this is a crash, whatever the motors do (m/s).
pub const CRASH_IMPACT_MPS: f64 = 1.0;

/// Why a drone crashed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CrashCause {
    /// The setpoint watchdog cut the motors (no setpoint for 2 s in flight).
    Watchdog,
    /// An emergency stop.
    EmergencyStop,
    /// A stop setpoint (CRTP generic type 0) in the air.
    StopSetpoint,
    /// The high-level commander had nothing to fly and asked for motors off in the air (a
    /// high-level stop, a landing that ended above the floor, or control handed back with
    /// notify-setpoints-stop while no trajectory was planned).
    HighLevelStop,
    /// Disarmed in the air (Crazyflie arming request withdrawn; MAVLink forced disarm).
    Disarmed,
    /// Flown into the floor faster than [`CRASH_IMPACT_MPS`] with the motors running.
    Impact,
}

/// One crash of one drone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crash {
    /// Drone index (world order).
    pub drone: usize,
    /// When it met the floor (ns).
    pub t_ns: u64,
    /// Its speed then (m/s).
    pub impact_mps: f64,
    /// Why.
    pub cause: CrashCause,
}
