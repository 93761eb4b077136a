//! The laser update: spike landmarks from a LaserScan, associated and fused
//! ([`Node::on_scan`]), and the LandmarkMap to publish ([`Node::write_map`]).

use agv_ipc_types::{LandmarkMap, LaserScan, MAP_MAX_LANDMARKS};
use tracing::debug;

use crate::integrity::ScanRecord;
use crate::{UpdateError, extract_spikes};

use super::state::Mode;
use super::{Event, Node};

/// What a laser update gives to publish: [`Node::write_map`] writes the LandmarkMap from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MapUpdate {
    /// `origin_ns` of the scan.
    pub origin_ns: u64,
    /// Observations associated with a landmark.
    pub associated: u64,
    /// Observations that started a new (tentative) landmark.
    pub added: u64,
}

impl Node {
    /// One LaserScan, applied at the filter's time: the map to publish
    /// ([`Node::write_map`]), or `None` when the scan was not usable.
    pub fn on_scan(&mut self, scan: &LaserScan) -> Option<MapUpdate> {
        self.stats.scans += 1;
        if !matches!(self.mode, Mode::Running) {
            self.stats.unused_without_pose += 1;
            return None;
        }
        let mut skew_s = 0.0;
        if self.last_odometry_ns != 0 {
            let skew_ms =
                (scan.header.origin_ns.wrapping_sub(self.last_odometry_ns) as i64) as f64 * 1e-6;
            self.stats.max_scan_skew_ms = self.stats.max_scan_skew_ms.max(skew_ms.abs());
            skew_s = skew_ms.abs() * 1e-3;
            debug!(skew_ms, "laser update applied at the filter's time");
        }
        let extracted = extract_spikes(
            scan.ranges(),
            scan.start_angle_rad,
            scan.angle_step_rad,
            &self.params.spike,
            &mut self.observations,
        );
        if let Err(e) = extracted {
            self.stats.bad_scans += 1;
            if !std::mem::replace(&mut self.warned_scan, true) {
                self.raise(Event::ScanRefused(e));
            }
            return None;
        }
        self.stats.observations += self.observations.len() as u64;
        let (mut nis_sum, mut ambiguous, mut not_new) = (0.0, 0, 0);
        let (associated, added) = match self.ekf.update(self.filter_t, &self.observations) {
            Ok(c) => {
                nis_sum = self.ekf.last_nis_sum();
                ambiguous = c.ambiguous;
                // Unmapped observations (localising) are what SLAM would have added: not
                // failed associations.
                not_new = c.associated + c.ambiguous + c.rejected - c.rejected_unmapped;
                self.stats.nis_sum += nis_sum;
                self.stats.ambiguous += c.ambiguous;
                (c.associated, c.new_landmarks)
            }
            Err(UpdateError::Diverged) => {
                self.note_divergence();
                (0, 0)
            }
            Err(e) => {
                self.stats.bad_scans += 1;
                debug!(%e, "laser update refused");
                (0, 0)
            }
        };
        self.stats.associated += associated;
        self.stats.added += added;
        if associated > 0 {
            self.driven_unassociated_s = 0.0;
        }
        let small = |v: u64| v.min(u64::from(u32::MAX)) as u32;
        self.integrity.on_scan(ScanRecord {
            t: self.filter_t,
            observations: small(not_new),
            associated: small(associated),
            ambiguous: small(ambiguous),
            nis_sum,
            skew_s,
        });
        Some(MapUpdate {
            origin_ns: scan.header.origin_ns,
            associated,
            added,
        })
    }

    /// Writes the LandmarkMap of `update` into `m` (a default sample, e.g. loaned in shared
    /// memory): every landmark of the state, with the update's counts.
    pub fn write_map(&self, update: &MapUpdate, m: &mut LandmarkMap) {
        m.header.origin_ns = update.origin_ns;
        let mut n = 0;
        for (slot, l) in m.landmarks.iter_mut().zip(self.ekf.landmarks()) {
            slot.id = l.id;
            slot.sightings = l.sightings;
            slot.x = l.x;
            slot.y = l.y;
            slot.covariance = [
                l.covariance[(0, 0)],
                l.covariance[(0, 1)],
                l.covariance[(1, 0)],
                l.covariance[(1, 1)],
            ];
            n += 1;
        }
        debug_assert!(n <= MAP_MAX_LANDMARKS);
        m.count = n as u32;
        m.associated = update.associated.min(u64::from(u16::MAX)) as u16;
        m.added = update.added.min(u64::from(u16::MAX)) as u16;
    }
}
