//! agv-sim: the hardware of the HIL rig, over the real protocols.
//!
//! `agv-sim --world FILE` runs the world in real time: the vehicle's physics at 1 kHz, two
//! CiA 402 drives on the CAN interface of the configuration, an LMS151 on TCP (at the
//! configuration's `devices.laser.address` in its dialect, 127.0.0.1:2112 CoLa-B in the
//! simulator's; the other dialect only with `--laser-cola-a/-b`) streaming ray-cast scans at
//! the world's scan rate, and
//! the ground truth on its own topic (for the evaluation only), and the world's walkers (moving
//! obstacles) on theirs with it. Any client can talk to it:
//! our drivers, can-utils, a third-party CoLa client.
//!
//! Without `--config` it runs on the simulator's configuration (`deploy/config/sim.toml`:
//! the drives on the user-space CAN bus `user:sim`). The LMS151 measures from power-up, as
//! the device does; the NAV200's pty link is removed when the simulator ends.
//!
//! Hardware faults for the fault campaign (`--fault`, or `AGV_SIM_FAULTS` from `agv demo
//! --fault`; see `agv_sim::fault`): a drive's CAN transceiver cut, the LMS151's client
//! connection closed, NAV200 garbage; timed from the first goal on the bus (the simulator is
//! the rig: it reads the goal only for that) or from its start, each start, end and "both
//! wheels commanded 0 at the drives" published on `agv/v1/rig_fault` and logged.
//!
//! `agv-sim export-map WORLD --out DIR` writes the given map (known objects only) in ROS
//! map_server format for the planner.

use std::io::{ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use agv_can::CanEvent;
use agv_canopen::encoder::{VelocityUnit, WheelScale};
use agv_canopen::{Frame, NodeId};
use agv_cola::{Deframer, Dialect, Telegram};
use agv_devices::cia402::{Drive as DriveDevice, DriveDeviceConfig};
use agv_devices::lms151::{Lms151, Lms151Config};
use agv_ipc::{Bus, shutdown_requested};
use agv_ipc_types::{
    Goal, rig::GroundTruth, rig::RigFault, rig::RigFaultKind, rig::RigFaultPhase,
    rig::TRUTH_MAX_WALKERS, rig::WalkerState, rig::WalkerTruth,
};
use agv_model::Pose2;
use agv_sim::fault::{self, EventKind, Origin, Schedule};
use agv_sim::{Lidar, Scan, Side, Sim, World};
use clap::{Parser, Subcommand};
use tracing::{info, warn};

/// The vehicle simulator.
#[derive(Debug, Parser)]
#[command(
    name = "agv-sim",
    version,
    about,
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Write the world's given map (known objects only) in ROS map_server format.
    ExportMap {
        /// The world file.
        world: PathBuf,
        /// Output directory.
        #[arg(long, default_value = ".")]
        out: PathBuf,
        /// Cell size, m.
        #[arg(long, default_value_t = 0.1)]
        resolution: f64,
        /// Base name of the YAML and PGM files.
        #[arg(long, default_value = "map")]
        name: String,
    },
}

#[derive(Debug, clap::Args)]
struct RunArgs {
    /// The world file (walls, obstacles, poles, reflectors, start, goal, noise).
    #[arg(long, default_value = "services/world/worlds/paper-hall.toml")]
    world: PathBuf,
    /// Seed of every noise source (default: the world's).
    #[arg(long, env = "AGV_SIM_SEED")]
    seed: Option<u64>,
    /// The vehicle configuration: the CAN interface and node ids of the drives, their
    /// velocity unit, the NAV200's link. The simulator's own by default (the user-space CAN
    /// bus `user:sim`), so that `agv-sim --world FILE` alone runs.
    #[arg(long, default_value = DEFAULT_CONFIG)]
    config: PathBuf,
    /// The CAN interface of the drives (default: the configuration's `devices.can.interface`).
    #[arg(long)]
    can: Option<String>,
    /// Address of the LMS151's CoLa-B port (default: the configuration's
    /// `devices.laser.address` when its dialect is CoLa-B, else none).
    #[arg(long)]
    laser_cola_b: Option<String>,
    /// Address of the LMS151's CoLa-A port (default: the configuration's
    /// `devices.laser.address` when its dialect is CoLa-A, else none).
    #[arg(long)]
    laser_cola_a: Option<String>,
    /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
    /// Ignore the world's slip (encoder odometry then equals truth within quantisation).
    #[arg(long)]
    no_slip: bool,
    /// Faults of the emulated hardware, `KIND[:ARG]@T[+D]`, comma separated or repeated:
    /// `drive-silent:right|left|both@T+D`, `scanner-drop@T`, `nav200-garbage@T+D`
    /// (`agv demo --fault` passes its simulator faults in AGV_SIM_FAULTS).
    #[arg(
        long = "fault",
        env = "AGV_SIM_FAULTS",
        value_delimiter = ',',
        value_name = "FAULT"
    )]
    faults: Vec<fault::Fault>,
    /// What the fault times count from: the first goal seen on the bus, or the start.
    #[arg(long, value_enum, default_value_t = FaultOrigin::Goal)]
    fault_origin: FaultOrigin,
}

