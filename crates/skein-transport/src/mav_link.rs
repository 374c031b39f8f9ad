//! One PX4 or ArduPilot vehicle on a [`MavHub`]: setpoints out as SET_POSITION_TARGET_LOCAL_NED,
//! mocap out as ODOMETRY, a GCS heartbeat at 1 Hz, the offboard/GUIDED engagement sequence (only
//! after `Command::Arm`), the disarm (`Command::StopMotors`) and the forced disarm
//! (`Command::EmergencyStop`), and HEARTBEAT, LOCAL_POSITION_NED, COMMAND_ACK, SYS_STATUS and
//! EXTENDED_SYS_STATE in.
//!
//! Every frame from the vehicle's system id and autopilot component counts in
//! `LinkStats::received`, whether or not we read its message (PX4 and ArduPilot stream
//! attitude, position and status at tens of hertz), so a live vehicle's count keeps growing.

use std::time::Instant;

use skein_link::{
    Command, Link, LinkError, LinkStats, Telemetry,
    mav::{self, Endpoint, MavMessage, OffboardSequencer, OffboardState, VehicleReport},
};

use crate::MavHub;

/// GCS heartbeat period (ns): MAVLink's 1 Hz.
const HEARTBEAT_PERIOD_NS: u64 = 1_000_000_000;

/// The station's link to one MAVLink vehicle.
#[derive(Debug)]
pub struct MavVehicleLink {
    hub: MavHub,
    target: Endpoint,
    sequencer: OffboardSequencer,
    stats: LinkStats,
    next_heartbeat_ns: u64,
    t0_ns: Option<u64>,
    /// Command sent and awaiting its COMMAND_ACK, with the wall time it left.
    pending_ack: Option<(mav::MavCmd, Instant)>,
    last_mode: Option<String>,
    /// Armed flag of the last HEARTBEAT.
    armed: Option<bool>,
    /// On the ground, from the last EXTENDED_SYS_STATE.
    landed: Option<bool>,
    /// The last `(armed, landed)` reported as `Telemetry::Status`.
    last_status: Option<(Option<bool>, Option<bool>)>,
}

impl MavVehicleLink {
    pub(crate) fn new(hub: MavHub, target: Endpoint) -> Self {
        Self {
            hub,
            target,
            sequencer: OffboardSequencer::new(target),
            stats: LinkStats::default(),
            next_heartbeat_ns: 0,
            t0_ns: None,
            pending_ack: None,
            last_mode: None,
            armed: None,
            landed: None,
            last_status: None,
        }
    }

    /// Where the engagement sequence stands.
    pub fn offboard_state(&self) -> OffboardState {
        self.sequencer.state()
    }

    /// Send one message to the vehicle; counts it. `Ok(false)`: not sent (the vehicle's address
    /// is not known yet, or the socket is full).
    fn send_message(&mut self, msg: &MavMessage) -> Result<bool, LinkError> {
        let sent = self.hub.lock().send(self.target.sysid, msg).map_err(|e| LinkError::Transport(e.to_string()))?;
        if sent {
            self.stats.sent += 1;
        } else {
            self.stats.lost += 1;
        }
        Ok(sent)
    }

    /// The heartbeat and whatever the engagement sequence wants to send now.
    fn housekeeping(&mut self, t_ns: u64) -> Result<(), LinkError> {
        if t_ns >= self.next_heartbeat_ns {
            self.next_heartbeat_ns = t_ns + HEARTBEAT_PERIOD_NS;
            self.send_message(&mav::heartbeat_gcs())?;
        }
        while let Some(msg) = self.sequencer.poll(t_ns) {
            if let MavMessage::COMMAND_LONG(c) = &msg {
                self.pending_ack = Some((c.command, Instant::now()));
            }
            self.send_message(&msg)?;
        }
        Ok(())
    }

    /// Milliseconds since this link's first command: the `time_boot_ms` we stamp setpoints with.
    fn time_ms(&mut self, t_ns: u64) -> u32 {
        let t0 = *self.t0_ns.get_or_insert(t_ns);
        u32::try_from((t_ns - t0) / 1_000_000).unwrap_or(u32::MAX)
    }

