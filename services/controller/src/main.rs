//! controller: the backstepping tracking controller as a process, a thin loop around
//! [`agv_controller::Node`] (whose module documentation gives the rules).
//!
//! One WaitSet waits on PoseEstimate (deadline `control.pose_timeout_s`: a missed one ticks
//! the node), Path and SafetyField (can-driver's protective field: held, released, speed
//! limit). Of several queued poses only the newest is stepped (the older ones are
//! superseded and counted); a path that came with a pose is applied first. On SIGTERM/SIGINT
//! the node's last Stop command is published. State changes and paths are logged at info
//! (rare), the cycle at debug; nothing allocates per cycle.

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use agv_controller::{Node, NodeStats, Reply, params_from_config};
use agv_ipc::clock::monotonic_ns;
use agv_ipc::{
    Bus, Publisher, Received, Subscriber, Topic, WaitOutcome, WaitSet, WaitStrategy, Wake,
    shutdown_requested,
};
use agv_ipc_types::{Path, PoseEstimate, SafetyField, WheelCommand};
use clap::Parser;
use tracing::{debug, error, info};

/// The trajectory tracking controller.
#[derive(Debug, Parser)]
#[command(name = "controller", version, about)]
struct Args {
    /// The vehicle configuration (`[vehicle]`, `[control]` and `[controller]` are used).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
    /// Busy-poll for new poses up to this many µs before sleeping (0: always sleep).
    #[arg(long, default_value_t = 0)]
    spin_us: u64,
    /// Latency mode: spin from this many µs before the next odometry/pose is due (one SYNC
    /// period after the last) until it comes or twice that passed, sleep otherwise (0: off;
    /// overrides `--spin-us`). Costs about 2 x N µs per period of a CPU.
    #[arg(long, default_value_t = 0)]
    spin_window_us: u64,
}

/// The loop's own counters (I/O), beside the node's.
#[derive(Debug, Default)]
struct Io {
    /// Queued samples superseded by a newer one (poses, paths).
    superseded: u64,
    commands: u64,
    receive_errors: u64,
    publish_errors: u64,
}

fn publish(out: &Publisher<WheelCommand>, io: &mut Io, r: &Reply) {
    r.log();
    match out.publish(&r.sample) {
        Ok(_) => io.commands += 1,
        Err(e) => {
            io.publish_errors += 1;
            debug!(%e, "WheelCommand not published");
        }
    }
}

/// The newest queued sample (older ones are superseded: stepping them would only delay it).
fn newest<T: Topic>(sub: &Subscriber<T>, io: &mut Io) -> Option<Received<T>> {
    let mut latest = None;
    loop {
        match sub.try_recv() {
            Ok(Some(s)) => io.superseded += u64::from(latest.replace(s).is_some()),
            Ok(None) => return latest,
            Err(e) => {
                io.receive_errors += 1;
                debug!(%e, "receive failed");
                return latest;
            }
        }
    }
}

fn take_path(node: &mut Node, paths: &Subscriber<Path>, io: &mut Io) {
    let Some(p) = newest(paths, io) else { return };
    node.on_path(monotonic_ns(), &p).log(&p);
}

fn take_fields(node: &mut Node, fields: &Subscriber<SafetyField>, io: &mut Io) {
    loop {
        match fields.try_recv() {
            Ok(Some(f)) => {
                if let Some(change) = node.on_field(monotonic_ns(), &f) {
                    change.log(&f);
                }
            }
            Ok(None) => return,
            Err(e) => {
                io.receive_errors += 1;
                debug!(%e, "receive failed");
                return;
            }
        }
    }
}

