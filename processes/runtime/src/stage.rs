//! The one stage trait: `process(ctx, input, output)`.
//!
//! A stage declares the shape of its input ([`In`] one port, [`Join`] two ports paired by
//! sequence number, [`WithState`] one port beside the latest sample of a state port), the shape
//! of its output ([`Out`] or a tuple of them), and names its ports; `pipeline.toml` maps each
//! port name to a service (`inputs = { frame = "stereo_frame" }`). The runtime's one loop
//! ([`crate::run()`]) or the in-memory [`crate::harness`] moves the messages.
//!
//! [`In`]: crate::inputs::In
//! [`Join`]: crate::inputs::Join
//! [`WithState`]: crate::inputs::WithState
//! [`Out`]: crate::outputs::Out

use crate::inputs::Input;
use crate::outputs::Output;
use shared_types::{Component, Header, Topic};

/// A received message as a stage sees it: meta block and elements, still in shared memory.
pub struct Msg<'a, T: Topic> {
    /// The meta block (it starts with the [`Header`]).
    pub meta: &'a T::Meta,
    /// The elements.
    pub data: &'a [T::Elem],
}

impl<T: Topic> Clone for Msg<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T: Topic> Copy for Msg<'_, T> {}

/// A message being written: the meta block (its header pre-filled from the input) and the
/// loaned elements.
pub struct MsgMut<'a, T: Topic> {
    /// The meta block; keep its header (see [`shared_types::topic::Meta::header`]).
    pub meta: &'a mut T::Meta,
    /// The loaned elements, uninitialised memory of a `Pod` type: write every one.
    pub data: &'a mut [T::Elem],
}

/// A named port of a stage, mapped to a service in `pipeline.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Port {
    /// The key in the process's `inputs` or `outputs` table.
    pub name: &'static str,
    /// Whether the config must map it (an optional output that is not mapped publishes nothing).
    pub required: bool,
}

impl Port {
    /// A port the config must map.
    pub const fn new(name: &'static str) -> Port {
        Port {
            name,
            required: true,
        }
    }

    /// An output the config may leave out.
    pub const fn optional(name: &'static str) -> Port {
        Port {
            name,
            required: false,
        }
    }
}

/// Whose fault a stage error is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// This input cannot be processed (NaN, wrong size, ...): log it, publish nothing, go on.
    Input,
    /// The stage cannot continue (a bug or a broken resource): the loop ends with the error and
    /// the process exits non-zero, so the launcher restarts it.
    Stage,
}

/// A stage's error type tells the runtime whose fault it is.
pub trait StageFault: std::error::Error + Send + Sync + 'static {
    /// [`Fault::Input`] to reject the message and keep running, [`Fault::Stage`] to stop.
    fn fault(&self) -> Fault;
}

/// A stage that cannot fail.
impl StageFault for std::convert::Infallible {
    fn fault(&self) -> Fault {
        match *self {}
    }
}

/// What the runtime tells a stage about the step it runs.
#[derive(Debug, Clone, Copy)]
pub struct StepContext {
    /// Sequence number of the input (the frame's, set by the source).
    pub seq: u64,
    /// `CLOCK_MONOTONIC` ns at which the runtime took the input.
    pub start_ns: u64,
}

/// The input messages a stage of input shape `I` receives in one step.
pub type InputOf<'a, I> = <I as Input>::Msg<'a>;
/// The output writers a stage of output shape `O` publishes with in one step.
pub type OutputOf<'a, O> = <O as Output>::Writers<'a>;

/// A pipeline stage: a function of its input messages (and its own state) that publishes zero
/// or more messages on each of its outputs.
pub trait Stage {
    /// [`crate::inputs::In`], [`crate::inputs::Join`] or [`crate::inputs::WithState`].
    type Input: Input;
    /// [`crate::outputs::Out`] or a tuple of them.
    type Output: Output;
    /// The stage's error; [`StageFault::fault`] decides between reject and stop.
    type Error: StageFault;
    /// Input port names, in the order of the input shape's messages.
    const INPUTS: &'static [Port];
    /// Output port names, in the order of the output shape's writers.
    const OUTPUTS: &'static [Port];

    /// Processes one input. Publish with the writers (each loans its message once the stage
    /// knows the length); what is not published is not sent.
    fn process(
        &mut self,
        ctx: &StepContext,
        input: InputOf<'_, Self::Input>,
        output: &mut OutputOf<'_, Self::Output>,
    ) -> Result<(), Self::Error>;
}

/// Counters a stage loop keeps, logged at exit.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct LoopStats {
    /// Inputs processed without error.
    pub processed: u64,
    /// Inputs rejected as the input's fault.
    pub rejected: u64,
}

/// Stamps each configured component the stage did not stamp itself during this step with the
/// step's span, merged with what earlier stages recorded for it (acquisition: capture in the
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
    // Inputs that crossed the same bridge hop (a frame and its cloud) share its slot.
    for (mine, theirs) in header.links.iter_mut().zip(other.links) {
        if !theirs.is_set() {
            continue;
        }
        if mine.is_set() {
            mine.start_ns = mine.start_ns.min(theirs.start_ns);
            mine.end_ns = mine.end_ns.max(theirs.end_ns);
        } else {
            *mine = theirs;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::Stamp;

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
        let span = |start_ns, end_ns| Stamp { start_ns, end_ns };
        assert_eq!(h.stamp(Component::Denoising), span(20, 30));
        assert_eq!(h.stamp(Component::PixelSelection), span(15, 50));
        // Acquisition began in the source: capture to the end of this call.
        assert_eq!(h.stamp(Component::Acquisition), span(10, 50));
        // A join keeps the stamps only its second input carries.
        let mut other = Header::new(1, 10);
        other.set_stamp(Component::Classification, 11, 14);
        merge_stamps(&mut h, &other);
        assert_eq!(h.stamp(Component::Classification), span(11, 14));
    }
}
