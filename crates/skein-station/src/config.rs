//! Flight configs: TOML in, validated [`FlightConfig`] out, or an error naming file, key and reason.

use std::{collections::HashSet, fmt, path::Path, sync::Arc};

use serde::{Deserialize, Serialize};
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

/// `[bus]`: how predictions travel between drone tasks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// Extra communication delay (rounds). 0: a plan shared at the end of round k is used
    /// in round k + 1 (the synchronous algorithm's own lag); d: in round k + 1 + d.
    pub delay_rounds: u32,
    /// Probability that a message is lost.
    pub drop_prob: f64,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self { delay_rounds: 0, drop_prob: 0.0 }
    }
}

/// `[link]`: setpoint streaming.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// Setpoints per second per drone.
    pub setpoint_rate_hz: f64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self { setpoint_rate_hz: 50.0 }
    }
}

/// `[mission]`: when a flight is done.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionConfig {
    /// Give up after this long (s).
    pub max_time_s: f64,
    /// A drone has arrived within this distance of its goal (m) ...
    pub goal_tol_m: f64,
    /// ... and below this speed (m/s).
    pub goal_vel_tol_mps: f64,
    /// All drones must stay arrived this long before the flight ends (s).
    pub settle_s: f64,
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self { max_time_s: 30.0, goal_tol_m: 0.05, goal_vel_tol_mps: 0.05, settle_s: 1.0 }
    }
}

/// `[mocap]` (or `mocap = { ... }`): the motion-capture system.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MocapConfig {
    /// Which system: `sitl` (in-process), `natnet` (OptiTrack Motive), `qualisys` (QTM RT), `vrpn`.
    pub kind: MocapKind,
    /// The mocap server: `IP` or `IP:PORT` (default ports: NatNet 1510, Qualisys 22223, VRPN
    /// 3883). In `skein sim`, a `natnet` server on a loopback address is emulated by SITL.
    pub server: Option<String>,
    /// Local interface to receive on (NatNet), default `0.0.0.0`.
    pub local: Option<String>,
    /// NatNet: receive frames by multicast (Motive's default) instead of unicast.
    pub multicast: bool,
    /// Which axis of the mocap system points up (default: `y` for NatNet, Motive's default; `z`
    /// otherwise).
    pub up: Option<skein_mocap::UpAxis>,
    /// VRPN tracker names to subscribe to (default: every drone's rigid body).
    pub trackers: Option<Vec<String>>,
    /// Frame rate (Hz): sets the SITL system, and the tracker's gains.
    pub rate_hz: f64,
    /// Position noise, standard deviation (m): applied by SITL, assumed by the tracker.
    pub noise_m: f64,
}

/// Kinds of mocap systems.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MocapKind {
    /// Poses from the in-process SITL plant.
    Sitl,
    /// OptiTrack Motive's NatNet (UDP).
    Natnet,
    /// Qualisys Track Manager's real-time protocol (TCP).
    Qualisys,
    /// A VRPN server's trackers (TCP).
    Vrpn,
}

impl Default for MocapConfig {
    fn default() -> Self {
        Self {
            kind: MocapKind::Sitl,
            server: None,
            local: None,
            multicast: false,
            up: None,
            trackers: None,
            rate_hz: 100.0,
            noise_m: 0.0005,
        }
    }
}

impl MocapConfig {
    /// The up axis in effect.
    pub fn up_axis(&self) -> skein_mocap::UpAxis {
        self.up.unwrap_or(if self.kind == MocapKind::Natnet { skein_mocap::UpAxis::Y } else { skein_mocap::UpAxis::Z })
    }

    /// The server's address, with the system's default port when none is given.
    pub fn server_addr(&self) -> Result<std::net::SocketAddr, String> {
        let port = match self.kind {
            MocapKind::Sitl => return Err("the sitl mocap has no server".into()),
            MocapKind::Natnet => 1510,
            MocapKind::Qualisys => 22223,
            MocapKind::Vrpn => 3883,
        };
        let s = self.server.as_deref().ok_or("needs `server = \"IP\"` (or \"IP:PORT\")")?;
        let s = s.strip_prefix("localhost").map_or(s.to_string(), |rest| format!("127.0.0.1{rest}"));
        if let Ok(a) = s.parse::<std::net::SocketAddr>() {
            return Ok(a);
        }
        s.parse::<std::net::IpAddr>()
            .map(|ip| std::net::SocketAddr::new(ip, port))
            .map_err(|_| format!("`{s}` is not IP or IP:PORT"))
    }

    /// The local interface to receive on.
    pub fn local_ip(&self) -> Result<std::net::IpAddr, String> {
        let s = self.local.as_deref().unwrap_or("0.0.0.0");
        s.parse().map_err(|_| format!("`{s}` is not an IP address"))
    }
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
        let sections: [(&str, toml::Table); 6] = [
            ("mpc", toml::Table::try_from(&self.mpc).map_err(e)?),
            ("bus", toml::Table::try_from(self.bus).map_err(e)?),
            ("link", toml::Table::try_from(self.link).map_err(e)?),
            ("mission", toml::Table::try_from(self.mission).map_err(e)?),
            ("mocap", toml::Table::try_from(&self.mocap).map_err(e)?),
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
    raw.sitl.validate().map_err(|(f, why)| (format!("sitl.{f}"), why))?;
    let drones = validate_drones(&raw.drones, &mpc, template)?;
    for (k, f) in raw.sitl.mocap_faults.iter().enumerate() {
        if let Some(b) = f.bodies().into_iter().find(|b| !drones.iter().any(|d| d.rigid_body.as_ref() == *b)) {
            return Err((format!("sitl.mocap_faults[{k}]"), format!("no drone has rigid body `{b}`")));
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
mod tests {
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
        assert_eq!(
            FlightConfig { source_toml: String::new(), ..again },
            FlightConfig { source_toml: String::new(), ..g }
        );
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
}
