//! Formation flight logs: a closed-loop trace as MCAP records (`docs/logs.md`, "Formation
//! flights"), read back, and the summary both `skein sim` and `skein report` compute from the
//! same records with the same code.

use std::{collections::BTreeMap, path::Path};

use serde_json::Value;
use skein_formation::{
    Scenario,
    closed_loop::ClosedLoopResult,
    metrics::{degradation_probability, overall_average_relative_error},
};
use skein_log::{
    LogError, LogReader, LogWriter, SchemaId,
    foxglove::{
        Color, Duration, FrameTransform, LinePrimitive, Pose, PoseInFrame, Quaternion, SceneEntity, SceneUpdate,
        SpherePrimitive, Time, Vector3,
    },
    records::{
        AgentCommandEntry, AgentStateEntry, FormationCommandsRecord, FormationEndRecord, FormationReferenceRecord,
        FormationStateRecord, FormationStepRecord, FormationSummary, MessageCounters, PairErrorEntry, PairSummary,
    },
    topics,
};
use skein_metrics::QpStats;
use skein_types::Vec3;

use crate::{
    formation_sim::FormationConfig,
    report::{Counts, FlightKind, LogContents, ReportError, config_metadata},
};

/// The `eps` of the summary's `P_ij(eps)` (eq. 4.4), m.
pub const DEGRADATION_EPS_M: f64 = 0.1;

/// A formation flight's per-step records, one of each per step `k`, in step order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FormationRecords {
    /// `/formation/reference`.
    pub references: Vec<FormationReferenceRecord>,
    /// `/formation/state`.
    pub states: Vec<FormationStateRecord>,
    /// `/formation`.
    pub steps: Vec<FormationStepRecord>,
    /// `/formation/commands`.
    pub commands: Vec<FormationCommandsRecord>,
}

/// Log time of a reference time (s): nanoseconds from the start of the flight.
fn t_ns(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e9).round() as u64
}

fn name_of(names: &[String], i: usize) -> String {
    names.get(i).cloned().unwrap_or_else(|| format!("agent{i}"))
}

impl FormationRecords {
    /// The records of a run made with `record = true`; `names` are the agents' names.
    pub fn from_run(names: &[String], result: &ClosedLoopResult) -> Self {
        let agents = names.len();
        let pairs = result.metrics.pairs();
        let mut out = Self::default();
        for (n, step) in result.trace.iter().enumerate() {
            let t_ns = t_ns(step.reference.t_s);
            let (timestamp, k) = (Time::from_ns(t_ns), step.k as u64);
            let r = &step.reference;
            out.references.push(FormationReferenceRecord {
                timestamp,
                t_ns,
                k,
                t_s: r.t_s,
                pos: r.pos_world.into(),
                vel: r.vel_world.into(),
                acc: r.acc_world.into(),
                heading_rad: r.heading_rad,
            });
            let agents_state = step
                .states
                .iter()
                .enumerate()
                .map(|(i, s)| AgentStateEntry {
                    name: name_of(names, i),
                    pos: s.pos_world.into(),
                    vel: s.vel_world.into(),
                    att_rad: s.att_rad.into(),
                    rate_body_rad_s: s.rate_body_rad_s.into(),
                })
                .collect();
            out.states.push(FormationStateRecord { timestamp, t_ns, k, agents: agents_state });
            let pair_errors = pairs
                .iter()
                .map(|&(i, j)| PairErrorEntry {
                    name: format!("{}-{}", name_of(names, i), name_of(names, j)),
                    i: i as u32,
                    j: j as u32,
                    // The metrics hold one e_ij per recorded step, as the trace holds one step.
                    e_m: result.metrics.pair_errors_m(i, j).and_then(|e| e.get(n)).copied().unwrap_or(0.0),
                })
                .collect();
            out.steps.push(FormationStepRecord { timestamp, t_ns, k, error: step.error, pairs: pair_errors });
            let commands = step
                .commands
                .iter()
                .enumerate()
                .map(|(i, c)| AgentCommandEntry {
                    name: name_of(names, i),
                    roll_ref_rad: c.roll_ref_rad,
                    pitch_ref_rad: c.pitch_ref_rad,
                    yaw_ref_rad: c.yaw_ref_rad,
                    thrust_n: c.thrust_n,
                    // Solve times are in step order, every agent in turn.
                    solve_us: result.solve_us.get(n * agents + i).copied().unwrap_or(0),
                })
                .collect();
            out.commands.push(FormationCommandsRecord { timestamp, t_ns, k, agents: commands });
        }
        out
    }

