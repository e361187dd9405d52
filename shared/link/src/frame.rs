//! DDCMP message formats: the 8-byte control message and the data message (header, COUNT data
//! bytes, data CRC), their constants and their encoders.
//!
//! Encoders write into caller-provided slices: they never allocate and never panic (a slice too
//! small is an error).

use crate::crc::crc16;
use crate::error::FrameError;

/// Start of a data message.
pub const SOH: u8 = 0x81;
/// Start of a control message.
pub const ENQ: u8 = 0x05;
/// QSYNC flag, bit 6 of byte 2.
pub const QSYNC: u8 = 0x40;
/// SELECT flag, bit 7 of byte 2.
pub const SELECT: u8 = 0x80;
/// Largest data field accepted (V+ and VAL II: 512 bytes).
pub const MAX_DATA: usize = 512;
/// Header length of every message, CRC included.
pub const HEADER_LEN: usize = 8;
/// Bytes a data message adds around its data: header (8) and data CRC (2).
pub const DATA_OVERHEAD: usize = 10;
/// Largest message on the wire.
pub const MAX_FRAME: usize = DATA_OVERHEAD + MAX_DATA;

/// Types of control message (byte 1 after ENQ).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum ControlKind {
    Ack = 1,
    Nak = 2,
    Rep = 3,
    Strt = 6,
    Stack = 7,
}

impl ControlKind {
    /// The kind for a type byte, if it is one.
    pub fn from_byte(b: u8) -> Option<Self> {
        Some(match b {
            1 => Self::Ack,
            2 => Self::Nak,
            3 => Self::Rep,
            6 => Self::Strt,
            7 => Self::Stack,
            _ => return None,
        })
    }
}

/// NAK reasons (subtype of a NAK), as Adept V+ lists them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum NakReason {
    HeaderCrc = 1,
    DataCrc = 2,
    RepResponse = 3,
    BufferUnavailable = 8,
    ReceiverOverrun = 9,
    MessageTooLong = 16,
    HeaderFormat = 17,
}

impl NakReason {
    /// The reason for a subtype value, if it is one.
    pub fn from_byte(b: u8) -> Option<Self> {
        Some(match b {
            1 => Self::HeaderCrc,
            2 => Self::DataCrc,
            3 => Self::RepResponse,
            8 => Self::BufferUnavailable,
            9 => Self::ReceiverOverrun,
            16 => Self::MessageTooLong,
            17 => Self::HeaderFormat,
            _ => return None,
        })
    }
}

/// A decoded control message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Control {
    pub kind: ControlKind,
    /// Bits 5..0 of byte 2 (the NAK reason for a NAK, 0 otherwise).
    pub subtype: u8,
    /// Bits 7..6 of byte 2 (QSYNC, SELECT).
    pub flags: u8,
    pub resp: u8,
    pub num: u8,
    pub addr: u8,
}

/// The header of a decoded data message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DataHeader {
    pub count: u16,
    pub flags: u8,
    pub resp: u8,
    pub num: u8,
    pub addr: u8,
}

/// Writes a control message into `out[..8]`.
pub fn encode_control(out: &mut [u8], c: &Control) -> Result<usize, FrameError> {
    if out.len() < HEADER_LEN {
        return Err(FrameError::BufferTooSmall {
            needed: HEADER_LEN,
            have: out.len(),
        });
    }
    out[0] = ENQ;
    out[1] = c.kind as u8;
    out[2] = (c.subtype & 0x3F) | (c.flags & 0xC0);
    out[3] = c.resp;
    out[4] = c.num;
    out[5] = c.addr;
    let crc = crc16(&out[..6]);
    out[6..8].copy_from_slice(&crc.to_le_bytes());
    Ok(HEADER_LEN)
}

/// The 8 bytes of a control message.
pub fn control_bytes(c: &Control) -> [u8; 8] {
    let mut b = [0u8; 8];
    // 8 bytes always fit.
    let _ = encode_control(&mut b, c);
    b
}

/// Writes a data message carrying `data` into `out`; returns its length (10 + data.len()).
pub fn encode_data(
    out: &mut [u8],
    flags: u8,
    resp: u8,
    num: u8,
    addr: u8,
    data: &[u8],
) -> Result<usize, FrameError> {
    if data.is_empty() || data.len() > MAX_DATA {
        return Err(FrameError::BadLength {
            len: data.len(),
            max: MAX_DATA,
        });
    }
    let total = DATA_OVERHEAD + data.len();
    if out.len() < total {
        return Err(FrameError::BufferTooSmall {
            needed: total,
            have: out.len(),
        });
    }
    let count = data.len() as u16;
    out[0] = SOH;
    out[1] = (count & 0xFF) as u8;
    out[2] = ((count >> 8) as u8 & 0x3F) | (flags & 0xC0);
    out[3] = resp;
    out[4] = num;
    out[5] = addr;
    let hcrc = crc16(&out[..6]);
    out[6..8].copy_from_slice(&hcrc.to_le_bytes());
    out[8..8 + data.len()].copy_from_slice(data);
    let dcrc = crc16(data);
    out[8 + data.len()..total].copy_from_slice(&dcrc.to_le_bytes());
    Ok(total)
}

/// The start message (STRT) with both flags set, as the DDCMP specification sends it.
pub fn strt(addr: u8) -> [u8; 8] {
    control_bytes(&Control {
        kind: ControlKind::Strt,
        subtype: 0,
        flags: QSYNC | SELECT,
        resp: 0,
        num: 0,
        addr,
    })
}

/// The start acknowledgement (STACK).
pub fn stack(addr: u8) -> [u8; 8] {
    control_bytes(&Control {
        kind: ControlKind::Stack,
        subtype: 0,
        flags: QSYNC | SELECT,
        resp: 0,
        num: 0,
        addr,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn golden_start_message() {
        assert_eq!(strt(1), [0x05, 0x06, 0xC0, 0x00, 0x00, 0x01, 0x75, 0x95]);
        assert_eq!(crc16(&strt(1)), 0);
    }

    #[test]
    fn data_too_long_is_an_error() {
        let mut out = [0u8; 600];
        let data = [0u8; 513];
        assert_eq!(
            encode_data(&mut out, 0, 0, 1, 1, &data),
            Err(FrameError::BadLength { len: 513, max: 512 })
        );
        assert_eq!(
            encode_data(&mut out[..12], 0, 0, 1, 1, &[1, 2, 3]),
            Err(FrameError::BufferTooSmall {
                needed: 13,
                have: 12
            })
        );
    }
}
