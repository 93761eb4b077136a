//! The Selector: several topics in one WaitSet, per-topic deadlines, stop requests.

use std::process::Stdio;
use std::time::{Duration, Instant};

use agv_ipc::{Bus, DOMAIN_ENV, WaitOutcome, WaitSet, WaitStrategy, Wake};
use agv_ipc_types::{PoseEstimate, WheelOdometry, rig::GroundTruth};
use agv_testkit::{Lines, Proc, child_roles, role_command, shm};

fn domain(tag: &str) -> String {
    format!("s{tag}{}", std::process::id())
}

fn routes_data_and_deadlines(strategy: WaitStrategy, tag: &str) {
    let d = domain(tag);
    let bus = Bus::open_in("selector-test", Some(&d)).unwrap();
    let odom_pub = bus.publisher::<WheelOdometry>().unwrap();
    let pose_pub = bus.publisher::<PoseEstimate>().unwrap();
    let odom = bus.subscriber::<WheelOdometry>().unwrap();
    let pose = bus.subscriber::<PoseEstimate>().unwrap();
    let truth = bus.subscriber::<GroundTruth>().unwrap();

    let ws = WaitSet::new().unwrap();
    let mut sel = ws.selector(strategy);
    let odom_id = sel.attach(&odom, Some(Duration::from_secs(30))).unwrap();
    let pose_id = sel.attach(&pose, None).unwrap();
    // Nobody publishes ground truth here: its deadline must fire.
    let truth_id = sel.attach(&truth, Some(Duration::from_millis(50))).unwrap();
    assert_eq!(sel.topic(truth_id), "agv/v1/ground_truth");

    odom_pub
        .publish(&WheelOdometry {
            sync_counter: 7,
            ..Default::default()
        })
        .unwrap();
    pose_pub.publish(&PoseEstimate::default()).unwrap();

    let (mut odoms, mut poses, mut missed_truth, mut other) = (Vec::new(), 0, 0, 0);
    let deadline = Instant::now() + Duration::from_secs(30);
    while (odoms.is_empty() || poses == 0 || missed_truth == 0) && Instant::now() < deadline {
        let outcome = sel
            .wait(Duration::from_secs(1), |wake| match wake {
                Wake::Data(id) if id == odom_id => {
                    while let Some(s) = odom.try_recv().unwrap() {
                        odoms.push(s.sync_counter);
                    }
                }
                Wake::Data(id) if id == pose_id => {
                    while pose.try_recv().unwrap().is_some() {
                        poses += 1;
                    }
                }
                Wake::Missed(id) if id == truth_id => missed_truth += 1,
                _ => other += 1,
            })
            .unwrap();
        assert_ne!(outcome, WaitOutcome::Shutdown);
    }
    assert_eq!(odoms, vec![7]);
    assert_eq!(poses, 1);
    assert!(missed_truth >= 1);
    assert_eq!(
        other, 0,
        "no data on ground truth, no missed odometry deadline"
    );
    // Nothing queued and no deadline due soon: a short wait times out.
    let outcome = sel.wait(Duration::from_millis(10), |_| {}).unwrap();
    assert!(matches!(outcome, WaitOutcome::TimedOut | WaitOutcome::Woke));
    drop(sel);
    drop((odom, pose, truth, odom_pub, pose_pub, bus));
    let _ = agv_ipc::cleanup_domain(Some(&d));
}

#[test]
fn blocking_selector_routes_data_and_reports_missed_deadlines() {
    routes_data_and_deadlines(WaitStrategy::Block, "block");
}

#[test]
fn spinning_selector_routes_data_and_reports_missed_deadlines() {
    routes_data_and_deadlines(
        WaitStrategy::SpinThenBlock(Duration::from_micros(200)),
        "spin",
    );
}

#[test]
fn spin_window_selector_routes_data_and_reports_missed_deadlines() {
    routes_data_and_deadlines(
        WaitStrategy::SpinWindow {
            period: Duration::from_millis(10),
            lead: Duration::from_micros(500),
        },
        "window",
    );
}

