//! can-driver: the SYNC clock of the vehicle and the CANopen master of its two wheel drives.
//!
//! One WaitSet waits on the CAN interface, the WheelCommand and LaserScan topics and the
//! SYNC interval; [`agv_can_driver::Core`] does the rest. A WheelCommand goes to the drives'
//! RPDOs as soon as it arrives; without a fresh one the drives are commanded zero velocity.
//! Every LaserScan is judged by the protective field at once, and a stop goes to the drives
//! with it; the field's state is published on `safety_field` after every scan and change.

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use agv_can::{CanEvent, CanTransport};
use agv_can_driver::{Core, Params};
use agv_canopen::Frame;
use agv_ipc::clock::monotonic_ns;
use agv_ipc::{Bus, Publisher, WaitOutcome, WaitSet, WaitStrategy, Wake, shutdown_requested};
use agv_ipc_types::{
    DriveStatus, LaserScan, SafetyField, WheelCommand, WheelOdometry, bench::CommandReceipt,
};
use clap::Parser;
use tracing::{error, info, warn};

/// The CANopen master of the wheel drives.
#[derive(Debug, Parser)]
#[command(name = "can-driver", version, about)]
struct Args {
    /// The vehicle configuration (`[control]` and `[devices.can]` are used).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
    /// Busy-poll for new frames and commands up to this many µs before sleeping (0: always
    /// sleep). Spinning saves the CPU's wake-up latency at the price of CPU time.
    #[arg(long, default_value_t = 0)]
    spin_us: u64,
    /// Wake this many µs before each SYNC and spin until its time (0: sleep until it, with
    /// nanosecond resolution). The SYNC period's jitter is then the spin's instead of the
    /// CPU's wake-up latency, as long as the wake-up takes less than the lead; costs the lead
    /// in CPU time every period.
    #[arg(long, default_value_t = 0)]
    sync_lead_us: u64,
    /// Run the loop SCHED_FIFO at this priority (1-99; 0: normal scheduling), where the
    /// machine permits it (CAP_SYS_NICE or RLIMIT_RTPRIO); else it runs on at normal
    /// scheduling, and says so. A SYNC timer woken on a busy CPU then runs at once instead
    /// of after another process's time slice (the SYNC's millisecond outliers).
    #[arg(long, default_value_t = 0)]
    sync_priority: u8,
}

