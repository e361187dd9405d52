//! The VAL II's ALTER link as the real-time loop sees it ([`ValiiLink`], an [`AlterLink`] over
//! servo-link's [`HostDriver`] on the serial port or the simulator's pseudo-terminal), the start
//! pose read with `WHERE` before ALTER ([`read_start_pose`]), and the driver's counters in
//! `control-summary.json`'s terms. Beside [`crate::rsi_link`] and [`crate::egm_link`].
//!
//! The [`AlterLink`] methods run on the real-time thread every tick: they never allocate (the
//! terminal buffer is made in [`ValiiLink::new`]), never block past the deadline they are given
//! and never panic. [`read_start_pose`] runs before ALTER and may allocate and wait.

use std::time::Duration;

use anyhow::bail;
use servo_geometry::Transform;
use servo_link::{Event, alter::STATUS_PREV_MISSED, driver::HostDriver};
use servo_messages::LinkCountersV1;
use servo_rt::monotonic_ns;

use crate::WorldCorrection;
use crate::alter_wire::{AlterWire, StepBounds};
use crate::rt_loop::{AlterLink, ArmAnswer, LinkInput};

/// The VAL II's host driver, seen by the RT loop.
pub struct ValiiLink {
    driver: HostDriver,
    /// Terminal text received since the last WHERE was asked (fixed, made before the loop).
    term: Box<[u8]>,
    term_len: usize,
    where_answer: servo_config::link::WhereAnswer,
    /// The profile's frame and mode, and the controller's commanded set point.
    wire: AlterWire,
    /// The per-tick limits and the change limit (what is sent never rounds past them).
    bounds: StepBounds,
}

impl std::fmt::Debug for ValiiLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ValiiLink")
            .field("term_len", &self.term_len)
            .finish_non_exhaustive()
    }
}

impl ValiiLink {
    /// The link from its opened driver, the configuration's profile and limits, and the arm's
    /// start pose (the commanded set point starts there). Before the loop: allocates.
    pub fn new(driver: HostDriver, cfg: &servo_config::SystemConfig, start: &Transform) -> Self {
        let (profile, s) = (&cfg.link.profile, &cfg.safety);
        let bounds = StepBounds {
            max_step_m: profile.max_step_mm.min(s.max_step_mm) * 1e-3,
            max_step_rad: profile.max_step_deg.min(s.max_step_deg).to_radians(),
            max_change_m: s.max_step_change_mm * 1e-3,
            max_change_rad: s.max_step_change_deg.to_radians(),
        };
        Self {
            driver,
            term: vec![0u8; 2048].into_boxed_slice(),
            term_len: 0,
            where_answer: profile.where_answer,
            wire: AlterWire::new(profile, start),
            bounds,
        }
    }

    /// Sends the terminal command `ALTER` (a profile that starts ALTER by terminal command, once
    /// WHERE was read). False when the line refused it.
    pub fn send_alter_command(&mut self) -> bool {
        self.driver.send_terminal(b"ALTER\r").is_ok()
    }

    /// The driver's counters, as `control-summary.json` has them.
    pub fn host_counters(&self) -> servo_report::HostLinkCounters {
        host_link_counters(&self.driver.counters())
    }

    /// Moves the driver's terminal text into `term`; when full, the older half goes. True when
    /// any came.
    fn drain_terminal(&mut self) -> bool {
        let mut any = false;
        loop {
            if self.term_len == self.term.len() {
                let half = self.term.len() / 2;
                self.term.copy_within(half.., 0);
                self.term_len -= half;
            }
            let n = self.driver.read_terminal(&mut self.term[self.term_len..]);
            if n == 0 {
                return any;
            }
            any = true;
            self.term_len += n;
        }
    }
}

impl AlterLink for ValiiLink {
    fn poll(&mut self, deadline_ns: u64) -> LinkInput {
        match self.driver.poll(deadline_ns) {
            Ok(Event::Request {
                tick,
                status,
                received_ns,
                ..
            }) => LinkInput::Request {
                tick,
                received_ns,
                late: status & STATUS_PREV_MISSED != 0,
            },
            Ok(Event::AlterEnded { code }) => LinkInput::AlterEnded { code },
            Ok(Event::LinkRestarted) => LinkInput::LinkLost,
            Ok(Event::Idle) => LinkInput::Idle,
            Ok(_) => LinkInput::Other,
            Err(_) => LinkInput::LinkLost,
        }
    }

    fn reply(&mut self, tick: u16, c: &WorldCorrection) -> Option<WorldCorrection> {
        let counts = self.wire.counts_within(c, &self.bounds)?;
        let q = self.driver.reply_counts(tick, &counts).ok()?;
        Some(self.wire.sent(&q.counts))
    }

    fn ask_arm_pose(&mut self) -> bool {
        self.term_len = 0;
        self.driver.send_terminal(crate::arm_pose::COMMAND).is_ok()
    }

