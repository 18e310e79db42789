//! The one stage loop: open the ports the config maps, block on a WaitSet (no polling, no
//! sleeps), take each complete input by its queue policy, run the stage on shared memory,
//! publish what it wrote, acknowledge; until SIGINT/SIGTERM.

use crate::context::Context;
use crate::error::RunError;
use crate::inputs::Input;
use crate::outputs::{Output, StepOutputs};
use crate::stage::{Fault, InputOf, LoopStats, Stage, StageFault, StepContext};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use shared_types::Component;
use shared_types::clock::monotonic_ns;

/// Runs `stage` until SIGINT/SIGTERM or a stage fault; logs and returns the counters.
pub fn run<S: Stage>(ctx: &Context, mut stage: S) -> Result<LoopStats, RunError> {
    let (inputs, outputs) = ctx.port_services(S::INPUTS, S::OUTPUTS)?;
    let rx = S::Input::open(ctx, &inputs)?;
    let tx = S::Output::open(ctx, &outputs)?;
    let components = ctx.components().to_vec();
    let waitset = WaitSetBuilder::new()
        .create::<crate::Ipc>()
        .map_err(RunError::WaitSetCreate)?;
    let listeners = S::Input::listeners(&rx);
    let _guards = listeners
        .iter()
        .map(|l| waitset.attach_notification(*l))
        .collect::<Result<Vec<_>, _>>()
        .map_err(RunError::WaitSetAttach)?;
    ctx.notify_ready()?;

    let mut stats = LoopStats::default();
    let mut failure: Option<RunError> = None;
    let on_event = |_: WaitSetAttachmentId<crate::Ipc>| {
        S::Input::clear_events(&rx);
        loop {
            let taken = S::Input::next(&rx, |input| {
                step(&mut stage, input, &tx, &components, &mut stats)
            });
            let e = match taken {
                Ok(None) => return CallbackProgression::Continue,
                Ok(Some(Ok(()))) => continue,
                Ok(Some(Err(e))) => e,
                Err(e) => e.into(),
            };
            failure = Some(e);
            return CallbackProgression::Stop;
        }
    };
    let outcome = waitset.wait_and_process(on_event);
    finish(outcome, failure, stats)
}

/// One input through the stage: writers pre-filled from the input, the stage's verdict settled.
fn step<S: Stage>(
    stage: &mut S,
    input: InputOf<'_, S::Input>,
    tx: &<S::Output as Output>::Ports,
    components: &[Component],
    stats: &mut LoopStats,
) -> Result<(), RunError> {
    let start_ns = monotonic_ns();
    let header = S::Input::header(&input);
    let ctx = StepContext {
        seq: header.seq,
        start_ns,
    };
    let shared = StepOutputs::new(header, components, start_ns);
    let mut writers = S::Output::ipc(tx, &shared);
    let result = stage.process(&ctx, input, &mut writers);
    drop(writers);
    if let Some(e) = shared.failure.into_inner() {
        return Err(e.into());
    }
    settle(result, ctx.seq, stats)
}

/// Input faults are counted and logged; stage faults end the loop.
pub(crate) fn settle<E: StageFault>(
    result: Result<(), E>,
    seq: u64,
    stats: &mut LoopStats,
) -> Result<(), RunError> {
    match result {
        Ok(()) => {
            stats.processed += 1;
            Ok(())
        }
        Err(e) if e.fault() == Fault::Input => {
            stats.rejected += 1;
            tracing::warn!(seq, "rejected: {}", crate::error_chain(&e));
            Ok(())
        }
        Err(e) => Err(RunError::Stage(Box::new(e))),
    }
}

/// Ends the loop: the stage's own error first, then the WaitSet's; logs the counters.
fn finish(
    outcome: Result<WaitSetRunResult, iceoryx2::waitset::WaitSetRunError>,
    failure: Option<RunError>,
    stats: LoopStats,
) -> Result<LoopStats, RunError> {
    if let Some(e) = failure {
        return Err(e);
    }
    let outcome = outcome.map_err(RunError::WaitSetRun)?;
    tracing::info!(
        ?outcome,
        processed = stats.processed,
        rejected = stats.rejected,
        "stage loop ended"
    );
    Ok(stats)
}
