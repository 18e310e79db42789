//! The `camera` process's library: live stereo from a USB camera, rectified, as StereoFrames.
//!
//! The pieces, each a pure function or a small state machine that tests drive with frames in
//! memory:
//! - [`config`]: the `[capture]` section of `camera.toml` (device, layout, format, size, rate,
//!   calibration files);
//! - [`calib`]: the calibrations labs already have (ROS `camera_info` YAML pairs, OpenCV stereo
//!   files) and the rectified intrinsics they publish;
//! - [`rectify`]: OpenCV's `initUndistortRectifyMap` + bilinear `remap`, maps built once;
//! - [`decode`]: YUYV and MJPEG into the pipeline's rgb8 / mono8, side-by-side frames split;
//! - [`pairing`]: two devices paired by buffer timestamp;
//! - [`source`]: the frame-source trait, an in-memory source, and the V4L2 devices ([`v4l2`]);
//! - [`capture`]: the capture threads (latest frame only, stale and corrupt frames dropped,
//!   re-open with back-off);
//! - [`assemble`]: decode and rectify straight into the loaned shared-memory sample;
//! - [`bands`]: a side-by-side MJPEG frame's eyes rectified in bands straight from the decoded
//!   frame, both threads taking bands;
//! - [`live`]: the publishing loop and its `CameraStatus`;
//! - [`check`]: `regrasp camera check`;
//! - [`process`]: the process itself, a thin shell over the above (bin `regrasp-camera`).

#![warn(missing_docs)]

pub mod assemble;
pub mod bands;
pub mod calib;
pub mod capture;
pub mod check;
pub mod config;
pub mod decode;
pub mod live;
pub mod pairing;
pub mod process;
pub mod rectify;
pub mod source;
pub mod v4l2;
