//! A small typed layer over iceoryx2: what every process of the set needs, and nothing else.
//!
//! - [`Bus::open`] creates the process's iceoryx2 node, removes what dead processes left in
//!   shared memory, and installs the SIGINT/SIGTERM handling.
//! - [`Bus::publisher`] / [`Bus::subscriber`] open a topic by its sample type ([`Topic`]):
//!   no process spells a service name, and both sides always open a service with the same
//!   settings.
//! - [`Publisher::publish`] writes the sample into shared memory, stamps its
//!   [`Header`](crate::Header)
//!   (sequence number, `stamp_ns`), sends it and notifies the topic's event, in one call.
//! - [`Subscriber::try_recv`] hands out the loaned sample itself ([`Received`]): no copy.
//!   It counts samples lost to queue overflow from the gaps in their sequence numbers
//!   ([`Subscriber::lost`]): a slow reader is told, never silently behind.
//! - A *domain* ([`DOMAIN_ENV`]) separates process sets on one machine (tests, a second
//!   simulated vehicle): processes see each other only within the same domain.
//! - [`Selector`] waits on several topics in one iceoryx2 WaitSet, each with an optional
//!   deadline that doubles as its watchdog, and returns [`WaitOutcome::Shutdown`] when the
//!   process is asked to stop.
//!
//! Nothing here allocates or locks on the publish / receive path; errors carry a
//! description only when they happen.

use core::fmt;
use core::ops::Deref;
use core::time::Duration;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as RawPublisher;
use iceoryx2::port::subscriber::Subscriber as RawSubscriber;
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::waitset::WaitSetRunResult;
use iceoryx2_bb_posix::file_descriptor::{FileDescriptor, FileDescriptorBased};
use iceoryx2_bb_posix::file_descriptor_set::SynchronousMultiplexing;
use iceoryx2_bb_posix::signal::SignalHandler;

use crate::clock::monotonic_ns;
pub use crate::service::Topic;

/// Publishers one topic accepts (a goal may come from an operator and from `agv demo`).
const MAX_PUBLISHERS: usize = 4;
/// Subscribers one topic accepts (the process set, a recorder, `agv status`, viewers).
const MAX_SUBSCRIBERS: usize = 16;
/// Nodes that may hold one topic open at once.
const MAX_NODES: usize = 32;

/// Environment variable naming the process set's domain: 1 to 32 characters of
/// `[A-Za-z0-9_-]`. Processes with different domains share nothing; unset is the default
/// domain, whose files carry iceoryx2's default prefix (so `iox2` tools see them).
pub const DOMAIN_ENV: &str = "AGV_IPC_DOMAIN";

/// The iceoryx2 file prefix of a domain: `iox2_` for the default, `iox2_<domain>_` else.
pub fn domain_prefix(domain: Option<&str>) -> String {
    match domain {
        None => "iox2_".to_string(),
        Some(d) => format!("iox2_{d}_"),
    }
}

fn check_domain(domain: &str) -> Result<(), IpcError> {
    let ok = !domain.is_empty()
        && domain.len() <= 32
        && domain
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(IpcError {
            kind: IpcErrorKind::Node,
            topic: "",
            detail: format!(
                "invalid domain {domain:?} (from {DOMAIN_ENV}): use 1 to 32 characters of A-Z a-z 0-9 _ -"
            ),
        })
    }
}

fn domain_config(domain: Option<&str>) -> Result<Config, IpcError> {
    let mut config = Config::default();
    // Dead nodes are removed explicitly, so that what was removed is reported.
    config.global.node.cleanup_dead_nodes_on_creation = false;
    if let Some(d) = domain {
        check_domain(d)?;
        config.global.prefix = FileName::new(domain_prefix(Some(d)).as_bytes())
            .map_err(|e| IpcError::new(IpcErrorKind::Node, "", e))?;
    }
    Ok(config)
}

/// What [`cleanup_domain`] found and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DomainCleanup {
    /// Nodes of processes still running in the domain.
    pub alive: u64,
    /// Dead processes' nodes whose resources were removed.
    pub removed: u64,
    /// Dead nodes that could not be removed.
    pub failed: u64,
    /// The domain's persistent node counter was removed (only when no node is alive).
    pub counter_removed: bool,
}

/// Removes what dead processes left in `domain`'s shared memory, and, when no process of the
/// domain is alive any more, iceoryx2's per-domain node counter too, so that a stopped
/// process set leaves nothing in /dev/shm. For launchers and tests, after their children
/// have exited.
pub fn cleanup_domain(domain: Option<&str>) -> Result<DomainCleanup, IpcError> {
    let config = domain_config(domain)?;
    let mut report = DomainCleanup::default();
    Node::<ipc::Service>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => report.alive += 1,
            NodeState::Dead(view) => match view.try_remove_stale_resources() {
                Ok(_) => report.removed += 1,
                Err(_) => report.failed += 1,
            },
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => report.alive += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::new(IpcErrorKind::Node, "", e))?;
    if report.alive == 0 {
        let prefix = domain_prefix(domain);
        if let Ok(dir) = std::fs::read_dir("/dev/shm") {
            for e in dir.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with(&prefix)
                    && name.ends_with(".global_mgmt")
                    && std::fs::remove_file(e.path()).is_ok()
                {
                    report.counter_removed = true;
                }
            }
        }
    }
    Ok(report)
}

