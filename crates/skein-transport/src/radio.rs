//! Crazyflies over a Crazyradio (`radio://DEVICE/CHANNEL/2M/ADDRESS`), through Bitcraze's
//! `crazyflie-link` 0.5 (behind the `radio` cargo feature).
//!
//! The async crazyflie-link connections live on one background thread with its own
//! current-thread tokio runtime; each `RadioLink` talks to its connection through bounded
//! channels (`try_send`/`try_recv`), so the station never waits on the radio. All drones on
//! one dongle share it through one `LinkContext`, as crazyflie-link intends.
//!
//! Commands map to CRTP exactly as over UDP ([`crate::CrtpUdpLink`]), with one exception:
//! when two or more drones share a dongle and a channel, mocap poses go out as packed
//! `EXT_POSE_PACKED` broadcasts (address `FFE7E7E7E7`, no ack), two drones per packet, each body
//! tagged with the last byte of its drone's address. crazyradio's `SharedCrazyradio` sends
//! without ack (`send_packet_no_ack_async`) on the same dongle the connections use.
//!
//! This file holds the pure parts (compiled and tested without the feature, so CI runs them):
//! command mapping, the echo probe that measures the round trip, and the errors. The batching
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
    Command, LinkUri,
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

/// The packets (header byte and payload) that carry `cmd` over one drone's own connection, in
/// order: the CRTP message the UDP link sends ([`crate::crtp_udp::crtp_message`]), preceded for
/// an emergency stop by the localization-port form that firmware before protocol 12 obeys.
pub(crate) fn unicast_packets(cmd: &Command) -> Result<Vec<Vec<u8>>, CrtpError> {
    let mut packets = Vec::with_capacity(2);
    if matches!(cmd, Command::EmergencyStop) {
        packets.push(crtp::encode_for_protocol(&CrtpMessage::EmergencyStop, 11)?);
    }
    packets.push(crtp::encode(&crate::crtp_udp::crtp_message(cmd))?);
    Ok(packets)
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
    ours && !crtp::is_null(packet) && crtp::decode(packet).is_err()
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
    fn commands_map_as_over_udp() {
        let sp = Setpoint::hover(Vec3::new(0.5, -1.0, 1.2)).unwrap();
        for cmd in [
            Command::Setpoint(sp),
            Command::NotifyStop,
            Command::ExternalPose { pos_world: Vec3::new(1.0, 2.0, 0.3), quat_world_body: UnitQuaternion::identity() },
        ] {
            let packets = unicast_packets(&cmd).unwrap();
            assert_eq!(packets, vec![crtp::encode(&crate::crtp_udp::crtp_message(&cmd)).unwrap()]);
        }
        let sp_packet = &unicast_packets(&Command::Setpoint(sp)).unwrap()[0];
        assert!(matches!(crtp::decode(sp_packet), Ok(CrtpMessage::FullState { .. })));
    }

    #[test]
    fn emergency_stop_sends_the_legacy_form_first() {
        let packets = unicast_packets(&Command::EmergencyStop).unwrap();
        assert_eq!(packets.len(), 2);
        assert_eq!(crtp::port_of(packets[0][0]), crtp::PORT_LOCALIZATION);
        assert_eq!(crtp::port_of(packets[1][0]), crtp::PORT_SUPERVISOR);
        for p in &packets {
            assert_eq!(crtp::decode(p), Ok(CrtpMessage::EmergencyStop));
        }
    }

    #[test]
    fn unencodable_commands_are_errors_not_panics() {
        let far =
            Command::ExternalPose { pos_world: Vec3::new(f64::NAN, 0.0, 0.0), quat_world_body: Default::default() };
        assert!(unicast_packets(&far).is_err());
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
    fn rejected_only_on_our_ports() {
        assert!(!is_rejected(&[]));
        assert!(!is_rejected(&crtp::NULL_PACKET));
        assert!(!is_rejected(&[0x00, b'h', b'i']), "console text is not ours to judge");
        assert!(is_rejected(&[crtp::header(crtp::PORT_LOCALIZATION, 1), 0x08, 1]));
        let good = crtp::encode(&CrtpMessage::NotifySetpointsStop { remain_valid_ms: 100 }).unwrap();
        assert!(!is_rejected(&good));
    }
}
