//! Crazyflies over a Crazyradio (`radio://DEVICE/CHANNEL/2M/ADDRESS`), through Bitcraze's
//! `crazyflie-link` 0.5 (behind the `radio` cargo feature).
//!
//! The async crazyflie-link connections live on one background thread with its own
//! current-thread tokio runtime; each `RadioLink` talks to its connection through bounded
//! channels (`try_send`/`try_recv`), so the station never waits on the radio. All drones on
//! one dongle share it through one `LinkContext`, as crazyflie-link intends.
//!
//! Commands map to CRTP exactly as over UDP ([`crate::crtp_udp::command_packets`]), with one
//! exception:
//! when two or more drones share a dongle and a channel, mocap poses go out as packed
//! `EXT_POSE_PACKED` broadcasts (address `FFE7E7E7E7`, no ack), two drones per packet, each body
//! tagged with the last byte of its drone's address. crazyradio's `SharedCrazyradio` sends
//! without ack (`send_packet_no_ack_async`) on the same dongle the connections use.
//!
//! This file holds the pure parts (compiled and tested without the feature, so CI runs them):
//! which commands must arrive and the backlog that holds them while the uplink queue is full,
//! the echo probe that measures the round trip (and, sent every 100 ms, keeps `received`
//! growing: crazyflie-link does not hand over the Crazyflie's empty acks), and the errors. The batching
//! of one mocap frame is in `radio/batch.rs`; the thread, the connections and the broadcaster
//! in `radio/hub.rs` and `radio/link.rs` (feature `radio` only).
#![cfg_attr(not(feature = "radio"), allow(dead_code))]

mod batch;
#[cfg(feature = "radio")]
mod hub;
#[cfg(feature = "radio")]
mod link;

#[cfg(feature = "radio")]
pub(crate) use hub::RadioHubs;
#[cfg(feature = "radio")]
pub use link::RadioLink;

use skein_link::{
    Command, LinkUri, Telemetry,
    crtp::{self, CrtpError, CrtpMessage, PackedPose},
};
use skein_types::{UnitQuaternion, Vec3};

/// The broadcast address every Crazyflie listens to (besides its own), sent without ack.
pub(crate) const BROADCAST_ADDRESS: [u8; 5] = [0xFF, 0xE7, 0xE7, 0xE7, 0xE7];

/// From this many drones on one dongle and channel on, mocap goes out as packed broadcasts.
pub(crate) const MIN_BROADCAST_DRONES: usize = 2;

/// First payload bytes of our link-echo probes (port 15, channel 0), told apart from others.
const ECHO_TAG: [u8; 2] = *b"sk";

/// Why a Crazyradio link could not be opened.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RadioError {
    /// No Crazyradio with this index is plugged in.
    #[error("no Crazyradio with index {device} found (USB 1915:7777): is the dongle plugged in?")]
    NoDongle {
        /// The URI's DEVICE index.
        device: u8,
    },
    /// The dongle is there but this user may not open it.
    #[error(
        "Crazyradio {device}: no permission to open USB 1915:7777 (on Linux add the udev rule \
         in docs/links.md, then re-plug the dongle)"
    )]
    Access {
        /// The URI's DEVICE index.
        device: u8,
    },
    /// Another USB or dongle error.
    #[error("Crazyradio {device}: {reason}")]
    Usb {
        /// The URI's DEVICE index.
        device: u8,
        /// What libusb or crazyradio said.
        reason: String,
    },
    /// A data rate crazyflie-link 0.5 cannot use.
    #[error(
        "data rate {0}: crazyflie-link 0.5 ignores the URI's rate and always flies at 2M; \
         set the Crazyflie to 2M and use radio://DEVICE/CHANNEL/2M/ADDRESS"
    )]
    Rate(&'static str),
    /// Two drones on one dongle and channel whose addresses end in the same byte.
    #[error(
        "another drone on this dongle and channel has an address ending in {0:02X}: packed mocap \
         broadcasts tell drones apart by that byte"
    )]
    DuplicateId(u8),
    /// crazyflie-link refused or failed the connection.
    #[error("crazyflie-link: {0}")]
    Link(String),
    /// The background radio thread could not start or stopped.
    #[error("radio thread: {0}")]
    Runtime(String),
    /// Opening did not finish in time.
    #[error("opening the link took longer than {0} s")]
    Timeout(u64),
}

