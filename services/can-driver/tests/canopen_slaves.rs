//! python-canopen, an independent CANopen stack, as the two CiA 402 drives (slaves) of the
//! can-driver process on a SocketCAN vcan interface (the HIL suite: tests/hil/run sets
//! `AGV_HIL_CAN`).
//!
//! The harness owns can-driver and the WheelCommand publisher; tests/hil/canopen/
//! drives_vs_master.py (nodes 1 and 2 as python-canopen `LocalNode`s from
//! tests/hil/canopen/emulated_drive.eds, a CiA 402 state machine and a motor with an
//! acceleration limit) runs the scenarios and asks for what it needs on its stdout:
//! `request: run V` (WheelCommand Run at V rad/s from now on), `request: quickstop`,
//! `request: sigterm` (answered on its stdin with `sigterm T`, T the time the signal went,
//! and `exited CODE` once can-driver is gone). The scenarios: (a) start-up (SDO writes, NMT
//! start, 0x06 -> 0x07 -> 0x0F, SYNC and master heartbeat), (b) at 2 rad/s, (c) node 2's
//! heartbeat stopped (both targets 0, then quick stop 0x0002 to node 2) and resumed
//! (reconfigured, driving again), (d) WheelCommand QuickStop and Run again, (e) SIGTERM at
//! speed (target 0, wheels at rest, then 0x0006). The script checks what its stack saw;
//! this test then checks the loss reaction and the stop's ordering once more on the
//! `candump -L` recording made meanwhile and prints, from its kernel timestamps, the
//! measured times as `figure: NAME VALUE` lines.
//!
//! The periods are twice deploy/config/vehicle.toml's: heartbeats of drives and master every
//! 200 ms (consumer time 600 ms, lost after 3 periods = 600 ms), since in the emulated-CPU VM
//! the whole guest can stall for a few hundred ms, which must not be a heartbeat loss in the
//! scenarios that assert none; and the cycle every 20 ms, since the drives are Python on the
//! emulated CPU and at 10 ms they fell behind the bus by hundreds of ms (answering SYNCs long
//! gone with stale velocities) when the machine was loaded. The rules are the same and the
//! bounds are derived from these periods.
//!
//! The interpreter: `AGV_PYTHON`, else `<repo>/target/py/bin/python3` (tests/setup makes it
//! with canopen 2.4.1 and python-can 4.6.1). A missing interpreter or module fails the test.

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use agv_ipc::{Bus, DOMAIN_ENV, domain_prefix};
use agv_ipc_types::{CommandMode, WheelCommand};
use agv_testkit::candump::{Rec, read as read_candump};
use agv_testkit::{Proc, python};

/// Everything the script does takes well under this even in the emulated-CPU VM.
const WATCHDOG: Duration = Duration::from_secs(600);
/// The drives' heartbeat period (configured by can-driver in 0x1017), s.
const HEARTBEAT_S: f64 = 0.2;
/// can-driver's heartbeat deadline: 3 missed periods.
const DEADLINE_S: f64 = 3.0 * HEARTBEAT_S;
/// The control cycle (SYNC period), s.
const PERIOD_S: f64 = 0.02;
/// The protocol's own bound on the loss reaction: the deadline + one cycle.
const LOSS_BOUND_S: f64 = DEADLINE_S + PERIOD_S;
/// Slower than this (counts/s) a wheel is at rest for can-driver (0.05 rad/s at the wheel).
const AT_REST_COUNTS: f64 = 0.05 * 4096.0 * 20.0 / (2.0 * std::f64::consts::PI);

const CONFIG: &str = r#"schema_version = 1
# No scanner in this rig: the protective field would hold the wheels (no scan while moving).
[safety]
enabled = false
[control]
period_s = 0.02
command_timeout_s = 0.1
[devices.can]
interface = "IFACE"
heartbeat_period_s = 0.2
heartbeat_misses = 3
velocity_unit = "counts-per-second"
sdo_timeout_s = 0.1
sdo_tries = 3
master_node_id = 127
master_heartbeat_period_s = 0.2
consumer_heartbeat_s = 0.6
rpdo_timeout_s = 0.25
abort_connection = "quick-stop"
loss_reaction = "quick-stop"
stop_timeout_s = 1.0
at_rest_rad_s = 0.05
[devices.can.right]
node_id = 1
counts_per_rev = 4096
gear_ratio = 20.0
inverted = false
[devices.can.left]
node_id = 2
counts_per_rev = 4096
gear_ratio = 20.0
inverted = true
"#;

