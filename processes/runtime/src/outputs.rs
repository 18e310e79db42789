//! Output shapes: one [`Out`] port or a tuple of them. In each step a stage gets one [`Writer`]
//! per port and publishes zero or more messages with it, each loaned once the stage knows its
//! length; the writer pre-fills the header from the input and stamps the paper components.

use crate::context::Context;
use crate::error::{PortOpenError, PublishError};
use crate::inputs::OwnedMsg;
use crate::ports::Sender;
use crate::stage::{MsgMut, stamp};
use shared_types::clock::monotonic_ns;
use shared_types::topic::Meta as _;
use shared_types::{Component, Header, Pod, Topic};
use std::cell::RefCell;
use std::marker::PhantomData;

/// What every writer of one step shares.
pub struct StepOutputs<'a> {
    /// The header each output starts from (the input's).
    pub(crate) header: Header,
    /// The components this process stamps.
    pub(crate) components: &'a [Component],
    /// When the step began.
    pub(crate) start_ns: u64,
    /// The first publish failure of the step: the loop ends with it after the step.
    pub(crate) failure: RefCell<Option<PublishError>>,
}

impl<'a> StepOutputs<'a> {
    pub(crate) fn new(header: Header, components: &'a [Component], start_ns: u64) -> Self {
        StepOutputs {
            header,
            components,
            start_ns,
            failure: RefCell::new(None),
        }
    }
}

enum Target<'a, T: Topic> {
    Ipc(&'a Sender<T>),
    Memory(&'a mut Vec<OwnedMsg<T>>),
    /// An optional port the config does not map.
    Unmapped,
}

/// Publishes the messages of one output port during one step.
pub struct Writer<'a, T: Topic> {
    target: Target<'a, T>,
    step: &'a StepOutputs<'a>,
}

impl<T: Topic> Writer<'_, T> {
    /// Whether the port is mapped to a service (an optional output may not be).
    pub fn is_mapped(&self) -> bool {
        !matches!(self.target, Target::Unmapped)
    }

    /// The most elements a message of this port may carry (the service's `max_elements`;
    /// unbounded in memory, 0 when unmapped).
    pub fn max_elements(&self) -> usize {
        match &self.target {
            Target::Ipc(tx) => tx.max_elements(),
            Target::Memory(_) => usize::MAX,
            Target::Unmapped => 0,
        }
    }

    /// Loans a message of `len` elements, lets `fill` write its meta block (header pre-filled
    /// from the input; keep it) and elements, stamps and sends it. Returns whether it was sent:
    /// not when the port is unmapped, or when publishing failed (the loop then ends after this
    /// step with that error).
    pub fn publish(&mut self, len: usize, fill: impl FnOnce(MsgMut<'_, T>)) -> bool {
        let sent = self.try_publish(len, |m| {
            fill(m);
            Ok::<(), std::convert::Infallible>(())
        });
        matches!(sent, Ok(Some(())))
    }

    /// [`Writer::publish`] with a `fill` that can fail: its error drops the loan unsent and is
    /// returned. `Ok(None)`: nothing was sent (see [`Writer::publish`]).
    pub fn try_publish<R, E>(
        &mut self,
        len: usize,
        fill: impl FnOnce(MsgMut<'_, T>) -> Result<R, E>,
    ) -> Result<Option<R>, E> {
        let step = self.step;
        let write = |meta: &mut T::Meta, data: &mut [T::Elem]| {
            let before = step.header;
            *meta.header_mut() = before;
            let r = fill(MsgMut {
                meta: &mut *meta,
                data,
            });
            stamp(
                meta.header_mut(),
                &before,
                step.components,
                step.start_ns,
                monotonic_ns(),
            );
            r
        };
        match &mut self.target {
            Target::Unmapped => Ok(None),
            Target::Ipc(tx) => match tx.publish(len, write) {
                Ok(r) => r.map(Some),
                Err(e) => {
                    step.failure.borrow_mut().get_or_insert(e);
                    Ok(None)
                }
            },
            Target::Memory(sink) => {
                let mut meta = T::Meta::default();
                let mut data = vec![zeroed::<T::Elem>(); len];
                let r = write(&mut meta, &mut data)?;
                meta.header_mut().publish_ns = monotonic_ns();
                sink.push(OwnedMsg { meta, data });
                Ok(Some(r))
            }
        }
    }
}

fn zeroed<E: Pod>() -> E {
    // SAFETY: `Pod` types are valid for every bit pattern, zero included.
    unsafe { std::mem::zeroed() }
}

/// An output shape: the ports a stage publishes on.
pub trait Output: 'static {
    /// The writers of one step.
    type Writers<'a>;
    /// The open senders (`None` for an unmapped optional port).
    type Ports;
    /// What the harness collects in one step: the messages of each port.
    type Collected: Default;
    /// Number of ports (the length of the stage's `OUTPUTS`).
    const PORTS: usize;

    /// Opens the senders on `services` (config names in port order, `None` when unmapped).
    fn open(ctx: &Context, services: &[Option<String>]) -> Result<Self::Ports, PortOpenError>;
    /// Writers publishing in shared memory.
    fn ipc<'a>(ports: &'a Self::Ports, step: &'a StepOutputs<'a>) -> Self::Writers<'a>;
    /// Writers collecting in memory.
    fn memory<'a>(sinks: &'a mut Self::Collected, step: &'a StepOutputs<'a>) -> Self::Writers<'a>;
}

