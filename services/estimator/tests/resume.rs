//! The estimator's start and restart in simulated time, no process ([`Node::start`]): a
//! checkpoint taken back after a gap in which the vehicle drove on (the motion from the
//! encoders), refused when corrupt, foreign or old (never the configured pose then:
//! Initialising until an InitialPose or a NAV200 fix), unusable after a can-driver restart,
//! the first start at the configured pose, and the checkpoint's rate.

use agv_estimator::checkpoint::{DecodeError, Identity};
use agv_estimator::{Event, Found, NavOutcome, Node, NodeParams, PoseOutcome, Refusal, Start};
use agv_ipc_types::{InitialPose, NavPose, PoseEstimate, PoseReason, PoseStatus};
use agv_model::{Twist, wrap_angle};

#[path = "support/vehicle.rs"]
mod vehicle;

use vehicle::*;

/// A node that drove 4 s from the start, and a checkpoint of it.
fn run_and_checkpoint(c: &agv_config::Config) -> (Vehicle, Node, Vec<u8>) {
    let mut v = Vehicle::new(c);
    let (mut node, start) = Node::start(
        NodeParams::from_config(c),
        identity(c),
        v.stamp,
        Found::Missing,
    )
    .unwrap();
    assert_eq!(start, Start::FirstStart { pose: START });
    let p = drive(&mut v, &mut node, c, 0, 400);
    assert_eq!(p.status(), Some(PoseStatus::Tracking), "{p:?}");
    assert!(
        distance(pose_of(&p), v.truth) < 0.02,
        "{p:?} vs {:?}",
        v.truth
    );
    let mut buf = Vec::new();
    // The period has passed since the first checkpoint of the drive: one now.
    assert!(node.checkpoint(v.stamp, &mut buf));
    assert!(!buf.is_empty());
    (v, node, buf)
}

#[test]
fn a_restart_continues_from_the_checkpoint_with_the_motion_of_the_gap() {
    let c = config();
    let (mut v, dead, buf) = run_and_checkpoint(&c);
    let landmarks = dead.ekf().landmark_count();
    assert!(landmarks >= 4, "{landmarks}");
    // The estimator dies; the vehicle drives on 0.8 s (its controller would stop it: here
    // it does not, the harder case), turning.
    for k in 400..480 {
        v.step(twist_at(k));
    }
    let (mut node, start) = Node::start(
        NodeParams::from_config(&c),
        identity(&c),
        v.stamp,
        Found::Bytes(&buf),
    )
    .unwrap();
    let Start::Resuming {
        age_s,
        landmarks: l,
        ..
    } = start
    else {
        panic!("{start:?}");
    };
    assert_eq!(l, landmarks);
    assert!((age_s - 0.8).abs() < 0.01, "{age_s}");
    assert!(!node.has_pose());
    // Before the first odometry: Initialising, no odometry yet.
    let p = node.on_missed_odometry(v.stamp);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(PoseStatus::Initialising), Some(PoseReason::NoOdometry))
    );
    // The first odometry: the gap's motion from the encoders, the pose where the vehicle is.
    let o = v.step(twist_at(480));
    let p = node.on_odometry(v.stamp, &o);
    assert!(node.has_pose());
    let err = distance(pose_of(&p), v.truth);
    assert!(
        err < 0.01,
        "resumed {:.4} m off: {p:?} vs {:?}",
        err,
        v.truth
    );
    assert!(wrap_angle(p.theta - v.truth.theta).abs() < 0.01);
    assert_ne!(p.status(), Some(PoseStatus::Initialising));
    assert_eq!(p.landmark_count as usize, landmarks);
    let events: Vec<Event> = node.drain_events().collect();
    let resumed = events
        .iter()
        .find_map(|e| match e {
            Event::Resumed {
                from_encoders,
                moved_m,
                gap_s,
                ..
            } => Some((*from_encoders, *moved_m, *gap_s)),
            _ => None,
        })
        .unwrap_or_else(|| panic!("{events:?}"));
    assert!(resumed.0, "{resumed:?}");
    assert!(
        resumed.1 > 0.2 && (resumed.2 - 0.81).abs() < 0.02,
        "{resumed:?}"
    );
    // The next scan re-associates with the map taken back; the drive goes on Tracking.
    let u = node.on_scan(&v.scan(&c)).unwrap();
    assert!(u.associated >= 2 && u.added == 0, "{u:?}");
    let p = drive(&mut v, &mut node, &c, 481, 300);
    assert_eq!(p.status(), Some(PoseStatus::Tracking), "{p:?}");
    assert!(distance(pose_of(&p), v.truth) < 0.02);
    assert_eq!(node.ekf().counters().restores, 1);
}

