//! The local threshold's helpers: the margin from the background that noise cannot cross, and
//! the separable spread of tile minima and maxima over neighbouring tiles. In the vision loop: no
//! allocation once the buffers have their size, no panic.

use crate::GrayImage;

/// The threshold's margin from the background level: `min_contrast`, or eight times the sensor
/// noise if that is larger (noise estimated from the median absolute difference of neighbouring
/// pixels on 32 rows, which edges barely move), so noise never becomes foreground.
pub(super) fn noise_margin(img: &GrayImage<'_>, min_contrast: u8) -> u8 {
    let mut hist = [0u32; 256];
    let mut n = 0u32;
    // About 32 rows, whatever the image size.
    for y in (0..img.height()).step_by((img.height() / 32).max(1)) {
        let r = img.row(y);
        for w in r.windows(2) {
            hist[w[0].abs_diff(w[1]) as usize] += 1;
        }
        n += r.len().saturating_sub(1) as u32;
    }
    let (mut acc, mut median) = (0u32, 0usize);
    for (v, c) in hist.iter().enumerate() {
        acc += c;
        if 2 * acc >= n {
            median = v;
            break;
        }
    }
    // |difference of two N(0, s^2)| has median 0.954 s; integer grey levels add ~0.5.
    let sigma = (median as f64 + 0.5) / 0.954;
    (8.0 * sigma).round().clamp(min_contrast as f64, 200.0) as u8
}

/// Spreads tile values over `r` tiles in each direction with `f` (min or max), separably.
pub(super) fn spread(
    v: &mut [u8],
    tmp: &mut Vec<u8>,
    tw: usize,
    th: usize,
    r: usize,
    f: fn(u8, u8) -> u8,
) {
    tmp.clear();
    tmp.extend_from_slice(v);
    for y in 0..th {
        for x in 0..tw {
            let mut a = tmp[y * tw + x];
            for xx in x.saturating_sub(r)..(x + r + 1).min(tw) {
                a = f(a, tmp[y * tw + xx]);
            }
            v[y * tw + x] = a;
        }
    }
    tmp.clear();
    tmp.extend_from_slice(v);
    for y in 0..th {
        for x in 0..tw {
            let mut a = tmp[y * tw + x];
            for yy in y.saturating_sub(r)..(y + r + 1).min(th) {
                a = f(a, tmp[yy * tw + x]);
            }
            v[y * tw + x] = a;
        }
    }
}
