//! The host driver: [`EgmHost`] on a UDP socket bound where the controller's UCdevice sends
//! (its `Remote Address` and `Remote Port Number` in the Transmission Protocol configuration);
//! replies go to the address each request came from.
//!
//! The socket, the receive/poll loop and the counters are servo-udp-host's generic
//! [`servo_udp_host::UdpHost`] (reached through `Deref`: `recv`, `counters`, `local_addr`,
//! ...); this adds EGM's replies, a pose target or a path correction.
//!
//! [`UdpHost::bind`] allocates the socket and the buffers; afterwards every method is real-time
//! safe: no allocation, no blocking beyond `ppoll`'s wait up to the deadline given, no panic.

use std::net::SocketAddr;

use crate::error::{DriverError, OpenError};
use crate::host::EgmHost;
use crate::values::{PathCorr, PoseTarget};

pub use servo_udp_host::{Arrival, DriverCounters, MAX_DATAGRAM};

servo_udp_host::protocol_driver! {
    /// The host end of EGM on UDP.
    pub struct UdpHost(EgmHost);
}

impl UdpHost {
    /// Binds `addr` (e.g. `0.0.0.0:6510`, or port 0 for any) and prepares the buffers. Not
    /// real-time: call before the loop.
    pub fn bind(addr: SocketAddr) -> Result<Self, OpenError> {
        servo_udp_host::UdpHost::bind(addr, EgmHost::new()).map(Self)
    }

    /// Replies to the pending request with an `EgmSensor` pose target (and a speed reference
    /// when given), to the address it came from; returns the seqno answered.
    pub fn reply_pose(
        &mut self,
        target: &PoseTarget,
        speed: Option<&[f64; 6]>,
    ) -> Result<u32, DriverError> {
        self.0
            .reply_with(|host, tx| host.reply_pose(target, speed, tx))
    }

    /// Replies to the pending request with an `EgmSensorPathCorr`.
    pub fn reply_path_corr(&mut self, corr: &PathCorr) -> Result<u32, DriverError> {
        self.0.reply_with(|host, tx| host.reply_path_corr(corr, tx))
    }
}
