//! The 6-DoF rigid body of eq. 2.2 with the attitude controller below the MPC (Figure 2.1).

use nalgebra::{Matrix3, SVector};
use serde::{Deserialize, Serialize};
use skein_types::Vec3;

use super::ModelError;
use crate::euler::{body_z_world, euler_rate_matrix, wrap_angle_rad};

/// Standard gravity (m/s^2); `g = [0, 0, -G_MPS2]` in the z-up world.
pub const G_MPS2: f64 = 9.81;

/// Physical parameters of the rigid body (eq. 2.2) and of its four rotors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigidBodyParams {
    /// Mass `m` (kg); Table 4.1: 1.37.
    pub mass_kg: f64,
    /// Centre-to-rotor distance (m); Table 4.1 "vehicle length" 0.21, read as arm length.
    pub arm_length_m: f64,
    /// Principal moments of inertia `I_b = diag(Ixx, Iyy, Izz)` (kg m^2). The report gives none.
    pub inertia_kgm2: [f64; 3],
    /// Rotor drag torque per unit rotor thrust (m): `tau_z = c (f2 + f4 - f1 - f3)`.
    pub yaw_moment_per_thrust_m: f64,
    /// Largest thrust of one rotor (N).
    pub rotor_thrust_max_n: f64,
    /// Gravitational acceleration (m/s^2).
    pub g_mps2: f64,
}

impl RigidBodyParams {
    /// The report's vehicle (Table 4.1: 1.37 kg, 0.21 m) with our documented choices:
    ///
    /// - inertia `diag(0.0082, 0.0082, 0.0151)` kg m^2: four 0.05 kg motors as point masses at
    ///   0.21 m ("+" layout) plus a 1.17 kg central box of 0.18 x 0.18 x 0.08 m;
    /// - yaw moment coefficient 0.016 m (typical `k_m / k_f` of a 10" propeller);
    /// - rotor thrust limit 6.72 N, i.e. thrust-to-weight 2.
    pub fn report() -> Self {
        Self {
            mass_kg: 1.37,
            arm_length_m: 0.21,
            inertia_kgm2: [0.0082, 0.0082, 0.0151],
            yaw_moment_per_thrust_m: 0.016,
            rotor_thrust_max_n: 2.0 * 1.37 * G_MPS2 / 4.0,
            g_mps2: G_MPS2,
        }
    }

    /// Thrust that balances gravity at level attitude (N).
    pub fn hover_thrust_n(&self) -> f64 {
        self.mass_kg * self.g_mps2
    }

    fn inertia(&self) -> Vec3 {
        Vec3::from(self.inertia_kgm2)
    }
}

impl Default for RigidBodyParams {
    fn default() -> Self {
        Self::report()
    }
}

/// Gains of the attitude controller: a PD law on the Euler-angle error with gyroscopic
/// cancellation, `tau = I (w_n^2 (t_ref - t) - 2 zeta w_n w) + w x I w` per axis.
///
/// Near hover each axis is a second-order lag of natural frequency `w_n`; eq. 2.3 models it as
/// a first-order lag, whose closest time constant is [`AttitudeGains::equivalent_time_constant_s`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttitudeGains {
    /// Natural frequency of roll and pitch (rad/s).
    pub roll_pitch_omega_rad_s: f64,
    /// Damping ratio of roll and pitch.
    pub roll_pitch_zeta: f64,
    /// Natural frequency of yaw (rad/s).
    pub yaw_omega_rad_s: f64,
    /// Damping ratio of yaw.
    pub yaw_zeta: f64,
}

impl AttitudeGains {
    /// First-order time constant matching the roll/pitch loop's delay, `2 zeta / w_n` (s).
    pub fn equivalent_time_constant_s(&self) -> f64 {
        2.0 * self.roll_pitch_zeta / self.roll_pitch_omega_rad_s
    }
}

impl Default for AttitudeGains {
    /// 20 rad/s critically damped roll/pitch (time constant 0.1 s), 6 rad/s yaw.
    fn default() -> Self {
        Self { roll_pitch_omega_rad_s: 20.0, roll_pitch_zeta: 1.0, yaw_omega_rad_s: 6.0, yaw_zeta: 1.0 }
    }
}

/// State `X_i` of eq. 2.1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyState {
    /// Position `x` (m).
    pub pos_world: Vec3,
    /// Velocity `v` (m/s).
    pub vel_world: Vec3,
    /// Attitude `t` = roll, pitch, yaw (rad), ZYX.
    pub att_rad: Vec3,
    /// Body rates `w` (rad/s), expressed in the body frame.
    pub rate_body_rad_s: Vec3,
}

