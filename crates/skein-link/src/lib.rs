//! The `Link` seam: how the station talks to one drone.
//!
//! A link is chosen by the drone's URI in the config. Every implementation (the in-process
//! SITL link today; CRTP and MAVLink transports behind the same trait) is non-blocking:
//! `send` queues or writes without waiting, `poll` drains what has arrived. The station
//! cannot tell SITL from hardware except by the URI.

pub mod crtp;
pub mod mav;
mod uri;

pub use uri::{LinkUri, RadioRate, UriError};

use skein_types::Setpoint;

/// A command from the station to a drone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Track this full-state setpoint (position, velocity and acceleration feed-forward).
    Setpoint(Setpoint),
    /// Stop streaming setpoints: the drone's own high-level commander takes over.
    NotifyStop,
    /// Cut the motors now, wherever the drone is (the drone falls; Crazyflie: locked until reboot).
    EmergencyStop,
    /// Allow the motors to spin, before take-off: the Crazyflie supervisor's arm request (and
    /// the platform port's, for older firmware); a MAVLink vehicle starts its engagement
    /// sequence (offboard or GUIDED mode, then arm), and nothing before it.
    Arm,
    /// Stop the motors of a drone that is down: the Crazyflie's stop setpoint, then its disarm
    /// request; MAVLink disarm (COMMAND_LONG 400, param1 = 0), resent until the vehicle's
    /// HEARTBEAT shows it disarmed. Not for the air: that is [`Command::EmergencyStop`].
    StopMotors,
    /// Take off on board (Crazyflie high-level commander, every group): rise vertically to
    /// `height_m` over `duration_s`.
    Takeoff {
        /// Absolute target height (m, world frame).
        height_m: f64,
        /// Time to get there (s).
        duration_s: f64,
    },
    /// Land on board (Crazyflie high-level commander, every group, after a notify-setpoint-stop
    /// so that it overrides the streamed setpoints): descend vertically to `height_m` over
    /// `duration_s`; the motors keep idling until [`Command::StopMotors`].
    Land {
        /// Absolute target height (m, world frame).
        height_m: f64,
        /// Time to get there (s).
        duration_s: f64,
    },
    /// The drone's pose from motion capture, forwarded as external position/pose.
    ExternalPose {
        /// Position (m, world frame).
        pos_world: skein_types::Vec3,
        /// Attitude, world from body.
        quat_world_body: skein_types::UnitQuaternion<f64>,
    },
}

/// Something a drone reported.
#[derive(Debug, Clone, PartialEq)]
pub enum Telemetry {
    /// The drone's own state estimate.
    State {
        /// Time the report was received (ns).
        t_ns: u64,
        /// The estimate.
        state: skein_types::State,
    },
    /// The drone's flight mode or arming state changed (human-readable, e.g. `offboard, armed`).
    Mode {
        /// Time the report was received (ns).
        t_ns: u64,
        /// What the drone reports.
        mode: String,
    },
    /// Battery voltage (V).
    Battery {
        /// Time the report was received (ns).
        t_ns: u64,
        /// Voltage (V).
        volts: f64,
        /// Remaining charge (%), when the drone estimates it (PX4, ArduPilot).
        remaining_pct: Option<f64>,
    },
    /// How well the radio link carries (Crazyflie `radio.rssi` / link quality; MAVLink RADIO_STATUS).
    LinkQuality {
        /// Time the report was received (ns).
        t_ns: u64,
        /// Share of packets that got through (%), where known.
        quality_pct: Option<f64>,
        /// Received signal strength (dBm), where known.
        rssi_dbm: Option<f64>,
    },
    /// A text message from the drone (MAVLink STATUSTEXT, a Crazyflie's console or a change of
    /// its supervisor state worth telling), with its severity.
    Text {
        /// Time the report was received (ns).
        t_ns: u64,
        /// How serious (MAVLink's scale: 0 emergency ... 7 debug).
        severity: u8,
        /// The text.
        text: String,
    },
    /// The drone's own view of its arming and ground state, as far as it reports them.
    Status {
        /// Time the report was received (ns).
        t_ns: u64,
        /// Motors armed (MAVLink HEARTBEAT's safety-armed flag; Crazyflie `supervisor.info` bit 1).
        armed: Option<bool>,
        /// On the ground (MAVLink EXTENDED_SYS_STATE landed state; a Crazyflie reports none
        /// unless its telemetry is told to, see `crtp::telemetry::TelemetryConfig::report_landed`).
        landed: Option<bool>,
    },
}

/// Per-link counters, exposed to the supervisor and the log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Packets handed to the transport.
    pub sent: u64,
    /// Packets the drone acknowledged (transports without acks count delivered ones).
    pub acked: u64,
    /// Packets known lost.
    pub lost: u64,
    /// Packets received from the drone. Grows while the drone is there even when the station
    /// sends nothing: CRTP links probe with null packets, the radio with echo requests, and
    /// MAVLink vehicles stream telemetry (every frame counts, read or not).
    pub received: u64,
    /// Received packets that did not decode (bad CRC, unknown message, refused signature).
    pub rejected: u64,
    /// Last measured round trip (us): command to acknowledgement; `None` where not measurable.
    pub rtt_us: Option<u32>,
}

/// Errors of a link.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkError {
    /// The link is closed (drone gone, or shut down).
    #[error("link closed")]
    Closed,
    /// The transport failed.
    #[error("transport error: {0}")]
    Transport(String),
    /// This kind of drone has no such command (e.g. an on-board take-off over MAVLink).
    #[error("not supported by this link: {0}")]
    Unsupported(&'static str),
}

/// One drone's link. Implementations must not block.
pub trait Link: Send {
    /// Send a command at station time `t_ns`.
    fn send(&mut self, t_ns: u64, cmd: &Command) -> Result<(), LinkError>;
    /// Append the telemetry received since the last call to `out`; `t_ns` is station time.
    fn poll(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) -> Result<(), LinkError>;
    /// Counters so far.
    fn stats(&self) -> LinkStats;
    /// True once the drone follows streamed setpoints (a PX4 in offboard mode and armed, after
    /// [`Command::Arm`]; a Crazyflie at once). The station streams hold setpoints until every
    /// link is ready. False again once a MAVLink vehicle is disarmed.
    fn ready(&self) -> bool {
        true
    }
    /// Why the link is not ready and never will be (e.g. the vehicle refused offboard mode).
    fn failure(&self) -> Option<String> {
        None
    }
    /// Why the link can no longer be trusted, though it still works: someone else speaks as the
    /// drone (MAVLink frames with its system id from another address than its own). The
    /// station lands the drone. `None` while nothing is wrong.
    fn compromised(&self) -> Option<String> {
        None
    }
}
