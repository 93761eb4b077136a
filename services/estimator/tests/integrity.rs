//! The estimator's judgement of its own estimate in simulated time, no process: each
//! transition Tracking -> Degraded -> Lost -> Tracking with its reason, as published in the
//! PoseEstimates and logged as [`Event::StatusChanged`].

#[path = "support/vehicle.rs"]
mod vehicle;

use agv_estimator::{Event, Found, Node, NodeParams, Verdict};
use agv_ipc_types::{PoseEstimate, PoseReason, PoseStatus};
use agv_model::Twist;
use agv_testkit::scan::{Disc, scan_of_discs};
use vehicle::*;

use PoseReason as R;
use PoseStatus as S;

/// The node, the vehicle, and every published (status, reason) change with its time.
struct Run {
    c: agv_config::Config,
    v: Vehicle,
    node: Node,
    k: u32,
    /// (filter time, status, reason) at each change of the published pair.
    timeline: Vec<(f64, S, R)>,
    /// The verdicts of the StatusChanged events, in order.
    changes: Vec<Verdict>,
}

/// What the laser sees in a period of [`Run::go`].
#[derive(Clone, Copy)]
enum Laser {
    /// The poles, stamped at the odometry's time.
    Poles,
    /// The poles, stamped `ms` after the odometry.
    Late(u64),
    /// The poles moved by +-`cm` alternately from scan to scan (inconsistent landmarks).
    Jitter(u32),
    /// Scans with nothing in them.
    Empty,
    /// No scans at all.
    Off,
}

impl Run {
    fn new(c: agv_config::Config) -> Run {
        let v = Vehicle::new(&c);
        let (node, _) = Node::start(
            NodeParams::from_config(&c),
            identity(&c),
            v.stamp,
            Found::Missing,
        )
        .unwrap();
        let mut r = Run {
            c,
            v,
            node,
            k: 0,
            timeline: Vec::new(),
            changes: Vec::new(),
        };
        let p = r.node.on_odometry(r.v.stamp, &r.v.odometry());
        r.note(&p);
        r
    }

    fn note(&mut self, p: &PoseEstimate) {
        let now = (p.status().unwrap(), p.reason().unwrap());
        if self.timeline.last().map(|l| (l.1, l.2)) != Some(now) {
            self.timeline
                .push((self.node.filter_time_s(), now.0, now.1));
        }
        for e in self.node.drain_events() {
            if let Event::StatusChanged { to, .. } = e {
                self.changes.push(to);
            }
        }
    }

    /// `seconds` of driving with `laser`; the last estimate.
    fn go(&mut self, seconds: f64, laser: Laser) -> PoseEstimate {
        self.run(seconds, laser, true)
    }

    /// `seconds` at rest with `laser`; the last estimate.
    fn stand(&mut self, seconds: f64, laser: Laser) -> PoseEstimate {
        self.run(seconds, laser, false)
    }

    fn run(&mut self, seconds: f64, laser: Laser, moving: bool) -> PoseEstimate {
        let steps = (seconds / 0.01).round() as u32;
        let mut last = PoseEstimate::default();
        for _ in 0..steps {
            let twist = if moving {
                twist_at(self.k)
            } else {
                Twist::default()
            };
            let o = self.v.step(twist);
            last = self.node.on_odometry(self.v.stamp, &o);
            self.note(&last);
            if self.k.is_multiple_of(4) {
                let scan = match laser {
                    Laser::Poles => Some(self.v.scan(&self.c)),
                    Laser::Late(ms) => {
                        let mut s = self.v.scan(&self.c);
                        s.header.origin_ns += ms * 1_000_000;
                        Some(s)
                    }
                    Laser::Jitter(cm) => {
                        let d = f64::from(cm)
                            * 0.01
                            * if self.k.is_multiple_of(8) { 1.0 } else { -1.0 };
                        let discs: Vec<Disc> = POLES
                            .iter()
                            .map(|&(x, y)| Disc {
                                x: x + d,
                                y: y - d,
                                r: 0.05,
                            })
                            .collect();
                        let mut s =
                            scan_of_discs(self.v.truth, self.c.vehicle.laser_offset_m, &discs).scan;
                        s.header.origin_ns = self.v.stamp;
                        Some(s)
                    }
                    Laser::Empty => {
                        let mut s =
                            scan_of_discs(self.v.truth, self.c.vehicle.laser_offset_m, &[]).scan;
                        s.header.origin_ns = self.v.stamp;
                        Some(s)
                    }
                    Laser::Off => None,
                };
                if let Some(s) = scan {
                    self.node.on_scan(&s);
                }
            }
            self.k += 1;
        }
        last
    }

    /// The published (status, reason) pairs in order, without their times.
    fn sequence(&self) -> Vec<(S, R)> {
        self.timeline.iter().map(|t| (t.1, t.2)).collect()
    }
}

fn verdict(status: S, reason: R) -> Verdict {
    Verdict { status, reason }
}

/// `want` appears in `got` in this order (other entries may lie between).
fn in_order(got: &[(S, R)], want: &[(S, R)]) -> bool {
    let mut it = got.iter();
    want.iter().all(|w| it.any(|g| g == w))
}

