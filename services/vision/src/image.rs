//! A borrowed 8-bit grey image: a slice with width, height and stride, as a shared-memory frame
//! or an OpenCV `Mat` provides it, without a copy.
//!
//! Constructing a view checks the geometry once; pixel access afterwards cannot go out of
//! bounds. Nothing here allocates.

use opencv::core::{CV_8UC1, MatTraitConst};
use opencv::prelude::MatTraitConstManual;

use crate::ImageError;

/// An 8-bit grey image borrowed from somewhere else. Row `y` is `data[y * stride..][..width]`.
#[derive(Debug, Clone, Copy)]
pub struct GrayImage<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
    stride: usize,
}

impl<'a> GrayImage<'a> {
    /// A view of `data`, checked: non-empty, `stride >= width`, and the slice long enough.
    pub fn new(
        data: &'a [u8],
        width: usize,
        height: usize,
        stride: usize,
    ) -> Result<Self, ImageError> {
        let bad = |message| {
            Err(ImageError::Geometry {
                width,
                height,
                stride,
                len: data.len(),
                message,
            })
        };
        if width == 0 || height == 0 {
            return bad("empty image");
        }
        if stride < width {
            return bad("stride smaller than width");
        }
        match stride
            .checked_mul(height - 1)
            .and_then(|n| n.checked_add(width))
        {
            Some(n) if n <= data.len() => Ok(Self {
                data,
                width,
                height,
                stride,
            }),
            _ => bad("slice too short for the rows"),
        }
    }

    /// A view of a contiguous image (stride = width).
    pub fn packed(data: &'a [u8], width: usize, height: usize) -> Result<Self, ImageError> {
        Self::new(data, width, height, width)
    }

    /// A view of an 8-bit single-channel OpenCV `Mat` (or a region of one), without copying.
    pub fn from_mat<M: MatTraitConst + MatTraitConstManual>(
        mat: &'a M,
    ) -> Result<Self, ImageError> {
        if mat.typ() != CV_8UC1 {
            return Err(ImageError::MatType { typ: mat.typ() });
        }
        let (w, h) = (mat.cols().max(0) as usize, mat.rows().max(0) as usize);
        let stride = mat
            .step1(0)
            .map_err(|e| ImageError::Mat { message: e.message })?;
        let bytes = mat
            .data_bytes()
            .map_err(|e| ImageError::Mat { message: e.message });
        match bytes {
            Ok(b) => Self::new(b, w, h, stride),
            // Non-continuous Mats (ROIs) report no flat slice; take the span by hand.
            Err(_) if h > 0 => {
                let len = stride * (h - 1) + w;
                // SAFETY: a Mat of h rows with step `stride` owns `stride * (h - 1) + w` bytes
                // from `data()`, and `mat` outlives the returned view.
                let s = unsafe { std::slice::from_raw_parts(mat.data(), len) };
                Self::new(s, w, h, stride)
            }
            Err(e) => Err(e),
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    pub fn stride(&self) -> usize {
        self.stride
    }
    pub fn data(&self) -> &'a [u8] {
        self.data
    }

    /// Row `y` (`width` pixels). `y` must be below `height`.
    #[inline]
    pub fn row(&self, y: usize) -> &'a [u8] {
        &self.data[y * self.stride..y * self.stride + self.width]
    }

    /// Pixel (x, y), both in range.
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> u8 {
        self.data[y * self.stride + x]
    }

    /// One field of an interlaced frame: lines `parity`, `parity + 2`, ... (a view, no copy).
    pub fn field(&self, parity: usize) -> GrayImage<'a> {
        let p = (parity & 1).min(self.height - 1);
        let h = (self.height - p).div_ceil(2);
        GrayImage {
            data: &self.data[p * self.stride..],
            width: self.width,
            height: h,
            stride: 2 * self.stride,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::Mat;

    #[test]
    fn geometry_is_checked() {
        let d = [0u8; 100];
        assert!(GrayImage::new(&d, 10, 10, 10).is_ok());
        assert!(
            GrayImage::new(&d, 10, 10, 9)
                .unwrap_err()
                .to_string()
                .contains("stride")
        );
        assert!(
            GrayImage::new(&d, 10, 11, 10)
                .unwrap_err()
                .to_string()
                .contains("too short")
        );
        assert!(GrayImage::new(&d, 0, 10, 10).is_err());
        assert!(GrayImage::new(&d, 8, 10, 10).is_ok());
    }

    #[test]
    fn field_takes_every_other_line() {
        let d: Vec<u8> = (0..20).collect();
        let img = GrayImage::new(&d, 4, 5, 4).unwrap();
        let f0 = img.field(0);
        assert_eq!((f0.height(), f0.row(1)), (3, &[8u8, 9, 10, 11][..]));
        let f1 = img.field(1);
        assert_eq!((f1.height(), f1.row(1)), (2, &[12u8, 13, 14, 15][..]));
    }

    #[test]
    fn mat_roi_view_keeps_the_parent_stride() {
        let data: Vec<u8> = (0..100).collect();
        let m = Mat::new_rows_cols_with_data(10, 10, &data)
            .unwrap()
            .try_clone()
            .unwrap();
        let roi = Mat::roi(&m, opencv::core::Rect::new(2, 3, 4, 5)).unwrap();
        let img = GrayImage::from_mat(&roi).unwrap();
        assert_eq!((img.width(), img.height(), img.stride()), (4, 5, 10));
        assert_eq!(img.row(0), &[32, 33, 34, 35]);
        assert_eq!(img.at(3, 4), 75);
    }

    #[test]
    fn mat_view_without_copy() {
        let m =
            Mat::new_rows_cols_with_default(6, 7, CV_8UC1, opencv::core::Scalar::all(9.0)).unwrap();
        let img = GrayImage::from_mat(&m).unwrap();
        assert_eq!((img.width(), img.height(), img.at(6, 5)), (7, 6, 9));
        assert_eq!(img.data().as_ptr(), m.data());
        let f = Mat::new_rows_cols_with_default(
            6,
            7,
            opencv::core::CV_32FC1,
            opencv::core::Scalar::all(0.0),
        )
        .unwrap();
        assert!(GrayImage::from_mat(&f).is_err());
    }
}
