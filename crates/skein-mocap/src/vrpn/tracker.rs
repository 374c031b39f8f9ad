//! Payloads a tracker client reads: sender and type names, and `vrpn_Tracker Pos_Quat`.

use skein_types::{UnitQuaternion, Vec3};

use super::{DecodeError, EncodeError};

/// Longest name VRPN accepts: its handlers refuse descriptions longer than `cName` (100
/// bytes), which holds the 4-byte length, the name and its NUL.
pub const MAX_NAME_LEN: usize = 95;

/// Bytes of a `Pos_Quat` payload.
const POS_QUAT_LEN: usize = 64;

/// The payload of a sender or type description: `u32 length` (name and NUL), name, NUL.
pub fn encode_name(name: &str) -> Result<Vec<u8>, EncodeError> {
    if name.len() > MAX_NAME_LEN || name.as_bytes().contains(&0) {
        return Err(EncodeError::BadName);
    }
    let mut out = Vec::with_capacity(4 + name.len() + 1);
    out.extend_from_slice(&(name.len() as u32 + 1).to_be_bytes());
    out.extend_from_slice(name.as_bytes());
    out.push(0);
    Ok(out)
}

/// The name in a sender or type description payload (bytes after the name are ignored, as in
/// VRPN's handlers).
pub fn decode_name(payload: &[u8]) -> Result<String, DecodeError> {
    let truncated = |need| DecodeError::Truncated { what: "name", need, have: payload.len() };
    let len_bytes: [u8; 4] = payload.get(..4).and_then(|b| b.try_into().ok()).ok_or(truncated(4))?;
    let len = u32::from_be_bytes(len_bytes) as usize;
    let need = len.saturating_add(4);
    let bytes = payload.get(4..need).ok_or(truncated(need))?;
    let Some((0, name)) = bytes.split_last() else { return Err(DecodeError::BadName) };
    if name.contains(&0) {
        return Err(DecodeError::BadName);
    }
    String::from_utf8(name.to_vec()).map_err(|_| DecodeError::NotUtf8)
}

/// One `vrpn_Tracker Pos_Quat` report: a sensor's pose in the tracker's frame and units
/// (metres for every mocap VRPN server we know).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosQuat {
    /// Sensor index on the tracker (0 for a mocap rigid body).
    pub sensor: i32,
    /// Position x, y, z.
    pub pos: [f64; 3],
    /// Orientation quaternion x, y, z, w (VRPN's order), sensor to tracker frame.
    pub quat_xyzw: [f64; 4],
}

impl PosQuat {
    /// The payload: sensor, the sensor again as alignment (as vrpn_Tracker.C writes it), then
    /// seven big-endian `f64`.
    pub fn encode(&self) -> [u8; POS_QUAT_LEN] {
        let mut out = [0; POS_QUAT_LEN];
        out[..4].copy_from_slice(&self.sensor.to_be_bytes());
        out[4..8].copy_from_slice(&self.sensor.to_be_bytes());
        for (i, v) in self.pos.iter().chain(&self.quat_xyzw).enumerate() {
            out[8 + 8 * i..16 + 8 * i].copy_from_slice(&v.to_be_bytes());
        }
        out
    }

    /// Read a payload (its 4 alignment bytes are ignored; longer payloads are refused).
    pub fn decode(payload: &[u8]) -> Result<Self, DecodeError> {
        let b: &[u8; POS_QUAT_LEN] = payload.try_into().map_err(|_| DecodeError::Truncated {
            what: "Pos_Quat",
            need: POS_QUAT_LEN,
            have: payload.len(),
        })?;
        let f = |i: usize| {
            let mut w = [0; 8];
            w.copy_from_slice(&b[8 + 8 * i..16 + 8 * i]);
            f64::from_be_bytes(w)
        };
        Ok(Self {
            sensor: i32::from_be_bytes([b[0], b[1], b[2], b[3]]),
            pos: [f(0), f(1), f(2)],
            quat_xyzw: [f(3), f(4), f(5), f(6)],
        })
    }
}

impl PosQuat {
    /// Position and orientation (sensor to tracker frame), or `None` when a value is not finite
    /// or the quaternion is (nearly) zero; the quaternion is normalised.
    pub fn pose(&self) -> Option<(Vec3, UnitQuaternion<f64>)> {
        let [x, y, z, w] = self.quat_xyzw;
        let finite = self.pos.iter().chain(&self.quat_xyzw).all(|v| v.is_finite());
        let norm = (x * x + y * y + z * z + w * w).sqrt();
        if !finite || norm < 1e-6 {
            return None;
        }
        let mut q = UnitQuaternion::identity().into_inner();
        (q.coords.x, q.coords.y, q.coords.z, q.coords.w) = (x, y, z, w);
        Some((Vec3::from(self.pos), UnitQuaternion::new_normalize(q)))
    }

    /// The report of `sensor` at `pos` with orientation `q`.
    pub fn from_pose(sensor: i32, pos: &Vec3, q: &UnitQuaternion<f64>) -> Self {
        let c = &q.coords;
        Self { sensor, pos: [pos.x, pos.y, pos.z], quat_xyzw: [c.x, c.y, c.z, c.w] }
    }
}
