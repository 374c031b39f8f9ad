//! Mocap over the wire: the SITL mocap served by the NatNet emulator, ingested by the
//! station's NatNet client, with SITL's latency and scheduled faults crossing the network.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_estimate::TrackEvent;
use skein_station::{FlightConfig, run_sim};

fn config(mocap: &str, sitl: &str) -> FlightConfig {
    let text = std::fs::read_to_string(skein_e2e::root().join("configs/sim/poster-10.toml")).unwrap();
    let text = text.replacen("kind = \"sitl\"", mocap, 1).replacen("[sitl]\n", &format!("[sitl]\n{sitl}"), 1);
    FlightConfig::parse(&text, "natnet.toml", "natnet").unwrap()
}

#[test]
fn the_default_scenario_flies_on_natnet_mocap_as_on_in_process_mocap() {
    let natnet = config("kind = \"natnet\"\nserver = \"127.0.0.1:0\"", "mocap_latency_s = 0.004\n");
    let direct = config("kind = \"sitl\"", "mocap_latency_s = 0.004\n");
    let (a, b) = (run_sim(&direct, 1, Some(2)).unwrap(), run_sim(&natnet, 1, Some(2)).unwrap());
    for s in [&a.summary, &b.summary] {
        assert_eq!((s.reached, s.collisions), (10, 0), "{s:?}");
    }
    // NatNet carries f32 positions: the same flight to well under a millimetre.
    assert!((a.summary.min_distance_m - b.summary.min_distance_m).abs() < 1e-3);
    assert_eq!(a.summary.transition_time_s, b.summary.transition_time_s);
    assert!(b.report.mocap_frames >= 400, "{}", b.report.mocap_frames);
    for body in &b.report.mocap_bodies {
        // The latency is read from the frame's NatNet timestamps (mid-exposure to transmit).
        let l = body.latency_ms.expect("latency from NatNet timestamps");
        assert!((l - 4.0).abs() < 0.01, "{l} ms");
        assert!(body.counters.accepted >= 400 && body.counters.rejected == 0, "{body:?}");
    }
}

#[test]
fn faults_injected_in_sitl_cross_the_natnet_wire_and_are_handled() {
    let faults = "mocap_faults = [\n\
        { kind = \"dropout\", body = \"cf3\", at_s = 1.0, duration_s = 1.0 },\n\
        { kind = \"swap\", a = \"cf1\", b = \"cf2\", at_s = 2.0, duration_s = 0.5 },\n\
        { kind = \"jump\", body = \"cf4\", offset_m = [0.2, 0.0, 0.0], at_s = 1.5, duration_s = 0.05 },\n]\n";
    let out = run_sim(&config("kind = \"natnet\"\nserver = \"127.0.0.1:0\"\nup = \"z\"", faults), 1, Some(2)).unwrap();
    // The 1 s dropout outlasts the ladder's 0.5 s: cf3 is landed blind, the nine others arrive.
    let s = &out.summary;
    assert_eq!((s.reached, s.collisions), (9, 0), "{s:?}");
    assert!(out.report.transitions.iter().all(|(i, _)| *i == 2), "only cf3 left its mission");
    let events: Vec<TrackEvent> = out.report.track_events.iter().map(|(_, e)| *e).collect();
    assert!(events.contains(&TrackEvent::Stale { body: 2 }) && events.contains(&TrackEvent::Fresh { body: 2 }));
    assert!(events.iter().filter(|e| **e == TrackEvent::Swapped { a: 0, b: 1 }).count() >= 45, "{events:?}");
    assert!(events.iter().filter(|e| matches!(e, TrackEvent::Jump { body: 3, .. })).count() >= 4, "{events:?}");
    // The dropout reaches the station as untracked frames of cf3 (NatNet's tracking-valid bit).
    assert!(out.report.mocap_bodies[2].counters.dropouts >= 95, "{:?}", out.report.mocap_bodies[2]);
}
