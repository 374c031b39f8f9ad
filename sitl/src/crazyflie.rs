//! One simulated Crazyflie: the onboard cascaded position controller, the setpoint watchdog
//! of the firmware, and the quadrotor plant.

use skein_dynamics::{AttitudeThrust, G_MPS2, Quadrotor, QuadrotorParams, QuadrotorState};
use skein_types::{NonFinite, Setpoint, Vec3};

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

/// Firmware watchdog: no setpoint for this long levels the drone out ...
pub const WATCHDOG_LEVEL_NS: u64 = 500_000_000;
/// ... and for this long cuts the motors until reboot.
pub const WATCHDOG_SHUTDOWN_NS: u64 = 2_000_000_000;

/// A simulated Crazyflie.
#[derive(Debug, Clone)]
pub struct CrazyflieSim {
    plant: Quadrotor,
    /// True state.
    pub state: QuadrotorState,
    gains: OnboardGains,
    tilt_max_rad: f64,
    setpoint: Setpoint,
    last_setpoint_ns: u64,
    vel_integral: Vec3,
    locked: bool,
    ext_poses: u64,
}

impl CrazyflieSim {
    /// A Crazyflie hovering at `pos_world` at time `t_ns`, holding that position.
    pub fn hovering(pos_world: Vec3, t_ns: u64, tilt_max_deg: f64) -> Result<Self, NonFinite> {
        let zero = Vec3::zeros();
        Ok(Self {
            plant: Quadrotor { params: QuadrotorParams::crazyflie() },
            state: QuadrotorState { pos_world, vel_world: zero, rpy_rad: zero },
            gains: OnboardGains::default(),
            tilt_max_rad: tilt_max_deg.to_radians(),
            setpoint: Setpoint::hover(pos_world)?,
            last_setpoint_ns: t_ns,
            vel_integral: zero,
            locked: false,
            ext_poses: 0,
        })
    }

