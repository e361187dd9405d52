//! The operator's live page (`[view]`) and the run's MCAP recording (`[record]`), both served
//! by the supervisor from what it reads on iceoryx2; neither touches the control process.

use std::net::SocketAddr;

use serde::{Deserialize, Serialize};

use crate::{Issue, Validate, validate::range_f64};

/// The live page: where it listens and the token its buttons (and, off loopback, every request)
/// need.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViewSection {
    /// `IP:PORT` to listen on; port 0 takes a free port (the URL is printed). Loopback by
    /// default: any other address serves nothing without the token.
    pub addr: String,
    /// The token of the page's buttons and of every request off loopback. Empty: one is
    /// generated for each run and printed with the URL.
    pub token: String,
}

impl Default for ViewSection {
    fn default() -> Self {
        Self {
            addr: "127.0.0.1:8080".into(),
            token: String::new(),
        }
    }
}

/// The shortest token accepted.
pub const MIN_TOKEN_CHARS: usize = 16;

impl ViewSection {
    /// The address, parsed.
    pub fn socket_addr(&self) -> Result<SocketAddr, String> {
        self.addr.parse().map_err(|e| {
            format!(
                "expected IP:PORT (127.0.0.1:8080, 0.0.0.0:0), got {:?}: {e}",
                self.addr
            )
        })
    }
}

impl Validate for ViewSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        if let Err(e) = self.socket_addr() {
            issues.push(Issue::new(format!("{key}.addr"), e));
        }
        let t = &self.token;
        if !t.is_empty()
            && (t.chars().count() < MIN_TOKEN_CHARS || !t.chars().all(|c| c.is_ascii_graphic()))
        {
            issues.push(Issue::new(
                format!("{key}.token"),
                format!(
                    "expected at least {MIN_TOKEN_CHARS} printable ASCII characters without spaces (or empty: one is generated), got {} characters",
                    t.chars().count()
                ),
            ));
        }
    }
}

/// What `--record FILE.mcap` writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordSection {
    /// Camera frames written as JPEG per second (the camera's own rate or less).
    pub image_rate_hz: f64,
    /// JPEG quality, 1 to 100.
    pub jpeg_quality: u32,
}

impl Default for RecordSection {
    fn default() -> Self {
        Self {
            image_rate_hz: 20.0,
            jpeg_quality: 80,
        }
    }
}

impl Validate for RecordSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        range_f64(
            issues,
            &format!("{key}.image_rate_hz"),
            self.image_rate_hz,
            0.1,
            1000.0,
            "frames per second",
        );
        if !(1..=100).contains(&self.jpeg_quality) {
            issues.push(Issue::new(
                format!("{key}.jpeg_quality"),
                format!(
                    "expected an integer from 1 to 100, got {}",
                    self.jpeg_quality
                ),
            ));
        }
    }
}
