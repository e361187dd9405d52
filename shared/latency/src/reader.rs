//! Reads HdrHistogram interval logs: ours, and those of HdrHistogram's Java tools (jHiccup,
//! HistogramLogWriter), with or without tags, StartTime and BaseTime headers.
//!
//! A log cut off mid-line (a process killed while writing) is read up to its last complete
//! interval: an undecodable last line is reported in [`IntervalLog::truncated_line`], not as
//! an error. An undecodable line elsewhere is an error naming the file and line.

use std::path::Path;

use base64::Engine;
use hdrhistogram::{Histogram, serialization::Deserializer};

use crate::LatencyError;

/// One interval of a log.
#[derive(Debug, Clone)]
pub struct LoggedInterval {
    pub tag: Option<String>,
    /// Interval start, seconds (since BaseTime when present, else as written).
    pub start_s: f64,
    pub duration_s: f64,
    /// The `Interval_Max` column as written (the writer may have divided it).
    pub max_column: f64,
    pub histogram: Histogram<u64>,
}

/// A whole log.
#[derive(Debug, Clone)]
pub struct IntervalLog {
    /// The file (or name) it was read from, for messages.
    pub origin: String,
    /// `#[StartTime: ...]`, seconds since the epoch.
    pub start_time_s: Option<f64>,
    /// `#[BaseTime: ...]`, seconds since the epoch.
    pub base_time_s: Option<f64>,
    pub intervals: Vec<LoggedInterval>,
    /// Line number of an undecodable last line that was skipped.
    pub truncated_line: Option<usize>,
}

impl IntervalLog {
    /// All intervals (of `tag`, or untagged when `None`) added together, the way Java's
    /// HistogramLogProcessor accumulates: a copy of the first interval's histogram, reset and
    /// auto-resizing. `None` when there is no interval.
    pub fn total(&self, tag: Option<&str>) -> Option<Histogram<u64>> {
        let mut it = self.intervals.iter().filter(|i| i.tag.as_deref() == tag);
        let first = it.next()?;
        let mut total = first.histogram.clone();
        total.auto(true);
        for i in it {
            // Auto-resizing: adding cannot fail on range.
            let _ = total.add(&i.histogram);
        }
        Some(total)
    }

    /// The tags present (`None` for untagged intervals), in order of first appearance.
    pub fn tags(&self) -> Vec<Option<String>> {
        let mut tags: Vec<Option<String>> = Vec::new();
        for i in &self.intervals {
            if !tags.contains(&i.tag) {
                tags.push(i.tag.clone());
            }
        }
        tags
    }
}

/// Read the interval log at `path`.
pub fn read_log(path: &Path) -> Result<IntervalLog, LatencyError> {
    let bytes = std::fs::read(path).map_err(|source| LatencyError::Io {
        path: path.to_path_buf(),
        action: "read",
        source,
    })?;
    parse_log(&bytes, &path.display().to_string())
}

/// Parse an interval log's text; `origin` names it in messages.
pub fn parse_log(bytes: &[u8], origin: &str) -> Result<IntervalLog, LatencyError> {
    let text = String::from_utf8_lossy(bytes);
    let mut log = IntervalLog {
        origin: origin.to_string(),
        start_time_s: None,
        base_time_s: None,
        intervals: Vec::new(),
        truncated_line: None,
    };
    let lines: Vec<&str> = text.split('\n').collect();
    // The last line that has content: only it may be a truncated one.
    let last_content = lines.iter().rposition(|l| !l.trim().is_empty());
    let mut deserializer = Deserializer::new();
    for (i, raw) in lines.iter().enumerate() {
        let line = raw.trim_end_matches('\r').trim();
        let number = i + 1;
        if line.is_empty() {
            continue;
        }
        if let Some(rest) = line.strip_prefix('#') {
            if let Some(v) = header_value(rest, "StartTime:") {
                log.start_time_s = Some(v);
            } else if let Some(v) = header_value(rest, "BaseTime:") {
                log.base_time_s = Some(v);
            }
            continue;
        }
        if line.starts_with("\"StartTimestamp\"") || line.starts_with("\"Timestamp\"") {
            continue;
        }
        match parse_interval(line, &mut deserializer) {
            Ok(interval) => log.intervals.push(interval),
            Err(message) if Some(i) == last_content => {
                let _ = message;
                log.truncated_line = Some(number);
            }
            Err(message) => {
                return Err(LatencyError::Malformed {
                    origin: origin.to_string(),
                    line: number,
                    message,
                });
            }
        }
    }
    Ok(log)
}

fn header_value(comment: &str, key: &str) -> Option<f64> {
    let rest = comment.strip_prefix('[')?.trim_start().strip_prefix(key)?;
    rest.split(|c: char| c.is_whitespace() || c == ']' || c == ',')
        .find(|s| !s.is_empty())?
        .parse()
        .ok()
}

fn parse_interval(line: &str, deserializer: &mut Deserializer) -> Result<LoggedInterval, String> {
    let (tag, rest) = match line.strip_prefix("Tag=") {
        Some(r) => {
            let (t, rest) = r
                .split_once(',')
                .ok_or("a tag without the interval after it")?;
            (Some(t.to_string()), rest)
        }
        None => (None, line),
    };
    let fields: Vec<&str> = rest.split(',').collect();
    if fields.len() != 4 {
        return Err(format!(
            "expected `start,length,max,histogram` (4 comma-separated fields), found {} fields",
            fields.len()
        ));
    }
    let num = |s: &str, what: &str| {
        s.trim()
            .parse::<f64>()
            .map_err(|_| format!("{what} `{s}` is not a number"))
    };
    let start_s = num(fields[0], "interval start")?;
    let duration_s = num(fields[1], "interval length")?;
    let max_column = num(fields[2], "interval max")?;
    let payload = base64::engine::general_purpose::STANDARD
        .decode(fields[3].trim())
        .map_err(|e| format!("histogram payload is not base64: {e}"))?;
    let histogram: Histogram<u64> = deserializer
        .deserialize(&mut payload.as_slice())
        .map_err(|e| format!("histogram payload does not decode: {e:?}"))?;
    Ok(LoggedInterval {
        tag,
        start_s,
        duration_s,
        max_column,
        histogram,
    })
}
