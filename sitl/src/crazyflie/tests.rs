//! Tests of the simulated Crazyflie: control, and each firmware rule of the module doc.

use super::*;

const DT: f64 = 0.002;
const DT_NS: u64 = 2_000_000;

/// A drone and its clock, stepping 2 ms at a time and collecting crashes.
struct Bench {
    cf: CrazyflieSim,
    t: u64,
    crashes: Vec<CrashEvent>,
}

impl Bench {
    fn hovering(z: f64) -> Self {
        Self { cf: CrazyflieSim::hovering(Vec3::new(0.0, 0.0, z), 0, 25.0).unwrap(), t: 0, crashes: Vec::new() }
    }

    fn on_ground(floor_z_m: f64) -> Self {
        let cf = CrazyflieSim::new(Vec3::new(0.5, -0.5, 7.0), Spawn::OnGround { floor_z_m }, 0, 25.0).unwrap();
        Self { cf, t: 0, crashes: Vec::new() }
    }

    /// Fly `seconds`, streaming `sp` at every step if given.
    fn fly(&mut self, seconds: f64, sp: Option<Setpoint>) {
        for _ in 0..(seconds / DT).round() as u64 {
            self.t += DT_NS;
            if let Some(sp) = sp {
                self.cf.set_setpoint(self.t, sp);
            }
            self.crashes.extend(self.cf.step(self.t, DT, &Vec3::zeros()));
        }
    }

    /// Stream a straight descent from the current position at `speed_mps` down to the floor.
    fn descend(&mut self, speed_mps: f64) {
        let start = self.cf.state.pos_world;
        let floor = self.cf.floor_z_m();
        let steps = ((start.z - floor) / speed_mps / DT).ceil() as u64 + 250;
        for k in 1..=steps {
            let z = (start.z - speed_mps * k as f64 * DT).max(floor);
            let vz = if z > floor { -speed_mps } else { 0.0 };
            let sp =
                Setpoint::new(Vec3::new(start.x, start.y, z), Vec3::new(0.0, 0.0, vz), Vec3::zeros(), 0.0).unwrap();
            self.fly(DT, Some(sp));
        }
    }

    fn z(&self) -> f64 {
        self.cf.state.pos_world.z
    }

    fn arm(&mut self) {
        assert!(self.cf.request_arming(true));
        self.fly(0.01, None);
        assert_eq!(self.cf.supervisor_state(), SupervisorState::ReadyToFly);
    }
}

fn hover(z: f64) -> Setpoint {
    Setpoint::hover(Vec3::new(0.0, 0.0, z)).unwrap()
}

#[test]
fn holds_hover_and_reaches_a_step_setpoint() {
    let mut b = Bench::hovering(1.0);
    b.fly(1.0, Some(hover(1.0)));
    assert!((b.cf.state.pos_world - Vec3::new(0.0, 0.0, 1.0)).norm() < 1e-6);
    let goal = Vec3::new(0.5, -0.3, 1.2);
    b.fly(5.0, Some(Setpoint::hover(goal).unwrap()));
    assert!((b.cf.state.pos_world - goal).norm() < 1e-3, "{:?}", b.cf.state.pos_world);
    assert!(b.cf.state.rpy_rad.x.abs() < 1e-3 && b.cf.state.rpy_rad.y.abs() < 1e-3);
}

#[test]
fn tracks_a_moving_setpoint_with_feed_forward() {
    let mut b = Bench::hovering(1.0);
    let (a, mut worst) = (1.0, 0.0f64);
    for k in 0..1000u64 {
        let s = (k as f64 + 1.0) * DT;
        let sp = Setpoint::new(
            Vec3::new(0.5 * a * s * s, 0.0, 1.0),
            Vec3::new(a * s, 0.0, 0.0),
            Vec3::new(a, 0.0, 0.0),
            0.0,
        )
        .unwrap();
        b.fly(DT, Some(sp));
        worst = worst.max((b.cf.state.pos_world - sp.pos_world()).norm());
    }
    assert!(worst < 0.02, "tracking error {worst}");
}

#[test]
fn tilt_is_limited() {
    let mut cf = CrazyflieSim::hovering(Vec3::new(0.0, 0.0, 1.0), 0, 20.0).unwrap();
    let far = Setpoint::new(Vec3::new(0.0, 0.0, 1.0), Vec3::zeros(), Vec3::new(50.0, 0.0, 0.0), 0.0).unwrap();
    for k in 1..=300 {
        cf.set_setpoint(k * DT_NS, far);
        cf.step(k * DT_NS, DT, &Vec3::zeros());
    }
    assert!(cf.state.rpy_rad.y <= 20f64.to_radians() + 1e-6, "pitch {}", cf.state.rpy_rad.y);
}

