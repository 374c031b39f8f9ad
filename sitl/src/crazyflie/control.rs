//! The onboard cascaded position controller (position P -> velocity PI with acceleration
//! feed-forward -> collective thrust and attitude, tilt limited) and the supervisor's
//! level-out setpoint.

use skein_dynamics::{AttitudeThrust, G_MPS2, QuadrotorParams, QuadrotorState};
use skein_types::{Setpoint, Vec3};

/// Gains of the onboard cascaded controller (position P -> velocity PI -> acceleration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnboardGains {
    /// Position error to velocity command (1/s).
    pub kp_pos: f64,
    /// Velocity error to acceleration (1/s).
    pub kp_vel: f64,
    /// Integral of velocity error to acceleration (1/s^2).
    pub ki_vel: f64,
    /// Largest velocity correction from position error (m/s).
    pub vel_corr_max_mps: f64,
}

impl Default for OnboardGains {
    fn default() -> Self {
        Self { kp_pos: 2.0, kp_vel: 8.0, ki_vel: 1.0, vel_corr_max_mps: 1.0 }
    }
}

/// What the motors are asked for at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Demand {
    /// No thrust (motors off or idling).
    Off,
    /// Track this setpoint.
    Track(Setpoint),
    /// Level attitude, holding the setpoint's height (the watchdog's first stage).
    LevelOut(Setpoint),
}

/// The controller's memory between steps.
#[derive(Debug, Clone)]
pub(crate) struct Controller {
    pub(crate) gains: OnboardGains,
    pub(crate) tilt_max_rad: f64,
    vel_integral: Vec3,
}

impl Controller {
    pub(crate) fn new(tilt_max_deg: f64) -> Self {
        Self { gains: OnboardGains::default(), tilt_max_rad: tilt_max_deg.to_radians(), vel_integral: Vec3::zeros() }
    }

    /// Attitude and thrust for `demand` from state `x`.
    pub(crate) fn output(
        &mut self,
        p: &QuadrotorParams,
        x: &QuadrotorState,
        demand: &Demand,
        dt_s: f64,
    ) -> AttitudeThrust {
        match demand {
            Demand::Off => {
                self.vel_integral = Vec3::zeros();
                AttitudeThrust { rpy_ref_rad: Vec3::new(0.0, 0.0, x.rpy_rad.z), thrust_n: 0.0 }
            }
            Demand::Track(sp) => self.track(p, x, sp, dt_s),
            Demand::LevelOut(sp) => {
                let acc_z = self.vertical_acc(x, sp, dt_s);
                let thrust_n = (p.mass_kg * (acc_z + G_MPS2)).max(0.1 * p.mass_kg * G_MPS2);
                AttitudeThrust { rpy_ref_rad: Vec3::new(0.0, 0.0, x.rpy_rad.z), thrust_n }
            }
        }
    }

    /// Velocity command from position error, limited to `vel_corr_max_mps`.
    fn velocity_error(&self, x: &QuadrotorState, sp: &Setpoint) -> Vec3 {
        let g = self.gains;
        let mut corr = (sp.pos_world() - x.pos_world) * g.kp_pos;
        if corr.norm() > g.vel_corr_max_mps {
            corr *= g.vel_corr_max_mps / corr.norm();
        }
        sp.vel_world() + corr - x.vel_world
    }

    fn vertical_acc(&mut self, x: &QuadrotorState, sp: &Setpoint, dt_s: f64) -> f64 {
        let e_v = self.velocity_error(x, sp);
        self.vel_integral.z = (self.vel_integral.z + e_v.z * dt_s).clamp(-0.5, 0.5);
        sp.acc_world().z + e_v.z * self.gains.kp_vel + self.vel_integral.z * self.gains.ki_vel
    }

    /// Cascaded position controller with acceleration feed-forward and tilt limit.
    fn track(&mut self, p: &QuadrotorParams, x: &QuadrotorState, sp: &Setpoint, dt_s: f64) -> AttitudeThrust {
        let g = self.gains;
        let e_v = self.velocity_error(x, sp);
        self.vel_integral = (self.vel_integral + e_v * dt_s).map(|v| v.clamp(-0.5, 0.5));
        let acc = sp.acc_world() + e_v * g.kp_vel + self.vel_integral * g.ki_vel;
        let m = p.mass_kg;
        let mut f = (acc + Vec3::new(0.0, 0.0, G_MPS2)) * m;
        f.z = f.z.max(0.1 * m * G_MPS2);
        let horiz = (f.x * f.x + f.y * f.y).sqrt();
        let horiz_max = f.z * self.tilt_max_rad.tan();
        if horiz > horiz_max {
            f.x *= horiz_max / horiz;
            f.y *= horiz_max / horiz;
        }
        let thrust_n = f.norm();
        let zb = f / thrust_n;
        let (sy, cy) = sp.yaw_rad().sin_cos();
        let (xr, yr) = (cy * zb.x + sy * zb.y, -sy * zb.x + cy * zb.y);
        let roll = (-yr).clamp(-1.0, 1.0).asin();
        let pitch = xr.atan2(zb.z);
        AttitudeThrust { rpy_ref_rad: Vec3::new(roll, pitch, sp.yaw_rad()), thrust_n }
    }
}
