//! The IPC layer between separate OS processes.
//!
//! The test binary re-executes itself (`AGV_TEST_ROLE` selects the role, played by
//! the ELF constructor [`child_roles!`] declares, before libtest starts) so that publisher and subscriber are distinct processes with their own address spaces. Each test runs in a
//! domain of its own, so tests never see each other's samples. Every wait has a watchdog.

use std::process::Stdio;
use std::time::{Duration, Instant};

use agv_ipc::{Bus, DOMAIN_ENV, WaitOutcome, WaitSet, WaitStrategy, Wake};
use agv_ipc_types::{Goal, LASER_MAX_BEAMS, LaserScan};
use agv_testkit::{Lines, Proc, child_roles, role_command, shm};

const SAMPLES: u32 = 10_000;
const WATCHDOG: Duration = Duration::from_secs(120);

/// Value of beam `b` of scan `i`, so the receiver can check the payload, not only the header.
fn beam(i: u32, b: usize) -> f32 {
    (i % 1000) as f32 * 0.01 + b as f32 * 0.001
}

fn fill(scan: &mut LaserScan, i: u32) {
    scan.scan_counter = i;
    scan.count = LASER_MAX_BEAMS as u32;
    for (b, r) in scan.ranges.iter_mut().enumerate() {
        *r = beam(i, b);
    }
    scan.intensities[LASER_MAX_BEAMS - 1] = (i % 65_536) as u16;
}

/// A child process of this test binary, its stdout read line by line with a deadline.
struct Peer {
    proc: Proc,
    lines: Lines,
}

impl Peer {
    fn spawn(role: &str, domain: &str) -> Peer {
        let mut proc = Proc::spawn(
            role,
            role_command(role)
                .env(DOMAIN_ENV, domain)
                .stdout(Stdio::piped())
                .stderr(Stdio::inherit()),
        );
        let lines = Lines::read(format!("{role}'s stdout"), proc.take_stdout());
        Peer { proc, lines }
    }

    /// The first line containing `prefix` (after the one the previous call returned), from
    /// `prefix` on, within the watchdog.
    fn expect_line(&mut self, prefix: &str) -> String {
        let line = self.lines.next_with(prefix, WATCHDOG);
        let at = line.find(prefix).unwrap_or(0);
        line[at..].to_string()
    }

    fn wait(&mut self) -> std::process::ExitStatus {
        self.proc.wait(WATCHDOG)
    }

    fn sigkill(&mut self) {
        // Reaped: a zombie still looks alive to iceoryx2's dead-node detection.
        self.proc.kill();
    }

    fn sigterm(&self) {
        self.proc.sigterm();
    }
}

fn field(line: &str, key: &str) -> u64 {
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(key).and_then(|v| v.strip_prefix('=')))
        .unwrap_or_else(|| panic!("no {key}= in {line:?}"))
        .parse()
        .unwrap_or_else(|_| panic!("bad {key} in {line:?}"))
}

/// Address ranges of this process's mappings of files under /dev/shm.
fn shm_mappings() -> Vec<(usize, usize)> {
    let maps = std::fs::read_to_string("/proc/self/maps").expect("read /proc/self/maps");
    maps.lines()
        .filter(|l| l.contains("/dev/shm/"))
        .filter_map(|l| {
            let range = l.split_whitespace().next()?;
            let (a, b) = range.split_once('-')?;
            Some((
                usize::from_str_radix(a, 16).ok()?,
                usize::from_str_radix(b, 16).ok()?,
            ))
        })
        .collect()
}

/// Subscriber role: receives SAMPLES scans, woken by the event, and checks each in place.
fn run_subscriber() -> i32 {
    let bus = Bus::open("test-subscriber").expect("bus");
    let scans = bus.subscriber::<LaserScan>().expect("scan subscriber");
    // The ack travels on the Goal topic of this private domain: goal_id = scans received.
    let ack = bus.publisher::<Goal>().expect("ack publisher");
    let ws = WaitSet::new().expect("waitset");
    let mut sel = ws.selector(WaitStrategy::Block);
    let id = sel
        .attach(&scans, Some(Duration::from_secs(5)))
        .expect("attach");
    let maps = shm_mappings();
    println!("READY");

    let (mut received, mut out_of_order, mut bad_payload, mut not_shm) = (0u32, 0u32, 0u32, 0u32);
    let (mut wakes, mut missed) = (0u32, 0u32);
    let deadline = Instant::now() + WATCHDOG;
    while received < SAMPLES && Instant::now() < deadline {
        let outcome = sel
            .wait(Duration::from_secs(1), |wake| match wake {
                Wake::Data(w) if w == id => {
                    wakes += 1;
                    while let Some(scan) = scans.try_recv().expect("receive") {
                        if scan.header.seq != u64::from(received) || scan.scan_counter != received {
                            out_of_order += 1;
                        }
                        let ok = scan.count as usize == LASER_MAX_BEAMS
                            && scan.ranges[0] == beam(received, 0)
                            && scan.ranges[LASER_MAX_BEAMS - 1]
                                == beam(received, LASER_MAX_BEAMS - 1)
                            && scan.intensities[LASER_MAX_BEAMS - 1] == (received % 65_536) as u16;
                        if !ok {
                            bad_payload += 1;
                        }
                        let at = scan.payload_address();
                        let maps = if maps.iter().any(|&(a, b)| at >= a && at < b) {
                            &maps
                        } else {
                            &shm_mappings()
                        };
                        if !maps.iter().any(|&(a, b)| at >= a && at < b) {
                            not_shm += 1;
                        }
                        received += 1;
                    }
                }
                Wake::Missed(_) => missed += 1,
                Wake::Data(_) | Wake::Tick(_) => {}
            })
            .expect("wait");
        if outcome == WaitOutcome::Shutdown {
            break;
        }
        ack.publish(&Goal {
            goal_id: received,
            ..Goal::default()
        })
        .expect("ack");
    }
    println!(
        "RESULT received={received} out_of_order={out_of_order} bad_payload={bad_payload} not_shm={not_shm} lost={} wakes={wakes} missed={missed}",
        scans.lost()
    );
    0
}

