//! The `live-view` process's loop: the 13 topics' subscribers in one WaitSet, each sample
//! received converted ([`Converter`]) for the channels a client is subscribed to and logged
//! to the [`Server`]; the loop's counters and its summary and stop lines. `src/main.rs`
//! reads the arguments and the configuration, starts the server and calls [`run`].
//!
//! It only subscribes: what it cannot keep up with is overwritten in its queues (counted as
//! lost) and never slows a publisher. It wakes at most `max_wake_hz` times a second: the
//! samples queue between the wakes and are all forwarded at the next one.

use std::time::{Duration, Instant};

use agv_ipc::{
    Subscriber, Topic, WaitOutcome, WaitSet, WaitStrategy, Waitable, Wake, shutdown_requested,
};
use agv_ipc_types::{
    DriveStatus, Goal, LandmarkMap, LaserScan, NavPose, OccupancyGrid, Path, PoseEstimate,
    SafetyField, WheelCommand, WheelOdometry, rig::GroundTruth, rig::WalkerTruth,
};
use agv_report::TopicSample;
use agv_runtime::{LoopError, PortError, SummaryTimer, drain, open_bus, subscribe};
use tracing::info;

use crate::Converter;
use crate::server::Server;

/// The loop's counters.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct LoopCounters {
    /// Samples received.
    pub samples: u64,
    /// Messages logged to the server.
    pub messages: u64,
    /// Failed receives.
    pub receive_errors: u64,
}

/// The subscribers, in the order of [`Topics::all`].
struct Topics {
    truth: Subscriber<GroundTruth>,
    odom: Subscriber<WheelOdometry>,
    pose: Subscriber<PoseEstimate>,
    nav: Subscriber<NavPose>,
    scan: Subscriber<LaserScan>,
    map: Subscriber<LandmarkMap>,
    path: Subscriber<Path>,
    goal: Subscriber<Goal>,
    cmd: Subscriber<WheelCommand>,
    drive: Subscriber<DriveStatus>,
    grid: Subscriber<OccupancyGrid>,
    field: Subscriber<SafetyField>,
    walkers: Subscriber<WalkerTruth>,
}

/// What the loop converts with and writes to.
struct Out<'a> {
    conv: &'a mut Converter,
    server: &'a mut Server,
    n: &'a mut LoopCounters,
}

/// Converts every queued sample of `sub` (stops at the first receive error).
fn forward<T: Topic>(
    sub: &Subscriber<T>,
    o: &mut Out<'_>,
    wrap: impl for<'a> Fn(&'a T) -> TopicSample<'a>,
) {
    let Out { conv, server, n } = o;
    let failed = drain(sub, |s| {
        n.samples += 1;
        n.messages += conv.convert(wrap(s), &mut **server) as u64;
    });
    n.receive_errors += failed;
}

impl Topics {
    fn open() -> Result<Self, PortError> {
        let bus = open_bus("live-view")?;
        Ok(Self {
            truth: subscribe(&bus)?,
            odom: subscribe(&bus)?,
            pose: subscribe(&bus)?,
            nav: subscribe(&bus)?,
            scan: subscribe(&bus)?,
            map: subscribe(&bus)?,
            path: subscribe(&bus)?,
            goal: subscribe(&bus)?,
            cmd: subscribe(&bus)?,
            drive: subscribe(&bus)?,
            grid: subscribe(&bus)?,
            field: subscribe(&bus)?,
            walkers: subscribe(&bus)?,
        })
    }

    /// Every subscriber, in the order [`Topics::forward`] numbers them.
    fn all(&self) -> [&dyn Waitable; 13] {
        [
            &self.truth,
            &self.odom,
            &self.pose,
            &self.nav,
            &self.scan,
            &self.map,
            &self.path,
            &self.goal,
            &self.cmd,
            &self.drive,
            &self.grid,
            &self.field,
            &self.walkers,
        ]
    }

    /// Samples lost on every topic.
    fn lost(&self) -> u64 {
        self.truth.lost()
            + self.odom.lost()
            + self.pose.lost()
            + self.nav.lost()
            + self.scan.lost()
            + self.map.lost()
            + self.path.lost()
            + self.goal.lost()
            + self.cmd.lost()
            + self.drive.lost()
            + self.grid.lost()
            + self.field.lost()
            + self.walkers.lost()
    }

