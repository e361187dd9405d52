//! The host driver: [`HostLink`] on a serial port (8N1 at the profile's baud rate, no flow
//! control) or a pseudo-terminal path.
//!
//! `serialport` opens and configures the port; afterwards the driver uses the raw descriptor
//! with `ppoll`, `read` and `write` so that the control loop never allocates (serialport's own
//! timeout path builds a boxed `io::Error`). [`HostDriver::open`] allocates; every other method
//! is real-time safe: no allocation, no blocking beyond `poll`'s wait up to the deadline given
//! (writes are non-blocking; what the port does not take now is kept and written later).

use std::os::fd::AsRawFd;

use servo_config::link::AlterProfile;

use crate::capture::{Direction, Tap};
use crate::clock::monotonic_ns;
use crate::correction::{Correction, Quantised};
use crate::error::{LinkError, OpenError};
use crate::host::{DriverCounters, DriverState, Event, HostLink};

/// The host end of the ALTER link on a serial port.
pub struct HostDriver {
    /// Owns the open port: `fd` is its descriptor, read and written directly.
    _port: serialport::TTYPort,
    fd: i32,
    link: HostLink,
    rx: [u8; 1024],
    /// Every byte read and written, when a capture is on (`servo link --dump`).
    tap: Option<Tap>,
}

impl std::fmt::Debug for HostDriver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HostDriver")
            .field("fd", &self.fd)
            .field("link", &self.link)
            .finish_non_exhaustive()
    }
}

fn errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

impl HostDriver {
    /// Opens `path` at the profile's baud rate and sends STRT. Not real-time: call before the
    /// loop starts.
    pub fn open(path: &str, profile: &AlterProfile) -> Result<Self, OpenError> {
        Self::open_with_baud(path, profile.baud, profile)
    }

