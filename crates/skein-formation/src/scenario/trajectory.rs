//! Leader reference trajectories `p_ref(t)`, `v_ref(t)` (Figures 4.1 and 4.7).
//!
//! Two descriptions, both serde-deserialisable:
//!
//! - [`TrajectorySpec::Segments`]: a start pose and a chain of segments, each starting where and
//!   heading as the previous one ended: straight lines with a linear speed change (and optional
//!   climb), horizontal arcs/helices at constant speed (optional climb), holds.
//! - [`TrajectorySpec::Waypoints`]: way-points flown at constant velocity in given times.

use serde::{Deserialize, Serialize};
use skein_types::Vec3;

use super::ScenarioError;

/// One segment of a [`TrajectorySpec::Segments`] chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum SegmentSpec {
    /// Straight along the current heading: `length_m` horizontally while climbing `climb_m`; the
    /// speed along the path changes linearly in time from start to end.
    Line {
        /// Horizontal length (m).
        length_m: f64,
        /// Speed at the start (m/s).
        speed_start_mps: f64,
        /// Speed at the end (m/s).
        speed_end_mps: f64,
        /// Height gained (m).
        #[serde(default)]
        climb_m: f64,
    },
    /// Horizontal circular arc tangent to the current heading (left for positive `turn_deg`) at a
    /// constant horizontal speed, climbing `climb_m` at a constant rate: a helix.
    Arc {
        /// Radius (m).
        radius_m: f64,
        /// Heading change (deg), positive counter-clockwise seen from above.
        turn_deg: f64,
        /// Horizontal speed (m/s).
        speed_mps: f64,
        /// Height gained (m).
        #[serde(default)]
        climb_m: f64,
    },
    /// Stand still.
    Hold {
        /// Duration (s).
        duration_s: f64,
    },
}

/// A leader reference trajectory as written in a config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TrajectorySpec {
    /// A chain of segments from a start pose.
    Segments {
        /// Start position (m, z-up world).
        start_m: [f64; 3],
        /// Initial heading (deg, 0 = +x, counter-clockwise).
        #[serde(default)]
        heading_deg: f64,
        /// The segments.
        segments: Vec<SegmentSpec>,
    },
    /// Way-points at constant velocity.
    Waypoints {
        /// Way-points (m, z-up world), the first being the start.
        waypoints_m: Vec<[f64; 3]>,
        /// Time of each leg (s): one per consecutive pair, plus the closing leg if `closed`.
        durations_s: Vec<f64>,
        /// Fly back from the last way-point to the first.
        #[serde(default)]
        closed: bool,
        /// Hover at the first way-point before starting (s).
        #[serde(default)]
        hold_start_s: f64,
        /// Hover at the end (s).
        #[serde(default)]
        hold_end_s: f64,
    },
}

/// The reference at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSample {
    /// Time (s).
    pub t_s: f64,
    /// `p_ref` (m).
    pub pos_world: Vec3,
    /// `v_ref` (m/s).
    pub vel_world: Vec3,
    /// Feed-forward acceleration (m/s^2).
    pub acc_world: Vec3,
    /// Direction of travel in the horizontal plane (rad, 0 = +x); kept while hovering.
    pub heading_rad: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    Straight { p0: Vec3, dir: Vec3, v0: f64, acc: f64 },
    Helix { centre: Vec3, radius: f64, theta0: f64, omega: f64, climb_mps: f64 },
    Hold { p: Vec3 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    t0_s: f64,
    dur_s: f64,
    heading0_rad: f64,
    shape: Shape,
}