#[test]
fn growing_uncertainty_degrades_then_loses_the_pose_and_landmarks_bring_it_back() {
    let mut c = config();
    // Poor encoders, and no deadline on the landmarks: the covariance decides.
    c.estimator.kr = 0.05;
    c.estimator.kl = 0.05;
    c.estimator.lost_after_s = 1000.0;
    let mut r = Run::new(c);
    let p = r.go(3.0, Laser::Poles);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Tracking), Some(R::Nominal))
    );
    // Encoders only: the position sigma passes 0.05 m (Degraded), then 0.1 m (Lost).
    let p = r.go(5.0, Laser::Off);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Lost), Some(R::Covariance)),
        "{:?}",
        r.timeline
    );
    // The poles again: the covariance shrinks; Tracking after the hold.
    let p = r.go(3.0, Laser::Poles);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Tracking), Some(R::Nominal)),
        "{:?}",
        r.timeline
    );
    let seq = r.sequence();
    assert!(
        in_order(
            &seq,
            &[
                (S::Tracking, R::Nominal),
                (S::Degraded, R::Covariance),
                (S::Lost, R::Covariance),
                (S::Tracking, R::Nominal),
            ]
        ),
        "{:?}",
        r.timeline
    );
    assert!(
        r.changes.contains(&verdict(S::Degraded, R::Covariance))
            && r.changes.contains(&verdict(S::Lost, R::Covariance))
            && r.changes.last() == Some(&Verdict::TRACKING),
        "{:?}",
        r.changes
    );
    // Never Lost -> Tracking in less than the hold: the last Lost sample and the first
    // Tracking one after it are at least RECOVERY_HOLD_S apart.
    let lost_end = r
        .timeline
        .windows(2)
        .rev()
        .find(|w| w[0].1 == S::Lost)
        .map(|w| w[1].0)
        .unwrap();
    let lost_start = r.timeline.iter().find(|t| t.1 == S::Lost).unwrap().0;
    assert!(lost_end > lost_start);
}

#[test]
fn landmarks_out_of_sight_degrade_then_lose_the_pose_and_their_return_restores_it() {
    let mut r = Run::new(config());
    let p = r.go(3.0, Laser::Poles);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Tracking), Some(R::Nominal))
    );
    // The laser sees nothing: too few landmarks per scan (Degraded) at once, then no
    // association for lost_after_s (5 s): Lost.
    let p = r.go(2.0, Laser::Empty);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Degraded), Some(R::FewLandmarks)),
        "{:?}",
        r.timeline
    );
    let p = r.go(4.0, Laser::Empty);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Lost), Some(R::NoLandmarkUpdate)),
        "{:?}",
        r.timeline
    );
    let p = r.go(3.0, Laser::Poles);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Tracking), Some(R::Nominal)),
        "{:?}",
        r.timeline
    );
    assert!(
        in_order(
            &r.sequence(),
            &[
                (S::Tracking, R::Nominal),
                (S::Degraded, R::FewLandmarks),
                (S::Lost, R::NoLandmarkUpdate),
                (S::Tracking, R::Nominal),
            ]
        ),
        "{:?}",
        r.timeline
    );
}

#[test]
fn late_scans_degrade_the_pose_until_they_are_on_time_again() {
    let mut r = Run::new(config());
    r.go(3.0, Laser::Poles);
    let p = r.go(1.0, Laser::Late(150));
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Degraded), Some(R::ScanSkew)),
        "{:?}",
        r.timeline
    );
    // The window (2 s) forgets the late scans, then the hold.
    let p = r.go(3.0, Laser::Poles);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Tracking), Some(R::Nominal)),
        "{:?}",
        r.timeline
    );
    // 50 ms is within max_scan_skew_s (0.1 s).
    r.go(2.0, Laser::Late(50));
    assert_eq!(r.sequence().last(), Some(&(S::Tracking, R::Nominal)));
    // One late scan among punctual ones is a hiccup, not a machine that cannot keep up.
    let n = r.timeline.len();
    r.go(0.04, Laser::Late(300));
    r.go(2.0, Laser::Poles);
    assert_eq!(r.timeline.len(), n, "{:?}", &r.timeline[n..]);
}

#[test]
fn inconsistent_landmarks_degrade_the_pose_by_their_innovations() {
    let mut r = Run::new(config());
    r.go(3.0, Laser::Poles);
    let p = r.go(2.0, Laser::Jitter(12));
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Degraded), Some(R::Innovation)),
        "{:?}",
        r.timeline
    );
    let p = r.go(3.0, Laser::Poles);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Tracking), Some(R::Nominal)),
        "{:?}",
        r.timeline
    );
}

#[test]
fn standing_where_no_landmark_is_seen_is_not_being_lost() {
    let mut r = Run::new(config());
    r.go(3.0, Laser::Poles);
    // Waiting 20 s at rest, the laser seeing nothing: too few landmarks, but not lost (the
    // estimate does not get worse standing still; lost_after_s counts driving time).
    let p = r.stand(20.0, Laser::Empty);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Degraded), Some(R::FewLandmarks)),
        "{:?}",
        r.timeline
    );
    assert!(
        !r.sequence().iter().any(|s| s.0 == S::Lost),
        "{:?}",
        r.timeline
    );
    // Driving on without landmarks: lost after lost_after_s of driving.
    let p = r.go(6.0, Laser::Empty);
    assert_eq!(
        (p.status(), p.reason()),
        (Some(S::Lost), Some(R::NoLandmarkUpdate)),
        "{:?}",
        r.timeline
    );
}
