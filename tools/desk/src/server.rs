//! The desk page's HTTP server (axum on a one-thread tokio runtime of its own): the page and
//! its script from the binary, `/api/cells` (every cell as JSON, which the page asks for four
//! times a second), `/api/cells/{cell}/frame.jpg` (a cell's newest frame) and
//! `/api/cells/{cell}/command/{kind}` (a button: carried out only where the cell's
//! `bridge.allow_commands` is true, and always with the token). Access rules are the live
//! page's ([`servo_view::access`]).

use std::{
    sync::{Arc, Mutex},
    time::{Duration, Instant},
};

use axum::{
    Json, Router,
    extract::{Path, State},
    http::{HeaderMap, StatusCode, header},
    middleware,
    response::{IntoResponse, Response},
    routing::{get, post},
};
use serde::Serialize;
use servo_remote::{CommandAnswer, Desk, desk::Refused, keys};
use servo_view::{
    access::{self, Access, Need, TOKEN_HEADER},
    server::Server,
};

use crate::cells::{CellView, Cells};

const INDEX: &str = include_str!("../assets/cells.html");
const APP_JS: &str = include_str!("../assets/cells.js");

#[derive(Clone)]
struct App {
    cells: Arc<Mutex<Cells>>,
    desk: Arc<Desk>,
    endpoints: Arc<[String]>,
    access: Access,
}

/// What `/api/cells` answers.
#[derive(Debug, Serialize)]
pub struct Snapshot<'a> {
    /// The bridges or routers this desk asks.
    pub endpoints: &'a [String],
    /// This machine's host name.
    pub host: String,
    pub cells: Vec<CellView>,
}

fn asset(kind: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, kind),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body,
    )
        .into_response()
}

async fn snapshot(State(app): State<App>) -> Response {
    let cells = app
        .cells
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .snapshot(Instant::now());
    Json(Snapshot {
        endpoints: &app.endpoints,
        host: servo_remote::records::host_name(),
        cells,
    })
    .into_response()
}

async fn frame(State(app): State<App>, Path(cell): Path<String>) -> Response {
    let f = app
        .cells
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .frame_of(&cell);
    match f {
        Some(f) => (
            [
                (header::CONTENT_TYPE, "image/jpeg"),
                (header::CACHE_CONTROL, "no-store"),
            ],
            f.jpeg.to_vec(),
        )
            .into_response(),
        None => (
            StatusCode::NOT_FOUND,
            format!("no frame from cell {cell:?} (its bridge.frames_hz is 0, or none came yet)\n"),
        )
            .into_response(),
    }
}

async fn command(
    State(app): State<App>,
    Path((cell, kind)): Path<(String, String)>,
    headers: HeaderMap,
) -> Response {
    let answer = |code, accepted, message: String| {
        (code, Json(CommandAnswer { accepted, message })).into_response()
    };
    let token = headers.get(TOKEN_HEADER).and_then(|v| v.to_str().ok());
    if !app.access.allows(Need::Command, token) {
        return answer(
            StatusCode::UNAUTHORIZED,
            false,
            "the buttons need the token: open the page with the ?token= printed when it started"
                .into(),
        );
    }
    if !keys::COMMANDS.contains(&kind.as_str()) {
        return answer(
            StatusCode::NOT_FOUND,
            false,
            format!("no button {kind:?}: {}", keys::COMMANDS.join(", ")),
        );
    }
    let desk = app.desk.clone();
    let sent =
        tokio::task::spawn_blocking(move || desk.command(&cell, &kind, Duration::from_secs(10)))
            .await;
    match sent {
        Ok(Ok(a)) => answer(StatusCode::OK, a.accepted, a.message),
        Ok(Err(e)) if e.downcast_ref::<Refused>().is_some() => {
            answer(StatusCode::FORBIDDEN, false, format!("{e:#}"))
        }
        Ok(Err(e)) => answer(StatusCode::SERVICE_UNAVAILABLE, false, format!("{e:#}")),
        Err(e) => answer(StatusCode::INTERNAL_SERVER_ERROR, false, e.to_string()),
    }
}

fn router(app: App) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { asset("text/html; charset=utf-8", INDEX) }),
        )
        .route(
            "/cells.js",
            get(|| async { asset("text/javascript; charset=utf-8", APP_JS) }),
        )
        .route("/api/cells", get(snapshot))
        .route("/api/cells/{cell}/frame.jpg", get(frame))
        .route("/api/cells/{cell}/command/{kind}", post(command))
        .layer(middleware::from_fn_with_state(
            app.access.clone(),
            access::guard,
        ))
        .with_state(app)
}

/// Serves the desk's page on `listener` (already bound) from a thread of its own; stopped by
/// [`Server::stop`].
pub fn start(
    listener: std::net::TcpListener,
    cells: Arc<Mutex<Cells>>,
    desk: Arc<Desk>,
    endpoints: &[String],
    access: Access,
) -> anyhow::Result<Server> {
    let app = App {
        cells,
        desk,
        endpoints: endpoints.into(),
        access,
    };
    Server::serve(listener, router(app), "desk-server")
}
