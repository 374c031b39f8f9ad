//! Message builders and readers: type masks, frames on the wire, round trips.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::FRAC_PI_2;

use proptest::prelude::*;
use skein_link::mav::common::{MavFrame, MavModeFlag, PositionTargetTypemask as M};
use skein_link::mav::{
    Autopilot, Endpoint, LandedState, MavCmd, MavCodec, MavError, MavMessage, MavResult, SETPOINT_TYPE_MASK,
    VehicleReport, command_ack, extended_sys_state, heartbeat_gcs, heartbeat_vehicle, local_position_ned, odometry,
    px4_custom_mode, setpoint_from_message, setpoint_local_ned, sys_status, vehicle_report, vision_position_estimate,
    wrap_angle,
};
use skein_types::{Setpoint, State, UnitQuaternion, Vec3};

fn target() -> Endpoint {
    Endpoint::autopilot(4)
}

#[test]
fn heartbeat_of_a_gcs() {
    let MavMessage::HEARTBEAT(h) = heartbeat_gcs() else { panic!() };
    assert_eq!(h.mavtype as u8, 6);
    assert_eq!(h.autopilot as u8, 8);
    // Our own heartbeat is not a vehicle report.
    assert_eq!(vehicle_report(&heartbeat_gcs()), None);
}

#[test]
fn setpoint_on_the_wire_is_ned_with_our_mask() {
    let sp =
        Setpoint::new(Vec3::new(1.0, 2.0, 3.0), Vec3::new(0.5, -0.5, 1.0), Vec3::new(0.0, 1.0, -2.0), 0.0).unwrap();
    let MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) = setpoint_local_ned(&sp, target(), 42) else { panic!() };
    assert_eq!((d.x, d.y, d.z), (2.0, 1.0, -3.0));
    assert_eq!((d.vx, d.vy, d.vz), (-0.5, 0.5, -1.0));
    assert_eq!((d.afx, d.afy, d.afz), (1.0, 0.0, 2.0));
    assert!((f64::from(d.yaw) - FRAC_PI_2).abs() < 1e-6, "ENU yaw 0 (east) is NED yaw +90 deg");
    assert_eq!(d.type_mask.bits(), 0x0800);
    assert_eq!(d.type_mask, SETPOINT_TYPE_MASK);
    assert_eq!(d.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
    assert_eq!((d.target_system, d.target_component, d.time_boot_ms), (4, 1, 42));
}

fn with_mask(mask: M) -> MavMessage {
    let sp = Setpoint::new(Vec3::new(1.0, 2.0, 3.0), Vec3::new(4.0, 5.0, 6.0), Vec3::new(7.0, 8.0, 9.0), 0.5).unwrap();
    let mut m = setpoint_local_ned(&sp, target(), 0);
    if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) = &mut m {
        d.type_mask = mask;
    }
    m
}

#[test]
fn type_mask_ignored_fields_read_as_zero() {
    // PX4 "position + yaw" mask 0x09F8: velocity and acceleration ignored.
    let sp = setpoint_from_message(&with_mask(M::from_bits_retain(0x09F8))).unwrap().unwrap();
    assert!((sp.pos_world() - Vec3::new(1.0, 2.0, 3.0)).norm() < 1e-6);
    assert_eq!(sp.vel_world(), Vec3::zeros());
    assert_eq!(sp.acc_world(), Vec3::zeros());
    assert!((sp.yaw_rad() - 0.5).abs() < 1e-6);
    // Yaw ignored: 0. Only the NED x axis (ENU y) ignored.
    let sp = setpoint_from_message(&with_mask(
        M::POSITION_TARGET_TYPEMASK_YAW_IGNORE | M::POSITION_TARGET_TYPEMASK_X_IGNORE,
    ))
    .unwrap()
    .unwrap();
    assert_eq!(sp.yaw_rad(), 0.0);
    assert_eq!(sp.pos_world().y, 0.0);
    assert!((sp.pos_world().x - 1.0).abs() < 1e-6);
    // Force setpoints are refused.
    assert_eq!(
        setpoint_from_message(&with_mask(M::POSITION_TARGET_TYPEMASK_FORCE_SET)),
        Some(Err(MavError::UnsupportedTypeMask(0x0200)))
    );
    // Not a setpoint at all.
    assert_eq!(setpoint_from_message(&heartbeat_gcs()), None);
}