/// One output port of messages `T`.
pub struct Out<T>(PhantomData<T>);

fn open_one<T: Topic>(
    ctx: &Context,
    service: &Option<String>,
) -> Result<Option<Sender<T>>, PortOpenError> {
    service.as_deref().map(|s| ctx.sender(s)).transpose()
}

fn ipc_writer<'a, T: Topic>(tx: &'a Option<Sender<T>>, step: &'a StepOutputs<'a>) -> Writer<'a, T> {
    Writer {
        target: tx.as_ref().map_or(Target::Unmapped, Target::Ipc),
        step,
    }
}

fn memory_writer<'a, T: Topic>(
    sink: &'a mut Vec<OwnedMsg<T>>,
    step: &'a StepOutputs<'a>,
) -> Writer<'a, T> {
    Writer {
        target: Target::Memory(sink),
        step,
    }
}

impl<T: Topic> Output for Out<T> {
    type Writers<'a> = Writer<'a, T>;
    type Ports = Option<Sender<T>>;
    type Collected = Vec<OwnedMsg<T>>;
    const PORTS: usize = 1;

    fn open(ctx: &Context, services: &[Option<String>]) -> Result<Self::Ports, PortOpenError> {
        open_one(ctx, &services[0])
    }

    fn ipc<'a>(tx: &'a Self::Ports, step: &'a StepOutputs<'a>) -> Writer<'a, T> {
        ipc_writer(tx, step)
    }

    fn memory<'a>(sink: &'a mut Self::Collected, step: &'a StepOutputs<'a>) -> Writer<'a, T> {
        memory_writer(sink, step)
    }
}

impl<A: Topic, B: Topic> Output for (Out<A>, Out<B>) {
    type Writers<'a> = (Writer<'a, A>, Writer<'a, B>);
    type Ports = (Option<Sender<A>>, Option<Sender<B>>);
    type Collected = (Vec<OwnedMsg<A>>, Vec<OwnedMsg<B>>);
    const PORTS: usize = 2;

    fn open(ctx: &Context, services: &[Option<String>]) -> Result<Self::Ports, PortOpenError> {
        Ok((open_one(ctx, &services[0])?, open_one(ctx, &services[1])?))
    }

    fn ipc<'a>((a, b): &'a Self::Ports, step: &'a StepOutputs<'a>) -> Self::Writers<'a> {
        (ipc_writer(a, step), ipc_writer(b, step))
    }

    fn memory<'a>((a, b): &'a mut Self::Collected, step: &'a StepOutputs<'a>) -> Self::Writers<'a> {
        (memory_writer(a, step), memory_writer(b, step))
    }
}
