//! The can-driver process against emulated drives in another process: PDO exchange, commands,
//! the drives' process killed mid-stream (heartbeat loss, both wheels stopped) and restarted
//! (the driver configures them again). The test binary re-executes itself as the drives'
//! process (`AGV_TEST_ROLE=drives`).
//!
//! On the user-space CAN bus in the ordinary run; on a real SocketCAN vcan interface in the
//! HIL suite (tests/hil/run sets `AGV_HIL_CAN`), where `candump -L` (can-utils) records the
//! traffic meanwhile, the recording is decoded back by `agv decode can --json`, and an error
//! frame injected with `cansend` is reported as bus-off in DriveStatus.

use std::io::Write;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use agv_can::CanEvent;
use agv_can_driver::{to_canopen, to_transport};
use agv_canopen::NodeId;
use agv_devices::cia402::{Drive, DriveDeviceConfig};
use agv_ipc_types::ipc::{Bus, DOMAIN_ENV, domain_prefix};
use agv_ipc_types::{CommandMode, DriveStatus, LEFT, RIGHT, WheelCommand, WheelOdometry};

const ROLE_ENV: &str = "AGV_TEST_ROLE";
const BUS_ENV: &str = "AGV_TEST_BUS";
const WATCHDOG: Duration = Duration::from_secs(60);