/// Controlword and target velocity of an RPDO1 to `node`.
fn rpdo(r: &Rec, node: u16) -> Option<(u16, i32)> {
    (r.id == 0x200 + node && r.data.len() == 6).then(|| {
        (
            u16::from_le_bytes([r.data[0], r.data[1]]),
            i32::from_le_bytes([r.data[2], r.data[3], r.data[4], r.data[5]]),
        )
    })
}

/// Actual velocity of a TPDO2 of `node`.
fn velocity(r: &Rec, node: u16) -> Option<i32> {
    (r.id == 0x280 + node && r.data.len() == 4)
        .then(|| i32::from_le_bytes([r.data[0], r.data[1], r.data[2], r.data[3]]))
}

fn now_epoch_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

fn slack_s() -> f64 {
    std::env::var("AGV_HIL_SLACK_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.25)
}

#[test]
#[ignore = "needs a vcan interface: run through tests/hil/run"]
fn python_canopen_drives_against_can_driver_on_vcan() {
    let iface = std::env::var("AGV_HIL_CAN").expect("AGV_HIL_CAN names the vcan interface");
    let py = python::python3(&["canopen", "can"]);
    let script = python::repo_root().join("tests/hil/canopen/drives_vs_master.py");
    let dir = std::env::temp_dir().join(format!("agv-canopen-slaves-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("vehicle.toml");
    std::fs::write(&cfg, CONFIG.replace("IFACE", &iface)).unwrap();
    let log = dir.join("candump.log");
    let driver_log = dir.join("can-driver.log");
    let candump = Proc::spawn(
        "candump (can-utils)",
        Command::new("candump")
            .args(["-L", &iface])
            .stdout(std::fs::File::create(&log).unwrap()),
    );

    let domain = format!("tslv{}", std::process::id());
    let ipc = Bus::open_in("can-slaves-test", Some(&domain)).unwrap();
    let commands = ipc.publisher::<WheelCommand>().unwrap();

    std::thread::sleep(Duration::from_millis(200));
    let started = Instant::now();
    let mut drives = Proc::spawn(
        "drives_vs_master.py",
        Command::new(&py)
            .arg(&script)
            .arg(&iface)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    );
    let mut to_py = drives.child().stdin.take().unwrap();
    let (tx, rx) = mpsc::channel::<String>();
    let out = drives.take_stdout();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut err = drives.take_stderr();
    let (etx, erx) = mpsc::channel::<String>();
    std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        let _ = etx.send(s);
    });

    let mut transcript = String::new();
    let mut driver: Option<Proc> = None;
    let mut command: Option<WheelCommand> = None;
    let mut sigterm_at: Option<f64> = None;
    let mut exited = false;
    let status = loop {
        if let Some(c) = &command {
            commands.publish(c).unwrap();
        }
        while let Ok(line) = rx.try_recv() {
            println!("{line}");
            transcript.push_str(&line);
            transcript.push('\n');
            let line = line.trim();
            if line == "phase: drives-up" {
                assert!(driver.is_none(), "drives-up twice");
                driver = Some(Proc::spawn(
                    "can-driver",
                    Command::new(env!("CARGO_BIN_EXE_can-driver"))
                        .args(["--config", cfg.to_str().unwrap()])
                        .env(DOMAIN_ENV, &domain)
                        .stdout(Stdio::null())
                        .stderr(std::fs::File::create(&driver_log).unwrap()),
                ));
            } else if let Some(v) = line.strip_prefix("request: run ") {
                let v: f64 = v.parse().unwrap();
                command = Some(WheelCommand {
                    wheel_speed_rad_s: [v, v],
                    mode: CommandMode::Run.code(),
                    ..WheelCommand::default()
                });
            } else if line == "request: quickstop" {
                command = Some(WheelCommand {
                    mode: CommandMode::QuickStop.code(),
                    ..WheelCommand::default()
                });
            } else if line == "request: sigterm" {
                let d = driver.as_ref().expect("sigterm before can-driver started");
                let t = now_epoch_s();
                d.sigterm();
                sigterm_at = Some(t);
                let _ = writeln!(to_py, "sigterm {t:.6}");
            }
        }
        if sigterm_at.is_some()
            && !exited
            && let Some(d) = driver.as_mut()
            && let Some(s) = d.try_wait()
        {
            exited = true;
            let _ = writeln!(to_py, "exited {}", s.code().unwrap_or(-1));
        }
        if let Some(s) = drives.try_wait() {
            break s;
        }
        if started.elapsed() > WATCHDOG {
            drives.kill();
            panic!("watchdog: drives_vs_master.py still running after {WATCHDOG:?}\n{transcript}");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    // The script's last lines, its stderr.
    std::thread::sleep(Duration::from_millis(100));
    while let Ok(line) = rx.try_recv() {
        println!("{line}");
        transcript.push_str(&line);
        transcript.push('\n');
    }
    let stderr = erx
        .recv_timeout(Duration::from_secs(10))
        .unwrap_or_default();
    drop(driver);
    let driver_text = std::fs::read_to_string(&driver_log).unwrap_or_default();
    assert!(
        status.success() && transcript.contains("drives_vs_master: all checks passed"),
        "drives_vs_master.py failed ({status}):\n{transcript}\n{stderr}\ncan-driver's log:\n{driver_text}"
    );
    assert!(exited, "can-driver did not exit after SIGTERM");
    std::thread::sleep(Duration::from_millis(200));
    drop(candump);
    drop((commands, ipc));

    // The recording, as the kernel saw the bus.
    let frames = read_candump(&log);
    println!("candump recorded {} frames", frames.len());
    let slack = slack_s();

    // (c) The loss of node 2: its last heartbeat before the first quick stop to it once the
    // vehicle drove (a quick stop before the start-up's first TPDO, while the drive's state
    // is not known yet, is can-driver's guard, not the loss reaction).
    let driving = frames
        .iter()
        .position(|r| rpdo(r, 2).is_some_and(|(_, v)| v != 0))
        .expect("node 2 never got a non-zero target in the recording");
    let first_qs = driving
        + frames[driving..]
            .iter()
            .position(|r| rpdo(r, 2).is_some_and(|(cw, _)| cw == 0x0002))
            .expect("no quick stop 0x0002 to node 2 after it drove");
    let t0 = frames[..first_qs]
        .iter()
        .rev()
        .find(|r| r.id == 0x702)
        .expect("node 2's heartbeat before the loss")
        .t;
    let after: Vec<&Rec> = frames.iter().filter(|r| r.t > t0).collect();
    let zero = |node: u16| {
        after
            .iter()
            .find(|r| rpdo(r, node).is_some_and(|(_, v)| v == 0))
            .unwrap_or_else(|| panic!("no target 0 to node {node} after the loss"))
            .t
    };
    let (z1, z2) = (zero(1), zero(2));
    let qs = frames[first_qs].t;
    for (node, z) in [(1, z1), (2, z2)] {
        let lag = z - t0;
        println!(
            "figure: c_last_heartbeat_to_zero_target_node{node}_ms {:.1}",
            lag * 1e3
        );
        assert!(
            lag >= DEADLINE_S - 0.001,
            "node {node}: target 0 {lag:.4} s after node 2's last heartbeat, before its deadline"
        );
        assert!(
            lag <= LOSS_BOUND_S + slack,
            "node {node}: target 0 {lag:.4} s after node 2's last heartbeat (bound {LOSS_BOUND_S} s + slack {slack} s)"
        );
    }
    let (lo, hi) = (z1.min(z2), z1.max(z2));
    assert!(
        !frames.iter().any(|r| r.id == 0x080 && r.t > lo && r.t < hi),
        "the zero targets of the two drives are in different cycles"
    );
    println!(
        "figure: c_last_heartbeat_to_quick_stop_ms {:.1}",
        (qs - t0) * 1e3
    );
    assert!(qs >= z2, "quick stop before the target 0 cycle");

    // (e) The stop on SIGTERM.
    let t_term = sigterm_at.unwrap();
    let mut max_zero = 0.0f64;
    let mut max_rest = 0.0f64;
    let mut max_shutdown = 0.0f64;
    for node in [1u16, 2] {
        let mine: Vec<(&Rec, u16, i32)> = frames
            .iter()
            .filter(|r| r.t >= t_term)
            .filter_map(|r| rpdo(r, node).map(|(cw, v)| (r, cw, v)))
            .collect();
        let first_zero = mine
            .iter()
            .find(|(_, _, v)| *v == 0)
            .unwrap_or_else(|| panic!("node {node}: no target 0 after SIGTERM"));
        let shutdown = mine
            .iter()
            .find(|(_, cw, _)| *cw == 0x0006)
            .unwrap_or_else(|| panic!("node {node}: no 0x0006 after SIGTERM"));
        assert!(
            first_zero.0.t < shutdown.0.t,
            "node {node}: 0x0006 before target 0"
        );
        assert!(
            mine.iter()
                .filter(|(r, _, _)| r.t < shutdown.0.t)
                .all(|(_, cw, _)| *cw == 0x000F || *cw == 0x0002),
            "node {node}: a word other than 0x000F/0x0002 before 0x0006"
        );
        let before: Vec<i32> = frames
            .iter()
            .filter(|r| r.t >= t_term && r.t < shutdown.0.t)
            .filter_map(|r| velocity(r, node))
            .collect();
        let last = *before
            .last()
            .unwrap_or_else(|| panic!("node {node}: no TPDO2 between SIGTERM and 0x0006"));
        assert!(
            f64::from(last.abs()) <= AT_REST_COUNTS,
            "node {node}: 0x0006 sent with the wheel at {last} counts/s"
        );
        let rest = frames
            .iter()
            .find(|r| {
                r.t >= t_term
                    && velocity(r, node).is_some_and(|v| f64::from(v.abs()) <= AT_REST_COUNTS)
            })
            .unwrap_or_else(|| panic!("node {node}: never at rest after SIGTERM"))
            .t;
        assert!(
            rest < shutdown.0.t,
            "node {node}: at rest only after 0x0006"
        );
        max_zero = max_zero.max(first_zero.0.t - t_term);
        max_rest = max_rest.max(rest - t_term);
        max_shutdown = max_shutdown.max(shutdown.0.t - t_term);
    }
    println!("figure: e_sigterm_to_zero_target_ms {:.1}", max_zero * 1e3);
    println!(
        "figure: e_sigterm_to_wheels_at_rest_ms {:.1}",
        max_rest * 1e3
    );
    println!(
        "figure: e_sigterm_to_shutdown_0x0006_ms {:.1}",
        max_shutdown * 1e3
    );

    // Over the whole recording: no power-off word to a drive whose last reported velocity
    // (its TPDO2) was above can-driver's at-rest bound (the script checks its own motor:
    // exactly zero when the word arrives).
    for node in [1u16, 2] {
        let mut v = 0;
        for r in &frames {
            if let Some(x) = velocity(r, node) {
                v = x;
            }
            if let Some((cw, _)) = rpdo(r, node) {
                let off = cw & 0x0082 == 0 || cw & 0x0087 == 0x0006 || cw & 0x008F == 0x0007;
                assert!(
                    !(off && f64::from(v.abs()) > AT_REST_COUNTS),
                    "node {node}: controlword 0x{cw:04X} at {:.6} with the wheel at {v} counts/s",
                    r.t
                );
            }
        }
    }

    let prefix = domain_prefix(Some(&domain));
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with(&prefix) && n.ends_with(".global_mgmt") {
            let _ = std::fs::remove_file(e.path());
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