fn main() -> ExitCode {
    // Install the SIGTERM / SIGINT latch first: a stop requested during start-up is then a
    // controlled stop too, not the default action (killed).
    let _ = shutdown_requested();
    let args = Args::parse();
    agv_runtime::init_logging("can-driver");
    let config = match agv_runtime::load_config(&args.config, "can-driver") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let params = match Params::from_config(&config) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("can-driver: configuration error: {e}");
            return ExitCode::from(agv_runtime::EXIT_BAD_CONFIG as u8);
        }
    };
    let interface = config.devices.can.interface.clone();
    let bus = match Bus::open("can-driver") {
        Ok(b) => b,
        Err(e) => {
            eprintln!("can-driver: {e}");
            return ExitCode::from(1);
        }
    };
    let ports = (
        bus.publisher::<WheelOdometry>(),
        bus.publisher::<DriveStatus>(),
        bus.subscriber::<WheelCommand>(),
        bus.publisher::<CommandReceipt>(),
        bus.subscriber::<LaserScan>(),
        bus.publisher::<SafetyField>(),
    );
    let (Ok(odom), Ok(status), Ok(commands), Ok(receipts), Ok(scans), Ok(field)) = ports else {
        eprintln!("can-driver: cannot open the topics");
        return ExitCode::from(1);
    };
    // The CAN interface may not be up yet (the vehicle is still booting): retry.
    let mut backoff = agv_runtime::Backoff::new(0.5, 5.0);
    let transport = loop {
        match agv_can::open(&interface) {
            Ok(t) => break t,
            Err(e) => {
                let d = backoff.next_delay_s();
                error!(%e, retry_in_s = d, "CAN interface unavailable");
                let end = Instant::now() + Duration::from_secs_f64(d);
                while Instant::now() < end {
                    if shutdown_requested() {
                        return ExitCode::SUCCESS;
                    }
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
        }
    };
    let mut core = match Core::new(params) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("can-driver: {e}");
            return ExitCode::from(agv_runtime::EXIT_BAD_CONFIG as u8);
        }
    };
    match agv_runtime::set_fifo_priority(args.sync_priority) {
        agv_runtime::Scheduling::Normal => {}
        agv_runtime::Scheduling::Fifo(p) => info!(priority = p, "SYNC loop runs SCHED_FIFO"),
        agv_runtime::Scheduling::Refused(e) => info!(
            priority = args.sync_priority,
            error = %e,
            "SCHED_FIFO not permitted here: the SYNC loop runs at normal scheduling"
        ),
    }
    info!(%interface, period_s = params.period_s, "can-driver started");
    match params.safety {
        Some(s) => info!(
            standstill_m = s.safety.protective_length_m(0.0),
            at_0_3_m_s_m = s.safety.protective_length_m(0.3),
            warning_extra_m = s.safety.warning_extra_m,
            warning_speed_m_s = s.safety.warning_speed_m_s,
            max_scan_age_s = s.safety.max_scan_age_s,
            "protective field on: every LaserScan judged; a beam in the protective field \
             sends target 0 to both drives, one in the warning field limits the forward \
             speed, no scan while moving stops"
        ),
        None => warn!(
            "protective field OFF ([safety] enabled = false): nothing stops the wheels for \
             what stands in front of them"
        ),
    }
    // The first state, so that a subscriber knows the field from the start.
    if let Some(f) = core.field() {
        let _ = field.publish(f);
    }
    let ports = Ports {
        odom: &odom,
        status: &status,
        commands: &commands,
        receipts: &receipts,
        scans: &scans,
        field: &field,
    };
    // The core's one time base, for the run and for the stop.
    let clock = Instant::now();
    let code = run(
        &mut core,
        transport.as_ref(),
        &ports,
        clock,
        params.period_s,
        Timing {
            spin_us: args.spin_us,
            sync_lead_us: args.sync_lead_us,
        },
    );
    // Whatever ended the loop, the wheels are brought to rest before the process exits.
    controlled_stop(&mut core, transport.as_ref(), &ports, clock, params);
    let stats = transport.stats();
    info!(
        tx_frames = stats.tx_frames,
        rx_frames = stats.rx_frames,
        rx_errors = stats.rx_errors,
        rx_lost = stats.rx_lost,
        "can-driver stopped"
    );
    code
}

