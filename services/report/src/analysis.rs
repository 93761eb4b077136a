//! The time series the report and the plots share: the true track, the three estimated
//! tracks and their differences to the truth.
//!
//! # Time alignment
//!
//! Every estimate is compared with the truth *at the time the estimate describes*: its
//! sensor time, `header.origin_ns` (the SYNC of the odometry a PoseEstimate and the
//! dead-reckoned pose come from; for a NavPose, nav200-reader's estimate of when the device
//! measured it: the middle of the request/reply exchange less `devices.nav200.measurement_age_s`). The
//! truth is taken at its `header.stamp_ns` (the simulator stamps it when it samples the pose)
//! and interpolated linearly between the two truth samples around that time (the heading along
//! the shorter arc). An estimate before the first or after the last truth sample, or in a gap
//! of the truth longer than `max_truth_gap_s`, is not compared (and counted as skipped). The
//! receive times are not used here: they add the transport's latency, which is not the
//! estimator's error.

use agv_model::{DiffDrive, Pose2, wrap_angle};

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
        Some(self.pose[i - 1].lerp(self.pose[i], f))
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
/// SYNC), integrated with `drive` (eqs. 4-6, agv-model) from `start` at the first sample,
/// with the estimator's own increments ([`agv_estimator::WheelIncrements`], wheels up to
/// `max_wheel_speed_rad_s`): a sample with a faulted or non-finite wheel defers its motion to
/// the next healthy one, and an increment larger than the wheel could turn (the drives of a
/// restarted can-driver count from another origin) is not integrated, the positions start
/// afresh there. So a restart of can-driver costs the dead reckoning the motion of one
/// sample, not a jump of the counters' difference.
pub(crate) fn encoder_track(
    rec: &Recording,
    drive: DiffDrive,
    start: Pose2,
    max_wheel_speed_rad_s: f64,
) -> Vec<(u64, Pose2)> {
    let mut odo: Vec<(u64, [f64; 2], [bool; 2])> = rec
        .wheel_odometry
        .iter()
        .map(|s| {
            let w = &s.sample.wheels;
            let (r, l) = (&w[agv_ipc_types::RIGHT], &w[agv_ipc_types::LEFT]);
            (
                s.sample.header.origin_ns,
                [r.position_rad, l.position_rad],
                [r.fault != 0, l.fault != 0],
            )
        })
        .collect();
    odo.sort_by_key(|(t, _, _)| *t);
    let mut out = Vec::with_capacity(odo.len());
    let mut wheels = agv_estimator::WheelIncrements::new(max_wheel_speed_rad_s);
    let mut pose = start;
    for &(t, position, fault) in &odo {
        let inc = wheels.step(position, fault, t as f64 * 1e-9);
        if inc.integrated {
            pose = drive.integrate(pose, inc.dphi);
        }
        if inc.integrated || inc.rebaselined {
            out.push((t, pose));
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use agv_ipc_types::{LEFT, RIGHT, WheelOdometry};

    /// Straight ahead at 3.33 rad/s on both wheels (0.3 m/s at r = 0.09 m), one sample per
    /// 10 ms, for 2 s; the drives' counters restart from 0 at 1 s (can-driver restarted), and
    /// the left wheel is faulted (TPDO missed) at 0.5 s.
    fn recording() -> Recording {
        let mut rec = Recording::new();
        let w = 0.3 / 0.09;
        for k in 0..=200u64 {
            let t_s = k as f64 * 0.01;
            let mut o = WheelOdometry::default();
            o.header.origin_ns = 1_000_000_000 + k * 10_000_000;
            let phi = if k >= 100 {
                w * (t_s - 1.0)
            } else {
                10.0 + w * t_s
            };
            o.wheels[RIGHT].position_rad = phi;
            o.wheels[LEFT].position_rad = phi;
            if k == 50 {
                o.wheels[LEFT].fault = 1;
            }
            rec.push_wheel_odometry(o.header.origin_ns, &o);
        }
        rec
    }

    #[test]
    fn the_dead_reckoning_survives_a_restart_of_the_drives_counters() {
        let drive = DiffDrive {
            wheel_radius: 0.09,
            half_track: 0.3,
        };
        let track = encoder_track(&recording(), drive, Pose2::default(), 8.0);
        let last = track.last().expect("a track").1;
        // 0.6 m driven; the restart's sample (10 ms, 3 mm) is lost, the fault's is caught up.
        assert!((last.x - 0.597).abs() < 1e-6, "{last:?}");
        assert!(last.y.abs() < 1e-9 && last.theta.abs() < 1e-9, "{last:?}");
        // Never backwards (the counters' -10 rad difference is not motion).
        assert!(track.windows(2).all(|w| w[1].1.x >= w[0].1.x - 1e-12));
        // The faulted sample is not in the track.
        assert_eq!(track.len(), 200);
    }
}
