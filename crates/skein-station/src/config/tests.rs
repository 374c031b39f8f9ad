//! Config parsing and validation.

use super::*;

const OK: &str = r#"
    [workspace]
    min = [-2.0, -2.0, 0.2]
    max = [2.0, 2.0, 2.0]
    [[drones]]
    name = "cf1"
    uri = "sitl://cf1"
    start = [-1.0, 0.0, 1.0]
    goal = [1.0, 0.0, 1.0]
    [[drones]]
    name = "cf2"
    uri = "sitl://cf2"
    start = [1.0, 0.0, 1.0]
    goal = [-1.0, 0.0, 1.0]
"#;

fn parse(text: &str) -> Result<FlightConfig, ConfigError> {
    FlightConfig::parse(text, "t.toml", "t")
}

#[test]
fn a_minimal_config_gets_table_1_defaults() {
    let c = parse(OK).unwrap();
    assert_eq!(c.name, "t");
    assert_eq!(c.drones.len(), 2);
    assert_eq!(c.mpc.h_s, 0.2);
    assert_eq!(&*c.drones[1].rigid_body, "cf2");
}

#[test]
fn unknown_keys_are_reported_with_line_and_key() {
    let e = parse(&OK.replace("[workspace]", "[workspace]\nfoo = 1")).unwrap_err();
    assert!(e.reason.contains("unknown field `foo`"), "{e}");
    assert_eq!(e.key, "workspace.foo");
    assert_eq!(e.line_col.map(|l| l.0), Some(3));
    let e = parse(&OK.replace("name = \"cf2\"", "name = \"cf2\"\nspeed = 3")).unwrap_err();
    assert_eq!(e.key, "drones[1].speed", "{e}");
}

#[test]
fn wrong_types_name_the_key() {
    let e = parse(&OK.replace("start = [1.0, 0.0, 1.0]", "start = [1.0, 0.0]")).unwrap_err();
    assert_eq!(e.key, "drones[1].start", "{e}");
    let e = parse(&format!("[mpc]\nh_s = \"fast\"\n{OK}")).unwrap_err();
    assert_eq!(e.key, "mpc.h_s", "{e}");
}

#[test]
fn semantic_errors_name_the_key() {
    let cases = [
        (OK.replace("goal = [1.0, 0.0, 1.0]", "goal = [3.0, 0.0, 1.0]"), "drones[0].goal"),
        (OK.replace("uri = \"sitl://cf2\"", "uri = \"cf2\""), "drones[1].uri"),
        (OK.replace("name = \"cf2\"", "name = \"cf1\""), "drones[1].name"),
        (OK.replace("start = [1.0, 0.0, 1.0]", "start = [-1.1, 0.0, 1.0]"), "drones[1].start"),
        (format!("[mpc]\nh_s = -1.0\n{OK}"), "mpc.h_s"),
        (format!("[bus]\ndrop_prob = 2.0\n{OK}"), "bus.drop_prob"),
        (format!("[sitl]\nphysics_hz = 100.0\n{OK}"), "sitl.physics_hz"),
        (format!("[mocap]\nkind = \"natnet\"\n{OK}"), "mocap.server"),
        (format!("[mocap]\nkind = \"vrpn\"\nserver = \"mocap.lab\"\n{OK}"), "mocap.server"),
        (
            format!(
                "[sitl]\nmocap_faults = [{{ kind = \"dropout\", body = \"cf9\", at_s = 1.0, duration_s = 1.0 }}]\n{OK}"
            ),
            "sitl.mocap_faults[0]",
        ),
        (
            format!(
                "[sitl]\nmocap_faults = [{{ kind = \"jump\", body = \"cf1\", offset_m = [0.2, 0.0, 0.0], at_s = 1.0, duration_s = -1.0 }}]\n{OK}"
            ),
            "sitl.mocap_faults[0].duration_s",
        ),
    ];
    for (text, key) in cases {
        let e = parse(&text).unwrap_err();
        assert!(e.all().any(|p| p.key == key), "{key}: {e}");
        assert!(e.to_string().starts_with("t.toml:"), "{e}");
    }
}

#[test]
fn every_problem_of_a_file_is_reported_in_file_order_with_line_and_column() {
    let text = format!("[mpc]\nh_s = -1.0\nn_ctrl = 4000000000\n[mission]\nmax_time_s = 2e10\n{OK}")
        .replace("goal = [1.0, 0.0, 1.0]", "goal = [3.0, 0.0, 1.0]");
    let e = parse(&text).unwrap_err();
    let got: Vec<_> = e.all().map(|p| (p.key.as_str(), p.line_col.map(|l| l.0))).collect();
    assert_eq!(
        got,
        [("mpc.h_s", Some(2)), ("mpc.n_ctrl", Some(3)), ("mission.max_time_s", Some(5)), ("drones[0].goal", Some(14))],
        "{e}"
    );
    let shown = e.to_string();
    assert_eq!(shown.lines().count(), 4, "{shown}");
    assert!(shown.lines().next().unwrap().starts_with("t.toml:2:7: `mpc.h_s`: must be in [0.01, 2]"), "{shown}");
}

