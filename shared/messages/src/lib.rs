//! The payloads that cross process boundaries through iceoryx2 shared memory, and the functions
//! every process uses to open their services (so that all of them agree on the settings).
//!
//! Every payload is `#[repr(C)]`, fixed size, holds no pointer and no heap data, derives
//! `ZeroCopySend`, and carries its version in its type name (`PoseSampleV1`): a process built
//! against another layout fails to open the service instead of misreading it. Times are
//! CLOCK_MONOTONIC nanoseconds, the same clock in every process of the machine.
//!
//! Nothing here allocates once a port exists; the payload types may be used in the control loop.

pub mod ipc;
pub mod shm;

use iceoryx2::prelude::ZeroCopySend;

/// A rigid transform as it crosses a process boundary: translation in metres and rotation as an
/// axis-angle vector in radians (OpenCV's `tvec` and `rvec`).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("servo::PoseV1")]
pub struct PoseV1 {
    pub translation: [f64; 3],
    pub rotation: [f64; 3],
}

/// The one conversion between the wire pose and the transform every process computes with.
impl From<&servo_geometry::Transform> for PoseV1 {
    fn from(h: &servo_geometry::Transform) -> Self {
        let (translation, rotation) = servo_geometry::parts(h);
        Self {
            translation,
            rotation,
        }
    }
}

impl PoseV1 {
    /// The transform this pose carries.
    pub fn to_transform(&self) -> servo_geometry::Transform {
        servo_geometry::transform(self.translation, self.rotation)
    }
}

/// Pixel formats of a frame.
pub mod pixel_format {
    /// 8-bit grey, one byte per pixel.
    pub const GRAY8: u32 = 1;
}

/// Which lines of the sensor a frame holds.
pub mod field {
    /// Every line.
    pub const FULL: u32 = 0;
    /// The even lines of an interlaced frame (0, 2, 4, ...).
    pub const EVEN: u32 = 1;
    /// The odd lines.
    pub const ODD: u32 = 2;
}

/// The user header of a frame sample; the payload is the image itself, `stride * height` bytes.
/// Version 2 added `dropped` (in what was version 1's padding).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("servo::FrameHeaderV2")]
pub struct FrameHeaderV2 {
    /// Frame number of the camera process, from 0; restarts with the process.
    pub sequence: u64,
    /// Exposure time (middle of exposure), CLOCK_MONOTONIC ns.
    pub capture_ns: u64,
    /// When the sample was sent, CLOCK_MONOTONIC ns.
    pub publish_ns: u64,
    pub width: u32,
    pub height: u32,
    /// Bytes from one line to the next.
    pub stride: u32,
    /// One of [`pixel_format`].
    pub pixel_format: u32,
    /// One of [`field`]: a field holds every other line of the sensor, so the image has half the
    /// sensor's lines and the camera model's vertical scale is halved.
    pub field: u32,
    /// The camera process's identity (its pid), so that a restart is visible.
    pub source_id: u32,
    /// Frames the camera's driver dropped since the camera process started (V4L2's sequence
    /// gaps); 0 for sources that cannot tell.
    pub dropped: u32,
}

/// Why a frame gave no pose, or that it gave one. On the wire as its number
/// ([`PoseSampleV1::status`]); 0 is a good pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
#[repr(u32)]
pub enum PoseStatus {
    Ok = 0,
    TooFewDots = 1,
    AmbiguousGrid = 2,
    CutByBorder = 3,
    EstimationFailed = 4,
    BadFrame = 5,
    /// A number this build does not know (a newer vision process).
    Other = 255,
}

impl PoseStatus {
    /// The status of a wire number; unknown numbers are [`PoseStatus::Other`].
    pub fn from_wire(n: u32) -> Self {
        match n {
            0 => Self::Ok,
            1 => Self::TooFewDots,
            2 => Self::AmbiguousGrid,
            3 => Self::CutByBorder,
            4 => Self::EstimationFailed,
            5 => Self::BadFrame,
            _ => Self::Other,
        }
    }

    /// Its number on the wire.
    pub fn wire(self) -> u32 {
        self as u32
    }

    /// In the operator's words.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ok => "ok",
            Self::TooFewDots => "too few dots",
            Self::AmbiguousGrid => "ambiguous grid",
            Self::CutByBorder => "target cut by the image border",
            Self::EstimationFailed => "pose estimation failed",
            Self::BadFrame => "bad frame",
            Self::Other => "other",
        }
    }
}

/// Estimators, numbered for the wire.
pub mod estimator_id {
    pub const NONE: u32 = 0;
    pub const TSAI: u32 = 1;
    pub const HEURING_MURRAY: u32 = 2;
    pub const IPPE: u32 = 3;
    pub const DEFAULT: u32 = 4;
}