/// Publisher role for the restart test: publishes a scan every millisecond until SIGTERM.
fn run_forever_publisher() -> i32 {
    let bus = Bus::open("test-publisher").expect("bus");
    let scans = bus.publisher::<LaserScan>().expect("scan publisher");
    println!("READY removed={}", bus.cleanup_report().removed);
    let deadline = Instant::now() + WATCHDOG;
    let mut i = 0;
    while Instant::now() < deadline {
        if agv_ipc::shutdown_requested() {
            println!("STOPPED sent={i}");
            return 0;
        }
        scans.publish_with(|s| fill(s, i)).expect("publish");
        i += 1;
        std::thread::sleep(Duration::from_millis(1));
    }
    println!("WATCHDOG");
    1
}

child_roles! {
    "subscriber" => run_subscriber,
    "forever-publisher" => run_forever_publisher,
}

fn test_domain(tag: &str) -> String {
    format!("t{tag}{}", std::process::id())
}

#[test]
fn ten_thousand_scans_arrive_in_order_zero_copy_woken_by_the_event() {
    let domain = test_domain("scan");
    let bus = Bus::open_in("test-publisher", Some(&domain)).expect("bus");
    let scans = bus.publisher::<LaserScan>().expect("publisher");
    let acks = bus.subscriber::<Goal>().expect("ack subscriber");
    let mut sub = Peer::spawn("subscriber", &domain);
    sub.expect_line("READY");

    // Keep at most BUFFER - 1 scans in flight: the test is about delivery, so the
    // publisher must not outrun the subscriber's queue (which would count as `lost`).
    let window = <LaserScan as agv_ipc_types::service::Topic>::BUFFER as u32 - 1;
    let mut acked = 0u32;
    let deadline = Instant::now() + WATCHDOG;
    for i in 0..SAMPLES {
        while i - acked >= window {
            assert!(
                Instant::now() < deadline,
                "subscriber stopped acknowledging at {acked}"
            );
            if let Some(a) = acks.recv_timeout(Duration::from_millis(100)).expect("ack") {
                acked = acked.max(a.goal_id);
            }
        }
        let reached = scans.publish_with(|s| fill(s, i)).expect("publish");
        assert_eq!(reached, 1, "scan {i} reached {reached} subscribers");
    }
    let result = sub.expect_line("RESULT");
    let status = sub.wait();
    println!("{result}");
    assert!(status.success(), "subscriber exited with {status}");
    assert_eq!(field(&result, "received"), u64::from(SAMPLES), "{result}");
    assert_eq!(field(&result, "out_of_order"), 0, "{result}");
    assert_eq!(field(&result, "bad_payload"), 0, "{result}");
    assert_eq!(field(&result, "not_shm"), 0, "{result}");
    assert_eq!(field(&result, "lost"), 0, "{result}");
    let wakes = field(&result, "wakes");
    assert!(wakes > 0 && wakes <= u64::from(SAMPLES), "{result}");
    drop((scans, acks, bus));
    shm::assert_clean(&domain);
}

#[test]
fn a_killed_publisher_is_replaced_without_manual_cleanup() {
    let domain = test_domain("kill");
    let bus = Bus::open_in("test-subscriber", Some(&domain)).expect("bus");
    let scans = bus.subscriber::<LaserScan>().expect("subscriber");

    let receive = |n: u32| -> Vec<u64> {
        let deadline = Instant::now() + WATCHDOG;
        let mut seqs = Vec::new();
        while seqs.len() < n as usize {
            assert!(
                Instant::now() < deadline,
                "only {} scans within {WATCHDOG:?}",
                seqs.len()
            );
            if let Some(s) = scans
                .recv_timeout(Duration::from_millis(100))
                .expect("receive")
            {
                seqs.push(s.header.seq);
            }
        }
        seqs
    };

    let mut first = Peer::spawn("forever-publisher", &domain);
    first.expect_line("READY");
    let from_first = receive(50);
    assert!(from_first.windows(2).all(|w| w[1] > w[0]), "{from_first:?}");
    first.sigkill();

    let mut second = Peer::spawn("forever-publisher", &domain);
    let ready = second.expect_line("READY");
    assert!(
        field(&ready, "removed") >= 1,
        "the new publisher should have removed the killed one's resources: {ready}"
    );
    // Skip what the first publisher left queued; the second one's count starts again.
    let seqs = receive(200);
    let restart = seqs.windows(2).position(|w| w[1] < w[0]);
    let tail = &seqs[restart.map_or(0, |p| p + 1)..];
    assert!(
        tail.len() >= 50,
        "too few scans from the new publisher: {seqs:?}"
    );
    assert!(tail.windows(2).all(|w| w[1] > w[0]), "{tail:?}");

    second.sigterm();
    let stopped = second.expect_line("STOPPED");
    let status = second.wait();
    assert!(
        status.success(),
        "publisher did not stop cleanly on SIGTERM: {status} {stopped}"
    );
    drop((scans, bus));
    shm::assert_clean(&domain);
}
