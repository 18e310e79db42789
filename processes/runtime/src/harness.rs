//! Runs any stage on in-memory messages, without shared memory: what a stage's unit tests use to
//! check the messages it publishes (meta blocks, element encodings, stamps).
//!
//! ```
//! use runtime::harness::Harness;
//! # use runtime::{In, Out, Port, Stage, StageFault, Fault, StepContext, Msg, Writer};
//! # use shared_types::{JointState, JointStateMeta};
//! # #[derive(Debug, thiserror::Error)] #[error("never")] struct Never;
//! # impl StageFault for Never { fn fault(&self) -> Fault { Fault::Input } }
//! # struct Echo;
//! # impl Stage for Echo {
//! #     type Input = In<JointState>; type Output = Out<JointState>; type Error = Never;
//! #     const INPUTS: &'static [Port] = &[Port::new("in")];
//! #     const OUTPUTS: &'static [Port] = &[Port::new("out")];
//! #     fn process(&mut self, _: &StepContext, input: Msg<'_, JointState>,
//! #                out: &mut Writer<'_, JointState>) -> Result<(), Never> {
//! #         out.publish(input.data.len(), |m| m.data.copy_from_slice(input.data));
//! #         Ok(())
//! #     }
//! # }
//! let mut h = Harness::new(Echo);
//! let input = runtime::OwnedMsg::new(JointStateMeta::default(), vec![Default::default(); 2]);
//! let out = h.step(&input).unwrap();
//! assert_eq!(out.len(), 1);
//! assert_eq!(out[0].data.len(), 2);
//! ```

use crate::inputs::Input;
use crate::outputs::{Output, StepOutputs};
use crate::stage::{Fault, LoopStats, Stage, StageFault, StepContext};
use shared_types::Component;
use shared_types::clock::monotonic_ns;

/// A stage with in-memory inputs and outputs.
pub struct Harness<S: Stage> {
    stage: S,
    components: Vec<Component>,
    stats: LoopStats,
}

impl<S: Stage> Harness<S> {
    /// Wraps `stage`; no components are stamped unless [`Harness::stamping`] names some.
    pub fn new(stage: S) -> Self {
        Harness {
            stage,
            components: Vec::new(),
            stats: LoopStats::default(),
        }
    }

    /// Stamps `components` around each step, as the process's `components` key would.
    pub fn stamping(mut self, components: &[Component]) -> Self {
        self.components = components.to_vec();
        self
    }