/// The stop on SIGTERM / SIGINT: the cycle goes on (SYNC, TPDOs, heartbeat) with target 0
/// until the core says every wheel is at rest (then shutdown 0x0006) or its bound passed
/// (then quick stop 0x0002). The WaitSet reports only the shutdown from now on, so this loop
/// waits on the transport alone. A watchdog of the bound plus 1 s ends it whatever happens.
fn controlled_stop(
    core: &mut Core,
    transport: &dyn CanTransport,
    ports: &Ports<'_>,
    clock: Instant,
    params: Params,
) {
    let period = Duration::from_secs_f64(params.period_s);
    let watchdog = Instant::now() + Duration::from_secs_f64(params.stop_timeout_s + 1.0);
    core.begin_stop(clock.elapsed().as_secs_f64());
    let mut out = Vec::with_capacity(64);
    let mut next_sync = Instant::now();
    loop {
        loop {
            let wait = next_sync.saturating_duration_since(Instant::now());
            if wait.is_zero() {
                break;
            }
            match transport.recv(wait) {
                Ok(Some(CanEvent::Frame(f))) => {
                    let Ok(f) = Frame::try_from(&f) else { continue };
                    out.clear();
                    let now_s = clock.elapsed().as_secs_f64();
                    if let Some(o) = core.on_frame(now_s, &f, &mut out) {
                        let _ = ports.odom.publish(&o);
                    }
                    send_all(transport, core, &out);
                }
                Ok(Some(CanEvent::Error(e))) => core.on_bus_error(&e),
                Ok(None) => {}
                Err(e) => {
                    error!(%e, "CAN receive failed during the stop");
                    break;
                }
            }
        }
        out.clear();
        let t = core.on_tick(clock.elapsed().as_secs_f64(), monotonic_ns(), &mut out);
        send_all(transport, core, &out);
        core.sync_sent(monotonic_ns());
        if let Some(o) = t.odometry {
            let _ = ports.odom.publish(&o);
        }
        if let Some(s) = t.status {
            let _ = ports.status.publish(&s);
        }
        if let Some(f) = t.field {
            let _ = ports.field.publish(&f);
        }
        log_events(core);
        if core.stop_done() {
            break;
        }
        if Instant::now() >= watchdog {
            error!(
                bound_s = params.stop_timeout_s + 1.0,
                "stop not finished within its bound: leaving the drives as they are (their \
                 consumer heartbeat reacts when the master's heartbeat stops)"
            );
            break;
        }
        next_sync = next_sync_after(next_sync, period, Instant::now());
    }
}

/// Sends `frames` in order as one burst: on the user-space bus each receiver is woken once
/// for all of them (a drive process gets the RPDOs and the SYNC in one wake-up), on
/// SocketCAN each goes on the wire at once. A frame that could not be sent, or a burst whose
/// receivers could not be woken, counts as a send failure.
fn send_all(transport: &dyn CanTransport, core: &mut Core, frames: &[Frame]) {
    if frames.is_empty() {
        return;
    }
    for f in frames {
        if transport
            .send_deferred(&agv_can::CanFrame::from(f))
            .is_err()
        {
            core.on_send_failure();
        }
    }
    if transport.flush().is_err() {
        core.on_send_failure();
    }
}

fn log_events(core: &mut Core) {
    for e in core.drain_events() {
        e.log();
    }
}

/// The topics of the loop.
#[derive(Clone, Copy)]
struct Ports<'a> {
    odom: &'a Publisher<WheelOdometry>,
    status: &'a Publisher<DriveStatus>,
    commands: &'a agv_ipc::Subscriber<WheelCommand>,
    receipts: &'a Publisher<CommandReceipt>,
    scans: &'a agv_ipc::Subscriber<LaserScan>,
    field: &'a Publisher<SafetyField>,
}

/// What the loop's WaitSet callback works on: frames from the bus, commands.
struct WakeCtx<'a> {
    core: &'a mut Core,
    transport: &'a dyn CanTransport,
    ports: Ports<'a>,
    can_id: agv_ipc::TopicId,
    cmd_id: agv_ipc::TopicId,
    scan_id: agv_ipc::TopicId,
    clock: Instant,
    out: Vec<Frame>,
    publish_failed: bool,
}