/// The configuration `agv-sim` runs with when none is given: the simulator's.
const DEFAULT_CONFIG: &str = "deploy/config/sim.toml";

/// `--fault-origin`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum FaultOrigin {
    /// The first goal the simulator sees on the bus (what `agv demo --fault` times mean).
    Goal,
    /// The simulator's start (sim time 0).
    Start,
}

/// What the physics loop tells the device threads about the active faults.
#[derive(Debug, Default)]
struct RigFaults {
    /// Incremented by each scanner drop: a laser client connected before closes.
    scanner_drops: AtomicU32,
    /// The NAV200 answers with random bytes.
    nav200_garbage: AtomicBool,
}

/// What the physics thread shares with the device servers.
#[derive(Debug, Clone, Copy)]
struct Snapshot {
    time_s: f64,
    pose: Pose2,
    twist: agv_model::Twist,
    /// When each walker's start trigger fired (`Walker::triggered_at`, in the world's order):
    /// the laser's copy of the world walks them from then.
    walker_starts: [Option<f64>; agv_sim::walker::MAX_WALKERS],
}

impl Snapshot {
    /// The pose at `t`, extrapolated along the last twist (the snapshot is up to 10 ms old).
    fn pose_at(&self, t: f64) -> Pose2 {
        let dt = (t - self.time_s).clamp(0.0, 0.05);
        agv_model::integrate_twist(self.pose, self.twist, dt)
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    agv_runtime::init_logging("agv-sim");
    match cli.command {
        Some(Cmd::ExportMap {
            world,
            out,
            resolution,
            name,
        }) => export(&world, &out, resolution, &name),
        None => run(&cli.run),
    }
}

fn export(world: &std::path::Path, out: &std::path::Path, resolution: f64, name: &str) -> ExitCode {
    let world = match World::load(world) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("agv-sim export-map: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = std::fs::create_dir_all(out) {
        eprintln!("agv-sim export-map: cannot create {}: {e}", out.display());
        return ExitCode::from(1);
    }
    match agv_sim::export_map(&world, resolution, out, name) {
        Ok((yaml, pgm)) => {
            println!("{}", yaml.display());
            println!("{}", pgm.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("agv-sim export-map: {e}");
            ExitCode::from(1)
        }
    }
}

fn run(args: &RunArgs) -> ExitCode {
    let mut world = match World::load(&args.world) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("agv-sim: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(seed) = args.seed {
        world.seed = seed;
    }
    if args.no_slip {
        world.slip = agv_sim::world::Slip::default();
    }
    let config = match agv_runtime::load_config(&args.config, "agv-sim") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let interface = args
        .can
        .clone()
        .unwrap_or(config.devices.can.interface.clone());
    let unit = match config.devices.can.velocity_unit {
        agv_config::VelocityUnit::CountsPerSecond => VelocityUnit::CountsPerSecond,
        agv_config::VelocityUnit::MotorRpm => VelocityUnit::MotorRpm,
    };
    // The drives report what the TRUE hardware (the world's) measures.
    let scale = match WheelScale::new(
        f64::from(world.drives.counts_per_rev),
        world.drives.gear_ratio,
        unit,
    ) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("agv-sim: {}: drives: {e}", args.world.display());
            return ExitCode::from(2);
        }
    };
    let nodes = [
        config.devices.can.right.node_id,
        config.devices.can.left.node_id,
    ];
    let inverted = [
        config.devices.can.right.inverted,
        config.devices.can.left.inverted,
    ];
    let Ok(nodes) = nodes
        .map(NodeId::new)
        .into_iter()
        .collect::<Result<Vec<_>, _>>()
    else {
        eprintln!("agv-sim: bad node ids in {}", args.config.display());
        return ExitCode::from(2);
    };

