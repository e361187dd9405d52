//! `servo bench`: the measurements behind `docs/PERFORMANCE.md`.
//!
//! `servo bench transport` sends frames of 64 KiB .. 8 MiB from this process (pinned to
//! `--cpu`) to a peer process (this binary re-executed as the hidden `servo bench
//! transport-peer`, pinned to `--peer-cpu`), one frame at a time, through two transports in the
//! same run, size by size:
//!
//! - `iceoryx2`: the frame service of [`servo_messages::ipc`] as the camera uses it: loan the
//!   slice, write the image into it, stamp `publish_ns` in the [`FrameHeaderV1`], send, notify.
//!   The peer waits on the frame event's listener, receives, reads three bytes of the payload in
//!   place (first, middle, last: no copy) and takes the time.
//! - `unix-socket`: the same bytes written with `write_all` through a
//!   [`std::os::unix::net::UnixStream`] (the send time in the first 8 bytes); the peer blocks in
//!   `read_exact` until the whole frame is in its own buffer (the copy a socket implies).
//!
//! After each frame the peer acknowledges (an event back, or one byte). The sender prepares the
//! next frame and sends it `--gap-us` after it saw the acknowledgement, so that the peer has been
//! asleep equally long for every size: on a VM, waking an idle vCPU costs more the longer it has
//! idled (measured here: p50 54 us after 1 ms, 83 us after 5 ms), and writing 8 MiB between two frames
//! would otherwise count against the large frames. A frame not ready by then is sent at once and
//! counted (`late sends` on stderr). Like the control process, the sender holds
//! `/dev/cpu_dma_latency` at 0 while it runs.
//! The peer records the one-way latencies (receive time minus send time, both CLOCK_MONOTONIC)
//! in an HdrHistogram and prints p50 / p99 / max as a JSON line. Producing the image is not
//! part of the measured time for either transport.
//!
//! `servo bench tick` runs `servo demo` once per `--tick-ms` with the ALTER tick, the simulated
//! line speed (`--baud`) and a deadline margin of `--margin` of the tick set in a copy of the
//! configuration (its own service prefix), then tabulates each run's `report.json`: ALTER ticks,
//! missed and late replies, how ALTER ended, reply latency (request received to reply written
//! in the control process) and the request period's deviation from the tick.
//!
//! Not real-time code: it allocates and blocks freely.

use std::{
    io::{BufRead, BufReader, Read, Write},
    os::unix::net::{UnixListener, UnixStream},
    path::{Path, PathBuf},
    process::{Child, ChildStdout, Command, ExitCode, Stdio},
    time::{Duration, Instant},
};

use anyhow::{Context, bail};
use clap::{Args, Subcommand, ValueEnum};
use hdrhistogram::Histogram;
use iceoryx2::{port::update_connections::UpdateConnections, prelude::ipc};
use serde::{Deserialize, Serialize};
use servo_messages::{FrameHeaderV1, ipc as sipc, pixel_format};
use servo_rt::monotonic_ns;

/// The event service the transport peer acknowledges each frame on.
const ACK_LEAF: &str = "bench_ack";
/// Bytes at the start of a socket frame that carry the send time and the sequence number.
const SOCKET_HEADER: usize = 16;

#[derive(Debug, Subcommand)]
pub enum BenchCmd {
    /// Frame transport latency between two processes on two cores: iceoryx2 (zero copy)
    /// against a Unix domain socket (copying), 64 KiB to 8 MiB, in one run.
    Transport(TransportArgs),
    /// The closed loop (`servo demo`) at faster ALTER ticks and a faster simulated wire: missed
    /// replies, reply latency and request period per tick.
    Tick(TickArgs),
    /// The receiving side of `servo bench transport` (started by it).
    #[command(hide = true)]
    TransportPeer(PeerArgs),
}

/// A transport under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
pub enum Transport {
    /// The iceoryx2 frame service (shared memory, zero copy).
    #[value(name = "iceoryx2")]
    #[serde(rename = "iceoryx2")]
    Iceoryx2,
    /// A Unix domain stream socket (the payload is copied through the kernel).
    #[value(name = "unix-socket")]
    #[serde(rename = "unix-socket")]
    UnixSocket,
}

