//! `--record FILE.mcap`: the run as an MCAP file for Foxglove or Lichtblick, written by the
//! tap thread (never the control process) with the `mcap` crate. Channels:
//!
//! | topic | schema | from | log time |
//! |---|---|---|---|
//! | `/camera/image` | `foxglove.CompressedImage` (JPEG), `record.image_rate_hz` | frames | capture |
//! | `/camera/dots` | `foxglove.ImageAnnotations`, for each recorded frame | dots | capture |
//! | `/tf` | `foxglove.FrameTransform`: `camera` to `target` (each good pose), `world` to `gripper` (control's model, each tick) | poses, telemetry | capture, request |
//! | `/truth/tf` | `foxglove.FrameTransform`: `camera` to `target_true` (simulation only) | truth | capture |
//! | `/control/telemetry` | `servo.ControlTelemetry` | telemetry | request |
//! | `/vision/pose` | `servo.PoseSample` | poses | capture |
//! | `/link/counters` | `servo.LinkCounters`, ten a second (the host's DDCMP counters in `host`, as control last published them; the camera driver's dropped frames) | telemetry, robot state, link, frames | request |
//!
//! Log times are CLOCK_MONOTONIC shifted once, at the start, by the wall clock's offset (so a
//! viewer shows the date); the offset is in the file's `servo` metadata record.

use std::{
    collections::{BTreeMap, VecDeque},
    fs::File,
    io::BufWriter,
    path::Path,
};

use anyhow::Context;
use serde::Serialize;
use serde_json::json;
use servo_messages::{
    ControlTelemetryV1, DotsV1, FrameHeaderV2, LinkCountersV1, PoseSampleV1, RobotStateV1, TruthV1,
    telemetry_flags as tf,
};

use crate::{
    foxglove::{
        CircleAnnotation, Color, CompressedImage, FrameTransform, ImageAnnotations, LinkRecord,
        Point2, PoseRecord, TelemetryRecord, TextAnnotation, Time, flag_names,
    },
    frame::Gray,
    tap::Sink,
};

#[derive(Debug, Clone, Copy)]
enum Topic {
    Image,
    Dots,
    Tf,
    TruthTf,
    Telemetry,
    Pose,
    Link,
}

const TOPICS: [(Topic, &str, &str); 7] = [
    (Topic::Image, "/camera/image", "foxglove.CompressedImage"),
    (Topic::Dots, "/camera/dots", "foxglove.ImageAnnotations"),
    (Topic::Tf, "/tf", "foxglove.FrameTransform"),
    (Topic::TruthTf, "/truth/tf", "foxglove.FrameTransform"),
    (
        Topic::Telemetry,
        "/control/telemetry",
        "servo.ControlTelemetry",
    ),
    (Topic::Pose, "/vision/pose", "servo.PoseSample"),
    (Topic::Link, "/link/counters", "servo.LinkCounters"),
];

/// The recorder: a [`Sink`] of the tap.
pub struct Recorder {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: BTreeMap<&'static str, u16>,
    path: String,
    /// Added to every CLOCK_MONOTONIC time: the wall clock's offset at the start.
    offset_ns: u64,
    period_ns: u64,
    next_frame_ns: u64,
    jpeg_quality: i32,
    /// Recorded frames waiting for their dots: sequence and capture time.
    waiting: Vec<(u64, u64)>,
    /// Dots that came before their frame was taken.
    recent_dots: VecDeque<DotsV1>,
    link: LinkRecord,
    next_link_ns: u64,
    sequence: u32,
    failed: bool,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

fn name_of(t: Topic) -> &'static str {
    TOPICS
        .iter()
        .find(|x| x.0 as u8 == t as u8)
        .map_or("", |x| x.1)
}

impl Recorder {
    /// Creates `path` and writes its schemas and channels; times are this machine's
    /// CLOCK_MONOTONIC moved to the wall clock by its offset now.
    pub fn create(path: &Path, image_rate_hz: f64, jpeg_quality: u32) -> anyhow::Result<Self> {
        Self::create_with_offset(path, image_rate_hz, jpeg_quality, None)
    }

