//! The rig's faults as the device threads see them ([`RigFaults`]) and their events,
//! applied, logged and published on the rig's topic ([`report_faults`]).

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::Instant;

use agv_ipc_types::{rig::RigFault, rig::RigFaultKind, rig::RigFaultPhase};
use tracing::info;

use super::physics::Physics;
use crate::fault::{self, EventKind};

/// What the physics loop tells the device threads about the active faults.
#[derive(Debug, Default)]
pub(crate) struct RigFaults {
    /// Incremented by each scanner drop: a laser client connected before closes.
    pub(crate) scanner_drops: AtomicU32,
    /// The NAV200 answers with random bytes.
    pub(crate) nav200_garbage: AtomicBool,
}

/// The fault events of the last physics steps: applied to the device threads (scanner drop,
/// NAV200 garbage), logged, and published on the rig's topic with the monotonic time they
/// happened at in `origin_ns`.
pub(crate) fn report_faults(
    physics: &mut Physics,
    rig: &RigFaults,
    publisher: &agv_ipc::Publisher<RigFault>,
    clock: Instant,
) {
    if physics.fault_events.is_empty() {
        return;
    }
    rig.nav200_garbage
        .store(physics.faults.effects().nav200_garbage, Ordering::Relaxed);
    let now_ns = agv_ipc::clock::monotonic_ns();
    let now_s = clock.elapsed().as_secs_f64();
    for e in physics.fault_events.drain(..) {
        let (kind, drives) = match e.fault.kind {
            fault::FaultKind::DriveSilent(d) => (RigFaultKind::DriveSilent, d.bits()),
            fault::FaultKind::ScannerDrop => (RigFaultKind::ScannerDrop, 0),
            fault::FaultKind::Nav200Garbage => (RigFaultKind::Nav200Garbage, 0),
        };
        let (phase, after_s, per_drive) = match e.what {
            EventKind::Started => (RigFaultPhase::Started, 0.0, [f64::NAN; 2]),
            EventKind::Ended => (RigFaultPhase::Ended, e.fault.duration_s, [f64::NAN; 2]),
            EventKind::WheelsCommandedZero {
                after_s,
                drive_after_s,
            } => (RigFaultPhase::WheelsCommandedZero, after_s, drive_after_s),
        };
        if e.what == EventKind::Started && e.fault.kind == fault::FaultKind::ScannerDrop {
            rig.scanner_drops.fetch_add(1, Ordering::Relaxed);
        }
        match e.what {
            EventKind::Started => info!(fault = %e.fault, sim_time_s = e.time_s, "fault started"),
            EventKind::Ended => info!(fault = %e.fault, sim_time_s = e.time_s, "fault ended"),
            EventKind::WheelsCommandedZero { .. } => info!(
                fault = %e.fault,
                sim_time_s = e.time_s,
                after_s,
                right_after_s = per_drive[0],
                left_after_s = per_drive[1],
                "both wheels commanded 0 at the drives"
            ),
        }
        // When it happened on CLOCK_MONOTONIC: now less the sim time since.
        let ago_ns = ((now_s - e.time_s).max(0.0) * 1e9) as u64;
        let _ = publisher.publish(&RigFault {
            header: agv_ipc_types::Header {
                origin_ns: now_ns.saturating_sub(ago_ns),
                ..Default::default()
            },
            sim_time_s: e.time_s,
            after_s,
            duration_s: e.fault.duration_s,
            drive_zero_after_s: per_drive,
            index: e.index as u32,
            kind: kind.code(),
            phase: phase.code(),
            drives,
            _reserved: 0,
        });
    }
}
