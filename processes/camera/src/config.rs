//! The `[capture]` section of `camera.toml`: which device(s), how the eyes are laid out, the
//! format, size and rate to ask for, the calibration files, and the behaviour on stalls.
//!
//! ```toml
//! [capture]
//! layout = "side-by-side"        # or "two-devices"
//! device = "/dev/video0"         # two-devices: the left eye
//! # right_device = "/dev/video2" # two-devices only
//! format = "YUYV"                # YUYV | MJPG
//! width = 1280                   # the device's frame (side-by-side: both eyes)
//! height = 480
//! fps = 30
//!
//! [capture.calibration]
//! format = "ros"                 # ros: [left.yaml, right.yaml]; opencv: one or more files
//! files = ["calib/left.yaml", "calib/right.yaml"]
//! ```
//!
//! Every error names the file and the key (`[capture].fps`).

use serde::Deserialize;
use shared_types::{ImageEncoding, Pose};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// How the two eyes reach the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// One device; each frame holds the left eye in its left half, the right eye in its right.
    SideBySide,
    /// One device per eye, frames paired by their buffer timestamps.
    TwoDevices,
}

/// Pixel formats the process decodes (V4L2 FourCCs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum PixelFormat {
    /// YUV 4:2:2, Y0 U Y1 V per two pixels.
    #[serde(rename = "YUYV")]
    Yuyv,
    /// Motion JPEG: one JPEG per frame (often without Huffman tables).
    #[serde(rename = "MJPG", alias = "MJPEG")]
    Mjpg,
}

impl PixelFormat {
    /// The FourCC.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Yuyv => *b"YUYV",
            PixelFormat::Mjpg => *b"MJPG",
        }
    }

    /// The format of a FourCC, if we decode it.
    pub fn from_fourcc(f: [u8; 4]) -> Option<PixelFormat> {
        match &f {
            b"YUYV" => Some(PixelFormat::Yuyv),
            b"MJPG" => Some(PixelFormat::Mjpg),
            _ => None,
        }
    }
}

impl std::fmt::Display for PixelFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PixelFormat::Yuyv => "YUYV",
            PixelFormat::Mjpg => "MJPG",
        })
    }
}

/// Which calibration files describe the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CalibrationFormat {
    /// ROS `camera_info` YAML, one file per eye: `files = [left, right]`.
    Ros,
    /// OpenCV FileStorage YAML: one file with everything, or `stereo_calib`'s intrinsics.yml +
    /// extrinsics.yml.
    Opencv,
}

/// `[capture.calibration]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFiles {
    /// The file format.
    pub format: CalibrationFormat,
    /// The files, relative to camera.toml's folder.
    pub files: Vec<PathBuf>,
}

/// The pipeline's pixel layout, as written in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum EncodingName {
    /// Three bytes per pixel.
    #[default]
    Rgb8,
    /// One byte per pixel.
    Mono8,
}

impl From<EncodingName> for ImageEncoding {
    fn from(e: EncodingName) -> ImageEncoding {
        match e {
            EncodingName::Rgb8 => ImageEncoding::Rgb8,
            EncodingName::Mono8 => ImageEncoding::Mono8,
        }
    }
}

/// `[capture]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct CaptureSection {
    layout: Layout,
    device: PathBuf,
    #[serde(default)]
    right_device: Option<PathBuf>,
    format: PixelFormat,
    width: u32,
    height: u32,
    fps: f64,
    #[serde(default)]
    encoding: EncodingName,
    #[serde(default)]
    swap_eyes: bool,
    #[serde(default = "default_pair_tolerance_ms")]
    pair_tolerance_ms: f64,
    #[serde(default = "default_stall_timeout_ms")]
    stall_timeout_ms: f64,
    #[serde(default = "default_max_age_ms")]
    max_age_ms: f64,
    #[serde(default = "default_backoff_ms")]
    reopen_backoff_ms: f64,
    #[serde(default = "default_backoff_max_ms")]
    reopen_backoff_max_ms: f64,
    #[serde(default = "default_buffers")]
    buffers: u32,
    #[serde(default = "default_threads")]
    threads: usize,
    calibration: CalibrationFiles,
}

