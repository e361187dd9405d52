//! The real capture device: `/dev/videoN` (or a `/dev/v4l/by-id` name) through the `v4l` crate,
//! mmap streaming. Formats, sizes, rates and controls are asked for, then read back: the camera
//! process checks what the device gives, never what it was asked. The frame is read from the
//! mapped buffer in place and copied once, converted, into the frame sample (the crate's
//! user-pointer stream allocates its own buffers, so a zero-copy path into the loaned sample
//! would be a small ioctl path of our own; not built, see docs/CAMERA.md).

use std::{path::Path, time::Duration};

use v4l::{
    Control, Device, FourCC,
    buffer::Type,
    control::Value,
    frameinterval::FrameIntervalEnum,
    framesize::FrameSizeEnum,
    io::{mmap::Stream, traits::CaptureStream},
    video::{Capture, capture::Parameters},
};

use crate::driver::{CameraError, CaptureDriver, Negotiated, PixelFormat, RawFrame, Request};

/// `V4L2_CID_EXPOSURE_AUTO`, `V4L2_CID_EXPOSURE_ABSOLUTE` (100 us units), `V4L2_CID_GAIN`.
const CID_EXPOSURE_AUTO: u32 = 0x009a_0901;
const CID_EXPOSURE_ABSOLUTE: u32 = 0x009a_0902;
const CID_GAIN: u32 = 0x0098_0913;
/// `V4L2_EXPOSURE_MANUAL`.
const EXPOSURE_MANUAL: i64 = 1;

/// A V4L2 capture device.
pub struct V4l2Device {
    name: String,
    dev: Device,
    buffers: u32,
    stream: Option<Stream<'static>>,
}

impl std::fmt::Debug for V4l2Device {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4l2Device")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

fn ioctl<'a>(device: &'a str, what: &'static str) -> impl Fn(std::io::Error) -> CameraError + 'a {
    move |e| CameraError::Ioctl {
        device: device.to_string(),
        what,
        message: e.to_string(),
    }
}

impl V4l2Device {
    /// Opens `path` (a device node or a `/dev/v4l/by-id` link).
    pub fn open(path: &Path) -> Result<Self, CameraError> {
        let name = path.display().to_string();
        let dev = Device::with_path(path).map_err(|e| CameraError::Open {
            device: name.clone(),
            message: e.to_string(),
        })?;
        Ok(Self {
            name,
            dev,
            buffers: 4,
            stream: None,
        })
    }
}

impl CaptureDriver for V4l2Device {
    fn name(&self) -> &str {
        &self.name
    }

    fn negotiate(&mut self, req: &Request) -> Result<Negotiated, CameraError> {
        let name = self.name.clone();
        let mut fmt = self.dev.format().map_err(ioctl(&name, "VIDIOC_G_FMT"))?;
        fmt.width = req.width;
        fmt.height = req.height;
        fmt.fourcc = FourCC::new(&req.format.fourcc());
        let got = self
            .dev
            .set_format(&fmt)
            .map_err(ioctl(&name, "VIDIOC_S_FMT"))?;
        let format =
            PixelFormat::from_fourcc(got.fourcc.repr).ok_or_else(|| CameraError::Format {
                device: name.clone(),
                want: req.format,
                got: String::from_utf8_lossy(&got.fourcc.repr).into_owned(),
            })?;
        let params = self
            .dev
            .set_params(&Parameters::with_fps(
                req.frame_rate_hz.round().max(1.0) as u32
            ))
            .map_err(ioctl(&name, "VIDIOC_S_PARM"))?;
        let frame_rate_hz = if params.interval.numerator > 0 {
            f64::from(params.interval.denominator) / f64::from(params.interval.numerator)
        } else {
            req.frame_rate_hz
        };
        if let Some(us) = req.exposure_us {
            self.dev
                .set_control(Control {
                    id: CID_EXPOSURE_AUTO,
                    value: Value::Integer(EXPOSURE_MANUAL),
                })
                .map_err(ioctl(&name, "exposure_auto = manual"))?;
            self.dev
                .set_control(Control {
                    id: CID_EXPOSURE_ABSOLUTE,
                    value: Value::Integer(i64::from(us.div_ceil(100))),
                })
                .map_err(ioctl(&name, "exposure_time_absolute"))?;
        }
        if let Some(g) = req.gain {
            self.dev
                .set_control(Control {
                    id: CID_GAIN,
                    value: Value::Integer(g),
                })
                .map_err(ioctl(&name, "gain"))?;
        }
        let exposure_us = match self.dev.control(CID_EXPOSURE_ABSOLUTE) {
            Ok(Control {
                value: Value::Integer(v),
                ..
            }) => Some((v * 100) as u32),
            _ => req.exposure_us,
        };
        self.buffers = req.buffers.max(2);
        Ok(Negotiated {
            format,
            width: got.width,
            height: got.height,
            stride: got.stride.max(got.width * format.bytes_per_pixel() as u32),
            frame_rate_hz,
            exposure_us,
        })
    }

