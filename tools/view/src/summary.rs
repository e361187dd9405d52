//! `servo report FILE.mcap`: what a recording holds, channel by channel (messages, first and
//! last log time, rate), read back with the `mcap` crate.

use std::{collections::BTreeMap, fmt, path::Path};

use anyhow::Context;
use serde::{Deserialize, Serialize};

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelSummary {
    pub topic: String,
    pub schema: String,
    pub messages: u64,
    /// Log times, ns.
    pub first_ns: u64,
    pub last_ns: u64,
    pub bytes: u64,
}

/// A recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct McapSummary {
    pub file: String,
    pub file_bytes: u64,
    pub messages: u64,
    pub duration_s: f64,
    pub channels: Vec<ChannelSummary>,
    /// The metadata records (`servo`: the clock).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// Reads `path` whole and sums it up.
pub fn read(path: &Path) -> anyhow::Result<McapSummary> {
    let buf = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let bad =
        |e: mcap::McapError| anyhow::anyhow!("{}: not a readable MCAP file: {e}", path.display());
    let mut channels: BTreeMap<u16, ChannelSummary> = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).map_err(bad)? {
        let m = m.map_err(bad)?;
        let c = channels
            .entry(m.channel.id)
            .or_insert_with(|| ChannelSummary {
                topic: m.channel.topic.clone(),
                schema: m
                    .channel
                    .schema
                    .as_ref()
                    .map_or(String::new(), |s| s.name.clone()),
                messages: 0,
                first_ns: m.log_time,
                last_ns: m.log_time,
                bytes: 0,
            });
        c.messages += 1;
        c.first_ns = c.first_ns.min(m.log_time);
        c.last_ns = c.last_ns.max(m.log_time);
        c.bytes += m.data.len() as u64;
    }
    let mut metadata = BTreeMap::new();
    if let Some(summary) = mcap::Summary::read(&buf).map_err(bad)? {
        for idx in &summary.metadata_indexes {
            if let Ok(md) = mcap::read::metadata(&buf, idx) {
                metadata.insert(md.name.clone(), md.metadata.clone());
            }
        }
    }
    let first = channels.values().map(|c| c.first_ns).min().unwrap_or(0);
    let last = channels.values().map(|c| c.last_ns).max().unwrap_or(0);
    Ok(McapSummary {
        file: path.display().to_string(),
        file_bytes: buf.len() as u64,
        messages: channels.values().map(|c| c.messages).sum(),
        duration_s: last.saturating_sub(first) as f64 * 1e-9,
        channels: channels.into_values().collect(),
        metadata,
    })
}

impl fmt::Display for McapSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{}: {:.1} MB, {} messages over {:.1} s",
            self.file,
            self.file_bytes as f64 * 1e-6,
            self.messages,
            self.duration_s
        )?;
        writeln!(
            f,
            "  {:<20} {:<27} {:>8} {:>9} {:>10}",
            "topic", "schema", "messages", "per s", "MB"
        )?;
        for c in &self.channels {
            let span = c.last_ns.saturating_sub(c.first_ns) as f64 * 1e-9;
            let rate = if span > 0.0 {
                (c.messages.saturating_sub(1)) as f64 / span
            } else {
                0.0
            };
            writeln!(
                f,
                "  {:<20} {:<27} {:>8} {:>9.1} {:>10.2}",
                c.topic,
                c.schema,
                c.messages,
                rate,
                c.bytes as f64 * 1e-6
            )?;
        }
        Ok(())
    }
}