fn default_pair_tolerance_ms() -> f64 {
    8.0
}
fn default_stall_timeout_ms() -> f64 {
    1000.0
}
fn default_max_age_ms() -> f64 {
    200.0
}
fn default_backoff_ms() -> f64 {
    100.0
}
fn default_backoff_max_ms() -> f64 {
    5000.0
}
fn default_buffers() -> u32 {
    4
}
fn default_threads() -> usize {
    2
}

#[derive(Debug, Deserialize)]
struct FileWithCapture {
    capture: Option<toml::Value>,
    pose: Option<PoseSection>,
}

/// `[pose]`, the mounting of the camera on the torso (shared with the scene generator).
#[derive(Debug, Deserialize)]
struct PoseSection {
    position: [f64; 3],
    look_at: [f64; 3],
}

/// The validated `[capture]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureConfig {
    /// The camera file it was read from.
    pub file: PathBuf,
    /// How the eyes reach the host.
    pub layout: Layout,
    /// The device (two-devices: the left eye's).
    pub device: PathBuf,
    /// The right eye's device (two-devices only).
    pub right_device: Option<PathBuf>,
    /// The pixel format to ask for.
    pub format: PixelFormat,
    /// The device's frame width (side-by-side: both eyes).
    pub width: u32,
    /// The device's frame height.
    pub height: u32,
    /// Frames per second to ask for.
    pub fps: f64,
    /// What the pipeline receives.
    pub encoding: ImageEncoding,
    /// The left eye is on the right (some modules are wired so).
    pub swap_eyes: bool,
    /// Two-devices: the largest timestamp difference of a pair.
    pub pair_tolerance: Duration,
    /// No frame for this long: the camera is reported stalled and re-opened.
    pub stall_timeout: Duration,
    /// A frame older than this (from its buffer timestamp) when the publisher takes it is stale.
    pub max_age: Duration,
    /// First wait before a re-open, doubling up to `reopen_backoff_max`.
    pub reopen_backoff: Duration,
    /// Longest wait between re-opens.
    pub reopen_backoff_max: Duration,
    /// V4L2 buffers to queue per device.
    pub buffers: u32,
    /// 1: decode and rectify both eyes on one core; 2: the eyes in parallel (half the latency).
    pub threads: usize,
    /// The calibration, with paths resolved against the camera file's folder.
    pub calibration: CalibrationFiles,
    /// `torso <- camera` (left eye), from `[pose]`.
    pub pose: Pose,
}

/// A camera file the process cannot use; names the file and the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, a missing key or a value of the wrong type (the parser names the key).
    #[error("{}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// `[pose]` is missing or does not define a camera pose.
    #[error("{}: [pose] {message}", path.display())]
    Pose {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The file has no `[capture]` section.
    #[error(
        "{}: no [capture] section: the live camera needs one (device, layout, format, width, height, fps, [capture.calibration]); see the comments in config/camera.toml",
        path.display()
    )]
    NoCapture {
        /// The file.
        path: PathBuf,
    },
    /// A value out of range or inconsistent with another.
    #[error("{}: [capture].{key} {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key, e.g. `fps` or `calibration.files`.
        key: &'static str,
        /// What is wrong.
        message: String,
    },
}

impl CaptureConfig {
    /// Reads the `[capture]` section of a camera file.
    pub fn load(path: &Path) -> Result<CaptureConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    /// Parses the `[capture]` section of `text`, read from `path` (relative calibration paths
    /// resolve against its folder).
    pub fn from_toml_str(text: &str, path: &Path) -> Result<CaptureConfig, ConfigError> {
        let parse = |message: String| ConfigError::Parse {
            path: path.to_path_buf(),
            message: message.trim().to_string(),
        };
        let whole: FileWithCapture = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let section = whole.capture.ok_or_else(|| ConfigError::NoCapture {
            path: path.to_path_buf(),
        })?;
        let s = CaptureSection::deserialize(section)
            .map_err(|e| parse(format!("[capture]: {}", e.to_string().trim())))?;
        let pose_error = |message: &str| ConfigError::Pose {
            path: path.to_path_buf(),
            message: message.to_string(),
        };
        let p = whole.pose.ok_or_else(|| {
            pose_error("is missing: position and look_at (torso frame, m) place the camera")
        })?;
        let pose = Pose::look_at(p.position, p.look_at).ok_or_else(|| {
            pose_error("look_at must be finite, differ from position and not be straight above or below it")
        })?;
        Self::validate(s, pose, path)
    }

