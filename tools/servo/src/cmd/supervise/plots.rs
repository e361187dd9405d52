//! The pictures of a run: tracking error against time, and the latency percentile curves of the
//! run's histogram logs.

use std::path::Path;

use plotters::prelude::*;

use super::monitor::ErrorSample;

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
        for (t, label) in marks {
            chart.draw_series(LineSeries::new(
                [(*t, 0.0), (*t, y_max)],
                RED.stroke_width(1),
            ))?;
            chart.draw_series(std::iter::once(Text::new(
                label.to_string(),
                (*t, y_max * 0.95),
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
