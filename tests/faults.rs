//! Bad input from outside the station loses nothing: corrupted mocap frames are rejected
//! and counted, and the flight goes on without a collision.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_e2e::circle_config;
use skein_estimate::TrackEvent;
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

/// The default flight with the SITL mocap system's own faults: a 1 s dropout of cf3, cf1 and cf2
/// swapped for 0.5 s, a 20 cm jump of cf4 for 50 ms, 5 ms latency and 1 % random dropouts. The
/// swap and the jump are flown through; the dropout outlasts the safety ladder's 0.5 s, so cf3
/// is held, then landed blind (`docs/safety.md`), and the nine others arrive round it.
#[test]
fn mocap_dropout_swap_and_jump_are_flagged_and_flown_through() {
    let text = std::fs::read_to_string(skein_e2e::root().join("configs/sim/poster-10.toml")).unwrap();
    let text = text.replacen(
        "[sitl]\n",
        "[sitl]\nmocap_latency_s = 0.005\nmocap_dropout_prob = 0.01\n\
         mocap_faults = [\n\
           { kind = \"dropout\", body = \"cf3\", at_s = 1.0, duration_s = 1.0 },\n\
           { kind = \"swap\", a = \"cf1\", b = \"cf2\", at_s = 2.0, duration_s = 0.5 },\n\
           { kind = \"jump\", body = \"cf4\", offset_m = [0.2, 0.0, 0.0], at_s = 1.5, duration_s = 0.05 },\n\
         ]\n",
        1,
    );
    let cfg = skein_station::FlightConfig::parse(&text, "faulty.toml", "faulty").unwrap();
    let out = skein_station::run_sim(&cfg, 1, Some(2)).unwrap();
    let s = &out.summary;
    assert_eq!((s.reached, s.collisions), (9, 0), "{s:?}");
    use skein_supervisor::{DroneState as S, Reason as R};
    let cf3: Vec<(S, R)> =
        out.report.transitions.iter().filter(|(i, _)| *i == 2).map(|(_, t)| (t.to, t.reason)).collect();
    assert_eq!(cf3[..2], [(S::Holding, R::MocapStale), (S::EmergencyLanding, R::MocapStale)], "{cf3:?}");
    assert!(out.report.transitions.iter().all(|(i, _)| *i == 2), "only cf3 left its mission");
    let events: Vec<TrackEvent> = out.report.track_events.iter().map(|(_, e)| *e).collect();
    let (cf1, cf2, cf3, cf4) = (0, 1, 2, 3);
    // Dropout: held with growing uncertainty, flagged stale, fresh again when seen.
    let stale = out.report.track_events.iter().find(|(_, e)| *e == TrackEvent::Stale { body: cf3 }).unwrap();
    let fresh = out.report.track_events.iter().find(|(_, e)| *e == TrackEvent::Fresh { body: cf3 }).unwrap();
    let gap_s = (fresh.0 - stale.0) as f64 * 1e-9;
    assert!((0.85..1.05).contains(&gap_s), "stale for {gap_s} s");
    // Swap: flagged on every frame of the 0.5 s, re-assigned.
    let swaps = events.iter().filter(|e| **e == TrackEvent::Swapped { a: cf1, b: cf2 }).count();
    assert!((45..=51).contains(&swaps), "{swaps} swaps flagged");
    // Jump: every frame of the 50 ms rejected, no re-acquisition at the wrong place.
    let jumps = events.iter().filter(|e| matches!(e, TrackEvent::Jump { body, .. } if *body == cf4)).count();
    assert!(
        (4..=6).contains(&jumps),
        "{jumps} jumps of cf4 rejected: {:?}",
        out.report.track_events.iter().filter(|(t, _)| (1_400_000_000..1_700_000_000).contains(t)).collect::<Vec<_>>()
    );
    assert!(!events.iter().any(|e| matches!(e, TrackEvent::Reacquired { .. })), "{events:?}");
}
