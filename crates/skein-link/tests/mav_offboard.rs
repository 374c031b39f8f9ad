//! OffboardSequencer transitions once the station has engaged it: happy paths (PX4, ArduCopter),
//! NACK and retry exhaustion, stream stopped before engage, heartbeat loss, leaving the mode.
//! (Standby before `engage`, disarming and the end of a flight: `mav_lifecycle.rs`.)

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_link::mav::{
    Autopilot, Endpoint, MavCmd, MavMessage, MavResult, OffboardFailure, OffboardSequencer, OffboardState,
    VehicleReport,
};
use skein_types::{State, Vec3};

const MS: u64 = 1_000_000;

fn hb(autopilot: Autopilot, armed: bool, mode: bool) -> VehicleReport {
    VehicleReport::Heartbeat { autopilot, armed, custom_mode: 0, offboard_or_guided: mode }
}

fn ack(command: MavCmd, result: MavResult) -> VehicleReport {
    VehicleReport::CommandAck { command, result }
}

/// Drives a sequencer on a 50 ms clock, streaming setpoints when it wants them and sending a
/// heartbeat every 500 ms; `vehicle` answers each command (returning reports to feed back).
struct Sim {
    seq: OffboardSequencer,
    t: u64,
    stream: bool,
    sent: Vec<(u64, MavCmd, [f32; 7], u8)>,
}

impl Sim {
    /// Engaged by the station at t = 0 (before the first heartbeat).
    fn new() -> Self {
        let mut seq = OffboardSequencer::new(Endpoint::autopilot(1));
        seq.engage(0);
        Sim { seq, t: 0, stream: true, sent: Vec::new() }
    }

    fn run_until(
        &mut self,
        t_end: u64,
        state: &mut dyn FnMut(u64) -> VehicleReport,
        vehicle: &mut dyn FnMut(MavCmd, &[f32; 7]) -> Vec<VehicleReport>,
    ) {
        while self.t <= t_end {
            let t = self.t;
            if self.stream && self.seq.wants_setpoints() {
                self.seq.on_setpoint_sent(t);
            }
            if t.is_multiple_of(500 * MS) {
                self.seq.on_report(t, &state(t));
            }
            while let Some(m) = self.seq.poll(t) {
                let MavMessage::COMMAND_LONG(c) = m else { panic!("only commands") };
                assert_eq!((c.target_system, c.target_component), (1, 1));
                let p = [c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7];
                self.sent.push((t, c.command, p, c.confirmation));
                for r in vehicle(c.command, &p) {
                    self.seq.on_report(t, &r);
                }
            }
            self.t += 50 * MS;
        }
    }
}

#[test]
fn px4_happy_path() {
    let mut sim = Sim::new();
    assert_eq!(sim.seq.state(), OffboardState::WaitingForHeartbeat);
    let armed_p = std::cell::Cell::new(false);
    let offboard_p = std::cell::Cell::new(false);
    sim.run_until(5000 * MS, &mut |_| hb(Autopilot::Px4, armed_p.get(), offboard_p.get()), &mut |cmd, p| {
        match cmd {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                assert_eq!((p[0], p[1]), (1.0, 6.0));
                offboard_p.set(true);
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                assert_eq!(p[0], 1.0);
                armed_p.set(true);
            }
            other => panic!("unexpected {other:?}"),
        }
        vec![ack(cmd, MavResult::MAV_RESULT_ACCEPTED)]
    });
    assert!(armed_p.get() && offboard_p.get());
    assert_eq!(sim.seq.state(), OffboardState::Engaged);
    assert_eq!(sim.seq.autopilot(), Some(Autopilot::Px4));
    // Mode requested only after >= 1 s of streaming (streaming started at t = 0).
    assert_eq!(sim.sent.len(), 2);
    assert!(sim.sent[0].0 >= 1000 * MS, "{:?}", sim.sent);
    assert_eq!(sim.sent[1].1, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
}

