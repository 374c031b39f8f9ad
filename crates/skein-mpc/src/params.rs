//! Tuning parameters of the point-to-point DMPC (poster Table 1 plus the safety choices).

use serde::{Deserialize, Serialize};
use skein_types::{Vec3, checks::Checks};

/// Parameters of [`crate::DmpcController`]. Defaults are the poster's Table 1 where it has
/// a value, and the documented choices of `docs/dmpc.md` where it does not.
///
/// Deserialises from a config's `[mpc]` table (every key optional, unknown keys rejected);
/// the workspace corners come from `[workspace]` and are set by the config loader.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DmpcParams {
    /// Sampling time h (s): one control round.
    pub h_s: f64,
    /// Prediction horizon N_p (steps of `h_s`).
    pub horizon_steps: usize,
    /// Degree p of the position B-spline (the input spline has degree p - 2).
    pub degree: usize,
    /// Number N of control points of the position B-spline.
    pub n_ctrl: usize,
    /// Diagonal of Q_p, weight of the goal-tracking error at each step (1/m^2).
    #[serde(with = "vec3")]
    pub q_pos: Vec3,
    /// Diagonal of R: the input energy term is `q_a * integral of u^T R u dt`.
    #[serde(with = "vec3")]
    pub r_acc: Vec3,
    /// Scalar q_a of the energy term (the poster leaves it unlisted).
    pub q_acc: f64,
    /// Weight of the squared velocity at the end of the horizon (s^2/m^2): makes each plan
    /// brake within its horizon instead of overshooting the goal (not in the poster).
    pub q_vel_end: f64,
    /// Quadratic slack weight eta (poster: 100).
    pub eta: f64,
    /// Linear (exact-penalty) slack weight: makes slack zero whenever the constraints
    /// can be met, which eta alone does not.
    pub slack_linear: f64,
    /// Collision rows of pieces starting within this time (s) share a near-term slack ...
    pub slack_near_s: f64,
    /// ... weighted this many times more than the far one.
    pub slack_near_weight: f64,
    /// Safety distance r_min (m): no two drones closer than this.
    pub r_min_m: f64,
    /// Planning margin added to r_min for the constraints (m), covering tracking error.
    pub margin_m: f64,
    /// A neighbour is in conflict when its predicted distance to our previous plan falls
    /// below r_min + margin + this (m).
    pub detect_margin_m: f64,
    /// Ellipsoid z scale: distance is measured as ||diag(1, 1, 1/z_scale) d||; 1 = sphere.
    pub z_scale: f64,
    /// Per-axis acceleration bound (m/s^2), enforced on the input spline's control points.
    #[serde(with = "vec3")]
    pub acc_max_mps2: Vec3,
    /// Per-axis velocity bound (m/s), enforced on the velocity spline's control points.
    #[serde(with = "vec3")]
    pub vel_max_mps: Vec3,
    /// Plans keep this far inside the workspace walls (m), covering tracking error.
    pub workspace_margin_m: f64,
    /// Workspace lower corner (m).
    #[serde(skip)]
    pub workspace_min: Vec3,
    /// Workspace upper corner (m).
    #[serde(skip)]
    pub workspace_max: Vec3,
    /// Largest turn of a collision plane's normal from one piece of the horizon to the next
    /// (degrees); 0 keeps the current separation for the whole horizon.
    pub normal_turn_max_deg: f64,
    /// Right-hand rule: collision-constraint normals are turned by this angle about +z
    /// (degrees), so that drones meeting head-on both pass on their right.
    pub right_hand_deg: f64,
    /// Deadlock: a drone slower than this (m/s) ...
    pub deadlock_speed_mps: f64,
    /// ... further than this from its goal (m) ...
    pub deadlock_dist_m: f64,
    /// ... and constrained for this many rounds detours (0 disables) ...
    pub deadlock_rounds: u32,
    /// ... towards a point this far to the right of its goal (m). The robust controller sets
    /// it to 0: its blocked drones only say they are stuck, for the give-way rule.
    pub deadlock_offset_m: f64,
    /// Give way: a drone within `give_way_near_m` of its goal steps out of the straight path
    /// of a neighbour seen stuck within this time (s); 0 disables.
    pub give_way_hold_s: f64,
    /// ... to this far beyond r_plan + margin from that path (m, ellipsoidal) ...
    pub give_way_clearance_m: f64,
    /// ... (the near-goal distance, m).
    pub give_way_near_m: f64,
    /// Replanning starts from the previous plan unless the measured position is further
    /// than this from it (m) ...
    pub replan_pos_m: f64,
    /// ... or the measured velocity further than this (m/s).
    pub replan_vel_mps: f64,
    /// QP solver settings.
    pub solver: SolverParams,
    /// Robust sharing (`[mpc.robust]`): when and how plans stay safe under delay and loss.
    pub robust: RobustConfig,
    /// Recursive feasibility of the synchronous controller: every plan ends at rest (velocity
    /// and acceleration), its spans are one round long (`n_ctrl = horizon_steps + degree`),
    /// and each collision plane is one the previous plans already meet, so the previous plan,
    /// shifted by a round and held at its end, always meets every row (`docs/dmpc.md`).
    pub recursive_feasibility: bool,
    /// Recursive feasibility: how far each acceleration control point of a new plan may lie
    /// from the previous plan's, shifted by a round (m/s^2, per axis). It bounds how far a
    /// plan moves in a round, so the conflict check's radius ([`Self::r_detect_m`]) provably
    /// catches every pair whose new plans could come within r_plan (`docs/dmpc.md`).
    #[serde(with = "vec3")]
    pub acc_change_max_mps2: Vec3,
    /// Every plan ends at rest (its end velocity within 1e-6 m/s): set by the robust
    /// controller, whose plans must be safe to hold for ever; not settable from a config.
    #[serde(skip)]
    pub end_at_rest: bool,
}

