//! Flight configs: TOML in, validated [`FlightConfig`] out, or an error naming file, key and reason.

mod goals;
mod key;
pub use goals::AUCTION_SEED;
mod locate;
mod sections;

pub use key::{parse_mavlink_key, read_mavlink_key};
pub use sections::{BusConfig, FlyConfig, LinkConfig, MissionConfig, MocapConfig, MocapKind, StartOn};
pub use skein_supervisor::SafetyConfig;

use std::{collections::HashSet, fmt, path::Path, sync::Arc};

use serde::Deserialize;
use skein_link::LinkUri;
use skein_mpc::DmpcParams;
use skein_sitl::SitlConfig;
use skein_types::{
    Vec3,
    checks::{Checks, Problem},
    ellipsoidal_distance,
};

/// A config problem: where and why; a file with several problems gives the first (in file
/// order) with the others in `also`.
#[derive(Debug, Clone, Default, PartialEq, thiserror::Error)]
pub struct ConfigError {
    /// File the config came from (or `<string>`).
    pub file: String,
    /// Dotted key (`drones[2].goal`), empty for syntax errors.
    pub key: String,
    /// Line and column (1-based) when known.
    pub line_col: Option<(usize, usize)>,
    /// What is wrong.
    pub reason: String,
    /// The file's further problems, in file order (each with an empty `also`).
    pub also: Vec<ConfigError>,
}

impl ConfigError {
    /// A problem at `key` of `file`, no position known.
    pub fn new(file: &str, key: &str, reason: impl Into<String>) -> Self {
        Self { file: file.into(), key: key.into(), reason: reason.into(), ..Self::default() }
    }

    /// Every problem, this one first.
    pub fn all(&self) -> impl Iterator<Item = &ConfigError> {
        std::iter::once(self).chain(&self.also)
    }

    /// Problems of one file, located in `text` and sorted by position (none: `None`).
    fn gather(text: &str, mut list: Vec<ConfigError>) -> Option<Self> {
        for e in &mut list {
            if e.line_col.is_none() && !e.key.is_empty() {
                e.line_col = locate::locate(text, &e.key);
            }
        }
        list.sort_by_key(|e| e.line_col.unwrap_or((usize::MAX, 0)));
        if list.is_empty() {
            return None;
        }
        let mut first = list.remove(0);
        first.also = list;
        Some(first)
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.all().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{}", e.file)?;
            if let Some((l, c)) = e.line_col {
                write!(f, ":{l}:{c}")?;
            }
            if !e.key.is_empty() {
                write!(f, ": `{}`", e.key)?;
            }
            write!(f, ": {}", e.reason)?;
        }
        Ok(())
    }
}

/// `[workspace]`: the box every drone must stay in.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorkspaceSection {
    min: [f64; 3],
    max: [f64; 3],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct DroneSection {
    name: String,
    uri: String,
    start: [f64; 3],
    goal: Option<[f64; 3]>,
    rigid_body: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileConfig {
    name: Option<String>,
    #[serde(default)]
    mpc: DmpcParams,
    workspace: WorkspaceSection,
    #[serde(default)]
    bus: BusConfig,
    #[serde(default)]
    link: LinkConfig,
    #[serde(default)]
    mission: MissionConfig,
    #[serde(default)]
    mocap: MocapConfig,
    #[serde(default)]
    fly: FlyConfig,
    #[serde(default)]
    safety: SafetyConfig,
    #[serde(default)]
    sitl: SitlConfig,
    #[serde(default)]
    drones: Vec<DroneSection>,
}

/// One drone of a flight.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneConfig {
    /// Name (unique).
    pub name: String,
    /// How to reach it.
    pub uri: LinkUri,
    /// Start position (m).
    pub start_world: Vec3,
    /// Goal position (m).
    pub goal_world: Vec3,
    /// Its rigid body in the mocap system.
    pub rigid_body: Arc<str>,
}

