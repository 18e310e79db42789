//! The baseline: bare iceoryx2 publish-subscribe of a byte slice with a tiny user header, plus
//! an event service to wake the subscriber's WaitSet. Same service settings as the runtime's.

use anyhow::Result;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use runtime::Ipc;
use shared_types::clock::monotonic_ns;

#[repr(C)]
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[type_name("regrasp::ipcbench::RawHeader")]
pub struct RawHeader {
    pub seq: u64,
    pub send_ns: u64,
}

fn name(s: &str) -> Result<ServiceName> {
    ServiceName::new(s).map_err(|e| anyhow::anyhow!("{s}: {e:?}"))
}

fn data_service(
    node: &Node<Ipc>,
    topic: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], RawHeader>> {
    node.service_builder(&name(topic)?)
        .publish_subscribe::<[u8]>()
        .user_header::<RawHeader>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(1)
        .history_size(0)
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("raw service: {e:?}"))
}

fn event_service(
    node: &Node<Ipc>,
    topic: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>> {
    node.service_builder(&name(&format!("{topic}/sent"))?)
        .event()
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("raw event: {e:?}"))
}

pub struct RawPublisher {
    publisher: Publisher<Ipc, [u8], RawHeader>,
    notifier: Notifier<Ipc>,
    bytes: usize,
}

impl RawPublisher {
    /// Publisher of `bytes`-long slices on service `topic`.
    pub fn new(node: &Node<Ipc>, topic: &str, bytes: usize) -> Result<Self> {
        let publisher = data_service(node, topic)?
            .publisher_builder()
            .initial_max_slice_len(bytes)
            .create()
            .map_err(|e| anyhow::anyhow!("raw publisher: {e:?}"))?;
        let notifier = event_service(node, topic)?
            .notifier_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("raw notifier: {e:?}"))?;
        Ok(RawPublisher {
            publisher,
            notifier,
            bytes,
        })
    }

    pub fn send(&self, seq: u64) -> Result<()> {
        let sample = self
            .publisher
            .loan_slice_uninit(self.bytes)
            .map_err(|e| anyhow::anyhow!("loan: {e:?}"))?;
        // SAFETY: u8 has no invalid bit patterns.
        let mut sample = unsafe { sample.assume_init() };
        // The whole frame written before the stamp, as a camera writes its frame and as the
        // runtime's publisher in this bench does, so both paths leave the caches alike.
        sample.payload_mut().fill(seq as u8);
        *sample.user_header_mut() = RawHeader {
            seq,
            send_ns: monotonic_ns(),
        };
        sample.send().map_err(|e| anyhow::anyhow!("send: {e:?}"))?;
        self.notifier
            .notify()
            .map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
        Ok(())
    }
}

pub struct RawSubscriber {
    subscriber: Subscriber<Ipc, [u8], RawHeader>,
    listener: Listener<Ipc>,
}

impl RawSubscriber {
    pub fn new(node: &Node<Ipc>, topic: &str) -> Result<Self> {
        let subscriber = data_service(node, topic)?
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|e| anyhow::anyhow!("raw subscriber: {e:?}"))?;
        let listener = event_service(node, topic)?
            .listener_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("raw listener: {e:?}"))?;
        Ok(RawSubscriber {
            subscriber,
            listener,
        })
    }

    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// Takes every buffered sample; returns how many.
    pub fn drain(&self) -> usize {
        let _ = self.listener.try_wait(|_| {});
        let mut n = 0;
        while let Ok(Some(_)) = self.subscriber.receive() {
            n += 1;
        }
        n
    }

    /// Answers each sample with a 1-byte message on `echo` until a termination signal.
    pub fn echo(&self, echo: &RawPublisher) -> Result<()> {
        let ws = WaitSetBuilder::new()
            .create::<Ipc>()
            .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
        let guard = ws
            .attach_notification(&self.listener)
            .map_err(|e| anyhow::anyhow!("attach: {e:?}"))?;
        runtime::readiness::notify_ready()?;
        let mut failure = None;
        ws.wait_and_process(|id| {
            if id.has_event_from(&guard) {
                let _ = self.listener.try_wait(|_| {});
                while let Ok(Some(s)) = self.subscriber.receive() {
                    if let Err(e) = echo.send(s.user_header().seq) {
                        failure = Some(e);
                        return CallbackProgression::Stop;
                    }
                }
            }
            CallbackProgression::Continue
        })
        .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
        failure.map_or(Ok(()), Err)
    }

    /// Collects one latency per received sample until `samples` or a termination signal.
    pub fn collect(&self, samples: usize) -> Result<Vec<u64>> {
        let ws = WaitSetBuilder::new()
            .create::<Ipc>()
            .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
        let guard = ws
            .attach_notification(&self.listener)
            .map_err(|e| anyhow::anyhow!("attach: {e:?}"))?;
        let mut out = Vec::with_capacity(samples);
        runtime::readiness::notify_ready()?;
        ws.wait_and_process(|id| {
            if id.has_event_from(&guard) {
                let _ = self.listener.try_wait(|_| {});
                while let Ok(Some(s)) = self.subscriber.receive() {
                    out.push(monotonic_ns().saturating_sub(s.user_header().send_ns));
                }
            }
            if out.len() >= samples {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        })
        .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
        Ok(out)
    }
}
