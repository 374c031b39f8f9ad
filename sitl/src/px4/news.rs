//! What a simulated PX4 or ArduCopter says in STATUSTEXT, at the moments the real ones do.
//!
//! Read in the sources (stored public versions, 2026-12):
//! - PX4 `commander/Commander.cpp`: `mavlink_log_info(.., "Armed by %s\t", ..)` and
//!   `"Disarmed by %s\t"` with `arm_disarm_reason_str`: a MAVLink command is "external command",
//!   the auto-disarm after landing "landing", the one before take-off "auto preflight disarming"
//!   (newer trees rename it "auto prearm disarming"); `landDetectorUpdate`: "Landing detected\t" /
//!   "Takeoff detected\t", only while armed; `disarm`: `mavlink_log_critical(..,
//!   "Disarming denied: not landed\t")`. Severities from `systemlib/mavlink_log.h` (info 6,
//!   critical 2); `mavlink_log.cpp` sends the text as formatted, tab included (PX4 ends texts it
//!   also sends as events with it). `mavlink/streams/STATUSTEXT.hpp`: texts go out only once a
//!   GCS (or onboard controller) is connected, texts older than 5 s are dropped, every text gets
//!   a new `id` (counting from 0), 50-byte chunks.
//! - PX4 up to 1.13 `commander/state_machine_helper.cpp` `enable_failsafe`:
//!   `mavlink_log_critical(.., "Failsafe enabled: %s\t", "no offboard")` when the offboard stream
//!   is lost while armed. PX4 1.14 and later report failsafes through their new failsafe
//!   framework in other words; this model keeps the 1.13 text.
//! - ArduCopter `AP_Arming_Copter.cpp`: `send_arm_disarm_statustext("Arming motors")` /
//!   `("Disarming motors")`, compiled in only for SITL builds (`CONFIG_HAL_BOARD ==
//!   HAL_BOARD_SITL`), which is what this is; `AP_Arming::send_arm_disarm_statustext` sends them
//!   at INFO. `GCS_Common.cpp` `send_textv`: `id` 0 for texts of up to 50 bytes.
//!
//! Modelled from memory, not re-read: ArduPilot sending texts on every channel that has heard
//! MAVLink (here: once any frame arrived) and the age at which its queue drops them (here PX4's
//! 5 s); the outbox's depth (16 texts, the oldest dropped first).

use std::collections::VecDeque;

use skein_link::mav::{self, Autopilot, MavMessage, STATUSTEXT_CHUNK_LEN, common::MavSeverity};

/// A text not sent this long after it was said is dropped (PX4 `STATUSTEXT.hpp`: 5 s) (ns).
pub const STALE_TEXT_NS: u64 = 5_000_000_000;
/// Texts waiting to be sent at most; the oldest goes first.
const OUTBOX_DEPTH: usize = 16;

/// Why a vehicle disarmed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DisarmReason {
    /// COMPONENT_ARM_DISARM (forced or not).
    Command,
    /// Auto-disarm after landing (PX4 `COM_DISARM_LAND`, ArduCopter LAND).
    Landing,
    /// Auto-disarm without take-off (PX4 `COM_DISARM_PRFLT`).
    Preflight,
}

/// Something a vehicle tells its ground station in words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum News {
    /// It armed (on a command).
    Armed,
    /// It disarmed.
    Disarmed(DisarmReason),
    /// A normal disarm was refused in the air.
    DisarmDenied,
    /// The land detector saw it leave the ground (armed).
    Takeoff,
    /// The land detector saw it land (armed).
    Landing,
    /// The offboard setpoint stream was lost while armed.
    OffboardLost,
}

impl News {
    /// The severity and words `autopilot` sends, or `None` where it says nothing.
    pub fn statustext(self, autopilot: Autopilot) -> Option<(MavSeverity, &'static str)> {
        use MavSeverity::{MAV_SEVERITY_CRITICAL as CRITICAL, MAV_SEVERITY_INFO as INFO};
        if autopilot == Autopilot::ArduPilot {
            return match self {
                News::Armed => Some((INFO, "Arming motors")),
                News::Disarmed(_) => Some((INFO, "Disarming motors")),
                _ => None,
            };
        }
        Some(match self {
            News::Armed => (INFO, "Armed by external command\t"),
            News::Disarmed(DisarmReason::Command) => (INFO, "Disarmed by external command\t"),
            News::Disarmed(DisarmReason::Landing) => (INFO, "Disarmed by landing\t"),
            News::Disarmed(DisarmReason::Preflight) => (INFO, "Disarmed by auto preflight disarming\t"),
            News::DisarmDenied => (CRITICAL, "Disarming denied: not landed\t"),
            News::Takeoff => (INFO, "Takeoff detected\t"),
            News::Landing => (INFO, "Landing detected\t"),
            News::OffboardLost => (CRITICAL, "Failsafe enabled: no offboard\t"),
        })
    }
}

/// Texts said and not yet sent, and whether there is anyone to send them to.
#[derive(Debug, Clone, Default)]
pub(crate) struct Outbox {
    queue: VecDeque<(u64, MavSeverity, &'static str)>,
    next_id: u16,
    connected: bool,
    said: Vec<(u64, News)>,
}

impl Outbox {
    /// `news` happened at `t_ns`.
    pub fn say(&mut self, t_ns: u64, autopilot: Autopilot, news: News) {
        self.said.push((t_ns, news));
        let Some((severity, text)) = news.statustext(autopilot) else { return };
        if self.queue.len() >= OUTBOX_DEPTH {
            self.queue.pop_front();
        }
        self.queue.push_back((t_ns, severity, text));
    }

    /// A ground station is there to hear texts.
    pub fn connect(&mut self) {
        self.connected = true;
    }

    /// Everything said so far, sent or not.
    pub fn said(&self) -> &[(u64, News)] {
        &self.said
    }

    /// The STATUSTEXT frames to send at `t_ns` (none before a ground station is connected);
    /// stale texts are dropped.
    pub fn take(&mut self, t_ns: u64, autopilot: Autopilot) -> Vec<MavMessage> {
        if !self.connected {
            return Vec::new();
        }
        let mut out = Vec::new();
        while let Some((said_ns, severity, text)) = self.queue.pop_front() {
            if t_ns.saturating_sub(said_ns) >= STALE_TEXT_NS {
                continue;
            }
            out.extend(mav::statustext(severity, text, self.id_for(autopilot, text)));
        }
        out
    }

    /// PX4 numbers every text from 0 (`_id++`); ArduPilot uses 0 for a text of one chunk and
    /// counts longer ones from 1, skipping 0.
    fn id_for(&mut self, autopilot: Autopilot, text: &str) -> u16 {
        if autopilot == Autopilot::ArduPilot {
            if text.len() <= STATUSTEXT_CHUNK_LEN {
                return 0;
            }
            self.next_id = self.next_id.wrapping_add(1).max(1);
            return self.next_id;
        }
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        id
    }
}
