//! Clocks of the station: wall-clock pacing for simulated time.

use std::sync::Arc;

use skein_types::{BoxFuture, Clock};
use tokio::time::Instant;

/// Runs a simulated clock no faster than the wall clock (`--realtime`): each sleep advances
/// the simulation, then waits until as much wall time as simulated time has passed.
pub struct PacedClock {
    inner: Arc<dyn Clock>,
    start_wall: Instant,
    start_ns: u64,
}

impl PacedClock {
    /// Pace `inner` from now on.
    pub fn new(inner: Arc<dyn Clock>) -> Self {
        let start_ns = inner.now_ns();
        Self { inner, start_wall: Instant::now(), start_ns }
    }
}

impl Clock for PacedClock {
    fn now_ns(&self) -> u64 {
        self.inner.now_ns()
    }

    fn sleep_until(&self, t_ns: u64) -> BoxFuture<'_, ()> {
        Box::pin(async move {
            self.inner.sleep_until(t_ns).await;
            let wall = self.start_wall + std::time::Duration::from_nanos(t_ns.saturating_sub(self.start_ns));
            tokio::time::sleep_until(wall).await;
        })
    }
}

/// The wall clock: nanoseconds since the clock was made (monotonic), for flights on real time.
#[derive(Debug, Clone, Copy)]
pub struct WallClock {
    start: std::time::Instant,
}

impl WallClock {
    /// A clock reading 0 now.
    pub fn new() -> Self {
        Self { start: std::time::Instant::now() }
    }

    /// The instant a clock time stands for.
    pub fn instant(&self, t_ns: u64) -> std::time::Instant {
        self.start + std::time::Duration::from_nanos(t_ns)
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now_ns(&self) -> u64 {
        u64::try_from(self.start.elapsed().as_nanos()).unwrap_or(u64::MAX)
    }

    fn sleep_until(&self, t_ns: u64) -> BoxFuture<'_, ()> {
        let wall = self.instant(t_ns);
        Box::pin(async move { tokio::time::sleep_until(wall.into()).await })
    }
}
