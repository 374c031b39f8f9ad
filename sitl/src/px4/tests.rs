//! Tests of the PX4 / ArduCopter model.

use super::*;
use skein_link::mav::common::MavLandedState;
use skein_link::mav::{MavCodec, OffboardSequencer, OffboardState, VehicleReport, vehicle_report};

const MS: u64 = 1_000_000;
const GCS: MavHeader = MavHeader { system_id: 255, component_id: 190, sequence: 0 };

fn sp(z: f64) -> Setpoint {
    Setpoint::new(Vec3::new(1.0, 2.0, z), Vec3::new(0.5, 0.0, 0.0), Vec3::zeros(), std::f64::consts::FRAC_PI_2).unwrap()
}

fn send_sp(m: &mut Px4Model, t: u64, z: f64) {
    let msg = mav::setpoint_local_ned(&sp(z), Endpoint::autopilot(1), 0);
    assert!(m.on_message(t, &GCS, &msg).is_empty());
}

fn command(m: &mut Px4Model, t: u64, cmd: MavCmd, p: [f32; 7]) -> MavResult {
    let replies = m.on_message(t, &GCS, &mav::command_long(Endpoint::autopilot(1), cmd, p, 0));
    match replies.as_slice() {
        [MavMessage::COMMAND_ACK(a)] => {
            assert_eq!((a.command, a.target_system, a.target_component), (cmd, 255, 190));
            a.result
        }
        other => panic!("{other:?}"),
    }
}

const OFFBOARD: [f32; 7] = [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0];
const ARM: [f32; 7] = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

#[test]
fn px4_offboard_needs_a_warm_stream() {
    let mut m = Px4Model::new(Autopilot::Px4, Endpoint::autopilot(1));
    assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD), MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    for t in (0..=900).step_by(100) {
        send_sp(&mut m, t * MS, 1.0);
    }
    assert_eq!(
        command(&mut m, 900 * MS, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED
    );
    send_sp(&mut m, 1000 * MS, 1.0);
    assert_eq!(command(&mut m, 1000 * MS, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(m.mode(), FlightMode::Offboard);
    assert_eq!(m.active_setpoint(1000 * MS), None, "disarmed");
    assert_eq!(command(&mut m, 1000 * MS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(m.active_setpoint(1000 * MS), Some(sp(1.0)));
    let MavMessage::HEARTBEAT(h) = m.heartbeat() else { panic!() };
    assert_eq!((h.custom_mode >> 16) & 0xff, 6);
    assert!(h.base_mode.bits() & 0x80 != 0, "armed flag");
}

#[test]
fn px4_offboard_loss_falls_back_to_hold() {
    let mut m = Px4Model::new(Autopilot::Px4, Endpoint::autopilot(1));
    for t in (0..=1000).step_by(100) {
        send_sp(&mut m, t * MS, 1.0);
    }
    command(&mut m, 1000 * MS, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD);
    command(&mut m, 1000 * MS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
    m.tick(1900 * MS);
    assert_eq!(m.mode(), FlightMode::Offboard);
    assert!(m.active_setpoint(1900 * MS).is_some());
    m.tick(2000 * MS);
    assert_eq!((m.mode(), m.offboard_losses()), (FlightMode::Hold, 1));
    assert_eq!(m.active_setpoint(2000 * MS), None);
    assert!(m.armed());
    let MavMessage::HEARTBEAT(h) = m.heartbeat() else { panic!() };
    assert_eq!((h.custom_mode >> 16) & 0xff, 3, "POSCTL");
}

#[test]
fn commands_for_others_and_bad_params_are_handled() {
    let mut m = Px4Model::new(Autopilot::Px4, Endpoint::autopilot(1));
    let other = mav::command_long(Endpoint::autopilot(2), MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM, 0);
    assert!(m.on_message(0, &GCS, &other).is_empty());
    assert!(!m.armed());
    let nan = [f32::NAN; 7];
    assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_DO_SET_MODE, nan), MavResult::MAV_RESULT_DENIED);
    assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, nan), MavResult::MAV_RESULT_UNSUPPORTED);
    assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_NAV_TAKEOFF, nan), MavResult::MAV_RESULT_UNSUPPORTED);
    assert!(m.on_message(0, &GCS, &mav::heartbeat_gcs()).is_empty());
}