    /// As [`Recorder::create`], for records stamped by another machine's CLOCK_MONOTONIC:
    /// `offset_ns` moves them to the wall clock (a remote cell's, from its bridge's stamps).
    pub fn create_with_offset(
        path: &Path,
        image_rate_hz: f64,
        jpeg_quality: u32,
        offset_ns: Option<u64>,
    ) -> anyhow::Result<Self> {
        let file =
            File::create(path).with_context(|| format!("--record: creating {}", path.display()))?;
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .create(BufWriter::new(file))
            .with_context(|| format!("--record: starting MCAP in {}", path.display()))?;
        let mut channels = BTreeMap::new();
        for (_, topic, schema) in TOPICS {
            let text = if schema.starts_with("foxglove.") {
                crate::foxglove::schema(schema)
            } else {
                json!({"title": schema, "type": "object"})
            };
            let id = w.add_schema(schema, "jsonschema", text.to_string().as_bytes())?;
            channels.insert(topic, w.add_channel(id, topic, "json", &BTreeMap::new())?);
        }
        let mono = servo_rt::monotonic_ns();
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        let offset_ns = offset_ns.unwrap_or(wall.saturating_sub(mono));
        w.write_metadata(&mcap::records::Metadata {
            name: "servo".into(),
            metadata: BTreeMap::from([
                (
                    "clock".to_string(),
                    "CLOCK_MONOTONIC + monotonic_to_unix_ns".to_string(),
                ),
                ("monotonic_to_unix_ns".to_string(), offset_ns.to_string()),
                ("image_rate_hz".to_string(), image_rate_hz.to_string()),
            ]),
        })?;
        Ok(Self {
            writer: Some(w),
            channels,
            path: path.display().to_string(),
            offset_ns,
            period_ns: (1e9 / image_rate_hz) as u64,
            next_frame_ns: 0,
            jpeg_quality: jpeg_quality as i32,
            waiting: Vec::new(),
            recent_dots: VecDeque::new(),
            link: LinkRecord::default(),
            next_link_ns: 0,
            sequence: 0,
            failed: false,
        })
    }

    fn write(&mut self, topic: Topic, mono_ns: u64, msg: &impl Serialize) {
        let Some(w) = self.writer.as_mut() else {
            return;
        };
        let channel_id = self.channels[name_of(topic)];
        let log_time = mono_ns + self.offset_ns;
        let data = match serde_json::to_vec(msg) {
            Ok(d) => d,
            Err(e) => return eprintln!("servo: --record: {e}"),
        };
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time,
            publish_time: log_time,
        };
        if let Err(e) = w.write_to_known_channel(&header, &data) {
            if !self.failed {
                eprintln!(
                    "servo: --record: writing {}: {e} (recording stopped)",
                    self.path
                );
            }
            self.failed = true;
            self.writer = None;
        }
    }

    fn t(&self, mono_ns: u64) -> Time {
        Time::from_ns(mono_ns + self.offset_ns)
    }

    /// The dots of a recorded frame, stamped with its capture time.
    fn write_dots(&mut self, s: &DotsV1, capture_ns: u64) {
        let ts = self.t(capture_ns);
        let ordered = s.ordered == 1;
        let at = |p: &[f32; 2]| Point2 {
            x: f64::from(p[0]),
            y: f64::from(p[1]),
        };
        let a = ImageAnnotations {
            circles: s
                .points()
                .iter()
                .map(|p| CircleAnnotation {
                    timestamp: ts,
                    position: at(p),
                    diameter: 10.0,
                    thickness: 2.0,
                    fill_color: CLEAR,
                    outline_color: if ordered { YELLOW } else { RED },
                })
                .collect(),
            points: Vec::new(),
            texts: if ordered {
                s.points()
                    .iter()
                    .enumerate()
                    .map(|(i, p)| TextAnnotation {
                        timestamp: ts,
                        position: Point2 {
                            x: f64::from(p[0]) + 6.0,
                            y: f64::from(p[1]) - 6.0,
                        },
                        text: i.to_string(),
                        font_size: 10.0,
                        text_color: YELLOW,
                        background_color: CLEAR,
                    })
                    .collect()
            } else {
                Vec::new()
            },
        };
        self.write(Topic::Dots, capture_ns, &a);
    }
}

const YELLOW: Color = Color {
    r: 1.0,
    g: 0.76,
    b: 0.03,
    a: 1.0,
};
const RED: Color = Color {
    r: 1.0,
    g: 0.32,
    b: 0.32,
    a: 1.0,
};
const CLEAR: Color = Color {
    r: 0.0,
    g: 0.0,
    b: 0.0,
    a: 0.0,
};