/// One pose estimate (or one rejected frame) from the vision process.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("servo::PoseSampleV1")]
pub struct PoseSampleV1 {
    /// Sample number of the vision process, from 0; restarts with the process.
    pub sequence: u64,
    /// The frame it was computed from.
    pub frame_sequence: u64,
    /// The frame's capture time, CLOCK_MONOTONIC ns.
    pub capture_ns: u64,
    /// When the frame was published by the camera.
    pub frame_publish_ns: u64,
    /// When the vision process received the frame.
    pub frame_receive_ns: u64,
    /// When this sample was published.
    pub publish_ns: u64,
    /// The object in the camera frame, `C_H_O` (X_cam = R X_obj + t). Meaningless unless
    /// `status` is [`PoseStatus::Ok`].
    pub c_h_o: PoseV1,
    /// One of [`estimator_id`].
    pub estimator: u32,
    /// Dots used by the estimate.
    pub dots_used: u32,
    /// Reprojection RMS, pixels.
    pub reprojection_rms_px: f64,
    /// A [`PoseStatus`]'s number ([`PoseSampleV1::status`], [`PoseSampleV1::set_status`]).
    pub status: u32,
    /// The vision process's pid.
    pub source_id: u32,
}

impl PoseSampleV1 {
    pub fn is_ok(&self) -> bool {
        self.status() == PoseStatus::Ok
    }

    /// Its status.
    pub fn status(&self) -> PoseStatus {
        PoseStatus::from_wire(self.status)
    }

    pub fn set_status(&mut self, status: PoseStatus) {
        self.status = status.wire();
    }
}

/// Most dots a [`DotsV1`] sample holds (the paper's target has 25).
pub const MAX_DOTS: usize = 64;

/// The dots vision found in one frame, for viewers and recordings (`<prefix>/dots`; control
/// never reads it). Published right after the frame's [`PoseSampleV1`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("servo::DotsV1")]
pub struct DotsV1 {
    /// The frame they were found in.
    pub frame_sequence: u64,
    pub capture_ns: u64,
    /// 1: the target's dots in grid order (dot (row, col) at `row * cols + col`), as the pose
    /// used them; 0: the blobs of a rejected frame, unordered.
    pub ordered: u32,
    /// Points used in `points`.
    pub count: u32,
    /// Centres in pixels of the frame (x, y).
    pub points: [[f32; 2]; MAX_DOTS],
}

impl Default for DotsV1 {
    fn default() -> Self {
        Self {
            frame_sequence: 0,
            capture_ns: 0,
            ordered: 0,
            count: 0,
            points: [[0.0; 2]; MAX_DOTS],
        }
    }
}

impl DotsV1 {
    /// The points in use.
    pub fn points(&self) -> &[[f32; 2]] {
        &self.points[..(self.count as usize).min(MAX_DOTS)]
    }

    /// Fills `points` from `centres` (at most [`MAX_DOTS`]).
    pub fn set_points(&mut self, centres: impl IntoIterator<Item = [f64; 2]>) {
        let mut n = 0;
        for (slot, c) in self.points.iter_mut().zip(centres) {
            *slot = [c[0] as f32, c[1] as f32];
            n += 1;
        }
        self.count = n as u32;
    }
}

/// The simulated arm's state, once a tick (published by `valii-sim`).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("servo::RobotStateV1")]
pub struct RobotStateV1 {
    /// Trajectory cycle number.
    pub tick: u64,
    /// Time of the state, CLOCK_MONOTONIC ns.
    pub time_ns: u64,
    /// The commanded set point, `W_H_G` (nominal path plus corrections).
    pub commanded: PoseV1,
    /// The arm's measured gripper pose, `W_H_G`, after the arm's dynamics.
    pub measured: PoseV1,
    /// 1 while ALTER is on.
    pub alter_on: u32,
    /// Consecutive missed replies.
    pub consecutive_misses: u32,
}

/// The synthetic camera's ground truth for a frame, for scoring only (never used by control).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("servo::TruthV1")]
pub struct TruthV1 {
    pub frame_sequence: u64,
    pub capture_ns: u64,
    /// The true object in the true camera frame.
    pub c_h_o: PoseV1,
    /// The true object in the world.
    pub w_h_o: PoseV1,
    /// The true gripper pose the frame was rendered from.
    pub w_h_g: PoseV1,
}

