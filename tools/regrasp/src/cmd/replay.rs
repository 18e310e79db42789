use super::common::{self, PipelineArgs};
use anyhow::Result;
use bridge::replay::{ReplayOptions, replay};
use shared_types::TopicKind;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// An .mcap recording, a Middlebury scene folder (im0.png, im1.png, calib.txt), a folder of
    /// such scenes, or a folder of numbered left/right pairs with calib.txt or calibration.toml.
    pub recording: PathBuf,
    /// Speed factor on the recorded inter-frame timing; 0 = as fast as the first stage takes frames.
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Start over at the end, keeping the recorded rhythm across the seam (the next pass
    /// begins one mean frame period after the last frame; a one-frame source repeats at --fps).
    #[arg(long = "loop")]
    pub looped: bool,
    /// Skip the first S seconds of the recording; with --loop every pass starts there, as
    /// `ros2 bag play --loop --start-offset` does.
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    pub start_offset: f64,
    /// Start paused: space/n/enter (or `regrasp step`) sends one frame.
    #[arg(long)]
    pub paused: bool,
    /// Frame rate for folders, which carry no timestamps (and the repeat rate of a looped
    /// one-frame source).
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
    /// Wait for N subscribers before the first frame (default 1 at --rate 0, else 0).
    #[arg(long, value_name = "N")]
    pub wait_subscribers: Option<usize>,
    /// Stop after N frames.
    #[arg(long, value_name = "N")]
    pub frames: Option<u64>,
    /// StereoFrame service to publish on (default: the config's).
    #[arg(long)]
    pub service: Option<String>,
    /// Camera file whose mounted pose places sources that carry no pose (Middlebury folders, a
    /// bare calib.txt) [default: camera.toml beside the pipeline config, or the built-in camera].
    #[arg(long)]
    pub camera: Option<PathBuf>,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let p = a.pipeline.open("regrasp-replay")?;
    let service = common::pick_service(
        &p,
        &a.pipeline,
        a.service.as_deref(),
        TopicKind::StereoFrame,
        true,
    )?;
    let opts = ReplayOptions {
        source: a.recording,
        rate: a.rate,
        looped: a.looped,
        start_offset_s: a.start_offset,
        paused: a.paused,
        folder_fps: a.fps,
        wait_subscribers: a.wait_subscribers,
        max_frames: a.frames,
        progress: common::stderr_is_tty() && !a.paused,
        mounted_pose: common::mounted_pose(&a.pipeline.config, a.camera.as_deref())?,
    };
    let report = replay(&p.node, &p.config, &p.names, &service, &opts, || {
        Ok(runtime::readiness::notify_ready()?)
    })?;
    let rate = if report.elapsed_s > 0.0 {
        report.frames as f64 / report.elapsed_s
    } else {
        0.0
    };
    let stopped = if report.stopped_by_signal {
        ", stopped by a signal"
    } else {
        ""
    };
    eprintln!(
        "replay: {} frame(s) in {:.2} s ({rate:.1} frames/s) on `{}`{stopped}",
        report.frames,
        report.elapsed_s,
        p.names.data(&service)
    );
    Ok(ExitCode::SUCCESS)
}
