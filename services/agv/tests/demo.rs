//! `agv demo` headless, in the default world with the paper's Table 1 parameters, judged
//! against the bounds of the issue: goal reached within 5 cm, no collision, at least one
//! replan caused by the laser (the unknown obstacle), SLAM within 2 cm / 1 deg RMS and
//! clearly better than the encoders, the drives on the bus asked for (by can-driver's own
//! word in processes.log), and nothing of the run's IPC domain left in shared memory. A
//! functional test: the latency is reported, not asserted.
//!
//! The same scenario runs once more in the HIL suite (`tests/hil/run`), with the drives on a
//! vcan interface through the kernel's SocketCAN instead of the user-space bus.
//!
//! The checks are functions ([`judge`], and `agv_testkit::shm::files` for /dev/shm) with tests
//! of their own below: each fails on a deliberately broken report, log or /dev/shm.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use agv_testkit::Proc;
use agv_testkit::shm::{self, SHM};
use serde_json::{Value, json};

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
    // The bus recorded by the kernel's tool meanwhile: the SYNC as it arrived on vcan over a
    // whole run (a figure for LATENCY.md, not a bound: the guest's CPU is emulated).
    let log = std::env::temp_dir().join(format!("agv-demo-candump-{}.log", std::process::id()));
    let candump = agv_testkit::Proc::spawn(
        "candump (can-utils)",
        std::process::Command::new("candump")
            .args(["-L", &iface])
            .stdout(std::fs::File::create(&log).expect("create the candump log")),
    );
    demo(&agv, Some(&iface));
    drop(candump);
    let jitter = std::process::Command::new(&agv)
        .args(["bench", "sync-jitter", "--period-s", "0.01"])
        .arg(&log)
        .output()
        .expect("run agv bench sync-jitter");
    assert!(
        jitter.status.success(),
        "agv bench sync-jitter failed: {}",
        String::from_utf8_lossy(&jitter.stderr)
    );
    println!(
        "figure: SYNC on {iface} during the demo (candump, agv bench sync-jitter):\n{}",
        String::from_utf8_lossy(&jitter.stdout)
    );
    let _ = std::fs::remove_file(&log);
}

/// What the run must show besides the report's own figures: taken from the inputs of the run,
/// not from what the demo wrote about it.
struct Expected {
    /// The drives' CAN interface: `--can`, else the simulator configuration's.
    can_interface: String,
    /// The planner's inflation radius for the configuration the processes ran with, m.
    inflation_radius_m: f64,
}

