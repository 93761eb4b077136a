//! `agv bench`: latency benchmarks (they report figures, they assert nothing).

use std::path::PathBuf;
use std::process::ExitCode;

use agv_bench::ipc::{Options, Payload, PeerSpec, Touch, Transport};
use clap::Subcommand;

#[derive(Debug, Subcommand)]
pub(crate) enum BenchCommand {
    /// One-way latency of IPC transports between two OS processes, side by side with the
    /// machine's floor (a shared cache line), on the real sample types.
    Ipc(BenchIpcArgs),
    /// Latency of the running control loop, from the stamps every sample carries: each hop,
    /// the whole chain, SYNC jitter (as sent, and on the user-space CAN bus as it arrives),
    /// the laser path. Starts the sim profile in a private domain (or attaches to a running
    /// set with --attach).
    Loop(BenchLoopArgs),
    /// SYNC interval jitter from the kernel's timestamps of a `candump -L` log (SocketCAN:
    /// vcan0, can0), the SYNC as it arrived on the bus.
    SyncJitter(BenchSyncJitterArgs),
    /// Where each hop's time goes inside the estimator and the controller: the stage traces
    /// a process set wrote with AGV_STAGE_TRACE=DIR (wake, take, compute, send, notify).
    Stages(BenchStagesArgs),
    /// The peer process of `agv bench ipc` (started by it; not for direct use).
    #[command(hide = true)]
    IpcPeer(BenchPeerArgs),
}

#[derive(Debug, clap::Args)]
pub(crate) struct BenchIpcArgs {
    /// Recorded exchanges per transport and payload (each gives two one-way samples).
    #[arg(long, default_value_t = 20_000)]
    iterations: u64,
    /// Exchanges before recording starts.
    #[arg(long, default_value_t = 2_000)]
    warmup: u64,
    /// Transports, comma-separated: floor, iceoryx2-poll, iceoryx2-event, uds, tcp,
    /// crossbeam.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "floor,iceoryx2-poll,iceoryx2-event,uds,tcp,crossbeam"
    )]
    transport: Vec<String>,
    /// Payload types, comma-separated: WheelOdometry, LaserScan, Path.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "WheelOdometry,LaserScan,Path"
    )]
    payload: Vec<String>,
    /// What the receiver reads of each message before it takes its clock, comma-separated:
    /// `header` (the stamp only; UDS and TCP have copied the payload already), `checksum`
    /// (every byte of the payload, the same way for every transport). Each transport and
    /// payload is measured once per mode.
    #[arg(long, value_delimiter = ',', default_value = "header,checksum")]
    touch: Vec<String>,
    /// Pin the two sides to these CPUs, `A,B` (for example `0,1`).
    #[arg(long, value_delimiter = ',')]
    pin: Option<Vec<usize>>,
    /// Sleep this many µs before each exchange and record only the direction whose
    /// receiver slept that long (10000: a control period, as the loop's processes sleep
    /// between their inputs); default: back to back, both directions. With a pace, give
    /// fewer --iterations (1500 at 10000 µs: 15 s per transport and payload).
    #[arg(long, value_name = "US")]
    pace_us: Option<u64>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// Write an HDR-style latency-by-percentile plot (SVG), one per payload: FILE gets the
    /// payload name inserted before its extension.
    #[arg(long)]
    plot: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub(crate) struct BenchPeerArgs {
    #[arg(long)]
    transport: String,
    #[arg(long)]
    payload: String,
    #[arg(long)]
    touch: String,
    #[arg(long)]
    iterations: u64,
    #[arg(long)]
    warmup: u64,
    #[arg(long)]
    rendezvous: String,
    #[arg(long)]
    samples_out: PathBuf,
    #[arg(long)]
    cpu: Option<usize>,
}