    let transport = match agv_can::open(&interface) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("agv-sim: {e}");
            return ExitCode::from(1);
        }
    };
    let bus = match Bus::open("agv-sim") {
        Ok(b) => b,
        Err(e) => {
            eprintln!("agv-sim: {e}");
            return ExitCode::from(1);
        }
    };
    let truth = match bus.publisher::<GroundTruth>() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("agv-sim: {e}");
            return ExitCode::from(1);
        }
    };
    // Only a world with walkers publishes them.
    let walker_truth = if world.walkers.is_empty() {
        None
    } else {
        match bus.publisher::<WalkerTruth>() {
            Ok(p) => Some(p),
            Err(e) => {
                eprintln!("agv-sim: {e}");
                return ExitCode::from(1);
            }
        }
    };

    // The rig's faults: their events on the rig's own topic (the campaign's evaluation). The
    // simulator is the rig, not navigation: it may read the goal, only to time its faults
    // from the first one.
    let schedule = Schedule::new(
        args.faults.clone(),
        match args.fault_origin {
            FaultOrigin::Goal => Origin::FirstGoal,
            FaultOrigin::Start => Origin::Start,
        },
    );
    let rig_pub = match bus.publisher::<RigFault>() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("agv-sim: {e}");
            return ExitCode::from(1);
        }
    };
    let goal_sub = if schedule.waits_for_goal() {
        match bus.subscriber::<Goal>() {
            Ok(s) => Some(s),
            Err(e) => {
                eprintln!("agv-sim: {e}");
                return ExitCode::from(1);
            }
        }
    } else {
        None
    };
    for f in schedule.faults() {
        info!(fault = %f, origin = ?args.fault_origin, "fault scheduled");
    }
    let rig = Arc::new(RigFaults::default());

    let shared = Arc::new(Mutex::new(Snapshot {
        time_s: 0.0,
        pose: world.start,
        twist: agv_model::Twist::default(),
        walker_starts: [None; agv_sim::walker::MAX_WALKERS],
    }));
    let world = Arc::new(world);
    let clock = Instant::now();
    let mut servers = Vec::new();
    // The scanner is served where the vehicle's configuration says it is (so that two
    // simulated vehicles, or a test beside a demo, do not fight over one port), and in the
    // other dialect only where asked.
    let configured = |d: agv_config::ColaDialect| {
        (config.devices.laser.dialect == d).then(|| config.devices.laser.address.clone())
    };
    let endpoints = [
        (
            args.laser_cola_b
                .clone()
                .or_else(|| configured(agv_config::ColaDialect::ColaB)),
            Dialect::ColaB,
        ),
        (
            args.laser_cola_a
                .clone()
                .or_else(|| configured(agv_config::ColaDialect::ColaA)),
            Dialect::ColaA,
        ),
    ];
    for (addr, dialect) in endpoints
        .iter()
        .filter_map(|(a, d)| a.as_ref().map(|a| (a, *d)))
    {
        let listener = match TcpListener::bind(addr.as_str()) {
            Ok(l) => l,
            Err(e) => {
                eprintln!("agv-sim: cannot listen on {addr} for the LMS151 ({dialect:?}): {e}");
                return ExitCode::from(1);
            }
        };
        let (world, shared, rig) = (world.clone(), shared.clone(), rig.clone());
        servers.push(std::thread::spawn(move || {
            laser_server(listener, dialect, &world, &shared, &rig, clock)
        }));
        println!("agv-sim: LMS151 {dialect:?} on {addr}");
    }
    let link = PathBuf::from(&config.devices.nav200.port);
    let byte_order = match config.devices.nav200.byte_order {
        agv_config::ByteOrder::Little => agv_nav200::ByteOrder::Little,
        agv_config::ByteOrder::Big => agv_nav200::ByteOrder::Big,
    };
    match nav200_pty(&link) {
        Ok((master, slave)) => {
            use serialport::SerialPort;
            let (world, shared, rig) = (world.clone(), shared.clone(), rig.clone());
            let slave_name = slave.name().unwrap_or_default();
            println!(
                "agv-sim: NAV200 on {slave_name}, linked at {}",
                link.display()
            );
            servers.push(std::thread::spawn(move || {
                nav200_server(master, slave, byte_order, &world, &shared, &rig, clock);
            }));
        }
        Err(e) => {
            eprintln!(
                "agv-sim: cannot create the NAV200's pseudo-terminal at {}: {e}",
                link.display()
            );
            return ExitCode::from(1);
        }
    }
    println!(
        "agv-sim: drives (nodes {}, {}) on {interface}",
        nodes[0].get(),
        nodes[1].get()
    );
    let _ = std::io::stdout().flush();
    for (i, w) in world.walkers.iter().enumerate() {
        info!(
            walker = i,
            name = w.name.as_deref().unwrap_or(""),
            start_time_s = w.start_time,
            end_time_s = w.end_time(),
            speed_m_s = w.speed,
            "walker in the world"
        );
    }
    info!(world = %args.world.display(), seed = world.seed, "agv-sim started");

    let device_config = DriveDeviceConfig {
        command_timeout_s: world.drives.command_timeout_s,
        ..DriveDeviceConfig::default()
    };
    let mut drives = [
        DriveDevice::new(nodes[0], device_config),
        DriveDevice::new(nodes[1], device_config),
    ];
    for d in &mut drives {
        d.power_on(0.0);
    }
    let mut sim = Sim::new((*world).clone());
    let mut out: Vec<Frame> = Vec::with_capacity(32);
    let mut physics = Physics {
        step: 0,
        inverted,
        scale,
        collided_reported: false,
        faults: schedule,
        fault_events: Vec::with_capacity(8),
        silent: [false; 2],
        truth_unnotified: false,
    };
    let mut receive_errors = 0u64;
    // Event-driven real time: the loop sleeps until a frame arrives or the next ground-truth
    // sample is due, then brings the physics up to the wall clock in fixed 1 ms steps (step
    // k covers [k, k+1) ms) and answers the frames at once, at the physics time. A drive
    // thus answers a SYNC within microseconds, as a real one does, instead of at the next
    // millisecond tick, and the process wakes about 300 times a second instead of 1,000.
    loop {
        if shutdown_requested()
            || args
                .duration
                .is_some_and(|d| clock.elapsed().as_secs_f64() > d)
        {
            break;
        }
        let next_truth = Duration::from_secs_f64(physics.next_truth_time_s());
        let wait = next_truth.saturating_sub(clock.elapsed());
        let first = match transport.recv(wait) {
            Ok(ev) => ev,
            Err(e) => {
                receive_errors += 1;
                if receive_errors.is_power_of_two() {
                    warn!(%e, receive_errors, "CAN receive failed");
                }
                // Do not spin on a failing interface: keep the physics' pace.
                std::thread::sleep(wait.max(Duration::from_millis(1)));
                None
            }
        };
        let now = clock.elapsed().as_secs_f64();
        if let Some(goals) = &goal_sub
            && physics.faults.waits_for_goal()
            && let Ok(Some(_)) = goals.try_recv()
        {
            info!(
                sim_time_s = physics.time_s(),
                "first goal seen: the faults' times count from now"
            );
            physics.faults.on_goal(physics.time_s());
        }
        physics.catch_up(
            now,
            &mut sim,
            &mut drives,
            (&truth, walker_truth.as_ref()),
            &shared,
            &mut out,
        );
        report_faults(&mut physics, &rig, &rig_pub, clock);
        let t = physics.time_s();
        let mut event = first;
        while let Some(ev) = event {
            if let CanEvent::Frame(f) = ev
                && !f.is_extended()
                && let Ok(id) = u16::try_from(f.id())
                && let Ok(frame) = Frame::new(id, f.data())
            {
                for d in &mut drives {
                    d.on_frame(t, &frame, &mut out);
                }
            }
            event = transport.recv(Duration::ZERO).ok().flatten();
        }
        // The answers as one burst: can-driver wakes once for the TPDOs of both drives.
        for f in out.drain(..) {
            if let Ok(cf) = agv_can::CanFrame::new(f.id(), f.data()) {
                let _ = transport.send_deferred(&cf);
            }
        }
        let _ = transport.flush();
        physics.notify_truth((&truth, walker_truth.as_ref()));
    }
    // The NAV200's link points at a pty that dies with the process: no dangling link.
    remove_link(&link);
    info!(
        time_s = clock.elapsed().as_secs_f64(),
        distance_m = sim.vehicle.distance_travelled(),
        "agv-sim stopped"
    );
    ExitCode::SUCCESS
}

