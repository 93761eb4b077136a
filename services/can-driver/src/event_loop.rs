//! The loop around [`Core`]: one WaitSet waits on the CAN interface, the WheelCommand and
//! LaserScan topics and the SYNC time ([`SyncClock`]); each wake-up hands what arrived to the
//! core with the time and sends and publishes what it returns. On a stop request the loop
//! ends and [`EventLoop::controlled_stop`] brings the wheels to rest.
//!
//! - A WheelCommand goes to the drives' RPDOs as soon as it arrives, and is answered with a
//!   [`CommandReceipt`] ([`receipt`]).
//! - Every LaserScan is judged by the protective field at once; a stop's RPDOs go out
//!   before the field's state is published.
//! - Every SYNC time: [`Core::on_tick`], its frames sent as one burst (the SYNC last), then
//!   the odometry, the drive status and a changed field published; every 10th cycle the
//!   field's publisher connects to late subscribers, which then get the last state.
//! - A sample that could not be published is logged once per wake-up (warn); the core's
//!   events are logged after every wake-up ([`Event::log`](crate::Event::log)).
//!
//! The hot path neither allocates (one frame buffer, reused) nor logs at info level.

use std::time::{Duration, Instant};

use agv_can::{CanEvent, CanTransport};
use agv_canopen::Frame;
use agv_ipc::clock::monotonic_ns;
use agv_ipc::{IpcError, TopicId, WaitOutcome, WaitSet, Wake, shutdown_requested};
use agv_ipc_types::{WheelCommand, bench::CommandReceipt};
use tracing::{error, warn};

use crate::sync_clock::{SyncClock, Timing};
use crate::{Core, Ports};

/// Why the loop ended other than by a stop request.
#[derive(Debug, Clone)]
pub enum LoopError {
    /// The WaitSet could not be created.
    WaitSet(IpcError),
    /// The CAN interface or a topic could not be attached to the WaitSet.
    Attach(IpcError),
    /// Waiting on the WaitSet failed.
    Wait(IpcError),
}

impl std::fmt::Display for LoopError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::WaitSet(e) => write!(f, "{e}"),
            Self::Attach(e) => write!(f, "cannot attach to the WaitSet: {e}"),
            Self::Wait(e) => write!(f, "WaitSet failed: {e}"),
        }
    }
}

impl std::error::Error for LoopError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::WaitSet(e) | Self::Attach(e) | Self::Wait(e) => Some(e),
        }
    }
}

/// The age of a sample whose header says `origin_ns` at `now_ns` (both CLOCK_MONOTONIC), s;
/// 0 for a sample without an origin (`origin_ns` 0).
pub fn age_s(origin_ns: u64, now_ns: u64) -> f64 {
    if origin_ns == 0 {
        0.0
    } else {
        now_ns.saturating_sub(origin_ns) as f64 / 1e9
    }
}

/// The receipt of `command`, taken at `received_ns`: its sequence number and stamp, and its
/// origin in the header (the benchmark's end-to-end latency).
pub fn receipt(command: &WheelCommand, received_ns: u64) -> CommandReceipt {
    let mut r = CommandReceipt {
        command_seq: command.header.seq,
        command_stamp_ns: command.header.stamp_ns,
        received_ns,
        ..CommandReceipt::default()
    };
    r.header.origin_ns = command.header.origin_ns;
    r
}

/// The core, the CAN interface and the topics, on the core's one time base.
pub struct EventLoop<'a> {
    core: Core,
    transport: &'a dyn CanTransport,
    ports: &'a Ports,
    /// The core's time base, for the run and for the stop.
    clock: Instant,
    /// The frames to send, reused.
    out: Vec<Frame>,
    publish_failed: bool,
}

impl std::fmt::Debug for EventLoop<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EventLoop")
            .field("core", &self.core)
            .field("interface", &self.transport.interface())
            .finish_non_exhaustive()
    }
}

/// The WaitSet's ids of the loop's three sources.
#[derive(Clone, Copy)]
struct Ids {
    can: TopicId,
    cmd: TopicId,
    scan: TopicId,
}

impl<'a> EventLoop<'a> {
    /// The loop of `core` on `transport` and `ports`; its time base starts now. The field's
    /// first state is published at once, so that a subscriber knows it from the start.
    pub fn new(core: Core, transport: &'a dyn CanTransport, ports: &'a Ports) -> Self {
        if let Some(f) = core.field() {
            let _ = ports.field.publish(f);
        }
        Self {
            core,
            transport,
            ports,
            clock: Instant::now(),
            out: Vec::with_capacity(64),
            publish_failed: false,
        }
    }

