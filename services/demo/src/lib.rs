//! `agv demo`: the paper's experiment, end to end, judged against the ground truth.
//!
//! 1. Prepares the run directory: the given map of the world (known objects only) and the
//!    vehicle configuration for the simulator, pointing at it.
//! 2. Starts the `sim` profile (agv-sim and the six processes of the vehicle) in a private
//!    IPC domain, each process ready before the next starts.
//! 3. Records every topic, the ground truth and the walkers' truth included (the recorder is
//!    the evaluation: it is the only reader of the truth), and the protective field's state.
//! 4. Sends the world's goal, prints a progress line every second, and waits until the
//!    controller reports the goal reached (or the timeout, or a process failing).
//! 5. Stops everything in reverse order, and leaves nothing in shared memory.
//!
//! The caller then computes the report, the plots and the recording from the returned
//! [`Run`] (see `agv_report`).

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

mod error;
pub mod fault;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use agv_ipc::clock::monotonic_ns;
use agv_ipc::{Bus, DOMAIN_ENV, Subscriber, Topic, shutdown_requested};
use agv_ipc_types::bench::CommandReceipt;
use agv_ipc_types::rig::{GroundTruth, RigFault, RigFaultPhase, WalkerTruth};
use agv_ipc_types::*;
use agv_launcher::{Launcher, LogLine, Profile};
use agv_report::Recording;
use agv_world::World;
pub use agv_world::rig_fault;
pub use error::DemoError;
pub use fault::{AppliedFault, Fault, FaultKind};

/// What to run.
#[derive(Debug, Clone)]
pub struct Options {
    /// Output directory.
    pub out: PathBuf,
    /// The world file.
    pub world: PathBuf,
    /// The launch profile (`deploy/profiles/sim.toml`).
    pub profile: PathBuf,
    /// The simulator's vehicle configuration to start from (`deploy/config/sim.toml`).
    pub config: PathBuf,
    /// Seed of the simulator's noise (default: the world's).
    pub seed: Option<u64>,
    /// Give up after this long without reaching the goal, s.
    pub timeout_s: f64,
    /// Print the progress line.
    pub progress: bool,
    /// The CAN interface of the drives (default: the configuration's, the user-space bus
    /// `user:sim`); `vcan0` runs the drives through the kernel's SocketCAN.
    pub can: Option<String>,
    /// Faults to inject, each at its time after the goal (`agv demo --fault`).
    pub faults: Vec<Fault>,
    /// The estimator writes its map here when the run stops (`estimator.save_map_file`;
    /// `agv demo --save-map`).
    pub save_map: Option<PathBuf>,
    /// The estimator localises on this map (`estimator.mode = "localize"`,
    /// `estimator.map_file`; `agv demo --map`).
    pub map: Option<PathBuf>,
}

/// A run that was carried out.
#[derive(Debug)]
pub struct Run {
    /// Everything recorded.
    pub recording: Recording,
    /// The world (with the seed used).
    pub world: World,
    /// The vehicle configuration the processes ran with.
    pub config: agv_config::Config,
    /// The controller reported the goal reached.
    pub goal_reached: bool,
    /// Why the run ended.
    pub ended: String,
    /// Wall-clock duration from the goal to the end, s.
    pub wall_s: f64,
    /// The processes' output.
    pub log_path: PathBuf,
    /// The faults injected, in the order they were done.
    pub faults: Vec<AppliedFault>,
}

/// Subscribers of every topic, draining into the recording.
struct Recorder {
    truth: Subscriber<GroundTruth>,
    odom: Subscriber<WheelOdometry>,
    pose: Subscriber<PoseEstimate>,
    nav: Subscriber<NavPose>,
    scan: Subscriber<LaserScan>,
    map: Subscriber<LandmarkMap>,
    path: Subscriber<agv_ipc_types::Path>,
    goal: Subscriber<Goal>,
    cmd: Subscriber<WheelCommand>,
    status: Subscriber<DriveStatus>,
    grid: Subscriber<OccupancyGrid>,
    receipt: Subscriber<CommandReceipt>,
    field: Subscriber<SafetyField>,
    walkers: Subscriber<WalkerTruth>,
    rig: Subscriber<RigFault>,
    /// The simulator's fault events, as received.
    rig_events: Vec<RigFault>,
    last_truth: Option<GroundTruth>,
    last_field: Option<SafetyField>,
    last_cmd: Option<WheelCommand>,
    last_path: Option<(u32, u32, u8)>,
    poses: u64,
    lost: BTreeMap<&'static str, u64>,
}

