//! The V4L2 layer: opening a USB camera in the configured format, size and rate, streaming its
//! memory-mapped buffers, and listing the devices (`regrasp camera list`). This is the only
//! part that needs a device; everything after [`FrameSource`] is tested with frames in memory.
//!
//! Built with the default `v4l2` feature (the `v4l` crate); without it, opening says so.

use crate::config::PixelFormat;
use crate::source::{FrameSource, Opener, SourceError};
use std::path::{Path, PathBuf};

/// What to ask a device for.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceRequest {
    /// The device node.
    pub device: PathBuf,
    /// Pixel format.
    pub format: PixelFormat,
    /// Frame width.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Frames per second.
    pub fps: f64,
    /// Buffers to queue.
    pub buffers: u32,
}

/// One format a device offers, with its sizes and rates.
#[derive(Debug, Clone, PartialEq)]
pub struct FormatInfo {
    /// FourCC, e.g. `YUYV`.
    pub fourcc: String,
    /// The driver's description.
    pub description: String,
    /// Discrete sizes with their frame rates (fps), or a stepwise range as text.
    pub sizes: Vec<(String, Vec<f64>)>,
}

/// A device as `regrasp camera list` shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceInfo {
    /// The node, `/dev/video0`.
    pub path: PathBuf,
    /// Card name.
    pub card: String,
    /// Driver.
    pub driver: String,
    /// Bus, e.g. `usb-0000:00:14.0-1`.
    pub bus: String,
    /// Whether it can stream video capture (UVC cameras expose a second, metadata-only node).
    pub capture: bool,
    /// Its formats.
    pub formats: Vec<FormatInfo>,
}

/// Opens a device as requested; re-opening after an unplug uses the same request.
#[derive(Debug, Clone)]
pub struct V4l2Opener {
    /// The request.
    pub request: DeviceRequest,
}

impl Opener for V4l2Opener {
    fn open(&mut self) -> Result<Box<dyn FrameSource>, SourceError> {
        imp::open(&self.request)
    }

    fn describe(&self) -> String {
        self.request.device.display().to_string()
    }
}

/// The `/dev/video*` nodes, sorted.
pub fn device_nodes() -> Vec<PathBuf> {
    let mut nodes: Vec<PathBuf> = std::fs::read_dir("/dev")
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("video"))
        .map(|e| e.path())
        .collect();
    // video2 before video10.
    nodes.sort_by_key(|p| {
        let s = p.to_string_lossy();
        let n: u32 = s
            .trim_start_matches("/dev/video")
            .parse()
            .unwrap_or(u32::MAX);
        (n, s.to_string())
    });
    nodes
}

/// Describes one device (capabilities, formats, sizes, rates).
pub fn describe_device(path: &Path) -> Result<DeviceInfo, SourceError> {
    imp::describe(path)
}

/// Whether this build can open devices.
pub const SUPPORTED: bool = cfg!(feature = "v4l2");

#[cfg(feature = "v4l2")]
mod imp {
    use super::*;
    use crate::source::{Poll, RawFrame};
    use std::time::Duration;
    use v4l::FourCC;
    use v4l::buffer::{Flags, Type};
    use v4l::capability::Flags as Caps;
    use v4l::frameinterval::FrameIntervalEnum;
    use v4l::framesize::FrameSizeEnum;
    use v4l::io::traits::CaptureStream;
    use v4l::prelude::*;
    use v4l::video::Capture as _;

    struct V4l2Source {
        device: PathBuf,
        // Declared before the device so the stream stops before the device closes.
        stream: MmapStream<'static>,
        _dev: Device,
        timeout_ms: u64,
    }

    fn io(device: &Path, op: &'static str) -> impl FnOnce(std::io::Error) -> SourceError {
        let device = device.to_path_buf();
        move |source| SourceError::Io { device, op, source }
    }

    fn fourcc_str(f: &FourCC) -> String {
        f.str()
            .map_or_else(|_| format!("{:?}", f.repr), str::to_string)
    }

    fn open_device(path: &Path) -> Result<(Device, v4l::capability::Capabilities), SourceError> {
        let dev = Device::with_path(path).map_err(|source| SourceError::Open {
            device: path.to_path_buf(),
            source,
        })?;
        let caps = dev.query_caps().map_err(io(path, "VIDIOC_QUERYCAP"))?;
        Ok((dev, caps))
    }

    fn is_capture(caps: &v4l::capability::Capabilities) -> bool {
        caps.capabilities.contains(Caps::VIDEO_CAPTURE)
            && caps.capabilities.contains(Caps::STREAMING)
    }

    fn sizes(dev: &Device, fourcc: FourCC) -> Vec<(String, Vec<f64>)> {
        let mut out = Vec::new();
        for fs in dev.enum_framesizes(fourcc).unwrap_or_default() {
            match fs.size {
                FrameSizeEnum::Discrete(d) => {
                    let rates = dev
                        .enum_frameintervals(fourcc, d.width, d.height)
                        .unwrap_or_default()
                        .into_iter()
                        .filter_map(|i| match i.interval {
                            FrameIntervalEnum::Discrete(f) if f.numerator > 0 => {
                                Some(f64::from(f.denominator) / f64::from(f.numerator))
                            }
                            _ => None,
                        })
                        .collect();
                    out.push((format!("{}x{}", d.width, d.height), rates));
                }
                FrameSizeEnum::Stepwise(s) => out.push((
                    format!(
                        "{}x{} to {}x{} (step {}x{})",
                        s.min_width,
                        s.min_height,
                        s.max_width,
                        s.max_height,
                        s.step_width,
                        s.step_height
                    ),
                    Vec::new(),
                )),
            }
        }
        out
    }

