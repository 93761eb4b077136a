//! `agv demo`: the paper's experiment against the simulator, judged against the ground
//! truth: report.json, plots (SVG), a recording (MCAP, opens in Foxglove), a summary.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use crate::output::{EXIT_BAD_INPUT, EXIT_FAILURE};

/// `agv demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output directory.
    #[arg(long, default_value = "demo-out")]
    out: PathBuf,
    /// The world.
    #[arg(long, default_value = "services/world/worlds/paper-hall.toml")]
    world: PathBuf,
    /// The launch profile.
    #[arg(long, default_value = "deploy/profiles/sim.toml")]
    profile: PathBuf,
    /// The simulator's vehicle configuration to start from.
    #[arg(long, default_value = "deploy/config/sim.toml")]
    config: PathBuf,
    /// Seed of the simulator's noise (default: the world's).
    #[arg(long)]
    seed: Option<u64>,
    /// Give up after this long without reaching the goal, s.
    #[arg(long, default_value_t = 240.0)]
    timeout: f64,
    /// No progress line.
    #[arg(long)]
    quiet: bool,
    /// The drives' CAN interface (default: the configuration's, the user-space bus
    /// `user:sim`); e.g. `vcan0` for the kernel's SocketCAN (`ip link add dev vcan0 type vcan`).
    #[arg(long, value_name = "IFACE")]
    can: Option<String>,
    /// A fault to inject, `KIND[:ARG]@T[+D]` with T in s after the goal and D its duration:
    /// `kill:PROCESS@T` sends SIGKILL to a process of the profile; the simulator's:
    /// `drive-silent:right|left|both@T+D` (the drive's CAN link cut for D s),
    /// `scanner-drop@T` (the LMS151 closes the connection), `nav200-garbage@T+D` (random
    /// bytes for D s). Repeatable.
    #[arg(long, value_name = "KIND[:ARG]@T[+D]")]
    fault: Vec<agv_demo::Fault>,
    /// The channels of recording.mcap, comma-separated, in order: `all`, `plain` (the
    /// `agv/v1/...` channels, what `agv replay` reads), `foxglove` (`/tf`, `/scan`, ...), a
    /// channel (`agv/v1/laser_scan` or `laser_scan`, `/scan`), `-CHANNEL` to leave one out
    /// (first: from all), or `none` (no file). The report and plots are computed either way.
    #[arg(long, value_name = "CHANNELS", default_value = "all")]
    record: agv_report::mcap::Selection,
    /// Least time between two occupancy grids written to the recording, s (0: every grid that
    /// changed).
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    record_grid_interval: f64,
    /// Write the estimator's map (its confirmed landmarks, the versioned map file) to FILE
    /// when the run stops (estimator.save_map_file).
    #[arg(long, value_name = "FILE", conflicts_with = "map")]
    save_map: Option<PathBuf>,
    /// Localise on the map FILE (a --save-map of an earlier run) instead of mapping:
    /// estimator.mode = "localize", estimator.map_file = FILE.
    #[arg(long, value_name = "FILE")]
    map: Option<PathBuf>,
}

