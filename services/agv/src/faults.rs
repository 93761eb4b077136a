//! `agv faults`: the fault campaign the project runs on itself.
//!
//! - `agv faults table`: `agv demo` once per fault (SIGKILL of each process of the vehicle at
//!   each given time after the goal; the simulator's faults: a drive silent for 2 s, the
//!   scanner's connection dropped, NAV200 garbage for 3 s) and a few runs under a CPU hog on
//!   every core (`--set` picks among the three); per run the goal, its error, the closest
//!   approach, the time from the fault to the vehicle at rest and to motion again, for a
//!   silent drive the time to both wheels commanded 0 at the drives against its criterion
//!   (within 3 heartbeat periods), and the estimator's status timeline. A Markdown table
//!   (RELIABILITY.md carries one) and a JSON file.
//! - `agv faults kill-cycles`: SIGKILL and restart of one process under the launcher, N
//!   times, with the shared-memory file count before, during and after.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Args, Subcommand};

use crate::output::{EXIT_BAD_INPUT, EXIT_FAILURE};

/// The vehicle's processes (the sim profile's, without the simulator).
const VEHICLE: [&str; 6] = [
    "can-driver",
    "laser-driver",
    "nav200-reader",
    "estimator",
    "planner",
    "controller",
];

/// `agv faults`.
#[derive(Debug, Subcommand)]
pub enum FaultsCommand {
    /// The fault table: `agv demo` with each fault, and under CPU load.
    Table(TableArgs),
    /// SIGKILL and restart of one process, N times: what stays in /dev/shm.
    KillCycles(KillCyclesArgs),
}

/// `agv faults table`.
#[derive(Debug, Args)]
pub struct TableArgs {
    /// Output directory (one sub-directory per run, faults.md, faults.json).
    #[arg(long, default_value = "faults-out")]
    out: PathBuf,
    /// Times of the SIGKILL after the goal, s (repeatable).
    #[arg(long = "at", default_values_t = [8.0, 15.0])]
    at: Vec<f64>,
    /// Processes to kill (repeatable; default: the six of the vehicle).
    #[arg(long = "process")]
    processes: Vec<String>,
    /// Which runs (repeatable): `kills` (each process at each --at), `sim` (the
    /// simulator's faults at --sim-at: a drive silent for 2 s, the scanner dropped, NAV200
    /// garbage for 3 s), `load` (the CPU hog runs).
    #[arg(long = "set", value_enum, default_values_t = [RunSet::Kills, RunSet::Sim, RunSet::Load])]
    sets: Vec<RunSet>,
    /// Time of the simulator's faults after the goal, s.
    #[arg(long, default_value_t = 8.0)]
    sim_at: f64,
    /// The drive the silent-drive run cuts off.
    #[arg(long, default_value = "left", value_parser = ["right", "left", "both"])]
    silent_drive: String,
    /// Runs with a CPU hog on every core (no other fault).
    #[arg(long, default_value_t = 3)]
    load_runs: u32,
    /// The world.
    #[arg(long, default_value = "services/world/worlds/paper-hall.toml")]
    world: PathBuf,
    /// The launch profile.
    #[arg(long, default_value = "deploy/profiles/sim.toml")]
    profile: PathBuf,
    /// The simulator's vehicle configuration.
    #[arg(long, default_value = "deploy/config/sim.toml")]
    config: PathBuf,
    /// Give up a run after this long without reaching the goal, s.
    #[arg(long, default_value_t = 120.0)]
    timeout: f64,
    /// A run passes when it reaches the goal within this, m.
    #[arg(long, default_value_t = 0.05)]
    goal_bound: f64,
}

/// The kinds of run of `agv faults table`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RunSet {
    /// SIGKILL of each process at each time.
    Kills,
    /// The simulator's faults: a silent drive, the scanner dropped, NAV200 garbage.
    Sim,
    /// Runs under a CPU hog on every core.
    Load,
}

/// The simulator's faults of the table at `at_s`: the drive silent for 2 s, the scanner's
/// connection dropped, the NAV200 answering garbage for 3 s.
fn sim_faults(at_s: f64, drive: &str) -> Result<Vec<agv_demo::Fault>, String> {
    [
        format!("drive-silent:{drive}@{at_s}+2"),
        format!("scanner-drop@{at_s}"),
        format!("nav200-garbage@{at_s}+3"),
    ]
    .iter()
    .map(|t| {
        t.parse()
            .map_err(|e: agv_demo::fault::FaultParseError| e.to_string())
    })
    .collect()
}

