//! An RSI host of the test's own (servo-rsi's UDP driver and a few lines of loop) against the
//! `rsi-sim` binary at 4 ms over loopback: the IPOC echo, the pose moved by the corrections
//! within the rate limit, replies skipped for fewer cycles than the Timeout counted late and
//! recovered from, HOLDON, and Timeout skipped cycles stopping the simulator with a non-zero
//! exit.
//!
//! No sleeps: every wait is for a condition (a request, a value in it, the process' exit) with
//! a generous deadline. On a small noisy machine replies of ours may be late now and then, so
//! the checks are on what the deliberate faults cause, never on exact global counts of on-time
//! replies.

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use rsi_sim::{End, SimSummary};
use servo_rsi::{HostConfig, Request, RsiCycle, UdpHost};

const START: [f64; 6] = [500.0, 0.0, 800.0, 0.0, 0.0, 0.0];
/// 50 mm/s and 5 deg/s at 4 ms: 0.2 mm and 0.02 degree a tick.
const TICK_MM: f64 = 0.2;
const TICK_DEG: f64 = 0.02;
const IPOC0: u64 = 1000;

struct Sim {
    child: Child,
}

impl Sim {
    fn start(port: u16, summary: &Path, extra: &[&str]) -> Self {
        let mut args = vec![
            "--cycle-ms".to_string(),
            "4".into(),
            "--to".into(),
            format!("127.0.0.1:{port}"),
            "--bind".into(),
            "127.0.0.1:0".into(),
            "--max-mm-per-s".into(),
            "50".into(),
            "--max-deg-per-s".into(),
            "5".into(),
            "--start-pose".into(),
            START.map(|v| v.to_string()).join(","),
            "--ipoc-start".into(),
            IPOC0.to_string(),
            "--summary".into(),
            summary.display().to_string(),
            // A cap, should a test lose track of it.
            "--duration".into(),
            "120".into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        let child = Command::new(env!("CARGO_BIN_EXE_rsi-sim"))
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start rsi-sim");
        Self { child }
    }

    fn running(&mut self) -> bool {
        self.child.try_wait().expect("try_wait").is_none()
    }

    /// Waits for the exit; returns the status and stderr.
    fn wait_exit(&mut self, within: Duration) -> (ExitStatus, String) {
        let until = Instant::now() + within;
        loop {
            if let Some(st) = self.child.try_wait().expect("try_wait") {
                let mut err = String::new();
                if let Some(mut e) = self.child.stderr.take() {
                    e.read_to_string(&mut err).expect("stderr");
                }
                return (st, err);
            }
            assert!(
                Instant::now() < until,
                "rsi-sim did not exit within {within:?}"
            );
            // Polling a child's state: not a timing assumption, the deadline above is.
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn terminate(&mut self) {
        // SAFETY: kill(2) on the pid of our own child, which has not been reaped yet.
        unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        if self.running() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

struct Host {
    udp: UdpHost,
}

impl Host {
    fn bind() -> Self {
        Self {
            udp: UdpHost::bind(
                "127.0.0.1:0".parse().unwrap(),
                HostConfig::cartesian(RsiCycle::Ms4),
            )
            .expect("bind host"),
        }
    }

    fn port(&self) -> u16 {
        self.udp.local_addr().unwrap().port()
    }

    /// The next fresh request, or `None` when none came within `within`.
    fn next(&mut self, within: Duration) -> Option<Request> {
        let deadline = servo_rt::monotonic_ns() + within.as_nanos() as u64;
        self.udp
            .recv(deadline)
            .unwrap_or_else(|e| panic!("host receive: {e}"))
    }

    fn request(&mut self) -> Request {
        self.next(Duration::from_secs(5))
            .expect("a request from rsi-sim within 5 s")
    }

    fn reply(&mut self, req: &Request, korr: &[f64; 6]) {
        let echoed = self.udp.reply(korr).expect("reply");
        assert_eq!(echoed, req.rob.ipoc, "the reply echoes the request's IPOC");
    }
}

fn near(a: [f64; 6], b: [f64; 6], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

fn target(k: [f64; 6]) -> [f64; 6] {
    let mut t = START;
    for (t, k) in t.iter_mut().zip(k) {
        *t += k;
    }
    t
}

/// Answers every request with `korr` until the pose reaches START + korr; checks the IPOC
/// grid and that no tick moved the pose more than the rate limit. Returns the cycles it took.
fn converge(host: &mut Host, korr: [f64; 6], last: &mut Option<Request>) -> u64 {
    let goal = target(korr);
    let until = Instant::now() + Duration::from_secs(20);
    let mut cycles = 0;
    loop {
        assert!(Instant::now() < until, "pose never reached {goal:?}");
        let r = host.request();
        assert_eq!((r.rob.ipoc - IPOC0) % 4, 0, "IPOC on the 4 ms grid");
        if let Some(p) = last {
            assert!(r.rob.ipoc > p.rob.ipoc);
            let ticks = ((r.rob.ipoc - p.rob.ipoc) / 4) as f64;
            let (a, b) = (p.rob.rist.to_array(), r.rob.rist.to_array());
            for i in 0..6 {
                let lim = if i < 3 { TICK_MM } else { TICK_DEG } * ticks;
                // 1e-4: the 4 decimals the simulator sends.
                assert!(
                    (b[i] - a[i]).abs() <= lim + 2e-4,
                    "axis {i} moved {} in {ticks} ticks, limit {lim}",
                    b[i] - a[i]
                );
            }
            cycles += (r.rob.ipoc - p.rob.ipoc) / 4;
        }
        host.reply(&r, &korr);
        let done = near(r.rob.rist.to_array(), goal, 2e-4);
        *last = Some(r);
        if done {
            return cycles;
        }
    }
}

/// Receives `n` requests and answers none; returns the last.
fn skip(host: &mut Host, n: usize, mut each: impl FnMut(&Request)) -> Request {
    let mut last = None;
    for _ in 0..n {
        let r = host.request();
        each(&r);
        last = Some(r);
    }
    last.expect("n > 0")
}

/// Answers requests with `korr` until one carries a `Delay` of at least `d`.
fn until_delay(host: &mut Host, korr: [f64; 6], d: u64) -> Request {
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        assert!(Instant::now() < until, "Delay never reached {d}");
        let r = host.request();
        host.reply(&r, &korr);
        if r.rob.delay.expect("Delay sent") >= d {
            return r;
        }
    }
}

#[test]
fn echo_corrections_late_recovery_and_timeout_stop() {
    let dir = tempfile::tempdir().unwrap();
    let summary = dir.path().join("sim.json");
    let mut host = Host::bind();
    let mut sim = Sim::start(
        host.port(),
        &summary,
        &["--timeout", "100", "--holdon", "1"],
    );
    let korr = [2.0, -1.0, 0.5, 0.2, 0.0, -0.1];

    // 1. The pose moves to START + korr, no faster than the limit: 2 mm at 0.2 mm a tick is
    //    at least 10 cycles.
    let mut last = None;
    let first = host.request();
    assert_eq!(
        first.rob.ipoc, IPOC0,
        "the first message carries --ipoc-start"
    );
    assert!(near(first.rob.rist.to_array(), START, 1e-9));
    host.reply(&first, &korr);
    last = last.or(Some(first));
    let cycles = converge(&mut host, korr, &mut last);
    assert!(
        cycles >= 9,
        "reached the target in {cycles} cycles: faster than the limit"
    );

    // 2. Twice, 60 cycles unanswered (fewer than the Timeout of 100; 120 in all): each time
    //    the controller counts them late (Delay), HOLDON=1 keeps the pose, and on-time replies
    //    afterwards reset the count in a row, so RSI keeps running.
    for round in 0..2 {
        let d0 = last.as_ref().unwrap().rob.delay.unwrap();
        let goal = target(korr);
        let skipped = skip(&mut host, 60, |r| {
            assert!(
                near(r.rob.rist.to_array(), goal, 2e-4),
                "HOLDON=1 keeps the last correction while replies are missing"
            );
        });
        let r = until_delay(&mut host, korr, d0 + 60);
        assert!(r.rob.ipoc > skipped.rob.ipoc);
        // Recovered: 50 more cycles answered, the simulator still running.
        for _ in 0..50 {
            let r = host.request();
            host.reply(&r, &korr);
            last = Some(r);
        }
        assert!(sim.running(), "rsi-sim stopped after round {round}");
    }
    let c = host.udp.host_counters();
    assert!(
        c.exchange.superseded >= 118,
        "unanswered requests: {}",
        c.exchange.superseded
    );
    assert!(c.controller_late_since_start() >= 120);

    // 3. No more replies: after Timeout late cycles in a row RSI stops; nothing more is sent.
    let mut after_last_reply = 0;
    while host.next(Duration::from_secs(2)).is_some() {
        after_last_reply += 1;
        assert!(
            after_last_reply <= 100,
            "still sending after 100 late cycles"
        );
    }
    assert!(
        (90..=100).contains(&after_last_reply),
        "{after_last_reply} requests after the last reply"
    );
    let (status, stderr) = sim.wait_exit(Duration::from_secs(20));
    assert_eq!(
        status.code(),
        Some(2),
        "exit status after RSI stopped; {stderr}"
    );
    assert!(
        stderr.contains("Timeout 100"),
        "a clear message on stderr: {stderr}"
    );
    let s = SimSummary::read(&summary).unwrap();
    assert!(s.run.stopped);
    assert!(
        matches!(
            s.run.end,
            End::Timeout {
                consecutive_late: 100,
                timeout: 100,
                ..
            }
        ),
        "{:?}",
        s.run.end
    );
    assert_eq!(s.max_consecutive_late, 100);
    assert!(s.late >= 220, "late {}", s.late);
    assert!(s.on_time > 0 && s.run.timing.reply_latency.count == s.on_time);
    assert_eq!(s.invalid, 0);
    assert!(near(s.final_pose, target(korr), 1e-9), "{:?}", s.final_pose);
    assert_eq!(s.first_ipoc, IPOC0);
    assert_eq!((s.last_ipoc - IPOC0) / 4 + 1, s.cycles);
}

#[test]
fn holdon_zero_heads_back_to_the_start_while_replies_are_missing() {
    let dir = tempfile::tempdir().unwrap();
    let summary = dir.path().join("sim.json");
    let mut host = Host::bind();
    let mut sim = Sim::start(host.port(), &summary, &["--holdon", "0"]);
    let korr = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let mut last = None;
    converge(&mut host, korr, &mut last);
    // 20 cycles unanswered: the correction is 0, so X falls back at 0.2 mm a tick and is at
    // the start after 5 of them.
    let mut xs = Vec::new();
    skip(&mut host, 20, |r| xs.push(r.rob.rist.x));
    assert!(xs.windows(2).all(|w| w[1] <= w[0] + 1e-9), "{xs:?}");
    assert!((xs.last().unwrap() - START[0]).abs() < 2e-4, "{xs:?}");
    // Replies again: back to the correction.
    let mut last = None;
    converge(&mut host, korr, &mut last);
    sim.terminate();
    let (status, _) = sim.wait_exit(Duration::from_secs(20));
    assert_eq!(status.code(), Some(0), "a signal ends the run cleanly");
    let s = SimSummary::read(&summary).unwrap();
    assert!(!s.run.stopped);
    assert_eq!(s.run.end, End::Signal);
    assert_eq!(s.holdon, 0);
    assert!(s.late >= 20);
}