/// Refuse the rates crazyflie-link 0.5 cannot set (it parses but never applies the URI's rate,
/// and the dongle resets to 2 Mbit/s). Reads the rate from the URI's printed form
/// (`radio://D/C/RATE/ADDRESS`): skein-link does not export its `RadioRate` type by name.
pub(crate) fn check_rate(uri: &LinkUri) -> Result<(), RadioError> {
    let printed = uri.to_string();
    let rate = printed.strip_prefix("radio://").and_then(|rest| rest.split('/').nth(2)).unwrap_or("?");
    match rate {
        "2M" => Ok(()),
        "1M" => Err(RadioError::Rate("1M")),
        "250K" => Err(RadioError::Rate("250K")),
        _ => Err(RadioError::Link(format!("{printed}: not a radio:// URI"))),
    }
}

/// Whether `cmd` must reach the drone even when the uplink queue is full. Setpoints and poses
/// are superseded by the next one within a tick; every other command (arming, take-off, landing,
/// stopping the motors, hand-over, emergency stop) may be the last thing a drone hears.
pub(crate) fn must_arrive(cmd: &Command) -> bool {
    !matches!(cmd, Command::Setpoint(_) | Command::ExternalPose { .. })
}

/// What the uplink did with a packet offered to it.
#[derive(Debug, PartialEq, Eq)]
pub(crate) enum Offer {
    /// Queued to the radio thread.
    Queued,
    /// The queue is full: the packet comes back.
    Full(Vec<u8>),
    /// The radio thread's end is gone.
    Closed,
}

/// What one [`Backlog::flush`] did.
#[derive(Debug, Default, PartialEq, Eq)]
pub(crate) struct Flushed {
    /// Packets queued to the radio thread.
    pub queued: u64,
    /// Packets dropped because the uplink is closed.
    pub dropped: u64,
    /// The uplink is closed.
    pub closed: bool,
}

/// Packets of commands that [`must_arrive`], waiting (in order) for room in a full uplink queue.
/// They go out first at the next send or poll; while any wait, setpoints and poses are dropped
/// (counted lost) rather than overtaking them.
#[derive(Debug, Default)]
pub(crate) struct Backlog {
    waiting: std::collections::VecDeque<Vec<u8>>,
}

impl Backlog {
    /// Packets kept at most; beyond, the oldest is dropped (the newest commands say what the
    /// station wants now).
    pub(crate) const MAX: usize = 64;

    /// Nothing waits.
    pub(crate) fn is_empty(&self) -> bool {
        self.waiting.is_empty()
    }

    /// Packets waiting.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.waiting.len()
    }

    /// Queue `packet` behind the waiting ones; returns true if the oldest had to be dropped.
    pub(crate) fn push(&mut self, packet: Vec<u8>) -> bool {
        self.waiting.push_back(packet);
        let over = self.waiting.len() > Self::MAX;
        if over {
            self.waiting.pop_front();
        }
        over
    }

    /// Offer the waiting packets to `offer` in order until one is refused (it stays first in
    /// line) or the uplink is closed (everything waiting is dropped).
    pub(crate) fn flush(&mut self, mut offer: impl FnMut(Vec<u8>) -> Offer) -> Flushed {
        let mut done = Flushed::default();
        while let Some(packet) = self.waiting.pop_front() {
            match offer(packet) {
                Offer::Queued => done.queued += 1,
                Offer::Full(packet) => {
                    self.waiting.push_front(packet);
                    break;
                }
                Offer::Closed => {
                    done.dropped = 1 + self.waiting.len() as u64;
                    done.closed = true;
                    self.waiting.clear();
                }
            }
        }
        done
    }
}

/// The body of a packed broadcast for the drone whose address ends in `id`, checked to encode
/// (positions within ±32.767 m, finite attitude) so one bad pose never spoils a shared packet.
pub(crate) fn packed_pose(id: u8, pos_world: &Vec3, quat: &UnitQuaternion<f64>) -> Result<PackedPose, CrtpError> {
    let pose = PackedPose { id, pos_world: *pos_world, quat: *quat };
    crtp::encode(&CrtpMessage::ExtPosePacked(vec![pose]))?;
    Ok(pose)
}

/// A downlink packet on a port we speak that does not decode (counted as rejected).
pub(crate) fn is_rejected(packet: &[u8]) -> bool {
    let ours = packet.first().is_some_and(|h| matches!(crtp::port_of(*h), 6..=9));
    ours && !crtp::is_null(packet) && crtp::decode(packet).is_err() && crtp::reply(packet).is_none()
}

/// The radio's own view of the link: crazyflie-link's statistics over its last second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AckStats {
    /// Share of packets the Crazyflie acknowledged (0 to 1).
    pub quality: f32,
    /// RSSI the dongle measured on the acks (dBm), where the dongle measures it.
    pub rssi_dbm: Option<f32>,
}

