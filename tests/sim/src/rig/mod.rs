//! The simulator process's side of the rig: threads, sockets, the clock. [`run`] owns the
//! world in real time: the physics loop (`physics.rs`) on the CAN interface, an LMS151 per
//! configured TCP port (`laser.rs`), the NAV200 on a pseudo-terminal (`nav200.rs`), the ground
//! truth and the rig's fault events on their topics (`faults.rs`). The rest of this crate is
//! the pure core it drives; `src/main.rs` only parses the options and loads the files.

use std::io::Write;
use std::net::TcpListener;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use agv_can::{CanError, CanEvent};
use agv_canopen::encoder::{ScaleError, VelocityUnit, WheelScale};
use agv_canopen::{Frame, NodeId};
use agv_cola::Dialect;
use agv_config::Config;
use agv_devices::cia402::{Drive as DriveDevice, DriveDeviceConfig};
use agv_ipc::{Bus, IpcError, shutdown_requested};
use agv_ipc_types::{Goal, rig::GroundTruth, rig::RigFault, rig::WalkerTruth};
use tracing::{info, warn};

use crate::fault::Schedule;
use crate::{Sim, World};

mod faults;
mod laser;
mod nav200;
pub mod options;
mod physics;

use faults::{RigFaults, report_faults};
use laser::laser_server;
pub use nav200::PtyError;
use nav200::{nav200_pty, nav200_server, remove_link};
pub use options::{DEFAULT_CONFIG, FaultOrigin, RunOptions};
use physics::{Physics, Snapshot};

/// Why the simulator cannot run.
#[derive(Debug)]
pub enum RigError {
    /// The world's drives give no wheel scale.
    Drives {
        /// The world file.
        world: PathBuf,
        /// Why.
        source: ScaleError,
    },
    /// The configuration's drive node ids are not CANopen node ids (1-127).
    NodeIds(PathBuf),
    /// The CAN interface cannot be opened.
    Can(CanError),
    /// The bus or a topic cannot be opened.
    Ipc(IpcError),
    /// An LMS151 port cannot be listened on.
    Listen {
        /// The address.
        addr: String,
        /// Its dialect.
        dialect: Dialect,
        /// Why.
        source: std::io::Error,
    },
    /// The NAV200's pseudo-terminal cannot be made.
    Pty {
        /// Where it was to be linked.
        link: PathBuf,
        /// Why.
        source: PtyError,
    },
}

impl RigError {
    /// The process's exit code for it: 2 for what the files say, 1 for the machine.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Drives { .. } | Self::NodeIds(_) => 2,
            Self::Can(_) | Self::Ipc(_) | Self::Listen { .. } | Self::Pty { .. } => 1,
        }
    }
}

impl std::fmt::Display for RigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Drives { world, source } => write!(f, "{}: drives: {source}", world.display()),
            Self::NodeIds(config) => write!(f, "bad node ids in {}", config.display()),
            Self::Can(e) => write!(f, "{e}"),
            Self::Ipc(e) => write!(f, "{e}"),
            Self::Listen {
                addr,
                dialect,
                source,
            } => write!(
                f,
                "cannot listen on {addr} for the LMS151 ({dialect:?}): {source}"
            ),
            Self::Pty { link, source } => write!(
                f,
                "cannot create the NAV200's pseudo-terminal at {}: {source}",
                link.display()
            ),
        }
    }
}

impl std::error::Error for RigError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Drives { source, .. } => Some(source),
            Self::NodeIds(_) => None,
            Self::Can(e) => Some(e),
            Self::Ipc(e) => Some(e),
            Self::Listen { source, .. } => Some(source),
            Self::Pty { source, .. } => Some(source),
        }
    }
}

impl From<IpcError> for RigError {
    fn from(e: IpcError) -> Self {
        Self::Ipc(e)
    }
}

/// Runs `world` in real time on the devices of `config` until SIGINT/SIGTERM or the
/// duration of `opts`.
pub fn run(world: World, config: &Config, opts: &RunOptions) -> Result<(), RigError> {
    let interface = opts
        .can
        .clone()
        .unwrap_or(config.devices.can.interface.clone());
    let unit = match config.devices.can.velocity_unit {
        agv_config::VelocityUnit::CountsPerSecond => VelocityUnit::CountsPerSecond,
        agv_config::VelocityUnit::MotorRpm => VelocityUnit::MotorRpm,
    };
    // The drives report what the TRUE hardware (the world's) measures.
    let scale = WheelScale::new(
        f64::from(world.drives.counts_per_rev),
        world.drives.gear_ratio,
        unit,
    )
    .map_err(|source| RigError::Drives {
        world: opts.world.clone(),
        source,
    })?;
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
        return Err(RigError::NodeIds(opts.config.clone()));
    };

    let transport = agv_can::open(&interface).map_err(RigError::Can)?;
    let bus = Bus::open("agv-sim")?;
    let truth = bus.publisher::<GroundTruth>()?;
    // Only a world with walkers publishes them.
    let walker_truth = if world.walkers.is_empty() {
        None
    } else {
        Some(bus.publisher::<WalkerTruth>()?)
    };

    // The rig's faults: their events on the rig's own topic (the campaign's evaluation). The
    // simulator is the rig, not navigation: it may read the goal, only to time its faults
    // from the first one.
    let schedule = Schedule::new(opts.faults.clone(), opts.fault_origin.origin());
    let rig_pub = bus.publisher::<RigFault>()?;
    let goal_sub = if schedule.waits_for_goal() {
        Some(bus.polling_subscriber::<Goal>()?)
    } else {
        None
    };
    for f in schedule.faults() {
        info!(fault = %f, origin = ?opts.fault_origin, "fault scheduled");
    }
    let rig = Arc::new(RigFaults::default());

    let shared = Arc::new(Mutex::new(Snapshot {
        time_s: 0.0,
        pose: world.start,
        twist: agv_model::Twist::default(),
        walker_starts: [None; crate::walker::MAX_WALKERS],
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
            opts.laser_cola_b
                .clone()
                .or_else(|| configured(agv_config::ColaDialect::ColaB)),
            Dialect::ColaB,
        ),
        (
            opts.laser_cola_a
                .clone()
                .or_else(|| configured(agv_config::ColaDialect::ColaA)),
            Dialect::ColaA,
        ),
    ];
    for (addr, dialect) in endpoints
        .iter()
        .filter_map(|(a, d)| a.as_ref().map(|a| (a, *d)))
    {
        let listener = TcpListener::bind(addr.as_str()).map_err(|source| RigError::Listen {
            addr: addr.clone(),
            dialect,
            source,
        })?;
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
        Err(source) => return Err(RigError::Pty { link, source }),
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
    info!(world = %opts.world.display(), seed = world.seed, "agv-sim started");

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
            || opts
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
    Ok(())
}
