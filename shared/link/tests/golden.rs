//! Golden byte tests: every message of the reconstructed profile, byte for byte, against values
//! computed independently (a bitwise CRC-16/ARC in Python, see docs/ALTER.md).

use servo_link::alter::{self, AltData, AltReq};
use servo_link::crc::crc16;
use servo_link::frame::{self, Control, ControlKind, encode_data};

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

fn data(resp: u8, num: u8, payload: &[u8]) -> Vec<u8> {
    let mut out = [0u8; 600];
    let n = encode_data(&mut out, 0, resp, num, 1, payload).unwrap();
    out[..n].to_vec()
}

#[test]
fn crc_check_value() {
    assert_eq!(crc16(b"123456789"), 0xBB3D);
}

#[test]
fn start_message() {
    assert_eq!(frame::strt(1).to_vec(), hex("05 06 C0 00 00 01 75 95"));
    assert_eq!(frame::stack(1).to_vec(), hex("05 07 C0 00 00 01 48 55"));
}

#[test]
fn control_messages() {
    let ack = Control {
        kind: ControlKind::Ack,
        subtype: 0,
        flags: 0,
        resp: 7,
        num: 0,
        addr: 1,
    };
    assert_eq!(
        frame::control_bytes(&ack).to_vec(),
        hex("05 01 00 07 00 01 4D 94")
    );
    let nak = Control {
        kind: ControlKind::Nak,
        subtype: 2,
        flags: 0,
        resp: 7,
        num: 0,
        addr: 1,
    };
    assert_eq!(
        frame::control_bytes(&nak).to_vec(),
        hex("05 02 02 07 00 01 08 2C")
    );
}

#[test]
fn alt_req() {
    let m = AltReq {
        tick: 0x0102,
        mode: 3,
        status: alter::STATUS_PREV_MISSED,
        misses: 1,
    }
    .encode();
    assert_eq!(
        data(0, 1, &m),
        hex("81 08 00 00 01 01 3F 80 01 01 02 01 03 02 01 00 4D 3A")
    );
}

#[test]
fn alt_data() {
    let m = AltData {
        tick: 0x0102,
        counts: [100, -100, 1, -1, 50, -50],
    }
    .encode();
    assert_eq!(
        data(1, 1, &m),
        hex("81 10 00 01 01 01 4E 42 01 02 02 01 64 00 9C FF 01 00 FF FF 32 00 CE FF 6B 64")
    );
}

#[test]
fn alt_off_and_err() {
    assert_eq!(
        data(2, 2, &alter::encode_off()),
        hex("81 02 00 02 02 01 06 B1 01 03 41 91")
    );
    assert_eq!(
        data(3, 4, &alter::encode_err(alter::ERR_LIMIT)),
        hex("81 04 00 03 04 01 DC D1 01 7F 02 00 31 44")
    );
}

#[test]
fn terminal_text() {
    assert_eq!(
        data(0, 1, b"\0WHERE\r"),
        hex("81 07 00 00 01 01 6B 81 00 57 48 45 52 45 0D AA 61")
    );
}
