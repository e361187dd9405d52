//! The HTTP and WebSocket server of the live page (axum on a one-thread tokio runtime of its
//! own): the page and its vendored scripts from the binary, `/ws` for the frames and the state,
//! `/api/state` for the newest state as JSON, and `/api/command/{kind}` for the buttons, which
//! go through the supervisor's command channel like `servo arm` and are written to its audit
//! log. Access rules: [`crate::access`].

use std::{
    net::SocketAddr,
    sync::{Arc, atomic::Ordering, mpsc},
    time::Duration,
};

use axum::{
    Json, Router,
    body::Bytes,
    extract::{
        ConnectInfo, Path, State,
        ws::{Message, WebSocket, WebSocketUpgrade},
    },
    http::{HeaderMap, StatusCode, header},
    middleware,
    response::{IntoResponse, Response},
    routing::{get, post},
};
use serde::{Deserialize, Serialize};
use servo_messages::CommandKind;
use tokio::sync::{broadcast::error::RecvError, watch};

use crate::{
    access::{self, Access, Need, TOKEN_HEADER},
    hub::{FrameOut, Hub, Outgoing},
};

const INDEX: &str = include_str!("../assets/index.html");
const APP_JS: &str = include_str!("../assets/app.js");
const UPLOT_JS: &str = include_str!("../assets/uPlot.iife.min.js");
const UPLOT_CSS: &str = include_str!("../assets/uPlot.min.css");
const UPLOT_LICENSE: &str = include_str!("../assets/uPlot.LICENSE");

#[derive(Clone)]
struct App {
    hub: Arc<Hub>,
    access: Access,
    prefix: String,
    shutdown: watch::Receiver<bool>,
}

fn asset(kind: &'static str, body: &'static str) -> Response {
    ([(header::CONTENT_TYPE, kind)], body).into_response()
}

/// The answer to a button.
#[derive(Debug, Serialize, Deserialize)]
pub struct CommandAnswer {
    pub accepted: bool,
    pub message: String,
}

async fn command(
    State(app): State<App>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    Path(kind): Path<String>,
    headers: HeaderMap,
) -> Response {
    let token = headers.get(TOKEN_HEADER).and_then(|v| v.to_str().ok());
    let answer = |code, accepted, message: String| {
        (code, Json(CommandAnswer { accepted, message })).into_response()
    };
    if !app.access.allows(Need::Command, token) {
        return answer(
            StatusCode::UNAUTHORIZED,
            false,
            "the buttons need the token: open the page with the ?token= the supervisor printed"
                .into(),
        );
    }
    let Some(kind) = [
        CommandKind::Arm,
        CommandKind::Disarm,
        CommandKind::RestartVision,
        CommandKind::Stop,
    ]
    .into_iter()
    .find(|k| k.word() == kind) else {
        return answer(
            StatusCode::NOT_FOUND,
            false,
            format!("no button {kind:?}: arm, disarm, restart-vision, stop"),
        );
    };
    let prefix = app.prefix.clone();
    let who = format!("view {}", peer.ip());
    let sent = tokio::task::spawn_blocking(move || {
        servo_supervisor::commands::send(&prefix, kind, &who, Duration::from_secs(10))
    })
    .await;
    match sent {
        Ok(Ok(r)) => answer(
            StatusCode::OK,
            r.accepted == 1,
            r.message.as_str().to_string(),
        ),
        Ok(Err(e)) => answer(StatusCode::SERVICE_UNAVAILABLE, false, format!("{e:#}")),
        Err(e) => answer(StatusCode::INTERNAL_SERVER_ERROR, false, e.to_string()),
    }
}

async fn state(State(app): State<App>) -> Response {
    let s = app.hub.last_state.lock().ok().and_then(|s| s.clone());
    match s {
        Some(s) => ([(header::CONTENT_TYPE, "application/json")], s.to_string()).into_response(),
        None => (StatusCode::SERVICE_UNAVAILABLE, "no state yet\n").into_response(),
    }
}

/// A frame as one binary message: meta length (u32 LE), capture-to-sent age in ms (f64 LE,
/// stamped now on the monotonic clock), the overlay JSON, the JPEG.
fn pack(f: &FrameOut) -> Bytes {
    let meta = f.meta.as_bytes();
    let mut b = Vec::with_capacity(12 + meta.len() + f.jpeg.len());
    b.extend_from_slice(&(meta.len() as u32).to_le_bytes());
    let age_ms = servo_rt::monotonic_ns().saturating_sub(f.capture_ns) as f64 * 1e-6;
    b.extend_from_slice(&age_ms.to_le_bytes());
    b.extend_from_slice(meta);
    b.extend_from_slice(&f.jpeg);
    Bytes::from(b)
}

/// A cross-site page may not read the stream: an `Origin` must name this server's host.
fn same_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN).and_then(|v| v.to_str().ok()) else {
        return true;
    };
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    origin.split_once("://").map(|(_, h)| h) == Some(host)
}

async fn ws(State(app): State<App>, headers: HeaderMap, up: WebSocketUpgrade) -> Response {
    if !same_origin(&headers) {
        return (StatusCode::FORBIDDEN, "cross-origin page\n").into_response();
    }
    up.on_upgrade(move |socket| client(socket, app))
}

