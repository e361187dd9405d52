//! Error types at the crate boundary. Every one the real-time path can return is `Copy` with
//! structured fields (what, where), so the control loop can return and log it without
//! allocating; only [`OpenError`] and [`ConfigError`], met before the loop, carry text.

use std::fmt;

use thiserror::Error;

/// What was wrong with the XML itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum XmlErrorKind {
    NotUtf8,
    NoRoot,
    UnclosedTag,
    UnclosedElement,
    UnclosedComment,
    UnclosedPi,
    UnclosedCdata,
    MismatchedEnd,
    UnexpectedEnd,
    UnexpectedEof,
    EmptyName,
    SecondRoot,
    TextOutsideRoot,
    TooDeep,
    BadAttribute,
    /// A DOCTYPE or another `<!` declaration.
    Unsupported,
}

impl fmt::Display for XmlErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::NotUtf8 => "not UTF-8",
            Self::NoRoot => "no root element",
            Self::UnclosedTag => "tag not closed by '>'",
            Self::UnclosedElement => "element not closed before the end",
            Self::UnclosedComment => "comment not closed",
            Self::UnclosedPi => "processing instruction not closed",
            Self::UnclosedCdata => "CDATA section not closed",
            Self::MismatchedEnd => "end tag does not match the open element",
            Self::UnexpectedEnd => "end tag with no open element",
            Self::UnexpectedEof => "input ended inside markup",
            Self::EmptyName => "tag without a name",
            Self::SecondRoot => "a second root element",
            Self::TextOutsideRoot => "text outside the root element",
            Self::TooDeep => "elements nested too deep",
            Self::BadAttribute => "malformed attribute",
            Self::Unsupported => "DOCTYPE or declaration not supported",
        })
    }
}

/// Malformed XML, at byte offset `at` of the datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("malformed XML at byte {at}: {kind}")]
pub struct XmlError {
    pub kind: XmlErrorKind,
    pub at: usize,
}

/// The RSI elements this crate reads or writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Element {
    Rob,
    RIst,
    RSol,
    AIPos,
    Delay,
    Ipoc,
    Sen,
    /// The correction element of the reply (`RKorr`, `AKorr` or as configured).
    Correction,
}

impl Element {
    /// The element's name on the wire (the reply's correction element is configured).
    pub fn name(self) -> &'static str {
        match self {
            Self::Rob => "Rob",
            Self::RIst => "RIst",
            Self::RSol => "RSol",
            Self::AIPos => "AIPos",
            Self::Delay => "Delay",
            Self::Ipoc => "IPOC",
            Self::Sen => "Sen",
            Self::Correction => "correction",
        }
    }
}

impl fmt::Display for Element {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A datagram could not be read as the expected message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ParseError {
    #[error(transparent)]
    Xml(#[from] XmlError),
    #[error("the root element at byte {at} is not <{expected}>")]
    WrongRoot { expected: Element, at: usize },
    #[error("<Sen> at byte {at} has another Type than the configured one")]
    WrongSenType { at: usize },
    #[error("no <{element}> element")]
    Missing { element: Element },
    #[error("<{element}> at byte {at} has no attribute {attr}")]
    MissingAttr {
        element: Element,
        attr: &'static str,
        at: usize,
    },
    #[error("<{element}> at byte {at}: attribute {attr} is not a finite number")]
    BadNumber {
        element: Element,
        attr: &'static str,
        at: usize,
    },
    #[error("<{element}> at byte {at}: not an unsigned integer")]
    BadInteger { element: Element, at: usize },
}

/// A message could not be written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum WriteError {
    #[error("output buffer of {have} bytes too small for the message")]
    BufferTooSmall { have: usize },
    #[error("value {index} of <{element}> is not finite")]
    NotFinite { element: Element, index: usize },
}

/// The host could not reply (no request pending, or the `<Sen>` not written).
pub type ReplyError = servo_udp_host::ReplyError<WriteError>;

/// A configuration value is not usable (met at construction, never in the loop).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ConfigError {
    #[error("{what} {value:?} is not an XML name (ASCII letters, digits, '_', '-', '.')")]
    BadName { what: &'static str, value: String },
    #[error("{what} {value:?} contains a character that would need escaping (<, >, &, \")")]
    NeedsEscaping { what: &'static str, value: String },
    #[error("{decimals} decimals is outside 0..=9")]
    BadDecimals { decimals: u8 },
    #[error("cycle {ms} ms is not an RSI cycle (4 or 12)")]
    BadCycle { ms: u32 },
    #[error("IPOC step must be positive")]
    BadIpocStep,
}

/// Errors of the UDP host driver in the loop (servo-udp-host's, with RSI's errors).
pub type DriverError = servo_udp_host::DriverError<ParseError, WriteError>;

impl From<ParseError> for DriverError {
    fn from(e: ParseError) -> Self {
        Self::Parse(e)
    }
}

/// Binding the host's socket failed (before the loop: may carry text).
pub use servo_udp_host::OpenError;
