//! The bridge process: exported services go from local shared memory onto Zenoh, imported ones
//! from Zenoh into local shared memory, each keeping its queue policy across the link.
//!
//! - `latest`: the sender takes only the newest sample and publishes with congestion control
//!   `Drop`; the receiver keeps one sample (a ring of one). A slow network drops old frames and
//!   never builds a backlog.
//! - `fifo`: the sender takes every sample in order and publishes with congestion control
//!   `Block` over TCP; the receiver queues `depth` samples and blocks Zenoh when they are full,
//!   so back-pressure reaches the sender instead of a drop. Each message carries a link sequence
//!   number: a gap (the peer restarted, or nobody was listening) is reported as a loss.
//!
//! Exports run on the main thread (one WaitSet over every exported service); each import has a
//! thread of its own with its own iceoryx2 node (iceoryx2 ports stay on the thread that made
//! them), blocked on its Zenoh channel. Both bridges announce themselves with a Zenoh liveliness
//! token, so each reports the other going away and coming back.

use super::settings::{Plan, Route, Settings};
use super::wire::{self, HEADER_LEN, WireError, WireHeader, WireType};
use ::zenoh::Wait as _;
use ::zenoh::handlers::{FifoChannel, RingChannel};
use ::zenoh::qos::CongestionControl;
use ::zenoh::sample::SampleKind;
use anyhow::{Context as _, Result, anyhow};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use runtime::config::{PipelineConfig, QueuePolicy};
use runtime::{Context, Ipc, Receiver, Sample, Sender};
use shared_types::clock::{monotonic_ns, unix_ns};
use shared_types::topic::Meta as _;
use shared_types::*;
use std::cell::{Cell, RefCell};
use std::collections::BTreeSet;
use std::io::Read as _;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

/// How often blocked threads look at the stop flag.
const POLL: Duration = Duration::from_millis(200);

/// Who is sending: the id in every message's wire header.
#[derive(Debug, Clone, Copy)]
struct Identity {
    sender_id: u64,
    boot_id: u64,
}

fn random_id() -> u64 {
    let seed = format!("{} {} {}", std::process::id(), unix_ns(), monotonic_ns());
    wire::fnv1a(seed.as_bytes()).max(1)
}

/// Calls `$f::<T>(args)` with `T` the topic of `$kind`.
macro_rules! by_kind {
    ($kind:expr, $f:ident ( $($arg:expr),* )) => {
        match $kind {
            TopicKind::StereoFrame => $f::<StereoFrame>($($arg),*),
            TopicKind::PointCloud => $f::<PointCloud>($($arg),*),
            TopicKind::GraspHypothesis => $f::<GraspHypothesis>($($arg),*),
            TopicKind::HandoverPlan => $f::<HandoverPlan>($($arg),*),
            TopicKind::ArmCommand => $f::<ArmCommand>($($arg),*),
            TopicKind::JointState => $f::<JointState>($($arg),*),
            TopicKind::CameraStatus => $f::<CameraStatus>($($arg),*),
        }
    };
}

/// What a gap in link sequence numbers means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gap {
    /// The next message of the same sender.
    InOrder,
    /// `n` messages of the same sender never arrived.
    Lost(u64),
    /// The first message of a sender (a bridge started or restarted); `before` of its messages
    /// were sent before this side heard it.
    NewSender {
        /// Messages of the new sender that did not arrive.
        before: u64,
    },
    /// A number at or below the last one of the same sender: a duplicate or a reordering.
    Stale,
}

/// Classifies message `seq` of `sender` after the last one seen (`last`: sender, seq).
pub fn link_gap(last: Option<(u64, u64)>, sender: u64, seq: u64) -> Gap {
    match last {
        Some((s, l)) if s == sender => {
            if seq == l + 1 {
                Gap::InOrder
            } else if seq > l + 1 {
                Gap::Lost(seq - l - 1)
            } else {
                Gap::Stale
            }
        }
        _ => Gap::NewSender {
            before: seq.saturating_sub(1),
        },
    }
}

// ---------------------------------------------------------------------------------------------
// exports: shared memory -> Zenoh

trait Export {
    fn listener(&self) -> &Listener<Ipc>;
    /// Publishes what the queue policy takes from the local queue.
    fn forward(&self) -> Result<()>;
    fn summary(&self) -> String;
}