/// `agv bench sync-jitter`.
#[derive(Debug, clap::Args)]
pub(crate) struct BenchSyncJitterArgs {
    /// The `candump -L` log (`-` for standard input).
    file: PathBuf,
    /// The SYNC period in seconds (default: the log's median SYNC interval).
    #[arg(long)]
    period_s: Option<f64>,
    /// Only this interface's SYNCs (needed when the log holds several).
    #[arg(long)]
    iface: Option<String>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// `agv bench stages`.
#[derive(Debug, clap::Args)]
pub(crate) struct BenchStagesArgs {
    /// The directory of the traces (`AGV_STAGE_TRACE=DIR agv bench loop ...`).
    dir: PathBuf,
    /// Leave out each trace's first seconds (the start-up, before the vehicle drives).
    #[arg(long, default_value_t = 5.0)]
    skip_s: f64,
    /// Print one JSON array.
    #[arg(long)]
    json: bool,
}

/// `agv bench loop`.
#[derive(Debug, clap::Args)]
pub(crate) struct BenchLoopArgs {
    /// Seconds to measure.
    #[arg(long, default_value_t = 20.0)]
    duration: f64,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Add a CPU and memory stressor on every CPU while measuring.
    #[arg(long)]
    load: bool,
    /// Measure a process set that is already running (its domain: AGV_IPC_DOMAIN) instead of
    /// starting the sim profile.
    #[arg(long)]
    attach: bool,
    /// The world of the sim profile (its goal is sent so that the vehicle drives).
    #[arg(long, default_value = "services/world/worlds/paper-hall.toml")]
    world: std::path::PathBuf,
    /// The launch profile.
    #[arg(long, default_value = "deploy/profiles/sim.toml")]
    profile: std::path::PathBuf,
    /// The vehicle configuration of the sim profile.
    #[arg(long, default_value = "deploy/config/sim.toml")]
    config: std::path::PathBuf,
}

fn bench_loop(args: &BenchLoopArgs) -> ExitCode {
    use agv_ipc::Bus;
    if !(args.duration.is_finite() && args.duration > 0.0) {
        eprintln!("agv bench loop: --duration must be > 0");
        return ExitCode::from(2);
    }
    let config = match agv_config::load(&args.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("agv bench loop: {e}");
            return ExitCode::from(2);
        }
    };
    let domain = if args.attach {
        std::env::var(agv_ipc::DOMAIN_ENV).ok()
    } else {
        Some(format!("bench{}", std::process::id()))
    };
    let bus = match Bus::open_in("agv-bench-loop", domain.as_deref()) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("agv bench loop: {e}");
            return ExitCode::from(1);
        }
    };
    let probes = match agv_bench::loop_bench::Probes::new(&bus) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("agv bench loop: {e}");
            return ExitCode::from(1);
        }
    };
    let mut launcher = None;
    let mut goal = None;
    if !args.attach {
        let profile = match agv_launcher::Profile::load(&args.profile) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("agv bench loop: {e}");
                return ExitCode::from(2);
            }
        };
        let world = match agv_world::World::load(&args.world) {
            Ok(w) => w,
            Err(e) => {
                eprintln!("agv bench loop: {e}");
                return ExitCode::from(2);
            }
        };
        let mut vars = std::collections::BTreeMap::new();
        vars.insert("world".to_string(), args.world.display().to_string());
        vars.insert("config".to_string(), args.config.display().to_string());
        let mut env = std::collections::BTreeMap::new();
        if let Some(d) = &domain {
            env.insert(agv_ipc::DOMAIN_ENV.to_string(), d.clone());
        }
        eprintln!(
            "agv bench loop: starting the sim profile in domain {}",
            domain.as_deref().unwrap_or("default")
        );
        match agv_launcher::Launcher::start(
            &profile,
            vars,
            env,
            Box::new(|_| {}),
            &agv_ipc::shutdown_requested,
        ) {
            Ok(l) => launcher = Some(l),
            Err(e) => {
                eprintln!("agv bench loop: {e}");
                return ExitCode::from(1);
            }
        }
        goal = Some(agv_ipc_types::Goal {
            x: world.goal.x,
            y: world.goal.y,
            theta: world.goal.theta,
            position_tolerance_m: config.controller.goal_position_tolerance_m,
            heading_tolerance_rad: config.controller.goal_heading_tolerance_rad,
            goal_id: 1,
            ..agv_ipc_types::Goal::default()
        });
        // The estimator needs a moment for its first poses before the goal means anything.
        std::thread::sleep(std::time::Duration::from_secs(1));
    }
    // The SYNC as it arrives on the bus: this process joins the user-space bus as one more
    // participant. On SocketCAN, candump's timestamps are the way (agv bench sync-jitter).
    let iface = &config.devices.can.interface;
    let sync = match iface.strip_prefix("user:") {
        Some(name) => {
            // Room for every SYNC of the window, twice over.
            let capacity = (2.0 * args.duration / config.control.period_s) as usize + 1024;
            match agv_bench::loop_bench::SyncProbe::start(domain.as_deref(), name, capacity) {
                Ok(p) => agv_bench::loop_bench::SyncSource::Probe(p),
                Err(e) => agv_bench::loop_bench::SyncSource::NotMeasured(e.to_string()),
            }
        }
        None => agv_bench::loop_bench::SyncSource::NotMeasured(format!(
            "not measured: {iface} is not a user-space bus; record it with candump -L and \
             run agv bench sync-jitter on the log"
        )),
    };
    let load = args.load.then(agv_bench::loop_bench::Load::start);
    // Let the vehicle drive (the laser path's replans need a goal), inside the window.
    let goals = bus.publisher::<agv_ipc_types::Goal>().ok();
    let report = agv_bench::loop_bench::measure(
        &probes,
        sync,
        std::time::Duration::from_secs_f64(args.duration),
        config.control.period_s,
        load.is_some(),
        || {
            if let (Some(g), Some(p)) = (goal, goals.as_ref()) {
                let _ = p.publish(&g);
            }
        },
    );
    drop(load);
    if let Some(mut l) = launcher {
        l.stop();
        drop(l);
        // Every port of this process holds its node: all of them go before the clean-up,
        // or the domain counts this process as alive and keeps its management file.
        drop(goals);
        drop(probes);
        drop(bus);
        match agv_ipc::cleanup_domain(domain.as_deref()) {
            Ok(c) if c.alive > 0 || c.failed > 0 => eprintln!(
                "agv bench loop: shared memory of domain {} not cleaned: {} nodes alive, {} \
                 dead nodes not removable",
                domain.as_deref().unwrap_or("default"),
                c.alive,
                c.failed
            ),
            Ok(_) => {}
            Err(e) => eprintln!("agv bench loop: shared-memory clean-up: {e}"),
        }
    }
    if args.json {
        match serde_json::to_string(&report) {
            Ok(j) => println!("{j}"),
            Err(e) => {
                eprintln!("agv bench loop: {e}");
                return ExitCode::from(1);
            }
        }
    } else {
        print!("{}", agv_bench::loop_bench::format(&report));
    }
    ExitCode::SUCCESS
}