fn drain<T: Topic>(sub: &Subscriber<T>, mut f: impl FnMut(&T)) {
    while let Ok(Some(s)) = sub.try_recv() {
        f(&s);
    }
}

impl Recorder {
    fn new(bus: &Bus) -> Result<Self, DemoError> {
        Ok(Self {
            truth: bus.polling_subscriber()?,
            odom: bus.polling_subscriber()?,
            pose: bus.polling_subscriber()?,
            nav: bus.polling_subscriber()?,
            scan: bus.polling_subscriber()?,
            map: bus.polling_subscriber()?,
            path: bus.polling_subscriber()?,
            goal: bus.polling_subscriber()?,
            cmd: bus.polling_subscriber()?,
            status: bus.polling_subscriber()?,
            grid: bus.polling_subscriber()?,
            receipt: bus.polling_subscriber()?,
            field: bus.polling_subscriber()?,
            walkers: bus.polling_subscriber()?,
            rig: bus.polling_subscriber()?,
            rig_events: Vec::new(),
            last_truth: None,
            last_field: None,
            last_cmd: None,
            last_path: None,
            poses: 0,
            lost: BTreeMap::new(),
        })
    }

    /// Samples lost so far (queue overflow) on each subscribed topic, by service name: every
    /// subscriber, so no topic's loss goes unreported.
    fn lost_counts(&self) -> [(&'static str, u64); 15] {
        fn of<T: Topic>(s: &Subscriber<T>) -> (&'static str, u64) {
            (T::SERVICE, s.lost())
        }
        [
            of(&self.truth),
            of(&self.odom),
            of(&self.pose),
            of(&self.nav),
            of(&self.scan),
            of(&self.map),
            of(&self.path),
            of(&self.goal),
            of(&self.cmd),
            of(&self.status),
            of(&self.grid),
            of(&self.receipt),
            of(&self.field),
            of(&self.walkers),
            of(&self.rig),
        ]
    }

    fn poll(&mut self, rec: &mut Recording) {
        let now = monotonic_ns;
        drain(&self.truth, |s| {
            rec.push_ground_truth(now(), s);
            self.last_truth = Some(*s);
        });
        drain(&self.odom, |s| rec.push_wheel_odometry(now(), s));
        drain(&self.pose, |s| {
            rec.push_pose_estimate(now(), s);
            self.poses += 1;
        });
        drain(&self.nav, |s| rec.push_nav_pose(now(), s));
        drain(&self.scan, |s| rec.push_laser_scan(now(), s));
        drain(&self.map, |s| rec.push_landmark_map(now(), s));
        drain(&self.path, |s| {
            rec.push_path(now(), s);
            self.last_path = Some((s.plan_id, s.goal_id, s.status));
        });
        drain(&self.goal, |s| rec.push_goal(now(), s));
        drain(&self.cmd, |s| {
            rec.push_wheel_command(now(), s);
            self.last_cmd = Some(*s);
        });
        drain(&self.status, |s| rec.push_drive_status(now(), s));
        drain(&self.grid, |s| rec.push_occupancy_grid(now(), s));
        drain(&self.receipt, |s| {
            rec.push_command_receipt(s.header.origin_ns, s.received_ns)
        });
        drain(&self.field, |s| {
            rec.push_safety_field(now(), s);
            self.last_field = Some(*s);
        });
        drain(&self.walkers, |s| rec.push_walker_truth(now(), s));
        drain(&self.rig, |s| self.rig_events.push(*s));
        for (name, lost) in self.lost_counts() {
            if lost > 0 {
                self.lost.insert(name, lost);
            }
        }
    }
}

/// The vehicle configuration of the run: the simulator's, with the map exported from the
/// world into the run directory and the NAV200 link there too.
/// A TCP port on the loopback interface that is free now (the kernel's choice; released at
/// once for agv-sim to bind).
fn free_port() -> Result<u16, DemoError> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(DemoError::NoFreePort)
}