/// Runs `agv demo`.
pub fn run(args: &DemoArgs) -> ExitCode {
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        eprintln!("agv demo: --timeout must be > 0");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    if !(args.record_grid_interval.is_finite() && args.record_grid_interval >= 0.0) {
        eprintln!("agv demo: --record-grid-interval must be >= 0 s");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let opts = agv_demo::Options {
        out: args.out.clone(),
        world: args.world.clone(),
        profile: args.profile.clone(),
        config: args.config.clone(),
        seed: args.seed,
        timeout_s: args.timeout,
        progress: !args.quiet,
        can: args.can.clone(),
        faults: args.fault.clone(),
        save_map: args.save_map.clone(),
        map: args.map.clone(),
    };
    let run = match agv_demo::run(&opts) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("agv demo: {e}");
            return ExitCode::from(EXIT_FAILURE);
        }
    };
    // r, b and the inflation radius of the configuration the run used.
    let params = agv_report::ReportParams::from_config(&run.config);
    let report = agv_report::Report::compute(&run.recording, &run.world, &params);
    let report_path = args.out.join("report.json");
    // The report, plus what the run ran on (the drives' interface).
    let written = serde_json::to_value(&report)
        .map(|mut v| {
            if let Some(m) = v.as_object_mut() {
                m.insert(
                    "can_interface".into(),
                    run.config.devices.can.interface.clone().into(),
                );
                let goal_ns = run.recording.goal().first().map_or(0, |g| g.recv_ns);
                let faults: Vec<serde_json::Value> = run
                    .faults
                    .iter()
                    .map(|f| {
                        // What the fault did, from the recording (and the simulator's figure).
                        let o = f
                            .done
                            .then(|| agv_demo::fault::analyse_fault(&run.recording, goal_ns, f));
                        serde_json::json!({
                            "fault": f.fault.to_string(),
                            "at_s": f.fault.at_s,
                            "done_ns": f.done_ns,
                            "done": f.done,
                            "what": f.what,
                            "ended_ns": f.ended_ns,
                            "wheels_zero_after_s": f.wheels_zero_after_s,
                            "drive_zero_after_s": f.drive_zero_after_s,
                            "heartbeat_period_s": run.config.devices.can.heartbeat_period_s,
                            "control_period_s": run.config.control.period_s,
                            "moving_at_fault": o.as_ref().map(|o| o.moving_at_fault),
                            "stopped_after_s": o.as_ref().and_then(|o| o.stopped_after_s),
                            "zero_command_after_s":
                                o.as_ref().and_then(|o| o.zero_command_after_s),
                            "moving_again_after_s":
                                o.as_ref().and_then(|o| o.moving_again_after_s),
                        })
                    })
                    .collect();
                m.insert("faults".into(), faults.into());
            }
            v
        })
        .and_then(|v| serde_json::to_string_pretty(&v))
        .map_err(|e| e.to_string())
        .and_then(|j| std::fs::write(&report_path, j + "\n").map_err(|e| e.to_string()));
    if let Err(e) = written {
        eprintln!("agv demo: cannot write {}: {e}", report_path.display());
        return ExitCode::from(EXIT_FAILURE);
    }
    if let Err(e) = agv_report::write_plots(&args.out, &run.recording, &run.world, &report) {
        eprintln!("agv demo: cannot write the plots: {e}");
    }
    let mcap_path = args.out.join("recording.mcap");
    let recorded = if args.record.is_empty() {
        // Not an old file from an earlier run beside this run's report.
        match std::fs::remove_file(&mcap_path) {
            Ok(()) => println!(
                "agv demo: --record none: removed the earlier {}",
                mcap_path.display()
            ),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => eprintln!("agv demo: cannot remove {}: {e}", mcap_path.display()),
        }
        None
    } else {
        let mcap_opts = agv_report::mcap::McapOptions {
            laser_offset_m: run.config.vehicle.laser_offset_m,
            field: Some(agv_report::safety::FieldGeometry::from_config(&run.config)),
            grid_min_interval_s: args.record_grid_interval,
            topics: args.record.clone(),
            ..agv_report::mcap::McapOptions::default()
        };
        match agv_report::mcap::write_recording_file(&mcap_path, &run.recording, &mcap_opts) {
            Ok(stats) => Some(stats),
            Err(e) => {
                eprintln!("agv demo: cannot write {}: {e}", mcap_path.display());
                None
            }
        }
    };
    println!("{}", report.summary_text());
    for f in &run.faults {
        println!("fault {}: {}", f.fault, f.what);
    }
    if let Some(stats) = &recorded {
        println!(
            "agv demo: recording.mcap: {} channels, {} messages, {} bytes ({} chunks, zstd)",
            stats.channels, stats.messages, stats.bytes, stats.chunks
        );
    }
    println!(
        "agv demo: {} ({}, drives on {}); written to {}: report.json, map.svg, tracking.svg, positioning.svg, {}processes.log",
        if run.goal_reached {
            "goal reached"
        } else {
            "goal NOT reached"
        },
        run.ended,
        run.config.devices.can.interface,
        args.out.display(),
        if recorded.is_some() {
            "recording.mcap, "
        } else {
            ""
        }
    );
    if run.goal_reached {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_FAILURE)
    }
}
