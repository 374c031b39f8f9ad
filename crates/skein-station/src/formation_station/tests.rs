use std::path::Path;

use super::*;

const BASE: &str = "mode = \"formation\"\ncontroller = \"velocity_sharing\"\nscenario_file = \"scenario-lab.toml\"\n";

fn dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/formation")
}

fn formation(extra: &str) -> FormationConfig {
    FormationConfig::parse(&format!("{BASE}{extra}"), "f.toml", &dir(), "f").unwrap()
}

fn flight(extra: &str) -> Result<FlightConfig, ConfigError> {
    flight_config(&formation(extra), "f.toml")
}

#[test]
fn drones_sit_at_their_first_slots_and_land_below_their_last() {
    let cfg = flight("").unwrap();
    let names: Vec<&str> = cfg.drones.iter().map(|d| d.name.as_str()).collect();
    assert_eq!(names, ["leader", "f1", "f2"]);
    assert!(cfg.drones.iter().all(|d| d.uri.to_string().starts_with("sitl://")));
    let (scenario, steps) = flown_scenario(cfg.formation.as_deref().unwrap()).unwrap();
    let (first, last) = (slots_at(&scenario, 0), slots_at(&scenario, steps - 1));
    for (i, d) in cfg.drones.iter().enumerate() {
        assert!((d.start_world - first[i]).norm() < 1e-12 && (d.goal_world - last[i]).norm() < 1e-12);
    }
    // Table 4.1's slots: 1 m behind, 0.5 m to each side, 0.5 m below the leader.
    assert!((cfg.drones[1].start_world - cfg.drones[0].start_world - Vec3::new(-1.0, -0.5, -0.5)).norm() < 1e-12);
    assert_eq!(cfg.mpc.h_s, 0.05);
    assert_eq!(cfg.link.setpoint_rate_hz, SETPOINT_RATE_HZ);
    assert!((cfg.mission.max_time_s - (337.0 * 0.05 + MISSION_SLACK_S)).abs() < 1e-9);
    // The workspace holds every slot of the flight with the margin.
    for k in 0..steps {
        for p in slots_at(&scenario, k) {
            let inside = (0..3).all(|a| {
                p[a] >= cfg.mpc.workspace_min[a] + WORKSPACE_MARGIN_M - 1e-9
                    && p[a] <= cfg.mpc.workspace_max[a] - WORKSPACE_MARGIN_M + 1e-9
            });
            assert!(inside, "step {k}: {p:?}");
        }
    }
}

#[test]
fn station_sections_are_a_swarm_configs_and_their_keys_are_kept() {
    let cfg = flight(
        "[station]\nsensing = \"table41\"\n[[station.drones]]\nname = \"a\"\nuri = \"udp://127.0.0.1:19900\"\n\
         [[station.drones]]\nname = \"b\"\nuri = \"udp://127.0.0.1:19901\"\nrigid_body = \"cf-b\"\n\
         [[station.drones]]\nname = \"c\"\nuri = \"udp://127.0.0.1:19902\"\n\
         [station.link]\nsetpoint_rate_hz = 50.0\n[station.fly]\ntakeoff_speed_mps = 0.3\n",
    )
    .unwrap();
    let names: Vec<&str> = cfg.drones.iter().map(|d| d.name.as_str()).collect();
    assert_eq!(names, ["a", "b", "c"]);
    assert_eq!(cfg.drones[1].rigid_body.as_ref(), "cf-b");
    assert_eq!(cfg.link.setpoint_rate_hz, 50.0);
    assert_eq!(cfg.fly.takeoff_speed_mps, 0.3);
    assert_eq!(sensing(cfg.formation.as_deref().unwrap(), "f.toml").unwrap(), Sensing::Table41);
    // The formation's own text keeps [station], so a log's config flies the same flight.
    let f = cfg.formation.as_deref().unwrap();
    let again = FormationConfig::parse(&f.effective_toml().unwrap(), "log", Path::new("."), "f").unwrap();
    assert_eq!(flight_config(&again, "log").unwrap().drones, cfg.drones);
}

#[test]
fn bad_station_sections_name_file_and_key() {
    let key = |extra: &str| flight(extra).unwrap_err().key;
    let drone =
        |name: &str, more: &str| format!("[[station.drones]]\nname = \"{name}\"\nuri = \"sitl://{name}\"\n{more}");
    assert_eq!(key(&drone("a", "")), "station.drones");
    let three = format!("{}{}{}", drone("a", "start = [0.0, 0.0, 1.0]\n"), drone("b", ""), drone("c", ""));
    assert_eq!(key(&three), "station.drones[0].start");
    assert_eq!(key("[station]\nsensing = \"lidar\"\n"), "station.sensing");
    assert_eq!(key("[station.fly]\ntakeoff_speed_mps = -1.0\n"), "station.fly.takeoff_speed_mps");
    assert_eq!(key("[station]\nlink = 3\n"), "station.link");
    let e = flight("[station.fly]\ntakeoff_speed_mps = -1.0\n").unwrap_err();
    assert_eq!(e.file, "f.toml");
    // A formation key misspelt beside [station] is still named.
    let text = format!("{BASE}horizon = 3\n[station]\n");
    let e = FormationConfig::parse(&text, "f.toml", &dir(), "f").unwrap_err();
    assert!(e.to_string().contains("horizon"), "{e}");
}
