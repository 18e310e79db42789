//! The three input shapes a stage can have, each with its shared-memory side (receivers, taken
//! by queue policy, acknowledged once processed) and its in-memory side (for the harness).

use crate::Ipc;
use crate::context::Context;
use crate::error::{PortOpenError, ReceiveFailed};
use crate::join::SeqJoiner;
use crate::ports::{Receiver, Sample};
use crate::stage::{Msg, merge_stamps};
use iceoryx2::port::listener::Listener;
use shared_types::topic::Meta as _;
use shared_types::{Header, Topic};
use std::cell::RefCell;
use std::marker::PhantomData;

/// A message owned in memory: what the harness feeds a stage and collects from it.
pub struct OwnedMsg<T: Topic> {
    /// The meta block.
    pub meta: T::Meta,
    /// The elements.
    pub data: Vec<T::Elem>,
}

impl<T: Topic> Clone for OwnedMsg<T> {
    fn clone(&self) -> Self {
        OwnedMsg {
            meta: self.meta,
            data: self.data.clone(),
        }
    }
}

impl<T: Topic> std::fmt::Debug for OwnedMsg<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OwnedMsg")
            .field("meta", &self.meta)
            .field("elements", &self.data.len())
            .finish()
    }
}

impl<T: Topic> OwnedMsg<T> {
    /// A message of `meta` and `data`.
    pub fn new(meta: T::Meta, data: Vec<T::Elem>) -> Self {
        OwnedMsg { meta, data }
    }

    /// Borrowed as a stage sees a received message.
    pub fn msg(&self) -> Msg<'_, T> {
        Msg {
            meta: &self.meta,
            data: &self.data,
        }
    }
}

/// An input shape: what a stage receives in one step and how the runtime gets it.
pub trait Input: 'static {
    /// The messages of one step, as the stage sees them.
    type Msg<'a>;
    /// The same, owned (the harness's input).
    type Owned;
    /// The open receivers and whatever they hold between steps.
    type Ports;
    /// Number of ports (the length of the stage's `INPUTS`).
    const PORTS: usize;

    /// Opens the receivers on `services` (config names, in port order).
    fn open(ctx: &Context, services: &[String]) -> Result<Self::Ports, PortOpenError>;
    /// The listeners whose events wake the loop.
    fn listeners(ports: &Self::Ports) -> Vec<&Listener<Ipc>>;
    /// Clears the pending wake-ups (once per wake, before taking inputs).
    fn clear_events(ports: &Self::Ports);
    /// Takes the next complete input, if any, and runs `f` on it; the input is acknowledged to
    /// its publishers afterwards. `Ok(None)`: nothing is ready.
    fn next<R>(
        ports: &Self::Ports,
        f: impl FnOnce(Self::Msg<'_>) -> R,
    ) -> Result<Option<R>, ReceiveFailed>;
    /// Borrows an owned input.
    fn borrow(owned: &Self::Owned) -> Self::Msg<'_>;
    /// The header the outputs of this input start from (a join merges both inputs' stamps).
    fn header(msg: &Self::Msg<'_>) -> Header;
}

fn msg_of<T: Topic>(s: &Sample<T>) -> Msg<'_, T> {
    Msg {
        meta: s.user_header(),
        data: s.payload(),
    }
}

/// One input port.
pub struct In<T>(PhantomData<T>);

impl<T: Topic> Input for In<T> {
    type Msg<'a> = Msg<'a, T>;
    type Owned = OwnedMsg<T>;
    type Ports = Receiver<T>;
    const PORTS: usize = 1;

    fn open(ctx: &Context, services: &[String]) -> Result<Self::Ports, PortOpenError> {
        ctx.receiver(&services[0])
    }

    fn listeners(rx: &Self::Ports) -> Vec<&Listener<Ipc>> {
        vec![rx.listener()]
    }

    fn clear_events(rx: &Self::Ports) {
        rx.clear_events();
    }

    fn next<R>(
        rx: &Self::Ports,
        f: impl FnOnce(Msg<'_, T>) -> R,
    ) -> Result<Option<R>, ReceiveFailed> {
        let Some(sample) = rx.next()? else {
            return Ok(None);
        };
        let seq = sample.user_header().header().seq;
        let r = f(msg_of(&sample));
        drop(sample);
        rx.ack(seq);
        Ok(Some(r))
    }

    fn borrow(owned: &OwnedMsg<T>) -> Msg<'_, T> {
        owned.msg()
    }

    fn header(msg: &Msg<'_, T>) -> Header {
        *msg.meta.header()
    }
}

/// Two input ports paired by sequence number: a merge join holding one unmatched sample per
/// port; the rest wait in the subscribers' queues, so a fast port never evicts a partner the
/// slow port has yet to deliver.
pub struct Join<A, B>(PhantomData<(A, B)>);

