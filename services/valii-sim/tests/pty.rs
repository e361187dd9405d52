//! The host driver against the `valii-sim` binary over a real pseudo-terminal: start-up,
//! corrections applied (read back with WHERE), late replies, misses at 9600 baud, ALTER ended
//! by either side, a link restart, corrupted bytes. Every wait is on a condition with a generous
//! timeout; each test takes a second or two.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

use servo_config::SystemConfig;
use servo_config::link::AlterProfile;
use servo_link::{Correction, DriverCounters, Event, HostDriver, monotonic_ns};

const S: u64 = 1_000_000_000;
const MS: u64 = 1_000_000;
/// Generous: CI is a small noisy 2-core box.
const TIMEOUT: u64 = 20 * S;

struct Sim {
    child: Child,
    path: String,
    _serial: std::sync::MutexGuard<'static, ()>,
}

/// One simulator at a time: the tests measure timing on a 2-core machine.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

impl Sim {
    fn spawn(extra: &[&str]) -> Self {
        let serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let mut child = Command::new(env!("CARGO_BIN_EXE_valii-sim"))
            .args(["--pty", "--no-ipc", "--no-rt"])
            // The reconstructed line speed unless the test says otherwise (the installation's
            // configuration may choose another).
            .args(if extra.contains(&"--baud") {
                &[][..]
            } else {
                &["--baud", "19200"][..]
            })
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn valii-sim");
        let mut line = String::new();
        BufReader::new(child.stdout.as_mut().unwrap())
            .read_line(&mut line)
            .unwrap();
        let path = line
            .strip_prefix("pty ")
            .expect("first line is `pty <path>`")
            .trim()
            .to_string();
        Self {
            child,
            path,
            _serial: serial,
        }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        // SIGTERM: the simulator ends ALTER and prints its report, shown with the test's output.
        // SAFETY: plain kill(2) on our own child.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let mut rest = String::new();
        if let Some(out) = self.child.stdout.as_mut() {
            let _ = std::io::Read::read_to_string(out, &mut rest);
        }
        eprintln!("valii-sim: {rest}");
        let _ = self.child.wait();
    }
}

/// The host's profile: the installation's, at the reconstructed 19200 baud.
fn profile(edit: impl FnOnce(&mut AlterProfile)) -> AlterProfile {
    let mut p = SystemConfig::embedded().link.profile;
    p.baud = 19200;
    edit(&mut p);
    p
}

struct Host {
    d: HostDriver,
    events: Vec<Event>,
    text: String,
}

impl Host {
    fn open(sim: &Sim, p: &AlterProfile) -> Self {
        Self {
            d: HostDriver::open(&sim.path, p).expect("open driver"),
            events: vec![],
            text: String::new(),
        }
    }

    /// Runs until `done` holds (panics after TIMEOUT); answers each request with
    /// `answer(n, tick)` after `delay_ns`, where n counts requests from 0.
    fn run_until(
        &mut self,
        delay_ns: u64,
        mut answer: impl FnMut(u64, u16) -> Option<Correction>,
        mut done: impl FnMut(&Host) -> bool,
    ) {
        let start = monotonic_ns();
        let mut n = 0;
        while !done(self) {
            assert!(
                monotonic_ns() - start < TIMEOUT,
                "timed out; events {:?} counters {:?}",
                self.events.last(),
                self.d.counters()
            );
            let e = self.d.poll(monotonic_ns() + 50 * MS).unwrap();
            match e {
                Event::Idle => continue,
                Event::Terminal => {
                    let mut b = [0u8; 4096];
                    let k = self.d.read_terminal(&mut b);
                    self.text.push_str(&String::from_utf8_lossy(&b[..k]));
                }
                Event::Request {
                    tick, received_ns, ..
                } => {
                    if delay_ns > 0 {
                        // A slow host: keep the link serviced until the reply is due.
                        while monotonic_ns() < received_ns + delay_ns {
                            match self.d.poll(received_ns + delay_ns).unwrap() {
                                Event::Idle => {}
                                other => self.events.push(other),
                            }
                        }
                    }
                    if let Some(c) = answer(n, tick) {
                        self.d.reply(tick, &c).unwrap();
                    }
                    n += 1;
                }
                _ => {}
            }
            self.events.push(e);
        }
    }

    fn counters(&self) -> DriverCounters {
        self.d.counters()
    }

    fn ended(&self, code: u16) -> bool {
        self.events.contains(&Event::AlterEnded { code })
    }

    fn requests(&self) -> usize {
        self.events
            .iter()
            .filter(|e| matches!(e, Event::Request { .. }))
            .count()
    }

    /// The X Y Z O A T values of the last WHERE answer.
    fn last_where(&self) -> Option<Vec<f64>> {
        let i = self.text.rfind("X/JT1 Y/JT2 Z/JT3 O/JT4 A/JT5 T/JT6\r\n")?;
        let rest = &self.text[i..];
        let mut lines = rest.split("\r\n");
        lines.next();
        let v: Vec<f64> = lines
            .next()?
            .split_whitespace()
            .filter_map(|x| x.parse().ok())
            .collect();
        // The joint line must be complete too.
        lines.next().filter(|l| l.split_whitespace().count() == 6)?;
        (v.len() == 6).then_some(v)
    }
}