impl Sink for Recorder {
    fn telemetry(&mut self, s: &ControlTelemetryV1) {
        let rec = TelemetryRecord {
            tick: s.tick,
            request_ns: s.request_ns,
            reply_ns: s.reply_ns,
            reply_us: s.reply_ns.saturating_sub(s.request_ns) as f64 * 1e-3,
            pose_age_ms: (s.pose_capture_ns > 0)
                .then(|| s.request_ns.saturating_sub(s.pose_capture_ns) as f64 * 1e-6),
            error_m_rad: s.error,
            correction_m_rad: s.correction,
            flags: flag_names(s.flags),
            poses_used: s.poses_used,
        };
        self.write(Topic::Telemetry, s.request_ns, &rec);
        let g = FrameTransform::new(
            self.t(s.request_ns),
            "world",
            "gripper",
            &s.w_h_g.to_transform(),
        );
        self.write(Topic::Tf, s.request_ns, &g);
        self.link.ticks += 1;
        self.link.late_now = s.flags & tf::LATE != 0;
        self.link.missed_replies += u64::from(self.link.late_now);
        if s.request_ns >= self.next_link_ns {
            self.next_link_ns = s.request_ns + 100_000_000;
            let link = self.link;
            self.write(Topic::Link, s.request_ns, &link);
        }
    }

    fn link(&mut self, s: &LinkCountersV1) {
        self.link.host = Some(*s);
    }

    fn pose(&mut self, s: &PoseSampleV1) {
        let rec = PoseRecord {
            frame_sequence: s.frame_sequence,
            capture_ns: s.capture_ns,
            status: s.status().name(),
            dots_used: s.dots_used,
            reprojection_rms_px: s.reprojection_rms_px,
            capture_to_publish_ms: s.publish_ns.saturating_sub(s.capture_ns) as f64 * 1e-6,
        };
        self.write(Topic::Pose, s.capture_ns, &rec);
        if s.is_ok() {
            let t = FrameTransform::new(
                self.t(s.capture_ns),
                "camera",
                "target",
                &s.c_h_o.to_transform(),
            );
            self.write(Topic::Tf, s.capture_ns, &t);
        }
    }

    fn dots(&mut self, s: &DotsV1) {
        if let Some(i) = self
            .waiting
            .iter()
            .position(|(seq, _)| *seq == s.frame_sequence)
        {
            let (_, capture_ns) = self.waiting.swap_remove(i);
            self.write_dots(s, capture_ns);
        } else {
            // Vision may answer before this thread takes the frame.
            if self.recent_dots.len() == 8 {
                self.recent_dots.pop_front();
            }
            self.recent_dots.push_back(*s);
        }
    }

    fn truth(&mut self, s: &TruthV1) {
        let t = FrameTransform::new(
            self.t(s.capture_ns),
            "camera",
            "target_true",
            &s.c_h_o.to_transform(),
        );
        self.write(Topic::TruthTf, s.capture_ns, &t);
    }

    fn robot(&mut self, s: &RobotStateV1) {
        self.link.sim_alter_on = Some(s.alter_on == 1);
        self.link.sim_consecutive_misses = Some(s.consecutive_misses);
    }

    fn wants_frame(&self, now_ns: u64) -> bool {
        self.writer.is_some() && now_ns >= self.next_frame_ns
    }

    fn frame(&mut self, h: &FrameHeaderV2, payload: &[u8], now_ns: u64) {
        self.link.camera_dropped = h.dropped;
        self.next_frame_ns = self
            .next_frame_ns
            .max(now_ns.saturating_sub(self.period_ns))
            + self.period_ns;
        let jpeg = Gray::from_frame(
            payload,
            h.width as usize,
            h.height as usize,
            h.stride as usize,
            1,
        )
        .and_then(|g| g.jpeg(self.jpeg_quality));
        match jpeg {
            Ok(j) => {
                let img = CompressedImage::jpeg(self.t(h.capture_ns), "camera", &j);
                self.write(Topic::Image, h.capture_ns, &img);
                let seq = h.sequence;
                if let Some(d) = self.recent_dots.iter().find(|d| d.frame_sequence == seq) {
                    let d = *d;
                    self.write_dots(&d, h.capture_ns);
                } else {
                    if self.waiting.len() > 8 {
                        self.waiting.remove(0);
                    }
                    self.waiting.push((seq, h.capture_ns));
                }
            }
            Err(e) => eprintln!("servo: --record: frame {}: {e:#}", h.sequence),
        }
    }

    fn finish(&mut self) {
        if let Some(mut w) = self.writer.take() {
            match w.finish() {
                Ok(_) => eprintln!("servo: recording written to {}", self.path),
                Err(e) => eprintln!("servo: --record: finishing {}: {e}", self.path),
            }
        }
    }
}
