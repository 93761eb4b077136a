//! The can-driver process against emulated drives in another process: PDO exchange, commands
//! (the wheels' positions advance by velocity x time), the drives' process killed
//! mid-stream (heartbeat loss, both wheels stopped) and restarted (the driver configures them
//! again), one drive's heartbeat lost at 2 rad/s (target 0 to both, then quick stop to the
//! lost one, its wheel at rest), quick stop, can-driver SIGKILLed at speed (the drives
//! quick-stop by themselves on their consumer heartbeat, 0x1016) and restarted, and
//! SIGTERM at speed (target 0 first, shutdown 0x0006 only with the wheels at rest). The test
//! binary re-executes itself as the drives' process (`AGV_TEST_ROLE=drives`); a monitor in
//! the test process listens on the bus (a third participant) and records every frame.
//!
//! On the user-space CAN bus in the ordinary run; on a real SocketCAN vcan interface in the
//! HIL suite (tests/hil/run sets `AGV_HIL_CAN`), where `candump -L` (can-utils) records the
//! traffic meanwhile, the recording is decoded back by `agv decode can --json`, and an error
//! frame injected with `cansend` is reported as bus-off in DriveStatus.

use std::io::Write;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use agv_can::CanEvent;
use agv_canopen::NodeId;
use agv_devices::cia402::{Drive, DriveDeviceConfig};
use agv_ipc::clock::monotonic_ns;
use agv_ipc::{Bus, DOMAIN_ENV};
use agv_ipc_types::{CommandMode, DriveStatus, LEFT, RIGHT, WheelCommand, WheelOdometry};
use agv_testkit::{Lines, Proc, child_roles, role_command, shm};

const BUS_ENV: &str = "AGV_TEST_BUS";
/// While this file exists, the drives' process drops node 2's heartbeats (its PDOs and SDOs
/// still work): a drive whose heartbeat is lost.
const MUTE_ENV: &str = "AGV_TEST_MUTE_FILE";
const WATCHDOG: Duration = Duration::from_secs(60);
/// The drives' motors accelerate at most this much, counts/s^2 (~8 rad/s^2 at the wheel
/// with 4096 counts, gear 20): a stop takes measurable time.
const ACCEL: f64 = 104_000.0;

