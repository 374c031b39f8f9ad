//! Frames of mocap data (id 7).
//!
//! Payload (NatNet 3.0 to 4.x): `i32` frame number; then sections, each an `i32` count and,
//! from 4.1, an `i32` byte size of the section's elements: marker sets (name, `i32` n, n
//! positions), unlabeled ("other") markers (positions), rigid bodies, skeletons (`i32` id,
//! rigid bodies), assets (4.1+: `i32` id, rigid bodies, markers), labeled markers (`i32` id,
//! position, `f32` size, `i16` params, `f32` residual), force plates and devices (`i32` id,
//! `i32` channel count, per channel an `i32` sample count and `f32` samples); then the suffix.
//!
//! A rigid body is 38 bytes: `i32` id, position (3 `f32`, m), orientation (4 `f32`, x y z w),
//! `f32` mean marker error (m), `i16` params (bit 0: tracking valid). Only rigid bodies are
//! kept; the other sections are walked over (their counts kept in [`SkippedCounts`]) and
//! encoded empty. Sizes are written on encoding but, as in the SDK's clients, not trusted
//! on decoding: sections are walked.

use skein_types::{UnitQuaternion, Vec3};

use super::wire::{Reader, Writer};
use super::{DecodeError, EncodeError, Version};

/// Bytes of one rigid body in a frame.
const RIGID_BODY_LEN: usize = 38;
/// Bytes of one labeled or asset marker (id, position, size, params, residual).
const MARKER_LEN: usize = 4 + 12 + 4 + 2 + 4;

/// One rigid body of a frame (`sRigidBodyData`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyData {
    /// Streaming id (see the model definition for its name).
    pub id: i32,
    /// Position (m), in the server's axes.
    pub position: [f32; 3],
    /// Orientation, body to server axes, x y z w.
    pub orientation: [f32; 4],
    /// Mean marker error (m).
    pub mean_error: f32,
    /// Tracking flags; bit 0 ([`RigidBodyData::TRACKING_VALID`]) set when tracked.
    pub params: i16,
}

impl RigidBodyData {
    /// Params bit set when the body was tracked in this frame.
    pub const TRACKING_VALID: i16 = 0x01;

    /// Whether the body was tracked in this frame.
    pub fn tracking_valid(&self) -> bool {
        self.params & Self::TRACKING_VALID != 0
    }

    /// A rigid body at `pos` (m) with orientation `quat`, both in the server's axes, rounded to
    /// `f32`; the mean error is 0.
    pub fn from_pose(id: i32, pos: &Vec3, quat: &UnitQuaternion<f64>, tracked: bool) -> Self {
        Self {
            id,
            position: [pos.x as f32, pos.y as f32, pos.z as f32],
            orientation: [quat.i as f32, quat.j as f32, quat.k as f32, quat.w as f32],
            mean_error: 0.0,
            params: if tracked { Self::TRACKING_VALID } else { 0 },
        }
    }

    /// Position (m) and orientation (normalised), in the server's axes; `None` when a value is
    /// not finite or the quaternion is (nearly) zero, as untracked bodies may carry.
    pub fn pose(&self) -> Option<(Vec3, UnitQuaternion<f64>)> {
        let [x, y, z, w] = self.orientation.map(f64::from);
        let finite = self.position.iter().chain(&self.orientation).all(|v| v.is_finite());
        if !finite || (x * x + y * y + z * z + w * w).sqrt() < 1e-6 {
            return None;
        }
        let mut q = UnitQuaternion::identity().into_inner();
        (q.coords.x, q.coords.y, q.coords.z, q.coords.w) = (x, y, z, w);
        Some((Vec3::from(self.position.map(f64::from)), UnitQuaternion::new_normalize(q)))
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(Self { id: r.i32()?, position: r.f32s()?, orientation: r.f32s()?, mean_error: r.f32()?, params: r.i16()? })
    }

    fn write(&self, w: &mut Writer) {
        w.i32(self.id);
        w.f32s(&self.position);
        w.f32s(&self.orientation);
        w.f32(self.mean_error);
        w.i16(self.params);
    }
}

/// Element counts of the sections a decoded frame walked over (not encoded: an encoded frame
/// has these sections empty).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SkippedCounts {
    /// Marker sets.
    pub marker_sets: usize,
    /// Unlabeled ("other", deprecated) markers.
    pub unlabeled_markers: usize,
    /// Skeletons.
    pub skeletons: usize,
    /// Assets (4.1+).
    pub assets: usize,
    /// Labeled markers.
    pub labeled_markers: usize,
    /// Force plates.
    pub force_plates: usize,
    /// Peripheral devices.
    pub devices: usize,
}

/// The end of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameSuffix {
    /// SMPTE timecode.
    pub timecode: u32,
    /// Timecode subframe.
    pub timecode_sub: u32,
    /// Seconds since the server started.
    pub timestamp: f64,
    /// Camera mid-exposure, in high-resolution clock ticks (see the server info's frequency).
    pub stamp_camera_mid_exposure: u64,
    /// Camera data received by the server, in ticks.
    pub stamp_data_received: u64,
    /// Frame sent, in ticks.
    pub stamp_transmit: u64,
    /// External precision timestamp, seconds (4.1+; 0 before and not encoded).
    pub precision_timestamp_secs: u32,
    /// External precision timestamp, fractional seconds (4.1+; 0 before and not encoded).
    pub precision_timestamp_frac_secs: u32,
    /// Frame flags: bit 0 recording, bit 1 tracked models changed.
    pub params: i16,
}

