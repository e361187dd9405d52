//! The host driver: a [`HostProtocol`] on a UDP socket bound where the controller sends;
//! replies go to the address each request came from.
//!
//! [`UdpHost::bind`] allocates the socket and the buffers; afterwards every method is real-time
//! safe: no allocation, no blocking beyond `ppoll`'s wait up to the deadline given (the socket
//! is non-blocking), no panic. `std`'s `recv_from` and `send_to` build their errors from the
//! OS error number, which does not allocate.
//!
//! When several datagrams are queued (the host fell behind), [`UdpHost::recv`] reads them all
//! and returns the newest fresh request: the older ones are counted as superseded by the
//! protocol, since the controller will count them late whatever we do.

use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;

use servo_rt::monotonic_ns;

use crate::HostProtocol;
use crate::error::{OpenError, ReplyError};

/// The driver's error for protocol `P`.
pub type Error<P> =
    crate::DriverError<<P as HostProtocol>::ParseError, <P as HostProtocol>::WriteError>;

/// Largest datagram read; larger ones are cut by the kernel and then fail to parse.
pub const MAX_DATAGRAM: usize = 4096;

/// Counters of the socket side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriverCounters {
    /// `recv` calls that reached their deadline with no fresh request.
    pub timeouts: u64,
    /// Datagrams read.
    pub datagrams: u64,
    /// Datagrams that did not parse (each also returned once as an error).
    pub parse_errors: u64,
    /// Replies sent.
    pub sent: u64,
    /// Sends that failed.
    pub send_errors: u64,
}

/// A datagram's arrival as the kernel stamped it, when asked for (see
/// [`UdpHost::set_kernel_stamps`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Arrival {
    /// CLOCK_REALTIME ns of the datagram's arrival in the socket (SIOCGSTAMPNS).
    pub kernel_realtime_ns: u64,
}

/// The host end of a UDP robot protocol.
#[derive(Debug)]
pub struct UdpHost<P> {
    socket: UdpSocket,
    host: P,
    rx: Box<[u8]>,
    tx: Box<[u8]>,
    peer: Option<SocketAddr>,
    counters: DriverCounters,
    stamps: bool,
    last_arrival: Option<Arrival>,
}

fn errno_of(e: &std::io::Error) -> i32 {
    e.raw_os_error().unwrap_or(0)
}

impl<P: HostProtocol> UdpHost<P> {
    /// Binds `addr` (e.g. `0.0.0.0:49152`, or port 0 for any) for `host` and prepares the
    /// buffers. Not real-time: call before the loop.
    pub fn bind(addr: SocketAddr, host: P) -> Result<Self, OpenError> {
        let socket = UdpSocket::bind(addr).map_err(|source| OpenError::Bind { addr, source })?;
        socket
            .set_nonblocking(true)
            .map_err(|source| OpenError::Configure {
                addr,
                op: "set_nonblocking",
                source,
            })?;
        Ok(Self {
            socket,
            host,
            rx: vec![0u8; MAX_DATAGRAM].into_boxed_slice(),
            tx: vec![0u8; MAX_DATAGRAM].into_boxed_slice(),
            peer: None,
            counters: DriverCounters::default(),
            stamps: false,
            last_arrival: None,
        })
    }

    /// The address bound (the port chosen when 0 was asked).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Read the kernel's arrival stamp of each request (one `ioctl(SIOCGSTAMPNS)` per
    /// datagram): for measurements that tell a late datagram from a late thread.
    pub fn set_kernel_stamps(&mut self, on: bool) {
        self.stamps = on;
    }

    /// The kernel's arrival stamp of the last request returned, when stamps are on.
    pub fn last_arrival(&self) -> Option<Arrival> {
        self.last_arrival
    }

    /// The protocol's host state.
    pub fn host(&self) -> &P {
        &self.host
    }

    /// The protocol's counters.
    pub fn host_counters(&self) -> P::Counters {
        self.host.counters()
    }

    pub fn counters(&self) -> DriverCounters {
        self.counters
    }

