//! agv-sim as a user starts it (issue 18) and its hardware faults (issue 14), as a process:
//! alone with a world it runs on the simulator's configuration and leaves no NAV200 link
//! behind; its LMS151 measures from power-up, so a client that only subscribes gets scans;
//! a scheduled scanner drop closes the client's connection, reported on the rig's topic.

use std::io::{ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use agv_ipc::{Bus, DOMAIN_ENV};
use agv_ipc_types::{rig::RigFault, rig::RigFaultKind, rig::RigFaultPhase};
use agv_testkit::{Lines, Proc, recv_until};

const WATCHDOG: Duration = Duration::from_secs(30);

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// agv-sim from the repository root with `args`, in domain `domain`, its output read.
fn agv_sim(domain: &str, args: &[&str]) -> (Proc, Lines, Lines) {
    let mut p = Proc::spawn(
        "agv-sim",
        Command::new(env!("CARGO_BIN_EXE_agv-sim"))
            .args(args)
            .current_dir(repo())
            .env(DOMAIN_ENV, domain)
            .env_remove("AGV_SIM_FAULTS")
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    )
    .terminate_on_drop(Duration::from_secs(5));
    let out = Lines::read("agv-sim stdout", p.take_stdout());
    let err = Lines::read("agv-sim stderr", p.take_stderr());
    (p, out, err)
}

/// Reads from `stream` until `needle` has come `times` times (or the stream ends: false).
fn read_until(stream: &mut TcpStream, needle: &[u8], times: usize, watchdog: Duration) -> bool {
    stream
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let deadline = Instant::now() + watchdog;
    let mut seen = Vec::new();
    let mut buf = [0u8; 8192];
    loop {
        assert!(
            Instant::now() < deadline,
            "{times} x {:?} not received within {watchdog:?}",
            String::from_utf8_lossy(needle)
        );
        match stream.read(&mut buf) {
            Ok(0) => return false,
            Ok(n) => seen.extend_from_slice(&buf[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => return false,
        }
        if seen.windows(needle.len()).filter(|w| *w == needle).count() >= times {
            return true;
        }
    }
}

/// `agv-sim --world FILE` with nothing else (but free laser ports) runs: the drives on the
/// simulator's user-space CAN bus, the NAV200 at the simulator's link; at its end the link
/// is gone (it pointed at the process's pty).
#[test]
fn agv_sim_alone_runs_on_the_simulators_configuration_and_removes_its_link() {
    let domain = format!("rig-alone{}", std::process::id());
    let (b, a) = (free_port().to_string(), free_port().to_string());
    let (b, a) = (format!("127.0.0.1:{b}"), format!("127.0.0.1:{a}"));
    let (mut p, out, _err) = agv_sim(
        &domain,
        &[
            "--world",
            "services/world/worlds/paper-hall.toml",
            "--laser-cola-b",
            &b,
            "--laser-cola-a",
            &a,
            "--duration",
            "1.0",
        ],
    );
    let drives = out.wait_for("agv-sim: drives", WATCHDOG);
    assert!(drives.contains("on user:sim"), "{drives}");
    let nav = out.wait_for("agv-sim: NAV200 on", WATCHDOG);
    let link = nav.rsplit("linked at ").next().unwrap().trim().to_string();
    assert_eq!(link, "/tmp/agv-sim-nav200", "{nav}");
    let status = p.wait(WATCHDOG);
    assert!(
        status.success(),
        "agv-sim failed: {status:?}\n{:?}",
        out.all()
    );
    assert!(
        std::fs::symlink_metadata(&link).is_err(),
        "{link} left behind after agv-sim ended"
    );
    let _ = agv_ipc::cleanup_domain(Some(&domain));
}

/// A minimal LMS1xx client sends only `sEN LMDscandata 1` and gets scans (the device
/// measures from power-up); a scanner drop scheduled at 1.5 s closes its connection, the
/// event is on the rig's topic, and a new connection streams again.
#[test]
fn a_subscription_alone_streams_and_a_scanner_drop_closes_the_connection() {
    let domain = format!("rig-drop{}", std::process::id());
    let bus = Bus::open_in("rig-test", Some(&domain)).unwrap();
    let events = bus.subscriber::<RigFault>().unwrap();
    let (b, a) = (free_port().to_string(), free_port().to_string());
    let (b, a) = (format!("127.0.0.1:{b}"), format!("127.0.0.1:{a}"));
    let dir = agv_testkit::temp_dir("rig-drop");
    let cfg = dir.join("vehicle.toml");
    std::fs::write(
        &cfg,
        format!(
            "schema_version = 1\n[devices.can]\ninterface = \"user:rig\"\n[devices.nav200]\nport = \"{}\"\n",
            dir.join("nav200.pty").display()
        ),
    )
    .unwrap();
    let (mut p, out, _err) = agv_sim(
        &domain,
        &[
            "--world",
            "services/world/worlds/paper-hall.toml",
            "--config",
            cfg.to_str().unwrap(),
            "--laser-cola-b",
            &b,
            "--laser-cola-a",
            &a,
            "--fault",
            "scanner-drop@1.5",
            "--fault-origin",
            "start",
            "--duration",
            "20",
        ],
    );
    out.wait_for("agv-sim: drives", WATCHDOG);
    let subscribe = b"\x02sEN LMDscandata 1\x03";
    let scan = b"sSN LMDscandata";
    let connect = || {
        let deadline = Instant::now() + WATCHDOG;
        loop {
            match TcpStream::connect(&a) {
                Ok(s) => return s,
                Err(e) => {
                    assert!(Instant::now() < deadline, "cannot connect to {a}: {e}");
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
        }
    };
    let mut s = connect();
    s.write_all(subscribe).unwrap();
    assert!(
        read_until(&mut s, scan, 3, WATCHDOG),
        "the connection ended before 3 scans"
    );
    // The drop: the stream ends (scans stop, the socket closes).
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < WATCHDOG, "the connection was not dropped");
        if !read_until(&mut s, scan, 1, WATCHDOG) {
            break;
        }
    }
    let e = recv_until(
        &events,
        "the scanner drop on the rig's topic",
        WATCHDOG,
        |e| e.phase() == Some(RigFaultPhase::Started),
    );
    assert_eq!(e.kind(), Some(RigFaultKind::ScannerDrop), "{e:?}");
    assert!(
        (e.sim_time_s - 1.5).abs() < 0.05,
        "dropped at sim time {} s, scheduled at 1.5 s",
        e.sim_time_s
    );
    // A new client streams again.
    let mut s = connect();
    s.write_all(subscribe).unwrap();
    assert!(
        read_until(&mut s, scan, 3, WATCHDOG),
        "no scans after the reconnection"
    );
    drop(s);
    p.sigterm_and_wait(WATCHDOG);
    assert!(std::fs::symlink_metadata(dir.join("nav200.pty")).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The NAV200 answers with random bytes while a `nav200-garbage` fault lasts, and with its
/// replies before and after it.
#[test]
fn the_nav200_answers_garbage_while_the_fault_lasts() {
    use agv_ipc::clock::monotonic_ns;
    use agv_nav200::{ByteOrder, Deframer, Reply, Request};

    let domain = format!("rig-nav{}", std::process::id());
    let bus = Bus::open_in("rig-test", Some(&domain)).unwrap();
    let events = bus.subscriber::<RigFault>().unwrap();
    let (b, a) = (free_port().to_string(), free_port().to_string());
    let (b, a) = (format!("127.0.0.1:{b}"), format!("127.0.0.1:{a}"));
    let dir = agv_testkit::temp_dir("rig-nav");
    let link = dir.join("nav200.pty");
    let cfg = dir.join("vehicle.toml");
    std::fs::write(
        &cfg,
        format!(
            "schema_version = 1\n[devices.can]\ninterface = \"user:rignav\"\n[devices.nav200]\nport = \"{}\"\n",
            link.display()
        ),
    )
    .unwrap();
    let (mut p, out, _err) = agv_sim(
        &domain,
        &[
            "--world",
            "services/world/worlds/paper-hall.toml",
            "--config",
            cfg.to_str().unwrap(),
            "--laser-cola-b",
            &b,
            "--laser-cola-a",
            &a,
            "--fault",
            "nav200-garbage@2+1.5",
            "--fault-origin",
            "start",
            "--duration",
            "20",
        ],
    );
    out.wait_for("agv-sim: NAV200 on", WATCHDOG);
    let mut port = serialport::new(link.to_str().unwrap(), 19_200)
        .timeout(Duration::from_millis(150))
        .open()
        .expect("the NAV200's pty");
    let request = Request::Version.to_frame(ByteOrder::Little);
    // Monotonic ns of each valid reply, and of each read that brought bytes but no valid
    // reply.
    let (mut valid, mut invalid): (Vec<u64>, Vec<u64>) = (Vec::new(), Vec::new());
    let mut deframer = Deframer::new();
    let (mut started_ns, mut ended_ns) = (None, None);
    let deadline = Instant::now() + WATCHDOG;
    while ended_ns.is_none_or(|e| valid.last().is_none_or(|&t| t < e + 1_000_000_000)) {
        assert!(
            Instant::now() < deadline,
            "no end of the fault or no reply after it"
        );
        port.write_all(request.as_bytes()).unwrap();
        let mut buf = [0u8; 64];
        if let Ok(n) = port.read(&mut buf)
            && n > 0
        {
            let now = monotonic_ns();
            let good = deframer
                .push(&buf[..n])
                .filter(|f| {
                    f.as_ref()
                        .is_ok_and(|f| Reply::parse(f.as_bytes(), ByteOrder::Little).is_ok())
                })
                .count();
            if good > 0 {
                valid.push(now);
            } else {
                invalid.push(now);
            }
        }
        while let Ok(Some(e)) = events.try_recv() {
            assert_eq!(e.kind(), Some(RigFaultKind::Nav200Garbage), "{e:?}");
            match e.phase() {
                Some(RigFaultPhase::Started) => started_ns = Some(e.header.origin_ns),
                Some(RigFaultPhase::Ended) => ended_ns = Some(e.header.origin_ns),
                _ => {}
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let (start, end) = (started_ns.expect("a start event"), ended_ns.unwrap());
    assert!(
        (end - start) as f64 / 1e9 > 1.4,
        "the fault lasted {} s",
        (end - start) as f64 / 1e9
    );
    // A margin of 0.2 s each side for a reply in flight.
    let margin = 200_000_000;
    let inside = |t: &&u64| **t > start + margin && **t + margin < end;
    assert!(
        valid.iter().any(|&t| t + margin < start),
        "no valid reply before the fault: {valid:?}"
    );
    assert_eq!(
        valid.iter().filter(inside).count(),
        0,
        "valid replies during the fault ({start}..{end}): {valid:?}"
    );
    assert!(
        invalid.iter().filter(inside).count() >= 3,
        "no garbage during the fault ({start}..{end}): {invalid:?}"
    );
    assert!(
        valid.iter().any(|&t| t > end + margin),
        "no valid reply after the fault: {valid:?}"
    );
    drop(port);
    p.sigterm_and_wait(WATCHDOG);
    let _ = std::fs::remove_dir_all(&dir);
}