    /// As [`HostDriver::open`] with another baud rate.
    pub fn open_with_baud(
        path: &str,
        baud: u32,
        profile: &AlterProfile,
    ) -> Result<Self, OpenError> {
        let port = serialport::new(path, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .open_native()
            .map_err(|e| OpenError::Port {
                path: path.to_string(),
                baud,
                message: e.to_string(),
            })?;
        let fd = port.as_raw_fd();
        // SAFETY: fd is the open descriptor owned by `port`.
        let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
        if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) } < 0 {
            return Err(OpenError::Configure {
                path: path.to_string(),
                op: "fcntl(O_NONBLOCK)",
                errno: errno(),
            });
        }
        // Forget whatever the line held before we came.
        // SAFETY: valid descriptor.
        unsafe { libc::tcflush(fd, libc::TCIOFLUSH) };
        let mut d = Self {
            _port: port,
            fd,
            link: HostLink::new(profile),
            rx: [0u8; 1024],
            tap: None,
        };
        let now = monotonic_ns();
        d.link.start(now).map_err(|e| OpenError::Configure {
            path: path.to_string(),
            op: "start",
            errno: e_to_errno(e),
        })?;
        d.flush().map_err(|e| OpenError::Configure {
            path: path.to_string(),
            op: "write STRT",
            errno: e_to_errno(e),
        })?;
        Ok(d)
    }

    /// Records every byte from now on through `tap` (the STRT already sent is not in it).
    pub fn set_tap(&mut self, tap: Tap) {
        self.tap = Some(tap);
    }

    /// Chunks the capture lost to a full ring.
    pub fn tap_dropped(&self) -> u64 {
        self.tap.as_ref().map_or(0, |t| t.dropped)
    }

    fn flush(&mut self) -> Result<(), LinkError> {
        loop {
            let pending = self.link.tx_pending();
            if pending.is_empty() {
                return Ok(());
            }
            // SAFETY: pending is a valid slice; fd is open.
            let n = unsafe { libc::write(self.fd, pending.as_ptr().cast(), pending.len()) };
            if n < 0 {
                let e = errno();
                if e == libc::EAGAIN || e == libc::EINTR {
                    return Ok(());
                }
                return Err(if e == libc::EIO {
                    LinkError::Closed
                } else {
                    LinkError::Io {
                        op: "write",
                        errno: e,
                    }
                });
            }
            if let Some(t) = self.tap.as_mut() {
                t.record(
                    monotonic_ns(),
                    Direction::ToController,
                    &pending[..n as usize],
                );
            }
            self.link.consume_tx(n as usize);
        }
    }

    /// Waits until something happens or `deadline_ns` (CLOCK_MONOTONIC) passes.
    pub fn poll(&mut self, deadline_ns: u64) -> Result<Event, LinkError> {
        loop {
            if let Some(e) = self.link.poll_event() {
                return Ok(e);
            }
            let now = monotonic_ns();
            self.link.poll_timers(now)?;
            self.flush()?;
            if now >= deadline_ns {
                return Ok(Event::Idle);
            }
            let until = deadline_ns.min(self.link.next_timer().max(now));
            let wait = until - now;
            let ts = libc::timespec {
                tv_sec: (wait / 1_000_000_000) as libc::time_t,
                tv_nsec: (wait % 1_000_000_000) as libc::c_long,
            };
            let mut pfd = libc::pollfd {
                fd: self.fd,
                events: libc::POLLIN,
                revents: 0,
            };
            if !self.link.tx_pending().is_empty() {
                pfd.events |= libc::POLLOUT;
            }
            // SAFETY: one valid pollfd, valid timespec, no signal mask change.
            let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
            if r < 0 {
                let e = errno();
                if e == libc::EINTR {
                    continue;
                }
                return Err(LinkError::Io {
                    op: "ppoll",
                    errno: e,
                });
            }
            if r == 0 {
                continue;
            }
            if pfd.revents & libc::POLLIN != 0 {
                // SAFETY: rx is a valid writable buffer.
                let n = unsafe { libc::read(self.fd, self.rx.as_mut_ptr().cast(), self.rx.len()) };
                if n < 0 {
                    let e = errno();
                    if e == libc::EAGAIN || e == libc::EINTR {
                        continue;
                    }
                    return Err(if e == libc::EIO {
                        LinkError::Closed
                    } else {
                        LinkError::Io {
                            op: "read",
                            errno: e,
                        }
                    });
                }
                // A hung-up tty (the other end of a pty closed, a USB adapter unplugged)
                // reads 0 bytes and polls readable for ever: that is the port gone.
                if n == 0 && pfd.revents & (libc::POLLHUP | libc::POLLERR) != 0 {
                    return Err(LinkError::Closed);
                }
                if n > 0 {
                    let now = monotonic_ns();
                    let rx = self.rx;
                    if let Some(t) = self.tap.as_mut() {
                        t.record(now, Direction::FromController, &rx[..n as usize]);
                    }
                    self.link.on_bytes(now, &rx[..n as usize])?;
                    self.flush()?;
                }
            } else if pfd.revents & (libc::POLLHUP | libc::POLLERR) != 0 {
                return Err(LinkError::Closed);
            }
            if pfd.revents & libc::POLLOUT != 0 {
                self.flush()?;
            }
        }
    }

    /// Sends the reply to request `tick`.
    pub fn reply(&mut self, tick: u16, c: &Correction) -> Result<Quantised, LinkError> {
        let q = self.link.reply(monotonic_ns(), tick, c)?;
        self.flush()?;
        Ok(q)
    }

    /// Sends the reply to request `tick` with counts quantised by the caller.
    pub fn reply_counts(&mut self, tick: u16, counts: &[i16; 6]) -> Result<Quantised, LinkError> {
        let q = self.link.reply_counts(monotonic_ns(), tick, counts)?;
        self.flush()?;
        Ok(q)
    }

    /// Asks the controller to end ALTER (ALT_OFF).
    pub fn end_alter(&mut self) -> Result<(), LinkError> {
        self.link.end_alter(monotonic_ns())?;
        self.flush()
    }

    /// Sends a line of terminal text (channel 0).
    pub fn send_terminal(&mut self, text: &[u8]) -> Result<(), LinkError> {
        self.link.send_terminal(monotonic_ns(), text)?;
        self.flush()
    }

    /// Copies received terminal text into `out`.
    pub fn read_terminal(&mut self, out: &mut [u8]) -> usize {
        self.link.read_terminal(out)
    }

    /// Restarts the link (sends STRT).
    pub fn restart_link(&mut self) -> Result<(), LinkError> {
        self.link.start(monotonic_ns())?;
        self.flush()
    }

    pub fn counters(&self) -> DriverCounters {
        self.link.counters()
    }

    pub fn state(&self) -> DriverState {
        self.link.state()
    }

    /// Tick number to send next in host-timed mode.
    pub fn next_own_tick(&self) -> u16 {
        self.link.next_own_tick()
    }
}

fn e_to_errno(e: LinkError) -> i32 {
    match e {
        LinkError::Io { errno, .. } => errno,
        _ => 0,
    }
}