    /// Runs one step on `input`; returns what the stage published on each port, or its error.
    pub fn step(
        &mut self,
        input: &<S::Input as Input>::Owned,
    ) -> Result<<S::Output as Output>::Collected, S::Error> {
        let msg = S::Input::borrow(input);
        let start_ns = monotonic_ns();
        let header = S::Input::header(&msg);
        let ctx = StepContext {
            seq: header.seq,
            start_ns,
        };
        let shared = StepOutputs::new(header, &self.components, start_ns);
        let mut collected = <S::Output as Output>::Collected::default();
        let result = {
            let mut writers = S::Output::memory(&mut collected, &shared);
            self.stage.process(&ctx, msg, &mut writers)
        };
        match result {
            Ok(()) => {
                self.stats.processed += 1;
                Ok(collected)
            }
            Err(e) => {
                if e.fault() == Fault::Input {
                    self.stats.rejected += 1;
                }
                Err(e)
            }
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> LoopStats {
        self.stats
    }

    /// The stage.
    pub fn stage(&self) -> &S {
        &self.stage
    }

    /// The stage, mutably.
    pub fn stage_mut(&mut self) -> &mut S {
        &mut self.stage
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inputs::{In, Join, OwnedMsg, WithState};
    use crate::outputs::{Out, Writer};
    use crate::stage::{Msg, Port};
    use shared_types::{Header, JointState, JointStateMeta, Stamp};

    #[derive(Debug, thiserror::Error)]
    #[error("odd sequence number")]
    struct Odd;

    impl StageFault for Odd {
        fn fault(&self) -> Fault {
            Fault::Input
        }
    }

    fn state(seq: u64, arms: usize) -> OwnedMsg<JointState> {
        OwnedMsg::new(
            JointStateMeta {
                header: Header::new(seq, 10 * seq),
                ..Default::default()
            },
            vec![Default::default(); arms],
        )
    }

    /// Publishes one message per element of its input (zero or many), rejects odd seqs.
    struct Fan;

    impl Stage for Fan {
        type Input = In<JointState>;
        type Output = (Out<JointState>, Out<JointState>);
        type Error = Odd;
        const INPUTS: &'static [Port] = &[Port::new("in")];
        const OUTPUTS: &'static [Port] = &[Port::new("each"), Port::optional("count")];

        fn process(
            &mut self,
            ctx: &StepContext,
            input: Msg<'_, JointState>,
            (each, count): &mut (Writer<'_, JointState>, Writer<'_, JointState>),
        ) -> Result<(), Odd> {
            if ctx.seq % 2 == 1 {
                return Err(Odd);
            }
            for s in input.data {
                each.publish(1, |m| m.data[0] = *s);
            }
            count.publish(0, |_| {});
            Ok(())
        }
    }

    #[test]
    fn a_stage_publishes_zero_or_many_messages_per_port() {
        let mut h = Harness::new(Fan).stamping(&[Component::Denoising]);
        let (each, count) = h.step(&state(2, 3)).unwrap();
        assert_eq!((each.len(), count.len()), (3, 1));
        for m in &each {
            assert_eq!(m.meta.header.seq, 2);
            assert!(m.meta.header.stamp(Component::Denoising).is_set());
            assert!(m.meta.header.publish_ns > 0);
        }
        let (each, _) = h.step(&state(4, 0)).unwrap();
        assert!(each.is_empty());
        assert!(matches!(h.step(&state(5, 1)), Err(Odd)));
        assert_eq!(h.stats().processed, 2);
        assert_eq!(h.stats().rejected, 1);
    }

    /// Echoes the first input with the second's element count.
    struct Pair;

    impl Stage for Pair {
        type Input = Join<JointState, JointState>;
        type Output = Out<JointState>;
        type Error = std::convert::Infallible;
        const INPUTS: &'static [Port] = &[Port::new("a"), Port::new("b")];
        const OUTPUTS: &'static [Port] = &[Port::new("out")];

        fn process(
            &mut self,
            _ctx: &StepContext,
            (a, b): (Msg<'_, JointState>, Msg<'_, JointState>),
            out: &mut Writer<'_, JointState>,
        ) -> Result<(), Self::Error> {
            out.publish(a.data.len() + b.data.len(), |_| {});
            Ok(())
        }
    }

    #[test]
    fn a_join_starts_from_both_inputs_stamps() {
        let mut a = state(3, 1);
        a.meta.header.set_stamp(Component::Acquisition, 1, 2);
        let mut b = state(3, 2);
        b.meta.header.set_stamp(Component::Denoising, 3, 4);
        let out = Harness::new(Pair).step(&(a, b)).unwrap();
        let h = out[0].meta.header;
        assert_eq!(out[0].data.len(), 3);
        assert_eq!(
            h.stamp(Component::Acquisition),
            Stamp {
                start_ns: 1,
                end_ns: 2
            }
        );
        assert_eq!(
            h.stamp(Component::Denoising),
            Stamp {
                start_ns: 3,
                end_ns: 4
            }
        );
    }

    /// Publishes how many arms the latest state has (0 before the first).
    struct Latest;

    impl Stage for Latest {
        type Input = WithState<JointState, JointState>;
        type Output = Out<JointState>;
        type Error = std::convert::Infallible;
        const INPUTS: &'static [Port] = &[Port::new("in"), Port::new("state")];
        const OUTPUTS: &'static [Port] = &[Port::new("out")];

        fn process(
            &mut self,
            _ctx: &StepContext,
            (_, state): (Msg<'_, JointState>, Option<Msg<'_, JointState>>),
            out: &mut Writer<'_, JointState>,
        ) -> Result<(), Self::Error> {
            out.publish(state.map_or(0, |s| s.data.len()), |_| {});
            Ok(())
        }
    }

    #[test]
    fn a_state_input_may_be_absent() {
        let mut h = Harness::new(Latest);
        assert_eq!(h.step(&(state(1, 0), None)).unwrap()[0].data.len(), 0);
        let out = h.step(&(state(2, 0), Some(state(1, 2)))).unwrap();
        assert_eq!(out[0].data.len(), 2);
        assert_eq!(
            out[0].meta.header.seq, 2,
            "the header is the driving input's"
        );
    }
}
