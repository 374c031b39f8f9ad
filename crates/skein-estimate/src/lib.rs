//! State estimation from motion capture, pure and deterministic.
//!
//! [`AlphaBeta`] turns a drone's mocap positions into position and velocity: a fixed-gain
//! (alpha-beta) filter, the steady-state form of a constant-velocity Kalman filter. Gains
//! are set from the ratio of process to measurement noise (the tracking index).

mod tracker;

pub use tracker::{BodyCounters, Estimate, Measurement, TrackEvent, Tracker, TrackerConfig};

use skein_types::{State, Vec3, all_finite};

/// Why a measurement was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejected {
    /// Not finite.
    NonFinite,
    /// Older than (or as old as) the last one used.
    OutOfOrder,
    /// Further from the prediction than the gate allows.
    Jump,
}

/// Alpha-beta filter on 3-D position with an innovation gate.
#[derive(Debug, Clone, PartialEq)]
pub struct AlphaBeta {
    alpha: f64,
    beta: f64,
    gate_m: f64,
    last: Option<(u64, State)>,
}

impl AlphaBeta {
    /// Filter with gains `alpha` (position) and `beta` (velocity, per sample), rejecting
    /// measurements further than `gate_m` from the prediction once initialised.
    pub fn new(alpha: f64, beta: f64, gate_m: f64) -> Self {
        Self { alpha, beta, gate_m, last: None }
    }

    /// Gains for a body tracked at `rate_hz` with measurement noise `sigma_m` and white
    /// acceleration noise `accel_sigma_mps2` (Kalata's tracking index).
    pub fn for_tracking(rate_hz: f64, sigma_m: f64, accel_sigma_mps2: f64, gate_m: f64) -> Self {
        let dt = 1.0 / rate_hz;
        let lambda = accel_sigma_mps2 * dt * dt / sigma_m.max(1e-6);
        let r = (4.0 + lambda - (8.0 * lambda + lambda * lambda).sqrt()) / 4.0;
        Self::new(1.0 - r * r, 2.0 * (2.0 - (1.0 - r * r)) - 4.0 * r, gate_m)
    }

    /// The estimate predicted to `t_ns` (constant velocity), if initialised.
    pub fn predict(&self, t_ns: u64) -> Option<State> {
        self.last.map(|(t0, s)| {
            let dt = t_ns.saturating_sub(t0) as f64 * 1e-9;
            State { pos_world: s.pos_world + s.vel_world * dt, vel_world: s.vel_world }
        })
    }

    /// Time of the last accepted measurement.
    pub fn last_t_ns(&self) -> Option<u64> {
        self.last.map(|(t, _)| t)
    }

    /// Fuse a position measured at `t_ns`.
    pub fn update(&mut self, t_ns: u64, pos_world: Vec3) -> Result<State, Rejected> {
        if !all_finite(&pos_world) {
            return Err(Rejected::NonFinite);
        }
        let Some((t0, s)) = self.last else {
            let s = State::at_rest(pos_world);
            self.last = Some((t_ns, s));
            return Ok(s);
        };
        if t_ns <= t0 {
            return Err(Rejected::OutOfOrder);
        }
        let dt = (t_ns - t0) as f64 * 1e-9;
        let pred = s.pos_world + s.vel_world * dt;
        let innov = pos_world - pred;
        if innov.norm() > self.gate_m {
            return Err(Rejected::Jump);
        }
        let next = State { pos_world: pred + innov * self.alpha, vel_world: s.vel_world + innov * (self.beta / dt) };
        self.last = Some((t_ns, next));
        Ok(next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_a_constant_velocity_exactly() {
        let mut f = AlphaBeta::for_tracking(100.0, 0.001, 5.0, 0.2);
        let v = Vec3::new(0.5, -0.2, 0.1);
        let mut last = None;
        for k in 0..300u64 {
            let t = k * 10_000_000;
            last = Some(f.update(t, v * (t as f64 * 1e-9)).unwrap());
        }
        let s = last.unwrap();
        assert!((s.vel_world - v).norm() < 1e-6, "{:?}", s.vel_world);
    }

    #[test]
    fn gains_are_stable() {
        let f = AlphaBeta::for_tracking(100.0, 0.0005, 5.0, 0.2);
        assert!(f.alpha > 0.0 && f.alpha < 1.0 && f.beta > 0.0 && f.beta < 2.0, "{} {}", f.alpha, f.beta);
    }

    #[test]
    fn rejects_garbage_jumps_and_reordering() {
        let mut f = AlphaBeta::new(0.5, 0.1, 0.2);
        f.update(10, Vec3::zeros()).unwrap();
        assert_eq!(f.update(20, Vec3::new(f64::NAN, 0.0, 0.0)), Err(Rejected::NonFinite));
        assert_eq!(f.update(5, Vec3::zeros()), Err(Rejected::OutOfOrder));
        assert_eq!(f.update(30, Vec3::new(1.0, 0.0, 0.0)), Err(Rejected::Jump));
        assert!(f.update(40, Vec3::new(0.01, 0.0, 0.0)).is_ok());
    }
}
