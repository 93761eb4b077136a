//! `agv demo` headless, in the default world with the paper's Table 1 parameters, judged
//! against the bounds of the issue: goal reached within 5 cm, no collision, at least one
//! replan caused by the laser (the unknown obstacle), SLAM within 2 cm / 1 deg RMS and
//! clearly better than the encoders. A functional test: the latency is reported, not asserted.
//!
//! The same scenario runs once more in the HIL suite (`tests/hil/run`), with the drives on a
//! vcan interface through the kernel's SocketCAN instead of the user-space bus.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn the_demo_reaches_the_goal_around_the_unknown_obstacle_with_slam_within_bounds() {
    demo(Path::new(env!("CARGO_BIN_EXE_agv")), None);
}

/// The demo with the drives on the HIL suite's vcan interface (`AGV_HIL_CAN`). In the HIL VM
/// the guest CPU is emulated (several times slower than the host), so the suite runs the
/// release binaries (`AGV_HIL_BIN_DIR`, set by tests/hil/run) when they were built.
#[test]
#[ignore = "needs a vcan interface: run through tests/hil/run"]
fn vcan_the_demo_reaches_the_goal_with_the_drives_on_socketcan() {
    let iface = std::env::var("AGV_HIL_CAN").expect("AGV_HIL_CAN names the vcan interface");
    let agv = match std::env::var_os("AGV_HIL_BIN_DIR") {
        Some(dir) => PathBuf::from(dir).join("agv"),
        None => PathBuf::from(env!("CARGO_BIN_EXE_agv")),
    };
    println!("running {} demo --can {iface}", agv.display());
    demo(&agv, Some(&iface));
}

/// Runs `agv demo` (with `--can IFACE` if given) and checks its report.
fn demo(agv: &Path, can: Option<&str>) {
    let tag = can.map_or("user".to_string(), |c| c.to_string());
    let out = std::env::temp_dir().join(format!("agv-demo-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut cmd = Command::new(agv);
    cmd.args(["demo", "--quiet", "--timeout", "240", "--out"])
        .arg(&out)
        .current_dir(repo());
    if let Some(iface) = can {
        cmd.args(["--can", iface]);
    }
    let run = cmd.output().expect("run agv demo");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    println!("{stdout}");
    let report: serde_json::Value = match std::fs::read(out.join("report.json")) {
        Ok(bytes) => serde_json::from_slice(&bytes).expect("report.json is JSON"),
        Err(e) => {
            let log = std::fs::read_to_string(out.join("processes.log")).unwrap_or_default();
            let tail: Vec<&str> = log.lines().rev().take(40).collect();
            panic!(
                "no report ({e}); stderr: {stderr}\nlast process log lines:\n{}",
                tail.into_iter().rev().collect::<Vec<_>>().join("\n")
            );
        }
    };
    let num = |path: &[&str]| -> f64 {
        let mut v = &report;
        for p in path {
            v = &v[*p];
        }
        v.as_f64()
            .unwrap_or_else(|| panic!("{path:?} missing in {report}"))
    };
    assert_eq!(report["goal_reached"], true, "{stdout}\n{stderr}");
    if let Some(iface) = can {
        assert_eq!(
            report["can_interface"], iface,
            "the drives ran on another bus"
        );
    }
    assert!(run.status.success(), "{stderr}");
    assert!(
        num(&["goal_error_m"]) <= 0.05,
        "goal error {}",
        num(&["goal_error_m"])
    );
    assert!(
        num(&["min_clearance_m"]) > 0.0,
        "collision: {}",
        num(&["min_clearance_m"])
    );
    assert!(num(&["replans"]) >= 1.0, "no replan");
    assert_eq!(report["unknown_obstacle_detected"], true);
    let slam = |k: &str| num(&["positioning", "slam", k]);
    let enc = |k: &str| num(&["positioning", "encoder", k]);
    assert!(slam("x_rms_m") <= 0.02, "SLAM x rms {}", slam("x_rms_m"));
    assert!(slam("y_rms_m") <= 0.02, "SLAM y rms {}", slam("y_rms_m"));
    assert!(
        slam("heading_rms_deg") <= 1.0,
        "SLAM heading rms {}",
        slam("heading_rms_deg")
    );
    // Slip on (the wet strip): encoder-only positioning drifts, SLAM does not.
    let slam_pos = slam("x_rms_m").hypot(slam("y_rms_m"));
    let enc_pos = enc("x_rms_m").hypot(enc("y_rms_m"));
    assert!(
        enc_pos > 2.0 * slam_pos,
        "encoder {enc_pos} m vs SLAM {slam_pos} m"
    );
    for f in [
        "map.svg",
        "tracking.svg",
        "positioning.svg",
        "recording.mcap",
        "processes.log",
    ] {
        let len = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 0, "{f} missing or empty");
    }
    println!("latency_us: {}", report["latency_us"]);
    // Nothing of the run left in shared memory.
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("iox2_demo"))
        .collect();
    assert!(
        left.iter()
            .all(|n| !n.contains(&format!("demo{}", run_pid(&stderr)))),
        "left behind: {left:?}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// The demo's process id, from its "domain demoPID" line (0 if absent).
fn run_pid(stderr: &str) -> String {
    stderr
        .split("domain demo")
        .nth(1)
        .and_then(|s| s.split(|c: char| !c.is_ascii_digit()).next())
        .unwrap_or("0")
        .to_string()
}