/// A validated flight config.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightConfig {
    /// Config name (file stem by default).
    pub name: String,
    /// Controller parameters, workspace included.
    pub mpc: DmpcParams,
    /// Prediction bus.
    pub bus: BusConfig,
    /// Setpoint streaming.
    pub link: LinkConfig,
    /// End of flight.
    pub mission: MissionConfig,
    /// Motion capture.
    pub mocap: MocapConfig,
    /// The flight lifecycle.
    pub fly: FlyConfig,
    /// The safety ladder's thresholds.
    pub safety: SafetyConfig,
    /// SITL plant settings.
    pub sitl: SitlConfig,
    /// The drones.
    pub drones: Vec<DroneConfig>,
    /// How `[mission] goals` were given out, when they were (the drones' goals are the result).
    pub assignment: Option<crate::assign::AssignmentOutcome>,
    /// The formation this flight flies, when it is a formation config flown through the
    /// station ([`crate::formation_station::flight_config`]); `None`: a point-to-point swarm.
    pub formation: Option<Box<crate::formation_sim::FormationConfig>>,
    /// The TOML text this config was parsed from (flight logs keep it, for replays).
    pub source_toml: String,
    /// The file it was read from (or the name it was parsed under), for errors.
    pub file: String,
    /// The directory relative paths in it are resolved against (the config file's).
    pub dir: std::path::PathBuf,
}