/// Complete the link quality reported since `from` in `out`: the drone's own reports
/// (`radio.rssi`, through the telemetry client) get the radio's ack rate; a fresh `stats`
/// becomes a report of its own (ack rate and the dongle's RSSI) when the drone reports no RSSI.
pub(crate) fn merge_link_quality(
    t_ns: u64,
    out: &mut Vec<Telemetry>,
    from: usize,
    stats: Option<AckStats>,
    fresh: bool,
    drone_reports_rssi: bool,
) {
    let pct = stats.map(|s| f64::from(s.quality) * 100.0);
    for tm in out.iter_mut().skip(from) {
        if let Telemetry::LinkQuality { quality_pct, .. } = tm {
            *quality_pct = quality_pct.or(pct);
        }
    }
    if let (Some(s), true, false) = (stats, fresh, drone_reports_rssi) {
        out.push(Telemetry::LinkQuality { t_ns, quality_pct: pct, rssi_dbm: s.rssi_dbm.map(f64::from) });
    }
}

/// A link-echo probe sent at `sent_us` (µs on the radio thread's clock). The Crazyflie returns
/// port 15 channel 0 packets as they came, so the reply carries its own send time.
pub(crate) fn echo_request(sent_us: u64) -> Vec<u8> {
    let mut packet = Vec::with_capacity(1 + ECHO_TAG.len() + 8);
    packet.push(crtp::header(crtp::PORT_LINK, 0));
    packet.extend_from_slice(&ECHO_TAG);
    packet.extend_from_slice(&sent_us.to_le_bytes());
    packet
}

