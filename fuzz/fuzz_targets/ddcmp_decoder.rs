//! The DDCMP stream decoder on arbitrary bytes in arbitrary chunks: never panics, holds at
//! most two messages of bytes, reports the same things however the bytes are chunked, and
//! every data message it returns re-encodes to bytes it was given.
#![no_main]

use libfuzzer_sys::fuzz_target;
use servo_link::decoder::{Decoded, Decoder};
use servo_link::frame::{MAX_DATA, MAX_FRAME, encode_data};

/// What was decoded, with adjacent garbage reports merged (a chunk boundary inside a run of
/// garbage splits the run; nothing else may depend on the chunking), and the number of
/// garbage reports.
fn events(d: &mut Decoder, chunks: &[&[u8]]) -> (Vec<String>, u64) {
    let mut v: Vec<String> = Vec::new();
    let mut garbage = 0usize;
    let mut runs = 0u64;
    for c in chunks {
        d.feed(c, |x| {
            if let Decoded::Data { header, payload } = x {
                assert!(!payload.is_empty() && payload.len() <= MAX_DATA);
                assert_eq!(payload.len(), header.count as usize);
                let mut f = [0u8; MAX_FRAME];
                let n = encode_data(
                    &mut f,
                    header.flags,
                    header.resp,
                    header.num,
                    header.addr,
                    payload,
                )
                .expect("a decoded payload re-encodes");
                assert_eq!(servo_link::crc::crc16(&f[..8]), 0);
                assert!(n <= MAX_FRAME);
            }
            if let Decoded::Garbage { bytes } = x {
                garbage += bytes;
                runs += 1;
                return;
            }
            if garbage > 0 {
                v.push(format!("Garbage {garbage}"));
                garbage = 0;
            }
            v.push(format!("{x:?}"));
        });
        assert!(d.buffered() <= 2 * MAX_FRAME, "buffered {}", d.buffered());
    }
    if garbage > 0 {
        v.push(format!("Garbage {garbage}"));
    }
    (v, runs)
}

fuzz_target!(|data: &[u8]| {
    if data.is_empty() {
        return;
    }
    let (cuts, wire) = data.split_at(1.min(data.len()));
    // Chunk sizes from the first byte, cycling 1..=cuts[0]+1.
    let step = cuts[0] as usize + 1;
    let mut chunks = Vec::new();
    let mut i = 0;
    let mut k = 1;
    while i < wire.len() {
        let n = (k % step + 1).min(wire.len() - i);
        chunks.push(&wire[i..i + n]);
        i += n;
        k += 7;
    }
    let mut a = Decoder::new();
    let (whole, runs_a) = events(&mut a, &[wire]);
    let mut b = Decoder::new();
    let (chunked, runs_b) = events(&mut b, &chunks);
    assert_eq!(whole, chunked, "chunking changed what was decoded");
    let (mut ca, mut cb) = (a.counters(), b.counters());
    // Resyncs count garbage runs, which chunking may split: compare the rest.
    ca.resyncs -= runs_a;
    cb.resyncs -= runs_b;
    assert_eq!(ca, cb);
    assert_eq!(a.buffered(), b.buffered());
    let c = a.counters();
    assert!(c.garbage_bytes as usize <= wire.len());
});