/// The drives' process: two emulated drives whose motors follow their target within
/// [`ACCEL`] (their quick stop ramp is the drive's own). Prints `EVENT <monotonic ns>
/// node=<n> <what>` on every power state change and when a wheel comes to rest.
fn run_drives() -> i32 {
    let name = std::env::var(BUS_ENV).expect("interface name");
    let mute = std::env::var_os(MUTE_ENV).map(std::path::PathBuf::from);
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
    let mut vel = [0.0f64; 2];
    let mut power = [None; 2];
    let mut resting = [true; 2];
    let mut last = 0.0;
    let mut out = Vec::new();
    let mut muted = false;
    let mut mute_checked = 0.0;
    while clock.elapsed() < WATCHDOG {
        let t = clock.elapsed().as_secs_f64();
        if t - mute_checked > 0.01 {
            mute_checked = t;
            muted = mute.as_ref().is_some_and(|p| p.exists());
        }
        for (i, d) in drives.iter_mut().enumerate() {
            let m = d.motor(t);
            let target = if m.enabled {
                f64::from(m.target_velocity)
            } else {
                0.0
            };
            let dt = t - last;
            vel[i] = if m.quick_stop || !m.enabled {
                target
            } else {
                vel[i] + (target - vel[i]).clamp(-ACCEL * dt, ACCEL * dt)
            };
            counts[i] += vel[i] * dt;
            d.set_feedback(counts[i] as i64 as i32, vel[i] as i32);
            d.poll(t, &mut out);
            let p = d.power_state();
            if power[i] != Some(p) {
                power[i] = Some(p);
                println!("EVENT {} node={} {p:?}", monotonic_ns(), i + 1);
            }
            // At rest as can-driver counts it (0.05 rad/s at the wheel = 652 counts/s).
            let rest = vel[i].abs() < 600.0;
            if rest != resting[i] {
                resting[i] = rest;
                let what = if rest { "rest" } else { "turning" };
                println!("EVENT {} node={} {what}", monotonic_ns(), i + 1);
            }
        }
        let _ = std::io::stdout().flush();
        last = t;
        while let Ok(Some(ev)) = bus.recv(Duration::ZERO) {
            if let CanEvent::Frame(f) = ev
                && let Ok(f) = agv_canopen::Frame::try_from(&f)
            {
                for d in &mut drives {
                    d.on_frame(t, &f, &mut out);
                }
            }
        }
        for f in out.drain(..) {
            if muted && f.id() == 0x702 {
                continue;
            }
            let _ = bus.send(&agv_can::CanFrame::from(&f));
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    1
}

// The drives' process is this test binary re-executed (`AGV_TEST_ROLE=drives`).
child_roles! { "drives" => run_drives }

/// The drives' process and its stdout, with the `EVENT` lines it prints.
struct Drives {
    proc: Proc,
    stdout: Lines,
}

impl Drives {
    /// The first event `what` of `node` at or after `from_ns`.
    fn first(&self, node: u8, what: &str, from_ns: u64) -> Option<u64> {
        self.stdout
            .with("EVENT")
            .iter()
            .filter_map(|l| event(l))
            .find(|(t, n, w)| *t >= from_ns && *n == node && w == what)
            .map(|e| e.0)
    }
}

/// An `EVENT <monotonic ns> node=<n> <what>` line of the drives' process: (ns, node, what).
fn event(line: &str) -> Option<(u64, u8, String)> {
    let mut w = line.split_whitespace();
    if w.next() != Some("EVENT") {
        return None;
    }
    let (t, node, what) = (w.next()?, w.next()?, w.next()?);
    let t = t.parse::<u64>().ok()?;
    let node = node.strip_prefix("node=")?.parse::<u8>().ok()?;
    Some((t, node, what.to_string()))
}

/// Every frame on the bus, with its monotonic time: the test process as a third
/// participant of the bus (the user-space bus or the vcan socket).
struct Monitor {
    frames: Arc<Mutex<Vec<(u64, agv_canopen::Frame)>>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Monitor {
    fn start(iface: &str, domain: &str) -> Monitor {
        let frames = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = {
            let (frames, stop) = (frames.clone(), stop.clone());
            let (iface, domain) = (iface.to_string(), domain.to_string());
            std::thread::spawn(move || {
                let bus: Box<dyn agv_can::CanTransport> = match iface.strip_prefix("user:") {
                    Some(name) => Box::new(agv_can::UserBus::open_in(name, Some(&domain)).unwrap()),
                    None => agv_can::open(&iface).unwrap(),
                };
                ready_tx.send(()).unwrap();
                while !stop.load(Ordering::Relaxed) {
                    if let Ok(Some(CanEvent::Frame(f))) = bus.recv(Duration::from_millis(50))
                        && let Ok(f) = agv_canopen::Frame::try_from(&f)
                    {
                        frames.lock().unwrap().push((monotonic_ns(), f));
                    }
                }
            })
        };
        ready_rx
            .recv_timeout(WATCHDOG)
            .expect("the bus monitor did not start");
        Monitor {
            frames,
            stop,
            thread: Some(thread),
        }
    }

    /// The frames recorded at or after `from_ns`.
    fn since(&self, from_ns: u64) -> Vec<(u64, agv_canopen::Frame)> {
        self.frames
            .lock()
            .unwrap()
            .iter()
            .filter(|(t, _)| *t >= from_ns)
            .copied()
            .collect()
    }
}

impl Drop for Monitor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// RPDO1 of `node`: (controlword, target velocity).
fn rpdo(f: &agv_canopen::Frame, node: u16) -> Option<(u16, i32)> {
    let d = f.data();
    (f.id() == 0x200 + node && d.len() == 6).then(|| {
        (
            u16::from_le_bytes([d[0], d[1]]),
            i32::from_le_bytes([d[2], d[3], d[4], d[5]]),
        )
    })
}

/// `true` for a controlword that switches the power stage off from Operation Enabled or
/// Quick Stop Active (anything but enable operation, with or without halt, or quick stop).
fn powers_off(cw: u16) -> bool {
    !(cw & 0x008F == 0x000F || cw & 0x0086 == 0x0002)
}

fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

fn spawn_drives(domain: &str, bus: &str, mute: &std::path::Path) -> Drives {
    let mut proc = Proc::spawn(
        "the drives' process",
        role_command("drives")
            .env(BUS_ENV, bus)
            .env(DOMAIN_ENV, domain)
            .env(MUTE_ENV, mute)
            .stdout(Stdio::piped()),
    );
    let stdout = Lines::read("the drives' stdout", proc.take_stdout());
    Drives { proc, stdout }
}

fn wait_until(what: &str, f: impl FnMut() -> bool) {
    agv_testkit::wait_until(what, WATCHDOG, f);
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
    // candump from can-utils, which must be installed.
    let candump = Proc::spawn(
        "candump",
        Command::new("candump")
            .args(["-L", &iface])
            .stdout(std::fs::File::create(&log).unwrap()),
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
        let service = decoded_service(&v, line);
        lines += 1;
        if service == "heartbeat"
            && let Some(n) = v["node"].as_u64()
        {
            nodes.insert(n);
        }
        *kinds.entry(service).or_default() += 1;
    }
    println!("candump recorded {recorded} frames, agv decode can decoded {lines}: {kinds:?}");
    // The SYNC as it arrived on the bus (the kernel's timestamps): a figure, not a bound.
    let jitter = Command::new(&agv)
        .args(["bench", "sync-jitter", "--period-s", "0.01"])
        .arg(&log)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", agv.display()));
    assert!(
        jitter.status.success(),
        "agv bench sync-jitter failed: {}",
        String::from_utf8_lossy(&jitter.stderr)
    );
    println!(
        "figure: SYNC on vcan from candump (agv bench sync-jitter):\n{}",
        String::from_utf8_lossy(&jitter.stdout)
    );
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

/// The CANopen service of one `agv decode can --json` line; panics on a line that did not
/// decode: an unparsable log line (`error`) or a frame that is no valid CANopen message
/// (`service: "invalid"`).
fn decoded_service(v: &serde_json::Value, line: &str) -> String {
    assert!(v.get("error").is_none(), "not decoded: {line}");
    let service = v["service"].as_str().unwrap_or("?");
    assert!(
        service != "invalid" && service != "?",
        "a frame that is no valid CANopen message: {line}"
    );
    service.to_string()
}

/// The candump check itself rejects what it must (the check of the check).
#[test]
fn the_candump_check_rejects_undecodable_lines_and_invalid_frames() {
    let ok = r#"{"service":"sync","id":"080"}"#;
    let v: serde_json::Value = serde_json::from_str(ok).unwrap();
    assert_eq!(decoded_service(&v, ok), "sync");
    for bad in [
        r#"{"error":"line 3: no timestamp"}"#,
        r#"{"service":"invalid","id":"701","reason":"heartbeat of 2 bytes"}"#,
        r#"{"id":"701"}"#,
    ] {
        let v: serde_json::Value = serde_json::from_str(bad).unwrap();
        let caught = std::panic::catch_unwind(|| decoded_service(&v, bad));
        assert!(caught.is_err(), "the check let {bad} through");
    }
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
    let mute = dir.join("mute-node-2");
    let _ = std::fs::remove_file(&mute);
    let cfg = dir.join("vehicle.toml");
    std::fs::write(
        &cfg,
        // No scanner in this scenario: the protective field (tested below with scans) off.
        format!("schema_version = 1\n[safety]\nenabled = false\n[devices.can]\ninterface = \"{bus_name}\"\nheartbeat_period_s = 0.1\n"),
    )
    .unwrap();

    let ipc = Bus::open_in("can-test", Some(&domain)).unwrap();
    let odom = ipc.subscriber::<WheelOdometry>().unwrap();
    let status = ipc.subscriber::<DriveStatus>().unwrap();
    let commands = ipc.publisher::<WheelCommand>().unwrap();
    let monitor = Monitor::start(bus_name, &domain);
    let mut drives = spawn_drives(&domain, bus_name, &mute);
    let spawn_driver = || {
        Proc::spawn(
            "can-driver",
            Command::new(env!("CARGO_BIN_EXE_can-driver"))
                .args(["--config", cfg.to_str().unwrap()])
                .env(DOMAIN_ENV, &domain),
        )
    };
    let mut driver = spawn_driver();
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
    // The wheels' positions advance by velocity x time (not only the velocity echoed back):
    // over 0.5 s of odometry at 2 rad/s each wheel turns ~1 rad.
    let from = last_odom;
    wait_until("0.5 s of odometry at speed", || {
        pump(&mut last_odom, &mut last_status);
        last_odom.header.origin_ns >= from.header.origin_ns + 500_000_000
    });
    check_positions_advance(&from, &last_odom);

    // The drives' process dies: the heartbeat consumer notices, the wheels are flagged.
    drives.proc.kill();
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
    drives = spawn_drives(&domain, bus_name, &mute);
    wait_until(
        "the wheels turning again after the drives came back",
        || {
            pump(&mut last_odom, &mut last_status);
            moving(&last_odom)
        },
    );

    // Node 2's heartbeat is lost at 2 rad/s (its PDOs still work): both drives get target 0
    // within 3 heartbeat periods + one cycle of its last heartbeat, then node 2 quick stop.
    let muted_ns = monotonic_ns();
    std::fs::write(&mute, b"").unwrap();
    wait_until("node 2 reported faulty", || {
        pump(&mut last_odom, &mut last_status);
        last_status.drives[LEFT].fault == 1
    });
    wait_until("node 2 in quick stop and at rest", || {
        pump(&mut last_odom, &mut last_status);
        drives.first(2, "QuickStopActive", muted_ns).is_some()
            && drives.first(2, "rest", muted_ns).is_some()
    });
    check_heartbeat_loss(&monitor, &drives, muted_ns);
    std::fs::remove_file(&mute).unwrap();
    wait_until("turning again once node 2 is heard again", || {
        pump(&mut last_odom, &mut last_status);
        moving(&last_odom)
    });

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

    // can-driver SIGKILLed at speed: nothing stops the wheels but the drives themselves,
    // on their consumer heartbeat of the master (0x1016, 300 ms): quick stop and EMCY 0x8130.
    wait_until("turning before can-driver is killed", || {
        pump(&mut last_odom, &mut last_status);
        moving(&last_odom)
    });
    let killed_ns = monotonic_ns();
    driver.kill();
    wait_until(
        "both drives quick-stopped by themselves and at rest",
        || {
            std::thread::sleep(Duration::from_millis(10));
            [1, 2].iter().all(|&n| {
                drives.first(n, "QuickStopActive", killed_ns).is_some()
                    && drives.first(n, "rest", killed_ns).is_some()
            })
        },
    );
    check_master_lost(&monitor, &drives, killed_ns);
    // A new can-driver configures them again and the vehicle drives.
    let respawned_ns = monotonic_ns();
    driver = spawn_driver();
    // Fresh odometry only: the subscriber still holds the killed can-driver's last samples,
    // at speed (a HIL run took one for the new driver's and sent SIGTERM 30 ms after its
    // start, before it had configured the drives).
    last_odom = WheelOdometry::default();
    wait_until("turning again with the new can-driver", || {
        pump(&mut last_odom, &mut last_status);
        last_odom.header.origin_ns > respawned_ns && moving(&last_odom)
    });

    // SIGTERM at speed: target 0 first, the wheels at rest, then shutdown (0x0006).
    let term_ns = monotonic_ns();
    // Commands at 2 rad/s go on until can-driver has gone: the wheels are at speed until
    // can-driver itself stops them (on a loaded machine the signal may be seen late; the
    // command timeout must not do the stop's work).
    let code = driver.sigterm_and_wait_while(WATCHDOG, || {
        command(2.0);
        std::thread::sleep(Duration::from_millis(10));
    });
    assert!(code.success(), "{code}");
    std::thread::sleep(Duration::from_millis(100));
    check_controlled_stop(&monitor, &drives, term_ns);
    drop(monitor);
    drop(drives);
    drop((odom, status, commands, ipc));
    // The drives' processes were killed on purpose: what they left is the next Bus::open's
    // to clean; only the domain's node counter is removed here.
    shm::remove_counter(&domain);
}

/// The position check rejects frozen positions (a drive that echoes the velocity but whose
/// encoder does not move) and passes real motion (the check of the check).
#[test]
fn the_position_check_rejects_frozen_positions() {
    let at = |t_s: f64, pos: f64| {
        let mut o = WheelOdometry::default();
        o.header.origin_ns = (t_s * 1e9) as u64;
        for w in &mut o.wheels {
            w.velocity_rad_s = 2.0;
            w.position_rad = pos;
        }
        o
    };
    check_positions_advance(&at(1.0, 5.0), &at(1.5, 6.0));
    let frozen = std::panic::catch_unwind(|| check_positions_advance(&at(1.0, 5.0), &at(1.5, 5.0)));
    assert!(frozen.is_err(), "frozen positions passed");
    let half = std::panic::catch_unwind(|| check_positions_advance(&at(1.0, 5.0), &at(1.5, 5.5)));
    assert!(half.is_err(), "half the motion passed");
}

/// Each wheel turned by its velocity x the time between the two samples (within 10 %).
fn check_positions_advance(from: &WheelOdometry, to: &WheelOdometry) {
    let dt = (to.header.origin_ns - from.header.origin_ns) as f64 / 1e9;
    for (a, b) in from.wheels.iter().zip(&to.wheels) {
        let turned = b.position_rad - a.position_rad;
        let expected = 0.5 * (a.velocity_rad_s + b.velocity_rad_s) * dt;
        assert!(
            (turned - expected).abs() <= 0.1 * expected.abs() && expected.abs() > 0.5,
            "position advanced {turned:.3} rad in {dt:.3} s at {:.3} rad/s: the positions do \
             not follow the velocity",
            b.velocity_rad_s
        );
    }
}

/// Node 2 muted at `muted_ns`: from its last heartbeat, both drives got target 0 within
/// 3 heartbeat periods + one cycle (+ the monitor's own latency), and then node 2 quick
/// stop in every RPDO; its wheel came to rest.
fn check_heartbeat_loss(monitor: &Monitor, drives: &Drives, muted_ns: u64) {
    let frames = monitor.since(muted_ns.saturating_sub(200_000_000));
    let last_hb = frames
        .iter()
        .filter(|(_, f)| f.id() == 0x702)
        .map(|(t, _)| *t)
        .next_back()
        .expect("a heartbeat of node 2 before the mute");
    let first_zero = |node: u16| {
        frames
            .iter()
            .filter(|(t, _)| *t > last_hb)
            .find(|(_, f)| rpdo(f, node).is_some_and(|(_, v)| v == 0))
            .map(|(t, _)| *t)
            .unwrap_or_else(|| panic!("node {node} never got target 0 after the loss"))
    };
    let (z1, z2) = (first_zero(1), first_zero(2));
    let qs = frames
        .iter()
        .filter(|(t, _)| *t >= z2)
        .find(|(_, f)| rpdo(f, 2).is_some_and(|(cw, v)| cw == 0x0002 && v == 0))
        .map(|(t, _)| *t)
        .expect("node 2 never got quick stop (0x0002)");
    let rest = drives.first(2, "rest", last_hb).expect("node 2 at rest");
    println!(
        "figure: heartbeat loss: node 2's last heartbeat -> target 0 to node 1 {:.1} ms, to \
         node 2 {:.1} ms, quick stop to node 2 {:.1} ms, node 2's wheel at rest {:.1} ms \
         (3 heartbeat periods + one cycle = 310 ms)",
        ms(z1 - last_hb),
        ms(z2 - last_hb),
        ms(qs - last_hb),
        ms(rest.saturating_sub(last_hb))
    );
    // The protocol's bound (3 x 100 ms + a 10 ms cycle), with 100 ms for this machine's
    // scheduling of three processes (the bound is the driver's logic, not a speed test).
    for (node, z) in [(1, z1), (2, z2)] {
        assert!(
            z - last_hb <= 410_000_000,
            "node {node}: target 0 only {:.1} ms after the last heartbeat",
            ms(z - last_hb)
        );
    }
    // After the first zero, node 2 never gets a non-zero target or a word other than
    // 0x000F / 0x0002 while it is silent (until it is heard again).
    let heard_again = frames
        .iter()
        .filter(|(t, f)| *t > z2 && f.id() == 0x702)
        .map(|(t, _)| *t)
        .next()
        .unwrap_or(u64::MAX);
    for (t, f) in &frames {
        if *t >= z2
            && *t < heard_again
            && let Some((cw, v)) = rpdo(f, 2)
        {
            assert!(
                v == 0 && (cw == 0x0002 || cw == 0x000F),
                "node 2 got {cw:#06x} / {v} while lost"
            );
        }
    }
}

/// can-driver killed at `killed_ns`: the drives' watch of the master fired: EMCY 0x8130
/// (consumer heartbeat) or 0x8250 (RPDO deadline) from both, quick stop, at rest.
fn check_master_lost(monitor: &Monitor, drives: &Drives, killed_ns: u64) {
    let frames = monitor.since(killed_ns.saturating_sub(500_000_000));
    let last_hb = frames
        .iter()
        .filter(|(t, f)| *t <= killed_ns + 50_000_000 && f.id() == 0x77F)
        .map(|(t, _)| *t)
        .next_back()
        .expect("the master's heartbeat (0x77F) before the kill");
    for node in [1u16, 2] {
        // Whichever watch fires first: the consumer heartbeat (EMCY 0x8130, 300 ms after the
        // master's last heartbeat) or the RPDO deadline (EMCY 0x8250, 250 ms after its last
        // RPDO, which came up to a cycle before the kill).
        let (emcy, code) = frames
            .iter()
            .filter(|(t, f)| *t > last_hb && f.id() == 0x080 + node && f.len() == 8)
            .map(|(t, f)| (*t, u16::from_le_bytes([f.data()[0], f.data()[1]])))
            .find(|(_, code)| *code == 0x8130 || *code == 0x8250)
            .unwrap_or_else(|| {
                panic!("no EMCY 0x8130 / 0x8250 from node {node} after the master died")
            });
        let qs = drives
            .first(node as u8, "QuickStopActive", killed_ns)
            .unwrap();
        let rest = drives.first(node as u8, "rest", killed_ns).unwrap();
        println!(
            "figure: can-driver SIGKILLed: node {node}: master's last heartbeat -> EMCY \
             0x{code:04X} {:.1} ms, quick stop {:.1} ms, wheel at rest {:.1} ms (consumer \
             heartbeat 300 ms, RPDO deadline 250 ms)",
            ms(emcy - last_hb),
            ms(qs.saturating_sub(last_hb)),
            ms(rest.saturating_sub(last_hb))
        );
    }
}

/// SIGTERM at `term_ns`: after it, each drive got target 0 (0x000F or 0x0002) before any
/// power-off word; the first power-off word is shutdown (0x0006) and went out only after
/// the drive's wheel was at rest; never 0x0000.
fn check_controlled_stop(monitor: &Monitor, drives: &Drives, term_ns: u64) {
    let frames = monitor.since(term_ns);
    for node in [1u16, 2] {
        let r: Vec<(u64, u16, i32)> = frames
            .iter()
            .filter_map(|(t, f)| rpdo(f, node).map(|(cw, v)| (*t, cw, v)))
            .collect();
        let zero = r
            .iter()
            .position(|x| x.2 == 0)
            .unwrap_or_else(|| panic!("node {node}: no target 0 after SIGTERM: {r:?}"));
        assert!(
            r[..zero].iter().all(|x| !powers_off(x.1)),
            "node {node}: {r:?}"
        );
        let off = r
            .iter()
            .position(|x| powers_off(x.1))
            .unwrap_or_else(|| panic!("node {node}: no shutdown after SIGTERM: {r:?}"));
        assert!(off > zero, "node {node}: power off before target 0: {r:?}");
        assert_eq!(
            r[off].1, 0x0006,
            "node {node}: the power stage goes off with shutdown: {r:?}"
        );
        assert!(
            r.iter().all(|x| x.1 != 0x0000),
            "node {node}: disable voltage sent: {r:?}"
        );
        let rest = drives
            .first(node as u8, "rest", term_ns)
            .unwrap_or_else(|| panic!("node {node}: wheel never at rest after SIGTERM"));
        assert!(
            rest <= r[off].0,
            "node {node}: shutdown at {:.1} ms, wheel at rest only at {:.1} ms",
            ms(r[off].0 - term_ns),
            ms(rest.saturating_sub(term_ns))
        );
        println!(
            "figure: SIGTERM at 2 rad/s: node {node}: target 0 after {:.1} ms, wheel at rest \
             after {:.1} ms, shutdown 0x0006 after {:.1} ms",
            ms(r[zero].0 - term_ns),
            ms(rest.saturating_sub(term_ns)),
            ms(r[off].0 - term_ns)
        );
    }
}

/// Trials of the protective stop's latency.
const FIELD_TRIALS: usize = 60;

/// The protective field in the running process (issue 15): LaserScans published on the bus
/// as laser-driver does, while the wheels are commanded at 2 rad/s. A scan with an echo
/// 0.05 m ahead of the vehicle's front stops both drives: target 0 in their RPDOs, taken
/// from the bus by a third participant. Repeated [`FIELD_TRIALS`] times (the stop released
/// by clear scans in between); prints the time from the scan's origin stamp (taken just
/// before it was published) to the zero targets on the bus, p50 / p99: a figure, not a
/// bound.
#[test]
fn a_scan_with_a_beam_in_the_protective_field_zeroes_the_targets_on_the_bus() {
    use agv_ipc_types::{FieldReason, FieldState, LaserScan, SafetyField};
    let domain = format!("tfld{}", std::process::id());
    let bus_name = "user:field";
    let dir = std::env::temp_dir().join(format!("agv-can-test-field-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mute = dir.join("mute-never");
    let cfg = dir.join("vehicle.toml");
    // The default field, released after 0.1 s of clear scans so the trials go quickly.
    std::fs::write(
        &cfg,
        format!(
            "schema_version = 1\n[safety]\nrelease_s = 0.1\n[devices.can]\ninterface = \
             \"{bus_name}\"\nheartbeat_period_s = 0.1\n"
        ),
    )
    .unwrap();
    let ipc = Bus::open_in("can-field-test", Some(&domain)).unwrap();
    let odom = ipc.subscriber::<WheelOdometry>().unwrap();
    let fields = ipc.subscriber::<SafetyField>().unwrap();
    let commands = ipc.publisher::<WheelCommand>().unwrap();
    let scans = ipc.publisher::<LaserScan>().unwrap();
    let monitor = Monitor::start(bus_name, &domain);
    let drives = spawn_drives(&domain, bus_name, &mute);
    let driver = Proc::spawn(
        "can-driver",
        Command::new(env!("CARGO_BIN_EXE_can-driver"))
            .args(["--config", cfg.to_str().unwrap()])
            .env(DOMAIN_ENV, &domain),
    );
    // An LMS151 scan (541 beams over 270 deg): no echo, or one 0.2 m straight ahead of the
    // scanner (0.35 m ahead of the axle): 0.05 m ahead of the 1 m body's front.
    let scan = |blocked: bool| {
        let mut s = LaserScan {
            start_angle_rad: -135f64.to_radians(),
            angle_step_rad: 0.5f64.to_radians(),
            range_min_m: 0.05,
            range_max_m: 50.0,
            count: 541,
            ..LaserScan::default()
        };
        if blocked {
            s.ranges[270] = 0.2;
        }
        s.header.origin_ns = monotonic_ns();
        s
    };
    let mut next_scan = Instant::now();
    let mut last_field = SafetyField::default();
    let mut last_odom = WheelOdometry::default();
    // Commands every 10 ms, clear scans every 40 ms (25 Hz).
    let mut pump = |last_field: &mut SafetyField, last_odom: &mut WheelOdometry| {
        commands
            .publish(&WheelCommand {
                wheel_speed_rad_s: [2.0, 2.0],
                mode: CommandMode::Run.code(),
                ..WheelCommand::default()
            })
            .unwrap();
        if Instant::now() >= next_scan {
            next_scan += Duration::from_millis(40);
            scans.publish(&scan(false)).unwrap();
        }
        std::thread::sleep(Duration::from_millis(10));
        while let Some(f) = fields.try_recv().unwrap() {
            *last_field = *f;
        }
        while let Some(o) = odom.try_recv().unwrap() {
            *last_odom = *o;
        }
    };
    wait_until("both wheels turning with the field clear", || {
        pump(&mut last_field, &mut last_odom);
        last_field.state() == Some(FieldState::Clear)
            && last_odom
                .wheels
                .iter()
                .all(|w| w.fault == 0 && w.velocity_rad_s > 1.0)
    });
    let zero_after = |node: u16, from: u64| {
        monitor
            .since(from)
            .into_iter()
            .find(|(_, f)| rpdo(f, node).is_some_and(|(_, v)| v == 0))
            .map(|(t, _)| t)
    };
    let moving_after = |node: u16, from: u64| {
        monitor
            .since(from)
            .into_iter()
            .any(|(_, f)| rpdo(&f, node).is_some_and(|(_, v)| v != 0))
    };
    let mut to_bus_us = Vec::with_capacity(FIELD_TRIALS);
    let mut to_state_us = Vec::with_capacity(FIELD_TRIALS);
    for trial in 0..FIELD_TRIALS {
        // Commanded and sent non-zero targets (released from the last trial's stop).
        let ready_from = monotonic_ns();
        wait_until("non-zero targets to both drives", || {
            pump(&mut last_field, &mut last_odom);
            last_field.state() == Some(FieldState::Clear)
                && moving_after(1, ready_from)
                && moving_after(2, ready_from)
        });
        let blocked = scan(true);
        let t0 = blocked.header.origin_ns;
        scans.publish(&blocked).unwrap();
        let mut zeroed = [None; 2];
        let mut state = None;
        wait_until("target 0 to both drives and the stop published", || {
            std::thread::sleep(Duration::from_millis(1));
            for (k, node) in [1u16, 2].into_iter().enumerate() {
                if zeroed[k].is_none() {
                    zeroed[k] = zero_after(node, t0);
                }
            }
            while let Some(f) = fields.try_recv().unwrap() {
                last_field = *f;
                if f.header.origin_ns == t0 && f.state() == Some(FieldState::ProtectiveStop) {
                    state = Some(*f);
                }
            }
            zeroed.iter().all(Option::is_some) && state.is_some()
        });
        let f = state.unwrap();
        assert_eq!(
            f.reason(),
            Some(FieldReason::BeamInProtectiveField),
            "{f:?}"
        );
        assert_eq!(f.closest_beam, 270, "{f:?}");
        assert_eq!(f.protective_stops as usize, trial + 1, "{f:?}");
        let at_bus = zeroed.iter().flatten().copied().max().unwrap();
        to_bus_us.push(at_bus.saturating_sub(t0) as f64 / 1e3);
        to_state_us.push(f.header.stamp_ns.saturating_sub(t0) as f64 / 1e3);
    }
    let pct = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * p).round() as usize]
    };
    println!(
        "figure: protective stop, scan published -> target 0 to both drives on the bus \
         (user-space bus, can-driver blocking): p50 {:.0} us, p99 {:.0} us, max {:.0} us over \
         {FIELD_TRIALS} trials; scan -> SafetyField published (after the RPDOs): p50 {:.0} \
         us, p99 {:.0} us",
        pct(&mut to_bus_us, 0.5),
        pct(&mut to_bus_us, 0.99),
        pct(&mut to_bus_us, 1.0),
        pct(&mut to_state_us, 0.5),
        pct(&mut to_state_us, 0.99),
    );
    drop(driver);
    drop(monitor);
    drop(drives);
    drop((odom, fields, commands, scans, ipc));
    shm::remove_counter(&domain);
}
