//! Zenoh into [`Cells`]: one liveliness subscriber for every cell's bridge (its history gives
//! the cells already up), one subscriber per stream for every cell (`servo/cells/*/...`), and a
//! thread that asks each cell that is up for its info (once) and its status (every second).
//! A cell that goes away stays on the page, marked down, until it comes back.

use std::{
    sync::{Arc, Mutex, mpsc},
    thread::JoinHandle,
    time::{Duration, Instant},
};

use servo_messages::{ControlTelemetryV1, LinkCountersV1};
use servo_remote::{Desk, Sent, keys, records::unix_ns};
use zenoh::{Wait, pubsub::Subscriber, sample::SampleKind};

use crate::cells::Cells;

/// How often each cell is asked for its status.
pub const STATUS_EVERY: Duration = Duration::from_secs(1);
/// How long one question may wait.
const ASK_TIMEOUT: Duration = Duration::from_millis(1500);

/// The subscriptions and the status thread; dropping it ends both.
#[derive(Debug)]
pub struct Watch {
    _subscribers: Vec<Subscriber<()>>,
    /// Dropped (closed) to stop the status thread at once, even mid-wait.
    stop: Option<mpsc::Sender<()>>,
    poller: Option<JoinHandle<()>>,
}

impl Drop for Watch {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(p) = self.poller.take() {
            let _ = p.join();
        }
    }
}

fn lock(cells: &Mutex<Cells>) -> std::sync::MutexGuard<'_, Cells> {
    // A panic while holding it cannot leave the plain data half-written in a way that matters
    // to a page: go on with it.
    cells.lock().unwrap_or_else(|e| e.into_inner())
}

/// Subscribes to stream `leaf` of every cell: each record decoded and handed to `apply`, or
/// counted as bad on its cell.
fn records<T: serde::de::DeserializeOwned>(
    session: &zenoh::Session,
    cells: &Arc<Mutex<Cells>>,
    leaf: &str,
    apply: impl Fn(&mut Cells, &str, Sent<T>, Instant) + Send + Sync + 'static,
) -> anyhow::Result<Subscriber<()>> {
    let c = cells.clone();
    session
        .declare_subscriber(keys::of("*", leaf))
        .callback(move |s| {
            let key = s.key_expr().as_str();
            let Some(cell) = keys::cell_of(key) else {
                return;
            };
            let now = Instant::now();
            match Sent::<T>::from_json(key, &s.payload().to_bytes()) {
                Ok(r) => apply(&mut lock(&c), cell, r, now),
                Err(e) => lock(&c).bad(cell, format!("{e:#}")),
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("watching the cells' {leaf}: {e}"))
}

/// Starts watching every cell reachable through `desk`.
pub fn start(desk: Arc<Desk>, cells: Arc<Mutex<Cells>>) -> anyhow::Result<Watch> {
    let session = desk.session();
    let err = |what: &str, e: zenoh::Error| anyhow::anyhow!("watching {what}: {e}");
    let mut subscribers = Vec::new();

    let c = cells.clone();
    subscribers.push(
        session
            .liveliness()
            .declare_subscriber(keys::every_alive())
            .history(true)
            .callback(move |s| {
                if let Some(cell) = keys::cell_of(s.key_expr().as_str()) {
                    lock(&c).alive(cell, s.kind() == SampleKind::Put, Instant::now());
                }
            })
            .wait()
            .map_err(|e| err("the cells' liveliness", e))?,
    );

    subscribers.push(records(
        session,
        &cells,
        "telemetry",
        |cells, cell, r: Sent<ControlTelemetryV1>, now| {
            let age_ms = unix_ns().saturating_sub(r.unix_ns) as f64 * 1e-6;
            cells.telemetry(cell, &r.data, age_ms, now);
        },
    )?);
    subscribers.push(records(
        session,
        &cells,
        "link",
        |cells, cell, r: Sent<LinkCountersV1>, now| cells.link(cell, &r.data, now),
    )?);

    let c = cells.clone();
    subscribers.push(
        session
            .declare_subscriber(keys::of("*", "frames_jpeg"))
            .callback(move |s| {
                if let Some(cell) = keys::cell_of(s.key_expr().as_str()) {
                    let jpeg: Arc<[u8]> = Arc::from(&*s.payload().to_bytes());
                    lock(&c).frame(cell, jpeg, Instant::now());
                }
            })
            .wait()
            .map_err(|e| err("frames", e))?,
    );

    let (stop, stopped) = mpsc::channel();
    let poller = std::thread::Builder::new()
        .name("desk-status".into())
        .spawn(move || poll(&desk, &cells, &stopped))?;
    Ok(Watch {
        _subscribers: subscribers,
        stop: Some(stop),
        poller: Some(poller),
    })
}

/// Asks every cell that is up for its info (until it has it) and its status, every
/// [`STATUS_EVERY`], until `stopped` closes.
fn poll(desk: &Desk, cells: &Mutex<Cells>, stopped: &mpsc::Receiver<()>) {
    let closed = || matches!(stopped.try_recv(), Err(mpsc::TryRecvError::Disconnected));
    loop {
        let round = Instant::now();
        let up = lock(cells).up();
        for (cell, needs_info) in up {
            if closed() {
                return;
            }
            if needs_info && let Ok(i) = desk.info(&cell, ASK_TIMEOUT) {
                lock(cells).info(&cell, i);
            }
            let s = desk
                .status(&cell, ASK_TIMEOUT)
                .map_err(|e| format!("{e:#}"));
            lock(cells).status(&cell, s, Instant::now());
        }
        // The rest of the second, or until the watch is dropped.
        let rest = STATUS_EVERY.saturating_sub(round.elapsed());
        if let Err(mpsc::RecvTimeoutError::Disconnected) = stopped.recv_timeout(rest) {
            return;
        }
    }
}
