//! The flight log observer: everything a flight does, into one MCAP file (see `docs/logs.md`).

use std::{collections::BTreeMap, path::Path, sync::Arc};

use skein_log::{
    LogError, LogWriter, SchemaId,
    foxglove::{
        Color, Duration, FrameTransform, LinePrimitive, Log, Pose, PoseInFrame, Quaternion, SceneEntity, SceneUpdate,
        SpherePrimitive, Time, Vector3,
    },
    records::{
        BodyMocapEntry, ConstraintRecord, DroneRound, EndRecord, FormationEndRecord, LinkStatsEntry, LinkStatsRecord,
        MocapStatsRecord, PlanRef, RoundRecord, SetpointEntry, SetpointsRecord, SharedPlan, StartRecord, StateRecord,
        SupervisorEntry, SupervisorRecord, TelemetryRecord, TruthRecord,
    },
    topics,
};
use skein_metrics::Summary;
use skein_mpc::{FallbackAction, Outcome, Plan};
use skein_sitl::{Sitl, TruthSample};
use skein_types::{Setpoint, State, Vec3};

use crate::{
    config::FlightConfig,
    live::LiveServer,
    observer::{DroneRoundView, EventLevel, FlightObserver, RoundView},
    swarm::FlightReport,
};

/// How much of a flight a log keeps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum LogDetail {
    /// Everything: in SITL the plant's ground truth, the Foxglove scene every round.
    #[default]
    Full,
    /// What `skein report` and `skein replay` need, for large swarms: no SITL ground truth
    /// (a lab flight has none either), the scene every [`LEAN_SCENE_EVERY_ROUNDS`]th round.
    Lean,
}

/// A lean log draws the scene once in this many rounds.
pub const LEAN_SCENE_EVERY_ROUNDS: u64 = 5;

impl LogDetail {
    /// Whether a SITL flight's ground truth goes in.
    pub fn keeps_truth(self) -> bool {
        self == Self::Full
    }

    /// The scene is drawn in rounds divisible by this.
    pub fn scene_every_rounds(self) -> u64 {
        match self {
            Self::Full => 1,
            Self::Lean => LEAN_SCENE_EVERY_ROUNDS,
        }
    }
}

/// Records a flight as it flies: into an MCAP file, to a live Foxglove view, or both.
pub struct FlightLog {
    file: Option<LogWriter>,
    live: Option<LiveServer>,
    names: Vec<String>,
    goals: Vec<Vec3>,
    r_min_m: f64,
    z_scale: f64,
    sitl: Option<Sitl>,
    truth: Vec<TruthSample>,
    error_reported: bool,
    config: (String, String, u64),
    /// A formation flight's formation config.
    formation: Option<Box<crate::formation_sim::FormationConfig>>,
    detail: LogDetail,
}

/// The config metadata key holding a formation flight's formation config (effective TOML).
pub const FORMATION_TOML_KEY: &str = "formation_toml";
/// The config metadata key holding its name.
pub const FORMATION_NAME_KEY: &str = "formation_name";

impl FlightLog {
    /// A recorder for a flight of `cfg` with noise seed `seed`, writing nowhere yet.
    pub fn new(cfg: &FlightConfig, seed: u64) -> Self {
        Self {
            file: None,
            live: None,
            names: cfg.drones.iter().map(|d| d.name.clone()).collect(),
            goals: cfg.drones.iter().map(|d| d.goal_world).collect(),
            r_min_m: cfg.mpc.r_min_m,
            z_scale: cfg.mpc.z_scale,
            sitl: None,
            truth: Vec::new(),
            error_reported: false,
            config: (cfg.name.clone(), cfg.source_toml.clone(), seed),
            formation: cfg.formation.clone(),
            detail: LogDetail::Full,
        }
    }

    /// Keep `detail` of the flight (call it before [`Self::with_truth`]: a lean log marks the
    /// flight as SITL but records no ground truth).
    pub fn with_detail(mut self, detail: LogDetail) -> Self {
        self.detail = detail;
        self
    }

