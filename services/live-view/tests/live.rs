//! The live view end to end: `agv run --profile sim` in its own IPC domain (its live-view on a
//! free port), an independent Foxglove WebSocket client (tests/client.py, Python
//! `websockets`, offering only `foxglove.websocket.v1`) connects, receives serverInfo and the
//! advertised channels, subscribes to /scan and counts its messages: the scanner's rate
//! (25 Hz), each a foxglove.LaserScan. Then the same client under the name the `foxglove`
//! crate gives the protocol (`foxglove.sdk.v1`), the official Foxglove client library
//! (`@foxglove/ws-protocol` on Node.js, offering `foxglove.websocket.v1`), and a client
//! offering neither name (refused, HTTP 400).
//!
//! Needs the workspace's binaries (`cargo build --workspace --bins`) and the venv of
//! tests/setup (`websockets`; Node.js with `@foxglove/ws-protocol` under target/node).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use agv_testkit::{Proc, wait_until};
use serde_json::Value;

fn repo() -> PathBuf {
    agv_testkit::python::repo_root()
}

fn bin_dir() -> PathBuf {
    agv_testkit::sets::bin_dir(env!("CARGO_BIN_EXE_live-view"))
}

use agv_testkit::sets::free_port;

/// The simulated process sets run one at a time (the fleet adapter's tests take the same
/// lock): two at once on a 2-core machine would starve their control loops.
fn one_simulation_at_a_time() -> std::fs::File {
    let path = std::env::temp_dir().join("agv-fleet-adapter-sim-tests.lock");
    let f = std::fs::File::create(&path)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", path.display()));
    f.lock()
        .unwrap_or_else(|e| panic!("cannot lock {}: {e}", path.display()));
    f
}

/// `agv run --profile sim` in its own IPC domain and runtime directory, the simulator's laser
/// on free ports, no fleet adapter, the live view on `ws_port`.
struct Sim {
    proc: Proc,
    domain: String,
    log: PathBuf,
}