/// The receivers of a [`Join`] and the heads it holds.
pub struct JoinPorts<A: Topic, B: Topic> {
    a: Receiver<A>,
    b: Receiver<B>,
    joiner: RefCell<SeqJoiner<Sample<A>, Sample<B>>>,
}

impl<A: Topic, B: Topic> Input for Join<A, B> {
    type Msg<'a> = (Msg<'a, A>, Msg<'a, B>);
    type Owned = (OwnedMsg<A>, OwnedMsg<B>);
    type Ports = JoinPorts<A, B>;
    const PORTS: usize = 2;

    fn open(ctx: &Context, services: &[String]) -> Result<Self::Ports, PortOpenError> {
        Ok(JoinPorts {
            a: ctx.receiver(&services[0])?,
            b: ctx.receiver(&services[1])?,
            joiner: RefCell::new(SeqJoiner::new()),
        })
    }

    fn listeners(p: &Self::Ports) -> Vec<&Listener<Ipc>> {
        vec![p.a.listener(), p.b.listener()]
    }

    fn clear_events(p: &Self::Ports) {
        p.a.clear_events();
        p.b.clear_events();
    }

    fn next<R>(
        p: &Self::Ports,
        f: impl FnOnce(Self::Msg<'_>) -> R,
    ) -> Result<Option<R>, ReceiveFailed> {
        let mut joiner = p.joiner.borrow_mut();
        // Read a port only while its head is empty, whichever port woke us.
        loop {
            let mut got = false;
            if joiner.wants_a()
                && let Some(s) = p.a.next()?
            {
                joiner.put_a(s.user_header().header().seq, s);
                got = true;
            }
            if joiner.wants_b()
                && let Some(s) = p.b.next()?
            {
                joiner.put_b(s.user_header().header().seq, s);
                got = true;
            }
            match joiner.take_match() {
                Some((seq, a, b)) => {
                    drop(joiner);
                    let r = f((msg_of(&a), msg_of(&b)));
                    drop((a, b));
                    // Held samples were not consumed until now: acknowledge both.
                    p.a.ack(seq);
                    p.b.ack(seq);
                    return Ok(Some(r));
                }
                None if !got => return Ok(None),
                None => {}
            }
        }
    }

    fn borrow((a, b): &Self::Owned) -> Self::Msg<'_> {
        (a.msg(), b.msg())
    }

    fn header((a, b): &Self::Msg<'_>) -> Header {
        let mut h = *a.meta.header();
        merge_stamps(&mut h, b.meta.header());
        h
    }
}

/// One input port beside the latest sample of a state port (the planner: grasp hypotheses in,
/// the arms' joint state beside them). The state is read, not consumed; `None` before its first
/// sample.
pub struct WithState<T, S>(PhantomData<(T, S)>);

/// The receivers of a [`WithState`] and the state sample it holds.
pub struct WithStatePorts<T: Topic, S: Topic> {
    input: Receiver<T>,
    state_rx: Receiver<S>,
    state: RefCell<Option<Sample<S>>>,
}

impl<T: Topic, S: Topic> Input for WithState<T, S> {
    type Msg<'a> = (Msg<'a, T>, Option<Msg<'a, S>>);
    type Owned = (OwnedMsg<T>, Option<OwnedMsg<S>>);
    type Ports = WithStatePorts<T, S>;
    const PORTS: usize = 2;

    fn open(ctx: &Context, services: &[String]) -> Result<Self::Ports, PortOpenError> {
        Ok(WithStatePorts {
            input: ctx.receiver(&services[0])?,
            state_rx: ctx.receiver(&services[1])?,
            state: RefCell::new(None),
        })
    }

    fn listeners(p: &Self::Ports) -> Vec<&Listener<Ipc>> {
        vec![p.input.listener(), p.state_rx.listener()]
    }

    fn clear_events(p: &Self::Ports) {
        p.state_rx.clear_events();
        p.input.clear_events();
    }

    fn next<R>(
        p: &Self::Ports,
        f: impl FnOnce(Self::Msg<'_>) -> R,
    ) -> Result<Option<R>, ReceiveFailed> {
        // State first, so an input that arrives with it sees it.
        if let Some(s) = p.state_rx.next()? {
            *p.state.borrow_mut() = Some(s);
        }
        let Some(sample) = p.input.next()? else {
            return Ok(None);
        };
        let seq = sample.user_header().header().seq;
        let state = p.state.borrow();
        let r = f((msg_of(&sample), state.as_ref().map(msg_of)));
        drop(sample);
        p.input.ack(seq);
        Ok(Some(r))
    }

    fn borrow((input, state): &Self::Owned) -> Self::Msg<'_> {
        (input.msg(), state.as_ref().map(OwnedMsg::msg))
    }

    fn header((input, _): &Self::Msg<'_>) -> Header {
        *input.meta.header()
    }
}