#[test]
fn watchdog_levels_out_holding_height_then_cuts_the_motors_and_the_fall_is_a_crash() {
    let mut b = Bench::hovering(1.0);
    let tilted = Setpoint::new(Vec3::new(1.0, 0.0, 1.0), Vec3::zeros(), Vec3::new(2.0, 0.0, 0.0), 0.0).unwrap();
    b.fly(0.2, Some(tilted));
    assert!(b.cf.state.rpy_rad.y > 0.05);
    b.fly(0.8, None);
    assert_eq!(b.cf.supervisor_state(), SupervisorState::WarningLevelOut);
    assert!(b.cf.state.rpy_rad.y.abs() < 0.01 && !b.cf.is_locked());
    assert!((b.z() - 1.0).abs() < 0.05, "level-out holds the height: {}", b.z());
    b.fly(2.0, None);
    assert!(b.cf.is_locked() && !b.cf.is_armed());
    assert_eq!(b.z(), 0.0);
    let [c] = b.crashes.as_slice() else { panic!("{:?}", b.crashes) };
    assert_eq!(c.cause, CrashCause::Watchdog);
    assert!(c.impact_mps > 3.0, "a fall from about 1 m: {}", c.impact_mps);
}

#[test]
fn a_ground_spawned_drone_ignores_setpoints_until_armed() {
    let mut b = Bench::on_ground(0.2);
    assert_eq!((b.z(), b.cf.state.pos_world.x), (0.2, 0.5));
    assert_eq!(b.cf.supervisor_state(), SupervisorState::PreFlChecksPassed);
    let up = Setpoint::hover(Vec3::new(0.5, -0.5, 1.0)).unwrap();
    b.fly(1.0, Some(up));
    assert_eq!((b.z(), b.cf.motors_on()), (0.2, false));
    assert_eq!(b.cf.ignored_setpoints(), 500);
    assert_eq!(b.cf.info_bitfield() & 0x03, 0x01, "can be armed, not armed");
    assert!(b.cf.request_arming(true));
    b.fly(3.0, Some(up));
    assert!((b.z() - 1.0).abs() < 0.01 && b.cf.is_flying(), "{}", b.z());
    assert_eq!(b.cf.info_bitfield() & 0x1a, 0x1a, "armed, can fly, flying");
    assert_eq!(b.cf.ignored_setpoints(), 502, "two more while the motors spun up");
    assert!(b.crashes.is_empty());
}

#[test]
fn high_level_commands_are_refused_while_the_drone_may_not_fly() {
    let mut b = Bench::on_ground(0.0);
    assert_eq!(b.cf.hl_takeoff(0, 1.0, None, 2.0), Err(HlError::Busy));
    assert_eq!(b.cf.hl_land(0, 0.0, None, 2.0), Err(HlError::Busy));
    assert_eq!(HlError::Busy.code(), 16);
    b.arm();
    assert_eq!(b.cf.hl_takeoff(b.t, 1.0, None, 2.0), Ok(()));
    assert_eq!(b.cf.hl_takeoff(b.t, 1.5, None, 2.0), Err(HlError::Rejected), "take-off only from idle");
    b.fly(0.5, None);
    assert_eq!(b.cf.hl_land(b.t, 0.0, None, 2.0), Ok(()));
    assert_eq!(b.cf.hl_land(b.t, 0.0, None, 2.0), Err(HlError::Rejected), "already landing");
}

#[test]
fn take_off_flies_the_planned_polynomial_from_the_state_estimate() {
    let mut b = Bench::on_ground(0.1);
    b.arm();
    let t0 = b.t;
    b.cf.hl_takeoff(t0, 1.1, None, 2.0).unwrap();
    let plan = *b.cf.hl_trajectory().unwrap();
    assert_eq!(plan.eval(t0).pos_world, Vec3::new(0.5, -0.5, 0.1), "from where the drone is");
    let mut worst = 0.0f64;
    for _ in 0..150 {
        b.fly(0.02, None);
        worst = worst.max((b.cf.state.pos_world - plan.eval(b.t).pos_world).norm());
    }
    assert!(worst < 0.05, "tracks the 7th-order take-off: {worst}");
    b.fly(3.0, None);
    assert!((b.z() - 1.1).abs() < 0.01 && b.cf.is_flying());
    assert_eq!(b.cf.planner_state(), PlannerState::Flying);
    assert_eq!(b.cf.info_bitfield() & 0x0300, 0x0300, "HL active, trajectory finished");
}

