//! Vehicle models, pure and deterministic.
//!
//! - [`DoubleIntegrator`]: poster eq. (1), `x[k+1] = A x[k] + B u[k]`, the MPC's model.
//! - [`Quadrotor`]: translational rigid-body dynamics driven by collective thrust and
//!   first-order roll/pitch/yaw dynamics (report eq. 2.3), the SITL plant.

use nalgebra::{Matrix3, SMatrix};
use skein_types::{State, Vec3};

/// Standard gravity (m/s^2).
pub const G_MPS2: f64 = 9.81;

/// Discrete double integrator with sampling time `h_s` (zero-order hold on acceleration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoubleIntegrator {
    /// Sampling time (s).
    pub h_s: f64,
}

impl DoubleIntegrator {
    /// `A = [[I, h I], [0, I]]`.
    pub fn a(&self) -> SMatrix<f64, 6, 6> {
        let mut a = SMatrix::<f64, 6, 6>::identity();
        a.fixed_view_mut::<3, 3>(0, 3).copy_from(&(Matrix3::identity() * self.h_s));
        a
    }

    /// `B = [[h^2/2 I], [h I]]`.
    pub fn b(&self) -> SMatrix<f64, 6, 3> {
        let mut b = SMatrix::<f64, 6, 3>::zeros();
        b.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Matrix3::identity() * (0.5 * self.h_s * self.h_s)));
        b.fixed_view_mut::<3, 3>(3, 0).copy_from(&(Matrix3::identity() * self.h_s));
        b
    }

    /// One step with constant acceleration `acc_world` (m/s^2).
    pub fn step(&self, x: &State, acc_world: &Vec3) -> State {
        let h = self.h_s;
        State {
            pos_world: x.pos_world + x.vel_world * h + acc_world * (0.5 * h * h),
            vel_world: x.vel_world + acc_world * h,
        }
    }
}

/// Physical parameters of a quadrotor for [`Quadrotor::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadrotorParams {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Largest collective thrust (N).
    pub thrust_max_n: f64,
    /// Time constant of the attitude response (s).
    pub tau_att_s: f64,
    /// Gain `k` of the attitude response: angles converge to `k * reference`.
    pub gain_att: f64,
    /// Linear aerodynamic drag per unit mass (1/s).
    pub drag_per_s: f64,
}

impl QuadrotorParams {
    /// A Crazyflie 2.1: 32 g with battery and markers, thrust-to-weight about 1.9.
    pub fn crazyflie() -> Self {
        Self { mass_kg: 0.032, thrust_max_n: 0.6, tau_att_s: 0.04, gain_att: 1.0, drag_per_s: 0.05 }
    }
}

/// State of a [`Quadrotor`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadrotorState {
    /// Position (m).
    pub pos_world: Vec3,
    /// Velocity (m/s).
    pub vel_world: Vec3,
    /// Roll, pitch, yaw (rad), ZYX Euler angles of body relative to world.
    pub rpy_rad: Vec3,
}

/// Inputs of a [`Quadrotor`]: attitude references and collective thrust.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeThrust {
    /// Roll, pitch, yaw references (rad).
    pub rpy_ref_rad: Vec3,
    /// Collective thrust (N), clamped to `[0, thrust_max_n]`.
    pub thrust_n: f64,
}

/// Quadrotor model: `m v' = m g + R F - m c v + f_ext`, `t' = (k t_ref - t) / tau`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quadrotor {
    /// Parameters.
    pub params: QuadrotorParams,
}

impl Quadrotor {
    /// Advance `x` by `dt_s` under `u` and an external force `f_ext_world` (N).
    ///
    /// Attitude uses the exact solution of the first-order lag; translation is integrated
    /// semi-implicitly (velocity first), stable for the 1-2 ms steps used by SITL.
    pub fn step(&self, x: &mut QuadrotorState, u: &AttitudeThrust, f_ext_world: &Vec3, dt_s: f64) {
        let p = &self.params;
        let target = u.rpy_ref_rad * p.gain_att;
        let decay = (-dt_s / p.tau_att_s).exp();
        x.rpy_rad = target + (x.rpy_rad - target) * decay;
        let thrust = u.thrust_n.clamp(0.0, p.thrust_max_n);
        let acc =
            body_z_world(&x.rpy_rad) * (thrust / p.mass_kg) - Vec3::new(0.0, 0.0, G_MPS2) - x.vel_world * p.drag_per_s
                + f_ext_world / p.mass_kg;
        x.vel_world += acc * dt_s;
        x.pos_world += x.vel_world * dt_s;
    }
}

/// The body z axis in the world frame for ZYX Euler angles (roll, pitch, yaw): `R e3`.
pub fn body_z_world(rpy_rad: &Vec3) -> Vec3 {
    let (sr, cr) = rpy_rad.x.sin_cos();
    let (sp, cp) = rpy_rad.y.sin_cos();
    let (sy, cy) = rpy_rad.z.sin_cos();
    Vec3::new(cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_integrator_matrices_match_step() {
        let di = DoubleIntegrator { h_s: 0.2 };
        let x = State { pos_world: Vec3::new(1.0, -2.0, 0.5), vel_world: Vec3::new(0.3, 0.1, -0.2) };
        let u = Vec3::new(0.5, -1.0, 2.0);
        let mut xv = SMatrix::<f64, 6, 1>::zeros();
        xv.fixed_view_mut::<3, 1>(0, 0).copy_from(&x.pos_world);
        xv.fixed_view_mut::<3, 1>(3, 0).copy_from(&x.vel_world);
        let next = di.a() * xv + di.b() * u;
        let stepped = di.step(&x, &u);
        assert!((next.fixed_view::<3, 1>(0, 0) - stepped.pos_world).norm() < 1e-15);
        assert!((next.fixed_view::<3, 1>(3, 0) - stepped.vel_world).norm() < 1e-15);
    }

    #[test]
    fn level_hover_thrust_holds_altitude() {
        let q = Quadrotor { params: QuadrotorParams::crazyflie() };
        let mut x =
            QuadrotorState { pos_world: Vec3::new(0.0, 0.0, 1.0), vel_world: Vec3::zeros(), rpy_rad: Vec3::zeros() };
        let u = AttitudeThrust { rpy_ref_rad: Vec3::zeros(), thrust_n: q.params.mass_kg * G_MPS2 };
        for _ in 0..1000 {
            q.step(&mut x, &u, &Vec3::zeros(), 0.002);
        }
        assert!((x.pos_world - Vec3::new(0.0, 0.0, 1.0)).norm() < 1e-9);
    }

    #[test]
    fn positive_pitch_accelerates_along_plus_x() {
        let q = Quadrotor { params: QuadrotorParams::crazyflie() };
        let mut x = QuadrotorState { pos_world: Vec3::zeros(), vel_world: Vec3::zeros(), rpy_rad: Vec3::zeros() };
        let u = AttitudeThrust { rpy_ref_rad: Vec3::new(0.0, 0.2, 0.0), thrust_n: 0.4 };
        for _ in 0..200 {
            q.step(&mut x, &u, &Vec3::zeros(), 0.002);
        }
        assert!(x.vel_world.x > 0.1 && x.vel_world.y.abs() < 1e-12);
        assert!((x.rpy_rad.y - 0.2).abs() < 1e-3);
    }
}
