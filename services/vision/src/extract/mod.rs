//! Dot extraction: local threshold, connected components, size and shape filters and
//! intensity-weighted sub-pixel centres, over the full frame or inside one search window.
//!
//! The threshold is the midpoint between the local darkest and brightest grey levels (tiles of
//! `tile` pixels, spread over `tile_reach` neighbouring tiles), so uneven light and vignetting do
//! not matter; tiles without contrast take part in nothing. Components come from run-length
//! labelling with union-find (8-connected). Centres are intensity-weighted over each blob's box
//! grown by a margin, with the local background level measured on the box's border, so the
//! anti-aliased edge counts and the result does not depend on where the threshold fell.
//!
//! Runs in the vision loop: after the first frames of a given size nothing allocates (all
//! buffers keep their capacity), nothing blocks, nothing panics.

use servo_config::target::Polarity;

mod centre;
mod threshold;

use centre::{filled_disc, refine};
use threshold::{noise_margin, spread};

use crate::GrayImage;

/// Where the threshold sits between the local background (0) and the local darkest or
/// brightest level (1).
const THRESHOLD_DEPTH: f32 = 0.4;

/// Pixels more than this share of the peak contrast from the background weigh the same in the
/// centre.
const WEIGHT_SATURATION: f64 = 0.8;

/// Extraction settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtractParams {
    pub polarity: Polarity,
    /// Tile side of the local threshold, pixels; 0 picks one fifteenth of the image's smaller
    /// side, rounded to 8 (32 at 640 x 480, 64 at 1280 x 1024), so a dot up to about a third
    /// of the image height still has background within reach.
    pub tile: usize,
    /// The threshold of a tile looks this many tiles around it.
    pub tile_reach: usize,
    /// Least difference between dot and background grey levels.
    pub min_contrast: u8,
    /// Smallest blob, pixels.
    pub min_area: u32,
    /// Largest blob as a fraction of the image area.
    pub max_area_fraction: f64,
    /// Largest ratio of the blob's principal axes (a circle seen at 70 degrees is 2.9).
    pub max_aspect: f64,
    /// Allowed relative difference between the blob's area and that of the ellipse with the
    /// same second moments (0 for a perfect ellipse; a filled square is 0.045 off and also
    /// fails the box test).
    pub fill_tolerance: f64,
    /// More candidate blobs than this and the frame is rejected.
    pub max_candidates: usize,
}

impl ExtractParams {
    /// Defaults for a target of this polarity.
    pub fn new(polarity: Polarity) -> Self {
        Self {
            polarity,
            tile: 0,
            tile_reach: 2,
            min_contrast: 40,
            min_area: 10,
            max_area_fraction: 0.05,
            max_aspect: 3.5,
            fill_tolerance: 0.25,
            max_candidates: 20_000,
        }
    }
}

/// A dot-like blob.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Blob {
    /// Intensity-weighted centre, pixels.
    pub x: f64,
    pub y: f64,
    /// Pixels beyond the threshold.
    pub area: u32,
    /// Bounding box, half-open.
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
    /// The blob touches the border of the searched region (its centre is then unreliable).
    pub on_border: bool,
    /// Background minus dot grey level.
    pub contrast: f32,
}

impl Blob {
    /// Radius of the circle of the same area, pixels.
    pub fn radius(&self) -> f64 {
        (self.area as f64 / std::f64::consts::PI).sqrt()
    }
}

#[derive(Debug, Clone, Copy)]
struct Run {
    x0: u32,
    x1: u32,
    label: u32,
}

#[derive(Debug, Clone, Copy, Default)]
struct Comp {
    n: u64,
    sx: f64,
    sy: f64,
    sxx: f64,
    sxy: f64,
    syy: f64,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

impl Comp {
    fn merge(&mut self, o: &Comp) {
        self.n += o.n;
        self.sx += o.sx;
        self.sy += o.sy;
        self.sxx += o.sxx;
        self.sxy += o.sxy;
        self.syy += o.syy;
        self.x0 = self.x0.min(o.x0);
        self.y0 = self.y0.min(o.y0);
        self.x1 = self.x1.max(o.x1);
        self.y1 = self.y1.max(o.y1);
    }

