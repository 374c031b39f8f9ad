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
            "sitl.mocap_faults",
        ),
    ];
    for (text, key) in cases {
        let e = parse(&text).unwrap_err();
        assert_eq!(e.key, key, "{e}");
        assert!(e.to_string().starts_with("t.toml"), "{e}");
    }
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
    assert_eq!(FlightConfig { source_toml: String::new(), ..again }, FlightConfig { source_toml: String::new(), ..g });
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
            if e.path().extension().is_some_and(|x| x == "toml") {
                load(&e.path()).unwrap_or_else(|err| panic!("{err}"));
                n += 1;
            }
        }
    }
    assert!(n >= 4);
}