/// Set once SIGINT or SIGTERM was seen; iceoryx2 reports a signal only once, we latch it.
static SHUTDOWN: AtomicBool = AtomicBool::new(false);

/// True once the process received SIGINT or SIGTERM (or [`request_shutdown`] was called).
pub fn shutdown_requested() -> bool {
    if SHUTDOWN.load(Ordering::Relaxed) {
        return true;
    }
    if SignalHandler::termination_requested() {
        SHUTDOWN.store(true, Ordering::Relaxed);
        return true;
    }
    false
}

/// Asks every loop of this process to stop, as SIGTERM would.
pub fn request_shutdown() {
    SHUTDOWN.store(true, Ordering::Relaxed);
}

/// What went wrong, for [`IpcError`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum IpcErrorKind {
    /// The iceoryx2 node of the process could not be created.
    Node,
    /// The service name is not a valid iceoryx2 service name.
    ServiceName,
    /// The publish-subscribe service could not be opened or created (for example a peer
    /// built with another definition of the sample type: `IncompatibleTypes`).
    OpenService,
    /// The topic's event service could not be opened or created.
    OpenEvent,
    /// A publisher, subscriber, notifier or listener could not be created.
    CreatePort,
    /// No sample could be loaned from shared memory.
    Loan,
    /// The sample could not be delivered.
    Send,
    /// The topic's event could not be notified.
    Notify,
    /// A sample could not be received.
    Receive,
    /// The WaitSet could not be created, attached to, or waited on.
    WaitSet,
}

/// An error of the IPC layer: what failed, on which topic, and iceoryx2's reason.
#[derive(Debug, Clone)]
pub struct IpcError {
    kind: IpcErrorKind,
    topic: &'static str,
    detail: String,
}

impl IpcError {
    fn new(kind: IpcErrorKind, topic: &'static str, detail: impl fmt::Debug) -> Self {
        Self {
            kind,
            topic,
            detail: format!("{detail:?}"),
        }
    }

    /// What failed.
    pub fn kind(&self) -> IpcErrorKind {
        self.kind
    }

    /// The service name concerned (empty for node-level errors).
    pub fn topic(&self) -> &'static str {
        self.topic
    }
}

impl fmt::Display for IpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match self.kind {
            IpcErrorKind::Node => "cannot create the iceoryx2 node",
            IpcErrorKind::ServiceName => "invalid service name",
            IpcErrorKind::OpenService => "cannot open the publish-subscribe service",
            IpcErrorKind::OpenEvent => "cannot open the event service",
            IpcErrorKind::CreatePort => "cannot create the port",
            IpcErrorKind::Loan => "cannot loan a sample from shared memory",
            IpcErrorKind::Send => "cannot send the sample",
            IpcErrorKind::Notify => "cannot notify the topic's event",
            IpcErrorKind::Receive => "cannot receive a sample",
            IpcErrorKind::WaitSet => "WaitSet failure",
        };
        if self.topic.is_empty() {
            write!(f, "{what}: {}", self.detail)
        } else {
            write!(f, "{}: {what}: {}", self.topic, self.detail)
        }
    }
}

impl std::error::Error for IpcError {}

/// What [`Bus::open`] found and removed of processes that died without cleaning up.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub removed: u64,
    /// Dead nodes whose resources could not be removed (permissions, or another process
    /// is removing them).
    pub failed: u64,
}

/// One process's connection to the shared-memory bus.
pub struct Bus {
    node: Node<ipc::Service>,
    cleanup: CleanupReport,
    domain: Option<String>,
}

impl fmt::Debug for Bus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Bus")
            .field("node", self.node.name())
            .field("cleanup", &self.cleanup)
            .finish()
    }
}

impl Bus {
    /// Creates the process's node named `process` (shown by `iox2 node list` and
    /// `agv status`), removes the resources of dead nodes, and installs SIGINT/SIGTERM
    /// handling so that [`shutdown_requested`] and [`Selector::wait`] see a stop request.
    ///
    /// The domain comes from [`DOMAIN_ENV`] (unset: the default domain).
    pub fn open(process: &str) -> Result<Self, IpcError> {
        let domain = std::env::var(DOMAIN_ENV).ok().filter(|d| !d.is_empty());
        Self::open_in(process, domain.as_deref())
    }