impl RigidBodyState {
    /// Level and at rest at `pos_world`.
    pub fn at_rest(pos_world: Vec3) -> Self {
        Self { pos_world, vel_world: Vec3::zeros(), att_rad: Vec3::zeros(), rate_body_rad_s: Vec3::zeros() }
    }

    fn to_vector(self) -> SVector<f64, 12> {
        let mut v = SVector::<f64, 12>::zeros();
        for (k, part) in [self.pos_world, self.vel_world, self.att_rad, self.rate_body_rad_s].iter().enumerate() {
            v.fixed_rows_mut::<3>(3 * k).copy_from(part);
        }
        v
    }

    fn from_vector(v: &SVector<f64, 12>) -> Self {
        Self {
            pos_world: v.fixed_rows::<3>(0).into_owned(),
            vel_world: v.fixed_rows::<3>(3).into_owned(),
            att_rad: v.fixed_rows::<3>(6).into_owned(),
            rate_body_rad_s: v.fixed_rows::<3>(9).into_owned(),
        }
    }
}

/// What the MPC sends to the attitude controller (Figure 2.1): thrust and attitude references.
/// The yaw reference bypasses the MPC (section 3.1.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeCommand {
    /// Roll reference (rad).
    pub roll_ref_rad: f64,
    /// Pitch reference (rad).
    pub pitch_ref_rad: f64,
    /// Yaw reference (rad).
    pub yaw_ref_rad: f64,
    /// Collective thrust `F_z` (N).
    pub thrust_n: f64,
}

/// Collective thrust and body torque actually applied after rotor saturation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    /// Collective thrust `F_z` along body z (N).
    pub thrust_n: f64,
    /// Torque `tau` in the body frame (N m).
    pub torque_body_nm: Vec3,
    /// Rotor thrusts (N): rotor 1 on +x, 2 on +y, 3 on -x, 4 on -y.
    pub rotor_thrust_n: [f64; 4],
}

/// The rigid body of eq. 2.2 flown through its attitude controller.
///
/// [`RigidBody::step`] holds a command for `dt_s` (the report's 0.05 s) and integrates with RK4 in
/// `substeps` sub-steps; the attitude controller and rotor mixer run once per sub-step (500 Hz
/// with the default 25 sub-steps), the wrench being held within a sub-step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBody {
    /// Vehicle parameters.
    pub params: RigidBodyParams,
    /// Attitude controller gains.
    pub gains: AttitudeGains,
    /// RK4 sub-steps per [`RigidBody::step`].
    pub substeps: u32,
}

impl RigidBody {
    /// The report's vehicle with the default attitude controller and 25 sub-steps.
    pub fn report() -> Self {
        Self { params: RigidBodyParams::report(), gains: AttitudeGains::default(), substeps: 25 }
    }

    /// Body torque demanded by the attitude controller (before saturation).
    pub fn attitude_torque_nm(&self, x: &RigidBodyState, cmd: &AttitudeCommand) -> Vec3 {
        let g = &self.gains;
        let inertia = self.params.inertia();
        let err = Vec3::new(
            cmd.roll_ref_rad - x.att_rad.x,
            cmd.pitch_ref_rad - x.att_rad.y,
            wrap_angle_rad(cmd.yaw_ref_rad - x.att_rad.z),
        );
        let (wn, z) = (g.roll_pitch_omega_rad_s, g.roll_pitch_zeta);
        let (wy, zy) = (g.yaw_omega_rad_s, g.yaw_zeta);
        let w = x.rate_body_rad_s;
        let acc = Vec3::new(
            wn * wn * err.x - 2.0 * z * wn * w.x,
            wn * wn * err.y - 2.0 * z * wn * w.y,
            wy * wy * err.z - 2.0 * zy * wy * w.z,
        );
        inertia.component_mul(&acc) + w.cross(&inertia.component_mul(&w))
    }