impl Transport {
    fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::UnixSocket => "unix-socket",
        }
    }
}

#[derive(Debug, Args)]
pub struct TransportArgs {
    /// Print a JSON list of {"transport", "bytes", "p50_us", "p99_us", "max_us", "count"}.
    #[arg(long)]
    pub json: bool,
    /// Frame sizes in bytes, comma separated; a K or M suffix means KiB or MiB.
    #[arg(long, value_delimiter = ',', value_parser = parse_size, default_value = "64K,256K,1M,2M,4M,8M")]
    pub sizes: Vec<usize>,
    /// Measured frames per transport and size (after the warm-up).
    #[arg(long, default_value_t = 500)]
    pub count: u64,
    /// Frames sent first and not measured (page faults, first connections).
    #[arg(long, default_value_t = 50)]
    pub warmup: u64,
    /// Transports to measure, comma separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "iceoryx2,unix-socket"
    )]
    pub transports: Vec<Transport>,
    /// Core of the sending process.
    #[arg(long, default_value_t = 0)]
    pub cpu: usize,
    /// Core of the receiving process.
    #[arg(long, default_value_t = 1)]
    pub peer_cpu: usize,
    /// Time from an acknowledgement to the next send, microseconds (the next frame is written
    /// meanwhile, so it must be longer than writing the largest frame).
    #[arg(long, default_value_t = 4000)]
    pub gap_us: u64,
    /// Give up on a frame not acknowledged within this many seconds.
    #[arg(long, default_value_t = 5.0)]
    pub timeout_s: f64,
}

#[derive(Debug, Args)]
pub struct PeerArgs {
    #[arg(long, value_enum)]
    pub transport: Transport,
    #[arg(long)]
    pub bytes: usize,
    /// Measured frames.
    #[arg(long)]
    pub count: u64,
    /// Frames received first and not measured.
    #[arg(long)]
    pub warmup: u64,
    #[arg(long)]
    pub cpu: usize,
    /// Service prefix (iceoryx2).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Socket path (unix-socket).
    #[arg(long)]
    pub socket: Option<PathBuf>,
    #[arg(long, default_value_t = 5.0)]
    pub timeout_s: f64,
}

/// Latency statistics of one transport at one size, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub min_us: f64,
    pub mean_us: f64,
    pub count: u64,
}

/// One line of the result.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub transport: Transport,
    pub bytes: usize,
    #[serde(flatten)]
    pub stats: Stats,
}

pub fn run(cmd: BenchCmd) -> anyhow::Result<ExitCode> {
    match cmd {
        BenchCmd::Transport(a) => transport(a),
        BenchCmd::TransportPeer(a) => peer(a),
        BenchCmd::Tick(a) => tick(a),
    }
}