    /// As [`Bus::open`], in the given domain (`None`: the default domain).
    pub fn open_in(process: &str, domain: Option<&str>) -> Result<Self, IpcError> {
        let config = domain_config(domain)?;
        // iceoryx2 warns at info level about a missing config file; the process's own
        // tracing subscriber decides what reaches the log.
        set_log_level(LogLevel::Warn);
        let name = NodeName::new(process).map_err(|e| IpcError::new(IpcErrorKind::Node, "", e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| IpcError::new(IpcErrorKind::Node, "", e))?;
        let state = node.try_cleanup_dead_nodes();
        let cleanup = CleanupReport {
            removed: state.cleanups,
            failed: state.failed_cleanups,
        };
        if cleanup.removed > 0 || cleanup.failed > 0 {
            tracing::warn!(
                removed = cleanup.removed,
                failed = cleanup.failed,
                "removed shared-memory resources of dead processes"
            );
        }
        // Installs iceoryx2's signal handler now rather than at the first wait.
        let _ = shutdown_requested();
        Ok(Self {
            node,
            cleanup,
            domain: domain.map(str::to_string),
        })
    }

    /// The domain this bus lives in (`None`: the default domain).
    pub fn domain(&self) -> Option<&str> {
        self.domain.as_deref()
    }

    /// What start-up cleaned up.
    pub fn cleanup_report(&self) -> CleanupReport {
        self.cleanup
    }

    /// The node's name.
    pub fn name(&self) -> &str {
        self.node.name().as_str()
    }

    fn service_name<T: Topic>(instance: Option<&str>) -> Result<ServiceName, IpcError> {
        let name = match instance {
            None => ServiceName::new(T::SERVICE),
            Some(i) => ServiceName::new(&format!("{}/{i}", T::SERVICE)),
        };
        name.map_err(|e| IpcError::new(IpcErrorKind::ServiceName, T::SERVICE, e))
    }

    fn pubsub<T: Topic>(
        &self,
        instance: Option<&str>,
    ) -> Result<PubSubFactory<ipc::Service, T, ()>, IpcError> {
        self.node
            .service_builder(&Self::service_name::<T>(instance)?)
            .publish_subscribe::<T>()
            .history_size(T::HISTORY)
            .subscriber_max_buffer_size(T::BUFFER.max(T::HISTORY).max(1))
            .enable_safe_overflow(true)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| IpcError::new(IpcErrorKind::OpenService, T::SERVICE, e))
    }

    fn event<T: Topic>(
        &self,
        instance: Option<&str>,
    ) -> Result<EventFactory<ipc::Service>, IpcError> {
        self.node
            .service_builder(&Self::service_name::<T>(instance)?)
            .event()
            .max_notifiers(MAX_PUBLISHERS)
            .max_listeners(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| IpcError::new(IpcErrorKind::OpenEvent, T::SERVICE, e))
    }

    /// Opens `T`'s topic for publishing.
    pub fn publisher<T: Topic>(&self) -> Result<Publisher<T>, IpcError> {
        self.publisher_impl(None)
    }

    /// Opens instance `instance` of `T`'s topic (`<service>/<instance>`) for publishing,
    /// for topics that exist once per named thing (a virtual CAN bus).
    pub fn publisher_at<T: Topic>(&self, instance: &str) -> Result<Publisher<T>, IpcError> {
        self.publisher_impl(Some(instance))
    }

    fn publisher_impl<T: Topic>(&self, instance: Option<&str>) -> Result<Publisher<T>, IpcError> {
        let service = self.pubsub::<T>(instance)?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| IpcError::new(IpcErrorKind::CreatePort, T::SERVICE, e))?;
        let notifier = self
            .event::<T>(instance)?
            .notifier_builder()
            .create()
            .map_err(|e| IpcError::new(IpcErrorKind::CreatePort, T::SERVICE, e))?;
        let subscribers = subscriber_fingerprint(&service);
        Ok(Publisher {
            publisher,
            notifier,
            service,
            seq: core::cell::Cell::new(0),
            subscribers: core::cell::Cell::new(subscribers),
        })
    }

    /// Opens `T`'s topic for receiving.
    pub fn subscriber<T: Topic>(&self) -> Result<Subscriber<T>, IpcError> {
        self.subscriber_impl(None)
    }

    /// Opens instance `instance` of `T`'s topic for receiving (see [`Bus::publisher_at`]).
    pub fn subscriber_at<T: Topic>(&self, instance: &str) -> Result<Subscriber<T>, IpcError> {
        self.subscriber_impl(Some(instance))
    }

    fn subscriber_impl<T: Topic>(&self, instance: Option<&str>) -> Result<Subscriber<T>, IpcError> {
        let subscriber = self
            .pubsub::<T>(instance)?
            .subscriber_builder()
            .create()
            .map_err(|e| IpcError::new(IpcErrorKind::CreatePort, T::SERVICE, e))?;
        let listener = self
            .event::<T>(instance)?
            .listener_builder()
            .create()
            .map_err(|e| IpcError::new(IpcErrorKind::CreatePort, T::SERVICE, e))?;
        Ok(Subscriber {
            subscriber,
            listener,
            last: core::cell::Cell::new(None),
            lost: core::cell::Cell::new(0),
        })
    }
}

