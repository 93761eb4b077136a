//! `agv replay RECORDING.mcap`: a demo's recorded sensor samples through the real estimator,
//! planner and controller nodes, in simulated time, faster than real time; a new recording
//! of what they made, and how far it is from what the live run made.
//!
//! # What is fed, and when
//!
//! The recording's plain channels are read with the `mcap` crate and their JSON read back
//! exactly ([`agv_report::json::FromJson`]). The inputs are the samples no replayed node
//! makes: `agv/v1/wheel_odometry`, `agv/v1/laser_scan`, `agv/v1/nav_pose`, `agv/v1/goal` and
//! can-driver's `agv/v1/safety_field`; the ground truth is copied to the new recording for
//! evaluation and given to no node. They are handed over in the recording's order (its
//! `log_time`, the recorder's receive time, ties in file order), at that time:
//!
//! - WheelOdometry: the estimator's [`agv_estimator::Node::on_odometry`]; the pose it makes
//!   goes, at the same time, to the planner ([`agv_planner::Node::on_pose`]), and to the
//!   controller ([`agv_controller::Node::on_pose`]), whose command is recorded, **when the
//!   live controller stepped that pose**: the recording's WheelCommands say which pose
//!   (`origin_ns`) the live controller stepped and when (`stamp_ns`), so the replayed
//!   controller gets the replayed pose of that `origin_ns` at that time, and not the poses
//!   the live one skipped (several queued: only the newest is stepped). A recording without
//!   WheelCommands gives every pose to the controller when it is made.
//! - LaserScan: the estimator's `on_scan` (a landmark map when it changed), then the
//!   planner's `on_scan`; a path it makes goes to the controller (`on_path`).
//! - NavPose: the estimator's `on_nav_pose`, when its configuration reads the NAV200.
//! - Goal: the planner's `on_goal` (a path to the controller).
//! - SafetyField: the controller's `on_field`.
//!
//! Likewise a WheelOdometry goes to the estimator at the time the live estimator took it (the
//! `stamp_ns` of the live pose with its `origin_ns`), where the recording has that pose; the
//! other inputs at the recorder's time.
//!
//! The processes' timers run in the same simulated time, before any input at or after their
//! time: the planner's tick every `tick_period_s` from the first input; the estimator's
//! missed odometry (`on_missed_odometry`) when no odometry came for
//! `estimator.odometry_deadline_s`, again every deadline after it; the controller's missed
//! pose (`on_tick`) likewise after `control.pose_timeout_s`. Each sample made is stamped as
//! its publisher would (`seq` from 0 per topic, `stamp_ns` the time it was made).
//!
//! The replay reads no clock and no file but the recording and the configuration: the same
//! recording gives the same bytes out every time. It differs from the live run only where the
//! live processes saw the samples in another order or at other times than the recorder did (a
//! scan the estimator took before the odometry that the recorder logged first, a tick a few
//! ms off): the [`Comparison`] says how much that moves the poses and the commands.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::path::{Path as FsPath, PathBuf};

use agv_controller::Node as ControllerNode;
use agv_estimator::Node as EstimatorNode;
use agv_estimator::checkpoint::Identity;
use agv_estimator::node::{Found, NodeParams as EstimatorParams};
use agv_ipc_types::Goal;
use agv_ipc_types::service::{
    GOAL, GROUND_TRUTH, LASER_SCAN, NAV_POSE, PATH, POSE_ESTIMATE, SAFETY_FIELD, WHEEL_COMMAND,
    WHEEL_ODOMETRY,
};
use agv_ipc_types::{
    Header, LandmarkMap, LaserScan, NavPose, OccupancyGrid, Path, PoseEstimate, SafetyField,
    WheelCommand, WheelOdometry, rig::GroundTruth,
};
use agv_planner::{Node as PlannerNode, NodeParams as PlannerParams, PathStyle, Planner};
use agv_report::json::{FromJson, JsonError};
use agv_report::mcap::McapOptions;
use agv_report::{Recording, TopicSample};
use serde::Serialize;
use serde_json::Value;

