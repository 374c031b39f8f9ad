//! The tracker's reaction to the faults a mocap system has: dropouts, swapped and merged
//! identities, jumps, and a body really moved.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_estimate::{TrackEvent, Tracker, TrackerConfig};
use skein_types::{UnitQuaternion, Vec3};

const DT_NS: u64 = 10_000_000; // 100 Hz

fn q() -> UnitQuaternion<f64> {
    UnitQuaternion::identity()
}

/// Two bodies 0.5 m apart; body 0 flies +x at 0.5 m/s.
fn truth(k: u64) -> [Vec3; 2] {
    let t = k as f64 * 0.01;
    [Vec3::new(0.5 * t, 0.0, 1.0), Vec3::new(0.0, 0.5, 1.0)]
}

fn tracker() -> Tracker {
    let mut tr = Tracker::new(TrackerConfig::for_rate(100.0, 0.0005), 2);
    for k in 0..100 {
        let [a, b] = truth(k);
        assert!(tr.update(k * DT_NS, &[Some((a, q())), Some((b, q()))]).is_empty());
    }
    tr
}

fn pos(tr: &Tracker, i: usize, k: u64) -> Vec3 {
    tr.estimate(i, k * DT_NS).unwrap().state.pos_world
}

#[test]
fn a_one_second_dropout_holds_the_estimate_with_growing_uncertainty() {
    let mut tr = tracker();
    let mut events = Vec::new();
    let mut sigmas = Vec::new();
    for k in 100..200 {
        events.extend(tr.update(k * DT_NS, &[None, Some((truth(k)[1], q()))]));
        sigmas.push(tr.estimate(0, k * DT_NS).unwrap().sigma_m);
    }
    assert_eq!(events, vec![TrackEvent::Stale { body: 0 }]);
    assert!(sigmas.windows(2).all(|w| w[1] > w[0]) && sigmas[99] > 1.0, "{sigmas:?}");
    // The last velocity is followed for predict_max_s (0.2 s) on the straight line, then held.
    assert!((pos(&tr, 0, 110) - truth(110)[0]).norm() < 0.02);
    assert!((pos(&tr, 0, 199) - truth(119)[0]).norm() < 0.02, "{:?}", pos(&tr, 0, 199));
    assert_eq!(tr.estimate(0, 199 * DT_NS).unwrap().state.vel_world, Vec3::zeros());
    let back = tr.update(200 * DT_NS, &[Some((truth(200)[0], q())), Some((truth(200)[1], q()))]);
    assert_eq!(back, vec![TrackEvent::Fresh { body: 0 }]);
    assert_eq!(tr.counters(0).unwrap().dropouts, 100);
    // Seen again, 0.4 m from where it was held: the filter restarts there, and tracks on.
    assert!((pos(&tr, 0, 200) - truth(200)[0]).norm() < 1e-9);
    for k in 201..220 {
        assert!(tr.update(k * DT_NS, &[Some((truth(k)[0], q())), Some((truth(k)[1], q()))]).is_empty(), "frame {k}");
    }
    assert!((pos(&tr, 0, 219) - truth(219)[0]).norm() < 0.01);
}

#[test]
fn swapped_identities_are_reassigned_and_reported() {
    let mut tr = tracker();
    let mut swaps = 0;
    for k in 100..120 {
        let [a, b] = truth(k);
        for e in tr.update(k * DT_NS, &[Some((b, q())), Some((a, q()))]) {
            assert_eq!(e, TrackEvent::Swapped { a: 0, b: 1 });
            swaps += 1;
        }
        assert!((pos(&tr, 0, k) - a).norm() < 0.01 && (pos(&tr, 1, k) - b).norm() < 0.01);
    }
    assert_eq!(swaps, 20);
}

#[test]
fn a_twenty_centimetre_jump_is_rejected() {
    let mut tr = tracker();
    let mut jumps = 0;
    for k in 100..103 {
        let [a, b] = truth(k);
        let glitch = a + Vec3::new(0.0, 0.2, 0.0);
        for e in tr.update(k * DT_NS, &[Some((glitch, q())), Some((b, q()))]) {
            assert!(matches!(e, TrackEvent::Jump { body: 0, dist_m } if (dist_m - 0.2).abs() < 0.01), "{e:?}");
            jumps += 1;
        }
        assert!((pos(&tr, 0, k) - a).norm() < 0.01);
        assert_eq!(tr.estimate(0, k * DT_NS).unwrap().rejected_in_row as u64, k - 99, "a run of disagreement");
    }
    assert_eq!(jumps, 3);
    assert!(tr.update(103 * DT_NS, &[Some((truth(103)[0], q())), Some((truth(103)[1], q()))]).is_empty());
    assert_eq!(tr.counters(0).unwrap().rejected, 3);
    assert_eq!(tr.estimate(0, 103 * DT_NS).unwrap().rejected_in_row, 0, "an accepted measurement ends it");
}

#[test]
fn a_body_really_moved_is_reacquired_after_consistent_frames() {
    let mut tr = tracker();
    let moved = Vec3::new(1.5, -1.0, 0.5);
    let mut events = Vec::new();
    for k in 100..111 {
        events.extend(tr.update(k * DT_NS, &[Some((moved, q())), Some((truth(k)[1], q()))]));
    }
    let jumps = events.iter().filter(|e| matches!(e, TrackEvent::Jump { body: 0, .. })).count();
    assert_eq!(jumps, 10, "{events:?}");
    assert!(events.contains(&TrackEvent::Reacquired { body: 0, frames: 10 }), "{events:?}");
    assert!((pos(&tr, 0, 111) - moved).norm() < 0.01, "{:?}", pos(&tr, 0, 111));
}

#[test]
fn a_body_put_onto_its_neighbour_is_rejected_as_merged() {
    let mut tr = tracker();
    let [a, b] = truth(100);
    let events = tr.update(100 * DT_NS, &[Some((a, q())), Some((a, q()))]);
    assert_eq!(events, vec![TrackEvent::Merged { body: 1, onto: 0 }]);
    assert!((pos(&tr, 1, 100) - b).norm() < 0.01);
}

#[test]
fn an_attitude_flip_is_rejected() {
    let mut tr = tracker();
    let [a, b] = truth(100);
    let flipped = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let events = tr.update(100 * DT_NS, &[Some((a, flipped)), Some((b, q()))]);
    assert!(matches!(events[..], [TrackEvent::AttitudeJump { body: 0, .. }]), "{events:?}");
    assert_eq!(tr.estimate(0, 100 * DT_NS).unwrap().quat_world_body, q());
}

#[test]
fn staleness_judged_at_now_is_not_undone_by_an_older_capture_time() {
    let mut tr = tracker();
    // Mocap silent: at "now" = 0.11 s after the last frame the body is stale ...
    assert_eq!(tr.tick(99 * DT_NS + 110_000_000), vec![TrackEvent::Stale { body: 0 }, TrackEvent::Stale { body: 1 }]);
    // ... and a late frame captured 0.10 s after the last one does not make it fresh and then
    // stale again: only an accepted measurement does.
    let [_, b] = truth(109);
    assert_eq!(tr.update(109 * DT_NS, &[None, Some((b, q()))]), vec![TrackEvent::Fresh { body: 1 }]);
    assert!(tr.estimate(0, 109 * DT_NS).unwrap().stale);
}
