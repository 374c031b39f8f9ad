//! One Crazyflie over a Crazyradio: the station's [`RadioLink`] and the two tasks that pump its
//! packets to and from crazyflie-link's connection on the radio thread.

use std::{
    sync::{
        Arc, OnceLock,
        atomic::{AtomicU32, AtomicU64, AtomicUsize, Ordering::Relaxed},
    },
    time::{Duration, Instant},
};

use crazyflie_link::{Connection, ConnectionStatus, Packet, SharedCrazyradio};
use skein_link::{
    Command, Link, LinkError, LinkStats, Telemetry,
    crtp::{self, telemetry::Incoming},
};
use tokio::sync::mpsc::{self, error::TrySendError};

use super::{
    AckStats, Backlog, MIN_BROADCAST_DRONES, Offer, echo_request, echo_rtt_us, hub::KeepAlive, is_rejected,
    merge_link_quality, must_arrive, packed_pose,
};
use crate::{crtp_telemetry::LinkTelemetry, crtp_udp::command_packets};

/// Packets queued from the station to one connection (a few ticks' worth).
pub(crate) const UPLINK_QUEUE: usize = 32;
/// Packets queued from one connection to the station between two polls.
pub(crate) const DOWNLINK_QUEUE: usize = 256;
/// How often a link-echo probe measures the round trip. Its replies also keep `received`
/// growing (crazyflie-link does not hand over the Crazyflie's empty acks), so the station sees
/// the link alive within its 300 ms window on the ground, when it sends nothing.
const ECHO_PERIOD: Duration = Duration::from_millis(100);
/// `rtt_us` before the first echo reply.
const NO_RTT: u32 = u32::MAX;
/// How often crazyflie-link's link statistics (ack rate, dongle RSSI) are read: its window.
const STATS_PERIOD: Duration = Duration::from_secs(1);

/// What reaches a channel's broadcaster.
pub(crate) enum Broadcast {
    /// The dongle to send on (lent by each connection opened on the channel; the first is kept).
    Radio(SharedCrazyradio),
    /// One drone's pose of the mocap frame at `t_ns`.
    Pose {
        /// The frame (station time, the same for every drone of a frame).
        t_ns: u64,
        /// The packed body, already checked to encode.
        pose: crtp::PackedPose,
        /// The drone's counters.
        shared: Arc<Shared>,
    },
}

/// Counters and state the radio thread updates and the station reads, without locks.
#[derive(Debug)]
pub(crate) struct Shared {
    acked: AtomicU64,
    lost: AtomicU64,
    received: AtomicU64,
    rtt_us: AtomicU32,
    failure: OnceLock<String>,
    /// crazyflie-link's ack rate (f32 bits) and dongle RSSI (f32 bits, NaN: none), and how
    /// many times they were read.
    ack_quality: AtomicU32,
    ack_rssi: AtomicU32,
    ack_reads: AtomicU64,
}

impl Default for Shared {
    fn default() -> Self {
        Self {
            acked: AtomicU64::new(0),
            lost: AtomicU64::new(0),
            received: AtomicU64::new(0),
            rtt_us: AtomicU32::new(NO_RTT),
            failure: OnceLock::new(),
            ack_quality: AtomicU32::new(0),
            ack_rssi: AtomicU32::new(f32::NAN.to_bits()),
            ack_reads: AtomicU64::new(0),
        }
    }
}

impl Shared {
    /// Count `n` packets lost.
    pub(crate) fn lose(&self, n: u64) {
        self.lost.fetch_add(n, Relaxed);
    }

    fn fail(&self, why: String) {
        let _ = self.failure.set(why);
    }

    /// Keep crazyflie-link's latest statistics.
    fn store_ack_stats(&self, stats: AckStats) {
        self.ack_quality.store(stats.quality.to_bits(), Relaxed);
        self.ack_rssi.store(stats.rssi_dbm.unwrap_or(f32::NAN).to_bits(), Relaxed);
        self.ack_reads.fetch_add(1, Relaxed);
    }

    /// The latest statistics and how many reads there were.
    fn ack_stats(&self) -> (u64, Option<AckStats>) {
        let reads = self.ack_reads.load(Relaxed);
        let rssi = f32::from_bits(self.ack_rssi.load(Relaxed));
        let stats = AckStats {
            quality: f32::from_bits(self.ack_quality.load(Relaxed)),
            rssi_dbm: (!rssi.is_nan()).then_some(rssi),
        };
        (reads, (reads > 0).then_some(stats))
    }
}

