//! `servo report FILE.hlog...`: reads HdrHistogram interval logs (ours or any HdrHistogram
//! tool's), prints a percentile table per log and over time, `--json` one object per log,
//! (`servo report FILE.mcap`: a recording's channels, `servo_view::summary`),
//! `--hgrm` HdrHistogram's `.hgrm` percentile distribution, `--plot` the percentile curves of
//! all logs in one picture. Values are in each log's own units unless `--unit-ratio` divides
//! them.

use std::{
    io::Write,
    path::{Path, PathBuf},
    process::ExitCode,
};

use anyhow::{Context, bail};
use clap::Args;
use hdrhistogram::Histogram;
use servo_latency::{IntervalLog, read_log};

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Interval logs to read (or recordings, FILE.mcap, to sum up).
    #[arg(required = true, value_name = "FILE.hlog")]
    pub logs: Vec<PathBuf>,
    /// One JSON object per log and line: file, count, min, p50, p99, p999, max (over all its
    /// intervals), plus mean and intervals.
    #[arg(long)]
    pub json: bool,
    /// Write the percentile distribution in HdrHistogram's .hgrm format: to this file for one
    /// log, into this folder (as <log>.hgrm) for several; `-` for stdout.
    #[arg(long, value_name = "PATH")]
    pub hgrm: Option<PathBuf>,
    /// Draw the percentile curves of the logs into one picture (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Only the intervals with this tag [default: the untagged ones, or the only tag there is].
    #[arg(long)]
    pub tag: Option<String>,
    /// Divide values by this in the table, .hgrm and plot (1000 turns ns into us); JSON stays
    /// in the log's units.
    #[arg(long, default_value_t = 1.0)]
    pub unit_ratio: f64,
    /// Percentile steps per halving of the distance to 100 % in the .hgrm (HdrHistogram's 5).
    #[arg(long, default_value_t = 5)]
    pub ticks: u32,
    /// Leave out the table over time.
    #[arg(long)]
    pub no_intervals: bool,
}

/// One log, read and summed.
struct Loaded {
    path: PathBuf,
    log: IntervalLog,
    tag: Option<String>,
    total: Histogram<u64>,
}

