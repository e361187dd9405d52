//! What the tap thread and the server share: the channel every open page listens on, the plot
//! points a page opened late starts from, the newest state and frame, and the count of pages.

use std::sync::{Arc, Mutex, atomic::AtomicU32};

use axum::body::Bytes;
use tokio::sync::broadcast;

use crate::state::{History, Series};

/// One encoded frame and what is drawn over it.
#[derive(Debug, Clone)]
pub struct FrameOut {
    pub capture_ns: u64,
    /// The overlay, JSON.
    pub meta: Arc<str>,
    pub jpeg: Bytes,
}

/// What every page gets.
#[derive(Debug, Clone)]
pub enum Outgoing {
    Text(Arc<str>),
    Frame(FrameOut),
}

/// Shared between the tap thread and the server.
#[derive(Debug)]
pub struct Hub {
    pub tx: broadcast::Sender<Outgoing>,
    pub series: Mutex<Series>,
    pub last_state: Mutex<Option<Arc<str>>>,
    pub last_frame: Mutex<Option<FrameOut>>,
    /// Pages connected now.
    pub pages: AtomicU32,
}

impl Hub {
    pub fn new() -> Arc<Self> {
        Arc::new(Self {
            tx: broadcast::channel(64).0,
            series: Mutex::new(Series::default()),
            last_state: Mutex::new(None),
            last_frame: Mutex::new(None),
            pages: AtomicU32::new(0),
        })
    }

    /// The first message of a page that opens now.
    pub fn history(&self) -> String {
        let points = self.series.lock().map(|s| s.all()).unwrap_or_default();
        serde_json::to_string(&History {
            kind: "history",
            points,
        })
        .unwrap_or_default()
    }
}
