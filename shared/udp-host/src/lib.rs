//! servo-udp-host: the host end of a UDP robot protocol, once for every protocol whose
//! controller sends a request each cycle and waits for one answer (KUKA RSI, ABB EGM).
//!
//! A protocol implements [`HostProtocol`] (decode a datagram into a request, tell a fresh
//! request from a repeated or old one, its error and counter types) on its sans-I/O host
//! state, and gets [`UdpHost`]: the socket, the receive/poll loop that drains what is queued
//! and keeps the newest fresh request, the reply to where it came from, and the counters. The
//! protocol's own crate adds the typed reply (`<Sen>` with the IPOC echoed, `EgmSensor`, ...)
//! through [`UdpHost::reply_with`]; [`Exchange`] is the request/reply bookkeeping its host
//! state keeps. [`link`] holds what a control link on such a host does
//! whatever the protocol.
//!
//! Real time: [`UdpHost::bind`] allocates; afterwards nothing here allocates, blocks beyond
//! `ppoll`'s wait up to the deadline given, or panics.

pub mod driver;
pub mod error;
pub mod exchange;
pub mod link;

pub use driver::{Arrival, DriverCounters, MAX_DATAGRAM, UdpHost};
pub use error::{DriverError, OpenError, ReplyError};
pub use exchange::{Exchange, ExchangeCounts};

/// How a request's place in the controller's sequence (RSI's IPOC, EGM's seqno) relates to
/// the last one seen. `M` counts the cycles never seen (the sequence number's width).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sequence<M> {
    /// The first request since start.
    First,
    /// One step after the last.
    Next,
    /// Later than one step: `missed` controller cycles were never seen.
    Gap { missed: M },
    /// The same sequence number again (a duplicate datagram): not answered.
    Repeated,
    /// Older than the last one seen (reordered): not answered.
    Old,
}

impl<M> Sequence<M> {
    /// A request worth answering.
    pub fn is_fresh(&self) -> bool {
        matches!(self, Self::First | Self::Next | Self::Gap { .. })
    }
}

/// What differs between the UDP robot protocols on the host's side: the host's protocol
/// state, sans I/O. Its methods run in the real-time loop: they must not allocate, block or
/// panic.
pub trait HostProtocol {
    /// One message from the controller and how it fits the sequence.
    type Request: Copy;
    /// A datagram that is not a readable request.
    type ParseError: Copy;
    /// A reply that could not be written.
    type WriteError: Copy;
    /// The protocol's own counters.
    type Counters: Copy;

    /// Takes one datagram from the controller, received at `now_ns` (CLOCK_MONOTONIC).
    fn on_datagram(
        &mut self,
        now_ns: u64,
        datagram: &[u8],
    ) -> Result<Self::Request, Self::ParseError>;

    /// Whether `request` is worth answering (not repeated, not old).
    fn is_fresh(request: &Self::Request) -> bool;

    /// The counters, cumulative since start.
    fn counters(&self) -> Self::Counters;
}

/// A protocol's own driver type: a newtype of [`UdpHost`] over its host state that derefs to
/// it (so `recv`, `counters`, `local_addr`, ... are the generic driver's), to which the
/// protocol's crate adds its construction and its typed replies.
///
/// ```ignore
/// servo_udp_host::protocol_driver! {
///     /// The host end of RSI on UDP.
///     pub struct UdpHost(RsiHost);
/// }
/// ```
#[macro_export]
macro_rules! protocol_driver {
    ($(#[$meta:meta])* $vis:vis struct $name:ident($proto:ty);) => {
        $(#[$meta])*
        #[derive(Debug)]
        $vis struct $name($crate::UdpHost<$proto>);

        impl ::core::ops::Deref for $name {
            type Target = $crate::UdpHost<$proto>;
            fn deref(&self) -> &Self::Target {
                &self.0
            }
        }

        impl ::core::ops::DerefMut for $name {
            fn deref_mut(&mut self) -> &mut Self::Target {
                &mut self.0
            }
        }
    };
}