/// `agv faults kill-cycles`.
#[derive(Debug, Args)]
pub struct KillCyclesArgs {
    /// The process to kill.
    #[arg(long, default_value = "estimator")]
    process: String,
    /// How many times.
    #[arg(long, default_value_t = 100)]
    cycles: u32,
    /// The launch profile.
    #[arg(long, default_value = "deploy/profiles/sim.toml")]
    profile: PathBuf,
    /// The world.
    #[arg(long, default_value = "services/world/worlds/paper-hall.toml")]
    world: PathBuf,
}

/// Runs `agv faults`.
pub fn run(command: &FaultsCommand) -> ExitCode {
    match command {
        FaultsCommand::Table(a) => table(a),
        FaultsCommand::KillCycles(a) => kill_cycles(a),
    }
}

/// One run of the table.
#[derive(Debug, serde::Serialize)]
struct Row {
    fault: String,
    goal_reached: bool,
    goal_error_m: Option<f64>,
    min_clearance_m: Option<f64>,
    collision: bool,
    moving_at_fault: Option<bool>,
    stopped_after_s: Option<f64>,
    zero_command_after_s: Option<f64>,
    /// A silent drive: from the fault to both wheels commanded 0 at the drives, s.
    wheels_zero_after_s: Option<f64>,
    /// ... and its bound: 3 heartbeat periods of the configuration and one control period, s.
    wheels_zero_bound_s: Option<f64>,
    moving_again_after_s: Option<f64>,
    /// The longest time between two scans from the fault on (5 s), s.
    longest_scan_gap_s: Option<f64>,
    ended: String,
    estimator: Vec<(f64, String)>,
    passed: bool,
    verdict: String,
}

fn table(a: &TableArgs) -> ExitCode {
    if a.at
        .iter()
        .chain([&a.sim_at])
        .any(|t| !(t.is_finite() && *t >= 0.0))
    {
        eprintln!("agv faults table: --at and --sim-at must be >= 0 s");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let processes: Vec<String> = if a.processes.is_empty() {
        VEHICLE.iter().map(|s| s.to_string()).collect()
    } else {
        a.processes.clone()
    };
    let mut plan: Vec<(String, Vec<agv_demo::Fault>, bool)> = Vec::new();
    if a.sets.contains(&RunSet::Kills) {
        for p in &processes {
            for &t in &a.at {
                let f = agv_demo::Fault::at(agv_demo::FaultKind::Kill { process: p.clone() }, t);
                plan.push((f.to_string(), vec![f], false));
            }
        }
    }
    if a.sets.contains(&RunSet::Sim) {
        match sim_faults(a.sim_at, &a.silent_drive) {
            Ok(faults) => {
                for f in faults {
                    plan.push((f.to_string(), vec![f], false));
                }
            }
            Err(e) => {
                eprintln!("agv faults table: {e}");
                return ExitCode::from(EXIT_BAD_INPUT);
            }
        }
    }
    if a.sets.contains(&RunSet::Load) {
        for i in 1..=a.load_runs {
            plan.push((format!("load#{i}"), Vec::new(), true));
        }
    }
    if let Err(e) = std::fs::create_dir_all(&a.out) {
        eprintln!("agv faults table: cannot create {}: {e}", a.out.display());
        return ExitCode::from(EXIT_FAILURE);
    }
    let mut rows = Vec::new();
    for (i, (name, faults, load)) in plan.iter().enumerate() {
        let dir = a.out.join(name.replace([':', '@', '#', '+'], "-"));
        eprintln!(
            "agv faults table: run {}/{}: {name} (output in {})",
            i + 1,
            plan.len(),
            dir.display()
        );
        let row = match one_run(a, &dir, faults, *load) {
            Ok(mut r) => {
                r.fault = name.clone();
                r
            }
            Err(e) => {
                eprintln!("agv faults table: {name}: {e}");
                return ExitCode::from(EXIT_FAILURE);
            }
        };
        eprintln!("agv faults table: {name}: {}", row.verdict);
        rows.push(row);
    }
    let md = markdown(&rows, a);
    print!("{md}");
    let written = std::fs::write(a.out.join("faults.md"), &md)
        .map_err(|e| e.to_string())
        .and_then(|()| serde_json::to_string_pretty(&rows).map_err(|e| e.to_string()))
        .and_then(|j| std::fs::write(a.out.join("faults.json"), j).map_err(|e| e.to_string()));
    if let Err(e) = written {
        eprintln!("agv faults table: cannot write {}: {e}", a.out.display());
        return ExitCode::from(EXIT_FAILURE);
    }
    if rows.iter().all(|r| r.passed) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_FAILURE)
    }
}

