//! Starting a flight's agents: the station's router, one `skein agent` process per drone (or
//! agents someone else starts), and waiting until every one is there.

use std::{
    process::{Child, Command, Stdio},
    time::{Duration, Instant},
};

use super::host::{AgentHost, HostError};
use crate::{
    bus::WireStats,
    config::FlightConfig,
    remote::ZenohBus,
    swarm::{RemoteControllers, TaskChannels},
};

/// A flight's agents and the station's side of them; agent processes it started are
/// stopped when it is dropped.
pub struct Agents {
    host: AgentHost,
    children: Vec<(String, Child)>,
}

impl Agents {
    /// Listen, start the agents if `z` says so, and wait until all of them are there.
    pub async fn start(cfg: &FlightConfig, seed: u64, z: &ZenohBus) -> Result<Self, HostError> {
        let endpoint = match &z.listen {
            Some(e) => e.clone(),
            None => free_loopback_endpoint()?,
        };
        let host = AgentHost::open(cfg, &endpoint, z.min_reply_timeout).await?;
        let mut agents = Self { host, children: Vec::new() };
        if let Some(exe) = &z.spawn {
            if !std::path::Path::new(&cfg.file).is_file() {
                return Err(HostError::Agent(
                    "all".into(),
                    format!("agents read the config file, `{}` is none", cfg.file),
                ));
            }
            for d in &cfg.drones {
                let child = Command::new(exe)
                    .args(["agent", &cfg.file, "--drone", &d.name, "--connect", &endpoint])
                    .args(["--seed", &seed.to_string()])
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .spawn()
                    .map_err(|e| HostError::Agent(d.name.clone(), format!("{}: {e}", exe.display())))?;
                agents.children.push((d.name.clone(), child));
            }
        }
        agents.join(z.join_timeout).await?;
        Ok(agents)
    }

    /// Wait until every agent is there, at most `timeout_s`; an agent process that exits
    /// first is an error at once.
    async fn join(&mut self, timeout: Duration) -> Result<(), HostError> {
        let deadline = Instant::now() + timeout;
        loop {
            let missing = self.host.missing();
            if missing.is_empty() {
                return Ok(());
            }
            for (name, child) in &mut self.children {
                if let Ok(Some(status)) = child.try_wait() {
                    return Err(HostError::Agent(name.clone(), format!("exited before the flight ({status})")));
                }
            }
            if Instant::now() >= deadline {
                return Err(HostError::Missing(missing, timeout.as_secs_f64()));
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// The endpoint agents connect to.
    pub fn endpoint(&self) -> &str {
        self.host.endpoint()
    }

    /// The remote controller tasks for the flight loop (call once).
    pub(crate) async fn controllers(&mut self) -> Result<(Vec<TaskChannels>, Box<dyn RemoteControllers>), HostError> {
        self.host.controllers().await
    }

    /// What went over Zenoh so far.
    pub fn stats(&self) -> WireStats {
        self.host.stats()
    }
}

impl Drop for Agents {
    fn drop(&mut self) {
        for (_, child) in &mut self.children {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// A TCP endpoint on a loopback port free right now.
fn free_loopback_endpoint() -> Result<String, HostError> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").map_err(|e| HostError::Zenoh(e.to_string()))?;
    let port = listener.local_addr().map_err(|e| HostError::Zenoh(e.to_string()))?.port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}
