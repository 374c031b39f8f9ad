//! Scenarios: Table 4.1 geometry, neighbour graphs, the two reference trajectories, configs.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use skein_formation::scenario::{
    Formation, FormationSpec, GraphSpec, OffsetFrame, Scenario, ScenarioError, ScenarioSpec, SegmentSpec, SlotFrame,
    Trajectory, TrajectorySpec,
};
use skein_types::Vec3;

fn close(a: Vec3, b: Vec3, tol: f64) -> bool {
    (a - b).norm() < tol
}

#[test]
fn table_4_1_geometry_is_consistent() {
    let f = Formation::from_spec(&FormationSpec::table_4_1()).unwrap();
    assert_eq!(f, Formation::table_4_1());
    assert_eq!(f.followers(), 2);
    // "F1 w.r.t. F2 [0 -1 0]": x_F1 - x_F2, i.e. dx_ref from F2 to F1.
    assert!(close(f.desired_rel_world(2, 1, 0.0), Vec3::new(0.0, -1.0, 0.0), 1e-15));
    assert!(close(f.desired_rel_world(1, 0, 0.0), Vec3::new(1.0, 0.5, 0.5), 1e-15));
    assert_eq!(f.follower_pairs(), vec![(1, 0), (1, 2), (2, 0), (2, 1)]);
    assert_eq!(f.neighbours(0), &[1, 2]);
    assert_eq!(Formation::from_spec(&FormationSpec::wedge(2)).unwrap(), f);
}

#[test]
fn wedge_generalises_to_m_followers() {
    let f = Formation::from_spec(&FormationSpec::wedge(5)).unwrap();
    assert_eq!(f.followers(), 5);
    assert!(close(f.slot_world(3, 0.0), Vec3::new(-2.0, -1.0, -0.5), 1e-15));
    assert!(close(f.slot_world(4, 0.0), Vec3::new(-2.0, 1.0, -0.5), 1e-15));
    assert!(close(f.slot_world(5, 0.0), Vec3::new(-3.0, -1.5, -0.5), 1e-15));
    assert_eq!(f.neighbours(5).len(), 5);
    assert_eq!(f.follower_pairs().len(), 5 * 5);
}

#[test]
fn frames_map_slots_to_z_up() {
    assert_eq!(SlotFrame::ZDown.to_z_up([-1.0, -0.5, -0.5]), Vec3::new(-1.0, 0.5, 0.5));
    let spec = FormationSpec { offset_frame: OffsetFrame::LeaderHeading, ..FormationSpec::table_4_1() };
    let f = Formation::from_spec(&spec).unwrap();
    // Heading +y: "behind" is -y, F1's -y side becomes +x.
    assert!(close(f.slot_world(1, std::f64::consts::FRAC_PI_2), Vec3::new(0.5, -1.0, -0.5), 1e-12));
}

#[test]
fn bad_graphs_are_rejected() {
    let with = |neighbours: Vec<Vec<usize>>| FormationSpec {
        graph: GraphSpec::Explicit { neighbours },
        ..FormationSpec::table_4_1()
    };
    assert!(Formation::from_spec(&with(vec![vec![], vec![0], vec![1]])).is_ok(), "chain L <- f1 <- f2");
    for bad in [
        vec![vec![], vec![2], vec![1]],    // followers see only each other
        vec![vec![], vec![1], vec![0]],    // self-loop
        vec![vec![], vec![0, 0], vec![0]], // duplicate
        vec![vec![], vec![3], vec![0]],    // out of range
        vec![vec![], vec![0]],             // wrong count
    ] {
        assert!(matches!(Formation::from_spec(&with(bad.clone())), Err(ScenarioError::Graph(_))), "{bad:?}");
    }
    let same = FormationSpec { slots_m: vec![[-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]], ..FormationSpec::table_4_1() };
    assert!(Formation::from_spec(&same).is_err());
    assert_eq!(
        Formation::from_spec(&FormationSpec { slots_m: vec![], ..FormationSpec::table_4_1() }),
        Err(ScenarioError::NoFollowers)
    );
}

/// Position is continuous and velocity is its derivative, everywhere.
fn check_kinematics(t: &Trajectory) {
    let h = 1e-5;
    let mut k = 0.0;
    while k < t.duration_s() {
        let (a, b) = (t.sample(k), t.sample(k + h));
        let v_max = a.vel_world.norm().max(b.vel_world.norm());
        assert!((b.pos_world - a.pos_world).norm() <= v_max * h * 1.01 + 1e-12, "jump at {k}");
        k += 0.0137;
    }
}

