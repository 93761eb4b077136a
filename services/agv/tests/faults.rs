//! The fault campaign's representative cases (the whole table is `agv faults table`, its
//! results in RELIABILITY.md): a process of the vehicle killed in the middle of the paper's
//! run, a drive silent for 2 s in the middle of it, and SIGKILL/restart cycles under the
//! launcher with what they leave in /dev/shm.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use agv_testkit::Proc;
use serde_json::Value;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn agv() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_agv"))
}

/// Runs `agv ARGS` from the repository root under a watchdog; returns (success, stdout,
/// stderr). Output goes to files (nothing to drain while it runs).
fn run_agv(tag: &str, args: &[&str], watchdog: Duration) -> (bool, String, String) {
    let base = std::env::temp_dir().join(format!("agv-faults-{tag}-{}", std::process::id()));
    let (out_path, err_path) = (base.with_extension("stdout"), base.with_extension("stderr"));
    let mut cmd = Command::new(agv());
    cmd.args(args)
        .current_dir(repo())
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).expect("stdout file"))
        .stderr(std::fs::File::create(&err_path).expect("stderr file"));
    let mut child = Proc::spawn(format!("agv {}", args.join(" ")), &mut cmd);
    let status = child.wait(watchdog);
    let stdout = std::fs::read_to_string(&out_path).unwrap_or_default();
    let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
    let _ = std::fs::remove_file(&out_path);
    let _ = std::fs::remove_file(&err_path);
    (status.success(), stdout, stderr)
}

