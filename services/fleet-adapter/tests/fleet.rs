//! End to end over a real broker: mosquitto (Debian's, installed by tests/setup) on a free
//! loopback port, the simulated vehicle's process set started by `agv run --profile sim
//! --set broker=...` (the launcher adds fleet-adapter because the configuration has
//! `[fleet]`), and a master control written independently of the adapter: `master.py`
//! (paho-mqtt), which validates every message the vehicle publishes against the official
//! VDA 5050 2.1.0 schemas.
//!
//! The simulator runs on ports of its own (a copy of the sim profile and configuration), so
//! that other tests' simulators do not collide with it.
//!
//! The scenario: the paper's drive by order (start -> goal) finished with the vehicle within
//! 5 cm of the last node; a second order paused, resumed and cancelled mid-drive; malformed
//! and invalid orders rejected with the current order untouched; factsheetRequest; the
//! adapter SIGKILLed -> CONNECTIONBROKEN, restarted by the launcher -> ONLINE; the broker
//! restarted -> ONLINE and state again; a clean stop -> OFFLINE. The state timeline is
//! printed (a figure, not a bound).
//!
//! It needs the workspace's binaries (`agv`, `agv-sim`, the vehicle processes) next to
//! `fleet-adapter`: the whole-workspace run of tests/run builds them.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{ChildStdin, Command, Stdio};
use std::time::{Duration, Instant};

use agv_testkit::{Proc, wait_until};
use crossbeam_channel::Receiver;
use serde_json::{Value, json};

/// The topic prefix of the simulated vehicle `serial`.
fn prefix(serial: &str) -> String {
    format!("uagv/v2/agv-gateway/{serial}")
}
/// The paper's goal (the world's [goal]).
const GOAL: (f64, f64) = (7.65, -2.0);
/// The second order's node: back west, short of the unknown obstacle's inflation.
const BACK: (f64, f64) = (6.0, -2.0);

fn repo() -> PathBuf {
    agv_testkit::python::repo_root()
}

fn bin_dir() -> PathBuf {
    agv_testkit::sets::bin_dir(env!("CARGO_BIN_EXE_fleet-adapter"))
}

/// The simulated process sets of these tests run one at a time (nextest runs each test in a
/// process of its own, in parallel): three vehicles at once on a 2-core machine would starve
/// their control loops. Held for the test's life.
fn one_simulation_at_a_time() -> std::fs::File {
    let path = std::env::temp_dir().join("agv-fleet-adapter-sim-tests.lock");
    let f = std::fs::File::create(&path)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", path.display()));
    f.lock()
        .unwrap_or_else(|e| panic!("cannot lock {}: {e}", path.display()));
    f
}

use agv_testkit::sets::free_port;

fn mosquitto_path() -> PathBuf {
    ["/usr/sbin/mosquitto", "/usr/bin/mosquitto"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.is_file())
        .expect("mosquitto is not installed: run tests/setup (Debian package mosquitto)")
}

/// mosquitto on `127.0.0.1:port`, accepting connections.
fn broker(port: u16, log: &Path) -> Proc {
    let conf = log.with_extension("conf");
    std::fs::write(
        &conf,
        format!("listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n"),
    )
    .expect("write mosquitto.conf");
    let p = Proc::spawn(
        "mosquitto",
        Command::new(mosquitto_path())
            .arg("-c")
            .arg(&conf)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(log)
                    .expect("mosquitto log"),
            ),
    )
    .terminate_on_drop(Duration::from_secs(5));
    wait_until(
        "mosquitto accepting connections",
        Duration::from_secs(10),
        || {
            std::thread::sleep(Duration::from_millis(50));
            TcpStream::connect(("127.0.0.1", port)).is_ok()
        },
    );
    p
}

/// The master: master.py, one JSON request and one JSON reply per line.
struct Master {
    _proc: Proc,
    stdin: ChildStdin,
    replies: Receiver<String>,
    t0: Instant,
    t0_py: f64,
    /// The index of the last message before the latest stimulus (publish or [`Master::mark`]).
    mark: i64,
    /// The serial number of the vehicle the next commands are about.
    vehicle: String,
    /// The process sets' logs, whose ends a failed wait prints.
    logs: Vec<PathBuf>,
}