    /// Also write an MCAP file at `path`, starting with the config and the software version
    /// as metadata records (with `flight`: `sitl` if [`Self::with_truth`] came first, else
    /// `real`).
    pub fn with_file(mut self, path: &Path) -> Result<Self, LogError> {
        let mut w = LogWriter::create(path)?;
        let (name, toml, seed) = self.config.clone();
        let mut config = BTreeMap::from([("name".to_string(), name), ("toml".to_string(), toml)]);
        if let Some(f) = &self.formation {
            // The formation itself, read back by `skein report` (`LoggedFlight::formation`).
            let formation = f.effective_toml().map_err(|e| LogError::Encode("formation config".into(), e))?;
            config.insert(FORMATION_TOML_KEY.into(), formation);
            config.insert(FORMATION_NAME_KEY.into(), f.name.clone());
        }
        w.metadata(topics::META_CONFIG, config);
        w.metadata(
            topics::META_SOFTWARE,
            BTreeMap::from([
                ("skein".to_string(), env!("CARGO_PKG_VERSION").to_string()),
                ("seed".to_string(), seed.to_string()),
                ("flight".to_string(), if self.sitl.is_some() { "sitl" } else { "real" }.to_string()),
                ("detail".to_string(), if self.detail.keeps_truth() { "full" } else { "lean" }.to_string()),
            ]),
        );
        self.file = Some(w);
        Ok(self)
    }

    /// Also serve the flight live (`skein sim --live`).
    pub fn with_live(mut self, live: LiveServer) -> Self {
        self.live = Some(live);
        self
    }

    /// Also log the SITL plant's ground truth at every physics step (`/sitl/truth`), unless
    /// the log is lean.
    pub fn with_truth(mut self, sitl: Sitl) -> Self {
        if self.detail.keeps_truth() {
            sitl.world().record_truth();
        }
        self.sitl = Some(sitl);
        self
    }

    /// Write how the flight ended and close the file; returns the number of messages written
    /// to it (0 without a file).
    pub fn finish(mut self, summary: &Summary, report: &FlightReport) -> Result<u64, LogError> {
        self.drain_truth();
        let end = EndRecord {
            timestamp: Time::from_ns(report.t_end_ns),
            t_ns: report.t_end_ns,
            completed: report.completed,
            mission_start_ns: report.mission_start_ns,
            mission_end_ns: report.mission_end_ns,
            summary: summary.clone(),
        };
        self.emit(topics::END, SchemaId::End, report.t_end_ns, &end);
        if let (Some(f), Some(fr)) = (self.formation.as_deref(), report.formation.as_ref()) {
            let summary = crate::formation_station::summary(f, &fr.records, fr.messages, summary.wall_time_s);
            let end = FormationEndRecord { timestamp: Time::from_ns(report.t_end_ns), t_ns: report.t_end_ns, summary };
            self.emit(topics::FORMATION_SUMMARY, SchemaId::FormationSummary, report.t_end_ns, &end);
        }
        self.file.take().map_or(Ok(0), LogWriter::finish)
    }

    /// Encode `msg` once and hand it to the file and the live view.
    fn emit<T: serde::Serialize>(&mut self, topic: &str, schema: SchemaId, t_ns: u64, msg: &T) {
        let Ok(data) = serde_json::to_vec(msg) else {
            tracing::warn!(topic, "record could not be encoded");
            return;
        };
        if let Some(f) = self.file.as_mut() {
            f.write_json(topic, schema, t_ns, &data);
        }
        if let Some(l) = self.live.as_mut() {
            l.publish(topic, schema, t_ns, &data);
        }
    }

    fn drain_truth(&mut self) {
        let Some(sitl) = self.sitl.as_ref() else { return };
        sitl.world().drain_truth(&mut self.truth);
        for s in std::mem::take(&mut self.truth) {
            let rec = TruthRecord {
                timestamp: Time::from_ns(s.t_ns),
                t_ns: s.t_ns,
                pos: s.pos_world.iter().map(|p| [p.x, p.y, p.z]).collect(),
                vel: s.vel_world.iter().map(|v| [v.x, v.y, v.z]).collect(),
                motors_on: s.motors_on,
            };
            self.emit(topics::TRUTH, SchemaId::Truth, s.t_ns, &rec);
        }
    }

    fn check(&mut self) {
        let Some(f) = self.file.as_ref() else { return };
        if let (Some(e), false) = (f.error(), self.error_reported) {
            tracing::error!(path = %f.path().display(), error = %e, "flight log stopped; the flight goes on");
            self.error_reported = true;
        }
    }

