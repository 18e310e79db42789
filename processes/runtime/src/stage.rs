//! The stage loop: wait on the WaitSet, take the input by its queue policy, call the stage's pure
//! function on shared memory, stamp, publish.

use crate::Ipc;
use crate::context::Context;
use crate::join::SeqJoiner;
use crate::ports::{Receiver, Sample, Sender};
use anyhow::Result;
use iceoryx2::prelude::*;
use shared_types::clock::monotonic_ns;
use shared_types::topic::Meta as _;
use shared_types::{Component, Header, Topic};

/// A received message as a stage sees it.
pub struct Msg<'a, T: Topic> {
    pub meta: &'a T::Meta,
    pub data: &'a [T::Elem],
}

/// The message a stage writes: meta block (header pre-filled from the input) and the loaned slice.
pub struct MsgMut<'a, T: Topic> {
    pub meta: &'a mut T::Meta,
    pub data: &'a mut [T::Elem],
}

/// What can go wrong in a stage call.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// This input cannot be processed (NaN, wrong size, ...): log it, publish nothing, go on.
    #[error("input rejected: {0}")]
    Rejected(String),
    /// The stage cannot continue.
    #[error(transparent)]
    Fatal(#[from] anyhow::Error),
}

/// A one-input stage: a pure function of its input message and its own state.
pub trait Stage {
    type In: Topic;
    type Out: Topic;
    /// Elements of the output for this input (the loan size).
    fn output_len(&self, input: &Msg<'_, Self::In>) -> Result<usize, StageError>;
    /// Computes the output in place.
    fn process(
        &mut self,
        input: &Msg<'_, Self::In>,
        out: &mut MsgMut<'_, Self::Out>,
    ) -> Result<(), StageError>;
}

/// A stage that needs two inputs of the same sequence number.
pub trait JoinStage {
    type A: Topic;
    type B: Topic;
    type Out: Topic;
    fn output_len(&self, a: &Msg<'_, Self::A>, b: &Msg<'_, Self::B>) -> Result<usize, StageError>;
    fn process(
        &mut self,
        a: &Msg<'_, Self::A>,
        b: &Msg<'_, Self::B>,
        out: &mut MsgMut<'_, Self::Out>,
    ) -> Result<(), StageError>;
}

/// Stamps each configured component the stage did not stamp itself during this call with the
/// call's span, merged with what earlier stages recorded for it (acquisition: capture in the
/// source, then stereo matching here, spans from the first start to the last end).
pub(crate) fn stamp(
    header: &mut Header,
    before: &Header,
    components: &[Component],
    start: u64,
    end: u64,
) {
    for &c in components {
        if header.stamp(c) == before.stamp(c) {
            header.set_stamp(c, start, end);
        }
    }
}

/// Keeps the stamps of `other` that `header` lacks (the second input of a join).
pub(crate) fn merge_stamps(header: &mut Header, other: &Header) {
    for c in Component::ALL {
        let s = other.stamp(c);
        if s.is_set() {
            header.set_stamp(c, s.start_ns, s.end_ns);
        }
    }
}

/// Something that can acknowledge a processed sample.
trait Ack {
    fn ack(&self, seq: u64);
}

impl<T: Topic> Ack for Receiver<T> {
    fn ack(&self, seq: u64) {
        Receiver::ack(self, seq)
    }
}

/// Acknowledges on every exit path of a join call.
struct AckOnDrop<'a> {
    seq: u64,
    acks: [&'a dyn Ack; 2],
}

impl Drop for AckOnDrop<'_> {
    fn drop(&mut self) {
        for a in self.acks {
            a.ack(self.seq);
        }
    }
}

/// Counters a stage loop keeps, logged at exit.
#[derive(Debug, Default, Clone, Copy)]
pub struct LoopStats {
    pub processed: u64,
    pub rejected: u64,
}

/// Rejections are counted and logged, fatal errors end the loop.
pub(crate) fn settle<T>(
    r: Result<T, StageError>,
    seq: u64,
    stats: &mut LoopStats,
) -> Result<Option<T>> {
    match r {
        Ok(v) => Ok(Some(v)),
        Err(StageError::Rejected(why)) => {
            stats.rejected += 1;
            tracing::warn!(seq, "rejected: {why}");
            Ok(None)
        }
        Err(StageError::Fatal(e)) => Err(e),
    }
}