    fn from_run(x0: u32, x1: u32, y: u32) -> Comp {
        let (a, b) = (x0 as f64, x1 as f64 - 1.0);
        let n = (x1 - x0) as f64;
        let s2 = |k: f64| k * (k + 1.0) * (2.0 * k + 1.0) / 6.0;
        let sx = n * (a + b) / 2.0;
        let yf = y as f64;
        Comp {
            n: (x1 - x0) as u64,
            sx,
            sy: n * yf,
            sxx: s2(b) - s2(a - 1.0),
            sxy: sx * yf,
            syy: n * yf * yf,
            x0,
            y0: y,
            x1,
            y1: y + 1,
        }
    }
}

/// A horizontal stretch of a row with one threshold.
#[derive(Debug, Clone, Copy)]
struct Seg {
    x0: u32,
    x1: u32,
    thr: u8,
    /// No contrast here: nothing is foreground.
    off: bool,
}

/// The extractor and all its buffers.
#[derive(Debug)]
pub struct Extractor {
    params: ExtractParams,
    lo: Vec<u8>,
    hi: Vec<u8>,
    tmp: Vec<u8>,
    segs: Vec<Seg>,
    prev: Vec<Run>,
    cur: Vec<Run>,
    parent: Vec<u32>,
    comps: Vec<Comp>,
    blobs: Vec<Blob>,
    /// Threshold margin from the background: `min_contrast`, or 8 noise sigmas if larger.
    margin: u8,
}

impl Extractor {
    pub fn new(params: ExtractParams) -> Self {
        Self {
            params,
            lo: Vec::new(),
            hi: Vec::new(),
            tmp: Vec::new(),
            segs: Vec::new(),
            prev: Vec::with_capacity(256),
            cur: Vec::with_capacity(256),
            parent: Vec::with_capacity(4096),
            comps: Vec::with_capacity(4096),
            blobs: Vec::with_capacity(1024),
            margin: params.min_contrast,
        }
    }

    pub fn params(&self) -> &ExtractParams {
        &self.params
    }

    /// The blobs of the last [`Extractor::extract`] call, border blobs included (flagged).
    pub fn blobs(&self) -> &[Blob] {
        &self.blobs
    }

    /// Finds every dot-like blob in the frame. Returns `Err(count)` when there are more
    /// candidates than `max_candidates`.
    pub fn extract(&mut self, img: &GrayImage<'_>) -> Result<&[Blob], u32> {
        let (w, h) = (img.width(), img.height());
        let t = match self.params.tile {
            0 => ((w.min(h) / 15 + 4) / 8 * 8).clamp(16, 128),
            t => t.max(4),
        };
        let (tw, th) = (w.div_ceil(t), h.div_ceil(t));
        self.margin = noise_margin(img, self.params.min_contrast);
        self.tile_stats(img, t, tw, th);
        self.label_frame(img, t, tw, th);
        let max_area = (self.params.max_area_fraction * (w * h) as f64) as u64;
        self.collect(img, [0, 0, w as u32, h as u32], max_area);
        if self.blobs.len() > self.params.max_candidates {
            return Err(self.blobs.len() as u32);
        }
        Ok(&self.blobs)
    }

