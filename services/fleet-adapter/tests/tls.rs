//! The fleet adapter over TLS with a client certificate and a user name and password from a
//! file (`fleet.tls_ca`, `tls_cert`, `tls_key`, `credentials_file`), against mosquitto that
//! requires all three; the certificates are made by openssl for the test. No vehicle runs:
//! the adapter alone is enough to connect, publish ONLINE and its state, and go OFFLINE.
//! The master (master.py) connects over TLS too and validates what it receives.

use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use agv_testkit::{Proc, wait_until};
use serde_json::{Value, json};

fn run(what: &str, cmd: &mut Command) {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot run {:?}: {e}", cmd.get_program()));
    assert!(
        out.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A CA, a server certificate for 127.0.0.1 and a client certificate, in `dir`.
fn certificates(dir: &Path) {
    let ssl =
        |what: &str, args: &[&str]| run(what, Command::new("openssl").args(args).current_dir(dir));
    ssl(
        "the CA",
        &[
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-days",
            "2",
            "-subj",
            "/CN=agv-test-ca",
            "-keyout",
            "ca.key",
            "-out",
            "ca.pem",
        ],
    );
    // Version 3 certificates (webpki refuses older ones), for 127.0.0.1 and a client.
    std::fs::write(
        dir.join("server.ext"),
        "basicConstraints=CA:FALSE\nkeyUsage=digitalSignature,keyEncipherment\n\
         extendedKeyUsage=serverAuth\nsubjectAltName=IP:127.0.0.1\n",
    )
    .expect("server.ext");
    std::fs::write(
        dir.join("client.ext"),
        "basicConstraints=CA:FALSE\nkeyUsage=digitalSignature,keyEncipherment\n\
         extendedKeyUsage=clientAuth\n",
    )
    .expect("client.ext");
    for name in ["server", "client"] {
        ssl(
            name,
            &[
                "req",
                "-newkey",
                "rsa:2048",
                "-nodes",
                "-subj",
                &format!("/CN={name}"),
                "-keyout",
                &format!("{name}.key"),
                "-out",
                &format!("{name}.csr"),
            ],
        );
        let mut args = vec![
            "x509",
            "-req",
            "-in",
            &format!("{name}.csr"),
            "-CA",
            "ca.pem",
            "-CAkey",
            "ca.key",
            "-CAcreateserial",
            "-days",
            "2",
            "-out",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        args.push(format!("{name}.pem"));
        args.extend(["-extfile".to_string(), format!("{name}.ext")]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        ssl(name, &args);
    }
}

#[test]
fn vda5050_over_tls_with_a_client_certificate_and_a_password() {
    let dir = agv_testkit::temp_dir("fleet-tls");
    certificates(&dir);
    run(
        "mosquitto_passwd",
        Command::new("mosquitto_passwd")
            .args(["-b", "-c"])
            .arg(dir.join("passwd"))
            .args(["vehicle", "s3cret"]),
    );
    // The master's own account.
    run(
        "mosquitto_passwd",
        Command::new("mosquitto_passwd")
            .arg("-b")
            .arg(dir.join("passwd"))
            .args(["master", "m4ster"]),
    );
    // mosquitto started as root reads its files as the user mosquitto: a test key may be
    // world-readable.
    for f in ["server.key", "passwd"] {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(dir.join(f), std::fs::Permissions::from_mode(0o644))
            .expect("chmod");
    }
    let port = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port");
    let d = dir.display();
    std::fs::write(
        dir.join("mosquitto.conf"),
        format!(
            "listener {port} 127.0.0.1\ncafile {d}/ca.pem\ncertfile {d}/server.pem\nkeyfile {d}/server.key\n\
             require_certificate true\nallow_anonymous false\npassword_file {d}/passwd\npersistence false\n"
        ),
    )
    .expect("mosquitto.conf");
    let mosquitto = ["/usr/sbin/mosquitto", "/usr/bin/mosquitto"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.is_file())
        .expect("mosquitto is not installed: run tests/setup");
    let _broker = Proc::spawn(
        "mosquitto (TLS)",
        Command::new(mosquitto)
            .arg("-c")
            .arg(dir.join("mosquitto.conf"))
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("mosquitto.log")).expect("log")),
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

    // The master, over TLS with its own certificate and account.
    let py = agv_testkit::python::python3(&["paho.mqtt.client", "jsonschema"]);
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut master = Proc::spawn(
        "master.py",
        Command::new(py)
            .arg(here.join("tests/master.py"))
            .args(["127.0.0.1", &port.to_string(), "uagv/v2/agv-gateway/sim-1"])
            .arg(here.join("schemas"))
            .env("MASTER_TLS_CA", dir.join("ca.pem"))
            .env("MASTER_TLS_CERT", dir.join("client.pem"))
            .env("MASTER_TLS_KEY", dir.join("client.key"))
            .env("MASTER_USER", "master")
            .env("MASTER_PASSWORD", "m4ster")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped()),
    );
    let mut stdin = master.child().stdin.take().expect("stdin");
    let mut replies = BufReader::new(master.take_stdout()).lines();
    let mut call = |req: Value| -> Value {
        writeln!(stdin, "{req}").expect("write to master.py");
        stdin.flush().expect("flush");
        // master.py answers every wait within its own timeout; the test's watchdog is nextest's.
        let line = replies.next().expect("a reply").expect("a line");
        serde_json::from_str(&line).expect("JSON")
    };

    // The adapter alone, with the sim configuration's [fleet] plus TLS and credentials.
    std::fs::write(dir.join("credentials"), "vehicle\ns3cret\n").expect("credentials");
    let sim =
        std::fs::read_to_string(agv_testkit::python::repo_root().join("deploy/config/sim.toml"))
            .expect("sim.toml");
    let header = sim
        .lines()
        .find(|l| l.starts_with("[fleet]"))
        .expect("sim.toml has [fleet]");
    let config = sim.replace(
        header,
        &format!(
            "[fleet]\ntls_ca = \"{d}/ca.pem\"\ntls_cert = \"{d}/client.pem\"\ntls_key = \"{d}/client.key\"\n\
             credentials_file = \"{d}/credentials\""
        ),
    );
    std::fs::write(dir.join("vehicle.toml"), config).expect("vehicle.toml");
    let domain = format!("fleettls{}", std::process::id());
    let mut adapter = Proc::spawn(
        "fleet-adapter",
        Command::new(env!("CARGO_BIN_EXE_fleet-adapter"))
            .arg("--config")
            .arg(dir.join("vehicle.toml"))
            .env("AGV_FLEET_BROKER", format!("127.0.0.1:{port}"))
            .env("AGV_IPC_DOMAIN", &domain)
            .current_dir(agv_testkit::python::repo_root())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("fleet-adapter.log")).expect("log")),
    )
    .terminate_on_drop(Duration::from_secs(5));
    let log = || std::fs::read_to_string(dir.join("fleet-adapter.log")).unwrap_or_default();

    let r = call(
        json!({"cmd": "wait", "topic": "connection", "after": -1, "timeout": 30,
                        "expr": "m['connectionState'] == 'ONLINE'"}),
    );
    assert_eq!(r["ok"], true, "no ONLINE over TLS: {r}\n{}", log());
    let r = call(json!({"cmd": "wait", "topic": "state", "after": -1, "timeout": 10}));
    assert_eq!(r["ok"], true, "no state over TLS: {r}\n{}", log());
    let r = call(json!({"cmd": "now"}));
    let mark = r["index"].clone();
    adapter.sigterm_and_wait(Duration::from_secs(10));
    let r = call(
        json!({"cmd": "wait", "topic": "connection", "after": mark, "timeout": 10,
                        "expr": "m['connectionState'] == 'OFFLINE'"}),
    );
    assert_eq!(r["ok"], true, "no OFFLINE: {r}\n{}", log());
    let s = call(json!({"cmd": "summary"}));
    assert_eq!(s["schema_failure_count"], 0, "{}", s["schema_failures"]);
    let _ = call(json!({"cmd": "quit"}));
    assert!(log().contains("tls=true"), "{}", log());
    agv_testkit::shm::remove_counter(&domain);
    let _ = std::fs::remove_dir_all(&dir);
}
