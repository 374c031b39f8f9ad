//! The Crazyflie's high-level commander planner: the trajectories `takeoff`, `land` and `go_to`
//! fly, as `planner.c` and `pptraj.c` of bitcraze/crazyflie-firmware plan them. Pure: the
//! station can build the same trajectory to predict where a neighbour on its high-level
//! commander will be.
//!
//! Every plan is one piece of a 7th-order polynomial per axis (x, y, z, yaw) over the
//! command's duration `T` (`piecewise_plan_7th_order_no_jerk`, its `poly7_nojerk`): position,
//! velocity and acceleration are matched at both ends and the jerk is zero at both ends. For
//! `x(0) = x0, x'(0) = v0, x''(0) = a0` and `x(T) = x1, x'(T) = v1, x''(T) = a1`, with
//! `d = x0 - x1`:
//!
//! ```text
//! x(t) = x0 + v0 t + a0/2 t^2 + 0 t^3 + c4 t^4 + c5 t^5 + c6 t^6 + c7 t^7
//! c4 = -5 (14 d + 8 T v0 + 6 T v1 + 2 T^2 a0 - T^2 a1) / (2 T^4)
//! c5 =    (84 d + 45 T v0 + 39 T v1 + 10 T^2 a0 - 7 T^2 a1) / T^5
//! c6 =   -(140 d + 72 T v0 + 68 T v1 + 15 T^2 a0 - 13 T^2 a1) / (2 T^6)
//! c7 =  2 (10 d + 5 T v0 + 5 T v1 + T^2 a0 - T^2 a1) / T^7
//! ```
//!
//! From rest to rest this is `x0 + (x1 - x0) s(t/T)` with `s(u) = 35 u^4 - 84 u^5 + 70 u^6 -
//! 20 u^7`. A duration `T <= 0` gives the constant goal. After `T` the trajectory holds its
//! end position with zero velocity and acceleration (`piecewise_eval`).
//!
//! - take-off and landing (`plan_takeoff_or_landing`): from the planner's last position and
//!   yaw, at rest, straight up or down to the absolute height, at rest; yaw turns the short way
//!   to the goal yaw;
//! - go-to (`plan_go_to_from`): from the full current goal (position, velocity, acceleration,
//!   yaw rate) if a trajectory is being flown, else from the last position and velocity with
//!   zero acceleration; to rest at the target (`relative` adds the start position and yaw);
//!   `linear` instead plans constant velocity `(x1 - x0) / T` at both ends (the yaw likewise).
//!
//! The firmware computes in `f32`; this module in `f64`.

use skein_types::Vec3;

/// One 7th-order polynomial: coefficients of `t^0 .. t^7` (t in seconds from the start).
pub type Poly7 = [f64; 8];

/// `poly7_nojerk` of `pptraj.c`: from `(x0, v0, a0)` to `(x1, v1, a1)` in `duration_s`, zero
/// jerk at both ends (see the module doc for the coefficients).
pub fn poly7_nojerk(duration_s: f64, x0: f64, v0: f64, a0: f64, x1: f64, v1: f64, a1: f64) -> Poly7 {
    if duration_s.is_nan() || duration_s <= 0.0 {
        return [x1, v1, a1 / 2.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    }
    let t = duration_s;
    let (t2, t4, t5, t6, t7) = (t * t, t.powi(4), t.powi(5), t.powi(6), t.powi(7));
    let d = x0 - x1;
    [
        x0,
        v0,
        a0 / 2.0,
        0.0,
        -(5.0 * (14.0 * d + 8.0 * t * v0 + 6.0 * t * v1 + 2.0 * t2 * a0 - t2 * a1)) / (2.0 * t4),
        (84.0 * d + 45.0 * t * v0 + 39.0 * t * v1 + 10.0 * t2 * a0 - 7.0 * t2 * a1) / t5,
        -(140.0 * d + 72.0 * t * v0 + 68.0 * t * v1 + 15.0 * t2 * a0 - 13.0 * t2 * a1) / (2.0 * t6),
        (2.0 * (10.0 * d + 5.0 * t * v0 + 5.0 * t * v1 + t2 * a0 - t2 * a1)) / t7,
    ]
}

/// Value, first and second derivative of `p` at `t` (s).
fn eval_poly(p: &Poly7, t: f64) -> (f64, f64, f64) {
    let (mut x, mut v, mut a) = (0.0, 0.0, 0.0);
    for k in (0..8).rev() {
        x = x * t + p[k];
        if k >= 1 {
            v = v * t + p[k] * k as f64;
        }
        if k >= 2 {
            a = a * t + p[k] * (k * (k - 1)) as f64;
        }
    }
    (x, v, a)
}

/// Where a trajectory is at one instant (`traj_eval` of the firmware).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HlEval {
    /// Position (m, world frame).
    pub pos_world: Vec3,
    /// Velocity (m/s).
    pub vel_world: Vec3,
    /// Acceleration (m/s^2).
    pub acc_world: Vec3,
    /// Yaw (rad).
    pub yaw_rad: f64,
    /// Yaw rate (rad/s).
    pub yaw_rate_rps: f64,
}