/// The vehicle's physics in fixed 1 ms steps and the drives' side of it.
struct Physics {
    /// Steps done: the physics time is `step` ms.
    step: u64,
    /// Per drive (right, left): mounted mirrored, counting the other way.
    inverted: [bool; 2],
    scale: WheelScale,
    collided_reported: bool,
    /// The rig's faults, advanced with the physics.
    faults: Schedule,
    /// Their events since the loop last reported them.
    fault_events: Vec<fault::Event>,
    /// Per drive: its transceiver is cut now.
    silent: [bool; 2],
    /// Ground truth was queued and its subscribers not woken yet.
    truth_unnotified: bool,
}

impl Physics {
    const DT_S: f64 = 0.001;
    /// The drives' wheels, in the order of the drives.
    const SIDES: [Side; 2] = [Side::Right, Side::Left];
    /// Ground truth every this many steps (100 Hz).
    const TRUTH_EVERY: u64 = 10;

    /// The physics time, s.
    fn time_s(&self) -> f64 {
        self.step as f64 * Self::DT_S
    }

    /// When the next ground-truth sample is due, s.
    fn next_truth_time_s(&self) -> f64 {
        ((self.step / Self::TRUTH_EVERY) + 1) as f64 * Self::TRUTH_EVERY as f64 * Self::DT_S
    }

