//! One PX4 or ArduPilot vehicle on a [`MavHub`]: setpoints out as SET_POSITION_TARGET_LOCAL_NED,
//! mocap out as ODOMETRY, a GCS heartbeat at 1 Hz, the offboard/GUIDED engagement sequence (only
//! after `Command::Arm`), the disarm (`Command::StopMotors`) and the forced disarm
//! (`Command::EmergencyStop`), and HEARTBEAT, LOCAL_POSITION_NED, COMMAND_ACK, SYS_STATUS,
//! BATTERY_STATUS, EXTENDED_SYS_STATE, STATUSTEXT and RADIO_STATUS in.
//!
//! Every frame from the vehicle's system id and autopilot component counts in
//! `LinkStats::received`, whether or not we read its message (PX4 and ArduPilot stream
//! attitude, position and status at tens of hertz), so a live vehicle's count keeps growing.
//! A telemetry radio's own RADIO_STATUS (the ground radio speaks for itself, not for the
//! vehicle) does not count.
//!
//! Telemetry passed on:
//! - `Battery`: from BATTERY_STATUS of the vehicle's lowest battery id when it carries a voltage;
//!   SYS_STATUS only while no such BATTERY_STATUS came for 5 s (PX4
//!   and ArduPilot send both; SYS_STATUS is "ambiguous on multi-battery systems", common.xml).
//! - `Text`: every STATUSTEXT with its severity, chunked ones joined, repeats within a second
//!   folded into one `"TEXT (xN)"` line (`skein_link::mav::TextRepeats`).
//! - `LinkQuality`, at each RADIO_STATUS: `rssi_dbm` the weaker end of a SiK radio (system '3',
//!   component 68) in dBm, `None` for other radios (device units); `quality_pct` the share of the
//!   vehicle's frames that arrived since the last report, from gaps in their sequence numbers.

use std::time::Instant;

use skein_link::{
    Command, Link, LinkError, LinkStats, Telemetry,
    mav::{
        self, BatteryStatus, COMP_ID_TELEMETRY_RADIO, Endpoint, MavHeader, MavMessage, OffboardSequencer,
        OffboardState, RadioStatus, SIK_RADIO_SYSID, StatusTextAssembler, StatusTextChunk, TextRepeats, VehicleReport,
    },
};

use crate::{MavHub, Spoofing};

/// GCS heartbeat period (ns): MAVLink's 1 Hz.
const HEARTBEAT_PERIOD_NS: u64 = 1_000_000_000;
/// After a BATTERY_STATUS with a voltage, SYS_STATUS battery fields are not passed on for this
/// long (ns).
const BATTERY_STATUS_PREFERRED_NS: u64 = 5_000_000_000;

/// Frames of the vehicle's autopilot that arrived and that its sequence numbers say were lost.
#[derive(Debug, Default)]
struct SequenceGaps {
    last: Option<u8>,
    received: u64,
    lost: u64,
}

impl SequenceGaps {
    /// A frame numbered `seq` arrived. A step back (a duplicate or reordered frame, or a
    /// restarted sender) is not a loss.
    fn on_frame(&mut self, seq: u8) {
        if let Some(prev) = self.last {
            let gap = seq.wrapping_sub(prev).wrapping_sub(1);
            if gap < 128 {
                self.lost += u64::from(gap);
            }
        }
        self.last = Some(seq);
        self.received += 1;
    }

    /// Share of frames that arrived since the last call (%), then start counting anew.
    fn take_quality_pct(&mut self) -> Option<f64> {
        let total = self.received + self.lost;
        let pct = (total > 0).then(|| self.received as f64 * 100.0 / total as f64);
        self.received = 0;
        self.lost = 0;
        pct
    }
}

/// STATUSTEXT chunks to `Telemetry::Text`: joined, then repeats folded.
#[derive(Debug, Default)]
struct TextFeed {
    assembler: StatusTextAssembler,
    repeats: TextRepeats,
}

impl TextFeed {
    fn chunk(&mut self, t_ns: u64, chunk: &StatusTextChunk, out: &mut Vec<Telemetry>) {
        let mut texts = Vec::new();
        self.assembler.push(t_ns, chunk, &mut texts);
        self.pass_on(t_ns, texts, out);
    }

    fn tick(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) {
        let mut texts = Vec::new();
        self.assembler.tick(t_ns, &mut texts);
        self.pass_on(t_ns, texts, out);
        let mut lines = Vec::new();
        self.repeats.tick(t_ns, &mut lines);
        out.extend(lines.into_iter().map(|(severity, text)| Telemetry::Text { t_ns, severity, text }));
    }

