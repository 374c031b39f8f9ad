//! Formation flights through the station: a formation config (`mode = "formation"`) flown by
//! the same flight loop as a swarm, with links from URIs, mocap through `MocapSource`, the
//! lifecycle (preflight, take-off, the formation along the leader's reference, landing) and a
//! supervisor per drone (`docs/formation.md`, "Through the links").
//!
//! The config's `[station]` table holds a swarm config's sections (`[[station.drones]]`,
//! `[station.link]`, `[station.mocap]`, `[station.fly]`, `[station.safety]`,
//! `[station.sitl]`, `[station.workspace]`, `[station.mission]`, `[station.mpc]` for `r_min_m`)
//! and `sensing`. [`flight_config`] turns it into the [`FlightConfig`] the flight loop flies:
//!
//! - drones: agent `i` of the formation is `drones[i]` (the leader first); without
//!   `[[station.drones]]` they are `leader`, `f1`, ... at `sitl://` URIs. Their `start` is
//!   their slot at the reference's first sample and their `goal` their slot at its last (each
//!   takes off below its start and lands below its goal); a config may not set either;
//! - the round is the scenario's step (`mpc.h_s = dt_s`, Table 4.1: 0.05 s), streamed at
//!   100 Hz unless `link.setpoint_rate_hz` says otherwise;
//! - the workspace (unless given) is the box round every slot along the reference, 0.5 m
//!   wider on each side; the mission's time limit (unless given) is the formation's length
//!   plus 10 s.
//!
//! The formation itself ([`mission::FormationMission`]) runs inside the flight loop: see there.

/// The formation inside the flight loop.
pub mod mission;

use skein_formation::Scenario;
use skein_types::Vec3;

use crate::{
    config::{ConfigError, FlightConfig},
    formation_sim::{FormationConfig, STATION_KEY},
};

/// How followers sense their neighbours in a flight through the station.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sensing {
    /// The station's mocap estimates, as they are (relative positions, velocities, attitudes).
    #[default]
    Mocap,
    /// Mocap estimates with Table 4.1's relative-sensing noise on each follower's relative
    /// positions (0.025 m per axis, seeded, drawn afresh each step): the report's relative
    /// localisation, in SITL only. Own velocities stay the mocap tracker's (the report's 0.25 m/s
    /// optic flow needs its EKF, which models the report's airframe, not the one flown).
    Table41,
}

/// Default link rate of formation flights (Hz): two setpoints per 0.05 s step and more.
const SETPOINT_RATE_HZ: f64 = 100.0;
/// Default workspace margin round the formation's slots (m).
const WORKSPACE_MARGIN_M: f64 = 0.5;
/// Default time after the formation's end for the landing (s).
const MISSION_SLACK_S: f64 = 10.0;
/// Default arrival tolerance at the last slot (m): a formation is judged by `e`, its drones
/// by ending near their last slots.
const GOAL_TOL_M: f64 = 0.25;
/// ... and speed there (m/s).
const GOAL_VEL_TOL_MPS: f64 = 0.1;
/// Lowest default workspace floor (m).
const WORKSPACE_FLOOR_M: f64 = 0.1;

/// The scenario as flown (the config's `[formation]` applied), and how many steps of it.
pub fn flown_scenario(cfg: &FormationConfig) -> Result<(Scenario, usize), ConfigError> {
    let cl = cfg.closed_loop()?;
    let scenario = Scenario::from_spec(&cl.scenario).map_err(|e| ConfigError::new(&cfg.name, "", e.to_string()))?;
    let steps = cfg.steps().map_err(|e| ConfigError::new(&cfg.name, "", e.to_string()))?;
    Ok((scenario, steps))
}

/// Every agent's slot at step `k` of `scenario`.
fn slots_at(scenario: &Scenario, k: usize) -> Vec<Vec3> {
    scenario.desired_positions_world(&scenario.reference_at_step(k))
}

/// The sensing `[station]` asks for (`mocap` if it says nothing).
pub fn sensing(cfg: &FormationConfig, file: &str) -> Result<Sensing, ConfigError> {
    match cfg.station.as_ref().and_then(|s| s.get("sensing")) {
        None => Ok(Sensing::Mocap),
        Some(v) => v.clone().try_into().map_err(|_| {
            ConfigError::new(file, "station.sensing", format!("expected \"mocap\" or \"table41\", got {v}"))
        }),
    }
}

/// The summary of a formation flown through the station ([`crate::formation_log::summarize`],
/// its `feedback` naming the station's sensing: `mocap` or `mocap+table41`).
pub fn summary(
    cfg: &FormationConfig,
    records: &crate::formation_log::FormationRecords,
    messages: skein_log::records::MessageCounters,
    wall_time_s: f64,
) -> skein_log::records::FormationSummary {
    let mut s = crate::formation_log::summarize(cfg, records, messages, wall_time_s);
    s.feedback = match sensing(cfg, &cfg.name) {
        Ok(Sensing::Table41) => "mocap+table41".into(),
        _ => "mocap".into(),
    };
    s
}