impl FlightConfig {
    /// Read and validate a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::read(path, false)
    }

    /// Read a template: a config whose drones a generator supplies (benchmarks); it may
    /// list none. Call [`Self::with_drones`] before flying it.
    pub fn load_template(path: &Path) -> Result<Self, ConfigError> {
        Self::read(path, true)
    }

    /// Parse the file at `path` and read the files it names (the MAVLink key), so that a
    /// missing or malformed key file is a config error at once.
    fn read(path: &Path, template: bool) -> Result<Self, ConfigError> {
        let (file, text) = read_text(path)?;
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "config".into());
        let cfg = Self::parse_inner(&text, &file, &stem, template)?;
        cfg.mavlink_key()?;
        Ok(cfg)
    }

    /// This config with `drones` instead of its own, validated as a flight.
    pub fn with_drones(&self, drones: Vec<DroneConfig>) -> Result<Self, ConfigError> {
        let raw: Vec<DroneSection> = drones
            .iter()
            .map(|d| DroneSection {
                name: d.name.clone(),
                uri: d.uri.to_string(),
                start: d.start_world.into(),
                goal: Some(d.goal_world.into()),
                rigid_body: Some(d.rigid_body.to_string()),
            })
            .collect();
        let mut c = Checks::new();
        let drones = check_drones(&raw, &self.mpc, false, skein_assign::Method::Fixed, &mut c);
        let problems: Vec<_> =
            c.into_problems().into_iter().map(|p| ConfigError::new(&self.name, &p.key, p.reason)).collect();
        if let Some(e) = ConfigError::gather("", problems) {
            return Err(e);
        }
        let mission =
            MissionConfig { assignment: skein_assign::Method::Fixed, goals: Vec::new(), ..self.mission.clone() };
        let mut cfg = Self { drones, mission, assignment: None, ..self.clone() };
        cfg.source_toml = cfg.to_toml().map_err(|r| ConfigError::new(&self.name, "", r))?;
        Ok(cfg)
    }

    /// What the transports of this flight ask of the drones: Crazyflie telemetry and
    /// parameters (`[link]`), tables cached in `toc_cache_dir` (`None`: in memory).
    /// The MAVLink signing key is read from `link.mavlink_key_file` now (errors name the
    /// file, line and key).
    pub fn transport_options(
        &self,
        toc_cache_dir: Option<std::path::PathBuf>,
    ) -> Result<skein_transport::TransportOptions, ConfigError> {
        let mut params = self.link.crazyflie_params.clone();
        if self.fly.onboard_takeoff {
            params.entry("commander.enHighLevel".into()).or_insert(1.0);
        }
        let telemetry = self.link.crazyflie_telemetry.then(|| skein_link::crtp::telemetry::TelemetryConfig {
            params: params.into_iter().collect(),
            ..Default::default()
        });
        Ok(skein_transport::TransportOptions {
            mavlink_key: self.mavlink_key()?,
            crtp: skein_transport::CrtpOptions { telemetry, toc_cache_dir },
        })
    }

    /// This config as TOML text (what a generated flight's log keeps), parsing back to it.
    pub fn to_toml(&self) -> Result<String, String> {
        let e = |e: toml::ser::Error| e.to_string();
        let mut t = toml::Table::new();
        t.insert("name".into(), self.name.clone().into());
        let sections: [(&str, toml::Table); 8] = [
            ("mpc", toml::Table::try_from(&self.mpc).map_err(e)?),
            ("bus", toml::Table::try_from(self.bus).map_err(e)?),
            ("link", toml::Table::try_from(&self.link).map_err(e)?),
            ("mission", toml::Table::try_from(&self.mission).map_err(e)?),
            ("mocap", toml::Table::try_from(&self.mocap).map_err(e)?),
            ("fly", toml::Table::try_from(self.fly).map_err(e)?),
            ("safety", toml::Table::try_from(self.safety).map_err(e)?),
            ("sitl", toml::Table::try_from(&self.sitl).map_err(e)?),
        ];
        for (k, v) in sections {
            t.insert(k.into(), v.into());
        }
        let mut ws = toml::Table::new();
        ws.insert("min".into(), <[f64; 3]>::from(self.mpc.workspace_min).to_vec().into());
        ws.insert("max".into(), <[f64; 3]>::from(self.mpc.workspace_max).to_vec().into());
        t.insert("workspace".into(), ws.into());
        let drones: Vec<toml::Value> = self
            .drones
            .iter()
            .map(|d| {
                let mut dt = toml::Table::new();
                dt.insert("name".into(), d.name.clone().into());
                dt.insert("uri".into(), d.uri.to_string().into());
                dt.insert("start".into(), <[f64; 3]>::from(d.start_world).to_vec().into());
                dt.insert("goal".into(), <[f64; 3]>::from(d.goal_world).to_vec().into());
                dt.insert("rigid_body".into(), d.rigid_body.to_string().into());
                toml::Value::Table(dt)
            })
            .collect();
        t.insert("drones".into(), toml::Value::Array(drones));
        toml::to_string(&t).map_err(e)
    }

    /// Parse and validate config text; `file` names it in errors (and relative paths in it are
    /// taken from `file`'s directory), `default_name` is used when the config has no `name`.
    /// Files the config names are not read here (a log's config may name a key file that is
    /// not on this machine): [`Self::load`] reads them, [`Self::transport_options`] too.
    pub fn parse(text: &str, file: &str, default_name: &str) -> Result<Self, ConfigError> {
        Self::parse_inner(text, file, default_name, false)
    }

    /// Parse and validate a template's text (see [`Self::load_template`]).
    pub fn parse_template(text: &str, file: &str, default_name: &str) -> Result<Self, ConfigError> {
        Self::parse_inner(text, file, default_name, true)
    }

    fn parse_inner(text: &str, file: &str, default_name: &str, template: bool) -> Result<Self, ConfigError> {
        let raw: FileConfig = parse_toml(text, file).map_err(|first| every_type_error(text, file).unwrap_or(first))?;
        let (cfg, problems) = validate(raw, default_name, template);
        let problems = problems.into_iter().map(|p| ConfigError::new(file, &p.key, p.reason)).collect();
        if let Some(e) = ConfigError::gather(text, problems) {
            return Err(e);
        }
        let dir = Path::new(file).parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(FlightConfig { source_toml: text.to_string(), file: file.to_string(), dir, ..cfg })
    }

    /// Every key's documented range, as `validate` checks it (on the defaults, with one drone).
    pub fn ranges() -> Vec<skein_types::checks::Range> {
        let raw = FileConfig {
            name: None,
            mpc: DmpcParams::default(),
            workspace: WorkspaceSection { min: [-2.0, -2.0, 0.0], max: [2.0, 2.0, 2.0] },
            bus: BusConfig::default(),
            link: LinkConfig::default(),
            mission: MissionConfig::default(),
            mocap: MocapConfig::default(),
            fly: FlyConfig::default(),
            safety: SafetyConfig::default(),
            sitl: SitlConfig::default(),
            drones: Vec::new(),
        };
        let mut c = Checks::new();
        check_sections(
            &raw,
            &DmpcParams {
                workspace_min: Vec3::from(raw.workspace.min),
                workspace_max: Vec3::from(raw.workspace.max),
                ..raw.mpc.clone()
            },
            &mut c,
        );
        c.ranges().to_vec()
    }
}

/// Deserialize TOML text, naming the dotted key (and line and column) of the first problem.
pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, file: &str) -> Result<T, ConfigError> {
    let de = toml::Deserializer::parse(text).map_err(|e| toml_error(file, text, "", &e))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        toml_error(file, text, if key == "." { "" } else { &key }, e.inner())
    })
}

fn toml_error(file: &str, text: &str, key: &str, e: &toml::de::Error) -> ConfigError {
    let line_col = e.span().map(|s| {
        let before = &text[..s.start.min(text.len())];
        (before.matches('\n').count() + 1, before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1)
    });
    ConfigError { line_col, ..ConfigError::new(file, key, e.message().trim()) }
}