    /// Where the last request came from (replies go there).
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    fn poll_until(&self, deadline_ns: u64) -> Result<bool, Error<P>> {
        servo_rt::fd::wait_readable(self.socket.as_raw_fd(), deadline_ns).map_err(|e| {
            Error::<P>::Io {
                op: "ppoll",
                errno: errno_of(&e),
            }
        })
    }

    fn kernel_stamp(&self) -> Option<Arrival> {
        servo_rt::fd::last_datagram_realtime_ns(self.socket.as_raw_fd())
            .map(|kernel_realtime_ns| Arrival { kernel_realtime_ns })
    }

    /// Reads every datagram queued now; returns the newest fresh request among them.
    fn drain(&mut self) -> Result<Option<P::Request>, Error<P>> {
        let mut newest: Option<P::Request> = None;
        let mut first_error: Option<P::ParseError> = None;
        // Bounded: a flood cannot keep the loop here past a few cycles' worth of datagrams.
        for _ in 0..64 {
            match self.socket.recv_from(&mut self.rx) {
                Ok((n, from)) => {
                    let now = monotonic_ns();
                    self.counters.datagrams += 1;
                    let Some(dgram) = self.rx.get(..n) else {
                        continue;
                    };
                    match self.host.on_datagram(now, dgram) {
                        Ok(r) if P::is_fresh(&r) => {
                            self.peer = Some(from);
                            if self.stamps {
                                self.last_arrival = self.kernel_stamp();
                            }
                            newest = Some(r);
                        }
                        Ok(_) => {}
                        Err(e) => {
                            self.counters.parse_errors += 1;
                            first_error.get_or_insert(e);
                        }
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                // A previous reply's ICMP "port unreachable" (the controller went away).
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => continue,
                Err(e) => {
                    return Err(Error::<P>::Io {
                        op: "recv_from",
                        errno: errno_of(&e),
                    });
                }
            }
        }
        match (newest, first_error) {
            (Some(r), _) => Ok(Some(r)),
            (None, Some(e)) => Err(Error::<P>::Parse(e)),
            (None, None) => Ok(None),
        }
    }

    /// Waits until a fresh request arrives or CLOCK_MONOTONIC reaches `deadline_ns`
    /// (`Ok(None)`). A datagram that does not parse is returned as an error (the next call
    /// goes on waiting); repeated and old ones are counted and skipped.
    pub fn recv(&mut self, deadline_ns: u64) -> Result<Option<P::Request>, Error<P>> {
        loop {
            if let Some(r) = self.drain()? {
                return Ok(Some(r));
            }
            if monotonic_ns() >= deadline_ns || !self.poll_until(deadline_ns)? {
                // One last look: a datagram may have come in with the deadline.
                if let Some(r) = self.drain()? {
                    return Ok(Some(r));
                }
                self.counters.timeouts += 1;
                return Ok(None);
            }
        }
    }

    /// Replies to the pending request: `write` puts the protocol's reply into the send buffer
    /// and returns what it answered (RSI's IPOC, EGM's seqno) and the length; the reply goes
    /// to the address the request came from.
    pub fn reply_with<R>(
        &mut self,
        write: impl FnOnce(&mut P, &mut [u8]) -> Result<(R, usize), ReplyError<P::WriteError>>,
    ) -> Result<R, Error<P>> {
        let (answered, n) = write(&mut self.host, &mut self.tx)?;
        let Some(peer) = self.peer else {
            return Err(Error::<P>::Reply(ReplyError::NoRequest));
        };
        let msg = self.tx.get(..n).unwrap_or(&[]);
        match self.socket.send_to(msg, peer) {
            Ok(sent) if sent == n => {
                self.counters.sent += 1;
                Ok(answered)
            }
            Ok(sent) => {
                self.counters.send_errors += 1;
                Err(Error::<P>::ShortSend { sent, len: n })
            }
            Err(e) => {
                self.counters.send_errors += 1;
                Err(Error::<P>::Io {
                    op: "send_to",
                    errno: errno_of(&e),
                })
            }
        }
    }
}