pub fn run(args: ReportArgs) -> anyhow::Result<ExitCode> {
    if !(args.unit_ratio > 0.0 && args.unit_ratio.is_finite()) {
        bail!(
            "--unit-ratio {}: expected a positive number",
            args.unit_ratio
        );
    }
    if args
        .logs
        .iter()
        .all(|p| p.extension().is_some_and(|e| e == "mcap"))
    {
        for p in &args.logs {
            let s = servo_view::summary::read(p)?;
            if args.json {
                println!("{}", serde_json::to_string(&s)?);
            } else {
                print!("{s}");
            }
        }
        return Ok(ExitCode::SUCCESS);
    }
    let mut loaded = Vec::with_capacity(args.logs.len());
    for path in &args.logs {
        let log = read_log(path)?;
        if let Some(line) = log.truncated_line {
            eprintln!(
                "servo report: {}: line {line} is incomplete (cut off while written); read up to the line before",
                path.display()
            );
        }
        let tag =
            pick_tag(&log, args.tag.as_deref()).with_context(|| format!("{}", path.display()))?;
        let total = log
            .total(tag.as_deref())
            .with_context(|| format!("{}: no intervals", path.display()))?;
        loaded.push(Loaded {
            path: path.clone(),
            log,
            tag,
            total,
        });
    }
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let hgrm_to_stdout = args.hgrm.as_deref() == Some(Path::new("-"));
    if hgrm_to_stdout {
        // stdout carries the .hgrm text only.
    } else if args.json {
        for l in &loaded {
            writeln!(out, "{}", serde_json::to_string(&json(l))?)?;
        }
    } else {
        for l in &loaded {
            write!(out, "{}", table(l, args.unit_ratio, !args.no_intervals))?;
        }
    }
    if let Some(target) = &args.hgrm {
        write_hgrm(target, &loaded, args.ticks, args.unit_ratio, &mut out)?;
    }
    if let Some(plot) = &args.plot {
        let curves: Vec<(String, &Histogram<u64>)> =
            loaded.iter().map(|l| (label(l), &l.total)).collect();
        draw(plot, &curves, args.unit_ratio)?;
        if !args.json && !hgrm_to_stdout {
            writeln!(out, "plot: {}", plot.display())?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The tag to report: the one asked for, else untagged intervals, else the only tag.
fn pick_tag(log: &IntervalLog, wanted: Option<&str>) -> anyhow::Result<Option<String>> {
    let tags = log.tags();
    if let Some(w) = wanted {
        if tags.iter().any(|t| t.as_deref() == Some(w)) {
            return Ok(Some(w.to_string()));
        }
        bail!("no intervals tagged `{w}` (tags: {})", show_tags(&tags));
    }
    if tags.is_empty() || tags.contains(&None) {
        return Ok(None);
    }
    if tags.len() == 1 {
        return Ok(tags[0].clone());
    }
    bail!(
        "several tags and no untagged intervals: pick one with --tag (tags: {})",
        show_tags(&tags)
    )
}

fn show_tags(tags: &[Option<String>]) -> String {
    tags.iter()
        .map(|t| t.clone().unwrap_or_else(|| "<untagged>".into()))
        .collect::<Vec<_>>()
        .join(", ")
}

fn label(l: &Loaded) -> String {
    let name = l.path.file_name().map_or_else(
        || l.path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    match &l.tag {
        Some(t) => format!("{name} [{t}]"),
        None => name,
    }
}

fn q(h: &Histogram<u64>, quantile: f64) -> u64 {
    if h.is_empty() {
        0
    } else {
        h.value_at_quantile(quantile)
    }
}

fn json(l: &Loaded) -> serde_json::Value {
    let h = &l.total;
    let intervals = l.log.intervals.iter().filter(|i| i.tag == l.tag).count();
    serde_json::json!({
        "file": l.path.display().to_string(),
        "tag": l.tag,
        "count": h.len(),
        "min": if h.is_empty() { 0 } else { h.min() },
        "p50": q(h, 0.5),
        "p99": q(h, 0.99),
        "p999": q(h, 0.999),
        "max": if h.is_empty() { 0 } else { h.max() },
        "mean": h.mean(),
        "intervals": intervals,
    })
}

fn table(l: &Loaded, ratio: f64, over_time: bool) -> String {
    let h = &l.total;
    let v = |x: u64| x as f64 / ratio;
    let intervals: Vec<_> = l.log.intervals.iter().filter(|i| i.tag == l.tag).collect();
    let span: f64 = intervals.iter().map(|i| i.duration_s).sum();
    let unit = if ratio == 1.0 {
        "log units".to_string()
    } else {
        format!("log units / {ratio}")
    };
    let mut s = format!(
        "{}: {} intervals, {:.1} s, values in {unit}\n",
        label(l),
        intervals.len(),
        span
    );
    s.push_str(&format!(
        "  {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}\n",
        "count", "min", "mean", "p50", "p90", "p99", "p99.9", "max"
    ));
    s.push_str(&format!(
        "  {:>10} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10.1}\n",
        h.len(),
        v(if h.is_empty() { 0 } else { h.min() }),
        h.mean() / ratio,
        v(q(h, 0.5)),
        v(q(h, 0.9)),
        v(q(h, 0.99)),
        v(q(h, 0.999)),
        v(if h.is_empty() { 0 } else { h.max() }),
    ));
    if over_time && intervals.len() > 1 {
        s.push_str(&format!(
            "  {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}\n",
            "t (s)", "count", "p50", "p99", "p99.9", "max"
        ));
        for i in &intervals {
            let ih = &i.histogram;
            s.push_str(&format!(
                "  {:>10.3} {:>10} {:>10.1} {:>10.1} {:>10.1} {:>10.1}\n",
                i.start_s,
                ih.len(),
                v(q(ih, 0.5)),
                v(q(ih, 0.99)),
                v(q(ih, 0.999)),
                v(if ih.is_empty() { 0 } else { ih.max() }),
            ));
        }
    }
    s
}

fn write_hgrm(
    target: &Path,
    loaded: &[Loaded],
    ticks: u32,
    ratio: f64,
    out: &mut impl Write,
) -> anyhow::Result<()> {
    let text = |l: &Loaded| servo_latency::hgrm::percentile_distribution(&l.total, ticks, ratio);
    if target == Path::new("-") {
        for l in loaded {
            out.write_all(text(l).as_bytes())?;
        }
        return Ok(());
    }
    if loaded.len() == 1 && !target.is_dir() {
        std::fs::write(target, text(&loaded[0]))
            .with_context(|| format!("writing {}", target.display()))?;
        return Ok(());
    }
    std::fs::create_dir_all(target).with_context(|| format!("creating {}", target.display()))?;
    for l in loaded {
        let stem = l
            .path
            .file_stem()
            .map_or_else(|| "log".into(), |s| s.to_string_lossy().into_owned());
        let p = target.join(format!("{stem}.hgrm"));
        std::fs::write(&p, text(l)).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// Percentile curves, HdrHistogram's plotter style: value against 1/(1-p) on a log axis.
fn draw(path: &Path, curves: &[(String, &Histogram<u64>)], ratio: f64) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    crate::plots::fonts()?;
    let size = (1000, 600);
    match ext.as_str() {
        "png" => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            plot_on(&root, curves, ratio)?;
            root.present()
                .with_context(|| format!("writing {}", path.display()))?;
        }
        "svg" => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            plot_on(&root, curves, ratio)?;
            root.present()
                .with_context(|| format!("writing {}", path.display()))?;
        }
        _ => bail!(
            "--plot {}: expected a .png or .svg file name",
            path.display()
        ),
    }
    Ok(())
}

fn plot_on<DB: plotters::prelude::DrawingBackend>(
    root: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    curves: &[(String, &Histogram<u64>)],
    ratio: f64,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    use plotters::prelude::*;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing the plot: {e:?}");
    root.fill(&WHITE).map_err(err)?;
    let mut points: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut x_max: f64 = 100.0;
    let mut y_max: f64 = 1.0;
    for (_, h) in curves {
        let mut pts = Vec::new();
        for v in h.iter_quantiles(5) {
            let qv = v.quantile_iterated_to();
            if qv >= 1.0 {
                break;
            }
            let x = 1.0 / (1.0 - qv);
            let y = v.value_iterated_to() as f64 / ratio;
            pts.push((x, y.max(1e-9)));
            x_max = x_max.max(x);
            y_max = y_max.max(y);
        }
        points.push(pts);
    }
    let x_max = 10f64.powf(x_max.log10().ceil());
    let mut chart = ChartBuilder::on(root)
        .caption("latency by percentile", ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((1.0f64..x_max).log_scale(), 0.0f64..y_max * 1.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc(if ratio == 1.0 {
            "value (log units)".to_string()
        } else {
            format!("value (log units / {ratio})")
        })
        .x_label_formatter(&|x| percentile_label(*x))
        .draw()
        .map_err(err)?;
    let colours = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
    for (i, ((name, _), pts)) in curves.iter().zip(&points).enumerate() {
        let c = colours[i % colours.len()];
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(err)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(err)?;
    Ok(())
}

/// 1/(1-p) as a percentile: 1 -> 0%, 10 -> 90%, 100 -> 99%, 1000 -> 99.9%.
fn percentile_label(x: f64) -> String {
    let p = 100.0 * (1.0 - 1.0 / x);
    let nines = x.log10().round() as i32;
    if (x - 10f64.powi(nines)).abs() / x < 1e-6 && nines >= 0 {
        let decimals = (nines - 2).max(0) as usize;
        format!("{p:.decimals$}%")
    } else {
        String::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_labels_at_the_decades() {
        assert_eq!(percentile_label(1.0), "0%");
        assert_eq!(percentile_label(10.0), "90%");
        assert_eq!(percentile_label(100.0), "99%");
        assert_eq!(percentile_label(1000.0), "99.9%");
        assert_eq!(percentile_label(10000.0), "99.99%");
        assert_eq!(percentile_label(30.0), "");
    }
}
