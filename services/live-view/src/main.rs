//! live-view: the vehicle's topics live in Foxglove, a thin loop around
//! [`agv_live_view::Converter`].
//!
//! It starts the `foxglove` crate's WebSocket server on a loopback port of its own and listens
//! on `live_view.address` (default `127.0.0.1:8765`; `--address` overrides it) through
//! [`agv_live_view::front`], which accepts the protocol under both its names
//! (`foxglove.websocket.v1`, `foxglove.sdk.v1`); it advertises the
//! recording's channels ([`agv_live_view::channels`]), and one WaitSet waits on the 13 topics;
//! each sample received is converted for the channels a client is subscribed to and logged to
//! the server. It only subscribes: what it cannot keep up with is overwritten in its queues
//! (counted as lost) and never slows a publisher; the server's tasks run on one tokio worker
//! thread, and the process runs at niceness 10 (`--niceness`), below the control chain. With
//! `live_view.enabled = false` it exits at once (status 0). SIGTERM or SIGINT
//! stop it.

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use agv_ipc::{
    Bus, Subscriber, Topic, WaitOutcome, WaitSet, WaitStrategy, Wake, shutdown_requested,
};
use agv_ipc_types::{
    DriveStatus, Goal, LandmarkMap, LaserScan, NavPose, OccupancyGrid, Path, PoseEstimate,
    SafetyField, WheelCommand, WheelOdometry, rig::GroundTruth, rig::WalkerTruth,
};
use agv_live_view::{Converter, Sink, channels};
use agv_report::TopicSample;
use agv_report::safety::FieldGeometry;
use clap::Parser;
use foxglove::{ChannelBuilder, PartialMetadata, RawChannel, Schema, WebSocketServer};
use tracing::{debug, error, info, warn};

/// The live view: a Foxglove WebSocket server on the vehicle's topics.
#[derive(Debug, Parser)]
#[command(name = "live-view", version, about)]
struct Args {
    /// The vehicle configuration (`[live_view]`, `[vehicle]` and `[safety]` are used).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
    /// `IP:PORT` to listen on, instead of `live_view.address` (port 0: any free port).
    #[arg(long)]
    address: Option<SocketAddr>,
    /// When the address's port is taken (another process set on this machine), listen on
    /// any free port instead of failing (the port is logged). For the simulator's profile.
    #[arg(long)]
    any_port_if_busy: bool,
    /// Niceness of the process (0-19; 10 by default): the control chain's processes, at 0,
    /// take the CPU first when it is short.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(i32).range(0..=19))]
    niceness: i32,
    /// Wake at most this often (Hz; 0: at every sample). Samples queue between the wakes
    /// (the topics' buffers hold 80 ms or more of each) and are all forwarded at the next
    /// one: a viewer needs no sub-millisecond latency, and each wake-up of this process
    /// at every odometry, pose, command and truth sample competed with the control chain
    /// for the CPU at the very moments the chain runs.
    #[arg(long, default_value_t = 50.0)]
    max_wake_hz: f64,
}

/// Period of the info-level summary.
const SUMMARY_PERIOD: Duration = Duration::from_secs(30);

/// The server's channels, by [`channels`] index.
struct Server {
    channels: Vec<Arc<RawChannel>>,
}

impl Sink for Server {
    fn wants(&self, channel: usize) -> bool {
        self.channels.get(channel).is_some_and(|c| c.has_sinks())
    }
    fn log(&mut self, channel: usize, log_time_ns: u64, data: &[u8]) {
        if let Some(c) = self.channels.get(channel) {
            c.log_with_meta(data, PartialMetadata::with_log_time(log_time_ns));
        }
    }
}

/// The loop's counters.
#[derive(Default)]
struct Counters {
    samples: u64,
    messages: u64,
    receive_errors: u64,
}