    /// The core.
    pub fn core(&self) -> &Core {
        &self.core
    }

    fn now_s(&self) -> f64 {
        self.clock.elapsed().as_secs_f64()
    }

    /// Runs until a stop request (`Ok`) or a failure of the WaitSet.
    pub fn run(&mut self, timing: Timing) -> Result<(), LoopError> {
        let ws = WaitSet::new().map_err(LoopError::WaitSet)?;
        let transport = self.transport;
        let ports = self.ports;
        let mut sel = ws.selector(timing.strategy());
        let ids = Ids {
            can: sel
                .attach(transport.waitable(), None)
                .map_err(LoopError::Attach)?,
            cmd: sel
                .attach(&ports.commands, None)
                .map_err(LoopError::Attach)?,
            scan: sel.attach(&ports.scans, None).map_err(LoopError::Attach)?,
        };
        let period = Duration::from_secs_f64(self.core.params().period_s);
        let mut sync = SyncClock::new(period, timing.sync_lead_us, Instant::now() + period);
        let mut ticks: u64 = 0;
        loop {
            let timeout = sync.wait_timeout();
            match sel.wait(timeout, |wake| self.on_wake(ids, wake)) {
                Ok(WaitOutcome::Shutdown) => break,
                Ok(_) => {}
                Err(e) => return Err(LoopError::Wait(e)),
            }
            if sync.due(Instant::now()) {
                self.tick();
                // A subscriber that started after the last field state (`agv status`, a
                // restarted controller) gets it now, not only with the next scan; every
                // 10th cycle, after the SYNC went out.
                ticks = ticks.wrapping_add(1);
                if ticks.is_multiple_of(10) {
                    self.publish_failed |= ports.field.update_connections().is_err();
                }
                sync.advance(Instant::now());
            }
            if std::mem::take(&mut self.publish_failed) {
                warn!("a sample could not be published");
            }
            self.log_events();
            if shutdown_requested() {
                break;
            }
        }
        Ok(())
    }

    /// The stop on SIGTERM / SIGINT: the cycle goes on (SYNC, TPDOs, heartbeat) with target
    /// 0 until the core says every wheel is at rest (then shutdown 0x0006) or its bound
    /// passed (then quick stop 0x0002). The WaitSet reports only the shutdown from now on,
    /// so this loop waits on the transport alone. A watchdog of the bound plus 1 s ends it
    /// whatever happens.
    pub fn controlled_stop(&mut self) {
        let params = *self.core.params();
        let watchdog = Instant::now() + Duration::from_secs_f64(params.stop_timeout_s + 1.0);
        self.core.begin_stop(self.now_s());
        let mut sync = SyncClock::new(Duration::from_secs_f64(params.period_s), 0, Instant::now());
        loop {
            loop {
                let wait = sync.next().saturating_duration_since(Instant::now());
                if wait.is_zero() {
                    break;
                }
                match self.transport.recv(wait) {
                    Ok(Some(CanEvent::Frame(f))) => {
                        let Ok(f) = Frame::try_from(&f) else { continue };
                        self.out.clear();
                        let now_s = self.now_s();
                        if let Some(o) = self.core.on_frame(now_s, &f, &mut self.out) {
                            let _ = self.ports.odom.publish(&o);
                        }
                        self.send_out();
                    }
                    Ok(Some(CanEvent::Error(e))) => self.core.on_bus_error(&e),
                    Ok(None) => {}
                    Err(e) => {
                        error!(%e, "CAN receive failed during the stop");
                        break;
                    }
                }
            }
            self.tick();
            self.publish_failed = false;
            self.log_events();
            if self.core.stop_done() {
                break;
            }
            if Instant::now() >= watchdog {
                error!(
                    bound_s = params.stop_timeout_s + 1.0,
                    "stop not finished within its bound: leaving the drives as they are \
                     (their consumer heartbeat reacts when the master's heartbeat stops)"
                );
                break;
            }
            sync.advance(Instant::now());
        }
    }