    fn arm_answer(&mut self) -> Option<ArmAnswer> {
        // Parsed only when text came: most ticks bring none.
        if !self.drain_terminal() {
            return None;
        }
        let r = servo_link::where_answer::parse(&self.term[..self.term_len], self.where_answer)?;
        self.term_len = 0;
        Some(ArmAnswer::Where(r))
    }

    fn last_missed(&mut self) {
        self.wire.last_missed();
    }

    fn counters(&self) -> LinkCountersV1 {
        host_link_counters(&self.driver.counters()).live(0)
    }

    fn end_alter(&mut self) {
        let _ = self.driver.end_alter();
        // Give the line the time to carry ALT_OFF out before the port closes.
        let until = monotonic_ns() + 100_000_000;
        while monotonic_ns() < until {
            if self.driver.poll(until).is_err() {
                break;
            }
        }
    }
}

/// With `link.profile.start = "terminal-command"`: waits for the link, asks `WHERE` on the
/// terminal channel and turns the joint angles of the answer into the gripper's pose with the
/// PUMA 560's forward kinematics. Before ALTER starts, so it may allocate and wait.
pub fn read_start_pose(
    driver: &mut HostDriver,
    profile: &servo_config::link::AlterProfile,
    within: Duration,
) -> anyhow::Result<(Transform, u64)> {
    let until = monotonic_ns() + within.as_nanos() as u64;
    let mut asked = false;
    let mut asked_ns = 0;
    let mut text: Vec<u8> = Vec::with_capacity(1024);
    let mut chunk = [0u8; 256];
    while monotonic_ns() < until {
        let event = driver
            .poll((monotonic_ns() + 20_000_000).min(until))
            .map_err(|e| anyhow::anyhow!("the link, waiting for the answer to WHERE: {e}"))?;
        let up =
            matches!(event, Event::LinkUp) || driver.state().link == servo_link::LinkState::Running;
        if up && !asked {
            driver
                .send_terminal(b"WHERE\r")
                .map_err(|e| anyhow::anyhow!("sending WHERE: {e}"))?;
            asked = true;
            asked_ns = monotonic_ns();
        }
        loop {
            let n = driver.read_terminal(&mut chunk);
            if n == 0 {
                break;
            }
            text.extend_from_slice(&chunk[..n]);
        }
        if let Some(r) = servo_link::where_answer::parse(&text, profile.where_answer) {
            let q = r.joints_deg.map(f64::to_radians);
            let tool = servo_geometry::transform_deg(
                profile.tool.translation_m,
                profile.tool.rotation_deg,
            );
            let pose = servo_kinematics::fk(&q) * tool;
            if !crate::arm_pose::location_matches(&r.location, &pose) {
                let p = pose.translation.vector * 1e3;
                bail!(
                    "the VAL TOOL in force is not link.profile.tool ({:?}): WHERE printed X Y Z = {:.1} {:.1} {:.1} mm, but the forward kinematics of its joints {:?} degrees times that TOOL give {:.1} {:.1} {:.1} mm. Set link.profile.tool to the TOOL the VAL program uses (and control.hand_eye to that frame), ALTER not started",
                    profile.tool,
                    r.location[0],
                    r.location[1],
                    r.location[2],
                    r.joints_deg,
                    p.x,
                    p.y,
                    p.z
                );
            }
            eprintln!(
                "servo-control: the arm's start pose from WHERE: joints {:?} degrees",
                r.joints_deg
            );
            return Ok((pose, asked_ns));
        }
    }
    bail!(
        "no answer to WHERE within {:.0} s ({}; received {:?}): the start pose is unknown, ALTER not started",
        within.as_secs_f64(),
        if asked {
            "asked"
        } else {
            "the link never came up"
        },
        String::from_utf8_lossy(&text)
    )
}

/// The VAL II host driver's counters, as `control-summary.json` has them.
pub fn host_link_counters(link: &servo_link::DriverCounters) -> servo_report::HostLinkCounters {
    servo_report::HostLinkCounters {
        requests: link.requests,
        replies: link.replies,
        late_replies: link.late_replies,
        missed_reported: link.missed_reported,
        clipped_reported: link.clipped_reported,
        saturated: link.saturated,
        naks_sent: link.naks_sent,
        naks_received: link.naks_received,
        crc_errors: link.crc_errors,
        resyncs: link.resyncs,
        link_restarts: link.link_restarts,
        alter_ends: link.alter_ends,
        protocol_errors: link.protocol_errors,
        terminal_dropped: link.terminal_dropped,
        events_dropped: link.events_dropped,
        retransmits: link.link.retransmits,
        reps_sent: link.link.reps_sent,
        duplicates: link.link.duplicates,
        out_of_sequence: link.link.out_of_sequence,
        acks_sent: link.link.acks_sent,
        data_sent: link.link.data_sent,
        data_received: link.link.data_received,
    }
}
