//! The `stereo` process: StereoFrame -> organised PointCloud, in shared memory.
//!
//! Settings (`[process.settings]` of the stereo entry in pipeline.toml):
//! `num_disparities` (default 64) searched from `min_disparity` (default 0), `frame` = "torso" |
//! "camera" (default torso), `threads`
//! (default 2), and `[process.settings.sgm]` with any `SgmParams` field.

use clap::Parser;
use runtime::{Msg, MsgMut, ProcessArgs, Stage, StageError};
use shared_types::topic::Meta as _;
use shared_types::{FrameId, Point3f, PointCloud, PointCloudMeta, StereoFrame};
use stereo::stage::{CloudFrame, StereoSettings, StereoStage};

#[derive(Parser)]
#[command(
    name = "regrasp-stereo",
    about = "regrasp stereo stage: StereoFrame -> PointCloud"
)]
struct Cli {
    #[command(flatten)]
    process: ProcessArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    runtime::process_main("regrasp-stereo", &cli.process, |ctx| {
        let settings: StereoSettings = ctx.settings()?;
        runtime::run_stage(&ctx, Process(StereoStage::new(settings)?))?;
        Ok(())
    })
}

/// Adapts the pure stage to the runtime's message types.
struct Process(StereoStage);

impl Stage for Process {
    type In = StereoFrame;
    type Out = PointCloud;

    fn output_len(&self, input: &Msg<'_, StereoFrame>) -> Result<usize, StageError> {
        let m = input.meta;
        Ok(m.width as usize * m.height as usize)
    }

    fn process(
        &mut self,
        input: &Msg<'_, StereoFrame>,
        out: &mut MsgMut<'_, PointCloud>,
    ) -> Result<(), StageError> {
        let m = input.meta;
        let points: &mut [[f32; 3]] = {
            let p: &mut [Point3f] = out.data;
            // SAFETY: Point3f is repr(C) of three f32, the same layout as [f32; 3].
            unsafe { std::slice::from_raw_parts_mut(p.as_mut_ptr() as *mut [f32; 3], p.len()) }
        };
        let valid = self
            .0
            .run(m, input.data, points)
            .map_err(|e| StageError::Rejected(format!("{e:#}")))?;
        let header = *out.meta.header();
        *out.meta = PointCloudMeta {
            header,
            width: m.width,
            height: m.height,
            frame: match self.0.frame() {
                CloudFrame::Camera => FrameId::Camera,
                CloudFrame::Torso => FrameId::Torso,
            } as u32,
            valid_points: valid as u32,
            camera_to_torso: m.camera_to_torso,
        };
        Ok(())
    }
}
