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
        SitlLink { sitl: self.clone(), index, stats: LinkStats::default(), next_battery_ns: 0 }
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

/// Battery reports of the in-process link, as a Crazyflie's `pm.vbat` log (ns).
pub const BATTERY_PERIOD_NS: u64 = 1_000_000_000;

/// In-process link to one simulated drone, behaving as a radio link would: every command
/// delivered is acknowledged and every poll hears from the drone (its acks), except inside the
/// drone's `link_faults` windows, where commands are lost (counted, not acknowledged) and
/// nothing comes back. The battery is reported about once a second (cell volts, as `pm.vbat`).
#[derive(Debug)]
pub struct SitlLink {
    sitl: Sitl,
    index: usize,
    stats: LinkStats,
    next_battery_ns: u64,
}

impl Link for SitlLink {
    fn send(&mut self, _t_ns: u64, cmd: &Command) -> Result<(), LinkError> {
        let mut world = self.sitl.world();
        self.stats.sent += 1;
        if !world.link_up(self.index) {
            self.stats.lost += 1;
            return Ok(());
        }
        world.command(self.index, cmd);
        self.stats.acked += 1;
        Ok(())
    }

    fn poll(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) -> Result<(), LinkError> {
        let world = self.sitl.world();
        if !world.link_up(self.index) {
            return Ok(());
        }
        self.stats.received += 1;
        if world.t_ns() >= self.next_battery_ns
            && let Some(volts) = world.battery_v(self.index)
        {
            self.next_battery_ns = world.t_ns() + BATTERY_PERIOD_NS;
            out.push(Telemetry::Battery { t_ns, volts, remaining_pct: None });
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{LinkFault, MocapSim, SitlConfig, Spawn};
    use skein_types::{Setpoint, Vec3};

    const S: u64 = 1_000_000_000;

    fn world(link_faults: Vec<LinkFault>) -> Sitl {
        let cfg = SitlConfig { link_faults, gust_n: 0.0, ..SitlConfig::default() };
        let drones = [(Arc::from("cf1"), Vec3::new(0.0, 0.0, 1.0)), (Arc::from("cf2"), Vec3::new(1.0, 0.0, 1.0))];
        let mocap = MocapSim { rate_hz: 100.0, noise_m: 0.0 };
        Sitl::new(SitlWorld::new(cfg, mocap, &drones, 1, Spawn::Hovering).unwrap())
    }

    #[test]
    fn the_link_acks_commands_hears_every_poll_and_reports_the_battery_once_a_second() {
        let sitl = world(Vec::new());
        let (mut link, clock) = (sitl.link(0), sitl.clock());
        let mut telemetry = Vec::new();
        let sp = Command::Setpoint(Setpoint::hover(Vec3::new(0.0, 0.0, 1.0)).unwrap());
        for k in 0..150u64 {
            let t = k * 20_000_000;
            drop(clock.sleep_until(t));
            link.send(t, &sp).unwrap();
            link.poll(t, &mut telemetry).unwrap();
        }
        let s = link.stats();
        assert_eq!((s.sent, s.acked, s.lost, s.received), (150, 150, 0, 150));
        let volts: Vec<f64> = telemetry
            .iter()
            .map(|t| match t {
                Telemetry::Battery { volts, remaining_pct: None, .. } => *volts,
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(volts.len(), 3, "at 0, 1 and 2 s");
        assert!(volts[0] > volts[2] && volts[2] > 4.1, "{volts:?}");
    }

    #[test]
    fn inside_a_link_fault_nothing_passes_and_the_drone_is_left_to_its_watchdog() {
        let sitl = world(vec![LinkFault { body: "cf2".into(), at_s: 1.0, duration_s: 3.0 }]);
        let (mut a, mut b, clock) = (sitl.link(0), sitl.link(1), sitl.clock());
        let mut telemetry = Vec::new();
        for k in 0..250u64 {
            let t = k * 20_000_000;
            drop(clock.sleep_until(t));
            assert_eq!(sitl.world().link_up(1), !(50..200).contains(&k));
            for (link, x) in [(&mut a, 0.0), (&mut b, 1.0)] {
                link.send(t, &Command::Setpoint(Setpoint::hover(Vec3::new(x, 0.0, 1.0)).unwrap())).unwrap();
                link.poll(t, &mut telemetry).unwrap();
            }
        }
        assert_eq!((a.stats().acked, a.stats().lost, a.stats().received), (250, 0, 250));
        let s = b.stats();
        assert_eq!((s.sent, s.acked, s.lost, s.received), (250, 100, 150, 100));
        assert!(sitl.world().link_up(1), "up again after 4 s");
        drop(clock.sleep_until(5 * S));
        let w = sitl.world();
        assert!(w.drones()[1].is_locked(), "2 s without setpoints");
        assert_eq!(
            w.crashes().iter().map(|c| (c.drone, c.cause)).collect::<Vec<_>>(),
            [(1, crate::CrashCause::Watchdog)]
        );
    }
}