    /// Finds the dot in a window of half-size `half` around (cx, cy): the blob, not touching the
    /// window's border, whose area is within a factor 3 of `expected_area`, nearest to the
    /// centre. `None` when there is no such blob (the dot is lost).
    pub fn extract_window(
        &mut self,
        img: &GrayImage<'_>,
        cx: f64,
        cy: f64,
        half: f64,
        expected_area: f64,
    ) -> Option<Blob> {
        let (w, h) = (img.width() as i64, img.height() as i64);
        let x0 = ((cx - half).floor() as i64).clamp(0, w);
        let x1 = ((cx + half).ceil() as i64 + 1).clamp(0, w);
        let y0 = ((cy - half).floor() as i64).clamp(0, h);
        let y1 = ((cy + half).ceil() as i64 + 1).clamp(0, h);
        if x1 - x0 < 3 || y1 - y0 < 3 {
            return None;
        }
        let (x0, x1, y0, y1) = (x0 as usize, x1 as usize, y0 as usize, y1 as usize);
        let (mut lo, mut hi) = (255u8, 0u8);
        for y in y0..y1 {
            let r = &img.row(y)[x0..x1];
            lo = lo.min(r.iter().copied().fold(255, u8::min));
            hi = hi.max(r.iter().copied().fold(0, u8::max));
        }
        if hi.saturating_sub(lo) < self.margin {
            return None;
        }
        let mid = (lo as u16 + hi as u16).div_ceil(2) as u8;
        let mc = self.margin;
        let thr = match self.params.polarity {
            Polarity::Dark => mid.min(hi.saturating_sub(mc)),
            Polarity::Light => mid.saturating_sub(1).max(lo.saturating_add(mc)),
        };
        self.segs.clear();
        self.segs.push(Seg {
            x0: x0 as u32,
            x1: x1 as u32,
            thr,
            off: false,
        });
        self.reset_labels();
        for y in y0..y1 {
            self.label_row(img, y, 0..1);
        }
        self.collect(img, [x0 as u32, y0 as u32, x1 as u32, y1 as u32], u64::MAX);
        let mut best: Option<(f64, Blob)> = None;
        for b in &self.blobs {
            let a = b.area as f64;
            if b.on_border || a < expected_area / 3.0 || a > expected_area * 3.0 {
                continue;
            }
            let d = (b.x - cx).powi(2) + (b.y - cy).powi(2);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, *b));
            }
        }
        best.map(|(_, b)| b)
    }

    /// Tile minima and maxima, spread over `tile_reach` tiles.
    fn tile_stats(&mut self, img: &GrayImage<'_>, t: usize, tw: usize, th: usize) {
        let n = tw * th;
        self.lo.clear();
        self.lo.resize(n, 255);
        self.hi.clear();
        self.hi.resize(n, 0);
        let w = img.width();
        for y in 0..img.height() {
            let row = img.row(y);
            let ty = y / t;
            for tx in 0..tw {
                let s = &row[tx * t..((tx + 1) * t).min(w)];
                let mn = s.iter().copied().fold(255u8, u8::min);
                let mx = s.iter().copied().fold(0u8, u8::max);
                let i = ty * tw + tx;
                self.lo[i] = self.lo[i].min(mn);
                self.hi[i] = self.hi[i].max(mx);
            }
        }
        let r = self.params.tile_reach;
        spread(&mut self.lo, &mut self.tmp, tw, th, r, u8::min);
        spread(&mut self.hi, &mut self.tmp, tw, th, r, u8::max);
    }

    fn reset_labels(&mut self) {
        self.prev.clear();
        self.cur.clear();
        self.parent.clear();
        self.comps.clear();
    }

    fn label_frame(&mut self, img: &GrayImage<'_>, t: usize, tw: usize, th: usize) {
        self.reset_labels();
        // Segments of every tile row, stored one tile row after the other.
        self.segs.clear();
        let w = img.width();
        let dark = self.params.polarity == Polarity::Dark;
        for ty in 0..th {
            for tx in 0..tw {
                let i = ty * tw + tx;
                let (lo, hi) = (self.lo[i], self.hi[i]);
                let off = hi.saturating_sub(lo) < self.margin;
                // Part of the way from the background towards the darkest (brightest) level
                // around, so a dot lighter than its neighbours (glare, a faded print) is still
                // whole; never closer than the margin to the background level, so that noise
                // in a tile with little else in it does not become foreground.
                let span = hi.saturating_sub(lo) as f32;
                let mc = self.margin;
                let thr = if dark {
                    let t = (hi as f32 - THRESHOLD_DEPTH * span).round() as u8;
                    t.min(hi.saturating_sub(mc))
                } else {
                    let t = (lo as f32 + THRESHOLD_DEPTH * span).round() as u8;
                    t.max(lo.saturating_add(mc))
                };
                self.segs.push(Seg {
                    x0: (tx * t) as u32,
                    x1: ((tx + 1) * t).min(w) as u32,
                    thr,
                    off,
                });
            }
        }
        for y in 0..img.height() {
            let ty = y / t;
            self.label_row(img, y, ty * tw..(ty + 1) * tw);
        }
    }

    /// Labels one row against the previous row's runs.
    fn label_row(&mut self, img: &GrayImage<'_>, y: usize, segs: std::ops::Range<usize>) {
        let row = img.row(y);
        let dark = self.params.polarity == Polarity::Dark;
        std::mem::swap(&mut self.prev, &mut self.cur);
        self.cur.clear();
        let mut start: Option<u32> = None;
        let mut last_end = 0;
        for si in segs {
            let s = self.segs[si];
            last_end = s.x1;
            if s.off {
                if let Some(a) = start.take() {
                    self.cur.push(Run {
                        x0: a,
                        x1: s.x0,
                        label: 0,
                    });
                }
                continue;
            }
            let mut x = s.x0 as usize;
            let end = s.x1 as usize;
            while x < end {
                if start.is_none() {
                    // Skip background quickly, 16 pixels at a time.
                    while x + 16 <= end {
                        let c = &row[x..x + 16];
                        let any = if dark {
                            c.iter().fold(255u8, |m, v| m.min(*v)) < s.thr
                        } else {
                            c.iter().fold(0u8, |m, v| m.max(*v)) > s.thr
                        };
                        if any {
                            break;
                        }
                        x += 16;
                    }
                    if x >= end {
                        break;
                    }
                }
                let p = row[x];
                let fg = if dark { p < s.thr } else { p > s.thr };
                match (fg, start) {
                    (true, None) => start = Some(x as u32),
                    (false, Some(a)) => {
                        self.cur.push(Run {
                            x0: a,
                            x1: x as u32,
                            label: 0,
                        });
                        start = None;
                    }
                    _ => {}
                }
                x += 1;
            }
        }
        if let Some(a) = start {
            self.cur.push(Run {
                x0: a,
                x1: last_end,
                label: 0,
            });
        }
        // Connect to the previous row (8-connectivity).
        let mut j = 0;
        for k in 0..self.cur.len() {
            let Run { x0, x1, .. } = self.cur[k];
            while j < self.prev.len() && self.prev[j].x1 < x0 {
                j += 1;
            }
            let mut label = u32::MAX;
            let mut jj = j;
            while jj < self.prev.len() && self.prev[jj].x0 <= x1 {
                let r = find(&mut self.parent, self.prev[jj].label);
                if label == u32::MAX {
                    label = r;
                } else if r != label {
                    // Merge r into label.
                    self.parent[r as usize] = label;
                    let c = self.comps[r as usize];
                    self.comps[label as usize].merge(&c);
                }
                jj += 1;
            }
            let c = Comp::from_run(x0, x1, y as u32);
            if label == u32::MAX {
                label = self.comps.len() as u32;
                self.parent.push(label);
                self.comps.push(c);
            } else {
                self.comps[label as usize].merge(&c);
            }
            self.cur[k].label = label;
            // The last previous run that overlapped may overlap the next current run too.
            j = jj.saturating_sub(1).max(j);
        }
    }

    /// Filters the components of the last labelling and refines the survivors' centres.
    fn collect(&mut self, img: &GrayImage<'_>, region: [u32; 4], max_area: u64) {
        self.blobs.clear();
        let p = self.params;
        for i in 0..self.comps.len() {
            if self.parent[i] != i as u32 {
                continue;
            }
            let c = self.comps[i];
            if c.n < p.min_area as u64 || c.n > max_area {
                continue;
            }
            let n = c.n as f64;
            let (mx, my) = (c.sx / n, c.sy / n);
            // Second moments with the pixel's own extent (1/12).
            let cxx = c.sxx / n - mx * mx + 1.0 / 12.0;
            let cyy = c.syy / n - my * my + 1.0 / 12.0;
            let cxy = c.sxy / n - mx * my;
            let tr = cxx + cyy;
            let det = cxx * cyy - cxy * cxy;
            if det <= 0.0 {
                continue;
            }
            let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
            let (l1, l2) = (tr / 2.0 + disc, tr / 2.0 - disc);
            if l2 <= 0.0 || (l1 / l2).sqrt() > p.max_aspect {
                continue;
            }
            // A filled ellipse has area 4 pi sqrt(det) and a box 4 sqrt(cxx) by 4 sqrt(cyy).
            let fill = n / (4.0 * std::f64::consts::PI * det.sqrt());
            let (bw, bh) = ((c.x1 - c.x0) as f64, (c.y1 - c.y0) as f64);
            if (fill - 1.0).abs() > p.fill_tolerance {
                // A glossy print reflects the light in the middle of a dot, and the threshold
                // then sees a ring: accepted when the whole disc inscribed in its box is
                // darker (lighter) than the background.
                if !(fill < 1.0 && filled_disc(img, &c, p.polarity, p.fill_tolerance, p.max_aspect))
                {
                    continue;
                }
            } else {
                let (ew, eh) = (4.0 * cxx.sqrt(), 4.0 * cyy.sqrt());
                if (bw - ew).abs() > 0.1 * ew + 1.5 || (bh - eh).abs() > 0.1 * eh + 1.5 {
                    continue;
                }
            }
            let on_border =
                c.x0 <= region[0] || c.y0 <= region[1] || c.x1 >= region[2] || c.y1 >= region[3];
            let mut b = Blob {
                x: mx,
                y: my,
                area: c.n as u32,
                x0: c.x0,
                y0: c.y0,
                x1: c.x1,
                y1: c.y1,
                on_border,
                contrast: 0.0,
            };
            if !on_border && !refine(img, &mut b, p.polarity, p.min_contrast, region) {
                continue;
            }
            self.blobs.push(b);
        }
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let g = parent[parent[i as usize] as usize];
        parent[i as usize] = g;
        i = g;
    }
    i
}
