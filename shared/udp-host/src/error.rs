//! The driver's errors, generic over the protocol's parse (`P`) and write (`W`) errors. Every
//! one the real-time path can return is `Copy` with structured fields, so the control loop can
//! return and log it without allocating; only [`OpenError`], met before the loop, carries text.

use thiserror::Error;

/// The host could not reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ReplyError<W> {
    #[error("no request to answer: each request is answered once")]
    NoRequest,
    #[error(transparent)]
    Write(#[from] W),
}

/// Errors of the UDP host driver in the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum DriverError<P, W> {
    #[error("UDP {op} failed: errno {errno}")]
    Io { op: &'static str, errno: i32 },
    #[error("datagram from the controller unreadable: {0}")]
    Parse(P),
    #[error(transparent)]
    Reply(#[from] ReplyError<W>),
    #[error("sent {sent} of {len} bytes")]
    ShortSend { sent: usize, len: usize },
}

/// Binding the host's socket failed (before the loop: may carry text).
#[derive(Debug, Error)]
pub enum OpenError {
    #[error("cannot bind UDP {addr}: {source}")]
    Bind {
        addr: std::net::SocketAddr,
        source: std::io::Error,
    },
    #[error("cannot configure UDP socket {addr}: {op}: {source}")]
    Configure {
        addr: std::net::SocketAddr,
        op: &'static str,
        source: std::io::Error,
    },
}