#[derive(Debug, Args)]
pub struct TickArgs {
    /// ALTER ticks to run, milliseconds, comma separated (one `servo demo` each).
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub tick_ms: Vec<f64>,
    /// Simulated line speed.
    #[arg(long, default_value_t = 3_000_000)]
    pub baud: u32,
    /// Deadline margin as a share of the tick (the profile's 2 ms of 28 ms is 0.07).
    #[arg(long, default_value_t = 0.2)]
    pub margin: f64,
    /// Length of each run, seconds.
    #[arg(long, default_value_t = 60.0)]
    pub duration_s: f64,
    /// Keep ALTER on through misses (max_consecutive_misses = 1000), to count them over the
    /// whole run instead of stopping at the profile's third in a row.
    #[arg(long)]
    pub soak: bool,
    /// The configuration to start from [default: the embedded one].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Folder for each run's configuration, log and `servo demo` output.
    #[arg(long, default_value = "out/bench-tick")]
    pub out: PathBuf,
    /// Print a JSON list instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// One closed-loop run at one tick, from its `report.json`.
#[derive(Debug, Clone, Serialize)]
pub struct TickRow {
    pub tick_ms: f64,
    pub baud: u32,
    pub margin_ms: f64,
    /// Request plus reply on the wire (18 + 26 bytes, 10 bits each), microseconds.
    pub wire_us: f64,
    pub alter_ticks: u64,
    pub missed_replies: u64,
    pub late_replies: u64,
    pub alter_ended_by: String,
    /// How long ALTER ran, seconds.
    pub alter_s: f64,
    pub reply_p99_us: f64,
    pub reply_max_us: f64,
    pub period_p99_us: f64,
    pub period_max_us: f64,
}

fn tick(a: TickArgs) -> anyhow::Result<ExitCode> {
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let base = servo_config::SystemConfig::load(a.config.as_deref())?;
    let exe = std::env::current_exe().context("cannot find this binary")?;
    let mut rows = Vec::new();
    for &t in &a.tick_ms {
        let mut cfg = base.clone();
        cfg.system.service_prefix = format!("bench-tick-{}", std::process::id());
        let p = &mut cfg.link.profile;
        p.tick_ms = t;
        p.baud = a.baud;
        p.deadline_margin_ms = a.margin * t;
        if a.soak {
            p.max_consecutive_misses = 1000;
        }
        let name = format!("tick-{t}ms");
        let cfg_path = a.out.join(format!("{name}.toml"));
        let text = cfg.to_toml();
        // The same checks as every process will make on it.
        servo_config::SystemConfig::from_toml_str(&text, &cfg_path.display().to_string())?;
        std::fs::write(&cfg_path, text)?;
        let run_dir = a.out.join(&name);
        let log_path = a.out.join(format!("{name}.log"));
        let log = std::fs::File::create(&log_path)?;
        eprintln!(
            "servo bench: {t} ms tick at {} baud for {} s ({})",
            a.baud,
            a.duration_s,
            log_path.display()
        );
        let status = Command::new(&exe)
            .arg("demo")
            .args(["--duration", &a.duration_s.to_string()])
            .arg("--out")
            .arg(&run_dir)
            .arg("--config")
            .arg(&cfg_path)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .status()
            .context("cannot start servo demo")?;
        let report = run_dir.join("report.json");
        let text = std::fs::read_to_string(&report)
            .with_context(|| format!("servo demo ({status}) left no {}", report.display()))?;
        let r: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("{}", report.display()))?;
        rows.push(tick_row(&r, t, a.baud, a.margin * t));
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "{:>7} {:>8} {:>7} {:>7} {:>8} {:>7} {:>6} {:>7} {:>9} {:>9} {:>10} {:>10}  ended by",
            "tick_ms",
            "baud",
            "margin",
            "wire_us",
            "ticks",
            "missed",
            "late",
            "alter_s",
            "reply_p99",
            "reply_max",
            "period_p99",
            "period_max"
        );
        for r in &rows {
            println!(
                "{:>7} {:>8} {:>7.2} {:>7.0} {:>8} {:>7} {:>6} {:>7.1} {:>9.1} {:>9.1} {:>10.1} {:>10.1}  {}",
                r.tick_ms,
                r.baud,
                r.margin_ms,
                r.wire_us,
                r.alter_ticks,
                r.missed_replies,
                r.late_replies,
                r.alter_s,
                r.reply_p99_us,
                r.reply_max_us,
                r.period_p99_us,
                r.period_max_us,
                r.alter_ended_by
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The row of one run from the fields of `report.json` (missing ones read as 0).
pub fn tick_row(r: &serde_json::Value, tick_ms: f64, baud: u32, margin_ms: f64) -> TickRow {
    let u = |k: &str| r[k].as_u64().unwrap_or(0);
    let lat = |m: &str, q: &str| r["latency_us"][m][q].as_f64().unwrap_or(0.0);
    let ticks = u("alter_ticks");
    TickRow {
        tick_ms,
        baud,
        margin_ms,
        wire_us: (18.0 + 26.0) * 10.0 / f64::from(baud) * 1e6,
        alter_ticks: ticks,
        missed_replies: u("missed_replies"),
        late_replies: u("late_replies"),
        alter_ended_by: r["alter_ended_by"].as_str().unwrap_or("?").to_string(),
        alter_s: ticks as f64 * tick_ms / 1e3,
        reply_p99_us: lat("reply", "p99"),
        reply_max_us: lat("reply", "max"),
        period_p99_us: lat("tick_jitter", "p99"),
        period_max_us: lat("tick_jitter", "max"),
    }
}

/// Parses `65536`, `64K`, `8M` (KiB, MiB).
pub fn parse_size(s: &str) -> Result<usize, String> {
    let t = s.trim();
    let (digits, unit) = match t.char_indices().last() {
        Some((i, 'K' | 'k')) => (&t[..i], 1024),
        Some((i, 'M' | 'm')) => (&t[..i], 1024 * 1024),
        _ => (t, 1),
    };
    let n: usize = digits.parse().map_err(|_| {
        format!("frame size {s:?}: expected a number of bytes, optionally with K or M")
    })?;
    let bytes = n
        .checked_mul(unit)
        .ok_or_else(|| format!("frame size {s:?} is too large"))?;
    if bytes < SOCKET_HEADER {
        return Err(format!("frame size {s:?}: at least {SOCKET_HEADER} bytes"));
    }
    if bytes > u32::MAX as usize {
        return Err(format!("frame size {s:?}: at most 4 GiB"));
    }
    Ok(bytes)
}

fn transport(a: TransportArgs) -> anyhow::Result<ExitCode> {
    if a.count == 0 {
        bail!("--count must be at least 1");
    }
    if let Err(e) = servo_rt::pin_to_cpu(a.cpu) {
        eprintln!("servo bench: not pinned to core {}: {e}", a.cpu);
    }
    let _no_deep_idle = servo_rt::CpuLatencyGuard::hold(0)
        .map_err(|e| eprintln!("servo bench: deep idle states stay allowed: {e}"))
        .ok();
    let mut rows = Vec::new();
    // Size by size, both transports, so that both see the same machine load.
    for &bytes in &a.sizes {
        for &t in &a.transports {
            let stats = match t {
                Transport::Iceoryx2 => send_iceoryx2(&a, bytes),
                Transport::UnixSocket => send_socket(&a, bytes),
            }
            .with_context(|| format!("{} at {bytes} bytes", t.name()))?;
            if !a.json {
                eprintln!(
                    "servo bench: {:<11} {:>9} B  p50 {:>9.1} us",
                    t.name(),
                    bytes,
                    stats.p50_us
                );
            }
            rows.push(Row {
                transport: t,
                bytes,
                stats,
            });
        }
    }
    rows.sort_by_key(|r| (r.transport.name(), r.bytes));
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print!("{}", table(&rows));
    }
    Ok(ExitCode::SUCCESS)
}

/// The summary table with the issue's two ratios.
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<12} {:>9} {:>10} {:>10} {:>10} {:>7}\n",
        "transport", "bytes", "p50_us", "p99_us", "max_us", "count"
    );
    for r in rows {
        s += &format!(
            "{:<12} {:>9} {:>10.1} {:>10.1} {:>10.1} {:>7}\n",
            r.transport.name(),
            r.bytes,
            r.stats.p50_us,
            r.stats.p99_us,
            r.stats.max_us,
            r.stats.count
        );
    }
    let p50 = |t: Transport, pick: fn(&[&Row]) -> Option<usize>| {
        let of: Vec<&Row> = rows.iter().filter(|r| r.transport == t).collect();
        let bytes = pick(&of)?;
        of.iter()
            .find(|r| r.bytes == bytes)
            .map(|r| (bytes, r.stats.p50_us))
    };
    let smallest = |v: &[&Row]| v.iter().map(|r| r.bytes).min();
    let largest = |v: &[&Row]| v.iter().map(|r| r.bytes).max();
    if let (Some((lo, plo)), Some((hi, phi))) = (
        p50(Transport::Iceoryx2, smallest),
        p50(Transport::Iceoryx2, largest),
    ) && hi > lo
    {
        s += &format!(
            "iceoryx2 p50 at {hi} B / p50 at {lo} B: {:.2} (target <= 1.5)\n",
            phi / plo
        );
    }
    if let (Some((hi, pice)), Some((_, psock))) = (
        p50(Transport::Iceoryx2, largest),
        p50(Transport::UnixSocket, |v: &[&Row]| {
            v.iter().map(|r| r.bytes).max()
        }),
    ) {
        s += &format!(
            "unix-socket p50 / iceoryx2 p50 at {hi} B: {:.1} (target >= 50)\n",
            psock / pice
        );
    }
    s
}