    /// Accept a setpoint received at `t_ns`.
    pub fn set_setpoint(&mut self, t_ns: u64, sp: Setpoint) {
        self.setpoint = sp;
        self.last_setpoint_ns = t_ns;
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

    /// Cut the motors (emergency stop); they stay off.
    pub fn lock(&mut self) {
        self.locked = true;
    }

    /// True once the motors are off for good (emergency stop or watchdog shutdown).
    pub fn is_locked(&self) -> bool {
        self.locked
    }

    /// Advance by `dt_s` ending at `t_ns` under external force `f_ext_world` (N).
    pub fn step(&mut self, t_ns: u64, dt_s: f64, f_ext_world: &Vec3) {
        let silence = t_ns.saturating_sub(self.last_setpoint_ns);
        if silence > WATCHDOG_SHUTDOWN_NS {
            self.locked = true;
        }
        let hover = self.plant.params.mass_kg * G_MPS2;
        let u = if self.locked {
            AttitudeThrust { rpy_ref_rad: Vec3::zeros(), thrust_n: 0.0 }
        } else if silence > WATCHDOG_LEVEL_NS {
            AttitudeThrust { rpy_ref_rad: Vec3::zeros(), thrust_n: hover }
        } else {
            self.control(dt_s)
        };
        self.plant.step(&mut self.state, &u, f_ext_world, dt_s);
        if self.state.pos_world.z < 0.0 {
            self.state.pos_world.z = 0.0;
            self.state.vel_world = Vec3::zeros();
        }
    }

    /// Cascaded position controller with acceleration feed-forward and tilt limit.
    fn control(&mut self, dt_s: f64) -> AttitudeThrust {
        let (g, sp, x) = (self.gains, self.setpoint, self.state);
        let mut corr = (sp.pos_world() - x.pos_world) * g.kp_pos;
        if corr.norm() > g.vel_corr_max_mps {
            corr *= g.vel_corr_max_mps / corr.norm();
        }
        let e_v = sp.vel_world() + corr - x.vel_world;
        self.vel_integral = (self.vel_integral + e_v * dt_s).map(|v| v.clamp(-0.5, 0.5));
        let acc = sp.acc_world() + e_v * g.kp_vel + self.vel_integral * g.ki_vel;
        let m = self.plant.params.mass_kg;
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

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.002;
    const DT_NS: u64 = 2_000_000;

    fn fly(cf: &mut CrazyflieSim, from_ns: u64, steps: u64, sp: Option<Setpoint>) -> u64 {
        let mut t = from_ns;
        for _ in 0..steps {
            t += DT_NS;
            if let Some(sp) = sp {
                cf.set_setpoint(t, sp);
            }
            cf.step(t, DT, &Vec3::zeros());
        }
        t
    }

    #[test]
    fn holds_hover_and_reaches_a_step_setpoint() {
        let mut cf = CrazyflieSim::hovering(Vec3::new(0.0, 0.0, 1.0), 0, 25.0).unwrap();
        let t = fly(&mut cf, 0, 500, Some(Setpoint::hover(Vec3::new(0.0, 0.0, 1.0)).unwrap()));
        assert!((cf.state.pos_world - Vec3::new(0.0, 0.0, 1.0)).norm() < 1e-6);
        let goal = Vec3::new(0.5, -0.3, 1.2);
        fly(&mut cf, t, 2500, Some(Setpoint::hover(goal).unwrap()));
        assert!((cf.state.pos_world - goal).norm() < 1e-3, "{:?}", cf.state.pos_world);
        assert!(cf.state.rpy_rad.x.abs() < 1e-3 && cf.state.rpy_rad.y.abs() < 1e-3);
    }

    #[test]
    fn tracks_a_moving_setpoint_with_feed_forward() {
        let mut cf = CrazyflieSim::hovering(Vec3::new(0.0, 0.0, 1.0), 0, 25.0).unwrap();
        let (a, mut t, mut worst) = (1.0, 0u64, 0.0f64);
        for k in 0..1000u64 {
            let s = (k as f64 + 1.0) * DT;
            let sp = Setpoint::new(
                Vec3::new(0.5 * a * s * s, 0.0, 1.0),
                Vec3::new(a * s, 0.0, 0.0),
                Vec3::new(a, 0.0, 0.0),
                0.0,
            )
            .unwrap();
            t = fly(&mut cf, t, 1, Some(sp));
            worst = worst.max((cf.state.pos_world - sp.pos_world()).norm());
        }
        assert!(worst < 0.02, "tracking error {worst}");
    }

    #[test]
    fn tilt_is_limited() {
        let mut cf = CrazyflieSim::hovering(Vec3::new(0.0, 0.0, 1.0), 0, 20.0).unwrap();
        let far = Setpoint::new(Vec3::new(0.0, 0.0, 1.0), Vec3::zeros(), Vec3::new(50.0, 0.0, 0.0), 0.0).unwrap();
        fly(&mut cf, 0, 300, Some(far));
        assert!(cf.state.rpy_rad.y <= 20f64.to_radians() + 1e-6, "pitch {}", cf.state.rpy_rad.y);
    }

    #[test]
    fn watchdog_levels_out_then_cuts_motors() {
        let mut cf = CrazyflieSim::hovering(Vec3::new(0.0, 0.0, 1.0), 0, 25.0).unwrap();
        let tilted = Setpoint::new(Vec3::new(1.0, 0.0, 1.0), Vec3::zeros(), Vec3::new(2.0, 0.0, 0.0), 0.0).unwrap();
        let t = fly(&mut cf, 0, 100, Some(tilted));
        assert!(cf.state.rpy_rad.y > 0.05);
        let t = fly(&mut cf, t, 400, None); // 0.8 s of silence
        assert!(cf.state.rpy_rad.y.abs() < 0.01 && !cf.is_locked());
        fly(&mut cf, t, 1000, None);
        assert!(cf.is_locked());
        assert_eq!(cf.state.pos_world.z, 0.0);
    }
}
