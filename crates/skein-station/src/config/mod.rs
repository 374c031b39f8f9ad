//! Flight configs: TOML in, validated [`FlightConfig`] out, or an error naming file, key and reason.

mod sections;

pub use sections::{BusConfig, FlyConfig, LinkConfig, MissionConfig, MocapConfig, MocapKind, StartOn};
pub use skein_supervisor::SafetyConfig;

use std::{collections::HashSet, fmt, path::Path, sync::Arc};

use serde::Deserialize;
use skein_link::LinkUri;
use skein_mpc::DmpcParams;
use skein_sitl::SitlConfig;
use skein_types::{Vec3, ellipsoidal_distance};

/// A config problem: where and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ConfigError {
    /// File the config came from (or `<string>`).
    pub file: String,
    /// Dotted key (`drones[2].goal`), empty for syntax errors.
    pub key: String,
    /// Line and column (1-based) when known.
    pub line_col: Option<(usize, usize)>,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some((l, c)) = self.line_col {
            write!(f, ":{l}:{c}")?;
        }
        if !self.key.is_empty() {
            write!(f, ": `{}`", self.key)?;
        }
        write!(f, ": {}", self.reason)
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
    goal: [f64; 3],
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
    /// The TOML text this config was parsed from (flight logs keep it, for replays).
    pub source_toml: String,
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

    fn read(path: &Path, template: bool) -> Result<Self, ConfigError> {
        let (file, text) = read_text(path)?;
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "config".into());
        Self::parse_inner(&text, &file, &stem, template)
    }

    /// This config with `drones` instead of its own, validated as a flight.
    pub fn with_drones(&self, drones: Vec<DroneConfig>) -> Result<Self, ConfigError> {
        let raw: Vec<DroneSection> = drones
            .iter()
            .map(|d| DroneSection {
                name: d.name.clone(),
                uri: d.uri.to_string(),
                start: d.start_world.into(),
                goal: d.goal_world.into(),
                rigid_body: Some(d.rigid_body.to_string()),
            })
            .collect();
        let err = |key: String, reason: String| ConfigError { file: self.name.clone(), key, line_col: None, reason };
        let drones = validate_drones(&raw, &self.mpc, false).map_err(|(k, r)| err(k, r))?;
        let mut cfg = Self { drones, ..self.clone() };
        cfg.source_toml = cfg.to_toml().map_err(|r| err(String::new(), r))?;
        Ok(cfg)
    }

    /// This config as TOML text (what a generated flight's log keeps), parsing back to it.
    pub fn to_toml(&self) -> Result<String, String> {
        let e = |e: toml::ser::Error| e.to_string();
        let mut t = toml::Table::new();
        t.insert("name".into(), self.name.clone().into());
        let sections: [(&str, toml::Table); 8] = [
            ("mpc", toml::Table::try_from(&self.mpc).map_err(e)?),
            ("bus", toml::Table::try_from(self.bus).map_err(e)?),
            ("link", toml::Table::try_from(self.link).map_err(e)?),
            ("mission", toml::Table::try_from(self.mission).map_err(e)?),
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

    /// Parse and validate config text; `file` names it in errors, `default_name` is used
    /// when the config has no `name`.
    pub fn parse(text: &str, file: &str, default_name: &str) -> Result<Self, ConfigError> {
        Self::parse_inner(text, file, default_name, false)
    }

    fn parse_inner(text: &str, file: &str, default_name: &str, template: bool) -> Result<Self, ConfigError> {
        let err = |key: String, reason: String| ConfigError { file: file.to_string(), key, line_col: None, reason };
        let raw: FileConfig = parse_toml(text, file)?;
        let mut cfg = validate(raw, default_name, template).map_err(|(key, reason)| err(key, reason))?;
        cfg.source_toml = text.to_string();
        Ok(cfg)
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
    ConfigError { file: file.to_string(), key: key.to_string(), line_col, reason: e.message().trim().to_string() }
}

type Invalid = (String, String);

fn validate(raw: FileConfig, default_name: &str, template: bool) -> Result<FlightConfig, Invalid> {
    let mpc =
        DmpcParams { workspace_min: raw.workspace.min.into(), workspace_max: raw.workspace.max.into(), ..raw.mpc };
    mpc.validate().map_err(|e| {
        let key = match e.field {
            "workspace" => "workspace".to_string(),
            f => format!("mpc.{f}"),
        };
        (key, e.reason)
    })?;
    let bus = raw.bus;
    if bus.delay_rounds > 1000 {
        return Err(("bus.delay_rounds".into(), "must be <= 1000".into()));
    }
    if !(0.0..=1.0).contains(&bus.drop_prob) {
        return Err(("bus.drop_prob".into(), format!("must be in [0, 1], got {}", bus.drop_prob)));
    }
    let rate = raw.link.setpoint_rate_hz;
    if !(rate.is_finite() && rate >= 1.0 / mpc.h_s && rate <= 1000.0) {
        return Err(("link.setpoint_rate_hz".into(), format!("must be in [1/h, 1000] = [{}, 1000]", 1.0 / mpc.h_s)));
    }
    validate_mission(&raw.mission)?;
    let mc = raw.mocap;
    if !(mc.rate_hz.is_finite() && mc.rate_hz >= 1.0 && mc.rate_hz <= raw.sitl.physics_hz) {
        return Err(("mocap.rate_hz".into(), format!("must be in [1, sitl.physics_hz = {}]", raw.sitl.physics_hz)));
    }
    if !(mc.noise_m.is_finite() && mc.noise_m >= 0.0 && mc.noise_m < 0.1) {
        return Err(("mocap.noise_m".into(), "must be in [0, 0.1)".into()));
    }
    if mc.kind != MocapKind::Sitl {
        mc.server_addr().map_err(|why| ("mocap.server".to_string(), why))?;
        mc.local_ip().map_err(|why| ("mocap.local".to_string(), why))?;
    }
    raw.fly.validate()?;
    raw.safety.validate().map_err(|e| (format!("safety.{}", e.key), e.reason))?;
    raw.sitl.validate().map_err(|(f, why)| (format!("sitl.{f}"), why))?;
    let drones = validate_drones(&raw.drones, &mpc, template)?;
    for (key, b) in raw.sitl.named_bodies() {
        if !drones.iter().any(|d| d.rigid_body.as_ref() == b) {
            return Err((format!("sitl.{key}"), format!("no drone has rigid body `{b}`")));
        }
    }
    let name = raw.name.unwrap_or_else(|| default_name.to_string());
    Ok(FlightConfig {
        name,
        mpc,
        bus,
        link: raw.link,
        mission: raw.mission,
        mocap: mc,
        fly: raw.fly,
        safety: raw.safety,
        sitl: raw.sitl,
        drones,
        source_toml: String::new(),
    })
}

fn validate_mission(m: &MissionConfig) -> Result<(), Invalid> {
    let pos = |v: f64| v.is_finite() && v > 0.0;
    let checks = [
        ("mission.max_time_s", pos(m.max_time_s)),
        ("mission.goal_tol_m", pos(m.goal_tol_m)),
        ("mission.goal_vel_tol_mps", pos(m.goal_vel_tol_mps)),
        ("mission.settle_s", m.settle_s.is_finite() && m.settle_s >= 0.0),
    ];
    match checks.iter().find(|(_, ok)| !ok) {
        Some((key, _)) => Err((key.to_string(), "must be finite and positive".into())),
        None => Ok(()),
    }
}

fn validate_drones(raw: &[DroneSection], p: &DmpcParams, template: bool) -> Result<Vec<DroneConfig>, Invalid> {
    if raw.is_empty() && !template {
        return Err(("drones".into(), "at least one drone is needed".into()));
    }
    let (mut names, mut bodies, mut uris) = (HashSet::new(), HashSet::new(), HashSet::new());
    let mut out: Vec<DroneConfig> = Vec::with_capacity(raw.len());
    for (i, d) in raw.iter().enumerate() {
        let key = |f: &str| format!("drones[{i}].{f}");
        if d.name.is_empty() || !names.insert(d.name.clone()) {
            return Err((key("name"), format!("`{}` is empty or used twice", d.name)));
        }
        let uri: LinkUri = d.uri.parse().map_err(|e: skein_link::UriError| (key("uri"), e.to_string()))?;
        if !uris.insert(uri.clone()) {
            return Err((key("uri"), format!("`{uri}` is used by another drone")));
        }
        let body: Arc<str> = d.rigid_body.clone().unwrap_or_else(|| d.name.clone()).into();
        if !bodies.insert(body.clone()) {
            return Err((key("rigid_body"), format!("`{body}` is used by another drone")));
        }
        for (field, v) in [("start", d.start), ("goal", d.goal)] {
            let v = Vec3::from(v);
            let inside = (0..3).all(|a| v[a].is_finite() && v[a] >= p.workspace_min[a] && v[a] <= p.workspace_max[a]);
            if !inside {
                let f = |v: Vec3| format!("({:.3}, {:.3}, {:.3})", v.x, v.y, v.z);
                let why = format!("{} is outside the workspace {} to {}", f(v), f(p.workspace_min), f(p.workspace_max));
                return Err((key(field), why));
            }
        }
        let (start, goal) = (Vec3::from(d.start), Vec3::from(d.goal));
        for (j, other) in out.iter().enumerate() {
            // Starts need r_min; goals the planning radius r_min + margin, which the
            // collision constraints keep between any two plans.
            for (field, a, b, need) in
                [("start", start, other.start_world, p.r_min_m), ("goal", goal, other.goal_world, p.r_plan_m())]
            {
                let dist = ellipsoidal_distance(&(a - b), p.z_scale);
                if dist < need {
                    return Err((key(field), format!("only {dist:.3} m from drones[{j}] (needs {need} m)")));
                }
            }
        }
        out.push(DroneConfig { name: d.name.clone(), uri, start_world: start, goal_world: goal, rigid_body: body });
    }
    Ok(out)
}

/// A config file's display name and contents; an unreadable file is a [`ConfigError`] naming it.
pub(crate) fn read_text(path: &Path) -> Result<(String, String), ConfigError> {
    let file = path.display().to_string();
    match std::fs::read_to_string(path) {
        Ok(text) => Ok((file, text)),
        Err(e) => Err(ConfigError { file, key: String::new(), line_col: None, reason: format!("cannot read: {e}") }),
    }
}

#[cfg(test)]
mod tests;