fn log_stats(s: &NodeStats, io: &Io, lost_poses: u64, what: &str) {
    info!(
        poses = s.poses,
        superseded = io.superseded,
        untrusted_poses = s.untrusted_poses,
        paths = s.paths,
        refused_paths = s.refused_paths,
        commands = io.commands,
        missed_deadlines = s.missed_deadlines,
        field_holds = s.field_holds,
        degraded_poses = s.degraded_poses,
        goal_uncertain = s.goal_uncertain,
        speed_limited = s.speed_limited,
        accel_limited = s.accel_limited,
        receive_errors = io.receive_errors,
        publish_errors = io.publish_errors,
        lost_poses,
        "controller {what}"
    );
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("controller");
    let config = match agv_runtime::load_config(&args.config, "controller") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let params = params_from_config(&config);
    let node = match Node::new(params, monotonic_ns()) {
        Ok(n) => n,
        Err(e) => {
            eprintln!(
                "controller: configuration error: {}: {e}",
                args.config.display()
            );
            return ExitCode::from(agv_runtime::EXIT_BAD_CONFIG as u8);
        }
    };
    let strategy = match (args.spin_window_us, args.spin_us) {
        (0, 0) => WaitStrategy::Block,
        (0, us) => WaitStrategy::SpinThenBlock(Duration::from_micros(us)),
        (lead, _) => WaitStrategy::SpinWindow {
            period: Duration::from_secs_f64(config.control.period_s),
            lead: Duration::from_micros(lead),
        },
    };
    match run(
        node,
        Duration::from_secs_f64(params.pose_timeout_s),
        strategy,
    ) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            error!("{e}");
            eprintln!("controller: {e}");
            ExitCode::from(1)
        }
    }
}

fn run(mut node: Node, deadline: Duration, strategy: WaitStrategy) -> Result<(), String> {
    let bus = Bus::open("controller").map_err(|e| e.to_string())?;
    let out = bus.publisher::<WheelCommand>().map_err(|e| e.to_string())?;
    let poses = bus
        .subscriber::<PoseEstimate>()
        .map_err(|e| e.to_string())?;
    let paths = bus.subscriber::<Path>().map_err(|e| e.to_string())?;
    let fields = bus.subscriber::<SafetyField>().map_err(|e| e.to_string())?;
    let ws = WaitSet::new().map_err(|e| e.to_string())?;
    let mut sel = ws.selector(strategy);
    let pose_id = sel
        .attach(&poses, Some(deadline))
        .map_err(|e| e.to_string())?;
    let path_id = sel.attach(&paths, None).map_err(|e| e.to_string())?;
    let field_id = sel.attach(&fields, None).map_err(|e| e.to_string())?;
    info!(
        pose_deadline_ms = deadline.as_secs_f64() * 1e3,
        "controller started"
    );
    let mut io = Io::default();
    // A path published before this process started raised no event this WaitSet saw.
    take_path(&mut node, &paths, &mut io);
    take_fields(&mut node, &fields, &mut io);
    let mut last_summary = Instant::now();
    while !shutdown_requested() {
        let outcome = sel.wait(Duration::from_millis(500), |wake| match wake {
            Wake::Data(id) if id == pose_id => {
                // A new path or field state that came with this pose applies to it.
                take_path(&mut node, &paths, &mut io);
                take_fields(&mut node, &fields, &mut io);
                if let Some(p) = newest(&poses, &mut io) {
                    let r = node.on_pose(monotonic_ns(), &p);
                    publish(&out, &mut io, &r);
                }
            }
            Wake::Data(id) if id == path_id => take_path(&mut node, &paths, &mut io),
            Wake::Data(id) if id == field_id => take_fields(&mut node, &fields, &mut io),
            Wake::Missed(id) if id == pose_id => {
                if let Some(r) = node.on_tick(monotonic_ns()) {
                    publish(&out, &mut io, &r);
                }
            }
            _ => {}
        });
        match outcome.map_err(|e| format!("WaitSet failed: {e}"))? {
            WaitOutcome::Shutdown => break,
            _ if last_summary.elapsed() >= Duration::from_secs(30) => {
                last_summary = Instant::now();
                log_stats(node.stats(), &io, poses.lost(), "summary");
            }
            _ => {}
        }
    }
    let r = node.on_shutdown();
    publish(&out, &mut io, &r);
    log_stats(node.stats(), &io, poses.lost(), "stopped");
    Ok(())
}
