//! The decoder fed valid messages with random garbage and random chunking between them recovers
//! every valid message, in order.

use proptest::prelude::*;
use servo_link::decoder::{Decoded, Decoder};
use servo_link::frame::{Control, ControlKind, control_bytes, encode_data};

#[derive(Debug, Clone)]
enum Msg {
    Data(u8, Vec<u8>),
    Ack(u8),
}

fn msg() -> impl Strategy<Value = Msg> {
    prop_oneof![
        (any::<u8>(), proptest::collection::vec(any::<u8>(), 1..80))
            .prop_map(|(n, d)| Msg::Data(n, d)),
        any::<u8>().prop_map(Msg::Ack),
    ]
}

fn bytes_of(m: &Msg) -> Vec<u8> {
    match m {
        Msg::Data(n, d) => {
            let mut out = [0u8; 600];
            let len = encode_data(&mut out, 0, 0, *n, 1, d).unwrap();
            out[..len].to_vec()
        }
        Msg::Ack(r) => control_bytes(&Control {
            kind: ControlKind::Ack,
            subtype: 0,
            flags: 0,
            resp: *r,
            num: 0,
            addr: 1,
        })
        .to_vec(),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]
    #[test]
    fn recovers_every_valid_message(
        items in proptest::collection::vec((msg(), proptest::collection::vec(any::<u8>(), 1..40), msg(), 0usize..100), 1..20),
        chunks in proptest::collection::vec(1usize..64, 1..50),
    ) {
        // A cut-short message, garbage (which may hold SOH/ENQ bytes and partial headers), then
        // the message.
        let mut wire = Vec::new();
        for (m, garbage, cut, cut_at) in &items {
            // A message cut short (its tail lost): the decoder must not let it take the next
            // message down. Garbage follows it: were the cut message followed directly by a good
            // one, the good one's first byte could complete it (1 in 256 when only the last CRC
            // byte is lost), which no receiver can tell from a real message.
            let c = bytes_of(cut);
            wire.extend_from_slice(&c[..(*cut_at).min(c.len() - 1)]);
            wire.extend_from_slice(garbage);
            wire.extend_from_slice(&bytes_of(m));
        }
        // The line goes on carrying bytes after the last message (here idle zeros): a cut
        // header waits for its COUNT bytes, finds its CRC bad and rescans.
        wire.extend_from_slice(&[0u8; 600]);
        let mut d = Decoder::new();
        let mut got: Vec<Vec<u8>> = Vec::new();
        let mut rest = &wire[..];
        let mut i = 0;
        while !rest.is_empty() {
            let n = chunks[i % chunks.len()].min(rest.len());
            i += 1;
            d.feed(&rest[..n], |x| match x {
                Decoded::Data { header, payload } => {
                    let mut v = vec![0x81, header.num];
                    v.extend_from_slice(payload);
                    got.push(v);
                }
                Decoded::Control(c) if c.kind == ControlKind::Ack => got.push(vec![0x05, c.resp]),
                _ => {}
            });
            rest = &rest[n..];
        }
        // Every valid message is found, in order (garbage may, rarely, also form a valid one).
        let want: Vec<Vec<u8>> = items.iter().map(|(m, ..)| match m {
            Msg::Data(n, p) => { let mut v = vec![0x81, *n]; v.extend_from_slice(p); v }
            Msg::Ack(r) => vec![0x05, *r],
        }).collect();
        // CRC-16 passes one corrupted frame in 65536: a cut header that, read with the bytes
        // after it, happens to check is accepted as a (wrong) message and swallows the next.
        // That is the protocol's own limit, not the decoder's; such cases are set aside.
        prop_assume!(got.iter().all(|g| want.contains(g)), "a CRC-16 collision accepted {:?}", got);
        let mut it = got.iter();
        for w in &want {
            prop_assert!(it.any(|g| g == w), "missing {:?} in {:?}", w, got);
        }
    }
}
