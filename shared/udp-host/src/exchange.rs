//! The request/reply bookkeeping every UDP robot host keeps, sans I/O: the datagrams and the
//! unreadable ones, the requests by their place in the sequence (fresh, after a gap, repeated,
//! old), the fresh request awaiting its reply and the ones superseded before they were
//! answered, and the replies. Each request is answered at most once. The protocol classifies
//! the sequence (RSI's IPOC step, EGM's wrapping seqno); this counts it.
//!
//! Real time: nothing here allocates, blocks or panics.

use crate::{ReplyError, Sequence};

/// The counts of [`Exchange`], cumulative since start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ExchangeCounts {
    /// Datagrams given to the host.
    pub datagrams: u64,
    /// Of those, unreadable as a request.
    pub parse_errors: u64,
    /// Fresh requests (first, next or after a gap).
    pub requests: u64,
    /// Gaps in the sequence (each counts once, however many cycles it spans).
    pub gaps: u64,
    /// Controller cycles never seen: the sum of the gaps' `missed`.
    pub missed: u64,
    /// A request's sequence number seen again.
    pub repeated: u64,
    /// A request older than the last one seen.
    pub old: u64,
    /// Fresh requests replaced by a newer one before they were answered.
    pub superseded: u64,
    /// Replies written.
    pub replies: u64,
}

/// The bookkeeping; `K` is what a reply needs of its request (RSI's IPOC, EGM's seqno and tm).
#[derive(Debug, Clone, Copy, Default)]
pub struct Exchange<K> {
    pending: Option<K>,
    counts: ExchangeCounts,
}

impl<K: Copy> Exchange<K> {
    pub fn new() -> Self {
        Self {
            pending: None,
            counts: ExchangeCounts::default(),
        }
    }

    pub fn counts(&self) -> ExchangeCounts {
        self.counts
    }

    /// The request waiting for its reply, if any.
    pub fn pending(&self) -> Option<K> {
        self.pending
    }

    /// Counts a datagram and whether it parsed.
    pub fn datagram<T, E>(&mut self, parsed: Result<T, E>) -> Result<T, E> {
        self.counts.datagrams += 1;
        if parsed.is_err() {
            self.counts.parse_errors += 1;
        }
        parsed
    }

    /// Counts a request of `sequence`; a fresh one (returns true) becomes the pending request
    /// `key`, superseding one not yet answered.
    pub fn request<M: Copy + Into<u64>>(&mut self, sequence: Sequence<M>, key: K) -> bool {
        match sequence {
            Sequence::Repeated => self.counts.repeated += 1,
            Sequence::Old => self.counts.old += 1,
            Sequence::First | Sequence::Next | Sequence::Gap { .. } => {
                if let Sequence::Gap { missed } = sequence {
                    self.counts.gaps += 1;
                    self.counts.missed += missed.into();
                }
                self.counts.requests += 1;
                if self.pending.is_some() {
                    self.counts.superseded += 1;
                }
                self.pending = Some(key);
                return true;
            }
        }
        false
    }

    /// Writes the reply to the pending request with `write` (its length, or the protocol's
    /// write error); returns the request answered and the length. A second call for the same
    /// request is [`ReplyError::NoRequest`].
    pub fn answer<W>(
        &mut self,
        write: impl FnOnce(K) -> Result<usize, W>,
    ) -> Result<(K, usize), ReplyError<W>> {
        let key = self.pending.ok_or(ReplyError::NoRequest)?;
        let n = write(key)?;
        self.pending = None;
        self.counts.replies += 1;
        Ok((key, n))
    }
}
