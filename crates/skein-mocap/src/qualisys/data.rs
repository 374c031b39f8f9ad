//! Data packets (type 3) and their 6D components.

use super::{COMPONENT_6D, COMPONENT_6D_RESIDUAL, DecodeError, EncodeError, wire::Reader};

/// Bytes of one 6D body: 3 `f32` position and 9 `f32` rotation.
const BODY_LEN: usize = 48;
/// Bytes of one 6D residual body: a 6D body and one `f32`.
const BODY_RES_LEN: usize = 52;
/// Component header (`u32 size, u32 type`) plus the 6D prefix (`u32 count, u16, u16`).
const SIX_D_PREFIX: usize = 16;

/// The body of a data packet: timestamp, frame number and components.
#[derive(Debug, Clone, PartialEq)]
pub struct DataPacket {
    /// QTM's capture timestamp (µs).
    pub timestamp_us: u64,
    /// QTM's frame number.
    pub frame_number: u32,
    /// Components, in packet order.
    pub components: Vec<Component>,
}

/// One component of a data packet.
#[derive(Debug, Clone, PartialEq)]
pub enum Component {
    /// 6D bodies (type 5).
    SixD(SixD),
    /// 6D bodies with residuals (type 11).
    SixDResidual(SixDResidual),
    /// Any other component (3D, analog, skeleton...), body kept as is.
    Other {
        /// Component type.
        kind: u32,
        /// Body (after the component's 8-byte header).
        body: Vec<u8>,
    },
}

/// A 6D component: rigid bodies in the order of the 6D parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SixD {
    /// 2D drop rate (per mille of frames).
    pub drop_rate_2d: u16,
    /// 2D out-of-sync rate (per mille of frames).
    pub out_of_sync_2d: u16,
    /// Bodies.
    pub bodies: Vec<Body6d>,
}

/// A 6D residual component.
#[derive(Debug, Clone, PartialEq)]
pub struct SixDResidual {
    /// 2D drop rate (per mille of frames).
    pub drop_rate_2d: u16,
    /// 2D out-of-sync rate (per mille of frames).
    pub out_of_sync_2d: u16,
    /// Bodies.
    pub bodies: Vec<Body6dResidual>,
}

/// One rigid body of a 6D component, in QTM's units and frame. All NaN when not tracked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body6d {
    /// Position x, y, z (mm).
    pub position_mm: [f32; 3],
    /// Rotation matrix, body to QTM's global frame, column-major: `rotation[3 * c + r]` is
    /// row `r` of column `c` (the columns are the body's axes in the global frame).
    pub rotation: [f32; 9],
}

/// One rigid body of a 6D residual component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body6dResidual {
    /// Pose.
    pub body: Body6d,
    /// Mean marker residual (mm).
    pub residual: f32,
}

impl DataPacket {
    /// Decode a data packet body (the bytes after the packet header).
    pub fn decode(body: &[u8]) -> Result<Self, DecodeError> {
        let mut r = Reader::new(body, "data packet");
        let timestamp_us = r.u64()?;
        let frame_number = r.u32()?;
        let count = r.u32()?;
        let mut components = Vec::new();
        for _ in 0..count {
            let mut h = Reader::new(r.take(8)?, "component header");
            let (size, kind) = (h.u32()?, h.u32()?);
            let room = r.remaining() as u64 + 8;
            let len = (size as usize).checked_sub(8).filter(|&l| l as u64 + 8 <= room);
            let len = len.ok_or(DecodeError::ComponentSize { kind, size, expected: room })?;
            components.push(Component::decode(kind, size, r.take(len)?)?);
        }
        match r.remaining() {
            0 => Ok(Self { timestamp_us, frame_number, components }),
            n => Err(DecodeError::TrailingBytes(n)),
        }
    }