/// Why a recording cannot be replayed.
#[derive(Debug)]
pub(crate) enum ReplayRecordingError {
    /// The recording cannot be read.
    Read(PathBuf, std::io::Error),
    /// It is not a valid MCAP file (the `mcap` crate's reason).
    Mcap(PathBuf, mcap::McapError),
    /// A message is not JSON, or not the sample its channel says.
    Message {
        /// The channel's topic.
        topic: String,
        /// The message's index in the file, from 0.
        index: u64,
        /// What is wrong.
        problem: String,
    },
    /// It has no WheelOdometry: nothing to replay.
    NoOdometry(PathBuf),
    /// A node refused the configuration.
    Config(String),
    /// The new recording cannot be written.
    Write(PathBuf, String),
}

impl std::fmt::Display for ReplayRecordingError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Read(p, e) => write!(f, "{}: cannot read: {e}", p.display()),
            Self::Mcap(p, e) => write!(f, "{}: not a readable MCAP file: {e}", p.display()),
            Self::Message {
                topic,
                index,
                problem,
            } => write!(f, "message {index} on {topic}: {problem}"),
            Self::NoOdometry(p) => write!(
                f,
                "{}: no message on {WHEEL_ODOMETRY}: not a recording of the vehicle's topics",
                p.display()
            ),
            Self::Config(e) => write!(f, "configuration error: {e}"),
            Self::Write(p, e) => write!(f, "{}: cannot write: {e}", p.display()),
        }
    }
}

impl std::error::Error for ReplayRecordingError {}

/// One recorded input, at its log time.
#[derive(Debug, Clone)]
enum Input {
    Odometry(WheelOdometry),
    Scan(Box<LaserScan>),
    Nav(NavPose),
    Goal(Goal),
    Field(SafetyField),
    Truth(GroundTruth),
}

/// What the live run made, for the comparison.
#[derive(Debug, Default)]
struct Live {
    poses: Vec<PoseEstimate>,
    commands: Vec<WheelCommand>,
    paths: usize,
}

impl Live {
    /// When the live controller stepped each pose: its first command of that `origin_ns`
    /// (later ones of the same origin are its missed-deadline ticks).
    fn controller_schedule(&self) -> Option<HashMap<u64, u64>> {
        if self.commands.is_empty() {
            return None;
        }
        let mut m = HashMap::with_capacity(self.commands.len());
        for c in &self.commands {
            m.entry(c.header.origin_ns).or_insert(c.header.stamp_ns);
        }
        Some(m)
    }
}

/// The recording's inputs in order, and the live run's outputs.
#[derive(Debug, Default)]
struct Recorded {
    inputs: Vec<(u64, Input)>,
    live: Live,
    messages: u64,
    /// Odometry samples handed over at the live estimator's time, not the recorder's.
    odometry_at_live_times: u64,
    /// Input channels with no message in the file (a recording made with
    /// `agv demo --record` leaving them out): replayed without them.
    inputs_not_recorded: Vec<&'static str>,
}

fn parse<T: FromJson>(topic: &str, index: u64, data: &[u8]) -> Result<T, ReplayRecordingError> {
    let problem = |p: String| ReplayRecordingError::Message {
        topic: topic.to_string(),
        index,
        problem: p,
    };
    let v: Value = serde_json::from_slice(data).map_err(|e| problem(format!("not JSON: {e}")))?;
    T::from_json(&v).map_err(|e: JsonError| problem(e.to_string()))
}