impl Piece {
    fn at(&self, t_s: f64) -> ReferenceSample {
        let tau = (t_s - self.t0_s).clamp(0.0, self.dur_s);
        let (pos_world, vel_world, acc_world, heading_rad) = match self.shape {
            Shape::Straight { p0, dir, v0, acc } => {
                (p0 + dir * (v0 * tau + 0.5 * acc * tau * tau), dir * (v0 + acc * tau), dir * acc, self.heading0_rad)
            }
            Shape::Helix { centre, radius, theta0, omega, climb_mps } => {
                let (s, c) = (theta0 + omega * tau).sin_cos();
                (
                    centre + Vec3::new(radius * c, radius * s, climb_mps * tau),
                    Vec3::new(-radius * omega * s, radius * omega * c, climb_mps),
                    Vec3::new(-radius * omega * omega * c, -radius * omega * omega * s, 0.0),
                    self.heading0_rad + omega * tau,
                )
            }
            Shape::Hold { p } => (p, Vec3::zeros(), Vec3::zeros(), self.heading0_rad),
        };
        ReferenceSample { t_s, pos_world, vel_world, acc_world, heading_rad }
    }
}

/// A built trajectory: `sample(t)` gives `p_ref(t)`, `v_ref(t)`. Before 0 and after the end the
/// reference hovers at the first and last point.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pieces: Vec<Piece>,
    duration_s: f64,
}

impl Trajectory {
    /// Build and validate a spec.
    pub fn from_spec(spec: &TrajectorySpec) -> Result<Self, ScenarioError> {
        let mut b = Builder { pieces: Vec::new(), t_s: 0.0, pos: Vec3::zeros(), heading_rad: 0.0 };
        match spec {
            TrajectorySpec::Segments { start_m, heading_deg, segments } => {
                b.pos = finite3(start_m)?;
                b.heading_rad = finite(*heading_deg, "heading_deg")?.to_radians();
                for s in segments {
                    b.segment(s)?;
                }
            }
            TrajectorySpec::Waypoints { waypoints_m, durations_s, closed, hold_start_s, hold_end_s } => {
                let mut points = waypoints_m.iter().map(finite3).collect::<Result<Vec<_>, _>>()?;
                if points.len() < 2 {
                    return Err(ScenarioError::Trajectory("at least two way-points".into()));
                }
                if *closed {
                    points.push(points[0]);
                }
                if durations_s.len() != points.len() - 1 {
                    return Err(ScenarioError::Trajectory(format!("{} legs need as many durations", points.len() - 1)));
                }
                b.pos = points[0];
                let first = points[1] - points[0];
                b.heading_rad = if first.xy().norm() > 1e-9 { first.y.atan2(first.x) } else { 0.0 };
                b.hold(*hold_start_s)?;
                for (leg, dur) in points.windows(2).zip(durations_s) {
                    b.leg(leg[1], *dur)?;
                }
                b.hold(*hold_end_s)?;
            }
        }
        if b.pieces.is_empty() {
            return Err(ScenarioError::Trajectory("empty trajectory".into()));
        }
        Ok(Self { pieces: b.pieces, duration_s: b.t_s })
    }

    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The reference at `t_s`.
    pub fn sample(&self, t_s: f64) -> ReferenceSample {
        let idx = self.pieces.partition_point(|p| p.t0_s + p.dur_s <= t_s).min(self.pieces.len() - 1);
        let piece = &self.pieces[idx];
        let mut s = piece.at(t_s);
        if t_s < 0.0 || t_s >= self.duration_s {
            s.vel_world = Vec3::zeros();
            s.acc_world = Vec3::zeros();
        }
        s
    }

    /// Samples at `t = k dt_s` for `k = 0..=ceil(duration / dt_s)` (the report's time grid).
    pub fn sample_steps(&self, dt_s: f64) -> Vec<ReferenceSample> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Vec::new();
        }
        let n = (self.duration_s / dt_s).ceil() as usize;
        (0..=n).map(|k| self.sample(k as f64 * dt_s)).collect()
    }
}

struct Builder {
    pieces: Vec<Piece>,
    t_s: f64,
    pos: Vec3,
    heading_rad: f64,
}