/// The drives' process: two emulated drives whose motors follow their target exactly.
fn run_drives() -> i32 {
    let name = std::env::var(BUS_ENV).expect("interface name");
    let bus = agv_can::open(&name).expect("CAN interface");
    let mut drives =
        [1, 2].map(|n| Drive::new(NodeId::new(n).unwrap(), DriveDeviceConfig::default()));
    let clock = Instant::now();
    for d in &mut drives {
        d.power_on(0.0);
    }
    println!("READY");
    let _ = std::io::stdout().flush();
    let mut counts = [0.0f64; 2];
    let mut last = 0.0;
    let mut out = Vec::new();
    while clock.elapsed() < WATCHDOG {
        let t = clock.elapsed().as_secs_f64();
        for (i, d) in drives.iter_mut().enumerate() {
            let m = d.motor(t);
            let v = if m.enabled {
                f64::from(m.target_velocity)
            } else {
                0.0
            };
            counts[i] += v * (t - last);
            d.set_feedback(counts[i] as i64 as i32, v as i32);
            d.poll(t, &mut out);
        }
        last = t;
        while let Ok(Some(ev)) = bus.recv(Duration::ZERO) {
            if let CanEvent::Frame(f) = ev
                && let Some(f) = to_canopen(&f)
            {
                for d in &mut drives {
                    d.on_frame(t, &f, &mut out);
                }
            }
        }
        for f in out.drain(..) {
            if let Some(f) = to_transport(&f) {
                let _ = bus.send(&f);
            }
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    1
}

#[test]
fn child_entry() {
    if std::env::var(ROLE_ENV).as_deref() == Ok("drives") {
        std::process::exit(run_drives());
    }
}

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

fn spawn_drives(domain: &str, bus: &str) -> Proc {
    let child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_entry", "--nocapture"])
        .env(ROLE_ENV, "drives")
        .env(BUS_ENV, bus)
        .env(DOMAIN_ENV, domain)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    Proc(child)
}

fn wait_until(what: &str, mut f: impl FnMut() -> bool) {
    let deadline = Instant::now() + WATCHDOG;
    while !f() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
    }
}

#[test]
fn drives_killed_and_restarted_mid_stream() {
    scenario("user:wheels", "u");
}

#[test]
#[ignore = "needs a vcan interface: run through tests/hil/run"]
fn vcan_drives_killed_and_restarted_mid_stream_recorded_by_candump() {
    let iface = std::env::var("AGV_HIL_CAN").expect("AGV_HIL_CAN names the vcan interface");
    let log = std::env::temp_dir().join(format!("agv-hil-candump-{}.log", std::process::id()));
    let candump = Proc(
        Command::new("candump")
            .args(["-L", &iface])
            .stdout(std::fs::File::create(&log).unwrap())
            .spawn()
            .expect("candump (can-utils) must be installed"),
    );
    std::thread::sleep(Duration::from_millis(200));
    scenario(&iface, "v");
    drop(candump);
    // The kernel tool's recording, read back by our code: `agv decode can --json` decodes
    // every line, and the recording holds the start-up SDOs, NMT start, SYNCs, PDOs and
    // heartbeats of both drives.
    let agv = agv_binary();
    let decoded = Command::new(&agv)
        .args(["decode", "can", "--json"])
        .arg(&log)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", agv.display()));
    let stderr = String::from_utf8_lossy(&decoded.stderr);
    assert!(
        decoded.status.success(),
        "agv decode can failed ({}): {stderr}",
        decoded.status
    );
    let recorded = std::fs::read_to_string(&log).unwrap().lines().count();
    let mut kinds = std::collections::BTreeMap::<String, usize>::new();
    let mut nodes = std::collections::BTreeSet::<u64>::new();
    let mut lines = 0;
    for line in String::from_utf8_lossy(&decoded.stdout).lines() {
        let v: serde_json::Value = serde_json::from_str(line)
            .unwrap_or_else(|e| panic!("agv decode can printed a non-JSON line ({e}): {line}"));
        assert!(v.get("error").is_none(), "not decoded: {line}");
        lines += 1;
        let service = v["service"].as_str().unwrap_or("?").to_string();
        if service == "heartbeat"
            && let Some(n) = v["node"].as_u64()
        {
            nodes.insert(n);
        }
        *kinds.entry(service).or_default() += 1;
    }
    println!("candump recorded {recorded} frames, agv decode can decoded {lines}: {kinds:?}");
    assert_eq!(lines, recorded, "agv decode can skipped frames");
    for k in [
        "nmt",
        "sync",
        "tpdo",
        "rpdo",
        "sdo_request",
        "sdo_response",
        "heartbeat",
    ] {
        assert!(
            kinds.get(k).copied().unwrap_or(0) > 0,
            "no {k} frame in {kinds:?}"
        );
    }
    assert!(
        nodes.contains(&1) && nodes.contains(&2),
        "heartbeats of both drives expected, from nodes {nodes:?}"
    );
    let _ = std::fs::remove_file(&log);
}

/// The scenario on interface `iface` (`user:NAME` or a SocketCAN name).
/// The `agv` binary: from `AGV_HIL_BIN_DIR` (tests/hil/run sets it), else next to this test
/// binary's directory (`target/<profile>/agv`, built by `cargo build -p agv`).
fn agv_binary() -> std::path::PathBuf {
    let path = match std::env::var_os("AGV_HIL_BIN_DIR") {
        Some(dir) => std::path::PathBuf::from(dir).join("agv"),
        None => std::env::current_exe()
            .ok()
            .and_then(|exe| Some(exe.parent()?.parent()?.join("agv")))
            .unwrap_or_else(|| "agv".into()),
    };
    assert!(
        path.is_file(),
        "{} not found: build it with `cargo build -p agv` (tests/hil/run does)",
        path.display()
    );
    path
}

fn scenario(iface: &str, tag: &str) {
    let domain = format!("tcan{tag}{}", std::process::id());
    let bus_name = iface;
    let dir = std::env::temp_dir().join(format!("agv-can-test-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("vehicle.toml");
    std::fs::write(
        &cfg,
        format!("schema_version = 1\n[devices.can]\ninterface = \"{bus_name}\"\nheartbeat_period_s = 0.1\n"),
    )
    .unwrap();

    let ipc = Bus::open_in("can-test", Some(&domain)).unwrap();
    let odom = ipc.subscriber::<WheelOdometry>().unwrap();
    let status = ipc.subscriber::<DriveStatus>().unwrap();
    let commands = ipc.publisher::<WheelCommand>().unwrap();
    let mut drives = spawn_drives(&domain, bus_name);
    let driver = Proc(
        Command::new(env!("CARGO_BIN_EXE_can-driver"))
            .args(["--config", cfg.to_str().unwrap()])
            .env(DOMAIN_ENV, &domain)
            .spawn()
            .unwrap(),
    );
    let command = |v: f64| {
        commands
            .publish(&WheelCommand {
                wheel_speed_rad_s: [v, v],
                mode: CommandMode::Run.code(),
                ..WheelCommand::default()
            })
            .unwrap();
    };
    let mut last_odom = WheelOdometry::default();
    let mut last_status = DriveStatus::default();
    let pump = |last_odom: &mut WheelOdometry, last_status: &mut DriveStatus| {
        command(2.0);
        std::thread::sleep(Duration::from_millis(10));
        while let Some(o) = odom.try_recv().unwrap() {
            *last_odom = *o;
        }
        while let Some(s) = status.try_recv().unwrap() {
            *last_status = *s;
        }
    };
    let moving = |o: &WheelOdometry| {
        o.wheels
            .iter()
            .all(|w| w.fault == 0 && (w.velocity_rad_s - 2.0).abs() < 0.05)
    };

    wait_until("both wheels turning at the commanded speed", || {
        pump(&mut last_odom, &mut last_status);
        moving(&last_odom)
    });
    let first_counter = last_odom.sync_counter;

    // The drives' process dies: the heartbeat consumer notices, the wheels are flagged.
    drives.0.kill().unwrap();
    drives.0.wait().unwrap();
    wait_until("both drives reported faulty", || {
        pump(&mut last_odom, &mut last_status);
        last_status.drives[RIGHT].fault == 1 && last_status.drives[LEFT].fault == 1
    });
    assert!(
        last_odom.wheels.iter().all(|w| w.fault == 1),
        "{last_odom:?}"
    );
    assert!(
        last_odom.sync_counter > first_counter,
        "odometry keeps coming once per SYNC"
    );

    // They come back: configured again, turning again.
    let _drives = spawn_drives(&domain, bus_name);
    wait_until(
        "the wheels turning again after the drives came back",
        || {
            pump(&mut last_odom, &mut last_status);
            moving(&last_odom)
        },
    );

    // Quick stop: both drives go to Quick Stop Active and their wheels stop.
    let quick_stop = WheelCommand {
        mode: CommandMode::QuickStop.code(),
        ..WheelCommand::default()
    };
    wait_until("both drives in quick stop", || {
        commands.publish(&quick_stop).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        while let Some(o) = odom.try_recv().unwrap() {
            last_odom = *o;
        }
        last_odom.wheels.iter().all(|w| {
            w.state() == Some(agv_ipc_types::Cia402State::QuickStopActive)
                && w.velocity_rad_s.abs() < 1e-9
        })
    });
    // And back to moving on Run.
    wait_until("turning again after the quick stop", || {
        pump(&mut last_odom, &mut last_status);
        moving(&last_odom)
    });

    if !iface.starts_with("user:") {
        // A bus-off reported by the kernel (injected as the controller would report it).
        let ok = Command::new("cansend")
            .args([iface, "20000040#0000000000000000"])
            .status()
            .expect("cansend (can-utils)")
            .success();
        assert!(ok);
        wait_until("bus-off in DriveStatus", || {
            pump(&mut last_odom, &mut last_status);
            last_status.bus_state() == Some(agv_ipc_types::BusState::BusOff)
                && last_status.error_frames >= 1
        });
    }

    let mut driver = driver;
    let pid = driver.0.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    let deadline = Instant::now() + WATCHDOG;
    let code = loop {
        if let Some(s) = driver.0.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "can-driver did not stop");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(code.success(), "{code}");
    drop(_drives);
    drop((odom, status, commands, ipc));
    let prefix = domain_prefix(Some(&domain));
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with(&prefix) && n.ends_with(".global_mgmt") {
            let _ = std::fs::remove_file(e.path());
        }
    }
}
