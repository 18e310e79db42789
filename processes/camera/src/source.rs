//! Where frames come from: the [`FrameSource`] trait (one device, one eye or a side-by-side
//! pair), the [`Opener`] that (re-)opens it, and [`MemorySource`], which plays scripted frames,
//! timeouts and failures so everything after the ioctl layer runs in tests without a camera.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::Duration;

/// One frame as the device delivered it.
#[derive(Debug, Clone, Default)]
pub struct RawFrame {
    /// The bytes the driver filled (`bytesused`).
    pub data: Vec<u8>,
    /// `CLOCK_MONOTONIC` ns of the capture: the driver's buffer timestamp.
    pub timestamp_ns: u64,
    /// The driver's frame counter (gaps are frames the driver dropped).
    pub sequence: u32,
    /// The driver flagged the buffer as corrupt (`V4L2_BUF_FLAG_ERROR`).
    pub corrupt: bool,
}

/// What a wait for the next frame gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Poll {
    /// A frame was written into the caller's [`RawFrame`].
    Frame,
    /// Nothing came within the timeout.
    Timeout,
}

/// A device streaming frames.
pub trait FrameSource: Send {
    /// Waits up to `timeout` for the next frame and copies it into `frame`, reusing its buffer.
    fn next_frame(&mut self, frame: &mut RawFrame, timeout: Duration) -> Result<Poll, SourceError>;
}

/// Opens (and after a failure re-opens) one device.
pub trait Opener: Send + 'static {
    /// Opens the device and starts streaming.
    fn open(&mut self) -> Result<Box<dyn FrameSource>, SourceError>;
    /// The device, for logs (`/dev/video0`).
    fn describe(&self) -> String;
}

/// A device that cannot be opened or stopped streaming; each names the device.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// open(2) failed.
    #[error(
        "cannot open {}: {source} (is the camera plugged in? `regrasp camera list` shows the devices)",
        device.display()
    )]
    Open {
        /// The device.
        device: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The device cannot stream video capture.
    #[error("{}: {card} is not a streaming video capture device", device.display())]
    NotCapture {
        /// The device.
        device: PathBuf,
        /// The driver's name for it.
        card: String,
    },
    /// The device does not offer the configured pixel format.
    #[error(
        "{}: no {wanted} format (the device offers {available}); set [capture].format in the camera file",
        device.display()
    )]
    Format {
        /// The device.
        device: PathBuf,
        /// The configured FourCC.
        wanted: String,
        /// The FourCCs it offers.
        available: String,
    },
    /// The device does not offer the configured size in that format.
    #[error(
        "{}: asked for {wanted} {format}, the driver chose {got} (sizes in {format}: {available}); set [capture].width/height in the camera file",
        device.display()
    )]
    Size {
        /// The device.
        device: PathBuf,
        /// The FourCC.
        format: String,
        /// The configured size, `WxH`.
        wanted: String,
        /// What the driver set, `WxH FOURCC`.
        got: String,
        /// The sizes it offers.
        available: String,
    },
    /// A streaming ioctl failed (the device was unplugged, the driver hung up, ...).
    #[error("{}: {op}: {source}", device.display())]
    Io {
        /// The device.
        device: PathBuf,
        /// The operation (`VIDIOC_DQBUF`, ...).
        op: &'static str,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Built without the V4L2 layer.
    #[error(
        "{}: this build has no V4L2 support (rebuild with the camera crate's default `v4l2` feature; it needs libclang: apt install libclang-dev)",
        device.display()
    )]
    Unsupported {
        /// The device.
        device: PathBuf,
    },
}

/// One step of a [`MemorySource`] script.
#[derive(Debug, Clone)]
pub enum Scripted {
    /// A frame, delivered as it is (its timestamp included).
    Frame(RawFrame),
    /// A frame stamped with the monotonic time at delivery.
    FrameNow(Vec<u8>),
    /// A wait that times out (after sleeping the timeout, capped at 5 ms, to keep tests fast).
    Timeout,
    /// A failure of the stream: the device is gone.
    Fail,
}