impl Builder {
    fn push(&mut self, dur_s: f64, shape: Shape) {
        let piece = Piece { t0_s: self.t_s, dur_s, heading0_rad: self.heading_rad, shape };
        let end = piece.at(self.t_s + dur_s);
        self.pieces.push(piece);
        self.t_s += dur_s;
        self.pos = end.pos_world;
        self.heading_rad = end.heading_rad;
    }

    fn hold(&mut self, dur_s: f64) -> Result<(), ScenarioError> {
        if finite(dur_s, "hold duration")? < 0.0 {
            return Err(ScenarioError::Trajectory("negative hold".into()));
        }
        if dur_s > 0.0 {
            self.push(dur_s, Shape::Hold { p: self.pos });
        }
        Ok(())
    }

    fn leg(&mut self, to: Vec3, dur_s: f64) -> Result<(), ScenarioError> {
        if finite(dur_s, "leg duration")? <= 0.0 {
            return Err(ScenarioError::Trajectory("leg durations must be positive".into()));
        }
        let d = to - self.pos;
        if d.norm() < 1e-12 {
            return self.hold(dur_s);
        }
        if d.xy().norm() > 1e-9 {
            self.heading_rad = d.y.atan2(d.x);
        }
        self.push(dur_s, Shape::Straight { p0: self.pos, dir: d / d.norm(), v0: d.norm() / dur_s, acc: 0.0 });
        Ok(())
    }

    fn segment(&mut self, s: &SegmentSpec) -> Result<(), ScenarioError> {
        let bad = |m: &str| Err(ScenarioError::Trajectory(m.into()));
        match *s {
            SegmentSpec::Line { length_m, speed_start_mps: v0, speed_end_mps: v1, climb_m } => {
                let (l, c) = (finite(length_m, "length_m")?, finite(climb_m, "climb_m")?);
                let path = (l * l + c * c).sqrt();
                if l < 0.0 || path <= 0.0 {
                    return bad("line: length must be >= 0 and the path non-empty");
                }
                if !(finite(v0, "speed")? >= 0.0 && finite(v1, "speed")? >= 0.0 && v0 + v1 > 0.0) {
                    return bad("line: speeds must be >= 0, not both 0");
                }
                let (sh, ch) = self.heading_rad.sin_cos();
                let dir = Vec3::new(l * ch, l * sh, c) / path;
                let dur = 2.0 * path / (v0 + v1);
                self.push(dur, Shape::Straight { p0: self.pos, dir, v0, acc: (v1 - v0) / dur });
            }
            SegmentSpec::Arc { radius_m, turn_deg, speed_mps, climb_m } => {
                let (r, turn) = (finite(radius_m, "radius_m")?, finite(turn_deg, "turn_deg")?.to_radians());
                if !(r > 0.0 && turn != 0.0 && finite(speed_mps, "speed_mps")? > 0.0) {
                    return bad("arc: radius, speed must be > 0 and the turn non-zero");
                }
                let sign = turn.signum();
                let omega = sign * speed_mps / r;
                let dur = turn / omega;
                let theta0 = self.heading_rad - sign * std::f64::consts::FRAC_PI_2;
                let centre = self.pos - Vec3::new(r * theta0.cos(), r * theta0.sin(), 0.0);
                let climb_mps = finite(climb_m, "climb_m")? / dur;
                self.push(dur, Shape::Helix { centre, radius: r, theta0, omega, climb_mps });
            }
            SegmentSpec::Hold { duration_s } => self.hold(duration_s)?,
        }
        Ok(())
    }
}

fn finite(v: f64, what: &'static str) -> Result<f64, ScenarioError> {
    if v.is_finite() { Ok(v) } else { Err(ScenarioError::NonFinite(what)) }
}

fn finite3(v: &[f64; 3]) -> Result<Vec3, ScenarioError> {
    if v.iter().all(|x| x.is_finite()) { Ok(Vec3::from(*v)) } else { Err(ScenarioError::NonFinite("point")) }
}