    /// The records of a log (everything readable, if it was cut short).
    pub fn read(log: &LogReader) -> Result<Self, LogError> {
        Ok(Self {
            references: log.decode_all(topics::FORMATION_REFERENCE)?,
            states: log.decode_all(topics::FORMATION_STATE)?,
            steps: log.decode_all(topics::FORMATION)?,
            commands: log.decode_all(topics::FORMATION_COMMANDS)?,
        })
    }
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn max(v: &[f64]) -> Option<f64> {
    v.iter().copied().reduce(f64::max)
}

/// The name serde gives a unit enum variant (`ekf`, ...).
fn serde_name<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default()
}

/// The summary of a formation flight from its records: `e` (eq. 4.1, by the function the
/// closed loop uses), the largest and last `e(k)`, per pair the mean and largest `e_ij(k)` and
/// `P_ij(0.1 m)`, the leader's distance from its reference, solve-time statistics. `messages`
/// and `wall_time_s` are not in the per-step records and are passed in.
pub fn summarize(
    cfg: &FormationConfig,
    records: &FormationRecords,
    messages: MessageCounters,
    wall_time_s: f64,
) -> FormationSummary {
    let e_k: Vec<f64> = records.steps.iter().map(|s| s.error).collect();
    let worst = e_k.iter().enumerate().reduce(|a, b| if b.1 > a.1 { b } else { a });
    let pairs = match records.steps.first() {
        None => Vec::new(),
        Some(first) => first
            .pairs
            .iter()
            .enumerate()
            .map(|(p, pair)| {
                let series: Vec<f64> = records.steps.iter().filter_map(|s| s.pairs.get(p)).map(|e| e.e_m).collect();
                PairSummary {
                    name: pair.name.clone(),
                    i: pair.i,
                    j: pair.j,
                    mean_e_m: mean(&series).unwrap_or(0.0),
                    max_e_m: max(&series).unwrap_or(0.0),
                    p_degraded: degradation_probability(&series, DEGRADATION_EPS_M).unwrap_or(0.0),
                }
            })
            .collect(),
    };
    let leader: Vec<f64> = records
        .states
        .iter()
        .zip(&records.references)
        .filter_map(|(s, r)| s.agents.first().map(|a| (Vec3::from(a.pos) - Vec3::from(r.pos)).norm()))
        .collect();
    let solve_us: Vec<f64> = records.commands.iter().flat_map(|c| c.agents.iter().map(|a| a.solve_us as f64)).collect();
    FormationSummary {
        mode: "formation".into(),
        name: cfg.name.clone(),
        controller: cfg.spec.controller.name().into(),
        feedback: serde_name(&cfg.spec.feedback),
        seed: cfg.spec.seed,
        channel: serde_json::to_value(cfg.spec.channel).unwrap_or(Value::Null),
        agents: cfg.agent_names(),
        steps: e_k.len(),
        sim_time_s: records.references.last().map_or(0.0, |r| r.t_s),
        overall_error: overall_average_relative_error(&e_k),
        max_step_error: worst.map(|(_, e)| *e),
        max_step_error_t_s: worst.and_then(|(n, _)| records.references.get(n)).map(|r| r.t_s),
        final_step_error: e_k.last().copied(),
        degradation_eps_m: DEGRADATION_EPS_M,
        pairs,
        leader_tracking_mean_m: mean(&leader),
        leader_tracking_max_m: max(&leader),
        solve: QpStats::from_samples(&solve_us),
        messages,
        wall_time_s,
    }
}

