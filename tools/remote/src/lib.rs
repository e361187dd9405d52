//! A cell seen from other machines, over Zenoh: the key space `servo-bridge` publishes under,
//! the records it carries (JSON, each stamped with the bridge's wall clock), its session built
//! from `[bridge]`, and the desk side (`servo status --remote`, `servo record --remote`): the
//! cells that are up, a cell's status, its streams, its commands.
//!
//! Nothing here runs in the control process: the bridge is one more iceoryx2 subscriber in a
//! process of its own.

pub mod desk;
pub mod keys;
pub mod records;
pub mod session;

pub use desk::Desk;
pub use records::{CellInfo, CommandAnswer, Sent};