pub(crate) fn run(command: &BenchCommand) -> ExitCode {
    match command {
        BenchCommand::Ipc(args) => ipc(args),
        BenchCommand::Loop(args) => bench_loop(args),
        BenchCommand::SyncJitter(args) => sync_jitter(args),
        BenchCommand::Stages(args) => stages(args),
        BenchCommand::IpcPeer(args) => ipc_peer(args),
    }
}

fn sync_jitter(args: &BenchSyncJitterArgs) -> ExitCode {
    use std::io::BufReader;
    let result = if args.file.as_os_str() == "-" {
        agv_bench::sync_log::analyse(
            std::io::stdin().lock(),
            args.iface.as_deref(),
            args.period_s,
        )
    } else {
        match std::fs::File::open(&args.file) {
            Ok(f) => agv_bench::sync_log::analyse(
                BufReader::new(f),
                args.iface.as_deref(),
                args.period_s,
            ),
            Err(e) => {
                eprintln!(
                    "agv bench sync-jitter: {}: cannot read: {e}",
                    args.file.display()
                );
                return ExitCode::from(2);
            }
        }
    };
    let report = match result {
        Ok(r) => r,
        Err(e) => {
            eprintln!("agv bench sync-jitter: {}: {e}", args.file.display());
            return ExitCode::from(2);
        }
    };
    print_report(
        "sync-jitter",
        args.json,
        &report,
        agv_bench::sync_log::format,
    )
}

/// Prints `report` as one JSON line or as `format`'s text.
fn print_report<T: serde::Serialize + ?Sized>(
    command: &str,
    json: bool,
    report: &T,
    format: impl Fn(&T) -> String,
) -> ExitCode {
    if json {
        match serde_json::to_string(report) {
            Ok(j) => println!("{j}"),
            Err(e) => {
                eprintln!("agv bench {command}: {e}");
                return ExitCode::from(1);
            }
        }
    } else {
        print!("{}", format(report));
    }
    ExitCode::SUCCESS
}

fn stages(args: &BenchStagesArgs) -> ExitCode {
    let reports = match agv_bench::stages::analyse_dir(&args.dir, args.skip_s) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("agv bench stages: {e}");
            return ExitCode::from(2);
        }
    };
    print_report("stages", args.json, &reports[..], agv_bench::stages::format)
}

fn usage(msg: String) -> ExitCode {
    eprintln!("agv bench: {msg}");
    ExitCode::from(2)
}