/// Frames from memory: a script of frames, timeouts and failures, then (optionally) a frame
/// repeated at a fixed rate, stamped with the time it is delivered.
#[derive(Debug)]
pub struct MemorySource {
    name: String,
    script: VecDeque<Scripted>,
    repeat: Option<(Vec<u8>, Duration)>,
    next_due_ns: u64,
    sequence: u32,
}

impl MemorySource {
    /// A source playing `script` once; then it times out forever.
    pub fn new(name: &str, script: impl IntoIterator<Item = Scripted>) -> MemorySource {
        MemorySource {
            name: name.to_string(),
            script: script.into_iter().collect(),
            repeat: None,
            next_due_ns: 0,
            sequence: 0,
        }
    }

    /// After the script, `frame` at `period` intervals (a live camera's pace), stamped at delivery.
    pub fn repeating(mut self, frame: Vec<u8>, period: Duration) -> MemorySource {
        self.repeat = Some((frame, period));
        self
    }
}

impl FrameSource for MemorySource {
    fn next_frame(&mut self, frame: &mut RawFrame, timeout: Duration) -> Result<Poll, SourceError> {
        use shared_types::clock::monotonic_ns;
        let step = match self.script.pop_front() {
            Some(s) => s,
            None => match &self.repeat {
                Some((data, period)) => {
                    let now = monotonic_ns();
                    let due = self.next_due_ns.max(now);
                    if due > now + timeout.as_nanos() as u64 {
                        std::thread::sleep(timeout);
                        return Ok(Poll::Timeout);
                    }
                    std::thread::sleep(Duration::from_nanos(due - now));
                    self.next_due_ns = due + period.as_nanos() as u64;
                    Scripted::FrameNow(data.clone())
                }
                None => Scripted::Timeout,
            },
        };
        match step {
            Scripted::Frame(f) => {
                frame.data.clear();
                frame.data.extend_from_slice(&f.data);
                frame.timestamp_ns = f.timestamp_ns;
                frame.sequence = f.sequence;
                frame.corrupt = f.corrupt;
            }
            Scripted::FrameNow(data) => {
                frame.data.clear();
                frame.data.extend_from_slice(&data);
                frame.timestamp_ns = monotonic_ns();
                frame.sequence = self.sequence;
                frame.corrupt = false;
            }
            Scripted::Timeout => {
                std::thread::sleep(timeout.min(Duration::from_millis(5)));
                return Ok(Poll::Timeout);
            }
            Scripted::Fail => {
                return Err(SourceError::Io {
                    device: PathBuf::from(&self.name),
                    op: "VIDIOC_DQBUF",
                    source: std::io::Error::from_raw_os_error(libc::ENODEV),
                });
            }
        }
        self.sequence = self.sequence.wrapping_add(1);
        Ok(Poll::Frame)
    }
}

/// Opens scripted sources in turn: each `open` takes the next entry (a source, or a failure to
/// open); when the list runs out, opening fails.
#[derive(Debug)]
pub struct MemoryOpener {
    name: String,
    opens: VecDeque<Option<MemorySource>>,
    /// How many times `open` was called.
    pub attempts: std::sync::Arc<std::sync::atomic::AtomicU32>,
}

impl MemoryOpener {
    /// `opens`: `Some(source)` opens, `None` fails like an absent device.
    pub fn new(name: &str, opens: impl IntoIterator<Item = Option<MemorySource>>) -> MemoryOpener {
        MemoryOpener {
            name: name.to_string(),
            opens: opens.into_iter().collect(),
            attempts: Default::default(),
        }
    }
}

impl Opener for MemoryOpener {
    fn open(&mut self) -> Result<Box<dyn FrameSource>, SourceError> {
        self.attempts
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        match self.opens.pop_front() {
            Some(Some(s)) => Ok(Box::new(s)),
            _ => Err(SourceError::Open {
                device: PathBuf::from(&self.name),
                source: std::io::Error::from_raw_os_error(libc::ENOENT),
            }),
        }
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}