/// The round trip (µs, saturated) if `packet` is the reply to one of our echo probes, received
/// at `now_us`. `None` for every other packet.
pub(crate) fn echo_rtt_us(packet: &[u8], now_us: u64) -> Option<u32> {
    let (&hdr, payload) = packet.split_first()?;
    if crtp::port_of(hdr) != crtp::PORT_LINK || crtp::channel_of(hdr) != 0 || crtp::is_null(packet) {
        return None;
    }
    let stamp = payload.strip_prefix(&ECHO_TAG)?;
    let sent_us = u64::from_le_bytes(stamp.try_into().ok()?);
    let rtt = now_us.checked_sub(sent_us)?;
    Some(u32::try_from(rtt).unwrap_or(u32::MAX))
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_types::Setpoint;

    #[test]
    fn only_2m_is_accepted() {
        let uri = |s: &str| s.parse::<LinkUri>().unwrap();
        assert_eq!(check_rate(&uri("radio://0/80/2M/E7E7E7E7E7")), Ok(()));
        assert_eq!(check_rate(&uri("radio://1/0/1M/E7E7E7E701")), Err(RadioError::Rate("1M")));
        let slow = check_rate(&uri("radio://0/125/250K/0102030405")).unwrap_err();
        assert_eq!(slow, RadioError::Rate("250K"));
        assert!(slow.to_string().contains("2M"));
        assert!(matches!(check_rate(&uri("udp://127.0.0.1:19850")), Err(RadioError::Link(_))));
    }

    #[test]
    fn only_setpoints_and_poses_may_be_dropped() {
        let sp = Command::Setpoint(Setpoint::hover(Vec3::new(0.5, -1.0, 1.2)).unwrap());
        let pose = Command::ExternalPose { pos_world: Vec3::zeros(), quat_world_body: UnitQuaternion::identity() };
        assert!(!must_arrive(&sp) && !must_arrive(&pose));
        for cmd in [
            Command::Arm,
            Command::StopMotors,
            Command::EmergencyStop,
            Command::NotifyStop,
            Command::Takeoff { height_m: 0.5, duration_s: 2.0 },
            Command::Land { height_m: 0.0, duration_s: 2.0 },
        ] {
            assert!(must_arrive(&cmd), "{cmd:?}");
        }
    }

    #[test]
    fn the_backlog_keeps_order_through_a_full_queue() {
        let mut backlog = Backlog::default();
        for i in 0..3u8 {
            assert!(!backlog.push(vec![i]));
        }
        let room = std::cell::Cell::new(1);
        let mut got = Vec::new();
        let mut offer = |p: Vec<u8>| {
            if room.get() == 0 {
                return Offer::Full(p);
            }
            room.set(room.get() - 1);
            got.push(p);
            Offer::Queued
        };
        assert_eq!(backlog.flush(&mut offer), Flushed { queued: 1, dropped: 0, closed: false });
        assert_eq!(backlog.len(), 2);
        room.set(5);
        assert_eq!(backlog.flush(&mut offer), Flushed { queued: 2, dropped: 0, closed: false });
        assert!(backlog.is_empty());
        assert_eq!(got, vec![vec![0], vec![1], vec![2]]);
    }

    #[test]
    fn the_backlog_is_bounded_and_dropped_when_the_uplink_closes() {
        let mut backlog = Backlog::default();
        let dropped: usize = (0..Backlog::MAX + 3).map(|i| usize::from(backlog.push(vec![i as u8]))).sum();
        assert_eq!((dropped, backlog.len()), (3, Backlog::MAX));
        let mut first = None;
        let done = backlog.flush(|p| {
            first.get_or_insert(p);
            Offer::Closed
        });
        assert_eq!(first, Some(vec![3]), "the oldest three went");
        assert_eq!(done, Flushed { queued: 0, dropped: Backlog::MAX as u64, closed: true });
        assert!(backlog.is_empty());
    }

    #[test]
    fn packed_pose_checks_the_wire_range() {
        let q = UnitQuaternion::identity();
        assert_eq!(packed_pose(0xE7, &Vec3::new(1.0, 2.0, 3.0), &q).unwrap().id, 0xE7);
        assert!(packed_pose(1, &Vec3::new(40.0, 0.0, 0.0), &q).is_err());
        assert!(packed_pose(1, &Vec3::new(0.0, f64::INFINITY, 0.0), &q).is_err());
    }

    #[test]
    fn echo_round_trip() {
        let probe = echo_request(1_000);
        assert_eq!(probe.len(), 11);
        assert!(!crtp::is_null(&probe));
        assert_eq!(echo_rtt_us(&probe, 3_500), Some(2_500));
        // crazyflie-link hands replies over with the link bits cleared.
        let mut cleared = probe.clone();
        cleared[0] &= 0xF3;
        assert_eq!(echo_rtt_us(&cleared, 1_000), Some(0));
        assert_eq!(echo_rtt_us(&probe, 999), None, "a reply from the future is not ours");
        assert_eq!(echo_rtt_us(&probe[..5], 2_000), None);
        assert_eq!(echo_rtt_us(&[], 2_000), None);
        assert_eq!(echo_rtt_us(&crtp::NULL_PACKET, 2_000), None);
        let mut other = probe;
        other[1] = b'x';
        assert_eq!(echo_rtt_us(&other, 2_000), None);
        assert_eq!(echo_rtt_us(&echo_request(0), u64::MAX), Some(u32::MAX));
    }

    #[cfg(not(feature = "radio"))]
    #[test]
    fn without_the_feature_radio_uris_say_how_to_get_it() {
        let mut transports = crate::Transports::default();
        let uri: LinkUri = "radio://0/80/2M/E7E7E7E7E7".parse().unwrap();
        match transports.open(&uri) {
            Err(crate::TransportError::Unsupported { uri, reason }) => {
                assert_eq!(uri, "radio://0/80/2M/E7E7E7E7E7");
                assert!(reason.contains("--features radio"), "{reason}");
            }
            Err(other) => panic!("expected Unsupported, got {other}"),
            Ok(_) => panic!("opened a radio without the feature"),
        }
    }

    #[test]
    fn the_ack_rate_completes_the_drones_rssi_or_stands_alone() {
        let stats = Some(AckStats { quality: 0.75, rssi_dbm: Some(-52.0) });
        let mut out = vec![
            Telemetry::Battery { t_ns: 1, volts: 3.9, remaining_pct: None },
            Telemetry::LinkQuality { t_ns: 1, quality_pct: None, rssi_dbm: Some(-40.0) },
        ];
        merge_link_quality(2, &mut out, 0, stats, true, true);
        assert_eq!(out[1], Telemetry::LinkQuality { t_ns: 1, quality_pct: Some(75.0), rssi_dbm: Some(-40.0) });
        assert_eq!(out.len(), 2, "the drone reports RSSI: no report of the radio's own");
        let mut out = Vec::new();
        merge_link_quality(3, &mut out, 0, stats, true, false);
        assert_eq!(out, [Telemetry::LinkQuality { t_ns: 3, quality_pct: Some(75.0), rssi_dbm: Some(-52.0) }]);
        merge_link_quality(4, &mut out, 1, stats, false, false);
        assert_eq!(out.len(), 1, "only fresh statistics make a report");
        merge_link_quality(5, &mut out, 0, None, true, false);
        assert_eq!(out.len(), 1);
    }

    #[test]
    fn rejected_only_on_our_ports() {
        assert!(!is_rejected(&[]));
        assert!(!is_rejected(&crtp::NULL_PACKET));
        assert!(!is_rejected(&[0x00, b'h', b'i']), "console text is not ours to judge");
        assert!(is_rejected(&[crtp::header(crtp::PORT_LOCALIZATION, 1), 0x08, 1]));
        let good = crtp::encode(&CrtpMessage::NotifySetpointsStop { remain_valid_ms: 100 }).unwrap();
        assert!(!is_rejected(&good));
    }
}
