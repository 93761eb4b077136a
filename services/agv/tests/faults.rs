//! The fault campaign's representative cases (the whole table is `agv faults table`, its
//! results in RELIABILITY.md): a process of the vehicle killed in the middle of the paper's
//! run, and SIGKILL/restart cycles under the launcher with what they leave in /dev/shm.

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