/// Publishes `T` and notifies its event.
pub struct Publisher<T: Topic> {
    publisher: RawPublisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    service: PubSubFactory<ipc::Service, T, ()>,
    seq: core::cell::Cell<u64>,
    /// Fingerprint of the topic's subscriber set at the last
    /// [`Publisher::update_connections`].
    subscribers: core::cell::Cell<u128>,
}

impl<T: Topic> fmt::Debug for Publisher<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Publisher")
            .field("topic", &T::SERVICE)
            .field("seq", &self.seq.get())
            .finish()
    }
}

impl<T: Topic> Publisher<T> {
    /// Copies `sample` into shared memory, stamps its header, sends it and notifies the
    /// topic's event. Returns the number of subscribers it reached (0 is not an error: with
    /// no subscriber connected, or history 0, the sample is simply not seen by anyone).
    ///
    /// The header's `seq` is this publisher's count and `stamp_ns` the time of the call;
    /// `origin_ns` is kept as the caller set it, or set to `stamp_ns` if it is 0.
    pub fn publish(&self, sample: &T) -> Result<usize, IpcError> {
        self.publish_with(|slot| *slot = *sample)
    }

    /// Loans a default sample in shared memory, lets `fill` write it in place, then stamps,
    /// sends and notifies as [`Publisher::publish`] does. For large samples (scans, paths,
    /// maps) this avoids building the sample on the stack first.
    pub fn publish_with(&self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError> {
        let reached = self.send_with(fill)?;
        self.notify()?;
        Ok(reached)
    }

    /// As [`Publisher::publish_with`] without notifying the topic's event: the sample is
    /// queued at the subscribers, but none is woken for it. For a burst of samples that
    /// belong together (the frames of one CAN cycle): send them all, then call
    /// [`Publisher::notify`] once, so that each subscriber wakes once for the burst instead of
    /// once per sample. A subscriber also sees the sample at its next wake for any reason.
    pub fn send_with(&self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| IpcError::new(IpcErrorKind::Loan, T::SERVICE, e))?;
        let slot = sample.payload_mut().write(T::default());
        fill(slot);
        let seq = self.seq.get();
        let now = monotonic_ns();
        let header = slot.header_mut();
        header.seq = seq;
        header.stamp_ns = now;
        if header.origin_ns == 0 {
            header.origin_ns = now;
        }
        // SAFETY: the payload was initialised by `write` above; `fill` only had `&mut T`.
        let sample = unsafe { sample.assume_init() };
        let reached = sample
            .send()
            .map_err(|e| IpcError::new(IpcErrorKind::Send, T::SERVICE, e))?;
        self.seq.set(seq.wrapping_add(1));
        Ok(reached)
    }

    /// Notifies the topic's event: wakes every subscriber waiting on it (after
    /// [`Publisher::send_with`]). [`Publisher::publish`] does this itself.
    pub fn notify(&self) -> Result<(), IpcError> {
        self.notifier
            .notify()
            .map_err(|e| IpcError::new(IpcErrorKind::Notify, T::SERVICE, e))?;
        Ok(())
    }

    /// Sequence number the next sample will carry.
    pub fn next_seq(&self) -> u64 {
        self.seq.get()
    }

    /// Delivers the topic's history (its last `T::HISTORY` samples) to the subscribers that
    /// connected since this publisher last sent, and, if there are new ones, notifies the
    /// topic's event so that they wake and take it.
    ///
    /// iceoryx2 hands the history over only on the publisher's side, when it sends or is told
    /// to update its connections: without this call a subscriber started after the last
    /// sample of a rarely published topic (the planner's path, a goal) never sees it, and a
    /// restarted controller would wait for a path forever. Publishers of such topics call it
    /// on every wake of their loop; it is cheap when nothing changed.
    pub fn update_connections(&self) -> Result<(), IpcError> {
        // The set is read before the update: a subscriber that joins between the two gets
        // the history now and its wake-up at the next call, never a wake-up without history.
        // A fingerprint of the set, not the count: one subscriber leaving as another joins
        // (a restarted process) leaves the count as it was.
        let now = subscriber_fingerprint(&self.service);
        self.publisher
            .update_connections()
            .map_err(|e| IpcError::new(IpcErrorKind::Send, T::SERVICE, e))?;
        let before = self.subscribers.replace(now);
        if now != before && T::HISTORY > 0 && self.seq.get() > 0 {
            self.notifier
                .notify()
                .map_err(|e| IpcError::new(IpcErrorKind::Notify, T::SERVICE, e))?;
        }
        Ok(())
    }
}

