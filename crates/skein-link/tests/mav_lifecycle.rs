//! The flight lifecycle in the OffboardSequencer (pure, time as an argument): nothing before
//! `engage`, disarm confirmed by HEARTBEAT, auto-disarm after landing as a clean end, disarm in
//! the air or before take-off as failures, the emergency stop, and no re-arming afterwards.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_link::mav::{
    Autopilot, Endpoint, LandedState, MavCmd, MavMessage, MavResult, OffboardFailure, OffboardSequencer, OffboardState,
    VehicleReport,
};

const MS: u64 = 1_000_000;
const FORCE: f32 = 21196.0;

/// A vehicle after PX4's rules: offboard needs the stream, disarm is refused unless on the
/// ground (or forced), COMMAND_ACK for every command.
struct Vehicle {
    autopilot: Autopilot,
    armed: bool,
    offboard: bool,
    landed: LandedState,
    /// Answer nothing (lost ACKs and a silent vehicle alike).
    mute: bool,
}

impl Vehicle {
    fn px4() -> Self {
        Vehicle { autopilot: Autopilot::Px4, armed: false, offboard: false, landed: LandedState::OnGround, mute: false }
    }

    fn heartbeat(&self) -> VehicleReport {
        let mode = self.offboard;
        VehicleReport::Heartbeat {
            autopilot: self.autopilot,
            armed: self.armed,
            custom_mode: 0,
            offboard_or_guided: mode,
        }
    }

    fn command(&mut self, cmd: MavCmd, p: &[f32; 7]) -> Vec<VehicleReport> {
        let result = match (cmd, p[0], p[1]) {
            (MavCmd::MAV_CMD_DO_SET_MODE, ..) => {
                self.offboard = true;
                MavResult::MAV_RESULT_ACCEPTED
            }
            (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, _) => {
                self.armed = true;
                MavResult::MAV_RESULT_ACCEPTED
            }
            (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, _, magic)
                if magic == FORCE || self.landed == LandedState::OnGround =>
            {
                self.armed = false;
                MavResult::MAV_RESULT_ACCEPTED
            }
            (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ..) => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        if self.mute { vec![] } else { vec![VehicleReport::CommandAck { command: cmd, result }] }
    }
}

/// One command the sequencer sent: time, command, params.
type Sent = (u64, MavCmd, [f32; 7]);

/// The station's side on a 50 ms clock: setpoints while `stream`, the vehicle's HEARTBEAT and
/// EXTENDED_SYS_STATE every 500 ms (unless muted), every command answered at once.
struct Run {
    seq: OffboardSequencer,
    vehicle: Vehicle,
    t: u64,
    stream: bool,
    sent: Vec<Sent>,
}

impl Run {
    fn new(vehicle: Vehicle) -> Self {
        Run { seq: OffboardSequencer::new(Endpoint::autopilot(1)), vehicle, t: 0, stream: true, sent: Vec::new() }
    }

    /// Run up to and including `t_end`.
    fn until(&mut self, t_end: u64) {
        while self.t <= t_end {
            let t = self.t;
            if self.stream && self.seq.wants_setpoints() {
                self.seq.on_setpoint_sent(t);
            }
            if t.is_multiple_of(500 * MS) && !self.vehicle.mute {
                self.seq.on_report(t, &VehicleReport::ExtendedSysState { landed: self.vehicle.landed });
                self.seq.on_report(t, &self.vehicle.heartbeat());
            }
            while let Some(m) = self.seq.poll(t) {
                let MavMessage::COMMAND_LONG(c) = m else { panic!("only commands") };
                let p = [c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7];
                self.sent.push((t, c.command, p));
                for r in self.vehicle.command(c.command, &p) {
                    self.seq.on_report(t, &r);
                }
            }
            self.t += 50 * MS;
        }
    }

    fn sent_since(&self, t: u64) -> Vec<Sent> {
        self.sent.iter().filter(|s| s.0 >= t).copied().collect()
    }

