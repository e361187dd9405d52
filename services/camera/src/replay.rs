//! Frames from the outside world: a V4L2 camera or a video file through OpenCV's VideoCapture,
//! and a folder of images replayed at a given rate (in name order, looping).
//!
//! Each frame is converted to 8-bit grey and written into the caller's buffer (the shared-memory
//! loan): one unavoidable copy out of OpenCV's capture buffer, none after it.

use std::path::PathBuf;

use opencv::{
    core::{Mat, MatTraitConst},
    imgcodecs, imgproc,
    prelude::*,
    videoio,
};

use crate::CameraError;

/// A source of grey frames of a fixed size.
pub trait FrameSource {
    /// Width and height of every frame.
    fn size(&self) -> (usize, usize);
    /// Writes the next frame into `out` (row r at `r * stride`); `Ok(false)` at the end.
    fn next_into(&mut self, out: &mut [u8], stride: usize) -> Result<bool, CameraError>;
}

fn to_gray(frame: &Mat, path: &str, index: u64) -> Result<Mat, CameraError> {
    let err = |e: opencv::Error| CameraError::Frame {
        path: path.into(),
        index,
        message: e.to_string(),
    };
    match frame.channels() {
        1 => Ok(frame.clone()),
        3 | 4 => {
            let mut g = Mat::default();
            let code = if frame.channels() == 3 {
                imgproc::COLOR_BGR2GRAY
            } else {
                imgproc::COLOR_BGRA2GRAY
            };
            imgproc::cvt_color(frame, &mut g, code, 0).map_err(err)?;
            Ok(g)
        }
        n => Err(CameraError::Frame {
            path: path.into(),
            index,
            message: format!("{n} channels; expected 1, 3 or 4"),
        }),
    }
}

fn copy_rows(
    gray: &Mat,
    out: &mut [u8],
    stride: usize,
    size: (usize, usize),
    path: &str,
    index: u64,
) -> Result<(), CameraError> {
    let (w, h) = size;
    if gray.cols() as usize != w || gray.rows() as usize != h {
        return Err(CameraError::Frame {
            path: path.into(),
            index,
            message: format!("frame is {}x{}, expected {w}x{h}", gray.cols(), gray.rows()),
        });
    }
    if out.len() < stride * (h - 1) + w {
        return Err(CameraError::Frame {
            path: path.into(),
            index,
            message: "output buffer too small".into(),
        });
    }
    for r in 0..h {
        let row = gray
            .at_row::<u8>(r as i32)
            .map_err(|e| CameraError::Frame {
                path: path.into(),
                index,
                message: e.to_string(),
            })?;
        out[r * stride..r * stride + w].copy_from_slice(&row[..w]);
    }
    Ok(())
}

/// A V4L2 device (`/dev/video0`, or a number) or a video file.
pub struct VideoSource {
    cap: videoio::VideoCapture,
    path: String,
    size: (usize, usize),
    index: u64,
    frame: Mat,
}

impl std::fmt::Debug for VideoSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VideoSource")
            .field("path", &self.path)
            .field("size", &self.size)
            .finish()
    }
}

impl VideoSource {
    pub fn open(path: &str) -> Result<Self, CameraError> {
        let open_err = |m: String| CameraError::Open {
            what: "video",
            path: path.into(),
            message: m,
        };
        let cap = match path.parse::<i32>() {
            Ok(n) => videoio::VideoCapture::new(n, videoio::CAP_ANY),
            Err(_) => videoio::VideoCapture::from_file(path, videoio::CAP_ANY),
        }
        .map_err(|e| open_err(e.to_string()))?;
        if !cap.is_opened().map_err(|e| open_err(e.to_string()))? {
            return Err(open_err("OpenCV could not open it".into()));
        }
        let w = cap.get(videoio::CAP_PROP_FRAME_WIDTH).unwrap_or(0.0) as usize;
        let h = cap.get(videoio::CAP_PROP_FRAME_HEIGHT).unwrap_or(0.0) as usize;
        if w == 0 || h == 0 {
            return Err(open_err("the source reports no frame size".into()));
        }
        Ok(Self {
            cap,
            path: path.into(),
            size: (w, h),
            index: 0,
            frame: Mat::default(),
        })
    }
}

impl FrameSource for VideoSource {
    fn size(&self) -> (usize, usize) {
        self.size
    }

    fn next_into(&mut self, out: &mut [u8], stride: usize) -> Result<bool, CameraError> {
        let got = self
            .cap
            .read(&mut self.frame)
            .map_err(|e| CameraError::Frame {
                path: self.path.clone(),
                index: self.index,
                message: e.to_string(),
            })?;
        if !got || self.frame.empty() {
            return Ok(false);
        }
        let gray = to_gray(&self.frame, &self.path, self.index)?;
        copy_rows(&gray, out, stride, self.size, &self.path, self.index)?;
        self.index += 1;
        Ok(true)
    }
}

/// A folder of images (png, jpg, bmp, pgm, tif), replayed in name order, looping.
#[derive(Debug)]
pub struct ImageFolder {
    files: Vec<PathBuf>,
    next: usize,
    size: (usize, usize),
    looping: bool,
}

const IMAGE_EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "bmp", "pgm", "tif", "tiff"];

impl ImageFolder {
    pub fn open(dir: &str, looping: bool) -> Result<Self, CameraError> {
        let rd = std::fs::read_dir(dir).map_err(|e| CameraError::Open {
            what: "image folder",
            path: dir.into(),
            message: e.to_string(),
        })?;
        let mut files: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .and_then(|x| x.to_str())
                    .is_some_and(|x| IMAGE_EXTENSIONS.contains(&x.to_ascii_lowercase().as_str()))
            })
            .collect();
        files.sort();
        let first = files
            .first()
            .ok_or_else(|| CameraError::NoImages { path: dir.into() })?;
        let img = read_gray(first, 0)?;
        let size = (img.cols() as usize, img.rows() as usize);
        Ok(Self {
            files,
            next: 0,
            size,
            looping,
        })
    }

    pub fn len(&self) -> usize {
        self.files.len()
    }

    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
}

fn read_gray(path: &std::path::Path, index: u64) -> Result<Mat, CameraError> {
    let p = path.display().to_string();
    let m = imgcodecs::imread(&p, imgcodecs::IMREAD_GRAYSCALE).map_err(|e| CameraError::Frame {
        path: p.clone(),
        index,
        message: e.to_string(),
    })?;
    if m.empty() {
        return Err(CameraError::Frame {
            path: p,
            index,
            message: "not a readable image".into(),
        });
    }
    Ok(m)
}

impl FrameSource for ImageFolder {
    fn size(&self) -> (usize, usize) {
        self.size
    }

    fn next_into(&mut self, out: &mut [u8], stride: usize) -> Result<bool, CameraError> {
        if self.next >= self.files.len() {
            if !self.looping {
                return Ok(false);
            }
            self.next = 0;
        }
        let i = self.next;
        self.next += 1;
        let img = read_gray(&self.files[i], i as u64)?;
        copy_rows(
            &img,
            out,
            stride,
            self.size,
            &self.files[i].display().to_string(),
            i as u64,
        )?;
        Ok(true)
    }
}