fn prepare(opts: &Options, world: &World) -> Result<(agv_config::Config, PathBuf), DemoError> {
    std::fs::create_dir_all(&opts.out).map_err(|source| DemoError::Write {
        path: opts.out.clone(),
        source,
    })?;
    let (yaml, _pgm) =
        agv_world::export_map(world, 0.1, &opts.out, "map").map_err(DemoError::Map)?;
    let mut config = agv_config::load(&opts.config)?;
    config.planner.map = yaml.display().to_string();
    privatise(&mut config, &opts.out)?;
    if let Some(can) = &opts.can {
        config.devices.can.interface = can.clone();
    }
    config.start = agv_config::Pose {
        x: world.start.x,
        y: world.start.y,
        theta: world.start.theta,
    };
    // The processes run elsewhere: absolute paths.
    let absolute = |p: &std::path::Path| {
        std::path::absolute(p)
            .map(|a| a.display().to_string())
            .map_err(|source| DemoError::Path {
                path: p.to_path_buf(),
                source,
            })
    };
    if let Some(m) = &opts.map {
        if !m.is_file() {
            return Err(DemoError::NoMapFile(m.clone()));
        }
        config.estimator.mode = agv_config::EstimatorMode::Localize;
        config.estimator.map_file = absolute(m)?;
        config.estimator.save_map_file.clear();
    }
    if let Some(m) = &opts.save_map {
        config.estimator.save_map_file = absolute(m)?;
    }
    let path = write_config(&config, &opts.out, "agv demo for this run")?;
    Ok((config, path))
}

/// Makes `c` a process set's own: the simulated scanner on a free loopback port (agv-sim
/// serves it where the configuration says: demos and tests beside each other do not fight
/// over 2112), the NAV200 link and the estimator's checkpoint in `dir` (not in the temporary
/// directory, where another set's would be).
fn privatise(c: &mut agv_config::Config, dir: &std::path::Path) -> Result<(), DemoError> {
    c.devices.laser.address = format!("127.0.0.1:{}", free_port()?);
    c.devices.nav200.port = dir.join("nav200.pty").display().to_string();
    c.estimator.checkpoint_path = dir.join("estimator.ckpt").display().to_string();
    Ok(())
}

/// Writes `c` to `dir/vehicle.toml` with a comment saying who wrote it (`by`), and checks it
/// the way every process will read it.
fn write_config(
    c: &agv_config::Config,
    dir: &std::path::Path,
    by: &str,
) -> Result<PathBuf, DemoError> {
    let path = dir.join("vehicle.toml");
    let text = toml::to_string(c).map_err(DemoError::ConfigText)?;
    std::fs::write(&path, format!("# Written by {by}.\n{text}")).map_err(|source| {
        DemoError::Write {
            path: path.clone(),
            source,
        }
    })?;
    agv_config::load(&path)?;
    Ok(path)
}

