//! Builders of the messages we send, the vehicle-side builders the SITL uses, and
//! [`setpoint_from_message`] (the vehicle reading a setpoint back). All take and give ENU/FLU
//! and SI units; the NED/FRD conversion happens here and only here.

use mavlink::dialects::common::{
    BATTERY_STATUS_DATA, COMMAND_ACK_DATA, COMMAND_LONG_DATA, EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA,
    LOCAL_POSITION_NED_DATA, MavAutopilot, MavBatteryFunction, MavBatteryType, MavCmd, MavEstimatorType, MavFrame,
    MavModeFlag, MavResult, MavSeverity, MavState, MavSysStatusSensor, MavSysStatusSensorExtended, MavType,
    MavVtolState, ODOMETRY_DATA, PositionTargetTypemask, RADIO_STATUS_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
    STATUSTEXT_DATA, SYS_STATUS_DATA, VISION_POSITION_ESTIMATE_DATA,
};
use skein_types::{Setpoint, State, UnitQuaternion, Vec3};

use super::frames::{enu_to_ned, enu_yaw_to_ned, ned_to_enu, ned_yaw_to_enu, quat_enu_flu_to_ned_frd, quat_to_wxyz};
use super::statustext::STATUSTEXT_MAX_CHUNKS;
use super::telemetry::{Autopilot, LandedState, STATUSTEXT_CHUNK_LEN};
use super::{Endpoint, MavError, MavMessage};

/// Type mask of our setpoints: position, velocity, acceleration and yaw used; yaw rate ignored
/// (0x0800). Force is not set, so `afx..afz` are accelerations.
pub const SETPOINT_TYPE_MASK: PositionTargetTypemask = PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;

/// Our ground station's HEARTBEAT (send at 1 Hz): type GCS (6), autopilot INVALID (8).
pub fn heartbeat_gcs() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// A vehicle's HEARTBEAT (for the SITL): a quadrotor of the given autopilot, `base_mode` with
/// the custom-mode flag and the armed flag, and `custom_mode` as the autopilot encodes it.
pub fn heartbeat_vehicle(autopilot: Autopilot, armed: bool, custom_mode: u32) -> MavMessage {
    let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: match autopilot {
            Autopilot::Px4 => MavAutopilot::MAV_AUTOPILOT_PX4,
            Autopilot::ArduPilot => MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            Autopilot::Other => MavAutopilot::MAV_AUTOPILOT_GENERIC,
        },
        base_mode,
        system_status: if armed { MavState::MAV_STATE_ACTIVE } else { MavState::MAV_STATE_STANDBY },
        mavlink_version: 3,
    })
}

fn f32_of(v: Vec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// SET_POSITION_TARGET_LOCAL_NED (84) for `sp`: `MAV_FRAME_LOCAL_NED`, type mask
/// [`SETPOINT_TYPE_MASK`] (position + velocity + acceleration + yaw; yaw rate ignored). Values
/// are sent as `f32`: beyond its range they become infinite, which the reader refuses.
pub fn setpoint_local_ned(sp: &Setpoint, target: Endpoint, time_boot_ms: u32) -> MavMessage {
    let [x, y, z] = f32_of(enu_to_ned(sp.pos_world()));
    let [vx, vy, vz] = f32_of(enu_to_ned(sp.vel_world()));
    let [afx, afy, afz] = f32_of(enu_to_ned(sp.acc_world()));
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        x,
        y,
        z,
        vx,
        vy,
        vz,
        afx,
        afy,
        afz,
        yaw: enu_yaw_to_ned(sp.yaw_rad()) as f32,
        yaw_rate: 0.0,
        type_mask: SETPOINT_TYPE_MASK,
        target_system: target.sysid,
        target_component: target.compid,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}

/// Reads a SET_POSITION_TARGET_LOCAL_NED back (the vehicle side): `None` for any other message.
/// Honours the type mask: ignored fields read as 0 (for a position axis that means "hold", which
/// the caller must know from the mask; the SITL only models our full mask). Refuses frames other
/// than `MAV_FRAME_LOCAL_NED`, force setpoints, and non-finite values in fields that are used.
pub fn setpoint_from_message(msg: &MavMessage) -> Option<Result<Setpoint, MavError>> {
    let MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) = msg else { return None };
    Some(read_setpoint(d))
}