/// Which controller the drones fly (`[mpc.robust] sharing`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sharing {
    /// Robust when the bus has any delay, jitter or loss; synchronous otherwise.
    #[default]
    Auto,
    /// The poster's synchronous DMPC, whatever the bus (safe only without delay and loss).
    Synchronous,
    /// Propose, wait, check, commit (`robust.rs`), whatever the bus.
    Robust,
}

/// `[mpc.robust]`: the robust controller's settings. Unset rounds are worked out from the
/// bus (`skein_station`'s config loader).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobustConfig {
    /// Which controller.
    pub sharing: Sharing,
    /// Delay (rounds beyond the synchronous one) a proposal waits for; default: the bus's
    /// delay plus twice its jitter, rounded up.
    pub delay_bound_rounds: Option<u32>,
    /// Extra rounds a proposal waits so that lost messages are made up for by later ones;
    /// default: the fewest with `drop_prob^(rounds + 1) <= 1 %`.
    pub loss_wait_rounds: Option<u32>,
    /// Horizon of the robust controller's plans (steps of `h_s`): they end at rest, so they
    /// need room to move and to stop (8 steps: 1.6 s).
    pub horizon_steps: usize,
    /// Control points of its plans.
    pub n_ctrl: usize,
}

impl Default for RobustConfig {
    fn default() -> Self {
        Self { sharing: Sharing::Auto, delay_bound_rounds: None, loss_wait_rounds: None, horizon_steps: 8, n_ctrl: 6 }
    }
}

/// Which QP solver a controller uses (`[mpc.solver] kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverKind {
    /// skein-qp's dense dual active-set method (Goldfarb-Idnani), `docs/qp.md`.
    #[default]
    ActiveSet,
    /// clarabel's interior-point method: the reference.
    Clarabel,
}

/// QP solver settings (`[mpc.solver]` in a config); `tol`, `max_iter` and `refine` are
/// clarabel's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverParams {
    /// The solver.
    pub kind: SolverKind,
    /// Keep every QP a controller builds in its step's output (`StepOutput::qps`): for
    /// `skein bench qp --record`, not settable from a config.
    #[serde(skip)]
    pub record: bool,
    /// Absolute and relative duality-gap and feasibility tolerance.
    pub tol: f64,
    /// Iteration limit. There is no time limit: outcomes must not depend on machine load.
    pub max_iter: u32,
    /// Iterative refinement of each KKT solve (clarabel's default: on). Off, with the
    /// tolerance at 1e-7, a solve is about 25 % faster and plans still agree with
    /// clarabel's defaults to 0.5 mm, well inside mocap noise (test in `controller.rs`).
    pub refine: bool,
}

impl SolverParams {
    /// Clarabel's own defaults (tolerance 1e-8, 200 iterations, refinement on).
    pub fn reference() -> Self {
        Self { kind: SolverKind::Clarabel, record: false, tol: 1e-8, max_iter: 200, refine: true }
    }
}

impl Default for SolverParams {
    fn default() -> Self {
        Self { kind: SolverKind::ActiveSet, record: false, tol: 1e-7, max_iter: 50, refine: false }
    }
}

