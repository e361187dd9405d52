//! The receiving side, `servo bench transport-peer`: receives each frame through iceoryx2 or a Unix
//! socket, by event or spinning, acknowledges it and records the one-way latency.

use super::*;

pub fn peer(a: PeerArgs) -> anyhow::Result<ExitCode> {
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
            // Spinning, the peer never waits on the event: no listener (the sender's notify
            // then finds nobody to wake, as it would cost the same either way).
            let listener = match a.wait {
                WaitMode::Event => Some(sipc::listener(&node, prefix, sipc::names::FRAMES)?),
                WaitMode::Spin => None,
            };
            let ack = sipc::notifier(&node, prefix, ACK_LEAF)?;
            ready()?;
            for sequence in 0..total {
                let mut spin = Spin::new(timeout);
                let sample = loop {
                    if let Some(l) = &listener {
                        wait_event(l, timeout).with_context(|| format!("frame {sequence}"))?;
                    }
                    if let Some(s) = subscriber
                        .receive()
                        .map_err(|e| sipc::IpcError::new(prefix, "cannot receive", e))?
                    {
                        break s;
                    }
                    if listener.is_none() {
                        spin.turn().with_context(|| format!("frame {sequence}"))?;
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
            stream.set_nonblocking(a.wait == WaitMode::Spin)?;
            ready()?;
            let mut buf = vec![0u8; a.bytes];
            for sequence in 0..total {
                match a.wait {
                    WaitMode::Event => stream.read_exact(&mut buf),
                    WaitMode::Spin => read_spinning(&mut stream, &mut buf, timeout),
                }
                .with_context(|| format!("frame {sequence}"))?;
                let now = monotonic_ns();
                let word =
                    |i: usize| u64::from_ne_bytes(buf[i..i + 8].try_into().expect("8 bytes"));
                let (sent, got) = (word(0), word(8));
                match a.wait {
                    WaitMode::Event => stream.write_all(&[1]),
                    WaitMode::Spin => write_spinning(&mut stream, &[1], timeout),
                }
                .context("acknowledging")?;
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

/// A busy-poll loop's pause and its give-up time.
pub(super) struct Spin {
    start: Instant,
    timeout: Duration,
    turns: u32,
}

impl Spin {
    pub(super) fn new(timeout: Duration) -> Self {
        Self {
            start: Instant::now(),
            timeout,
            turns: 0,
        }
    }

    /// One turn of the loop; an error once `timeout` has passed (checked every 1024 turns).
    pub(super) fn turn(&mut self) -> std::io::Result<()> {
        std::hint::spin_loop();
        self.turns = self.turns.wrapping_add(1);
        if self.turns.is_multiple_of(1024) && self.start.elapsed() > self.timeout {
            return Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                format!("nothing within {:?}", self.timeout),
            ));
        }
        Ok(())
    }
}

/// `read_exact` on a non-blocking stream, polling until `buf` is full.
pub(super) fn read_spinning(
    stream: &mut UnixStream,
    buf: &mut [u8],
    timeout: Duration,
) -> std::io::Result<()> {
    let mut spin = Spin::new(timeout);
    let mut got = 0;
    while got < buf.len() {
        match stream.read(&mut buf[got..]) {
            Ok(0) => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => spin.turn()?,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// `write_all` on a non-blocking stream, polling until all of `data` is written.
pub(super) fn write_spinning(
    stream: &mut UnixStream,
    data: &[u8],
    timeout: Duration,
) -> std::io::Result<()> {
    let mut spin = Spin::new(timeout);
    let mut put = 0;
    while put < data.len() {
        match stream.write(&data[put..]) {
            Ok(0) => return Err(std::io::ErrorKind::WriteZero.into()),
            Ok(n) => put += n,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => spin.turn()?,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

pub(super) fn ready() -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready")?;
    out.flush()?;
    Ok(())
}