fn ardu_ready(m: &mut Px4Model) {
    m.set_state(&State::at_rest(Vec3::new(1.0, 2.0, 0.0)));
    assert_eq!(
        command(m, 0, MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(command(m, 0, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(m.custom_mode(), 4);
}

#[test]
fn ardupilot_takeoff_then_targets_then_guid_timeout() {
    let mut m = Px4Model::new(Autopilot::ArduPilot, Endpoint::autopilot(1));
    ardu_ready(&mut m);
    assert_eq!(m.active_setpoint(0), None, "landed: hold on the ground");
    let takeoff = [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, 1.5];
    assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff), MavResult::MAV_RESULT_ACCEPTED);
    let target = m.active_setpoint(0).unwrap();
    assert_eq!(target.pos_world(), Vec3::new(1.0, 2.0, 1.5));
    m.set_state(&State::at_rest(Vec3::new(1.0, 2.0, 0.5)));
    send_sp(&mut m, 100 * MS, 2.0);
    assert_eq!(m.active_setpoint(100 * MS), Some(sp(2.0)));
    let held = m.active_setpoint(3100 * MS).unwrap();
    assert_eq!((held.pos_world(), held.vel_world()), (sp(2.0).pos_world(), Vec3::zeros()));
    assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff), MavResult::MAV_RESULT_FAILED);
}

#[test]
fn ardupilot_target_on_the_ground_cancels_takeoff() {
    let mut m = Px4Model::new(Autopilot::ArduPilot, Endpoint::autopilot(1));
    ardu_ready(&mut m);
    command(&mut m, 0, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    send_sp(&mut m, 50 * MS, 1.0);
    assert_eq!(m.active_setpoint(50 * MS), None);
}

/// The station's sequencer against this model, through real frames.
fn fly(autopilot: Autopilot) -> (OffboardState, Px4Model) {
    let (me, gcs) = (Endpoint::autopilot(1), Endpoint::GCS);
    let mut model = Px4Model::new(autopilot, me);
    let mut seq = OffboardSequencer::new(me);
    seq.engage(0);
    let (mut up, mut down) = (MavCodec::new(gcs, Some([3; 32])), MavCodec::new(me, Some([3; 32])));
    let mut state = State::at_rest(Vec3::zeros());
    for step in 0..200u64 {
        let t = step * 50 * MS;
        let mut to_vehicle = Vec::new();
        if seq.wants_setpoints() {
            to_vehicle.push(mav::setpoint_local_ned(&sp(1.0), me, 0));
            seq.on_setpoint_sent(t);
        }
        while let Some(m) = seq.poll(t) {
            to_vehicle.push(m);
        }
        let mut to_gcs = Vec::new();
        for m in &to_vehicle {
            for (h, m) in down.decode(&up.encode(m, t).unwrap()).into_iter().map(Result::unwrap) {
                to_gcs.extend(model.on_message(t, &h, &m));
            }
        }
        model.tick(t);
        if let Some(target) = model.active_setpoint(t) {
            state.pos_world += (target.pos_world() - state.pos_world) * 0.2; // a crude plant
        }
        model.set_state(&state);
        if step.is_multiple_of(10) {
            to_gcs.push(model.heartbeat());
        }
        to_gcs.push(model.local_position(&state, 0));
        for m in &to_gcs {
            for (_, m) in up.decode(&down.encode(m, t).unwrap()).into_iter().map(Result::unwrap) {
                if let Some(r) = vehicle_report(&m) {
                    seq.on_report(t, &r);
                }
            }
        }
    }
    (seq.state(), model)
}

#[test]
fn sequencer_engages_the_px4_model() {
    let (state, model) = fly(Autopilot::Px4);
    assert_eq!(state, OffboardState::Engaged);
    assert_eq!((model.mode(), model.armed()), (FlightMode::Offboard, true));
}

#[test]
fn sequencer_engages_the_ardupilot_model() {
    let (state, model) = fly(Autopilot::ArduPilot);
    assert_eq!(state, OffboardState::Engaged);
    assert_eq!((model.mode(), model.armed()), (FlightMode::Guided, true));
    assert!(model.active_setpoint(9_950 * MS).is_some());
    let _ = VehicleReport::Battery { volts: 0.0, remaining_pct: None };
}

const DISARM: [f32; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
const FORCE_DISARM: [f32; 7] = [0.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0];

fn landed_state(m: &Px4Model) -> MavLandedState {
    match m.extended_sys_state() {
        MavMessage::EXTENDED_SYS_STATE(s) => s.landed_state,
        other => panic!("{other:?}"),
    }
}

/// A vehicle armed at `t` = 0 where it is (`on_floor`).
fn armed(autopilot: Autopilot, on_floor: bool) -> Px4Model {
    let mut m = Px4Model::new(autopilot, Endpoint::autopilot(1));
    m.set_state(&State::at_rest(Vec3::new(0.0, 0.0, if on_floor { 0.0 } else { 1.0 })));
    m.set_on_floor(on_floor);
    m.tick(0);
    assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM), MavResult::MAV_RESULT_ACCEPTED);
    m.tick(0);
    assert_eq!(m.landed(), on_floor);
    m
}

