//! A headless Chromium driven over the DevTools protocol, for the tests that open the live page
//! as an operator does: Debian's `chromium` started with `--remote-debugging-port=0`, one
//! WebSocket to it (tungstenite), pages opened, scripts evaluated and screenshots taken. Every
//! reply is read into a struct of its own.

use std::{
    io::{BufRead, BufReader},
    net::TcpStream,
    path::Path,
    process::{Child, Command, Stdio},
    sync::mpsc,
    time::{Duration, Instant},
};

use base64::Engine;
use serde::{Deserialize, de::DeserializeOwned};
use serde_json::json;
use tungstenite::{Message, WebSocket, stream::MaybeTlsStream};

/// The browser's binary, when this machine has it.
pub fn chromium() -> Option<&'static str> {
    ["chromium", "chromium-browser"].into_iter().find(|b| {
        Command::new(b)
            .arg("--version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    })
}

pub struct Browser {
    child: Child,
    ws: WebSocket<MaybeTlsStream<TcpStream>>,
    next_id: u64,
    _profile: tempfile::TempDir,
}

#[derive(Debug, Deserialize)]
struct Envelope {
    id: Option<u64>,
}

#[derive(Debug, Deserialize)]
struct CdpError {
    message: String,
}

#[derive(Debug, Deserialize)]
struct Reply<T> {
    result: Option<T>,
    error: Option<CdpError>,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "camelCase")]
struct Created {
    target_id: String,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "camelCase")]
struct Attached {
    session_id: String,
}

#[derive(Debug, Deserialize)]
struct Evaluated<T> {
    result: RemoteValue<T>,
}

#[derive(Debug, Deserialize)]
struct RemoteValue<T> {
    value: Option<T>,
}

#[derive(Debug, Deserialize)]
struct Screenshot {
    data: String,
}

/// One page (tab) of the browser.
#[derive(Debug, Clone)]
pub struct Page {
    session: String,
    target: String,
}

impl std::fmt::Debug for Browser {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Browser")
            .field("pid", &self.child.id())
            .finish_non_exhaustive()
    }
}

