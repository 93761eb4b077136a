//! The time series the report and the plots share: the true track, the three estimated
//! tracks and their differences to the truth.
//!
//! # Time alignment
//!
//! Every estimate is compared with the truth *at the time the estimate describes*: its
//! sensor time, `header.origin_ns` (the SYNC of the odometry a PoseEstimate and the
//! dead-reckoned pose come from; the reception of the NAV200's reply for a NavPose). The
//! truth is taken at its `header.stamp_ns` (the simulator stamps it when it samples the pose)
//! and interpolated linearly between the two truth samples around that time (the heading along
//! the shorter arc). An estimate before the first or after the last truth sample, or in a gap
//! of the truth longer than `max_truth_gap_s`, is not compared (and counted as skipped). The
//! receive times are not used here: they add the transport's latency, which is not the
//! estimator's error.

use agv_model::{DiffDrive, Pose2, Wheels, wrap_angle};

use crate::recording::Recording;

/// The ground truth sorted by `stamp_ns`.
#[derive(Debug, Clone, Default)]
pub(crate) struct Truth {
    pub t: Vec<u64>,
    pub pose: Vec<Pose2>,
}

fn finite(p: Pose2) -> bool {
    p.x.is_finite() && p.y.is_finite() && p.theta.is_finite()
}

impl Truth {
    pub fn from(rec: &Recording) -> Self {
        let mut v: Vec<(u64, Pose2)> = rec
            .ground_truth
            .iter()
            .map(|s| {
                (
                    s.sample.header.stamp_ns,
                    Pose2 {
                        x: s.sample.x,
                        y: s.sample.y,
                        theta: s.sample.theta,
                    },
                )
            })
            .filter(|(_, p)| finite(*p))
            .collect();
        v.sort_by_key(|(t, _)| *t);
        v.dedup_by_key(|(t, _)| *t);
        Truth {
            t: v.iter().map(|(t, _)| *t).collect(),
            pose: v.iter().map(|(_, p)| *p).collect(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The truth at `t_ns`, interpolated; `None` outside the truth's span or in a gap longer
    /// than `max_gap_ns`.
    pub fn at(&self, t_ns: u64, max_gap_ns: u64) -> Option<Pose2> {
        let i = self.t.partition_point(|&t| t < t_ns);
        if i < self.t.len() && self.t[i] == t_ns {
            return Some(self.pose[i]);
        }
        if i == 0 || i >= self.t.len() {
            return None;
        }
        let (ta, tb) = (self.t[i - 1], self.t[i]);
        if tb - ta > max_gap_ns {
            return None;
        }
        let f = (t_ns - ta) as f64 / (tb - ta) as f64;
        let (a, b) = (self.pose[i - 1], self.pose[i]);
        Some(Pose2 {
            x: a.x + (b.x - a.x) * f,
            y: a.y + (b.y - a.y) * f,
            theta: wrap_angle(a.theta + wrap_angle(b.theta - a.theta) * f),
        })
    }

    /// The last true pose.
    pub fn last(&self) -> Option<(u64, Pose2)> {
        Some((*self.t.last()?, *self.pose.last()?))
    }
}

/// One estimate compared with the truth.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PoseError {
    /// Sensor time of the estimate, ns.
    pub t_ns: u64,
    /// Estimate minus truth, world frame, m.
    pub dx: f64,
    /// Estimate minus truth, world frame, m.
    pub dy: f64,
    /// Estimate minus truth, wrapped to (-pi, pi], rad.
    pub dtheta: f64,
}

/// The SLAM track: PoseEstimates (not `Initialising`), at `header.origin_ns`.
pub(crate) fn slam_track(rec: &Recording) -> Vec<(u64, Pose2)> {
    rec.pose_estimate
        .iter()
        .filter(|s| s.sample.status != agv_ipc_types::PoseStatus::Initialising.code())
        .map(|s| {
            (
                s.sample.header.origin_ns,
                Pose2 {
                    x: s.sample.x,
                    y: s.sample.y,
                    theta: s.sample.theta,
                },
            )
        })
        .filter(|(_, p)| finite(*p))
        .collect()
}

/// The NAV200 track: NavPoses with `valid` = 1, at `header.origin_ns`.
pub(crate) fn nav_track(rec: &Recording) -> Vec<(u64, Pose2)> {
    rec.nav_pose
        .iter()
        .filter(|s| s.sample.valid == 1)
        .map(|s| {
            (
                s.sample.header.origin_ns,
                Pose2 {
                    x: s.sample.x,
                    y: s.sample.y,
                    theta: s.sample.theta,
                },
            )
        })
        .filter(|(_, p)| finite(*p))
        .collect()
}

/// Dead reckoning: the wheel positions of every WheelOdometry (sorted by `origin_ns`, the
/// SYNC), integrated with `drive` (eqs. 4-6, agv-model) from `start` at the first sample.
/// A sample with a non-finite wheel position is skipped (the next good one carries the whole
/// increment, the positions being absolute).
pub(crate) fn encoder_track(rec: &Recording, drive: DiffDrive, start: Pose2) -> Vec<(u64, Pose2)> {
    let mut odo: Vec<(u64, f64, f64)> = rec
        .wheel_odometry
        .iter()
        .map(|s| {
            let w = &s.sample.wheels;
            (
                s.sample.header.origin_ns,
                w[agv_ipc_types::RIGHT].position_rad,
                w[agv_ipc_types::LEFT].position_rad,
            )
        })
        .filter(|(_, r, l)| r.is_finite() && l.is_finite())
        .collect();
    odo.sort_by_key(|(t, _, _)| *t);
    let mut out = Vec::with_capacity(odo.len());
    let Some(&(t0, mut r0, mut l0)) = odo.first() else {
        return out;
    };
    let mut pose = start;
    out.push((t0, pose));
    for &(t, r, l) in &odo[1..] {
        pose = drive.integrate(
            pose,
            Wheels {
                right: r - r0,
                left: l - l0,
            },
        );
        (r0, l0) = (r, l);
        out.push((t, pose));
    }
    out
}

/// Each estimate of `track` against the truth (see the [module documentation](self));
/// returns the comparisons and how many estimates had no truth to compare with.
pub(crate) fn errors(
    track: &[(u64, Pose2)],
    truth: &Truth,
    max_gap_ns: u64,
) -> (Vec<PoseError>, usize) {
    let mut out = Vec::with_capacity(track.len());
    let mut skipped = 0;
    for &(t, est) in track {
        match truth.at(t, max_gap_ns) {
            Some(tr) => out.push(PoseError {
                t_ns: t,
                dx: est.x - tr.x,
                dy: est.y - tr.y,
                dtheta: wrap_angle(est.theta - tr.theta),
            }),
            None => skipped += 1,
        }
    }
    (out, skipped)
}

/// Seconds from `t0_ns` to `t_ns` (negative before it).
pub(crate) fn rel_s(t_ns: u64, t0_ns: u64) -> f64 {
    (i128::from(t_ns) - i128::from(t0_ns)) as f64 / 1e9
}