fn call_one<S: Stage>(
    stage: &mut S,
    sample: &Sample<S::In>,
    out: &Sender<S::Out>,
    components: &[Component],
    stats: &mut LoopStats,
) -> Result<()> {
    let start = monotonic_ns();
    let input = Msg::<S::In> {
        meta: sample.user_header(),
        data: sample.payload(),
    };
    let seq = input.meta.header().seq;
    let Some(len) = settle(stage.output_len(&input), seq, stats)? else {
        return Ok(());
    };
    let result = out.publish(len, |meta, data| {
        let before = *input.meta.header();
        *meta.header_mut() = before;
        let r = stage.process(
            &input,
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
        r
    })?;
    if settle(result, seq, stats)?.is_some() {
        stats.processed += 1;
    }
    Ok(())
}

/// Ends a loop: the stage's own error first, then the WaitSet's; logs the counters.
pub(crate) fn finish<E: std::fmt::Debug>(
    outcome: Result<iceoryx2::waitset::WaitSetRunResult, E>,
    failure: Option<anyhow::Error>,
    stats: LoopStats,
    what: &str,
) -> Result<LoopStats> {
    if let Some(e) = failure {
        return Err(e);
    }
    let outcome = outcome.map_err(|e| anyhow::anyhow!("WaitSet failed: {e:?}"))?;
    tracing::info!(
        ?outcome,
        processed = stats.processed,
        rejected = stats.rejected,
        "{what}"
    );
    Ok(stats)
}

/// A WaitSet for a stage loop.
pub(crate) fn new_waitset() -> Result<iceoryx2::waitset::WaitSet<Ipc>> {
    WaitSetBuilder::new()
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("cannot create WaitSet: {e:?}"))
}

/// Wakes `waitset` when `listener` (a receiver's "sent" event) fires.
pub(crate) fn attach<'w, 'a>(
    waitset: &'w iceoryx2::waitset::WaitSet<Ipc>,
    listener: &'a iceoryx2::port::listener::Listener<Ipc>,
) -> Result<iceoryx2::waitset::WaitSetGuard<'w, 'a, Ipc>> {
    waitset
        .attach_notification(listener)
        .map_err(|e| anyhow::anyhow!("cannot attach to WaitSet: {e:?}"))
}

/// Runs a one-input stage until SIGINT/SIGTERM: input `inputs[0]`, output `outputs[0]`.
pub fn run_stage<S: Stage>(ctx: &Context, mut stage: S) -> Result<LoopStats> {
    let rx: Receiver<S::In> = ctx.receiver(ctx.input_name(0)?)?;
    let tx: Sender<S::Out> = ctx.sender(ctx.output_name(0)?)?;
    let components = ctx.components();
    let waitset = new_waitset()?;
    let guard = attach(&waitset, rx.listener())?;
    ctx.notify_ready()?;

    let mut stats = LoopStats::default();
    let mut failure: Option<anyhow::Error> = None;
    let on_event = |id: WaitSetAttachmentId<Ipc>| {
        if !id.has_event_from(&guard) {
            return CallbackProgression::Continue;
        }
        rx.clear_events();
        loop {
            let sample = match rx.next() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    failure = Some(e);
                    return CallbackProgression::Stop;
                }
            };
            let seq = sample.user_header().header().seq;
            let r = call_one(&mut stage, &sample, &tx, &components, &mut stats);
            drop(sample);
            rx.ack(seq);
            if let Err(e) = r {
                failure = Some(e);
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    };
    let outcome = waitset.wait_and_process(on_event);
    finish(outcome, failure, stats, "stage loop ended")
}