/// An order-independent fingerprint of a topic's subscriber set (their unique ids mixed and
/// summed, plus the count); changes when any subscriber joins or leaves. No allocation.
fn subscriber_fingerprint<T: Topic>(service: &PubSubFactory<ipc::Service, T, ()>) -> u128 {
    let mut sum: u128 = 0;
    let mut count: u128 = 0;
    service.dynamic_config().list_subscribers(|d| {
        // SplitMix-style mixing of both halves, so that ids close in value spread apart.
        let id = d.subscriber_id.value();
        let mix = |x: u64| {
            let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        let h = (u128::from(mix(id as u64)) << 64) | u128::from(mix((id >> 64) as u64 ^ 0x5555));
        sum = sum.wrapping_add(h);
        count += 1;
        CallbackProgression::Continue
    });
    sum.wrapping_add(count)
}

/// A received sample, still in shared memory (zero-copy); dereferences to `T`.
pub struct Received<T: Topic> {
    sample: Sample<ipc::Service, T, ()>,
}

impl<T: Topic> Deref for Received<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.sample.payload()
    }
}

impl<T: Topic> fmt::Debug for Received<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_tuple("Received")
            .field(self.sample.payload())
            .finish()
    }
}

impl<T: Topic> Received<T> {
    /// Address of the payload: inside the shared-memory segment, not a copy.
    pub fn payload_address(&self) -> usize {
        core::ptr::from_ref(self.sample.payload()) as usize
    }
}

/// Receives `T` and listens to its event.
pub struct Subscriber<T: Topic> {
    subscriber: RawSubscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    /// Publisher and sequence number of the last sample received.
    last: core::cell::Cell<Option<(UniquePublisherId, u64)>>,
    lost: core::cell::Cell<u64>,
}

impl<T: Topic> fmt::Debug for Subscriber<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Subscriber")
            .field("topic", &T::SERVICE)
            .finish()
    }
}

impl<T: Topic> Subscriber<T> {
    /// The next sample, if one is queued.
    pub fn try_recv(&self) -> Result<Option<Received<T>>, IpcError> {
        let sample = self
            .subscriber
            .receive()
            .map_err(|e| IpcError::new(IpcErrorKind::Receive, T::SERVICE, e))?;
        let Some(sample) = sample else {
            return Ok(None);
        };
        let publisher = sample.header().publisher_id();
        let seq = sample.payload().header().seq;
        if let Some((last_pub, last_seq)) = self.last.get() {
            // Gaps from the same publisher are samples the queue overwrote. A new
            // publisher (a restarted process) starts its own count.
            if last_pub == publisher && seq > last_seq.wrapping_add(1) {
                self.lost.set(self.lost.get() + (seq - last_seq - 1));
            }
        }
        self.last.set(Some((publisher, seq)));
        Ok(Some(Received { sample }))
    }

    /// Samples lost so far: overwritten in the queue before this subscriber received them
    /// (its reader was too slow for the topic's [`Topic::BUFFER`]).
    pub fn lost(&self) -> u64 {
        self.lost.get()
    }

    /// Receives every queued sample and returns the newest (older ones are dropped).
    pub fn latest(&self) -> Result<Option<Received<T>>, IpcError> {
        let mut last = None;
        while let Some(s) = self.try_recv()? {
            last = Some(s);
        }
        Ok(last)
    }

    /// Waits up to `timeout` for the topic's event, then returns the next sample if any.
    /// For processes and tests that wait on a single topic; several topics go through a
    /// [`Selector`].
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<Received<T>>, IpcError> {
        if let Some(s) = self.try_recv()? {
            return Ok(Some(s));
        }
        // Below a microsecond the listener's timeout would round to zero, which for a socket
        // receive timeout means "no timeout": block until the next event. Nothing to wait for.
        if timeout < Duration::from_micros(1) {
            return Ok(None);
        }
        self.listener
            .timed_wait(|_| {}, timeout)
            .map_err(|e| IpcError::new(IpcErrorKind::Receive, T::SERVICE, e))?;
        self.drain_events();
        self.try_recv()
    }

    /// True if a sample is queued.
    pub fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(false)
    }

    /// Consumes the topic's pending event notifications.
    pub fn drain_events(&self) {
        let _ = self.listener.try_wait(|_| {});
    }
}

/// Anything a [`Selector`] can wait on: a subscriber of any topic.
pub trait Waitable {
    /// What the WaitSet attaches to: the topic's event listener, or a file descriptor.
    fn attachment(&self) -> &dyn Attachable;
    /// True if data is queued (used by the spinning strategy).
    fn has_samples(&self) -> bool;
    /// The service name or device, for logs.
    fn topic(&self) -> &str;
    /// Consumes pending wake-ups before the callback runs (an event listener's
    /// notifications; nothing for a file descriptor, whose data the callback reads).
    fn drain(&self);
}

