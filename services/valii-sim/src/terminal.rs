//! The terminal channel: the command line the host types (`WHERE`, `STATUS`, `ALTER` or
//! `ALTON`, `ALTOFF`, `HELP`), the replies formatted without allocating, and the output queue
//! sent in the line's idle time (while ALTER is on, only what is on the wire before the next
//! tick's request: terminal output never delays ALTER).
//!
//! It reads the facts a reply needs and says what a command asks for ([`Effect`]); it never
//! starts or ends ALTER itself and never moves the arm. Runs in the simulator's tick: no
//! allocation after [`Terminal::new`], no blocking, no panic (what does not fit is cut).

use servo_arm::Arm;
use servo_kinematics as kinematics;
use servo_link::Ddcmp;
use servo_link::alter;

use crate::alter_state::AlterPhase;
use crate::wire::WireTx;

/// The command line's length; a full line without an end is forgotten.
const LINE: usize = 256;
/// A reply's text (a terminal message's payload after its channel byte).
const REPLY: usize = 2047;
/// Terminal output the queue holds; what does not fit is cut.
const QUEUE: usize = 8192;

/// What a command asks of ALTER.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Effect {
    None,
    /// `ALTER` while ALTER is not on: start it at the next tick.
    Start,
    /// `ALTOFF`: end it cleanly.
    Stop,
}

/// What the replies report, as it is when the command runs.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Facts<'a> {
    pub arm: &'a Arm,
    pub phase: AlterPhase,
    pub tick_no: u16,
    pub requests: u64,
    pub applied: u64,
    pub missed: u64,
    pub late: u64,
    pub clipped: u64,
    pub consecutive: u16,
    pub link_restarts: u64,
    pub crc_errors: u64,
}

/// One command line, taken off the line buffer.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Line {
    bytes: [u8; LINE],
    len: usize,
}

impl Line {
    /// The command's text, trimmed (empty when it is not UTF-8).
    pub(crate) fn text(&self) -> &str {
        core::str::from_utf8(&self.bytes[..self.len])
            .unwrap_or("")
            .trim()
    }
}

/// The terminal channel's buffers.
#[derive(Debug)]
pub(crate) struct Terminal {
    line: [u8; LINE],
    line_len: usize,
    reply: Box<[u8]>,
    reply_len: usize,
    /// Terminal output waiting for room on the line between ALTER messages.
    queue: Box<[u8]>,
    queue_len: usize,
    /// When the terminal line received last is complete on the wire, with the wire model: the
    /// controller runs a command once its last byte is in, not when the host wrote it.
    due: Option<u64>,
}

impl Terminal {
    pub(crate) fn new() -> Self {
        Self {
            line: [0; LINE],
            line_len: 0,
            reply: vec![0u8; REPLY].into_boxed_slice(),
            reply_len: 0,
            queue: vec![0u8; QUEUE].into_boxed_slice(),
            queue_len: 0,
            due: None,
        }
    }

    /// Terminal text from the host (what does not fit on the line is cut).
    pub(crate) fn push_text(&mut self, text: &[u8]) {
        for &c in text {
            if self.line_len < LINE {
                self.line[self.line_len] = c;
                self.line_len += 1;
            }
        }
    }

    /// Terminal text arrived completely at `t`, the read being at `read_now`: true when its
    /// commands are to run now; otherwise they are due at `t` (still on the wire, the arrival
    /// modelled ahead of the read).
    pub(crate) fn arrived(&mut self, t: u64, read_now: u64) -> bool {
        if t > read_now {
            self.due = Some(t);
            return false;
        }
        true
    }

    /// When commands still on the wire are in, if any are.
    pub(crate) fn due(&self) -> Option<u64> {
        self.due
    }

    /// The time the commands on the wire came in, once it is `now` or earlier.
    pub(crate) fn take_due(&mut self, now: u64) -> Option<u64> {
        let due = self.due.filter(|&d| d <= now)?;
        self.due = None;
        Some(due)
    }

    /// The next complete command line; none when no line is complete (a full line without an
    /// end is then forgotten).
    pub(crate) fn next_line(&mut self) -> Option<Line> {
        let Some(end) = self.line[..self.line_len]
            .iter()
            .position(|&c| c == b'\r' || c == b'\n')
        else {
            if self.line_len == LINE {
                self.line_len = 0;
            }
            return None;
        };
        let mut cmd = Line {
            bytes: [0; LINE],
            len: end.min(LINE),
        };
        cmd.bytes[..cmd.len].copy_from_slice(&self.line[..cmd.len]);
        self.line.copy_within(end + 1..self.line_len, 0);
        self.line_len -= end + 1;
        Some(cmd)
    }