#[test]
fn px4_waits_in_warmup_without_stream() {
    let mut sim = Sim::new();
    sim.stream = false;
    sim.run_until(3000 * MS, &mut |_| hb(Autopilot::Px4, false, false), &mut |_, _| panic!("no command expected"));
    assert_eq!(sim.seq.state(), OffboardState::WarmingUp);
}

#[test]
fn nack_then_retry_exhaustion() {
    let mut sim = Sim::new();
    sim.run_until(6000 * MS, &mut |_| hb(Autopilot::Px4, false, false), &mut |cmd, _| {
        vec![ack(cmd, MavResult::MAV_RESULT_TEMPORARILY_REJECTED)]
    });
    assert_eq!(
        sim.seq.state(),
        OffboardState::Failed(OffboardFailure::Rejected {
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            result: MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        })
    );
    assert_eq!(sim.sent.len(), 5, "max 5 tries");
    let confirmations: Vec<u8> = sim.sent.iter().map(|s| s.3).collect();
    assert_eq!(confirmations, vec![0, 1, 2, 3, 4]);
    for w in sim.sent.windows(2) {
        assert_eq!(w[1].0 - w[0].0, 500 * MS, "retry every 0.5 s");
    }
}

#[test]
fn no_ack_exhaustion() {
    let mut sim = Sim::new();
    sim.run_until(6000 * MS, &mut |_| hb(Autopilot::Px4, false, false), &mut |_, _| vec![]);
    assert_eq!(
        sim.seq.state(),
        OffboardState::Failed(OffboardFailure::NoAck { command: MavCmd::MAV_CMD_DO_SET_MODE, tries: 5 })
    );
}

#[test]
fn lost_ack_confirmed_by_heartbeat() {
    let mut sim = Sim::new();
    let offboard = std::cell::Cell::new(false);
    let armed = std::cell::Cell::new(false);
    sim.run_until(5000 * MS, &mut |_| hb(Autopilot::Px4, armed.get(), offboard.get()), &mut |cmd, _| {
        match cmd {
            MavCmd::MAV_CMD_DO_SET_MODE => offboard.set(true),
            _ => armed.set(true),
        }
        vec![] // ACKs lost
    });
    assert_eq!(sim.seq.state(), OffboardState::Engaged);
}

#[test]
fn stream_stopped_before_engage() {
    let mut sim = Sim::new();
    // Mode accepted, arming never answered; the stream stops while arming.
    sim.run_until(1200 * MS, &mut |_| hb(Autopilot::Px4, false, false), &mut |cmd, _| {
        if cmd == MavCmd::MAV_CMD_DO_SET_MODE { vec![ack(cmd, MavResult::MAV_RESULT_ACCEPTED)] } else { vec![] }
    });
    assert_eq!(sim.seq.state(), OffboardState::Arming);
    sim.stream = false;
    sim.run_until(2000 * MS, &mut |_| hb(Autopilot::Px4, false, true), &mut |_, _| vec![]);
    assert_eq!(sim.seq.state(), OffboardState::Failed(OffboardFailure::StreamStopped));
}

#[test]
fn warmup_restarts_after_a_gap() {
    let mut seq = OffboardSequencer::new(Endpoint::autopilot(1));
    seq.on_report(0, &hb(Autopilot::Px4, false, false));
    seq.engage(0);
    for t in (0..=800).step_by(100) {
        seq.on_setpoint_sent(t * MS);
        assert!(seq.poll(t * MS).is_none());
    }
    // 0.6 s gap breaks the stream: 1 s counts again from 1.4 s.
    for t in (1400..=2300).step_by(100) {
        seq.on_setpoint_sent(t * MS);
        assert!(seq.poll(t * MS).is_none(), "at {t} ms");
    }
    seq.on_setpoint_sent(2400 * MS);
    assert!(matches!(seq.poll(2400 * MS), Some(MavMessage::COMMAND_LONG(_))));
    assert_eq!(seq.state(), OffboardState::RequestingMode);
}