/// A paced topic (a sample every 10 ms from another thread) through a `SpinWindow`
/// selector: every sample arrives, in order, none lost, and a wait with nothing due times
/// out.
#[test]
fn spin_window_selector_takes_every_sample_of_a_paced_topic() {
    let d = domain("pace");
    let bus = Bus::open_in("selector-pace", Some(&d)).unwrap();
    let odom = bus.subscriber::<WheelOdometry>().unwrap();
    let ws = WaitSet::new().unwrap();
    let mut sel = ws.selector(WaitStrategy::SpinWindow {
        period: Duration::from_millis(10),
        lead: Duration::from_micros(500),
    });
    let id = sel.attach(&odom, None).unwrap();
    let d2 = d.clone();
    let publisher = std::thread::spawn(move || {
        let bus = Bus::open_in("selector-pace-pub", Some(&d2)).unwrap();
        let p = bus.publisher::<WheelOdometry>().unwrap();
        // Let the subscriber connect before the first sample (history 0).
        std::thread::sleep(Duration::from_millis(50));
        for i in 0..20 {
            p.publish(&WheelOdometry {
                sync_counter: i,
                ..Default::default()
            })
            .unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
    });
    let mut got = Vec::new();
    let watchdog = Instant::now() + Duration::from_secs(30);
    while got.len() < 20 && Instant::now() < watchdog {
        sel.wait(Duration::from_millis(200), |wake| {
            if wake == Wake::Data(id) {
                while let Some(s) = odom.try_recv().unwrap() {
                    got.push(s.sync_counter);
                }
            }
        })
        .unwrap();
    }
    publisher.join().unwrap();
    assert_eq!(got, (0..20).collect::<Vec<u32>>());
    assert_eq!(odom.lost(), 0);
    // The publisher is gone (joined: every notification it made has been sent). The last
    // wake may have taken two samples, leaving one sample's notification pending (a machine
    // under load delays the waiter): consume it, then the next wait (its window passed) has
    // nothing due and times out.
    odom.drain_events();
    let outcome = sel.wait(Duration::from_millis(30), |_| {}).unwrap();
    assert_eq!(outcome, WaitOutcome::TimedOut);
    drop(sel);
    drop((odom, bus));
    let _ = agv_ipc::cleanup_domain(Some(&d));
}

/// `send_with` queues without waking; `notify` wakes once for everything queued.
#[test]
fn send_with_queues_without_waking_and_notify_wakes_once() {
    let d = domain("burst");
    let bus = Bus::open_in("selector-burst", Some(&d)).unwrap();
    let p = bus.publisher::<WheelOdometry>().unwrap();
    let odom = bus.subscriber::<WheelOdometry>().unwrap();
    let ws = WaitSet::new().unwrap();
    let mut sel = ws.selector(WaitStrategy::Block);
    let id = sel.attach(&odom, None).unwrap();
    for i in 0..3 {
        p.send_with(|s| s.sync_counter = i).unwrap();
    }
    let mut wakes = 0;
    let outcome = sel.wait(Duration::from_millis(50), |_| wakes += 1).unwrap();
    assert_eq!(
        outcome,
        WaitOutcome::TimedOut,
        "no event for queued samples"
    );
    assert_eq!(wakes, 0);
    p.notify().unwrap();
    let mut got = Vec::new();
    let outcome = sel
        .wait(Duration::from_secs(5), |wake| {
            wakes += 1;
            assert_eq!(wake, Wake::Data(id));
            while let Some(s) = odom.try_recv().unwrap() {
                got.push(s.sync_counter);
            }
        })
        .unwrap();
    assert_eq!(outcome, WaitOutcome::Woke);
    assert_eq!((wakes, got), (1, vec![0, 1, 2]));
    drop(sel);
    drop((odom, p, bus));
    let _ = agv_ipc::cleanup_domain(Some(&d));
}

/// A polling subscriber receives every sample but has no listener: the publisher does not
/// notify it, and it cannot be attached to a WaitSet.
#[test]
fn a_polling_subscriber_receives_without_a_listener() {
    let d = domain("poll");
    let bus = Bus::open_in("selector-poll", Some(&d)).unwrap();
    let p = bus.publisher::<WheelOdometry>().unwrap();
    let polled = bus.polling_subscriber::<WheelOdometry>().unwrap();
    assert!(!polled.listens());
    assert_eq!(bus.listeners::<WheelOdometry>().unwrap(), 0);
    let woken = bus.subscriber::<WheelOdometry>().unwrap();
    assert!(woken.listens());
    assert_eq!(bus.listeners::<WheelOdometry>().unwrap(), 1);
    p.publish(&WheelOdometry {
        sync_counter: 7,
        ..WheelOdometry::default()
    })
    .unwrap();
    assert_eq!(polled.try_recv().unwrap().map(|s| s.sync_counter), Some(7));
    assert_eq!(woken.try_recv().unwrap().map(|s| s.sync_counter), Some(7));
    // recv_timeout polls until the timeout: nothing comes.
    assert!(
        polled
            .recv_timeout(Duration::from_millis(5))
            .unwrap()
            .is_none()
    );
    let ws = WaitSet::new().unwrap();
    let mut sel = ws.selector(WaitStrategy::Block);
    let e = sel.attach(&polled, None).unwrap_err();
    assert!(
        e.to_string()
            .contains("a polling subscriber has no event to wait on"),
        "{e}"
    );
    drop(sel);
    drop((polled, woken, p, bus));
    let _ = agv_ipc::cleanup_domain(Some(&d));
}

// The child process: this test binary re-executed as `waiter` (`AGV_TEST_ROLE`).
child_roles! { "waiter" => waiter }

/// Child role: waits in a Selector until SIGTERM, then reports how the wait ended.
fn waiter() -> i32 {
    let bus = Bus::open("selector-waiter").unwrap();
    let odom = bus.subscriber::<WheelOdometry>().unwrap();
    let ws = WaitSet::new().unwrap();
    let mut sel = ws.selector(WaitStrategy::Block);
    sel.attach(&odom, None).unwrap();
    println!("READY");
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(60) {
        // This runs on the child's only thread (before libtest's `main`), so SIGTERM
        // interrupts the wait itself; a stop that lands between waits is seen by the next.
        if sel.wait(Duration::from_millis(500), |_| {}).unwrap() == WaitOutcome::Shutdown {
            println!("SHUTDOWN");
            return 0;
        }
    }
    println!("WATCHDOG");
    1
}

#[test]
fn sigterm_ends_a_blocking_wait_with_shutdown() {
    const WATCHDOG: Duration = Duration::from_secs(60);
    let d = domain("term");
    let mut child = Proc::spawn(
        "waiter",
        role_command("waiter")
            .env(DOMAIN_ENV, &d)
            .stdout(Stdio::piped()),
    );
    let mut out = Lines::read("the waiter's stdout", child.take_stdout());
    out.next_with("READY", WATCHDOG);
    // Give it time to block in the WaitSet, then ask it to stop.
    std::thread::sleep(Duration::from_millis(200));
    child.sigterm();
    out.next_with("SHUTDOWN", WATCHDOG);
    let status = child.wait(WATCHDOG);
    assert!(status.success(), "{status}");
    // The stopped process left nothing in shared memory.
    shm::assert_clean(&d);
    let _ = agv_ipc::cleanup_domain(Some(&d));
}

#[test]
fn file_descriptors_and_ticks_wake_the_selector() {
    use agv_ipc::FdSource;
    use std::io::{Read, Write};
    use std::os::unix::net::UnixStream;

    let (mut tx, mut rx) = UnixStream::pair().unwrap();
    let source = FdSource::new(&rx, "test socket").unwrap();
    let ws = WaitSet::new().unwrap();
    let mut sel = ws.selector(WaitStrategy::Block);
    let fd_id = sel.attach(&source, None).unwrap();
    let tick_id = sel.attach_interval(Duration::from_millis(20)).unwrap();
    assert_eq!(sel.topic(fd_id), "test socket");
    assert_eq!(sel.topic(tick_id), "");

    let (mut ticks, mut bytes) = (0, Vec::new());
    let deadline = Instant::now() + Duration::from_secs(30);
    tx.write_all(b"x").unwrap();
    while (ticks < 3 || bytes.is_empty()) && Instant::now() < deadline {
        sel.wait(Duration::from_secs(1), |wake| match wake {
            Wake::Tick(id) if id == tick_id => ticks += 1,
            Wake::Data(id) if id == fd_id => {
                let mut b = [0u8; 1];
                rx.read_exact(&mut b).unwrap();
                bytes.push(b[0]);
            }
            other => panic!("unexpected {other:?}"),
        })
        .unwrap();
    }
    assert!(ticks >= 3, "{ticks} ticks");
    assert_eq!(bytes, b"x");
}

/// A subscriber that starts after the last sample of a topic with history (a controller
/// restarted after the planner published its path) gets that sample, and is woken for it,
/// once the publisher updates its connections; before that it has nothing (iceoryx2 hands
/// the history over on the publisher's side only).
#[test]
fn a_late_subscriber_is_woken_with_the_history_when_the_publisher_updates_its_connections() {
    use agv_ipc_types::Path;
    let d = domain("late");
    let bus = Bus::open_in("selector-test", Some(&d)).unwrap();
    let path_pub = bus.publisher::<Path>().unwrap();
    path_pub
        .publish_with(|p| {
            p.plan_id = 42;
        })
        .unwrap();
    // Nothing is sent after this subscriber connects.
    let late = bus.subscriber::<Path>().unwrap();
    let ws = WaitSet::new().unwrap();
    let mut sel = ws.selector(WaitStrategy::Block);
    let id = sel.attach(&late, None).unwrap();
    assert!(
        late.try_recv().unwrap().is_none(),
        "history before the publisher updated its connections"
    );
    let mut woken = 0;
    let _ = sel.wait(Duration::from_millis(50), |wake| {
        if wake == Wake::Data(id) {
            woken += 1;
        }
    });
    assert_eq!(woken, 0, "woken without a sample");

    path_pub.update_connections().unwrap();
    let got = plans_woken_for(&sel, id, &late);
    assert_eq!(got, vec![42], "the history, once, through the WaitSet");
    // A second update with no new subscriber neither resends nor wakes.
    path_pub.update_connections().unwrap();
    assert!(late.try_recv().unwrap().is_none());
    drop(sel);
    // One subscriber leaves and another joins between two updates (a restarted process):
    // as many subscribers as before, and still the new one is woken with the history.
    drop(late);
    let again = bus.subscriber::<Path>().unwrap();
    let ws2 = WaitSet::new().unwrap();
    let mut sel2 = ws2.selector(WaitStrategy::Block);
    let id2 = sel2.attach(&again, None).unwrap();
    path_pub.update_connections().unwrap();
    let got = plans_woken_for(&sel2, id2, &again);
    assert_eq!(got, vec![42], "the replacement subscriber was not woken");
    drop(sel2);
    drop((again, path_pub, bus));
    let _ = agv_ipc::cleanup_domain(Some(&d));
}

/// The plan ids `sub` holds once `sel` wakes for it (watchdog 30 s: empty if never woken).
fn plans_woken_for(
    sel: &agv_ipc::Selector<'_, '_>,
    id: agv_ipc::TopicId,
    sub: &agv_ipc::Subscriber<agv_ipc_types::Path>,
) -> Vec<u32> {
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while got.is_empty() && Instant::now() < deadline {
        sel.wait(Duration::from_secs(1), |wake| {
            if wake == Wake::Data(id) {
                while let Some(p) = sub.try_recv().unwrap() {
                    got.push(p.plan_id);
                }
            }
        })
        .unwrap();
    }
    got
}