    fn scene(&self, t_ns: u64, drones: &[DroneRoundView<'_>]) -> SceneUpdate {
        let entities = drones
            .iter()
            .map(|d| {
                let i = d.drone;
                let plan_pts = (0..=20).map(|k| d.plan.sample_local(k as f64 * 0.05).pos_world.into()).collect();
                let mut lines = vec![line(0, plan_pts, BLUE, 0.01)];
                let links: Vec<Vector3> = d
                    .constraints
                    .iter()
                    .filter_map(|c| drones.iter().find(|n| n.drone == c.neighbour.0 as usize))
                    .flat_map(|n| [d.measured.pos_world.into(), n.measured.pos_world.into()])
                    .collect();
                if !links.is_empty() {
                    lines.push(line(2, links, RED, 0.005));
                }
                let p = d.measured.pos_world;
                let r = self.r_min_m;
                SceneEntity {
                    timestamp: Time::from_ns(t_ns),
                    frame_id: "world".into(),
                    id: self.names[i].clone(),
                    lifetime: Duration { sec: 0, nsec: 0 },
                    frame_locked: false,
                    metadata: vec![],
                    arrows: vec![],
                    cubes: vec![],
                    spheres: vec![
                        sphere(p, Vector3 { x: 2.0 * r, y: 2.0 * r, z: 2.0 * r * self.z_scale }, SAFETY),
                        sphere(self.goals[i], Vector3 { x: 0.06, y: 0.06, z: 0.06 }, GREEN),
                    ],
                    cylinders: vec![],
                    lines,
                    triangles: vec![],
                    texts: vec![],
                    models: vec![],
                }
            })
            .collect();
        SceneUpdate { deletions: vec![], entities }
    }
}

const BLUE: Color = Color { r: 0.2, g: 0.5, b: 1.0, a: 1.0 };
const RED: Color = Color { r: 1.0, g: 0.2, b: 0.2, a: 1.0 };
const GREEN: Color = Color { r: 0.2, g: 0.9, b: 0.3, a: 0.9 };
const SAFETY: Color = Color { r: 1.0, g: 0.6, b: 0.1, a: 0.15 };

fn pose_at(p: Vec3) -> Pose {
    Pose { position: p.into(), orientation: Quaternion::IDENTITY }
}

fn sphere(p: Vec3, size: Vector3, color: Color) -> SpherePrimitive {
    SpherePrimitive { pose: pose_at(p), size, color }
}

fn line(kind: u8, points: Vec<Vector3>, color: Color, thickness: f64) -> LinePrimitive {
    let pose = pose_at(Vec3::zeros());
    LinePrimitive { kind, pose, thickness, scale_invariant: false, points, color, colors: vec![], indices: vec![] }
}

fn state(s: &State) -> StateRecord {
    StateRecord { pos: s.pos_world.into(), vel: s.vel_world.into() }
}

/// The outcome as logged: `optimal`, `reduced_accuracy`, `keep_previous:<status>`, `brake:<status>`.
pub fn outcome_name(o: Outcome) -> String {
    match o {
        Outcome::Optimal => "optimal".into(),
        Outcome::ReducedAccuracy => "reduced_accuracy".into(),
        Outcome::Fallback { status, action: FallbackAction::KeepPrevious } => format!("keep_previous:{status:?}"),
        Outcome::Fallback { status, action: FallbackAction::Brake } => format!("brake:{status:?}"),
    }
}

impl FlightObserver for FlightLog {
    fn on_goal(&mut self, t_ns: u64, drone: usize, goal_world: Option<Vec3>) {
        let rec = skein_log::assignment::GoalRecord {
            timestamp: Time::from_ns(t_ns),
            t_ns,
            drone: drone as u32,
            name: self.names.get(drone).cloned().unwrap_or_default(),
            goal: goal_world.map(Into::into),
        };
        self.emit(topics::ASSIGNMENT, SchemaId::Goal, t_ns, &rec);
    }

    fn on_start(&mut self, t0_ns: u64, hold_plans: &[Arc<Plan>]) {
        let rec = StartRecord {
            timestamp: Time::from_ns(t0_ns),
            t0_ns,
            plans: hold_plans.iter().map(|p| p.as_ref().clone()).collect(),
        };
        self.emit(topics::START, SchemaId::Start, t0_ns, &rec);
        self.check();
    }

