//! Waiting on several topics and file descriptors at once: the iceoryx2 WaitSet behind a
//! [`Selector`] with a deadline per topic, and the wait strategies of the loops.

use core::fmt;
use core::time::Duration;
use std::time::Instant;

use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use iceoryx2_bb_posix::file_descriptor::{FileDescriptor, FileDescriptorBased};
use iceoryx2_bb_posix::file_descriptor_set::SynchronousMultiplexing;

use agv_ipc_types::Topic;

use crate::bus::{IpcError, IpcErrorKind, Subscriber, request_shutdown, shutdown_requested};

/// Anything a [`Selector`] can wait on: a subscriber of any topic.
pub trait Waitable {
    /// What the WaitSet attaches to: the topic's event listener, or a file descriptor;
    /// `None` for a polling subscriber ([`crate::Bus::polling_subscriber`]), which has no
    /// event to wait on.
    fn attachment(&self) -> Option<&dyn Attachable>;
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
    fn attachment(&self) -> Option<&dyn Attachable> {
        self.listener.as_ref().map(|l| l as &dyn Attachable)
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
        let fd = FileDescriptor::non_owning_new(raw).ok_or_else(|| {
            IpcError::ours(
                IpcErrorKind::WaitSet,
                "",
                format!("{name}: file descriptor {raw} is not open"),
            )
        })?;
        Ok(Self {
            fd: FdHandle(fd),
            name: name.to_string(),
        })
    }
}

impl Waitable for FdSource {
    fn attachment(&self) -> Option<&dyn Attachable> {
        Some(&self.fd)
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
/// # use agv_ipc::*;
/// # use agv_ipc_types::{WheelOdometry, LaserScan};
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
        let Some(attachment) = source.attachment() else {
            return Err(IpcError::ours(
                IpcErrorKind::WaitSet,
                "",
                format!(
                    "{}: a polling subscriber has no event to wait on (open it with Bus::subscriber to attach it)",
                    source.topic()
                ),
            ));
        };
        let guard = match deadline {
            Some(d) => ws.attach_deadline(attachment, d),
            None => ws.attach_notification(attachment),
        }
        .map_err(|e| IpcError {
            kind: IpcErrorKind::WaitSet,
            topic: "",
            detail: format!("{}: {e:?}", source.topic()),
            source: Some(std::sync::Arc::new(e)),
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
