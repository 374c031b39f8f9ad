//! Foxglove well-known message types (JSON encoding) and their JSON schemas.
//!
//! Field names follow Foxglove's schemas (`foxglove.FrameTransform`, `foxglove.PoseInFrame`,
//! `foxglove.SceneUpdate`, `foxglove.Log`), so the Foxglove app shows them with no set-up.

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

/// A timestamp (`time`): seconds and nanoseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: u32,
    /// Nanoseconds.
    pub nsec: u32,
}

impl Time {
    /// From nanoseconds.
    pub fn from_ns(t_ns: u64) -> Self {
        Self { sec: (t_ns / 1_000_000_000) as u32, nsec: (t_ns % 1_000_000_000) as u32 }
    }

    /// To nanoseconds.
    pub fn to_ns(self) -> u64 {
        u64::from(self.sec) * 1_000_000_000 + u64::from(self.nsec)
    }
}

/// A 3-vector or point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl From<skein_types::Vec3> for Vector3 {
    fn from(v: skein_types::Vec3) -> Self {
        Self { x: v.x, y: v.y, z: v.z }
    }
}

/// A rotation quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// No rotation.
    pub const IDENTITY: Self = Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };

    /// The rotation of ZYX Euler angles (rad): `R = Rz(yaw) Ry(pitch) Rx(roll)`, body to world.
    pub fn from_euler_zyx(roll: f64, pitch: f64, yaw: f64) -> Self {
        let (sr, cr) = (roll / 2.0).sin_cos();
        let (sp, cp) = (pitch / 2.0).sin_cos();
        let (sy, cy) = (yaw / 2.0).sin_cos();
        Self {
            x: sr * cp * cy - cr * sp * sy,
            y: cr * sp * cy + sr * cp * sy,
            z: cr * cp * sy - sr * sp * cy,
            w: cr * cp * cy + sr * sp * sy,
        }
    }
}

/// A position and orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// An RGBA colour, components in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

/// `foxglove.FrameTransform`: the transform from a parent frame to a child frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    /// Time.
    pub timestamp: Time,
    /// Parent frame.
    pub parent_frame_id: String,
    /// Child frame.
    pub child_frame_id: String,
    /// Translation of the child in the parent.
    pub translation: Vector3,
    /// Rotation of the child in the parent.
    pub rotation: Quaternion,
}

/// `foxglove.PoseInFrame`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseInFrame {
    /// Time.
    pub timestamp: Time,
    /// Frame.
    pub frame_id: String,
    /// Pose.
    pub pose: Pose,
}

/// `foxglove.SpherePrimitive`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpherePrimitive {
    /// Centre.
    pub pose: Pose,
    /// Diameters along each axis.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// `foxglove.LinePrimitive` (line strip or line list).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinePrimitive {
    /// 0 line strip, 1 line loop, 2 line list.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Origin of the points.
    pub pose: Pose,
    /// Thickness (m, or pixels if scale invariant).
    pub thickness: f64,
    /// Thickness in pixels rather than metres.
    pub scale_invariant: bool,
    /// Points.
    pub points: Vec<Vector3>,
    /// Colour.
    pub color: Color,
    /// Per-point colours (empty: use `color`).
    pub colors: Vec<Color>,
    /// Indices into `points` (empty: in order).
    pub indices: Vec<u32>,
}

/// A duration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nsec: u32,
}

/// `foxglove.SceneEntity` (only the primitives skein draws are typed; the rest stay empty).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneEntity {
    /// Time.
    pub timestamp: Time,
    /// Frame.
    pub frame_id: String,
    /// Id: replaces a previous entity with the same id on the topic.
    pub id: String,
    /// Lifetime (0: until replaced).
    pub lifetime: Duration,
    /// Follow `frame_id` as it moves.
    pub frame_locked: bool,
    /// Key-value metadata.
    pub metadata: Vec<KeyValuePair>,
    /// Arrows (unused).
    pub arrows: Vec<Value>,
    /// Cubes (unused).
    pub cubes: Vec<Value>,
    /// Spheres.
    pub spheres: Vec<SpherePrimitive>,
    /// Cylinders (unused).
    pub cylinders: Vec<Value>,
    /// Lines.
    pub lines: Vec<LinePrimitive>,
    /// Triangles (unused).
    pub triangles: Vec<Value>,
    /// Texts (unused).
    pub texts: Vec<Value>,
    /// Models (unused).
    pub models: Vec<Value>,
}

/// A metadata entry.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// `foxglove.SceneUpdate`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneUpdate {
    /// Deletions (unused).
    pub deletions: Vec<Value>,
    /// Entities to add or replace.
    pub entities: Vec<SceneEntity>,
}

/// `foxglove.Log`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Log {
    /// Time.
    pub timestamp: Time,
    /// 1 debug, 2 info, 3 warning, 4 error, 5 fatal.
    pub level: u8,
    /// Text.
    pub message: String,
    /// Source (e.g. the drone).
    pub name: String,
    /// Source file (empty).
    pub file: String,
    /// Source line (0).
    pub line: u32,
}

fn num() -> Value {
    json!({ "type": "number" })
}

fn obj(props: &[(&str, Value)]) -> Value {
    let map: serde_json::Map<String, Value> = props.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
    json!({ "type": "object", "properties": map })
}