    fn on_round(&mut self, view: &RoundView<'_>) {
        let RoundView { round, t_ns, drones, links, mocap, .. } = *view;
        let ts = Time::from_ns(t_ns);
        let shared = |v: &[(usize, Arc<Plan>)]| {
            v.iter().map(|(i, p)| SharedPlan { drone: *i as u32, plan: p.as_ref().clone() }).collect()
        };
        let rec = RoundRecord {
            timestamp: ts,
            t_ns,
            round,
            shared: shared(view.shared),
            seeds: shared(view.seeds),
            drones: drones
                .iter()
                .map(|d| DroneRound {
                    drone: d.drone as u32,
                    measured: state(&d.measured),
                    inbox: d
                        .inbox
                        .iter()
                        .map(|(id, p)| PlanRef {
                            drone: id.0,
                            t0_ns: p.t0_ns,
                            sent_round: p.proposals().map(|q| q.sent_round),
                        })
                        .collect(),
                    plan: d.plan.clone(),
                    outcome: outcome_name(d.outcome),
                    step_us: d.step_us,
                    constraints: d
                        .constraints
                        .iter()
                        .map(|c| ConstraintRecord {
                            neighbour: c.neighbour.0,
                            predicted_min_m: c.predicted_min_m,
                            slack_m: c.slack_m,
                            far_slack_m: c.far_slack_m,
                        })
                        .collect(),
                })
                .collect(),
        };
        self.emit(topics::ROUNDS, SchemaId::Round, t_ns, &rec);
        if round.is_multiple_of(self.detail.scene_every_rounds()) {
            let scene = self.scene(t_ns, drones);
            self.emit(topics::SCENE, SchemaId::SceneUpdate, t_ns, &scene);
        }
        let links = LinkStatsRecord {
            timestamp: ts,
            links: links
                .iter()
                .enumerate()
                .map(|(i, l)| LinkStatsEntry {
                    drone: i as u32,
                    sent: l.sent,
                    acked: l.acked,
                    lost: l.lost,
                    received: l.received,
                    rejected: l.rejected,
                    rtt_us: l.rtt_us,
                })
                .collect(),
        };
        self.emit(topics::LINK_STATS, SchemaId::LinkStats, t_ns, &links);
        let bodies = mocap
            .bodies
            .iter()
            .zip(&self.names)
            .map(|(b, name)| BodyMocapEntry {
                drone: name.clone(),
                accepted: b.counters.accepted,
                rejected: b.counters.rejected,
                dropouts: b.counters.dropouts,
                swaps: b.counters.swaps,
                rate_hz: b.rate_hz,
                latency_ms: b.latency_ms,
            })
            .collect();
        let m = MocapStatsRecord { timestamp: ts, frames: mocap.frames, rejected: mocap.rejected, bodies };
        self.emit(topics::MOCAP_STATS, SchemaId::MocapStats, t_ns, &m);
        let sup = SupervisorRecord {
            timestamp: ts,
            t_ns,
            drones: view
                .supervisors
                .iter()
                .zip(&self.names)
                .map(|(s, name)| SupervisorEntry {
                    drone: name.clone(),
                    state: s.state.as_str().into(),
                    reason: s.reason.as_str().into(),
                    since_ns: s.since_ns,
                    mocap_age_s: s.mocap_age_s.filter(|a| a.is_finite()),
                    link_silent_s: s.link_silent_s,
                    battery_v: s.battery.map(|b| b.0).filter(|v| v.is_finite()),
                    battery: format!("{:?}", s.battery_level).to_lowercase(),
                })
                .collect(),
        };
        self.emit(topics::SUPERVISOR, SchemaId::Supervisor, t_ns, &sup);
        self.check();
    }

