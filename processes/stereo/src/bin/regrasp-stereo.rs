//! The `stereo` process: StereoFrame -> organised PointCloud, in shared memory.
//!
//! Settings (`[process.settings]` of the stereo entry in pipeline.toml): see
//! `stereo::stage::StereoSettings`.

fn main() -> std::process::ExitCode {
    runtime::stage_main(
        "regrasp-stereo",
        "regrasp stereo stage: StereoFrame -> PointCloud",
        |ctx| -> Result<_, runtime::BoxError> {
            Ok(stereo::stage::StereoStage::new(ctx.settings()?)?)
        },
    )
}