fn read(path: &FsPath) -> Result<Recorded, ReplayRecordingError> {
    let bytes = std::fs::read(path).map_err(|e| ReplayRecordingError::Read(path.into(), e))?;
    let stream =
        mcap::MessageStream::new(&bytes).map_err(|e| ReplayRecordingError::Mcap(path.into(), e))?;
    let mut rec = Recorded::default();
    for (index, m) in stream.enumerate() {
        let index = index as u64;
        let m = m.map_err(|e| ReplayRecordingError::Mcap(path.into(), e))?;
        rec.messages += 1;
        let (topic, t, data) = (m.channel.topic.as_str(), m.log_time, &m.data[..]);
        let input = match topic {
            WHEEL_ODOMETRY => Input::Odometry(parse(topic, index, data)?),
            LASER_SCAN => Input::Scan(Box::new(parse(topic, index, data)?)),
            NAV_POSE => Input::Nav(parse(topic, index, data)?),
            GOAL => Input::Goal(parse(topic, index, data)?),
            SAFETY_FIELD => Input::Field(parse(topic, index, data)?),
            GROUND_TRUTH => Input::Truth(parse(topic, index, data)?),
            POSE_ESTIMATE => {
                rec.live.poses.push(parse(topic, index, data)?);
                continue;
            }
            WHEEL_COMMAND => {
                rec.live.commands.push(parse(topic, index, data)?);
                continue;
            }
            PATH => {
                rec.live.paths += 1;
                continue;
            }
            _ => continue,
        };
        rec.inputs.push((t, input));
    }
    // An odometry sample goes to the estimator when the live estimator took it: the stamp of
    // the live pose made from it (the recorder received it later, by up to some ms).
    let made: HashMap<u64, u64> = rec
        .live
        .poses
        .iter()
        .map(|p| (p.header.origin_ns, p.header.stamp_ns))
        .collect();
    for (t, input) in &mut rec.inputs {
        if let Input::Odometry(o) = input
            && let Some(&s) = made.get(&o.header.origin_ns)
            && s >= o.header.origin_ns
        {
            *t = s;
            rec.odometry_at_live_times += 1;
        }
    }
    // A stable sort keeps the file order of ties (the writer wrote in log-time order).
    rec.inputs.sort_by_key(|(t, _)| *t);
    let has = |f: fn(&Input) -> bool| rec.inputs.iter().any(|(_, i)| f(i));
    for (topic, present) in [
        (LASER_SCAN, has(|i| matches!(i, Input::Scan(_)))),
        (NAV_POSE, has(|i| matches!(i, Input::Nav(_)))),
        (GOAL, has(|i| matches!(i, Input::Goal(_)))),
        (SAFETY_FIELD, has(|i| matches!(i, Input::Field(_)))),
    ] {
        if !present {
            rec.inputs_not_recorded.push(topic);
        }
    }
    if !rec
        .inputs
        .iter()
        .any(|(_, i)| matches!(i, Input::Odometry(_)))
    {
        return Err(ReplayRecordingError::NoOdometry(path.into()));
    }
    Ok(rec)
}

/// Sequence numbers per output topic, as the publishers count.
#[derive(Debug, Default)]
struct Seqs {
    pose: u64,
    map: u64,
    path: u64,
    grid: u64,
    command: u64,
}

fn stamp(header: &mut Header, seq: &mut u64, now_ns: u64) {
    header.seq = *seq;
    *seq += 1;
    header.stamp_ns = now_ns;
    if header.origin_ns == 0 {
        header.origin_ns = now_ns;
    }
}

/// The three nodes and what they made.
struct Nodes {
    estimator: EstimatorNode,
    planner: PlannerNode,
    controller: ControllerNode,
    reads_nav200: bool,
    out: Recording,
    seqs: Seqs,
    poses: Vec<PoseEstimate>,
    commands: Vec<WheelCommand>,
    paths: usize,
    grid: Box<OccupancyGrid>,
    path: Box<Path>,
    map: Box<LandmarkMap>,
    /// When the live controller stepped each pose (`origin_ns` -> time), if known.
    schedule: Option<HashMap<u64, u64>>,
    /// Poses waiting for the time the live controller stepped them: (time, order, index
    /// into `poses`).
    queue: BinaryHeap<Reverse<(u64, u64, usize)>>,
    queued: u64,
    /// Poses the live controller never stepped (superseded there): not given here either.
    skipped: u64,
}

impl Nodes {
    fn publish_pose(&mut self, now_ns: u64, mut p: PoseEstimate) {
        stamp(&mut p.header, &mut self.seqs.pose, now_ns);
        self.out.push(now_ns, TopicSample::PoseEstimate(&p));
        self.poses.push(p);
        let out = self.planner.on_pose(seconds(now_ns), &p);
        self.planner_output(now_ns, out);
        let at = match &self.schedule {
            None => Some(now_ns),
            Some(m) => m.get(&p.header.origin_ns).map(|&s| s.max(now_ns)),
        };
        match at {
            Some(at) => {
                self.queue
                    .push(Reverse((at, self.queued, self.poses.len() - 1)));
                self.queued += 1;
            }
            None => self.skipped += 1,
        }
    }