impl Master {
    /// A master for the vehicles `serials` (the first is the one commands are about).
    fn start(port: u16, serials: &[&str]) -> Master {
        let prefixes: Vec<String> = serials.iter().map(|s| prefix(s)).collect();
        let py = agv_testkit::python::python3(&["paho.mqtt.client", "jsonschema"]);
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut proc = Proc::spawn(
            "master.py",
            Command::new(py)
                .arg(dir.join("tests/master.py"))
                .args(["127.0.0.1", &port.to_string(), &prefixes.join(",")])
                .arg(dir.join("schemas"))
                .stdin(Stdio::piped())
                .stdout(Stdio::piped()),
        );
        let stdin = proc.child().stdin.take().expect("master stdin");
        let out = proc.take_stdout();
        let (tx, replies) = crossbeam_channel::unbounded();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut m = Master {
            _proc: proc,
            stdin,
            replies,
            t0: Instant::now(),
            t0_py: 0.0,
            mark: -1,
            vehicle: serials[0].to_string(),
            logs: Vec::new(),
        };
        // The master's clock (time.monotonic()) against ours: the timeline in one frame.
        let r = m.call(json!({"cmd": "summary"}), 10.0);
        assert_eq!(r["ok"], true, "{r}");
        m.t0 = Instant::now();
        m.t0_py = m.mark();
        m
    }

    /// Marks now as the moment of a stimulus (the next waits look at what came after);
    /// returns the time, s since the start.
    fn mark(&mut self) -> f64 {
        let r = self.call(json!({"cmd": "now"}), 10.0);
        self.mark = r["index"].as_i64().expect("index");
        r["t"].as_f64().expect("t") - self.t0_py
    }

    fn call(&mut self, mut req: Value, timeout_s: f64) -> Value {
        req["vehicle"] = json!(self.vehicle);
        writeln!(self.stdin, "{req}").expect("write to master.py");
        self.stdin.flush().expect("flush master.py");
        let line = self
            .replies
            .recv_timeout(Duration::from_secs_f64(timeout_s + 10.0))
            .unwrap_or_else(|e| panic!("master.py did not answer {req} ({e})"));
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("master.py: {line:?}: {e}"))
    }

    /// Waits for a message on `topic` for which `expr` (Python, on `m`) holds; returns it
    /// with the time since the master started, s. `after`: the message index to look past
    /// (`None`: the messages since the latest stimulus).
    fn wait(
        &mut self,
        topic: &str,
        expr: &str,
        timeout_s: f64,
        after: Option<i64>,
    ) -> (Value, f64) {
        let req = json!({"cmd": "wait", "topic": topic, "expr": expr, "timeout": timeout_s,
                         "after": after.unwrap_or(self.mark)});
        let r = self.call(req, timeout_s);
        if r["ok"] != true {
            let tails: String = self
                .logs
                .iter()
                .map(|p| {
                    let text = std::fs::read_to_string(p).unwrap_or_default();
                    let lines: Vec<&str> = text.lines().collect();
                    format!(
                        "--- {} (last 40 lines)\n{}\n",
                        p.display(),
                        lines[lines.len().saturating_sub(40)..].join("\n")
                    )
                })
                .collect();
            panic!(
                "{}: waiting for {topic} with {expr}: {}\nlast {topic}: {}\n{tails}",
                self.vehicle, r["error"], r["last"]
            );
        }
        let t = r["t"].as_f64().unwrap_or(0.0) - self.t0_py;
        (r["message"].clone(), t)
    }

    fn publish(&mut self, topic: &str, payload: Value) -> f64 {
        let r = self.call(
            json!({"cmd": "publish", "topic": topic, "payload": payload}),
            10.0,
        );
        assert_eq!(r["ok"], true, "{r}");
        self.mark = r["index"].as_i64().expect("index");
        r["t"].as_f64().unwrap_or(0.0) - self.t0_py
    }

    fn action(&mut self, id: &str, kind: &str) -> f64 {
        self.publish(
            "instantActions",
            json!({"actions": [{"actionId": id, "actionType": kind, "blockingType": "HARD"}]}),
        )
    }

    /// Waits for the action's status in a state.
    fn action_status(&mut self, id: &str, status: &str, timeout_s: f64) -> (Value, f64) {
        self.wait(
            "state",
            &format!(
                "any(a['actionId'] == '{id}' and a['actionStatus'] == '{status}' for a in m['actionStates'])"
            ),
            timeout_s,
            Some(-1),
        )
    }
}

