//! Per-drone distributed MPC, pure and synchronous.
//!
//! [`DmpcController`] implements the poster's synchronous DMPC for point-to-point
//! transitions: each round it (1) checks the neighbours' plans shared in an earlier round
//! against its own previous plan, (2) adds soft collision constraints only for neighbours
//! predicted to conflict, (3) solves one QP with clarabel over the control points of a
//! clamped B-spline and returns the new [`Plan`] for the runtime to apply and share.
//! No clock, no I/O: time comes in as `t_ns`. See `docs/dmpc.md` for the formulation.

mod collision;
mod controller;
mod deadlock;
mod feasible;
mod give_way;
mod horizon;
mod hull;
mod neighbourhood;
mod params;
mod plan;
mod qp;
mod robust;
mod separation;

pub use controller::{
    ActiveConstraint, DmpcController, FallbackAction, Neighbour, Outcome, StepError, StepInput, StepOutput,
};
pub use neighbourhood::{NEIGHBOURHOOD_MARGIN_M, NeighbourGrid, in_neighbourhood, neighbourhood_radius_m, reach_box};
pub use params::{DmpcParams, ParamError, RobustConfig, Sharing, SolverKind, SolverParams};
pub use plan::{Intent, IntentRecord, Plan, PlanRecord, PlanSample, Proposals, ProposalsRecord};
pub use qp::{QpStatus, clarabel_dense, clarabel_dense_with};
pub use robust::{Controller, RobustDmpc, RobustParams, RobustStats};
pub use separation::{box_distance, separated};
pub use skein_qp::DenseQp;