impl HlEval {
    /// At rest at `pos_world` with yaw `yaw_rad`.
    pub fn at_rest(pos_world: Vec3, yaw_rad: f64) -> Self {
        Self { pos_world, vel_world: Vec3::zeros(), acc_world: Vec3::zeros(), yaw_rad, yaw_rate_rps: 0.0 }
    }
}

/// A planned high-level trajectory: one polynomial piece per axis, started at `t_begin_ns`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HlTrajectory {
    /// Start (ns, the drone's clock).
    pub t_begin_ns: u64,
    /// Length (s); 0 for a jump to the goal.
    pub duration_s: f64,
    /// x, y, z (m) and yaw (rad) polynomials.
    pub axes: [Poly7; 4],
}

/// Wrap an angle to (-pi, pi].
fn normalize_rad(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI { w - std::f64::consts::TAU } else { w }
}

/// The signed angle from `from` to `to` the short way round (`shortest_signed_angle_radians`).
fn shortest_signed_angle(from: f64, to: f64) -> f64 {
    normalize_rad(to - from)
}

impl HlTrajectory {
    /// Take-off or landing (`plan_takeoff_or_landing`): from `from_world` (at rest) straight to
    /// the absolute height `height_m`, yaw from `from_yaw_rad` the short way to `goal_yaw_rad`.
    pub fn vertical(
        t_ns: u64,
        from_world: Vec3,
        from_yaw_rad: f64,
        height_m: f64,
        goal_yaw_rad: f64,
        duration_s: f64,
    ) -> Self {
        let mut to = from_world;
        to.z = height_m;
        let from_yaw = normalize_rad(from_yaw_rad);
        let goal_yaw = from_yaw + shortest_signed_angle(from_yaw, normalize_rad(goal_yaw_rad));
        let start = HlEval::at_rest(from_world, from_yaw);
        let end = HlEval::at_rest(to, goal_yaw);
        Self::between(t_ns, duration_s, &start, &end)
    }

    /// Go-to (`plan_go_to_from`) from `from` to `target_world` and `yaw_rad` in `duration_s`;
    /// `relative` adds `from`'s position and yaw to the target, `linear` plans constant
    /// velocity at both ends instead of stopping.
    pub fn go_to(
        t_ns: u64,
        from: &HlEval,
        target_world: Vec3,
        yaw_rad: f64,
        duration_s: f64,
        relative: bool,
        linear: bool,
    ) -> Self {
        let (target, yaw) =
            if relative { (target_world + from.pos_world, yaw_rad + from.yaw_rad) } else { (target_world, yaw_rad) };
        let from_yaw = normalize_rad(from.yaw_rad);
        let delta_yaw = shortest_signed_angle(from_yaw, normalize_rad(yaw));
        let goal_yaw = from_yaw + delta_yaw;
        if linear {
            let vel = (target - from.pos_world) / duration_s;
            let yaw_rate = delta_yaw / duration_s;
            let start = HlEval {
                pos_world: from.pos_world,
                vel_world: vel,
                acc_world: Vec3::zeros(),
                yaw_rad: from_yaw,
                yaw_rate_rps: yaw_rate,
            };
            let end = HlEval { pos_world: target, yaw_rad: goal_yaw, ..start };
            return Self::between(t_ns, duration_s, &start, &end);
        }
        let start = HlEval { yaw_rad: from_yaw, ..*from };
        Self::between(t_ns, duration_s, &start, &HlEval::at_rest(target, goal_yaw))
    }

    /// The polynomial piece from `start` to `end` in `duration_s` (yaw: no acceleration).
    pub fn between(t_ns: u64, duration_s: f64, start: &HlEval, end: &HlEval) -> Self {
        let axis = |k: usize| {
            poly7_nojerk(
                duration_s,
                start.pos_world[k],
                start.vel_world[k],
                start.acc_world[k],
                end.pos_world[k],
                end.vel_world[k],
                end.acc_world[k],
            )
        };
        let yaw = poly7_nojerk(duration_s, start.yaw_rad, start.yaw_rate_rps, 0.0, end.yaw_rad, end.yaw_rate_rps, 0.0);
        Self { t_begin_ns: t_ns, duration_s: duration_s.max(0.0), axes: [axis(0), axis(1), axis(2), yaw] }
    }

    /// True once `t_ns` is at or past the end.
    pub fn is_finished(&self, t_ns: u64) -> bool {
        self.elapsed_s(t_ns) >= self.duration_s
    }

    fn elapsed_s(&self, t_ns: u64) -> f64 {
        t_ns.saturating_sub(self.t_begin_ns) as f64 * 1e-9
    }

