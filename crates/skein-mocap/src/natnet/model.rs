//! Model definitions (id 5): the data descriptions a server answers a request (id 4) with.
//!
//! Payload: `i32` count, then per description an `i32` type and, from 4.1, an `i32` byte size
//! of the description that follows. Rigid bodies (type 1) are decoded: name (NUL-terminated),
//! `i32` id, `i32` parent id, offset (3 `f32`, m), from 4.2 an orientation (4 `f32`, x y z w),
//! then `i32` marker count, marker positions (3 `f32` each), marker active labels (`i32` each)
//! and, from 4.0, marker names. Every other type (marker set 0, skeleton 2, force plate 3,
//! device 4, camera 5, asset 6) is kept as raw bytes: from 4.1 by its byte size, before 4.1 by
//! walking its layout as the SDK's packet client does.

use super::wire::{Reader, Writer};
use super::{DecodeError, EncodeError, Version};

/// Description type of a marker set.
pub const DESCRIPTION_MARKER_SET: i32 = 0;
/// Description type of a rigid body.
pub const DESCRIPTION_RIGID_BODY: i32 = 1;
/// Description type of a skeleton.
pub const DESCRIPTION_SKELETON: i32 = 2;
/// Description type of a force plate.
pub const DESCRIPTION_FORCE_PLATE: i32 = 3;
/// Description type of a peripheral device.
pub const DESCRIPTION_DEVICE: i32 = 4;
/// Description type of a camera.
pub const DESCRIPTION_CAMERA: i32 = 5;
/// Description type of an asset (trained marker set, NatNet 4.1+).
pub const DESCRIPTION_ASSET: i32 = 6;

/// Orientation of a rigid-body description before 4.2 (identity, x y z w).
pub const IDENTITY_XYZW: [f32; 4] = [0.0, 0.0, 0.0, 1.0];

/// A marker of a rigid-body description.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidBodyMarker {
    /// Position in the body frame (m).
    pub position: [f32; 3],
    /// Active label the marker must carry (0: none).
    pub active_label: i32,
    /// Name (NatNet 4.0+; empty before and not encoded).
    pub name: String,
}

/// A rigid-body description (`sRigidBodyDescription`).
#[derive(Debug, Clone, PartialEq)]
pub struct RigidBodyDescription {
    /// Name as set in Motive.
    pub name: String,
    /// Streaming id: the id rigid bodies carry in frames.
    pub id: i32,
    /// Parent rigid body (-1: none).
    pub parent_id: i32,
    /// Offset from the parent (m).
    pub offset: [f32; 3],
    /// Orientation, x y z w (NatNet 4.2+; [`IDENTITY_XYZW`] before and not encoded).
    pub orientation: [f32; 4],
    /// Markers.
    pub markers: Vec<RigidBodyMarker>,
}

/// One data description.
#[derive(Debug, Clone, PartialEq)]
pub enum Description {
    /// A rigid body.
    RigidBody(RigidBodyDescription),
    /// Any other type, its bytes as they came (re-encoded verbatim for the same version).
    Other {
        /// Description type.
        kind: i32,
        /// The description's bytes (without type and size fields).
        bytes: Vec<u8>,
    },
}

/// Payload of a model definition (id 5).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelDef {
    /// The descriptions, in order.
    pub descriptions: Vec<Description>,
}

impl ModelDef {
    /// A model definition of rigid bodies only.
    pub fn rigid_bodies(bodies: Vec<RigidBodyDescription>) -> Self {
        Self { descriptions: bodies.into_iter().map(Description::RigidBody).collect() }
    }

    /// The rigid-body descriptions.
    pub fn bodies(&self) -> impl Iterator<Item = &RigidBodyDescription> {
        self.descriptions.iter().filter_map(|d| match d {
            Description::RigidBody(b) => Some(b),
            Description::Other { .. } => None,
        })
    }

    pub(super) fn decode(payload: &[u8], v: Version) -> Result<Self, DecodeError> {
        let mut r = Reader::new(payload);
        let n = r.count("data description", 4)?;
        let mut descriptions = Vec::with_capacity(n);
        for _ in 0..n {
            let kind = r.i32()?;
            descriptions.push(if v.has_byte_sizes() { sized(&mut r, kind, v)? } else { walked(&mut r, kind, v)? });
        }
        Ok(Self { descriptions })
    }

    pub(super) fn encode(&self, w: &mut Writer, v: Version) -> Result<(), EncodeError> {
        w.count("data descriptions", self.descriptions.len())?;
        for d in &self.descriptions {
            let kind = match d {
                Description::RigidBody(_) => DESCRIPTION_RIGID_BODY,
                Description::Other { kind, .. } => *kind,
            };
            w.i32(kind);
            let size = v.has_byte_sizes().then(|| w.begin_size());
            match d {
                Description::RigidBody(b) => b.write(w, v)?,
                Description::Other { bytes, .. } => w.bytes(bytes),
            }
            if let Some(at) = size {
                w.end_size(at)?;
            }
        }
        Ok(())
    }
}