    /// Rotor allocation ("+" layout) of a thrust and torque demand. Yaw has the lowest priority:
    /// its torque is scaled down until no rotor leaves `[0, rotor_thrust_max_n]`; what still does
    /// is clamped. Returns the wrench the rotors then produce.
    pub fn mix(&self, thrust_n: f64, torque_body_nm: &Vec3) -> Wrench {
        let p = &self.params;
        let (l, c, f_max) = (p.arm_length_m, p.yaw_moment_per_thrust_m, p.rotor_thrust_max_n);
        let (a, b, yaw) = (torque_body_nm.x / l, torque_body_nm.y / l, torque_body_nm.z / c);
        let half = 0.5 * thrust_n;
        let base = [0.5 * (half - b), 0.5 * (half + a), 0.5 * (half + b), 0.5 * (half - a)];
        let dir = [-0.25 * yaw, 0.25 * yaw, -0.25 * yaw, 0.25 * yaw];
        let mut scale: f64 = 1.0;
        for (f0, d) in base.iter().zip(&dir) {
            if (0.0..=f_max).contains(f0) && *d != 0.0 {
                let room = if *d > 0.0 { (f_max - f0) / d } else { -f0 / d };
                scale = scale.min(room.max(0.0));
            }
        }
        let f = [0, 1, 2, 3].map(|i| {
            let fi = base[i] + scale * dir[i];
            if fi.is_finite() { fi.clamp(0.0, f_max) } else { 0.0 }
        });
        Wrench {
            thrust_n: f.iter().sum(),
            torque_body_nm: Vec3::new(l * (f[1] - f[3]), l * (f[2] - f[0]), c * (f[1] + f[3] - f[0] - f[2])),
            rotor_thrust_n: f,
        }
    }

    /// Time derivative of eq. 2.2 under a wrench: `x' = v`, `m v' = m g + R F`, `t' = T w`,
    /// `I w' = tau - w x I w`. Fails at gimbal lock (`T` singular).
    pub fn derivative(&self, x: &RigidBodyState, wrench: &Wrench) -> Result<RigidBodyState, ModelError> {
        let p = &self.params;
        let t = euler_rate_matrix(&x.att_rad).ok_or(ModelError::GimbalLock { pitch_rad: x.att_rad.y })?;
        let inertia = Matrix3::from_diagonal(&p.inertia());
        let w = x.rate_body_rad_s;
        let gyro = w.cross(&(inertia * w));
        Ok(RigidBodyState {
            pos_world: x.vel_world,
            vel_world: Vec3::new(0.0, 0.0, -p.g_mps2) + body_z_world(&x.att_rad) * (wrench.thrust_n / p.mass_kg),
            att_rad: t * w,
            rate_body_rad_s: (wrench.torque_body_nm - gyro).component_div(&p.inertia()),
        })
    }

    /// Advance `x` by `dt_s` under `cmd` (held constant). Returns the new state and the wrench of
    /// the last sub-step. Fails at gimbal lock or on a non-finite result; yaw is wrapped.
    pub fn step(
        &self,
        x: &RigidBodyState,
        cmd: &AttitudeCommand,
        dt_s: f64,
    ) -> Result<(RigidBodyState, Wrench), ModelError> {
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(ModelError::InvalidParam("dt_s"));
        }
        let n = self.substeps.max(1);
        let h = dt_s / f64::from(n);
        let mut s = *x;
        let mut wrench = self.mix(cmd.thrust_n, &Vec3::zeros());
        for _ in 0..n {
            wrench = self.mix(cmd.thrust_n, &self.attitude_torque_nm(&s, cmd));
            let f = |v: &SVector<f64, 12>| -> Result<SVector<f64, 12>, ModelError> {
                Ok(self.derivative(&RigidBodyState::from_vector(v), &wrench)?.to_vector())
            };
            let y = s.to_vector();
            let k1 = f(&y)?;
            let k2 = f(&(y + k1 * (0.5 * h)))?;
            let k3 = f(&(y + k2 * (0.5 * h)))?;
            let k4 = f(&(y + k3 * h))?;
            let next = y + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            if next.iter().any(|v| !v.is_finite()) {
                return Err(ModelError::NonFinite("rigid body state"));
            }
            s = RigidBodyState::from_vector(&next);
            s.att_rad.z = wrap_angle_rad(s.att_rad.z);
        }
        Ok((s, wrench))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hover_cmd(body: &RigidBody) -> AttitudeCommand {
        AttitudeCommand {
            roll_ref_rad: 0.0,
            pitch_ref_rad: 0.0,
            yaw_ref_rad: 0.0,
            thrust_n: body.params.hover_thrust_n(),
        }
    }

    #[test]
    fn hover_thrust_holds_position() {
        let body = RigidBody::report();
        let mut x = RigidBodyState::at_rest(Vec3::new(1.0, 2.0, 3.0));
        for _ in 0..100 {
            x = body.step(&x, &hover_cmd(&body), 0.05).unwrap().0;
        }
        assert!((x.pos_world - Vec3::new(1.0, 2.0, 3.0)).norm() < 1e-9);
    }