    /// Converts every queued sample of the `i`-th topic of [`Topics::all`].
    fn forward(&self, i: usize, o: &mut Out<'_>) {
        match i {
            0 => forward(&self.truth, o, |x| TopicSample::GroundTruth(x)),
            1 => forward(&self.odom, o, |x| TopicSample::WheelOdometry(x)),
            2 => forward(&self.pose, o, |x| TopicSample::PoseEstimate(x)),
            3 => forward(&self.nav, o, |x| TopicSample::NavPose(x)),
            4 => forward(&self.scan, o, |x| TopicSample::LaserScan(x)),
            5 => forward(&self.map, o, |x| TopicSample::LandmarkMap(x)),
            6 => forward(&self.path, o, |x| TopicSample::Path(x)),
            7 => forward(&self.goal, o, |x| TopicSample::Goal(x)),
            8 => forward(&self.cmd, o, |x| TopicSample::WheelCommand(x)),
            9 => forward(&self.drive, o, |x| TopicSample::DriveStatus(x)),
            10 => forward(&self.grid, o, |x| TopicSample::OccupancyGrid(x)),
            11 => forward(&self.field, o, |x| TopicSample::SafetyField(x)),
            _ => forward(&self.walkers, o, |x| TopicSample::WalkerTruth(x)),
        }
    }
}

/// The least time between two wakes for `max_wake_hz` (0, negative or not finite: none).
pub fn wake_interval(max_wake_hz: f64) -> Duration {
    if max_wake_hz.is_finite() && max_wake_hz > 0.0 {
        Duration::from_secs_f64(1.0 / max_wake_hz)
    } else {
        Duration::ZERO
    }
}

/// Forwards the topics to `server` through `conv` until SIGTERM/SIGINT or an IPC error,
/// waking at most `max_wake_hz` times a second; then stops the server.
pub fn run(mut server: Server, mut conv: Converter, max_wake_hz: f64) -> Result<(), LoopError> {
    let topics = Topics::open()?;
    let ws = WaitSet::new().map_err(LoopError::Setup)?;
    let mut sel = ws.selector(WaitStrategy::Block);
    let mut ids = Vec::with_capacity(13);
    for s in topics.all() {
        ids.push(sel.attach(s, None).map_err(LoopError::Setup)?);
    }
    let mut n = LoopCounters::default();
    let served = server.served();
    info!(
        url = format!("ws://{served}"),
        channels = server.channel_count(),
        "live view serving on ws://{served} (Foxglove WebSocket: foxglove.websocket.v1, foxglove.sdk.v1)"
    );
    let mut summary = SummaryTimer::start();
    let min_wake_interval = wake_interval(max_wake_hz);
    loop {
        let woke_at = Instant::now();
        let outcome = sel.wait(Duration::from_millis(500), |wake| {
            let Wake::Data(id) = wake else { return };
            if let Some(i) = ids.iter().position(|x| *x == id) {
                let mut o = Out {
                    conv: &mut conv,
                    server: &mut server,
                    n: &mut n,
                };
                topics.forward(i, &mut o);
            }
        });
        match outcome.map_err(LoopError::Wait)? {
            WaitOutcome::Shutdown => break,
            WaitOutcome::Woke => {
                // Let the next samples queue up to the wake interval.
                let rest = min_wake_interval.saturating_sub(woke_at.elapsed());
                if !rest.is_zero() && agv_runtime::sleep_unless(rest, shutdown_requested) {
                    break;
                }
            }
            WaitOutcome::TimedOut => {}
        }
        if summary.due() {
            let (connections, legacy_clients, refused) = server.connections();
            info!(
                clients = server.client_count(),
                connections,
                legacy_clients,
                refused,
                samples = n.samples,
                messages = n.messages,
                lost = topics.lost(),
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
        lost = topics.lost(),
        grids_skipped = conv.grids_skipped(),
        receive_errors = n.receive_errors,
        "live view stopped"
    );
    server.stop();
    Ok(())
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn the_wake_interval_is_the_period_and_zero_without_a_rate() {
        assert_eq!(wake_interval(50.0), Duration::from_millis(20));
        assert_eq!(wake_interval(0.0), Duration::ZERO);
        assert_eq!(wake_interval(-1.0), Duration::ZERO);
        assert_eq!(wake_interval(f64::NAN), Duration::ZERO);
        assert_eq!(wake_interval(f64::INFINITY), Duration::ZERO);
    }
}