impl Default for DmpcParams {
    fn default() -> Self {
        Self {
            h_s: 0.2,
            horizon_steps: 5,
            degree: 3,
            n_ctrl: 5,
            q_pos: Vec3::new(100.0, 100.0, 100.0),
            r_acc: Vec3::new(50.0, 50.0, 200.0),
            q_acc: 0.1,
            q_vel_end: 0.0,
            eta: 100.0,
            slack_linear: 1e4,
            slack_near_s: 0.4,
            slack_near_weight: 10.0,
            r_min_m: 0.2,
            margin_m: 0.05,
            detect_margin_m: 0.2,
            z_scale: 1.0,
            acc_max_mps2: Vec3::new(2.0, 2.0, 1.0),
            vel_max_mps: Vec3::new(1.5, 1.5, 1.5),
            workspace_margin_m: 0.03,
            workspace_min: Vec3::new(-2.0, -2.0, 0.2),
            workspace_max: Vec3::new(2.0, 2.0, 2.0),
            normal_turn_max_deg: 45.0,
            right_hand_deg: 20.0,
            deadlock_speed_mps: 0.1,
            deadlock_dist_m: 0.1,
            deadlock_rounds: 5,
            deadlock_offset_m: 0.5,
            give_way_hold_s: 2.0,
            give_way_clearance_m: 0.05,
            give_way_near_m: 0.3,
            replan_pos_m: 0.1,
            replan_vel_mps: 0.3,
            solver: SolverParams::default(),
            robust: RobustConfig::default(),
            recursive_feasibility: false,
            acc_change_max_mps2: Vec3::new(1.0, 1.0, 0.5),
            end_at_rest: false,
        }
    }
}

/// `[f64; 3]` in configs for `Vec3` fields.
mod vec3 {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use skein_types::Vec3;

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
        <[f64; 3]>::deserialize(d).map(Vec3::from)
    }

    pub fn serialize<S: Serializer>(v: &Vec3, s: S) -> Result<S::Ok, S::Error> {
        <[f64; 3]>::from(*v).serialize(s)
    }
}

/// A parameter that fails validation: the field and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct ParamError {
    /// Field name as in the config (`<field>` of `[mpc]`, or `workspace`).
    pub field: String,
    /// What is wrong.
    pub reason: String,
}

impl DmpcParams {
    /// Horizon length T = N_p h (s).
    pub fn horizon_s(&self) -> f64 {
        self.h_s * self.horizon_steps as f64
    }

    /// Radius the constraints plan for: r_min + margin (m).
    pub fn r_plan_m(&self) -> f64 {
        self.r_min_m + self.margin_m
    }

    /// How much closer two drones' new plans can come than their previous ones by local time
    /// `t_s` of the horizon, with recursive feasibility (m, ellipsoidal metric): each plan
    /// starts from its previous one's state and its acceleration stays within
    /// `acc_change_max_mps2` of it per axis, so by then each Bezier point of its pieces has
    /// moved at most `acc_change_max_mps2 t_s^2 / 2` per axis; twice that for the pair.
    pub fn pair_approach_m(&self, t_s: f64) -> f64 {
        self.acc_change_max_mps2.component_mul(&Vec3::new(1.0, 1.0, 1.0 / self.z_scale)).norm() * t_s * t_s
    }

    /// The conflict check's radius for a piece of the horizon ending at local time `t_s` (m,
    /// ellipsoidal metric): a neighbour closer there gets constraints. `r_plan +
    /// detect_margin_m`; with recursive feasibility at least `r_plan +`
    /// [`Self::pair_approach_m`], measured on the piece's Bezier hull (`docs/dmpc.md`).
    pub fn r_detect_at_m(&self, t_s: f64) -> f64 {
        let margin = if self.recursive_feasibility {
            self.detect_margin_m.max(self.pair_approach_m(t_s.min(self.horizon_s())))
        } else {
            self.detect_margin_m
        };
        self.r_plan_m() + margin
    }

    /// The conflict check's largest radius over the horizon (m): [`Self::r_detect_at_m`] at
    /// its end.
    pub fn r_detect_m(&self) -> f64 {
        self.r_detect_at_m(self.horizon_s())
    }

    /// Check every parameter; the first problem found is returned.
    pub fn validate(&self) -> Result<(), ParamError> {
        let mut c = Checks::new();
        self.check(&mut c);
        self.check_workspace(&mut c);
        c.first().map_err(|p| ParamError { field: p.key, reason: p.reason })
    }