/// Something an iceoryx2 WaitSet can wait on.
pub trait Attachable: SynchronousMultiplexing + fmt::Debug {}
impl<T: SynchronousMultiplexing + fmt::Debug> Attachable for T {}

impl<T: Topic> Waitable for Subscriber<T> {
    fn attachment(&self) -> &dyn Attachable {
        &self.listener
    }
    fn has_samples(&self) -> bool {
        Subscriber::has_samples(self)
    }
    fn topic(&self) -> &str {
        T::SERVICE
    }
    fn drain(&self) {
        self.drain_events();
    }
}

/// A file descriptor that a [`Selector`] waits on beside the topics: a CAN socket, a
/// serial port, a TCP stream. Readable data wakes the selector ([`Wake::Data`]); the
/// callback reads it. The descriptor is borrowed, not owned: it must stay open while the
/// selector is attached to it.
#[derive(Debug)]
pub struct FdSource {
    fd: FdHandle,
    name: String,
}

#[derive(Debug)]
struct FdHandle(FileDescriptor);

impl FileDescriptorBased for FdHandle {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.0
    }
}

impl SynchronousMultiplexing for FdHandle {}

impl FdSource {
    /// Wraps the open descriptor `fd` of `source` (named `name` in logs).
    pub fn new(source: &impl std::os::fd::AsRawFd, name: &str) -> Result<Self, IpcError> {
        let raw = source.as_raw_fd();
        let fd = FileDescriptor::non_owning_new(raw).ok_or_else(|| IpcError {
            kind: IpcErrorKind::WaitSet,
            topic: "",
            detail: format!("{name}: file descriptor {raw} is not open"),
        })?;
        Ok(Self {
            fd: FdHandle(fd),
            name: name.to_string(),
        })
    }
}

impl Waitable for FdSource {
    fn attachment(&self) -> &dyn Attachable {
        &self.fd
    }
    fn has_samples(&self) -> bool {
        false
    }
    fn topic(&self) -> &str {
        &self.name
    }
    fn drain(&self) {}
}

/// How a [`Selector`] waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitStrategy {
    /// Sleep in the WaitSet until an event or a deadline (cheap on CPU; a sleeping receiver
    /// pays the CPU's wake-up time, about 50 us on a virtual machine).
    #[default]
    Block,
    /// Busy-poll the attached subscribers for up to the given time, then sleep as `Block`
    /// does. For the latency-critical hops of the control chain.
    SpinThenBlock(Duration),
    /// For a topic that comes once per `period` (the odometry of every SYNC, the pose after
    /// it): sleep in the WaitSet until `lead` before the next sample is due (one `period`
    /// after the last one of the first attached topic was taken), then busy-poll until it
    /// arrives or `2 * lead` passed, then sleep as `Block` does. The receiver is awake when
    /// its sample comes and pays no wake-up, for about `2 * lead / period` of a CPU. Before
    /// the first sample, and for the other topics, it waits as `Block` does.
    SpinWindow {
        /// The paced topic's period.
        period: Duration,
        /// How long before the sample is due the spinning starts.
        lead: Duration,
    },
}

/// Index of a topic attached to a [`Selector`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TopicId(usize);

/// Why a [`Selector`] woke its callback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// The topic has data (its event was notified); receive until `try_recv` is empty.
    Data(TopicId),
    /// The topic's deadline passed without an event: its publisher is late or gone.
    Missed(TopicId),
    /// An interval attached with [`Selector::attach_interval`] elapsed.
    Tick(TopicId),
}

/// How a [`Selector::wait`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitOutcome {
    /// The callback was called at least once.
    Woke,
    /// The timeout passed with nothing to report.
    TimedOut,
    /// SIGINT or SIGTERM was received: the process should stop.
    Shutdown,
}

/// The iceoryx2 WaitSet a [`Selector`] attaches to. Create it first, in the same scope.
pub struct WaitSet {
    inner: iceoryx2::waitset::WaitSet<ipc::Service>,
}

impl fmt::Debug for WaitSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("WaitSet")
            .field("attached", &self.inner.len())
            .finish()
    }
}

impl WaitSet {
    /// Creates a WaitSet that reports SIGINT/SIGTERM as [`WaitOutcome::Shutdown`].
    pub fn new() -> Result<Self, IpcError> {
        let inner = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| IpcError::new(IpcErrorKind::WaitSet, "", e))?;
        Ok(Self { inner })
    }

    /// A selector over this WaitSet; attach the topics to it.
    pub fn selector<'w, 'a>(&'w self, strategy: WaitStrategy) -> Selector<'w, 'a> {
        Selector {
            waitset: self,
            entries: Vec::new(),
            strategy,
            paced_at: core::cell::Cell::new(None),
        }
    }
}

