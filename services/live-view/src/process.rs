//! The `live-view` process's loop: the 13 topics' polling subscribers, each sample received
//! converted ([`Converter`]) for the channels a client is subscribed to and logged to the
//! [`Server`]; the loop's counters and its summary and stop lines. `src/main.rs` reads the
//! arguments and the configuration, starts the server and calls [`run`].
//!
//! It only subscribes: what it cannot keep up with is overwritten in its queues (counted as
//! lost) and never slows a publisher. It looks at the topics `max_wake_hz` times a second
//! and forwards what queued meanwhile. Its subscribers poll ([`agv_ipc::Bus::polling_subscriber`]):
//! they have no listener, so no publisher of the control chain notifies this process (a
//! listener costs each publication a datagram, and the wake-up it caused competed with the
//! chain for the CPU at the moments the chain runs).

use std::time::{Duration, Instant};

use agv_ipc::{Subscriber, Topic, shutdown_requested};
use agv_ipc_types::{
    DriveStatus, Goal, LandmarkMap, LaserScan, NavPose, OccupancyGrid, Path, PoseEstimate,
    SafetyField, WheelCommand, WheelOdometry, rig::GroundTruth, rig::WalkerTruth,
};
use agv_report::TopicSample;
use agv_runtime::{LoopError, PortError, SummaryTimer, drain, open_bus, subscribe_polling};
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

/// Topics the live view forwards ([`Topics::forward`] numbers them 0..TOPICS).
const TOPICS: usize = 13;

/// The subscribers, in the order [`Topics::forward`] numbers them.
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
            truth: subscribe_polling(&bus)?,
            odom: subscribe_polling(&bus)?,
            pose: subscribe_polling(&bus)?,
            nav: subscribe_polling(&bus)?,
            scan: subscribe_polling(&bus)?,
            map: subscribe_polling(&bus)?,
            path: subscribe_polling(&bus)?,
            goal: subscribe_polling(&bus)?,
            cmd: subscribe_polling(&bus)?,
            drive: subscribe_polling(&bus)?,
            grid: subscribe_polling(&bus)?,
            field: subscribe_polling(&bus)?,
            walkers: subscribe_polling(&bus)?,
        })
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

    /// Converts every queued sample of the `i`-th topic (0..[`TOPICS`]).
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

/// The highest rate of [`run`]'s looks at the topics, Hz.
pub const MAX_POLL_HZ: f64 = 1000.0;

/// The time between two looks at the topics for `max_wake_hz` (clamped to
/// `0.1..=`[`MAX_POLL_HZ`]; not finite or not positive: [`MAX_POLL_HZ`]).
pub fn wake_interval(max_wake_hz: f64) -> Duration {
    let hz = if max_wake_hz.is_finite() && max_wake_hz > 0.0 {
        max_wake_hz.clamp(0.1, MAX_POLL_HZ)
    } else {
        MAX_POLL_HZ
    };
    Duration::from_secs_f64(1.0 / hz)
}

/// Forwards the topics to `server` through `conv` until SIGTERM/SIGINT, looking at them
/// `max_wake_hz` times a second ([`wake_interval`]); then stops the server.
pub fn run(mut server: Server, mut conv: Converter, max_wake_hz: f64) -> Result<(), LoopError> {
    let topics = Topics::open()?;
    let mut n = LoopCounters::default();
    let served = server.served();
    info!(
        url = format!("ws://{served}"),
        channels = server.channel_count(),
        "live view serving on ws://{served} (Foxglove WebSocket: foxglove.websocket.v1, foxglove.sdk.v1)"
    );
    let mut summary = SummaryTimer::start();
    let interval = wake_interval(max_wake_hz);
    let mut next = Instant::now();
    loop {
        let mut o = Out {
            conv: &mut conv,
            server: &mut server,
            n: &mut n,
        };
        for i in 0..TOPICS {
            topics.forward(i, &mut o);
        }
        // On the grid of the interval; after a stall, from now (no burst of looks).
        next += interval;
        let now = Instant::now();
        if next < now {
            next = now;
        }
        if agv_runtime::sleep_unless(next - now, shutdown_requested) {
            break;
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
    fn the_wake_interval_is_the_period_and_the_fastest_without_a_rate() {
        assert_eq!(wake_interval(50.0), Duration::from_millis(20));
        let fastest = Duration::from_millis(1);
        assert_eq!(wake_interval(0.0), fastest);
        assert_eq!(wake_interval(-1.0), fastest);
        assert_eq!(wake_interval(f64::NAN), fastest);
        assert_eq!(wake_interval(f64::INFINITY), fastest);
        assert_eq!(wake_interval(1e6), fastest);
        assert_eq!(wake_interval(0.01), Duration::from_secs(10));
    }
}