/// Every section's first type error (each section is read on its own), or `None` when the
/// text is not TOML or no section has one.
fn every_type_error(text: &str, file: &str) -> Option<ConfigError> {
    use locate::type_errors as te;
    let root = toml::de::DeTable::parse(text).ok()?;
    let mut list = Vec::new();
    for (k, v) in root.get_ref() {
        let key: &str = k.get_ref();
        let e = match key {
            "name" => te::<String>(file, text, key, v),
            "mpc" => te::<DmpcParams>(file, text, key, v),
            "workspace" => te::<WorkspaceSection>(file, text, key, v),
            "bus" => te::<BusConfig>(file, text, key, v),
            "link" => te::<LinkConfig>(file, text, key, v),
            "mission" => te::<MissionConfig>(file, text, key, v),
            "mocap" => te::<MocapConfig>(file, text, key, v),
            "fly" => te::<FlyConfig>(file, text, key, v),
            "safety" => te::<SafetyConfig>(file, text, key, v),
            "sitl" => te::<SitlConfig>(file, text, key, v),
            "drones" => match v.get_ref() {
                toml::de::DeValue::Array(a) => {
                    list.extend(
                        a.iter()
                            .enumerate()
                            .filter_map(|(i, d)| te::<DroneSection>(file, text, &format!("drones[{i}]"), d)),
                    );
                    None
                }
                _ => te::<Vec<DroneSection>>(file, text, key, v),
            },
            _ => {
                let at = locate::line_col(text, k.span().start);
                Some(ConfigError { line_col: Some(at), ..ConfigError::new(file, key, "unknown section") })
            }
        };
        list.extend(e);
    }
    if !root.get_ref().contains_key("workspace") {
        list.push(ConfigError::new(file, "workspace", "missing section `[workspace]` (min and max corners, m)"));
    }
    ConfigError::gather(text, list)
}

/// The config, and every problem found (the config is only meaningful when there are none).
fn validate(raw: FileConfig, default_name: &str, template: bool) -> (FlightConfig, Vec<Problem>) {
    let mpc = DmpcParams {
        workspace_min: raw.workspace.min.into(),
        workspace_max: raw.workspace.max.into(),
        ..raw.mpc.clone()
    };
    let mut c = Checks::new();
    check_sections(&raw, &mpc, &mut c);
    let method = raw.mission.assignment;
    let mut drones = check_drones(&raw.drones, &mpc, template, method, &mut c);
    let assignment = goals::assign_goals(&raw.mission, &raw.bus, &mpc, &mut drones, raw.drones.len(), &mut c);
    for (key, b) in raw.sitl.named_bodies() {
        if !drones.iter().any(|d| d.rigid_body.as_ref() == b) && raw.drones.len() == drones.len() {
            c.fail(&format!("sitl.{key}"), format!("no drone has rigid body `{b}`"));
        }
    }
    let cfg = FlightConfig {
        name: raw.name.unwrap_or_else(|| default_name.to_string()),
        mpc,
        bus: raw.bus,
        link: raw.link.clone(),
        mission: raw.mission,
        mocap: raw.mocap,
        fly: raw.fly,
        safety: raw.safety,
        sitl: raw.sitl,
        drones,
        assignment,
        formation: None,
        source_toml: String::new(),
        file: String::new(),
        dir: std::path::PathBuf::new(),
    };
    (cfg, c.into_problems())
}

/// Every section's ranges and consistency.
fn check_sections(raw: &FileConfig, mpc: &DmpcParams, c: &mut Checks) {
    c.section("mpc", |c| mpc.check(c));
    mpc.check_workspace(c);
    c.section("bus", |c| raw.bus.check(c));
    c.section("link", |c| raw.link.check(c, mpc.h_s));
    c.section("mission", |c| raw.mission.check(c));
    c.section("mocap", |c| raw.mocap.check(c, raw.sitl.physics_hz));
    c.section("fly", |c| raw.fly.check(c));
    c.section("safety", |c| raw.safety.check(c));
    c.section("sitl", |c| raw.sitl.check(c));
}