/// Payloads at least this big go out without a copy (below it, copying is cheaper than
/// keeping the sample until Zenoh has serialised it).
const ZERO_COPY_MIN: usize = 64 * 1024;

/// A payload in shared memory lent to Zenoh: it sets `released` when Zenoh drops it, and the
/// export holds the sample (so the memory stays valid and unchanged) until then.
struct ShmView {
    ptr: *const u8,
    len: usize,
    released: Arc<AtomicBool>,
}

// SAFETY: the view only reads memory that stays mapped and unwritten while the sample it
// belongs to is held: the export holds it until `released` is set (see `ExportOf::reap`), and
// never lets the receiver go while a view is out (`Drop for ExportOf`).
unsafe impl Send for ShmView {}
// SAFETY: shared reads of immutable memory, as above.
unsafe impl Sync for ShmView {}

impl AsRef<[u8]> for ShmView {
    fn as_ref(&self) -> &[u8] {
        // SAFETY: `ptr..ptr + len` is the payload of a held sample (see the `Send` impl).
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }
}

impl Drop for ShmView {
    fn drop(&mut self) {
        self.released.store(true, Ordering::Release);
    }
}

struct ExportOf<T: Topic> {
    // ManuallyDrop: leaked, never dropped, if Zenoh kept a view of its memory at shutdown.
    rx: std::mem::ManuallyDrop<Receiver<T>>,
    /// Samples whose payload Zenoh may still read, with their view's release flag.
    in_flight: RefCell<Vec<(Sample<T>, Arc<AtomicBool>)>>,
    /// How many samples may be in flight: the service's `max_borrowed` less two (a `latest`
    /// receive briefly holds two).
    max_in_flight: usize,
    publisher: ::zenoh::pubsub::Publisher<'static>,
    route: Route,
    wire: WireType,
    me: Identity,
    // Cells: the WaitSet guards borrow the receiver while messages are forwarded.
    link_seq: Cell<u64>,
    /// Fifo messages put while no subscriber matched: delivered to nobody.
    unmatched: Cell<u64>,
    warned_unmatched: Cell<bool>,
}

fn open_export<T: Topic>(
    ctx: &Context,
    session: &::zenoh::Session,
    route: &Route,
    me: Identity,
) -> Result<Box<dyn Export>> {
    let rx = ctx.receiver::<T>(&route.service)?;
    let max_in_flight = ctx
        .config
        .services
        .get(&route.service)
        .map_or(0, |s| s.max_borrowed.saturating_sub(2));
    let congestion = match route.queue {
        QueuePolicy::Latest => CongestionControl::Drop,
        QueuePolicy::Fifo => CongestionControl::Block,
    };
    let publisher = session
        .declare_publisher(route.key.clone())
        .congestion_control(congestion)
        // No batching delay: each message leaves as soon as it is put.
        .express(true)
        .wait()
        .map_err(|e| anyhow!("declaring the Zenoh publisher on `{}`: {e}", route.key))?;
    Ok(Box::new(ExportOf::<T> {
        rx: std::mem::ManuallyDrop::new(rx),
        in_flight: RefCell::new(Vec::new()),
        max_in_flight,
        publisher,
        route: route.clone(),
        wire: WireType::of::<T>(),
        me,
        link_seq: Cell::new(0),
        unmatched: Cell::new(0),
        warned_unmatched: Cell::new(false),
    }))
}

impl<T: Topic> ExportOf<T> {
    /// Lets go of the samples Zenoh is done with.
    fn reap(&self) {
        self.in_flight
            .borrow_mut()
            .retain(|(_, released)| !released.load(Ordering::Acquire));
    }

    /// The wire message: header and meta block copied, a large payload lent from shared
    /// memory (the sample then stays in `in_flight`), a small one copied.
    fn payload(&self, h: WireHeader, s: Sample<T>) -> ::zenoh::bytes::ZBytes {
        let meta = wire::meta_bytes::<T>(s.user_header());
        let elems = wire::elem_bytes::<T>(s.payload());
        let mut head = Vec::with_capacity(HEADER_LEN + meta.len());
        h.encode(&mut head);
        head.extend_from_slice(meta);
        self.reap();
        if elems.len() < ZERO_COPY_MIN || self.in_flight.borrow().len() >= self.max_in_flight {
            head.extend_from_slice(elems);
            return head.into();
        }
        let released = Arc::new(AtomicBool::new(false));
        let view = ShmView {
            ptr: elems.as_ptr(),
            len: elems.len(),
            released: released.clone(),
        };
        let mut w = ::zenoh::bytes::ZBytes::writer();
        w.append(head.into());
        w.append(bytes::Bytes::from_owner(view).into());
        // Moving the sample moves its handle, not the shared memory the view points into.
        self.in_flight.borrow_mut().push((s, released));
        w.finish()
    }

