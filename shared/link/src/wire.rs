//! Time on the wire: how long bytes take at a baud rate with 8N1 framing (10 bit times per
//! byte), and the per-tick budget of the reconstructed ALTER profile.

use crate::alter::{ALT_DATA_LEN, ALT_REQ_LEN};
use crate::frame::DATA_OVERHEAD;

/// Bits on the wire per byte at 8N1: start, 8 data, stop.
pub const BITS_PER_BYTE: u64 = 10;

/// Nanoseconds `bytes` bytes occupy the line at `baud`.
pub fn byte_time_ns(baud: u32, bytes: usize) -> u64 {
    (bytes as u64 * BITS_PER_BYTE * 1_000_000_000) / baud.max(1) as u64
}

/// Bytes of one ALT_REQ message on the wire.
pub const REQ_FRAME_BYTES: usize = DATA_OVERHEAD + ALT_REQ_LEN;
/// Bytes of one ALT_DATA message on the wire.
pub const DATA_FRAME_BYTES: usize = DATA_OVERHEAD + ALT_DATA_LEN;

/// Wire time of a request plus its reply at `baud`, nanoseconds.
pub fn exchange_ns(baud: u32) -> u64 {
    byte_time_ns(baud, REQ_FRAME_BYTES) + byte_time_ns(baud, DATA_FRAME_BYTES)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budget_per_baud() {
        assert_eq!(REQ_FRAME_BYTES, 18);
        assert_eq!(DATA_FRAME_BYTES, 26);
        // 19200 baud: 44 bytes = 22.9 ms, inside 28 - 2 ms.
        assert_eq!(exchange_ns(19200) / 100_000, 229);
        // 9600 baud: 45.8 ms, more than a tick.
        assert!(exchange_ns(9600) > 28_000_000);
    }
}
