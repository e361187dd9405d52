//! The robot link: which controller the correction stream talks to (`robot`), the serial ALTER
//! link of the VAL II (the port, and the protocol profile), and KUKA RSI over UDP (`[link.rsi]`).
//!
//! The VAL II's interface document is not public: every field of [`AlterProfile`] marked
//! "reconstructed" is a choice made to fit what is documented (see docs/ALTER.md), and a user
//! holding the real manual changes it here, not in code.

use serde::{Deserialize, Serialize};

mod port;
mod robot;

pub use port::Port;
pub use robot::Robot;

use crate::{
    Issue, Validate,
    pose::PoseSpec,
    validate::{positive_f64, range_f64, range_i64},
};

/// Who keeps the 28 ms clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimingMaster {
    /// The controller sends ALT_REQ every tick and the host answers (reconstructed default).
    Controller,
    /// The host streams ALT_DATA on its own clock.
    Host,
}

/// When ALTER begins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlterStart {
    /// As soon as the DDCMP link is up (the ALTER program taken as running).
    LinkUp,
    /// When the host sends a command on the terminal channel.
    TerminalCommand,
}

/// Frame in which corrections are interpreted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlterFrame {
    World,
    Tool,
}

/// What the controller does in a cycle whose reply is late or missing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MissPolicy {
    /// No new increment: cumulative keeps its total, non-cumulative keeps the last correction
    /// (reconstructed default: no snap back).
    Hold,
    /// Non-cumulative corrections fall back to zero (the arm returns to the nominal path);
    /// cumulative ones keep their total, as with `hold`.
    Zero,
}

/// The ALTER protocol profile. Reconstructed: every default here.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlterProfile {
    /// Free text that says where the profile comes from; the default says "reconstructed".
    pub provenance: String,
    /// Line speed, 8N1 (reconstructed: 19200).
    pub baud: u32,
    /// Trajectory cycle, milliseconds (documented: 28).
    pub tick_ms: f64,
    /// The reply must be complete this long before the next tick (reconstructed: 2 ms).
    pub deadline_margin_ms: f64,
    /// Consecutive missed replies that end ALTER (reconstructed: 3).
    pub max_consecutive_misses: u32,
    /// What a missed cycle does to the correction (reconstructed: hold).
    pub miss_policy: MissPolicy,
    /// Translation unit of ALT_DATA, millimetres per count (reconstructed: 0.01).
    pub translation_unit_mm: f64,
    /// Rotation unit of ALT_DATA, degrees per count (reconstructed: 0.01).
    pub rotation_unit_deg: f64,
    /// Per-cycle limits applied by the controller (reconstructed: 2 mm, 0.5 degree).
    pub max_step_mm: f64,
    pub max_step_deg: f64,
    /// Accumulated limits (reconstructed: 50 mm, 10 degrees).
    pub max_total_mm: f64,
    pub max_total_deg: f64,
    /// Cumulative (each correction adds) or not (each replaces the previous).
    pub cumulative: bool,
    pub frame: AlterFrame,
    pub timing_master: TimingMaster,
    pub start: AlterStart,
    /// DDCMP REP timer, seconds (DDCMP retransmits only after seconds).
    pub rep_timeout_s: f64,
    /// DDCMP station address (1 on point-to-point).
    pub address: u8,
    /// STRT / STACK repeat interval while the link starts, milliseconds (reconstructed: 250).
    pub start_retry_ms: f64,
    /// Longest wait before an explicit DDCMP ACK when no data message carries it, milliseconds
    /// (reconstructed: 50, longer than a tick so that acknowledgements ride on the next message).
    pub ack_delay_ms: f64,
    /// The layout of the controller's answer to `WHERE` (reconstructed; pin it with a capture).
    pub where_answer: WhereAnswer,
    /// The VAL TOOL transform in force on the controller (flange to tool point): WHERE prints
    /// the location of the tool point, and that frame is the gripper frame `G` of
    /// `control.hand_eye`. NULL (the identity) by default.
    pub tool: PoseSpec,
}

/// How the answer to `WHERE` is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WhereAnswer {
    /// A header line `X/JT1 Y/JT2 Z/JT3 O/JT4 A/JT5 T/JT6`, a line of X Y Z (mm) O A T
    /// (degrees), a line of the six joint angles (degrees).
    HeaderLocationJoints,
}

