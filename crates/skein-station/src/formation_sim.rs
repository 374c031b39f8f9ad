//! Formation flights in SITL: `skein sim configs/formation/<controller>.toml`.
//!
//! A formation config (`mode = "formation"`, [`FormationFlightSpec`]) is read here, its
//! `scenario_file` resolved against the config's directory, every part checked with errors
//! naming file and key, and flown by skein-formation's closed loop: one leader and `M`
//! followers, each the 6-DoF rigid body under its own MPC, their messages over eq. 4.6
//! channels. The run is pure and deterministic for a seed; its trace is then written as an MCAP
//! log ([`crate::formation_log`], `docs/formation.md`).

use std::{
    path::{Path, PathBuf},
    time::Instant,
};

use skein_formation::{
    Channel, ControllerKind, FlightSpecError, Formation, FormationFlightSpec, PredictionModel, PsoMpc, Scenario,
    ScenarioError, ScenarioSpec, Trajectory,
    closed_loop::{self, ClosedLoopConfig, ClosedLoopError, ClosedLoopResult},
};
use skein_log::{
    LogError, LogWriter,
    records::{FormationSummary, MessageCounters},
};

use crate::{
    config::{ConfigError, parse_toml},
    formation_log::{self, FormationRecords},
};

/// What a config file holds, told from its top-level keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConfigKind {
    /// A swarm flight ([`crate::FlightConfig`]); also anything that is not TOML or cannot be
    /// read, so that the swarm loader reports the problem.
    Swarm,
    /// A formation flight: a top-level `mode` key (swarm configs have none, so a misspelt mode
    /// is reported by the formation loader, naming `mode`).
    Formation,
    /// A formation scenario file (a `trajectory` table, no `mode`): what a formation config's
    /// `scenario_file` names.
    Scenario,
}

impl ConfigKind {
    /// The kind of config text.
    pub fn of_text(text: &str) -> Self {
        match toml::from_str::<toml::Table>(text) {
            Ok(t) if t.contains_key("mode") => Self::Formation,
            Ok(t) if t.get("trajectory").is_some_and(toml::Value::is_table) => Self::Scenario,
            _ => Self::Swarm,
        }
    }

    /// The kind of a config file ([`ConfigKind::Swarm`] if it cannot be read).
    pub fn of_file(path: &Path) -> Self {
        std::fs::read_to_string(path).map_or(Self::Swarm, |t| Self::of_text(&t))
    }
}

/// Most steps a formation flight may have (an hour at 0.05 s is 72,000).
pub const MAX_STEPS: usize = 200_000;

/// True if the file at `path` is a formation config.
pub fn is_formation_config(path: &Path) -> bool {
    ConfigKind::of_file(path) == ConfigKind::Formation
}

/// Read and validate a scenario file on its own (`skein validate` of `configs/formation/scenario-*.toml`).
pub fn load_scenario(path: &Path) -> Result<(ScenarioSpec, Scenario), ConfigError> {
    let file = path.display().to_string();
    let err = |key: &str, reason: String| ConfigError::new(&file, key, reason);
    let text = std::fs::read_to_string(path).map_err(|e| err("", format!("cannot read: {e}")))?;
    let spec: ScenarioSpec = parse_toml(&text, &file)?;
    if !(spec.dt_s.is_finite() && spec.dt_s > 0.0) {
        return Err(err("dt_s", ScenarioError::TimeStep.to_string()));
    }
    Formation::from_spec(&spec.formation).map_err(|e| err("formation", e.to_string()))?;
    Trajectory::from_spec(&spec.trajectory).map_err(|e| err("trajectory", e.to_string()))?;
    let scenario = Scenario::from_spec(&spec).map_err(|e| err("", e.to_string()))?;
    Ok((spec, scenario))
}

/// A validated formation config, its scenario resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationConfig {
    /// Config name (file stem by default).
    pub name: String,
    /// The flight as written (callers may override fields, e.g. `seed` or `duration_s`).
    pub spec: FormationFlightSpec,
    /// The scenario: the inline `[scenario]`, or the contents of `scenario_file`.
    pub scenario: ScenarioSpec,
    /// The scenario file that was read, if any.
    pub scenario_path: Option<PathBuf>,
    /// The config text as written.
    pub source_toml: String,
    /// `[station]`: how the formation flies through the station (links, mocap, lifecycle,
    /// supervisor) when it does (`skein sim --transport`, `skein sitl`, `skein fly`), as a
    /// swarm config's sections ([`crate::formation_station`]); `None`: defaults.
    pub station: Option<toml::Table>,
}