    fn on_report(&mut self, t_ns: u64, report: &VehicleReport, at: Instant, out: &mut Vec<Telemetry>) {
        self.sequencer.on_report(t_ns, report);
        match report {
            VehicleReport::LocalPosition { state, .. } => out.push(Telemetry::State { t_ns, state: *state }),
            VehicleReport::Battery { volts, remaining_pct } => {
                out.push(Telemetry::Battery { t_ns, volts: *volts, remaining_pct: remaining_pct.map(f64::from) })
            }
            VehicleReport::CommandAck { command, .. } => {
                if let Some((_, when)) = self.pending_ack.take_if(|(c, _)| c == command) {
                    let us = at.saturating_duration_since(when).as_micros();
                    self.stats.rtt_us = Some(u32::try_from(us).unwrap_or(u32::MAX));
                    self.stats.acked += 1;
                }
            }
            VehicleReport::Heartbeat { armed, offboard_or_guided, .. } => {
                let mode = format!(
                    "{}, {}",
                    if *offboard_or_guided { "offboard/guided" } else { "not offboard" },
                    if *armed { "armed" } else { "disarmed" }
                );
                if self.last_mode.as_deref() != Some(mode.as_str()) {
                    out.push(Telemetry::Mode { t_ns, mode: mode.clone() });
                    self.last_mode = Some(mode);
                }
                self.armed = Some(*armed);
                self.report_status(t_ns, out);
            }
            VehicleReport::ExtendedSysState { landed } => {
                self.landed = landed.on_ground();
                self.report_status(t_ns, out);
            }
        }
    }

    /// `Telemetry::Status` when the armed flag or the landed state changed.
    fn report_status(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) {
        let now = (self.armed, self.landed);
        if self.last_status != Some(now) {
            out.push(Telemetry::Status { t_ns, armed: now.0, landed: now.1 });
            self.last_status = Some(now);
        }
    }
}

impl Link for MavVehicleLink {
    fn send(&mut self, t_ns: u64, cmd: &Command) -> Result<(), LinkError> {
        // The sequencer owns arming and disarming: it sends (and resends) the commands.
        match cmd {
            Command::Arm => self.sequencer.engage(t_ns),
            Command::StopMotors => self.sequencer.disarm(t_ns),
            // Flight termination: MAV_CMD_COMPONENT_ARM_DISARM with the force magic 21196.
            Command::EmergencyStop => self.sequencer.emergency_stop(t_ns),
            _ => {}
        }
        self.housekeeping(t_ns)?;
        let time_ms = self.time_ms(t_ns);
        let msg = match cmd {
            // ArduCopter must not see targets before its takeoff is done: hold them back.
            Command::Setpoint(_) if !self.sequencer.wants_setpoints() => return Ok(()),
            Command::Setpoint(sp) => {
                // Only setpoints on the wire count towards PX4's warm-up stream.
                if self.send_message(&mav::setpoint_local_ned(sp, self.target, time_ms))? {
                    self.sequencer.on_setpoint_sent(t_ns);
                }
                return Ok(());
            }
            Command::ExternalPose { pos_world, quat_world_body } => {
                mav::odometry(*pos_world, *quat_world_body, None, t_ns / 1_000)
            }
            // PX4/ArduPilot have no "hand back to the onboard planner" message: stop streaming
            // and the vehicle's offboard-loss failsafe (COM_OF_LOSS_T) takes over.
            Command::NotifyStop => return Ok(()),
            // Sent by the sequencer in `housekeeping` above.
            Command::Arm | Command::StopMotors | Command::EmergencyStop => return Ok(()),
            Command::Takeoff { .. } | Command::Land { .. } => {
                return Err(LinkError::Unsupported("on-board take-off and landing: stream setpoints"));
            }
        };
        self.send_message(&msg).map(drop)
    }

