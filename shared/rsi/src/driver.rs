//! The host driver: [`RsiHost`] on a UDP socket bound where the RSI PC side listens (the
//! ETHERNET object's `IP_NUMBER` and `PORT`); replies go to the address each request came from.
//!
//! The socket, the receive/poll loop and the counters are servo-udp-host's generic
//! [`servo_udp_host::UdpHost`] (reached through `Deref`: `recv`, `counters`, `local_addr`,
//! ...); this adds RSI's construction and its reply, `<Sen>` echoing the IPOC.
//!
//! [`UdpHost::bind`] allocates the socket and the buffers; afterwards every method is real-time
//! safe: no allocation, no blocking beyond `ppoll`'s wait up to the deadline given, no panic.

use std::io::ErrorKind;
use std::net::SocketAddr;

use crate::error::{ConfigError, DriverError, OpenError};
use crate::host::{HostConfig, RsiHost};

pub use servo_udp_host::{Arrival, DriverCounters, MAX_DATAGRAM};

servo_udp_host::protocol_driver! {
    /// The host end of RSI on UDP.
    pub struct UdpHost(RsiHost);
}

impl UdpHost {
    /// Binds `addr` (e.g. `0.0.0.0:49152`, or port 0 for any) and prepares the buffers. Not
    /// real-time: call before the loop.
    pub fn bind(addr: SocketAddr, config: HostConfig) -> Result<Self, OpenError> {
        let host = RsiHost::new(config).map_err(|e: ConfigError| OpenError::Configure {
            addr,
            op: "host configuration",
            source: std::io::Error::new(ErrorKind::InvalidInput, e.to_string()),
        })?;
        servo_udp_host::UdpHost::bind(addr, host).map(Self)
    }

    /// Replies to the pending request with `korr` (order of the configured kind's keys), to
    /// the address it came from; returns the IPOC echoed.
    pub fn reply(&mut self, korr: &[f64; 6]) -> Result<u64, DriverError> {
        self.0.reply_with(|host, tx| host.reply(korr, tx))
    }
}