const GREEN: Color = Color { r: 0.2, g: 0.9, b: 0.3, a: 0.6 };
const BLUE: Color = Color { r: 0.2, g: 0.5, b: 1.0, a: 1.0 };
const GREY: Color = Color { r: 0.7, g: 0.7, b: 0.7, a: 0.8 };

fn entity(t_ns: u64, id: &str, spheres: Vec<SpherePrimitive>, lines: Vec<LinePrimitive>) -> SceneEntity {
    SceneEntity {
        timestamp: Time::from_ns(t_ns),
        frame_id: "world".into(),
        id: id.into(),
        lifetime: Duration { sec: 0, nsec: 0 },
        frame_locked: false,
        metadata: vec![],
        arrows: vec![],
        cubes: vec![],
        spheres,
        cylinders: vec![],
        lines,
        triangles: vec![],
        texts: vec![],
        models: vec![],
    }
}

fn line(kind: u8, points: Vec<Vector3>, color: Color, thickness: f64) -> LinePrimitive {
    let pose = Pose { position: Vector3 { x: 0.0, y: 0.0, z: 0.0 }, orientation: Quaternion::IDENTITY };
    LinePrimitive { kind, pose, thickness, scale_invariant: false, points, color, colors: vec![], indices: vec![] }
}

/// `/scene` at one step: every agent's desired position (green spheres) and the neighbour
/// links between the agents (grey lines); on the first step also the whole reference path.
fn scene(scenario: &Scenario, records: &FormationRecords, n: usize) -> SceneUpdate {
    let (Some(r), Some(st)) = (records.references.get(n), records.states.get(n)) else {
        return SceneUpdate { deletions: vec![], entities: vec![] };
    };
    let f = &scenario.formation;
    let desired = (0..f.agents())
        .map(|i| SpherePrimitive {
            pose: Pose {
                position: (Vec3::from(r.pos) + f.slot_world(i, r.heading_rad)).into(),
                orientation: Quaternion::IDENTITY,
            },
            size: Vector3 { x: 0.08, y: 0.08, z: 0.08 },
            color: GREEN,
        })
        .collect();
    let pos = |i: usize| st.agents.get(i).map(|a| Vector3 { x: a.pos[0], y: a.pos[1], z: a.pos[2] });
    let links: Vec<Vector3> = (1..f.agents())
        .flat_map(|i| f.neighbours(i).iter().map(move |&j| (i, j)))
        .filter_map(|(i, j)| Some([pos(i)?, pos(j)?]))
        .flatten()
        .collect();
    let mut entities = vec![entity(r.t_ns, "formation", desired, vec![line(2, links, GREY, 0.01)])];
    if n == 0 {
        let path = records.references.iter().map(|r| Vector3 { x: r.pos[0], y: r.pos[1], z: r.pos[2] }).collect();
        entities.push(entity(r.t_ns, "reference_path", vec![], vec![line(0, path, BLUE, 0.02)]));
    }
    SceneUpdate { deletions: vec![], entities }
}

fn entries(kv: &[(&str, String)]) -> BTreeMap<String, String> {
    kv.iter().map(|(k, v)| (k.to_string(), v.clone())).collect()
}