    fn poll(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) -> Result<(), LinkError> {
        let frames: Vec<_> = {
            let mut hub = self.hub.lock();
            hub.pump().map_err(|e| LinkError::Transport(e.to_string()))?;
            hub.queue(self.target.sysid).map(|q| q.frames.drain(..).collect()).unwrap_or_default()
        };
        for f in frames {
            if f.header.component_id != self.target.compid && f.header.component_id != 0 {
                continue;
            }
            self.stats.received += 1;
            if let Some(report) = mav::vehicle_report(&f.msg) {
                self.on_report(t_ns, &report, f.at, out);
            }
        }
        self.housekeeping(t_ns)
    }

    fn stats(&self) -> LinkStats {
        self.stats
    }

    fn ready(&self) -> bool {
        matches!(self.sequencer.state(), OffboardState::Engaged)
    }

    fn failure(&self) -> Option<String> {
        match self.sequencer.state() {
            OffboardState::Failed(why) => Some(why.to_string()),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use std::net::UdpSocket;

    use skein_link::mav::{Autopilot, MavCodec, px4_custom_mode};
    use skein_types::{Setpoint, Vec3};

    use super::*;

    const MS: u64 = 1_000_000;

    /// A vehicle socket talking to a link listening on loopback.
    fn rig() -> (MavVehicleLink, UdpSocket, MavCodec) {
        let hub = MavHub::udp(([127, 0, 0, 1], 0).into(), false, None).unwrap();
        let link = hub.vehicle(1, 1).unwrap();
        let vehicle = UdpSocket::bind("127.0.0.1:0").unwrap();
        vehicle.connect(hub.local_addr().unwrap()).unwrap();
        vehicle.set_read_timeout(Some(std::time::Duration::from_millis(200))).unwrap();
        (link, vehicle, MavCodec::new(Endpoint::autopilot(1), None))
    }

    /// Commands the vehicle has received so far (waits briefly for the first datagram).
    fn commands(vehicle: &UdpSocket, codec: &mut MavCodec) -> Vec<mav::MavCmd> {
        let mut buf = [0u8; 512];
        let mut out = Vec::new();
        while let Ok(n) = vehicle.recv(&mut buf) {
            for (_, m) in codec.decode_datagram(&buf[..n]).into_iter().flatten() {
                if let MavMessage::COMMAND_LONG(c) = m {
                    out.push(c.command);
                }
            }
            vehicle.set_read_timeout(Some(std::time::Duration::from_millis(5))).unwrap();
        }
        out
    }

    #[test]
    fn only_setpoints_that_reached_the_vehicle_count_towards_the_warm_up() {
        let (mut link, vehicle, mut codec) = rig();
        let sp = Command::Setpoint(Setpoint::hover(Vec3::new(0.0, 0.0, 0.0)).unwrap());
        link.send(0, &Command::Arm).unwrap();
        // 2 s of setpoints before the vehicle's first frame: nowhere to send them.
        for t in (0..2000).step_by(20) {
            link.poll(t * MS, &mut Vec::new()).unwrap();
            link.send(t * MS, &sp).unwrap();
        }
        assert_eq!(link.stats().sent, 0);
        assert!(link.stats().lost > 0);
        let hb = mav::heartbeat_vehicle(Autopilot::Px4, false, px4_custom_mode(3, 0));
        vehicle.send(&codec.encode(&hb, 1).unwrap()).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let mut heard = Vec::new();
        for t in (2000..=2900).step_by(20) {
            link.poll(t * MS, &mut heard).unwrap();
            link.send(t * MS, &sp).unwrap();
        }
        assert!(heard.iter().any(|t| matches!(t, Telemetry::Status { armed: Some(false), landed: None, .. })));
        assert_eq!(link.offboard_state(), OffboardState::WarmingUp);
        assert!(commands(&vehicle, &mut codec).is_empty(), "offboard asked before 1 s of delivered setpoints");
        for t in (2920..=3100).step_by(20) {
            link.poll(t * MS, &mut Vec::new()).unwrap();
            link.send(t * MS, &sp).unwrap();
        }
        assert_eq!(commands(&vehicle, &mut codec), vec![mav::MavCmd::MAV_CMD_DO_SET_MODE]);
    }
}
