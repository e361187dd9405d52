//! `servo bench summary`: the table of the last `cargo bench` run, from criterion's
//! `<target>/criterion/**/new/estimates.json` (and `benchmark.json` beside it for the name):
//! per benchmark its median with the 95 % confidence interval, mean, standard deviation and when
//! it was measured.
//!
//! Not real-time code: it allocates and blocks freely.

use std::{
    path::{Path, PathBuf},
    process::ExitCode,
};

use anyhow::{Context, bail};
use clap::Args;
use serde::Serialize;

#[derive(Debug, Args)]
pub struct SummaryArgs {
    /// Criterion's output folder [default: $CARGO_TARGET_DIR/criterion, else target/criterion].
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Print a JSON list instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// One benchmark's estimates, nanoseconds per iteration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchRow {
    /// `group/function/value` as criterion names it.
    pub id: String,
    pub median_ns: f64,
    pub median_lo_ns: f64,
    pub median_hi_ns: f64,
    pub mean_ns: f64,
    pub std_dev_ns: f64,
    /// When `estimates.json` was written (UTC, RFC 3339).
    pub measured: String,
}

pub fn summary(a: SummaryArgs) -> anyhow::Result<ExitCode> {
    let dir = a.dir.unwrap_or_else(|| {
        std::env::var_os("CARGO_TARGET_DIR")
            .map_or_else(|| PathBuf::from("target"), PathBuf::from)
            .join("criterion")
    });
    let rows = read_all(&dir)?;
    if rows.is_empty() {
        bail!(
            "no criterion results under {} (run `cargo bench -p servo-benches` first)",
            dir.display()
        );
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print!("{}", table(&rows));
    }
    Ok(ExitCode::SUCCESS)
}

/// Every benchmark under `dir`, sorted by name.
pub fn read_all(dir: &Path) -> anyhow::Result<Vec<BenchRow>> {
    if !dir.is_dir() {
        bail!(
            "{} is not a folder (run `cargo bench -p servo-benches` first, or give --dir)",
            dir.display()
        );
    }
    let pattern = format!("{}/**/new/estimates.json", dir.display());
    let mut rows = Vec::new();
    for entry in glob::glob(&pattern).context("criterion folder pattern")? {
        let path = entry?;
        rows.push(read_one(&path, dir)?);
    }
    rows.sort_by(|a, b| a.id.cmp(&b.id));
    Ok(rows)
}

/// The parts of criterion's `estimates.json` the summary reads.
#[derive(Debug, serde::Deserialize)]
struct Estimates {
    median: Estimate,
    mean: Estimate,
    std_dev: Estimate,
}

#[derive(Debug, serde::Deserialize)]
struct Estimate {
    point_estimate: f64,
    confidence_interval: Interval,
}

#[derive(Debug, serde::Deserialize)]
struct Interval {
    lower_bound: f64,
    upper_bound: f64,
}

/// The part of criterion's `benchmark.json` the summary reads.
#[derive(Debug, serde::Deserialize)]
struct Benchmark {
    full_id: String,
}