    /// One control period: the tick's frames (the SYNC last), then its samples.
    fn tick(&mut self) {
        self.out.clear();
        let now_s = self.now_s();
        let t = self.core.on_tick(now_s, monotonic_ns(), &mut self.out);
        self.send_out();
        // The SYNC is the tick's last frame: stamp the odometry when it has gone out.
        self.core.sync_sent(monotonic_ns());
        if let Some(o) = t.odometry {
            self.publish_failed |= self.ports.odom.publish(&o).is_err();
        }
        if let Some(s) = t.status {
            self.publish_failed |= self.ports.status.publish(&s).is_err();
        }
        if let Some(f) = t.field {
            self.publish_failed |= self.ports.field.publish(&f).is_err();
        }
    }

    fn on_wake(&mut self, ids: Ids, wake: Wake) {
        self.out.clear();
        match wake {
            Wake::Data(id) if id == ids.can => self.on_frames(),
            Wake::Data(id) if id == ids.cmd => self.on_commands(),
            Wake::Data(id) if id == ids.scan => self.on_scans(),
            _ => {}
        }
        self.send_out();
    }

    /// Every frame queued on the interface; their answers go out after the last.
    fn on_frames(&mut self) {
        loop {
            match self.transport.recv(Duration::ZERO) {
                Ok(Some(CanEvent::Frame(f))) => {
                    let Ok(f) = Frame::try_from(&f) else { continue };
                    let now_s = self.now_s();
                    if let Some(o) = self.core.on_frame(now_s, &f, &mut self.out) {
                        self.publish_failed |= self.ports.odom.publish(&o).is_err();
                    }
                }
                Ok(Some(CanEvent::Error(e))) => self.core.on_bus_error(&e),
                Ok(None) | Err(_) => break,
            }
        }
    }

    /// Every queued command, each answered with its receipt.
    fn on_commands(&mut self) {
        let now_s = self.now_s();
        while let Ok(Some(c)) = self.ports.commands.try_recv() {
            let received_ns = monotonic_ns();
            let age = age_s(c.header.origin_ns, received_ns);
            self.core.on_command(now_s, age, &c, &mut self.out);
            self.publish_failed |= self
                .ports
                .receipts
                .publish(&receipt(&c, received_ns))
                .is_err();
        }
    }

    /// Every queued scan, judged at once.
    fn on_scans(&mut self) {
        while let Ok(Some(scan)) = self.ports.scans.try_recv() {
            let now_ns = monotonic_ns();
            let now_s = self.now_s();
            let age = age_s(scan.header.origin_ns, now_ns);
            let field = self.core.on_scan(now_s, age, &scan, &mut self.out);
            // A stop's RPDOs go out before the state is published.
            self.send_out();
            self.out.clear();
            if let Some(f) = field {
                self.publish_failed |= self.ports.field.publish(&f).is_err();
            }
        }
    }

    /// Sends the buffered frames in order as one burst: on the user-space bus each receiver
    /// is woken once for all of them (a drive process gets the RPDOs and the SYNC in one
    /// wake-up), on SocketCAN each goes on the wire at once. A frame that could not be sent,
    /// or a burst whose receivers could not be woken, counts as a send failure.
    fn send_out(&mut self) {
        if self.out.is_empty() {
            return;
        }
        for f in &self.out {
            if self
                .transport
                .send_deferred(&agv_can::CanFrame::from(f))
                .is_err()
            {
                self.core.on_send_failure();
            }
        }
        if self.transport.flush().is_err() {
            self.core.on_send_failure();
        }
    }

    fn log_events(&mut self) {
        for e in self.core.drain_events() {
            e.log();
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use agv_ipc_types::Header;

    #[test]
    fn a_sample_without_an_origin_has_age_zero_and_a_clock_step_back_too() {
        assert_eq!(age_s(0, 5_000_000_000), 0.0);
        assert_eq!(age_s(1_000_000_000, 1_250_000_000), 0.25);
        // The origin after now (another clock, a bad header): no negative age.
        assert_eq!(age_s(2_000_000_000, 1_000_000_000), 0.0);
    }

    #[test]
    fn a_receipt_names_its_command_and_keeps_its_origin() {
        let c = WheelCommand {
            header: Header {
                seq: 41,
                stamp_ns: 7_000,
                origin_ns: 6_500,
            },
            ..WheelCommand::default()
        };
        let r = receipt(&c, 9_000);
        assert_eq!(r.command_seq, 41);
        assert_eq!(r.command_stamp_ns, 7_000);
        assert_eq!(r.received_ns, 9_000);
        assert_eq!(r.header.origin_ns, 6_500);
    }
}