#[test]
fn start_up_and_corrections_read_back_with_where() {
    let sim = Sim::spawn(&["--max-misses", "1000"]);
    let p = profile(|_| {});
    let mut h = Host::open(&sim, &p);
    h.run_until(
        0,
        |_, _| Some(Correction::ZERO),
        |h| h.events.contains(&Event::LinkUp),
    );
    h.d.send_terminal(b"WHERE\r").unwrap();
    h.run_until(
        0,
        |_, _| Some(Correction::ZERO),
        |h| h.last_where().is_some(),
    );
    let before = h.last_where().unwrap();
    // 40 corrections of 0.5 mm in x, then zeros.
    h.run_until(
        0,
        |n, _| {
            Some(Correction::from_mm_deg([
                if n < 40 { 0.5 } else { 0.0 },
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            ]))
        },
        |h| h.requests() > 60,
    );
    h.d.end_alter().unwrap();
    h.run_until(0, |_, _| Some(Correction::ZERO), |h| h.ended(0));
    h.text.clear();
    h.d.send_terminal(b"WHERE\r").unwrap();
    h.run_until(0, |_, _| None, |h| h.last_where().is_some());
    let after = h.last_where().unwrap();
    let dx = after[0] - before[0];
    let missed = h.counters().missed_reported;
    // Every applied correction moved the arm 0.5 mm; a missed cycle (possible on a loaded
    // machine) applies none.
    assert!((dx / 0.5 - (dx / 0.5).round()).abs() < 0.01, "dx {dx}");
    assert!(
        dx <= 20.001 && dx >= 20.0 - 0.5 * missed as f64 - 0.001,
        "dx {dx} missed {missed}"
    );
    assert!((after[1] - before[1]).abs() < 0.01 && (after[2] - before[2]).abs() < 0.01);
    assert_eq!(h.counters().crc_errors, 0);
}

#[test]
fn non_cumulative_correction_replaces() {
    let sim = Sim::spawn(&["--cumulative", "false", "--max-misses", "1000"]);
    let mut h = Host::open(&sim, &profile(|p| p.cumulative = false));
    h.run_until(0, |_, _| Some(Correction::ZERO), |h| h.requests() > 3);
    h.d.send_terminal(b"WHERE\r").unwrap();
    h.run_until(
        0,
        |_, _| Some(Correction::ZERO),
        |h| h.last_where().is_some(),
    );
    let before = h.last_where().unwrap();
    let c = Correction::from_mm_deg([1.5, -1.0, 0.5, 0.0, 0.0, 0.0]);
    h.run_until(0, |_, _| Some(c), |h| h.requests() > 30);
    h.text.clear();
    h.d.send_terminal(b"WHERE\r").unwrap();
    h.run_until(0, |_, _| Some(c), |h| h.last_where().is_some());
    let after = h.last_where().unwrap();
    for (i, want) in [1.5, -1.0, 0.5].iter().enumerate() {
        assert!(
            (after[i] - before[i] - want).abs() < 0.01,
            "axis {i}: {} vs {}",
            after[i] - before[i],
            want
        );
    }
}

#[test]
fn late_replies_are_discarded_and_end_alter() {
    let sim = Sim::spawn(&[]);
    let mut h = Host::open(&sim, &profile(|_| {}));
    // At 19200 baud a reply begun 10 ms after the request arrives completes after the deadline.
    h.run_until(
        10 * MS,
        |_, _| Some(Correction::from_mm_deg([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])),
        |h| h.ended(1),
    );
    let c = h.counters();
    assert!(c.late_replies >= 3, "{c:?}");
    assert!(c.missed_reported >= 2, "{c:?}");
}

#[test]
fn at_9600_baud_every_tick_misses() {
    let sim = Sim::spawn(&["--baud", "9600"]);
    let mut h = Host::open(&sim, &profile(|p| p.baud = 9600));
    h.run_until(0, |_, _| Some(Correction::ZERO), |h| h.ended(1));
    assert!(h.counters().missed_reported >= 2);
}

#[test]
fn controller_ends_alter() {
    let sim = Sim::spawn(&["--duration-s", "1.0", "--max-misses", "1000"]);
    let mut h = Host::open(&sim, &profile(|_| {}));
    h.run_until(0, |_, _| Some(Correction::ZERO), |h| h.ended(0));
    assert!(h.requests() > 10);
}

#[test]
fn host_ends_alter_and_restarts_it_from_the_terminal() {
    let sim = Sim::spawn(&["--max-misses", "1000"]);
    let mut h = Host::open(&sim, &profile(|_| {}));
    h.run_until(0, |_, _| Some(Correction::ZERO), |h| h.requests() > 5);
    h.d.end_alter().unwrap();
    h.run_until(0, |_, _| Some(Correction::ZERO), |h| h.ended(0));
    let n = h.requests();
    h.d.send_terminal(b"ALTER\r").unwrap();
    h.run_until(0, |_, _| Some(Correction::ZERO), |h| h.requests() > n + 5);
}

#[test]
fn link_restart() {
    let sim = Sim::spawn(&["--restart-at", "10", "--max-misses", "1000"]);
    let mut h = Host::open(&sim, &profile(|_| {}));
    h.run_until(
        0,
        |_, _| Some(Correction::ZERO),
        |h| {
            let r = h.events.iter().position(|e| *e == Event::LinkRestarted);
            r.is_some_and(|r| {
                h.events[r..]
                    .iter()
                    .filter(|e| matches!(e, Event::Request { .. }))
                    .count()
                    > 5
            })
        },
    );
    assert!(h.ended(4), "ALT_ERR 4 after the restart: {:?}", h.events);
    assert_eq!(h.counters().link_restarts, 1);
}

#[test]
fn corrupted_bytes_are_survived() {
    let sim = Sim::spawn(&["--corrupt", "0.003", "--max-misses", "1000"]);
    let mut h = Host::open(&sim, &profile(|_| {}));
    h.run_until(
        0,
        |_, _| Some(Correction::ZERO),
        |h| h.counters().crc_errors > 0 && h.requests() > 100,
    );
    assert!(
        !h.events
            .iter()
            .any(|e| matches!(e, Event::AlterEnded { .. }))
    );
}
