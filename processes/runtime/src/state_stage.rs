//! A stage driven by one input stream that also reads the latest message of a state topic (the
//! planner: grasp hypotheses in, the arms' joint state beside them) and may follow its output
//! with messages on a second output (the arm commands of a plan).

use crate::Ipc;
use crate::context::Context;
use crate::ports::{Receiver, Sample, Sender};
use crate::stage::{
    LoopStats, Msg, MsgMut, StageError, attach, finish, new_waitset, settle, stamp,
};
use anyhow::Result;
use iceoryx2::prelude::*;
use shared_types::Topic;
use shared_types::clock::monotonic_ns;
use shared_types::topic::Meta as _;

/// A one-input stage with a state input and optional follow-up messages.
pub trait StateStage {
    type In: Topic;
    /// Read, not consumed: the stage sees the newest message received so far (None before the
    /// first one).
    type State: Topic;
    type Out: Topic;
    /// Follow-up messages on the second output.
    type Extra: Topic;
    fn output_len(
        &self,
        input: &Msg<'_, Self::In>,
        state: Option<&Msg<'_, Self::State>>,
    ) -> Result<usize, StageError>;
    fn process(
        &mut self,
        input: &Msg<'_, Self::In>,
        state: Option<&Msg<'_, Self::State>>,
        out: &mut MsgMut<'_, Self::Out>,
    ) -> Result<(), StageError>;
    /// Element counts of the follow-up messages of the last `process` call (none by default).
    fn extra_lens(&self) -> Vec<usize> {
        Vec::new()
    }
    /// Writes follow-up message `i` (header pre-filled from the main output).
    fn write_extra(
        &mut self,
        _i: usize,
        _out: &mut MsgMut<'_, Self::Extra>,
    ) -> Result<(), StageError> {
        Ok(())
    }
}

/// Runs a [`StateStage`] until SIGINT/SIGTERM: input `inputs[0]`, state `inputs[1]`, output
/// `outputs[0]`, follow-ups on `outputs[1]` (when configured; without it they are not produced).
pub fn run_state_stage<S: StateStage>(ctx: &Context, mut stage: S) -> Result<LoopStats> {
    let rx: Receiver<S::In> = ctx.receiver(ctx.input_name(0)?)?;
    let rx_state: Receiver<S::State> = ctx.receiver(ctx.input_name(1)?)?;
    let tx: Sender<S::Out> = ctx.sender(ctx.output_name(0)?)?;
    let tx_extra: Option<Sender<S::Extra>> = match ctx.process.outputs.get(1) {
        Some(name) => Some(ctx.sender(name)?),
        None => None,
    };
    let components = ctx.components();
    let waitset = new_waitset()?;
    let guard = attach(&waitset, rx.listener())?;
    let guard_state = attach(&waitset, rx_state.listener())?;
    ctx.notify_ready()?;

    let mut state: Option<Sample<S::State>> = None;
    let mut stats = LoopStats::default();
    let mut failure: Option<anyhow::Error> = None;
    let mut step = |id: &WaitSetAttachmentId<Ipc>, stats: &mut LoopStats| -> Result<()> {
        // State first, so an input that arrives with it sees it.
        if id.has_event_from(&guard_state) {
            rx_state.clear_events();
        }
        if let Some(s) = rx_state.next()? {
            state = Some(s);
        }
        if !id.has_event_from(&guard) {
            return Ok(());
        }
        rx.clear_events();
        while let Some(sample) = rx.next()? {
            let seq = sample.user_header().header().seq;
            let st = state.as_ref().map(|s| Msg::<S::State> {
                meta: s.user_header(),
                data: s.payload(),
            });
            let r = call(
                &mut stage,
                &sample,
                st.as_ref(),
                &tx,
                tx_extra.as_ref(),
                &components,
                stats,
            );
            drop(sample);
            rx.ack(seq);
            r?;
        }
        Ok(())
    };
    let on_event = |id: WaitSetAttachmentId<Ipc>| match step(&id, &mut stats) {
        Ok(()) => CallbackProgression::Continue,
        Err(e) => {
            failure = Some(e);
            CallbackProgression::Stop
        }
    };
    let outcome = waitset.wait_and_process(on_event);
    finish(outcome, failure, stats, "state stage loop ended")
}

fn call<S: StateStage>(
    stage: &mut S,
    sample: &Sample<S::In>,
    state: Option<&Msg<'_, S::State>>,
    out: &Sender<S::Out>,
    extra: Option<&Sender<S::Extra>>,
    components: &[shared_types::Component],
    stats: &mut LoopStats,
) -> Result<()> {
    let start = monotonic_ns();
    let input = Msg::<S::In> {
        meta: sample.user_header(),
        data: sample.payload(),
    };
    let before = *input.meta.header();
    let seq = before.seq;
    let Some(len) = settle(stage.output_len(&input, state), seq, stats)? else {
        return Ok(());
    };
    let result = out.publish(len, |meta, data| {
        *meta.header_mut() = before;
        let r = stage.process(
            &input,
            state,
            &mut MsgMut {
                meta: &mut *meta,
                data,
            },
        );
        stamp(
            meta.header_mut(),
            &before,
            components,
            start,
            monotonic_ns(),
        );
        r.map(|()| *meta.header())
    })?;
    let Some(header) = settle(result, seq, stats)? else {
        return Ok(());
    };
    stats.processed += 1;
    let Some(extra) = extra else {
        return Ok(());
    };
    for (i, len) in stage.extra_lens().into_iter().enumerate() {
        let r = extra.publish(len, |meta, data| {
            *meta.header_mut() = header;
            stage.write_extra(
                i,
                &mut MsgMut {
                    meta: &mut *meta,
                    data,
                },
            )
        })?;
        if settle(r, seq, stats)?.is_none() {
            break;
        }
    }
    Ok(())
}