#[test]
fn every_section_type_error_is_reported() {
    let text = format!("[mpc]\nh_s = \"fast\"\n[bus]\ndelay_rounds = -1\n[wat]\n{OK}")
        .replace("start = [1.0, 0.0, 1.0]", "start = 3");
    let e = parse(&text).unwrap_err();
    let keys: Vec<_> = e.all().map(|p| p.key.as_str()).collect();
    assert_eq!(keys, ["mpc.h_s", "bus.delay_rounds", "wat", "drones[1].start"], "{e}");
    assert!(e.all().all(|p| p.line_col.is_some()), "{e}");
}

#[test]
fn values_that_would_overflow_or_exhaust_memory_are_refused() {
    for (section, key, value) in [
        ("mission", "max_time_s", "2e10"),
        ("mpc", "n_ctrl", "4000000000"),
        ("mpc", "horizon_steps", "1000000"),
        ("bus", "delay_rounds", "4000000000"),
        ("sitl", "physics_hz", "1e9"),
        ("safety", "solver_hold_rounds", "4000000000"),
    ] {
        let e = parse(&format!("[{section}]\n{key} = {value}\n{OK}")).unwrap_err();
        assert_eq!(e.key, format!("{section}.{key}"), "{e}");
    }
}

#[test]
fn a_radio_rate_the_driver_cannot_set_is_refused_at_validation() {
    let e = parse(&OK.replace("sitl://cf1", "radio://0/80/250K/E7E7E7E7E7")).unwrap_err();
    assert_eq!(e.key, "drones[0].uri", "{e}");
    assert!(e.reason.contains("2M"), "{e}");
    assert!(parse(&OK.replace("sitl://cf1", "radio://0/80/2M/E7E7E7E7E7")).is_ok());
}

#[test]
fn every_range_is_documented_from_the_checks() {
    let ranges = FlightConfig::ranges();
    let find = |k: &str| ranges.iter().find(|r| r.key == k).map(|r| r.range.as_str());
    assert_eq!(find("mpc.h_s"), Some("[0.01, 2]"));
    assert_eq!(find("mission.max_time_s"), Some("(0, 3600]"));
    assert_eq!(find("safety.battery.warn_cell_v"), Some("[2.5, 4.4]"));
    assert_eq!(find("sitl.mocap_delivery.burst_frames"), Some("integer in [1, 1000]"));
    assert!(ranges.len() > 80, "{}", ranges.len());
}

#[test]
fn generated_flights_store_the_config_they_fly() {
    let cfg = parse(OK).unwrap();
    let mut drones = cfg.drones.clone();
    drones.truncate(1);
    drones[0].goal_world = Vec3::new(0.5, 0.5, 1.5);
    let mut template = cfg.clone();
    template.mpc.workspace_max.x = 2.5;
    template.mission.max_time_s = 12.0;
    let g = template.with_drones(drones).unwrap();
    let again = FlightConfig::parse(&g.source_toml, "g", "g").unwrap();
    assert_eq!(again.drones, g.drones);
    assert_eq!(again.mpc, g.mpc);
    assert_eq!(again.mission, g.mission);
    assert_eq!(again.sitl, g.sitl);
    let bare = |c: FlightConfig| FlightConfig { source_toml: String::new(), file: String::new(), ..c };
    assert_eq!(bare(again), bare(g));
}