    fn validate(s: CaptureSection, pose: Pose, path: &Path) -> Result<CaptureConfig, ConfigError> {
        let invalid = |key: &'static str, message: String| ConfigError::Invalid {
            path: path.to_path_buf(),
            key,
            message,
        };
        if s.width < 16 || s.height < 16 || s.width > 8192 || s.height > 8192 {
            return Err(invalid(
                "width",
                format!(
                    "and height are {}x{}; expected 16..8192 each",
                    s.width, s.height
                ),
            ));
        }
        // YUYV pairs pixels, and a side-by-side frame splits in two even halves.
        let even = match s.layout {
            Layout::SideBySide => 4,
            Layout::TwoDevices => 2,
        };
        if !s.width.is_multiple_of(even) {
            return Err(invalid(
                "width",
                format!(
                    "is {}; a {} frame needs a multiple of {even}",
                    s.width,
                    match s.layout {
                        Layout::SideBySide => "side-by-side",
                        Layout::TwoDevices => "YUYV",
                    }
                ),
            ));
        }
        if !(s.fps.is_finite() && s.fps > 0.0 && s.fps <= 1000.0) {
            return Err(invalid(
                "fps",
                format!("is {}; expected 0 < fps <= 1000", s.fps),
            ));
        }
        match (s.layout, &s.right_device) {
            (Layout::TwoDevices, None) => {
                return Err(invalid(
                    "right_device",
                    "is missing; layout = \"two-devices\" needs the right eye's device".into(),
                ));
            }
            (Layout::SideBySide, Some(_)) => {
                return Err(invalid(
                    "right_device",
                    "is set but layout = \"side-by-side\" uses one device; remove it or set layout = \"two-devices\"".into(),
                ));
            }
            _ => {}
        }
        let ms = |key: &'static str, v: f64, min: f64| {
            if v.is_finite() && v >= min {
                Ok(Duration::from_secs_f64(v / 1e3))
            } else {
                Err(invalid(
                    key,
                    format!("is {v}; expected a number >= {min} (ms)"),
                ))
            }
        };
        let pair_tolerance = ms("pair_tolerance_ms", s.pair_tolerance_ms, 0.0)?;
        let stall_timeout = ms("stall_timeout_ms", s.stall_timeout_ms, 10.0)?;
        let max_age = ms("max_age_ms", s.max_age_ms, 1.0)?;
        let reopen_backoff = ms("reopen_backoff_ms", s.reopen_backoff_ms, 1.0)?;
        let reopen_backoff_max = ms("reopen_backoff_max_ms", s.reopen_backoff_max_ms, 1.0)?;
        if reopen_backoff_max < reopen_backoff {
            return Err(invalid(
                "reopen_backoff_max_ms",
                format!(
                    "is {}, below reopen_backoff_ms = {}",
                    s.reopen_backoff_max_ms, s.reopen_backoff_ms
                ),
            ));
        }
        if !(2..=32).contains(&s.buffers) {
            return Err(invalid(
                "buffers",
                format!("is {}; expected 2..=32", s.buffers),
            ));
        }
        if !(1..=2).contains(&s.threads) {
            return Err(invalid(
                "threads",
                format!("is {}; expected 1 or 2", s.threads),
            ));
        }
        let n = s.calibration.files.len();
        let files_ok = match s.calibration.format {
            CalibrationFormat::Ros => n == 2,
            CalibrationFormat::Opencv => (1..=4).contains(&n),
        };
        if !files_ok {
            return Err(invalid(
                "calibration.files",
                format!(
                    "has {n} file(s); format = \"{}\" needs {}",
                    match s.calibration.format {
                        CalibrationFormat::Ros => "ros",
                        CalibrationFormat::Opencv => "opencv",
                    },
                    match s.calibration.format {
                        CalibrationFormat::Ros => "two: [left.yaml, right.yaml]",
                        CalibrationFormat::Opencv =>
                            "one to four (e.g. [stereo.yml] or [intrinsics.yml, extrinsics.yml])",
                    }
                ),
            ));
        }
        let base = path.parent().unwrap_or(Path::new("."));
        let calibration = CalibrationFiles {
            format: s.calibration.format,
            files: s.calibration.files.iter().map(|f| base.join(f)).collect(),
        };
        Ok(CaptureConfig {
            file: path.to_path_buf(),
            layout: s.layout,
            device: s.device,
            right_device: s.right_device,
            format: s.format,
            width: s.width,
            height: s.height,
            fps: s.fps,
            encoding: s.encoding.into(),
            swap_eyes: s.swap_eyes,
            pair_tolerance,
            stall_timeout,
            max_age,
            reopen_backoff,
            reopen_backoff_max,
            buffers: s.buffers,
            threads: s.threads,
            calibration,
            pose,
        })
    }

    /// The size of one eye's image as the device delivers it.
    pub fn eye_size(&self) -> (u32, u32) {
        match self.layout {
            Layout::SideBySide => (self.width / 2, self.height),
            Layout::TwoDevices => (self.width, self.height),
        }
    }

    /// The devices to open, left eye first.
    pub fn devices(&self) -> Vec<&Path> {
        let mut d = vec![self.device.as_path()];
        if let Some(r) = &self.right_device {
            d.push(r);
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
width = 640
[pose]
position = [0.2, -0.15, 1.3]
look_at = [0.85, -0.45, 0.55]
[capture]
layout = "side-by-side"
device = "/dev/video0"
format = "YUYV"
width = 1280
height = 480
fps = 30
[capture.calibration]
format = "ros"
files = ["calib/left.yaml", "calib/right.yaml"]
"#;

    fn load(text: &str) -> Result<CaptureConfig, ConfigError> {
        CaptureConfig::from_toml_str(text, Path::new("/etc/regrasp/camera.toml"))
    }

    #[test]
    fn a_side_by_side_camera_with_defaults() {
        let c = load(GOOD).unwrap();
        assert_eq!(c.layout, Layout::SideBySide);
        assert_eq!(c.eye_size(), (640, 480));
        assert_eq!(c.encoding, ImageEncoding::Rgb8);
        assert_eq!(c.stall_timeout, Duration::from_secs(1));
        assert_eq!(
            c.calibration.files[0],
            Path::new("/etc/regrasp/calib/left.yaml")
        );
        assert_eq!(c.devices(), vec![Path::new("/dev/video0")]);
    }

    #[test]
    fn errors_name_the_key() {
        let e = load(&GOOD.replace("fps = 30", "fps = -1")).unwrap_err();
        assert!(e.to_string().contains("[capture].fps"), "{e}");
        let e = load(&GOOD.replace("width = 1280", "width = 1282")).unwrap_err();
        assert!(e.to_string().contains("[capture].width"), "{e}");
        let e = load(&GOOD.replace("format = \"YUYV\"", "format = \"H264\"")).unwrap_err();
        assert!(e.to_string().contains("format"), "{e}");
        let e = load(&GOOD.replace("side-by-side", "two-devices")).unwrap_err();
        assert!(e.to_string().contains("[capture].right_device"), "{e}");
        let e = load(&GOOD.replace(", \"calib/right.yaml\"", "")).unwrap_err();
        assert!(e.to_string().contains("calibration.files"), "{e}");
        let e = load(&GOOD.replace("fps = 30", "fps = 30\nfpss = 2")).unwrap_err();
        assert!(e.to_string().contains("fpss"), "{e}");
        let e = load("width = 640\n").unwrap_err();
        assert!(matches!(e, ConfigError::NoCapture { .. }), "{e}");
        let e = load(&GOOD.replace("[0.85, -0.45, 0.55]", "[0.2, -0.15, 0.55]")).unwrap_err();
        assert!(e.to_string().contains("[pose]"), "{e}");
    }

    #[test]
    fn two_devices() {
        let text = GOOD
            .replace("side-by-side", "two-devices")
            .replace(
                "width = 1280",
                "width = 640\nright_device = \"/dev/video2\"",
            )
            .replace("format = \"ros\"", "format = \"opencv\"")
            .replace(", \"calib/right.yaml\"", "");
        let c = load(&text).unwrap();
        assert_eq!(c.eye_size(), (640, 480));
        assert_eq!(c.devices().len(), 2);
    }
}
