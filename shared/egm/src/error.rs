//! Error types at the crate boundary. Every one the real-time path can return is `Copy` with
//! structured fields (what, where: the field's path in the message and the byte offset in the
//! datagram), so the control loop can return and log it without allocating; only
//! [`OpenError`], met before the loop, carries text.

use std::fmt;

use thiserror::Error;

/// What was wrong with the protobuf encoding itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WireErrorKind {
    /// A varint ran past the end of its message.
    TruncatedVarint,
    /// A varint longer than ten bytes.
    VarintTooLong,
    /// A fixed64 or fixed32 value ran past the end of its message.
    TruncatedFixed,
    /// A length-delimited field longer than what is left of its message.
    LengthPastEnd,
    /// Field number 0, or one above 2^29 - 1.
    BadFieldNumber,
    /// Wire type 3 or 4 (groups, not used by egm.proto), 6 or 7.
    BadWireType(u8),
    /// Messages nested deeper than egm.proto nests them.
    TooDeep,
}

impl fmt::Display for WireErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TruncatedVarint => f.write_str("varint cut off by the end of its message"),
            Self::VarintTooLong => f.write_str("varint longer than 10 bytes"),
            Self::TruncatedFixed => {
                f.write_str("fixed-size value cut off by the end of its message")
            }
            Self::LengthPastEnd => f.write_str("length-delimited field longer than its message"),
            Self::BadFieldNumber => f.write_str("field number 0 or out of range"),
            Self::BadWireType(t) => write!(f, "wire type {t} is not used by egm.proto"),
            Self::TooDeep => f.write_str("messages nested too deep"),
        }
    }
}

/// A datagram could not be read as the expected message. `field` is the field's path in
/// egm.proto's names (`feedBack.cartesian.pos.x`), `at` the byte offset of its key in the
/// datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ParseError {
    #[error("malformed protobuf at byte {at}: {kind}")]
    Wire { kind: WireErrorKind, at: usize },
    #[error("{field} at byte {at} has wire type {wire}, egm.proto says {expected}")]
    WrongWireType {
        field: &'static str,
        wire: u8,
        expected: u8,
        at: usize,
    },
    #[error("required field {field} is missing")]
    Missing { field: &'static str },
    #[error("{field} at byte {at} is not a finite number")]
    NotFinite { field: &'static str, at: usize },
    #[error("{field} at byte {at}: more than {max} values")]
    TooMany {
        field: &'static str,
        max: usize,
        at: usize,
    },
    #[error("{field} at byte {at}: {value} is not one of egm.proto's values")]
    BadEnum {
        field: &'static str,
        value: i64,
        at: usize,
    },
    #[error("{field} at byte {at}: {value} does not fit the field's type")]
    OutOfRange {
        field: &'static str,
        value: u64,
        at: usize,
    },
    #[error("header.mtype is {got:?}, expected {expected:?}")]
    WrongMessageType {
        expected: crate::MessageType,
        got: crate::MessageType,
    },
}

/// A message could not be written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum WriteError {
    #[error("output buffer of {have} bytes too small for the message of {need}")]
    BufferTooSmall { have: usize, need: usize },
    #[error("{field}[{index}] is not finite")]
    NotFinite { field: &'static str, index: usize },
    #[error("{field}: {len} values, at most {max}")]
    TooMany {
        field: &'static str,
        len: usize,
        max: usize,
    },
}

/// The host could not reply (no request pending, or the message not written).
pub type ReplyError = servo_udp_host::ReplyError<WriteError>;

/// Errors of the UDP host driver in the loop (servo-udp-host's, with EGM's errors).
pub type DriverError = servo_udp_host::DriverError<ParseError, WriteError>;

impl From<ParseError> for DriverError {
    fn from(e: ParseError) -> Self {
        Self::Parse(e)
    }
}

/// Binding the host's socket failed (before the loop: may carry text).
pub use servo_udp_host::OpenError;