/// The radio-thread ends of one link's channels.
pub(crate) struct Pumps {
    /// Packets from the station.
    pub uplink: mpsc::Receiver<Vec<u8>>,
    /// Packets to the station.
    pub downlink: mpsc::Sender<Vec<u8>>,
    /// The link's counters.
    pub shared: Arc<Shared>,
    /// Zero of the echo probes' µs clock.
    pub epoch: Instant,
}

/// The station ends of one link's outgoing channels.
pub(crate) struct Uplinks {
    /// To the drone's own connection.
    pub own: mpsc::Sender<Vec<u8>>,
    /// To the channel's mocap broadcaster.
    pub poses: mpsc::Sender<Broadcast>,
    /// Drones open on the link's dongle and channel.
    pub drones: Arc<AtomicUsize>,
}

/// A Crazyflie reached through a Crazyradio with crazyflie-link. Never blocks: commands are
/// queued to the radio thread (a full queue counts the packet lost), received packets drained.
///
/// Commands that [`must_arrive`] (all but setpoints and poses) wait in a backlog when the queue
/// is full and go out, in order, at the next send or poll; meanwhile setpoints and poses are
/// dropped rather than overtaking them.
///
/// Counters: `sent`, packets queued to the radio thread; `acked`, packets crazyflie-link took
/// on a live connection (it retransmits each until the Crazyflie acks it, and closes the
/// connection after 1 s without acks: it does not report per-packet acks); `lost`, queue full
/// (setpoints and poses), connection closed, backlog overflow, or a broadcast that could not be
/// sent; `received`, packets from the drone (echo replies included); `rtt_us`, the last
/// link-echo round trip (port 15, every 100 ms).
///
/// Telemetry: the link runs a [`skein_link::crtp::telemetry::TelemetryClient`] in `poll`, as
/// over UDP; its requests go to the uplink queue only when no command waits in the backlog
/// (else they count as lost and the client asks again). Link quality carries crazyflie-link's
/// ack rate over its last second, with the drone's `radio.rssi`, or the dongle's RSSI when the
/// drone does not log it.
pub struct RadioLink {
    uplinks: Uplinks,
    downlink: mpsc::Receiver<Vec<u8>>,
    shared: Arc<Shared>,
    id: u8,
    sent: u64,
    lost: u64,
    rejected: u64,
    backlog: Backlog,
    telemetry: LinkTelemetry,
    ack_reads_seen: u64,
    _keep: Arc<KeepAlive>,
}

impl std::fmt::Debug for RadioLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RadioLink").field("id", &self.id).field("stats", &self.stats()).finish_non_exhaustive()
    }
}

impl RadioLink {
    pub(crate) fn new(
        uplinks: Uplinks,
        downlink: mpsc::Receiver<Vec<u8>>,
        shared: Arc<Shared>,
        id: u8,
        telemetry: LinkTelemetry,
        keep: Arc<KeepAlive>,
    ) -> Self {
        Self {
            uplinks,
            downlink,
            shared,
            id,
            sent: 0,
            lost: 0,
            rejected: 0,
            backlog: Backlog::default(),
            telemetry,
            ack_reads_seen: 0,
            _keep: keep,
        }
    }

    /// The telemetry client, if the link runs one.
    pub fn telemetry(&self) -> Option<&crtp::telemetry::TelemetryClient> {
        self.telemetry.client()
    }

    /// Set parameter `name` to `value` once the parameter table is known; false without
    /// telemetry.
    pub fn set_param(&mut self, name: &str, value: f64) -> bool {
        self.telemetry.client_mut().map(|c| c.set_param(name, value)).is_some()
    }

    /// The drone's id in packed mocap broadcasts: the last byte of its radio address.
    pub fn id(&self) -> u8 {
        self.id
    }

    fn count<T>(&mut self, queued: Result<(), TrySendError<T>>) {
        match queued {
            Ok(()) => self.sent += 1,
            Err(TrySendError::Full(_)) => self.lost += 1,
            Err(TrySendError::Closed(_)) => {
                self.lost += 1;
                self.uplink_closed();
            }
        }
    }

    fn uplink_closed(&self) {
        self.shared.fail("the radio thread's task for this link stopped".into());
    }

    /// Queue what waits in the backlog, in order, as far as there is room.
    fn flush_backlog(&mut self) {
        let own = &self.uplinks.own;
        let done = self.backlog.flush(|packet| match own.try_send(packet) {
            Ok(()) => Offer::Queued,
            Err(TrySendError::Full(packet)) => Offer::Full(packet),
            Err(TrySendError::Closed(_)) => Offer::Closed,
        });
        self.sent += done.queued;
        self.lost += done.dropped;
        if done.closed {
            self.uplink_closed();
        }
    }
}