fn one_run(
    a: &TableArgs,
    dir: &Path,
    faults: &[agv_demo::Fault],
    load: bool,
) -> Result<Row, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let opts = agv_demo::Options {
        out: dir.to_path_buf(),
        world: a.world.clone(),
        profile: a.profile.clone(),
        config: a.config.clone(),
        seed: None,
        timeout_s: a.timeout,
        progress: false,
        can: None,
        faults: faults.to_vec(),
        save_map: None,
        map: None,
    };
    let hog = load.then(agv_bench::loop_bench::Load::start);
    let run = agv_demo::run(&opts).map_err(|e| e.to_string());
    drop(hog);
    let run = run?;
    let params = agv_report::ReportParams::from_config(&run.config);
    let report = agv_report::Report::compute(&run.recording, &run.world, &params);
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("report.json"), json + "\n")
        .map_err(|e| format!("cannot write {}: {e}", dir.display()))?;
    let goal_ns = run.recording.goal().first().map_or(0, |g| g.recv_ns);
    let outcome = run
        .faults
        .first()
        .filter(|f| f.done)
        .map(|f| agv_demo::fault::analyse_fault(&run.recording, goal_ns, f));
    // Without a fault: the timeline from the goal on, for the load runs.
    let timeline = match &outcome {
        Some(o) => o.estimator_timeline.clone(),
        None => agv_demo::fault::analyse(&run.recording, goal_ns, u64::MAX).estimator_timeline,
    };
    let not_done: Vec<&str> = run
        .faults
        .iter()
        .filter(|f| !f.done)
        .map(|f| f.what.as_str())
        .collect();
    let tolerance = run.config.controller.goal_position_tolerance_m;
    let within = report.goal_error_m.is_some_and(|e| e <= a.goal_bound);
    // A silent drive: both wheels commanded 0 within 3 heartbeat periods (issue 14).
    let silent = faults.iter().any(|f| {
        matches!(
            f.kind,
            agv_demo::FaultKind::Sim(agv_demo::rig_fault::FaultKind::DriveSilent(_))
        )
    });
    let wheels_zero_bound_s = silent.then_some(agv_demo::fault::drive_silent_bound_s(&run.config));
    let wheels_zero_after_s = outcome.as_ref().and_then(|o| o.wheels_zero_after_s);
    let (passed, verdict) = if !not_done.is_empty() {
        (false, format!("fault not done: {}", not_done.join("; ")))
    } else if let Some(bound) = wheels_zero_bound_s
        && !wheels_zero_after_s.is_some_and(|t| t <= bound)
    {
        (
            false,
            format!(
                "both wheels commanded 0 at the drives {} after the drive went silent \
                 (bound {:.0} ms: 3 heartbeat periods and the control cycle that sees them)",
                wheels_zero_after_s.map_or("never".into(), |t| format!("{:.0} ms", t * 1e3)),
                bound * 1e3
            ),
        )
    } else if report.collision {
        (false, "COLLISION".to_string())
    } else if run.goal_reached && !report.goal_error_m.is_some_and(|e| e <= tolerance) {
        (
            false,
            format!(
                "goal declared reached {} off (tolerance {:.0} mm)",
                report
                    .goal_error_m
                    .map_or("?".into(), |e| format!("{:.0} mm", e * 1e3)),
                tolerance * 1e3
            ),
        )
    } else if run.goal_reached && within {
        (true, "goal reached".to_string())
    } else if load && !run.goal_reached {
        // Under load the stack may stop and say why instead of reaching the goal.
        (true, format!("stopped: {}", run.ended))
    } else {
        (
            false,
            format!(
                "goal not reached within {:.0} mm: {}",
                a.goal_bound * 1e3,
                run.ended
            ),
        )
    };
    Ok(Row {
        fault: String::new(),
        goal_reached: run.goal_reached,
        goal_error_m: report.goal_error_m,
        min_clearance_m: report.min_clearance_m,
        collision: report.collision,
        moving_at_fault: outcome.as_ref().map(|o| o.moving_at_fault),
        stopped_after_s: outcome.as_ref().and_then(|o| o.stopped_after_s),
        zero_command_after_s: outcome.as_ref().and_then(|o| o.zero_command_after_s),
        wheels_zero_after_s,
        wheels_zero_bound_s,
        moving_again_after_s: outcome.as_ref().and_then(|o| o.moving_again_after_s),
        longest_scan_gap_s: outcome.as_ref().and_then(|o| o.longest_scan_gap_s),
        ended: run.ended,
        estimator: timeline,
        passed,
        verdict,
    })
}