impl Default for AlterProfile {
    fn default() -> Self {
        Self {
            provenance:
                "reconstructed: the Unimation interface document is not public; see docs/ALTER.md"
                    .into(),
            baud: 19200,
            tick_ms: 28.0,
            deadline_margin_ms: 2.0,
            max_consecutive_misses: 3,
            miss_policy: MissPolicy::Hold,
            translation_unit_mm: 0.01,
            rotation_unit_deg: 0.01,
            max_step_mm: 2.0,
            max_step_deg: 0.5,
            max_total_mm: 50.0,
            max_total_deg: 10.0,
            cumulative: true,
            frame: AlterFrame::World,
            timing_master: TimingMaster::Controller,
            start: AlterStart::LinkUp,
            rep_timeout_s: 3.0,
            address: 1,
            start_retry_ms: 250.0,
            ack_delay_ms: 50.0,
            where_answer: WhereAnswer::HeaderLocationJoints,
            tool: PoseSpec::default(),
        }
    }
}

impl Validate for AlterProfile {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        range_i64(
            issues,
            &format!("{key}.baud"),
            self.baud as i64,
            300,
            12_000_000,
        );
        range_f64(
            issues,
            &format!("{key}.tick_ms"),
            self.tick_ms,
            0.25,
            1000.0,
            "milliseconds",
        );
        range_f64(
            issues,
            &format!("{key}.deadline_margin_ms"),
            self.deadline_margin_ms,
            0.0,
            self.tick_ms,
            "milliseconds",
        );
        range_i64(
            issues,
            &format!("{key}.max_consecutive_misses"),
            self.max_consecutive_misses as i64,
            1,
            1000,
        );
        for (name, v) in [
            ("translation_unit_mm", self.translation_unit_mm),
            ("rotation_unit_deg", self.rotation_unit_deg),
            ("max_step_mm", self.max_step_mm),
            ("max_step_deg", self.max_step_deg),
            ("max_total_mm", self.max_total_mm),
            ("max_total_deg", self.max_total_deg),
            ("rep_timeout_s", self.rep_timeout_s),
            ("start_retry_ms", self.start_retry_ms),
            ("ack_delay_ms", self.ack_delay_ms),
        ] {
            positive_f64(issues, &format!("{key}.{name}"), v, "");
        }
        self.tool.validate(&format!("{key}.tool"), issues);
    }
}

/// The frame of RSI's Cartesian corrections (the POSCORR object's reference frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RsiFrame {
    /// Translation in base coordinates, rotation applied on the left (world = base here).
    Base,
    /// Translation along the tool's axes, rotation applied on the right.
    Tool,
}

/// KUKA RSI as the host (the "RSI PC side") sees it; used when `link.robot = "kuka-rsi"`.
///
/// The controller's ETHERNET object must send `RIst` and `Delay` (`DEF_RIst`, `DEF_Delay`),
/// receive `RKorr` X Y Z A B C with HOLDON=1, and its RSI context must run
/// `RSI_ON(#ABSOLUTE)`: every reply is the whole correction from the start pose, so a late
/// reply keeps the last correction (HOLDON=1) rather than moving the arm (docs/ROBOTS.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RsiSection {
    /// Where the host listens for the controller's `<Rob>` datagrams, `ADDR:PORT` (the
    /// ETHERNET object's IP_NUMBER and PORT). Port 0 takes a free port: the simulator is told
    /// which (`servo demo` on loopback). Default `127.0.0.1:0`.
    pub listen: String,
    /// The RSI cycle, milliseconds: 4 (IPO_FAST) or 12. It is the control loop's tick.
    pub cycle_ms: u32,
    /// The `Type` of our `<Sen>` replies: the ETHERNET file's SENTYPE (default `ImFree`).
    pub sen_type: String,
    /// The frame of the corrections (`RKorr`): `base` (default) or `tool`.
    pub frame: RsiFrame,
    /// The ETHERNET object's Timeout: late replies in a row that stop RSI (default 100,
    /// 0.4 s at 4 ms). The simulator is started with it.
    pub timeout: u32,
    /// How much IPOC grows per cycle; 0 (default): the cycle in milliseconds, as a KUKA
    /// controller's millisecond stamp does.
    pub ipoc_step: u64,
    /// The controller's own rate limits on each correction component (its limiting objects),
    /// mm/s and degrees/s (default 250 and 25). The simulator applies them; the speeds the
    /// safety layer allows must not exceed them.
    pub max_mm_per_s: f64,
    pub max_deg_per_s: f64,
}

impl Default for RsiSection {
    fn default() -> Self {
        Self {
            listen: "127.0.0.1:0".into(),
            cycle_ms: 4,
            sen_type: "ImFree".into(),
            frame: RsiFrame::Base,
            timeout: 100,
            ipoc_step: 0,
            max_mm_per_s: 250.0,
            max_deg_per_s: 25.0,
        }
    }
}