    fn start(&mut self) -> Result<(), CameraError> {
        let name = self.name.clone();
        let stream = Stream::with_buffers(&self.dev, Type::VideoCapture, self.buffers)
            .map_err(ioctl(&name, "VIDIOC_REQBUFS (mmap)"))?;
        self.stream = Some(stream);
        Ok(())
    }

    fn next(&mut self, timeout_ms: u64) -> Result<RawFrame<'_>, CameraError> {
        let name = self.name.clone();
        let Some(stream) = self.stream.as_mut() else {
            return Err(CameraError::Ioctl {
                device: name,
                what: "VIDIOC_DQBUF",
                message: "not streaming".into(),
            });
        };
        stream.set_timeout(Duration::from_millis(timeout_ms));
        match stream.next() {
            Ok((data, meta)) => {
                let ts = meta.timestamp;
                let used = (meta.bytesused as usize).min(data.len());
                Ok(RawFrame {
                    data: &data[..used],
                    sequence: meta.sequence,
                    timestamp_ns: ts.sec as u64 * 1_000_000_000 + ts.usec as u64 * 1_000,
                    flags: meta.flags.bits(),
                })
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => Err(CameraError::Timeout {
                device: name,
                waited_ms: timeout_ms,
            }),
            Err(e) if matches!(e.raw_os_error(), Some(libc::ENODEV) | Some(libc::EIO)) => {
                Err(CameraError::Gone {
                    device: name,
                    message: e.to_string(),
                })
            }
            Err(e) => Err(CameraError::Ioctl {
                device: name,
                what: "VIDIOC_DQBUF",
                message: e.to_string(),
            }),
        }
    }
}

/// What `servo camera probe` prints about a device.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    pub path: String,
    pub driver: String,
    pub card: String,
    pub bus: String,
    /// Per format: its code and name, and its sizes with their rates.
    pub formats: Vec<ProbedFormat>,
    /// Controls: name, minimum, maximum, default.
    pub controls: Vec<(String, i64, i64, i64)>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ProbedFormat {
    pub fourcc: String,
    pub description: String,
    /// Width, height and the frame rates (Hz) offered at that size.
    pub sizes: Vec<(u32, u32, Vec<f64>)>,
}

/// Reads what `path` offers, as `v4l2-ctl --list-formats-ext` and `--list-ctrls` do.
pub fn probe(path: &Path) -> Result<Probe, CameraError> {
    let name = path.display().to_string();
    let dev = Device::with_path(path).map_err(|e| CameraError::Open {
        device: name.clone(),
        message: e.to_string(),
    })?;
    let caps = dev.query_caps().map_err(ioctl(&name, "VIDIOC_QUERYCAP"))?;
    let mut formats = Vec::new();
    for f in dev
        .enum_formats()
        .map_err(ioctl(&name, "VIDIOC_ENUM_FMT"))?
    {
        let mut sizes = Vec::new();
        for s in dev.enum_framesizes(f.fourcc).unwrap_or_default() {
            let dims: Vec<(u32, u32)> = match s.size {
                FrameSizeEnum::Discrete(d) => vec![(d.width, d.height)],
                FrameSizeEnum::Stepwise(st) => {
                    vec![(st.min_width, st.min_height), (st.max_width, st.max_height)]
                }
            };
            for (w, h) in dims {
                let rates = dev
                    .enum_frameintervals(f.fourcc, w, h)
                    .unwrap_or_default()
                    .into_iter()
                    .filter_map(|i| match i.interval {
                        FrameIntervalEnum::Discrete(fr) if fr.numerator > 0 => {
                            Some(f64::from(fr.denominator) / f64::from(fr.numerator))
                        }
                        _ => None,
                    })
                    .collect();
                sizes.push((w, h, rates));
            }
        }
        formats.push(ProbedFormat {
            fourcc: String::from_utf8_lossy(&f.fourcc.repr).into_owned(),
            description: f.description.clone(),
            sizes,
        });
    }
    let controls = dev
        .query_controls()
        .unwrap_or_default()
        .into_iter()
        .map(|c| (c.name, c.minimum, c.maximum, c.default))
        .collect();
    Ok(Probe {
        path: name,
        driver: caps.driver,
        card: caps.card,
        bus: caps.bus,
        formats,
        controls,
    })
}

/// The capture devices of this machine: `/dev/v4l/by-id` names where they exist (stable across
/// reboots and ports), and every `/dev/video*` node.
pub fn list() -> Vec<String> {
    let mut out = Vec::new();
    for dir in ["/dev/v4l/by-id", "/dev"] {
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        let mut names: Vec<String> = entries
            .filter_map(|e| e.ok())
            .map(|e| e.path().display().to_string())
            .filter(|p| dir != "/dev" || p.starts_with("/dev/video"))
            .collect();
        names.sort();
        out.extend(names);
    }
    out
}