/// Runs a two-input stage until SIGINT/SIGTERM: inputs `inputs[0]` and `inputs[1]` joined by
/// sequence number (a merge join holding one unmatched sample per input; the rest wait in the
/// subscribers' queues).
pub fn run_join_stage<S: JoinStage>(ctx: &Context, mut stage: S) -> Result<LoopStats> {
    let rx_a: Receiver<S::A> = ctx.receiver(ctx.input_name(0)?)?;
    let rx_b: Receiver<S::B> = ctx.receiver(ctx.input_name(1)?)?;
    let tx: Sender<S::Out> = ctx.sender(ctx.output_name(0)?)?;
    let components = ctx.components();
    let waitset = new_waitset()?;
    let guard_a = attach(&waitset, rx_a.listener())?;
    let guard_b = attach(&waitset, rx_b.listener())?;
    ctx.notify_ready()?;

    let mut joiner: SeqJoiner<Sample<S::A>, Sample<S::B>> = SeqJoiner::new();
    let mut stats = LoopStats::default();
    let mut failure: Option<anyhow::Error> = None;
    let mut handle =
        |(seq, a, b): (u64, Sample<S::A>, Sample<S::B>), stats: &mut LoopStats| -> Result<()> {
            // Held samples are not consumed yet: acknowledge both once the pair is processed.
            let _ack = AckOnDrop {
                seq,
                acks: [&rx_a as &dyn Ack, &rx_b as &dyn Ack],
            };
            let start = monotonic_ns();
            let ma = Msg::<S::A> {
                meta: a.user_header(),
                data: a.payload(),
            };
            let mb = Msg::<S::B> {
                meta: b.user_header(),
                data: b.payload(),
            };
            let seq = ma.meta.header().seq;
            let Some(len) = settle(stage.output_len(&ma, &mb), seq, stats)? else {
                return Ok(());
            };
            let r = tx.publish(len, |meta, data| {
                let mut h = *ma.meta.header();
                merge_stamps(&mut h, mb.meta.header());
                *meta.header_mut() = h;
                let r = stage.process(
                    &ma,
                    &mb,
                    &mut MsgMut {
                        meta: &mut *meta,
                        data,
                    },
                );
                stamp(meta.header_mut(), &h, &components, start, monotonic_ns());
                r
            })?;
            if settle(r, seq, stats)?.is_some() {
                stats.processed += 1;
            }
            Ok(())
        };
    let on_event = |id: WaitSetAttachmentId<Ipc>| {
        let mut step = || -> Result<()> {
            if id.has_event_from(&guard_a) {
                rx_a.clear_events();
            }
            if id.has_event_from(&guard_b) {
                rx_b.clear_events();
            }
            // Read a stream only while its head is empty, whichever stream woke us.
            loop {
                let mut got = false;
                if joiner.wants_a()
                    && let Some(s) = rx_a.next()?
                {
                    joiner.put_a(s.user_header().header().seq, s);
                    got = true;
                }
                if joiner.wants_b()
                    && let Some(s) = rx_b.next()?
                {
                    joiner.put_b(s.user_header().header().seq, s);
                    got = true;
                }
                match joiner.take_match() {
                    Some(pair) => handle(pair, &mut stats)?,
                    None if !got => return Ok(()),
                    None => {}
                }
            }
        };
        match step() {
            Ok(()) => CallbackProgression::Continue,
            Err(e) => {
                failure = Some(e);
                CallbackProgression::Stop
            }
        }
    };
    let outcome = waitset.wait_and_process(on_event);
    finish(outcome, failure, stats, "join stage loop ended")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamping_keeps_what_the_stage_set_and_extends_the_rest() {
        let mut before = Header::new(1, 10);
        before.set_stamp(Component::Acquisition, 10, 12);
        let mut h = before;
        // The stage stamped denoising itself during the call.
        h.set_stamp(Component::Denoising, 20, 30);
        stamp(
            &mut h,
            &before,
            &[
                Component::Acquisition,
                Component::Denoising,
                Component::PixelSelection,
            ],
            15,
            50,
        );
        assert_eq!(
            h.stamp(Component::Denoising),
            shared_types::Stamp {
                start_ns: 20,
                end_ns: 30
            }
        );
        assert_eq!(
            h.stamp(Component::PixelSelection),
            shared_types::Stamp {
                start_ns: 15,
                end_ns: 50
            }
        );
        // Acquisition began in the source: capture to the end of this call.
        assert_eq!(
            h.stamp(Component::Acquisition),
            shared_types::Stamp {
                start_ns: 10,
                end_ns: 50
            }
        );
        // A join keeps the stamps only its second input carries.
        let mut other = Header::new(1, 10);
        other.set_stamp(Component::Classification, 11, 14);
        merge_stamps(&mut h, &other);
        assert_eq!(
            h.stamp(Component::Classification),
            shared_types::Stamp {
                start_ns: 11,
                end_ns: 14
            }
        );
    }
}