impl RsiSection {
    /// IPOC's step per cycle (the cycle in ms unless set).
    pub fn ipoc_step(&self) -> u64 {
        if self.ipoc_step == 0 {
            u64::from(self.cycle_ms)
        } else {
            self.ipoc_step
        }
    }
}

impl Validate for RsiSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        if self.listen.parse::<std::net::SocketAddr>().is_err() {
            issues.push(Issue::new(
                format!("{key}.listen"),
                format!(
                    "expected ADDR:PORT (e.g. \"0.0.0.0:49152\", or port 0 for any free port), got {:?}",
                    self.listen
                ),
            ));
        }
        if !matches!(self.cycle_ms, 4 | 12) {
            issues.push(Issue::new(
                format!("{key}.cycle_ms"),
                format!("expected 4 or 12 (the RSI cycles), got {}", self.cycle_ms),
            ));
        }
        let t = &self.sen_type;
        if t.is_empty()
            || t.len() > 64
            || !t
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.')
        {
            issues.push(Issue::new(
                format!("{key}.sen_type"),
                format!(
                    "expected the ETHERNET file's SENTYPE, 1 to 64 characters of [A-Za-z0-9_.-], got {t:?}"
                ),
            ));
        }
        range_i64(
            issues,
            &format!("{key}.timeout"),
            i64::from(self.timeout),
            1,
            10_000,
        );
        if self.ipoc_step > 1_000_000 {
            issues.push(Issue::new(
                format!("{key}.ipoc_step"),
                format!(
                    "expected 0 (the cycle in ms) or a step up to 1000000, got {}",
                    self.ipoc_step
                ),
            ));
        }
        positive_f64(
            issues,
            &format!("{key}.max_mm_per_s"),
            self.max_mm_per_s,
            "mm/s",
        );
        positive_f64(
            issues,
            &format!("{key}.max_deg_per_s"),
            self.max_deg_per_s,
            "degrees/s",
        );
    }
}

/// The correction frame of EGM's pose targets (`EGMActPose \CorrFrame`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EgmFrame {
    /// Absolute poses in base coordinates (world = base here).
    Base,
    /// Absolute poses in the frame of the tool when EGM started (the start pose).
    Tool,
}

/// How EGM is run: position guidance or path correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EgmMode {
    /// Position guidance (`EGMActPose`, `EGMRunPose`): every reply an absolute pose target
    /// (`EgmSensor`), every 4 ms or more.
    Pose,
    /// Path correction (`EGMActMove`, `EGMMoveL`): the robot runs its RAPID path, and every
    /// reply (`EgmSensorPathCorr`, every 48 ms) offsets it, translation only, along the
    /// sensor frame's axes. The loop's rotation corrections are not sent.
    PathCorrection,
}

impl EgmMode {
    /// The name on the command line of egm-sim.
    pub fn name(self) -> &'static str {
        match self {
            Self::Pose => "pose",
            Self::PathCorrection => "path-correction",
        }
    }
}

/// The path correction's cycle (`EGMActMove \SampleRate`), ms.
pub const EGM_PATH_CORRECTION_MS: u32 = 48;

/// ABB EGM as the host (the "sensor") sees it; used when `link.robot = "abb-egm"`.
///
/// The controller's UCdevice must send to `listen`; its RAPID program runs `EGMSetupUC`
/// (`\Pose`, `\CommTimeout`), `EGMActPose` and `EGMRunPose` (docs/ROBOTS.md). Every reply is an
/// absolute pose target: the start pose with the whole correction so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EgmSection {
    /// Where the host listens for the controller's `EgmRobot` datagrams, `ADDR:PORT` (the
    /// UCdevice's Remote Address and Remote Port Number). Port 0 takes a free port: the
    /// simulator is told which (`servo demo` on loopback). Default `127.0.0.1:0`.
    pub listen: String,
    /// `pose` (default: position guidance) or `path-correction`.
    pub mode: EgmMode,
    /// The EGM cycle, milliseconds (`\SampleRate`, a multiple of 4; default 4). It is the
    /// control loop's tick. Path correction runs at 48.
    pub cycle_ms: u32,
    /// The correction frame of the targets: `base` (default) or `tool`.
    pub frame: EgmFrame,
    /// EGMSetupUC's `\CommTimeout`, seconds (default 1): no target for this long stops EGM.
    /// The simulator is started with it.
    pub comm_timeout_s: f64,
    /// EGMActPose's convergence range (`egm_minmax`), mm per axis and degrees (defaults 1.0
    /// and 0.1): within it the controller reports mciConvergenceMet.
    pub convergence_mm: f64,
    pub convergence_deg: f64,
    /// EGMActPose's `\LpFilter`, Hz (default 20; 0: none), for the simulator.
    pub lp_filter_hz: f64,
    /// The controller's limit on the set point's speed (the role of `\MaxSpeedDeviation`),
    /// mm/s and degrees/s (defaults 250 and 25). The simulator applies it; the speeds the
    /// safety layer allows must not exceed it.
    pub max_mm_per_s: f64,
    pub max_deg_per_s: f64,
    /// Path correction, for the simulator: the programmed `EGMMoveL` from the start pose,
    /// mm in base coordinates, and how long it takes, seconds (default: no move, the path
    /// holds the start pose and the corrections do all the tracking). On a real controller
    /// the path is the RAPID program's.
    pub path_move_mm: [f64; 3],
    pub path_duration_s: f64,
}