    /// Runs every step that ends at or before `now` (s): the drives' own timing (heartbeat,
    /// command timeout) at each step's start, the motors, the encoders, the ground truth.
    fn catch_up(
        &mut self,
        now: f64,
        sim: &mut Sim,
        drives: &mut [DriveDevice; 2],
        truth: Truth<'_>,
        shared: &Mutex<Snapshot>,
        out: &mut Vec<Frame>,
    ) {
        while (self.step + 1) as f64 * Self::DT_S <= now {
            let t = self.time_s();
            // The faults due by this step, before the drives run.
            self.faults.poll(t, &mut self.fault_events);
            let silent = self.faults.effects().silent;
            if silent != self.silent {
                self.silent = silent;
                for (d, s) in drives.iter_mut().zip(silent) {
                    d.set_silent(s);
                }
            }
            let mut demand = [0i32; 2];
            for (i, drive) in drives.iter_mut().enumerate() {
                drive.poll(t, out);
                let m = drive.motor(t);
                // What the drive is commanded to: the target it heard (0 after its own
                // command timeout, in a quick stop or not enabled), not its profile ramp's
                // demand, which reaches 0 only at the end of the braking.
                demand[i] = drive.target_velocity(t);
                let sign = if self.inverted[i] { -1.0 } else { 1.0 };
                sim.vehicle.set_enabled(Self::SIDES[i], m.enabled);
                sim.vehicle.command(
                    Self::SIDES[i],
                    sign * self.scale.wheel_rad_s(m.target_velocity),
                );
            }
            self.faults.watch_demand(t, demand, &mut self.fault_events);
            if let Err(e) = sim.step(Self::DT_S) {
                warn!(%e, "physics step refused");
            }
            self.step += 1;
            // Encoders -> drives (the mirrored drive counts the other way).
            let counts = sim.vehicle.encoder_counts();
            for (i, c) in [counts.right, counts.left].into_iter().enumerate() {
                let sign: i64 = if self.inverted[i] { -1 } else { 1 };
                let raw = (i64::from(c) * sign) as i32;
                let w = sim.vehicle.drive(Self::SIDES[i]).velocity() * sign as f64;
                drives[i].set_feedback(raw, self.scale.target_velocity(w));
            }
            if self.step.is_multiple_of(Self::TRUTH_EVERY) {
                self.publish_truth(sim, truth, shared);
            }
        }
    }

    /// The ground truth on its topic (and the walkers on theirs, at the same time), and the
    /// snapshot the device servers read.
    fn publish_truth(&mut self, sim: &Sim, (truth, walkers): Truth<'_>, shared: &Mutex<Snapshot>) {
        let t = self.time_s();
        let pose = sim.pose();
        let twist = sim.vehicle.twist();
        let mut walker_starts = [None; agv_sim::walker::MAX_WALKERS];
        for (slot, w) in walker_starts.iter_mut().zip(&sim.world.walkers) {
            *slot = w.triggered_at;
        }
        if let Ok(mut s) = shared.lock() {
            for (i, (old, new)) in s.walker_starts.iter().zip(walker_starts).enumerate() {
                if let (None, Some(at)) = (old, new) {
                    info!(
                        walker = i,
                        t = at,
                        x = pose.x,
                        y = pose.y,
                        "walker started: the vehicle came within its start_when_within_m"
                    );
                }
            }
            *s = Snapshot {
                time_s: t,
                pose,
                twist,
                walker_starts,
            };
        }
        let wheels = sim.vehicle.wheel_angles();
        let collision = sim.vehicle.in_collision();
        if collision && !self.collided_reported {
            warn!(x = pose.x, y = pose.y, "the vehicle touches an obstacle");
        }
        self.collided_reported = collision;
        // Queued now, its subscribers woken after the drives answered (`notify_truth`): the
        // evaluation's wake-ups stay off the SYNC's path.
        let _ = truth.send_with(|s| {
            *s = GroundTruth {
                sim_time_s: t,
                x: pose.x,
                y: pose.y,
                theta: pose.theta,
                v: twist.v,
                omega: twist.omega,
                wheel_angle_rad: [wheels.right, wheels.left],
                collision: u8::from(collision),
                ..GroundTruth::default()
            }
        });
        if let Some(publisher) = walkers {
            let _ = publisher.send_with(|s| fill_walkers(s, &sim.world, t));
        }
        self.truth_unnotified = true;
    }