/// A node started from `found`, and its first estimate after one odometry sample.
fn started(
    c: &agv_config::Config,
    v: &mut Vehicle,
    found: Found<'_>,
) -> (Node, Start, PoseEstimate) {
    let (mut node, start) =
        Node::start(NodeParams::from_config(c), identity(c), v.stamp, found).unwrap();
    let o = v.step(Twist { v: 0.2, omega: 0.0 });
    let p = node.on_odometry(v.stamp, &o);
    (node, start, p)
}

fn assert_awaiting(p: &PoseEstimate) {
    assert_eq!(
        (p.status(), p.reason()),
        (
            Some(PoseStatus::Initialising),
            Some(PoseReason::AwaitingPose)
        ),
        "{p:?}"
    );
}

#[test]
fn a_corrupt_checkpoint_is_refused_and_the_configured_pose_is_not_used() {
    let c = config();
    let (mut v, _, buf) = run_and_checkpoint(&c);
    let mut bad = buf.clone();
    let mid = bad.len() / 2;
    bad[mid] ^= 0x40;
    let (mut node, start, p) = started(&c, &mut v, Found::Bytes(&bad));
    let Start::Refused {
        refusal: Refusal::Corrupt(DecodeError::Checksum { .. }),
        nav200: false,
    } = &start
    else {
        panic!("{start:?}");
    };
    assert!(start_text(&start).contains("CRC-32 mismatch"));
    assert_awaiting(&p);
    // Scans are not used without a pose; every estimate stays Initialising.
    assert_eq!(node.on_scan(&v.scan(&c)), None);
    for _ in 0..100 {
        let o = v.step(Twist { v: 0.2, omega: 0.0 });
        assert_awaiting(&node.on_odometry(v.stamp, &o));
    }
    assert_awaiting(&node.on_missed_odometry(v.stamp + 100_000_000));
    // No checkpoint is written without a pose.
    let mut out = Vec::new();
    assert!(!node.checkpoint(v.stamp, &mut out));
    // A truncated file and garbage are refused too.
    for b in [&buf[..buf.len() - 1], &b"not a checkpoint at all"[..]] {
        let (_, start, p) = started(&c, &mut v, Found::Bytes(b));
        assert!(
            matches!(
                start,
                Start::Refused {
                    refusal: Refusal::Corrupt(_),
                    ..
                }
            ),
            "{start:?}"
        );
        assert_awaiting(&p);
    }
    // Then a pose is given: the filter starts there, and follows the wheels from it.
    let given = InitialPose {
        x: v.truth.x,
        y: v.truth.y,
        theta: v.truth.theta,
        covariance: [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4],
        pose_id: 7,
        ..InitialPose::default()
    };
    assert_eq!(node.on_initial_pose(&given), PoseOutcome::Taken);
    assert!(
        node.drain_events()
            .any(|e| matches!(e, Event::Initialised { pose_id: 7, .. }))
    );
    let p = drive(&mut v, &mut node, &c, 0, 200);
    assert!(matches!(p.status(), Some(PoseStatus::Tracking)), "{p:?}");
    assert!(
        distance(pose_of(&p), v.truth) < 0.03,
        "{p:?} vs {:?}",
        v.truth
    );
}