impl Default for EgmSection {
    fn default() -> Self {
        Self {
            listen: "127.0.0.1:0".into(),
            mode: EgmMode::Pose,
            cycle_ms: 4,
            frame: EgmFrame::Base,
            comm_timeout_s: 1.0,
            convergence_mm: 1.0,
            convergence_deg: 0.1,
            lp_filter_hz: 20.0,
            max_mm_per_s: 250.0,
            max_deg_per_s: 25.0,
            path_move_mm: [0.0; 3],
            path_duration_s: 0.0,
        }
    }
}

impl Validate for EgmSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        if self.listen.parse::<std::net::SocketAddr>().is_err() {
            issues.push(Issue::new(
                format!("{key}.listen"),
                format!(
                    "expected ADDR:PORT (e.g. \"0.0.0.0:6510\", or port 0 for any free port), got {:?}",
                    self.listen
                ),
            ));
        }
        if self.cycle_ms == 0 || !self.cycle_ms.is_multiple_of(4) || self.cycle_ms > 48 {
            issues.push(Issue::new(
                format!("{key}.cycle_ms"),
                format!(
                    "expected a multiple of 4 from 4 to 48 (EGM's \\SampleRate), got {}",
                    self.cycle_ms
                ),
            ));
        }
        if self.mode == EgmMode::PathCorrection && self.cycle_ms != EGM_PATH_CORRECTION_MS {
            issues.push(Issue::new(
                format!("{key}.cycle_ms"),
                format!(
                    "path correction runs at {EGM_PATH_CORRECTION_MS} ms (EGMActMove \\SampleRate:={EGM_PATH_CORRECTION_MS}): set cycle_ms = {EGM_PATH_CORRECTION_MS}, got {}",
                    self.cycle_ms
                ),
            ));
        }
        if self
            .path_move_mm
            .iter()
            .any(|v| !v.is_finite() || v.abs() > 2000.0)
        {
            issues.push(Issue::new(
                format!("{key}.path_move_mm"),
                format!(
                    "expected three distances within ±2000 mm, got {:?}",
                    self.path_move_mm
                ),
            ));
        }
        if !(self.path_duration_s.is_finite() && (0.0..=86_400.0).contains(&self.path_duration_s)) {
            issues.push(Issue::new(
                format!("{key}.path_duration_s"),
                format!("expected 0 to 86400 seconds, got {}", self.path_duration_s),
            ));
        }
        if !(self.comm_timeout_s.is_finite() && (0.01..=3600.0).contains(&self.comm_timeout_s)) {
            issues.push(Issue::new(
                format!("{key}.comm_timeout_s"),
                format!("expected 0.01 to 3600 seconds, got {}", self.comm_timeout_s),
            ));
        }
        if !(self.lp_filter_hz.is_finite() && self.lp_filter_hz >= 0.0) {
            issues.push(Issue::new(
                format!("{key}.lp_filter_hz"),
                format!(
                    "expected 0 (none) or a bandwidth in Hz, got {}",
                    self.lp_filter_hz
                ),
            ));
        }
        for (name, v, unit) in [
            ("convergence_mm", self.convergence_mm, "mm"),
            ("convergence_deg", self.convergence_deg, "degrees"),
            ("max_mm_per_s", self.max_mm_per_s, "mm/s"),
            ("max_deg_per_s", self.max_deg_per_s, "degrees/s"),
        ] {
            positive_f64(issues, &format!("{key}.{name}"), v, unit);
        }
    }
}