/// A copy of the vehicle configuration `config` for a process set that must not meet another
/// one on this machine: the simulated LMS151 on a free loopback port, the NAV200 link and the
/// estimator's checkpoint in `dir`; written to `dir/vehicle.toml` (returned). For
/// `agv faults kill-cycles` and anything else that starts the sim profile beside tests or
/// demos that use the shipped ports.
pub fn private_sim_config(
    config: &std::path::Path,
    dir: &std::path::Path,
) -> Result<PathBuf, DemoError> {
    std::fs::create_dir_all(dir).map_err(|source| DemoError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut c = agv_config::load(config)?;
    privatise(&mut c, dir)?;
    write_config(&c, dir, "agv for a private process set")
}

/// Where the worlds live, relative to the repository root.
pub const WORLDS_DIR: &str = "services/world/worlds";

/// The world file `given` names: the path itself when it exists; otherwise a file of that
/// name in [`WORLDS_DIR`] (`crossing`, `crossing.toml`, or a path from before the worlds
/// moved there, such as `tests/sim/worlds/crossing.toml`). `None` when neither exists.
pub fn resolve_world(given: &std::path::Path) -> Option<PathBuf> {
    if given.is_file() {
        return Some(given.to_path_buf());
    }
    let name = given.file_name()?;
    let dir = std::path::Path::new(WORLDS_DIR);
    let mut with_ext = name.to_os_string();
    with_ext.push(".toml");
    [dir.join(name), dir.join(with_ext)]
        .into_iter()
        .find(|p| p.is_file())
}

/// Runs the experiment; see the module documentation.
pub fn run(opts: &Options) -> Result<Run, DemoError> {
    // The faults in time order: the run does them one after the other.
    let mut sorted = opts.clone();
    sorted.faults.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    // A world named by its file name alone is looked for among the worlds.
    if let Some(p) = resolve_world(&opts.world)
        && p != opts.world
    {
        if opts.progress {
            eprintln!(
                "agv demo: {} does not exist; running {}",
                opts.world.display(),
                p.display()
            );
        }
        sorted.world = p;
    }
    let opts = &sorted;
    let mut world = World::load(&opts.world).map_err(DemoError::World)?;
    if let Some(seed) = opts.seed {
        world.seed = seed;
    }
    let (config, config_path) = prepare(opts, &world)?;
    let profile = Profile::load(&opts.profile).map_err(DemoError::Profile)?;
    // A domain of its own for every run, also for several runs of one process (`agv faults
    // table`): what a run leaves for its domain (the estimator's checkpoint) is never the
    // next run's.
    static RUNS: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let run_no = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let domain = match run_no {
        0 => format!("demo{}", std::process::id()),
        n => format!("demo{}r{n}", std::process::id()),
    };
    let bus = Bus::open_in("agv-demo", Some(&domain))?;
    let mut recorder = Recorder::new(&bus)?;
    let goal_pub = bus.publisher::<Goal>()?;
    let mut rec = Recording::new();

    let log_path = opts.out.join("processes.log");
    let mut log = std::fs::File::create(&log_path).map_err(|source| DemoError::Write {
        path: log_path.clone(),
        source,
    })?;
    let mut vars = BTreeMap::new();
    vars.insert("config".to_string(), config_path.display().to_string());
    vars.insert("world".to_string(), opts.world.display().to_string());
    let mut env = BTreeMap::new();
    env.insert(DOMAIN_ENV.to_string(), domain.clone());
    if let Some(seed) = opts.seed {
        env.insert("AGV_SIM_SEED".to_string(), seed.to_string());
    }
    // The simulator's faults, in the order of `sim_faults` (agv-sim numbers them so).
    let sim_faults: Vec<Fault> = opts
        .faults
        .iter()
        .filter(|f| f.kind.is_simulators())
        .cloned()
        .collect();
    if !sim_faults.is_empty() {
        let list: Vec<String> = sim_faults.iter().map(Fault::to_string).collect();
        env.insert(fault::SIM_FAULTS_ENV.to_string(), list.join(","));
    }
    let log_clone = log.try_clone().map_err(DemoError::Log)?;
    let sink = {
        let mut log = log_clone;
        Box::new(move |l: &LogLine| {
            let _ = writeln!(log, "[{}] {}", l.process, l.line);
        })
    };
    if opts.progress {
        eprintln!(
            "agv demo: starting the sim profile (domain {domain}); logs in {}",
            log_path.display()
        );
    }
    let mut launcher =
        Launcher::start(&profile, vars, env, sink, &shutdown_requested).map_err(|source| {
            DemoError::Launch {
                source,
                log: log_path.clone(),
            }
        })?;
    let mut faults = Vec::new();
    let goal = Goal {
        x: world.goal.x,
        y: world.goal.y,
        theta: world.goal.theta,
        position_tolerance_m: config.controller.goal_position_tolerance_m,
        heading_tolerance_rad: config.controller.goal_heading_tolerance_rad,
        goal_id: 1,
        ..Goal::default()
    };
    let result = drive(
        opts,
        goal,
        &mut launcher,
        &mut recorder,
        &goal_pub,
        &mut rec,
        &mut faults,
    );
    if opts.progress {
        eprintln!("agv demo: stopping the process set");
    }
    launcher.stop();
    recorder.poll(&mut rec);
    sim_faults_applied(&sim_faults, &recorder.rig_events, &mut faults);
    let _ = log.flush();
    drop(launcher);
    drop(recorder);
    drop(goal_pub);
    drop(bus);
    let _ = agv_ipc::cleanup_domain(Some(&domain));
    let (goal_reached, ended, wall_s) = result?;
    Ok(Run {
        recording: rec,
        world,
        config,
        goal_reached,
        ended,
        wall_s,
        log_path,
        faults,
    })
}

/// The simulator's faults as agv-sim reported them on its rig topic (`events`), into
/// `applied` in time order; a fault it did not report as begun is not done.
fn sim_faults_applied(faults: &[Fault], events: &[RigFault], applied: &mut Vec<AppliedFault>) {
    for (i, f) in faults.iter().enumerate() {
        let of = |phase: RigFaultPhase| {
            events
                .iter()
                .find(|e| e.index as usize == i && e.phase() == Some(phase))
        };
        let started = of(RigFaultPhase::Started);
        let ended = of(RigFaultPhase::Ended);
        let zero = of(RigFaultPhase::WheelsCommandedZero);
        let what = match (&f.kind, started) {
            (_, None) => "agv-sim did not report it (the run ended first?): not done".to_string(),
            (FaultKind::Sim(rig_fault::FaultKind::DriveSilent(drives)), Some(s)) => format!(
                "agv-sim cut the {} drive's CAN link at sim time {:.3} s for {} s",
                drives.name(),
                s.sim_time_s,
                f.duration_s
            ),
            (FaultKind::Sim(rig_fault::FaultKind::ScannerDrop), Some(s)) => format!(
                "agv-sim's LMS151 closed the client's connection at sim time {:.3} s",
                s.sim_time_s
            ),
            (FaultKind::Sim(rig_fault::FaultKind::Nav200Garbage), Some(s)) => format!(
                "agv-sim's NAV200 answered with random bytes from sim time {:.3} s for {} s",
                s.sim_time_s, f.duration_s
            ),
            (FaultKind::Kill { .. }, Some(_)) => continue,
        };
        applied.push(AppliedFault {
            fault: f.clone(),
            done_ns: started.map_or(0, |s| s.header.origin_ns),
            what,
            done: started.is_some(),
            ended_ns: ended.map(|e| e.header.origin_ns),
            wheels_zero_after_s: zero.map(|z| z.after_s),
            drive_zero_after_s: zero.map(|z| z.drive_zero_after_s),
        });
    }
    applied.sort_by_key(|a| (!a.done, a.done_ns));
}

/// Does `fault` to the running set now (a kill; the simulator does its own faults).
fn inject(fault: &Fault, launcher: &Launcher) -> AppliedFault {
    let done_ns = monotonic_ns();
    let (done, what) = match &fault.kind {
        FaultKind::Kill { process } => match launcher.pid(process) {
            Some(pid) => match std::process::Command::new("kill")
                .args(["-KILL", &pid.to_string()])
                .status()
            {
                Ok(s) if s.success() => (true, format!("sent SIGKILL to {process} (pid {pid})")),
                Ok(s) => (false, format!("kill -KILL {pid} ({process}) failed: {s}")),
                Err(e) => (false, format!("cannot run kill for {process}: {e}")),
            },
            None => (
                false,
                format!("{process} is not running (not in the profile, or restarting): not killed"),
            ),
        },
        _ => (
            false,
            format!("{fault} is the simulator's: agv-sim does it"),
        ),
    };
    AppliedFault {
        fault: fault.clone(),
        done_ns,
        what,
        done,
        ended_ns: None,
        wheels_zero_after_s: None,
        drive_zero_after_s: None,
    }
}

fn drive(
    opts: &Options,
    goal: Goal,
    launcher: &mut Launcher,
    recorder: &mut Recorder,
    goal_pub: &agv_ipc::Publisher<Goal>,
    rec: &mut Recording,
    applied: &mut Vec<AppliedFault>,
) -> Result<(bool, String, f64), DemoError> {
    // Ready: poses flow (the estimator runs on the drives' odometry).
    let deadline = Instant::now() + Duration::from_secs(60);
    while recorder.poses == 0 {
        launcher.poll();
        recorder.poll(rec);
        if !launcher.healthy() {
            return Err(DemoError::StartUpFailed {
                status: format!("{:?}", launcher.status()),
            });
        }
        if Instant::now() > deadline {
            return Err(DemoError::NoPose);
        }
        if shutdown_requested() {
            return Ok((false, "interrupted".into(), 0.0));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let kills: Vec<&Fault> = opts
        .faults
        .iter()
        .filter(|f| !f.kind.is_simulators())
        .collect();
    let mut next_kill = 0;
    let mut rig_shown = 0;
    let start = Instant::now();
    let mut last_goal = Instant::now() - Duration::from_secs(10);
    let mut last_progress = Instant::now();
    let mut reached_at: Option<Instant> = None;
    loop {
        launcher.poll();
        recorder.poll(rec);
        // (Re)send the goal until a path for it exists.
        if recorder.last_path.is_none_or(|(_, g, _)| g != goal.goal_id)
            && last_goal.elapsed() > Duration::from_secs(1)
        {
            goal_pub.publish(&goal)?;
            last_goal = Instant::now();
        }
        goal_pub.update_connections()?;
        let tracking = recorder.last_cmd.and_then(|c| c.tracking());
        if tracking == Some(TrackingState::GoalReached) && reached_at.is_none() {
            reached_at = Some(Instant::now());
        }
        let elapsed = start.elapsed().as_secs_f64();
        // The kills, in time order (the simulator does its faults itself).
        while let Some(f) = kills.get(next_kill)
            && elapsed >= f.at_s
        {
            next_kill += 1;
            let a = inject(f, launcher);
            if opts.progress {
                eprintln!("agv demo: t = {elapsed:5.1} s  fault {f}: {}", a.what);
            }
            applied.push(a);
        }
        if opts.progress {
            for e in &recorder.rig_events[rig_shown..] {
                eprintln!(
                    "agv demo: t = {elapsed:5.1} s  agv-sim fault #{} {:?}: {:?} at sim time {:.3} s{}",
                    e.index,
                    e.kind(),
                    e.phase(),
                    e.sim_time_s,
                    if e.phase() == Some(RigFaultPhase::WheelsCommandedZero) {
                        format!(", {:.3} s after the fault", e.after_s)
                    } else {
                        String::new()
                    }
                );
            }
            rig_shown = recorder.rig_events.len();
        }
        if opts.progress && last_progress.elapsed() >= Duration::from_secs(1) {
            last_progress = Instant::now();
            let dist = recorder
                .last_truth
                .map(|t| ((t.x - goal.x).powi(2) + (t.y - goal.y).powi(2)).sqrt());
            let plan = recorder.last_path.map_or(0, |p| p.0);
            let field = recorder
                .last_field
                .map_or(String::new(), |f| match f.state() {
                    Some(FieldState::Clear) => String::new(),
                    Some(s) => format!("  field {s:?}"),
                    None => format!("  field code {}", f.state),
                });
            eprintln!(
                "agv demo: t = {elapsed:5.1} s  distance to goal {}  state {}  plan {plan}{field}",
                dist.map_or("?".into(), |d| format!("{d:5.2} m")),
                tracking.map_or("waiting".into(), |t| format!("{t:?}")),
            );
        }
        // One more second of recording after the goal, then stop.
        if let Some(t) = reached_at
            && t.elapsed() > Duration::from_secs(1)
        {
            return Ok((true, "goal reached".into(), elapsed));
        }
        if elapsed > opts.timeout_s {
            return Ok((
                false,
                format!("timeout after {:.0} s", opts.timeout_s),
                elapsed,
            ));
        }
        if !launcher.healthy() {
            return Ok((
                false,
                format!("a process failed: {:?}", launcher.status()),
                elapsed,
            ));
        }
        if shutdown_requested() {
            return Ok((false, "interrupted".into(), elapsed));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn the_recorder_subscribes_to_every_topic_of_the_contract() {
        let domain = format!("demo-recorder-{}", std::process::id());
        let bus = Bus::open_in("demo-recorder-test", Some(&domain)).expect("bus");
        let recorder = Recorder::new(&bus).expect("recorder");
        let subscribed: std::collections::BTreeSet<&str> = recorder
            .lost_counts()
            .iter()
            .map(|(name, _)| *name)
            .collect();
        // Not recorded: an operator's initial pose and map save requests with their answers
        // (not yet in the recording's channels; the estimator logs each save) and the
        // user-space CAN bus (one instance per bus name; candump-like tools read it).
        let expected: std::collections::BTreeSet<&str> = agv_ipc_types::service::ALL
            .iter()
            .copied()
            .filter(|t| {
                ![
                    agv_ipc_types::service::INITIAL_POSE,
                    agv_ipc_types::service::MAP_SAVE_REQUEST,
                    agv_ipc_types::service::MAP_SAVE_RESULT,
                    agv_ipc_types::service::CAN_BUS,
                ]
                .contains(t)
            })
            .collect();
        assert_eq!(subscribed, expected);
        drop(recorder);
        drop(bus);
        let _ = agv_ipc::cleanup_domain(Some(&domain));
    }

    fn event(index: u32, phase: RigFaultPhase, origin_ns: u64, after_s: f64) -> RigFault {
        RigFault {
            header: Header {
                origin_ns,
                ..Header::default()
            },
            sim_time_s: origin_ns as f64 / 1e9,
            after_s,
            drive_zero_after_s: [after_s, 0.1],
            index,
            phase: phase.code(),
            ..RigFault::default()
        }
    }

    /// The simulator's events become the applied faults, matched by their index in the
    /// list agv-sim was given; one it never started is not done.
    #[test]
    fn the_simulators_events_are_the_faults_done() {
        let faults: Vec<Fault> = [
            "scanner-drop@3",
            "drive-silent:left@8+2",
            "nav200-garbage@9+3",
        ]
        .iter()
        .map(|s| s.parse().unwrap())
        .collect();
        let events = [
            event(1, RigFaultPhase::Started, 8_000, 0.0),
            event(0, RigFaultPhase::Started, 3_000, 0.0),
            event(1, RigFaultPhase::WheelsCommandedZero, 8_250, 0.25),
            event(1, RigFaultPhase::Ended, 10_000, 2.0),
        ];
        let mut applied = vec![AppliedFault {
            fault: "kill:planner@5".parse().unwrap(),
            done_ns: 5_000,
            what: "sent SIGKILL".into(),
            done: true,
            ended_ns: None,
            wheels_zero_after_s: None,
            drive_zero_after_s: None,
        }];
        sim_faults_applied(&faults, &events, &mut applied);
        let order: Vec<String> = applied.iter().map(|a| a.fault.to_string()).collect();
        assert_eq!(
            order,
            [
                "scanner-drop@3",
                "kill:planner@5",
                "drive-silent:left@8+2",
                "nav200-garbage@9+3"
            ]
        );
        let silent = &applied[2];
        assert!(
            silent.done
                && silent
                    .what
                    .starts_with("agv-sim cut the left drive's CAN link")
        );
        assert_eq!(silent.done_ns, 8_000);
        assert_eq!(silent.ended_ns, Some(10_000));
        assert_eq!(silent.wheels_zero_after_s, Some(0.25));
        assert_eq!(silent.drive_zero_after_s, Some([0.25, 0.1]));
        let drop = &applied[0];
        assert!(drop.done && drop.wheels_zero_after_s.is_none() && drop.ended_ns.is_none());
        let garbage = &applied[3];
        assert!(!garbage.done, "{garbage:?}");
        assert!(garbage.what.contains("did not report it"), "{garbage:?}");
    }
}
