//! Simulated sensors: ground truth plus zero-mean Gaussian noise (section 2, Table 4.1).

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, StandardNormal};
use skein_types::Vec3;

use super::layout::SensorNoise;
use crate::euler::{rotation_world_from_body, wrap_angle_rad};
use crate::model::RigidBodyState;

/// A relative-localisation reading of one neighbour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativeMeasurement {
    /// Neighbour position minus own position, in the own body frame (m).
    pub rel_pos_body_m: Vec3,
    /// Neighbour yaw minus own yaw (rad).
    pub rel_yaw_rad: f64,
}

/// Seeded sensor simulator of one agent; the same seed and call sequence give the same readings.
#[derive(Debug, Clone)]
pub struct SensorSim {
    noise: SensorNoise,
    rng: Xoshiro256PlusPlus,
}

impl SensorSim {
    /// A simulator with the given noise and seed.
    pub fn new(noise: SensorNoise, seed: u64) -> Self {
        Self { noise, rng: Xoshiro256PlusPlus::seed_from_u64(seed) }
    }

    /// Optic flow: body-frame velocity `R^T v` plus noise.
    pub fn optic_flow(&mut self, own: &RigidBodyState) -> Vec3 {
        let s = self.noise.optic_flow_mps;
        rotation_world_from_body(&own.att_rad).transpose() * own.vel_world + self.gauss3(s)
    }

    /// IMU attitude (roll, pitch, yaw) plus noise; yaw wrapped.
    pub fn attitude(&mut self, own: &RigidBodyState) -> Vec3 {
        let mut a = own.att_rad + self.gauss3(self.noise.attitude_rad);
        a.z = wrap_angle_rad(a.z);
        a
    }

    /// Gyro: body rates plus noise.
    pub fn gyro(&mut self, own: &RigidBodyState) -> Vec3 {
        own.rate_body_rad_s + self.gauss3(self.noise.gyro_rad_s)
    }

    /// Global localisation: position plus noise.
    pub fn absolute_position(&mut self, own: &RigidBodyState) -> Vec3 {
        own.pos_world + self.gauss3(self.noise.abs_pos_m)
    }

    /// Relative localisation of `neighbour` from `own`.
    pub fn relative(&mut self, own: &RigidBodyState, neighbour: &RigidBodyState) -> RelativeMeasurement {
        let rt = rotation_world_from_body(&own.att_rad).transpose();
        let rel_pos_body_m = rt * (neighbour.pos_world - own.pos_world) + self.gauss3(self.noise.rel_pos_m);
        let yaw_noise = self.gauss(self.noise.rel_yaw_rad);
        RelativeMeasurement {
            rel_pos_body_m,
            rel_yaw_rad: wrap_angle_rad(neighbour.att_rad.z - own.att_rad.z + yaw_noise),
        }
    }

    fn gauss(&mut self, sigma: f64) -> f64 {
        let z: f64 = StandardNormal.sample(&mut self.rng);
        sigma * z
    }

    fn gauss3(&mut self, sigma: f64) -> Vec3 {
        Vec3::new(self.gauss(sigma), self.gauss(sigma), self.gauss(sigma))
    }
}
