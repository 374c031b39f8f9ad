//! Shared vocabulary of skein.
//!
//! Frames: the world frame is z-up ENU (metres); `_world` fields are expressed in it.
//! Time: `u64` nanoseconds (`t_ns`) on the station's clock, wall or simulated.

pub mod checks;

use std::{fmt, future::Future, pin::Pin};

pub use nalgebra::{UnitQuaternion, Vector3};

/// 3-vector of `f64`.
pub type Vec3 = Vector3<f64>;

/// Nanoseconds per second.
pub const NS_PER_S: u64 = 1_000_000_000;

/// Seconds to nanoseconds (rounded; negative and non-finite inputs give 0).
pub fn s_to_ns(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 { (t_s * NS_PER_S as f64).round() as u64 } else { 0 }
}

/// Nanoseconds to seconds.
pub fn ns_to_s(t_ns: u64) -> f64 {
    t_ns as f64 / NS_PER_S as f64
}

/// Index of a drone in the swarm (its position in the config's `drones` list).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct DroneId(pub u32);

impl fmt::Display for DroneId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "drone{}", self.0)
    }
}

/// Translational state of a drone in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Position (m).
    pub pos_world: Vec3,
    /// Velocity (m/s).
    pub vel_world: Vec3,
}

impl State {
    /// A state at rest at `pos_world`.
    pub fn at_rest(pos_world: Vec3) -> Self {
        Self { pos_world, vel_world: Vec3::zeros() }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        all_finite(&self.pos_world) && all_finite(&self.vel_world)
    }
}

/// True when every component of `v` is finite.
pub fn all_finite(v: &Vec3) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Error for a value that must be finite and is not.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("non-finite {0}")]
pub struct NonFinite(pub &'static str);

/// A full-state setpoint for a drone's onboard controller. Always finite: the only
/// constructor checks, so a non-finite setpoint cannot be built, let alone sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    pos_world: Vec3,
    vel_world: Vec3,
    acc_world: Vec3,
    yaw_rad: f64,
}

impl Setpoint {
    /// Setpoint from position (m), velocity (m/s), acceleration (m/s^2) and yaw (rad).
    pub fn new(pos_world: Vec3, vel_world: Vec3, acc_world: Vec3, yaw_rad: f64) -> Result<Self, NonFinite> {
        if !all_finite(&pos_world) {
            return Err(NonFinite("setpoint position"));
        }
        if !all_finite(&vel_world) {
            return Err(NonFinite("setpoint velocity"));
        }
        if !all_finite(&acc_world) {
            return Err(NonFinite("setpoint acceleration"));
        }
        if !yaw_rad.is_finite() {
            return Err(NonFinite("setpoint yaw"));
        }
        Ok(Self { pos_world, vel_world, acc_world, yaw_rad })
    }

    /// Hover setpoint at `pos_world` with zero yaw.
    pub fn hover(pos_world: Vec3) -> Result<Self, NonFinite> {
        Self::new(pos_world, Vec3::zeros(), Vec3::zeros(), 0.0)
    }

    /// Position (m).
    pub fn pos_world(&self) -> Vec3 {
        self.pos_world
    }
    /// Velocity feed-forward (m/s).
    pub fn vel_world(&self) -> Vec3 {
        self.vel_world
    }
    /// Acceleration feed-forward (m/s^2).
    pub fn acc_world(&self) -> Vec3 {
        self.acc_world
    }
    /// Yaw (rad).
    pub fn yaw_rad(&self) -> f64 {
        self.yaw_rad
    }
}

/// Distance under the ellipsoidal metric `||diag(1, 1, 1/z_scale) d||`: with `z_scale > 1`
/// two drones must be `z_scale` times further apart vertically (downwash).
pub fn ellipsoidal_distance(d_world: &Vec3, z_scale: f64) -> f64 {
    Vec3::new(d_world.x, d_world.y, d_world.z / z_scale).norm()
}

/// A boxed, sendable future (the return type of the async seams).
pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;

/// The time seam: wall-clock time for flights, simulated time for SITL.
///
/// Core code never reads a clock; the runtime reads this one and passes `t_ns` down.
pub trait Clock: Send + Sync {
    /// Current time (ns).
    fn now_ns(&self) -> u64;
    /// Resolve once the clock reads at least `t_ns`. A simulated clock advances the
    /// simulation to `t_ns` here, so SITL runs as fast as the computer allows.
    fn sleep_until(&self, t_ns: u64) -> BoxFuture<'_, ()>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn setpoints_reject_non_finite_values() {
        let ok = Vec3::new(1.0, 2.0, 3.0);
        assert!(Setpoint::new(ok, ok, ok, 0.1).is_ok());
        assert_eq!(Setpoint::new(Vec3::new(f64::NAN, 0.0, 0.0), ok, ok, 0.0), Err(NonFinite("setpoint position")));
        assert!(Setpoint::new(ok, Vec3::new(0.0, f64::INFINITY, 0.0), ok, 0.0).is_err());
        assert!(Setpoint::new(ok, ok, ok, f64::NAN).is_err());
    }

    #[test]
    fn ellipsoidal_distance_scales_z() {
        assert!((ellipsoidal_distance(&Vec3::new(0.0, 0.0, 0.4), 2.0) - 0.2).abs() < 1e-15);
        assert!((ellipsoidal_distance(&Vec3::new(0.3, 0.4, 0.0), 2.0) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn time_conversions_round_trip() {
        assert_eq!(s_to_ns(0.2), 200_000_000);
        assert_eq!(s_to_ns(-1.0), 0);
        assert!((ns_to_s(s_to_ns(12.345)) - 12.345).abs() < 1e-12);
    }
}
