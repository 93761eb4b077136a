//! The estimator judging its own integrity: from what the laser updates did over a window
//! (normalised innovations squared, association rate, landmarks per scan, scan/odometry
//! skew), how long ago a landmark was last associated, and the pose covariance, a
//! [`Verdict`]: `Tracking`, `DeadReckoning`, `Degraded`, `Lost` or `Diverged`, with the
//! [`PoseReason`] of the worst finding.
//!
//! # Rules, worst first
//! 1. The filter diverged: `Diverged` (`Diverged`).
//! 2. The position sigma (square root of the largest eigenvalue of the x-y covariance) is
//!    NaN or above `lost_position_sigma_m`: `Lost` (`Covariance`).
//! 3. No landmark associated during `lost_after_s` of driving (since the filter started
//!    if never; time at rest does not count, so a vehicle waiting where it sees no
//!    landmark is not lost): `Lost` (`NoLandmarkUpdate`).
//! 4. The mean NIS of the window's observations near a landmark (associated, and ambiguous:
//!    beyond the gate but short of a new landmark; at least [`MIN_ASSOCIATIONS`]) above
//!    `nis_lost`: `Lost` (`Innovation`); above `nis_degraded`: `Degraded` (`Innovation`).
//! 5. Position sigma above `degraded_position_sigma_m`: `Degraded` (`Covariance`).
//! 6. Associated / (observations that did not start a landmark) over the window (at least
//!    [`MIN_ASSOCIATIONS`] of them) below `min_association_rate`: `Degraded`
//!    (`AssociationRate`).
//! 7. Associations per scan over the window (at least [`MIN_SCANS`] scans) below
//!    `min_landmarks_per_scan`: `Degraded` (`FewLandmarks`).
//! 8. At least [`LATE_SCAN_FRACTION`] of the window's scans (at least [`MIN_SCANS`]) with
//!    |scan stamp - filter time| above `max_scan_skew_s`: `Degraded` (`ScanSkew`).
//! 9. No association within the filter's `dead_reckoning_after_s`: `DeadReckoning`
//!    (`NoLandmarkUpdate`), the status's old meaning.
//! 10. Otherwise `Tracking`.
//!
//! A worse verdict is published at once; a better one out of `Degraded`, `Lost` or
//! `Diverged` only once it has held for [`RECOVERY_HOLD_S`], so that a verdict at a
//! threshold does not flap with every sample (between `Tracking` and `DeadReckoning` the
//! change is immediate, as the filter's status always was). The first verdict after a
//! start is taken as it is.
//! The window is a ring of the last [`WINDOW_SCANS`] scans (about 10 s at 25 Hz): a longer
//! `integrity_window_s` is cut to it. Nothing here allocates.

use agv_ipc_types::{PoseReason, PoseStatus};
use nalgebra::Matrix3;

use crate::EkfStatus;

/// Scans the window can hold.
pub const WINDOW_SCANS: usize = 256;
/// Fewer associations (or observations) than this in the window say nothing about the
/// innovations (or the association rate).
pub const MIN_ASSOCIATIONS: u64 = 5;
/// Fewer scans than this in the window say nothing about the landmarks per scan.
pub const MIN_SCANS: u64 = 3;
/// A better verdict is published once it has held this long, s.
pub const RECOVERY_HOLD_S: f64 = 0.5;
/// The scans are late when at least this fraction of the window's scans are more than
/// `max_scan_skew_s` from the filter's time: one late scan (a scheduling hiccup) is not a
/// machine that cannot keep up.
pub const LATE_SCAN_FRACTION: f64 = 0.25;

/// The thresholds (from `[estimator]`: [`IntegrityParams::from_config`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntegrityParams {
    /// `integrity_window_s`.
    pub window_s: f64,
    /// `nis_degraded`.
    pub nis_degraded: f64,
    /// `nis_lost`.
    pub nis_lost: f64,
    /// `min_association_rate`.
    pub min_association_rate: f64,
    /// `min_landmarks_per_scan`.
    pub min_landmarks_per_scan: f64,
    /// `max_scan_skew_s`.
    pub max_scan_skew_s: f64,
    /// `degraded_position_sigma_m`.
    pub degraded_position_sigma_m: f64,
    /// `lost_position_sigma_m`.
    pub lost_position_sigma_m: f64,
    /// `lost_after_s`.
    pub lost_after_s: f64,
}

