//! Typed publish/subscribe ports of a [`Topic`]: a data service plus an event service that wakes
//! the subscribers' WaitSets, plus a "consumed" event service for flow control.

use crate::Ipc;
use crate::config::{PipelineConfig, QueuePolicy, ServiceConfig};
use crate::error::{PortOpenError, PublishError, ReceiveFailed};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use shared_types::clock::monotonic_ns;
use shared_types::topic::Meta as _;
use shared_types::{ServiceNames, Topic};
use std::marker::PhantomData;

/// Acknowledgements carry `seq % ACK_IDS` as their event id, so a waiting source can tell the
/// acknowledgement of its last frame from late ones of earlier frames.
pub const ACK_IDS: u64 = 256;

/// The event id acknowledging frame `seq`.
pub fn ack_id(seq: u64) -> usize {
    (seq % ACK_IDS) as usize
}

/// A received message: meta block and element slice, still in shared memory.
pub type Sample<T> = iceoryx2::sample::Sample<Ipc, [<T as Topic>::Elem], <T as Topic>::Meta>;

type Factory<T> = PubSubFactory<Ipc, [<T as Topic>::Elem], <T as Topic>::Meta>;

fn service_name(s: &str) -> Result<ServiceName, PortOpenError> {
    ServiceName::new(s).map_err(|source| PortOpenError::Name {
        name: s.to_string(),
        source,
    })
}

/// Opens (or creates) the data service with the attributes from config. Every process derives
/// them from the same file, so openers always agree.
fn open_data<T: Topic>(
    node: &Node<Ipc>,
    full: &str,
    svc: &ServiceConfig,
) -> Result<Factory<T>, PortOpenError> {
    node.service_builder(&service_name(full)?)
        .publish_subscribe::<[T::Elem]>()
        .user_header::<T::Meta>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(svc.depth)
        .subscriber_max_borrowed_samples(svc.max_borrowed)
        .history_size(0)
        .max_subscribers(svc.max_subscribers)
        .max_publishers(svc.max_publishers)
        .max_nodes(svc.max_subscribers + svc.max_publishers + 2)
        .open_or_create()
        .map_err(|source| PortOpenError::Data {
            service: full.to_string(),
            message_type: T::KIND.type_name(),
            source,
        })
}

