//! The `planner` process: GraspHypothesis (+ the latest JointState) -> HandoverPlan, and with
//! `execute = true` the regrasp sequence as ArmCommands on the `commands` output.
//!
//! Settings (`[process.settings]` of the planner entry in pipeline.toml): see
//! `planner::stage::PlannerSettings`; relative paths are relative to the pipeline config's folder.

use planner::stage::{PlannerSettings, PlannerStage};

fn main() -> std::process::ExitCode {
    runtime::stage_main(
        "regrasp-planner",
        "regrasp planner stage: GraspHypothesis + JointState -> HandoverPlan (+ ArmCommand)",
        |ctx| -> Result<_, runtime::BoxError> {
            let base = ctx
                .config
                .file
                .parent()
                .unwrap_or(std::path::Path::new("."));
            let settings = ctx.settings::<PlannerSettings>()?.resolve_paths(base);
            Ok(PlannerStage::new(settings)?)
        },
    )
}