    fn send(&self, s: Sample<T>) -> Result<()> {
        let mut h = WireHeader::new(&self.wire, s.payload().len());
        self.link_seq.set(self.link_seq.get() + 1);
        h.link_seq = self.link_seq.get();
        h.sender_id = self.me.sender_id;
        h.boot_id = self.me.boot_id;
        h.sent_mono_ns = monotonic_ns();
        h.sent_unix_ns = unix_ns();
        let seq = s.user_header().header().seq;
        let bytes = self.payload(h, s);
        if self.route.queue == QueuePolicy::Fifo {
            let matching = self
                .publisher
                .matching_status()
                .wait()
                .map(|m| m.matching())
                .unwrap_or(true);
            if !matching {
                self.unmatched.set(self.unmatched.get() + 1);
                if !self.warned_unmatched.get() {
                    tracing::warn!(
                        service = %self.route.service,
                        seq,
                        "no peer bridge subscribes to `{}`: this fifo message and the next ones until one does are lost",
                        self.route.key
                    );
                    self.warned_unmatched.set(true);
                }
            } else if self.warned_unmatched.get() {
                tracing::info!(
                    service = %self.route.service,
                    "a peer bridge subscribes to `{}` again ({} fifo message(s) were lost meanwhile)",
                    self.route.key,
                    self.unmatched.get()
                );
                self.warned_unmatched.set(false);
            }
        }
        self.publisher
            .put(bytes)
            .wait()
            .map_err(|e| anyhow!("publishing `{}` on Zenoh: {e}", self.route.key))?;
        // Zenoh serialises the payload into its batches during put: usually released now.
        self.reap();
        self.rx.ack(seq);
        Ok(())
    }
}