    /// Wakes the subscribers of the ground truth (and walkers) queued since the last call.
    fn notify_truth(&mut self, (truth, walkers): Truth<'_>) {
        if std::mem::take(&mut self.truth_unnotified) {
            let _ = truth.notify();
            if let Some(w) = walkers {
                let _ = w.notify();
            }
        }
    }
}

/// The two truth topics: the vehicle's, and the walkers' (a world with walkers only).
type Truth<'a> = (
    &'a agv_ipc::Publisher<GroundTruth>,
    Option<&'a agv_ipc::Publisher<WalkerTruth>>,
);

// The world's limit fits the sample.
const _: () = assert!(agv_sim::walker::MAX_WALKERS <= TRUTH_MAX_WALKERS);

/// The walkers of `world` at time `t` into the sample `s`.
fn fill_walkers(s: &mut WalkerTruth, world: &World, t: f64) {
    s.sim_time_s = t;
    let n = world.walkers.len().min(TRUTH_MAX_WALKERS);
    s.count = n as u32;
    for (slot, w) in s.walkers.iter_mut().zip(&world.walkers) {
        let (p, v) = (w.position(t), w.velocity(t));
        *slot = WalkerState {
            x: p.x,
            y: p.y,
            vx: v.x,
            vy: v.y,
            radius_m: w.bounding_radius(),
            walking: u8::from(w.walking(t)),
            triggered: u8::from(w.start_when_within_m.is_some()),
            _reserved: [0; 2],
            start_s: w.start() as f32,
        };
    }
}

/// The fault events of the last physics steps: applied to the device threads (scanner drop,
/// NAV200 garbage), logged, and published on the rig's topic with the monotonic time they
/// happened at in `origin_ns`.
fn report_faults(
    physics: &mut Physics,
    rig: &RigFaults,
    publisher: &agv_ipc::Publisher<RigFault>,
    clock: Instant,
) {
    if physics.fault_events.is_empty() {
        return;
    }
    rig.nav200_garbage
        .store(physics.faults.effects().nav200_garbage, Ordering::Relaxed);
    let now_ns = agv_ipc::clock::monotonic_ns();
    let now_s = clock.elapsed().as_secs_f64();
    for e in physics.fault_events.drain(..) {
        let (kind, drives) = match e.fault.kind {
            fault::FaultKind::DriveSilent(d) => (RigFaultKind::DriveSilent, d.bits()),
            fault::FaultKind::ScannerDrop => (RigFaultKind::ScannerDrop, 0),
            fault::FaultKind::Nav200Garbage => (RigFaultKind::Nav200Garbage, 0),
        };
        let (phase, after_s, per_drive) = match e.what {
            EventKind::Started => (RigFaultPhase::Started, 0.0, [f64::NAN; 2]),
            EventKind::Ended => (RigFaultPhase::Ended, e.fault.duration_s, [f64::NAN; 2]),
            EventKind::WheelsCommandedZero {
                after_s,
                drive_after_s,
            } => (RigFaultPhase::WheelsCommandedZero, after_s, drive_after_s),
        };
        if e.what == EventKind::Started && e.fault.kind == fault::FaultKind::ScannerDrop {
            rig.scanner_drops.fetch_add(1, Ordering::Relaxed);
        }
        match e.what {
            EventKind::Started => info!(fault = %e.fault, sim_time_s = e.time_s, "fault started"),
            EventKind::Ended => info!(fault = %e.fault, sim_time_s = e.time_s, "fault ended"),
            EventKind::WheelsCommandedZero { .. } => info!(
                fault = %e.fault,
                sim_time_s = e.time_s,
                after_s,
                right_after_s = per_drive[0],
                left_after_s = per_drive[1],
                "both wheels commanded 0 at the drives"
            ),
        }
        // When it happened on CLOCK_MONOTONIC: now less the sim time since.
        let ago_ns = ((now_s - e.time_s).max(0.0) * 1e9) as u64;
        let _ = publisher.publish(&RigFault {
            header: agv_ipc_types::Header {
                origin_ns: now_ns.saturating_sub(ago_ns),
                ..Default::default()
            },
            sim_time_s: e.time_s,
            after_s,
            duration_s: e.fault.duration_s,
            drive_zero_after_s: per_drive,
            index: e.index as u32,
            kind: kind.code(),
            phase: phase.code(),
            drives,
            _reserved: 0,
        });
    }
}