fn opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{:.*}", digits, v * scale))
}

fn markdown(rows: &[Row], a: &TableArgs) -> String {
    let mut out = String::from(
        "| fault | goal | error mm | closest m | at rest after s | zero command after s | wheels 0 at the drives after s (bound) | moving again after s | longest scan gap s | estimator (s after goal: status) | verdict |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let timeline: Vec<String> = r
            .estimator
            .iter()
            .map(|(t, s)| format!("{t:.1}: {s}"))
            .collect();
        let wheels_zero = match r.wheels_zero_bound_s {
            Some(b) => format!("{} (<= {b:.2})", opt(r.wheels_zero_after_s, 1.0, 3)),
            None => "-".to_string(),
        };
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.fault,
            if r.goal_reached {
                "reached"
            } else {
                "NOT reached"
            },
            opt(r.goal_error_m, 1e3, 0),
            opt(r.min_clearance_m, 1.0, 2),
            if r.moving_at_fault == Some(false) {
                "(standing)".to_string()
            } else {
                opt(r.stopped_after_s, 1.0, 2)
            },
            opt(r.zero_command_after_s, 1.0, 2),
            wheels_zero,
            opt(r.moving_again_after_s, 1.0, 2),
            opt(r.longest_scan_gap_s, 1.0, 2),
            timeline.join("; "),
            if r.passed {
                r.verdict.clone()
            } else {
                format!("**FAIL**: {}", r.verdict)
            }
        ));
    }
    let passed = rows.iter().filter(|r| r.passed).count();
    out.push_str(&format!(
        "\n{passed} of {} runs passed (goal within {:.0} mm, no collision; a silent drive: both \
         wheels commanded 0 at the drives within 3 heartbeat periods (and the control cycle \
         in which can-driver sees them) too; under load: the goal \
         within its tolerance or a stop that says why). World {}, profile {}.\n",
        rows.len(),
        a.goal_bound * 1e3,
        a.world.display(),
        a.profile.display()
    ));
    out
}

/// Files of `domain` in /dev/shm, and all iceoryx2 files there.
fn shm_counts(domain: &str) -> (usize, usize) {
    let prefix = agv_ipc::domain_prefix(Some(domain));
    let names: Vec<String> = std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("iox2_"))
        .collect();
    (
        names.iter().filter(|n| n.starts_with(&prefix)).count(),
        names.len(),
    )
}