    fn pass_on(&mut self, t_ns: u64, texts: Vec<mav::StatusText>, out: &mut Vec<Telemetry>) {
        let mut lines = Vec::new();
        for s in texts {
            self.repeats.offer(t_ns, s.severity, s.text, &mut lines);
        }
        out.extend(lines.into_iter().map(|(severity, text)| Telemetry::Text { t_ns, severity, text }));
    }
}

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
    /// The lowest BATTERY_STATUS id seen: the battery passed on.
    battery_id: Option<u8>,
    /// When a BATTERY_STATUS voltage was last passed on.
    battery_status_ns: Option<u64>,
    texts: TextFeed,
    sequence: SequenceGaps,
    /// Frames with the vehicle's system id from another address (the hub dropped them).
    spoofing: Option<Spoofing>,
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
            battery_id: None,
            battery_status_ns: None,
            texts: TextFeed::default(),
            sequence: SequenceGaps::default(),
            spoofing: None,
        }
    }

    /// Frames someone else sent as this vehicle, from another address (dropped by the hub).
    pub fn spoofing(&self) -> Option<Spoofing> {
        self.spoofing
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

    fn on_report(
        &mut self,
        t_ns: u64,
        report: &VehicleReport,
        from: &MavHeader,
        at: Instant,
        out: &mut Vec<Telemetry>,
    ) {
        self.sequencer.on_report(t_ns, report);
        match report {
            VehicleReport::LocalPosition { state, .. } => out.push(Telemetry::State { t_ns, state: *state }),
            VehicleReport::Battery { volts, remaining_pct } => {
                let preferred =
                    self.battery_status_ns.is_some_and(|t| t_ns.saturating_sub(t) < BATTERY_STATUS_PREFERRED_NS);
                if !preferred {
                    out.push(Telemetry::Battery { t_ns, volts: *volts, remaining_pct: remaining_pct.map(f64::from) });
                }
            }
            VehicleReport::BatteryStatus(b) => self.on_battery_status(t_ns, b, out),
            VehicleReport::StatusText(chunk) => self.texts.chunk(t_ns, chunk, out),
            VehicleReport::RadioStatus(r) => self.on_radio_status(t_ns, from, r, out),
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

    /// `Telemetry::Battery` from the lowest battery id, when its voltage is known.
    fn on_battery_status(&mut self, t_ns: u64, b: &BatteryStatus, out: &mut Vec<Telemetry>) {
        let primary = self.battery_id.map_or(b.id, |id| id.min(b.id));
        self.battery_id = Some(primary);
        if let (true, Some(volts)) = (b.id == primary, b.volts) {
            out.push(Telemetry::Battery { t_ns, volts, remaining_pct: b.remaining_pct.map(f64::from) });
            self.battery_status_ns = Some(t_ns);
        }
    }

    /// `Telemetry::LinkQuality` at each RADIO_STATUS.
    fn on_radio_status(&mut self, t_ns: u64, from: &MavHeader, r: &RadioStatus, out: &mut Vec<Telemetry>) {
        let sik = from.system_id == u32::from(SIK_RADIO_SYSID) && from.component_id == COMP_ID_TELEMETRY_RADIO;
        let rssi_dbm = if sik { r.sik_weakest_dbm() } else { None };
        out.push(Telemetry::LinkQuality { t_ns, quality_pct: self.sequence.take_quality_pct(), rssi_dbm });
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
            match hub.queue(self.target.sysid) {
                Some(q) => {
                    self.spoofing = q.spoofing;
                    q.frames.drain(..).collect()
                }
                None => Vec::new(),
            }
        };
        for f in frames {
            if f.from_radio {
                if let Some(VehicleReport::RadioStatus(r)) = mav::vehicle_report(&f.msg) {
                    self.on_radio_status(t_ns, &f.header, &r, out);
                }
                continue;
            }
            if f.header.component_id != self.target.compid && f.header.component_id != 0 {
                continue;
            }
            self.stats.received += 1;
            if f.header.component_id == self.target.compid {
                self.sequence.on_frame(f.header.sequence);
            }
            if let Some(report) = mav::vehicle_report(&f.msg) {
                self.on_report(t_ns, &report, &f.header, f.at, out);
            }
        }
        self.texts.tick(t_ns, out);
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

    fn compromised(&self) -> Option<String> {
        self.spoofing.map(|s| {
            format!(
                "system {} also speaks from {} (first heard from {}): {} frame(s) dropped",
                self.target.sysid, s.from, s.pinned, s.frames
            )
        })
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

    #[test]
    fn a_radio_status_from_the_vehicles_address_is_passed_on_but_not_counted_as_the_vehicle() {
        let (mut link, vehicle, mut codec) = rig();
        let hb = mav::heartbeat_vehicle(Autopilot::Px4, false, px4_custom_mode(3, 0));
        vehicle.send(&codec.encode(&hb, 1).unwrap()).unwrap();
        let mut radio =
            MavCodec::new(Endpoint { sysid: mav::SIK_RADIO_SYSID, compid: mav::COMP_ID_TELEMETRY_RADIO }, None);
        let status = mav::radio_status(Some(150), Some(140), None, None, 0, 0);
        // A radio elsewhere (another address) says nothing about this vehicle's path.
        let elsewhere = UdpSocket::bind("127.0.0.1:0").unwrap();
        elsewhere.send_to(&radio.encode(&status, 1).unwrap(), link.hub.local_addr().unwrap()).unwrap();
        vehicle.send(&radio.encode(&status, 2).unwrap()).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let mut heard = Vec::new();
        link.poll(0, &mut heard).unwrap();
        let quality: Vec<_> = heard.iter().filter(|t| matches!(t, Telemetry::LinkQuality { .. })).collect();
        assert_eq!(
            quality,
            [&Telemetry::LinkQuality { t_ns: 0, quality_pct: Some(100.0), rssi_dbm: Some(mav::sik_rssi_dbm(140)) }]
        );
        assert_eq!(link.stats().received, 1, "the heartbeat only");
        let hub = link.hub.stats();
        assert_eq!((hub.radio, hub.unknown_sysid, hub.routed), (1, 1, 1), "{hub:?}");
    }
}
