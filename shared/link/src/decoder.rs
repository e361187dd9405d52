//! Streaming DDCMP decoder: takes bytes in any chunking, finds messages, checks both CRCs and
//! resynchronises after garbage.
//!
//! Rules: bytes before a SOH or ENQ are skipped (one resync per run of skipped bytes); a header
//! whose CRC fails is abandoned and the scan restarts at its next byte; a data message whose
//! header is good but whose data CRC fails is also rescanned from the byte after its SOH, so a
//! message cut short does not take the good one after it down too; a COUNT above 512 is "message
//! too long" and rescanned the same way.
//!
//! Memory is one fixed buffer of twice the largest message, allocated once in [`Decoder::new`].
//! Runs in the control loop: never allocates after construction, never blocks, never panics.

use crate::crc::crc16;
use crate::frame::{Control, ControlKind, DataHeader, ENQ, HEADER_LEN, MAX_DATA, MAX_FRAME, SOH};

/// What the decoder found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decoded<'a> {
    /// A control message with good CRC.
    Control(Control),
    /// A data message with good header and data CRC.
    Data {
        header: DataHeader,
        payload: &'a [u8],
    },
    /// A data message header was good but its data failed the CRC (NAK reason 2).
    DataCrcError { header: DataHeader },
    /// A header starting with SOH or ENQ failed its CRC (NAK reason 1 for a data header).
    HeaderCrcError { first: u8 },
    /// A data header announced more than 512 bytes (NAK reason 16).
    TooLong { count: u16 },
    /// A control header with good CRC but unknown type, or a data header with COUNT 0 (NAK 17).
    HeaderFormat { first: u8, kind: u8 },
    /// `bytes` bytes that start no message were skipped.
    Garbage { bytes: usize },
}

/// Decoder counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderCounters {
    pub control: u64,
    pub data: u64,
    pub header_crc_errors: u64,
    pub data_crc_errors: u64,
    pub too_long: u64,
    pub header_format: u64,
    /// Runs of skipped bytes, plus rescans after a bad header or bad data.
    pub resyncs: u64,
    pub garbage_bytes: u64,
}

const CAP: usize = 2 * MAX_FRAME;

/// The streaming decoder.
pub struct Decoder {
    buf: Box<[u8]>,
    len: usize,
    /// Bytes at the front to drop before the next scan (the message last returned).
    consumed: usize,
    counters: DecoderCounters,
}