/// Start a formation flight's log: the `config` and `software` metadata records (written
/// before the flight, so the log of a flight that fails still says what it flew).
pub fn begin(w: &mut LogWriter, cfg: &FormationConfig) -> Result<(), LogError> {
    let toml = cfg.effective_toml().map_err(|e| LogError::Encode("config".into(), e))?;
    let scenario_file = cfg.scenario_path.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
    w.metadata(
        topics::META_CONFIG,
        entries(&[
            ("name", cfg.name.clone()),
            ("mode", "formation".into()),
            ("toml", toml),
            ("source_toml", cfg.source_toml.clone()),
            ("scenario_file", scenario_file),
        ]),
    );
    w.metadata(
        topics::META_SOFTWARE,
        entries(&[("skein", env!("CARGO_PKG_VERSION").into()), ("seed", cfg.spec.seed.to_string())]),
    );
    Ok(())
}

/// Write a formation flight into `w` (started by [`begin`]) and finish it; returns the number
/// of messages written. Per step: `/tf` (world -> every agent, with its attitude, and world ->
/// `reference`), `/drones/<name>/pose`, `/formation/reference`, `/formation/state`,
/// `/formation`, `/formation/commands`, `/scene`; then `/formation/summary` and the `formation`
/// metadata.
pub fn write(
    mut w: LogWriter,
    scenario: &Scenario,
    records: &FormationRecords,
    summary: &FormationSummary,
) -> Result<u64, LogError> {
    for (n, step) in records.steps.iter().enumerate() {
        let (Some(r), Some(st), Some(cmd)) =
            (records.references.get(n), records.states.get(n), records.commands.get(n))
        else {
            break;
        };
        let (t, ts) = (step.t_ns, step.timestamp);
        for a in &st.agents {
            let rotation = Quaternion::from_euler_zyx(a.att_rad[0], a.att_rad[1], a.att_rad[2]);
            let position = Vector3 { x: a.pos[0], y: a.pos[1], z: a.pos[2] };
            let tf = FrameTransform {
                timestamp: ts,
                parent_frame_id: "world".into(),
                child_frame_id: a.name.clone(),
                translation: position,
                rotation,
            };
            w.write(topics::TF, SchemaId::FrameTransform, t, &tf);
            let pose =
                PoseInFrame { timestamp: ts, frame_id: "world".into(), pose: Pose { position, orientation: rotation } };
            w.write(&topics::pose(&a.name), SchemaId::PoseInFrame, t, &pose);
        }
        let reference = FrameTransform {
            timestamp: ts,
            parent_frame_id: "world".into(),
            child_frame_id: "reference".into(),
            translation: Vector3 { x: r.pos[0], y: r.pos[1], z: r.pos[2] },
            rotation: Quaternion::from_euler_zyx(0.0, 0.0, r.heading_rad),
        };
        w.write(topics::TF, SchemaId::FrameTransform, t, &reference);
        w.write(topics::FORMATION_REFERENCE, SchemaId::FormationReference, t, r);
        w.write(topics::FORMATION_STATE, SchemaId::FormationState, t, st);
        w.write(topics::FORMATION, SchemaId::FormationStep, t, step);
        w.write(topics::FORMATION_COMMANDS, SchemaId::FormationCommands, t, cmd);
        w.write(topics::SCENE, SchemaId::SceneUpdate, t, &scene(scenario, records, n));
    }
    let t_end = records.steps.last().map_or(0, |s| s.t_ns);
    let end = FormationEndRecord { timestamp: Time::from_ns(t_end), t_ns: t_end, summary: summary.clone() };
    w.write(topics::FORMATION_SUMMARY, SchemaId::FormationSummary, t_end, &end);
    let overall = summary.overall_error.map(|e| e.to_string()).unwrap_or_default();
    w.metadata(
        topics::META_FORMATION,
        entries(&[
            ("controller", summary.controller.clone()),
            ("feedback", summary.feedback.clone()),
            ("seed", summary.seed.to_string()),
            ("channel", summary.channel.to_string()),
            ("steps", summary.steps.to_string()),
            ("overall_error", overall),
        ]),
    );
    w.finish()
}