/// One `new/estimates.json`.
pub fn read_one(path: &Path, root: &Path) -> anyhow::Result<BenchRow> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let e: Estimates = serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(
        &text,
    ))
    .map_err(|e| {
        anyhow::anyhow!(
            "{}: not criterion's estimates: no number at {}: {}",
            path.display(),
            e.path(),
            e.inner()
        )
    })?;
    let new = path.parent().context("estimates.json has a folder")?;
    let id = std::fs::read_to_string(new.join("benchmark.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Benchmark>(&t).ok())
        .map(|b| b.full_id)
        .unwrap_or_else(|| {
            // The folder path below the root, without `new`.
            new.parent()
                .and_then(|p| p.strip_prefix(root).ok())
                .map_or_else(|| new.display().to_string(), |p| p.display().to_string())
        });
    let measured = std::fs::metadata(path)
        .and_then(|m| m.modified())
        .map(|t| humantime::format_rfc3339_seconds(t).to_string())
        .unwrap_or_default();
    Ok(BenchRow {
        id,
        median_ns: e.median.point_estimate,
        median_lo_ns: e.median.confidence_interval.lower_bound,
        median_hi_ns: e.median.confidence_interval.upper_bound,
        mean_ns: e.mean.point_estimate,
        std_dev_ns: e.std_dev.point_estimate,
        measured,
    })
}

/// A duration in nanoseconds with a readable unit.
pub fn human(ns: f64) -> String {
    if ns >= 1e9 {
        format!("{:.3} s", ns / 1e9)
    } else if ns >= 1e6 {
        format!("{:.3} ms", ns / 1e6)
    } else if ns >= 1e3 {
        format!("{:.2} us", ns / 1e3)
    } else {
        format!("{ns:.1} ns")
    }
}

/// The summary table.
pub fn table(rows: &[BenchRow]) -> String {
    let w = rows.iter().map(|r| r.id.len()).max().unwrap_or(9).max(9);
    let mut s = format!(
        "{:<w$}  {:>11}  {:>25}  {:>11}  {:>11}  measured\n",
        "benchmark", "median", "95 % interval of median", "mean", "std dev"
    );
    for r in rows {
        s += &format!(
            "{:<w$}  {:>11}  {:>25}  {:>11}  {:>11}  {}\n",
            r.id,
            human(r.median_ns),
            format!("{} .. {}", human(r.median_lo_ns), human(r.median_hi_ns)),
            human(r.mean_ns),
            human(r.std_dev_ns),
            r.measured
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimates(median: f64) -> String {
        let e = |v: f64| {
            serde_json::json!({"point_estimate": v, "standard_error": 1.0,
                "confidence_interval": {"confidence_level": 0.95, "lower_bound": v * 0.9, "upper_bound": v * 1.1}})
        };
        serde_json::json!({"mean": e(median * 1.2), "median": e(median), "std_dev": e(median / 10.0),
            "median_abs_dev": e(1.0)})
        .to_string()
    }

    #[test]
    fn reads_every_benchmark_under_the_folder_by_name() {
        let root = tempfile::tempdir().unwrap();
        let a = root.path().join("vision_640x480/extract_full/new");
        let b = root.path().join("transport/65536/new");
        let old = root.path().join("transport/65536/base");
        for d in [&a, &b, &old] {
            std::fs::create_dir_all(d).unwrap();
        }
        std::fs::write(a.join("estimates.json"), estimates(173_000.0)).unwrap();
        std::fs::write(
            a.join("benchmark.json"),
            r#"{"full_id": "vision_640x480/extract_full"}"#,
        )
        .unwrap();
        // No benchmark.json: named by its folder. A `base` (the run before) is not read.
        std::fs::write(b.join("estimates.json"), estimates(2.5e6)).unwrap();
        std::fs::write(old.join("estimates.json"), estimates(1.0)).unwrap();
        let rows = read_all(root.path()).unwrap();
        assert_eq!(rows.len(), 2, "{rows:?}");
        assert_eq!(rows[0].id, "transport/65536");
        assert_eq!(rows[1].id, "vision_640x480/extract_full");
        assert_eq!(rows[1].median_ns, 173_000.0);
        assert!((rows[1].median_hi_ns - 190_300.0).abs() < 1e-6);
        let t = table(&rows);
        assert!(t.contains("173.00 us") && t.contains("2.500 ms"), "{t}");
    }

    #[test]
    fn a_broken_file_is_named_and_a_missing_folder_explained() {
        let root = tempfile::tempdir().unwrap();
        let d = root.path().join("x/new");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("estimates.json"), r#"{"median": {}}"#).unwrap();
        let e = format!("{:#}", read_all(root.path()).unwrap_err());
        assert!(
            e.contains("estimates.json") && e.contains("median") && e.contains("point_estimate"),
            "{e}"
        );
        let e = format!("{:#}", read_all(&root.path().join("nope")).unwrap_err());
        assert!(e.contains("cargo bench"), "{e}");
    }
}
