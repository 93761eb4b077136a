//! The log line of each [`Event`]: what was sent, never what was meant (the loop,
//! [`crate::event_loop`], calls [`Event::log`] for every event the core drained); and the
//! process's own lines outside the cycle: its start ([`log_started`], [`log_scheduling`])
//! and its stop ([`log_stopped`]).

use agv_ipc_types::{FieldReason, FieldState, SafetyField};
use tracing::{error, info, warn};

use agv_can::TransportStats;
use agv_runtime::Scheduling;

use crate::{Event, LossReaction, Nodes, Params};

/// The start line (the interface and the period), then whether the protective field is on
/// and how it is sized.
pub fn log_started(interface: &str, params: &Params) {
    info!(%interface, period_s = params.period_s, "can-driver started");
    match params.safety {
        Some(s) => info!(
            standstill_m = s.safety.protective_length_m(0.0),
            at_0_3_m_s_m = s.safety.protective_length_m(0.3),
            warning_extra_m = s.safety.warning_extra_m,
            warning_speed_m_s = s.safety.warning_speed_m_s,
            max_scan_age_s = s.safety.max_scan_age_s,
            "protective field on: every LaserScan judged; a beam in the protective field \
             sends target 0 to both drives, one in the warning field limits the forward \
             speed, no scan while moving stops"
        ),
        None => warn!(
            "protective field OFF ([safety] enabled = false): nothing stops the wheels for \
             what stands in front of them"
        ),
    }
}

/// How the SYNC loop is scheduled, after `--sync-priority requested` was applied.
pub fn log_scheduling(requested: u8, scheduling: &Scheduling) {
    match scheduling {
        Scheduling::Normal => {}
        Scheduling::Fifo(p) => info!(priority = p, "SYNC loop runs SCHED_FIFO"),
        Scheduling::Refused(e) => info!(
            priority = requested,
            error = %e,
            "SCHED_FIFO not permitted here: the SYNC loop runs at normal scheduling"
        ),
    }
}

/// The stop line: the transport's counters, one field each.
pub fn log_stopped(stats: &TransportStats) {
    info!(
        tx_frames = stats.tx_frames,
        rx_frames = stats.rx_frames,
        rx_errors = stats.rx_errors,
        rx_lost = stats.rx_lost,
        "can-driver stopped"
    );
}

