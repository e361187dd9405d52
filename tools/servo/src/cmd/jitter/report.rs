//! What `servo jitter` prints: the line each second, the final table, `--json`, and the
//! period rows of a live link.

use servo_latency::{IntervalStats, MetricSummary};

use super::JitterResult;

fn us(ns: f64) -> f64 {
    (ns / 1000.0 * 1000.0).round() / 1000.0
}

pub(super) fn live_line(s: &IntervalStats) -> String {
    let m = &s.metrics[0];
    format!(
        "{:>6.1} s  samples {:>7}  min {:>8.1}  avg {:>8.1}  p99 {:>8.1}  max {:>8.1} us{}",
        s.start_s + s.duration_s,
        m.count,
        m.min as f64 / 1000.0,
        m.mean / 1000.0,
        m.p99 as f64 / 1000.0,
        m.max as f64 / 1000.0,
        if s.dropped > 0 {
            format!("  dropped {}", s.dropped)
        } else {
            String::new()
        }
    )
}

pub fn to_json(r: &JitterResult) -> serde_json::Value {
    let l = &r.latency;
    serde_json::json!({
        "min_us": us(l.min as f64),
        "avg_us": us(l.mean),
        "p50_us": us(l.p50 as f64),
        "p99_us": us(l.p99 as f64),
        "p999_us": us(l.p999 as f64),
        "max_us": us(l.max as f64),
        "samples": l.count,
        "overruns": r.overruns,
        "dropped": r.dropped,
        "interval_us": r.interval_us,
        "duration_s": r.duration_s,
        "cpu": r.cpu,
        "priority": r.priority,
        "mlocked": r.mlocked,
        "cpu_dma_latency_us": r.pm_qos_us,
        "load": r.load.map(|(k, n)| format!("{} x{n}", format!("{k:?}").to_lowercase())),
        "refusals": r.rt.refusals,
        "hlog": r.hlog.as_ref().map(|p| p.display().to_string()),
    })
}

pub fn table(r: &JitterResult) -> String {
    let l = &r.latency;
    let mut s = format!(
        "servo jitter: {} samples, interval {} us, {} s, cpu {}, {}, {}, {}, load {}\n",
        l.count,
        r.interval_us,
        r.duration_s,
        r.cpu.map_or("not pinned".into(), |c| c.to_string()),
        r.priority
            .map_or("SCHED_OTHER".into(), |p| format!("SCHED_FIFO {p}")),
        if r.mlocked { "mlocked" } else { "not mlocked" },
        r.pm_qos_us
            .map_or("idle states allowed".into(), |u| format!(
                "cpu_dma_latency {u}"
            )),
        r.load.map_or("none".into(), |(k, n)| format!(
            "{} x{n}",
            format!("{k:?}").to_lowercase()
        )),
    );
    s.push_str(&format!(
        "{:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}\n",
        "min us", "avg us", "p50 us", "p99 us", "p99.9 us", "max us", "overruns"
    ));
    s.push_str(&format!(
        "{:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10}\n",
        l.min as f64 / 1000.0,
        l.mean / 1000.0,
        l.p50 as f64 / 1000.0,
        l.p99 as f64 / 1000.0,
        l.p999 as f64 / 1000.0,
        l.max as f64 / 1000.0,
        r.overruns
    ));
    if r.dropped > 0 {
        s.push_str(&format!("dropped samples: {}\n", r.dropped));
    }
    if let Some(p) = &r.hlog {
        s.push_str(&format!("interval log: {}\n", p.display()));
    }
    s
}

/// The table of a listening run: the period and its deviation (min, average, p50, p99, max).
pub(super) fn print_periods(rows: [(&str, &MetricSummary); 2]) {
    println!(
        "{:>16} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "", "min us", "avg us", "p50 us", "p99 us", "max us"
    );
    for (name, m) in rows {
        println!(
            "{:>16} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10.1}",
            name,
            m.min as f64 / 1e3,
            m.mean / 1e3,
            m.p50 as f64 / 1e3,
            m.p99 as f64 / 1e3,
            m.max as f64 / 1e3
        );
    }
}