/// Removes the NAV200's link if it still is a symbolic link (it points at this process's
/// pty, which is gone when the process ends).
fn remove_link(link: &std::path::Path) {
    if std::fs::symlink_metadata(link).is_ok_and(|m| m.file_type().is_symlink())
        && let Err(e) = std::fs::remove_file(link)
    {
        warn!(link = %link.display(), %e, "cannot remove the NAV200's link");
    }
}

/// A pty pair whose slave is linked at `link` (replacing an old link).
fn nav200_pty(
    link: &std::path::Path,
) -> Result<(serialport::TTYPort, serialport::TTYPort), String> {
    use serialport::SerialPort;
    let (master, slave) = serialport::TTYPort::pair().map_err(|e| e.to_string())?;
    let name = slave.name().ok_or("the pty has no name")?;
    if let Some(dir) = link.parent() {
        let _ = std::fs::create_dir_all(dir);
    }
    match std::fs::symlink_metadata(link) {
        Ok(m) if m.file_type().is_symlink() => {
            std::fs::remove_file(link).map_err(|e| e.to_string())?
        }
        Ok(_) => {
            return Err(format!(
                "{} exists and is not a symbolic link",
                link.display()
            ));
        }
        Err(_) => {}
    }
    std::os::unix::fs::symlink(&name, link).map_err(|e| e.to_string())?;
    Ok((master, slave))
}