impl Browser {
    /// Starts `binary` headless with a fresh profile and connects to it.
    pub fn start(binary: &str) -> Self {
        let profile = tempfile::tempdir().expect("a profile folder");
        let mut child = Command::new(binary)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--window-size=1400,1000",
                "--remote-debugging-port=0",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .arg("about:blank")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {binary}: {e}"));
        let stderr = child.stderr.take().expect("piped");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            // Read to the end so that the browser never blocks on a full pipe.
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(url) = line.split("DevTools listening on ").nth(1) {
                    let _ = tx.send(url.trim().to_string());
                }
            }
        });
        let url = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("chromium printed no DevTools address within 60 s");
        let (ws, _) = tungstenite::connect(url.as_str()).expect("connecting to DevTools");
        if let MaybeTlsStream::Plain(s) = ws.get_ref() {
            s.set_read_timeout(Some(Duration::from_secs(60)))
                .expect("a read timeout");
        }
        Self {
            child,
            ws,
            next_id: 1,
            _profile: profile,
        }
    }

    /// Sends `method` and waits for its answer (events in between are skipped).
    fn call<T: DeserializeOwned>(
        &mut self,
        session: Option<&str>,
        method: &str,
        params: serde_json::Value,
    ) -> Result<T, String> {
        let id = self.next_id;
        self.next_id += 1;
        let mut m = json!({ "id": id, "method": method, "params": params });
        if let (Some(s), Some(obj)) = (session, m.as_object_mut()) {
            obj.insert("sessionId".into(), json!(s));
        }
        self.ws
            .send(Message::text(m.to_string()))
            .map_err(|e| format!("{method}: {e}"))?;
        let until = Instant::now() + Duration::from_secs(60);
        while Instant::now() < until {
            let msg = self.ws.read().map_err(|e| format!("{method}: {e}"))?;
            let Message::Text(text) = msg else { continue };
            let env: Envelope = serde_json::from_str(&text).map_err(|e| e.to_string())?;
            if env.id != Some(id) {
                continue;
            }
            let r: Reply<T> =
                serde_json::from_str(&text).map_err(|e| format!("{method}: {e}: {text}"))?;
            if let Some(e) = r.error {
                return Err(format!("{method}: {}", e.message));
            }
            return r.result.ok_or_else(|| format!("{method}: no result"));
        }
        Err(format!("{method}: no answer within 60 s"))
    }

    /// Opens `url` in a new page.
    pub fn open(&mut self, url: &str) -> Page {
        let c: Created = self
            .call(None, "Target.createTarget", json!({ "url": url }))
            .expect("a new page");
        let a: Attached = self
            .call(
                None,
                "Target.attachToTarget",
                json!({ "targetId": c.target_id, "flatten": true }),
            )
            .expect("attached to the page");
        Page {
            session: a.session_id,
            target: c.target_id,
        }
    }

    /// Closes `page`.
    pub fn close(&mut self, page: Page) {
        let _: Result<serde_json::Value, _> = self.call(
            None,
            "Target.closeTarget",
            json!({ "targetId": page.target }),
        );
    }

    /// Evaluates `expression` in `page`; its value (JSON) read as `T`.
    pub fn eval<T: DeserializeOwned>(&mut self, page: &Page, expression: &str) -> Option<T> {
        let r: Evaluated<T> = self
            .call(
                Some(&page.session),
                "Runtime.evaluate",
                json!({ "expression": expression, "returnByValue": true, "awaitPromise": true }),
            )
            .ok()?;
        r.result.value
    }

    /// Saves a PNG screenshot of `page` to `path`.
    pub fn screenshot(&mut self, page: &Page, path: &Path) {
        let s: Screenshot = self
            .call(
                Some(&page.session),
                "Page.captureScreenshot",
                json!({ "format": "png" }),
            )
            .expect("a screenshot");
        let png = base64::engine::general_purpose::STANDARD
            .decode(s.data)
            .expect("base64 PNG");
        std::fs::write(path, png).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One HTTP request to `addr` (loopback), answered with its status code and body.
pub fn http(addr: &str, method: &str, path: &str, headers: &[(&str, &str)]) -> (u16, String) {
    use std::io::{Read, Write};
    let mut s = TcpStream::connect(addr).unwrap_or_else(|e| panic!("connecting to {addr}: {e}"));
    s.set_read_timeout(Some(Duration::from_secs(30))).ok();
    let mut req = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: 0\r\n"
    );
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    req.push_str("\r\n");
    s.write_all(req.as_bytes()).expect("sending the request");
    let mut text = String::new();
    let _ = s.read_to_string(&mut text);
    let code = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no HTTP status in {text:?}"));
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (code, body)
}

/// `servo demo` serving its page, as the browser tests start it; killed when dropped, so a
/// failing test leaves no run behind.
#[derive(Debug)]
pub struct ViewedDemo(pub Child);

impl Drop for ViewedDemo {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Starts `servo demo --view VIEW` for `seconds` on `cfg`, writing into `out`, and returns it
/// with the URL it printed (`echo`: its stderr is copied to the test's, indented).
pub fn demo_with_view(
    cfg: &Path,
    out: &Path,
    view: &str,
    seconds: u32,
    echo: bool,
) -> (ViewedDemo, String) {
    let mut child = Command::new(crate::binary("servo"))
        .args([
            "demo",
            "--duration",
            &seconds.to_string(),
            "--view",
            view,
            "--config",
        ])
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn servo demo");
    let (tx, rx) = mpsc::channel();
    let stderr = child.stderr.take().expect("stderr piped");
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if echo {
                eprintln!("  | {line}");
            }
            if let Some(rest) = line.strip_prefix("servo: live view on ") {
                let _ = tx.send(rest.split_whitespace().next().unwrap_or("").to_string());
            }
        }
    });
    let demo = ViewedDemo(child);
    let url = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("servo demo printed no live view URL within 60 s");
    (demo, url)
}