    fn on_tick(&mut self, t_ns: u64, setpoints: &[Option<Setpoint>], estimates: &[Option<State>]) {
        self.drain_truth();
        let ts = Time::from_ns(t_ns);
        let drones = setpoints
            .iter()
            .enumerate()
            .filter_map(|(i, sp)| sp.map(|sp| (i, sp)))
            .map(|(i, sp)| SetpointEntry {
                drone: i as u32,
                pos: sp.pos_world().into(),
                vel: sp.vel_world().into(),
                acc: sp.acc_world().into(),
                yaw: sp.yaw_rad(),
            })
            .collect();
        self.emit(topics::SETPOINTS, SchemaId::Setpoints, t_ns, &SetpointsRecord { timestamp: ts, t_ns, drones });
        let all: Option<Vec<State>> = estimates.iter().copied().collect();
        if let Some(all) = all {
            let pos = all.iter().map(|s| s.pos_world.into()).collect();
            let vel = all.iter().map(|s| s.vel_world.into()).collect();
            self.emit(
                topics::ESTIMATES,
                SchemaId::Estimates,
                t_ns,
                &TruthRecord { timestamp: ts, t_ns, pos, vel, motors_on: Vec::new() },
            );
        }
        for (i, est) in estimates.iter().enumerate() {
            let Some(est) = est else { continue };
            let name = self.names[i].clone();
            let tf = FrameTransform {
                timestamp: ts,
                parent_frame_id: "world".into(),
                child_frame_id: name.clone(),
                translation: est.pos_world.into(),
                rotation: Quaternion::IDENTITY,
            };
            self.emit(topics::TF, SchemaId::FrameTransform, t_ns, &tf);
            let pose = PoseInFrame { timestamp: ts, frame_id: "world".into(), pose: pose_at(est.pos_world) };
            self.emit(&topics::pose(&name), SchemaId::PoseInFrame, t_ns, &pose);
        }
        self.check();
    }

    fn on_telemetry(&mut self, drone: usize, telemetry: &skein_link::Telemetry) {
        use skein_link::Telemetry as T;
        let Some(name) = self.names.get(drone).cloned() else { return };
        let (kind, t_ns, rec) = match *telemetry {
            T::Battery { t_ns, volts, remaining_pct } => {
                ("battery", t_ns, TelemetryRecord { volts: Some(volts), remaining_pct, ..TelemetryRecord::default() })
            }
            T::LinkQuality { t_ns, quality_pct, rssi_dbm } => {
                ("link_quality", t_ns, TelemetryRecord { quality_pct, rssi_dbm, ..TelemetryRecord::default() })
            }
            T::Status { t_ns, armed, landed } => {
                ("status", t_ns, TelemetryRecord { armed, landed, ..TelemetryRecord::default() })
            }
            T::State { t_ns, state } => {
                let rec = TelemetryRecord {
                    pos: Some(state.pos_world.into()),
                    vel: Some(state.vel_world.into()),
                    ..TelemetryRecord::default()
                };
                ("onboard", t_ns, rec)
            }
            // Texts and modes are events (`/events`), with the drone as their source.
            T::Text { .. } | T::Mode { .. } => return,
        };
        let rec = TelemetryRecord { timestamp: Time::from_ns(t_ns), t_ns, ..rec };
        self.emit(&topics::telemetry(&name, kind), SchemaId::Telemetry, t_ns, &rec);
    }

    fn on_event(&mut self, t_ns: u64, level: EventLevel, source: &str, message: &str) {
        let level = match level {
            EventLevel::Info => 2,
            EventLevel::Warning => 3,
            EventLevel::Error => 4,
        };
        let log = Log {
            timestamp: Time::from_ns(t_ns),
            level,
            message: message.into(),
            name: source.into(),
            file: String::new(),
            line: 0,
        };
        self.emit(topics::EVENTS, SchemaId::Log, t_ns, &log);
    }

    fn on_formation(&mut self, records: &crate::formation_log::FormationRecords) {
        let (Some(r), Some(st), Some(step), Some(cmd)) =
            (records.references.last(), records.states.last(), records.steps.last(), records.commands.last())
        else {
            return;
        };
        let t = step.t_ns;
        self.emit(topics::FORMATION_REFERENCE, SchemaId::FormationReference, t, r);
        self.emit(topics::FORMATION_STATE, SchemaId::FormationState, t, st);
        self.emit(topics::FORMATION, SchemaId::FormationStep, t, step);
        self.emit(topics::FORMATION_COMMANDS, SchemaId::FormationCommands, t, cmd);
    }

    fn on_end(&mut self, _report: &FlightReport) {
        self.drain_truth();
        self.check();
    }
}
