//! servo-rsi: KUKA's Robot Sensor Interface (RSI) over UDP, both ends. Every cycle (4 or 12 ms)
//! the controller sends `<Rob>` (its pose, its late-reply counter, and the cycle's stamp IPOC);
//! the host must answer `<Sen>` with its correction and the same IPOC before the next cycle, or
//! the controller counts the reply late and, after the ETHERNET object's `Timeout` late replies
//! in a row, stops RSI.
//!
//! Layers, each in its own module: [`xml`] (a bounded, non-allocating scanner built from
//! quick-xml's parsers), [`rob`] (the controller's message: parse and write), [`sen`] (the
//! host's reply and the [`SenConfig`] that names it: write and parse), [`host`] (the host's
//! protocol state and counters, sans I/O), [`driver`] (the host on a UDP socket), [`limits`]
//! (the cycle, and limits per second turned into steps per tick). The simulator (`rsi-sim`)
//! uses the same code for the controller's end.
//!
//! Everything after construction ([`RsiHost::new`], [`UdpHost::bind`]) is usable from a
//! real-time thread: nothing allocates (`tests/no_alloc.rs`), blocks other than the receive
//! with a deadline, or panics.
//!
//! # Examples
//!
//! ```
//! use servo_rsi::{HostConfig, RsiCycle, RsiHost, parse_sen};
//!
//! let mut host = RsiHost::new(HostConfig::cartesian(RsiCycle::Ms4)).unwrap();
//! let rob = br#"<Rob Type="KUKA"><RIst X="445" Y="0" Z="890" A="180" B="0" C="180"/>
//!               <Delay D="0"/><IPOC>4208138240</IPOC></Rob>"#;
//! let req = host.on_datagram(0, rob).unwrap();
//! assert_eq!(req.rob.rist.x, 445.0);
//! let mut out = [0u8; 512];
//! let (ipoc, n) = host.reply(&[0.1, 0.0, 0.0, 0.0, 0.0, 0.0], &mut out).unwrap();
//! assert_eq!(ipoc, 4208138240);
//! let sen = parse_sen(&host.config().sen, &out[..n]).unwrap();
//! assert_eq!((sen.ipoc, sen.korr[0]), (4208138240, Some(0.1)));
//! ```

pub mod driver;
pub mod error;
pub mod host;
pub mod limits;
pub mod pose;
pub mod rob;
pub mod sen;
pub mod writer;
pub mod xml;

/// The generic host (its driver, errors and control-link parts) the protocol builds on.
pub use servo_udp_host as udp_host;

pub use driver::{Arrival, DriverCounters, MAX_DATAGRAM, UdpHost};
pub use error::{
    ConfigError, DriverError, Element, OpenError, ParseError, ReplyError, WriteError, XmlError,
    XmlErrorKind,
};
pub use host::{HostConfig, HostCounters, Request, RsiHost, Sequence};
pub use limits::{RateLimit, RsiCycle, TickLimit, per_second, per_tick};
pub use pose::{CART_KEYS, JOINT_KEYS, Joints, Pose};
pub use rob::{RobMsg, parse_rob, write_rob};
pub use sen::{KorrKind, SenConfig, SenMsg, parse_sen, write_sen};