impl Event {
    /// Logs the event: errors for what stops a drive, warnings for what it refused or a
    /// guard replaced, info for the normal course.
    pub fn log(&self) {
        match self {
            Event::Configuring(n) => info!(node = n.get(), "configuring drive"),
            Event::Operational(n) => info!(node = n.get(), "drive operational"),
            Event::Enabled(n) => info!(node = n.get(), "drive enabled (operation enabled)"),
            Event::Lost {
                node,
                silent_s,
                zeroed,
                controlword,
            } => {
                if *zeroed == Nodes::default() {
                    error!(
                        node = node.get(),
                        silent_s, "drive silent during its start-up (heartbeat lost): nothing sent"
                    );
                } else {
                    error!(
                        node = node.get(),
                        silent_s,
                        "drive silent (heartbeat lost): sent target velocity 0 to {zeroed}, \
                         node {} with controlword 0x{controlword:04X}",
                        node.get()
                    );
                }
            }
            Event::LossReaction { node, reaction } => match reaction {
                LossReaction::QuickStop => error!(
                    node = node.get(),
                    "sent quick stop (controlword 0x0002, target 0) to the silent drive; \
                     repeated every cycle until it is heard again"
                ),
                LossReaction::NmtStop => error!(
                    node = node.get(),
                    "sent NMT stop and target 0 to the silent drive; repeated until it is \
                     heard again"
                ),
            },
            Event::Stopping {
                node,
                cause,
                zeroed,
            } => error!(
                node = node.get(),
                "drive {cause}: sent target velocity 0 to {zeroed}"
            ),
            Event::Guarded {
                node,
                wanted,
                sent,
                wheel_rad_s,
            } => warn!(
                node = node.get(),
                wheel_rad_s,
                "controlword 0x{wanted:04X} would switch the power stage off with the wheel \
                 turning or the drive's state not known yet: sent 0x{sent:04X} (quick stop) \
                 instead until it is at rest"
            ),
            Event::StopBegun { zeroed } if *zeroed == Nodes::default() => {
                info!("stop requested: no drive running, nothing to stop")
            }
            Event::StopBegun { zeroed } => {
                info!("stop requested: sending target velocity 0 to {zeroed} until the wheels rest")
            }
            Event::Stopped { nodes, .. } if *nodes == Nodes::default() => {}
            Event::Stopped {
                at_rest: true,
                after_s,
                max_wheel_rad_s,
                controlword,
                nodes,
            } => info!(
                after_s,
                max_wheel_rad_s,
                "wheels at rest: sent shutdown (controlword 0x{controlword:04X}) to {nodes}"
            ),
            Event::Stopped {
                at_rest: false,
                after_s,
                max_wheel_rad_s,
                controlword,
                nodes,
            } => error!(
                after_s,
                max_wheel_rad_s,
                "wheels not at rest within the stop bound: sent quick stop (controlword \
                 0x{controlword:04X}) to {nodes}; the power stage stays on"
            ),
            Event::SdoRetry {
                node,
                index,
                subindex,
            } => warn!(
                node = node.get(),
                "start-up SDO 0x{index:04X} sub {subindex}: no answer in time, sent again"
            ),
            Event::SdoFailed(n, m) => {
                warn!(node = n.get(), error = %m, "start-up SDO failed, resuming in 1 s")
            }
            Event::SupervisionRefused { node, object, code } => warn!(
                node = node.get(),
                "drive refused {}: abort {code}; it does not watch the master that way \
                 (start-up goes on)",
                object.name()
            ),
            Event::BrakeRefused {
                node,
                object,
                value,
                code,
            } => error!(
                node = node.get(),
                "drive refused {} = {value}: abort {code}; it is NOT started (its braking \
                 distance could exceed the protective field), the write is tried again every \
                 1 s",
                object.name()
            ),
            Event::Emergency(n, 0) => info!(node = n.get(), "drive error reset (EMCY 0000)"),
            Event::Emergency(n, c) => {
                error!(node = n.get(), code = format!("0x{c:04X}"), "drive EMCY")
            }
            Event::Stuck(n, m) => warn!(node = n.get(), %m, "drive state machine stuck"),
            Event::Field(f) => log_field(f),
            Event::Bus(m) => warn!(error = %m, "CAN bus error"),
        }
    }
}

/// Logs a change of the protective field's state, with its reason and the closest echo.
pub fn log_field(f: &SafetyField) {
    let reason = match f.reason() {
        Some(FieldReason::BeamInProtectiveField) => "a beam in the protective field",
        Some(FieldReason::BeamInWarningField) => "a beam in the warning field",
        Some(FieldReason::ScanStale) => "no fresh scan while moving",
        Some(FieldReason::NoScanYet) => "no scan yet while moving",
        Some(FieldReason::Releasing) => "the fields clear again",
        Some(FieldReason::Clear) => "the fields clear",
        None => "an unknown reason",
    };
    let beam = if f.closest_beam == u32::MAX {
        String::from("no echo")
    } else {
        format!(
            "closest echo beam {} at {:.3} m, ({:.3}, {:.3}) m in the vehicle frame",
            f.closest_beam, f.closest_range_m, f.closest_x_m, f.closest_y_m
        )
    };
    match f.state() {
        Some(FieldState::ProtectiveStop) => warn!(
            stops = f.protective_stops,
            "protective stop ({reason}; {beam}; field {:.3} m at {:.2} m/s): sent target \
             velocity 0 to both drives",
            f.protective_length_m,
            f.sized_speed_m_s
        ),
        Some(FieldState::Warning) => info!(
            slowdowns = f.warning_slowdowns,
            "protective field warning ({reason}; {beam}): forward speed limited to {:.2} m/s",
            f.speed_limit_m_s
        ),
        _ => info!(
            held_s = f.held_s,
            "protective field clear ({reason}): commands pass unchanged"
        ),
    }
}