impl IntegrityParams {
    /// The thresholds of `[estimator]`.
    pub fn from_config(c: &agv_config::Config) -> Self {
        let e = &c.estimator;
        Self {
            window_s: e.integrity_window_s,
            nis_degraded: e.nis_degraded,
            nis_lost: e.nis_lost,
            min_association_rate: e.min_association_rate,
            min_landmarks_per_scan: e.min_landmarks_per_scan,
            max_scan_skew_s: e.max_scan_skew_s,
            degraded_position_sigma_m: e.degraded_position_sigma_m,
            lost_position_sigma_m: e.lost_position_sigma_m,
            lost_after_s: e.lost_after_s,
        }
    }
}

/// What one laser update did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ScanRecord {
    /// The filter's time of the update, s.
    pub t: f64,
    /// Observations that were not a new landmark: associated, ambiguous (near a landmark
    /// but beyond the gate) or rejected. A new landmark is the map growing, not a failure
    /// to associate.
    pub observations: u32,
    /// Observations associated with a landmark.
    pub associated: u32,
    /// Observations near a landmark but beyond the gate (their NIS is in `nis_sum`).
    pub ambiguous: u32,
    /// Sum of the NIS of the associated and the ambiguous observations.
    pub nis_sum: f64,
    /// |scan stamp - filter time|, s.
    pub skew_s: f64,
}

/// The status to publish and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Verdict {
    /// The status.
    pub status: PoseStatus,
    /// Why.
    pub reason: PoseReason,
}

impl Verdict {
    /// `Tracking`, nothing to report.
    pub const TRACKING: Verdict = Verdict {
        status: PoseStatus::Tracking,
        reason: PoseReason::Nominal,
    };

    /// Higher is worse: Tracking 0, DeadReckoning 1, Degraded 2, Lost 3, Diverged 4,
    /// Initialising 5.
    pub fn severity(&self) -> u8 {
        match self.status {
            PoseStatus::Tracking => 0,
            PoseStatus::DeadReckoning => 1,
            PoseStatus::Degraded => 2,
            PoseStatus::Lost => 3,
            PoseStatus::Diverged => 4,
            PoseStatus::Initialising => 5,
        }
    }
}

/// The window's figures, for the log and the tests.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WindowFigures {
    /// Scans in the window.
    pub scans: u64,
    /// Observations that were not a new landmark.
    pub observations: u64,
    /// Observations associated.
    pub associated: u64,
    /// Observations near a landmark but beyond the gate.
    pub ambiguous: u64,
    /// Mean NIS of the associated and ambiguous observations (NaN without any).
    pub mean_nis: f64,
    /// Largest skew, s.
    pub max_skew_s: f64,
    /// Scans whose skew exceeds `max_scan_skew_s`.
    pub late_scans: u64,
}

/// The largest standard deviation of the x-y block of a pose covariance, m (NaN when the
/// block is not finite).
pub fn position_sigma(p: &Matrix3<f64>) -> f64 {
    let (a, b, d) = (p[(0, 0)], 0.5 * (p[(0, 1)] + p[(1, 0)]), p[(1, 1)]);
    if !(a.is_finite() && b.is_finite() && d.is_finite()) {
        return f64::NAN;
    }
    let half = 0.5 * (a - d);
    let lambda = 0.5 * (a + d) + (half * half + b * b).sqrt();
    lambda.max(0.0).sqrt()
}

/// The integrity monitor: see the [module](self) documentation.
#[derive(Debug, Clone)]
pub struct Integrity {
    params: IntegrityParams,
    ring: [ScanRecord; WINDOW_SCANS],
    next: usize,
    len: usize,
    /// The verdict last published (`None`: none since the start or [`Integrity::clear`]).
    published: Option<Verdict>,
    /// A better verdict than the published one, and since when it holds.
    candidate: Option<(Verdict, f64)>,
}