#[test]
fn non_finite_used_fields_are_refused_ignored_ones_are_not() {
    let mut m = with_mask(SETPOINT_TYPE_MASK);
    if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) = &mut m {
        d.vx = f32::NAN;
    }
    assert_eq!(setpoint_from_message(&m), Some(Err(MavError::NonFinite("velocity"))));
    if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) = &mut m {
        d.type_mask = M::POSITION_TARGET_TYPEMASK_VX_IGNORE;
    }
    assert!(setpoint_from_message(&m).unwrap().is_ok());
    if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) = &mut m {
        d.coordinate_frame = MavFrame::MAV_FRAME_BODY_FRD;
    }
    assert_eq!(setpoint_from_message(&m), Some(Err(MavError::UnsupportedFrame(12))));
}

#[test]
fn odometry_frames_and_unknowns() {
    // Body facing north (ENU yaw +90 deg), moving north at 1 m/s, 2 m up.
    let q = UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2);
    let MavMessage::ODOMETRY(o) = odometry(Vec3::new(0.0, 5.0, 2.0), q, Some(Vec3::new(0.0, 1.0, 0.0)), 7) else {
        panic!()
    };
    assert_eq!((o.x, o.y, o.z), (5.0, 0.0, -2.0));
    // FRD body facing north in NED = identity attitude.
    assert!((o.q[0].abs() - 1.0).abs() < 1e-6 && o.q[1..].iter().all(|c| c.abs() < 1e-6), "{:?}", o.q);
    // Velocity in the body: straight ahead.
    assert!((o.vx - 1.0).abs() < 1e-6 && o.vy.abs() < 1e-6 && o.vz.abs() < 1e-6);
    assert_eq!(o.frame_id, MavFrame::MAV_FRAME_LOCAL_FRD);
    assert_eq!(o.child_frame_id, MavFrame::MAV_FRAME_BODY_FRD);
    assert_eq!(o.estimator_type as u8, 6);
    assert!(o.pose_covariance[0].is_nan() && o.velocity_covariance[0].is_nan());
    assert!(o.rollspeed.is_nan());
    assert_eq!(o.time_usec, 7);
    let MavMessage::ODOMETRY(o) = odometry(Vec3::zeros(), q, None, 7) else { panic!() };
    assert!(o.vx.is_nan() && o.vy.is_nan() && o.vz.is_nan());
}

#[test]
fn vision_position_estimate_euler() {
    let q = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.0); // facing east
    let MavMessage::VISION_POSITION_ESTIMATE(v) = vision_position_estimate(Vec3::new(1.0, 2.0, 3.0), q, 5) else {
        panic!()
    };
    assert_eq!((v.x, v.y, v.z), (2.0, 1.0, -3.0));
    assert!(v.roll.abs() < 1e-6 && v.pitch.abs() < 1e-6 && (f64::from(v.yaw) - FRAC_PI_2).abs() < 1e-6);
    assert!(v.covariance[0].is_nan());
}

#[test]
fn heartbeat_reports() {
    let hb = heartbeat_vehicle(Autopilot::Px4, true, px4_custom_mode(6, 0));
    let MavMessage::HEARTBEAT(h) = &hb else { panic!() };
    assert!(h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert_eq!(h.custom_mode, 6 << 16);
    assert_eq!(
        vehicle_report(&hb),
        Some(VehicleReport::Heartbeat {
            autopilot: Autopilot::Px4,
            armed: true,
            custom_mode: 6 << 16,
            offboard_or_guided: true
        })
    );
    let ap = vehicle_report(&heartbeat_vehicle(Autopilot::ArduPilot, false, 4));
    assert!(matches!(
        ap,
        Some(VehicleReport::Heartbeat { autopilot: Autopilot::ArduPilot, armed: false, offboard_or_guided: true, .. })
    ));
    let pos = vehicle_report(&heartbeat_vehicle(Autopilot::Px4, false, px4_custom_mode(3, 0)));
    assert!(matches!(pos, Some(VehicleReport::Heartbeat { offboard_or_guided: false, .. })));
}

#[test]
fn ack_and_battery_reports() {
    let ack = command_ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_DENIED, Endpoint::GCS);
    assert_eq!(
        vehicle_report(&ack),
        Some(VehicleReport::CommandAck { command: MavCmd::MAV_CMD_DO_SET_MODE, result: MavResult::MAV_RESULT_DENIED })
    );
    assert_eq!(
        vehicle_report(&sys_status(11.1, None)),
        Some(VehicleReport::Battery { volts: 11.1, remaining_pct: None })
    );
    assert_eq!(vehicle_report(&sys_status(f64::NAN, Some(5))), None);
    let MavMessage::SYS_STATUS(unknown) = sys_status(15.2, None) else { panic!() };
    assert_eq!((unknown.voltage_battery, unknown.battery_remaining), (15_200, -1), "-1: remaining unknown");
    assert_eq!(
        vehicle_report(&sys_status(15.2, Some(64))),
        Some(VehicleReport::Battery { volts: 15.2, remaining_pct: Some(64) })
    );
}

