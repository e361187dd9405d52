//! Who may see the live page and who may press its buttons.
//!
//! - Bound to loopback (127.0.0.0/8, ::1), the page and its data are open to the machine's own
//!   users; bound anywhere else, every request needs the token.
//! - The buttons (arm, disarm, restart vision, stop) always need the token, wherever it is
//!   bound. The token is `view.token`, or one generated for the run and printed with the URL.
//!
//! The token travels as `?token=` in the page's URL (so the printed link opens a working page)
//! and as the `x-servo-token` header of the page's requests. The same rules guard the desk's
//! page of several cells (`servo view --remote`, crate `servo-desk`).

use std::net::SocketAddr;

use axum::{
    extract::{Query, Request, State},
    http::{StatusCode, header},
    middleware::Next,
    response::{IntoResponse, Response},
};
use rand::Rng;
use serde::Deserialize;

/// The header that carries the token.
pub const TOKEN_HEADER: &str = "x-servo-token";

/// The rules of one server.
#[derive(Clone)]
pub struct Access {
    token: String,
    /// Bound to a loopback address: viewing needs no token.
    loopback: bool,
    /// The token was generated (not configured).
    pub generated: bool,
}

impl std::fmt::Debug for Access {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Access")
            .field("loopback", &self.loopback)
            .field("generated", &self.generated)
            .finish_non_exhaustive()
    }
}

/// What a request is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    /// The page, its scripts, its data.
    View,
    /// A button: a command to the supervisor.
    Command,
}

/// A fresh random token: 128 bits, hex.
pub fn generate_token() -> String {
    let bytes: [u8; 16] = rand::rng().random();
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Equal texts, compared in time independent of where they differ.
fn same(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

impl Access {
    /// The rules for a server bound to `addr`, with the configured token (empty: generate one).
    pub fn new(addr: SocketAddr, configured_token: &str) -> Self {
        let generated = configured_token.is_empty();
        Self {
            token: if generated {
                generate_token()
            } else {
                configured_token.to_string()
            },
            loopback: addr.ip().is_loopback(),
            generated,
        }
    }

    pub fn token(&self) -> &str {
        &self.token
    }

    pub fn loopback(&self) -> bool {
        self.loopback
    }

    /// The URL an operator opens, with the token, for a page bound to `bound` (on an
    /// unspecified address, `0.0.0.0`: any of this host's).
    pub fn url(&self, bound: SocketAddr) -> String {
        let host = match bound.ip() {
            std::net::IpAddr::V6(ip) => format!("[{ip}]"),
            ip => ip.to_string(),
        };
        format!("http://{host}:{}/?token={}", bound.port(), self.token)
    }

    /// Whether a request for `need` that showed `token` (if any) may go on.
    pub fn allows(&self, need: Need, token: Option<&str>) -> bool {
        let ok = token.is_some_and(|t| same(t, &self.token));
        match need {
            Need::View => self.loopback || ok,
            Need::Command => ok,
        }
    }
}

#[derive(Debug, Deserialize)]
struct TokenQuery {
    token: Option<String>,
}

/// The cookie a page opened with the token gets, so that its scripts and stream load too.
const COOKIE: &str = "servo_token";

/// The token a request shows: its header, `?token=` in its URL, or the page's cookie.
pub fn token_of(req: &Request) -> Option<String> {
    let header = req
        .headers()
        .get(TOKEN_HEADER)
        .and_then(|v| v.to_str().ok())
        .map(str::to_string);
    let query = || {
        Query::<TokenQuery>::try_from_uri(req.uri())
            .ok()
            .and_then(|q| q.0.token)
    };
    let cookie = || {
        req.headers()
            .get_all(header::COOKIE)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(';'))
            .find_map(|c| c.trim().strip_prefix(COOKIE)?.strip_prefix('='))
            .map(str::to_string)
    };
    header.or_else(query).or_else(cookie)
}

/// The middleware of every page's routes (`middleware::from_fn_with_state(access, guard)`):
/// a request that may not view gets 401; off loopback, an allowed one gets the token as a
/// cookie, so that the page's own requests (scripts, stream) carry it.
pub async fn guard(State(access): State<Access>, req: Request, next: Next) -> Response {
    let token = token_of(&req);
    if access.allows(Need::View, token.as_deref()) {
        let mut response = next.run(req).await;
        if !access.loopback()
            && let Ok(v) = format!(
                "{COOKIE}={}; HttpOnly; SameSite=Strict; Path=/",
                access.token()
            )
            .parse()
        {
            response.headers_mut().insert(header::SET_COOKIE, v);
        }
        response
    } else {
        (
            StatusCode::UNAUTHORIZED,
            "this page is served off loopback: open it with the ?token= printed when it started (or view.token)\n",
        )
            .into_response()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn addr(s: &str) -> SocketAddr {
        s.parse().unwrap()
    }

    #[test]
    fn loopback_is_open_to_view_but_buttons_need_the_token() {
        let a = Access::new(addr("127.0.0.1:0"), "");
        assert!(a.generated);
        assert_eq!(a.token().len(), 32);
        assert!(a.allows(Need::View, None));
        assert!(!a.allows(Need::Command, None));
        assert!(!a.allows(Need::Command, Some("wrong")));
        assert!(a.allows(Need::Command, Some(a.token())));
        assert!(Access::new(addr("[::1]:8080"), "").loopback());
    }

    #[test]
    fn off_loopback_everything_needs_the_token() {
        let a = Access::new(addr("0.0.0.0:8080"), "a-configured-token-1234");
        assert!(!a.generated);
        assert!(!a.allows(Need::View, None));
        assert!(!a.allows(Need::View, Some("a-configured-token-123")));
        assert!(a.allows(Need::View, Some("a-configured-token-1234")));
        assert!(a.allows(Need::Command, Some("a-configured-token-1234")));
    }

    #[test]
    fn generated_tokens_differ() {
        assert_ne!(generate_token(), generate_token());
    }
}
