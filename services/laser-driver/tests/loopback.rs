//! The laser-driver process against the emulated LMS151 on a loopback TCP port: the start-up
//! sequence, the stream, garbage and a corrupt telegram mid-stream, the scanner going away
//! and coming back. Every wait has a watchdog.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use agv_cola::{Deframer, Dialect, Telegram};
use agv_devices::lms151::{Lms151, Lms151Config};
use agv_ipc::{Bus, DOMAIN_ENV};
use agv_ipc_types::LaserScan;
use agv_testkit::{Proc, shm};

const WATCHDOG: Duration = Duration::from_secs(60);

/// Serves one client connection as an LMS151 until `stop` is set or the client leaves.
/// Beam `i` measures `base + (i % 100) * 0.01` m, so each session's scans are told apart by
/// their content. With `corrupt`, the 5th scan is preceded by garbage and sent with a broken
/// checksum.
fn serve(listener: &TcpListener, dialect: Dialect, stop: &AtomicBool, corrupt: bool, base: f32) {
    listener.set_nonblocking(true).unwrap();
    let deadline = Instant::now() + WATCHDOG;
    let mut stream: TcpStream = loop {
        match listener.accept() {
            Ok((s, _)) => break s,
            Err(_) if Instant::now() < deadline && !stop.load(Ordering::Relaxed) => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(_) => return,
        }
    };
    stream.set_nonblocking(false).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_millis(5)))
        .unwrap();
    let clock = Instant::now();
    let mut dev = Lms151::new(Lms151Config::default());
    let mut deframer = Deframer::new(dialect, agv_cola::DEFAULT_MAX_TELEGRAM);
    let mut buf = [0u8; 4096];
    let mut out = Vec::new();
    let mut next_scan = 0.0;
    let mut scans = 0u32;
    while !stop.load(Ordering::Relaxed) && Instant::now() < deadline {
        match stream.read(&mut buf) {
            Ok(0) => return,
            Ok(n) => deframer.push(&buf[..n]),
            Err(_) => {}
        }
        let t = clock.elapsed().as_secs_f64();
        while let Some(Ok(payload)) = deframer.next_telegram() {
            let request =
                Telegram::parse(dialect, payload).expect("the driver sends valid telegrams");
            let reply = dev.handle(t, &request);
            out.clear();
            Lms151::frame(dialect, &reply, &mut out);
            if stream.write_all(&out).is_err() {
                return;
            }
        }
        if dev.streaming(t) && t >= next_scan {
            next_scan = t + 0.04;
            let n = dev.beams();
            let ranges: Vec<f32> = (0..n).map(|i| base + (i % 100) as f32 * 0.01).collect();
            let scan = dev.scan(t, &ranges, &vec![50; n]);
            out.clear();
            Lms151::frame(dialect, &scan, &mut out);
            if corrupt && scans == 4 {
                let mut bad = b"garbage\x02\x02 noise".to_vec();
                let mut broken = out.clone();
                if let Some(last) = broken.last_mut() {
                    *last ^= 0x55; // CoLa-B: checksum; CoLa-A: the ETX becomes garbage
                }
                bad.extend(broken);
                if stream.write_all(&bad).is_err() {
                    return;
                }
            }
            if stream.write_all(&out).is_err() {
                return;
            }
            scans += 1;
        }
    }
}