/// The link section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkSection {
    /// The controller: `valii` (default), `kuka-rsi` or `abb-egm`. It sets the control loop's
    /// tick: `link.profile.tick_ms` for the VAL II, `link.rsi.cycle_ms` for RSI,
    /// `link.egm.cycle_ms` for EGM.
    pub robot: Robot,
    /// Where the controller is: `"sim"`, its simulator (a `valii-sim` over a pseudo-terminal;
    /// with `robot = "kuka-rsi"` an `rsi-sim`, with `robot = "abb-egm"` an `egm-sim`, over UDP
    /// loopback, started by the supervisor); a serial device path, the VAL II's line; `"udp"`,
    /// a real RSI or EGM controller sending to `link.rsi.listen` / `link.egm.listen`.
    pub port: Port,
    pub profile: AlterProfile,
    /// Record every byte of the line, both ways, into this pcapng file (a relative path is in
    /// the run's folder), as `servo link --dump` does; none by default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dump: Option<String>,
    /// While ALTER runs, read the arm's pose with WHERE this often, seconds, in the gaps
    /// between replies (0: only the start pose, when the profile starts by a terminal command).
    /// With RSI the pose comes in every request (`RIst`): it is taken as a reading this often.
    pub where_period_s: f64,
    /// KUKA RSI, when `robot = "kuka-rsi"`.
    pub rsi: RsiSection,
    /// ABB EGM, when `robot = "abb-egm"`.
    pub egm: EgmSection,
}

impl Default for LinkSection {
    fn default() -> Self {
        Self {
            robot: Robot::Valii,
            port: Port::Simulator,
            profile: AlterProfile::default(),
            dump: None,
            where_period_s: 1.0,
            rsi: RsiSection::default(),
            egm: EgmSection::default(),
        }
    }
}

impl LinkSection {
    /// The control loop's tick, milliseconds: the backend's cycle.
    pub fn tick_ms(&self) -> f64 {
        match self.robot {
            Robot::Valii => self.profile.tick_ms,
            Robot::KukaRsi => f64::from(self.rsi.cycle_ms),
            Robot::AbbEgm => f64::from(self.egm.cycle_ms),
        }
    }

    /// How long the line may stay silent once ALTER (or RSI, EGM) began before the link counts
    /// as lost, nanoseconds. RSI and EGM have no protocol recovery of their own: twice their
    /// timeout (RSI's `timeout` cycles, EGM's comm timeout) and a second; the VAL II's link
    /// recovers by itself: twice its REP timeout and a second, at least ten ticks.
    pub fn silence_limit_ns(&self) -> u64 {
        let tick_ms = self.tick_ms();
        match self.robot {
            Robot::KukaRsi => {
                ((2.0 * f64::from(self.rsi.timeout) * tick_ms * 1e-3 + 1.0) * 1e9) as u64
            }
            Robot::AbbEgm => ((2.0 * self.egm.comm_timeout_s + 1.0) * 1e9) as u64,
            Robot::Valii => {
                ((2.0 * self.profile.rep_timeout_s + 1.0) * 1e9).max(10.0 * tick_ms * 1e6) as u64
            }
        }
    }

    /// The controller keeps nothing of a reply it missed, so the host's model takes it back:
    /// RSI (absolute corrections with HOLDON=1 keep the last one), and the VAL II when a missed
    /// tick holds or corrections are cumulative. (EGM never reports a late target: it uses it a
    /// cycle later, so this never comes into play there.)
    pub fn missed_reply_is_dropped(&self) -> bool {
        self.robot == Robot::KukaRsi
            || self.profile.miss_policy == MissPolicy::Hold
            || self.profile.cumulative
    }
}

impl Validate for LinkSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        match (&self.port, self.robot.is_udp()) {
            (Port::Serial(p), true) => issues.push(Issue::new(
                format!("{key}.port"),
                format!(
                    "{} is reached over UDP (link.{}.listen), not a serial device ({}): expected \"sim\" or \"udp\"",
                    self.robot.label(),
                    self.robot.protocol(),
                    p.display()
                ),
            )),
            (Port::Udp, false) => issues.push(Issue::new(
                format!("{key}.port"),
                "the VAL II is reached over a serial line: expected \"sim\" or a serial device path, got \"udp\"",
            )),
            _ => {}
        }
        self.profile.validate(&format!("{key}.profile"), issues);
        self.rsi.validate(&format!("{key}.rsi"), issues);
        self.egm.validate(&format!("{key}.egm"), issues);
        if !(self.where_period_s == 0.0 || (0.1..=3600.0).contains(&self.where_period_s)) {
            issues.push(Issue::new(
                format!("{key}.where_period_s"),
                format!(
                    "expected 0 (off) or 0.1 to 3600 seconds, got {}",
                    self.where_period_s
                ),
            ));
        }
    }
}
