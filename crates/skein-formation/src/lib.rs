//! Pure, deterministic foundation for leader-follower formation flight with distributed MPC,
//! after the report "Distributed Model Predictive Control Architectures for Multi-Rotor Micro
//! Aerial Vehicles" (chapters 2-4). No I/O, no clock, no async: every random draw comes from a
//! seeded Xoshiro256++ stream.
//!
//! | module | report | contents |
//! |---|---|---|
//! | [`model`] | eq. 2.1-2.3, 3.1-3.3, Fig. 2.1 | 6-DoF rigid body + attitude controller; MPC prediction model, discrete step, exact Jacobians |
//! | [`ekf`] | ch. 2, Table 4.1 | per-agent EKF (leader `[x v t]`, follower `[v t (dx_j v_j dpsi_j)...]`), sensor simulator |
//! | [`scenario`] | Table 4.1, Fig. 4.1, 4.7 | formation slots, neighbour graph for `M` followers, the two reference trajectories, TOML specs |
//! | [`metrics`] | eq. 4.1-4.5 | `e`, `e(k)`, `e_ij(k)`, `P_ij(eps)` |
//! | [`channel`] | eq. 4.6 | constant or Gaussian delay, packet loss, for any message type |
//! | [`euler`] | eq. 2.2 | ZYX Euler angles, `R_b^n`, `T`, their derivatives |
//!
//! # Frames and units
//!
//! World frame z-up (as `skein-types`), `g = [0, 0, -9.81]` m/s^2; body frame x forward, z up
//! (thrust along +z body). Attitude `att_rad = [roll, pitch, yaw]`, ZYX, `R = Rz Ry Rx`. Time in
//! steps of `dt = 0.05` s (Table 4.1) unless a name says `_s`. Relative positions follow
//! chapter 3: `dx_ij = x_j - x_i`.
//!
//! # Where the report is silent or ambiguous (our choices)
//!
//! - **Frame of Table 4.1.** `{n}` read as z-up (eq. 2.2's `F = [0 0 F_z]` with positive `F_z`):
//!   slots used verbatim, followers 0.5 m below the leader; `SlotFrame::ZDown` maps a NED/FRD
//!   reading by `(x, -y, -z)`. Slots world-fixed by default (eq. 3.7's constant `dx_ref,ij`),
//!   optionally heading-relative.
//! - **"F1 w.r.t. L"** read as `x_F1 - x_L`; the three rows are then consistent.
//! - **Eq. 4.1-4.3 sign.** `dx^d_ij` there is the desired `x_i - x_j` (else a perfect formation
//!   scores 2); eq. 4.2 divides by `M`, not by the number of pairs, exactly as written.
//! - **Vehicle.** Table 4.1's "vehicle length" 0.21 m read as arm length; inertia
//!   `diag(0.0082, 0.0082, 0.0151)` kg m^2 estimated from parts; "+" rotor layout, thrust-to-weight
//!   2, yaw moment 0.016 m per N; PD attitude controller (20 rad/s roll/pitch, 6 rad/s yaw,
//!   critically damped, yaw de-prioritised on saturation) run at 500 Hz inside the 0.05 s step.
//! - **Eq. 2.3 parameters.** `tau = 0.1` s (the attitude loop's equivalent first-order time
//!   constant `2 zeta / w_n`), `k = 1`; RK4 with 2 sub-steps; the yaw reference is a parameter.
//! - **EKF.** Commanded thrust and gyro drive the prediction (the report gives no accelerometer
//!   noise); optic flow measures body-frame velocity; relative localisation measures the
//!   neighbour's position in the own body frame (0.025 m per axis) and relative yaw (1 deg);
//!   followers also estimate neighbour velocities (random walk), needed for `dx_j' = v_j - v`
//!   and by the decentralised MPC; leader absolute fix 0.05 m; process-noise densities ours.
//! - **Trajectories.** Figures only in the report: our geometries match the stated speeds (2 m/s,
//!   1.88 m/s) and leg times (5 s, 12 s); see [`scenario::ScenarioSpec::scenario_1`] and
//!   [`scenario::ScenarioSpec::scenario_2`].
//! - **Channel.** Delay `d` means received at step `k + d`; Gaussian delays rounded to steps and
//!   clamped at 0; messages may overtake each other ([`channel::LatestValue`] keeps the freshest).

pub mod channel;
pub mod closed_loop;
pub mod controller;
pub mod ekf;
pub mod euler;
pub mod flight;
pub mod metrics;
pub mod model;
pub mod scenario;

pub use channel::{Channel, ChannelError, ChannelParams, DelayModel, Delivered, LatestValue, SendOutcome, link_seed};
pub use controller::{
    AdmmFollower, AdmmParams, Consensus, ControlError, ControlInput, ControlOutput, DecentralizedFollowerMpc,
    DmpcParams, FollowerMpc, FormationController, LeaderMpc, PsoMpc, PsoParams,
};
pub use ekf::{
    Ekf, EkfError, EkfLayout, EkfParams, Innovation, ProcessInput, RelativeMeasurement, SensorNoise, SensorSim,
};
pub use flight::{ControllerKind, FeedbackKind, FlightSpecError, FormationFlightSpec};
pub use metrics::{FormationMetrics, MetricsError};
pub use model::{
    AttitudeCommand, FollowerState, LeaderState, ModelError, MpcInput, PredictionModel, PredictionParams, RigidBody,
    RigidBodyParams, RigidBodyState,
};
pub use scenario::{Formation, FormationSpec, ReferenceSample, Scenario, ScenarioError, ScenarioSpec, Trajectory};