/// The swarm config a formation config flies through the station as (`file` names it in
/// errors, which name keys under `station.`).
pub fn flight_config(cfg: &FormationConfig, file: &str) -> Result<FlightConfig, ConfigError> {
    let (scenario, steps) = flown_scenario(cfg)?;
    sensing(cfg, file)?;
    let mut t = cfg.station.clone().unwrap_or_default();
    t.remove("sensing");
    t.insert("name".into(), cfg.name.clone().into());
    let starts = slots_at(&scenario, 0);
    let goals = slots_at(&scenario, steps.saturating_sub(1));
    let drones = drones(&t, cfg, &starts, &goals, file)?;
    t.insert("drones".into(), toml::Value::Array(drones));
    let mpc = table(&mut t, "mpc", file)?;
    mpc.insert("h_s".into(), scenario.dt_s.into());
    table(&mut t, "link", file)?.entry("setpoint_rate_hz").or_insert(SETPOINT_RATE_HZ.into());
    let mission_s = steps as f64 * scenario.dt_s + MISSION_SLACK_S;
    let mission = table(&mut t, "mission", file)?;
    mission.entry("max_time_s").or_insert(mission_s.into());
    mission.entry("goal_tol_m").or_insert(GOAL_TOL_M.into());
    mission.entry("goal_vel_tol_mps").or_insert(GOAL_VEL_TOL_MPS.into());
    if !t.contains_key("workspace") {
        let (lo, hi) = extent(&scenario, steps);
        let ws = toml::Table::from_iter([("min".to_string(), arr(lo)), ("max".to_string(), arr(hi))]);
        t.insert("workspace".into(), ws.into());
    }
    let text = toml::to_string(&t).map_err(|e| ConfigError::new(file, STATION_KEY, e.to_string()))?;
    let under = |e: ConfigError| station_error(e, file);
    let mut flight = FlightConfig::parse(&text, file, &cfg.name).map_err(under)?;
    flight.formation = Some(Box::new(cfg.clone()));
    Ok(flight)
}

/// A problem of the synthesised swarm config, named under `station.` in the formation file.
fn station_error(e: ConfigError, file: &str) -> ConfigError {
    let key = |k: &str| if k.is_empty() { STATION_KEY.to_string() } else { format!("{STATION_KEY}.{k}") };
    ConfigError {
        file: file.into(),
        key: key(&e.key),
        line_col: None,
        also: e.also.into_iter().map(|a| station_error(a, file)).collect(),
        reason: e.reason,
    }
}

/// `t[key]` as a table, made empty if absent.
fn table<'a>(t: &'a mut toml::Table, key: &str, file: &str) -> Result<&'a mut toml::Table, ConfigError> {
    t.entry(key)
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        .as_table_mut()
        .ok_or_else(|| ConfigError::new(file, &format!("{STATION_KEY}.{key}"), "must be a table"))
}

fn arr(v: Vec3) -> toml::Value {
    toml::Value::Array(v.iter().map(|x| toml::Value::Float(*x)).collect())
}

/// The drones of the flight: `[[station.drones]]` (names, URIs, rigid bodies) or the default
/// `leader`, `f1`, ... on `sitl://`, each given its start and goal.
fn drones(
    t: &toml::Table,
    cfg: &FormationConfig,
    starts: &[Vec3],
    goals: &[Vec3],
    file: &str,
) -> Result<Vec<toml::Value>, ConfigError> {
    let names = cfg.agent_names();
    let given = match t.get("drones") {
        None => names
            .iter()
            .map(|n| {
                let d = toml::Table::from_iter([
                    ("name".to_string(), n.clone().into()),
                    ("uri".into(), format!("sitl://{n}").into()),
                ]);
                toml::Value::Table(d)
            })
            .collect(),
        Some(toml::Value::Array(a)) => a.clone(),
        Some(_) => return Err(ConfigError::new(file, "station.drones", "must be an array ([[station.drones]])")),
    };
    if given.len() != names.len() {
        let why = format!(
            "{} drones for a formation of {} agents (the leader, then f1, f2, ... in slot order)",
            given.len(),
            names.len()
        );
        return Err(ConfigError::new(file, "station.drones", why));
    }
    given
        .into_iter()
        .enumerate()
        .map(|(i, d)| {
            let toml::Value::Table(mut d) = d else {
                return Err(ConfigError::new(file, &format!("station.drones[{i}]"), "must be a table"));
            };
            for key in ["start", "goal"] {
                if d.contains_key(key) {
                    let why = "a formation drone's start and goal are its slots at the reference's first and last \
                               sample; remove it";
                    return Err(ConfigError::new(file, &format!("station.drones[{i}].{key}"), why));
                }
            }
            d.insert("start".into(), arr(starts[i]));
            d.insert("goal".into(), arr(goals[i]));
            Ok(toml::Value::Table(d))
        })
        .collect()
}

/// The box round every agent's slot over the flight, widened by the margin.
fn extent(scenario: &Scenario, steps: usize) -> (Vec3, Vec3) {
    let (mut lo, mut hi) = (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
    for k in 0..steps.max(1) {
        for p in slots_at(scenario, k) {
            lo = lo.inf(&p);
            hi = hi.sup(&p);
        }
    }
    let m = Vec3::repeat(WORKSPACE_MARGIN_M);
    let mut lo = lo - m;
    lo.z = lo.z.max(WORKSPACE_FLOOR_M);
    (lo, hi + m)
}

#[cfg(test)]
mod tests;