fn config(port: u16, dialect: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("agv-laser-test-{}-{dialect}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("vehicle.toml");
    std::fs::write(
        &path,
        format!(
            "schema_version = 1\n[devices.laser]\naddress = \"127.0.0.1:{port}\"\ndialect = \"{dialect}\"\nreconnect_min_s = 0.1\nreconnect_max_s = 0.4\n"
        ),
    )
    .unwrap();
    path
}

/// Beam 1's range in a scan of the session served with `base` (see [`serve`]).
fn beam1(base: f32) -> f32 {
    base + 0.01
}

/// The first `n` scans of the session served with `base` (scanner counter, beam 1, beam
/// count), within the watchdog, and the subscriber's lost count when the first of them
/// arrived. Scans of the earlier session served with `skip` (still in flight) are passed
/// over; a scan of neither fails the test.
fn receive(
    sub: &agv_ipc::Subscriber<LaserScan>,
    n: usize,
    base: f32,
    skip: Option<f32>,
) -> (Vec<(u32, f32, u32)>, u64) {
    let deadline = Instant::now() + WATCHDOG;
    let mut got = Vec::new();
    let mut lost_at_first = 0;
    while got.len() < n {
        assert!(
            Instant::now() < deadline,
            "only {} scans of the session with base {base} m arrived",
            got.len()
        );
        let Some(s) = sub.recv_timeout(Duration::from_millis(100)).unwrap() else {
            continue;
        };
        let of = |b: f32| (s.ranges[1] - beam1(b)).abs() < 1e-6;
        if skip.is_some_and(of) {
            continue;
        }
        assert!(
            of(base),
            "beam 1 reads {} m, want {} m",
            s.ranges[1],
            beam1(base)
        );
        if got.is_empty() {
            lost_at_first = sub.lost();
        }
        got.push((s.scan_counter, s.ranges[1], s.count));
    }
    (got, lost_at_first)
}

fn run(dialect: Dialect, name: &str) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let domain = format!("tl{name}{}", std::process::id());
    let bus = Bus::open_in("laser-test", Some(&domain)).unwrap();
    let scans = bus.subscriber::<LaserScan>().unwrap();
    let mut driver = Proc::spawn(
        "laser-driver",
        Command::new(env!("CARGO_BIN_EXE_laser-driver"))
            .args(["--config", config(port, name).to_str().unwrap()])
            .env(DOMAIN_ENV, &domain),
    );

    // First scanner session, with garbage and a corrupt telegram in the stream.
    let stop = Arc::new(AtomicBool::new(false));
    let server = {
        let (stop, listener) = (stop.clone(), listener.try_clone().unwrap());
        std::thread::spawn(move || serve(&listener, dialect, &stop, true, 1.0))
    };
    let (first, _) = receive(&scans, 12, 1.0, None);
    assert!(first.iter().all(|&(_, _, n)| n == 541), "{first:?}");
    assert!(
        first.windows(2).all(|w| w[1].0 > w[0].0),
        "scan counters increase: {first:?}"
    );
    // The corrupt 5th scan was dropped, the stream resynchronised.
    assert!(first.iter().any(|s| s.0 > 5));

    // The scanner goes away (connection and port), then comes back on the same port; its
    // scans read differently, so the first session's still in flight are skipped, whenever
    // they arrive.
    stop.store(true, Ordering::Relaxed);
    server.join().unwrap();
    drop(listener);
    let lost_before = scans.lost();
    let listener = TcpListener::bind(("127.0.0.1", port)).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let server = {
        let stop = stop.clone();
        std::thread::spawn(move || serve(&listener, dialect, &stop, false, 2.0))
    };
    let (second, lost_at_first) = receive(&scans, 10, 2.0, Some(1.0));
    // A new session of the device: its counters start again. Scans the test's queue
    // overwrote before the first one arrived (a loaded machine) are counted as lost, and
    // excused: without them the first scan is one of the first five of the session.
    let overwritten = lost_at_first - lost_before;
    assert!(
        u64::from(second[0].0) < 5 + overwritten,
        "{second:?} ({overwritten} lost)"
    );
    assert!(
        second.windows(2).all(|w| w[1].0 > w[0].0),
        "scan counters increase: {second:?}"
    );
    stop.store(true, Ordering::Relaxed);
    server.join().unwrap();

    // A clean stop on SIGTERM.
    let status = driver.sigterm_and_wait(WATCHDOG);
    assert!(status.success(), "{status}");
    drop((scans, bus));
    shm::assert_clean(&domain);
}

#[test]
fn cola_b_stream_survives_corruption_and_a_scanner_restart() {
    run(Dialect::ColaB, "cola-b");
}

#[test]
fn cola_a_stream_survives_corruption_and_a_scanner_restart() {
    run(Dialect::ColaA, "cola-a");
}

#[test]
fn a_bad_configuration_exits_2_with_one_line() {
    let dir = std::env::temp_dir().join(format!("agv-laser-badcfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(
        &path,
        "schema_version = 1\n[devices.laser]\ndialect = \"cola-c\"\n",
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_laser-driver"))
        .args(["--config", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("bad.toml:3: devices.laser.dialect"), "{err}");
}