fn node(id: &str, seq: u32, x: f64, y: f64, theta: Option<f64>) -> Value {
    let mut n = json!({"nodeId": id, "sequenceId": seq, "released": true, "actions": [],
                       "nodePosition": {"x": x, "y": y, "mapId": "paper-hall"}});
    if let Some(t) = theta {
        n["nodePosition"]["theta"] = json!(t);
    }
    n
}

fn order(id: &str, from: (f64, f64), to: (f64, f64, f64)) -> Value {
    json!({
        "orderId": id, "orderUpdateId": 0,
        "nodes": [node("n0", 0, from.0, from.1, None), node("n1", 2, to.0, to.1, Some(to.2))],
        "edges": [{"edgeId": "e1", "sequenceId": 1, "released": true, "startNodeId": "n0",
                   "endNodeId": "n1", "actions": []}],
    })
}

fn xy(state: &Value) -> (f64, f64) {
    let p = &state["agvPosition"];
    (
        p["x"].as_f64().expect("agvPosition.x"),
        p["y"].as_f64().expect("agvPosition.y"),
    )
}

fn last_error(state: &Value) -> Value {
    state["errors"]
        .as_array()
        .and_then(|e| e.last())
        .cloned()
        .unwrap_or(Value::Null)
}

/// The PID of `name` from the launcher's status file.
fn pid_of(runtime: &Path, name: &str) -> u32 {
    let mut pid = None;
    wait_until(
        &format!("{name} running in {}", runtime.display()),
        Duration::from_secs(10),
        || {
            std::thread::sleep(Duration::from_millis(100));
            let Ok(text) = std::fs::read_to_string(runtime.join("status.json")) else {
                return false;
            };
            let Ok(v) = serde_json::from_str::<Value>(&text) else {
                return false;
            };
            pid = v["processes"]
                .as_array()
                .and_then(|ps| ps.iter().find(|p| p["name"] == name))
                .and_then(|p| p["pid"].as_u64())
                .map(|p| p as u32);
            pid.is_some()
        },
    );
    pid.expect("pid")
}

/// One simulated vehicle's process set: `agv run` of the sim profile in an IPC domain of its
/// own, with the simulator on ports of its own and the fleet adapter's serial number
/// `serial`, on the broker at `127.0.0.1:port`.
struct Vehicle {
    proc: Proc,
    domain: String,
    runtime: PathBuf,
    log: PathBuf,
}

impl Vehicle {
    fn start(bins: &Path, dir: &Path, serial: &str, port: u16) -> Vehicle {
        let domain = format!("fleet{}{serial}", std::process::id()).replace('-', "");
        // The simulator's configuration with its own laser port and NAV200 link (other tests
        // may run a simulator at the same time); the broker comes from --set broker=.
        let sim = std::fs::read_to_string(repo().join("deploy/config/sim.toml")).expect("sim.toml");
        let laser_port = free_port();
        let config = sim
            .replace("127.0.0.1:2112", &format!("127.0.0.1:{laser_port}"))
            .replace(
                "/tmp/agv-sim-nav200",
                &dir.join(format!("{serial}-nav200.pty"))
                    .display()
                    .to_string(),
            );
        assert!(config.contains("[fleet]"), "sim.toml has no [fleet]");
        let config = config.replace(
            "serial_number = \"sim-1\"",
            &format!("serial_number = \"{serial}\""),
        );
        let config_path = dir.join(format!("{serial}.toml"));
        std::fs::write(&config_path, config).expect("write the configuration");
        // The sim profile, its agv-sim on those ports.
        let profile = std::fs::read_to_string(repo().join("deploy/profiles/sim.toml"))
            .expect("deploy/profiles/sim.toml");
        let sim_args = r#"args = ["--world", "{world}", "--config", "{config}"]"#;
        assert!(
            profile.contains(sim_args),
            "the sim profile's agv-sim line changed"
        );
        let profile = profile.replace(
            sim_args,
            &format!(
                r#"args = ["--world", "{{world}}", "--config", "{{config}}", "--laser-cola-b", "127.0.0.1:{laser_port}", "--laser-cola-a", "127.0.0.1:{}"]"#,
                free_port()
            ),
        );
        let profile_path = dir.join(format!("{serial}-profile.toml"));
        std::fs::write(&profile_path, profile).expect("write the profile");

        let runtime = dir.join(format!("{serial}-run"));
        let run_log = dir.join(format!("{serial}-agv-run.log"));
        let proc = Proc::spawn(
            "agv run --profile sim",
            Command::new(bins.join("agv"))
                .arg("run")
                .arg("--profile")
                .arg(&profile_path)
                .arg("--config")
                .arg(&config_path)
                .arg("--set")
                .arg(format!("broker=127.0.0.1:{port}"))
                .env("AGV_IPC_DOMAIN", &domain)
                .env("AGV_RUNTIME_DIR", &runtime)
                .current_dir(repo())
                .stdin(Stdio::null())
                .stdout(std::fs::File::create(&run_log).expect("log"))
                .stderr(std::fs::File::create(run_log.with_extension("stderr")).expect("log")),
        )
        .terminate_on_drop(Duration::from_secs(10));
        Vehicle {
            proc,
            domain,
            runtime,
            log: run_log,
        }
    }
}

