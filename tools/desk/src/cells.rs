//! What the desk knows of each cell: whether its bridge is up, what it says of itself, its
//! newest status, telemetry, link counters and frame, and the last seconds of its tracking
//! error. Written by Zenoh's callbacks and the status poller ([`crate::watch`]), read by the
//! page as one JSON snapshot ([`Cells::snapshot`]). Plain data behind one mutex, held for
//! microseconds: nothing here waits and nothing here runs in a cell.

use std::{
    collections::{BTreeMap, BTreeSet, VecDeque},
    sync::Arc,
    time::{Duration, Instant},
};

use serde::Serialize;
use servo_messages::{ControlTelemetryV1, LinkCountersV1, telemetry_flags};
use servo_remote::CellInfo;
use servo_supervisor::SystemStatus;

/// Seconds of tracking error a page plots.
pub const HISTORY_S: f64 = 20.0;
/// One plotted point per this much telemetry (the bridge sends up to 50 a second).
const HISTORY_EVERY: Duration = Duration::from_millis(100);
/// The window of the telemetry rate and age figures.
const RATE_WINDOW: Duration = Duration::from_secs(1);

/// A cell's newest frame (JPEG, from the bridge's `frames_jpeg`).
#[derive(Debug, Clone)]
pub struct Frame {
    /// Frames received from this cell so far (the page asks for a new one when it changes).
    pub seq: u64,
    pub jpeg: Arc<[u8]>,
    at: Instant,
}

#[derive(Debug, Default)]
struct Cell {
    up: bool,
    /// Times its bridge went away while watched.
    losses: u32,
    changed: Option<Instant>,
    info: Option<CellInfo>,
    status: Option<(SystemStatus, Instant)>,
    status_error: Option<String>,
    telemetry: Option<(ControlTelemetryV1, Instant)>,
    /// Arrival and age on arrival (ms, from the bridge's send) of the last second's records.
    arrivals: VecDeque<(Instant, f64)>,
    /// When (since the desk started), error mm, error degrees.
    history: VecDeque<(Duration, f64, f64)>,
    link: Option<(LinkCountersV1, Instant)>,
    frame: Option<Frame>,
    bad_records: u64,
    last_bad: Option<String>,
}

/// Every cell the desk has heard of, by its key name.
#[derive(Debug)]
pub struct Cells {
    start: Instant,
    /// Only these cells (key name, `system.name` or prefix), when any are named.
    only: Vec<String>,
    /// Cells whose info showed they are not among `only`.
    excluded: BTreeSet<String>,
    cells: BTreeMap<String, Cell>,
}

/// A cell's telemetry, as the page shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TelemetryView {
    pub tick: u64,
    pub armed: bool,
    pub holding: bool,
    /// This tick's reply was late.
    pub late: bool,
    /// This tick's correction was clipped by a safety limit.
    pub clipped: bool,
    /// Pose error against the desired pose: translation, mm, and rotation angle, degrees.
    pub error_mm: f64,
    pub error_deg: f64,
    /// The arm's reported pose against control's own sum of corrections, mm.
    pub arm_drift_mm: f64,
    /// Records received in the last second.
    pub rate_hz: f64,
    /// Age on arrival over the last second, ms (from the bridge's send, by the wall clocks).
    pub age_ms_p50: f64,
    pub age_ms_max: f64,
    /// Since the newest record arrived, s.
    pub since_s: f64,
}

/// A cell's frame, as the page's snapshot names it (the JPEG itself is fetched apart).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameView {
    pub seq: u64,
    pub bytes: usize,
    pub since_s: f64,
}

/// One cell in the page's snapshot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellView {
    /// The key name (`servo/cells/<cell>/...`).
    pub cell: String,
    /// Its bridge's liveliness token is seen.
    pub up: bool,
    pub losses: u32,
    /// Since it last came up or went away, s.
    pub since_change_s: Option<f64>,
    pub info: Option<CellInfo>,
    pub status: Option<SystemStatus>,
    pub status_age_s: Option<f64>,
    pub status_error: Option<String>,
    pub telemetry: Option<TelemetryView>,
    pub link: Option<LinkCountersV1>,
    pub link_age_s: Option<f64>,
    pub frame: Option<FrameView>,
    /// `[t_s, error_mm, error_deg]`, oldest first, `t_s` relative to the snapshot (≤ 0).
    pub history: Vec<[f64; 3]>,
    pub bad_records: u64,
    pub last_bad: Option<String>,
}

