//! The bus of a process: its iceoryx2 node, the typed publishers and subscribers of the
//! contract's topics, the domains, the clean-up of what dead processes left, and shutdown.

use core::fmt;
use core::ops::Deref;
use core::time::Duration;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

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
use iceoryx2_bb_posix::signal::SignalHandler;

use agv_ipc_types::Topic;

use crate::clock::monotonic_ns;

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
        Err(IpcError::ours(
            IpcErrorKind::Node,
            "",
            format!(
                "invalid domain {domain:?} (from {DOMAIN_ENV}): use 1 to 32 characters of A-Z a-z 0-9 _ -"
            ),
        ))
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

/// An error of the IPC layer: what failed, on which topic, and iceoryx2's reason (kept as
/// the error's [`source`](std::error::Error::source)).
#[derive(Debug, Clone)]
pub struct IpcError {
    pub(crate) kind: IpcErrorKind,
    pub(crate) topic: &'static str,
    pub(crate) detail: String,
    pub(crate) source: Option<Arc<dyn std::error::Error + Send + Sync>>,
}

impl IpcError {
    /// The error `kind` on `topic` caused by iceoryx2's (or the OS's) `source`.
    pub(crate) fn new(
        kind: IpcErrorKind,
        topic: &'static str,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        Self {
            kind,
            topic,
            // iceoryx2's errors are enums whose Debug form is their name (`IncompatibleTypes`),
            // the most telling text a field engineer gets from it.
            detail: format!("{source:?}"),
            source: Some(Arc::new(source)),
        }
    }

    /// The error `kind` on `topic` found by this layer itself (no underlying error).
    pub(crate) fn ours(kind: IpcErrorKind, topic: &'static str, detail: String) -> Self {
        Self {
            kind,
            topic,
            detail,
            source: None,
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

impl std::error::Error for IpcError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source
            .as_deref()
            .map(|e| e as &(dyn std::error::Error + 'static))
    }
}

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
    /// handling so that [`shutdown_requested`] and [`Selector::wait`](crate::Selector::wait) see a stop request.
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

    /// Opens `T`'s topic for receiving, with a listener of its event: the subscriber can
    /// wake a WaitSet ([`crate::Selector::attach`]) or wait ([`Subscriber::recv_timeout`]).
    /// Every publication of the topic notifies it (one datagram per listener).
    pub fn subscriber<T: Topic>(&self) -> Result<Subscriber<T>, IpcError> {
        self.subscriber_impl(None, true)
    }

    /// Opens `T`'s topic for receiving by polling only: no listener, so the topic's
    /// publishers do not notify it (each listener costs every publication a datagram and
    /// the wake-up it causes, on the control loop's path) and it cannot be attached to a
    /// WaitSet. For readers that look at a topic on their own clock: the launcher's topic
    /// ages, the benchmarks, command-line tools.
    pub fn polling_subscriber<T: Topic>(&self) -> Result<Subscriber<T>, IpcError> {
        self.subscriber_impl(None, false)
    }

    /// Listeners of `T`'s topic's event right now, in every process of the domain: what
    /// each publication notifies.
    pub fn listeners<T: Topic>(&self) -> Result<usize, IpcError> {
        Ok(self
            .event::<T>(None)?
            .dynamic_config()
            .number_of_listeners())
    }

    /// Opens instance `instance` of `T`'s topic for receiving (see [`Bus::publisher_at`]).
    pub fn subscriber_at<T: Topic>(&self, instance: &str) -> Result<Subscriber<T>, IpcError> {
        self.subscriber_impl(Some(instance), true)
    }

    fn subscriber_impl<T: Topic>(
        &self,
        instance: Option<&str>,
        listen: bool,
    ) -> Result<Subscriber<T>, IpcError> {
        let subscriber = self
            .pubsub::<T>(instance)?
            .subscriber_builder()
            .create()
            .map_err(|e| IpcError::new(IpcErrorKind::CreatePort, T::SERVICE, e))?;
        let listener = if listen {
            let l = self
                .event::<T>(instance)?
                .listener_builder()
                .create()
                .map_err(|e| IpcError::new(IpcErrorKind::CreatePort, T::SERVICE, e))?;
            Some(l)
        } else {
            None
        };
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

/// How often [`Subscriber::recv_timeout`] of a polling subscriber looks for a sample.
const POLL_PERIOD: Duration = Duration::from_millis(1);

/// Receives `T` and (unless it polls) listens to its event.
pub struct Subscriber<T: Topic> {
    subscriber: RawSubscriber<ipc::Service, T, ()>,
    /// `None` for a polling subscriber ([`Bus::polling_subscriber`]).
    pub(crate) listener: Option<Listener<ipc::Service>>,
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
    /// [`Selector`](crate::Selector).
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<Received<T>>, IpcError> {
        if let Some(s) = self.try_recv()? {
            return Ok(Some(s));
        }
        // Below a microsecond the listener's timeout would round to zero, which for a socket
        // receive timeout means "no timeout": block until the next event. Nothing to wait for.
        if timeout < Duration::from_micros(1) {
            return Ok(None);
        }
        let Some(listener) = &self.listener else {
            // A polling subscriber: look every millisecond until the timeout.
            let until = std::time::Instant::now() + timeout;
            loop {
                let left = until.saturating_duration_since(std::time::Instant::now());
                std::thread::sleep(POLL_PERIOD.min(left));
                if let Some(s) = self.try_recv()? {
                    return Ok(Some(s));
                }
                if std::time::Instant::now() >= until {
                    return Ok(None);
                }
            }
        };
        listener
            .timed_wait(|_| {}, timeout)
            .map_err(|e| IpcError::new(IpcErrorKind::Receive, T::SERVICE, e))?;
        self.drain_events();
        self.try_recv()
    }

    /// True if a sample is queued.
    pub fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(false)
    }

    /// Consumes the topic's pending event notifications (none for a polling subscriber).
    pub fn drain_events(&self) {
        if let Some(l) = &self.listener {
            let _ = l.try_wait(|_| {});
        }
    }

    /// True if this subscriber has a listener of the topic's event (it was opened with
    /// [`Bus::subscriber`], not [`Bus::polling_subscriber`]).
    pub fn listens(&self) -> bool {
        self.listener.is_some()
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn an_error_keeps_its_source_and_names_the_topic() {
        let cause = std::io::Error::new(std::io::ErrorKind::PermissionDenied, "shm");
        let e = IpcError::new(IpcErrorKind::OpenService, "agv/v1/goal", cause);
        assert_eq!(e.kind(), IpcErrorKind::OpenService);
        assert!(
            e.to_string()
                .starts_with("agv/v1/goal: cannot open the publish-subscribe service: ")
        );
        let source = e.source().expect("the cause is kept");
        assert_eq!(source.to_string(), "shm");
        let ours = Bus::open_in("ipc-error-test", Some("bad domain /")).expect_err("bad domain");
        assert_eq!(ours.kind(), IpcErrorKind::Node);
        assert!(ours.source().is_none());
        assert!(ours.to_string().contains("invalid domain"), "{ours}");
    }
}