    /// The next queued pose's time for the controller.
    fn next_controller_ns(&self) -> u64 {
        self.queue.peek().map_or(u64::MAX, |Reverse((t, _, _))| *t)
    }

    /// Gives the controller its next queued pose; returns its time.
    fn step_controller(&mut self) -> Option<u64> {
        let Reverse((at, _, i)) = self.queue.pop()?;
        let p = self.poses[i];
        let r = self.controller.on_pose(at, &p);
        self.publish_command(at, r.sample);
        Some(at)
    }

    fn publish_command(&mut self, now_ns: u64, mut c: WheelCommand) {
        stamp(&mut c.header, &mut self.seqs.command, now_ns);
        self.out.push(now_ns, TopicSample::WheelCommand(&c));
        self.commands.push(c);
    }

    fn planner_output(&mut self, now_ns: u64, out: agv_planner::Output) {
        if out.path {
            self.planner.write_path(&mut self.path);
            stamp(&mut self.path.header, &mut self.seqs.path, now_ns);
            self.out.push(now_ns, TopicSample::Path(&self.path));
            self.paths += 1;
            let _ = self.controller.on_path(now_ns, &self.path);
        }
        if out.grid {
            self.planner.write_grid(&mut self.grid);
            stamp(&mut self.grid.header, &mut self.seqs.grid, now_ns);
            self.out
                .push(now_ns, TopicSample::OccupancyGrid(&self.grid));
            self.planner.grid_published();
        }
    }

    fn input(&mut self, now_ns: u64, input: &Input) {
        match input {
            Input::Odometry(o) => {
                self.out.push(now_ns, TopicSample::WheelOdometry(o));
                let p = self.estimator.on_odometry(now_ns, o);
                self.publish_pose(now_ns, p);
            }
            Input::Scan(s) => {
                self.out.push(now_ns, TopicSample::LaserScan(s));
                if let Some(u) = self.estimator.on_scan(s) {
                    self.estimator.write_map(&u, &mut self.map);
                    stamp(&mut self.map.header, &mut self.seqs.map, now_ns);
                    self.out.push(now_ns, TopicSample::LandmarkMap(&self.map));
                }
                let out = self.planner.on_scan(seconds(now_ns), s);
                self.planner_output(now_ns, out);
            }
            Input::Nav(n) => {
                self.out.push(now_ns, TopicSample::NavPose(n));
                if self.reads_nav200 {
                    let _ = self.estimator.on_nav_pose(n);
                }
            }
            Input::Goal(g) => {
                self.out.push(now_ns, TopicSample::Goal(g));
                let out = self.planner.on_goal(seconds(now_ns), g);
                self.planner_output(now_ns, out);
            }
            Input::Field(f) => {
                self.out.push(now_ns, TopicSample::SafetyField(f));
                let _ = self.controller.on_field(now_ns, f);
            }
            Input::Truth(g) => self.out.push(now_ns, TopicSample::GroundTruth(g)),
        }
        // The events the live loop logs; nobody reads them here.
        self.estimator.drain_events().for_each(drop);
    }
}

/// Seconds on the planner's clock (its own epoch does not matter: it uses differences).
fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// A periodic or deadline timer in simulated time.
#[derive(Debug, Clone, Copy)]
struct Timer {
    next_ns: u64,
    period_ns: u64,
}

impl Timer {
    fn new(first_ns: u64, period_s: f64) -> Timer {
        let period_ns = (period_s * 1e9).round().max(1.0) as u64;
        Timer {
            next_ns: first_ns.saturating_add(period_ns),
            period_ns,
        }
    }

    /// The deadline starts again from `now_ns` (a sample came).
    fn reset(&mut self, now_ns: u64) {
        self.next_ns = now_ns.saturating_add(self.period_ns);
    }

    fn fire(&mut self) -> u64 {
        let t = self.next_ns;
        self.next_ns = t.saturating_add(self.period_ns);
        t
    }
}