/// A fresh directory under the system's temporary one.
fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("skein-config-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn the_mavlink_key_file_is_read_relative_to_the_config_and_its_errors_name_file_line_and_key() {
    let dir = temp_dir("key");
    std::fs::create_dir_all(dir.join("keys")).unwrap();
    let hex = "2a".repeat(32);
    std::fs::write(dir.join("keys/fleet.key"), format!("{hex}\n")).unwrap();
    let text = format!("[link]\nmavlink_key_file = \"keys/fleet.key\"\n{OK}");
    let path = dir.join("flight.toml");
    std::fs::write(&path, &text).unwrap();
    let cfg = FlightConfig::load(&path).unwrap();
    assert_eq!(cfg.mavlink_key().unwrap(), Some([0x2a; 32]));
    assert!(!cfg.source_toml.contains(&hex) && !format!("{cfg:?}").contains(&hex), "the key stays out of the config");

    std::fs::write(dir.join("keys/fleet.key"), "2a2a").unwrap();
    let e = FlightConfig::load(&path).unwrap_err();
    assert_eq!((e.key.as_str(), e.line_col), ("link.mavlink_key_file", Some((2, 20))), "{e}");
    let shown = e.to_string();
    assert!(shown.starts_with(&format!("{}:2:20: `link.mavlink_key_file`: ", path.display())), "{shown}");
    assert!(shown.contains("64 hex digits, found 4"), "{shown}");
    std::fs::remove_file(dir.join("keys/fleet.key")).unwrap();
    assert!(FlightConfig::load(&path).unwrap_err().reason.contains("cannot read"));
    // Parsing text (a flight log's config) does not need the key file.
    assert!(FlightConfig::parse(&text, "log.mcap (config)", "log").is_ok());
    let e = parse(&format!("[link]\nmavlink_key_file = \"\"\n{OK}")).unwrap_err();
    assert_eq!(e.key, "link.mavlink_key_file");
    let e = parse(&format!("[link]\nmavlink_key = \"{hex}\"\n{OK}")).unwrap_err();
    assert!(e.reason.contains("unknown field `mavlink_key`"), "no key inline: {e}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn shipped_configs_are_valid() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let mut n = 0;
    let subs = [
        ("sim", FlightConfig::load as fn(&Path) -> _),
        ("sitl", FlightConfig::load),
        ("bench", FlightConfig::load_template),
    ];
    for (sub, load) in subs {
        for e in std::fs::read_dir(dir.join(sub)).unwrap().flatten() {
            let path = e.path();
            if path.extension().is_some_and(|x| x == "toml") {
                if crate::formation_sim::is_formation_config(&path) {
                    // A formation flown through the station (configs/sitl/formation-udp.toml).
                    let f = crate::FormationConfig::load(&path).unwrap_or_else(|err| panic!("{err}"));
                    crate::formation_station::flight_config(&f, "f").unwrap_or_else(|err| panic!("{err}"));
                } else {
                    load(&path).unwrap_or_else(|err| panic!("{err}"));
                }
                n += 1;
            }
        }
    }
    assert!(n >= 4);
}

const ASSIGNED: &str = r#"
    [workspace]
    min = [-2.0, -2.0, 0.2]
    max = [2.0, 2.0, 2.0]
    [mission]
    assignment = "hungarian"
    goals = [[1.0, 0.5, 1.0], [-1.0, 0.5, 1.0]]
    [[drones]]
    name = "cf1"
    uri = "sitl://cf1"
    start = [-1.0, 0.0, 1.0]
    [[drones]]
    name = "cf2"
    uri = "sitl://cf2"
    start = [1.0, 0.0, 1.0]
    [[drones]]
    name = "cf3"
    uri = "sitl://cf3"
    start = [0.0, -1.0, 1.0]
"#;

#[test]
fn goals_without_owners_are_given_out_and_the_drone_left_over_is_a_spare() {
    for method in ["hungarian", "auction"] {
        let c = parse(&ASSIGNED.replace("hungarian", method)).unwrap();
        let a = c.assignment.as_ref().expect("assigned");
        assert_eq!(a.goal_of, vec![Some(1), Some(0), None], "{method}: each takes the goal above it");
        assert_eq!(c.drones[0].goal_world, Vec3::new(-1.0, 0.5, 1.0));
        assert_eq!(c.drones[2].goal_world, c.drones[2].start_world, "the spare waits at its start");
        assert!((a.cost_ratio() - 1.0).abs() < 1e-9 && (a.cost_m2 - 0.5).abs() < 1e-9, "{a:?}");
    }
}

#[test]
fn assignment_keys_that_disagree_are_refused_with_their_keys() {
    let keys = |text: &str| -> Vec<String> {
        let e = parse(text).unwrap_err();
        std::iter::once(e.key.clone()).chain(e.also.iter().map(|a| a.key.clone())).collect()
    };
    let with_goal = ASSIGNED.replace("start = [1.0, 0.0, 1.0]", "start = [1.0, 0.0, 1.0]\n    goal = [0.0, 1.0, 1.0]");
    assert_eq!(keys(&with_goal), ["drones[1].goal"]);
    let fixed = keys(&ASSIGNED.replace("assignment = \"hungarian\"", ""));
    assert_eq!(
        fixed,
        ["mission.goals", "drones[0].goal", "drones[1].goal", "drones[2].goal"],
        "fixed: goals per drone"
    );
    let none = ASSIGNED.replace("goals = [[1.0, 0.5, 1.0], [-1.0, 0.5, 1.0]]", "");
    assert_eq!(keys(&none), ["mission.goals"]);
    let outside = ASSIGNED.replace("[1.0, 0.5, 1.0]", "[1.0, 0.5, 3.0]");
    assert_eq!(keys(&outside), ["mission.goals[0]"]);
    let crowded = ASSIGNED.replace("[1.0, 0.5, 1.0]", "[-0.9, 0.5, 1.0]");
    assert_eq!(keys(&crowded), ["mission.goals[1]"]);
    // cf2 is nearer goal 0 than cf3, which waits 0.22 m from it: within the planning radius.
    let spare_in_the_way = ASSIGNED
        .replace("start = [0.0, -1.0, 1.0]", "start = [1.0, 0.72, 1.0]")
        .replace("start = [1.0, 0.0, 1.0]", "start = [1.0, 0.3, 1.0]");
    assert_eq!(keys(&spare_in_the_way), ["drones[2].start"]);
}