fn kill_cycles(a: &KillCyclesArgs) -> ExitCode {
    let mut profile = match agv_launcher::Profile::load(&a.profile) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("agv faults kill-cycles: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let Some(spec) = profile.process.iter_mut().find(|p| p.name == a.process) else {
        eprintln!(
            "agv faults kill-cycles: no process {:?} in {}",
            a.process,
            a.profile.display()
        );
        return ExitCode::from(EXIT_BAD_INPUT);
    };
    // The cycles test what a crash leaves behind, not the restart budget nor the back-off:
    // every run until the next kill (at least the 0.3 s settle) counts as stable, so each
    // restart comes after 0.1 s instead of the doubling back-off of a crash loop.
    spec.max_restarts = a.cycles.saturating_add(1);
    spec.restart_backoff_s = 0.1;
    spec.stable_after_s = 0.25;
    // Ctrl-C / SIGTERM stop the cycles and the set (the handler is installed here, before
    // anything starts).
    let _ = agv_ipc::shutdown_requested();
    let domain = format!("kc{}", std::process::id());
    let (_, total_before) = shm_counts(&domain);
    let mut vars = std::collections::BTreeMap::new();
    vars.insert("world".to_string(), a.world.display().to_string());
    // The set's own scanner port, NAV200 link and checkpoint: a demo or a test running the
    // sim profile beside it does not take them (an agv-sim that cannot bind exits at once).
    let dir = std::env::temp_dir().join(&domain);
    match agv_demo::private_sim_config(std::path::Path::new(&profile.config), &dir) {
        Ok(c) => {
            vars.insert("config".to_string(), c.display().to_string());
        }
        Err(e) => {
            eprintln!("agv faults kill-cycles: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    }
    let mut env = std::collections::BTreeMap::new();
    env.insert(agv_ipc::DOMAIN_ENV.to_string(), domain.clone());
    let removed = std::rc::Rc::new(std::cell::Cell::new(0u64));
    let sink_removed = removed.clone();
    let sink = Box::new(move |l: &agv_launcher::LogLine| {
        if l.line.contains("removed the shared memory") {
            sink_removed.set(sink_removed.get() + 1);
        }
    });
    let mut launcher = match agv_launcher::Launcher::start(
        &profile,
        vars,
        env,
        sink,
        &agv_ipc::shutdown_requested,
    ) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("agv faults kill-cycles: {e}");
            return ExitCode::from(EXIT_FAILURE);
        }
    };
    let settle = |l: &mut agv_launcher::Launcher, d: Duration| {
        let end = Instant::now() + d;
        while Instant::now() < end && !agv_ipc::shutdown_requested() {
            l.poll();
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    settle(&mut launcher, Duration::from_secs(1));
    let (domain_start, _) = shm_counts(&domain);
    let mut max_during = domain_start;
    let mut after_first = domain_start;
    let mut failure = None;
    for i in 0..a.cycles {
        if agv_ipc::shutdown_requested() {
            failure = Some(format!("interrupted after {i} cycles"));
            break;
        }
        let Some(pid) = launcher.pid(&a.process) else {
            failure = Some(format!("cycle {i}: {} is not running", a.process));
            break;
        };
        let _ = std::process::Command::new("kill")
            .args(["-KILL", &pid.to_string()])
            .status();
        // Back: a new pid, and running for a moment (its ports open).
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            launcher.poll();
            if launcher.pid(&a.process).is_some_and(|p| p != pid) {
                break;
            }
            if agv_ipc::shutdown_requested() {
                failure = Some(format!("interrupted in cycle {i}"));
                break;
            }
            if Instant::now() > deadline {
                failure = Some(format!("cycle {i}: {} was not restarted", a.process));
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        if failure.is_some() {
            break;
        }
        settle(&mut launcher, Duration::from_millis(300));
        let now = shm_counts(&domain).0;
        max_during = max_during.max(now);
        // The baseline is the count after the first cycle: a subscriber that connects
        // lazily (the live view's to a publisher it had not met yet) adds its files once; a
        // leak adds files with every death.
        if i == 0 {
            after_first = now;
        }
        if (i + 1) % 10 == 0 {
            eprintln!(
                "agv faults kill-cycles: {} cycles, {} files of the domain",
                i + 1,
                shm_counts(&domain).0
            );
        }
    }
    settle(&mut launcher, Duration::from_millis(300));
    let (domain_end, _) = shm_counts(&domain);
    launcher.stop();
    drop(launcher);
    let cleanup = agv_ipc::cleanup_domain(Some(&domain));
    let (domain_after, total_after) = shm_counts(&domain);
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "agv faults kill-cycles: {} x SIGKILL of {} under the launcher (domain {domain})\n\
         files of the domain in /dev/shm: {domain_start} after start-up, {after_first} after the \
         first cycle, at most {max_during} during the cycles, {domain_end} after the last, \
         {domain_after} after the stop\n\
         iceoryx2 files in /dev/shm: {total_before} before, {total_after} after\n\
         the launcher removed dead nodes' files after {} of the deaths; clean-up at the stop: {}",
        a.cycles,
        a.process,
        removed.get(),
        match &cleanup {
            Ok(c) => format!("{} dead nodes removed, {} alive", c.removed, c.alive),
            Err(e) => e.to_string(),
        }
    );
    if let Some(f) = failure {
        eprintln!("agv faults kill-cycles: {f}");
        return ExitCode::from(EXIT_FAILURE);
    }
    if domain_after > 0 || domain_end > after_first {
        eprintln!("agv faults kill-cycles: shared memory grew: files were left behind");
        return ExitCode::from(EXIT_FAILURE);
    }
    ExitCode::SUCCESS
}
