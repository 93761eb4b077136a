//! The `agv` binary as a user runs it: one test binary, one module per subcommand family.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod decode_can;
mod decode_lms;
mod map;
mod plan;
mod replay;

fn agv(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_agv"))
        .args(args)
        .output()
        .expect("run agv")
}

fn shipped_config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/config/vehicle.toml")
}

fn tmp_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("agv-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn write_tmp(name: &str, text: &str) -> PathBuf {
    write_tmp_bytes(name, text.as_bytes())
}

fn write_tmp_bytes(name: &str, bytes: &[u8]) -> PathBuf {
    let path = tmp_dir().join(name);
    std::fs::write(&path, bytes).expect("write temp file");
    path
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The JSON lines of stdout.
fn json_lines(out: &Output) -> Vec<serde_json::Value> {
    stdout(out)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect()
}

/// A bad-input run: exit code 2 and exactly one stderr line containing `expected`.
fn assert_one_line_error(out: &Output, expected: &str) {
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = stderr(out);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains(expected), "want {expected:?} in: {err}");
}

#[test]
fn shipped_configuration_checks_ok() {
    let path = shipped_config();
    let out = agv(&["config", "check", path.to_str().unwrap()]);
    assert!(out.status.success(), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("ok: "));
}

#[test]
fn print_shows_the_effective_configuration() {
    let path = write_tmp("minimal.toml", "schema_version = 1\n");
    let out = agv(&["config", "check", "--print", path.to_str().unwrap()]);
    assert!(out.status.success(), "{out:?}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(json["vehicle"]["wheel_radius_m"], 0.09);
    assert_eq!(json["controller"]["k2"], 6.0);
}

/// Each bad file gives exit code 2 and exactly one stderr line naming the file and key.
#[test]
fn bad_configurations_give_one_line_naming_file_and_key_and_exit_2() {
    let cases = [
        (
            "unknown.toml",
            "schema_version = 1\n[vehicle]\nwheel_radus_m = 0.1\n",
            ":3: vehicle.wheel_radus_m: unknown field",
        ),
        (
            "type.toml",
            "schema_version = 1\n[controller]\nk1 = \"fast\"\n",
            ":3: controller.k1: invalid type",
        ),
        (
            "range.toml",
            "schema_version = 1\n[estimator]\nsigma_rho_rho = -0.002\n",
            ":3: estimator.sigma_rho_rho: must be > 0 (got -0.002)",
        ),
        (
            "iface.toml",
            "schema_version = 1\n[devices.can]\ninterface = \"\"\n",
            ":3: devices.can.interface: must be",
        ),
        ("version.toml", "[vehicle]\n", "schema_version"),
    ];
    for (name, text, expected) in cases {
        let path = write_tmp(name, text);
        let out = agv(&["config", "check", path.to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(2), "{name}: {out:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{name}: {err}");
        assert!(err.contains(path.to_str().unwrap()), "{name}: {err}");
        assert!(err.contains(expected), "{name}: {err}");
    }
}

#[test]
fn a_missing_file_is_named() {
    let out = agv(&["config", "check", "/nonexistent/vehicle.toml"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/nonexistent/vehicle.toml: cannot read"),
        "{err}"
    );
}

#[test]
fn every_subcommand_has_help() {
    for args in [
        &["--help"][..],
        &["config", "--help"],
        &["config", "check", "--help"],
        &["demo", "--help"],
    ] {
        let out = agv(args);
        assert!(out.status.success(), "{args:?}: {out:?}");
        assert!(
            String::from_utf8_lossy(&out.stdout).contains("Usage:"),
            "{args:?}"
        );
    }
}

#[test]
fn every_new_subcommand_has_help() {
    for args in [
        &["decode", "--help"][..],
        &["decode", "lms", "--help"],
        &["decode", "can", "--help"],
        &["replay", "--help"],
        &["replay", "ekf", "--help"],
        &["replay", "mrclam-log", "--help"],
        &["plan", "--help"],
        &["plan", "movingai", "--help"],
        &["map", "--help"],
        &["map", "save", "--help"],
    ] {
        let out = agv(args);
        assert!(out.status.success(), "{args:?}: {out:?}");
        assert!(stdout(&out).contains("Usage:"), "{args:?}");
    }
    // The exit codes are documented where they differ from the rule.
    assert!(stdout(&agv(&["decode", "lms", "--help"])).contains("2 if some did not"));
}

#[test]
fn a_usage_error_is_one_line_and_exit_2() {
    let out = agv(&["replay", "ekf", "--log", "x", "--kr", "abc"]);
    assert_one_line_error(&out, "invalid value 'abc' for '--kr <K>'");
    let out = agv(&["replay", "ekf"]);
    assert_one_line_error(&out, "--log <FILE>");
}

/// The benchmark machinery works end to end and measures something: every line has samples
/// and a non-zero median, and every transport is there for every payload and both touch
/// modes (`check_plausible`, whose unit tests show it failing on all-zero, missing and
/// inverted figures). The order of the transports at p50 (the floor below iceoryx2 polling,
/// that below the Unix socket) is `check_plausible`'s too, but it is a statement about speed,
/// which a shared machine upsets (a preempted spinning receiver: the floor's median at 4 ms
/// under a load of 5 once): here it is printed, not asserted. Nothing else about speed.
#[test]
fn bench_ipc_reports_every_transport_and_payload_as_json() {
    let out = agv(&[
        "bench",
        "ipc",
        "--iterations",
        "200",
        "--warmup",
        "20",
        "--json",
    ]);
    assert!(out.status.success(), "{out:?}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let results = json["results"].as_array().expect("results array");
    assert_eq!(results.len(), 6 * 3 * 2);
    for r in results {
        assert_eq!(r["samples"], 400, "{r}");
        for key in ["p50_ns", "p90_ns", "p99_ns", "p999_ns", "max_ns", "bytes"] {
            assert!(r[key].as_u64().is_some(), "{key} in {r}");
        }
        assert!(r["p50_ns"].as_u64() <= r["max_ns"].as_u64(), "{r}");
    }
    let figures: Vec<agv_bench::ipc::Figure<'_>> = results
        .iter()
        .map(|r| agv_bench::ipc::Figure {
            transport: r["transport"].as_str().expect("transport"),
            payload: r["payload"].as_str().expect("payload"),
            touch: r["touch"].as_str().expect("touch"),
            samples: r["samples"].as_u64().expect("samples"),
            p50_ns: r["p50_ns"].as_u64().expect("p50_ns"),
        })
        .collect();
    match agv_bench::ipc::check_plausible(&figures) {
        Ok(()) => {}
        Err(e @ agv_bench::ipc::Implausible::NotBelow { .. }) => {
            eprintln!("note: transports out of their usual order (a loaded machine?): {e}");
        }
        Err(e) => panic!("implausible figures: {e}\n{}", stdout(&out)),
    }
    let touches: std::collections::BTreeSet<_> = figures.iter().map(|f| f.touch).collect();
    assert_eq!(
        touches.into_iter().collect::<Vec<_>>(),
        ["checksum", "header"]
    );
    let names: std::collections::BTreeSet<_> = results
        .iter()
        .map(|r| r["transport"].as_str().unwrap())
        .collect();
    assert_eq!(
        names.into_iter().collect::<Vec<_>>(),
        [
            "crossbeam",
            "floor",
            "iceoryx2-event",
            "iceoryx2-poll",
            "tcp",
            "uds"
        ]
    );
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("agvbench"))
        .collect();
    assert!(
        left.is_empty(),
        "the benchmark left shared memory behind: {left:?}"
    );
}

/// `agv run --broker` takes `HOST:PORT` only, and says so before anything starts.
#[test]
fn run_refuses_a_broker_that_is_not_host_port() {
    for bad in ["nonsense", "host:", ":1883", "host:0", "host:70000"] {
        let out = agv(&["run", "--profile", "sim", "--broker", bad]);
        assert_eq!(out.status.code(), Some(2), "--broker {bad}: {out:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&format!("--broker {bad:?}")) && err.contains("HOST:PORT"),
            "{err}"
        );
    }
}

/// `agv demo --record` refuses a name that is no channel before anything starts, naming it
/// and listing the channels; a bad grid interval likewise.
#[test]
fn demo_record_names_a_channel_that_does_not_exist() {
    let out = agv(&[
        "demo",
        "--record",
        "plain,scans",
        "--out",
        "/nonexistent/demo-out",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("`scans`") && err.contains("agv/v1/laser_scan") && err.contains("/scan"),
        "{err}"
    );
    let out = agv(&[
        "demo",
        "--record-grid-interval=-1",
        "--out",
        "/nonexistent/demo-out",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--record-grid-interval"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