    /// Formats the reply to `text` (queued by [`Terminal::queue_reply`]) and says what it asks.
    pub(crate) fn command(&mut self, text: &str, f: &Facts<'_>) -> Effect {
        let mut w = Writer {
            buf: &mut self.reply,
            len: 0,
        };
        let word = text.split_whitespace().next().unwrap_or("");
        let mut effect = Effect::None;
        if word.eq_ignore_ascii_case("WHERE") {
            let m = f.arm.measured();
            let p = m.translation.vector * 1000.0;
            let oat = kinematics::oat_deg(&m.rotation);
            let q = f.arm.joints().map(f64::to_degrees);
            w.put("X/JT1 Y/JT2 Z/JT3 O/JT4 A/JT5 T/JT6\r\n");
            w.num6(&[p.x, p.y, p.z, oat[0], oat[1], oat[2]]);
            w.num6(&q);
        } else if word.eq_ignore_ascii_case("STATUS") {
            let (acc_p, acc_r) = f.arm.accumulated();
            w.put("ALTER ");
            match f.phase {
                AlterPhase::Off => w.put("OFF"),
                AlterPhase::On => w.put("ON"),
                AlterPhase::Ended { code } => {
                    w.put("ENDED code=");
                    w.int(code as i64);
                }
            }
            w.put(" tick=");
            w.int(f.tick_no as i64);
            for (k, v) in [
                (" requests=", f.requests),
                (" applied=", f.applied),
                (" missed=", f.missed),
                (" late=", f.late),
                (" clipped=", f.clipped),
                (" consecutive=", f.consecutive as u64),
                (" restarts=", f.link_restarts),
                (" crc_errors=", f.crc_errors),
            ] {
                w.put(k);
                w.int(v as i64);
            }
            w.put(" acc_mm=");
            w.fixed(acc_p.norm() * 1000.0);
            w.put(" acc_deg=");
            w.fixed(acc_r.to_degrees());
            w.put("\r\n");
        } else if word.eq_ignore_ascii_case("ALTER") || word.eq_ignore_ascii_case("ALTON") {
            if f.phase == AlterPhase::On {
                w.put("ALTER already on\r\n");
            } else {
                effect = Effect::Start;
                w.put("ALTER starting\r\n");
            }
        } else if word.eq_ignore_ascii_case("ALTOFF") {
            effect = Effect::Stop;
            w.put("ALTER off\r\n");
        } else if word.eq_ignore_ascii_case("HELP") {
            w.put("WHERE STATUS ALTER ALTOFF HELP\r\n");
        } else {
            w.put("*Unknown command*\r\n");
        }
        self.reply_len = w.len;
        effect
    }

    /// Queues the reply formatted last (what does not fit in the queue is cut).
    pub(crate) fn queue_reply(&mut self) {
        let n = self.reply_len.min(QUEUE - self.queue_len);
        self.queue[self.queue_len..self.queue_len + n].copy_from_slice(&self.reply[..n]);
        self.queue_len += n;
        self.reply_len = 0;
    }

    /// Text queued and not yet sent.
    pub(crate) fn backlog(&self) -> usize {
        self.queue_len
    }

    /// Sends queued text at `now` while the link runs: with `gap_end` (ALTER on, wire model)
    /// only what is on the wire by then (one byte every `byte_ns`), else up to 500 bytes a
    /// message.
    pub(crate) fn flush(
        &mut self,
        now: u64,
        gap_end: Option<u64>,
        byte_ns: u64,
        link: &mut Ddcmp,
        tx: &mut WireTx,
    ) {
        while self.queue_len > 0 && link.is_running() {
            let free = tx.free_at().max(now);
            let room = match gap_end {
                Some(next_tick) => {
                    let bytes = next_tick.saturating_sub(free) / byte_ns.max(1);
                    (bytes as usize).saturating_sub(servo_link::frame::DATA_OVERHEAD + 2)
                }
                None => 500,
            };
            if room < 8 {
                return;
            }
            let n = self.queue_len.min(room).min(500);
            let mut chunk = [0u8; 512];
            chunk[0] = alter::CHANNEL_TERMINAL;
            chunk[1..1 + n].copy_from_slice(&self.queue[..n]);
            if link.send_data(free, &chunk[..1 + n], tx).is_err() {
                // The window is full (or the link down): the text waits for the next call.
                return;
            }
            self.queue.copy_within(n..self.queue_len, 0);
            self.queue_len -= n;
        }
    }
}

/// Formats text into a fixed buffer without allocating (what does not fit is cut).
struct Writer<'a> {
    buf: &'a mut [u8],
    len: usize,
}

impl Writer<'_> {
    fn put(&mut self, s: &str) {
        let n = s.len().min(self.buf.len() - self.len);
        self.buf[self.len..self.len + n].copy_from_slice(&s.as_bytes()[..n]);
        self.len += n;
    }
    fn int(&mut self, v: i64) {
        let mut tmp = [0u8; 24];
        let mut i = tmp.len();
        let neg = v < 0;
        let mut u = v.unsigned_abs();
        loop {
            i -= 1;
            tmp[i] = b'0' + (u % 10) as u8;
            u /= 10;
            if u == 0 {
                break;
            }
        }
        if neg {
            i -= 1;
            tmp[i] = b'-';
        }
        self.put(core::str::from_utf8(&tmp[i..]).unwrap_or("?"));
    }
    /// Three decimals.
    fn fixed(&mut self, v: f64) {
        if !v.is_finite() {
            self.put("nan");
            return;
        }
        let m = (v * 1000.0).round() as i64;
        if m < 0 {
            self.put("-");
        }
        let a = m.unsigned_abs();
        self.int((a / 1000) as i64);
        self.put(".");
        let frac = a % 1000;
        if frac < 100 {
            self.put("0");
        }
        if frac < 10 {
            self.put("0");
        }
        self.int(frac as i64);
    }
    fn num6(&mut self, v: &[f64; 6]) {
        for (i, x) in v.iter().enumerate() {
            if i > 0 {
                self.put(" ");
            }
            self.fixed(*x);
        }
        self.put("\r\n");
    }
}
