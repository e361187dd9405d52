//! The control process's IPC thread (`control-ipc`, not real-time): everything between the
//! real-time thread's wait-free rings and the outside. It opens the iceoryx2 services (one
//! publisher per service, so a second control on a running system is refused), gives the arm's
//! start pose from `robot_state` when a simulator publishes it, writes the newest pose sample into
//! the triple buffer the RT thread reads, passes `servo arm` / `servo disarm` on, publishes the
//! RT thread's telemetry, arm readings and link counters, and writes `telemetry.csv` and the line
//! capture. It may allocate and block; the RT thread never waits for it.

use std::{
    path::PathBuf,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
        mpsc,
    },
    time::{Duration, Instant},
};

use anyhow::Context;
use servo_geometry::Transform;
use servo_messages::{ArmReadingV1, ControlTelemetryV1, LinkCountersV1, PoseSampleV1, ipc};

use crate::arming::ArmRequest;

/// What the IPC thread is handed.
#[allow(missing_debug_implementations)]
pub struct IpcParts {
    pub prefix: String,
    pub pose_in: triple_buffer::Input<PoseSampleV1>,
    pub tele_rx: rtrb::Consumer<ControlTelemetryV1>,
    /// The controller's readings of the arm's pose, from the RT thread.
    pub arm_rx: rtrb::Consumer<ArmReadingV1>,
    /// The link's counters, from the RT thread.
    pub link_rx: rtrb::Consumer<LinkCountersV1>,
    /// `telemetry.csv` and its rotation, when written.
    pub csv_path: Option<(PathBuf, servo_rotate::Policy)>,
    /// The start pose from `robot_state`, with its time.
    pub start_tx: mpsc::Sender<Option<(Transform, u64)>>,
    pub robot_wait: Duration,
    pub arm_request: Arc<ArmRequest>,
    /// The capture file and the ring the driver records the line's bytes into.
    pub capture: Option<(PathBuf, rtrb::Consumer<servo_link::capture::Chunk>)>,
}

/// The thread's body until `stop`: opens the services, hands the start pose over, then serves
/// poses, arming requests, telemetry, arm readings, link counters and the capture until told to
/// stop, and drains what the RT thread left. Errors end the thread and are printed.
pub fn run(parts: IpcParts, stop: &AtomicBool) -> anyhow::Result<()> {
    let IpcParts {
        prefix,
        mut pose_in,
        mut tele_rx,
        mut arm_rx,
        mut link_rx,
        csv_path,
        start_tx,
        robot_wait,
        arm_request,
        capture,
    } = parts;
    let prefix = prefix.as_str();
    let run = || -> anyhow::Result<()> {
        let node = ipc::node("control")?;
        let poses = ipc::poses(&node, prefix)?;
        let sub = poses
            .subscriber_builder()
            .create()
            .map_err(|e| ipc::IpcError::new(prefix, "pose subscriber", e))?;
        let listener = ipc::listener(&node, prefix, ipc::names::POSES)?;
        // One publisher per service: a second control on a running system is refused here.
        let tele_pub = ipc::publisher(&ipc::telemetry(&node, prefix)?)?;
        let robot = ipc::robot_state(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(|e| ipc::IpcError::new(prefix, "robot-state subscriber", e))?;
        let _ = ipc::events(&node, prefix, ipc::names::TELEMETRY)?;
        let arm_pub = ipc::publisher(&ipc::arm_pose(&node, prefix)?)?;
        let link_pub = ipc::publisher(&ipc::link_counters(&node, prefix)?)?;
        // The operator's `servo arm` / `servo disarm`, through the supervisor.
        let arming = ipc::arming(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(|e| ipc::IpcError::new(prefix, "arming subscriber", e))?;

        // The arm's start pose, when a simulator publishes it.
        let until = Instant::now() + robot_wait;
        let mut start = None;
        while start.is_none() && Instant::now() < until && !stop.load(Ordering::Relaxed) {
            if let Some(s) = robot
                .receive()
                .map_err(|e| ipc::IpcError::new(prefix, "robot-state receive", e))?
            {
                start = Some((s.measured.to_transform(), s.time_ns));
            } else {
                std::thread::park_timeout(Duration::from_millis(5));
            }
        }
        let _ = start_tx.send(start);
        drop(robot);

        let mut csv = match &csv_path {
            // Columns: `servo_report::TelemetryRow`, the one definition its readers share.
            Some((p, rotate)) => Some(
                servo_report::TelemetryWriter::create(p, *rotate)
                    .with_context(|| format!("creating {}", p.display()))?,
            ),
            None => None,
        };
        let mut dump = match capture {
            Some((path, rx)) => {
                let file = std::fs::File::create(&path)
                    .with_context(|| format!("creating the capture {}", path.display()))?;
                let w = servo_link::capture::CaptureWriter::new(
                    std::io::BufWriter::new(file),
                    &path.display().to_string(),
                )?;
                Some((w, rx))
            }
            None => None,
        };
        let mut last_flush = Instant::now();
        while !stop.load(Ordering::Relaxed) {
            // Wake on a pose event, or every 4 ms to serve telemetry: a record leaves within
            // 4 ms of its tick (remote desks have 20 ms in all, docs/SCALE.md).
            ipc::wait(&listener, Duration::from_millis(4))?;
            let mut newest = None;
            while let Some(s) = sub
                .receive()
                .map_err(|e| ipc::IpcError::new(prefix, "pose receive", e))?
            {
                newest = Some(*s);
            }
            if let Some(s) = newest {
                pose_in.write(s);
            }
            while let Some(a) = arming
                .receive()
                .map_err(|e| ipc::IpcError::new(prefix, "arming receive", e))?
            {
                let armed = a.armed != 0;
                if armed != arm_request.armed() {
                    eprintln!(
                        "servo-control: {} (request {})",
                        if armed { "arming" } else { "disarming" },
                        a.sequence
                    );
                }
                arm_request.set(armed);
            }
            while let Ok(r) = arm_rx.pop() {
                let _ = arm_pub.send_copy(r);
            }
            while let Ok(l) = link_rx.pop() {
                let _ = link_pub.send_copy(l);
            }
            while let Ok(t) = tele_rx.pop() {
                let _ = tele_pub.send_copy(t);
                if let Some(f) = csv.as_mut() {
                    f.write(&t)?;
                }
            }
            if let Some((w, rx)) = dump.as_mut() {
                w.drain(rx)?;
            }
            if last_flush.elapsed() > Duration::from_millis(500) {
                if let Some(f) = csv.as_mut() {
                    f.flush()?;
                }
                if let Some((w, _)) = dump.as_mut() {
                    std::io::Write::flush(w.get_mut())?;
                }
                last_flush = Instant::now();
            }
        }
        while let Ok(t) = tele_rx.pop() {
            if let Some(f) = csv.as_mut() {
                f.write(&t)?;
            }
        }
        if let Some(f) = csv.as_mut() {
            f.flush()?;
        }
        if let Some((mut w, mut rx)) = dump {
            // The RT thread was joined before this thread was told to stop: everything it
            // recorded is in the ring.
            w.drain(&mut rx)?;
            std::io::Write::flush(w.get_mut())?;
        }
        Ok(())
    };
    let r = run();
    if let Err(e) = &r {
        eprintln!("servo-control: IPC thread: {e:#}");
    }
    r
}