impl Link for RadioLink {
    fn send(&mut self, t_ns: u64, cmd: &Command) -> Result<(), LinkError> {
        let encode = |e: crtp::CrtpError| LinkError::Transport(format!("CRTP encode: {e}"));
        if let Command::ExternalPose { pos_world, quat_world_body } = cmd
            && self.uplinks.drones.load(Relaxed) >= MIN_BROADCAST_DRONES
        {
            let pose = packed_pose(self.id, pos_world, quat_world_body).map_err(encode)?;
            let shared = self.shared.clone();
            let queued = self.uplinks.poses.try_send(Broadcast::Pose { t_ns, pose, shared });
            self.count(queued);
            return Ok(());
        }
        let reliable = must_arrive(cmd);
        for packet in command_packets(cmd).map_err(encode)? {
            if reliable {
                if self.backlog.push(packet) {
                    self.lost += 1;
                }
            } else if self.backlog.is_empty() {
                let queued = self.uplinks.own.try_send(packet);
                self.count(queued);
            } else {
                // Superseded by the next one anyway; it must not overtake a waiting command.
                self.lost += 1;
            }
        }
        self.flush_backlog();
        Ok(())
    }

    /// Queue waiting commands, drain what the drone sent (log and parameter packets to the
    /// telemetry client; packets on ports we speak that fail to decode count as rejected),
    /// then queue the client's requests.
    fn poll(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) -> Result<(), LinkError> {
        self.flush_backlog();
        let from = out.len();
        while let Ok(packet) = self.downlink.try_recv() {
            match self.telemetry.incoming(t_ns, &packet, out) {
                Incoming::Rejected => self.rejected += 1,
                Incoming::Used => {}
                Incoming::Other if is_rejected(&packet) => self.rejected += 1,
                Incoming::Other => {}
            }
        }
        let (reads, stats) = self.shared.ack_stats();
        let fresh = reads != self.ack_reads_seen;
        self.ack_reads_seen = reads;
        let drone_rssi = self.telemetry.client().is_some_and(|c| c.logs_rssi());
        merge_link_quality(t_ns, out, from, stats, fresh, drone_rssi);
        let packets: Vec<Vec<u8>> = self.telemetry.outgoing(t_ns, out).collect();
        for packet in packets {
            if self.backlog.is_empty() {
                let queued = self.uplinks.own.try_send(packet);
                self.count(queued);
            } else {
                self.lost += 1;
            }
        }
        Ok(())
    }

    fn stats(&self) -> LinkStats {
        let rtt = self.shared.rtt_us.load(Relaxed);
        LinkStats {
            sent: self.sent,
            acked: self.shared.acked.load(Relaxed),
            lost: self.lost + self.shared.lost.load(Relaxed),
            received: self.shared.received.load(Relaxed),
            rejected: self.rejected,
            rtt_us: (rtt != NO_RTT).then_some(rtt),
        }
    }

    /// Ready once connected (opening waits for that), until crazyflie-link drops the connection.
    fn ready(&self) -> bool {
        self.shared.failure.get().is_none()
    }

    /// crazyflie-link's reason for closing the connection (e.g. `Connection timeout`: no ack
    /// for 1 s). The link does not reconnect.
    fn failure(&self) -> Option<String> {
        self.shared.failure.get().cloned()
    }
}

/// On the radio thread: start the uplink and downlink pumps of a fresh connection.
pub(crate) fn start(connection: Connection, pumps: Pumps) {
    let connection = Arc::new(connection);
    let Pumps { uplink, downlink, shared, epoch } = pumps;
    tokio::spawn(pump_up(connection.clone(), uplink, shared.clone(), epoch));
    tokio::spawn(pump_down(connection, downlink, shared, epoch));
}

fn micros_since(epoch: Instant) -> u64 {
    u64::try_from(epoch.elapsed().as_micros()).unwrap_or(u64::MAX)
}