fn start_text(s: &Start) -> String {
    match s {
        Start::Refused { refusal, .. } => refusal.to_string(),
        other => format!("{other:?}"),
    }
}

#[test]
fn a_foreign_or_old_checkpoint_is_refused_with_what_failed() {
    let c = config();
    let (mut v, _, buf) = run_and_checkpoint(&c);
    let p = NodeParams::from_config(&c);
    let cases: [(Identity, &str); 4] = [
        (
            Identity {
                domain: "other".into(),
                ..identity(&c)
            },
            "IPC domain",
        ),
        (
            Identity {
                boot_id: "boot-b".into(),
                ..identity(&c)
            },
            "boot",
        ),
        (
            Identity {
                wheel_radius_m: 0.1,
                ..identity(&c)
            },
            "wheel radius",
        ),
        (
            Identity {
                half_track_m: 0.31,
                ..identity(&c)
            },
            "half track",
        ),
    ];
    for (id, what) in cases {
        let (_, start) = Node::start(p, id, v.stamp, Found::Bytes(&buf)).unwrap();
        match &start {
            Start::Refused {
                refusal: Refusal::Foreign { what: w, .. },
                ..
            } => assert_eq!(*w, what),
            other => panic!("{what}: {other:?}"),
        }
        assert!(start_text(&start).contains(what));
    }
    // Older than checkpoint_max_age_s (30 s).
    let later = v.stamp + 31_000_000_000;
    let (_, start) = Node::start(p, identity(&c), later, Found::Bytes(&buf)).unwrap();
    let Start::Refused {
        refusal: Refusal::Old { age_s, max_age_s },
        ..
    } = &start
    else {
        panic!("{start:?}");
    };
    assert!(*age_s > 30.9 && *max_age_s == 30.0, "{age_s}");
    assert!(start_text(&start).contains("too old"));
    // Unreadable.
    let (_, start) = Node::start(
        p,
        identity(&c),
        v.stamp,
        Found::Unreadable("permission denied"),
    )
    .unwrap();
    assert!(matches!(
        start,
        Start::Refused {
            refusal: Refusal::Unreadable(_),
            ..
        }
    ));
    // Within the age, ours: taken back.
    let (_, start, _) = started(&c, &mut v, Found::Bytes(&buf));
    assert!(matches!(start, Start::Resuming { .. }), "{start:?}");
}

#[test]
fn a_restarted_can_driver_makes_the_checkpoint_unusable_unless_the_gap_is_tiny() {
    let c = config();
    let (mut v, _, buf) = run_and_checkpoint(&c);
    // can-driver restarted too: its seq starts again, the positions from 0.
    let mut fresh = Vehicle::new(&c);
    fresh.truth = v.truth;
    fresh.stamp = v.stamp + 2_000_000_000;
    fresh.seq = 3;
    fresh.positions = [0.0, 0.0];
    let (mut node, start) = Node::start(
        NodeParams::from_config(&c),
        identity(&c),
        fresh.stamp,
        Found::Bytes(&buf),
    )
    .unwrap();
    assert!(matches!(start, Start::Resuming { .. }));
    let p = node.on_odometry(fresh.stamp, &fresh.odometry());
    assert_awaiting(&p);
    assert!(node.drain_events().any(|e| matches!(
        e,
        Event::ResumeRefused(agv_estimator::ResumeRefusal::OdometryRestarted { seq: 3, .. })
    )));
    // A gap so short that the vehicle cannot have gone farther than lost_position_sigma_m:
    // taken back with the covariance inflated by the top speed.
    v.stamp += 50_000_000;
    v.seq = 2;
    let (mut node, _) = Node::start(
        NodeParams::from_config(&c),
        identity(&c),
        v.stamp,
        Found::Bytes(&buf),
    )
    .unwrap();
    let p = node.on_odometry(v.stamp, &v.odometry());
    assert!(node.has_pose());
    let sigma = p.covariance[0].max(p.covariance[4]).sqrt();
    assert!(sigma > 0.02, "{p:?}");
    assert!(node.drain_events().any(|e| matches!(
        e,
        Event::Resumed {
            from_encoders: false,
            ..
        }
    )));
}