#[test]
fn heartbeat_lost_and_left_mode() {
    let mut seq = OffboardSequencer::new(Endpoint::autopilot(1));
    seq.on_report(0, &hb(Autopilot::Px4, false, false));
    seq.on_setpoint_sent(0);
    seq.on_setpoint_sent(400 * MS);
    assert!(seq.poll(2900 * MS).is_none());
    assert!(seq.poll(3000 * MS).is_none());
    assert_eq!(seq.state(), OffboardState::Failed(OffboardFailure::HeartbeatLost));

    // Engaged, then a heartbeat well after arming shows another mode.
    let mut sim = Sim::new();
    let engaged = std::cell::Cell::new(false);
    sim.run_until(3000 * MS, &mut |_| hb(Autopilot::Px4, engaged.get(), engaged.get()), &mut |cmd, _| {
        engaged.set(true);
        vec![ack(cmd, MavResult::MAV_RESULT_ACCEPTED)]
    });
    assert_eq!(sim.seq.state(), OffboardState::Engaged);
    sim.run_until(6000 * MS, &mut |_| hb(Autopilot::Px4, true, false), &mut |_, _| vec![]);
    assert_eq!(sim.seq.state(), OffboardState::Failed(OffboardFailure::LeftMode));
}

#[test]
fn unsupported_autopilot() {
    let mut seq = OffboardSequencer::new(Endpoint::autopilot(1));
    seq.on_report(0, &hb(Autopilot::Other, false, false));
    assert_eq!(seq.state(), OffboardState::Failed(OffboardFailure::UnsupportedAutopilot));
}

#[test]
fn ardupilot_guided_arm_takeoff() {
    let mut sim = Sim::new();
    let guided = std::cell::Cell::new(false);
    let armed = std::cell::Cell::new(false);
    let z = std::cell::Cell::new(0.0f64);
    let climbing = std::cell::Cell::new(false);
    let mut report = |t: u64| {
        if climbing.get() {
            z.set((z.get() + 0.1).min(1.0));
        }
        if t.is_multiple_of(1000 * MS) {
            hb(Autopilot::ArduPilot, armed.get(), guided.get())
        } else {
            VehicleReport::LocalPosition { state: State::at_rest(Vec3::new(0.0, 0.0, z.get())), time_boot_ms: 0 }
        }
    };
    let mut order = Vec::new();
    sim.run_until(8000 * MS, &mut report, &mut |cmd, p| {
        order.push(cmd);
        match cmd {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                assert_eq!((p[0], p[1]), (1.0, 4.0), "GUIDED");
                guided.set(true);
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => armed.set(true),
            MavCmd::MAV_CMD_NAV_TAKEOFF => {
                assert_eq!(p[6], 1.0);
                climbing.set(true);
            }
            other => panic!("unexpected {other:?}"),
        }
        vec![ack(cmd, MavResult::MAV_RESULT_ACCEPTED)]
    });
    assert_eq!(
        order,
        vec![MavCmd::MAV_CMD_DO_SET_MODE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavCmd::MAV_CMD_NAV_TAKEOFF]
    );
    assert_eq!(sim.seq.state(), OffboardState::Engaged);
    assert!(sim.seq.wants_setpoints());
    // No warm-up for ArduPilot: engaged before it, the mode is requested at the first heartbeat.
    assert_eq!(sim.sent[0].0, 0);
}

#[test]
fn ardupilot_takeoff_timeout() {
    let mut sim = Sim::new();
    sim.run_until(
        20_000 * MS,
        &mut |t| {
            if t.is_multiple_of(1000 * MS) {
                hb(Autopilot::ArduPilot, t > 0, true)
            } else {
                VehicleReport::LocalPosition { state: State::at_rest(Vec3::zeros()), time_boot_ms: 0 }
            }
        },
        &mut |cmd, _| vec![ack(cmd, MavResult::MAV_RESULT_ACCEPTED)],
    );
    assert!(!sim.seq.wants_setpoints());
    assert_eq!(sim.seq.state(), OffboardState::Failed(OffboardFailure::TakeoffTimeout));
}