fn open_event(
    node: &Node<Ipc>,
    full: &str,
    svc: &ServiceConfig,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, PortOpenError> {
    let ports = svc.max_subscribers + svc.max_publishers + 2;
    node.service_builder(&service_name(full)?)
        .event()
        .max_listeners(ports)
        .max_notifiers(ports)
        .max_nodes(ports + 2)
        .open_or_create()
        .map_err(|source| PortOpenError::Event {
            service: full.to_string(),
            source,
        })
}

/// Publishes messages of `T` on one service.
pub struct Sender<T: Topic> {
    name: String,
    factory: Factory<T>,
    publisher: Publisher<Ipc, [T::Elem], T::Meta>,
    sent: Notifier<Ipc>,
    consumed: Listener<Ipc>,
    max_elements: usize,
}

impl<T: Topic> Sender<T> {
    /// Opens a publisher on service `service` of `cfg`.
    pub fn open(
        node: &Node<Ipc>,
        cfg: &PipelineConfig,
        names: &ServiceNames,
        service: &str,
    ) -> Result<Self, PortOpenError> {
        let svc = cfg.service(service, T::KIND)?;
        let full = names.data(service);
        let factory = open_data::<T>(node, &full, svc)?;
        let publisher = factory
            .publisher_builder()
            .initial_max_slice_len(cfg.initial_elements(svc))
            // Grow the pool when a larger frame comes (up to the configured maximum).
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(2)
            .create()
            .map_err(|source| PortOpenError::Publisher {
                service: full.clone(),
                source,
            })?;
        let sent_name = names.sent_event(service);
        let sent = open_event(node, &sent_name, svc)?
            .notifier_builder()
            .create()
            .map_err(|source| PortOpenError::Notifier {
                service: sent_name,
                source,
            })?;
        let consumed_name = names.consumed_event(service);
        let consumed = open_event(node, &consumed_name, svc)?
            .listener_builder()
            .create()
            .map_err(|source| PortOpenError::Listener {
                service: consumed_name,
                source,
            })?;
        Ok(Sender {
            name: service.to_string(),
            factory,
            publisher,
            sent,
            consumed,
            max_elements: cfg.max_elements(svc),
        })
    }

    /// The service (config name).
    pub fn service(&self) -> &str {
        &self.name
    }

    /// Largest element count this service accepts.
    pub fn max_elements(&self) -> usize {
        self.max_elements
    }

    /// Number of subscribers currently connected.
    pub fn subscriber_count(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    /// The listener of consumer acknowledgements (see [`Receiver::ack`]).
    pub fn consumed_listener(&self) -> &Listener<Ipc> {
        &self.consumed
    }

    /// Loans `len` elements in shared memory, zeroed, lets `fill` write the meta block and the
    /// elements, stamps the publish time, sends and wakes the subscribers. `fill` returning an
    /// error drops the loan unsent.
    ///
    /// The chunk is zeroed first because shared memory is reused: without that, a stage would
    /// be handed a previous message's bytes as its output (and anything it left unwritten would
    /// go out again). Zeroing costs about 0.1 ms per MB; a caller that overwrites every element
    /// can skip it with [`Sender::publish_overwriting`].
    pub fn publish<R, E>(
        &self,
        len: usize,
        fill: impl FnOnce(&mut T::Meta, &mut [T::Elem]) -> Result<R, E>,
    ) -> Result<Result<R, E>, PublishError> {
        // SAFETY: the payload is zeroed before `fill` sees it.
        unsafe { self.publish_with(len, true, fill) }
    }

    /// [`Sender::publish`] without zeroing the loaned elements first: `fill` sees whatever
    /// bytes the chunk held (a valid value of a [`shared_types::Pod`] element, but a previous
    /// message's).
    ///
    /// # Safety
    /// Not memory safety (the elements are `Pod`) but confidentiality and correctness: `fill`
    /// must overwrite every element before it returns `Ok` and must not read any it has not
    /// written, so no byte of an earlier message is read or sent again.
    pub unsafe fn publish_overwriting<R, E>(
        &self,
        len: usize,
        fill: impl FnOnce(&mut T::Meta, &mut [T::Elem]) -> Result<R, E>,
    ) -> Result<Result<R, E>, PublishError> {
        // SAFETY: the caller's contract.
        unsafe { self.publish_with(len, false, fill) }
    }

    /// # Safety
    /// With `zero` false, the caller's `fill` overwrites every element (see
    /// [`Sender::publish_overwriting`]).
    unsafe fn publish_with<R, E>(
        &self,
        len: usize,
        zero: bool,
        fill: impl FnOnce(&mut T::Meta, &mut [T::Elem]) -> Result<R, E>,
    ) -> Result<Result<R, E>, PublishError> {
        if len > self.max_elements {
            return Err(PublishError::TooLarge {
                service: self.name.clone(),
                len,
                max: self.max_elements,
            });
        }
        let mut sample =
            self.publisher
                .loan_slice_uninit(len)
                .map_err(|source| PublishError::Loan {
                    service: self.name.clone(),
                    len,
                    source,
                })?;
        if zero {
            let payload = sample.payload_mut();
            // SAFETY: `len` elements of writable memory; all-zero bytes are a valid `Pod`.
            unsafe { std::ptr::write_bytes(payload.as_mut_ptr(), 0, payload.len()) };
        }
        // SAFETY: `T::Elem: Pod`, so any bytes in the chunk are a valid value: zeroed above,
        // or (`zero` false) overwritten by `fill` as the caller promised.
        let mut sample = unsafe { sample.assume_init() };
        *sample.user_header_mut() = T::Meta::default();
        let (meta, data) = {
            let meta: *mut T::Meta = sample.user_header_mut();
            // SAFETY: user header and payload are disjoint regions of the same chunk.
            (unsafe { &mut *meta }, sample.payload_mut())
        };
        match fill(meta, data) {
            Ok(r) => {
                sample.user_header_mut().header_mut().publish_ns = monotonic_ns();
                sample.send().map_err(|source| PublishError::Send {
                    service: self.name.clone(),
                    source,
                })?;
                self.sent.notify().map_err(|source| PublishError::Notify {
                    service: self.name.clone(),
                    source,
                })?;
                Ok(Ok(r))
            }
            Err(e) => Ok(Err(e)),
        }
    }
}

/// Receives messages of `T` from one service.
pub struct Receiver<T: Topic> {
    name: String,
    subscriber: Subscriber<Ipc, [T::Elem], T::Meta>,
    listener: Listener<Ipc>,
    consumed: Notifier<Ipc>,
    policy: QueuePolicy,
    _t: PhantomData<T>,
}

impl<T: Topic> Receiver<T> {
    /// Opens a subscriber on service `service` of `cfg`, with the service's queue policy.
    pub fn open(
        node: &Node<Ipc>,
        cfg: &PipelineConfig,
        names: &ServiceNames,
        service: &str,
    ) -> Result<Self, PortOpenError> {
        let svc = cfg.service(service, T::KIND)?;
        let full = names.data(service);
        let factory = open_data::<T>(node, &full, svc)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(svc.depth)
            .create()
            .map_err(|source| PortOpenError::Subscriber {
                service: full.clone(),
                source,
            })?;
        let sent_name = names.sent_event(service);
        let listener = open_event(node, &sent_name, svc)?
            .listener_builder()
            .create()
            .map_err(|source| PortOpenError::Listener {
                service: sent_name,
                source,
            })?;
        let consumed_name = names.consumed_event(service);
        let consumed = open_event(node, &consumed_name, svc)?
            .notifier_builder()
            .create()
            .map_err(|source| PortOpenError::Notifier {
                service: consumed_name,
                source,
            })?;
        Ok(Receiver {
            name: service.to_string(),
            subscriber,
            listener,
            consumed,
            policy: svc.queue,
            _t: PhantomData,
        })
    }

    /// The service (config name).
    pub fn service(&self) -> &str {
        &self.name
    }

    /// The service's queue policy.
    pub fn policy(&self) -> QueuePolicy {
        self.policy
    }

    /// The listener to attach to a WaitSet: it fires when a sample was sent.
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// Clears pending wake-ups (call when the WaitSet fired, before receiving).
    pub fn clear_events(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// The oldest unread sample.
    pub fn receive(&self) -> Result<Option<Sample<T>>, ReceiveFailed> {
        self.subscriber.receive().map_err(|source| ReceiveFailed {
            service: self.name.clone(),
            source,
        })
    }

    /// The next sample by the queue policy: the newest one (`latest`, dropping older ones) or the
    /// oldest one (`fifo`).
    pub fn next(&self) -> Result<Option<Sample<T>>, ReceiveFailed> {
        match self.policy {
            QueuePolicy::Fifo => self.receive(),
            QueuePolicy::Latest => {
                let mut newest = None;
                while let Some(s) = self.receive()? {
                    newest = Some(s);
                }
                Ok(newest)
            }
        }
    }

    /// Tells the publisher side that the sample `seq` was processed (flow control for
    /// `replay --rate 0`).
    pub fn ack(&self, seq: u64) {
        if let Err(e) = self
            .consumed
            .notify_with_custom_event_id(EventId::new(ack_id(seq)))
        {
            tracing::debug!("ack on `{}` failed: {e:?}", self.name);
        }
    }
}
