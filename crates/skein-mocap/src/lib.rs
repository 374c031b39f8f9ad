//! The `MocapSource` seam: frames of rigid-body poses from a motion-capture system.
//!
//! Implementations (the SITL plant today; NatNet, Qualisys and VRPN clients behind the same
//! trait) timestamp frames on arrival with the station clock and convert them to the z-up
//! world frame before handing them over. [`timeline`] puts frames back in the order their
//! source captured them and maps their capture times onto the station clock.

pub mod axes;
pub mod natnet;
pub mod qualisys;
pub mod timeline;
pub mod vrpn;

pub use axes::UpAxis;
pub use timeline::{MocapTimeline, TimedFrame, TimelineConfig, TimelineStats};

use std::sync::Arc;

use skein_types::{UnitQuaternion, Vec3};

/// Pose of one rigid body in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyPose {
    /// Rigid-body name as the mocap system calls it (mapped to drones by the config).
    pub name: Arc<str>,
    /// Position (m).
    pub pos_world: Vec3,
    /// Orientation, body to world.
    pub quat_world_body: UnitQuaternion<f64>,
    /// False when the mocap system lost track of the body in this frame.
    pub tracked: bool,
}

/// One frame of a mocap system.
#[derive(Debug, Clone, PartialEq)]
pub struct MocapFrame {
    /// Arrival time on the station clock (ns).
    pub t_ns: u64,
    /// The system's frame counter.
    pub frame_number: u64,
    /// Capture time on the mocap system's own clock (ns since its own epoch), when the system
    /// reports one (NatNet, QTM, VRPN and the SITL do). The station maps it onto its clock
    /// (`skein_mocap::timeline`): dynamics use it, arrival time `t_ns` is for latency only.
    pub t_source_ns: Option<u64>,
    /// Capture-to-arrival latency as the system reports it (ns), when it does (NatNet's and the
    /// SITL's timestamps do).
    pub latency_ns: Option<u64>,
    /// Bodies in the frame.
    pub bodies: Vec<BodyPose>,
}

/// Errors of a mocap source.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MocapError {
    /// The source stopped.
    #[error("mocap source closed")]
    Closed,
    /// A frame could not be decoded (it is dropped; the stream goes on).
    #[error("bad mocap frame: {0}")]
    BadFrame(String),
}

/// What a network source dropped or read past so far, for the station to show: none of it
/// stops the source.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MocapHealth {
    /// Datagrams from another address than the server's, dropped unread.
    pub foreign: u64,
    /// Messages from the server ignored (a server info after the handshake).
    pub ignored: u64,
    /// Datagrams or messages that did not decode, dropped.
    pub undecodable: u64,
    /// Transient socket errors (ICMP answers, unreachable routes), read past.
    pub socket_errors: u64,
    /// Entries refused because a table keyed by what the wire says was full.
    pub capped: u64,
    /// The latest problem, in words.
    pub last: Option<String>,
}

/// A source of mocap frames. Implementations must not block.
pub trait MocapSource: Send {
    /// Append the frames received since the last call to `out`, oldest first.
    fn poll(&mut self, out: &mut Vec<MocapFrame>) -> Result<(), MocapError>;

    /// What the source dropped or read past so far (nothing, for sources that cannot tell).
    fn health(&self) -> MocapHealth {
        MocapHealth::default()
    }
}
