//! The nav200-reader process against the emulated NAV200 on a pseudo-terminal pair: the test
//! holds the master side and runs the device in a thread; the process opens the slave side
//! through the path in its configuration, as it would open `/dev/ttyUSB0`.
//!
//! - `*_stream_survives_faults_no_position_and_silence`: positions in SI units in each byte
//!   order; a garbage burst in front of a reply whose BCC is corrupted (counted, the next
//!   replies parse); "no position" error replies (`valid = 0`, the error class); the device
//!   stopping to answer on the same pty for a while and answering again (timeouts counted,
//!   positioning mode re-entered); SIGTERM exits 0.
//! - `recovers_when_the_port_vanishes_and_comes_back`: the configured port is a symlink to the
//!   pty's slave. The test points it at a missing path and closes the pty (the process's read
//!   then fails with a hang-up, as when a USB adapter is unplugged), waits for the process to
//!   report the port failed and that it cannot open the missing path, then makes a *new* pty
//!   pair and points the symlink at its slave: the process re-opens the path and a device
//!   that has just powered up (standby) is put in positioning mode and polled again. This is
//!   the real close / back-off / re-open path, not just a silent line.
//!
//! - `a_slow_answer_is_stamped_before_its_reception`: a device that answers 0.1 s after each
//!   request, with `measurement_age_s` 0.02: each pose's `origin_ns` is the middle of the
//!   exchange less the age, so at least 0.05 + 0.02 s before the reply was read (and
//!   published, `stamp_ns`); stamped at the reception it would be microseconds before.
//!
//! Every wait has a watchdog; nothing asserts how long anything took.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use agv_devices::nav200::{Fix, NO_POSITION, Nav200Device, Nav200Stats};
use agv_ipc::{Bus, DOMAIN_ENV, Subscriber};
use agv_ipc_types::NavPose;
use agv_nav200::ByteOrder;
use agv_testkit::{Lines, Proc, recv_until, shm, strip_ansi};
use core::f64::consts::PI;
use serialport::{SerialPort, TTYPort};

const WATCHDOG: Duration = Duration::from_secs(60);

/// Held while a pty pair is made and while a process is spawned. `TTYPort::pair` opens both
/// sides without close-on-exec, so a process spawned meanwhile (by a test running in
/// parallel) would inherit them and keep the master open after the test closed it: the
/// slave would then never see the hang-up this file tests.
static SPAWN: Mutex<()> = Mutex::new(());

/// A pty pair whose descriptors are close-on-exec: (master, slave).
fn pty_pair() -> (TTYPort, TTYPort) {
    let _guard = SPAWN.lock().unwrap_or_else(|e| e.into_inner());
    let (master, slave) = TTYPort::pair().unwrap();
    // `try_clone_native` duplicates with F_DUPFD_CLOEXEC; the originals close on drop.
    (
        master.try_clone_native().unwrap(),
        slave.try_clone_native().unwrap(),
    )
}

/// What the test tells the emulated device's thread.
#[derive(Debug, Clone, Default)]
struct Control {
    /// The pose the device reports (`None`: no position).
    pose: Option<Fix>,
    /// When false, requests are read and dropped: a device that went silent.
    silent: bool,
    /// Replies still to corrupt: a garbage burst in front, a flipped BCC.
    corrupt: u32,
    /// How long the device waits after a request before it answers.
    delay: Duration,
    /// Ends the thread (and closes the master side).
    stop: bool,
}

struct Peer {
    control: Arc<Mutex<Control>>,
    thread: Option<JoinHandle<Nav200Stats>>,
}

