//! The one thread of the supervisor process that reads the running system for the live page and
//! the recording: it opens its own iceoryx2 node and subscribers (telemetry, poses, dots, ground
//! truth, robot state, link counters, frames) and hands every sample to its [`Sink`]s. Never in the control
//! process: its subscribers are one more reader of services that keep only the newest samples,
//! so a slow sink skips samples and never holds a publisher back.

use std::{
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    thread::JoinHandle,
    time::Duration,
};

use iceoryx2::{node::Node, port::subscriber::Subscriber};
use servo_messages::{
    ControlTelemetryV1, DotsV1, FrameHeaderV2, LinkCountersV1, PoseSampleV1, RobotStateV1, TruthV1,
    ipc,
};

type Ipc = iceoryx2::service::ipc::Service;

/// What consumes the samples (the page, the recorder). Every method has a default that ignores
/// the sample.
pub trait Sink: Send {
    fn telemetry(&mut self, _s: &ControlTelemetryV1) {}
    fn pose(&mut self, _s: &PoseSampleV1) {}
    fn dots(&mut self, _s: &DotsV1) {}
    fn truth(&mut self, _s: &TruthV1) {}
    fn robot(&mut self, _s: &RobotStateV1) {}
    /// The host's link counters (about once a second).
    fn link(&mut self, _s: &LinkCountersV1) {}
    /// Whether the sink takes a frame now (so frames are only looked at when one is due).
    fn wants_frame(&self, _now_ns: u64) -> bool {
        false
    }
    /// The newest frame, read in place in its shared-memory sample.
    fn frame(&mut self, _h: &FrameHeaderV2, _payload: &[u8], _now_ns: u64) {}
    /// Waiting for a sample to complete what it holds (vision's dots of a frame): the thread
    /// then looks again within a millisecond instead of at the next frame.
    fn busy(&self) -> bool {
        false
    }
    /// The longest the thread may wait for a frame before it looks at the other services,
    /// milliseconds (telemetry and poses wake nothing: they wait for the next turn).
    fn max_wait_ms(&self) -> u64 {
        10
    }
    /// Every turn of the thread (every 10 ms or sooner), after the samples.
    fn turn(&mut self, _now_ns: u64) {}
    /// The run is over: write what is left.
    fn finish(&mut self) {}
}

struct Ports {
    _node: Node<Ipc>,
    telemetry: Subscriber<Ipc, ControlTelemetryV1, ()>,
    poses: Subscriber<Ipc, PoseSampleV1, ()>,
    dots: Subscriber<Ipc, DotsV1, ()>,
    truth: Subscriber<Ipc, TruthV1, ()>,
    robot: Subscriber<Ipc, RobotStateV1, ()>,
    link: Subscriber<Ipc, LinkCountersV1, ()>,
    frames: Subscriber<Ipc, [u8], FrameHeaderV2>,
    frame_events: iceoryx2::port::listener::Listener<Ipc>,
}

fn open(prefix: &str) -> anyhow::Result<Ports> {
    let node = ipc::node("view")?;
    let e = |what| move |err| ipc::IpcError::new(prefix, what, err);
    Ok(Ports {
        telemetry: ipc::telemetry(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(e("telemetry subscriber"))?,
        poses: ipc::poses(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(e("pose subscriber"))?,
        dots: ipc::dots(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(e("dots subscriber"))?,
        truth: ipc::truth(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(e("truth subscriber"))?,
        robot: ipc::robot_state(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(e("robot-state subscriber"))?,
        link: ipc::link_counters(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(e("link-counters subscriber"))?,
        frames: ipc::frames(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(e("frame subscriber"))?,
        frame_events: ipc::listener(&node, prefix, ipc::names::FRAMES)?,
        _node: node,
    })
}

/// Takes in everything published since the last turn.
fn turn(p: &Ports, sinks: &mut [Box<dyn Sink>]) -> anyhow::Result<()> {
    let wait_ms = sinks
        .iter()
        .map(|k| if k.busy() { 1 } else { k.max_wait_ms() })
        .min()
        .unwrap_or(10);
    let _ = ipc::wait(&p.frame_events, Duration::from_millis(wait_ms))?;
    let now = servo_rt::monotonic_ns();
    macro_rules! each {
        ($sub:expr, $method:ident) => {
            while let Ok(Some(s)) = $sub.receive() {
                for k in sinks.iter_mut() {
                    k.$method(&s);
                }
            }
        };
    }
    each!(p.telemetry, telemetry);
    each!(p.poses, pose);
    each!(p.dots, dots);
    each!(p.truth, truth);
    each!(p.robot, robot);
    each!(p.link, link);
    if sinks.iter().any(|k| k.wants_frame(now)) {
        let mut newest = None;
        while let Ok(Some(f)) = p.frames.receive() {
            newest = Some(f);
        }
        if let Some(f) = newest {
            let h = *f.user_header();
            for k in sinks.iter_mut().filter(|k| k.wants_frame(now)) {
                k.frame(&h, f.payload(), now);
            }
        }
    }
    for k in sinks.iter_mut() {
        k.turn(now);
    }
    Ok(())
}

/// The reading thread; stops when `stop` is set, after the sinks' `finish`. Its ports are
/// opened on the thread itself (they are not `Send`); an error opening them is returned here.
pub fn spawn(
    prefix: String,
    mut sinks: Vec<Box<dyn Sink>>,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<JoinHandle<()>> {
    let (opened_tx, opened) = std::sync::mpsc::channel();
    let handle = std::thread::Builder::new()
        .name("view-tap".into())
        .spawn(move || {
            let ports = match open(&prefix) {
                Ok(p) => {
                    let _ = opened_tx.send(Ok(()));
                    p
                }
                Err(e) => {
                    let _ = opened_tx.send(Err(e));
                    return;
                }
            };
            while !stop.load(Ordering::Relaxed) {
                if let Err(e) = turn(&ports, &mut sinks) {
                    eprintln!("servo: live view: reading {prefix}: {e:#}");
                    std::thread::park_timeout(Duration::from_millis(100));
                }
            }
            for k in sinks.iter_mut() {
                k.finish();
            }
        })?;
    opened
        .recv()
        .map_err(|_| anyhow::anyhow!("the view's reading thread ended at its start"))??;
    Ok(handle)
}
