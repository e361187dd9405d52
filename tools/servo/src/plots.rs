//! The pictures of a run: tracking error against time, the latency percentile curves of the
//! run's histogram logs, and the latency budget against the ALTER tick.

use std::path::Path;

use plotters::prelude::*;

use servo_supervisor::monitor::ErrorSample;

/// `tracking.png`: translation (mm) and rotation (degrees) error of the true relative pose
/// against the desired one.
pub fn tracking(path: &Path, errors: &[ErrorSample], marks: &[(f64, &str)]) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, (1200, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(350);
    let t_max = errors.iter().map(|e| e.t_s).fold(1.0, f64::max);
    for (area, title, unit, f) in [
        (
            &top,
            "translation error",
            "mm",
            (|e: &ErrorSample| e.mm) as fn(&ErrorSample) -> f64,
        ),
        (&bottom, "rotation error", "deg", |e: &ErrorSample| e.deg),
    ] {
        let y_max = errors.iter().map(f).fold(0.1, f64::max) * 1.1;
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("{title} (true relative pose vs desired)"),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_max, 0.0..y_max)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(unit)
            .draw()?;
        chart.draw_series(LineSeries::new(errors.iter().map(|e| (e.t_s, f(e))), &BLUE))?;
        for (i, (t, label)) in marks.iter().enumerate() {
            chart.draw_series(LineSeries::new(
                [(*t, 0.0), (*t, y_max)],
                RED.stroke_width(1),
            ))?;
            // Three rows of labels, so that marks seconds apart (a stop and its cont) stay
            // readable.
            let row = [0.95, 0.88, 0.81][i % 3];
            chart.draw_series(std::iter::once(Text::new(
                label.to_string(),
                (*t, y_max * row),
                ("sans-serif", 12),
            )))?;
        }
    }
    root.present()?;
    Ok(())
}

/// `latency.png`: percentile curves (value against 1/(1-p), log scale) of several logs.
pub fn latency(path: &Path, logs: &[(String, hdrhistogram::Histogram<u64>)]) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, (1200, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let y_max = logs
        .iter()
        .filter(|(_, h)| !h.is_empty())
        .map(|(_, h)| h.max() as f64 * 1e-3)
        .fold(1.0, f64::max)
        * 1.2;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "latency percentiles (the tick is 28 ms = 28000 us)",
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((1.0f64..100_000.0).log_scale(), (1.0f64..y_max).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("percentile: 1/(1-p) (10 = p90, 100 = p99, 1000 = p99.9)")
        .y_desc("microseconds")
        .draw()?;
    let colours = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
    for (i, (name, h)) in logs.iter().enumerate() {
        if h.is_empty() {
            continue;
        }
        let c = colours[i % colours.len()];
        let pts: Vec<(f64, f64)> = (0..=400)
            .map(|k| {
                let p = 1.0 - 10f64.powf(-(k as f64) / 80.0);
                (
                    1.0 / (1.0 - p).max(1e-5),
                    (h.value_at_quantile(p.min(0.99999)) as f64 * 1e-3).max(1.0),
                )
            })
            .collect();
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// One bar of the budget picture: a stage starting at `start_ms` (where the stage before it ends
/// at p50) and lasting `p50_ms` (solid) and `p99_ms` (light) milliseconds.
#[derive(Debug, Clone, PartialEq)]
pub struct BudgetBar {
    pub label: String,
    pub start_ms: f64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    /// Drawn in the second colour (the ALTER link's stages).
    pub link: bool,
}

/// `budget.png`: one horizontal bar per stage, p50 solid and p99 light, against the tick and
/// the deadline (vertical lines).
pub fn budget(
    path: &Path,
    title: &str,
    bars: &[BudgetBar],
    tick_ms: f64,
    deadline_ms: f64,
) -> anyhow::Result<()> {
    let (width, label_w) = (1400u32, 330u32);
    let height = 120 + 46 * bars.len().max(1) as u32;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let x_max = bars
        .iter()
        .map(|b| b.start_ms + b.p99_ms.max(b.p50_ms))
        .fold(tick_ms, f64::max)
        * 1.08;
    let n = bars.len().max(1) as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .margin_left(label_w)
        .x_label_area_size(40)
        .y_label_area_size(0)
        .build_cartesian_2d(0.0..x_max, 0.0..n)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .disable_y_axis()
        .x_desc("milliseconds (solid p50, light p99; each stage starts where the one before ends at p50)")
        .draw()?;
    let (pose_c, link_c) = (RGBColor(31, 119, 180), RGBColor(214, 95, 14));
    for (i, b) in bars.iter().enumerate() {
        let y = n - 1.0 - i as f64;
        let c = if b.link { link_c } else { pose_c };
        let p99_end = b.start_ms + b.p99_ms.max(b.p50_ms);
        chart.draw_series(std::iter::once(Rectangle::new(
            [(b.start_ms, y + 0.2), (p99_end, y + 0.8)],
            c.mix(0.3).filled(),
        )))?;
        chart.draw_series(std::iter::once(Rectangle::new(
            [(b.start_ms, y + 0.2), (b.start_ms + b.p50_ms, y + 0.8)],
            c.filled(),
        )))?;
        chart.draw_series(std::iter::once(Text::new(
            format!("p50 {} / p99 {} ms", fmt_ms(b.p50_ms), fmt_ms(b.p99_ms)),
            (p99_end + x_max * 0.005, y + 0.65),
            ("sans-serif", 14),
        )))?;
        let (_, py) = chart.backend_coord(&(0.0, y + 0.62));
        root.draw(&Text::new(
            b.label.clone(),
            (12, py - 8),
            ("sans-serif", 16),
        ))?;
    }
    for (x, label, colour) in [
        (tick_ms, format!("tick {} ms", fmt_ms(tick_ms)), RED),
        (
            deadline_ms,
            format!("deadline {} ms", fmt_ms(deadline_ms)),
            MAGENTA,
        ),
    ] {
        chart.draw_series(LineSeries::new([(x, 0.0), (x, n)], colour.stroke_width(2)))?;
        let (px, py) = chart.backend_coord(&(x, n));
        let dy = if colour == RED { 0 } else { 16 };
        use plotters::style::text_anchor::{HPos, Pos, VPos};
        let right_top = Pos::new(HPos::Right, VPos::Top);
        root.draw(&Text::new(
            label,
            (px - 4, py + 2 + dy),
            ("sans-serif", 14).into_font().color(&colour).pos(right_top),
        ))?;
    }
    root.present()?;
    Ok(())
}

fn fmt_ms(v: f64) -> String {
    if v >= 10.0 {
        format!("{v:.1}")
    } else if v >= 0.1 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}