impl<T: Topic> Drop for ExportOf<T> {
    fn drop(&mut self) {
        let end = std::time::Instant::now() + Duration::from_secs(1);
        loop {
            self.reap();
            if self.in_flight.borrow().is_empty() || std::time::Instant::now() > end {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let held = std::mem::take(self.in_flight.get_mut());
        if held.is_empty() {
            // SAFETY: dropped once, here; no view of its memory is out.
            unsafe { std::mem::ManuallyDrop::drop(&mut self.rx) };
        } else {
            // Zenoh still reads these payloads: keep their memory mapped until the process ends.
            tracing::warn!(
                service = %self.route.service,
                "{} payload(s) still lent to Zenoh at shutdown: their shared memory is left to the exit",
                held.len()
            );
            std::mem::forget(held);
        }
    }
}

impl<T: Topic> Export for ExportOf<T> {
    fn listener(&self) -> &Listener<Ipc> {
        self.rx.listener()
    }

    fn forward(&self) -> Result<()> {
        self.rx.clear_events();
        match self.route.queue {
            // The newest only: what is older would reach the peer late and build a backlog.
            QueuePolicy::Latest => {
                if let Some(s) = self.rx.next()? {
                    self.send(s)?;
                }
            }
            QueuePolicy::Fifo => {
                while let Some(s) = self.rx.receive()? {
                    self.send(s)?;
                }
            }
        }
        Ok(())
    }

    fn summary(&self) -> String {
        let lost = if self.unmatched.get() > 0 {
            format!(", {} to nobody", self.unmatched.get())
        } else {
            String::new()
        };
        format!(
            "exported `{}`: {} sent{lost}",
            self.route.service,
            self.link_seq.get()
        )
    }
}

// ---------------------------------------------------------------------------------------------
// imports: Zenoh -> shared memory

/// Counters of one import, reported at exit.
#[derive(Debug, Default, Clone)]
struct ImportStats {
    delivered: u64,
    refused: u64,
    lost: u64,
}

struct Inbound<T: Topic> {
    route: Route,
    wire: WireType,
    boot_id: u64,
    tx: Sender<T>,
    last: Option<(u64, u64)>,
    /// The last refusal logged (sender, message), so a mismatched peer is reported once.
    last_refusal: Option<(u64, String)>,
    meta_buf: Vec<u8>,
    stats: ImportStats,
}

#[derive(Debug, thiserror::Error)]
enum DeliverError {
    #[error(transparent)]
    Wire(#[from] WireError),
    #[error("reading the message from Zenoh: {0}")]
    Read(std::io::Error),
    #[error(transparent)]
    Publish(#[from] runtime::PublishError),
}

impl<T: Topic> Inbound<T> {
    fn deliver(&mut self, payload: &::zenoh::bytes::ZBytes) {
        match self.try_deliver(payload) {
            Ok(()) => self.stats.delivered += 1,
            Err((sender, DeliverError::Publish(e))) => {
                self.stats.lost += 1;
                tracing::error!(service = %self.route.service, sender = format_args!("{sender:016x}"), "could not publish a message received from Zenoh: {e}");
            }
            Err((sender, e)) => {
                self.stats.refused += 1;
                let text = e.to_string();
                let repeat = self
                    .last_refusal
                    .as_ref()
                    .is_some_and(|(s, t)| *s == sender && *t == text);
                if !repeat {
                    tracing::error!(
                        service = %self.route.service,
                        key = %self.route.key,
                        sender = format_args!("{sender:016x}"),
                        "refusing a message from the peer bridge: {text} (further ones like it are counted, not logged)"
                    );
                    self.last_refusal = Some((sender, text));
                }
            }
        }
    }

    fn track(&mut self, h: &WireHeader) {
        let fifo = self.route.queue == QueuePolicy::Fifo;
        match link_gap(self.last, h.sender_id, h.link_seq) {
            Gap::InOrder => {}
            // Latest services skip what the sender superseded: no loss.
            Gap::Lost(n) if fifo => {
                self.stats.lost += n;
                tracing::warn!(
                    service = %self.route.service,
                    "lost {n} fifo message(s) across the link (link sequence {} -> {})",
                    self.last.map_or(0, |l| l.1),
                    h.link_seq
                );
            }
            Gap::Lost(_) => {}
            // This bridge just started: what the sender sent before went to nobody (it
            // reports that) or to this bridge's previous run, so it is not counted here.
            Gap::NewSender { before } if self.last.is_none() => {
                if fifo && before > 0 {
                    tracing::info!(
                        service = %self.route.service,
                        "joining the peer bridge's stream at link sequence {}",
                        h.link_seq
                    );
                }
            }
            Gap::NewSender { before } => {
                tracing::info!(service = %self.route.service, sender = format_args!("{:016x}", h.sender_id), "messages come from a new sending bridge (it restarted)");
                if fifo && before > 0 {
                    self.stats.lost += before;
                    tracing::warn!(
                        service = %self.route.service,
                        "lost {before} fifo message(s) the restarted peer bridge sent before this one received it"
                    );
                }
            }
            Gap::Stale => tracing::warn!(
                service = %self.route.service,
                "link sequence {} after {}: a duplicate or out-of-order message",
                h.link_seq,
                self.last.map_or(0, |l| l.1)
            ),
        }
        self.last = Some((h.sender_id, h.link_seq));
    }

    /// Checks the message and copies it straight into a loaned sample; errors carry the
    /// sender's id (0 when the header was unreadable).
    fn try_deliver(&mut self, payload: &::zenoh::bytes::ZBytes) -> Result<(), (u64, DeliverError)> {
        let total = payload.len();
        let mut reader = payload.reader();
        let mut head = [0u8; HEADER_LEN];
        let n = read_up_to(&mut reader, &mut head).map_err(|e| (0, DeliverError::Read(e)))?;
        let h = WireHeader::decode(&head[..n]).map_err(|e| (0, e.into()))?;
        let sender = h.sender_id;
        h.check(&self.wire, self.tx.max_elements(), total)
            .map_err(|e| (sender, e.into()))?;
        self.track(&h);
        let offset = h.clock_offset_ns(self.boot_id, monotonic_ns(), unix_ns());
        self.meta_buf.resize(self.wire.meta_size, 0);
        reader
            .read_exact(&mut self.meta_buf)
            .map_err(|e| (sender, DeliverError::Read(e)))?;
        let mut meta = wire::meta_from_bytes::<T>(&self.meta_buf)
            .expect("the meta buffer has the meta block's size");
        rebase(&mut meta, offset);
        let link_start = (h.sent_mono_ns as i128 + offset as i128).max(1) as u64;
        // SAFETY: `read_exact` fills every byte of the payload or fails, and a failure drops
        // the loan unsent; nothing reads the payload before.
        let published = unsafe {
            self.tx
                .publish_overwriting(h.elem_count as usize, |m, data| {
                    reader.read_exact(wire::elem_bytes_mut::<T>(data))?;
                    *m = meta;
                    // The hop ends here, in this host's clock; the runtime stamps publish_ns next.
                    m.header_mut().add_link(link_start, monotonic_ns());
                    Ok::<_, std::io::Error>(())
                })
        }
        .map_err(|e| (sender, e.into()))?;
        published.map_err(|e| (sender, DeliverError::Read(e)))
    }
}

fn rebase<M: shared_types::topic::Meta>(meta: &mut M, offset: i64) {
    wire::rebase(meta.header_mut(), offset);
}

/// Reads until `buf` is full or the reader ends; returns the bytes read.
fn read_up_to(r: &mut impl std::io::Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Everything an import thread needs (all of it `Send`).
struct ImportJob {
    route: Route,
    session: ::zenoh::Session,
    config: PipelineConfig,
    names: ServiceNames,
    node_name: String,
    boot_id: u64,
    stop: Arc<AtomicBool>,
}

fn run_import<T: Topic>(job: ImportJob, ready: mpsc::Sender<Result<()>>) -> Result<ImportStats> {
    let setup = || -> Result<_> {
        let name = NodeName::new(&job.node_name)
            .map_err(|e| anyhow!("node name `{}`: {e:?}", job.node_name))?;
        // The main thread's node handles SIGINT/SIGTERM; this one must not swallow them.
        let node = NodeBuilder::new()
            .name(&name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| {
                anyhow!(
                    "creating the iceoryx2 node of import `{}`: {e:?}",
                    job.route.service
                )
            })?;
        let tx = Sender::<T>::open(&node, &job.config, &job.names, &job.route.service)?;
        Ok((node, tx))
    };
    let (node, tx) = match setup() {
        Ok(v) => v,
        Err(e) => {
            let text = format!("{e:#}");
            let _ = ready.send(Err(e));
            return Err(anyhow!(text));
        }
    };
    let mut inbound = Inbound::<T> {
        route: job.route.clone(),
        wire: WireType::of::<T>(),
        boot_id: job.boot_id,
        tx,
        last: None,
        last_refusal: None,
        meta_buf: Vec::new(),
        stats: ImportStats::default(),
    };
    let declare = job.session.declare_subscriber(job.route.key.clone());
    let declare_err = |e| anyhow!("declaring the Zenoh subscriber on `{}`: {e}", job.route.key);
    let mut serve =
        |recv: &dyn Fn(Duration) -> ::zenoh::Result<Option<::zenoh::sample::Sample>>| {
            let _ = ready.send(Ok(()));
            while !job.stop.load(Ordering::Relaxed) {
                match recv(POLL) {
                    Ok(Some(s)) => inbound.deliver(s.payload()),
                    Ok(None) => {}
                    Err(e) => return Err(anyhow!("Zenoh subscriber `{}`: {e}", job.route.key)),
                }
            }
            Ok(())
        };
    match job.route.queue {
        QueuePolicy::Latest => {
            // One slot: a newer frame replaces one not yet published, so nothing queues up.
            let sub = declare
                .with(RingChannel::new(1))
                .wait()
                .map_err(declare_err)?;
            serve(&|t| sub.recv_timeout(t))?;
        }
        QueuePolicy::Fifo => {
            // A full queue blocks Zenoh's receive path: back-pressure to the sender, no drop.
            let depth = job.route.depth.max(1);
            let sub = declare
                .with(FifoChannel::new(depth))
                .wait()
                .map_err(declare_err)?;
            serve(&|t| sub.recv_timeout(t))?;
        }
    }
    let stats = inbound.stats.clone();
    drop(inbound);
    drop(node);
    Ok(stats)
}

fn spawn_import<T: Topic>(
    job: ImportJob,
    ready: mpsc::Sender<Result<()>>,
) -> std::io::Result<std::thread::JoinHandle<Result<ImportStats>>> {
    std::thread::Builder::new()
        .name(format!("import {}", job.route.service))
        .spawn(move || run_import::<T>(job, ready))
}

// ---------------------------------------------------------------------------------------------
// peers

/// The liveliness token announcing this bridge, and the watch on the others'.
struct PeerWatch {
    _token: ::zenoh::liveliness::LivelinessToken,
    _sub: ::zenoh::pubsub::Subscriber<()>,
}

impl PeerWatch {
    fn start(session: &::zenoh::Session, plan: &Plan, process: &str) -> Result<PeerWatch> {
        let base = format!("{}/_bridge", plan.key_prefix);
        let mine = format!("{base}/{process}/{}", session.zid());
        let token = session
            .liveliness()
            .declare_token(mine.clone())
            .wait()
            .map_err(|e| anyhow!("declaring the liveliness token `{mine}`: {e}"))?;
        let imports: Vec<String> = plan.import.iter().map(|r| r.service.clone()).collect();
        let exports: Vec<String> = plan.export.iter().map(|r| r.service.clone()).collect();
        let up = Arc::new(Mutex::new(BTreeSet::<String>::new()));
        let sub = session
            .liveliness()
            .declare_subscriber(format!("{base}/**"))
            .history(true)
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_string();
                if key == mine {
                    return;
                }
                let peer = key.strip_prefix(&format!("{base}/")).unwrap_or(&key).to_string();
                let mut up = up.lock().unwrap_or_else(|e| e.into_inner());
                match sample.kind() {
                    SampleKind::Put => {
                        if up.insert(peer.clone()) {
                            tracing::info!(peer = %peer, "peer bridge is up: exports {exports:?} reach it, imports {imports:?} come from it");
                        }
                    }
                    SampleKind::Delete => {
                        if up.remove(&peer) {
                            tracing::warn!(
                                peer = %peer,
                                "peer bridge is gone: imports {imports:?} stall and exports {exports:?} reach nobody until it returns ({} peer bridge(s) left)",
                                up.len()
                            );
                        }
                    }
                }
            })
            .wait()
            .map_err(|e| anyhow!("watching the peer bridges' liveliness: {e}"))?;
        Ok(PeerWatch {
            _token: token,
            _sub: sub,
        })
    }
}

// ---------------------------------------------------------------------------------------------
// the process

/// Runs the bridge of `ctx` (a `[[process]]` with `command = "regrasp-zenoh"`) until
/// SIGINT/SIGTERM.
pub fn run(ctx: &Context) -> Result<()> {
    for (key, ports) in [
        ("inputs", &ctx.process.inputs),
        ("outputs", &ctx.process.outputs),
    ] {
        if !ports.is_empty() {
            return Err(runtime::ConfigError {
                file: ctx.config.file.clone(),
                key: format!("process `{}`.{key}", ctx.process.name),
                message: "the bridge has no ports: list the services under settings `export` (to Zenoh) and `import` (from Zenoh)".into(),
            }
            .into());
        }
    }
    let settings: Settings = ctx.settings()?;
    let plan = settings.plan(&ctx.config, &ctx.process.name)?;
    let zconfig = plan.session.build(&ctx.config.file, &ctx.process.name)?;
    let session = ::zenoh::open(zconfig)
        .wait()
        .map_err(|e| anyhow!("opening the Zenoh session: {e}"))?;
    let me = Identity {
        sender_id: random_id(),
        boot_id: wire::local_boot_id(),
    };
    let peers = PeerWatch::start(&session, &plan, &ctx.process.name)?;

    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = mpsc::channel();
    let mut imports = Vec::new();
    for route in &plan.import {
        let job = ImportJob {
            route: route.clone(),
            session: session.clone(),
            config: ctx.config.clone(),
            names: ctx.names.clone(),
            node_name: ctx.process.name.clone(),
            boot_id: me.boot_id,
            stop: stop.clone(),
        };
        let handle = by_kind!(route.kind, spawn_import(job, ready_tx.clone()))
            .context("starting an import thread")?;
        imports.push((route.service.clone(), handle));
    }
    drop(ready_tx);
    let stop_imports = |imports: Vec<ImportHandle>| {
        stop.store(true, Ordering::Relaxed);
        let mut failure = None;
        for (service, h) in imports {
            match h.join() {
                Ok(Ok(s)) => tracing::info!(
                    "imported `{service}`: {} delivered, {} refused, {} lost",
                    s.delivered,
                    s.refused,
                    s.lost
                ),
                Ok(Err(e)) => failure = Some(e.context(format!("import of `{service}`"))),
                Err(_) => failure = Some(anyhow!("the import thread of `{service}` panicked")),
            }
        }
        failure
    };
    for _ in 0..imports.len() {
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                stop_imports(imports);
                return Err(e);
            }
            Err(_) => {
                return Err(stop_imports(imports)
                    .unwrap_or_else(|| anyhow!("an import thread ended before it was ready")));
            }
        }
    }

    let opened = (|| -> Result<_> {
        let exports = plan
            .export
            .iter()
            .map(|r| by_kind!(r.kind, open_export(ctx, &session, r, me)))
            .collect::<Result<Vec<_>>>()?;
        let ws = WaitSetBuilder::new()
            .create::<Ipc>()
            .map_err(|e| anyhow!("WaitSet: {e:?}"))?;
        Ok((exports, ws))
    })();
    let (exports, ws) = match opened {
        Ok(v) => v,
        Err(e) => {
            stop_imports(imports);
            return Err(e);
        }
    };
    let failure = serve(ctx, &plan, &session, &exports, &ws, &mut imports).err();
    for e in &exports {
        tracing::info!("{}", e.summary());
    }
    let import_failure = stop_imports(imports);
    drop(peers);
    // Closed first, so Zenoh lets go of every payload it was lent before the exports end.
    if let Err(e) = session.close().wait() {
        tracing::debug!("closing the Zenoh session: {e}");
    }
    drop(exports);
    match failure.or(import_failure) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

type ImportHandle = (String, std::thread::JoinHandle<Result<ImportStats>>);

/// Reports ready, then forwards the exports until SIGINT/SIGTERM, an error, or an import
/// thread's end.
fn serve(
    ctx: &Context,
    plan: &Plan,
    session: &::zenoh::Session,
    exports: &[Box<dyn Export>],
    ws: &WaitSet<Ipc>,
    imports: &mut Vec<ImportHandle>,
) -> Result<()> {
    let guards = exports
        .iter()
        .map(|e| {
            ws.attach_notification(e.listener())
                .map_err(|e| anyhow!("WaitSet attach: {e:?}"))
        })
        .collect::<Result<Vec<_>>>()?;
    // A WaitSet needs an attachment even when nothing is exported; the tick also paces the
    // look at the import threads.
    let _tick = ws
        .attach_interval(POLL)
        .map_err(|e| anyhow!("WaitSet interval: {e:?}"))?;
    ctx.notify_ready()?;
    tracing::info!(
        key_prefix = %plan.key_prefix,
        zid = %session.zid(),
        "bridging: export {:?}, import {:?}",
        plan.export.iter().map(|r| &r.service).collect::<Vec<_>>(),
        plan.import.iter().map(|r| &r.service).collect::<Vec<_>>()
    );

    loop {
        let mut fired = vec![false; exports.len()];
        let r = ws.wait_and_process_once_with_timeout(
            |id| {
                for (i, g) in guards.iter().enumerate() {
                    if id.has_event_from(g) {
                        fired[i] = true;
                    }
                }
                CallbackProgression::Continue
            },
            POLL,
        );
        let r = match r {
            Ok(r) => r,
            Err(e) => return Err(anyhow!("WaitSet: {e:?}")),
        };
        for (e, f) in exports.iter().zip(&fired) {
            if *f {
                e.forward()?;
            }
        }
        if matches!(
            r,
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
        ) {
            return Ok(());
        }
        if let Some(i) = imports.iter().position(|(_, h)| h.is_finished()) {
            let (service, h) = imports.remove(i);
            return Err(match h.join() {
                Ok(Err(e)) => e.context(format!("import of `{service}`")),
                _ => anyhow!("the import thread of `{service}` stopped"),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_in_link_sequence_numbers() {
        assert_eq!(link_gap(None, 5, 1), Gap::NewSender { before: 0 });
        assert_eq!(link_gap(None, 5, 4), Gap::NewSender { before: 3 });
        assert_eq!(link_gap(Some((5, 4)), 5, 5), Gap::InOrder);
        assert_eq!(link_gap(Some((5, 4)), 5, 8), Gap::Lost(3));
        assert_eq!(link_gap(Some((5, 4)), 5, 4), Gap::Stale);
        assert_eq!(link_gap(Some((5, 4)), 5, 2), Gap::Stale);
        // A restarted sender starts again at 1 under a new id.
        assert_eq!(link_gap(Some((5, 40)), 6, 1), Gap::NewSender { before: 0 });
    }
}