    /// A PX4 engaged at `t_engage` and flying in the air by 4 s.
    fn flying() -> Run {
        let mut run = Run::new(Vehicle::px4());
        run.until(1500 * MS);
        run.seq.engage(run.t);
        run.until(3000 * MS);
        assert_eq!(run.seq.state(), OffboardState::Engaged);
        run.vehicle.landed = LandedState::InAir;
        run.until(4000 * MS);
        run
    }
}

fn is_arm(s: &Sent) -> bool {
    s.1 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && s.2[0] == 1.0
}

fn is_disarm(s: &Sent, magic: f32) -> bool {
    s.1 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && s.2[0] == 0.0 && s.2[1] == magic
}

#[test]
fn px4_sends_nothing_before_engage_then_engages_at_once_on_a_warm_stream() {
    let mut run = Run::new(Vehicle::px4());
    run.until(3000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Standby);
    assert!(run.sent.is_empty(), "{:?}", run.sent);
    assert!(!run.vehicle.armed && !run.vehicle.offboard);
    assert_eq!(run.seq.landed_state(), Some(LandedState::OnGround));
    run.seq.engage(3025 * MS);
    assert_eq!(run.seq.engaged_at_ns(), Some(3025 * MS));
    assert_eq!(run.seq.state(), OffboardState::WarmingUp);
    run.until(4000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Engaged);
    assert_eq!(run.sent[0].1, MavCmd::MAV_CMD_DO_SET_MODE);
    assert_eq!(run.sent[0].0, 3050 * MS, "the stream was warm long before: at the next poll");
    assert!(is_arm(&run.sent[1]));
}

#[test]
fn px4_engaged_on_a_fresh_stream_still_waits_one_second() {
    let mut run = Run::new(Vehicle::px4());
    run.stream = false;
    run.until(1000 * MS);
    run.seq.engage(run.t);
    run.stream = true;
    run.until(3000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Engaged);
    assert!(run.sent[0].0 >= 2050 * MS, "stream started at 1.05 s: {:?}", run.sent);
}

#[test]
fn ardupilot_also_waits_for_engage() {
    let mut run = Run::new(Vehicle { autopilot: Autopilot::ArduPilot, ..Vehicle::px4() });
    run.until(5000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Standby);
    assert!(run.sent.is_empty());
    run.seq.engage(run.t);
    assert_eq!(run.seq.state(), OffboardState::RequestingMode);
    run.until(5500 * MS);
    assert_eq!(run.sent[0], (5050 * MS, MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
}

#[test]
fn engage_before_the_first_heartbeat_takes_effect_at_it_and_only_once() {
    let mut seq = OffboardSequencer::new(Endpoint::autopilot(1));
    seq.engage(10 * MS);
    seq.engage(20 * MS);
    assert_eq!((seq.state(), seq.engaged_at_ns()), (OffboardState::WaitingForHeartbeat, Some(10 * MS)));
    seq.on_report(30 * MS, &Vehicle::px4().heartbeat());
    assert_eq!(seq.state(), OffboardState::WarmingUp);
}

#[test]
fn disarm_after_landing_is_confirmed_by_the_heartbeat() {
    let mut run = Run::flying();
    run.vehicle.landed = LandedState::OnGround;
    run.until(4500 * MS);
    run.seq.disarm(4525 * MS);
    assert_eq!(run.seq.state(), OffboardState::Disarming);
    run.stream = false; // no setpoints needed any more
    run.until(4950 * MS);
    assert!(!run.vehicle.armed, "disarm sent and accepted");
    assert_eq!(run.seq.state(), OffboardState::Disarming, "accepted, not yet confirmed by a heartbeat");
    run.until(6000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Disarmed);
    let after = run.sent_since(4500 * MS);
    assert_eq!(after.len(), 1, "accepted once, not resent: {after:?}");
    assert!(is_disarm(&after[0], 0.0));
}

#[test]
fn a_refused_disarm_is_retried_then_fails_and_a_later_auto_disarm_still_ends_it() {
    let mut run = Run::flying();
    run.seq.disarm(run.t);
    run.until(7000 * MS);
    assert_eq!(
        run.seq.state(),
        OffboardState::Failed(OffboardFailure::Rejected {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            result: MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        })
    );
    let tries = run.sent_since(4000 * MS);
    assert_eq!(tries.len(), 5, "{tries:?}");
    assert!(tries.iter().all(|s| is_disarm(s, 0.0)));
    // Then the vehicle lands and disarms by itself (PX4: COM_DISARM_LAND).
    run.vehicle.landed = LandedState::OnGround;
    run.vehicle.armed = false;
    run.until(8000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Disarmed);
}

#[test]
fn an_accepted_disarm_contradicted_by_heartbeats_is_sent_again() {
    let mut run = Run::flying();
    run.vehicle.landed = LandedState::OnGround;
    run.vehicle.mute = true;
    run.seq.disarm(run.t);
    run.until(4100 * MS);
    let first = run.sent_since(4000 * MS);
    assert_eq!(first.len(), 1);
    // The ACK arrives, but the vehicle stays armed (say it re-armed at once).
    run.seq.on_report(
        4100 * MS,
        &VehicleReport::CommandAck {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            result: MavResult::MAV_RESULT_ACCEPTED,
        },
    );
    run.vehicle.armed = true;
    let hb = run.vehicle.heartbeat();
    run.seq.on_report(4600 * MS, &hb);
    assert!(run.seq.poll(4700 * MS).is_none(), "inside the grace: waiting for confirmation");
    run.seq.on_report(5200 * MS, &hb);
    let again = run.seq.poll(5200 * MS);
    assert!(matches!(again, Some(MavMessage::COMMAND_LONG(c)) if c.param1 == 0.0 && c.confirmation == 1));
}

#[test]
fn auto_disarm_on_the_ground_after_a_flight_is_a_clean_end() {
    let mut run = Run::flying();
    run.vehicle.landed = LandedState::OnGround;
    run.until(5000 * MS);
    // PX4 disarms 2 s after landing (COM_DISARM_LAND) and may leave offboard as it does.
    run.vehicle.armed = false;
    run.vehicle.offboard = false;
    run.until(6000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Disarmed);
    run.stream = false;
    run.until(10_000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Disarmed, "a finished sequence does not fail");
}

#[test]
fn a_disarm_in_the_air_is_a_failure() {
    let mut run = Run::flying();
    run.vehicle.armed = false;
    run.until(5000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Failed(OffboardFailure::Disarmed));
}

#[test]
fn a_disarm_without_any_landed_state_is_a_failure() {
    let mut seq = OffboardSequencer::new(Endpoint::autopilot(1));
    let mut v = Vehicle::px4();
    seq.on_report(0, &v.heartbeat());
    seq.engage(0);
    for t in (0..=3000).step_by(50) {
        seq.on_setpoint_sent(t * MS);
        if t % 500 == 0 {
            seq.on_report(t * MS, &v.heartbeat());
        }
        while let Some(MavMessage::COMMAND_LONG(c)) = seq.poll(t * MS) {
            let p = [c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7];
            for r in v.command(c.command, &p) {
                seq.on_report(t * MS, &r);
            }
        }
    }
    assert_eq!(seq.state(), OffboardState::Engaged);
    v.armed = false;
    seq.on_report(3500 * MS, &v.heartbeat());
    assert_eq!(seq.state(), OffboardState::Failed(OffboardFailure::Disarmed));
}

#[test]
fn a_disarm_on_the_ground_before_take_off_is_a_failure() {
    let mut run = Run::new(Vehicle::px4());
    run.until(1500 * MS);
    run.seq.engage(run.t);
    run.until(4000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Engaged);
    // PX4's COM_DISARM_PRFLT: armed but no take-off within 10 s.
    run.vehicle.armed = false;
    run.until(5000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Failed(OffboardFailure::DisarmedBeforeTakeoff));
}

#[test]
fn after_the_end_nothing_arms_again() {
    let mut run = Run::flying();
    run.vehicle.landed = LandedState::OnGround;
    run.seq.disarm(run.t);
    run.until(6000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Disarmed);
    let n = run.sent.len();
    run.seq.engage(run.t);
    run.seq.disarm(run.t);
    run.until(12_000 * MS);
    assert_eq!(run.sent.len(), n, "{:?}", run.sent_since(6000 * MS));
    assert_eq!(run.seq.state(), OffboardState::Disarmed);
    // Armed again from elsewhere (a pilot): a new StopMotors disarms it again, nothing arms it.
    run.vehicle.armed = true;
    run.until(12_500 * MS);
    run.seq.disarm(run.t);
    run.until(14_000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Disarmed);
    assert!(!run.sent_since(6000 * MS).iter().any(is_arm));
}

#[test]
fn the_emergency_stop_cancels_arming_and_ends_force_disarmed() {
    let mut run = Run::new(Vehicle::px4());
    run.vehicle.mute = true; // nothing answers the arming: it would be retried
    run.until(1000 * MS);
    run.seq.on_report(run.t, &Vehicle::px4().heartbeat());
    run.seq.engage(run.t);
    run.until(2300 * MS);
    run.seq.on_report(
        2300 * MS,
        &VehicleReport::CommandAck { command: MavCmd::MAV_CMD_DO_SET_MODE, result: MavResult::MAV_RESULT_ACCEPTED },
    );
    run.until(2400 * MS);
    assert_eq!(run.seq.state(), OffboardState::Arming);
    run.seq.emergency_stop(2420 * MS);
    run.seq.emergency_stop(2430 * MS);
    run.until(2600 * MS);
    let after = run.sent_since(2420 * MS);
    assert_eq!(after.len(), 1, "{after:?}");
    assert!(is_disarm(&after[0], FORCE));
    run.vehicle.mute = false;
    run.vehicle.armed = false;
    run.until(3500 * MS);
    assert_eq!(run.seq.state(), OffboardState::Failed(OffboardFailure::EmergencyStop));
    assert!(!run.sent_since(2420 * MS).iter().any(is_arm));
    run.seq.disarm(run.t);
    assert_eq!(run.seq.state(), OffboardState::Failed(OffboardFailure::EmergencyStop), "already stopped");
}

#[test]
fn a_disarm_keeps_being_sent_without_heartbeats_then_reports_them_lost() {
    let mut run = Run::new(Vehicle { mute: true, ..Vehicle::px4() });
    run.seq.disarm(0);
    run.until(3000 * MS);
    let tries = run.sent_since(0);
    assert_eq!(tries.len(), 5, "{tries:?}");
    assert!(tries.iter().all(|s| is_disarm(s, 0.0)));
    assert_eq!(tries[4].0, 2000 * MS);
    assert_eq!(run.seq.state(), OffboardState::Failed(OffboardFailure::HeartbeatLost));
}

#[test]
fn no_stream_is_needed_while_disarming() {
    let mut run = Run::flying();
    run.vehicle.landed = LandedState::OnGround;
    run.vehicle.mute = true;
    run.stream = false;
    run.seq.disarm(run.t);
    run.until(5500 * MS);
    assert_eq!(run.seq.state(), OffboardState::Disarming);
    assert_eq!(run.sent_since(4000 * MS).len(), 3, "resent every 0.5 s, no StreamStopped");
}
