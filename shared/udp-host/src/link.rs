//! What a real-time control link on a UDP robot's host does whatever the protocol (control's
//! `RsiLink` and `EgmLink` build on it): wait for the first request, poll for the next one and
//! sort what came (a request, nothing, an unreadable datagram, a lost socket), keep the arm's
//! newest pose and joints from the requests and hand them out once asked for.
//!
//! Real time: after construction nothing here allocates, blocks (but the receive with its
//! deadline) or panics.

use std::net::SocketAddr;

use crate::driver::{DriverCounters, Error, UdpHost};
use crate::{ExchangeCounts, HostProtocol};

/// `[link.<robot>] listen` as an address; the error names the key.
pub fn listen_addr(key: &str, listen: &str) -> Result<SocketAddr, String> {
    listen.parse().map_err(|e| format!("{key} {listen:?}: {e}"))
}

/// Waits for the controller's first fresh request until `deadline_ns`, skipping datagrams
/// that do not parse; `Ok(None)` at the deadline.
pub fn first_request<P: HostProtocol>(
    host: &mut UdpHost<P>,
    deadline_ns: u64,
) -> Result<Option<P::Request>, Error<P>> {
    loop {
        match host.recv(deadline_ns) {
            Err(crate::DriverError::Parse(_)) => continue,
            r => return r,
        }
    }
}

/// The counters every UDP robot's link reports in `control-summary.json` (EGM's and RSI's),
/// from the driver's `d` and the host's `x`: requests and replies,
/// repeated requests as duplicates, old ones and gaps as out of sequence, unreadable
/// datagrams and socket errors as protocol errors, and the datagrams both ways.
pub fn host_link_counters(
    d: DriverCounters,
    x: ExchangeCounts,
    io_errors: u64,
) -> servo_report::HostLinkCounters {
    servo_report::HostLinkCounters {
        requests: x.requests,
        replies: x.replies,
        duplicates: x.repeated,
        out_of_sequence: x.old + x.gaps,
        protocol_errors: x.parse_errors + io_errors + d.send_errors,
        data_sent: d.sent,
        data_received: d.datagrams,
        ..Default::default()
    }
}

/// What one poll of the host saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Polled<R> {
    /// A fresh request.
    Request(R),
    /// Nothing before the deadline.
    Idle,
    /// A datagram that did not parse.
    Unreadable,
    /// The socket failed (counted in [`LinkState::io_errors`]).
    Lost,
}

/// The link's view of the arm, from the requests: its newest pose (`T`) and joints, how many
/// requests came, and the ask for the pose the next request answers.
#[derive(Debug, Clone, Copy)]
pub struct LinkState<T> {
    /// The newest request's pose.
    pub pose: T,
    /// The newest request's joints, degrees (when it had them).
    pub joints_deg: [f64; 6],
    /// Fresh requests taken.
    pub requests: u64,
    /// Socket errors of the polls.
    pub io_errors: u64,
    /// The request count when the arm's pose was asked for.
    asked_at: Option<u64>,
}

impl<T: Copy> LinkState<T> {
    pub fn new(pose: T) -> Self {
        Self {
            pose,
            joints_deg: [0.0; 6],
            requests: 0,
            io_errors: 0,
            asked_at: None,
        }
    }

    /// Polls `host` until `deadline_ns`.
    pub fn poll<P: HostProtocol>(
        &mut self,
        host: &mut UdpHost<P>,
        deadline_ns: u64,
    ) -> Polled<P::Request> {
        match host.recv(deadline_ns) {
            Ok(Some(r)) => Polled::Request(r),
            Ok(None) => Polled::Idle,
            Err(crate::DriverError::Parse(_)) => Polled::Unreadable,
            Err(_) => {
                self.io_errors += 1;
                Polled::Lost
            }
        }
    }

    /// A fresh request came, with the arm's pose and joints when it had them.
    pub fn take(&mut self, pose: Option<T>, joints_deg: Option<[f64; 6]>) {
        self.requests += 1;
        if let Some(p) = pose {
            self.pose = p;
        }
        if let Some(j) = joints_deg {
            self.joints_deg = j;
        }
    }

    /// Asks for the arm's pose: the next request answers it.
    pub fn ask(&mut self) -> bool {
        self.asked_at = Some(self.requests);
        true
    }

    /// The pose and joints asked for, once a request came after the ask.
    pub fn answer(&mut self) -> Option<(T, [f64; 6])> {
        let asked = self.asked_at?;
        if self.requests <= asked {
            return None;
        }
        self.asked_at = None;
        Some((self.pose, self.joints_deg))
    }
}
