//! One agent's EKF fed by its simulated sensors (Table 4.1).

use crate::channel::link_seed;
use crate::ekf::{Ekf, EkfError, EkfLayout, EkfParams, InitialUncertainty, ProcessInput, SensorSim};
use crate::model::RigidBodyState;
use crate::scenario::Scenario;

/// One agent's EKF and sensors.
pub(super) struct Estimator {
    pub(super) ekf: Ekf,
    sensors: SensorSim,
}

/// Salt separating the sensor seeds from the channel seeds of [`link_seed`].
const SENSOR_SEED_SALT: u64 = 0x5e45_0a5e_45e5_0a5e;

impl Estimator {
    pub(super) fn new(
        p: EkfParams,
        sc: &Scenario,
        truth: &[RigidBodyState],
        i: usize,
        seed: u64,
    ) -> Result<Self, EkfError> {
        let nbs: Vec<RigidBodyState> =
            if i == 0 { Vec::new() } else { sc.formation.neighbours(i).iter().map(|&j| truth[j]).collect() };
        let layout = if i == 0 { EkfLayout::leader() } else { EkfLayout::follower(nbs.len()) };
        let x0 = layout.vector_from_truth(&truth[i], &nbs);
        let p0 = InitialUncertainty::default().covariance(&layout);
        Ok(Self {
            ekf: Ekf::new(layout, p, x0, p0)?,
            sensors: SensorSim::new(p.noise, link_seed(seed ^ SENSOR_SEED_SALT, i, i)),
        })
    }

    /// Time and measurement updates after a plant step of agent `i` from `before` to `truth[i]`.
    pub(super) fn update(
        &mut self,
        sc: &Scenario,
        before: &RigidBodyState,
        truth: &[RigidBodyState],
        i: usize,
        thrust_n: f64,
    ) -> Result<(), EkfError> {
        let now = &truth[i];
        // The gyro reading stands for the IMU samples of the step: the mean of the end rates.
        let mean = RigidBodyState { rate_body_rad_s: (before.rate_body_rad_s + now.rate_body_rad_s) / 2.0, ..*before };
        let gyro_rad_s = self.sensors.gyro(&mean);
        self.ekf.predict(&ProcessInput { thrust_n, gyro_rad_s }, sc.dt_s)?;
        self.ekf.update_optic_flow(&self.sensors.optic_flow(now))?;
        self.ekf.update_attitude(&self.sensors.attitude(now))?;
        if i == 0 {
            self.ekf.update_absolute_position(&self.sensors.absolute_position(now))?;
        } else {
            for (slot, &j) in sc.formation.neighbours(i).iter().enumerate() {
                let z = self.sensors.relative(now, &truth[j]);
                self.ekf.update_neighbour(slot, &z)?;
            }
        }
        Ok(())
    }

    /// `e^T P_v^-1 e` of the own-velocity estimate against the true velocity (0 if `P_v` is
    /// singular, which a valid filter never is).
    pub(super) fn velocity_nees(&self, true_vel_world: skein_types::Vec3) -> f64 {
        let i = self.ekf.layout().vel();
        let (x, p) = (self.ekf.state(), self.ekf.covariance());
        let err = nalgebra::Vector3::new(x[i], x[i + 1], x[i + 2]) - true_vel_world;
        let p_v = p.fixed_view::<3, 3>(i, i).into_owned();
        p_v.try_inverse().map_or(0.0, |inv| err.dot(&(inv * err)))
    }

    /// Fuse what each neighbour slot's freshest message predicts for now (`(velocity, age)`),
    /// if the filter is set to ([`EkfParams::shared_velocity_std_mps`]).
    pub(super) fn fuse_shared_velocities(
        &mut self,
        slots: usize,
        predicted: impl Fn(usize) -> Option<(skein_types::Vec3, u64)>,
    ) -> Result<(), EkfError> {
        let p = *self.ekf.params();
        let Some(std0) = p.shared_velocity_std_mps else { return Ok(()) };
        for slot in 0..slots {
            if let Some((v, age)) = predicted(slot) {
                let std = std0 + p.shared_velocity_std_growth_mps * age.saturating_sub(1) as f64;
                self.ekf.update_shared_velocity(slot, &v, std)?;
            }
        }
        Ok(())
    }
}