#[test]
fn the_watchdog_does_not_trip_while_the_high_level_commander_flies() {
    let mut b = Bench::on_ground(0.0);
    b.arm();
    b.cf.hl_takeoff(b.t, 1.0, None, 1.0).unwrap();
    b.fly(6.0, None);
    assert_eq!(b.cf.supervisor_state(), SupervisorState::Flying);
    assert!((b.z() - 1.0).abs() < 0.01);
}

#[test]
fn a_landing_ends_with_the_motors_off_then_the_supervisor_disarms() {
    let mut b = Bench::on_ground(0.0);
    b.arm();
    b.cf.hl_takeoff(b.t, 1.0, None, 2.0).unwrap();
    b.fly(3.0, None);
    b.cf.hl_land(b.t, 0.0, None, 3.0).unwrap();
    b.fly(3.1, None);
    assert_eq!(b.cf.planner_state(), PlannerState::Idle);
    assert!(!b.cf.motors_on() && b.z() < 0.01, "z {}", b.z());
    b.fly(2.0, None);
    assert_eq!(b.cf.supervisor_state(), SupervisorState::Landed);
    b.fly(3.1, None);
    assert!(!b.cf.is_armed() && !b.cf.is_locked());
    assert_eq!(b.cf.supervisor_state(), SupervisorState::PreFlChecksPassed);
    assert!(b.crashes.is_empty(), "{:?}", b.crashes);
}

#[test]
fn streamed_setpoints_override_the_high_level_commander_and_stop_its_plan() {
    let mut b = Bench::on_ground(0.0);
    b.arm();
    b.cf.hl_takeoff(b.t, 1.0, None, 2.0).unwrap();
    b.fly(0.5, None);
    let held = Setpoint::hover(Vec3::new(0.5, -0.5, 0.3)).unwrap();
    b.fly(3.0, Some(held));
    assert_eq!(b.cf.planner_state(), PlannerState::Idle, "a CRTP setpoint stops the planner");
    assert!((b.z() - 0.3).abs() < 0.01, "{}", b.z());
    // A landing commanded while streaming has lower priority: nothing changes ...
    b.cf.hl_land(b.t, 0.0, None, 2.0).unwrap();
    b.fly(1.0, Some(held));
    assert!((b.z() - 0.3).abs() < 0.01);
}

#[test]
fn notify_setpoints_stop_hands_back_to_the_high_level_commander_at_once() {
    let mut b = Bench::hovering(1.0);
    b.fly(1.0, Some(hover(1.0)));
    b.cf.notify_setpoints_stop();
    b.cf.hl_land(b.t, 0.0, None, 2.0).unwrap();
    let plan = *b.cf.hl_trajectory().unwrap();
    assert!((plan.eval(b.t).pos_world.z - 1.0).abs() < 1e-3, "planned from the state estimate");
    b.fly(2.5, None);
    assert!(b.z() < 0.01 && !b.cf.motors_on() && b.crashes.is_empty(), "z {} {:?}", b.z(), b.crashes);
}

#[test]
fn notify_setpoints_stop_with_nothing_planned_drops_the_drone() {
    let mut b = Bench::hovering(1.0);
    b.fly(1.0, Some(hover(1.0)));
    b.cf.notify_setpoints_stop();
    b.fly(1.0, None);
    let [c] = b.crashes.as_slice() else { panic!("{:?}", b.crashes) };
    assert_eq!(c.cause, CrashCause::HighLevelStop);
}

#[test]
fn a_high_level_stop_in_the_air_is_a_crash() {
    let mut b = Bench::on_ground(0.0);
    b.arm();
    b.cf.hl_takeoff(b.t, 0.5, None, 1.0).unwrap();
    b.fly(2.0, None);
    b.cf.hl_stop();
    b.fly(1.0, None);
    assert_eq!(b.crashes.iter().map(|c| c.cause).collect::<Vec<_>>(), [CrashCause::HighLevelStop]);
    assert!(b.cf.is_crashed() && b.cf.supervisor_state() == SupervisorState::Crashed);
    assert!(!b.cf.request_arming(true), "a crashed drone cannot be armed");
    assert!(b.cf.request_crash_recovery());
    b.fly(0.01, None);
    assert!(b.cf.request_arming(true));
}