/// The receiving process, started with `servo bench transport-peer ...`.
struct Peer {
    child: Child,
    stdout: BufReader<ChildStdout>,
}

impl Peer {
    fn spawn(
        a: &TransportArgs,
        t: Transport,
        bytes: usize,
        target: PeerTarget<'_>,
    ) -> anyhow::Result<Self> {
        let exe = std::env::current_exe().context("cannot find this binary to start the peer")?;
        let mut cmd = Command::new(exe);
        cmd.args(["bench", "transport-peer", "--transport", t.name()])
            .args(["--bytes", &bytes.to_string()])
            .args(["--count", &a.count.to_string()])
            .args(["--warmup", &a.warmup.to_string()])
            .args(["--cpu", &a.peer_cpu.to_string()])
            .args(["--timeout-s", &a.timeout_s.to_string()]);
        match target {
            PeerTarget::Prefix(p) => cmd.args(["--prefix", p]),
            PeerTarget::Socket(p) => cmd.arg("--socket").arg(p),
        };
        let mut child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .context("cannot start the peer process")?;
        let stdout = BufReader::new(child.stdout.take().context("no stdout of the peer")?);
        Ok(Self { child, stdout })
    }

    fn line(&mut self, what: &str) -> anyhow::Result<String> {
        let mut line = String::new();
        self.stdout
            .read_line(&mut line)
            .with_context(|| format!("reading the peer's {what}"))?;
        if line.is_empty() {
            let status = self.child.wait().ok();
            bail!("the peer exited before its {what} ({status:?})");
        }
        Ok(line)
    }