/// Station packets and echo probes into the connection, until the station drops the link;
/// then close the connection (which also ends [`pump_down`]).
async fn pump_up(
    connection: Arc<Connection>,
    mut uplink: mpsc::Receiver<Vec<u8>>,
    shared: Arc<Shared>,
    epoch: Instant,
) {
    let mut echo = tokio::time::interval(ECHO_PERIOD);
    echo.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut statistics = tokio::time::interval(STATS_PERIOD);
    statistics.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            packet = uplink.recv() => match packet {
                Some(packet) => {
                    let delivered = hand_over(&connection, &packet).await;
                    let counter = if delivered { &shared.acked } else { &shared.lost };
                    counter.fetch_add(1, Relaxed);
                }
                None => break,
            },
            _ = echo.tick() => {
                if shared.failure.get().is_none() {
                    hand_over(&connection, &echo_request(micros_since(epoch))).await;
                }
            }
            _ = statistics.tick() => {
                if let Some(s) = connection.link_statistics().await {
                    shared.store_ack_stats(AckStats { quality: s.link_quality, rssi_dbm: s.rssi });
                }
            }
        }
    }
    connection.close().await;
}

/// Give one packet to crazyflie-link; false if it is empty or the connection is closed.
async fn hand_over(connection: &Connection, packet: &[u8]) -> bool {
    let Some((&hdr, payload)) = packet.split_first() else { return false };
    // `Packet::new`, not `From<Vec<u8>>` (which indexes the first byte); safelink rewrites the
    // link bits anyway.
    let packet = Packet::new(crtp::port_of(hdr), crtp::channel_of(hdr), payload.to_vec());
    connection.send_packet(packet).await.is_ok()
}

