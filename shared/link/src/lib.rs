//! servo-link: everything that crosses the serial line between the host and the VAL II, for
//! both ends: DDCMP framing and the link state machine, the ALTER application layer of the
//! reconstructed profile, the terminal text channel, and the host driver the control process
//! uses. The simulator (`valii-sim`) uses the same code for the controller's end.
//!
//! Layers, each in its own module: [`crc`] (CRC-16/ARC), [`frame`] (message formats),
//! [`decoder`] (streaming decoder), [`ddcmp`] (link state machine), [`alter`] (ALTER and
//! terminal messages), [`correction`] (units and quantisation), [`host`] (the host's protocol
//! logic, sans I/O), [`driver`] (the host driver on a serial port or pseudo-terminal).
//!
//! Everything below [`driver::HostDriver::open`] is usable from a real-time thread: buffers are
//! allocated at construction, nothing allocates, blocks (other than the read with a deadline)
//! or panics afterwards.

pub mod alter;
pub mod capture;
pub mod clock;
pub mod correction;
pub mod crc;
pub mod ddcmp;
pub mod decoder;
pub mod driver;
pub mod error;
pub mod frame;
pub mod host;
pub mod replay;
pub mod txbuf;
pub mod where_answer;
pub mod wire;

pub use clock::monotonic_ns;
pub use correction::{Correction, Quantised, Units};
pub use ddcmp::{Ddcmp, DdcmpConfig, FrameSink, LinkCounters, LinkEvent, LinkState};
pub use driver::HostDriver;
pub use error::{AppError, FrameError, LinkError, OpenError};
pub use host::{AlterState, DriverCounters, DriverState, Event, HostLink};
