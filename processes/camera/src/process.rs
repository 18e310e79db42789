//! The `camera` process: the camera file and calibration checked at start-up, the devices
//! opened, then [`crate::live::Publisher`] until SIGINT/SIGTERM.
//!
//! Settings (`[process.settings]` of its pipeline.toml entry):
//! - `camera`: the camera file, relative to the pipeline config's folder (default
//!   `camera.toml` beside it).
//!
//! Output ports: `frame` (StereoFrame), `status` (CameraStatus, optional: state and counters
//! about once a second, which `regrasp monitor` shows).

use crate::assemble::{Assembler, load_rig};
use crate::capture::{Capture, Timing};
use crate::config::CaptureConfig;
use crate::live::Publisher;
use crate::source::Opener;
use crate::v4l2::{DeviceRequest, V4l2Opener};
use runtime::{BoxError, Context, Port};
use serde::Deserialize;
use shared_types::{CameraStatus, StereoFrame};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// `[process.settings]` of the camera entry.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSettings {
    /// The camera file (device, format, calibration, pose).
    pub camera: Option<PathBuf>,
}

/// The output ports.
pub const OUTPUTS: &[Port] = &[Port::new("frame"), Port::optional("status")];

/// The camera file of `settings`, relative to the pipeline config `pipeline_file`.
pub fn camera_file(settings: &CameraSettings, pipeline_file: &Path) -> PathBuf {
    let base = pipeline_file.parent().unwrap_or(Path::new("."));
    base.join(
        settings
            .camera
            .clone()
            .unwrap_or_else(|| PathBuf::from("camera.toml")),
    )
}

/// The openers of `cfg`'s devices, left first.
pub fn openers(cfg: &CaptureConfig) -> Vec<Box<dyn Opener>> {
    cfg.devices()
        .into_iter()
        .map(|d| {
            Box::new(V4l2Opener {
                request: DeviceRequest {
                    device: d.to_path_buf(),
                    format: cfg.format,
                    width: cfg.width,
                    height: cfg.height,
                    fps: cfg.fps,
                    buffers: cfg.buffers,
                },
            }) as Box<dyn Opener>
        })
        .collect()
}

/// The capture timing of `cfg`.
pub fn timing(cfg: &CaptureConfig) -> Timing {
    Timing {
        stall_timeout: cfg.stall_timeout,
        max_age: cfg.max_age,
        reopen_backoff: cfg.reopen_backoff,
        reopen_backoff_max: cfg.reopen_backoff_max,
        pair_tolerance: cfg.pair_tolerance,
    }
}

/// Runs the process until a signal. Every configuration error surfaces before the devices
/// open, naming the file and the key.
pub fn run(ctx: &Context) -> Result<(), BoxError> {
    let settings: CameraSettings = ctx.settings()?;
    let file = camera_file(&settings, &ctx.config.file);
    let cfg = CaptureConfig::load(&file)?;
    let (w, h) = cfg.eye_size();
    if w > ctx.config.frame.max_width || h > ctx.config.frame.max_height {
        return Err(format!(
            "{}: each eye is {w}x{h}, larger than [frame] max_width/max_height {}x{} of {}",
            file.display(),
            ctx.config.frame.max_width,
            ctx.config.frame.max_height,
            ctx.config.file.display()
        )
        .into());
    }
    let rig = load_rig(&cfg)?;
    let (_, outputs) = ctx.port_services(&[], OUTPUTS)?;
    let service = outputs[0]
        .clone()
        .ok_or("the camera's `frame` output is not mapped")?;
    let tx = ctx.sender::<StereoFrame>(&service)?;
    let status = outputs[1]
        .as_deref()
        .map(|s| ctx.sender::<CameraStatus>(s))
        .transpose()?;
    let mut assembler = Assembler::new(&cfg, &rig, cfg.pose);
    let c = assembler.calibration();
    tracing::info!(
        "camera: rectified {w}x{h}, fx {:.1} px, baseline {:.4} m, cx {:.1}/{:.1}, cy {:.1}",
        c.fx,
        c.baseline_m,
        c.cx_left,
        c.cx_right,
        c.cy
    );
    let mut capture = Capture::start(openers(&cfg), timing(&cfg))?;
    ctx.notify_ready()?;
    let mut publisher = Publisher::new();
    while ctx.node.wait(Duration::ZERO).is_ok() {
        publisher.step(
            &mut capture,
            &mut assembler,
            &tx,
            Duration::from_millis(100),
        )?;
        if let Some(st) = &status {
            publisher.status(&capture, st);
        }
    }
    publisher.log(&capture);
    capture.stop();
    Ok(())
}
