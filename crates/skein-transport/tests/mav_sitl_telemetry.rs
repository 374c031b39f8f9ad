//! The station's `MavVehicleLink` against the SITL's PX4 vehicle behind a real loopback socket
//! (`skein_sitl::net`), on wall time: the battery arrives from BATTERY_STATUS as the 4S pack of
//! the world's cells (SYS_STATUS not passed on beside it), and the vehicle's STATUSTEXTs arrive
//! as `Telemetry::Text` in its words, PX4's trailing tab dropped, the offboard failsafe critical.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::Arc;
use std::time::{Duration, Instant};

use skein_link::mav::{Autopilot, OffboardState};
use skein_link::{Command, Link, Telemetry};
use skein_sitl::{
    MocapSim, Sitl, SitlConfig, SitlWorld, Spawn,
    net::{NetSitl, Vehicle},
};
use skein_transport::{MavHub, MavVehicleLink};
use skein_types::{Setpoint, Vec3};

struct Station {
    start: Instant,
    link: MavVehicleLink,
    host: NetSitl,
    telemetry: Vec<Telemetry>,
}

impl Station {
    /// `seconds` of wall time: the SITL advances, the link polls and sends `cmd` every 10 ms.
    fn run(&mut self, seconds: f64, cmd: Option<Command>) {
        let until = self.start.elapsed() + Duration::from_secs_f64(seconds);
        while self.start.elapsed() < until {
            let t = u64::try_from(self.start.elapsed().as_nanos()).unwrap();
            self.host.advance_to(t);
            self.link.poll(t, &mut self.telemetry).unwrap();
            if let Some(cmd) = cmd {
                self.link.send(t, &cmd).unwrap();
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

#[test]
fn a_sitl_px4_tells_the_station_its_battery_and_what_happens() {
    // The station's socket first, then a PX4 vehicle on the floor sending to it.
    let hub = MavHub::udp(([127, 0, 0, 1], 0).into(), false, None).unwrap();
    let station = hub.local_addr().unwrap();
    let link = hub.vehicle(1, 1).unwrap();
    let cfg = SitlConfig { gust_n: 0.0, ..SitlConfig::default() };
    let drones = [(Arc::from("px1"), Vec3::new(0.0, 0.0, 1.0))];
    let world =
        SitlWorld::new(cfg, MocapSim { rate_hz: 100.0, noise_m: 0.0 }, &drones, 1, Spawn::OnGround { floor_z_m: 0.0 })
            .unwrap();
    let host =
        NetSitl::bind(Sitl::new(world), &[Vehicle::Mavlink { station, sysid: 1, autopilot: Autopilot::Px4 }], None)
            .unwrap();
    let mut st = Station { start: Instant::now(), link, host, telemetry: Vec::new() };
    let hold = |z: f64| Some(Command::Setpoint(Setpoint::hover(Vec3::new(0.0, 0.0, z)).unwrap()));
    st.run(1.5, hold(0.0));
    st.run(0.05, Some(Command::Arm));
    st.run(2.5, hold(0.5));
    assert_eq!(st.link.offboard_state(), OffboardState::Engaged, "{:?}", st.link.failure());
    // Stop streaming: PX4's offboard-loss failsafe after 1 s.
    st.run(1.5, None);
    let Station { host, telemetry, .. } = st;

    let cell_v = host.sitl().world().battery_v(0).unwrap();
    let batteries: Vec<(f64, Option<f64>)> = telemetry
        .iter()
        .filter_map(|t| match t {
            Telemetry::Battery { volts, remaining_pct, .. } => Some((*volts, *remaining_pct)),
            _ => None,
        })
        .collect();
    assert!(batteries.len() >= 4, "BATTERY_STATUS at 1 Hz, SYS_STATUS not beside it: {batteries:?}");
    for (volts, pct) in &batteries {
        assert!((cell_v - 0.001..=4.1501).contains(&(volts / 4.0)), "4S pack {volts} V, draining from 4.15 V cells");
        assert_eq!(*pct, Some(100.0), "above 4.05 V cells are full on PX4's scale");
    }
    let last = batteries.last().unwrap().0;
    assert!((last / 4.0 - cell_v).abs() < 0.005, "the last pack {last} V, the world's cell now {cell_v} V");
    let texts: Vec<(u8, &str)> = telemetry
        .iter()
        .filter_map(|t| match t {
            Telemetry::Text { severity, text, .. } => Some((*severity, text.as_str())),
            _ => None,
        })
        .collect();
    assert_eq!(
        texts,
        [(6, "Armed by external command"), (6, "Takeoff detected"), (2, "Failsafe enabled: no offboard")]
    );
}
