//! The simulated controller's loop on a UDP socket, for every UDP robot: on each absolute
//! deadline of its own timer (one cycle apart) it first reads what came in, then ends the
//! cycle ([`SimController::end_cycle`]: on time or late, the protocol's stop, the arm moved),
//! then sends the next message, then reads replies as they come until shortly before the next
//! deadline ([`POLL_MARGIN_NS`]), and sleeps the rest on the timer. So a reply counts as on
//! time exactly when it was read before the next message left.
//!
//! A reply's arrival time is the kernel's stamp of the datagram (`SIOCGSTAMPNS`, moved from
//! CLOCK_REALTIME to CLOCK_MONOTONIC), so replies read at the next wake-up are timed as
//! exactly as those read at once; the read time is used when the kernel gives no stamp.
//!
//! Real time: everything is allocated before the first cycle; the loop itself must never
//! allocate (the histograms are preallocated), block but on the timer and on the socket up to
//! a deadline, or panic.

use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};
use servo_rt::{PeriodicTimer, RtError, Wake, monotonic_ns};
use thiserror::Error;

/// Percentiles of a latency, microseconds: the type the run's report reads them with.
pub use servo_report::SimPercentiles as Percentiles;

/// Largest datagram read or written.
pub const MAX_DATAGRAM: usize = 4096;

/// How long before the next deadline the loop stops polling and sleeps on the timer: a
/// poll that wakes late must not make the timer skip a cycle. Replies arriving in this window
/// are read at the wake-up, before the send, and timed by their kernel stamp.
pub const POLL_MARGIN_NS: u64 = 1_000_000;

/// A message that left this much after its deadline counts as sent late by the simulator.
pub const LATE_SEND_NS: u64 = 1_000_000;

/// Where the simulator talks.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The controller's own address (port 0: any).
    pub bind: SocketAddr,
    /// The host: where the controller is configured to send.
    pub to: SocketAddr,
    /// End cleanly after this long.
    pub duration: Option<Duration>,
}

/// The loop's errors; `W` is the protocol's write error.
#[derive(Debug, Error)]
pub enum RunError<W> {
    #[error("cannot bind UDP {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("UDP socket: {op}: {source}")]
    Socket {
        op: &'static str,
        source: std::io::Error,
    },
    #[error("timer: {0}")]
    Timer(#[from] RtError),
    #[error("writing {message}: {source}")]
    Write { message: &'static str, source: W },
}

/// What a reply read was, for the latency histograms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyTiming {
    /// The reply of the cycle's message, in time: from its send to its arrival.
    OnTime { latency_ns: u64 },
    /// A reply to an earlier message, after its cycle ended: from that message's send.
    Late { latency_ns: u64 },
    /// Anything else (unreadable, unsolicited, untimed).
    Other,
}

/// How a run ended: the protocol's own stop `S`, or the loop's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ended<S> {
    Protocol(S),
    /// The stop flag (SIGINT or SIGTERM).
    Signal,
    /// `--duration` reached, after `seconds`.
    Duration {
        seconds: f64,
    },
}

impl<S> Ended<S> {
    /// One line saying how it ended, `protocol` for the protocol's stop.
    pub fn message(&self, cycles: u64, protocol: impl FnOnce(&S) -> String) -> String {
        match self {
            Self::Protocol(s) => protocol(s),
            Self::Duration { seconds } => format!("ran {seconds:.1} s: {cycles} cycles"),
            Self::Signal => format!("stopped by a signal after {cycles} cycles"),
        }
    }
}

/// The timing part of a simulator's summary (flattened into it: the same JSON fields).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopTiming {
    /// On-time replies: from the message's send to the reply read, on the simulator's
    /// CLOCK_MONOTONIC.
    pub reply_latency: Percentiles,
    /// Replies that came after their cycle's window, from their own message's send.
    pub late_reply_latency: Percentiles,
    /// The simulator's own wake-up lateness at each cycle's deadline.
    pub wake_latency: Percentiles,
    /// Cycles the simulator's timer skipped (it overran a whole period).
    pub timer_overruns: u64,
    pub send_errors: u64,
}

