//! Topic names of a skein flight log.

/// `skein.Round`: every round's inputs and plans.
pub const ROUNDS: &str = "/rounds";
/// `skein.Start`: the initial hold plans.
pub const START: &str = "/start";
/// `skein.Truth`: SITL ground truth at every physics step.
pub const TRUTH: &str = "/sitl/truth";
/// `skein.Setpoints`: streamed setpoints.
pub const SETPOINTS: &str = "/setpoints";
/// `skein.Estimates` (same fields as `skein.Truth`): the station's estimates at every link tick.
pub const ESTIMATES: &str = "/estimates";
/// `foxglove.FrameTransform`: world -> each drone (estimate).
pub const TF: &str = "/tf";
/// `foxglove.SceneUpdate`: plans, goals, safety spheres, active constraints.
pub const SCENE: &str = "/scene";
/// `skein.LinkStats`.
pub const LINK_STATS: &str = "/link_stats";
/// `skein.MocapStats`.
pub const MOCAP_STATS: &str = "/mocap_stats";
/// `skein.Supervisor`: every drone's supervisor state at each round.
pub const SUPERVISOR: &str = "/supervisor";
/// `skein.Goal`: goals given out again in flight.
pub const ASSIGNMENT: &str = "/assignment";
/// `skein.Qp`: recorded controller QPs (`skein bench qp --record`).
pub const QP: &str = "/qp";
/// `foxglove.Log`: supervisor transitions and other events.
pub const EVENTS: &str = "/events";
/// `skein.End`.
pub const END: &str = "/end";

/// `skein.FormationStep`: a formation flight's eq. 4.2 `e(k)` and eq. 4.3 `e_ij(k)`, every step.
pub const FORMATION: &str = "/formation";
/// `skein.FormationReference`: the leader's reference at every step of a formation flight.
pub const FORMATION_REFERENCE: &str = "/formation/reference";
/// `skein.FormationState`: the true 6-DoF state of every agent at every step.
pub const FORMATION_STATE: &str = "/formation/state";
/// `skein.FormationCommands`: every agent's attitude command and solve time at every step.
pub const FORMATION_COMMANDS: &str = "/formation/commands";
/// `skein.FormationSummary`: how a formation flight ended, with the summary `skein sim` printed.
pub const FORMATION_SUMMARY: &str = "/formation/summary";

/// `foxglove.PoseInFrame` of a drone's estimated pose.
pub fn pose(drone: &str) -> String {
    format!("/drones/{drone}/pose")
}

/// `skein.Telemetry` of one kind from one drone: `battery`, `link_quality`, `status` (armed,
/// landed) or `onboard` (its own estimate).
pub fn telemetry(drone: &str, kind: &str) -> String {
    format!("/drones/{drone}/{kind}")
}

/// Metadata record holding the flight config (`toml`, `name`, `path`).
pub const META_CONFIG: &str = "config";
/// Metadata record holding the software version and the seed.
pub const META_SOFTWARE: &str = "software";
/// Metadata record of a formation flight, written at its end: `controller`, `feedback`, `seed`,
/// `channel` (JSON), `steps`, `overall_error`.
pub const META_FORMATION: &str = "formation";