    /// Append this packet's body (without the packet header) to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        out.extend_from_slice(&self.timestamp_us.to_le_bytes());
        out.extend_from_slice(&self.frame_number.to_le_bytes());
        let count = u32::try_from(self.components.len()).map_err(|_| EncodeError::TooLarge(usize::MAX))?;
        out.extend_from_slice(&count.to_le_bytes());
        self.components.iter().try_for_each(|c| c.encode(out))
    }

    /// The 6D bodies: from the 6D component, else from the 6D residual one.
    pub fn six_d_bodies(&self) -> Option<Vec<Body6d>> {
        let six_d = self.components.iter().find_map(|c| match c {
            Component::SixD(s) => Some(s.bodies.clone()),
            _ => None,
        });
        six_d.or_else(|| {
            self.components.iter().find_map(|c| match c {
                Component::SixDResidual(s) => Some(s.bodies.iter().map(|b| b.body).collect()),
                _ => None,
            })
        })
    }
}

impl Component {
    fn decode(kind: u32, size: u32, body: &[u8]) -> Result<Self, DecodeError> {
        let per_body = match kind {
            COMPONENT_6D => BODY_LEN,
            COMPONENT_6D_RESIDUAL => BODY_RES_LEN,
            _ => return Ok(Self::Other { kind, body: body.to_vec() }),
        };
        let mut r = Reader::new(body, "6D component");
        let (count, drop_rate_2d, out_of_sync_2d) = (r.u32()?, r.u16()?, r.u16()?);
        let expected = SIX_D_PREFIX as u64 + count as u64 * per_body as u64;
        if expected != size as u64 {
            return Err(DecodeError::ComponentSize { kind, size, expected });
        }
        let (mut bodies, mut residuals) = (Vec::new(), Vec::new());
        for _ in 0..count {
            let body = Body6d { position_mm: r.f32s()?, rotation: r.f32s()? };
            if kind == COMPONENT_6D_RESIDUAL {
                residuals.push(Body6dResidual { body, residual: r.f32()? });
            } else {
                bodies.push(body);
            }
        }
        Ok(match kind {
            COMPONENT_6D => Self::SixD(SixD { drop_rate_2d, out_of_sync_2d, bodies }),
            _ => Self::SixDResidual(SixDResidual { drop_rate_2d, out_of_sync_2d, bodies: residuals }),
        })
    }

    fn encode(&self, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        let start = out.len();
        out.extend_from_slice(&[0; 8]);
        let kind = match self {
            Self::SixD(s) => {
                put_prefix(s.bodies.len(), s.drop_rate_2d, s.out_of_sync_2d, out)?;
                s.bodies.iter().for_each(|b| b.put(out));
                COMPONENT_6D
            }
            Self::SixDResidual(s) => {
                put_prefix(s.bodies.len(), s.drop_rate_2d, s.out_of_sync_2d, out)?;
                for b in &s.bodies {
                    b.body.put(out);
                    out.extend_from_slice(&b.residual.to_le_bytes());
                }
                COMPONENT_6D_RESIDUAL
            }
            Self::Other { kind, .. } if [COMPONENT_6D, COMPONENT_6D_RESIDUAL].contains(kind) => {
                return Err(EncodeError::ReservedType(*kind));
            }
            Self::Other { kind, body } => {
                out.extend_from_slice(body);
                *kind
            }
        };
        let len = out.len() - start;
        let size = u32::try_from(len).map_err(|_| EncodeError::TooLarge(len))?;
        out[start..start + 4].copy_from_slice(&size.to_le_bytes());
        out[start + 4..start + 8].copy_from_slice(&kind.to_le_bytes());
        Ok(())
    }
}

fn put_prefix(count: usize, drop_rate: u16, out_of_sync: u16, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    let count = u32::try_from(count).map_err(|_| EncodeError::TooLarge(count))?;
    out.extend_from_slice(&count.to_le_bytes());
    out.extend_from_slice(&drop_rate.to_le_bytes());
    out.extend_from_slice(&out_of_sync.to_le_bytes());
    Ok(())
}

impl Body6d {
    /// A body QTM could not track (all NaN, as QTM sends it).
    pub const UNTRACKED: Self = Self { position_mm: [f32::NAN; 3], rotation: [f32::NAN; 9] };

    fn put(&self, out: &mut Vec<u8>) {
        for v in self.position_mm.iter().chain(&self.rotation) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
}
