//! Where the drones' controllers run: tasks of the station's process (the default), or agent
//! processes over Zenoh (feature `zenoh`, [`crate::agents`], `docs/agents.md`), for `skein sim`
//! and `skein fly` alike.

use std::path::PathBuf;

use crate::{
    bus::WireStats,
    config::FlightConfig,
    swarm::{RemoteControllers, TaskChannels},
};

/// Where the drones' controllers run, and so how their plans travel.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum BusRuntime {
    /// Tasks of the station's process, plans on the in-process bus.
    #[default]
    InProcess,
    /// Agent processes, plans over Zenoh.
    Zenoh(ZenohBus),
}

/// Agents over Zenoh: where the station listens, and who starts the agents.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ZenohBus {
    /// The endpoint the station listens on (`tcp/127.0.0.1:7447`); `None`: a free loopback port.
    pub listen: Option<String>,
    /// Start one agent per drone with this `skein` executable; `None`: agents are started by
    /// someone else (`skein agent`, on this machine or others).
    pub spawn: Option<PathBuf>,
    /// How long the station waits for every agent before the flight.
    pub join_timeout: std::time::Duration,
    /// The least time the station waits for an agent's plan in a round, whatever
    /// `[bus] reply_timeout_ms` says: a SITL flight that does not run on wall time sets it
    /// (its clock stands still while the station waits, so a slow agent costs wall time only).
    pub min_reply_timeout: std::time::Duration,
}

/// The least reply timeout of a SITL flight that does not run on wall time.
pub const UNPACED_REPLY_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Remote controller tasks, one per drone, and what the flight loop shares with them.
pub(crate) type RemoteParts = (Vec<TaskChannels>, Box<dyn RemoteControllers>);

/// A flight's agents, kept for as long as the flight lasts.
pub(crate) struct RemoteFlight {
    #[cfg(feature = "zenoh")]
    agents: crate::agents::Agents,
    parts: Option<RemoteParts>,
}

impl RemoteFlight {
    /// Start (or wait for) the agents `bus` asks for; `None` in-process.
    #[cfg(feature = "zenoh")]
    pub async fn start(cfg: &FlightConfig, seed: u64, bus: &BusRuntime) -> Result<Option<Self>, String> {
        let BusRuntime::Zenoh(z) = bus else { return Ok(None) };
        if cfg.formation.is_some() {
            return Err("formation flights run their controllers in the station's process only".into());
        }
        let mut agents = crate::agents::Agents::start(cfg, seed, z).await.map_err(|e| e.to_string())?;
        let parts = agents.controllers().await.map_err(|e| e.to_string())?;
        Ok(Some(Self { agents, parts: Some(parts) }))
    }

    /// Without the `zenoh` feature, controllers run in-process only.
    #[cfg(not(feature = "zenoh"))]
    pub async fn start(_: &FlightConfig, _: u64, bus: &BusRuntime) -> Result<Option<Self>, String> {
        match bus {
            BusRuntime::InProcess => Ok(None),
            BusRuntime::Zenoh(_) => Err("this skein was built without the `zenoh` feature".into()),
        }
    }

    /// The controllers, for the flight loop (once).
    pub fn take_controllers(&mut self) -> Option<RemoteParts> {
        self.parts.take()
    }

    /// What went over the network.
    pub fn stats(&self) -> WireStats {
        #[cfg(feature = "zenoh")]
        return self.agents.stats();
        #[cfg(not(feature = "zenoh"))]
        WireStats::default()
    }
}