/// How a simulator's run ended and what its loop measured: the part of its summary every UDP
/// robot's simulator writes (flattened into it: the same JSON fields). `E` is its `End`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunEnd<E> {
    /// The protocol stopped the run (RSI's Timeout, EGM's comm timeout); the process exits
    /// non-zero.
    pub stopped: bool,
    pub end: E,
    /// One line saying how it ended.
    pub message: String,
    /// The replies' latency, the wake-ups', the timer's overruns and the failed sends.
    #[serde(flatten)]
    pub timing: LoopTiming,
}

/// What the loop measured, and how the run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct RunStats<S> {
    pub end: Ended<S>,
    pub timing: LoopTiming,
    /// Messages that left more than [`LATE_SEND_NS`] after their deadline.
    pub sent_late: u64,
}

/// What differs between the simulated controllers: the protocol and its rules, sans I/O.
/// Every method runs in the loop, each cycle: none may allocate, block or panic.
pub trait SimController {
    /// The protocol's own end (RSI's Timeout, EGM's comm timeout or convergence).
    type Stop: Copy;
    /// A message that could not be written.
    type WriteError;
    /// The controller's message, for errors (`<Rob>`, `EgmRobot`).
    const MESSAGE: &'static str;

    /// Before the first cycle, at `t0_ns`: the arm's first state.
    fn start(&mut self, t0_ns: u64);

    /// A datagram from the host, arrived at `now_ns`.
    fn on_reply(&mut self, datagram: &[u8], now_ns: u64) -> ReplyTiming;

    /// The cycle of the last message sent ends at `wake` (what came in is read): count it,
    /// move the arm. `sent_late`: that message left late. `Some` stops the run.
    fn end_cycle(&mut self, wake: &Wake, sent_late: bool) -> Option<Self::Stop>;

    /// Writes the next message into `out`; `None` once nothing more is sent.
    fn begin_cycle(
        &mut self,
        wake: &Wake,
        out: &mut [u8],
    ) -> Result<Option<usize>, Self::WriteError>;

    /// The run ends at `wake` (`why`): the last message to send, if the protocol sends one.
    fn last_message(
        &mut self,
        _wake: &Wake,
        _why: &Ended<Self::Stop>,
        _out: &mut [u8],
    ) -> Result<Option<usize>, Self::WriteError> {
        Ok(None)
    }

    /// The message written by [`Self::begin_cycle`] left at `sent_ns`.
    fn sent(&mut self, sent_ns: u64, wake: &Wake);
}

/// Whether a datagram is ready on `fd` before `deadline_ns` (false at the deadline, or on an
/// error of the wait).
fn poll_until(fd: i32, deadline_ns: u64) -> bool {
    deadline_ns > monotonic_ns() && servo_rt::fd::wait_readable(fd, deadline_ns).unwrap_or(false)
}

fn histogram() -> Histogram<u64> {
    // 1 ns .. 100 s, 3 significant digits: preallocated, so recording never allocates.
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid histogram bounds")
}

/// The receive side: the socket, its buffer and the replies' histograms.
struct Rx {
    socket: UdpSocket,
    buf: Box<[u8]>,
    reply_lat: Histogram<u64>,
    late_lat: Histogram<u64>,
}