const LANDED: [LandedState; 5] =
    [LandedState::Undefined, LandedState::OnGround, LandedState::InAir, LandedState::Takeoff, LandedState::Landing];

#[test]
fn extended_sys_state_reports_the_landed_state() {
    let on_ground: Vec<Option<bool>> = LANDED.iter().map(|l| l.on_ground()).collect();
    assert_eq!(on_ground, vec![None, Some(true), Some(false), Some(false), Some(false)]);
    for (value, landed) in LANDED.into_iter().enumerate() {
        let MavMessage::EXTENDED_SYS_STATE(e) = extended_sys_state(landed) else { panic!() };
        assert_eq!(e.landed_state as usize, value, "MAV_LANDED_STATE numbering");
        assert_eq!(e.vtol_state as u8, 0, "MAV_VTOL_STATE_UNDEFINED");
        assert_eq!(vehicle_report(&extended_sys_state(landed)), Some(VehicleReport::ExtendedSysState { landed }));
    }
    assert!(LandedState::Landing.airborne() && !LandedState::Undefined.airborne());
}

#[test]
fn an_unknown_landed_state_on_the_wire_is_a_typed_error() {
    // EXTENDED_SYS_STATE (245) with landed_state 7: the codec refuses it, nothing panics.
    let mut tx = MavCodec::new(Endpoint::autopilot(1), None);
    let mut frame = tx.encode(&extended_sys_state(LandedState::InAir), 0).unwrap();
    assert_eq!(frame[10 + 1], 2, "landed_state is the payload's second byte");
    frame[11] = 7;
    let n = frame.len();
    let crc = {
        use skein_link::mav::Message;
        skein_link::mav::mavlink::calculate_crc(&frame[1..n - 2], MavMessage::extra_crc(245))
    };
    frame[n - 2..].copy_from_slice(&crc.to_le_bytes());
    let mut rx = MavCodec::new(Endpoint::GCS, None);
    let decoded = rx.decode_datagram(&frame);
    assert!(matches!(decoded[..], [Err(MavError::Malformed { msg_id: 245, .. })]), "{decoded:?}");
}

fn arb_vec(r: f64) -> impl Strategy<Value = Vec3> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn close(a: Vec3, b: Vec3, tol: f64) -> bool {
    (a - b).norm() <= tol * (1.0 + b.norm())
}

