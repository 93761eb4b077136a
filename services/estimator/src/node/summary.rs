//! The node's counters ([`NodeStats`]), the process loop's ([`LoopCounters`]) and the
//! summary and stop lines written from them.

use tracing::info;

use super::Node;

#[cfg(doc)]
use agv_ipc_types::{PoseReason, PoseStatus};

/// The node's counters (reported in the process's summary).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NodeStats {
    /// Odometry samples handled.
    pub odometry: u64,
    /// Missed odometry deadlines.
    pub missed_deadlines: u64,
    /// Odometry the filter refused to integrate.
    pub predict_errors: u64,
    /// Scans handled.
    pub scans: u64,
    /// Scans not used (unusable geometry) or whose update the filter refused.
    pub bad_scans: u64,
    /// Landmark observations extracted.
    pub observations: u64,
    /// Observations associated with a landmark.
    pub associated: u64,
    /// Observations that started a landmark.
    pub added: u64,
    /// NAV200 fixes fused.
    pub nav_fused: u64,
    /// NAV200 samples that were no fix.
    pub nav_invalid: u64,
    /// NAV200 fixes the filter refused.
    pub nav_rejected: u64,
    /// NAV200 samples received with fusion off.
    pub nav_ignored: u64,
    /// Largest |scan stamp - filter time| seen, ms.
    pub max_scan_skew_ms: f64,
    /// Events not queued because the queue was full.
    pub events_dropped: u64,
    /// Estimates published per [`PoseStatus`] code (0..=5).
    pub status_counts: [u64; 6],
    /// Checkpoints handed to the process to write.
    pub checkpoints: u64,
    /// Checkpoints the process could not write ([`Node::checkpoint_failed`]).
    pub checkpoint_failures: u64,
    /// Scans and NAV200 fixes not used because the filter had no pose yet.
    pub unused_without_pose: u64,
    /// InitialPose samples taken.
    pub initial_poses: u64,
    /// Observations near a landmark but beyond the gate (ambiguous).
    pub ambiguous: u64,
    /// Sum of the NIS of every associated and ambiguous observation (the mean is
    /// `nis_sum / (associated + ambiguous)`).
    pub nis_sum: f64,
    /// Estimates published per [`PoseReason`] code (0..=9).
    pub reason_counts: [u64; 10],
}

/// The loop's own counters (what the process did with the node's outputs), for
/// [`Node::log_summary`] and [`Node::log_stopped`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoopCounters {
    /// PoseEstimates published.
    pub poses: u64,
    /// LandmarkMaps published.
    pub maps: u64,
    /// MapSaveResults published (answers to map save requests).
    pub map_saves: u64,
    /// Receive errors.
    pub receive_errors: u64,
    /// Samples that could not be published.
    pub publish_errors: u64,
    /// WheelOdometry samples lost to queue overflow.
    pub lost_odometry: u64,
    /// LaserScans lost to queue overflow.
    pub lost_scans: u64,
    /// Longest checkpoint write (encode, write, rename), µs.
    pub max_checkpoint_write_us: u64,
    /// Scans handled by [`Node::on_scan`] with the time measured (by the process).
    pub timed_scans: u64,
    /// Sum of the times of those [`Node::on_scan`] calls (extraction, association, update),
    /// ns.
    pub scan_update_ns_total: u64,
    /// Longest of them, ns.
    pub scan_update_ns_max: u64,
}

impl LoopCounters {
    /// Counts one [`Node::on_scan`] call that took `ns`.
    pub fn time_scan(&mut self, ns: u64) {
        self.timed_scans += 1;
        self.scan_update_ns_total = self.scan_update_ns_total.saturating_add(ns);
        self.scan_update_ns_max = self.scan_update_ns_max.max(ns);
    }

    /// Mean time of a timed [`Node::on_scan`] call, µs (0 before the first).
    pub fn mean_scan_update_us(&self) -> f64 {
        if self.timed_scans == 0 {
            0.0
        } else {
            self.scan_update_ns_total as f64 / self.timed_scans as f64 * 1e-3
        }
    }
}