impl WakeCtx<'_> {
    fn on_wake(&mut self, wake: Wake) {
        self.out.clear();
        let now_s = self.clock.elapsed().as_secs_f64();
        match wake {
            Wake::Data(id) if id == self.can_id => loop {
                match self.transport.recv(Duration::ZERO) {
                    Ok(Some(CanEvent::Frame(f))) => {
                        let Ok(f) = Frame::try_from(&f) else { continue };
                        let now_s = self.clock.elapsed().as_secs_f64();
                        if let Some(o) = self.core.on_frame(now_s, &f, &mut self.out) {
                            self.publish_failed |= self.ports.odom.publish(&o).is_err();
                        }
                    }
                    Ok(Some(CanEvent::Error(e))) => self.core.on_bus_error(&e),
                    Ok(None) => break,
                    Err(_) => break,
                }
            },
            Wake::Data(id) if id == self.cmd_id => {
                while let Ok(Some(c)) = self.ports.commands.try_recv() {
                    let received_ns = monotonic_ns();
                    let age_s = if c.header.origin_ns == 0 {
                        0.0
                    } else {
                        received_ns.saturating_sub(c.header.origin_ns) as f64 / 1e9
                    };
                    self.core.on_command(now_s, age_s, &c, &mut self.out);
                    let mut r = CommandReceipt {
                        command_seq: c.header.seq,
                        command_stamp_ns: c.header.stamp_ns,
                        received_ns,
                        ..CommandReceipt::default()
                    };
                    r.header.origin_ns = c.header.origin_ns;
                    self.publish_failed |= self.ports.receipts.publish(&r).is_err();
                }
            }
            Wake::Data(id) if id == self.scan_id => {
                while let Ok(Some(scan)) = self.ports.scans.try_recv() {
                    let now_ns = monotonic_ns();
                    let now_s = self.clock.elapsed().as_secs_f64();
                    let age_s = if scan.header.origin_ns == 0 {
                        0.0
                    } else {
                        now_ns.saturating_sub(scan.header.origin_ns) as f64 / 1e9
                    };
                    let field = self.core.on_scan(now_s, age_s, &scan, &mut self.out);
                    // A stop's RPDOs go out before the state is published.
                    if !self.out.is_empty() {
                        send_all(self.transport, self.core, &self.out);
                        self.out.clear();
                    }
                    if let Some(f) = field {
                        self.publish_failed |= self.ports.field.publish(&f).is_err();
                    }
                }
            }
            _ => {}
        }
        if !self.out.is_empty() {
            send_all(self.transport, self.core, &self.out);
        }
    }
}

/// How the loop waits.
#[derive(Debug, Clone, Copy)]
struct Timing {
    /// Busy-poll for frames and commands this long before sleeping, µs.
    spin_us: u64,
    /// Wake this long before a SYNC and spin to its time, µs.
    sync_lead_us: u64,
}

/// The next SYNC time after one at `due` (sent at `now`): one period later, on the grid. If
/// the loop fell behind (a stalled machine) so that this time has passed, the first grid time
/// after `now`: the SYNCs a stall missed are skipped, never sent in a burst.
fn next_sync_after(due: Instant, period: Duration, now: Instant) -> Instant {
    let next = due + period;
    if now < next {
        return next;
    }
    let behind = now.duration_since(next).as_nanos() / period.as_nanos().max(1);
    next + period * u32::try_from(behind.saturating_add(1)).unwrap_or(u32::MAX)
}