#[test]
fn scenario_1_matches_figure_4_1() {
    let s = Scenario::from_spec(&ScenarioSpec::scenario_1()).unwrap();
    let t = &s.trajectory;
    check_kinematics(t);
    assert!(close(t.sample(0.0).pos_world, Vec3::new(0.0, 0.0, 2.0), 1e-12));
    assert_eq!(t.sample(0.0).vel_world, Vec3::zeros());
    // A-B: 2 m/s along +x between 2 s and 7 s.
    for ts in [2.5, 4.0, 6.9] {
        assert!(close(t.sample(ts).vel_world, Vec3::new(2.0, 0.0, 0.0), 1e-12), "{ts}");
    }
    // B-C: the agile turn climbs 1 m and leaves heading +y.
    let turn_end = 7.0 + std::f64::consts::FRAC_PI_2 / 2.0;
    let c = t.sample(turn_end + 1e-9);
    assert!((c.pos_world.z - 3.0).abs() < 1e-6 && (c.heading_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    assert!(close(c.pos_world, Vec3::new(13.0, 1.0, 3.0), 1e-6));
    // D: the spiral flies 1.88 m/s horizontally on a 3 m radius.
    let spiral_start = turn_end + 3.0 / ((2.0 + 1.88) / 2.0);
    let d = t.sample(spiral_start + 5.0);
    assert!((d.vel_world.xy().norm() - 1.88).abs() < 1e-12);
    assert!((d.acc_world.norm() - 1.88 * 1.88 / 3.0).abs() < 1e-12);
    // E: at rest at the end, and after it.
    let e = t.sample(t.duration_s());
    assert_eq!(e.vel_world, Vec3::zeros());
    assert!(close(t.sample(t.duration_s() - 0.5).pos_world, e.pos_world, 1e-12));
    assert!((e.pos_world.z - 4.0).abs() < 1e-6);
    assert!(s.steps() > 500 && s.steps() < 600, "{} steps", s.steps());
}

#[test]
fn scenario_2_matches_figure_4_7() {
    let s = Scenario::from_spec(&ScenarioSpec::scenario_2()).unwrap();
    let t = &s.trajectory;
    check_kinematics(t);
    assert!((t.duration_s() - 46.0).abs() < 1e-12);
    for (ts, p) in [
        (3.0, [0.0, 0.0, 2.0]),
        (8.0, [10.0, 0.0, 2.0]),
        (20.0, [10.0, 10.0, 3.0]),
        (32.0, [0.0, 10.0, 3.0]),
        (44.0, [0.0, 0.0, 2.0]),
    ] {
        assert!(close(t.sample(ts).pos_world, Vec3::from(p), 1e-9), "t = {ts}");
    }
    assert!(close(t.sample(5.0).vel_world, Vec3::new(2.0, 0.0, 0.0), 1e-12), "A to B in 5 s");
    assert!((t.sample(10.0).heading_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    let steps = t.sample_steps(s.dt_s);
    assert_eq!(steps.len(), 921);
    assert!(close(steps[160].pos_world, Vec3::new(10.0, 0.0, 2.0), 1e-9));
    let desired = s.desired_positions_world(&steps[160]);
    assert!(close(desired[1], Vec3::new(9.0, -0.5, 1.5), 1e-9));
}

#[test]
fn scenarios_round_trip_through_toml() {
    for spec in [ScenarioSpec::scenario_1(), ScenarioSpec::scenario_2()] {
        let text = toml::to_string(&spec).unwrap();
        let back: ScenarioSpec = toml::from_str(&text).unwrap();
        assert_eq!(back, spec, "{text}");
    }
}

#[test]
fn the_documented_config_parses_and_typos_do_not() {
    let text = r#"
        dt_s = 0.05
        [formation]
        slots_m = [[-1.0, -0.5, -0.5], [-1.0, 0.5, -0.5]]
        graph = { kind = "explicit", neighbours = [[1, 2], [0, 2], [0, 1]] }
        [trajectory]
        kind = "waypoints"
        waypoints_m = [[0, 0, 2], [10, 0, 2], [10, 10, 3], [0, 10, 3]]
        durations_s = [5, 12, 12, 12]
        closed = true
    "#;
    let spec: ScenarioSpec = toml::from_str(text).unwrap();
    let s = Scenario::from_spec(&spec).unwrap();
    assert_eq!(s.formation, Formation::table_4_1());
    let segments = r#"
        [formation]
        frame = "z_down"
        slots_m = [[-1.0, 0.5, 0.5]]
        [trajectory]
        kind = "segments"
        start_m = [0, 0, 1]
        segments = [
            { type = "line", length_m = 4, speed_start_mps = 0, speed_end_mps = 2 },
            { type = "arc", radius_m = 2, turn_deg = -90, speed_mps = 2, climb_m = 0.5 },
            { type = "hold", duration_s = 1 },
        ]
    "#;
    let s = Scenario::from_spec(&toml::from_str(segments).unwrap()).unwrap();
    assert!((s.dt_s - 0.05).abs() < 1e-15);
    assert!(close(s.formation.slot_world(1, 0.0), Vec3::new(-1.0, -0.5, -0.5), 1e-15));
    let end = s.trajectory.sample(100.0).pos_world;
    assert!(close(end, Vec3::new(6.0, -2.0, 1.5), 1e-9), "right turn: {end:?}");
    assert!(toml::from_str::<ScenarioSpec>(&text.replace("closed", "closd")).is_err());
    assert!(toml::from_str::<ScenarioSpec>(&segments.replace("radius_m", "radius")).is_err());
}

#[test]
fn bad_trajectories_are_rejected() {
    let seg = |segments| TrajectorySpec::Segments { start_m: [0.0; 3], heading_deg: 0.0, segments };
    for bad in [
        seg(vec![]),
        seg(vec![SegmentSpec::Line { length_m: 1.0, speed_start_mps: 0.0, speed_end_mps: 0.0, climb_m: 0.0 }]),
        seg(vec![SegmentSpec::Arc { radius_m: 0.0, turn_deg: 90.0, speed_mps: 1.0, climb_m: 0.0 }]),
        seg(vec![SegmentSpec::Hold { duration_s: f64::NAN }]),
        TrajectorySpec::Waypoints {
            waypoints_m: vec![[0.0; 3], [1.0; 3]],
            durations_s: vec![],
            closed: false,
            hold_start_s: 0.0,
            hold_end_s: 0.0,
        },
    ] {
        assert!(Trajectory::from_spec(&bad).is_err(), "{bad:?}");
    }
}

fn segment() -> impl Strategy<Value = SegmentSpec> {
    prop_oneof![
        (0.1f64..5.0, 0.0f64..3.0, 0.1f64..3.0, -1.0f64..1.0).prop_map(|(l, a, b, c)| SegmentSpec::Line {
            length_m: l,
            speed_start_mps: a,
            speed_end_mps: b,
            climb_m: c
        }),
        (0.5f64..4.0, prop_oneof![-400.0f64..-10.0, 10.0f64..400.0], 0.2f64..3.0, -1.0f64..1.0)
            .prop_map(|(r, turn, v, c)| SegmentSpec::Arc { radius_m: r, turn_deg: turn, speed_mps: v, climb_m: c }),
        (0.0f64..2.0).prop_map(|d| SegmentSpec::Hold { duration_s: d }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn segment_chains_are_continuous(segments in prop::collection::vec(segment(), 1..6), heading in -180.0f64..180.0) {
        let t = Trajectory::from_spec(&TrajectorySpec::Segments { start_m: [1.0, 2.0, 3.0], heading_deg: heading, segments }).unwrap();
        check_kinematics(&t);
        // Velocity is the derivative of position inside every piece.
        let h = 1e-6;
        for k in 1..40 {
            let ts = t.duration_s() * f64::from(k) / 40.0;
            let fd = (t.sample(ts + h).pos_world - t.sample(ts - h).pos_world) / (2.0 * h);
            let v = t.sample(ts).vel_world;
            let v_next = t.sample(ts + h).vel_world;
            let v_prev = t.sample(ts - h).vel_world;
            // Skip the (measure-zero) joints where velocity may jump.
            if (v_next - v_prev).norm() < 1e-3 {
                prop_assert!((fd - v).norm() < 1e-5, "t {} fd {:?} v {:?}", ts, fd, v);
            }
        }
    }
}