impl Integrity {
    /// A monitor with these thresholds; `Tracking` until judged.
    pub fn new(params: IntegrityParams) -> Self {
        Self {
            params,
            ring: [ScanRecord::default(); WINDOW_SCANS],
            next: 0,
            len: 0,
            published: None,
            candidate: None,
        }
    }

    /// The thresholds.
    pub fn params(&self) -> &IntegrityParams {
        &self.params
    }

    /// Forgets the window (a new start: a pose given, a checkpoint taken back).
    pub fn clear(&mut self) {
        self.len = 0;
        self.next = 0;
        self.candidate = None;
        self.published = None;
    }

    /// One laser update.
    pub fn on_scan(&mut self, r: ScanRecord) {
        self.ring[self.next] = r;
        self.next = (self.next + 1) % WINDOW_SCANS;
        self.len = (self.len + 1).min(WINDOW_SCANS);
    }

    /// The figures of the scans within the window before `t`.
    pub fn figures(&self, t: f64) -> WindowFigures {
        let mut f = WindowFigures::default();
        let mut nis = 0.0;
        for k in 0..self.len {
            let r = &self.ring[(self.next + WINDOW_SCANS - 1 - k) % WINDOW_SCANS];
            if t - r.t > self.params.window_s {
                break;
            }
            f.scans += 1;
            f.observations += u64::from(r.observations);
            f.associated += u64::from(r.associated);
            f.ambiguous += u64::from(r.ambiguous);
            nis += r.nis_sum;
            f.max_skew_s = f.max_skew_s.max(r.skew_s);
            f.late_scans += u64::from(r.skew_s > self.params.max_scan_skew_s);
        }
        let near = f.associated + f.ambiguous;
        f.mean_nis = if near > 0 {
            nis / near as f64
        } else {
            f64::NAN
        };
        f
    }

    /// The verdict of the rules alone at filter time `t` (no hold): the filter's status,
    /// how long the vehicle has driven since the last association (or since the filter
    /// started; time at rest does not count: standing still, the estimate does not get
    /// worse), s, and the pose covariance.
    pub fn assess(
        &self,
        t: f64,
        ekf: EkfStatus,
        driven_unassociated_s: f64,
        pose_covariance: &Matrix3<f64>,
    ) -> Verdict {
        let p = &self.params;
        let v = |status, reason| Verdict { status, reason };
        if ekf == EkfStatus::Diverged {
            return v(PoseStatus::Diverged, PoseReason::Diverged);
        }
        let sigma = position_sigma(pose_covariance);
        if sigma.is_nan() || sigma > p.lost_position_sigma_m {
            return v(PoseStatus::Lost, PoseReason::Covariance);
        }
        if driven_unassociated_s > p.lost_after_s {
            return v(PoseStatus::Lost, PoseReason::NoLandmarkUpdate);
        }
        let f = self.figures(t);
        if f.associated + f.ambiguous >= MIN_ASSOCIATIONS {
            if f.mean_nis > p.nis_lost {
                return v(PoseStatus::Lost, PoseReason::Innovation);
            }
            if f.mean_nis > p.nis_degraded {
                return v(PoseStatus::Degraded, PoseReason::Innovation);
            }
        }
        if sigma > p.degraded_position_sigma_m {
            return v(PoseStatus::Degraded, PoseReason::Covariance);
        }
        if f.observations >= MIN_ASSOCIATIONS
            && (f.associated as f64) < p.min_association_rate * f.observations as f64
        {
            return v(PoseStatus::Degraded, PoseReason::AssociationRate);
        }
        if f.scans >= MIN_SCANS && (f.associated as f64) < p.min_landmarks_per_scan * f.scans as f64
        {
            return v(PoseStatus::Degraded, PoseReason::FewLandmarks);
        }
        if f.scans >= MIN_SCANS && f.late_scans as f64 >= LATE_SCAN_FRACTION * f.scans as f64 {
            return v(PoseStatus::Degraded, PoseReason::ScanSkew);
        }
        if ekf == EkfStatus::DeadReckoning {
            return v(PoseStatus::DeadReckoning, PoseReason::NoLandmarkUpdate);
        }
        Verdict::TRACKING
    }

