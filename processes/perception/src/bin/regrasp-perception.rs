//! The `perception` process: StereoFrame + PointCloud of one sequence number -> GraspHypothesis.
//!
//! Settings (`[process.settings]` of the perception entry in pipeline.toml): see
//! `perception::PerceptionSettings`; model paths are relative to the pipeline config's folder.

use perception::PerceptionSettings;
use perception::stage::PerceptionStage;

fn main() -> std::process::ExitCode {
    runtime::stage_main(
        "regrasp-perception",
        "regrasp perception stage: StereoFrame + PointCloud -> GraspHypothesis",
        |ctx| -> Result<_, runtime::BoxError> {
            let base = ctx
                .config
                .file
                .parent()
                .unwrap_or(std::path::Path::new("."));
            let settings = ctx.settings::<PerceptionSettings>()?.resolve_paths(base);
            Ok(PerceptionStage::new(settings)?)
        },
    )
}