/// True if `log` is a pure closed-loop formation flight's (its config metadata says
/// `mode = formation`). A formation flown through the station is a swarm flight's log that
/// also has the `/formation` topics ([`LoggedFormation::of_station_log`]).
pub fn is_formation_log(log: &LogReader) -> bool {
    let mode = log.metadata.get(topics::META_CONFIG).and_then(|m| m.get("mode"));
    mode.is_some_and(|m| m == "formation")
}

/// A formation flight log with its config.
#[derive(Debug, Clone)]
pub struct LoggedFormation {
    /// The flight, as the log keeps it (scenario inlined).
    pub cfg: FormationConfig,
    /// Its per-step records.
    pub records: FormationRecords,
    /// `/formation/summary`, absent if the log was cut short.
    pub end: Option<FormationEndRecord>,
    /// What the log holds.
    pub contents: LogContents,
    /// Flown through the station (a swarm log with `/formation` topics), not the pure loop.
    pub through_station: bool,
}

impl LoggedFormation {
    /// Read the config and records of a formation log (`path` names it in errors).
    pub fn from_log(log: &LogReader, path: &Path) -> Result<Self, ReportError> {
        let meta = config_metadata(log)?;
        let toml = meta.get("toml").map_or("", String::as_str);
        let name = meta.get("name").cloned().unwrap_or_else(|| "formation".into());
        let cfg = FormationConfig::parse(toml, &format!("{} (config)", path.display()), Path::new("."), &name)?;
        let end: Option<FormationEndRecord> =
            log.topic(topics::FORMATION_SUMMARY).next().map(|m| m.decode()).transpose()?;
        let records = FormationRecords::read(log)?;
        let steps = cfg.steps().ok();
        let dt_s = cfg.scenario.dt_s;
        let counts = Counts {
            kind: FlightKind::Formation,
            mission_s: steps.map_or(0.0, |n| n as f64 * dt_s),
            rounds: records.steps.len(),
            planned_rounds: steps,
            samples: records.states.len(),
            end_ns: end.as_ref().map(|e| e.t_ns),
        };
        Ok(Self { contents: LogContents::new(log, counts), cfg, records, end, through_station: false })
    }

    /// The formation of a swarm log flown through the station (`None` if it is not one): its
    /// formation config from the config metadata, its `/formation` records.
    pub fn of_station_log(log: &LogReader, path: &Path) -> Result<Option<Self>, ReportError> {
        let meta = config_metadata(log)?;
        let Some(toml) = meta.get(crate::flightlog::FORMATION_TOML_KEY) else { return Ok(None) };
        let name = meta.get(crate::flightlog::FORMATION_NAME_KEY).cloned().unwrap_or_else(|| "formation".into());
        let cfg =
            FormationConfig::parse(toml, &format!("{} (formation config)", path.display()), Path::new("."), &name)?;
        let end: Option<FormationEndRecord> =
            log.topic(topics::FORMATION_SUMMARY).next().map(|m| m.decode()).transpose()?;
        let records = FormationRecords::read(log)?;
        let steps = cfg.steps().ok();
        let counts = Counts {
            kind: FlightKind::Formation,
            mission_s: steps.map_or(0.0, |n| n as f64 * cfg.scenario.dt_s),
            rounds: records.steps.len(),
            planned_rounds: steps,
            samples: records.states.len(),
            end_ns: end.as_ref().map(|e| e.t_ns),
        };
        Ok(Some(Self { contents: LogContents::new(log, counts), cfg, records, end, through_station: true }))
    }

    /// The summary, recomputed from the records with [`summarize`]; messages and wall time
    /// from `/formation/summary` (zero if the log was cut short before it).
    pub fn summary(&self) -> FormationSummary {
        let (messages, wall) = self
            .end
            .as_ref()
            .map_or((MessageCounters::default(), 0.0), |e| (e.summary.messages, e.summary.wall_time_s));
        if self.through_station {
            crate::formation_station::summary(&self.cfg, &self.records, messages, wall)
        } else {
            summarize(&self.cfg, &self.records, messages, wall)
        }
    }
}
