//! Drone MPC tasks as their own processes, over Zenoh (feature `zenoh`; `docs/agents.md`).
//!
//! The station is a Zenoh router; each agent (`skein agent`) is a client that runs one
//! drone's controller. Key expressions, for a swarm named `<swarm>` (the config's name):
//!
//! | key | from | what |
//! |---|---|---|
//! | `skein/<swarm>/<drone>/input` | station | [`ToAgent`]: seeds, goals, rounds |
//! | `skein/<swarm>/<drone>/plan` | agent | [`SharedPlan`]: its plan of a round |
//! | `skein/<swarm>/<drone>/obstacle` | station | [`SharedPlan`]: the drone's take-off, hold or landing |
//! | `skein/<swarm>/<drone>/alive` | agent | liveliness token, while the agent runs |
//! | `skein/<swarm>/station/alive` | station | liveliness token, while the station runs |
//!
//! Agents subscribe to every drone's `plan` and `obstacle` and keep the newest of each; the
//! station keeps the links, mocap, supervisors and streaming, and flies each drone on the
//! newest plan its agent sent.

mod agent;
mod host;
mod spawn;
mod wire;

#[cfg(test)]
mod tests;

pub use agent::{AgentError, run_agent};
pub use host::{AgentHost, HostError};
pub use spawn::Agents;
pub use wire::{PlanKey, SharedPlan, Source, StepReport, ToAgent};

/// The key expression of `what` for `drone` of `swarm`.
pub fn key(swarm: &str, drone: &str, what: &str) -> String {
    format!("skein/{}/{}/{what}", key_chunk(swarm), key_chunk(drone))
}

/// A name as one chunk of a key expression: Zenoh's wildcards and separators replaced by `_`.
pub fn key_chunk(name: &str) -> String {
    let s: String =
        name.chars().map(|c| if matches!(c, '/' | '*' | '$' | '?' | '#' | ' ') { '_' } else { c }).collect();
    if s.is_empty() { "_".into() } else { s }
}

/// How plans are sent when a receiver's queue is full. Free-running: dropped, so that a frozen
/// agent does not stall the others (the next round's plan supersedes a lost one, and the robust
/// controller is safe under loss). Lockstep: the sender waits, as every plan named must arrive.
fn plan_congestion(lockstep: bool) -> zenoh::qos::CongestionControl {
    if lockstep { zenoh::qos::CongestionControl::Block } else { zenoh::qos::CongestionControl::Drop }
}

/// The Zenoh config of a station (router listening on `endpoint`) or an agent (client
/// connecting to it); no multicast scouting, so flights on one machine never meet.
fn zenoh_config(router: bool, endpoint: &str) -> Result<zenoh::Config, String> {
    let mut c = zenoh::Config::default();
    let ep = serde_json::to_string(&[endpoint]).map_err(|e| e.to_string())?;
    let set = |c: &mut zenoh::Config, k: &str, v: &str| c.insert_json5(k, v).map_err(|e| format!("{k}: {e}"));
    set(&mut c, "mode", if router { "\"router\"" } else { "\"client\"" })?;
    set(&mut c, if router { "listen/endpoints" } else { "connect/endpoints" }, &ep)?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    if !router {
        // An agent started before its station keeps trying for a while.
        set(&mut c, "connect/timeout_ms", "30000")?;
    }
    Ok(c)
}