/// The drones that passed, problems of the others in `c`.
fn check_drones(
    raw: &[DroneSection],
    p: &DmpcParams,
    template: bool,
    method: skein_assign::Method,
    c: &mut Checks,
) -> Vec<DroneConfig> {
    if raw.is_empty() && !template {
        c.fail("drones", "at least one drone is needed");
    }
    let (mut names, mut bodies, mut uris) = (HashSet::new(), HashSet::new(), HashSet::new());
    let mut out: Vec<DroneConfig> = Vec::with_capacity(raw.len());
    for (i, d) in raw.iter().enumerate() {
        let before = c.problems().len();
        let key = |f: &str| format!("drones[{i}].{f}");
        if d.name.is_empty() || !names.insert(d.name.clone()) {
            c.fail(&key("name"), format!("`{}` is empty or used twice", d.name));
        }
        let uri = match d.uri.parse::<LinkUri>() {
            Ok(uri) => Some(uri),
            Err(e) => {
                c.fail(&key("uri"), e.to_string());
                None
            }
        };
        if let Some(uri) = &uri {
            if !uris.insert(uri.clone()) {
                c.fail(&key("uri"), format!("`{uri}` is used by another drone"));
            }
            if let Some(why) = unflyable(uri) {
                c.fail(&key("uri"), why);
            }
        }
        let body: Arc<str> = d.rigid_body.clone().unwrap_or_else(|| d.name.clone()).into();
        if !bodies.insert(body.clone()) {
            c.fail(&key("rigid_body"), format!("`{body}` is used by another drone"));
        }
        let fixed = method == skein_assign::Method::Fixed;
        let goal = match (d.goal, fixed) {
            (Some(g), true) => Vec3::from(g),
            (None, true) => {
                c.fail(&key("goal"), "missing (or give [mission] goals to assign)");
                Vec3::from(d.start)
            }
            (Some(_), false) => {
                c.fail(
                    &key("goal"),
                    format!("the goals are assigned ([mission] assignment = \"{method}\"): remove it"),
                );
                Vec3::from(d.start)
            }
            // Placeholder until the assignment: the start, checked already.
            (None, false) => Vec3::from(d.start),
        };
        let start = Vec3::from(d.start);
        for (field, v) in [("start", start), ("goal", goal)] {
            let inside = (0..3).all(|a| v[a].is_finite() && v[a] >= p.workspace_min[a] && v[a] <= p.workspace_max[a]);
            if !inside {
                let f = |v: Vec3| format!("({:.3}, {:.3}, {:.3})", v.x, v.y, v.z);
                let why = format!("{} is outside the workspace {} to {}", f(v), f(p.workspace_min), f(p.workspace_max));
                c.fail(&key(field), why);
            }
        }
        for (j, other) in out.iter().enumerate() {
            // Starts need r_min; goals the planning radius r_min + margin, which the
            // collision constraints keep between any two plans.
            let goals = fixed.then_some(("goal", goal, other.goal_world, p.r_plan_m()));
            for (field, a, b, need) in std::iter::once(("start", start, other.start_world, p.r_min_m)).chain(goals) {
                let dist = ellipsoidal_distance(&(a - b), p.z_scale);
                if dist < need {
                    c.fail(&key(field), format!("only {dist:.3} m from drones[{j}] (needs {need} m)"));
                }
            }
        }
        if let (Some(uri), true) = (uri, c.problems().len() == before) {
            out.push(DroneConfig { name: d.name.clone(), uri, start_world: start, goal_world: goal, rigid_body: body });
        }
    }
    out
}

/// Why a URI that parses cannot be flown, if it cannot: the Crazyradio driver (crazyflie-link
/// 0.5) sets no data rate, so only a Crazyflie at 2 Mbit/s answers.
fn unflyable(uri: &LinkUri) -> Option<String> {
    match uri {
        LinkUri::Radio { rate, .. } if *rate != skein_link::RadioRate::R2M => Some(format!(
            "rate {} cannot be set by the Crazyradio driver (crazyflie-link 0.5 always uses 2M): set the Crazyflie to 2M and use radio://D/C/2M/ADDRESS",
            rate.as_str()
        )),
        _ => None,
    }
}

/// A config file's display name and contents; an unreadable file is a [`ConfigError`] naming it.
pub(crate) fn read_text(path: &Path) -> Result<(String, String), ConfigError> {
    let file = path.display().to_string();
    match std::fs::read_to_string(path) {
        Ok(text) => Ok((file, text)),
        Err(e) => Err(ConfigError::new(&file, "", format!("cannot read: {e}"))),
    }
}

#[cfg(test)]
mod tests;