    pub(super) fn describe(path: &Path) -> Result<DeviceInfo, SourceError> {
        let (dev, caps) = open_device(path)?;
        let capture = is_capture(&caps);
        let formats = if capture {
            dev.enum_formats()
                .unwrap_or_default()
                .into_iter()
                .map(|f| FormatInfo {
                    fourcc: fourcc_str(&f.fourcc),
                    description: f.description.clone(),
                    sizes: sizes(&dev, f.fourcc),
                })
                .collect()
        } else {
            Vec::new()
        };
        Ok(DeviceInfo {
            path: path.to_path_buf(),
            card: caps.card,
            driver: caps.driver,
            bus: caps.bus,
            capture,
            formats,
        })
    }

    pub(super) fn open(r: &DeviceRequest) -> Result<Box<dyn FrameSource>, SourceError> {
        let path = r.device.as_path();
        let (dev, caps) = open_device(path)?;
        if !is_capture(&caps) {
            return Err(SourceError::NotCapture {
                device: path.to_path_buf(),
                card: caps.card,
            });
        }
        let want = FourCC::new(&r.format.fourcc());
        let formats = dev.enum_formats().map_err(io(path, "VIDIOC_ENUM_FMT"))?;
        if !formats.iter().any(|f| f.fourcc == want) {
            return Err(SourceError::Format {
                device: path.to_path_buf(),
                wanted: r.format.to_string(),
                available: formats
                    .iter()
                    .map(|f| fourcc_str(&f.fourcc))
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        let got = dev
            .set_format(&v4l::Format::new(r.width, r.height, want))
            .map_err(io(path, "VIDIOC_S_FMT"))?;
        if got.width != r.width || got.height != r.height || got.fourcc != want {
            return Err(SourceError::Size {
                device: path.to_path_buf(),
                format: r.format.to_string(),
                wanted: format!("{}x{}", r.width, r.height),
                got: format!("{}x{} {}", got.width, got.height, fourcc_str(&got.fourcc)),
                available: sizes(&dev, want)
                    .into_iter()
                    .map(|(s, _)| s)
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        // The driver picks the nearest rate it has; say so when it is not the one asked for.
        let denom = (r.fps * 1000.0).round() as u32;
        match dev.set_params(&v4l::video::capture::Parameters::new(v4l::Fraction::new(
            1000, denom,
        ))) {
            Ok(p) if p.interval.numerator > 0 => {
                let fps = f64::from(p.interval.denominator) / f64::from(p.interval.numerator);
                if (fps - r.fps).abs() > 0.5 {
                    tracing::warn!(
                        "camera {}: asked for {} fps, the driver runs at {fps:.1} fps",
                        path.display(),
                        r.fps
                    );
                }
            }
            Ok(_) => {}
            Err(e) => tracing::warn!(
                "camera {}: cannot set the frame rate ({e}); running at the driver's",
                path.display()
            ),
        }
        let mut stream = MmapStream::with_buffers(&dev, Type::VideoCapture, r.buffers)
            .map_err(io(path, "VIDIOC_REQBUFS"))?;
        stream.set_timeout(Duration::from_millis(100));
        tracing::info!(
            "camera {} ({}, {}): {}x{} {} at {} fps, {} buffers",
            path.display(),
            caps.card,
            caps.bus,
            r.width,
            r.height,
            r.format,
            r.fps,
            r.buffers
        );
        Ok(Box::new(V4l2Source {
            device: path.to_path_buf(),
            stream,
            _dev: dev,
            timeout_ms: 100,
        }))
    }

    impl FrameSource for V4l2Source {
        fn next_frame(
            &mut self,
            frame: &mut RawFrame,
            timeout: Duration,
        ) -> Result<Poll, SourceError> {
            let ms = timeout.as_millis().clamp(1, 60_000) as u64;
            if ms != self.timeout_ms {
                self.stream.set_timeout(Duration::from_millis(ms));
                self.timeout_ms = ms;
            }
            let (data, meta) = match CaptureStream::next(&mut self.stream) {
                Ok(x) => x,
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => return Ok(Poll::Timeout),
                Err(e) => return Err(io(&self.device, "VIDIOC_DQBUF")(e)),
            };
            let used = (meta.bytesused as usize).min(data.len());
            frame.data.clear();
            frame.data.extend_from_slice(&data[..used]);
            frame.sequence = meta.sequence;
            frame.corrupt = meta.flags.contains(Flags::ERROR);
            // uvcvideo stamps buffers on CLOCK_MONOTONIC; a driver that does not gets the
            // dequeue time, which is later than the capture by the transfer.
            let monotonic = (u32::from(meta.flags) & u32::from(Flags::TIMESTAMP_MASK))
                == u32::from(Flags::TIMESTAMP_MONOTONIC);
            let ts = meta.timestamp;
            frame.timestamp_ns = if monotonic && ts.sec >= 0 && ts.usec >= 0 {
                ts.sec as u64 * 1_000_000_000 + ts.usec as u64 * 1000
            } else {
                shared_types::clock::monotonic_ns()
            };
            Ok(Poll::Frame)
        }
    }
}

#[cfg(not(feature = "v4l2"))]
mod imp {
    use super::*;

    pub(super) fn describe(path: &Path) -> Result<DeviceInfo, SourceError> {
        Err(SourceError::Unsupported {
            device: path.to_path_buf(),
        })
    }

    pub(super) fn open(r: &DeviceRequest) -> Result<Box<dyn FrameSource>, SourceError> {
        Err(SourceError::Unsupported {
            device: r.device.clone(),
        })
    }
}