    fn wait_ready(&mut self) -> anyhow::Result<()> {
        let line = self.line("ready line")?;
        if line.trim() != "ready" {
            bail!("the peer said {line:?} instead of ready");
        }
        Ok(())
    }

    fn finish(mut self) -> anyhow::Result<Stats> {
        let line = self.line("result")?;
        let stats: Stats = serde_json::from_str(line.trim())
            .with_context(|| format!("the peer's result {line:?}"))?;
        let status = self.child.wait().context("waiting for the peer")?;
        if !status.success() {
            bail!("the peer failed: {status}");
        }
        Ok(stats)
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        // Only after an error: a finished peer has been waited for already.
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

enum PeerTarget<'a> {
    Prefix(&'a str),
    Socket(&'a Path),
}

fn image(bytes: usize) -> Vec<u8> {
    (0..bytes).map(|i| (i % 251) as u8).collect()
}

fn send_iceoryx2(a: &TransportArgs, bytes: usize) -> anyhow::Result<Stats> {
    let prefix = format!("bench-{}-{bytes}", std::process::id());
    let node = sipc::node("bench-transport")?;
    let frames = sipc::frames(&node, &prefix)?;
    let publisher = frames
        .publisher_builder()
        .initial_max_slice_len(bytes)
        .create()
        .map_err(|e| sipc::IpcError::new(&prefix, "cannot create frame publisher", e))?;
    let notifier = sipc::notifier(&node, &prefix, sipc::names::FRAMES)?;
    let ack = sipc::listener(&node, &prefix, ACK_LEAF)?;
    let mut peer = Peer::spawn(a, Transport::Iceoryx2, bytes, PeerTarget::Prefix(&prefix))?;
    peer.wait_ready()?;
    publisher
        .update_connections()
        .map_err(|e| sipc::IpcError::new(&prefix, "cannot connect to the peer", e))?;
    let image = image(bytes);
    let timeout = Duration::from_secs_f64(a.timeout_s);
    let mut pace = Pace::new(a.gap_us);
    for sequence in 0..a.warmup + a.count {
        let sample = publisher
            .loan_slice_uninit(bytes)
            .map_err(|e| sipc::IpcError::new(&prefix, "cannot loan a frame", e))?;
        let mut sample = sample.write_from_slice(&image);
        pace.wait();
        *sample.user_header_mut() = FrameHeaderV1 {
            sequence,
            width: bytes as u32,
            height: 1,
            stride: bytes as u32,
            pixel_format: pixel_format::GRAY8,
            source_id: std::process::id(),
            publish_ns: monotonic_ns(),
            ..Default::default()
        };
        sample
            .send()
            .map_err(|e| sipc::IpcError::new(&prefix, "cannot send a frame", e))?;
        notifier
            .notify()
            .map_err(|e| sipc::IpcError::new(&prefix, "cannot notify", e))?;
        wait_event(&ack, timeout)
            .with_context(|| format!("acknowledgement of frame {sequence}"))?;
        pace.acknowledged();
    }
    pace.report(Transport::Iceoryx2, bytes);
    peer.finish()
}

/// Sends each frame a fixed time after the previous acknowledgement.
struct Pace {
    gap: Duration,
    acked: Instant,
    late: u64,
}

impl Pace {
    fn new(gap_us: u64) -> Self {
        Self {
            gap: Duration::from_micros(gap_us),
            acked: Instant::now(),
            late: 0,
        }
    }

    fn wait(&mut self) {
        let due = self.acked + self.gap;
        let now = Instant::now();
        if now < due {
            std::thread::sleep(due - now);
        } else {
            self.late += 1;
        }
    }

    fn acknowledged(&mut self) {
        self.acked = Instant::now();
    }

    fn report(&self, t: Transport, bytes: usize) {
        if self.late > 0 {
            eprintln!(
                "servo bench: {} at {bytes} B: {} late sends (frame not ready {:?} after the acknowledgement; raise --gap-us)",
                t.name(),
                self.late,
                self.gap
            );
        }
    }
}

/// Waits for one notification on `listener`, up to `timeout` in all.
fn wait_event(
    listener: &iceoryx2::port::listener::Listener<ipc::Service>,
    timeout: Duration,
) -> anyhow::Result<()> {
    let start = Instant::now();
    loop {
        let left = timeout.saturating_sub(start.elapsed());
        if left.is_zero() {
            bail!("no event within {timeout:?}");
        }
        if sipc::wait(listener, left)? {
            return Ok(());
        }
    }
}

fn send_socket(a: &TransportArgs, bytes: usize) -> anyhow::Result<Stats> {
    let path =
        std::env::temp_dir().join(format!("servo-bench-{}-{bytes}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener =
        UnixListener::bind(&path).with_context(|| format!("cannot bind {}", path.display()))?;
    let result = (|| {
        let mut peer = Peer::spawn(a, Transport::UnixSocket, bytes, PeerTarget::Socket(&path))?;
        let timeout = Duration::from_secs_f64(a.timeout_s);
        let mut stream = accept(&listener, &mut peer, timeout)?;
        stream.set_read_timeout(Some(timeout))?;
        peer.wait_ready()?;
        let mut frame = image(bytes);
        let mut pace = Pace::new(a.gap_us);
        let mut ack = [0u8; 1];
        for sequence in 0..a.warmup + a.count {
            frame[8..16].copy_from_slice(&sequence.to_ne_bytes());
            pace.wait();
            frame[..8].copy_from_slice(&monotonic_ns().to_ne_bytes());
            stream.write_all(&frame).context("writing a frame")?;
            stream
                .read_exact(&mut ack)
                .with_context(|| format!("acknowledgement of frame {sequence}"))?;
            pace.acknowledged();
        }
        pace.report(Transport::UnixSocket, bytes);
        peer.finish()
    })();
    let _ = std::fs::remove_file(&path);
    result
}

/// Accepts the peer's connection, giving up when the peer exits or after `timeout`.
fn accept(
    listener: &UnixListener,
    peer: &mut Peer,
    timeout: Duration,
) -> anyhow::Result<UnixStream> {
    listener.set_nonblocking(true)?;
    let start = Instant::now();
    loop {
        match listener.accept() {
            Ok((stream, _)) => {
                stream.set_nonblocking(false)?;
                return Ok(stream);
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                if let Some(status) = peer.child.try_wait()? {
                    bail!("the peer exited before connecting ({status})");
                }
                if start.elapsed() > timeout {
                    bail!("the peer did not connect within {timeout:?}");
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            Err(e) => return Err(e).context("accepting the peer"),
        }
    }
}

/// One-way latencies, nanoseconds, of the measured frames.
struct Recorder {
    histogram: Histogram<u64>,
    warmup: u64,
    seen: u64,
}

impl Recorder {
    fn new(warmup: u64) -> anyhow::Result<Self> {
        Ok(Self {
            histogram: Histogram::new_with_bounds(1, 60_000_000_000, 3)?,
            warmup,
            seen: 0,
        })
    }

    fn record(&mut self, sent_ns: u64, received_ns: u64) -> anyhow::Result<()> {
        if self.seen >= self.warmup {
            self.histogram
                .record(received_ns.saturating_sub(sent_ns).max(1))?;
        }
        self.seen += 1;
        Ok(())
    }

    fn stats(&self) -> Stats {
        let h = &self.histogram;
        let us = |ns: u64| ns as f64 / 1e3;
        Stats {
            p50_us: us(h.value_at_quantile(0.50)),
            p99_us: us(h.value_at_quantile(0.99)),
            max_us: us(h.max()),
            min_us: us(h.min()),
            mean_us: h.mean() / 1e3,
            count: h.len(),
        }
    }
}

fn peer(a: PeerArgs) -> anyhow::Result<ExitCode> {
    if let Err(e) = servo_rt::pin_to_cpu(a.cpu) {
        eprintln!(
            "servo bench transport-peer: not pinned to core {}: {e}",
            a.cpu
        );
    }
    let timeout = Duration::from_secs_f64(a.timeout_s);
    let mut rec = Recorder::new(a.warmup)?;
    let total = a.warmup + a.count;
    match a.transport {
        Transport::Iceoryx2 => {
            let prefix = a
                .prefix
                .as_deref()
                .context("--prefix is needed for iceoryx2")?;
            let node = sipc::node("bench-peer")?;
            let subscriber = sipc::frames(&node, prefix)?
                .subscriber_builder()
                .create()
                .map_err(|e| sipc::IpcError::new(prefix, "cannot create frame subscriber", e))?;
            let listener = sipc::listener(&node, prefix, sipc::names::FRAMES)?;
            let ack = sipc::notifier(&node, prefix, ACK_LEAF)?;
            ready()?;
            for sequence in 0..total {
                let sample = loop {
                    wait_event(&listener, timeout).with_context(|| format!("frame {sequence}"))?;
                    if let Some(s) = subscriber
                        .receive()
                        .map_err(|e| sipc::IpcError::new(prefix, "cannot receive", e))?
                    {
                        break s;
                    }
                };
                let p = sample.payload();
                // Read in place: three bytes, no copy.
                std::hint::black_box(p[0] ^ p[p.len() / 2] ^ p[p.len() - 1]);
                let now = monotonic_ns();
                let header = *sample.user_header();
                drop(sample);
                ack.notify()
                    .map_err(|e| sipc::IpcError::new(prefix, "cannot acknowledge", e))?;
                if header.sequence != sequence {
                    bail!(
                        "frame {} came when {sequence} was expected",
                        header.sequence
                    );
                }
                rec.record(header.publish_ns, now)?;
            }
        }
        Transport::UnixSocket => {
            let path = a
                .socket
                .as_deref()
                .context("--socket is needed for unix-socket")?;
            let mut stream = UnixStream::connect(path)
                .with_context(|| format!("cannot connect to {}", path.display()))?;
            stream.set_read_timeout(Some(timeout))?;
            ready()?;
            let mut buf = vec![0u8; a.bytes];
            for sequence in 0..total {
                stream
                    .read_exact(&mut buf)
                    .with_context(|| format!("frame {sequence}"))?;
                let now = monotonic_ns();
                let word =
                    |i: usize| u64::from_ne_bytes(buf[i..i + 8].try_into().expect("8 bytes"));
                let (sent, got) = (word(0), word(8));
                stream.write_all(&[1]).context("acknowledging")?;
                if got != sequence {
                    bail!("frame {got} came when {sequence} was expected");
                }
                rec.record(sent, now)?;
            }
        }
    }
    println!("{}", serde_json::to_string(&rec.stats())?);
    Ok(ExitCode::SUCCESS)
}

fn ready() -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready")?;
    out.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_take_k_and_m_suffixes_and_reject_nonsense() {
        assert_eq!(parse_size("64K"), Ok(65536));
        assert_eq!(parse_size("8M"), Ok(8 << 20));
        assert_eq!(parse_size("1000"), Ok(1000));
        assert!(parse_size("8").unwrap_err().contains("at least"));
        assert!(parse_size("abc").unwrap_err().contains("\"abc\""));
        assert!(parse_size("").is_err());
    }

    #[test]
    fn the_table_states_both_ratios() {
        let row = |transport, bytes, p50_us| Row {
            transport,
            bytes,
            stats: Stats {
                p50_us,
                p99_us: p50_us,
                max_us: p50_us,
                min_us: p50_us,
                mean_us: p50_us,
                count: 10,
            },
        };
        let t = table(&[
            row(Transport::Iceoryx2, 65536, 10.0),
            row(Transport::Iceoryx2, 8 << 20, 12.0),
            row(Transport::UnixSocket, 8 << 20, 1200.0),
        ]);
        assert!(t.contains("p50 at 65536 B: 1.20"), "{t}");
        assert!(t.contains("at 8388608 B: 100.0"), "{t}");
    }

    #[test]
    fn a_tick_row_reads_report_json() {
        let r = serde_json::json!({
            "alter_ticks": 56571, "missed_replies": 4424, "late_replies": 4424,
            "alter_ended_by": "error",
            "latency_us": { "reply": { "p99": 45.0, "max": 98.6 },
                            "tick_jitter": { "p99": 1028.1, "max": 4091.9 } }
        });
        let row = tick_row(&r, 1.0, 3_000_000, 0.2);
        assert_eq!((row.alter_ticks, row.missed_replies), (56571, 4424));
        assert_eq!(row.alter_ended_by, "error");
        assert!((row.alter_s - 56.571).abs() < 1e-9);
        assert!((row.wire_us - 146.666).abs() < 0.01, "{}", row.wire_us);
        assert_eq!((row.reply_p99_us, row.period_max_us), (45.0, 4091.9));
        // A report without latencies (a run that never started ALTER) gives zeros, not a panic.
        let empty = tick_row(&serde_json::json!({}), 1.0, 3_000_000, 0.2);
        assert_eq!((empty.alter_ticks, empty.reply_max_us), (0, 0.0));
    }

    #[test]
    fn json_rows_have_the_issue_fields() {
        let r = Row {
            transport: Transport::UnixSocket,
            bytes: 65536,
            stats: Stats {
                p50_us: 1.0,
                p99_us: 2.0,
                max_us: 3.0,
                min_us: 0.5,
                mean_us: 1.1,
                count: 7,
            },
        };
        let v: serde_json::Value = serde_json::to_value(&r).unwrap();
        for k in ["transport", "bytes", "p50_us", "p99_us", "max_us", "count"] {
            assert!(v.get(k).is_some(), "{k} missing in {v}");
        }
        assert_eq!(v["transport"], "unix-socket");
    }
}