impl FormationConfig {
    /// Read and validate a formation config file; `scenario_file` is relative to its directory.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let (file, text) = crate::config::read_text(path)?;
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "formation".into());
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::parse(&text, &file, dir, &stem)
    }

    /// Parse and validate config text; `file` names it in errors, `dir` is where
    /// `scenario_file` is looked for, `name` is the config's name.
    pub fn parse(text: &str, file: &str, dir: &Path, name: &str) -> Result<Self, ConfigError> {
        let err = |key: &str, reason: String| ConfigError::new(file, key, reason);
        let (spec, station) = split_station(text, file)?;
        spec.validate().map_err(|e| match e {
            FlightSpecError::Mode(m) => {
                err("mode", format!("expected \"formation\", got {m:?} (swarm configs have no `mode`)"))
            }
            FlightSpecError::Scenario => {
                err("scenario_file", "give exactly one of `scenario_file` and `[scenario]`".into())
            }
            FlightSpecError::Duration => err("duration_s", "must be positive and finite".into()),
        })?;
        let (scenario, scenario_path) = match (&spec.scenario, &spec.scenario_file) {
            (Some(s), _) => (s.clone(), None),
            (None, Some(f)) => {
                let path = dir.join(f);
                let text = std::fs::read_to_string(&path)
                    .map_err(|e| err("scenario_file", format!("cannot read scenario {}: {e}", path.display())))?;
                (parse_toml::<ScenarioSpec>(&text, &path.display().to_string())?, Some(path))
            }
            (None, None) => return Err(err("scenario_file", "missing (or give an inline `[scenario]`)".into())),
        };
        let cfg = Self { name: name.into(), spec, scenario, scenario_path, source_toml: text.into(), station };
        cfg.check(file)?;
        Ok(cfg)
    }

    /// Everything the closed loop would refuse, named by file and key.
    fn check(&self, file: &str) -> Result<(), ConfigError> {
        let at = |file: &str, key: &str, reason: String| ConfigError::new(file, key, reason);
        // Scenario problems are in the scenario file, or under `scenario.` inline.
        let (sfile, prefix) = match &self.scenario_path {
            Some(p) => (p.display().to_string(), ""),
            None => (file.to_string(), "scenario."),
        };
        let s = &self.scenario;
        if !(s.dt_s.is_finite() && (1e-3..=1.0).contains(&s.dt_s)) {
            let why = format!("{} (in [0.001, 1] s)", ScenarioError::TimeStep);
            return Err(at(&sfile, &format!("{prefix}dt_s"), why));
        }
        if self.spec.duration_s.is_some_and(|d| d > 3600.0) {
            return Err(at(file, "duration_s", "must be in (0, 3600] s".into()));
        }
        match &self.spec.formation {
            Some(f) => Formation::from_spec(f).map(drop).map_err(|e| at(file, "formation", e.to_string()))?,
            None => Formation::from_spec(&s.formation)
                .map(drop)
                .map_err(|e| at(&sfile, &format!("{prefix}formation"), e.to_string()))?,
        }
        Trajectory::from_spec(&s.trajectory).map_err(|e| at(&sfile, &format!("{prefix}trajectory"), e.to_string()))?;
        let model = PredictionModel::new(self.spec.model).map_err(|e| at(file, "model", e.to_string()))?;
        Channel::<()>::new(self.spec.channel, 0).map_err(|e| at(file, "channel", e.to_string()))?;
        let mut mpc = self.spec.mpc.clone();
        mpc.dt_s = s.dt_s;
        mpc.validate().map_err(|e| at(file, "mpc", e.to_string()))?;
        if self.spec.controller == ControllerKind::Pso {
            PsoMpc::leader(mpc, self.spec.pso, model, 0).map_err(|e| at(file, "pso", e.to_string()))?;
        }
        match self.steps() {
            Ok(n) if n <= MAX_STEPS => Ok(()),
            Ok(n) => Err(at(&sfile, &format!("{prefix}trajectory"), format!("{n} steps: at most {MAX_STEPS}"))),
            Err(e) => Err(at(&sfile, prefix.trim_end_matches('.'), e.to_string())),
        }
    }

    /// The formation flown: `[formation]` of the config if it has one, else the scenario's.
    pub fn formation_spec(&self) -> &skein_formation::FormationSpec {
        self.spec.formation.as_ref().unwrap_or(&self.scenario.formation)
    }

    /// Agent names: `leader`, then `f1`, `f2`, ... (agent `i` is follower `fi`).
    pub fn agent_names(&self) -> Vec<String> {
        let agents = self.formation_spec().slots_m.len() + 1;
        (0..agents).map(|i| if i == 0 { "leader".to_string() } else { format!("f{i}") }).collect()
    }

    /// The closed-loop experiment, recording every step.
    pub fn closed_loop(&self) -> Result<ClosedLoopConfig, ConfigError> {
        let mut cfg = self
            .spec
            .closed_loop(self.scenario.clone())
            .map_err(|e| ConfigError::new(&self.name, "", e.to_string()))?;
        cfg.record = true;
        Ok(cfg)
    }

    /// Steps the flight will simulate.
    pub fn steps(&self) -> Result<usize, ScenarioError> {
        let scenario = Scenario::from_spec(&self.scenario)?;
        Ok(match self.spec.duration_s {
            Some(d) => ((d / scenario.dt_s).ceil().max(0.0) as usize).min(scenario.steps()),
            None => scenario.steps(),
        })
    }

    /// This flight as one self-contained config text (the scenario inlined, overrides applied):
    /// what a log keeps, and what [`Self::parse`] reads back to the same flight.
    pub fn effective_toml(&self) -> Result<String, String> {
        let spec =
            FormationFlightSpec { scenario_file: None, scenario: Some(self.scenario.clone()), ..self.spec.clone() };
        let mut table = toml::Table::try_from(&spec).map_err(|e| e.to_string())?;
        if let Some(station) = &self.station {
            table.insert(STATION_KEY.into(), toml::Value::Table(station.clone()));
        }
        toml::to_string(&table).map_err(|e| e.to_string())
    }
}