/// The processes' timers in simulated time, and what they did.
struct Clock {
    tick: Timer,
    odom_deadline: Timer,
    pose_deadline: Timer,
    ticks: u64,
    missed_odometry: u64,
    missed_poses: u64,
}

impl Clock {
    /// Runs every timer (with `timers`) and queued controller step due at or before `t`, in
    /// time order (at one time: the controller's pose first, then the timers).
    fn advance(&mut self, n: &mut Nodes, t: u64, timers: bool) {
        loop {
            let ctl = n.next_controller_ns();
            let next = if timers {
                self.tick
                    .next_ns
                    .min(self.odom_deadline.next_ns)
                    .min(self.pose_deadline.next_ns)
            } else {
                u64::MAX
            };
            if ctl.min(next) > t || (ctl == u64::MAX && next == u64::MAX) {
                return;
            }
            if ctl <= next {
                if let Some(at) = n.step_controller() {
                    self.pose_deadline.reset(at);
                }
            } else if next == self.tick.next_ns {
                let at = self.tick.fire();
                self.ticks += 1;
                let out = n.planner.on_tick(seconds(at));
                n.planner_output(at, out);
            } else if next == self.odom_deadline.next_ns {
                let at = self.odom_deadline.fire();
                self.missed_odometry += 1;
                let p = n.estimator.on_missed_odometry(at);
                n.publish_pose(at, p);
            } else {
                let at = self.pose_deadline.fire();
                self.missed_poses += 1;
                if let Some(r) = n.controller.on_tick(at) {
                    n.publish_command(at, r.sample);
                }
            }
        }
    }
}

/// How far the replay is from the live run.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub(crate) struct Comparison {
    /// PoseEstimates of the replay matched to the live run's by `origin_ns` (the odometry
    /// each was made from).
    pub(crate) matched_poses: usize,
    /// Live poses with no replayed pose of the same `origin_ns`, and the other way round.
    pub(crate) unmatched_live_poses: usize,
    pub(crate) unmatched_replay_poses: usize,
    /// Position difference of the matched poses, m.
    pub(crate) position_max_m: f64,
    pub(crate) position_rms_m: f64,
    /// Heading difference, deg.
    pub(crate) heading_max_deg: f64,
    pub(crate) heading_rms_deg: f64,
    /// WheelCommands matched by `origin_ns` (the pose each was made from; the first of each
    /// origin on either side, the one made when the pose was stepped).
    pub(crate) matched_commands: usize,
    /// Wheel speed difference of the matched commands (either wheel), rad/s.
    pub(crate) wheel_speed_max_rad_s: f64,
    pub(crate) wheel_speed_rms_rad_s: f64,
    /// Paths published, live and replayed.
    pub(crate) live_paths: usize,
    pub(crate) replay_paths: usize,
}

fn wrap(a: f64) -> f64 {
    let t = a.rem_euclid(std::f64::consts::TAU);
    if t > std::f64::consts::PI {
        t - std::f64::consts::TAU
    } else {
        t
    }
}