#[test]
fn vda5050_master_drives_the_simulated_vehicle_by_order() {
    let _one = one_simulation_at_a_time();
    let bins = bin_dir();
    let dir = agv_testkit::temp_dir("fleet-e2e");
    let port = free_port();
    let broker_log = dir.join("mosquitto.log");
    let mut mosquitto = broker(port, &broker_log);
    let mut master = Master::start(port, &["sim-1"]);

    let mut run = Vehicle::start(&bins, &dir, "sim-1", port);
    master.logs.push(run.log.with_extension("stderr"));
    let (runtime, run_log) = (run.runtime.clone(), run.log.clone());
    let log = || {
        std::fs::read_to_string(run_log.with_extension("stderr")).unwrap_or_default()
            + &std::fs::read_to_string(&run_log).unwrap_or_default()
    };

    // Connection and a located vehicle.
    let (_, t_online) = master.wait(
        "connection",
        "m['connectionState'] == 'ONLINE'",
        60.0,
        Some(-1),
    );
    let (st, t_located) = master.wait(
        "state",
        "m.get('agvPosition', {}).get('positionInitialized')",
        60.0,
        Some(-1),
    );
    let start = xy(&st);
    println!(
        "figure: ONLINE at {t_online:.2} s, a located state at {t_located:.2} s, at {start:?}"
    );

    // Factsheet on request.
    master.action("f1", "factsheetRequest");
    let (fs, _) = master.wait("factsheet", "True", 10.0, None);
    assert_eq!(fs["typeSpecification"]["agvKinematic"], "DIFF");
    master.action_status("f1", "FINISHED", 10.0);

    // A malformed order: rejected, nothing taken.
    let r = master.call(
        json!({"cmd": "publish_raw", "topic": "order", "text": "{\"orderId\": \"broken\", \"nodes\": ["}),
        10.0,
    );
    assert_eq!(r["ok"], true);
    master.mark = r["index"].as_i64().expect("index");
    let (st, _) = master.wait(
        "state",
        "any(e['errorType'] == 'validationError' for e in m['errors'])",
        10.0,
        None,
    );
    assert_eq!(st["orderId"], "", "a malformed order was taken: {st}");

    // The paper's drive by order.
    let t_sent = master.publish("order", order("drive", start, (GOAL.0, GOAL.1, 0.0)));
    let (st, t_accepted) = master.wait("state", "m['orderId'] == 'drive'", 10.0, Some(-1));
    assert_eq!(st["lastNodeId"], "n0", "{st}");
    assert!(st["errors"].as_array().unwrap().is_empty(), "{st}");
    let (_, t_driving) = master.wait(
        "state",
        "m['orderId'] == 'drive' and m['driving']",
        30.0,
        Some(-1),
    );
    let (st, t_finished) = master.wait(
        "state",
        "m['orderId'] == 'drive' and m['lastNodeId'] == 'n1' and not m['nodeStates'] \
         and not m['edgeStates'] and not m['driving']",
        120.0,
        Some(-1),
    );
    let end = xy(&st);
    let miss = (end.0 - GOAL.0).hypot(end.1 - GOAL.1);
    println!(
        "figure: order 'drive' sent at {t_sent:.2} s, accepted {:.3} s later, driving after {:.2} s, \
         finished after {:.2} s at ({:.3}, {:.3}), {:.3} m from its last node",
        t_accepted - t_sent,
        t_driving - t_sent,
        t_finished - t_sent,
        end.0,
        end.1,
        miss
    );
    assert!(
        miss < 0.05,
        "the order finished {miss:.3} m from its last node: {st}"
    );

    // A semantically invalid order: its first node is not where the vehicle is.
    master.publish("order", order("far", (1.65, -2.0), (3.0, -2.0, 0.0)));
    let (st, _) = master.wait("state", "len(m['errors']) > 0", 10.0, None);
    assert_eq!(last_error(&st)["errorType"], "noRouteError", "{st}");
    assert_eq!(
        st["orderId"], "drive",
        "the current order was touched: {st}"
    );
    assert_eq!(st["lastNodeId"], "n1");

    // A second order, back towards the start: paused, resumed, then cancelled mid-drive.
    let here = end;
    master.publish(
        "order",
        order("back", here, (BACK.0, BACK.1, std::f64::consts::PI)),
    );
    master.wait("state", "m['orderId'] == 'back'", 10.0, Some(-1));
    let moved = format!(
        "m['orderId'] == 'back' and m['driving'] and m['agvPosition']['x'] < {:.3}",
        here.0 - 0.3
    );
    master.wait("state", &moved, 40.0, Some(-1));
    // Meanwhile a new order is refused and this one goes on.
    master.publish("order", order("other", here, (5.0, -2.0, 0.0)));
    let (st, _) = master.wait(
        "state",
        "any(e['errorType'] == 'orderUpdateError' for e in m['errors'])",
        10.0,
        None,
    );
    assert_eq!(st["orderId"], "back", "{st}");
    let remaining: Vec<&str> = st["nodeStates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["nodeId"].as_str().unwrap())
        .collect();
    assert_eq!(remaining, ["n1"], "{st}");

    let t_pause = master.action("p1", "startPause");
    master.action_status("p1", "FINISHED", 10.0);
    let (st, t_rest) = master.wait("state", "m['paused'] and not m['driving']", 20.0, Some(-1));
    let paused_at = xy(&st);
    std::thread::sleep(Duration::from_millis(1500));
    master.mark();
    let (st, _) = master.wait("state", "True", 5.0, None);
    let drift = (xy(&st).0 - paused_at.0).hypot(xy(&st).1 - paused_at.1);
    assert!(
        st["paused"] == true && drift < 0.05,
        "paused but moved {drift:.3} m: {st}"
    );
    println!(
        "figure: startPause -> at rest after {:.2} s",
        t_rest - t_pause
    );
    master.action("p2", "stopPause");
    master.action_status("p2", "FINISHED", 10.0);
    master.wait("state", "not m['paused'] and m['driving']", 20.0, None);

    let t_cancel = master.action("c1", "cancelOrder");
    let (st, t_cancelled) = master.action_status("c1", "FINISHED", 30.0);
    assert!(st["nodeStates"].as_array().unwrap().is_empty(), "{st}");
    assert!(st["edgeStates"].as_array().unwrap().is_empty(), "{st}");
    let stopped_at = xy(&st);
    assert!(
        stopped_at.0 > BACK.0 + 0.1,
        "cancelled mid-drive, yet it got to the node: {st}"
    );
    std::thread::sleep(Duration::from_millis(1500));
    master.mark();
    let (st, _) = master.wait("state", "True", 5.0, None);
    let drift = (xy(&st).0 - stopped_at.0).hypot(xy(&st).1 - stopped_at.1);
    assert!(
        drift < 0.05,
        "moved {drift:.3} m after cancelOrder FINISHED: {st}"
    );
    println!(
        "figure: cancelOrder -> FINISHED (at rest) after {:.2} s at ({:.2}, {:.2})",
        t_cancelled - t_cancel,
        stopped_at.0,
        stopped_at.1
    );

    // initPosition: the estimator starts again at the given pose (0.5 m off its estimate,
    // so that FINISHED means the estimator took it; nothing drives after this).
    let theta = st["agvPosition"]["theta"].as_f64().expect("theta");
    let (x, y) = xy(&st);
    let x = x + 0.5;
    let t_init = master.publish(
        "instantActions",
        json!({"actions": [{"actionId": "i1", "actionType": "initPosition", "blockingType": "HARD",
            "actionParameters": [{"key": "x", "value": x}, {"key": "y", "value": y},
                {"key": "theta", "value": theta}, {"key": "mapId", "value": "paper-hall"},
                {"key": "lastNodeId", "value": "here"}]}]}),
    );
    let (st, t_taken) = master.action_status("i1", "FINISHED", 15.0);
    assert_eq!(st["lastNodeId"], "here", "{st}");
    let at = xy(&st);
    assert!(
        (at.0 - x).hypot(at.1 - y) < 0.1,
        "the estimator is not at the given pose: {st}"
    );
    println!(
        "figure: initPosition -> FINISHED (the estimator at the pose) after {:.2} s",
        t_taken - t_init
    );

    // SIGKILL of the adapter while an order drives: the broker publishes the last will; the
    // launcher restarts it, and the new adapter, which does not know that order, stops the
    // vehicle and says so.
    let here = at;
    master.publish(
        "order",
        json!({"orderId": "killed", "orderUpdateId": 0,
               "nodes": [node("n0", 0, here.0, here.1, None),
                         node("n1", 2, here.0 - 1.2, here.1, Some(std::f64::consts::PI))],
               "edges": [{"edgeId": "e1", "sequenceId": 1, "released": true, "startNodeId": "n0",
                          "endNodeId": "n1", "actions": []}]}),
    );
    master.wait(
        "state",
        &format!(
            "m['orderId'] == 'killed' and m['driving'] and m['agvPosition']['x'] < {:.3}",
            here.0 - 0.1
        ),
        30.0,
        Some(-1),
    );
    let pid = pid_of(&runtime, "fleet-adapter");
    let t_kill = master.mark();
    let killed = Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status()
        .expect("kill");
    assert!(killed.success());
    let (_, t_broken) = master.wait(
        "connection",
        "m['connectionState'] == 'CONNECTIONBROKEN'",
        20.0,
        None,
    );
    let (_, t_back) = master.wait("connection", "m['connectionState'] == 'ONLINE'", 30.0, None);
    let (st, _) = master.wait(
        "state",
        "any(e['errorType'] == 'orderLost' for e in m['errors'])",
        10.0,
        None,
    );
    assert_eq!(st["orderId"], "", "{st}");
    // A restarted adapter may publish its first state before its first pose (agvPosition is
    // optional until then): wait for one that has it.
    let (st, t_rest) = master.wait(
        "state",
        "not m['driving'] and m.get('agvPosition') is not None",
        10.0,
        None,
    );
    let rest_at = xy(&st);
    assert!(
        rest_at.0 > here.0 - 1.2 + 0.1,
        "it drove on to the lost order's node: {st}"
    );
    println!(
        "figure: SIGKILL mid-drive -> CONNECTIONBROKEN after {:.2} s, restarted and ONLINE after {:.2} s, the vehicle stopped after {:.2} s",
        t_broken - t_kill,
        t_back - t_kill,
        t_rest - t_kill
    );

    // The broker restarted: the adapter reconnects, ONLINE and state again.
    let t_down = master.mark();
    mosquitto.sigterm_and_wait(Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(500));
    mosquitto = broker(port, &broker_log);
    let (_, t_online2) = master.wait("connection", "m['connectionState'] == 'ONLINE'", 40.0, None);
    master.wait("state", "True", 10.0, None);
    println!(
        "figure: broker restarted -> ONLINE again {:.2} s after it went down",
        t_online2 - t_down
    );

    // A clean stop: OFFLINE.
    master.mark();
    run.proc.sigterm_and_wait(Duration::from_secs(30));
    master.wait(
        "connection",
        "m['connectionState'] == 'OFFLINE'",
        10.0,
        None,
    );

    let s = master.call(json!({"cmd": "summary"}), 10.0);
    println!("master: messages per topic {}", s["counts"]);
    assert_eq!(
        s["schema_failure_count"], 0,
        "messages that fail the VDA 5050 2.1.0 schemas: {}",
        s["schema_failures"]
    );
    for topic in ["state", "visualization", "connection", "factsheet"] {
        assert!(
            s["counts"]["sim-1"][topic].as_u64().unwrap_or(0) > 0,
            "no {topic} seen: {}",
            s["counts"]
        );
    }
    let _ = master.call(json!({"cmd": "quit"}), 10.0);
    drop(mosquitto);
    let text = log();
    assert!(
        text.contains("fleet-adapter runs too"),
        "the launcher did not add the fleet adapter:\n{text}"
    );
    agv_testkit::shm::remove_counter(&run.domain);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Two simulated vehicles (two IPC domains, two agv-sim on their own ports, serial numbers
/// sim-1 and sim-2) on one broker, one master: each finishes its own order, and neither ever
/// shows the other's.
#[test]
fn vda5050_two_vehicles_on_one_broker_each_finish_their_own_order() {
    let _one = one_simulation_at_a_time();
    let bins = bin_dir();
    let dir = agv_testkit::temp_dir("fleet-two");
    let port = free_port();
    let mosquitto = broker(port, &dir.join("mosquitto.log"));
    let serials = ["sim-1", "sim-2"];
    let mut master = Master::start(port, &serials);
    let mut vehicles: Vec<Vehicle> = serials
        .iter()
        .map(|s| Vehicle::start(&bins, &dir, s, port))
        .collect();
    master.logs = vehicles
        .iter()
        .map(|v| v.log.with_extension("stderr"))
        .collect();
    // Both from the start, east along y = -2, to different nodes short of the obstacle.
    let targets = [(3.0, -2.0), (2.6, -2.0)];
    let mut sent = Vec::new();
    for (serial, to) in serials.iter().zip(targets) {
        master.vehicle = serial.to_string();
        let (st, _) = master.wait(
            "state",
            "m.get('agvPosition', {}).get('positionInitialized')",
            60.0,
            Some(-1),
        );
        let t = master.publish(
            "order",
            order(&format!("o-{serial}"), xy(&st), (to.0, to.1, 0.0)),
        );
        sent.push(t);
    }
    for ((serial, to), t_sent) in serials.iter().zip(targets).zip(sent) {
        master.vehicle = serial.to_string();
        let (st, t) = master.wait(
            "state",
            &format!(
                "m['orderId'] == 'o-{serial}' and m['lastNodeId'] == 'n1' and not m['nodeStates'] and not m['driving']"
            ),
            90.0,
            Some(-1),
        );
        let at = xy(&st);
        let miss = (at.0 - to.0).hypot(at.1 - to.1);
        println!(
            "figure: {serial} finished its order {:.2} s after it was sent, {miss:.3} m from its last node",
            t - t_sent
        );
        assert!(miss < 0.05, "{serial}: {miss:.3} m from its node: {st}");
    }
    // `agv goal --wait` and `agv cancel` over the shared memory (agv_launcher::goal), beside
    // the fleet adapter: sim-1 is sent back west and reaches its goal; sim-2 is sent back to
    // the start and cancelled while it moves.
    let mut out = Vec::new();
    let reached = agv_launcher::goal::send_goal(
        Some(&vehicles[0].domain),
        (2.2, -2.0, std::f64::consts::PI),
        (0.03, 0.05),
        true,
        60.0,
        &mut out,
    )
    .unwrap_or_else(|e| panic!("agv goal on sim-1: {e}\n{}", String::from_utf8_lossy(&out)));
    println!(
        "agv goal --wait on sim-1:\n{}",
        String::from_utf8_lossy(&out)
    );
    match reached {
        agv_launcher::goal::GoalOutcome::Reached { miss_m, .. } => {
            assert!(miss_m < 0.05, "agv goal: {miss_m:.3} m from the goal")
        }
        other => panic!("agv goal --wait ended with {other:?}"),
    }
    let mut out = Vec::new();
    agv_launcher::goal::send_goal(
        Some(&vehicles[1].domain),
        (1.65, -2.0, std::f64::consts::PI),
        (0.03, 0.05),
        false,
        10.0,
        &mut out,
    )
    .unwrap_or_else(|e| panic!("agv goal on sim-2: {e}\n{}", String::from_utf8_lossy(&out)));
    let sent = String::from_utf8_lossy(&out).to_string();
    let goal_id: u32 = sent
        .split_whitespace()
        .nth(1)
        .and_then(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("no goal id in agv goal's output: {sent}"));
    master.vehicle = "sim-2".into();
    master.mark();
    master.wait("state", "m['driving']", 20.0, None);
    // `agv goal` has exited (its publisher and history gone): a planner killed now takes the
    // goal in force from the launcher's copy, not the fleet adapter's older order goal.
    let planner = pid_of(&vehicles[1].runtime, "planner");
    let stderr = vehicles[1].log.with_extension("stderr");
    let before = std::fs::read_to_string(&stderr).map_or(0, |t| t.len());
    let _ = Command::new("kill")
        .args(["-KILL", &planner.to_string()])
        .status();
    // The restarted planner ends with agv goal's goal in force: from the history it reads at
    // its start, or (when the launcher's copy connects after the fleet adapter's older order
    // goal) as the newer goal that comes next; the older one is then ignored as stale.
    let taken = format!(
        "goal in force taken from the topic's history (published before this planner started) goal_id={goal_id}"
    );
    let new_goal = format!("new goal goal_id={goal_id} ");
    wait_until(
        "the restarted planner takes agv goal's goal from the history",
        Duration::from_secs(20),
        || {
            std::thread::sleep(Duration::from_millis(100));
            std::fs::read_to_string(&stderr).is_ok_and(|t| {
                t.get(before..)
                    .is_some_and(|after| after.contains(&taken) || after.contains(&new_goal))
            })
        },
    );
    println!(
        "figure: sim-2's planner SIGKILLed after agv goal exited: restarted with goal {goal_id} in force"
    );
    let mut out = Vec::new();
    agv_launcher::goal::cancel(Some(&vehicles[1].domain), &mut out)
        .unwrap_or_else(|e| panic!("agv cancel on sim-2: {e}"));
    master.mark();
    let (st, t_cancel) = master.wait("state", "not m['driving']", 10.0, None);
    let stopped = xy(&st);
    std::thread::sleep(Duration::from_millis(1000));
    master.mark();
    let (st, t_later) = master.wait("state", "True", 5.0, None);
    let drift = (xy(&st).0 - stopped.0).hypot(xy(&st).1 - stopped.1);
    assert!(
        drift < 0.05 && (stopped.0 - 1.65).hypot(stopped.1 + 2.0) > 0.3,
        "agv cancel: at {stopped:?}, then moved {drift:.3} m in {:.1} s: {st}",
        t_later - t_cancel
    );
    // `agv status` shows the goal in force: sim-2's is the stop.
    let status = vehicles[1].runtime.join("status.json");
    let mut last = Value::Null;
    let deadline = Instant::now() + Duration::from_secs(10);
    while !(last["goal"]["stop"] == true && last["goal"]["path"] == "Empty") {
        assert!(
            Instant::now() < deadline,
            "no stop goal in sim-2's status file: {}",
            last["goal"]
        );
        std::thread::sleep(Duration::from_millis(100));
        last = std::fs::read_to_string(&status)
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .unwrap_or(Value::Null);
    }
    for serial in serials {
        master.vehicle = serial.to_string();
        let all = master.call(json!({"cmd": "all", "topic": "state"}), 10.0);
        let states = all["messages"].as_array().expect("states");
        assert!(!states.is_empty());
        for st in states {
            let id = st["orderId"].as_str().unwrap_or("?");
            assert!(
                id.is_empty() || id == format!("o-{serial}"),
                "{serial} took another vehicle's order: {st}"
            );
            assert_eq!(st["serialNumber"], serial);
        }
    }
    for v in &mut vehicles {
        v.proc.sigterm_and_wait(Duration::from_secs(30));
    }
    let s = master.call(json!({"cmd": "summary"}), 10.0);
    println!("master: messages per vehicle and topic {}", s["counts"]);
    assert_eq!(
        s["schema_failure_count"], 0,
        "messages that fail the VDA 5050 2.1.0 schemas: {}",
        s["schema_failures"]
    );
    let _ = master.call(json!({"cmd": "quit"}), 10.0);
    drop(mosquitto);
    for v in &vehicles {
        agv_testkit::shm::remove_counter(&v.domain);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
