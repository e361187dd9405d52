//! Turns fuzz input into plausible serial-line traffic: raw garbage, control messages and
//! data messages with correct CRCs (ALTER, terminal text or arbitrary payloads), and the
//! faults a lab line shows (flipped bits, truncation, duplication), plus time steps. Correct
//! CRCs let the fuzzer reach the link and application layers instead of stopping at the CRC.

use servo_link::frame::{Control, ControlKind, MAX_DATA, encode_data};

/// One step of a scripted line.
#[derive(Debug, Clone)]
pub enum Step {
    /// Bytes arriving in one read.
    Bytes(Vec<u8>),
    /// Time passes (ns).
    Advance(u64),
}

/// Reads bytes from the fuzz input; zeros once it is used up.
pub struct Input<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Input<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }
    pub fn done(&self) -> bool {
        self.pos >= self.data.len()
    }
    pub fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        b
    }
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
    pub fn bytes(&mut self, n: usize) -> &'a [u8] {
        let start = self.pos.min(self.data.len());
        let end = (start + n).min(self.data.len());
        self.pos = start + n;
        &self.data[start..end]
    }
}

const WORDS: [&[u8]; 8] = [
    b"WHERE\r",
    b"STATUS\r",
    b"ALTER\r",
    b"ALTOFF\r",
    b"HELP\r",
    b"ALTON\n",
    b"\r\n",
    b" where  x y z\r",
];

/// The script for `data`, at most `max_steps` steps.
pub fn script(data: &[u8], max_steps: usize) -> Vec<Step> {
    let mut inp = Input::new(data);
    let mut steps: Vec<Step> = Vec::new();
    let mut next_num: u8 = 1;
    while !inp.done() && steps.len() < max_steps {
        let op = inp.u8();
        match op % 10 {
            0 => {
                let n = (inp.u8() % 40) as usize;
                steps.push(Step::Bytes(inp.bytes(n).to_vec()));
            }
            1 => {
                let kinds = [
                    ControlKind::Ack,
                    ControlKind::Nak,
                    ControlKind::Rep,
                    ControlKind::Strt,
                    ControlKind::Stack,
                ];
                let kind = kinds[(inp.u8() % 5) as usize];
                let c = Control {
                    kind,
                    subtype: inp.u8(),
                    flags: inp.u8(),
                    resp: inp.u8(),
                    num: inp.u8(),
                    addr: 1,
                };
                steps.push(Step::Bytes(servo_link::frame::control_bytes(&c).to_vec()));
            }
            2..=4 => {
                let sel = inp.u8();
                let mut payload: Vec<u8> = match sel % 6 {
                    0 => {
                        let mut p = vec![1u8, 1];
                        p.extend_from_slice(inp.bytes(6));
                        p
                    }
                    1 => {
                        let mut p = vec![1u8, 2];
                        p.extend_from_slice(inp.bytes(14));
                        p
                    }
                    2 => vec![1u8, 3],
                    3 => {
                        let mut p = vec![1u8, 0x7F];
                        p.extend_from_slice(inp.bytes(2));
                        p
                    }
                    4 => {
                        let mut p = vec![0u8];
                        p.extend_from_slice(WORDS[(inp.u8() % 8) as usize]);
                        p
                    }
                    _ => {
                        let n = (inp.u8() as usize % 64).max(1);
                        inp.bytes(n).to_vec()
                    }
                };
                if payload.is_empty() {
                    payload.push(0);
                }
                payload.truncate(MAX_DATA);
                // Mostly in sequence (what a live peer sends), sometimes any number.
                let num = if op & 0x80 == 0 {
                    let n = next_num;
                    next_num = next_num.wrapping_add(1);
                    n
                } else {
                    inp.u8()
                };
                let resp = inp.u8();
                let mut frame = vec![0u8; payload.len() + 10];
                let n = encode_data(&mut frame, 0xC0, resp, num, 1, &payload)
                    .expect("payload length is 1..=512");
                frame.truncate(n);
                steps.push(Step::Bytes(frame));
            }
            5 => {
                // Flip one bit of the last message.
                let bit = inp.u16() as usize;
                if let Some(Step::Bytes(b)) = steps.last_mut()
                    && !b.is_empty()
                {
                    let i = (bit / 8) % b.len();
                    b[i] ^= 1 << (bit % 8);
                }
            }
            6 => {
                // Cut the last message short.
                let keep = inp.u8() as usize;
                if let Some(Step::Bytes(b)) = steps.last_mut() {
                    let k = keep % (b.len() + 1);
                    b.truncate(k);
                }
            }
            7 => {
                // Send the last message again.
                if let Some(s @ Step::Bytes(_)) = steps.last().cloned() {
                    steps.push(s);
                }
            }
            8 => {
                // Swap the last two messages.
                let n = steps.len();
                if n >= 2 {
                    steps.swap(n - 1, n - 2);
                }
            }
            _ => {
                // Up to ~0.5 s, so timers (REP, deadlines, miss policy) fire.
                let ms = inp.u16() as u64 % 500;
                steps.push(Step::Advance(ms * 1_000_000 + 1));
            }
        }
    }
    steps
}