/// can-driver SIGKILLed 8 s after the goal, the vehicle driving: the drives stop, the
/// launcher restarts can-driver, the planner plans again from where the vehicle stands and
/// the goal is reached within 5 cm, without a collision.
#[test]
fn the_demo_reaches_the_goal_after_can_driver_is_killed_mid_run() {
    let out = std::env::temp_dir().join(format!("agv-faults-demo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let out_s = out.to_str().expect("a UTF-8 temp dir");
    let (ok, stdout, stderr) = run_agv(
        "demo",
        &[
            "demo",
            "--quiet",
            "--timeout",
            "240",
            "--fault",
            "kill:can-driver@8",
            "--out",
            out_s,
        ],
        Duration::from_secs(400),
    );
    println!("{stdout}");
    let log = std::fs::read_to_string(out.join("processes.log")).unwrap_or_default();
    let report: Value = serde_json::from_slice(
        &std::fs::read(out.join("report.json"))
            .unwrap_or_else(|e| panic!("no report.json ({e}); stderr: {stderr}")),
    )
    .expect("report.json is JSON");
    let fault = &report["faults"][0];
    assert_eq!(fault["done"], Value::Bool(true), "{fault}");
    assert!(
        fault["what"]
            .as_str()
            .is_some_and(|w| w.starts_with("sent SIGKILL to can-driver (pid ")),
        "{fault}"
    );
    assert!(
        log.contains("[can-driver] (launcher) exited after")
            && log.contains("killed by signal 9; restarting"),
        "the launcher did not see can-driver die:\n{log}"
    );
    // can-driver's own word that it came back and enabled the drives a second time.
    let starts = log.matches("can-driver started").count();
    let enabled = log.matches("drive enabled (operation enabled)").count();
    assert!(
        starts == 2 && enabled == 4,
        "can-driver started {starts} times and enabled a drive {enabled} times (want 2 and 4: \
         both drives again after its restart):\n{log}"
    );
    assert_eq!(
        report["goal_reached"],
        Value::Bool(true),
        "{stdout}\n{stderr}"
    );
    let error = report["goal_error_m"].as_f64().expect("goal_error_m");
    assert!(error <= 0.05, "goal error {error} m > 5 cm");
    assert_eq!(report["collision"], Value::Bool(false), "{stdout}");
    assert!(ok, "agv demo failed: {stderr}");
    let _ = std::fs::remove_dir_all(&out);
}

/// The left drive silent for 2 s (its CAN transceiver cut in the simulator: no heartbeat,
/// TPDO or EMCY, deaf to the bus) 8 s after the goal, the vehicle driving: both wheels are
/// commanded 0 at the drives within 3 heartbeat periods (can-driver misses the heartbeats and
/// zeroes the other drive, the silent one's own command timeout stops its motor; plus the
/// control cycle in which can-driver judges the heartbeats), the vehicle
/// comes to rest, and once the link is back (can-driver configures the drive again) it
/// reaches the goal within 5 cm without a collision.
#[test]
fn the_demo_reaches_the_goal_after_a_drive_is_silent_for_2_s() {
    let out = std::env::temp_dir().join(format!("agv-faults-silent-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let out_s = out.to_str().expect("a UTF-8 temp dir");
    let (ok, stdout, stderr) = run_agv(
        "silent",
        &[
            "demo",
            "--quiet",
            "--timeout",
            "240",
            "--fault",
            "drive-silent:left@8+2",
            "--out",
            out_s,
        ],
        Duration::from_secs(400),
    );
    println!("{stdout}");
    let log = std::fs::read_to_string(out.join("processes.log")).unwrap_or_default();
    let report: Value = serde_json::from_slice(
        &std::fs::read(out.join("report.json"))
            .unwrap_or_else(|e| panic!("no report.json ({e}); stderr: {stderr}")),
    )
    .expect("report.json is JSON");
    let fault = &report["faults"][0];
    assert_eq!(fault["done"], Value::Bool(true), "{fault}\n{log}");
    assert!(
        fault["what"]
            .as_str()
            .is_some_and(|w| w.starts_with("agv-sim cut the left drive's CAN link")),
        "{fault}"
    );
    assert!(
        fault["ended_ns"].as_u64().is_some(),
        "the link came back: {fault}"
    );
    assert!(
        log.contains("[agv-sim]") && log.contains("both wheels commanded 0 at the drives"),
        "{log}"
    );
    assert_eq!(fault["moving_at_fault"], Value::Bool(true), "{fault}");
    // Both wheels commanded 0 within 3 heartbeat periods of the configuration (and the
    // control cycle in which can-driver sees the third one missing).
    let period = fault["heartbeat_period_s"]
        .as_f64()
        .expect("heartbeat_period_s");
    let cycle = fault["control_period_s"]
        .as_f64()
        .expect("control_period_s");
    let zero = fault["wheels_zero_after_s"]
        .as_f64()
        .unwrap_or_else(|| panic!("the wheels were never both commanded 0: {fault}"));
    // The times are differences of the drives' 10 ms grid in f64: 0.31 can come out as
    // 0.3100000000000005, which is the bound, not beyond it (1 us of float slack).
    let bound = 3.0 * period + cycle;
    assert!(
        zero <= bound + 1e-6,
        "both wheels commanded 0 {zero:.3} s after the drive went silent, more than 3 \
         heartbeat periods and a control cycle ({bound:.3} s): {fault}"
    );
    // The vehicle stops (true speed at rest) ...
    assert!(
        fault["stopped_after_s"].as_f64().is_some(),
        "the vehicle did not come to rest after the drive went silent: {fault}"
    );
    // ... can-driver saw the drive lost ...
    assert!(
        log.contains("drive silent (heartbeat lost): sent target velocity 0"),
        "can-driver did not report the drive lost:\n{log}"
    );
    // ... and then the goal is reached.
    assert_eq!(
        report["goal_reached"],
        Value::Bool(true),
        "{stdout}\n{stderr}"
    );
    let error = report["goal_error_m"].as_f64().expect("goal_error_m");
    assert!(error <= 0.05, "goal error {error} m > 5 cm");
    assert_eq!(report["collision"], Value::Bool(false), "{stdout}");
    assert!(ok, "agv demo failed: {stderr}");
    // The NAV200's link went with the simulator (issue 18).
    assert!(
        std::fs::symlink_metadata(out.join("nav200.pty")).is_err(),
        "demo-out/nav200.pty left behind"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// 5 SIGKILL/restart cycles of the planner under the launcher: the domain's files in /dev/shm
/// do not grow (the launcher removes each dead node's files), and none is left after the stop.
/// (`agv faults kill-cycles --cycles 100` is the campaign; RELIABILITY.md has its figures.)
#[test]
fn kill_cycles_leave_nothing_in_shared_memory() {
    let (ok, stdout, stderr) = run_agv(
        "cycles",
        &[
            "faults",
            "kill-cycles",
            "--process",
            "planner",
            "--cycles",
            "5",
        ],
        Duration::from_secs(240),
    );
    assert!(ok, "agv faults kill-cycles failed:\n{stdout}\n{stderr}");
    assert!(
        stdout.contains("5 x SIGKILL of planner"),
        "{stdout}\n{stderr}"
    );
    assert!(stdout.contains(", 0 after the stop"), "{stdout}");
    // The launcher removed the dead nodes' files after each death.
    assert!(
        stdout.contains("removed dead nodes' files after 5 of the deaths"),
        "{stdout}"
    );
}