/// The table of a formation config that says how it flies through the station.
pub const STATION_KEY: &str = "station";

/// The formation flight of config text, and its `[station]` table if it has one. Without one
/// the text is read as it is (errors with line and column); with one, the rest is read on its
/// own (errors name file and key).
fn split_station(text: &str, file: &str) -> Result<(FormationFlightSpec, Option<toml::Table>), ConfigError> {
    let mut table: toml::Table = match toml::from_str(text) {
        Ok(t) => t,
        Err(_) => return parse_toml(text, file).map(|spec| (spec, None)),
    };
    let station = match table.remove(STATION_KEY) {
        None => return parse_toml(text, file).map(|spec| (spec, None)),
        Some(toml::Value::Table(t)) => t,
        Some(_) => return Err(ConfigError::new(file, STATION_KEY, "must be a table ([station])")),
    };
    let rest = toml::to_string(&table).map_err(|e| ConfigError::new(file, "", e.to_string()))?;
    let spec = parse_toml(&rest, file).map_err(|e| ConfigError { line_col: None, ..e })?;
    Ok((spec, Some(station)))
}

/// Options of a formation flight.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FormationOptions {
    /// Write the flight log here.
    pub log: Option<PathBuf>,
}

/// What a formation flight produced.
#[derive(Debug, Clone)]
pub struct FormationOutcome {
    /// The summary (`skein sim` prints it; `skein report` recomputes it from the log).
    pub summary: FormationSummary,
    /// The closed loop's own result, trace included.
    pub result: ClosedLoopResult,
    /// The records the log holds, one per step and topic.
    pub records: FormationRecords,
    /// The flight log, if one was written: its path and message count, or why it failed.
    pub log: Option<(PathBuf, Result<u64, LogError>)>,
}

/// Errors of a formation flight.
#[derive(Debug, thiserror::Error)]
pub enum FormationError {
    /// The config is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The closed loop failed.
    #[error("closed loop")]
    Run(#[from] ClosedLoopError),
    /// The flight log could not be created.
    #[error("flight log")]
    Log(#[from] LogError),
}

/// Fly `cfg` (with its own seed and duration) and, with `options.log`, write its log. The log
/// file is created before the flight, so a bad path fails at once.
pub fn fly(cfg: &FormationConfig, options: &FormationOptions) -> Result<FormationOutcome, FormationError> {
    let cl = cfg.closed_loop()?;
    let scenario = Scenario::from_spec(&cl.scenario).map_err(ClosedLoopError::from)?;
    let mut writer = options.log.as_deref().map(LogWriter::create).transpose()?;
    if let Some(w) = writer.as_mut() {
        formation_log::begin(w, cfg)?;
    }
    let started = Instant::now();
    let result = closed_loop::run(&cl)?;
    let wall_time_s = started.elapsed().as_secs_f64();
    let records = FormationRecords::from_run(&cfg.agent_names(), &result);
    let m = result.messages;
    let messages = MessageCounters { sent: m.sent, dropped: m.dropped, delivered: m.delivered };
    let summary = formation_log::summarize(cfg, &records, messages, wall_time_s);
    let log = writer.map(|w| {
        let path = w.path().to_path_buf();
        (path, formation_log::write(w, &scenario, &records, &summary))
    });
    Ok(FormationOutcome { summary, result, records, log })
}