/// Flags of [`ControlTelemetryV1::flags`].
pub mod telemetry_flags {
    /// A fresh pose was used this tick.
    pub const NEW_POSE: u32 = 1;
    /// No fresh pose within the timeout (`safety.pose_timeout_s`): control coasts along the
    /// estimated target motion (with [`COASTING`] also set) or, without it, slows to a hold and
    /// stays there until poses come back.
    pub const HOLDING: u32 = 2;
    /// The correction was clipped by a safety limit.
    pub const CLIPPED: u32 = 4;
    /// A pose was rejected by the outlier gate.
    pub const OUTLIER: u32 = 8;
    /// The reply missed its deadline.
    pub const LATE: u32 = 16;
    /// Armed: some share of the law's correction reaches the arm (fading in, armed, or fading
    /// out); without it every correction is zero.
    pub const ARMED: u32 = 32;
    /// A correction was cut to keep the next set point inside the joint limits or away from the
    /// wrist singularity.
    pub const ARM_LIMIT: u32 = 64;
    /// A reading of the arm's pose from the controller (WHERE) arrived this tick;
    /// [`super::ControlTelemetryV1::arm_drift`] is its drift.
    pub const ARM_READING: u32 = 128;
    /// Coasting: past the pose timeout ([`HOLDING`] is set too) control still follows the
    /// object's estimated motion, within `control.coast_s`, `control.coast_max_mm` and
    /// `control.coast_max_deg`; the safety layer bounds it as every other correction.
    pub const COASTING: u32 = 256;
}

/// The host's counters of the ALTER link, published by control on `<prefix>/link` about once a
/// second (its real-time thread hands them over; the IPC thread sends them). Totals since
/// control started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("servo::LinkCountersV1")]
pub struct LinkCountersV1 {
    /// The ALTER tick they were taken at (control's unwrapped count).
    pub tick: u64,
    pub requests: u64,
    pub replies: u64,
    /// Replies written after their tick's budget, by the host's own clock.
    pub late_replies: u64,
    /// Requests whose status said the previous reply was late or missing.
    pub missed_reported: u64,
    pub clipped_reported: u64,
    pub naks_sent: u64,
    pub naks_received: u64,
    pub crc_errors: u64,
    pub resyncs: u64,
    pub link_restarts: u64,
    pub retransmits: u64,
    pub duplicates: u64,
    pub out_of_sequence: u64,
    pub protocol_errors: u64,
    pub alter_ends: u64,
}

/// The arm's pose as the controller reported it (an answer to WHERE), published by control on
/// `<prefix>/arm_pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("servo::ArmReadingV1")]
pub struct ArmReadingV1 {
    /// The ALTER tick whose pose it is (control's unwrapped count; 0 before ALTER).
    pub tick: u64,
    /// When that tick began, CLOCK_MONOTONIC ns (control's estimate from the wire timing).
    pub time_ns: u64,
    /// The gripper pose `W_H_G`: the forward kinematics of the joints, times the VAL TOOL.
    pub w_h_g: PoseV1,
    /// The six joint angles, degrees, as printed.
    pub joints_deg: [f64; 6],
    /// The pose control had added up from its own corrections for that tick, less this one:
    /// translation (m) and rotation angle (rad).
    pub drift: [f64; 2],
}

/// The operator's arming request, from the supervisor to control (`<prefix>/arming`). The
/// service keeps the last request, so a control process started later still sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("servo::ArmingV1")]
pub struct ArmingV1 {
    /// 1 armed, 0 disarmed.
    pub armed: u32,
    /// Counts the requests of one supervisor.
    pub sequence: u32,
}

/// What the control process did in one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("servo::ControlTelemetryV1")]
#[cfg_attr(feature = "serde", serde(default))]
pub struct ControlTelemetryV1 {
    /// ALTER ticks since the start: the wire's 16-bit tick, unwrapped by control.
    pub tick: u64,
    /// When the request was fully received, CLOCK_MONOTONIC ns.
    pub request_ns: u64,
    /// When the reply was written.
    pub reply_ns: u64,
    /// Capture time of the pose used (0 when none yet).
    pub pose_capture_ns: u64,
    /// Pose error of the last sample: translation (m) and rotation vector (rad), camera frame
    /// relative to the desired pose.
    pub error: [f64; 6],
    /// The correction sent this tick: translation (m) and rotation vector (rad), world axes.
    pub correction: [f64; 6],
    /// The control process's model of the gripper pose `W_H_G`.
    pub w_h_g: PoseV1,
    /// [`telemetry_flags`].
    pub flags: u32,
    /// Pose samples used so far.
    pub poses_used: u32,
    /// The drift of the newest reading of the arm's pose from the controller against control's
    /// own sum of corrections: translation (m) and rotation angle (rad); 0 before any.
    pub arm_drift: [f64; 2],
    /// The real-time thread's own evidence of when it could read this request (CLOCK_MONOTONIC
    /// ns; 0 where unknown), for `servo_report::misses`: it was not listening from
    /// `deaf_from_ns` until `wait_from_ns` (handling what came before, or woken late past the
    /// deadline of its previous wait), then waited from `wait_from_ns` with its own timer
    /// deadline `wait_until_ns`. A request received after `wait_until_ns` was read late by the
    /// host by at least `request_ns - wait_until_ns`: the thread would have woken at its
    /// deadline, as cyclictest measures.
    pub deaf_from_ns: u64,
    pub wait_from_ns: u64,
    pub wait_until_ns: u64,
}

