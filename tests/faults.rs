//! Bad input from outside the station loses nothing: corrupted mocap frames are rejected
//! and counted, and the flight goes on without a collision.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_e2e::circle_config;
use skein_mocap::{MocapError, MocapFrame, MocapSource};
use skein_station::SitlRig;
use skein_types::Vec3;

/// Wraps the SITL mocap and spoils frames: NaN positions, lost tracking, unknown bodies,
/// 2 m jumps and stale duplicates.
struct Corrupting {
    inner: Box<dyn MocapSource>,
    n: u64,
    last: Option<MocapFrame>,
}

impl MocapSource for Corrupting {
    fn poll(&mut self, out: &mut Vec<MocapFrame>) -> Result<(), MocapError> {
        let mut frames = Vec::new();
        self.inner.poll(&mut frames)?;
        for mut f in frames {
            self.n += 1;
            match self.n % 7 {
                1 => f.bodies[0].pos_world = Vec3::new(f64::NAN, 0.0, 1.0),
                2 => f.bodies[1].tracked = false,
                3 => f.bodies[0].name = "intruder".into(),
                4 => f.bodies[1].pos_world += Vec3::new(2.0, 0.0, 0.0),
                _ => {}
            }
            if let Some(old) = self.last.clone().filter(|_| self.n.is_multiple_of(11)) {
                out.push(old); // a stale frame arriving late
            }
            self.last = Some(f.clone());
            out.push(f);
        }
        Ok(())
    }
}

#[test]
fn corrupted_mocap_is_rejected_and_the_flight_goes_on() {
    let cfg = circle_config(3, 1.0, "");
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).build().unwrap();
    let out = rt
        .block_on(async {
            let mut rig = SitlRig::new(&cfg, 9).unwrap();
            rig.mocap = Box::new(Corrupting { inner: rig.mocap, n: 0, last: None });
            rig.fly(&cfg, 9).await
        })
        .unwrap();
    let s = &out.summary;
    assert!(out.report.rejected_measurements > 50, "{}", out.report.rejected_measurements);
    assert_eq!(s.reached, 3, "{s:?}");
    assert_eq!(s.collisions, 0, "{s:?}");
    assert_eq!(out.report.non_finite_setpoints, 0);
}
