//! The skein ground station: configs, the flight loop, SITL flights and benchmarks.
//!
//! The binary `skein` (crate `skein`) is a thin CLI over this library.

#[cfg(feature = "zenoh")]
pub mod agents;
pub mod assign;
pub mod bench;
pub mod bus;
pub mod clock;
pub mod config;
pub mod cpu;
pub mod flightlog;
pub mod fly;
pub mod formation_log;
pub mod formation_sim;
pub mod formation_station;
pub mod live;
pub mod observer;
pub mod remote;
pub mod replay;
pub mod report;
pub mod sim;
pub mod sitl_host;
pub mod swarm;

pub use config::{ConfigError, FlightConfig};
pub use formation_sim::{FormationConfig, FormationError, FormationOptions, FormationOutcome};
pub use remote::{BusRuntime, ZenohBus};
pub use sim::{
    SimError, SimOptions, SimOutcome, SimTransport, SitlRig, fly_sitl, run_sim, run_sim_watched, run_sim_with,
};
pub use skein_log::records::FormationSummary;
pub use swarm::{FlightError, FlightReport, OperatorCommand, PreflightFailure, Swarm};
