//! The benchmarks, each measuring the runtime from outside: flights they generate and fly
//! through the station (or its transports), and the figures they print. The binary's
//! `skein bench ...` commands drive them; `docs/benchmarks.md` has their results.

pub mod assign;
pub mod faults;
pub mod formation;
pub mod formation_links;
pub mod garbage;
pub mod links;
pub mod logging;
pub mod mocap;
pub mod qp;
pub mod robustness;
pub mod transitions;

pub use transitions::{BenchError, Failures, SizeResult, TransitionSpec, random_drones, run_transitions};
pub(crate) use transitions::{bench_config, trial_seed};