fn ipc(args: &BenchIpcArgs) -> ExitCode {
    let mut transports = Vec::new();
    for t in &args.transport {
        match Transport::from_name(t) {
            Some(t) => transports.push(t),
            None => return usage(format!("unknown transport {t:?}")),
        }
    }
    let mut payloads = Vec::new();
    for p in &args.payload {
        match Payload::from_name(p) {
            Some(p) => payloads.push(p),
            None => return usage(format!("unknown payload {p:?}")),
        }
    }
    let mut touches = Vec::new();
    for t in &args.touch {
        match Touch::from_name(t) {
            Some(t) => touches.push(t),
            None => return usage(format!("unknown touch mode {t:?} (header, checksum)")),
        }
    }
    if args.iterations == 0 {
        return usage("--iterations must be > 0".into());
    }
    let (cpu_a, cpu_b) = match args.pin.as_deref() {
        Some([a, b]) => (Some(*a), Some(*b)),
        Some(other) => {
            return usage(format!(
                "--pin takes two CPUs, A,B (got {} values)",
                other.len()
            ));
        }
        _ => (None, None),
    };
    let opts = Options {
        transports,
        payloads: payloads.clone(),
        touches: touches.clone(),
        iterations: args.iterations,
        warmup: args.warmup,
        cpu_a,
        cpu_b,
        pace: args.pace_us.map(std::time::Duration::from_micros),
    };
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("agv bench ipc: cannot find my own executable: {e}");
            return ExitCode::from(1);
        }
    };
    let spawn = |spec: &PeerSpec| {
        let mut c = std::process::Command::new(&exe);
        c.args(["bench", "ipc-peer"]).args(spec.to_args());
        c
    };
    let results = match agv_bench::ipc::run(&opts, &spawn) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("agv bench ipc: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some(plot) = &args.plot {
        for p in &payloads {
            let curves: Vec<_> = results
                .iter()
                .filter(|m| m.payload == p.name())
                .map(|m| agv_bench::stats::Curve {
                    label: if touches.len() > 1 {
                        format!("{} ({})", m.transport, m.touch)
                    } else {
                        m.transport.to_string()
                    },
                    sorted: &m.sorted,
                })
                .collect();
            let stem = plot
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("latency");
            let ext = plot.extension().and_then(|s| s.to_str()).unwrap_or("svg");
            let path = plot.with_file_name(format!("{stem}-{}.{ext}", p.name()));
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                let _ = std::fs::create_dir_all(dir);
            }
            let title = format!("One-way latency, {} ({} B)", p.name(), p.bytes());
            if let Err(e) = std::fs::write(&path, agv_bench::stats::hdr_svg(&title, &curves)) {
                eprintln!("agv bench ipc: cannot write {}: {e}", path.display());
                return ExitCode::from(1);
            }
            if !args.json {
                println!("plot: {}", path.display());
            }
        }
    }
    if args.json {
        println!("{}", serde_json::json!({ "results": results }));
        return ExitCode::SUCCESS;
    }
    println!(
        "{:<15} {:<14} {:<9} {:>7} {:>8} {:>9} {:>9} {:>9} {:>9} {:>10} {:>9} {:>9}",
        "transport",
        "payload",
        "touch",
        "bytes",
        "samples",
        "p50 us",
        "p90 us",
        "p99 us",
        "p99.9 us",
        "max us",
        "p50/floor",
        "p99/floor"
    );
    let us = |ns: u64| ns as f64 / 1000.0;
    for m in &results {
        let floor = results
            .iter()
            .find(|f| f.transport == "floor" && f.payload == m.payload && f.touch == m.touch);
        let ratio = |pick: fn(&agv_bench::Percentiles) -> u64| match floor {
            Some(f) if pick(&f.latency) > 0 => {
                format!("{:.1}x", pick(&m.latency) as f64 / pick(&f.latency) as f64)
            }
            _ => "-".to_string(),
        };
        let l = &m.latency;
        println!(
            "{:<15} {:<14} {:<9} {:>7} {:>8} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>10.2} {:>9} {:>9}",
            m.transport,
            m.payload,
            m.touch,
            m.bytes,
            l.samples,
            us(l.p50_ns),
            us(l.p90_ns),
            us(l.p99_ns),
            us(l.p999_ns),
            us(l.max_ns),
            ratio(|p| p.p50_ns),
            ratio(|p| p.p99_ns)
        );
    }
    ExitCode::SUCCESS
}

fn ipc_peer(args: &BenchPeerArgs) -> ExitCode {
    let (Some(transport), Some(payload), Some(touch)) = (
        Transport::from_name(&args.transport),
        Payload::from_name(&args.payload),
        Touch::from_name(&args.touch),
    ) else {
        return usage(format!("bad peer arguments {args:?}"));
    };
    let spec = PeerSpec {
        transport,
        payload,
        touch,
        iterations: args.iterations,
        warmup: args.warmup,
        rendezvous: args.rendezvous.clone(),
        samples_out: args.samples_out.clone(),
        cpu: args.cpu,
    };
    match agv_bench::ipc::run_peer(&spec) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("agv bench ipc-peer: {e}");
            ExitCode::from(1)
        }
    }
}