enum Entry<'w, 'a> {
    /// A topic or file descriptor.
    Source(WaitSetGuard<'w, 'a, ipc::Service>, &'a dyn Waitable),
    /// An interval (its guard borrows nothing but the WaitSet).
    Tick(WaitSetGuard<'w, 'static, ipc::Service>),
}

impl Entry<'_, '_> {
    fn source(&self) -> Option<&dyn Waitable> {
        match self {
            Entry::Source(_, s) => Some(*s),
            Entry::Tick(_) => None,
        }
    }
}

/// Waits on several topics at once, each with an optional deadline.
///
/// ```no_run
/// # use agv_ipc_types::{ipc::*, WheelOdometry, LaserScan};
/// # use core::time::Duration;
/// # fn main() -> Result<(), IpcError> {
/// let bus = Bus::open("estimator")?;
/// let odom = bus.subscriber::<WheelOdometry>()?;
/// let scan = bus.subscriber::<LaserScan>()?;
/// let ws = WaitSet::new()?;
/// let mut sel = ws.selector(WaitStrategy::Block);
/// let odom_id = sel.attach(&odom, Some(Duration::from_millis(30)))?;
/// let scan_id = sel.attach(&scan, None)?;
/// loop {
///     let outcome = sel.wait(Duration::from_secs(1), |wake| match wake {
///         Wake::Data(id) if id == odom_id => while let Ok(Some(s)) = odom.try_recv() { /* predict */ },
///         Wake::Data(id) if id == scan_id => while let Ok(Some(s)) = scan.try_recv() { /* update */ },
///         Wake::Missed(id) => eprintln!("{} is late", sel_topic(id)),
///         _ => {}
///     })?;
///     if outcome == WaitOutcome::Shutdown { break; }
/// }
/// # fn sel_topic(_: TopicId) -> &'static str { "" }
/// # Ok(()) }
/// ```
pub struct Selector<'w, 'a> {
    waitset: &'w WaitSet,
    entries: Vec<Entry<'w, 'a>>,
    strategy: WaitStrategy,
    /// When the first attached topic last woke the callback ([`WaitStrategy::SpinWindow`]).
    paced_at: core::cell::Cell<Option<Instant>>,
}

impl fmt::Debug for Selector<'_, '_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let topics: Vec<_> = self
            .entries
            .iter()
            .map(|e| e.source().map_or("(tick)", |s| s.topic()))
            .collect();
        f.debug_struct("Selector")
            .field("topics", &topics)
            .field("strategy", &self.strategy)
            .finish()
    }
}

impl<'w, 'a> Selector<'w, 'a> {
    /// Attaches a subscriber. With `deadline`, [`Wake::Missed`] is reported whenever that
    /// long passes without an event on the topic (the watchdog of its publisher).
    pub fn attach(
        &mut self,
        source: &'a dyn Waitable,
        deadline: Option<Duration>,
    ) -> Result<TopicId, IpcError> {
        let ws = &self.waitset.inner;
        let guard = match deadline {
            Some(d) => ws.attach_deadline(source.attachment(), d),
            None => ws.attach_notification(source.attachment()),
        }
        .map_err(|e| {
            IpcError::new(
                IpcErrorKind::WaitSet,
                "",
                format!("{}: {e:?}", source.topic()),
            )
        })?;
        self.entries.push(Entry::Source(guard, source));
        Ok(TopicId(self.entries.len() - 1))
    }

    /// Attaches a periodic tick: [`Wake::Tick`] every `period` (the cycle of a loop that
    /// also waits on topics, such as can-driver's SYNC).
    pub fn attach_interval(&mut self, period: Duration) -> Result<TopicId, IpcError> {
        let waitset: &'w WaitSet = self.waitset;
        let guard = waitset
            .inner
            .attach_interval(period)
            .map_err(|e| IpcError::new(IpcErrorKind::WaitSet, "", e))?;
        self.entries.push(Entry::Tick(guard));
        Ok(TopicId(self.entries.len() - 1))
    }

    /// The service name (or device name) of an attached topic; empty for a tick.
    pub fn topic(&self, id: TopicId) -> &str {
        self.entries
            .get(id.0)
            .and_then(|e| e.source())
            .map_or("", |s| s.topic())
    }