impl Sim {
    fn start(bins: &Path, dir: &Path, ws_port: u16) -> Sim {
        let domain = format!("live{}", std::process::id());
        let sim = std::fs::read_to_string(repo().join("deploy/config/sim.toml")).expect("sim.toml");
        let laser_port = free_port();
        let live = r#"address = "127.0.0.1:8765""#;
        assert!(sim.contains(live), "sim.toml's live_view line changed");
        let mut config = sim
            .replace("127.0.0.1:2112", &format!("127.0.0.1:{laser_port}"))
            .replace(
                "/tmp/agv-sim-nav200",
                &dir.join("nav200.pty").display().to_string(),
            )
            .replace(live, &format!(r#"address = "127.0.0.1:{ws_port}""#));
        // No fleet adapter (no broker here).
        if let Some(i) = config.find("\n[fleet]") {
            config.truncate(i + 1);
        }
        let config_path = dir.join("sim.toml");
        std::fs::write(&config_path, config).expect("write the configuration");
        let profile = std::fs::read_to_string(repo().join("deploy/profiles/sim.toml"))
            .expect("deploy/profiles/sim.toml");
        let sim_args = r#"args = ["--world", "{world}", "--config", "{config}"]"#;
        assert!(
            profile.contains(sim_args),
            "the sim profile's agv-sim line changed"
        );
        assert!(
            profile.contains("command = \"live-view\""),
            "the sim profile runs no live-view"
        );
        let profile = profile.replace(
            sim_args,
            &format!(
                r#"args = ["--world", "{{world}}", "--config", "{{config}}", "--laser-cola-b", "127.0.0.1:{laser_port}", "--laser-cola-a", "127.0.0.1:{}"]"#,
                free_port()
            ),
        );
        let profile_path = dir.join("profile.toml");
        std::fs::write(&profile_path, profile).expect("write the profile");
        let log = dir.join("agv-run.log");
        let proc = Proc::spawn(
            "agv run --profile sim",
            Command::new(bins.join("agv"))
                .arg("run")
                .arg("--profile")
                .arg(&profile_path)
                .arg("--config")
                .arg(&config_path)
                .env("AGV_IPC_DOMAIN", &domain)
                .env("AGV_RUNTIME_DIR", dir.join("run"))
                .current_dir(repo())
                .stdin(Stdio::null())
                .stdout(std::fs::File::create(&log).expect("log"))
                .stderr(std::fs::File::create(log.with_extension("stderr")).expect("log")),
        )
        .terminate_on_drop(Duration::from_secs(10));
        Sim { proc, domain, log }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
            + &std::fs::read_to_string(self.log.with_extension("stderr")).unwrap_or_default()
    }
}

/// The port live-view logged it serves on.
fn served_port(log: &str) -> Option<u16> {
    let line = log
        .lines()
        .find(|l| l.contains("live view serving on ws://"))?;
    let rest = line.split("live view serving on ws://").nth(1)?;
    let hostport = rest.split_whitespace().next()?;
    hostport.rsplit(':').next()?.parse().ok()
}

#[test]
fn a_foxglove_client_receives_the_scans_live() {
    let _one = one_simulation_at_a_time();
    let bins = bin_dir();
    let py = agv_testkit::python::python3(&["websockets"]);
    let dir = agv_testkit::temp_dir("live-view");
    let ws_port = free_port();
    let mut sim = Sim::start(&bins, &dir, ws_port);
    let mut port = None;
    wait_until(
        "live-view serving and the laser streaming",
        Duration::from_secs(90),
        || {
            let log = sim.log();
            assert!(
                sim.proc.try_wait().is_none(),
                "agv run exited early:\n{log}"
            );
            port = served_port(&log);
            port.is_some() && log.contains("scans streaming")
        },
    );
    let port = port.expect("the served port");
    assert_eq!(port, ws_port, "live-view is not on the configured port");

    let client = |seconds: f64, subprotocol: &str| {
        Command::new(&py)
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/client.py"))
            .arg(format!("ws://127.0.0.1:{port}"))
            .arg(seconds.to_string())
            .arg("/scan")
            .arg(subprotocol)
            .output()
            .expect("run client.py")
    };
    // The protocol under its own name, offered alone (as older Foxglove Studio and
    // Lichtblick releases and ws-protocol clients do).
    let seconds = 4.0;
    let out = client(seconds, "foxglove.websocket.v1");
    let log = sim.log();
    assert!(
        out.status.success(),
        "client.py failed: {}\n{log}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).expect("client.py's JSON line");

    assert_eq!(r["subprotocol"], "foxglove.websocket.v1");
    // serverInfo and the advertised channels: the recording's.
    assert!(
        r["server"]["name"]
            .as_str()
            .is_some_and(|n| n.starts_with("agv live-view")),
        "{}",
        r["server"]
    );
    let channels = r["channels"].as_array().expect("channels");
    let topic = |t: &str| channels.iter().find(|c| c["topic"] == t);
    for (t, schema) in [
        ("/scan", "foxglove.LaserScan"),
        ("/tf", "foxglove.FrameTransform"),
        ("/pose/slam", "foxglove.PoseInFrame"),
        ("/pose/nav200", "foxglove.PoseInFrame"),
        ("/path", "foxglove.PosesInFrame"),
        ("/grid", "foxglove.Grid"),
        ("/safety/field", "foxglove.SceneUpdate"),
        ("agv/v1/laser_scan", "agv.v1.LaserScan"),
    ] {
        let c = topic(t).unwrap_or_else(|| panic!("{t} not advertised: {channels:?}"));
        assert_eq!(c["schemaName"], schema, "{t}");
        assert_eq!(c["encoding"], "json", "{t}");
        assert_eq!(c["schemaEncoding"], "jsonschema", "{t}");
    }
    assert_eq!(channels.len(), 22);

    // The scanner's rate (25 Hz): a loose lower bound over the window.
    let n = r["counts"]["/scan"].as_u64().expect("count");
    let rate = n as f64 / seconds;
    println!("figure: /scan {n} messages in {seconds} s = {rate:.1} Hz over the live view");
    assert!(
        rate >= 10.0,
        "/scan at {rate:.1} Hz (want the scanner's 25 Hz)"
    );
    // Each stamp after the one before (no message twice).
    let stamps: Vec<u64> = r["timestamps"]["/scan"]
        .as_array()
        .expect("timestamps")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    assert!(stamps.windows(2).all(|w| w[1] > w[0]), "{stamps:?}");

    // A foxglove.LaserScan.
    let scan = &r["first"]["/scan"];
    assert_eq!(scan["frame_id"], "laser");
    assert!(scan["timestamp"]["sec"].is_u64() && scan["timestamp"]["nsec"].is_u64());
    let ranges = scan["ranges"].as_array().expect("ranges");
    assert!(ranges.len() > 100, "{} beams", ranges.len());
    assert!(ranges.iter().all(Value::is_number));
    assert_eq!(
        scan["intensities"].as_array().map(Vec::len),
        Some(ranges.len())
    );
    let (a0, a1) = (
        scan["start_angle"].as_f64().expect("start_angle"),
        scan["end_angle"].as_f64().expect("end_angle"),
    );
    assert!(a1 > a0, "angles {a0} .. {a1}");
    assert!(scan["pose"]["orientation"]["w"].is_number());

    // The same protocol under the foxglove crate's name for it (current Foxglove releases).
    let out = client(1.0, "foxglove.sdk.v1");
    assert!(
        out.status.success(),
        "client.py (foxglove.sdk.v1) failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).expect("client.py's JSON line");
    assert_eq!(r["subprotocol"], "foxglove.sdk.v1");
    assert_eq!(r["channels"].as_array().map(Vec::len), Some(22));
    assert!(
        r["counts"]["/scan"].as_u64().is_some_and(|n| n > 0),
        "{}",
        r["counts"]
    );
    // The official Foxglove client library (@foxglove/ws-protocol, installed by tests/setup
    // under target/node), offering its own subprotocol, foxglove.websocket.v1.
    let node_modules = repo().join("target/node/node_modules");
    assert!(
        node_modules.join("@foxglove/ws-protocol").is_dir(),
        "no {}/@foxglove/ws-protocol: run tests/setup",
        node_modules.display()
    );
    let out = Command::new("node")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/foxglove_client.cjs"))
        .arg(format!("ws://127.0.0.1:{port}"))
        .arg("2")
        .arg("/scan")
        .env("NODE_PATH", &node_modules)
        .output()
        .expect("run node (tests/setup installs Node.js)");
    assert!(
        out.status.success(),
        "foxglove_client.cjs failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).expect("foxglove_client.cjs's JSON line");
    assert_eq!(r["subprotocol"], "foxglove.websocket.v1");
    assert_eq!(r["channels"], 22);
    assert_eq!(r["schema"], "foxglove.LaserScan");
    let rate = r["count"].as_f64().unwrap_or(0.0) / r["seconds"].as_f64().unwrap_or(f64::MAX);
    println!("figure: /scan at {rate:.1} Hz through @foxglove/ws-protocol");
    assert!(
        rate >= 10.0,
        "/scan at {rate:.1} Hz through @foxglove/ws-protocol: {r}"
    );
    assert!(
        r["first"]["ranges"]
            .as_array()
            .is_some_and(|a| a.len() > 100),
        "{}",
        r["first"]
    );
    // A client offering neither name is refused by the server (HTTP 400), through the front.
    let out = client(1.0, "x.unknown");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("400"), "{err}");

    // SIGTERM: the set stops, live-view with it, cleanly.
    let status = sim.proc.sigterm_and_wait(Duration::from_secs(30));
    let log = sim.log();
    assert!(status.success(), "agv run: {status}\n{log}");
    assert!(log.contains("live view stopped"), "{log}");
    agv_testkit::shm::assert_clean(&sim.domain);
}