    /// Where the trajectory is at `t_ns` (before its start: at its start; after its end: at its
    /// end, at rest).
    pub fn eval(&self, t_ns: u64) -> HlEval {
        let t = self.elapsed_s(t_ns);
        let ended = t > self.duration_s;
        let t = t.min(self.duration_s);
        let e = self.axes.map(|p| eval_poly(&p, t));
        let mut ev = HlEval {
            pos_world: Vec3::new(e[0].0, e[1].0, e[2].0),
            vel_world: Vec3::new(e[0].1, e[1].1, e[2].1),
            acc_world: Vec3::new(e[0].2, e[1].2, e[2].2),
            yaw_rad: e[3].0,
            yaw_rate_rps: e[3].1,
        };
        if ended {
            ev.vel_world = Vec3::zeros();
            ev.acc_world = Vec3::zeros();
            ev.yaw_rate_rps = 0.0;
        }
        ev
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn poly7_matches_its_boundary_conditions_with_zero_end_jerk() {
        let p = poly7_nojerk(2.0, 0.3, 0.5, -0.2, 1.7, -0.1, 0.4);
        let (x0, v0, a0) = eval_poly(&p, 0.0);
        let (x1, v1, a1) = eval_poly(&p, 2.0);
        for (got, want) in [(x0, 0.3), (v0, 0.5), (a0, -0.2), (x1, 1.7), (v1, -0.1), (a1, 0.4)] {
            assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        }
        let jerk = |t: f64| {
            (1..8)
                .filter(|k| *k >= 3)
                .map(|k| p[k] * (k * (k - 1) * (k - 2)) as f64 * t.powi(k as i32 - 3))
                .sum::<f64>()
        };
        assert!(jerk(0.0).abs() < 1e-9 && jerk(2.0).abs() < 1e-6, "{} {}", jerk(0.0), jerk(2.0));
    }

    #[test]
    fn rest_to_rest_is_the_classic_smoothstep() {
        let tr = HlTrajectory::vertical(0, Vec3::new(1.0, 2.0, 0.0), 0.0, 1.0, 0.0, 2.0);
        for k in 0..=10u64 {
            let u = k as f64 / 10.0;
            let s = 35.0 * u.powi(4) - 84.0 * u.powi(5) + 70.0 * u.powi(6) - 20.0 * u.powi(7);
            let ev = tr.eval(k * S / 5);
            assert!((ev.pos_world.z - s).abs() < 1e-9, "u {u}: {} vs {s}", ev.pos_world.z);
            assert_eq!((ev.pos_world.x, ev.pos_world.y), (1.0, 2.0));
        }
        assert!(!tr.is_finished(S) && tr.is_finished(2 * S));
        let after = tr.eval(5 * S);
        assert_eq!((after.pos_world.z, after.vel_world), (1.0, Vec3::zeros()));
    }

    #[test]
    fn yaw_turns_the_short_way() {
        let tr = HlTrajectory::vertical(0, Vec3::zeros(), 3.0, 1.0, -3.0, 1.0);
        let end = tr.eval(S);
        // From 3.0 to -3.0 the short way is +0.283 rad, through pi.
        assert!((end.yaw_rad - (3.0 + (std::f64::consts::TAU - 6.0))).abs() < 1e-9, "{}", end.yaw_rad);
    }

    #[test]
    fn go_to_starts_from_the_full_current_goal_and_relative_adds_it() {
        let from = HlEval {
            pos_world: Vec3::new(0.0, 0.0, 1.0),
            vel_world: Vec3::new(0.5, 0.0, 0.0),
            acc_world: Vec3::new(0.1, 0.0, 0.0),
            yaw_rad: 0.0,
            yaw_rate_rps: 0.0,
        };
        let tr = HlTrajectory::go_to(10, &from, Vec3::new(1.0, 0.0, 0.0), 0.0, 2.0, true, false);
        let start = tr.eval(10);
        assert!((start.vel_world - from.vel_world).norm() < 1e-12 && (start.acc_world - from.acc_world).norm() < 1e-12);
        let end = tr.eval(10 + 2 * S);
        assert!((end.pos_world - Vec3::new(1.0, 0.0, 1.0)).norm() < 1e-9);
        let lin = HlTrajectory::go_to(
            0,
            &HlEval::at_rest(Vec3::zeros(), 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            0.0,
            2.0,
            false,
            true,
        );
        for k in 0..=4u64 {
            let ev = lin.eval(k * S / 2);
            assert!((ev.vel_world.x - 1.0).abs() < 1e-9 && (ev.pos_world.x - k as f64 / 2.0).abs() < 1e-9);
        }
    }

    #[test]
    fn zero_duration_jumps_to_the_goal() {
        let tr = HlTrajectory::vertical(0, Vec3::zeros(), 0.0, 0.5, 0.0, 0.0);
        assert_eq!(tr.eval(0).pos_world.z, 0.5);
        assert!(tr.is_finished(0));
    }
}