    /// Check every parameter of `[mpc]` against its documented range.
    pub fn check(&self, c: &mut Checks) {
        c.range("h_s", self.h_s, 0.01, 2.0);
        c.count("horizon_steps", self.horizon_steps as u64, 1, 100);
        c.count("degree", self.degree as u64, 2, 9);
        c.count("n_ctrl", self.n_ctrl as u64, self.degree as u64 + 1, 64);
        c.range3("q_pos", self.q_pos.into(), 0.0, 1e6);
        c.range3("r_acc", self.r_acc.into(), 0.0, 1e6);
        let nothing = self.r_acc.iter().all(|&x| x == 0.0) && self.q_pos.iter().all(|&x| x == 0.0);
        c.require("q_pos", !nothing, "q_pos and r_acc are all zero: nothing to optimise");
        c.range("q_acc", self.q_acc, 0.0, 1e6);
        c.range("q_vel_end", self.q_vel_end, 0.0, 1e6);
        c.above("eta", self.eta, 0.0, 1e9);
        c.range("slack_linear", self.slack_linear, 0.0, 1e9);
        c.range("slack_near_s", self.slack_near_s, 0.0, 60.0);
        c.above("slack_near_weight", self.slack_near_weight, 0.0, 1e6);
        c.range("normal_turn_max_deg", self.normal_turn_max_deg, 0.0, 90.0);
        c.above("r_min_m", self.r_min_m, 0.0, 10.0);
        c.range("margin_m", self.margin_m, 0.0, 5.0);
        c.range("detect_margin_m", self.detect_margin_m, 0.0, 10.0);
        c.above("z_scale", self.z_scale, 0.0, 10.0);
        c.above3("acc_max_mps2", self.acc_max_mps2.into(), 0.0, 50.0);
        c.above3("vel_max_mps", self.vel_max_mps.into(), 0.0, 50.0);
        c.range("workspace_margin_m", self.workspace_margin_m, 0.0, 10.0);
        c.range("right_hand_deg", self.right_hand_deg, -59.0, 59.0);
        c.range("deadlock_speed_mps", self.deadlock_speed_mps, 0.0, 10.0);
        c.range("deadlock_dist_m", self.deadlock_dist_m, 0.0, 100.0);
        c.count("deadlock_rounds", u64::from(self.deadlock_rounds), 0, 1000);
        c.range("deadlock_offset_m", self.deadlock_offset_m, 0.0, 10.0);
        c.range("give_way_hold_s", self.give_way_hold_s, 0.0, 60.0);
        c.range("give_way_clearance_m", self.give_way_clearance_m, 0.0, 10.0);
        c.range("give_way_near_m", self.give_way_near_m, 0.0, 100.0);
        c.above("replan_pos_m", self.replan_pos_m, 0.0, 10.0);
        c.above("replan_vel_mps", self.replan_vel_mps, 0.0, 10.0);
        c.above3("acc_change_max_mps2", self.acc_change_max_mps2.into(), 0.0, 50.0);
        let aligned = self.n_ctrl == self.horizon_steps + self.degree;
        let why = format!(
            "needs spans one round long: n_ctrl = horizon_steps + degree = {}, got {}",
            self.horizon_steps + self.degree,
            self.n_ctrl
        );
        c.require("recursive_feasibility", !self.recursive_feasibility || aligned, why);
        c.section("solver", |c| {
            c.above("tol", self.solver.tol, 0.0, 1e-2);
            c.count("max_iter", u64::from(self.solver.max_iter), 1, 10_000);
        });
        c.section("robust", |c| {
            let r = &self.robust;
            c.count("delay_bound_rounds", u64::from(r.delay_bound_rounds.unwrap_or(0)), 0, 100);
            c.count("loss_wait_rounds", u64::from(r.loss_wait_rounds.unwrap_or(0)), 0, 100);
            c.count("horizon_steps", r.horizon_steps as u64, 2, 100);
            c.count("n_ctrl", r.n_ctrl as u64, self.degree as u64 + 2, 64);
        });
    }

    /// Check the workspace corners (key `workspace`): within 10 km, room for the margins.
    pub fn check_workspace(&self, c: &mut Checks) {
        for d in 0..3 {
            let (lo, hi) = (self.workspace_min[d], self.workspace_max[d]);
            let finite = lo.abs() <= 1e4 && hi.abs() <= 1e4;
            let why = format!("axis {d}: need |corner| <= 10 km and min + 2 margin < max, got [{lo}, {hi}]");
            c.require("workspace", finite && hi - lo > 2.0 * self.workspace_margin_m, why);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_follow_table_1() {
        let p = DmpcParams::default();
        p.validate().unwrap();
        assert_eq!((p.h_s, p.degree, p.n_ctrl, p.horizon_steps, p.r_min_m, p.eta), (0.2, 3, 5, 5, 0.2, 100.0));
        assert_eq!(p.q_pos, Vec3::new(100.0, 100.0, 100.0));
        assert_eq!(p.r_acc, Vec3::new(50.0, 50.0, 200.0));
    }

    #[test]
    fn bad_values_name_their_field() {
        let mut p = DmpcParams { h_s: -0.1, ..DmpcParams::default() };
        assert_eq!(p.validate().unwrap_err().field, "h_s");
        p.h_s = 0.2;
        p.n_ctrl = 3;
        assert_eq!(p.validate().unwrap_err().field, "n_ctrl");
        p.n_ctrl = 5;
        p.recursive_feasibility = true;
        assert_eq!(p.validate().unwrap_err().field, "recursive_feasibility");
        p.n_ctrl = 8;
        p.validate().unwrap();
        p.workspace_max.z = 0.0;
        assert_eq!(p.validate().unwrap_err().field, "workspace");
    }
}