fn compare(
    live: &Live,
    poses: &[PoseEstimate],
    commands: &[WheelCommand],
    paths: usize,
) -> Comparison {
    let mut c = Comparison {
        live_paths: live.paths,
        replay_paths: paths,
        ..Comparison::default()
    };
    let by_origin: HashMap<u64, &PoseEstimate> =
        live.poses.iter().map(|p| (p.header.origin_ns, p)).collect();
    let (mut sp, mut sh) = (0.0, 0.0);
    for p in poses {
        let Some(l) = by_origin.get(&p.header.origin_ns) else {
            c.unmatched_replay_poses += 1;
            continue;
        };
        let d = (p.x - l.x).hypot(p.y - l.y);
        let h = wrap(p.theta - l.theta).abs().to_degrees();
        if !(d.is_finite() && h.is_finite()) {
            continue;
        }
        c.matched_poses += 1;
        c.position_max_m = c.position_max_m.max(d);
        c.heading_max_deg = c.heading_max_deg.max(h);
        sp += d * d;
        sh += h * h;
    }
    c.unmatched_live_poses = live.poses.len().saturating_sub(c.matched_poses);
    if c.matched_poses > 0 {
        c.position_rms_m = (sp / c.matched_poses as f64).sqrt();
        c.heading_rms_deg = (sh / c.matched_poses as f64).sqrt();
    }
    // The command each controller made when it stepped a pose: the first of its origin (the
    // later ones are missed-deadline stops, which the two runs need not have at the same
    // cycles).
    let mut by_origin: HashMap<u64, &WheelCommand> = HashMap::with_capacity(live.commands.len());
    for w in &live.commands {
        by_origin.entry(w.header.origin_ns).or_insert(w);
    }
    let mut seen = std::collections::HashSet::with_capacity(commands.len());
    let mut sw = 0.0;
    let mut n = 0usize;
    for w in commands {
        if !seen.insert(w.header.origin_ns) {
            continue;
        }
        let Some(l) = by_origin.get(&w.header.origin_ns) else {
            continue;
        };
        c.matched_commands += 1;
        for k in 0..2 {
            let d = (w.wheel_speed_rad_s[k] - l.wheel_speed_rad_s[k]).abs();
            if d.is_finite() {
                c.wheel_speed_max_rad_s = c.wheel_speed_max_rad_s.max(d);
                sw += d * d;
                n += 1;
            }
        }
    }
    if n > 0 {
        c.wheel_speed_rms_rad_s = (sw / n as f64).sqrt();
    }
    c
}

/// What a replay did.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Summary {
    /// Messages read from the recording.
    pub(crate) messages_read: u64,
    /// Inputs handed to the nodes (ground truth included).
    pub(crate) inputs: usize,
    /// Recorded time replayed, s.
    pub(crate) recorded_s: f64,
    /// Samples the replay made.
    pub(crate) poses: usize,
    pub(crate) commands: usize,
    pub(crate) paths: usize,
    /// Whose times the controller ran at (see the module documentation).
    pub(crate) timing: &'static str,
    /// Poses not given to the controller: the live controller never stepped them.
    pub(crate) controller_poses_skipped: u64,
    /// Odometry samples given to the estimator at the live estimator's time.
    pub(crate) odometry_at_live_times: u64,
    /// Input channels without a message in the recording: replayed without them.
    pub(crate) inputs_not_recorded: Vec<&'static str>,
    /// Timer events: planner ticks, missed odometry, missed poses.
    pub(crate) planner_ticks: u64,
    pub(crate) missed_odometry: u64,
    pub(crate) missed_poses: u64,
    /// Against the live run of the recording.
    pub(crate) against_live: Comparison,
}