    /// Waits up to `timeout` for data or missed deadlines and calls `on` for each. The
    /// topic's event is consumed before `on` runs; `on` should receive every queued sample.
    ///
    /// SIGINT/SIGTERM end the wait with [`WaitOutcome::Shutdown`] at once when the signal
    /// lands on the waiting thread. In a process with several threads the kernel may deliver
    /// it to another thread; the stop is then seen when this wait's timeout ends, so loops
    /// that must stop promptly keep their timeout short (1 s or less).
    pub fn wait(
        &self,
        timeout: Duration,
        mut on: impl FnMut(Wake),
    ) -> Result<WaitOutcome, IpcError> {
        if shutdown_requested() {
            return Ok(WaitOutcome::Shutdown);
        }
        let mut timeout = timeout;
        let spin = match self.strategy {
            WaitStrategy::Block => None,
            WaitStrategy::SpinThenBlock(spin) => Some(spin),
            WaitStrategy::SpinWindow { period, lead } => {
                match self
                    .paced_at
                    .get()
                    .and_then(|t| (t + period).checked_sub(lead))
                {
                    None => None,
                    Some(window) => {
                        let entered = Instant::now();
                        if window.saturating_duration_since(entered) > timeout {
                            // The window is beyond this wait: an ordinary one.
                            return self.wait_once(timeout, &mut on);
                        }
                        match self.sleep_until(window, &mut on)? {
                            WaitOutcome::TimedOut => {}
                            outcome => return Ok(outcome),
                        }
                        timeout = timeout.saturating_sub(entered.elapsed());
                        Some(lead.saturating_mul(2))
                    }
                }
            }
        };
        if let Some(spin) = spin {
            let start = Instant::now();
            let budget = spin.min(timeout);
            let ready = loop {
                if let Some(i) = self
                    .entries
                    .iter()
                    .position(|e| e.source().is_some_and(|s| s.has_samples()))
                {
                    break Some(i);
                }
                if start.elapsed() >= budget {
                    break None;
                }
                core::hint::spin_loop();
            };
            timeout = timeout.saturating_sub(start.elapsed());
            if let Some(i) = ready {
                // The sample is there; its event follows within the publisher's next
                // instructions. Let the WaitSet see it (resets the deadline) without sleeping.
                let outcome = self.wait_once(Duration::ZERO, &mut on)?;
                if outcome != WaitOutcome::TimedOut {
                    return Ok(outcome);
                }
                self.note_wake(i);
                on(Wake::Data(TopicId(i)));
                return Ok(WaitOutcome::Woke);
            }
        }
        self.wait_once(timeout, &mut on)
    }

    /// Waits in the WaitSet until `window`, handling what comes meanwhile (then returns
    /// `Woke`); the last part, below the WaitSet's millisecond resolution, is a precise
    /// sleep. `TimedOut` when the window was reached with nothing to report.
    fn sleep_until(
        &self,
        window: Instant,
        on: &mut impl FnMut(Wake),
    ) -> Result<WaitOutcome, IpcError> {
        let until = window.saturating_duration_since(Instant::now());
        if until.is_zero() {
            return Ok(WaitOutcome::TimedOut);
        }
        // epoll rounds its timeout up to whole milliseconds: ask for a millisecond less.
        let coarse = until.saturating_sub(Duration::from_millis(1));
        if !coarse.is_zero() {
            let outcome = self.wait_once(coarse, on)?;
            if outcome != WaitOutcome::TimedOut {
                return Ok(outcome);
            }
        }
        let rest = window.saturating_duration_since(Instant::now());
        if !rest.is_zero() {
            std::thread::sleep(rest);
        }
        Ok(WaitOutcome::TimedOut)
    }

    /// Records a wake of the first attached topic (the paced one of `SpinWindow`).
    fn note_wake(&self, index: usize) {
        if index == 0 {
            self.paced_at.set(Some(Instant::now()));
        }
    }

    fn wait_once(
        &self,
        timeout: Duration,
        on: &mut impl FnMut(Wake),
    ) -> Result<WaitOutcome, IpcError> {
        let mut woke = false;
        let result = self.waitset.inner.wait_and_process_once_with_timeout(
            |id| {
                for (i, e) in self.entries.iter().enumerate() {
                    let guard = match e {
                        Entry::Source(g, _) => g,
                        Entry::Tick(g) => {
                            if id.has_event_from(g) {
                                woke = true;
                                on(Wake::Tick(TopicId(i)));
                                break;
                            }
                            continue;
                        }
                    };
                    if id.has_event_from(guard) {
                        woke = true;
                        if let Some(source) = e.source() {
                            source.drain();
                        }
                        self.note_wake(i);
                        on(Wake::Data(TopicId(i)));
                        break;
                    } else if id.has_missed_deadline(guard) {
                        woke = true;
                        on(Wake::Missed(TopicId(i)));
                        break;
                    }
                }
                CallbackProgression::Continue
            },
            timeout,
        );
        match result {
            Ok(WaitSetRunResult::TerminationRequest) => {
                request_shutdown();
                Ok(WaitOutcome::Shutdown)
            }
            Ok(WaitSetRunResult::Interrupt) => {
                // A signal interrupted the wait; it is a stop request only if it was
                // SIGINT/SIGTERM (iceoryx2 recorded which).
                if shutdown_requested() {
                    Ok(WaitOutcome::Shutdown)
                } else if woke {
                    Ok(WaitOutcome::Woke)
                } else {
                    Ok(WaitOutcome::TimedOut)
                }
            }
            Ok(_) if woke => Ok(WaitOutcome::Woke),
            Ok(_) => Ok(WaitOutcome::TimedOut),
            Err(e) => Err(IpcError::new(IpcErrorKind::WaitSet, "", e)),
        }
    }
}
