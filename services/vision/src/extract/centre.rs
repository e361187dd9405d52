//! A blob's shape check and its sub-pixel centre: is the disc inscribed in its box dot-coloured
//! all over, and the intensity-weighted centre over the box grown by a margin against the
//! background measured on its border. In the vision loop: no allocation, no panic.

use servo_config::target::Polarity;

use super::{Blob, Comp, WEIGHT_SATURATION};
use crate::GrayImage;

/// Whether the disc inscribed in the component's box is dot-coloured all over: at least
/// `1 - tol` of its pixels a third of the way from the background (the mean of the ring just
/// outside the box) to the blob's extreme, and few such pixels in the box's corners.
pub(super) fn filled_disc(
    img: &GrayImage<'_>,
    c: &Comp,
    polarity: Polarity,
    tol: f64,
    max_aspect: f64,
) -> bool {
    let (x0, y0, x1, y1) = (c.x0 as usize, c.y0 as usize, c.x1 as usize, c.y1 as usize);
    let (bw, bh) = ((x1 - x0) as f64, (y1 - y0) as f64);
    if bw < 5.0 || bh < 5.0 || bw.max(bh) / bw.min(bh) > max_aspect {
        return false;
    }
    if x0 == 0 || y0 == 0 || x1 >= img.width() || y1 >= img.height() {
        return false;
    }
    let (mut s, mut n) = (0u64, 0u64);
    for x in x0 - 1..=x1 {
        s += img.at(x, y0 - 1) as u64 + img.at(x, y1) as u64;
        n += 2;
    }
    for y in y0..y1 {
        s += img.at(x0 - 1, y) as u64 + img.at(x1, y) as u64;
        n += 2;
    }
    let bg = s as f64 / n as f64;
    let dark = polarity == Polarity::Dark;
    let mut extreme = bg;
    for y in y0..y1 {
        for &v in &img.row(y)[x0..x1] {
            extreme = if dark {
                extreme.min(v as f64)
            } else {
                extreme.max(v as f64)
            };
        }
    }
    let cut = bg + (extreme - bg) / 3.0;
    let (cx, cy) = ((x0 + x1) as f64 / 2.0, (y0 + y1) as f64 / 2.0);
    let (ax, ay) = (bw / 2.0, bh / 2.0);
    let (mut inside, mut inside_dot, mut corner_dot) = (0u32, 0u32, 0u32);
    for y in y0..y1 {
        let dy = (y as f64 + 0.5 - cy) / ay;
        for (i, &v) in img.row(y)[x0..x1].iter().enumerate() {
            let dx = ((x0 + i) as f64 + 0.5 - cx) / ax;
            let is_dot = if dark {
                (v as f64) < cut
            } else {
                (v as f64) > cut
            };
            if dx * dx + dy * dy <= 1.0 {
                inside += 1;
                inside_dot += is_dot as u32;
            } else {
                corner_dot += is_dot as u32;
            }
        }
    }
    let corners = (bw * bh - inside as f64).max(1.0);
    inside > 0
        && inside_dot as f64 >= (1.0 - tol) * inside as f64
        && (corner_dot as f64) < 0.75 * corners
}

/// Intensity-weighted centre over the blob's box grown by a margin; the background level is
/// the mean of the grown box's border. False when the contrast is too low.
pub(super) fn refine(
    img: &GrayImage<'_>,
    b: &mut Blob,
    polarity: Polarity,
    min_contrast: u8,
    region: [u32; 4],
) -> bool {
    let r = b.radius();
    let m = (0.25 * r).ceil().max(2.0) as u32;
    let x0 = b.x0.saturating_sub(m).max(region[0]) as usize;
    let y0 = b.y0.saturating_sub(m).max(region[1]) as usize;
    let x1 = (b.x1 + m).min(region[2]) as usize;
    let y1 = (b.y1 + m).min(region[3]) as usize;
    if x1 <= x0 + 2 || y1 <= y0 + 2 {
        return false;
    }
    // Background: the border of the grown box.
    let (mut s, mut n) = (0u64, 0u64);
    for x in x0..x1 {
        s += img.at(x, y0) as u64 + img.at(x, y1 - 1) as u64;
    }
    for y in y0 + 1..y1 - 1 {
        s += img.at(x0, y) as u64 + img.at(x1 - 1, y) as u64;
    }
    n += 2 * (x1 - x0) as u64 + 2 * (y1 - y0 - 2) as u64;
    let bg = s as f64 / n as f64;
    let dark = polarity == Polarity::Dark;
    // Peak: the strongest pixel of the blob's own box.
    let (mut mn, mut mx) = (255u8, 0u8);
    for y in b.y0 as usize..b.y1 as usize {
        let r = &img.row(y)[b.x0 as usize..b.x1 as usize];
        mn = mn.min(r.iter().copied().fold(255, u8::min));
        mx = mx.max(r.iter().copied().fold(0, u8::max));
    }
    let peak = if dark { bg - mn as f64 } else { mx as f64 - bg };
    if peak < min_contrast as f64 {
        return false;
    }
    // Weights in 1/16 grey level: |bg - v| - 0.1 peak, clipped to [0, SATURATION peak]: the
    // background side's noise never counts, and inside the dot, where the level is flat, neither
    // does the sensor noise (the centre comes from the edges, where the position is).
    let bgq = (bg * 16.0).round() as i32;
    let kq = (0.1 * peak * 16.0).round() as i32;
    let capq = ((WEIGHT_SATURATION - 0.1) * peak * 16.0).round() as i32;
    let (mut sw, mut sx, mut sy) = (0u64, 0u64, 0u64);
    for y in y0..y1 {
        let row = &img.row(y)[x0..x1];
        let (mut rw, mut rx) = (0u32, 0u64);
        if dark {
            let base = bgq - kq;
            for (i, &v) in row.iter().enumerate() {
                let w = (base - 16 * v as i32).clamp(0, capq) as u32;
                rw += w;
                rx += w as u64 * i as u64;
            }
        } else {
            let base = bgq + kq;
            for (i, &v) in row.iter().enumerate() {
                let w = (16 * v as i32 - base).clamp(0, capq) as u32;
                rw += w;
                rx += w as u64 * i as u64;
            }
        }
        sw += rw as u64;
        sx += rx;
        sy += rw as u64 * y as u64;
    }
    if sw == 0 {
        return false;
    }
    let (sw, sx, sy) = (sw as f64, sx as f64, sy as f64);
    b.x = x0 as f64 + sx / sw;
    b.y = sy / sw;
    b.contrast = peak as f32;
    true
}