impl Node {
    /// The periodic summary line (info; not on the hot path).
    pub fn log_summary(&self, io: &LoopCounters) {
        let (s, w) = (&self.stats, self.wheels.counters());
        info!(
            odometry = s.odometry,
            poses = io.poses,
            missed_deadlines = s.missed_deadlines,
            predict_errors = s.predict_errors,
            scans = s.scans,
            bad_scans = s.bad_scans,
            observations = s.observations,
            associated = s.associated,
            added = s.added,
            maps = io.maps,
            map_saves = io.map_saves,
            nav_fused = s.nav_fused,
            nav_invalid = s.nav_invalid,
            nav_rejected = s.nav_rejected,
            receive_errors = io.receive_errors,
            publish_errors = io.publish_errors,
            max_scan_skew_ms = s.max_scan_skew_ms,
            events_dropped = s.events_dropped,
            wheels.samples = w.samples,
            wheels.integrated = w.integrated,
            wheels.faulted_right = w.faulted[0],
            wheels.faulted_left = w.faulted[1],
            wheels.jumps_right = w.jumps[0],
            wheels.jumps_left = w.jumps[1],
            wheels.rebaselines = w.rebaselines,
            landmarks = self.ekf.landmark_count(),
            lost_odometry = io.lost_odometry,
            lost_scans = io.lost_scans,
            status.initialising = s.status_counts[0],
            status.tracking = s.status_counts[1],
            status.dead_reckoning = s.status_counts[2],
            status.diverged = s.status_counts[3],
            status.degraded = s.status_counts[4],
            status.lost = s.status_counts[5],
            checkpoints = s.checkpoints,
            checkpoint_failures = s.checkpoint_failures,
            max_checkpoint_write_us = io.max_checkpoint_write_us,
            scan_update_mean_us = io.mean_scan_update_us(),
            scan_update_max_us = io.scan_update_ns_max / 1000,
            "estimator summary"
        );
    }

    /// The last line, on exit (info): the summary's counters and the filter's.
    pub fn log_stopped(&self, io: &LoopCounters) {
        let (s, w, f) = (&self.stats, self.wheels.counters(), self.ekf.counters());
        info!(
            odometry = s.odometry,
            poses = io.poses,
            missed_deadlines = s.missed_deadlines,
            predict_errors = s.predict_errors,
            scans = s.scans,
            bad_scans = s.bad_scans,
            observations = s.observations,
            associated = s.associated,
            added = s.added,
            maps = io.maps,
            nav_fused = s.nav_fused,
            nav_invalid = s.nav_invalid,
            nav_rejected = s.nav_rejected,
            receive_errors = io.receive_errors,
            publish_errors = io.publish_errors,
            max_scan_skew_ms = s.max_scan_skew_ms,
            events_dropped = s.events_dropped,
            wheels.samples = w.samples,
            wheels.integrated = w.integrated,
            wheels.faulted_right = w.faulted[0],
            wheels.faulted_left = w.faulted[1],
            wheels.jumps_right = w.jumps[0],
            wheels.jumps_left = w.jumps[1],
            wheels.rebaselines = w.rebaselines,
            filter.predictions = f.predictions,
            filter.updates = f.updates,
            filter.received = f.observations.received,
            filter.associated = f.observations.associated,
            filter.new_landmarks = f.observations.new_landmarks,
            filter.ambiguous = f.observations.ambiguous,
            filter.rejected = f.observations.rejected,
            filter.rejected_invalid = f.observations.rejected_invalid,
            filter.rejected_outlier = f.observations.rejected_outlier,
            filter.rejected_duplicate = f.observations.rejected_duplicate,
            filter.rejected_cap = f.observations.rejected_cap,
            filter.rejected_overflow = f.observations.rejected_overflow,
            filter.rejected_degenerate = f.observations.rejected_degenerate,
            filter.rejected_unmapped = f.observations.rejected_unmapped,
            filter.confirmed = f.observations.confirmed,
            filter.pruned = f.observations.pruned,
            filter.pose_fusions = f.pose_fusions,
            filter.pose_rejected = f.pose_rejected,
            filter.resets = f.resets,
            filter.restores = f.restores,
            status.initialising = s.status_counts[0],
            status.tracking = s.status_counts[1],
            status.dead_reckoning = s.status_counts[2],
            status.diverged = s.status_counts[3],
            status.degraded = s.status_counts[4],
            status.lost = s.status_counts[5],
            checkpoints = s.checkpoints,
            checkpoint_failures = s.checkpoint_failures,
            max_checkpoint_write_us = io.max_checkpoint_write_us,
            timed_scans = io.timed_scans,
            scan_update_mean_us = io.mean_scan_update_us(),
            scan_update_max_us = io.scan_update_ns_max / 1000,
            landmarks = self.ekf.landmark_count(),
            localize = self.params.ekf.localize,
            unused_without_pose = s.unused_without_pose,
            initial_poses = s.initial_poses,
            mean_nis = s.nis_sum / (s.associated + s.ambiguous).max(1) as f64,
            ambiguous = s.ambiguous,
            reasons = ?s.reason_counts,
            "estimator stopped"
        );
    }
}