/// A 4.1+ description: its byte size, then its bytes (rigid bodies are decoded from them;
/// bytes a newer server appends to a rigid body are ignored).
fn sized(r: &mut Reader<'_>, kind: i32, v: Version) -> Result<Description, DecodeError> {
    let size = r.size()?;
    let mut body = r.sub(size)?;
    if kind == DESCRIPTION_RIGID_BODY {
        return RigidBodyDescription::read(&mut body, v).map(Description::RigidBody);
    }
    Ok(Description::Other { kind, bytes: body.rest().to_vec() })
}

/// A pre-4.1 description, delimited by walking its layout.
fn walked(r: &mut Reader<'_>, kind: i32, v: Version) -> Result<Description, DecodeError> {
    if kind == DESCRIPTION_RIGID_BODY {
        return RigidBodyDescription::read(r, v).map(Description::RigidBody);
    }
    let start = r.peek_rest();
    skip_description(r, kind, v)?;
    let len = start.len().saturating_sub(r.remaining());
    Ok(Description::Other { kind, bytes: start.get(..len).unwrap_or_default().to_vec() })
}

/// Reads `n` NUL-terminated strings.
fn skip_strings(r: &mut Reader<'_>, what: &'static str) -> Result<(), DecodeError> {
    let n = r.count(what, 1)?;
    (0..n).try_for_each(|_| r.cstr().map(|_| ()))
}

/// Walks over a description other than a rigid body.
fn skip_description(r: &mut Reader<'_>, kind: i32, v: Version) -> Result<(), DecodeError> {
    match kind {
        DESCRIPTION_MARKER_SET => {
            r.cstr()?;
            skip_strings(r, "marker name")
        }
        DESCRIPTION_SKELETON => {
            r.cstr()?;
            r.i32()?;
            let n = r.count("bone", RigidBodyDescription::min_len(v))?;
            (0..n).try_for_each(|_| RigidBodyDescription::read(r, v).map(|_| ()))
        }
        DESCRIPTION_FORCE_PLATE => {
            r.i32()?;
            r.cstr()?;
            // width, length, origin (3), calibration matrix (12 x 12), corners (4 x 3); type, channel type
            r.skip(4 * (2 + 3 + 144 + 12) + 8)?;
            skip_strings(r, "channel name")
        }
        DESCRIPTION_DEVICE => {
            r.i32()?;
            r.cstr()?;
            r.cstr()?;
            r.skip(8)?;
            skip_strings(r, "channel name")
        }
        DESCRIPTION_CAMERA => {
            r.cstr()?;
            r.skip(28)
        }
        DESCRIPTION_ASSET => {
            r.cstr()?;
            r.skip(8)?;
            let n = r.count("asset rigid body", RigidBodyDescription::min_len(v))?;
            (0..n).try_for_each(|_| RigidBodyDescription::read(r, v).map(|_| ()))?;
            // marker: name, id, position, size, params
            let n = r.count("asset marker", 1 + 4 + 12 + 4 + 2)?;
            (0..n).try_for_each(|_| r.cstr().and_then(|_| r.skip(4 + 12 + 4 + 2)))
        }
        other => Err(DecodeError::UnknownDescription(other)),
    }
}

impl RigidBodyDescription {
    /// Fewest bytes a description takes in version `v`.
    fn min_len(v: Version) -> usize {
        let orientation = if v.has_description_orientation() { 16 } else { 0 };
        1 + 4 + 4 + 12 + orientation + 4
    }

    fn read(r: &mut Reader<'_>, v: Version) -> Result<Self, DecodeError> {
        let name = r.cstr()?;
        let id = r.i32()?;
        let parent_id = r.i32()?;
        let offset = r.f32s()?;
        let orientation = if v.has_description_orientation() { r.f32s()? } else { IDENTITY_XYZW };
        let name_len = usize::from(v.has_marker_names());
        let n = r.count("rigid body marker", 12 + 4 + name_len)?;
        let positions = (0..n).map(|_| r.f32s()).collect::<Result<Vec<[f32; 3]>, _>>()?;
        let labels = (0..n).map(|_| r.i32()).collect::<Result<Vec<i32>, _>>()?;
        let mut markers = Vec::with_capacity(n);
        for (position, active_label) in positions.into_iter().zip(labels) {
            let name = if v.has_marker_names() { r.cstr()? } else { String::new() };
            markers.push(RigidBodyMarker { position, active_label, name });
        }
        Ok(Self { name, id, parent_id, offset, orientation, markers })
    }

    fn write(&self, w: &mut Writer, v: Version) -> Result<(), EncodeError> {
        w.cstr("rigid body name", &self.name)?;
        w.i32(self.id);
        w.i32(self.parent_id);
        w.f32s(&self.offset);
        if v.has_description_orientation() {
            w.f32s(&self.orientation);
        }
        w.count("rigid body markers", self.markers.len())?;
        self.markers.iter().for_each(|m| w.f32s(&m.position));
        self.markers.iter().for_each(|m| w.i32(m.active_label));
        if v.has_marker_names() {
            for m in &self.markers {
                w.cstr("marker name", &m.name)?;
            }
        }
        Ok(())
    }
}
