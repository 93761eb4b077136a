//! The log of a real can-driver process with stderr piped (not a terminal), as the launcher,
//! journald or a file see it: no ANSI escape in the text format, and with
//! `AGV_LOG_FORMAT=json` one JSON object per line whose stop line carries the transport's
//! counters as flat numbers. can-driver runs on a user-space bus in its own IPC domain with
//! no drives on it; it is stopped with SIGTERM once it has published odometry (it has sent
//! SYNC frames then, so its `tx_frames` is not 0).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use agv_ipc::{Bus, DOMAIN_ENV};
use agv_ipc_types::WheelOdometry;
use agv_testkit::Proc;

const WATCHDOG: Duration = Duration::from_secs(30);

/// Runs can-driver with `format` in `AGV_LOG_FORMAT` (none: unset) until it has published
/// odometry, stops it with SIGTERM and returns its whole stderr.
fn run_can_driver(tag: &str, format: Option<&str>) -> String {
    let domain = format!("tlog{tag}{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("agv-log-format-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("vehicle.toml");
    std::fs::write(
        &cfg,
        format!("schema_version = 1\n[devices.can]\ninterface = \"user:{domain}\"\n"),
    )
    .unwrap();
    let bus = Bus::open_in("log-format-test", Some(&domain)).unwrap();
    let odom = bus.subscriber::<WheelOdometry>().unwrap();

    let mut cmd = Command::new(env!("CARGO_BIN_EXE_can-driver"));
    cmd.args(["--config", cfg.to_str().unwrap()])
        .env(DOMAIN_ENV, &domain)
        .env("RUST_LOG", "info")
        // Colour must be off because stderr is a pipe, not because NO_COLOR says so.
        .env_remove("NO_COLOR")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    match format {
        Some(f) => cmd.env("AGV_LOG_FORMAT", f),
        None => cmd.env_remove("AGV_LOG_FORMAT"),
    };
    let mut proc = Proc::spawn("can-driver", &mut cmd);
    let stderr = proc.take_stderr();
    let (tx, rx) = mpsc::channel::<Vec<u8>>();
    // Raw bytes, not `lines()`: an escape byte must not be lost to UTF-8 decoding.
    let reader = std::thread::spawn(move || {
        let mut r = BufReader::new(stderr);
        loop {
            let mut line = Vec::new();
            match r.read_until(b'\n', &mut line) {
                Ok(0) | Err(_) => break,
                Ok(_) => {
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            }
        }
    });

    let mut out = Vec::new();
    let deadline = Instant::now() + WATCHDOG;
    while !String::from_utf8_lossy(&out).contains("can-driver started") {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(
            !left.is_zero(),
            "no start line within {WATCHDOG:?}: {}",
            String::from_utf8_lossy(&out)
        );
        if let Ok(line) = rx.recv_timeout(left.min(Duration::from_millis(100))) {
            out.extend(line);
        }
        assert!(
            proc.try_wait().is_none(),
            "can-driver exited early: {}",
            String::from_utf8_lossy(&out)
        );
    }
    while odom
        .recv_timeout(Duration::from_millis(100))
        .unwrap()
        .is_none()
    {
        assert!(
            Instant::now() < deadline,
            "no WheelOdometry within {WATCHDOG:?}"
        );
    }
    let status = proc.sigterm_and_wait(WATCHDOG);
    reader.join().unwrap();
    out.extend(rx.try_iter().flatten());
    let _ = std::fs::remove_dir_all(&dir);
    // The test's own ports go first: then the domain holds what can-driver left, nothing else.
    drop(odom);
    drop(bus);
    agv_testkit::shm::assert_clean(&domain);
    let text = String::from_utf8(out).expect("the log is UTF-8");
    assert!(status.success(), "can-driver: {status}: {text}");
    assert!(
        !text.as_bytes().contains(&0x1b),
        "ANSI escape in a piped log: {text:?}"
    );
    text
}

#[test]
fn text_log_on_a_pipe_has_no_escapes_and_flat_counters() {
    let text = run_can_driver("t", None);
    let stop = text
        .lines()
        .find(|l| l.contains("can-driver stopped"))
        .unwrap_or_else(|| panic!("no stop line: {text}"));
    let field = |name: &str| -> u64 {
        let v = stop
            .split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{name}=")))
            .unwrap_or_else(|| panic!("no {name}= in {stop}"));
        v.parse()
            .unwrap_or_else(|e| panic!("{name}={v} in {stop}: {e}"))
    };
    assert!(field("tx_frames") > 0, "{stop}");
    for name in ["rx_frames", "rx_errors", "rx_lost"] {
        field(name);
    }
    assert!(
        !stop.contains('{') && !stop.contains("Stats"),
        "a Debug dump in {stop}"
    );
}

#[test]
fn json_log_is_one_object_per_line_with_flat_numeric_counters() {
    let text = run_can_driver("j", Some("json"));
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect();
    assert!(lines.len() >= 2, "{text}");
    for l in &lines {
        assert_eq!(l["process"], "can-driver", "{l}");
        for key in ["timestamp", "level", "message"] {
            assert!(l[key].is_string(), "no {key} in {l}");
        }
    }
    let start = lines
        .iter()
        .find(|l| l["message"] == "can-driver started")
        .unwrap_or_else(|| panic!("no start line: {text}"));
    assert_eq!(start["level"], "INFO");
    assert!(start["period_s"].is_f64(), "{start}");
    let stop = lines
        .iter()
        .find(|l| l["message"] == "can-driver stopped")
        .unwrap_or_else(|| panic!("no stop line: {text}"));
    assert!(stop["tx_frames"].as_u64().unwrap_or(0) > 0, "{stop}");
    for key in ["rx_frames", "rx_errors", "rx_lost"] {
        assert!(stop[key].is_u64(), "{key} is not a number in {stop}");
    }
    assert!(stop.get("stats").is_none(), "{stop}");
}
