//! What the filter tells of its inputs: [`ObservationCounts`] (what became of the
//! observations of one [`Ekf::update`], or of all of them) and the cumulative [`Counters`].

use serde::Serialize;

#[cfg(doc)]
use super::{Ekf, EkfParams};
#[cfg(doc)]
use crate::equations::MIN_OBSERVATION_RANGE_M;

/// What happened to the observations of [`Ekf::update`] calls: returned per call, and
/// accumulated in [`Counters::observations`]. `rejected` is the sum of the `rejected_*`
/// reasons.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct ObservationCounts {
    /// Observations given.
    pub received: u64,
    /// Used in an EKF update of an existing landmark (eqs. 19-28).
    pub associated: u64,
    /// Started a new (tentative) landmark (eqs. 29-34).
    pub new_landmarks: u64,
    /// Without identity, not clearly a known landmark nor clearly a new one: its distance to
    /// the nearest landmark lies between the two thresholds, or it lost that landmark to a
    /// closer observation of the same scan. Ignored.
    pub ambiguous: u64,
    /// Sum of the rejections below.
    pub rejected: u64,
    /// Range or bearing NaN/infinite, or range <= [`MIN_OBSERVATION_RANGE_M`].
    pub rejected_invalid: u64,
    /// With identity, beyond [`EkfParams::outlier_chi2`].
    pub rejected_outlier: u64,
    /// A second observation of one landmark in one scan (the closer one is kept).
    pub rejected_duplicate: u64,
    /// Would start a landmark beyond [`EkfParams::max_landmarks`].
    pub rejected_cap: u64,
    /// Beyond [`EkfParams::max_observations_per_scan`] in one call.
    pub rejected_overflow: u64,
    /// Its landmark lies at the vehicle centre, or S was singular.
    pub rejected_degenerate: u64,
    /// In [`EkfParams::localize`] mode: would have started a landmark (no landmark of the
    /// map has its identity, or, without identity, it is far from every one).
    pub rejected_unmapped: u64,
    /// Tentative landmarks that reached [`EkfParams::confirm_sightings`].
    pub confirmed: u64,
    /// Tentative landmarks removed after [`EkfParams::tentative_timeout_s`] unseen.
    pub pruned: u64,
}

impl ObservationCounts {
    pub(super) fn add(&mut self, o: &ObservationCounts) {
        self.received += o.received;
        self.associated += o.associated;
        self.new_landmarks += o.new_landmarks;
        self.ambiguous += o.ambiguous;
        self.rejected += o.rejected;
        self.rejected_invalid += o.rejected_invalid;
        self.rejected_outlier += o.rejected_outlier;
        self.rejected_duplicate += o.rejected_duplicate;
        self.rejected_cap += o.rejected_cap;
        self.rejected_overflow += o.rejected_overflow;
        self.rejected_degenerate += o.rejected_degenerate;
        self.rejected_unmapped += o.rejected_unmapped;
        self.confirmed += o.confirmed;
        self.pruned += o.pruned;
    }

    pub(super) fn reject(&mut self, reason: Reject) {
        self.rejected += 1;
        match reason {
            Reject::Invalid => self.rejected_invalid += 1,
            Reject::Outlier => self.rejected_outlier += 1,
            Reject::Duplicate => self.rejected_duplicate += 1,
            Reject::Cap => self.rejected_cap += 1,
            Reject::Overflow => self.rejected_overflow += 1,
            Reject::Degenerate => self.rejected_degenerate += 1,
            Reject::Unmapped => self.rejected_unmapped += 1,
        }
    }
}

/// Cumulative counters of a filter since [`Ekf::new`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Counters {
    /// Successful [`Ekf::predict`] calls.
    pub predictions: u64,
    /// Successful [`Ekf::update`] calls.
    pub updates: u64,
    /// What became of the observations.
    #[serde(flatten)]
    pub observations: ObservationCounts,
    /// Absolute poses fused.
    pub pose_fusions: u64,
    /// Absolute poses rejected by [`EkfParams::pose_gate_chi2`].
    pub pose_rejected: u64,
    /// [`Ekf::reset`] and [`Ekf::reset_with`] calls.
    pub resets: u64,
    /// [`Ekf::restore`] calls that succeeded.
    pub restores: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Reject {
    Invalid,
    Outlier,
    Duplicate,
    Cap,
    Overflow,
    Degenerate,
    Unmapped,
}