fn read_setpoint(d: &SET_POSITION_TARGET_LOCAL_NED_DATA) -> Result<Setpoint, MavError> {
    use PositionTargetTypemask as M;
    if d.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED {
        return Err(MavError::UnsupportedFrame(d.coordinate_frame as u8));
    }
    let mask = d.type_mask;
    if mask.contains(M::POSITION_TARGET_TYPEMASK_FORCE_SET) {
        return Err(MavError::UnsupportedTypeMask(mask.bits()));
    }
    let field = |value: f32, ignore: M, name: &'static str| -> Result<f64, MavError> {
        if mask.contains(ignore) {
            Ok(0.0)
        } else if value.is_finite() {
            Ok(f64::from(value))
        } else {
            Err(MavError::NonFinite(name))
        }
    };
    let pos = Vec3::new(
        field(d.x, M::POSITION_TARGET_TYPEMASK_X_IGNORE, "position")?,
        field(d.y, M::POSITION_TARGET_TYPEMASK_Y_IGNORE, "position")?,
        field(d.z, M::POSITION_TARGET_TYPEMASK_Z_IGNORE, "position")?,
    );
    let vel = Vec3::new(
        field(d.vx, M::POSITION_TARGET_TYPEMASK_VX_IGNORE, "velocity")?,
        field(d.vy, M::POSITION_TARGET_TYPEMASK_VY_IGNORE, "velocity")?,
        field(d.vz, M::POSITION_TARGET_TYPEMASK_VZ_IGNORE, "velocity")?,
    );
    let acc = Vec3::new(
        field(d.afx, M::POSITION_TARGET_TYPEMASK_AX_IGNORE, "acceleration")?,
        field(d.afy, M::POSITION_TARGET_TYPEMASK_AY_IGNORE, "acceleration")?,
        field(d.afz, M::POSITION_TARGET_TYPEMASK_AZ_IGNORE, "acceleration")?,
    );
    let yaw_ned = field(d.yaw, M::POSITION_TARGET_TYPEMASK_YAW_IGNORE, "yaw")?;
    let yaw = if mask.contains(M::POSITION_TARGET_TYPEMASK_YAW_IGNORE) { 0.0 } else { ned_yaw_to_enu(yaw_ned) };
    Ok(Setpoint::new(ned_to_enu(pos), ned_to_enu(vel), ned_to_enu(acc), yaw)?)
}

/// Covariance "unknown" per common.xml: NaN in the first element.
fn unknown_covariance() -> [f32; 21] {
    let mut c = [0.0f32; 21];
    c[0] = f32::NAN;
    c
}

/// ODOMETRY (331) from motion capture: pose in `MAV_FRAME_LOCAL_FRD` (our ENU world mapped to
/// NED axes, heading arbitrary), attitude of the FRD body, velocity (if known) rotated into the
/// body and tagged `MAV_FRAME_BODY_FRD` (the pair PX4's docs and ArduPilot accept), angular
/// rates and covariances unknown (NaN), estimator `MAV_ESTIMATOR_TYPE_MOCAP`, quality 0 (unset).
pub fn odometry(
    pos_world: Vec3,
    quat_world_body: UnitQuaternion<f64>,
    vel_world: Option<Vec3>,
    t_us: u64,
) -> MavMessage {
    let [x, y, z] = f32_of(enu_to_ned(pos_world));
    let q_ned_frd = quat_enu_flu_to_ned_frd(&quat_world_body);
    let [vx, vy, vz] = match vel_world {
        Some(v) => f32_of(q_ned_frd.inverse() * enu_to_ned(v)),
        None => [f32::NAN; 3],
    };
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: t_us,
        x,
        y,
        z,
        q: quat_to_wxyz(&q_ned_frd).map(|c| c as f32),
        vx,
        vy,
        vz,
        rollspeed: f32::NAN,
        pitchspeed: f32::NAN,
        yawspeed: f32::NAN,
        pose_covariance: unknown_covariance(),
        velocity_covariance: unknown_covariance(),
        frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP,
        quality: 0,
    })
}

/// VISION_POSITION_ESTIMATE (102): NED position and the FRD body's roll, pitch, yaw (ZYX Euler
/// angles), covariance unknown (NaN first element).
pub fn vision_position_estimate(pos_world: Vec3, quat_world_body: UnitQuaternion<f64>, t_us: u64) -> MavMessage {
    let [x, y, z] = f32_of(enu_to_ned(pos_world));
    let (roll, pitch, yaw) = quat_enu_flu_to_ned_frd(&quat_world_body).euler_angles();
    MavMessage::VISION_POSITION_ESTIMATE(VISION_POSITION_ESTIMATE_DATA {
        usec: t_us,
        x,
        y,
        z,
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        covariance: unknown_covariance(),
        reset_counter: 0,
    })
}

/// COMMAND_LONG (76) to `target`. `confirmation` is 0 on the first transmission and counts
/// retransmissions.
pub fn command_long(target: Endpoint, cmd: MavCmd, params: [f32; 7], confirmation: u8) -> MavMessage {
    let [param1, param2, param3, param4, param5, param6, param7] = params;
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1,
        param2,
        param3,
        param4,
        param5,
        param6,
        param7,
        command: cmd,
        target_system: target.sysid,
        target_component: target.compid,
        confirmation,
    })
}

/// COMMAND_ACK (77) for `cmd` with `result`, addressed to `to` (the command's sender).
pub fn command_ack(cmd: MavCmd, result: MavResult, to: Endpoint) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command: cmd,
        result,
        progress: 0,
        result_param2: 0,
        target_system: to.sysid,
        target_component: to.compid,
    })
}