#[test]
fn the_land_detector_needs_a_second_on_the_floor_and_px4_disarms_two_seconds_later() {
    let mut m = armed(Autopilot::Px4, false);
    m.tick(100 * MS);
    assert!(!m.landed());
    assert_eq!(landed_state(&m), MavLandedState::MAV_LANDED_STATE_IN_AIR);
    m.set_on_floor(true);
    m.tick(1000 * MS);
    m.tick(1999 * MS);
    assert!(!m.landed(), "not yet a second on the floor");
    m.tick(2000 * MS);
    assert!(m.landed() && m.armed());
    assert_eq!(landed_state(&m), MavLandedState::MAV_LANDED_STATE_ON_GROUND);
    m.tick(3999 * MS);
    assert!(m.armed());
    m.tick(4000 * MS);
    assert_eq!((m.armed(), m.auto_disarms()), (false, 1), "COM_DISARM_LAND");
}

#[test]
fn px4_disarms_ten_seconds_after_arming_if_it_never_took_off() {
    let mut m = armed(Autopilot::Px4, true);
    m.tick(9999 * MS);
    assert!(m.armed() && m.landed());
    m.tick(10_000 * MS);
    assert!(!m.armed(), "COM_DISARM_PRFLT");
}

#[test]
fn a_normal_disarm_is_refused_in_the_air_and_a_forced_one_is_not() {
    for (autopilot, refusal) in [
        (Autopilot::Px4, MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
        (Autopilot::ArduPilot, MavResult::MAV_RESULT_FAILED),
    ] {
        let mut m = armed(autopilot, false);
        m.tick(100 * MS);
        assert_eq!(command(&mut m, 100 * MS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, DISARM), refusal);
        assert!(m.armed());
        assert_eq!(
            command(&mut m, 100 * MS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, FORCE_DISARM),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert!(!m.armed() && m.active_setpoint(100 * MS).is_none());
        // On the floor a normal disarm is accepted.
        let mut m = armed(autopilot, true);
        assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, DISARM), MavResult::MAV_RESULT_ACCEPTED);
    }
}

#[test]
fn px4_nav_land_descends_at_the_land_speed_then_disarms() {
    let mut m = armed(Autopilot::Px4, false);
    assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!((m.mode(), m.custom_mode()), (FlightMode::Land, mav::px4_custom_mode(4, 6)));
    assert_eq!(landed_state(&m), MavLandedState::MAV_LANDED_STATE_LANDING);
    let sp = m.active_setpoint(1000 * MS).unwrap();
    assert!((sp.pos_world().z - 0.3).abs() < 1e-9 && sp.vel_world().z == -0.7, "{sp:?}");
    m.tick(1000 * MS);
    m.set_on_floor(true);
    m.tick(1500 * MS);
    m.tick(2500 * MS);
    assert!(m.landed() && m.armed());
    m.tick(4500 * MS);
    assert!(!m.armed());
}