/// Replays `recording` through the nodes configured by `config`, writing the new recording
/// to `out` (see the [module documentation](self)).
pub(crate) fn replay_recording(
    recording: &FsPath,
    config: &agv_config::Config,
    out: &FsPath,
) -> Result<Summary, ReplayRecordingError> {
    let rec = read(recording)?;
    let t0 = rec.inputs.first().map_or(0, |(t, _)| *t);
    let t_end = rec.inputs.last().map_or(0, |(t, _)| *t);
    let cfg = |e: &dyn std::fmt::Display| ReplayRecordingError::Config(e.to_string());

    let eparams = EstimatorParams::from_config(config);
    let identity = Identity {
        domain: String::new(),
        boot_id: String::new(),
        wheel_radius_m: config.vehicle.wheel_radius_m,
        half_track_m: config.vehicle.half_track_m,
    };
    // A first start (no checkpoint): the configured start pose, as the demo's estimator.
    let (estimator, _) = EstimatorNode::start(eparams, identity, t0, Found::Missing)
        .map_err(|e| cfg(&format!("estimator: {e}")))?;
    let (grid, _) =
        agv_planner::grid_from_config(config).map_err(|e| cfg(&format!("planner.map: {e}")))?;
    let planner = PlannerNode::new(
        Planner::new(grid, PathStyle::CellCentres),
        PlannerParams::from_config(config),
    );
    let cparams = agv_controller::params_from_config(config);
    let controller =
        ControllerNode::new(cparams, t0).map_err(|e| cfg(&format!("controller: {e}")))?;

    let tick = Timer::new(t0, planner.tick_period_s());
    let odom_deadline = Timer::new(t0, eparams.odometry_deadline_s);
    let pose_deadline = Timer::new(t0, cparams.pose_timeout_s);
    let schedule = rec.live.controller_schedule();
    let timing = if schedule.is_some() {
        "controller at the live controller's times"
    } else {
        "every node at the recorder's times"
    };
    let mut n = Nodes {
        estimator,
        planner,
        controller,
        reads_nav200: eparams.reads_nav200(),
        out: Recording::new(),
        seqs: Seqs::default(),
        poses: Vec::new(),
        commands: Vec::new(),
        paths: 0,
        grid: Box::default(),
        path: Box::default(),
        map: Box::default(),
        schedule,
        queue: BinaryHeap::new(),
        queued: 0,
        skipped: 0,
    };
    let mut clock = Clock {
        tick,
        odom_deadline,
        pose_deadline,
        ticks: 0,
        missed_odometry: 0,
        missed_poses: 0,
    };
    // The planner's first tick at start (its loop does one before waiting).
    let first = n.planner.on_tick(seconds(t0));
    n.planner_output(t0, first);
    for (t, input) in &rec.inputs {
        let t = *t;
        clock.advance(&mut n, t, true);
        if matches!(input, Input::Odometry(_)) {
            clock.odom_deadline.reset(t);
        }
        n.input(t, input);
        // A pose the controller takes at once (no live schedule) is stepped now.
        clock.advance(&mut n, t, true);
    }
    // The poses made last, still queued for the controller.
    clock.advance(&mut n, u64::MAX, false);
    let against_live = compare(&rec.live, &n.poses, &n.commands, n.paths);
    let opts = McapOptions {
        laser_offset_m: config.vehicle.laser_offset_m,
        ..McapOptions::default()
    };
    agv_report::mcap::write_recording_file(out, &n.out, &opts)
        .map_err(|e| ReplayRecordingError::Write(out.into(), e.to_string()))?;
    Ok(Summary {
        messages_read: rec.messages,
        inputs: rec.inputs.len(),
        recorded_s: (t_end - t0) as f64 * 1e-9,
        poses: n.poses.len(),
        commands: n.commands.len(),
        paths: n.paths,
        timing,
        controller_poses_skipped: n.skipped,
        odometry_at_live_times: rec.odometry_at_live_times,
        inputs_not_recorded: rec.inputs_not_recorded.clone(),
        planner_ticks: clock.ticks,
        missed_odometry: clock.missed_odometry,
        missed_poses: clock.missed_poses,
        against_live,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timers_fire_at_their_period_and_restart_on_a_sample() {
        let mut t = Timer::new(1_000, 0.5e-6);
        assert_eq!(t.next_ns, 1_500);
        assert_eq!(t.fire(), 1_500);
        assert_eq!(t.next_ns, 2_000);
        t.reset(1_800);
        assert_eq!(t.next_ns, 2_300);
    }

    #[test]
    fn the_comparison_matches_by_origin_and_measures_the_differences() {
        let pose = |origin: u64, x: f64, theta: f64| {
            let mut p = PoseEstimate {
                x,
                theta,
                ..PoseEstimate::default()
            };
            p.header.origin_ns = origin;
            p
        };
        let live = Live {
            poses: vec![pose(1, 0.0, 0.0), pose(2, 1.0, 3.1), pose(3, 2.0, 0.0)],
            commands: vec![],
            paths: 2,
        };
        let replay = [pose(1, 0.0, 0.0), pose(2, 1.03, -3.1), pose(9, 5.0, 0.0)];
        let c = compare(&live, &replay, &[], 3);
        assert_eq!(
            (
                c.matched_poses,
                c.unmatched_live_poses,
                c.unmatched_replay_poses
            ),
            (2, 1, 1)
        );
        assert!((c.position_max_m - 0.03).abs() < 1e-9, "{c:?}");
        // 3.1 and -3.1 rad are 0.083 rad apart across +-pi, not 6.2.
        let across = (std::f64::consts::TAU - 6.2_f64).to_degrees();
        assert!((c.heading_max_deg - across).abs() < 1e-9, "{c:?}");
        assert_eq!((c.live_paths, c.replay_paths), (2, 3));
    }
}
