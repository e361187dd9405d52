//! A fixed transmit buffer that collects whole messages until they are written to the port.
//!
//! Runs in the control loop: never allocates after construction; a full buffer is an error
//! ([`LinkError::TxFull`]), never a panic.

use crate::ddcmp::FrameSink;
use crate::error::LinkError;

/// Bytes waiting to be written.
pub struct TxBuf {
    buf: Box<[u8]>,
    start: usize,
    end: usize,
}

impl std::fmt::Debug for TxBuf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TxBuf")
            .field("pending", &self.pending().len())
            .finish()
    }
}

impl TxBuf {
    pub fn with_capacity(cap: usize) -> Self {
        Self {
            buf: vec![0u8; cap].into_boxed_slice(),
            start: 0,
            end: 0,
        }
    }

    /// Bytes not yet written.
    pub fn pending(&self) -> &[u8] {
        &self.buf[self.start..self.end]
    }

    /// Marks `n` pending bytes as written.
    pub fn consume(&mut self, n: usize) {
        self.start = (self.start + n).min(self.end);
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
        }
    }

    pub fn clear(&mut self) {
        self.start = 0;
        self.end = 0;
    }
}

impl FrameSink for TxBuf {
    fn send(&mut self, _now_ns: u64, frame: &[u8]) -> Result<(), LinkError> {
        if self.buf.len() - self.end < frame.len() && self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        let free = self.buf.len() - self.end;
        if free < frame.len() {
            return Err(LinkError::TxFull {
                needed: frame.len(),
                free,
            });
        }
        self.buf[self.end..self.end + frame.len()].copy_from_slice(frame);
        self.end += frame.len();
        Ok(())
    }
}
