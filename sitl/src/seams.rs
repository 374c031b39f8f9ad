//! The SITL implementations of the station's seams, sharing one [`SitlWorld`].

use std::sync::{Arc, Mutex, MutexGuard};

use skein_link::{Command, Link, LinkError, LinkStats, Telemetry};
use skein_mocap::{MocapError, MocapFrame, MocapSource};
use skein_types::{BoxFuture, Clock};

use crate::SitlWorld;

/// Shared handle to a simulated world.
#[derive(Debug, Clone)]
pub struct Sitl(Arc<Mutex<SitlWorld>>);

impl Sitl {
    /// Wrap a world.
    pub fn new(world: SitlWorld) -> Self {
        Self(Arc::new(Mutex::new(world)))
    }

    /// Lock the world (a poisoned lock is recovered: the world has no invariants a panic
    /// elsewhere could break).
    pub fn world(&self) -> MutexGuard<'_, SitlWorld> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The link to drone `index`.
    pub fn link(&self, index: usize) -> SitlLink {
        SitlLink { sitl: self.clone(), index, stats: LinkStats::default() }
    }

    /// The mocap source.
    pub fn mocap(&self) -> SitlMocap {
        SitlMocap { sitl: self.clone() }
    }

    /// The simulated clock.
    pub fn clock(&self) -> SitlClock {
        SitlClock { sitl: self.clone() }
    }
}

/// In-process link to one simulated drone.
#[derive(Debug)]
pub struct SitlLink {
    sitl: Sitl,
    index: usize,
    stats: LinkStats,
}

impl Link for SitlLink {
    fn send(&mut self, _t_ns: u64, cmd: &Command) -> Result<(), LinkError> {
        self.sitl.world().command(self.index, cmd);
        self.stats.sent += 1;
        self.stats.acked += 1;
        Ok(())
    }

    fn poll(&mut self, _t_ns: u64, _out: &mut Vec<Telemetry>) -> Result<(), LinkError> {
        Ok(())
    }

    fn stats(&self) -> LinkStats {
        self.stats
    }
}

/// The simulated mocap system.
#[derive(Debug)]
pub struct SitlMocap {
    sitl: Sitl,
}

impl MocapSource for SitlMocap {
    fn poll(&mut self, out: &mut Vec<MocapFrame>) -> Result<(), MocapError> {
        self.sitl.world().drain_frames(out);
        Ok(())
    }
}

/// Simulated time: sleeping advances the physics.
#[derive(Debug)]
pub struct SitlClock {
    sitl: Sitl,
}

impl Clock for SitlClock {
    fn now_ns(&self) -> u64 {
        self.sitl.world().t_ns()
    }

    fn sleep_until(&self, t_ns: u64) -> BoxFuture<'_, ()> {
        self.sitl.world().advance_to(t_ns);
        Box::pin(std::future::ready(()))
    }
}