fn norm3(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn secs(now: Instant, then: Instant) -> f64 {
    now.saturating_duration_since(then).as_secs_f64()
}

impl Cells {
    /// No cell yet; `only` names the cells to keep (all when empty).
    pub fn new(only: Vec<String>) -> Self {
        Self {
            start: Instant::now(),
            only,
            excluded: BTreeSet::new(),
            cells: BTreeMap::new(),
        }
    }

    /// Whether `cell` is one this desk shows. A cell named by `system.name` or its prefix is
    /// known only once its info has come, so until then every cell is kept.
    fn wanted(&self, cell: &str) -> bool {
        if self.excluded.contains(cell) {
            return false;
        }
        if self.only.is_empty() || self.only.iter().any(|o| o == cell) {
            return true;
        }
        match self.cells.get(cell).and_then(|c| c.info.as_ref()) {
            Some(i) => self
                .only
                .iter()
                .any(|o| *o == i.name || *o == i.service_prefix),
            None => true,
        }
    }

    fn entry(&mut self, cell: &str) -> Option<&mut Cell> {
        if !self.wanted(cell) {
            return None;
        }
        Some(self.cells.entry(cell.to_string()).or_default())
    }

    /// Its bridge came up (`true`) or went away.
    pub fn alive(&mut self, cell: &str, up: bool, now: Instant) {
        if let Some(c) = self.entry(cell)
            && c.up != up
        {
            if !up {
                c.losses += 1;
            }
            c.up = up;
            c.changed = Some(now);
        }
    }

    pub fn info(&mut self, cell: &str, info: CellInfo) {
        if let Some(c) = self.entry(cell) {
            c.info = Some(info);
        }
        // Named by `system.name` or prefix: now that it is known, a cell that is not one of
        // those asked for leaves the view.
        if !self.wanted(cell) {
            self.cells.remove(cell);
            self.excluded.insert(cell.to_string());
        }
    }

    /// The answer to a status question: the status, or why there was none.
    pub fn status(&mut self, cell: &str, status: Result<SystemStatus, String>, now: Instant) {
        if let Some(c) = self.entry(cell) {
            match status {
                Ok(s) => {
                    c.status = Some((s, now));
                    c.status_error = None;
                }
                Err(e) => c.status_error = Some(e),
            }
        }
    }

    /// A telemetry record that was `age_ms` old on arrival.
    pub fn telemetry(&mut self, cell: &str, t: &ControlTelemetryV1, age_ms: f64, now: Instant) {
        let since = now.saturating_duration_since(self.start);
        let Some(c) = self.entry(cell) else { return };
        c.arrivals.push_back((now, age_ms));
        while c
            .arrivals
            .front()
            .is_some_and(|(at, _)| now.saturating_duration_since(*at) > RATE_WINDOW)
        {
            c.arrivals.pop_front();
        }
        let due = c
            .history
            .back()
            .is_none_or(|p| since.saturating_sub(p.0) >= HISTORY_EVERY);
        if due {
            c.history.push_back((
                since,
                norm3(&t.error[..3]) * 1e3,
                norm3(&t.error[3..]).to_degrees(),
            ));
            let keep = Duration::from_secs_f64(HISTORY_S);
            while c
                .history
                .front()
                .is_some_and(|p| since.saturating_sub(p.0) > keep)
            {
                c.history.pop_front();
            }
        }
        c.telemetry = Some((*t, now));
    }

    pub fn link(&mut self, cell: &str, l: &LinkCountersV1, now: Instant) {
        if let Some(c) = self.entry(cell) {
            c.link = Some((*l, now));
        }
    }

    pub fn frame(&mut self, cell: &str, jpeg: Arc<[u8]>, now: Instant) {
        if let Some(c) = self.entry(cell) {
            let seq = c.frame.as_ref().map_or(0, |f| f.seq) + 1;
            c.frame = Some(Frame { seq, jpeg, at: now });
        }
    }

    /// A record this version could not read (kept: the page says so, the rest goes on).
    pub fn bad(&mut self, cell: &str, what: String) {
        if let Some(c) = self.entry(cell) {
            c.bad_records += 1;
            c.last_bad = Some(what);
        }
    }

    /// The cells whose bridge is up, and whether each still lacks its info.
    pub fn up(&self) -> Vec<(String, bool)> {
        self.cells
            .iter()
            .filter(|(_, c)| c.up)
            .map(|(n, c)| (n.clone(), c.info.is_none()))
            .collect()
    }

    /// The newest frame of `cell`.
    pub fn frame_of(&self, cell: &str) -> Option<Frame> {
        self.cells.get(cell)?.frame.clone()
    }

    /// Every cell, sorted by key name, as of `now`.
    pub fn snapshot(&self, now: Instant) -> Vec<CellView> {
        let t_now = secs(now, self.start);
        self.cells
            .iter()
            .map(|(name, c)| {
                let telemetry = c.telemetry.as_ref().map(|(t, at)| {
                    let recent: Vec<f64> = c
                        .arrivals
                        .iter()
                        .filter(|(a, _)| now.saturating_duration_since(*a) <= RATE_WINDOW)
                        .map(|(_, age)| *age)
                        .collect();
                    let mut sorted = recent.clone();
                    sorted.sort_by(f64::total_cmp);
                    TelemetryView {
                        tick: t.tick,
                        armed: t.flags & telemetry_flags::ARMED != 0,
                        holding: t.flags & telemetry_flags::HOLDING != 0,
                        late: t.flags & telemetry_flags::LATE != 0,
                        clipped: t.flags & telemetry_flags::CLIPPED != 0,
                        error_mm: norm3(&t.error[..3]) * 1e3,
                        error_deg: norm3(&t.error[3..]).to_degrees(),
                        arm_drift_mm: t.arm_drift[0] * 1e3,
                        rate_hz: recent.len() as f64 / RATE_WINDOW.as_secs_f64(),
                        age_ms_p50: sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN),
                        age_ms_max: sorted.last().copied().unwrap_or(f64::NAN),
                        since_s: secs(now, *at),
                    }
                });
                CellView {
                    cell: name.clone(),
                    up: c.up,
                    losses: c.losses,
                    since_change_s: c.changed.map(|at| secs(now, at)),
                    info: c.info.clone(),
                    status: c.status.as_ref().map(|(s, _)| s.clone()),
                    status_age_s: c.status.as_ref().map(|(_, at)| secs(now, *at)),
                    status_error: c.status_error.clone(),
                    telemetry,
                    link: c.link.map(|(l, _)| l),
                    link_age_s: c.link.as_ref().map(|(_, at)| secs(now, *at)),
                    frame: c.frame.as_ref().map(|f| FrameView {
                        seq: f.seq,
                        bytes: f.jpeg.len(),
                        since_s: secs(now, f.at),
                    }),
                    history: c
                        .history
                        .iter()
                        .map(|p| [p.0.as_secs_f64() - t_now, p.1, p.2])
                        .collect(),
                    bad_records: c.bad_records,
                    last_bad: c.last_bad.clone(),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(cell: &str, name: &str) -> CellInfo {
        CellInfo {
            cell: cell.into(),
            name: name.into(),
            service_prefix: format!("{cell}-prefix"),
            host: "h".into(),
            robot: "valii".into(),
            bridge_pid: 1,
            allow_commands: false,
            frames_hz: 0.0,
        }
    }

    fn telemetry(tick: u64, error_mm: f64) -> ControlTelemetryV1 {
        ControlTelemetryV1 {
            tick,
            error: [error_mm * 1e-3, 0.0, 0.0, 0.0, 0.0, 1f64.to_radians()],
            flags: telemetry_flags::ARMED,
            ..ControlTelemetryV1::default()
        }
    }

    #[test]
    fn a_cell_comes_up_goes_away_and_comes_back() {
        let mut c = Cells::new(vec![]);
        let t0 = Instant::now();
        c.alive("b", true, t0);
        c.alive("a", true, t0);
        c.alive("a", true, t0);
        c.alive("a", false, t0 + Duration::from_secs(1));
        c.alive("a", true, t0 + Duration::from_secs(2));
        let s = c.snapshot(t0 + Duration::from_secs(3));
        assert_eq!(
            s.iter().map(|v| v.cell.as_str()).collect::<Vec<_>>(),
            ["a", "b"]
        );
        assert!(s[0].up);
        assert_eq!(s[0].losses, 1);
        assert!((s[0].since_change_s.unwrap() - 1.0).abs() < 1e-9);
        assert_eq!(s[1].losses, 0);
        assert_eq!(c.up(), vec![("a".into(), true), ("b".into(), true)]);
        c.info("a", info("a", "A"));
        assert_eq!(c.up(), vec![("a".into(), false), ("b".into(), true)]);
    }

    #[test]
    fn telemetry_gives_rate_age_error_and_a_decimated_history() {
        let mut c = Cells::new(vec![]);
        let t0 = c.start;
        // 2 s at 50 a second, 3 ms old each, error 4 mm and 1 degree.
        for i in 0..100u64 {
            let at = t0 + Duration::from_millis(20 * i);
            c.telemetry("a", &telemetry(i, 4.0), 3.0, at);
        }
        let now = t0 + Duration::from_millis(1990);
        let s = &c.snapshot(now)[0];
        let t = s.telemetry.as_ref().unwrap();
        assert_eq!(t.tick, 99);
        assert!(t.armed && !t.holding);
        assert!((t.error_mm - 4.0).abs() < 1e-9 && (t.error_deg - 1.0).abs() < 1e-9);
        assert!((45.0..=51.0).contains(&t.rate_hz), "{}", t.rate_hz);
        assert_eq!((t.age_ms_p50, t.age_ms_max), (3.0, 3.0));
        // One point every 100 ms: 20 in 2 s, the newest 10 ms before the snapshot.
        assert_eq!(s.history.len(), 20);
        assert!(s.history.iter().all(|p| p[0] <= 0.0 && p[0] > -2.0));
        // Silence: the rate falls to 0, the newest record stays.
        let s = &c.snapshot(now + Duration::from_secs(5))[0];
        let t = s.telemetry.as_ref().unwrap();
        assert_eq!(t.rate_hz, 0.0);
        assert!(t.since_s > 5.0);
    }

    #[test]
    fn the_history_keeps_its_last_seconds_only() {
        let mut c = Cells::new(vec![]);
        let t0 = c.start;
        for i in 0..600u64 {
            c.telemetry(
                "a",
                &telemetry(i, 1.0),
                1.0,
                t0 + Duration::from_millis(100 * i),
            );
        }
        let h = &c.snapshot(t0 + Duration::from_secs(60))[0].history;
        assert!(h.len() <= (HISTORY_S * 10.0) as usize + 1, "{}", h.len());
        assert!(h[0][0] >= -HISTORY_S - 1.2, "{:?}", h[0]);
    }

    #[test]
    fn a_desk_asked_for_one_cell_by_its_name_drops_the_others_once_they_are_known() {
        let mut c = Cells::new(vec!["B PUMA".into()]);
        let now = Instant::now();
        c.alive("a", true, now);
        c.alive("b", true, now);
        assert_eq!(c.snapshot(now).len(), 2, "not known yet: both kept");
        c.info("a", info("a", "A PUMA"));
        c.info("b", info("b", "B PUMA"));
        let s = c.snapshot(now);
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].cell, "b");
        c.telemetry("a", &telemetry(1, 1.0), 1.0, now);
        assert_eq!(
            c.snapshot(now).len(),
            1,
            "a dropped cell is not brought back"
        );
    }

    #[test]
    fn frames_are_numbered_and_bad_records_counted() {
        let mut c = Cells::new(vec![]);
        let now = Instant::now();
        assert!(c.frame_of("a").is_none());
        c.frame("a", Arc::from(&b"\xff\xd8one"[..]), now);
        c.frame("a", Arc::from(&b"\xff\xd8two"[..]), now);
        let f = c.frame_of("a").unwrap();
        assert_eq!((f.seq, &f.jpeg[..]), (2, &b"\xff\xd8two"[..]));
        c.bad("a", "servo/cells/a/telemetry: not a record".into());
        let s = &c.snapshot(now)[0];
        assert_eq!(s.frame.as_ref().map(|f| (f.seq, f.bytes)), Some((2, 5)));
        assert_eq!(s.bad_records, 1);
        c.status("a", Err("no answer".into()), now);
        assert_eq!(
            c.snapshot(now)[0].status_error.as_deref(),
            Some("no answer")
        );
    }
}
