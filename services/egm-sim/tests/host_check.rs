//! An EGM host of the test's own (servo-egm's UDP driver and a few lines of loop) against the
//! `egm-sim` binary at 4 ms over loopback: seqno and tm on the 4 ms grid, a pose target
//! followed no faster than the speed limit and reported converged, the last target kept while
//! the sensor is silent, and the comm timeout stopping EGM (one last message with mciState
//! STOPPED, then nothing) with a non-zero exit and its reason in the summary.
//!
//! No sleeps: every wait is for a condition (a request, a value in it, the process' exit) with
//! a generous deadline; checks are on what the deliberate faults cause.

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use egm_sim::{End, SimSummary};
use servo_egm::{MciState, PoseTarget, RapidExecState, Request, UdpHost};

/// Start pose: 500, 0, 800 mm, the tool turned 180 degrees about x.
const START: [f64; 3] = [500.0, 0.0, 800.0];
const Q: [f64; 4] = [0.0, 1.0, 0.0, 0.0];
/// 50 mm/s at 4 ms: 0.2 mm a cycle.
const TICK_MM: f64 = 0.2;

struct Sim {
    child: Child,
}

impl Sim {
    fn start(port: u16, summary: &Path, extra: &[&str]) -> Self {
        let mut args = vec![
            "--to".to_string(),
            format!("127.0.0.1:{port}"),
            "--bind".into(),
            "127.0.0.1:0".into(),
            "--max-mm-per-s".into(),
            "50".into(),
            "--lp-filter-hz".into(),
            "0".into(),
            "--ramp-in-s".into(),
            "0".into(),
            "--convergence-mm".into(),
            "0.01".into(),
            "--seqno-start".into(),
            "1000".into(),
            "--summary".into(),
            summary.display().to_string(),
            // A cap, should a test lose track of it.
            "--duration".into(),
            "60".into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        let child = Command::new(env!("CARGO_BIN_EXE_egm-sim"))
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start egm-sim");
        Self { child }
    }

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
                "egm-sim did not exit within {within:?}"
            );
            // Polling a child's state: not a timing assumption, the deadline above is.
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn next(host: &mut UdpHost, within: Duration) -> Option<Request> {
    let deadline = servo_rt::monotonic_ns() + within.as_nanos() as u64;
    host.recv(deadline)
        .unwrap_or_else(|e| panic!("host receive: {e}"))
}

fn request(host: &mut UdpHost) -> Request {
    next(host, Duration::from_secs(5)).expect("a request from egm-sim within 5 s")
}

fn x_of(r: &Request) -> f64 {
    r.robot.feedback_pose().expect("feedBack pose").0[0]
}

#[test]
fn targets_convergence_silence_and_the_comm_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let summary = dir.path().join("sim.json");
    let mut host = UdpHost::bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let port = host.local_addr().unwrap().port();
    let mut sim = Sim::start(port, &summary, &["--comm-timeout-s", "0.3"]);

    // 1. A target 2 mm along x: reached no faster than 0.2 mm a cycle, then converged.
    let goal = PoseTarget {
        pos_mm: [START[0] + 2.0, START[1], START[2]],
        orient: Q,
    };
    let first = request(&mut host);
    assert_eq!(first.seqno, 1000, "the first message carries --seqno-start");
    assert_eq!(first.robot.mci_state, Some(MciState::Running));
    assert_eq!(first.robot.rapid_exec_state, Some(RapidExecState::Running));
    assert_eq!(first.robot.feedback_pose().unwrap().0, &START);
    host.reply_pose(&goal, None).unwrap();
    let (mut last, mut cycles) = (first, 0u32);
    let until = Instant::now() + Duration::from_secs(20);
    let converged = loop {
        assert!(Instant::now() < until, "never converged");
        let r = request(&mut host);
        let steps = r.seqno - last.seqno;
        // tm is the controller's clock on the 4 ms grid; a simulator woken more than a cycle
        // late (a loaded machine) skips the cycles it missed, so tm may advance by more
        // cycles than seqno (one a message), never by fewer or off the grid. The motion is
        // one cycle's a message either way (checked next).
        let dtm = r.robot.header.tm.unwrap() - last.robot.header.tm.unwrap();
        assert!(
            dtm.is_multiple_of(4) && dtm >= 4 * steps,
            "tm advanced {dtm} ms in {steps} messages: off the 4 ms grid"
        );
        assert!(
            x_of(&r) - x_of(&last) <= TICK_MM * f64::from(steps) + 1e-9,
            "moved {} in {steps} cycles",
            x_of(&r) - x_of(&last)
        );
        cycles += steps;
        host.reply_pose(&goal, None).unwrap();
        let done = r.robot.mci_convergence_met == Some(true);
        last = r;
        if done {
            break last;
        }
    };
    assert!(
        cycles >= 10,
        "2 mm in {cycles} cycles: faster than the limit"
    );
    assert!((x_of(&converged) - goal.pos_mm[0]).abs() < 0.01);