/// What the command channel (`<prefix>/commands`, request-response) can be asked to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandKind {
    /// The system's state, answered in the reply's [`StatusV1`].
    Status = 1,
    /// Restart the vision process (the arm goes on servoing; control holds meanwhile).
    RestartVision = 2,
    /// End ALTER cleanly and stop every process.
    Stop = 3,
    /// Let control's corrections reach the arm.
    Arm = 4,
    /// Make control reply zero corrections.
    Disarm = 5,
}

impl CommandKind {
    pub const ALL: [CommandKind; 5] = [
        Self::Status,
        Self::RestartVision,
        Self::Stop,
        Self::Arm,
        Self::Disarm,
    ];
    /// The word an operator types (`servo restart vision` sends `restart-vision`).
    pub fn word(self) -> &'static str {
        match self {
            Self::Status => "status",
            Self::RestartVision => "restart-vision",
            Self::Stop => "stop",
            Self::Arm => "arm",
            Self::Disarm => "disarm",
        }
    }
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u32 == code)
    }
}

/// Fixed-size text in a payload: UTF-8, cut at a character boundary, NUL-padded.
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("servo::TextV1")]
pub struct TextV1 {
    pub bytes: [u8; 120],
}

impl Default for TextV1 {
    fn default() -> Self {
        Self { bytes: [0; 120] }
    }
}

impl TextV1 {
    pub fn new(s: &str) -> Self {
        let mut t = Self::default();
        let mut n = s.len().min(t.bytes.len());
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        t.bytes[..n].copy_from_slice(&s.as_bytes()[..n]);
        t
    }
    pub fn as_str(&self) -> &str {
        let end = self
            .bytes
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(self.bytes.len());
        core::str::from_utf8(&self.bytes[..end]).unwrap_or("")
    }
}

impl core::fmt::Debug for TextV1 {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

/// A command to the supervisor: what, and who asks (for the audit log).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("servo::CommandV1")]
pub struct CommandV1 {
    /// This invocation of the command, the same in each of its resends: the supervisor carries
    /// out an id once and answers a repeat with its first answer. Never 0 for a command a client
    /// sends; 0 (no id) is carried out every time.
    pub id: u64,
    /// [`CommandKind`] as its code.
    pub kind: u32,
    /// The asking user's uid and process id.
    pub uid: u32,
    pub pid: u32,
    /// Who asks, in words: the tool and its user (`servo restart vision`, `view 127.0.0.1`).
    pub who: TextV1,
}

/// A process the supervisor runs, as the status reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("servo::ProcessStatusV1")]
pub struct ProcessStatusV1 {
    /// 0 when the process is not running.
    pub pid: u32,
    pub restarts: u32,
}

/// The system's state as the supervisor sees it.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("servo::StatusV1")]
pub struct StatusV1 {
    /// Seconds since the run's start.
    pub t_s: f64,
    /// The last ALTER tick seen in telemetry.
    pub tick: u64,
    pub pose_samples: u64,
    pub missed_replies: u64,
    pub rejected_frames: u64,
    /// Control, camera, vision, simulator (pid 0 where there is none).
    pub control: ProcessStatusV1,
    pub camera: ProcessStatusV1,
    pub vision: ProcessStatusV1,
    pub simulator: ProcessStatusV1,
    /// The supervisor's own pid.
    pub supervisor_pid: u32,
    /// 1 while control holds (no fresh pose), 0 otherwise.
    pub holding: u32,
    /// 1 while control is armed (its corrections reach the arm), 0 while disarmed.
    pub armed: u32,
    /// The last second's progress line.
    pub last_second: TextV1,
    /// `servo-bridge` (pid 0 when it is not enabled or down).
    pub bridge: ProcessStatusV1,
}

/// The supervisor's answer to a command.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("servo::CommandReplyV1")]
pub struct CommandReplyV1 {
    /// 1 when the command was carried out, 0 when it was refused.
    pub accepted: u32,
    /// Why it was refused, or what was done.
    pub message: TextV1,
    pub status: StatusV1,
}