#[test]
fn a_gentle_streamed_landing_then_a_stop_is_not_a_crash_but_silence_then_locks() {
    let mut b = Bench::hovering(1.0);
    b.fly(0.5, Some(hover(1.0)));
    b.descend(0.3);
    assert!(b.cf.on_floor() && b.cf.motors_on());
    b.cf.stop_setpoint(b.t);
    b.fly(0.1, None);
    assert!(!b.cf.motors_on() && !b.cf.is_locked());
    assert!(b.crashes.is_empty(), "{:?}", b.crashes);
    // The firmware's watchdog still runs: the supervisor calls the drone flying for 2 s after
    // thrust went idle, and one stop setpoint followed by silence locks it.
    b.fly(2.0, None);
    assert!(b.cf.is_locked());
    assert!(b.crashes.is_empty());
}

#[test]
fn a_streamed_stop_keeps_the_drone_unlocked_and_a_new_setpoint_spins_the_motors_again() {
    let mut b = Bench::hovering(1.0);
    b.fly(0.5, Some(hover(1.0)));
    b.descend(0.3);
    for _ in 0..50 {
        b.cf.stop_setpoint(b.t);
        b.fly(0.02, None);
    }
    assert!(!b.cf.motors_on() && !b.cf.is_locked());
    b.fly(2.0, Some(hover(0.5)));
    assert!((b.z() - 0.5).abs() < 0.01 && b.crashes.is_empty(), "{} {:?}", b.z(), b.crashes);
}

#[test]
fn a_stop_setpoint_in_the_air_is_a_crash() {
    let mut b = Bench::hovering(0.5);
    b.fly(0.5, Some(hover(0.5)));
    b.cf.stop_setpoint(b.t);
    b.fly(1.0, None);
    let [c] = b.crashes.as_slice() else { panic!("{:?}", b.crashes) };
    assert_eq!(c.cause, CrashCause::StopSetpoint);
    assert!((c.impact_mps - (2.0 * 9.81 * 0.5f64).sqrt()).abs() < 0.1, "{}", c.impact_mps);
}

#[test]
fn an_emergency_stop_in_the_air_locks_and_is_a_crash() {
    let mut b = Bench::hovering(1.0);
    b.fly(0.2, Some(hover(1.0)));
    b.cf.emergency_stop();
    b.fly(1.0, Some(hover(1.0)));
    assert!(b.cf.is_locked() && b.z() == 0.0);
    assert_eq!(b.crashes.iter().map(|c| c.cause).collect::<Vec<_>>(), [CrashCause::EmergencyStop]);
}

#[test]
fn flying_into_the_floor_fast_is_a_crash_even_with_the_motors_on() {
    let mut b = Bench::hovering(1.0);
    let down = Setpoint::new(Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, -3.0), Vec3::zeros(), 0.0).unwrap();
    b.fly(1.5, Some(down));
    let [c] = b.crashes.as_slice() else { panic!("{:?}", b.crashes) };
    assert_eq!(c.cause, CrashCause::Impact);
    assert!(c.impact_mps > 1.0);
}

#[test]
fn the_battery_drains_only_while_the_motors_produce_thrust() {
    let battery = crate::BatterySim { drain_v_per_s: 0.01, ..Default::default() }.battery("x");
    let mut b = Bench::on_ground(0.0);
    b.cf = b.cf.clone().with_battery(battery);
    b.fly(10.0, None);
    assert_eq!(b.cf.battery_v(), 4.15);
    b.arm();
    b.cf.hl_takeoff(b.t, 1.0, None, 1.0).unwrap();
    b.fly(10.0, None);
    assert!((b.cf.battery_v() - 4.05).abs() < 1e-3, "{}", b.cf.battery_v());
}

#[test]
fn an_external_autopilot_drives_the_motors_directly() {
    let mut b = Bench::on_ground(0.0);
    b.cf.drive(Drive::Track(Setpoint::hover(Vec3::new(0.5, -0.5, 1.0)).unwrap()));
    b.fly(3.0, None);
    assert!((b.z() - 1.0).abs() < 0.01);
    b.cf.drive(Drive::MotorsOff);
    b.fly(1.0, None);
    assert_eq!(b.crashes.iter().map(|c| c.cause).collect::<Vec<_>>(), [CrashCause::Disarmed]);
}

#[test]
fn the_emergency_stop_watchdog_stops_the_drone_a_second_after_its_last_keep_alive() {
    let mut b = Bench::hovering(1.0);
    b.fly(0.1, Some(hover(1.0)));
    b.cf.emergency_stop_watchdog(b.t);
    b.fly(0.9, Some(hover(1.0)));
    b.cf.emergency_stop_watchdog(b.t);
    b.fly(0.99, Some(hover(1.0)));
    assert!(!b.cf.is_locked());
    b.fly(0.02, Some(hover(1.0)));
    assert!(b.cf.is_locked());
}