/// Converts every queued sample of `sub` (stops at the first receive error).
fn drain<T: Topic>(
    sub: &Subscriber<T>,
    conv: &mut Converter,
    server: &mut Server,
    n: &mut Counters,
    wrap: impl for<'a> Fn(&'a T) -> TopicSample<'a>,
) {
    loop {
        match sub.try_recv() {
            Ok(Some(s)) => {
                n.samples += 1;
                n.messages += conv.convert(wrap(&s), server) as u64;
            }
            Ok(None) => return,
            Err(e) => {
                debug!(%e, "receive failed");
                n.receive_errors += 1;
                return;
            }
        }
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("live-view");
    let config = match agv_runtime::load_config(&args.config, "live-view") {
        Ok(c) => c,
        Err(code) => return code,
    };
    if !config.live_view.enabled {
        info!("live view disabled (live_view.enabled = false)");
        return ExitCode::SUCCESS;
    }
    let address = match args.address {
        Some(a) => a,
        None => match config.live_view.address.parse::<SocketAddr>() {
            Ok(a) => a,
            Err(e) => {
                eprintln!(
                    "live-view: configuration error: {}: live_view.address: {e}",
                    args.config.display()
                );
                return ExitCode::from(agv_runtime::EXIT_BAD_CONFIG as u8);
            }
        },
    };

    // Below the control chain, before any thread is started (each inherits it).
    // SAFETY: setpriority(2) takes plain integers and touches no memory of ours.
    let r = unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, args.niceness) };
    if r != 0 {
        warn!(
            niceness = args.niceness,
            error = %std::io::Error::last_os_error(),
            "cannot lower the priority; running at the default"
        );
    }
    // The server's tasks on one worker thread: the vehicle's cores stay the control loop's.
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("live-view-ws")
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("live-view: cannot start the server's runtime: {e}");
            return ExitCode::from(1);
        }
    };
    // The server on a loopback port of its own; clients reach it through the front on
    // `address`, which accepts both names of the protocol (agv_live_view::subprotocol).
    let handle = match WebSocketServer::new()
        .name(concat!("agv live-view ", env!("CARGO_PKG_VERSION")))
        .bind("127.0.0.1", 0)
        .tokio_runtime(runtime.handle())
        .start_blocking()
    {
        Ok(h) => h,
        Err(e) => {
            eprintln!("live-view: cannot start the WebSocket server on 127.0.0.1: {e}");
            return ExitCode::from(1);
        }
    };
    let upstream = SocketAddr::from(([127, 0, 0, 1], handle.port()));
    let (served, front) =
        match agv_live_view::front::start(&runtime, address, args.any_port_if_busy, upstream) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("live-view: {e} (live_view.address)");
                return ExitCode::from(1);
            }
        };

    let mut server = Server {
        channels: Vec::new(),
    };
    for c in channels() {
        let ch = ChannelBuilder::new(c.topic)
            .message_encoding("json")
            .schema(Schema::new(c.schema_name, "jsonschema", c.schema))
            .build_raw();
        match ch {
            Ok(ch) => server.channels.push(ch),
            Err(e) => {
                eprintln!("live-view: cannot advertise {}: {e}", c.topic);
                return ExitCode::from(1);
            }
        }
    }

    let bus = match Bus::open("live-view") {
        Ok(b) => b,
        Err(e) => {
            eprintln!("live-view: {e}");
            return ExitCode::from(1);
        }
    };
    macro_rules! subscribe {
        ($($t:ty),*) => {
            ($(match bus.subscriber::<$t>() {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("live-view: cannot subscribe to {}: {e}", <$t as Topic>::SERVICE);
                    return ExitCode::from(1);
                }
            }),*)
        };
    }
    let (truth, odom, pose, nav, scan, map, path, goal, cmd, drive, grid, field, walkers) = subscribe!(
        GroundTruth,
        WheelOdometry,
        PoseEstimate,
        NavPose,
        LaserScan,
        LandmarkMap,
        Path,
        Goal,
        WheelCommand,
        DriveStatus,
        OccupancyGrid,
        SafetyField,
        WalkerTruth
    );
    let ws = match WaitSet::new() {
        Ok(w) => w,
        Err(e) => {
            eprintln!("live-view: {e}");
            return ExitCode::from(1);
        }
    };
    let mut sel = ws.selector(WaitStrategy::Block);
    let mut ids = Vec::with_capacity(13);
    {
        let subs: [&dyn agv_ipc::Waitable; 13] = [
            &truth, &odom, &pose, &nav, &scan, &map, &path, &goal, &cmd, &drive, &grid, &field,
            &walkers,
        ];
        for s in subs {
            match sel.attach(s, None) {
                Ok(id) => ids.push(id),
                Err(e) => {
                    eprintln!("live-view: cannot attach to the WaitSet: {e}");
                    return ExitCode::from(1);
                }
            }
        }
    }
    let mut conv = Converter::new(
        config.vehicle.laser_offset_m,
        FieldGeometry::from_config(&config),
    );
    let mut n = Counters::default();
    info!(
        url = format!("ws://{served}"),
        channels = server.channels.len(),
        "live view serving on ws://{served} (Foxglove WebSocket: foxglove.websocket.v1, foxglove.sdk.v1)"
    );
    let lost = || {
        truth.lost()
            + odom.lost()
            + pose.lost()
            + nav.lost()
            + scan.lost()
            + map.lost()
            + path.lost()
            + goal.lost()
            + cmd.lost()
            + drive.lost()
            + grid.lost()
            + field.lost()
            + walkers.lost()
    };
    let mut last_summary = Instant::now();
    let min_wake_interval = if args.max_wake_hz.is_finite() && args.max_wake_hz > 0.0 {
        Duration::from_secs_f64(1.0 / args.max_wake_hz)
    } else {
        Duration::ZERO
    };
    loop {
        let woke_at = Instant::now();
        let outcome = sel.wait(Duration::from_millis(500), |wake| {
            let Wake::Data(id) = wake else { return };
            let Some(i) = ids.iter().position(|x| *x == id) else {
                return;
            };
            let (c, s, k) = (&mut conv, &mut server, &mut n);
            match i {
                0 => drain(&truth, c, s, k, |x| TopicSample::GroundTruth(x)),
                1 => drain(&odom, c, s, k, |x| TopicSample::WheelOdometry(x)),
                2 => drain(&pose, c, s, k, |x| TopicSample::PoseEstimate(x)),
                3 => drain(&nav, c, s, k, |x| TopicSample::NavPose(x)),
                4 => drain(&scan, c, s, k, |x| TopicSample::LaserScan(x)),
                5 => drain(&map, c, s, k, |x| TopicSample::LandmarkMap(x)),
                6 => drain(&path, c, s, k, |x| TopicSample::Path(x)),
                7 => drain(&goal, c, s, k, |x| TopicSample::Goal(x)),
                8 => drain(&cmd, c, s, k, |x| TopicSample::WheelCommand(x)),
                9 => drain(&drive, c, s, k, |x| TopicSample::DriveStatus(x)),
                10 => drain(&grid, c, s, k, |x| TopicSample::OccupancyGrid(x)),
                11 => drain(&field, c, s, k, |x| TopicSample::SafetyField(x)),
                _ => drain(&walkers, c, s, k, |x| TopicSample::WalkerTruth(x)),
            }
        });
        match outcome {
            Ok(WaitOutcome::Shutdown) => break,
            Ok(WaitOutcome::Woke) => {
                // Let the next samples queue up to the wake interval.
                let rest = min_wake_interval.saturating_sub(woke_at.elapsed());
                if !rest.is_zero() && agv_runtime::sleep_unless(rest, shutdown_requested) {
                    break;
                }
            }
            Ok(WaitOutcome::TimedOut) => {}
            Err(e) => {
                error!(%e, "WaitSet failed");
                return ExitCode::from(1);
            }
        }
        if last_summary.elapsed() >= SUMMARY_PERIOD {
            last_summary = Instant::now();
            info!(
                clients = handle.client_count(),
                connections = front.accepted.load(Ordering::Relaxed),
                legacy_clients = front.legacy.load(Ordering::Relaxed),
                refused = front.failed.load(Ordering::Relaxed),
                samples = n.samples,
                messages = n.messages,
                lost = lost(),
                grids_skipped = conv.grids_skipped(),
                receive_errors = n.receive_errors,
                "live view summary"
            );
        }
        if shutdown_requested() {
            break;
        }
    }
    info!(
        samples = n.samples,
        messages = n.messages,
        lost = lost(),
        grids_skipped = conv.grids_skipped(),
        receive_errors = n.receive_errors,
        "live view stopped"
    );
    drop(handle.stop());
    ExitCode::SUCCESS
}