    // 2. Silent for less than the comm timeout: the robot keeps the target, EGM runs on.
    let mut answered = None;
    for _ in 0..25 {
        let r = request(&mut host);
        assert!((x_of(&r) - goal.pos_mm[0]).abs() < 0.01);
        assert_eq!(r.robot.mci_state, Some(MciState::Running));
        answered = r.robot.header.tm;
    }
    host.reply_pose(&goal, None).unwrap();
    let answered = answered.unwrap();

    // 3. Silent for good: about 75 messages (0.3 s) more, then mciState STOPPED, then nothing.
    let mut after = 0;
    let stopped = loop {
        let r = next(&mut host, Duration::from_secs(2)).expect("the STOPPED message");
        after += 1;
        assert!(
            after <= 200,
            "still running 200 cycles after the last reply"
        );
        if r.robot.mci_state == Some(MciState::Stopped) {
            break r;
        }
        assert!(
            (x_of(&r) - goal.pos_mm[0]).abs() < 0.01,
            "the last target is kept"
        );
    };
    // The timeout runs on the controller's clock from the reply's arrival, just after the
    // message it answered: 0.3 s, 75 cycles, after that message's tm (a simulator woken late
    // skips cycles, so fewer messages may carry them; a test replying late starts it later).
    let silent_ms = stopped.robot.header.tm.unwrap() - answered;
    assert!(
        (300..=500).contains(&silent_ms) && after <= 80,
        "STOPPED {silent_ms} ms and {after} messages after the last reply"
    );
    assert_eq!(
        stopped.robot.rapid_exec_state,
        Some(RapidExecState::Stopped)
    );
    assert!(
        (x_of(&stopped) - goal.pos_mm[0]).abs() < 0.01,
        "the motion stopped where it was"
    );
    assert!(
        next(&mut host, Duration::from_millis(300)).is_none(),
        "sent after the stop"
    );
    let (status, stderr) = sim.wait_exit(Duration::from_secs(10));
    assert_eq!(
        status.code(),
        Some(2),
        "exit status after the comm timeout; {stderr}"
    );
    assert!(stderr.contains("CommTimeout 0.300"), "{stderr}");
    let s = SimSummary::read(&summary).unwrap();
    assert!(
        s.run.stopped && matches!(s.run.end, End::CommTimeout { .. }),
        "{:?}",
        s.run.end
    );
    assert!(s.run.message.contains("EGM stopped"), "{}", s.run.message);
    assert!(s.limited_cycles >= 9, "{}", s.limited_cycles);
    assert!(s.converged_cycles > 0);
    assert!(s.late >= 60, "the silences are late cycles: {}", s.late);
    assert!(s.on_time > 0 && s.run.timing.reply_latency.count == s.on_time);
    assert_eq!((s.invalid, s.wrong_kind), (0, 0));
    assert!((s.final_pose[0] - goal.pos_mm[0]).abs() < 0.01);
}

#[test]
fn path_correction_is_taken_from_egm_sensor_path_corr() {
    let dir = tempfile::tempdir().unwrap();
    let summary = dir.path().join("sim.json");
    let mut host = UdpHost::bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let port = host.local_addr().unwrap().port();
    let mut sim = Sim::start(
        port,
        &summary,
        &["--mode", "path-correction", "--duration", "1"],
    );
    let mut seen = Vec::new();
    while let Some(r) = next(&mut host, Duration::from_secs(2)) {
        seen.push(r);
        host.reply_path_corr(&servo_egm::PathCorr {
            pos_mm: [0.0, 0.0, 0.5],
            age_ms: 10,
        })
        .unwrap();
    }
    let (status, stderr) = sim.wait_exit(Duration::from_secs(10));
    assert_eq!(status.code(), Some(0), "{stderr}");
    // 48 ms: some 20 messages in 1 s, tm 48 apart.
    assert!((15..=25).contains(&seen.len()), "{}", seen.len());
    let tm: Vec<u32> = seen.iter().map(|r| r.robot.header.tm.unwrap()).collect();
    // Each step a whole number of cycles (a simulator woken late on a busy machine skips one),
    // nearly all of them one.
    assert!(
        tm.windows(2)
            .all(|w| w[1] > w[0] && (w[1] - w[0]) % 48 == 0),
        "{tm:?}"
    );
    let single = tm.windows(2).filter(|w| w[1] - w[0] == 48).count();
    assert!(single + 2 >= tm.len() - 1, "{tm:?}");
    // The correction, along the start tool's z (the base's -z), is in the pose.
    let z = seen.last().unwrap().robot.feedback_pose().unwrap().0[2];
    assert!((z - (START[2] - 0.5)).abs() < 1e-6, "{z}");
    let s = SimSummary::read(&summary).unwrap();
    assert_eq!(s.mode, "path-correction");
    assert_eq!(s.wrong_kind, 0);
}