/// Runs `agv demo` (with `--can IFACE` if given) and checks its report, its process log and
/// what it left in shared memory.
fn demo(agv: &Path, can: Option<&str>) {
    let tag = can.map_or("user".to_string(), |c| c.to_string());
    let out = std::env::temp_dir().join(format!("agv-demo-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).expect("create the output directory");
    // The demo's output goes to files beside its own (not pipes: nothing to drain while the
    // test watches /dev/shm).
    let stdout_path = out.with_extension("stdout");
    let stderr_path = out.with_extension("stderr");
    let mut cmd = Command::new(agv);
    cmd.args(["demo", "--quiet", "--timeout", "240", "--out"])
        .arg(&out)
        .current_dir(repo())
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&stdout_path).expect("stdout file"))
        .stderr(std::fs::File::create(&stderr_path).expect("stderr file"));
    if let Some(iface) = can {
        cmd.args(["--can", iface]);
    }
    let mut child = Proc::spawn("agv demo", &mut cmd);
    // `agv demo` runs its process set in the IPC domain `demo<its pid>`.
    let domain = format!("demo{}", child.id());
    // Seen in /dev/shm while it runs: proof that the leak check below looks at the run's files.
    let mut seen_during_run = 0usize;
    let status = loop {
        if let Some(status) = child.try_wait() {
            break status;
        }
        seen_during_run = seen_during_run.max(shm::files(&domain).len());
        std::thread::sleep(Duration::from_millis(200));
    };
    let stdout = std::fs::read_to_string(&stdout_path).unwrap_or_default();
    let stderr = std::fs::read_to_string(&stderr_path).unwrap_or_default();
    let _ = std::fs::remove_file(&stdout_path);
    let _ = std::fs::remove_file(&stderr_path);
    println!("{stdout}");
    let log = std::fs::read_to_string(out.join("processes.log")).unwrap_or_default();
    let report: Value = match std::fs::read(out.join("report.json")) {
        Ok(bytes) => serde_json::from_slice(&bytes).expect("report.json is JSON"),
        Err(e) => {
            let tail: Vec<&str> = log.lines().rev().take(40).collect();
            panic!(
                "no report ({e}); stderr: {stderr}\nlast process log lines:\n{}",
                tail.into_iter().rev().collect::<Vec<_>>().join("\n")
            );
        }
    };
    let ran_with = agv_config::load(&out.join("vehicle.toml"))
        .expect("the demo's vehicle.toml (the configuration the processes ran with)");
    let shipped =
        agv_config::load(&repo().join("deploy/config/sim.toml")).expect("deploy/config/sim.toml");
    let expected = Expected {
        can_interface: can.map_or(shipped.devices.can.interface.clone(), str::to_string),
        inflation_radius_m: agv_report::ReportParams::from_config(&ran_with).inflation_radius_m,
    };
    let failures = judge(&report, &log, &expected);
    assert!(
        failures.is_empty(),
        "the demo's run fails its bounds:\n  {}\nstdout: {stdout}\nstderr: {stderr}",
        failures.join("\n  ")
    );
    assert!(status.success(), "agv demo: {status}; stderr: {stderr}");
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
    assert!(
        seen_during_run > 0,
        "no file of the domain {domain} in {SHM} while the demo ran: the leak check would look at the wrong files"
    );
    let left = shm::files(&domain);
    assert!(
        left.is_empty(),
        "the demo left in {SHM} (domain {domain}, {seen_during_run} files at most during the run): {left:?}"
    );
    println!("domain {domain}: up to {seen_during_run} files in {SHM} during the run, none after");
    if can.is_none() {
        replay_twice(agv, &out);
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// `agv replay` of the run's recording, twice: the two new recordings byte-identical, and the
/// replayed poses those of the live run up to the timing noise (issue 13).
fn replay_twice(agv: &Path, out: &Path) {
    let run = |name: &str| -> (Value, Vec<u8>) {
        let dest = out.join(name);
        let mut cmd = Command::new(agv);
        cmd.arg("replay")
            .arg(out.join("recording.mcap"))
            .arg("--out")
            .arg(&dest)
            .current_dir(repo())
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(dest.with_extension("json")).expect("stdout file"))
            .stderr(std::fs::File::create(dest.with_extension("err")).expect("stderr file"));
        let status = Proc::spawn("agv replay", &mut cmd).wait(Duration::from_secs(300));
        let stderr = std::fs::read_to_string(dest.with_extension("err")).unwrap_or_default();
        assert!(status.success(), "agv replay: {status}; stderr: {stderr}");
        let summary: Value = serde_json::from_slice(
            &std::fs::read(dest.with_extension("json")).expect("the replay's summary"),
        )
        .expect("agv replay prints JSON");
        (
            summary,
            std::fs::read(&dest).expect("the replay's recording"),
        )
    };
    let (first, a) = run("replay-a.mcap");
    let (_, b) = run("replay-b.mcap");
    println!("agv replay: {first}");
    assert!(
        a == b,
        "two replays of one recording differ ({} and {} bytes)",
        a.len(),
        b.len()
    );
    let live = &first["summary"]["against_live"];
    let matched = live["matched_poses"].as_u64().unwrap_or(0);
    let unmatched = live["unmatched_live_poses"].as_u64().unwrap_or(u64::MAX);
    assert!(
        matched > 0 && unmatched * 20 <= matched,
        "replayed poses matched to the live run's: {matched}, live poses unmatched: {unmatched}"
    );
    let max_m = live["position_max_m"].as_f64().unwrap_or(f64::INFINITY);
    assert!(
        max_m <= 0.05,
        "the replay's poses are {max_m} m from the live run's: more than the timing noise"
    );
    assert!(
        live["replay_paths"].as_u64().unwrap_or(0) >= 1,
        "no path replayed: {live}"
    );
}

/// Every bound the run of the demo breaks (empty: it passes), from its `report.json`, its
/// `processes.log` and what the run was given.
fn judge(report: &Value, log: &str, expected: &Expected) -> Vec<String> {
    let mut failures = Vec::new();
    let mut fail = |s: String| failures.push(s);
    let num =
        |path: &[&str]| -> Option<f64> { path.iter().try_fold(report, |v, p| v.get(*p))?.as_f64() };
    let bound =
        |fail: &mut dyn FnMut(String), path: &[&str], ok: &dyn Fn(f64) -> bool, what: &str| {
            match num(path) {
                Some(v) if ok(v) => {}
                Some(v) => fail(format!("{}: {v}, want {what}", path.join("."))),
                None => fail(format!("{}: missing or not a number", path.join("."))),
            }
        };
    if report["goal_reached"] != true {
        fail(format!(
            "goal_reached: {}, want true",
            report["goal_reached"]
        ));
    }
    bound(&mut fail, &["goal_error_m"], &|v| v <= 0.05, "<= 0.05 m");
    if report["collision"] != false {
        fail(format!(
            "collision: {}, want false (the ground truth's collision flag)",
            report["collision"]
        ));
    }
    bound(&mut fail, &["min_clearance_m"], &|v| v > 0.0, "> 0 m");
    // The paper's world has nobody stepping in: the protective field never stops the vehicle
    // there (it was judged: the recording holds its states).
    bound(
        &mut fail,
        &["safety", "protective_stops"],
        &|v| v == 0.0,
        "0 (nothing steps in front of the vehicle in the paper's world)",
    );
    bound(
        &mut fail,
        &["safety", "samples"],
        &|v| v > 0.0,
        "> 0 field states recorded",
    );
    // A replan (not the goal's first plan) caused by a LaserScan: the unknown obstacle seen.
    let plans = report["plans"].as_array().map_or(&[][..], Vec::as_slice);
    let causes: Vec<&str> = plans
        .iter()
        .map(|p| p["cause"].as_str().unwrap_or("?"))
        .collect();
    if !causes.iter().skip(1).any(|c| *c == "laser_scan") {
        fail(format!(
            "no replan caused by the laser (a plan after the first with cause laser_scan); plan causes: {causes:?}"
        ));
    }
    if report["unknown_obstacle_detected"] != true {
        fail(format!(
            "unknown_obstacle_detected: {}, want true",
            report["unknown_obstacle_detected"]
        ));
    }
    bound(
        &mut fail,
        &["positioning", "slam", "x_rms_m"],
        &|v| v <= 0.02,
        "<= 0.02 m",
    );
    bound(
        &mut fail,
        &["positioning", "slam", "y_rms_m"],
        &|v| v <= 0.02,
        "<= 0.02 m",
    );
    bound(
        &mut fail,
        &["positioning", "slam", "heading_rms_deg"],
        &|v| v <= 1.0,
        "<= 1 deg",
    );
    // Slip on (the wet strip): encoder-only positioning drifts, SLAM does not.
    let pos = |m: &str| {
        Some(num(&["positioning", m, "x_rms_m"])?.hypot(num(&["positioning", m, "y_rms_m"])?))
    };
    match (pos("encoder"), pos("slam")) {
        (Some(enc), Some(slam)) if enc > 2.0 * slam => {}
        (enc, slam) => fail(format!(
            "encoder positioning {enc:?} m RMS is not more than twice SLAM's {slam:?} m"
        )),
    }
    // The report's inflation radius is the configuration's.
    bound(
        &mut fail,
        &["params", "inflation_radius_m"],
        &|v| (v - expected.inflation_radius_m).abs() < 1e-9,
        &format!("{} m (the configuration's)", expected.inflation_radius_m),
    );
    // The drives ran on the bus asked for: can-driver says which interface it opened.
    let opened = can_driver_interfaces(log);
    if opened.is_empty() {
        fail("processes.log: no `[can-driver] ... can-driver started interface=...` line".into());
    } else if opened.iter().any(|i| *i != expected.can_interface) {
        fail(format!(
            "can-driver opened {opened:?}, want only {:?}",
            expected.can_interface
        ));
    }
    if report["can_interface"] != expected.can_interface.as_str() {
        fail(format!(
            "report.json can_interface: {}, want {:?}",
            report["can_interface"], expected.can_interface
        ));
    }
    failures
}

/// Each interface can-driver reported opening in `log` (its `can-driver started` line, one per
/// start), from the lines the launcher tagged `[can-driver]`, colours removed.
fn can_driver_interfaces(log: &str) -> Vec<String> {
    log.lines()
        .filter_map(|l| l.strip_prefix("[can-driver] "))
        .map(strip_ansi)
        .filter(|l| l.contains("can-driver started"))
        .filter_map(|l| {
            l.split_whitespace()
                .find_map(|w| w.strip_prefix("interface="))
                .map(str::to_string)
        })
        .collect()
}

/// `s` without ANSI escape sequences (`ESC [ ... letter`).
fn strip_ansi(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            if chars.next() == Some('[') {
                for c in chars.by_ref() {
                    if c.is_ascii_alphabetic() {
                        break;
                    }
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// A report and log that meet every bound, with the drives on `user:sim`.
fn good_run() -> (Value, String, Expected) {
    let report = json!({
        "goal_reached": true,
        "goal_error_m": 0.012,
        "collision": false,
        "min_clearance_m": 0.31,
        "replans": 2,
        "unknown_obstacle_detected": true,
        "plans": [
            {"plan_id": 1, "cause": "goal"},
            {"plan_id": 2, "cause": "other"},
            {"plan_id": 3, "cause": "laser_scan"},
        ],
        "positioning": {
            "slam": {"x_rms_m": 0.008, "y_rms_m": 0.007, "heading_rms_deg": 0.4},
            "encoder": {"x_rms_m": 0.2, "y_rms_m": 0.3, "heading_rms_deg": 5.0},
        },
        "params": {"inflation_radius_m": 0.583},
        "can_interface": "user:sim",
        "safety": {"protective_stops": 0, "samples": 780},
    });
    // As the launcher writes it: the process tag, then tracing's line (with colours).
    let log = "[agv-sim] agv-sim started interface=user:sim\n\
        [can-driver] 2025-01-01T00:00:00.000000Z \u{1b}[32m INFO\u{1b}[0m can-driver started \
        \u{1b}[3minterface\u{1b}[0m\u{1b}[2m=\u{1b}[0muser:sim \u{1b}[3mperiod_s\u{1b}[0m\u{1b}[2m=\u{1b}[0m0.01\n\
        [can-driver] 2025-01-01T00:00:01.000000Z  INFO drive enabled (operation enabled) node=1\n"
        .to_string();
    let expected = Expected {
        can_interface: "user:sim".into(),
        inflation_radius_m: 0.583,
    };
    (report, log, expected)
}

/// `judge` of a good run with one change, which must fail it with a message containing
/// `want`.
fn fails_with(change: impl FnOnce(&mut Value, &mut String, &mut Expected), want: &str) {
    let (mut report, mut log, mut expected) = good_run();
    change(&mut report, &mut log, &mut expected);
    let failures = judge(&report, &log, &expected);
    assert!(
        failures.iter().any(|f| f.contains(want)),
        "want a failure containing {want:?}, got {failures:?}"
    );
    println!("fails as it must: {failures:?}");
}

#[test]
fn judge_passes_a_good_run_and_fails_each_broken_one() {
    let (report, log, expected) = good_run();
    assert_eq!(judge(&report, &log, &expected), Vec::<String>::new());
    // Replans, but none caused by the laser.
    fails_with(
        |r, _, _| r["plans"][2]["cause"] = json!("other"),
        "no replan caused by the laser",
    );
    // Only the first plan (the goal's) has the laser as its cause: not a replan.
    fails_with(
        |r, _, _| {
            r["plans"] =
                json!([{"plan_id": 1, "cause": "laser_scan"}, {"plan_id": 2, "cause": "goal"}])
        },
        "no replan caused by the laser",
    );
    fails_with(|r, _, _| r["plans"] = json!([]), "plan causes: []");
    // A collision, though the clearance is positive; and a missing collision field.
    fails_with(|r, _, _| r["collision"] = json!(true), "collision: true");
    fails_with(
        |r, _, _| {
            r.as_object_mut().unwrap().remove("collision");
        },
        "collision: null",
    );
    fails_with(
        |r, _, _| r["min_clearance_m"] = json!(0.0),
        "min_clearance_m: 0",
    );
    fails_with(|r, _, _| r["goal_error_m"] = json!(0.06), "goal_error_m");
    // A protective stop in the paper's world, or no field state recorded at all.
    fails_with(
        |r, _, _| r["safety"]["protective_stops"] = json!(1),
        "safety.protective_stops: 1",
    );
    fails_with(
        |r, _, _| r["safety"]["samples"] = json!(0),
        "safety.samples: 0",
    );
    fails_with(|r, _, _| r["goal_reached"] = json!(false), "goal_reached");
    fails_with(
        |r, _, _| r["positioning"]["slam"]["y_rms_m"] = json!(0.021),
        "positioning.slam.y_rms_m",
    );
    fails_with(
        |r, _, _| r["positioning"]["encoder"] = json!({"x_rms_m": 0.01, "y_rms_m": 0.01}),
        "not more than twice SLAM's",
    );
    fails_with(
        |r, _, _| r["unknown_obstacle_detected"] = json!(false),
        "unknown_obstacle_detected",
    );
    // The default inflation though the configuration's differs.
    fails_with(
        |_, _, e| e.inflation_radius_m = 0.783,
        "params.inflation_radius_m",
    );
    // The demo says vcan0 (it wrote that itself), can-driver opened the user-space bus.
    fails_with(
        |r, _, e| {
            r["can_interface"] = json!("vcan0");
            e.can_interface = "vcan0".into();
        },
        "can-driver opened [\"user:sim\"], want only \"vcan0\"",
    );
    // No word from can-driver (agv-sim's line is not can-driver's).
    fails_with(
        |_, l, _| *l = l.lines().filter(|l| l.starts_with("[agv-sim]")).collect(),
        "no `[can-driver] ... can-driver started",
    );
    // Restarted on another bus.
    fails_with(
        |_, l, _| l.push_str("[can-driver] INFO can-driver started interface=vcan1\n"),
        "want only",
    );
}

#[test]
fn the_leak_check_finds_a_planted_file_of_the_domain_and_only_of_it() {
    // A domain no demo runs in: this test process's own pid.
    let domain = format!("demo{}", std::process::id());
    let dir = Path::new(SHM);
    let planted = format!("iox2_{domain}_planted_by_the_test.service");
    let other = format!("iox2_{domain}7_another_domain.service");
    assert_eq!(shm::files(&domain), Vec::<String>::new());
    std::fs::write(dir.join(&planted), b"").expect("plant a file in /dev/shm");
    std::fs::write(dir.join(&other), b"").expect("plant a file in /dev/shm");
    let found = shm::files(&domain);
    let _ = std::fs::remove_file(dir.join(&planted));
    let _ = std::fs::remove_file(dir.join(&other));
    assert_eq!(found, vec![planted], "the domain's file, not demo<pid>7's");
    assert_eq!(shm::files(&domain), Vec::<String>::new());
}

#[test]
#[should_panic(expected = "the IPC domain is unknown")]
fn the_leak_check_refuses_an_unknown_domain() {
    shm::files("");
}