impl std::fmt::Debug for Decoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Decoder")
            .field("buffered", &self.len)
            .field("counters", &self.counters)
            .finish()
    }
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    pub fn new() -> Self {
        Self {
            buf: vec![0u8; CAP].into_boxed_slice(),
            len: 0,
            consumed: 0,
            counters: DecoderCounters::default(),
        }
    }

    pub fn counters(&self) -> DecoderCounters {
        self.counters
    }

    /// Bytes held waiting for the rest of a message.
    pub fn buffered(&self) -> usize {
        self.len - self.consumed
    }

    /// Forgets buffered bytes (link restart).
    pub fn reset(&mut self) {
        self.len = 0;
        self.consumed = 0;
    }

    /// Feeds `bytes` and calls `on` for everything found, in order.
    pub fn feed(&mut self, mut bytes: &[u8], mut on: impl FnMut(Decoded<'_>)) {
        while !bytes.is_empty() {
            self.compact();
            let n = bytes.len().min(CAP - self.len);
            self.buf[self.len..self.len + n].copy_from_slice(&bytes[..n]);
            self.len += n;
            bytes = &bytes[n..];
            while let Some(d) = self.next() {
                on(d);
            }
        }
    }

    fn compact(&mut self) {
        if self.consumed > 0 {
            self.buf.copy_within(self.consumed..self.len, 0);
            self.len -= self.consumed;
            self.consumed = 0;
        }
    }

    /// Drops `n` bytes at the front now (they are not borrowed by anything returned).
    fn drop_front(&mut self, n: usize) {
        self.consumed += n;
    }

    fn next(&mut self) -> Option<Decoded<'_>> {
        let start = self.consumed;
        let avail = &self.buf[start..self.len];
        if avail.is_empty() {
            return None;
        }
        // Skip to the next possible message start.
        let skip = avail
            .iter()
            .position(|&b| b == SOH || b == ENQ)
            .unwrap_or(avail.len());
        if skip > 0 {
            self.drop_front(skip);
            self.counters.resyncs += 1;
            self.counters.garbage_bytes += skip as u64;
            return Some(Decoded::Garbage { bytes: skip });
        }
        let avail_len = avail.len();
        if avail_len < HEADER_LEN {
            return None;
        }
        let mut h = [0u8; HEADER_LEN];
        h.copy_from_slice(&avail[..HEADER_LEN]);
        let first = h[0];
        if crc16(&h) != 0 {
            self.drop_front(1);
            self.counters.header_crc_errors += 1;
            self.counters.resyncs += 1;
            return Some(Decoded::HeaderCrcError { first });
        }
        if first == ENQ {
            let Some(kind) = ControlKind::from_byte(h[1]) else {
                self.drop_front(1);
                self.counters.header_format += 1;
                self.counters.resyncs += 1;
                return Some(Decoded::HeaderFormat { first, kind: h[1] });
            };
            let c = Control {
                kind,
                subtype: h[2] & 0x3F,
                flags: h[2] & 0xC0,
                resp: h[3],
                num: h[4],
                addr: h[5],
            };
            self.drop_front(HEADER_LEN);
            self.counters.control += 1;
            return Some(Decoded::Control(c));
        }
        let count = h[1] as u16 | (((h[2] & 0x3F) as u16) << 8);
        let header = DataHeader {
            count,
            flags: h[2] & 0xC0,
            resp: h[3],
            num: h[4],
            addr: h[5],
        };
        if count as usize > MAX_DATA {
            self.drop_front(1);
            self.counters.too_long += 1;
            self.counters.resyncs += 1;
            return Some(Decoded::TooLong { count });
        }
        if count == 0 {
            self.drop_front(1);
            self.counters.header_format += 1;
            self.counters.resyncs += 1;
            return Some(Decoded::HeaderFormat { first, kind: 0 });
        }
        let total = HEADER_LEN + count as usize + 2;
        if avail_len < total {
            return None;
        }
        if crc16(&self.buf[start + HEADER_LEN..start + total]) != 0 {
            self.drop_front(1);
            self.counters.data_crc_errors += 1;
            self.counters.resyncs += 1;
            return Some(Decoded::DataCrcError { header });
        }
        self.consumed += total;
        self.counters.data += 1;
        let payload = &self.buf[start + HEADER_LEN..start + HEADER_LEN + count as usize];
        Some(Decoded::Data { header, payload })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{encode_data, strt};

    fn collect(d: &mut Decoder, bytes: &[u8]) -> Vec<String> {
        let mut v = Vec::new();
        d.feed(bytes, |x| {
            v.push(match x {
                Decoded::Data { payload, header } => format!("data {} {:?}", header.num, payload),
                other => format!("{other:?}"),
            })
        });
        v
    }

    #[test]
    fn byte_at_a_time() {
        let mut d = Decoder::new();
        let mut f = [0u8; 64];
        let n = encode_data(&mut f, 0, 0, 1, 1, b"hello").unwrap();
        let mut out = Vec::new();
        for b in &f[..n] {
            out.extend(collect(&mut d, std::slice::from_ref(b)));
        }
        assert_eq!(out, vec!["data 1 [104, 101, 108, 108, 111]".to_string()]);
        assert_eq!(d.buffered(), 0);
    }

    #[test]
    fn truncated_data_does_not_take_the_next_message_down() {
        let mut d = Decoder::new();
        let mut a = [0u8; 64];
        let na = encode_data(&mut a, 0, 0, 1, 1, b"0123456789").unwrap();
        let mut wire = a[..na - 4].to_vec(); // cut short
        wire.extend_from_slice(&strt(1));
        let mut b = [0u8; 64];
        let nb = encode_data(&mut b, 0, 0, 2, 1, b"ok").unwrap();
        wire.extend_from_slice(&b[..nb]);
        let out = collect(&mut d, &wire);
        assert!(out.iter().any(|s| s.starts_with("DataCrcError")), "{out:?}");
        assert!(out.iter().any(|s| s.contains("Strt")), "{out:?}");
        assert_eq!(out.last().unwrap(), "data 2 [111, 107]");
    }

    #[test]
    fn too_long_and_zero_count_are_rejected() {
        let mut d = Decoder::new();
        let mut h = [SOH, 0x01, 0x02, 0, 1, 1, 0, 0]; // count 513
        let c = crc16(&h[..6]).to_le_bytes();
        h[6..].copy_from_slice(&c);
        let out = collect(&mut d, &h);
        assert_eq!(out[0], "TooLong { count: 513 }");
        let mut z = [SOH, 0, 0, 0, 1, 1, 0, 0];
        let c = crc16(&z[..6]).to_le_bytes();
        z[6..].copy_from_slice(&c);
        let out = collect(&mut d, &z);
        assert!(out.iter().any(|s| s.starts_with("HeaderFormat")), "{out:?}");
    }

    #[test]
    fn large_garbage_is_bounded() {
        let mut d = Decoder::new();
        let garbage = vec![0x55u8; 10_000];
        let out = collect(&mut d, &garbage);
        assert!(!out.is_empty());
        assert_eq!(d.buffered(), 0);
        assert_eq!(d.counters().garbage_bytes, 10_000);
    }
}