    #[test]
    fn mixer_reproduces_unsaturated_demands_and_clamps_rotors() {
        let body = RigidBody::report();
        let tau = Vec3::new(0.2, -0.1, 0.03);
        let w = body.mix(14.0, &tau);
        assert!((w.thrust_n - 14.0).abs() < 1e-12 && (w.torque_body_nm - tau).norm() < 1e-12);
        let sat = body.mix(100.0, &Vec3::zeros());
        assert!((sat.thrust_n - 4.0 * body.params.rotor_thrust_max_n).abs() < 1e-12);
        assert!(body.mix(-5.0, &Vec3::zeros()).thrust_n == 0.0);
    }

    #[test]
    fn attitude_loop_settles_on_references_with_the_equivalent_time_constant() {
        let body = RigidBody::report();
        let mut x = RigidBodyState::at_rest(Vec3::zeros());
        let cmd = AttitudeCommand { roll_ref_rad: 0.1, pitch_ref_rad: -0.15, ..hover_cmd(&body) };
        let tau = body.gains.equivalent_time_constant_s();
        let mut roll_at_tau = 0.0;
        for k in 1..=60 {
            x = body.step(&x, &cmd, 0.05).unwrap().0;
            if (f64::from(k) * 0.05 - 0.1).abs() < 1e-9 {
                roll_at_tau = x.att_rad.x;
            }
        }
        assert!((x.att_rad - Vec3::new(0.1, -0.15, 0.0)).norm() < 1e-3, "{:?}", x.att_rad);
        // A critically damped second-order loop reaches 1 - 3 e^-2 = 59 % at t = 2/w_n,
        // a first-order lag 63 %: the approximation of eq. 2.3.
        assert!((roll_at_tau / 0.1 - (1.0 - 3.0 * (-2.0f64).exp())).abs() < 0.02, "{roll_at_tau}");
        assert!((tau - 0.1).abs() < 1e-12);
    }

    #[test]
    fn yaw_steps_settle_with_yaw_yielding_to_roll_and_pitch() {
        let body = RigidBody::report();
        let mut x = RigidBodyState::at_rest(Vec3::zeros());
        let cmd = AttitudeCommand { roll_ref_rad: 0.1, pitch_ref_rad: -0.15, yaw_ref_rad: 3.0, ..hover_cmd(&body) };
        let w = body.mix(cmd.thrust_n, &body.attitude_torque_nm(&x, &cmd));
        let demand = body.attitude_torque_nm(&x, &cmd);
        assert!((w.torque_body_nm.xy() - demand.xy()).norm() < 1e-12, "roll/pitch torque kept");
        assert!(w.torque_body_nm.z.abs() < demand.z.abs(), "yaw torque reduced");
        for _ in 0..100 {
            x = body.step(&x, &cmd, 0.05).unwrap().0;
        }
        assert!((x.att_rad - Vec3::new(0.1, -0.15, 3.0)).norm() < 1e-3, "{:?}", x.att_rad);
    }

    #[test]
    fn gimbal_lock_is_an_error() {
        let body = RigidBody::report();
        let mut x = RigidBodyState::at_rest(Vec3::zeros());
        x.att_rad.y = std::f64::consts::FRAC_PI_2;
        assert!(matches!(body.step(&x, &hover_cmd(&body), 0.05), Err(ModelError::GimbalLock { .. })));
        assert!(matches!(body.step(&x, &hover_cmd(&body), f64::NAN), Err(ModelError::InvalidParam(_))));
    }

    #[test]
    fn gyroscopic_term_conserves_angular_momentum_without_torque() {
        let mut body = RigidBody::report();
        body.params.inertia_kgm2 = [0.01, 0.02, 0.03];
        let i = Vec3::from(body.params.inertia_kgm2);
        let x = RigidBodyState { rate_body_rad_s: Vec3::new(1.0, 0.5, -0.3), ..RigidBodyState::at_rest(Vec3::zeros()) };
        let free = Wrench { thrust_n: 0.0, torque_body_nm: Vec3::zeros(), rotor_thrust_n: [0.0; 4] };
        let d = body.derivative(&x, &free).unwrap();
        // d/dt |I w|^2 = 2 (I w) . (I w') = 2 (I w) . (-(w x I w)) = 0.
        let iw = i.component_mul(&x.rate_body_rad_s);
        assert!(iw.dot(&i.component_mul(&d.rate_body_rad_s)).abs() < 1e-15);
    }
}