/// Counts a page while it is connected.
struct Connected(Arc<Hub>);

impl Connected {
    fn new(hub: &Arc<Hub>) -> Self {
        hub.pages.fetch_add(1, Ordering::Relaxed);
        Self(hub.clone())
    }
}

impl Drop for Connected {
    fn drop(&mut self) {
        self.0.pages.fetch_sub(1, Ordering::Relaxed);
    }
}

async fn client(mut socket: WebSocket, app: App) {
    let _counted = Connected::new(&app.hub);
    let mut rx = app.hub.tx.subscribe();
    let mut shutdown = app.shutdown.clone();
    let first = [
        Some(app.hub.history()),
        app.hub
            .last_state
            .lock()
            .ok()
            .and_then(|s| s.as_ref().map(|s| s.to_string())),
    ];
    for text in first.into_iter().flatten() {
        if socket.send(Message::Text(text.into())).await.is_err() {
            return;
        }
    }
    let frame = app.hub.last_frame.lock().ok().and_then(|f| f.clone());
    if let Some(f) = frame
        && socket.send(Message::Binary(pack(&f))).await.is_err()
    {
        return;
    }
    loop {
        tokio::select! {
            m = rx.recv() => {
                let msg = match m {
                    Ok(Outgoing::Text(t)) => Message::Text(t.to_string().into()),
                    Ok(Outgoing::Frame(f)) => Message::Binary(pack(&f)),
                    // A slow page skips to the newest messages.
                    Err(RecvError::Lagged(_)) => continue,
                    Err(RecvError::Closed) => break,
                };
                if socket.send(msg).await.is_err() {
                    break;
                }
            }
            incoming = socket.recv() => match incoming {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                Some(Ok(_)) => {}
            },
            _ = shutdown.changed() => break,
        }
    }
}

fn router(app: App) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { asset("text/html; charset=utf-8", INDEX) }),
        )
        .route(
            "/app.js",
            get(|| async { asset("text/javascript; charset=utf-8", APP_JS) }),
        )
        .route(
            "/uPlot.iife.min.js",
            get(|| async { asset("text/javascript; charset=utf-8", UPLOT_JS) }),
        )
        .route(
            "/uPlot.min.css",
            get(|| async { asset("text/css; charset=utf-8", UPLOT_CSS) }),
        )
        .route(
            "/uPlot.LICENSE",
            get(|| async { asset("text/plain; charset=utf-8", UPLOT_LICENSE) }),
        )
        .route("/ws", get(ws))
        .route("/api/state", get(state))
        .route("/api/command/{kind}", post(command))
        .layer(middleware::from_fn_with_state(
            app.access.clone(),
            access::guard,
        ))
        .with_state(app)
}

/// The running server.
#[derive(Debug)]
pub struct Server {
    shutdown: watch::Sender<bool>,
    done: mpsc::Receiver<()>,
}

impl Server {
    /// Serves the live page on `listener` (already bound) from a thread of its own.
    pub fn start(
        listener: std::net::TcpListener,
        hub: Arc<Hub>,
        access: Access,
        prefix: String,
    ) -> anyhow::Result<Self> {
        let (shutdown, rx) = watch::channel(false);
        let app = App {
            hub,
            access,
            prefix,
            shutdown: rx.clone(),
        };
        Self::serve_with(listener, router(app), "view-server", shutdown, rx)
    }

    /// Serves `routes` on `listener` (already bound) from a thread named `name`, with a
    /// one-thread tokio runtime of its own (the desk's page of several cells uses it too).
    pub fn serve(
        listener: std::net::TcpListener,
        routes: Router,
        name: &str,
    ) -> anyhow::Result<Self> {
        let (shutdown, rx) = watch::channel(false);
        Self::serve_with(listener, routes, name, shutdown, rx)
    }

    fn serve_with(
        listener: std::net::TcpListener,
        routes: Router,
        name: &str,
        shutdown: watch::Sender<bool>,
        rx: watch::Receiver<bool>,
    ) -> anyhow::Result<Self> {
        let (done_tx, done) = mpsc::channel();
        listener.set_nonblocking(true)?;
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .thread_name(name)
            .build()?;
        let who = name.to_string();
        std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                let result = runtime.block_on(async move {
                    let listener = tokio::net::TcpListener::from_std(listener)?;
                    let mut stop = rx;
                    axum::serve(
                        listener,
                        routes.into_make_service_with_connect_info::<SocketAddr>(),
                    )
                    .with_graceful_shutdown(async move {
                        let _ = stop.wait_for(|s| *s).await;
                    })
                    .await
                });
                if let Err(e) = result {
                    eprintln!("servo: {who}: the server stopped: {e}");
                }
                runtime.shutdown_timeout(Duration::from_millis(500));
                let _ = done_tx.send(());
            })?;
        Ok(Self { shutdown, done })
    }

    /// Closes the pages and stops, waiting up to 2 s.
    pub fn stop(self) {
        let _ = self.shutdown.send(true);
        let _ = self.done.recv_timeout(Duration::from_secs(2));
    }
}
