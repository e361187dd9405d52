//! The pictures of a run: tracking error against time, the latency percentile curves of the
//! run's histogram logs, and the latency budget against the ALTER tick; and the font every
//! picture of `servo` draws its text with ([`fonts`]).

use std::{path::Path, sync::OnceLock};

use plotters::prelude::*;

use servo_supervisor::monitor::ErrorSample;

/// Where the plots' font is looked for when fontconfig does not name one (Debian's
/// fonts-dejavu-core, which tools/setup.sh installs).
const FONT_FILES: [(&str, &str); 2] = [
    (
        "DejaVuSans.ttf",
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    ),
    (
        "DejaVuSans-Bold.ttf",
        "/usr/share/fonts/truetype/dejavu/DejaVuSans-Bold.ttf",
    ),
];

/// Registers the plots' font ("sans-serif": DejaVu Sans, regular and bold) with plotters, once.
/// Every function that draws calls it first; a missing font is an error naming the files.
pub fn fonts() -> anyhow::Result<()> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        let load = |path: &str| -> Result<&'static [u8], String> {
            let bytes = std::fs::read(path).map_err(|e| {
                format!("the plots' font {path}: {e} (install fonts-dejavu-core: tools/setup.sh)")
            })?;
            Ok(Box::leak(bytes.into_boxed_slice()))
        };
        let regular = load(FONT_FILES[0].1)?;
        let bold = load(FONT_FILES[1].1).unwrap_or(regular);
        for (style, bytes) in [(FontStyle::Normal, regular), (FontStyle::Bold, bold)] {
            plotters::style::register_font("sans-serif", style, bytes)
                .map_err(|_| format!("{}: not a font plotters can read", FONT_FILES[0].1))?;
        }
        Ok(())
    })
    .clone()
    .map_err(anyhow::Error::msg)
}

/// `tracking.png`: translation (mm) and rotation (degrees) error of the true relative pose
/// against the desired one.
pub fn tracking(path: &Path, errors: &[ErrorSample], marks: &[(f64, &str)]) -> anyhow::Result<()> {
    fonts()?;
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
    fonts()?;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Dark pixels of `text` drawn at 20 px in the plots' font.
    fn ink(text: &str) -> usize {
        fonts().unwrap();
        let (w, h) = (1000u32, 40u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            root.draw(&Text::new(text, (10, 5), ("sans-serif", 20)))
                .unwrap();
            root.present().unwrap();
        }
        buf.chunks(3).filter(|p| p[0] < 128).count()
    }

    /// Every character of every label of the pictures leaves ink of its own: the label drawn
    /// with it blanked has clearly less (a dropped "j" made "object" read "ob ect").
    #[test]
    fn every_character_of_every_label_is_drawn() {
        let mut labels: Vec<String> = [
            "object moves",
            "step",
            "translation error",
            "rotation error",
            "mm",
            "deg",
            "run time (s)",
            "latency budget of one ALTER tick (p50 solid, p99 light) from report.json",
            "tick 28 ms",
            "deadline",
            "percentile",
            "latency (us)",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        labels.extend(
            servo_report::LatencyMetric::ALL
                .iter()
                .map(|m| m.name().to_string()),
        );
        labels.extend(('a'..='z').chain('A'..='Z').map(|c| c.to_string()));
        for label in &labels {
            let full = ink(label);
            for (i, c) in label.char_indices().filter(|(_, c)| c.is_alphanumeric()) {
                let mut blanked = label.clone();
                blanked.replace_range(i..i + c.len_utf8(), " ");
                let without = ink(&blanked);
                assert!(
                    full >= without + 8,
                    "{c:?} of {label:?} leaves {} pixels of ink",
                    full.saturating_sub(without)
                );
            }
        }
    }
}