impl FrameSuffix {
    /// Params bit: the server is recording.
    pub const RECORDING: i16 = 0x01;
    /// Params bit: the list of tracked models changed (ask for the model definition again).
    pub const MODELS_CHANGED: i16 = 0x02;

    fn read(r: &mut Reader<'_>, v: Version) -> Result<Self, DecodeError> {
        let mut s = Self {
            timecode: r.u32()?,
            timecode_sub: r.u32()?,
            timestamp: r.f64()?,
            stamp_camera_mid_exposure: r.u64()?,
            stamp_data_received: r.u64()?,
            stamp_transmit: r.u64()?,
            ..Self::default()
        };
        if v.has_byte_sizes() {
            s.precision_timestamp_secs = r.u32()?;
            s.precision_timestamp_frac_secs = r.u32()?;
        }
        s.params = r.i16()?;
        // What follows is the end-of-data tag (`i32` 0) the server appends, or nothing.
        r.rest();
        Ok(s)
    }

    fn write(&self, w: &mut Writer, v: Version) {
        w.u32(self.timecode);
        w.u32(self.timecode_sub);
        w.f64(self.timestamp);
        w.u64(self.stamp_camera_mid_exposure);
        w.u64(self.stamp_data_received);
        w.u64(self.stamp_transmit);
        if v.has_byte_sizes() {
            w.u32(self.precision_timestamp_secs);
            w.u32(self.precision_timestamp_frac_secs);
        }
        w.i16(self.params);
        w.i32(0); // end-of-data tag, as Motive sends it
    }
}

/// Payload of a frame of mocap data (id 7).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameOfData {
    /// The server's frame counter.
    pub frame_number: i32,
    /// Rigid bodies.
    pub rigid_bodies: Vec<RigidBodyData>,
    /// Counts of the sections walked over on decoding (ignored on encoding).
    pub skipped: SkippedCounts,
    /// Timecode, timestamps and flags.
    pub suffix: FrameSuffix,
}

/// Reads one section: count, 4.1+ byte size, then `n` elements read by `item`.
fn section(
    r: &mut Reader<'_>,
    v: Version,
    what: &'static str,
    min_len: usize,
    mut item: impl FnMut(&mut Reader<'_>) -> Result<(), DecodeError>,
) -> Result<usize, DecodeError> {
    let n = r.count(what, min_len)?;
    if v.has_byte_sizes() {
        r.size()?;
    }
    (0..n).try_for_each(|_| item(r))?;
    Ok(n)
}

/// Walks over a list of `i32`-counted elements of `len` bytes each.
fn skip_list(r: &mut Reader<'_>, what: &'static str, len: usize) -> Result<(), DecodeError> {
    let n = r.count(what, len)?;
    r.skip(n * len)
}

/// Walks over the channels of a force plate or device.
fn skip_channels(r: &mut Reader<'_>) -> Result<(), DecodeError> {
    r.i32()?;
    let n = r.count("channel", 4)?;
    (0..n).try_for_each(|_| skip_list(r, "analog sample", 4))
}

impl FrameOfData {
    pub(super) fn decode(payload: &[u8], v: Version) -> Result<Self, DecodeError> {
        let mut r = Reader::new(payload);
        let frame_number = r.i32()?;
        let mut skipped = SkippedCounts {
            marker_sets: section(&mut r, v, "marker set", 5, |r| r.cstr().and_then(|_| skip_list(r, "marker", 12)))?,
            unlabeled_markers: section(&mut r, v, "unlabeled marker", 12, |r| r.skip(12))?,
            ..SkippedCounts::default()
        };
        let mut rigid_bodies = Vec::new();
        section(&mut r, v, "rigid body", RIGID_BODY_LEN, |r| {
            rigid_bodies.push(RigidBodyData::read(r)?);
            Ok(())
        })?;
        skipped.skeletons = section(&mut r, v, "skeleton", 8, |r| {
            r.i32()?;
            skip_list(r, "bone", RIGID_BODY_LEN)
        })?;
        if v.has_byte_sizes() {
            skipped.assets = section(&mut r, v, "asset", 12, |r| {
                r.i32()?;
                skip_list(r, "asset rigid body", RIGID_BODY_LEN)?;
                skip_list(r, "asset marker", MARKER_LEN)
            })?;
        }
        skipped.labeled_markers = section(&mut r, v, "labeled marker", MARKER_LEN, |r| r.skip(MARKER_LEN))?;
        skipped.force_plates = section(&mut r, v, "force plate", 8, skip_channels)?;
        skipped.devices = section(&mut r, v, "device", 8, skip_channels)?;
        let suffix = FrameSuffix::read(&mut r, v)?;
        Ok(Self { frame_number, rigid_bodies, skipped, suffix })
    }

    pub(super) fn encode(&self, w: &mut Writer, v: Version) -> Result<(), EncodeError> {
        let empty = |w: &mut Writer| {
            w.i32(0);
            if v.has_byte_sizes() {
                w.i32(0);
            }
        };
        w.i32(self.frame_number);
        empty(w); // marker sets
        empty(w); // unlabeled markers
        w.count("rigid bodies", self.rigid_bodies.len())?;
        let size = v.has_byte_sizes().then(|| w.begin_size());
        self.rigid_bodies.iter().for_each(|b| b.write(w));
        if let Some(at) = size {
            w.end_size(at)?;
        }
        empty(w); // skeletons
        if v.has_byte_sizes() {
            empty(w); // assets
        }
        empty(w); // labeled markers
        empty(w); // force plates
        empty(w); // devices
        self.suffix.write(w, v);
        Ok(())
    }
}