    /// The verdict to publish at `t` for the rules' verdict `now` (see [`Integrity::assess`]):
    /// a worse one at once, a better one after [`RECOVERY_HOLD_S`]. Returns it and whether
    /// it changed.
    pub fn publish(&mut self, t: f64, now: Verdict) -> (Verdict, bool) {
        let Some(published) = self.published else {
            // The first verdict after a start is taken as it is (the start line says how
            // the filter started).
            self.published = Some(now);
            return (now, false);
        };
        if now == published {
            self.candidate = None;
            return (now, false);
        }
        // Worse, or out of DeadReckoning (the filter's own status, immediate as it
        // always was): at once.
        if now.severity() >= published.severity() || published.severity() <= 1 {
            self.published = Some(now);
            self.candidate = None;
            return (now, true);
        }
        let since = match self.candidate {
            Some((c, since)) if c == now => since,
            _ => {
                self.candidate = Some((now, t));
                t
            }
        };
        if t - since >= RECOVERY_HOLD_S {
            self.published = Some(now);
            self.candidate = None;
            (now, true)
        } else {
            (published, false)
        }
    }

    /// The verdict last published (`None` before the first).
    pub fn published(&self) -> Option<Verdict> {
        self.published
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn params() -> IntegrityParams {
        IntegrityParams::from_config(&agv_config::Config::default())
    }

    fn cov(sigma: f64) -> Matrix3<f64> {
        Matrix3::from_diagonal(&nalgebra::Vector3::new(sigma * sigma, 1e-6, 1e-4))
    }

    #[test]
    fn position_sigma_is_the_largest_axis() {
        let mut p = Matrix3::zeros();
        p[(0, 0)] = 0.04;
        p[(1, 1)] = 0.01;
        assert!((position_sigma(&p) - 0.2).abs() < 1e-12);
        p[(0, 1)] = f64::NAN;
        assert!(position_sigma(&p).is_nan());
    }

    #[test]
    fn the_rules_give_the_worst_finding() {
        let mut m = Integrity::new(params());
        let good = cov(0.01);
        let mut t = 0.0;
        for _ in 0..40 {
            t += 0.04;
            m.on_scan(ScanRecord {
                t,
                observations: 4,
                associated: 3,
                ambiguous: 0,
                nis_sum: 6.0,
                skew_s: 0.02,
            });
        }
        let a = |m: &Integrity, c: &Matrix3<f64>| m.assess(t, EkfStatus::Tracking, 0.0, c);
        assert_eq!(a(&m, &good), Verdict::TRACKING);
        assert_eq!(a(&m, &cov(0.07)).reason, PoseReason::Covariance);
        assert_eq!(a(&m, &cov(0.07)).status, PoseStatus::Degraded);
        assert_eq!(a(&m, &cov(0.2)).status, PoseStatus::Lost);
        assert_eq!(
            m.assess(t, EkfStatus::Tracking, 6.0, &good),
            Verdict {
                status: PoseStatus::Lost,
                reason: PoseReason::NoLandmarkUpdate
            }
        );
        assert_eq!(
            m.assess(t, EkfStatus::Diverged, 0.0, &good).status,
            PoseStatus::Diverged
        );
    }

    #[test]
    fn a_better_verdict_waits_for_the_hold() {
        let mut m = Integrity::new(params());
        let lost = Verdict {
            status: PoseStatus::Lost,
            reason: PoseReason::Innovation,
        };
        assert_eq!(
            m.publish(0.0, Verdict::TRACKING),
            (Verdict::TRACKING, false)
        );
        assert_eq!(m.publish(0.0, lost), (lost, true));
        assert_eq!(m.publish(0.1, Verdict::TRACKING), (lost, false));
        assert_eq!(m.publish(0.5, Verdict::TRACKING), (lost, false));
        assert_eq!(
            m.publish(0.61, Verdict::TRACKING),
            (Verdict::TRACKING, true)
        );
        assert_eq!(
            m.publish(0.62, Verdict::TRACKING),
            (Verdict::TRACKING, false)
        );
    }
}