impl Peer {
    /// Runs a freshly powered-up device on `master`.
    fn spawn(mut master: TTYPort, order: ByteOrder, pose: Option<Fix>) -> Peer {
        let control = Arc::new(Mutex::new(Control {
            pose,
            ..Control::default()
        }));
        let c = control.clone();
        let thread = std::thread::spawn(move || {
            master.set_timeout(Duration::from_millis(5)).unwrap();
            let mut dev = Nav200Device::new(order);
            let mut buf = [0u8; 256];
            let mut out = Vec::new();
            let deadline = Instant::now() + 3 * WATCHDOG;
            while Instant::now() < deadline {
                let ctl = c.lock().unwrap().clone();
                if ctl.stop {
                    break;
                }
                dev.set_pose(ctl.pose);
                let n = match master.read(&mut buf) {
                    Ok(n) => n,
                    Err(e) if e.kind() == std::io::ErrorKind::TimedOut => continue,
                    Err(_) => {
                        // No slave open at the moment (EIO on the master): wait.
                        std::thread::sleep(Duration::from_millis(5));
                        continue;
                    }
                };
                out.clear();
                if dev.push(&buf[..n], &mut out) == 0 || ctl.silent {
                    continue;
                }
                std::thread::sleep(ctl.delay);
                if ctl.corrupt > 0 {
                    c.lock().unwrap().corrupt -= 1;
                    // Line noise with a false frame start (STX, length 9, "PE") in front,
                    // then the reply with its BCC broken.
                    let mut bad = b"\x00\xFFgarbage\x02\x03\x02\x09PE".to_vec();
                    if let Some(last) = out.last_mut() {
                        *last ^= 0x5A;
                    }
                    bad.extend_from_slice(&out);
                    out = bad;
                }
                if master.write_all(&out).is_err() {
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
            dev.stats()
        });
        Peer {
            control,
            thread: Some(thread),
        }
    }

    fn set(&self, f: impl FnOnce(&mut Control)) {
        f(&mut self.control.lock().unwrap());
    }

    /// Stops the device (its master side is closed) and returns its totals.
    fn stop(mut self) -> Nav200Stats {
        self.set(|c| c.stop = true);
        self.thread.take().unwrap().join().unwrap()
    }
}

/// The process, with its log lines collected (ANSI colours removed).
struct Reader {
    proc: Proc,
    log: Lines,
}

impl Reader {
    fn spawn(config: &Path, domain: &str) -> Reader {
        let guard = SPAWN.lock().unwrap_or_else(|e| e.into_inner());
        let mut proc = Proc::spawn(
            "nav200-reader",
            Command::new(env!("CARGO_BIN_EXE_nav200-reader"))
                .args(["--config", config.to_str().unwrap()])
                .env(DOMAIN_ENV, domain)
                .stderr(Stdio::piped()),
        );
        drop(guard);
        let log = Lines::read_mapped("nav200-reader's log", proc.take_stderr(), |line| {
            let line = strip_ansi(&line);
            eprintln!("[nav200-reader] {line}");
            Some(line)
        });
        Reader { proc, log }
    }

    fn lines_with(&self, text: &str) -> Vec<String> {
        self.log.with(text)
    }

    fn wait_for_log(&self, text: &str) -> String {
        self.log.wait_for(text, WATCHDOG)
    }

    /// SIGTERM, then the exit status and the final log line with the counters.
    fn terminate(mut self) -> (std::process::ExitStatus, String) {
        let status = self.proc.sigterm_and_wait(WATCHDOG);
        self.log.join(WATCHDOG);
        let last = self.wait_for_log("nav200-reader stopped");
        (status, last)
    }
}

/// The value of `key=N` in a log line.
fn counter(line: &str, key: &str) -> u64 {
    let prefix = format!("{key}=");
    line.split_whitespace()
        .flat_map(|t| t.split_once("counters=").map_or(t, |(_, r)| r).split(','))
        .find_map(|t| t.strip_prefix(&prefix))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no {key} in {line:?}"))
}

/// Removes a test's directory and shared-memory files however the test ends (a failed
/// assertion included); the passing path checks them first with [`shm::assert_clean`].
struct Scratch {
    dir: PathBuf,
    domain: String,
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
        shm::remove_all(&self.domain);
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("agv-nav200-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write_config(dir: &Path, port: &Path, order: &str) -> PathBuf {
    write_config_with(dir, port, order, "")
}

/// [`write_config`] with more `[devices.nav200]` lines.
fn write_config_with(dir: &Path, port: &Path, order: &str, more: &str) -> PathBuf {
    let path = dir.join("vehicle.toml");
    std::fs::write(
        &path,
        format!(
            "schema_version = 1\n[devices.nav200]\nport = \"{}\"\nbyte_order = \"{order}\"\n\
             poll_period_s = 0.05\nreply_timeout_s = 0.3\n{more}",
            port.display()
        ),
    )
    .unwrap();
    path
}

/// Waits for a sample that satisfies `want`; returns it.
fn wait_for(sub: &Subscriber<NavPose>, what: &str, want: impl Fn(&NavPose) -> bool) -> NavPose {
    recv_until(sub, &format!("a sample with {what}"), WATCHDOG, want)
}

/// Takes `n` samples in a row; all must satisfy `want`.
fn expect_run(sub: &Subscriber<NavPose>, n: usize, what: &str, want: impl Fn(&NavPose) -> bool) {
    let deadline = Instant::now() + WATCHDOG;
    let mut got = 0;
    while got < n {
        assert!(Instant::now() < deadline, "only {got} samples arrived");
        if let Some(s) = sub.recv_timeout(Duration::from_millis(100)).unwrap() {
            assert!(want(&s), "expected {what}, got {:?}", *s);
            got += 1;
        }
    }
}

fn drain(sub: &Subscriber<NavPose>) {
    while sub.try_recv().unwrap().is_some() {}
}

const POSE: Fix = (12.345, -2.0, -PI / 2.0, 90, 6);

fn is_pose(s: &NavPose) -> bool {
    s.valid == 1
        && s.error_class == 0
        && (s.x, s.y, s.theta) == (12.345, -2.0, -PI / 2.0)
        && (s.quality, s.reflectors) == (90, 6)
}

fn stream_scenario(order: ByteOrder, name: &str) {
    let dir = temp_dir(name);
    let (master, slave) = pty_pair();
    let slave_path = PathBuf::from(slave.name().unwrap());
    let config = write_config(&dir, &slave_path, name);
    let domain = format!("tn{name}{}", std::process::id());
    let _scratch = Scratch {
        dir: dir.clone(),
        domain: domain.clone(),
    };
    let bus = Bus::open_in("nav200-test", Some(&domain)).unwrap();
    let sub = bus.subscriber::<NavPose>().unwrap();
    let peer = Peer::spawn(master, order, Some(POSE));
    let reader = Reader::spawn(&config, &domain);

    // Positions, converted to SI from the configured byte order.
    let first = wait_for(&sub, "the pose", is_pose);
    assert!(first.header.origin_ns > 0 && first.header.stamp_ns >= first.header.origin_ns);
    expect_run(&sub, 5, "the pose", is_pose);

    // A garbage burst and a corrupted BCC: that request times out (valid 0, class 0), the
    // next replies parse.
    peer.set(|c| c.corrupt = 1);
    wait_for(&sub, "a timeout sample", |s| {
        s.valid == 0 && s.error_class == 0
    });
    wait_for(&sub, "the pose again", is_pose);
    expect_run(&sub, 5, "the pose", is_pose);

    // No position: the device's error reply, published as valid 0 with its class.
    peer.set(|c| c.pose = None);
    wait_for(&sub, "no position", |s| {
        s.valid == 0 && s.error_class == NO_POSITION.0.raw()
    });
    expect_run(&sub, 3, "no position", |s| {
        s.valid == 0 && s.error_class == NO_POSITION.0.raw()
    });
    let other: Fix = (-3.5, 0.25, 3.0, 40, 3);
    peer.set(|c| c.pose = Some(other));
    wait_for(&sub, "the new pose", |s| {
        s.valid == 1 && (s.x, s.y, s.quality, s.reflectors) == (-3.5, 0.25, 40, 3)
    });

    // The device stops answering for a while, then answers again on the same pty. Each
    // unanswered position request is published as valid 0, class 0; after three the reader
    // asks for positioning mode again (those requests publish nothing).
    peer.set(|c| c.silent = true);
    wait_for(&sub, "a timeout sample", |s| {
        s.valid == 0 && s.error_class == 0
    });
    expect_run(&sub, 2, "timeout samples", |s| {
        s.valid == 0 && s.error_class == 0
    });
    peer.set(|c| c.silent = false);
    let back = wait_for(&sub, "a pose after the silence", |s| s.valid == 1);
    assert_eq!((back.x, back.y), (-3.5, 0.25));
    // 3.0 rad on the wire: round(3.0 / pi * 32768) = 31291 units.
    assert!(
        (back.theta - 31291.0 / 32768.0 * PI).abs() < 1e-12,
        "{}",
        back.theta
    );
    reader.wait_for_log("NAV200 answering again");

    let (status, last) = reader.terminate();
    assert!(status.success(), "{status}");
    let stats = peer.stop();
    assert!(
        stats.positioning_entries >= 2,
        "positioning mode re-entered after the silence: {stats:?}"
    );
    assert!(counter(&last, "bcc_errors") >= 1, "{last}");
    assert!(counter(&last, "header_errors") >= 1, "{last}");
    assert!(counter(&last, "discarded_bytes") >= 9, "{last}");
    assert!(counter(&last, "timeouts") >= 4, "{last}");
    assert!(counter(&last, "device_errors") >= 4, "{last}");
    assert!(counter(&last, "positions") >= 12, "{last}");
    drop((sub, bus, slave));
    shm::assert_clean(&domain);
}

#[test]
fn a_slow_answer_is_stamped_before_its_reception() {
    let dir = temp_dir("slow");
    let (master, slave) = pty_pair();
    let slave_path = PathBuf::from(slave.name().unwrap());
    let config = write_config_with(&dir, &slave_path, "little", "measurement_age_s = 0.02\n");
    let domain = format!("tnslow{}", std::process::id());
    let _scratch = Scratch {
        dir: dir.clone(),
        domain: domain.clone(),
    };
    let bus = Bus::open_in("nav200-test", Some(&domain)).unwrap();
    let sub = bus.subscriber::<NavPose>().unwrap();
    let peer = Peer::spawn(master, ByteOrder::Little, Some(POSE));
    let delay = Duration::from_millis(100);
    peer.set(|c| c.delay = delay);
    let reader = Reader::spawn(&config, &domain);

    // The request was written at least `delay` before the reply was read, so the middle of
    // the exchange is at least delay / 2 before the read; the age is 0.02 s before that.
    // The publisher stamps `stamp_ns` after the read.
    let least = (delay.as_nanos() / 2) as u64 + 20_000_000;
    for k in 0..4 {
        let s = wait_for(&sub, "the pose", is_pose);
        let before = s.header.stamp_ns.saturating_sub(s.header.origin_ns);
        assert!(
            before >= least,
            "pose {k}: origin_ns {} ns before stamp_ns, want >= {least}",
            before
        );
    }

    let (status, _) = reader.terminate();
    assert!(status.success(), "{status}");
    peer.stop();
    drop((sub, bus, slave));
    shm::assert_clean(&domain);
}

#[test]
fn little_endian_stream_survives_faults_no_position_and_silence() {
    stream_scenario(ByteOrder::Little, "little");
}

#[test]
fn big_endian_stream_survives_faults_no_position_and_silence() {
    stream_scenario(ByteOrder::Big, "big");
}

/// Points `link` at `target`, atomically (a new link renamed over the old one).
fn point(link: &Path, target: &Path) {
    let tmp = link.with_extension("new");
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).unwrap();
    std::fs::rename(&tmp, link).unwrap();
}

#[test]
fn recovers_when_the_port_vanishes_and_comes_back() {
    let dir = temp_dir("vanish");
    let link = dir.join("ttyNAV200");
    let (master, slave) = pty_pair();
    point(&link, Path::new(slave.name().unwrap().as_str()));
    let config = write_config(&dir, &link, "little");
    let domain = format!("tnvanish{}", std::process::id());
    let _scratch = Scratch {
        dir: dir.clone(),
        domain: domain.clone(),
    };
    let bus = Bus::open_in("nav200-test", Some(&domain)).unwrap();
    let sub = bus.subscriber::<NavPose>().unwrap();
    let peer = Peer::spawn(master, ByteOrder::Little, Some(POSE));
    let reader = Reader::spawn(&config, &domain);
    wait_for(&sub, "the pose", is_pose);
    expect_run(&sub, 3, "the pose", is_pose);

    // The adapter is unplugged: the path goes, the pty closes under the open port.
    point(&link, &dir.join("absent"));
    let first = peer.stop();
    drop(slave);
    assert!(first.positions >= 4, "{first:?}");
    reader.wait_for_log("NAV200 serial port failed");
    let error = reader.wait_for_log("cannot open the NAV200 serial port");
    assert!(
        error.contains(link.to_str().unwrap()),
        "names the port: {error}"
    );
    assert!(error.contains("ERROR"), "{error}");
    // Let it retry a few times: still one error line, not one per attempt.
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(
        reader
            .lines_with("cannot open the NAV200 serial port")
            .len(),
        1
    );
    drain(&sub);

    // Plugged in again: a new pty (a new device node), the same configured path, a device
    // that has just powered up in standby.
    let (master, slave) = pty_pair();
    let peer = Peer::spawn(master, ByteOrder::Little, Some((7.0, 1.0, 0.0, 99, 8)));
    point(&link, Path::new(slave.name().unwrap().as_str()));
    let s = wait_for(&sub, "the pose from the new port", |s| s.valid == 1);
    assert_eq!(
        (s.x, s.y, s.theta, s.quality, s.reflectors),
        (7.0, 1.0, 0.0, 99, 8)
    );
    expect_run(&sub, 3, "the new pose", |s| s.valid == 1 && s.x == 7.0);
    assert!(reader.lines_with("serial port open").len() >= 2);

    let (status, last) = reader.terminate();
    assert!(status.success(), "{status}");
    let second = peer.stop();
    assert!(second.positioning_entries >= 1, "{second:?}");
    assert!(counter(&last, "mode_entries") >= 2, "{last}");
    drop((sub, bus, slave));
    shm::assert_clean(&domain);
}

#[test]
fn a_bad_configuration_exits_2_with_one_line() {
    let dir = temp_dir("badcfg");
    let path = dir.join("bad.toml");
    std::fs::write(
        &path,
        "schema_version = 1\n[devices.nav200]\nparity = \"mark\"\n",
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_nav200-reader"))
        .args(["--config", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("bad.toml:3: devices.nav200.parity"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_port_is_one_error_line_and_a_stop_still_exits_0() {
    let dir = temp_dir("missing");
    let config = write_config(&dir, &dir.join("ttyUSB9"), "little");
    let domain = format!("tnmissing{}", std::process::id());
    let _scratch = Scratch {
        dir: dir.clone(),
        domain: domain.clone(),
    };
    let reader = Reader::spawn(&config, &domain);
    let error = reader.wait_for_log("cannot open the NAV200 serial port");
    assert!(error.contains("ttyUSB9"), "{error}");
    let (status, last) = reader.terminate();
    assert!(status.success(), "{status}");
    assert_eq!(counter(&last, "requests"), 0, "{last}");
    shm::assert_clean(&domain);
}
