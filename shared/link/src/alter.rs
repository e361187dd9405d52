//! The ALTER application layer of the reconstructed profile, carried in DDCMP data messages,
//! and the terminal text channel. Little-endian integers (the LSI-11 is little-endian).
//!
//! Byte 0 of every data message is the channel: 0 terminal text, 1 ALTER. On the ALTER channel
//! byte 1 is the function:
//!
//! | function | direction | bytes after the function byte |
//! |---|---|---|
//! | `ALT_REQ` 0x01 | controller to host | u16 tick, u8 mode, u8 status, u16 consecutive misses |
//! | `ALT_DATA` 0x02 | host to controller | u16 tick echo, i16 dx, dy, dz, rx, ry, rz (profile units) |
//! | `ALT_OFF` 0x03 | host to controller | none |
//! | `ALT_ERR` 0x7F | controller to host | u16 code |
//!
//! Runs in the control loop: encoders write into fixed arrays, decoders read slices; no
//! allocation, no panic.

use crate::error::AppError;

pub const CHANNEL_TERMINAL: u8 = 0;
pub const CHANNEL_ALTER: u8 = 1;

pub const FN_ALT_REQ: u8 = 0x01;
pub const FN_ALT_DATA: u8 = 0x02;
pub const FN_ALT_OFF: u8 = 0x03;
pub const FN_ALT_ERR: u8 = 0x7F;

/// `ALT_REQ` mode bit 0: corrections are cumulative.
pub const MODE_CUMULATIVE: u8 = 0x01;
/// `ALT_REQ` mode bit 1: corrections are in the world frame (tool frame when clear).
pub const MODE_WORLD: u8 = 0x02;

/// `ALT_REQ` status bit 0: the nominal motion is active.
pub const STATUS_MOTION: u8 = 0x01;
/// Status bit 1: the previous reply was late or missing.
pub const STATUS_PREV_MISSED: u8 = 0x02;
/// Status bit 2: the previous correction was clipped to the per-cycle limit.
pub const STATUS_CLIPPED: u8 = 0x04;
/// Status bit 3: ALTER is ending; no reply is expected to this request.
pub const STATUS_ENDING: u8 = 0x08;

/// `ALT_ERR` codes.
pub const ERR_DEADLINE: u16 = 1;
pub const ERR_LIMIT: u16 = 2;
pub const ERR_PROTOCOL: u16 = 3;
pub const ERR_LINK_LOST: u16 = 4;

/// Controller to host: the request sent at the start of every tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AltReq {
    pub tick: u16,
    pub mode: u8,
    pub status: u8,
    pub misses: u16,
}

/// Host to controller: the correction for one tick, in profile units (counts).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AltData {
    pub tick: u16,
    /// dx, dy, dz in translation units, rx, ry, rz in rotation units.
    pub counts: [i16; 6],
}

/// One ALTER or terminal message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AppMsg<'a> {
    Req(AltReq),
    Data(AltData),
    Off,
    Err { code: u16 },
    Terminal(&'a [u8]),
}

pub const ALT_REQ_LEN: usize = 8;
pub const ALT_DATA_LEN: usize = 16;
pub const ALT_OFF_LEN: usize = 2;
pub const ALT_ERR_LEN: usize = 4;

impl AltReq {
    pub fn encode(&self) -> [u8; ALT_REQ_LEN] {
        let t = self.tick.to_le_bytes();
        let m = self.misses.to_le_bytes();
        [
            CHANNEL_ALTER,
            FN_ALT_REQ,
            t[0],
            t[1],
            self.mode,
            self.status,
            m[0],
            m[1],
        ]
    }
}

impl AltData {
    pub fn encode(&self) -> [u8; ALT_DATA_LEN] {
        let mut b = [0u8; ALT_DATA_LEN];
        b[0] = CHANNEL_ALTER;
        b[1] = FN_ALT_DATA;
        b[2..4].copy_from_slice(&self.tick.to_le_bytes());
        for (i, c) in self.counts.iter().enumerate() {
            b[4 + 2 * i..6 + 2 * i].copy_from_slice(&c.to_le_bytes());
        }
        b
    }
}

pub fn encode_off() -> [u8; ALT_OFF_LEN] {
    [CHANNEL_ALTER, FN_ALT_OFF]
}

pub fn encode_err(code: u16) -> [u8; ALT_ERR_LEN] {
    let c = code.to_le_bytes();
    [CHANNEL_ALTER, FN_ALT_ERR, c[0], c[1]]
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}

fn need(function: u8, b: &[u8], expected: usize) -> Result<(), AppError> {
    if b.len() == expected {
        Ok(())
    } else {
        Err(AppError::BadLength {
            function,
            expected,
            got: b.len(),
        })
    }
}

/// Decodes the data field of one DDCMP data message.
pub fn decode(b: &[u8]) -> Result<AppMsg<'_>, AppError> {
    let Some(&channel) = b.first() else {
        return Err(AppError::Empty);
    };
    match channel {
        CHANNEL_TERMINAL => Ok(AppMsg::Terminal(&b[1..])),
        CHANNEL_ALTER => {
            let Some(&function) = b.get(1) else {
                return Err(AppError::Empty);
            };
            match function {
                FN_ALT_REQ => {
                    need(function, b, ALT_REQ_LEN)?;
                    Ok(AppMsg::Req(AltReq {
                        tick: u16_at(b, 2),
                        mode: b[4],
                        status: b[5],
                        misses: u16_at(b, 6),
                    }))
                }
                FN_ALT_DATA => {
                    need(function, b, ALT_DATA_LEN)?;
                    let mut counts = [0i16; 6];
                    for (i, c) in counts.iter_mut().enumerate() {
                        *c = i16::from_le_bytes([b[4 + 2 * i], b[5 + 2 * i]]);
                    }
                    Ok(AppMsg::Data(AltData {
                        tick: u16_at(b, 2),
                        counts,
                    }))
                }
                FN_ALT_OFF => {
                    need(function, b, ALT_OFF_LEN)?;
                    Ok(AppMsg::Off)
                }
                FN_ALT_ERR => {
                    need(function, b, ALT_ERR_LEN)?;
                    Ok(AppMsg::Err { code: u16_at(b, 2) })
                }
                _ => Err(AppError::UnknownFunction { function }),
            }
        }
        _ => Err(AppError::UnknownChannel { channel }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        let r = AltReq {
            tick: 0x1234,
            mode: 3,
            status: 5,
            misses: 2,
        };
        assert_eq!(decode(&r.encode()), Ok(AppMsg::Req(r)));
        let d = AltData {
            tick: 7,
            counts: [1, -1, 200, -32768, 32767, 0],
        };
        assert_eq!(decode(&d.encode()), Ok(AppMsg::Data(d)));
        assert_eq!(decode(&encode_off()), Ok(AppMsg::Off));
        assert_eq!(decode(&encode_err(4)), Ok(AppMsg::Err { code: 4 }));
        assert_eq!(decode(b"\0WHERE\r"), Ok(AppMsg::Terminal(b"WHERE\r")));
    }

    #[test]
    fn bad_messages_are_errors() {
        assert_eq!(decode(&[]), Err(AppError::Empty));
        assert_eq!(decode(&[9]), Err(AppError::UnknownChannel { channel: 9 }));
        assert_eq!(
            decode(&[1, 0x42]),
            Err(AppError::UnknownFunction { function: 0x42 })
        );
        assert_eq!(
            decode(&[1, 2, 0, 0]),
            Err(AppError::BadLength {
                function: 2,
                expected: 16,
                got: 4
            })
        );
    }
}