#[test]
fn without_a_checkpoint_file_the_configured_pose_is_the_start() {
    let c = config();
    let mut v = Vehicle::new(&c);
    let (node, start, p) = started(&c, &mut v, Found::Missing);
    assert_eq!(start, Start::FirstStart { pose: START });
    assert!(node.has_pose());
    assert!((p.x - START.x).abs() < 0.01 && (p.y - START.y).abs() < 0.01);
    assert_ne!(p.status(), Some(PoseStatus::Initialising));
}

#[test]
fn a_nav200_fix_is_the_start_where_configured() {
    let mut c = config();
    c.estimator.initialise_from_nav200 = true;
    let mut v = Vehicle::new(&c);
    let (mut node, start, p) = started(&c, &mut v, Found::Bytes(b"junk"));
    assert!(matches!(start, Start::Refused { nav200: true, .. }));
    assert_awaiting(&p);
    let mut fix = NavPose {
        x: v.truth.x + 0.01,
        y: v.truth.y,
        theta: v.truth.theta,
        quality: 80,
        reflectors: 4,
        valid: 0,
        ..NavPose::default()
    };
    // No fix: still waiting.
    assert_ne!(node.on_nav_pose(&fix), NavOutcome::Initialised);
    fix.valid = 1;
    assert_eq!(node.on_nav_pose(&fix), NavOutcome::Initialised);
    let o = v.step(Twist::default());
    let p = node.on_odometry(v.stamp, &o);
    assert_ne!(p.status(), Some(PoseStatus::Initialising));
    assert!((p.x - fix.x).abs() < 1e-6 && (p.covariance[0] - 0.02f64.powi(2)).abs() < 1e-9);
}

#[test]
fn an_initial_pose_that_is_not_one_is_refused() {
    let c = config();
    let mut v = Vehicle::new(&c);
    let (mut node, _, _) = started(&c, &mut v, Found::Bytes(b"junk"));
    let mut bad = InitialPose {
        x: f64::NAN,
        ..InitialPose::default()
    };
    assert!(matches!(
        node.on_initial_pose(&bad),
        PoseOutcome::Refused(_)
    ));
    bad.x = 1.0;
    bad.covariance = [1.0, 2.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]; // not symmetric
    assert!(matches!(
        node.on_initial_pose(&bad),
        PoseOutcome::Refused(_)
    ));
    bad.covariance = [-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]; // negative variance
    assert!(matches!(
        node.on_initial_pose(&bad),
        PoseOutcome::Refused(_)
    ));
    assert!(!node.has_pose());
    assert_awaiting(&node.on_odometry(v.stamp + PERIOD_NS, &v.step(Twist::default())));
}

#[test]
fn checkpoints_come_at_the_configured_rate_and_only_with_a_trusted_pose() {
    let c = config();
    let mut v = Vehicle::new(&c);
    let (mut node, _) = Node::start(
        NodeParams::from_config(&c),
        identity(&c),
        v.stamp,
        Found::Missing,
    )
    .unwrap();
    let mut out = Vec::new();
    let mut written = 0;
    node.on_odometry(v.stamp, &v.odometry());
    for k in 0..400 {
        let o = v.step(twist_at(k));
        node.on_odometry(v.stamp, &o);
        if k.is_multiple_of(4) {
            node.on_scan(&v.scan(&c));
        }
        if node.checkpoint(v.stamp, &mut out) {
            written += 1;
        }
    }
    // 4 s at one per 0.25 s (the first at once).
    assert!((16..=17).contains(&written), "{written}");
    assert_eq!(node.stats().checkpoints, written);
    // A checkpoint of this node is one a restart takes back.
    let (_, start, _) = started(&c, &mut v, Found::Bytes(&out));
    assert!(matches!(start, Start::Resuming { .. }), "{start:?}");
}
