//! The user-space virtual CAN bus: CAN frame semantics over iceoryx2 shared memory.
//!
//! For machines whose kernel has no SocketCAN (these CI machines): every endpoint publishes
//! the frames it sends on `agv/v1/can_bus/NAME` and receives all other endpoints' frames,
//! as nodes on one wire do. Like a CAN bus, frames from one sender arrive in the order sent;
//! unlike a CAN bus, there is no arbitration, so two senders' frames may interleave
//! differently at different receivers. Frames a slow receiver loses to its queue (256
//! frames) are counted in [`TransportStats::rx_lost`]. The frames of one cycle sent with
//! [`CanTransport::send_deferred`] and then [`CanTransport::flush`] wake each receiver once
//! for all of them (one event), not once per frame.

use core::cell::Cell;
use core::time::Duration;
use std::sync::atomic::{AtomicU64, Ordering};

use agv_ipc::{Bus, Publisher, Subscriber, Waitable};
use agv_ipc_types::rig::CanBusFrame;

use crate::frame::CanFrame;
use crate::transport::{CanError, CanErrorKind, CanEvent, CanTransport, TransportStats};

static ENDPOINTS: AtomicU64 = AtomicU64::new(0);

/// One endpoint on a named user-space bus.
pub struct UserBus {
    // Field order: ports before the bus they were opened from.
    publisher: Publisher<CanBusFrame>,
    subscriber: Subscriber<CanBusFrame>,
    _bus: Bus,
    interface: String,
    sender: u64,
    stats: Cell<TransportStats>,
    /// Frames were sent with `send_deferred` and no endpoint was woken for them yet.
    unflushed: Cell<bool>,
}

impl core::fmt::Debug for UserBus {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("UserBus")
            .field("interface", &self.interface)
            .field("stats", &self.stats)
            .finish()
    }
}

impl UserBus {
    /// Joins bus `name` (the `NAME` of `user:NAME`) in this process's domain
    /// ([`agv_ipc::DOMAIN_ENV`]).
    pub fn open(name: &str) -> Result<Self, CanError> {
        let domain = std::env::var(agv_ipc::DOMAIN_ENV)
            .ok()
            .filter(|d| !d.is_empty());
        Self::open_in(name, domain.as_deref())
    }

    /// Joins bus `name` in the given domain (`None`: the default domain).
    pub fn open_in(name: &str, domain: Option<&str>) -> Result<Self, CanError> {
        let interface = format!("{}{name}", crate::USER_BUS_PREFIX);
        let err = |e: agv_ipc::IpcError| CanError::new(CanErrorKind::Open, &interface, e);
        let n = ENDPOINTS.fetch_add(1, Ordering::Relaxed);
        let node = format!("can-{name}-{}-{n}", std::process::id());
        let bus = Bus::open_in(&node, domain).map_err(err)?;
        let publisher = bus.publisher_at::<CanBusFrame>(name).map_err(err)?;
        let subscriber = bus.subscriber_at::<CanBusFrame>(name).map_err(err)?;
        Ok(Self {
            publisher,
            subscriber,
            _bus: bus,
            sender: (u64::from(std::process::id()) << 32) | (n & 0xFFFF_FFFF),
            interface,
            stats: Cell::new(TransportStats::default()),
            unflushed: Cell::new(false),
        })
    }
}

impl UserBus {
    fn bump(&self, f: impl FnOnce(&mut TransportStats)) {
        let mut s = self.stats.get();
        f(&mut s);
        self.stats.set(s);
    }
}

impl UserBus {
    /// Queues `frame` at every endpoint, without waking them.
    fn enqueue(&self, frame: &CanFrame) -> Result<(), CanError> {
        let sender = self.sender;
        self.publisher
            .send_with(|s| {
                s.sender = sender;
                s.id_word = frame.raw_id();
                s.len = frame.len() as u8;
                let data = frame.data();
                s.data[..data.len()].copy_from_slice(data);
            })
            .map_err(|e| CanError::new(CanErrorKind::Send, &self.interface, e))?;
        self.bump(|s| s.tx_frames += 1);
        Ok(())
    }
}

impl CanTransport for UserBus {
    fn send(&self, frame: &CanFrame) -> Result<(), CanError> {
        self.enqueue(frame)?;
        self.unflushed.set(false);
        self.publisher
            .notify()
            .map_err(|e| CanError::new(CanErrorKind::Send, &self.interface, e))
    }

    fn send_deferred(&self, frame: &CanFrame) -> Result<(), CanError> {
        self.enqueue(frame)?;
        self.unflushed.set(true);
        Ok(())
    }

    fn flush(&self) -> Result<(), CanError> {
        if !self.unflushed.replace(false) {
            return Ok(());
        }
        self.publisher
            .notify()
            .map_err(|e| CanError::new(CanErrorKind::Send, &self.interface, e))
    }

    fn recv(&self, timeout: Duration) -> Result<Option<CanEvent>, CanError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let sample = if left.is_zero() {
                self.subscriber.try_recv()
            } else {
                self.subscriber.recv_timeout(left)
            }
            .map_err(|e| CanError::new(CanErrorKind::Receive, &self.interface, e))?;
            let lost = self.subscriber.lost();
            self.bump(|s| s.rx_lost = lost);
            let Some(s) = sample else {
                if left.is_zero() {
                    return Ok(None);
                }
                continue;
            };
            if s.sender == self.sender {
                continue;
            }
            let len = usize::from(s.len.min(8));
            let frame = CanFrame::from_raw(s.id_word, &s.data[..len])
                .map_err(|e| CanError::new(CanErrorKind::Receive, &self.interface, e))?;
            return Ok(Some(match frame.bus_error() {
                Some(err) => {
                    self.bump(|s| s.rx_errors += 1);
                    CanEvent::Error(err)
                }
                None => {
                    self.bump(|s| s.rx_frames += 1);
                    CanEvent::Frame(frame)
                }
            }));
        }
    }

    fn interface(&self) -> &str {
        &self.interface
    }

    fn stats(&self) -> TransportStats {
        self.stats.get()
    }

    fn waitable(&self) -> &dyn Waitable {
        &self.subscriber
    }
}