fn run(
    core: &mut Core,
    transport: &dyn CanTransport,
    ports: &Ports<'_>,
    clock: Instant,
    period_s: f64,
    timing: Timing,
) -> ExitCode {
    let Timing {
        spin_us,
        sync_lead_us,
    } = timing;
    let Ports {
        odom,
        status,
        commands,
        scans,
        field,
        ..
    } = *ports;
    let strategy = if spin_us > 0 {
        WaitStrategy::SpinThenBlock(Duration::from_micros(spin_us))
    } else {
        WaitStrategy::Block
    };
    let ws = match WaitSet::new() {
        Ok(w) => w,
        Err(e) => {
            eprintln!("can-driver: {e}");
            return ExitCode::from(1);
        }
    };
    let mut sel = ws.selector(strategy);
    let ids = (
        sel.attach(transport.waitable(), None),
        sel.attach(commands, None),
        sel.attach(scans, None),
    );
    let (Ok(can_id), Ok(cmd_id), Ok(scan_id)) = ids else {
        eprintln!("can-driver: cannot attach to the WaitSet");
        return ExitCode::from(1);
    };
    // The SYNC clock: absolute times on a grid of the period (no drift). The WaitSet (which
    // also wakes for frames and commands) times out in whole milliseconds, rounded up
    // (epoll), so it is used until FINE before the SYNC; the rest is a precise sleep, then
    // `lead` spun, then whatever arrived meanwhile is taken, then the cycle.
    const FINE: Duration = Duration::from_millis(2);
    let period = Duration::from_secs_f64(period_s);
    let lead = Duration::from_micros(sync_lead_us).min(period / 2);
    let mut next_sync = Instant::now() + period;
    let mut ticks: u64 = 0;
    let mut ctx = WakeCtx {
        core,
        transport,
        ports: *ports,
        can_id,
        cmd_id,
        scan_id,
        clock,
        out: Vec::with_capacity(64),
        publish_failed: false,
    };
    loop {
        let until_sync = next_sync.saturating_duration_since(Instant::now());
        let timeout = if until_sync > FINE {
            (until_sync - FINE).min(Duration::from_millis(500))
        } else {
            if until_sync > lead {
                std::thread::sleep(until_sync - lead);
            }
            while Instant::now() < next_sync {
                std::hint::spin_loop();
            }
            Duration::ZERO
        };
        let outcome = sel.wait(timeout, |wake| ctx.on_wake(wake));
        match outcome {
            Ok(WaitOutcome::Shutdown) => break,
            Ok(_) => {}
            Err(e) => {
                error!(%e, "WaitSet failed");
                return ExitCode::from(1);
            }
        }
        if Instant::now() >= next_sync {
            let out = &mut ctx.out;
            out.clear();
            let now_s = clock.elapsed().as_secs_f64();
            let t = ctx.core.on_tick(now_s, monotonic_ns(), out);
            send_all(transport, ctx.core, out);
            // The SYNC is the tick's last frame: stamp the odometry when it has gone out.
            ctx.core.sync_sent(monotonic_ns());
            if let Some(o) = t.odometry {
                ctx.publish_failed |= odom.publish(&o).is_err();
            }
            if let Some(s) = t.status {
                ctx.publish_failed |= status.publish(&s).is_err();
            }
            if let Some(f) = t.field {
                ctx.publish_failed |= field.publish(&f).is_err();
            }
            // A subscriber that started after the last field state (`agv status`, a
            // restarted controller) gets it now, not only with the next scan; every 10th
            // cycle, after the SYNC went out.
            ticks = ticks.wrapping_add(1);
            if ticks.is_multiple_of(10) {
                ctx.publish_failed |= field.update_connections().is_err();
            }
            next_sync = next_sync_after(next_sync, period, Instant::now());
        }
        if std::mem::take(&mut ctx.publish_failed) {
            warn!("a sample could not be published");
        }
        log_events(ctx.core);
        if shutdown_requested() {
            break;
        }
    }
    ExitCode::SUCCESS
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn the_sync_grid_does_not_drift_and_skips_what_a_stall_missed() {
        let t0 = Instant::now();
        let p = Duration::from_millis(10);
        let ms = Duration::from_millis;
        // Sent on time or a little late: the next grid time.
        assert_eq!(next_sync_after(t0, p, t0 + ms(1)), t0 + ms(10));
        assert_eq!(next_sync_after(t0, p, t0 + ms(9)), t0 + ms(10));
        // The SYNC due at 0 went out at 10 ms or later: the next one is the first grid time
        // after that, never one already past (that would send two back to back).
        assert_eq!(next_sync_after(t0, p, t0 + ms(10)), t0 + ms(20));
        assert_eq!(next_sync_after(t0, p, t0 + ms(15)), t0 + ms(20));
        // Stalled for 35 ms: the SYNCs at 10, 20 and 30 ms are skipped.
        assert_eq!(next_sync_after(t0, p, t0 + ms(35)), t0 + ms(40));
        for late in [1, 10, 15, 35, 1000] {
            assert!(next_sync_after(t0, p, t0 + ms(late)) > t0 + ms(late));
        }
    }
}
