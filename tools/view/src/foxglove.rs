//! The Foxglove message types the recording writes, as JSON messages with their JSON schemas
//! (`jsonschema` encoding, which Foxglove and Lichtblick read for their well-known
//! `foxglove.*` types), and the project's own JSON-schema types (telemetry, link, pose).

use base64::Engine;
use serde::Serialize;
use serde_json::{Value, json};
use servo_messages::telemetry_flags as tf;

/// A time as Foxglove writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Time {
    pub sec: u64,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Point2 {
    pub x: f64,
    pub y: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

/// `foxglove.CompressedImage`.
#[derive(Debug, Clone, Serialize)]
pub struct CompressedImage {
    pub timestamp: Time,
    pub frame_id: String,
    /// Base64 of the JPEG, as JSON carries bytes.
    pub data: String,
    pub format: String,
}

impl CompressedImage {
    pub fn jpeg(timestamp: Time, frame_id: &str, jpeg: &[u8]) -> Self {
        Self {
            timestamp,
            frame_id: frame_id.into(),
            data: base64::engine::general_purpose::STANDARD.encode(jpeg),
            format: "jpeg".into(),
        }
    }
}

/// `foxglove.FrameTransform`: `child` in `parent`.
#[derive(Debug, Clone, Serialize)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

impl FrameTransform {
    pub fn new(timestamp: Time, parent: &str, child: &str, h: &servo_geometry::Transform) -> Self {
        let t = h.translation.vector;
        let q = h.rotation.quaternion();
        Self {
            timestamp,
            parent_frame_id: parent.into(),
            child_frame_id: child.into(),
            translation: Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            rotation: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct CircleAnnotation {
    pub timestamp: Time,
    pub position: Point2,
    pub diameter: f64,
    pub thickness: f64,
    pub fill_color: Color,
    pub outline_color: Color,
}

#[derive(Debug, Clone, Serialize)]
pub struct TextAnnotation {
    pub timestamp: Time,
    pub position: Point2,
    pub text: String,
    pub font_size: f64,
    pub text_color: Color,
    pub background_color: Color,
}

/// `foxglove.ImageAnnotations`.
#[derive(Debug, Clone, Serialize)]
pub struct ImageAnnotations {
    pub circles: Vec<CircleAnnotation>,
    pub points: Vec<Value>,
    pub texts: Vec<TextAnnotation>,
}

/// One tick of control, as recorded.
#[derive(Debug, Serialize)]
pub struct TelemetryRecord {
    pub tick: u64,
    pub request_ns: u64,
    pub reply_ns: u64,
    pub reply_us: f64,
    pub pose_age_ms: Option<f64>,
    pub error_m_rad: [f64; 6],
    pub correction_m_rad: [f64; 6],
    pub flags: Vec<&'static str>,
    pub poses_used: u32,
}

#[derive(Debug, Serialize)]
pub struct PoseRecord {
    pub frame_sequence: u64,
    pub capture_ns: u64,
    pub status: &'static str,
    pub dots_used: u32,
    pub reprojection_rms_px: f64,
    pub capture_to_publish_ms: f64,
}

#[derive(Debug, Default, Clone, Copy, Serialize)]
pub struct LinkRecord {
    pub ticks: u64,
    pub missed_replies: u64,
    pub late_now: bool,
    pub sim_alter_on: Option<bool>,
    pub sim_consecutive_misses: Option<u32>,
    /// Frames the camera's driver dropped (the newest recorded frame header's count, V4L2 only).
    pub camera_dropped: u32,
    /// The host's DDCMP and ALTER counters (control's `<prefix>/link`).
    pub host: Option<servo_messages::LinkCountersV1>,
}

/// The names of a tick's telemetry flags.
pub fn flag_names(f: u32) -> Vec<&'static str> {
    [
        (tf::NEW_POSE, "new_pose"),
        (tf::HOLDING, "hold"),
        (tf::CLIPPED, "clip"),
        (tf::OUTLIER, "outlier"),
        (tf::LATE, "late"),
        (tf::ARMED, "armed"),
        (tf::ARM_LIMIT, "arm_limit"),
    ]
    .into_iter()
    .filter(|(bit, _)| f & bit != 0)
    .map(|(_, n)| n)
    .collect()
}

fn time_schema() -> Value {
    json!({"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}}})
}

fn xy() -> Value {
    json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}}})
}

fn color() -> Value {
    json!({"type": "object", "properties": {"r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}}})
}

/// The JSON schema of a `foxglove.*` type this module writes.
pub fn schema(name: &str) -> Value {
    let body = match name {
        "foxglove.CompressedImage" => json!({
            "timestamp": time_schema(), "frame_id": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"}, "format": {"type": "string"}
        }),
        "foxglove.FrameTransform" => json!({
            "timestamp": time_schema(), "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
            "rotation": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}}
        }),
        "foxglove.ImageAnnotations" => json!({
            "circles": {"type": "array", "items": {"type": "object", "properties": {
                "timestamp": time_schema(), "position": xy(), "diameter": {"type": "number"},
                "thickness": {"type": "number"}, "fill_color": color(), "outline_color": color()}}},
            "points": {"type": "array", "items": {"type": "object"}},
            "texts": {"type": "array", "items": {"type": "object", "properties": {
                "timestamp": time_schema(), "position": xy(), "text": {"type": "string"},
                "font_size": {"type": "number"}, "text_color": color(), "background_color": color()}}}
        }),
        _ => json!({}),
    };
    json!({"title": name, "type": "object", "properties": body})
}