impl Rx {
    /// Reads every datagram queued now and hands each to `sim`.
    fn drain<S: SimController>(&mut self, sim: &mut S) -> Result<(), RunError<S::WriteError>> {
        let fd = self.socket.as_raw_fd();
        let offset = servo_rt::clock::realtime_minus_monotonic_ns();
        loop {
            match self.socket.recv_from(&mut self.buf) {
                Ok((n, _)) => {
                    let read = monotonic_ns();
                    // A stamp later than the read is a clock step: use the read time.
                    let now = servo_rt::fd::last_datagram_monotonic_ns(fd, offset)
                        .filter(|&a| a <= read)
                        .unwrap_or(read);
                    let Some(d) = self.buf.get(..n) else { continue };
                    match sim.on_reply(d, now) {
                        ReplyTiming::OnTime { latency_ns } => {
                            self.reply_lat.saturating_record(latency_ns.max(1))
                        }
                        ReplyTiming::Late { latency_ns } => {
                            self.late_lat.saturating_record(latency_ns.max(1))
                        }
                        ReplyTiming::Other => {}
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::Interrupted | ErrorKind::ConnectionRefused
                    ) =>
                {
                    continue;
                }
                Err(source) => {
                    return Err(RunError::Socket {
                        op: "recv_from",
                        source,
                    });
                }
            }
        }
    }
}

/// Runs `sim` every `period` until `opts.duration`, `stop`, or the protocol's stop.
pub fn run<S: SimController>(
    sim: &mut S,
    period: Duration,
    opts: &RunOptions,
    stop: &AtomicBool,
) -> Result<RunStats<S::Stop>, RunError<S::WriteError>> {
    let socket = UdpSocket::bind(opts.bind).map_err(|source| RunError::Bind {
        addr: opts.bind,
        source,
    })?;
    socket
        .set_nonblocking(true)
        .map_err(|source| RunError::Socket {
            op: "set_nonblocking",
            source,
        })?;
    let fd = socket.as_raw_fd();
    let mut rx = Rx {
        socket,
        buf: vec![0u8; MAX_DATAGRAM].into_boxed_slice(),
        reply_lat: histogram(),
        late_lat: histogram(),
    };
    let write = |source| RunError::Write {
        message: S::MESSAGE,
        source,
    };
    let mut wake_lat = histogram();
    let mut tx = vec![0u8; MAX_DATAGRAM].into_boxed_slice();
    let mut send_errors = 0u64;
    let mut timer = PeriodicTimer::new(period)?;
    let t0 = monotonic_ns();
    let end_ns = opts
        .duration
        .map(|d| t0.saturating_add(d.as_nanos().min(u64::MAX as u128) as u64));
    let mut running = false;
    let mut sent_late = 0u64;
    let mut this_sent_late = false;
    sim.start(t0);
    let end = loop {
        let wake = timer.wait()?;
        wake_lat.saturating_record(wake.latency_ns.max(1));
        // Replies read before this send count for the cycle that is ending.
        rx.drain(sim)?;
        let stopped = if running {
            sim.end_cycle(&wake, this_sent_late)
        } else {
            None
        };
        let done = if let Some(s) = stopped {
            Some(Ended::Protocol(s))
        } else if stop.load(Ordering::Relaxed) {
            Some(Ended::Signal)
        } else if end_ns.is_some_and(|e| wake.woke_ns >= e) {
            Some(Ended::Duration {
                seconds: (monotonic_ns() - t0) as f64 * 1e-9,
            })
        } else {
            None
        };
        let n = match &done {
            Some(d) => match sim.last_message(&wake, d, &mut tx).map_err(write)? {
                Some(n) => n,
                None => break *d,
            },
            None => match sim.begin_cycle(&wake, &mut tx).map_err(write)? {
                Some(n) => n,
                // Only after the protocol stopped, which ended the run above.
                None => break Ended::Signal,
            },
        };
        let msg = tx.get(..n).unwrap_or(&[]);
        // Stamped before the call: on loopback the datagram is in the host's socket before
        // send_to returns.
        let sent = monotonic_ns();
        if rx.socket.send_to(msg, opts.to).is_err() {
            send_errors += 1;
        }
        this_sent_late = sent.saturating_sub(wake.scheduled_ns) > LATE_SEND_NS;
        sent_late += u64::from(this_sent_late);
        sim.sent(sent, &wake);
        if let Some(d) = done {
            break d;
        }
        running = true;
        let next = timer.next_deadline_ns().saturating_sub(POLL_MARGIN_NS);
        while poll_until(fd, next) {
            rx.drain(sim)?;
        }
    };
    Ok(RunStats {
        end,
        timing: LoopTiming {
            reply_latency: Percentiles::from_ns(&rx.reply_lat),
            late_reply_latency: Percentiles::from_ns(&rx.late_lat),
            wake_latency: Percentiles::from_ns(&wake_lat),
            timer_overruns: timer.overruns(),
            send_errors,
        },
        sent_late,
    })
}