proptest! {
    #[test]
    fn setpoint_round_trip(p in arb_vec(1e3), v in arb_vec(50.0), a in arb_vec(50.0), yaw in -10.0f64..10.0, t in any::<u32>()) {
        let sp = Setpoint::new(p, v, a, yaw).unwrap();
        let back = setpoint_from_message(&setpoint_local_ned(&sp, target(), t)).unwrap().unwrap();
        prop_assert!(close(back.pos_world(), p, 1e-6));
        prop_assert!(close(back.vel_world(), v, 1e-6));
        prop_assert!(close(back.acc_world(), a, 1e-6));
        prop_assert!(wrap_angle(back.yaw_rad() - yaw).abs() < 1e-5);
    }

    #[test]
    fn local_position_round_trip(p in arb_vec(1e3), v in arb_vec(50.0), t in any::<u32>()) {
        let s = State { pos_world: p, vel_world: v };
        let Some(VehicleReport::LocalPosition { state, time_boot_ms }) = vehicle_report(&local_position_ned(&s, t)) else {
            return Err(TestCaseError::fail("not a local position"));
        };
        prop_assert_eq!(time_boot_ms, t);
        prop_assert!(close(state.pos_world, p, 1e-6) && close(state.vel_world, v, 1e-6));
    }

    #[test]
    fn battery_round_trip(mv in 0u16..65535, pct in proptest::option::of(0u8..=100)) {
        let volts = f64::from(mv) / 1000.0;
        prop_assert_eq!(vehicle_report(&sys_status(volts, pct)), Some(VehicleReport::Battery { volts, remaining_pct: pct }));
    }

    #[test]
    fn extended_sys_state_round_trip_through_the_wire(pick in 0usize..5, vtol in 0u8..5, seq in any::<u8>()) {
        use skein_link::mav::common::{EXTENDED_SYS_STATE_DATA, MavVtolState};
        let landed = LANDED[pick];
        let vtol_state = [
            MavVtolState::MAV_VTOL_STATE_UNDEFINED, MavVtolState::MAV_VTOL_STATE_TRANSITION_TO_FW,
            MavVtolState::MAV_VTOL_STATE_TRANSITION_TO_MC, MavVtolState::MAV_VTOL_STATE_MC, MavVtolState::MAV_VTOL_STATE_FW,
        ][usize::from(vtol)];
        let msg = MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA { vtol_state, landed_state: landed.to_mav() });
        let mut tx = MavCodec::new(Endpoint::autopilot(seq.max(1)), None);
        let mut rx = MavCodec::new(Endpoint::GCS, None);
        let frames = rx.decode_datagram(&tx.encode(&msg, 0).unwrap());
        let [Ok((_, back))] = &frames[..] else { return Err(TestCaseError::fail(format!("{frames:?}"))) };
        prop_assert_eq!(vehicle_report(back), Some(VehicleReport::ExtendedSysState { landed }));
        prop_assert_eq!(LandedState::from_mav(landed.to_mav()), landed);
    }

    #[test]
    fn battery_round_trip_through_the_wire(mv in 0u16..65535, pct in proptest::option::of(0u8..=100)) {
        let volts = f64::from(mv) / 1000.0;
        let mut tx = MavCodec::new(Endpoint::autopilot(1), None);
        let mut rx = MavCodec::new(Endpoint::GCS, None);
        let frames = rx.decode_datagram(&tx.encode(&sys_status(volts, pct), 0).unwrap());
        let [Ok((_, back))] = &frames[..] else { return Err(TestCaseError::fail(format!("{frames:?}"))) };
        prop_assert_eq!(vehicle_report(back), Some(VehicleReport::Battery { volts, remaining_pct: pct }));
    }

    #[test]
    fn heartbeat_round_trip(armed in any::<bool>(), custom in any::<u32>(), ap in prop_oneof![Just(Autopilot::Px4), Just(Autopilot::ArduPilot), Just(Autopilot::Other)]) {
        let Some(VehicleReport::Heartbeat { autopilot, armed: a, custom_mode, .. }) = vehicle_report(&heartbeat_vehicle(ap, armed, custom)) else {
            return Err(TestCaseError::fail("not a heartbeat"));
        };
        prop_assert_eq!((autopilot, a, custom_mode), (ap, armed, custom));
    }

    #[test]
    fn odometry_attitude_round_trip(r in -3.0f64..3.0, p in -1.5f64..1.5, y in -3.0f64..3.0, pos in arb_vec(100.0), vel in arb_vec(10.0)) {
        let q = UnitQuaternion::from_euler_angles(r, p, y);
        let MavMessage::ODOMETRY(o) = odometry(pos, q, Some(vel), 0) else { return Err(TestCaseError::fail("not odometry")) };
        let q_ned_frd = skein_link::mav::quat_from_wxyz(o.q[0].into(), o.q[1].into(), o.q[2].into(), o.q[3].into()).unwrap();
        let back = skein_link::mav::quat_ned_frd_to_enu_flu(&q_ned_frd);
        prop_assert!(back.angle_to(&q) < 1e-5);
        // Body-frame velocity back to the world.
        let v_frd = Vec3::new(o.vx.into(), o.vy.into(), o.vz.into());
        let v_world = skein_link::mav::ned_to_enu(q_ned_frd * v_frd);
        prop_assert!(close(v_world, vel, 1e-5));
    }
}