/// The drone's packets to the station (echo replies become `rtt_us`), until the connection
/// closes; then record why.
async fn pump_down(connection: Arc<Connection>, downlink: mpsc::Sender<Vec<u8>>, shared: Arc<Shared>, epoch: Instant) {
    while let Ok(packet) = connection.recv_packet().await {
        shared.received.fetch_add(1, Relaxed);
        let bytes: Vec<u8> = packet.into();
        if let Some(rtt) = echo_rtt_us(&bytes, micros_since(epoch)) {
            shared.rtt_us.store(rtt.min(NO_RTT - 1), Relaxed);
            continue;
        }
        if downlink.try_send(bytes).is_err() {
            shared.lose(1);
        }
    }
    let why = match connection.status().await {
        ConnectionStatus::Disconnected(why) => why,
        other => format!("crazyflie-link stopped delivering packets ({other:?})"),
    };
    shared.fail(why);
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_types::{Setpoint, UnitQuaternion, Vec3};
    use tokio::sync::oneshot;

    struct Rig {
        link: RadioLink,
        own: mpsc::Receiver<Vec<u8>>,
        poses: mpsc::Receiver<Broadcast>,
        down: mpsc::Sender<Vec<u8>>,
        drones: Arc<AtomicUsize>,
    }

    /// A link wired to plain channels instead of the radio thread.
    fn rig(drones: usize) -> Rig {
        let (own_tx, own) = mpsc::channel(2);
        let (poses_tx, poses) = mpsc::channel(8);
        let (down, down_rx) = mpsc::channel(8);
        let drones = Arc::new(AtomicUsize::new(drones));
        let (stop, _) = oneshot::channel();
        let uplinks = Uplinks { own: own_tx, poses: poses_tx, drones: drones.clone() };
        let telemetry = LinkTelemetry::new(None, crate::TocStore::in_memory()).unwrap();
        let link = RadioLink::new(
            uplinks,
            down_rx,
            Arc::new(Shared::default()),
            0x07,
            telemetry,
            Arc::new(KeepAlive::new(stop)),
        );
        Rig { link, own, poses, down, drones }
    }

    fn pose() -> Command {
        Command::ExternalPose { pos_world: Vec3::new(1.0, -2.0, 0.5), quat_world_body: UnitQuaternion::identity() }
    }

    #[test]
    fn a_lone_drone_gets_its_pose_unicast() {
        let mut r = rig(1);
        r.link.send(5, &pose()).unwrap();
        let packet = r.own.try_recv().unwrap();
        assert!(matches!(crtp::decode(&packet), Ok(crtp::CrtpMessage::ExtPose { .. })));
        assert!(r.poses.try_recv().is_err());
        assert_eq!(r.link.stats().sent, 1);
    }

    #[test]
    fn shared_channels_get_poses_broadcast_with_the_address_byte() {
        let mut r = rig(1);
        r.drones.store(3, Relaxed);
        r.link.send(42, &pose()).unwrap();
        assert!(r.own.try_recv().is_err());
        match r.poses.try_recv() {
            Ok(Broadcast::Pose { t_ns, pose, .. }) => assert_eq!((t_ns, pose.id), (42, 0x07)),
            _ => panic!("no pose for the broadcaster"),
        }
        let far = Command::ExternalPose { pos_world: Vec3::new(99.0, 0.0, 0.0), quat_world_body: Default::default() };
        assert!(r.link.send(43, &far).is_err(), "out of the packed range: an error, not a spoiled packet");
    }

    #[test]
    fn a_full_queue_counts_lost_and_never_blocks() {
        let mut r = rig(1);
        let sp = Command::Setpoint(Setpoint::hover(Vec3::new(0.0, 0.0, 1.0)).unwrap());
        for t in 0..5 {
            r.link.send(t, &sp).unwrap();
        }
        assert_eq!((r.link.stats().sent, r.link.stats().lost), (2, 3));
        assert!(r.link.ready());
    }

    #[test]
    fn stop_and_land_wait_for_room_and_go_out_in_order() {
        let mut r = rig(1);
        let sp = Command::Setpoint(Setpoint::hover(Vec3::new(0.0, 0.0, 0.3)).unwrap());
        r.link.send(0, &sp).unwrap();
        r.link.send(1, &sp).unwrap(); // the queue (2) is full now
        r.link.send(2, &Command::Land { height_m: 0.0, duration_s: 2.0 }).unwrap();
        r.link.send(3, &Command::StopMotors).unwrap();
        r.link.send(4, &sp).unwrap();
        assert_eq!((r.link.stats().sent, r.link.stats().lost), (2, 1), "only the late setpoint is lost");
        let mut got = Vec::new();
        for t in 5..20 {
            while let Ok(p) = r.own.try_recv() {
                got.push(p);
            }
            r.link.poll(t, &mut Vec::new()).unwrap();
        }
        let mut want = Vec::new();
        for cmd in [&sp, &sp, &Command::Land { height_m: 0.0, duration_s: 2.0 }, &Command::StopMotors] {
            want.extend(command_packets(cmd).unwrap());
        }
        assert_eq!(got, want);
        assert_eq!(r.link.stats().sent, want.len() as u64);
        assert_eq!(crtp::decode(got.last().unwrap()), Ok(crtp::CrtpMessage::Arm(false)), "stop ends with the disarm");
    }

    #[test]
    fn a_stopped_radio_task_fails_the_link() {
        let mut r = rig(1);
        drop(r.own);
        r.link.send(0, &Command::NotifyStop).unwrap();
        assert_eq!(r.link.stats().lost, 1);
        assert!(!r.link.ready());
        assert!(r.link.failure().is_some_and(|why| why.contains("stopped")));
    }

    #[test]
    fn the_telemetry_client_runs_in_poll_and_the_ack_rate_becomes_link_quality() {
        let mut r = rig(1);
        r.link.telemetry = LinkTelemetry::new(Some(Default::default()), crate::TocStore::in_memory()).unwrap();
        let mut out = Vec::new();
        r.link.poll(0, &mut out).unwrap();
        assert_eq!(r.own.try_recv().unwrap(), vec![0x5D, 5], "the log reset goes to the connection");
        r.down.try_send(vec![0x5D, 5, 0, 0]).unwrap();
        r.down.try_send(vec![0x5E, 1]).unwrap();
        r.link.shared.store_ack_stats(AckStats { quality: 0.5, rssi_dbm: None });
        r.link.poll(20, &mut out).unwrap();
        assert_eq!(r.own.try_recv().unwrap(), vec![0x5C, 3], "answered: the log TOC info next");
        assert_eq!(r.link.stats().rejected, 1, "a log data packet too short to be one");
        assert_eq!(out, [Telemetry::LinkQuality { t_ns: 20, quality_pct: Some(50.0), rssi_dbm: None }]);
        r.link.poll(40, &mut out).unwrap();
        assert_eq!(out.len(), 1, "the same statistics are not told twice");
        assert!(r.link.set_param("stabilizer.estimator", 2.0));
    }

    #[test]
    fn poll_drains_and_rejects_bad_packets_on_our_ports() {
        let mut r = rig(1);
        r.down.try_send(crtp::NULL_PACKET.to_vec()).unwrap();
        r.down.try_send(vec![crtp::header(crtp::PORT_COMMANDER_GENERIC, 0), 0xEE]).unwrap();
        r.down.try_send(vec![0x00, b'o', b'k']).unwrap();
        r.link.poll(0, &mut Vec::new()).unwrap();
        assert_eq!(r.link.stats().rejected, 1);
        assert_eq!(r.link.stats().rtt_us, None);
    }
}