fn time() -> Value {
    obj(&[("sec", json!({"type": "integer", "minimum": 0})), ("nsec", json!({"type": "integer", "minimum": 0}))])
}

fn vec3() -> Value {
    obj(&[("x", num()), ("y", num()), ("z", num())])
}

fn quat() -> Value {
    obj(&[("x", num()), ("y", num()), ("z", num()), ("w", num())])
}

fn pose() -> Value {
    obj(&[("position", vec3()), ("orientation", quat())])
}

fn color() -> Value {
    obj(&[("r", num()), ("g", num()), ("b", num()), ("a", num())])
}

fn array(items: Value) -> Value {
    json!({ "type": "array", "items": items })
}

fn titled(title: &str, mut v: Value) -> Value {
    v["title"] = json!(title);
    v["$schema"] = json!("https://json-schema.org/draft/2020-12/schema");
    v
}

/// JSON schema of `foxglove.FrameTransform`.
pub fn frame_transform_schema() -> Value {
    let s = json!({ "type": "string" });
    titled(
        "foxglove.FrameTransform",
        obj(&[
            ("timestamp", time()),
            ("parent_frame_id", s.clone()),
            ("child_frame_id", s),
            ("translation", vec3()),
            ("rotation", quat()),
        ]),
    )
}

/// JSON schema of `foxglove.PoseInFrame`.
pub fn pose_in_frame_schema() -> Value {
    titled(
        "foxglove.PoseInFrame",
        obj(&[("timestamp", time()), ("frame_id", json!({"type": "string"})), ("pose", pose())]),
    )
}

/// JSON schema of `foxglove.SceneUpdate`.
pub fn scene_update_schema() -> Value {
    let sphere = obj(&[("pose", pose()), ("size", vec3()), ("color", color())]);
    let line = obj(&[
        ("type", json!({"type": "integer", "enum": [0, 1, 2]})),
        ("pose", pose()),
        ("thickness", num()),
        ("scale_invariant", json!({"type": "boolean"})),
        ("points", array(vec3())),
        ("color", color()),
        ("colors", array(color())),
        ("indices", array(json!({"type": "integer"}))),
    ]);
    let any = array(json!({ "type": "object" }));
    let entity = obj(&[
        ("timestamp", time()),
        ("frame_id", json!({"type": "string"})),
        ("id", json!({"type": "string"})),
        ("lifetime", time()),
        ("frame_locked", json!({"type": "boolean"})),
        ("metadata", array(obj(&[("key", json!({"type": "string"})), ("value", json!({"type": "string"}))]))),
        ("arrows", any.clone()),
        ("cubes", any.clone()),
        ("spheres", array(sphere)),
        ("cylinders", any.clone()),
        ("lines", array(line)),
        ("triangles", any.clone()),
        ("texts", any.clone()),
        ("models", any.clone()),
    ]);
    titled("foxglove.SceneUpdate", obj(&[("deletions", any), ("entities", array(entity))]))
}

/// JSON schema of `foxglove.Log`.
pub fn log_schema() -> Value {
    let s = json!({ "type": "string" });
    titled(
        "foxglove.Log",
        obj(&[
            ("timestamp", time()),
            ("level", json!({"type": "integer", "enum": [0, 1, 2, 3, 4, 5]})),
            ("message", s.clone()),
            ("name", s.clone()),
            ("file", s),
            ("line", json!({"type": "integer"})),
        ]),
    )
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::Quaternion;

    /// `q v q*` for a unit quaternion.
    fn rotate(q: Quaternion, v: [f64; 3]) -> [f64; 3] {
        let (w, x, y, z) = (q.w, q.x, q.y, q.z);
        let m = [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ];
        [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
    }

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(b).all(|(p, q)| (p - q).abs() < 1e-12)
    }

    #[test]
    fn euler_angles_rotate_body_axes_into_the_world() {
        let h = std::f64::consts::FRAC_PI_2;
        assert_eq!(Quaternion::from_euler_zyx(0.0, 0.0, 0.0), Quaternion::IDENTITY);
        // Yaw 90 deg: body x points along world y.
        assert!(close(rotate(Quaternion::from_euler_zyx(0.0, 0.0, h), [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]));
        // Pitch 90 deg: body x points down (z-up world, nose-down positive pitch about y).
        assert!(close(rotate(Quaternion::from_euler_zyx(0.0, h, 0.0), [1.0, 0.0, 0.0]), [0.0, 0.0, -1.0]));
        // Roll 90 deg: body y points up.
        assert!(close(rotate(Quaternion::from_euler_zyx(h, 0.0, 0.0), [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]));
        // ZYX order: yaw then pitch then roll, applied to the body; compare with the matrices.
        let (r, p, y) = (0.3, -0.2, 1.1);
        let q = Quaternion::from_euler_zyx(r, p, y);
        let rx = |v: [f64; 3]| [v[0], r.cos() * v[1] - r.sin() * v[2], r.sin() * v[1] + r.cos() * v[2]];
        let ry = |v: [f64; 3]| [p.cos() * v[0] + p.sin() * v[2], v[1], -p.sin() * v[0] + p.cos() * v[2]];
        let rz = |v: [f64; 3]| [y.cos() * v[0] - y.sin() * v[1], y.sin() * v[0] + y.cos() * v[1], v[2]];
        let v = [0.4, -1.0, 2.0];
        assert!(close(rotate(q, v), rz(ry(rx(v)))));
    }
}
