//! The one copy from the driver's buffer into the frame sample, turning each pixel format into
//! 8-bit grey on the way: GREY is copied line by line (a stride wider than the image is dropped),
//! Y16 keeps the high byte, YUYV the luma. No allocation.

use crate::driver::{Negotiated, PixelFormat};

/// Bytes the driver's buffer must hold for `n`.
pub fn source_bytes(n: &Negotiated) -> usize {
    n.stride as usize * n.height as usize
}

/// Writes the frame in `src` (as negotiated) into `dst`, `width * height` bytes of grey.
/// Returns false when `src` is too short for the negotiated size, or `dst` for the image, or
/// the format is compressed.
pub fn to_grey(n: &Negotiated, src: &[u8], dst: &mut [u8]) -> bool {
    let (w, h, stride) = (n.width as usize, n.height as usize, n.stride as usize);
    if dst.len() < w * h
        || src.len() < stride * (h.saturating_sub(1)) + w * n.format.bytes_per_pixel()
    {
        return false;
    }
    match n.format {
        PixelFormat::Grey if stride == w => dst[..w * h].copy_from_slice(&src[..w * h]),
        PixelFormat::Grey => {
            for (row, out) in dst.chunks_exact_mut(w).take(h).enumerate() {
                out.copy_from_slice(&src[row * stride..row * stride + w]);
            }
        }
        PixelFormat::Y16 => {
            for (row, out) in dst.chunks_exact_mut(w).take(h).enumerate() {
                let line = &src[row * stride..row * stride + 2 * w];
                for (o, px) in out.iter_mut().zip(line.chunks_exact(2)) {
                    *o = px[1];
                }
            }
        }
        PixelFormat::Yuyv => {
            for (row, out) in dst.chunks_exact_mut(w).take(h).enumerate() {
                let line = &src[row * stride..row * stride + 2 * w];
                for (o, px) in out.iter_mut().zip(line.chunks_exact(2)) {
                    *o = px[0];
                }
            }
        }
        PixelFormat::Mjpeg => return false,
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn neg(format: PixelFormat, stride: u32) -> Negotiated {
        Negotiated {
            format,
            width: 4,
            height: 2,
            stride,
            frame_rate_hz: 60.0,
            exposure_us: None,
        }
    }

    #[test]
    fn each_format_becomes_grey() {
        let mut out = [0u8; 8];
        // GREY with two bytes of padding per line.
        let grey = [1, 2, 3, 4, 99, 99, 5, 6, 7, 8, 99, 99];
        assert!(to_grey(&neg(PixelFormat::Grey, 6), &grey, &mut out));
        assert_eq!(out, [1, 2, 3, 4, 5, 6, 7, 8]);
        // Y16, little-endian: the high byte.
        let y16: Vec<u8> = (0..8u16)
            .flat_map(|v| ((v * 256) + 7).to_le_bytes())
            .collect();
        assert!(to_grey(&neg(PixelFormat::Y16, 8), &y16, &mut out));
        assert_eq!(out, [0, 1, 2, 3, 4, 5, 6, 7]);
        // YUYV: Y0 U Y1 V.
        let yuyv = [
            10, 128, 11, 128, 12, 128, 13, 128, 20, 128, 21, 128, 22, 128, 23, 128,
        ];
        assert!(to_grey(&neg(PixelFormat::Yuyv, 8), &yuyv, &mut out));
        assert_eq!(out, [10, 11, 12, 13, 20, 21, 22, 23]);
    }

    #[test]
    fn short_buffers_and_compressed_frames_are_refused() {
        let mut out = [0u8; 8];
        assert!(!to_grey(&neg(PixelFormat::Grey, 4), &[0; 7], &mut out));
        assert!(!to_grey(&neg(PixelFormat::Grey, 4), &[0; 8], &mut [0u8; 7]));
        assert!(!to_grey(&neg(PixelFormat::Mjpeg, 4), &[0; 64], &mut out));
    }
}
