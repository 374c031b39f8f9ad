//! The skein ground station: configs, the flight loop, SITL flights and benchmarks.
//!
//! The binary `skein` (crate `skein`) is a thin CLI over this library.

pub mod bench;
pub mod bus;
pub mod config;
pub mod sim;
pub mod swarm;

pub use config::{ConfigError, FlightConfig};
pub use sim::{SimError, SimOutcome, SitlRig, fly_sitl, run_sim};
pub use swarm::{FlightError, FlightReport, Swarm};