#[test]
fn ardupilot_land_mode_disarms_as_soon_as_it_has_landed() {
    let mut m = armed(Autopilot::ArduPilot, false);
    let land = [1.0, 9.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(command(&mut m, 0, MavCmd::MAV_CMD_DO_SET_MODE, land), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(m.custom_mode(), 9);
    assert_eq!(m.active_setpoint(1000 * MS).unwrap().vel_world().z, -0.5);
    m.set_on_floor(true);
    m.tick(1000 * MS);
    m.tick(1999 * MS);
    assert!(m.armed());
    m.tick(2000 * MS);
    assert_eq!((m.armed(), m.auto_disarms()), (false, 1));
}

#[test]
fn ardupilot_reports_takeoff_while_its_nav_takeoff_runs() {
    let mut m = Px4Model::new(Autopilot::ArduPilot, Endpoint::autopilot(1));
    ardu_ready(&mut m);
    assert_eq!(landed_state(&m), MavLandedState::MAV_LANDED_STATE_ON_GROUND, "armed, not yet ticked: still landed");
    command(&mut m, 0, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    m.set_state(&State::at_rest(Vec3::new(1.0, 2.0, 0.3)));
    m.tick(100 * MS);
    assert_eq!(landed_state(&m), MavLandedState::MAV_LANDED_STATE_TAKEOFF);
}

#[test]
fn sys_status_reports_a_4s_pack_and_its_charge() {
    let m = Px4Model::new(Autopilot::Px4, Endpoint::autopilot(1));
    let MavMessage::SYS_STATUS(s) = m.sys_status(3.775) else { panic!() };
    assert_eq!((s.voltage_battery, s.battery_remaining), (15100, 50));
}

/// The STATUSTEXTs `m` sends at `t`, decoded and joined as the station does: (severity, id of
/// the first chunk, text).
fn texts(m: &mut Px4Model, t: u64) -> Vec<(u8, u16, String)> {
    let mut assembler = skein_link::mav::StatusTextAssembler::new();
    let mut out = Vec::new();
    let mut ids = Vec::new();
    for msg in m.status_texts(t) {
        let Some(VehicleReport::StatusText(chunk)) = vehicle_report(&msg) else { panic!("{msg:?}") };
        ids.push(chunk.id);
        assembler.push(t, &chunk, &mut out);
    }
    assert!(!assembler.is_open());
    out.into_iter().zip(ids).map(|(s, id)| (s.severity, id, s.text)).collect()
}

fn gcs_heartbeat(m: &mut Px4Model, t: u64) {
    assert!(m.on_message(t, &GCS, &mav::heartbeat_gcs()).is_empty());
}

#[test]
fn px4_says_armed_takeoff_landing_and_disarmed_by_landing_once_a_gcs_is_there() {
    let mut m = armed(Autopilot::Px4, true);
    assert!(m.status_texts(0).is_empty(), "no GCS heartbeat yet: PX4 keeps its texts");
    gcs_heartbeat(&mut m, 10 * MS);
    assert_eq!(texts(&mut m, 10 * MS), [(6, 0, "Armed by external command".to_string())]);
    assert!(texts(&mut m, 20 * MS).is_empty(), "sent once");
    m.set_on_floor(false);
    m.tick(100 * MS);
    m.set_on_floor(true);
    m.tick(1000 * MS);
    m.tick(2000 * MS);
    m.tick(4000 * MS);
    assert!(!m.armed());
    assert_eq!(
        texts(&mut m, 4000 * MS),
        [
            (6, 1, "Takeoff detected".to_string()),
            (6, 2, "Landing detected".to_string()),
            (6, 3, "Disarmed by landing".to_string())
        ],
        "PX4 numbers every text"
    );
    let said: Vec<News> = m.news().iter().map(|(_, n)| *n).collect();
    assert_eq!(said, [News::Armed, News::Takeoff, News::Landing, News::Disarmed(news::DisarmReason::Landing)]);
}

#[test]
fn px4_texts_on_the_wire_end_with_a_tab_and_go_stale_after_five_seconds() {
    let mut m = armed(Autopilot::Px4, true);
    gcs_heartbeat(&mut m, 0);
    let [MavMessage::STATUSTEXT(s)] = &m.status_texts(0)[..] else { panic!() };
    assert_eq!(s.text.to_str().unwrap(), "Armed by external command\t");
    assert_eq!(command(&mut m, 100 * MS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, DISARM), MavResult::MAV_RESULT_ACCEPTED);
    assert!(m.status_texts(100 * MS + news::STALE_TEXT_NS).is_empty(), "5 s old: dropped");
}

#[test]
fn px4_says_why_it_refused_or_forced_a_disarm_and_when_offboard_was_lost() {
    let mut m = Px4Model::new(Autopilot::Px4, Endpoint::autopilot(1));
    gcs_heartbeat(&mut m, 0);
    m.set_state(&State::at_rest(Vec3::new(0.0, 0.0, 1.0)));
    for t in (0..=1000).step_by(100) {
        send_sp(&mut m, t * MS, 1.0);
    }
    command(&mut m, 1000 * MS, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD);
    command(&mut m, 1000 * MS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
    m.tick(1000 * MS);
    command(&mut m, 1100 * MS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, DISARM);
    m.tick(2000 * MS);
    command(&mut m, 2100 * MS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, FORCE_DISARM);
    let said: Vec<(u8, String)> = texts(&mut m, 2100 * MS).into_iter().map(|(s, _, t)| (s, t)).collect();
    assert_eq!(
        said,
        [
            (6, "Armed by external command".to_string()),
            (6, "Takeoff detected".to_string()),
            (2, "Disarming denied: not landed".to_string()),
            (2, "Failsafe enabled: no offboard".to_string()),
            (6, "Disarmed by external command".to_string()),
        ]
    );
}

#[test]
fn px4_says_auto_preflight_disarming_when_it_never_took_off() {
    let mut m = armed(Autopilot::Px4, true);
    gcs_heartbeat(&mut m, 0);
    assert_eq!(texts(&mut m, 0).len(), 1);
    m.tick(10_000 * MS);
    assert_eq!(texts(&mut m, 10_000 * MS), [(6, 1, "Disarmed by auto preflight disarming".to_string())]);
}

#[test]
fn arducopter_says_arming_and_disarming_motors_with_id_zero() {
    let mut m = Px4Model::new(Autopilot::ArduPilot, Endpoint::autopilot(1));
    ardu_ready(&mut m);
    command(&mut m, 0, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, DISARM);
    assert_eq!(
        texts(&mut m, 0),
        [(6, 0, "Arming motors".to_string()), (6, 0, "Disarming motors".to_string())],
        "any frame connects ArduPilot's channel; one-chunk texts have id 0"
    );
}

#[test]
fn battery_status_reports_four_cells_and_the_charge() {
    let m = Px4Model::new(Autopilot::Px4, Endpoint::autopilot(1));
    let MavMessage::BATTERY_STATUS(b) = m.battery_status(3.775) else { panic!() };
    assert_eq!(
        (&b.voltages[..5], b.voltages_ext, b.battery_remaining, b.id),
        (&[3775, 3775, 3775, 3775, u16::MAX][..], [0; 4], 50, 0)
    );
    let Some(VehicleReport::BatteryStatus(r)) = vehicle_report(&m.battery_status(4.0)) else { panic!() };
    assert_eq!((r.volts, r.cells, r.current_a), (Some(16.0), 4, None));
    let MavMessage::SYS_STATUS(s) = m.sys_status(f64::NAN) else { panic!() };
    assert_eq!((s.voltage_battery, s.battery_remaining), (u16::MAX, -1), "no battery: unknown, not 0 %");
}
