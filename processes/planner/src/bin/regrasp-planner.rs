//! The `planner` process: GraspHypothesis (+ the latest JointState) -> HandoverPlan, and with
//! `execute = true` the regrasp sequence as ArmCommands on the second output.
//!
//! Settings (`[process.settings]` of the planner entry in pipeline.toml): see
//! `planner::stage::PlannerSettings`; relative paths are relative to the pipeline config's folder.

use clap::Parser;
use planner::sequence::ArmStep;
use planner::stage::{Planned, PlannerSettings, PlannerStage};
use robot::Side;
use runtime::{Msg, MsgMut, ProcessArgs, StageError, StateStage};
use shared_types::topic::Meta as _;
use shared_types::{
    ArmCommand, ArmCommandMeta, ArmId, GraspHypothesis, HandoverPlan, HandoverPlanMeta, JointState,
    JointWaypoint,
};

#[derive(Parser)]
#[command(
    name = "regrasp-planner",
    about = "regrasp planner stage: GraspHypothesis + JointState -> HandoverPlan (+ ArmCommand)"
)]
struct Cli {
    #[command(flatten)]
    process: ProcessArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let base = cli
        .process
        .config
        .parent()
        .unwrap_or(std::path::Path::new("."));
    runtime::process_main("regrasp-planner", &cli.process, |ctx| {
        let settings = ctx.settings::<PlannerSettings>()?.resolve_paths(base);
        let stage = Process {
            stage: PlannerStage::new(settings)?,
            last: None,
        };
        runtime::run_state_stage(&ctx, stage)?;
        Ok(())
    })
}

/// Adapts the pure stage to the runtime's message types; keeps the last plan between
/// `output_len` and `process`, and its commands until they are written.
struct Process {
    stage: PlannerStage,
    last: Option<Planned>,
}

impl StateStage for Process {
    type In = GraspHypothesis;
    type State = JointState;
    type Out = HandoverPlan;
    type Extra = ArmCommand;

    fn output_len(
        &self,
        _input: &Msg<'_, GraspHypothesis>,
        _state: Option<&Msg<'_, JointState>>,
    ) -> Result<usize, StageError> {
        Ok(1)
    }

    fn process(
        &mut self,
        input: &Msg<'_, GraspHypothesis>,
        state: Option<&Msg<'_, JointState>>,
        out: &mut MsgMut<'_, HandoverPlan>,
    ) -> Result<(), StageError> {
        let planned = self
            .stage
            .plan(input.meta, input.data, state.map(|s| s.data));
        let seq = input.meta.header().seq;
        match &planned.reason {
            None => tracing::debug!(seq, evaluations = planned.evaluations, "plan"),
            Some(why) => tracing::warn!(seq, status = ?planned.status, "no feasible plan: {why}"),
        }
        let header = *out.meta.header();
        *out.meta = HandoverPlanMeta {
            header,
            status: planned.status as u32,
            direction: planned.direction as u32,
            evaluations: planned.evaluations,
            _reserved: 0,
        };
        // The loan has one element; an infeasible plan still carries the inputs it had.
        out.data[0] = planned.body.unwrap_or_default();
        self.last = Some(planned);
        Ok(())
    }

    fn extra_lens(&self) -> Vec<usize> {
        self.last.as_ref().map_or_else(Vec::new, |p| {
            p.commands.iter().map(|c| c.waypoints.len()).collect()
        })
    }

    fn write_extra(
        &mut self,
        i: usize,
        out: &mut MsgMut<'_, ArmCommand>,
    ) -> Result<(), StageError> {
        let Some(step): Option<&ArmStep> = self.last.as_ref().and_then(|p| p.commands.get(i))
        else {
            return Err(StageError::Rejected(format!("no command {i}")));
        };
        let header = *out.meta.header();
        *out.meta = ArmCommandMeta {
            header,
            arm: match step.side {
                Side::Right => ArmId::Right,
                Side::Left => ArmId::Left,
            } as u32,
            step: step.step as u32,
        };
        for (o, w) in out.data.iter_mut().zip(&step.waypoints) {
            *o = JointWaypoint {
                time_s: w.time_s,
                q: w.q,
                qd: w.qd,
                hand_close: w.hand_close,
            };
        }
        Ok(())
    }
}