/// The NAV200 on its serial line: answers what the host sends with the device's replies,
/// the position measured from the true pose with the NAV200's noise, only with at least 3
/// reflectors in sight.
fn nav200_server(
    mut master: serialport::TTYPort,
    _slave: serialport::TTYPort,
    order: agv_nav200::ByteOrder,
    world: &World,
    shared: &Mutex<Snapshot>,
    rig: &RigFaults,
    clock: Instant,
) {
    use serialport::SerialPort;

    // The garbage of `nav200-garbage`: seeded by the world, a stream of its own.
    let mut garbage = agv_sim::rng::Rng::stream(world.seed, "nav200-garbage");
    let mut garbage_reported = false;

    let mut device = agv_devices::nav200::Nav200Device::new(order);
    let mut sensor = agv_sim::Nav200::new(world);
    let mut buf = [0u8; 512];
    let mut out = Vec::with_capacity(64);
    let mut next_measurement = 0.0;
    while !shutdown_requested() {
        let now = clock.elapsed().as_secs_f64();
        if now >= next_measurement {
            // The device updates its position about every 100 ms (its rotation).
            next_measurement = now + 0.1;
            let pose = shared.lock().map(|s| s.pose_at(now)).unwrap_or(world.start);
            let fix = match sensor.measure(world, pose) {
                agv_sim::Nav200Reading::Position { pose, reflectors } => Some((
                    pose.x,
                    pose.y,
                    pose.theta,
                    100u8,
                    reflectors.len().min(255) as u8,
                )),
                agv_sim::Nav200Reading::NoPosition { .. } => None,
            };
            device.set_pose(fix);
        }
        // Block in the read until the host asks or the next measurement is due.
        let wait = (next_measurement - clock.elapsed().as_secs_f64()).clamp(0.001, 0.1);
        let _ = master.set_timeout(Duration::from_secs_f64(wait));
        match master.read(&mut buf) {
            Ok(0) => {}
            Ok(n) => {
                out.clear();
                device.push(&buf[..n], &mut out);
                let garbled = rig.nav200_garbage.load(Ordering::Relaxed);
                if garbled != garbage_reported {
                    garbage_reported = garbled;
                    info!(garbage = garbled, "NAV200: answering with random bytes");
                }
                if garbled {
                    // As many random bytes as a reply has, for each request.
                    let len = out.len().max(1);
                    out.clear();
                    out.extend((0..len).map(|_| garbage.next_u64() as u8));
                }
                if !out.is_empty() && master.write_all(&out).is_err() {
                    warn!("NAV200: write to the pty failed");
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
                ) => {}
            // No client has the slave open yet (EIO on Linux): wait for one.
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// The LMS151 on one TCP port: one client at a time, as the device serves its port.
fn laser_server(
    listener: TcpListener,
    dialect: Dialect,
    world: &World,
    shared: &Mutex<Snapshot>,
    rig: &RigFaults,
    clock: Instant,
) {
    if listener.set_nonblocking(true).is_err() {
        return;
    }
    while !shutdown_requested() {
        match listener.accept() {
            Ok((stream, peer)) => {
                info!(%peer, ?dialect, "LMS151 client connected");
                if serve_laser(stream, dialect, world, shared, rig, clock) {
                    info!(%peer, ?dialect, "LMS151: dropped the client's connection (fault)");
                } else {
                    info!(%peer, ?dialect, "LMS151 client left");
                }
            }
            // Nothing to accept: look again in 100 ms (a client connects once).
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(100))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

/// Serves one client until it leaves (false) or a scanner-drop fault closes its
/// connection (true).
fn serve_laser(
    mut stream: TcpStream,
    dialect: Dialect,
    world: &World,
    shared: &Mutex<Snapshot>,
    rig: &RigFaults,
    clock: Instant,
) -> bool {
    if stream.set_nonblocking(false).is_err()
        || stream
            .set_read_timeout(Some(Duration::from_millis(2)))
            .is_err()
    {
        return false;
    }
    let drops = rig.scanner_drops.load(Ordering::Relaxed);
    let _ = stream.set_nodelay(true);
    // Measuring since the simulator's start, as a real LMS1xx does after power-up: a client
    // that only subscribes (`sEN LMDscandata 1`) gets scans.
    let mut device = Lms151::new(Lms151Config {
        measure_at_power_up: true,
        ..Lms151Config::default()
    });
    let mut lidar = Lidar::new(world);
    // A copy whose walkers start when the physics thread's triggers fired.
    let mut world = world.clone();
    let mut deframer = Deframer::new(dialect, agv_cola::DEFAULT_MAX_TELEGRAM);
    let mut buf = [0u8; 4096];
    let mut out = Vec::with_capacity(8192);
    let mut scan = Scan::default();
    let mut ranges: Vec<f32> = Vec::with_capacity(1081);
    let period = 1.0 / world.laser.scan_rate_hz.max(1.0);
    let mut next_scan = 0.0;
    while !shutdown_requested() {
        if rig.scanner_drops.load(Ordering::Relaxed) != drops {
            // The device closes the connection (the stream is dropped on return).
            let _ = stream.shutdown(std::net::Shutdown::Both);
            return true;
        }
        // Block in the read until a request comes or the next scan is due (never longer
        // than 50 ms, to notice a shutdown).
        let wait = if device.streaming(clock.elapsed().as_secs_f64()) {
            next_scan - clock.elapsed().as_secs_f64()
        } else {
            0.05
        };
        let wait = Duration::from_secs_f64(wait.clamp(0.0005, 0.05));
        if stream.set_read_timeout(Some(wait)).is_err() {
            return false;
        }
        match stream.read(&mut buf) {
            Ok(0) => return false,
            Ok(n) => deframer.push(&buf[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) => {}
            Err(_) => return false,
        }
        let now = clock.elapsed().as_secs_f64();
        while let Some(item) = deframer.next_telegram() {
            // A telegram that does not parse gets the device's error reply.
            let reply = match item.map(|p| Telegram::parse(dialect, p)) {
                Ok(Ok(request)) => device.handle(now, &request),
                Ok(Err(_)) => Telegram::Error(agv_cola::SopasError::UNKNOWN_COLA_COMMAND),
                Err(_) => continue,
            };
            out.clear();
            Lms151::frame(dialect, &reply, &mut out);
            if stream.write_all(&out).is_err() {
                return false;
            }
        }
        if device.streaming(now) && now >= next_scan {
            next_scan = if now - next_scan > period {
                now + period
            } else {
                next_scan + period
            };
            let (pose, starts) = shared
                .lock()
                .map(|s| (s.pose_at(now), s.walker_starts))
                .unwrap_or((world.start, [None; agv_sim::walker::MAX_WALKERS]));
            for (w, start) in world.walkers.iter_mut().zip(starts) {
                w.triggered_at = start;
            }
            // The walkers where they are at the scan's time (the simulator's clock).
            lidar.scan_at_into(&world, now, pose, &mut scan);
            ranges.clear();
            ranges.extend(scan.ranges.iter().map(|&r| r as f32));
            let telegram = device.scan(now, &ranges, &scan.intensities);
            out.clear();
            Lms151::frame(dialect, &telegram, &mut out);
            if stream.write_all(&out).is_err() {
                return false;
            }
        }
    }
    false
}
