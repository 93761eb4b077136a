//! The `controller` process's loop around [`Node`]: its ports on the bus, the WaitSet's
//! dispatch, the loop's counters and its summary and stop lines. `src/main.rs` reads the
//! arguments and the configuration and calls [`run`].
//!
//! One WaitSet waits on PoseEstimate (deadline `control.pose_timeout_s`: a missed one ticks
//! the node), Path and SafetyField (can-driver's protective field: held, released, speed
//! limit). Of several queued poses only the newest is stepped (the older ones are
//! superseded and counted); a path that came with a pose is applied first. On SIGTERM/SIGINT
//! the node's last Stop command is published. State changes and paths are logged at info
//! (rare), the cycle at debug; nothing allocates per cycle.

use std::time::Duration;

use agv_ipc::clock::monotonic_ns;
use agv_ipc::{
    Publisher, Subscriber, WaitOutcome, WaitSet, WaitStrategy, Wake, shutdown_requested,
};
use agv_ipc_types::{Path, PoseEstimate, SafetyField, WheelCommand};
use agv_runtime::stages::{Input, StageTrace, publish_staged, stamp_if, write_logged};
use agv_runtime::{
    LoopError, PortError, SummaryTimer, advertise, drain, newest, open_bus, subscribe,
};
use tracing::{debug, info};

use crate::{Node, NodeStats, Reply};

/// The loop's own counters (I/O), beside the node's ([`NodeStats`]).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct LoopCounters {
    /// Queued samples superseded by a newer one (poses, paths).
    pub superseded: u64,
    /// WheelCommands published.
    pub commands: u64,
    /// Failed receives.
    pub receive_errors: u64,
    /// Failed publications.
    pub publish_errors: u64,
}

impl LoopCounters {
    /// Counts a WheelCommand's publication (a failure logged at debug).
    fn count(&mut self, r: Result<usize, agv_ipc::IpcError>) {
        match r {
            Ok(_) => self.commands += 1,
            Err(e) => {
                self.publish_errors += 1;
                debug!(%e, "WheelCommand not published");
            }
        }
    }
}

/// The process's side of the bus.
struct Ports {
    out: Publisher<WheelCommand>,
    poses: Subscriber<PoseEstimate>,
    paths: Subscriber<Path>,
    fields: Subscriber<SafetyField>,
}

impl Ports {
    fn open() -> Result<Self, PortError> {
        let bus = open_bus("controller")?;
        Ok(Self {
            out: advertise(&bus)?,
            poses: subscribe(&bus)?,
            paths: subscribe(&bus)?,
            fields: subscribe(&bus)?,
        })
    }

    fn publish(&self, io: &mut LoopCounters, r: &Reply) {
        r.log();
        io.count(self.out.publish(&r.sample));
    }

    fn take_path(&self, io: &mut LoopCounters, node: &mut Node) {
        let Some(p) = newest(&self.paths, &mut io.superseded, &mut io.receive_errors) else {
            return;
        };
        node.on_path(monotonic_ns(), &p).log(&p);
    }

    fn take_fields(&self, io: &mut LoopCounters, node: &mut Node) {
        io.receive_errors += drain(&self.fields, |f| {
            if let Some(change) = node.on_field(monotonic_ns(), f) {
                change.log(f);
            }
        });
    }

    /// The newest pose to the node, its command published; with a stage trace, the stages
    /// stamped (`wake_ns`: when this wake's handler began).
    fn take_pose(
        &self,
        io: &mut LoopCounters,
        node: &mut Node,
        trace: &mut Option<StageTrace>,
        wake_ns: u64,
    ) {
        let Some(p) = newest(&self.poses, &mut io.superseded, &mut io.receive_errors) else {
            return;
        };
        let taken_ns = monotonic_ns();
        let r = node.on_pose(taken_ns, &p);
        let input = Input {
            stamp_ns: p.header.stamp_ns,
            wake_ns,
            taken_ns,
        };
        io.count(publish_staged(&self.out, &r.sample, trace, input));
        // After the command is out: a state change's log line does not delay it.
        r.log();
    }
}

/// The summary (`what` = `summary`) or stop (`stopped`) line.
pub fn log_stats(s: &NodeStats, io: &LoopCounters, lost_poses: u64, what: &str) {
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

/// Runs `node` on the bus until SIGTERM/SIGINT (then publishes its last Stop) or an IPC
/// error; `deadline` is the pose deadline, `strategy` how the WaitSet waits.
pub fn run(mut node: Node, deadline: Duration, strategy: WaitStrategy) -> Result<(), LoopError> {
    let p = Ports::open()?;
    let ws = WaitSet::new().map_err(LoopError::Setup)?;
    let mut sel = ws.selector(strategy);
    let pose_id = sel
        .attach(&p.poses, Some(deadline))
        .map_err(LoopError::Setup)?;
    let path_id = sel.attach(&p.paths, None).map_err(LoopError::Setup)?;
    let field_id = sel.attach(&p.fields, None).map_err(LoopError::Setup)?;
    info!(
        pose_deadline_ms = deadline.as_secs_f64() * 1e3,
        "controller started"
    );
    let mut io = LoopCounters::default();
    // A path published before this process started raised no event this WaitSet saw.
    p.take_path(&mut io, &mut node);
    p.take_fields(&mut io, &mut node);
    let mut trace = StageTrace::from_env("controller");
    let mut summary = SummaryTimer::start();
    while !shutdown_requested() {
        let outcome = sel.wait(Duration::from_millis(500), |wake| match wake {
            Wake::Data(id) if id == pose_id => {
                let wake_ns = stamp_if(&trace);
                // A new path or field state that came with this pose applies to it.
                p.take_path(&mut io, &mut node);
                p.take_fields(&mut io, &mut node);
                p.take_pose(&mut io, &mut node, &mut trace, wake_ns);
            }
            Wake::Data(id) if id == path_id => p.take_path(&mut io, &mut node),
            Wake::Data(id) if id == field_id => p.take_fields(&mut io, &mut node),
            Wake::Missed(id) if id == pose_id => {
                if let Some(r) = node.on_tick(monotonic_ns()) {
                    p.publish(&mut io, &r);
                }
            }
            _ => {}
        });
        match outcome.map_err(LoopError::Wait)? {
            WaitOutcome::Shutdown => break,
            _ if summary.due() => log_stats(node.stats(), &io, p.poses.lost(), "summary"),
            _ => {}
        }
    }
    let r = node.on_shutdown();
    p.publish(&mut io, &r);
    log_stats(node.stats(), &io, p.poses.lost(), "stopped");
    write_logged(trace.as_ref());
    Ok(())
}