/// LOCAL_POSITION_NED (32) of a vehicle whose ENU state is `state` (for the SITL).
pub fn local_position_ned(state: &State, time_boot_ms: u32) -> MavMessage {
    let [x, y, z] = f32_of(enu_to_ned(state.pos_world));
    let [vx, vy, vz] = f32_of(enu_to_ned(state.vel_world));
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA { time_boot_ms, x, y, z, vx, vy, vz })
}

/// SYS_STATUS (1) with the battery voltage (V; rounded to mV, saturating; non-finite = unknown)
/// and remaining charge (%, `None` = unknown); current unknown, no sensor flags.
pub fn sys_status(volts: f64, remaining_pct: Option<u8>) -> MavMessage {
    let voltage_battery =
        if volts.is_finite() { (volts * 1000.0).round().clamp(0.0, 65534.0) as u16 } else { u16::MAX };
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: MavSysStatusSensor::empty(),
        onboard_control_sensors_enabled: MavSysStatusSensor::empty(),
        onboard_control_sensors_health: MavSysStatusSensor::empty(),
        voltage_battery,
        current_battery: -1,
        battery_remaining: remaining_pct.map_or(-1, |p| p.min(100) as i8),
        onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
        ..Default::default()
    })
}

/// EXTENDED_SYS_STATE (245) of a vehicle (for peers and the SITL): `landed`, VTOL state
/// undefined (not a VTOL).
pub fn extended_sys_state(landed: LandedState) -> MavMessage {
    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: landed.to_mav(),
    })
}

/// Millivolts of `volts`, rounded, in 1..=65534 (0 and UINT16_MAX mean "none" in BATTERY_STATUS).
fn cell_mv(volts: f64) -> u16 {
    (volts * 1000.0).round().clamp(1.0, 65534.0) as u16
}

/// BATTERY_STATUS (147) of battery `id` (for peers and the SITL): the first 10 of `cells_v` (V,
/// non-finite ones skipped) in `voltages`, the next 4 in `voltages_ext`, the rest of `voltages`
/// UINT16_MAX and of `voltages_ext` 0 (common.xml's "unused"); a LiPo for every function,
/// `remaining_pct` (`None`: -1), `current_a` (`None`: -1), consumption, energy, temperature and
/// time remaining unknown.
pub fn battery_status(id: u8, cells_v: &[f64], remaining_pct: Option<u8>, current_a: Option<f64>) -> MavMessage {
    let mut voltages = [u16::MAX; 10];
    let mut voltages_ext = [0u16; 4];
    let cells = cells_v.iter().filter(|v| v.is_finite()).map(|&v| cell_mv(v));
    for (i, mv) in cells.take(14).enumerate() {
        match voltages.get_mut(i) {
            Some(slot) => *slot = mv,
            None => voltages_ext[i - 10] = mv,
        }
    }
    let current_battery =
        current_a.filter(|a| a.is_finite()).map_or(-1, |a| (a * 100.0).round().clamp(0.0, 32767.0) as i16);
    MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
        current_consumed: -1,
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery,
        id,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: remaining_pct.map_or(-1, |p| p.min(100) as i8),
        time_remaining: 0,
        voltages_ext,
        ..Default::default()
    })
}

/// STATUSTEXT (253) frames of `text` (for peers and the SITL): 50-byte chunks sharing `id`,
/// numbered from 0, the last padded with NULs. A text is cut (at a character boundary) to
/// [`STATUSTEXT_MAX_CHUNKS`] chunks. One that fills its last chunk exactly gets no empty chunk
/// after it (PX4's way; the reader waits for its timeout). Use `id` 0 only for a text of one
/// chunk (common.xml: "the only chunk in the sequence").
pub fn statustext(severity: MavSeverity, text: &str, id: u16) -> Vec<MavMessage> {
    let max = STATUSTEXT_CHUNK_LEN * usize::from(STATUSTEXT_MAX_CHUNKS);
    let mut end = text.len().min(max);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let bytes = &text.as_bytes()[..end];
    let pieces: Vec<&[u8]> = if bytes.is_empty() { vec![bytes] } else { bytes.chunks(STATUSTEXT_CHUNK_LEN).collect() };
    pieces
        .into_iter()
        .enumerate()
        .map(|(seq, piece)| {
            let mut field = [0u8; STATUSTEXT_CHUNK_LEN];
            field[..piece.len()].copy_from_slice(piece);
            MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity, text: field.into(), id, chunk_seq: seq as u8 })
        })
        .collect()
}

/// RADIO_STATUS (109) in the radio's units (for peers and tests); `None` is UINT8_MAX (unknown).
pub fn radio_status(
    rssi: Option<u8>,
    remrssi: Option<u8>,
    noise: Option<u8>,
    remnoise: Option<u8>,
    rxerrors: u16,
    fixed: u16,
) -> MavMessage {
    let raw = |v: Option<u8>| v.unwrap_or(u8::MAX);
    MavMessage::RADIO_STATUS(RADIO_STATUS_DATA {
        rxerrors,
        fixed,
        rssi: raw(rssi),
        remrssi: raw(remrssi),
        txbuf: 100,
        noise: raw(noise),
        remnoise: raw(remnoise),
    })
}
