//! Faults injected into a demo run, at a time after the goal went out: what the fault
//! campaign (`agv faults`) and `agv demo --fault` use to show that a fault ends in a
//! controlled stop and that the mission survives it.
//!
//! A fault is written `KIND[:ARG]@T[+D]`, T in s after the goal, D its duration in s:
//! - `kill:PROCESS@T`: SIGKILL of a process of the profile (the demo does it);
//! - `drive-silent:right|left|both@T+D`: the drive's CAN transceiver cut for D s;
//! - `scanner-drop@T`: the LMS151 closes the laser-driver's TCP connection;
//! - `nav200-garbage@T+D`: the NAV200 answers with random bytes for D s.
//!
//! The last three are the simulator's: the demo hands them to agv-sim in [`SIM_FAULTS_ENV`]
//! (comma separated, in this form), agv-sim times them from the first goal it sees and
//! reports each start, end and (a silent drive) the moment both wheels were commanded 0 at
//! the drives on its rig topic (`RigFault`), which the demo records.

use std::fmt;
use std::str::FromStr;

use agv_world::rig_fault;

pub use agv_world::rig_fault::SIM_FAULTS_ENV;

/// Which drives a silent-drive fault cuts off (the simulator's grammar's).
pub use agv_world::rig_fault::DriveSet as Drives;

/// What is done to the running process set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FaultKind {
    /// SIGKILL of one process of the profile (the launcher restarts it per its policy).
    Kill {
        /// The process's name in the profile (`estimator`, `can-driver`, ...).
        process: String,
    },
    /// A fault the simulator does to its hardware (a silent drive, a dropped scanner
    /// connection, a NAV200 answering garbage): the demo forwards it to agv-sim.
    Sim(rig_fault::FaultKind),
}

impl FaultKind {
    /// True for the faults the simulator does (the demo forwards them to agv-sim).
    pub fn is_simulators(&self) -> bool {
        matches!(self, FaultKind::Sim(_))
    }
}

/// A fault and when it happens.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// What.
    pub kind: FaultKind,
    /// When, s after the goal was first sent.
    pub at_s: f64,
    /// How long, s (0 for a one-off: a kill, a dropped connection).
    pub duration_s: f64,
}

impl Fault {
    /// A one-off fault (no duration).
    pub fn at(kind: FaultKind, at_s: f64) -> Self {
        Self {
            kind,
            at_s,
            duration_s: 0.0,
        }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.kind {
            FaultKind::Kill { process } => write!(f, "kill:{process}@{}", self.at_s),
            // The simulator's faults in the simulator's own grammar: what agv-sim is given.
            FaultKind::Sim(kind) => rig_fault::Fault {
                kind: *kind,
                at_s: self.at_s,
                duration_s: self.duration_s,
            }
            .fmt(f),
        }
    }
}

/// A fault description that is not one: what was given and what is expected.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FaultParseError(String);

impl fmt::Display for FaultParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for FaultParseError {}

impl FromStr for Fault {
    type Err = FaultParseError;

    /// `KIND[:ARG]@T[+D]`: `kill:estimator@8` kills the estimator 8 s after the goal; the
    /// simulator's faults (`drive-silent:left@8+2` cuts the left drive off for 2 s,
    /// `scanner-drop@8`, `nav200-garbage@8+3`) in agv-world's grammar of them.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let expected = "expected KIND[:ARG]@T[+D]: kill:PROCESS@T, \
                        drive-silent:right|left|both@T+D, scanner-drop@T, nav200-garbage@T+D";
        let bad = |why: &str| FaultParseError(format!("fault {s:?}: {why} ({expected})"));
        let Some(kill) = s.strip_prefix("kill") else {
            return s
                .parse::<rig_fault::Fault>()
                .map(|f| Fault {
                    kind: FaultKind::Sim(f.kind),
                    at_s: f.at_s,
                    duration_s: f.duration_s,
                })
                .map_err(|e| {
                    FaultParseError(format!(
                        "{e}; or kill:PROCESS@T, a process of the profile killed"
                    ))
                });
        };
        let (process, at) = kill
            .strip_prefix(':')
            .and_then(|k| k.rsplit_once('@'))
            .filter(|(p, _)| !p.is_empty())
            .ok_or_else(|| bad("kill needs a process name (kill:PROCESS@T)"))?;
        if at.contains('+') {
            return Err(bad("a kill is one event: no +D"));
        }
        let at_s = rig_fault::seconds("time", at).map_err(|e| bad(&e))?;
        Ok(Fault::at(
            FaultKind::Kill {
                process: process.to_string(),
            },
            at_s,
        ))
    }
}

/// A fault as it was carried out.
#[derive(Debug, Clone, PartialEq)]
pub struct AppliedFault {
    /// The fault.
    pub fault: Fault,
    /// When it was done, CLOCK_MONOTONIC ns (the recording's clock).
    pub done_ns: u64,
    /// What was done, for the log and the report: "sent SIGKILL to estimator (pid 1234)".
    pub what: String,
    /// False when it could not be done (the process was not running, kill failed, the
    /// simulator did not report it).
    pub done: bool,
    /// A simulator's fault: when agv-sim reported its end (CLOCK_MONOTONIC ns).
    pub ended_ns: Option<u64>,
    /// A silent drive: from the fault to both wheels commanded 0 at the drives (what each
    /// emulated drive commanded its motor: a target 0 it heard, its own command timeout, or
    /// braking in its quick stop), s, as agv-sim measured it in its time.
    pub wheels_zero_after_s: Option<f64>,
    /// The same per drive (right, left), s.
    pub drive_zero_after_s: Option<[f64; 2]>,
}

/// The fault campaign's criterion for a silent drive (issue 14): both wheels commanded 0
/// within this many heartbeat periods of the drives (`devices.can.heartbeat_period_s`) ...
pub const DRIVE_SILENT_HEARTBEATS: f64 = 3.0;

/// ... as a bound in s for the configuration `c`: 3 heartbeat periods and one control
/// period (`control.period_s`). can-driver judges the heartbeats once per control cycle, so
/// a drive whose last heartbeat went out just before it fell silent is found lost up to one
/// cycle after 3 periods from the fault.
pub fn drive_silent_bound_s(c: &agv_config::Config) -> f64 {
    DRIVE_SILENT_HEARTBEATS * c.devices.can.heartbeat_period_s + c.control.period_s
}

/// The vehicle counts as at rest below this true speed, m/s ...
pub const AT_REST_M_S: f64 = 0.005;
/// ... and this true turn rate, rad/s.
pub const AT_REST_RAD_S: f64 = 0.01;
/// A stop (or a zero command) later than this after the fault is not the fault's: the
/// vehicle drove through it (and stopped later for another reason, the goal say), s.
pub const STOP_WINDOW_S: f64 = 5.0;
/// The vehicle counts as moving again above this true speed, m/s (or turn rate, rad/s).
pub const MOVING_M_S: f64 = 0.02;

/// What a fault did to the run, from its recording (the ground truth is the evaluation's:
/// this is the fault campaign's judge, not a navigation input).
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The vehicle was moving when the fault was done.
    pub moving_at_fault: bool,
    /// From the fault to the vehicle at rest (true speed and turn rate below
    /// [`AT_REST_M_S`] / [`AT_REST_RAD_S`]), s; `None`: it did not stop within
    /// [`STOP_WINDOW_S`] (it drove through the fault).
    pub stopped_after_s: Option<f64>,
    /// From the fault to the controller's first all-zero wheel command, s; `None`: none
    /// within [`STOP_WINDOW_S`] (a
    /// dead controller, or one that did not stop: can-driver's own command timeout then
    /// zeroes the drives).
    pub zero_command_after_s: Option<f64>,
    /// A silent drive: from the fault to both wheels commanded 0 at the drives, s (what
    /// agv-sim measured, [`AppliedFault::wheels_zero_after_s`]); `None` for other faults or
    /// when it did not happen.
    pub wheels_zero_after_s: Option<f64>,
    /// The longest time between two laser scans received up to [`STOP_WINDOW_S`] after the
    /// fault, counted from the last scan before it, s: the scan age the protective field
    /// saw (a scanner drop); `None`: no scan after the fault.
    pub longest_scan_gap_s: Option<f64>,
    /// From the stop to the vehicle moving again (above [`MOVING_M_S`]), s; `None`: it did
    /// not move again (or did not stop).
    pub moving_again_after_s: Option<f64>,
    /// The estimator's status from the goal on: (s after the goal, status, reason) at every
    /// change, and a gap in its poses (no pose for more than 0.5 s) as "silent".
    pub estimator_timeline: Vec<(f64, String)>,
}

/// Judges the fault done at `fault_ns` in a run whose goal went out at `goal_ns`.
pub fn analyse(rec: &agv_report::Recording, goal_ns: u64, fault_ns: u64) -> Outcome {
    let s = |ns: u64, from: u64| ns.saturating_sub(from) as f64 / 1e9;
    let truth = rec.ground_truth();
    let before = truth.iter().rev().find(|t| t.recv_ns <= fault_ns);
    let moving = |v: f64, w: f64| v.abs() > MOVING_M_S || w.abs() > MOVING_M_S;
    let moving_at_fault = before.is_some_and(|t| moving(t.sample.v, t.sample.omega));
    let window_end = fault_ns.saturating_add((STOP_WINDOW_S * 1e9) as u64);
    let stop = truth.iter().find(|t| {
        (fault_ns..=window_end).contains(&t.recv_ns)
            && t.sample.v.abs() < AT_REST_M_S
            && t.sample.omega.abs() < AT_REST_RAD_S
    });
    let stopped_after_s = stop.map(|t| s(t.recv_ns, fault_ns));
    let moving_again_after_s = stop.and_then(|st| {
        truth
            .iter()
            .find(|t| t.recv_ns > st.recv_ns && moving(t.sample.v, t.sample.omega))
            .map(|t| s(t.recv_ns, st.recv_ns))
    });
    let zero_command_after_s = rec
        .wheel_command()
        .iter()
        .find(|c| {
            (fault_ns..=window_end).contains(&c.recv_ns) && c.sample.wheel_speed_rad_s == [0.0, 0.0]
        })
        .map(|c| s(c.recv_ns, fault_ns));
    let mut longest_scan_gap_s: Option<f64> = None;
    let mut prev = rec
        .laser_scan()
        .iter()
        .rev()
        .find(|l| l.recv_ns <= fault_ns)
        .map_or(fault_ns, |l| l.recv_ns);
    for l in rec
        .laser_scan()
        .iter()
        .filter(|l| (fault_ns + 1..=window_end).contains(&l.recv_ns))
    {
        let gap = s(l.recv_ns, prev);
        longest_scan_gap_s = Some(longest_scan_gap_s.map_or(gap, |g: f64| g.max(gap)));
        prev = l.recv_ns;
    }
    let mut estimator_timeline = Vec::new();
    let mut last: Option<(u8, u8)> = None;
    let mut last_ns: Option<u64> = None;
    for p in rec.pose_estimate().iter().filter(|p| p.recv_ns >= goal_ns) {
        if let Some(l) = last_ns
            && p.recv_ns.saturating_sub(l) > 500_000_000
        {
            estimator_timeline.push((
                s(l, goal_ns),
                format!("silent for {:.1} s", s(p.recv_ns, l)),
            ));
            last = None;
        }
        last_ns = Some(p.recv_ns);
        let key = (p.sample.status, p.sample.reason);
        if last != Some(key) {
            last = Some(key);
            let status = p
                .sample
                .status()
                .map_or(format!("status {}", key.0), |v| format!("{v:?}"));
            let text = match p.sample.reason() {
                Some(agv_ipc_types::PoseReason::Nominal) => status,
                Some(r) => format!("{status} ({r:?})"),
                None => format!("{status} (reason {})", key.1),
            };
            estimator_timeline.push((s(p.recv_ns, goal_ns), text));
        }
    }
    Outcome {
        moving_at_fault,
        stopped_after_s,
        zero_command_after_s,
        wheels_zero_after_s: None,
        longest_scan_gap_s,
        moving_again_after_s,
        estimator_timeline,
    }
}

/// [`analyse`] for the applied fault `fault`, with what the simulator measured of it.
pub fn analyse_fault(rec: &agv_report::Recording, goal_ns: u64, fault: &AppliedFault) -> Outcome {
    Outcome {
        wheels_zero_after_s: fault.wheels_zero_after_s,
        ..analyse(rec, goal_ns, fault.done_ns)
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use agv_ipc_types::{PoseEstimate, WheelCommand, rig::GroundTruth};

    /// A run that drives at 0.3 m/s, is stopped by a fault at 1 s (command zero at 1.05 s,
    /// at rest at 1.6 s), and drives again at 2.5 s; the estimator silent from 1 s to 2 s.
    #[test]
    fn the_outcome_is_read_from_the_recording() {
        let ms = 1_000_000u64;
        let mut rec = agv_report::Recording::new();
        for i in 0..300u64 {
            let t = i * 10 * ms;
            let v = match t {
                t if t < 1_000 * ms => 0.3,
                t if t < 1_600 * ms => 0.3 * (1.6 - t as f64 / 1e9) / 0.6,
                t if t < 2_500 * ms => 0.0,
                _ => 0.3,
            };
            rec.push_ground_truth(
                t,
                &GroundTruth {
                    v,
                    ..GroundTruth::default()
                },
            );
            let zero = (1_050 * ms..2_500 * ms).contains(&t);
            rec.push_wheel_command(
                t,
                &WheelCommand {
                    wheel_speed_rad_s: if zero { [0.0; 2] } else { [2.0; 2] },
                    ..WheelCommand::default()
                },
            );
            if !(1_000 * ms..2_000 * ms).contains(&t) {
                rec.push_pose_estimate(
                    t,
                    &PoseEstimate {
                        status: agv_ipc_types::PoseStatus::Tracking as u8,
                        ..PoseEstimate::default()
                    },
                );
            }
        }
        let o = analyse(&rec, 0, 1_000 * ms);
        assert!(o.moving_at_fault);
        let near = |a: Option<f64>, b: f64| a.is_some_and(|a| (a - b).abs() < 0.011);
        assert!(near(o.zero_command_after_s, 0.05), "{o:?}");
        assert!(near(o.stopped_after_s, 0.59), "{o:?}");
        assert!(near(o.moving_again_after_s, 0.91), "{o:?}");
        assert_eq!(o.estimator_timeline.len(), 3, "{o:?}");
        assert_eq!(o.estimator_timeline[0].1, "Tracking");
        assert!(
            o.estimator_timeline[1].1.starts_with("silent for 1.0"),
            "{o:?}"
        );
        // A fault the vehicle drives through: no stop, no zero command.
        let o = analyse(&rec, 0, 2_600 * ms);
        assert_eq!(o.stopped_after_s, None);
        assert_eq!(o.zero_command_after_s, None);
        assert_eq!(o.moving_again_after_s, None);
    }

    /// The longest scan gap after the fault counts from the last scan before it.
    #[test]
    fn the_longest_scan_gap_after_the_fault() {
        let ms = 1_000_000u64;
        let mut rec = agv_report::Recording::new();
        // 25 Hz, none from 1.02 s to 1.30 s, 25 Hz again.
        for t in (0..3_000u64)
            .step_by(40)
            .filter(|t| !(1_020..1_300).contains(t))
        {
            rec.push_laser_scan(t * ms, &agv_ipc_types::LaserScan::default());
        }
        let o = analyse(&rec, 0, 1_010 * ms);
        let gap = o.longest_scan_gap_s.unwrap();
        assert!((gap - 0.32).abs() < 1e-6, "{gap}");
        assert_eq!(analyse(&rec, 0, 2_000 * ms).longest_scan_gap_s, Some(0.04));
        assert_eq!(analyse(&rec, 0, 3_000 * ms).longest_scan_gap_s, None);
    }

    /// A stop later than [`STOP_WINDOW_S`] after the fault is not the fault's.
    #[test]
    fn a_late_stop_is_not_the_faults() {
        let ms = 1_000_000u64;
        let mut rec = agv_report::Recording::new();
        for i in 0..800u64 {
            let t = i * 10 * ms;
            let v = if t < 7_000 * ms { 0.3 } else { 0.0 };
            rec.push_ground_truth(
                t,
                &GroundTruth {
                    v,
                    ..GroundTruth::default()
                },
            );
        }
        assert_eq!(analyse(&rec, 0, 1_000 * ms).stopped_after_s, None);
        let o = analyse(&rec, 0, 3_000 * ms);
        assert!(
            o.stopped_after_s.is_some_and(|s| (s - 4.0).abs() < 0.011),
            "{o:?}"
        );
    }

    #[test]
    fn faults_parse_and_print() {
        let f: Fault = "kill:estimator@8".parse().unwrap();
        assert_eq!(
            f,
            Fault::at(
                FaultKind::Kill {
                    process: "estimator".into()
                },
                8.0
            )
        );
        assert_eq!(f.to_string(), "kill:estimator@8");
        assert!(!f.kind.is_simulators());
        let f: Fault = "kill:can-driver@2.5".parse().unwrap();
        assert_eq!(f.at_s, 2.5);
        for (text, kind, at_s, duration_s) in [
            (
                "drive-silent:left@8+2",
                FaultKind::Sim(rig_fault::FaultKind::DriveSilent(Drives::Left)),
                8.0,
                2.0,
            ),
            (
                "drive-silent:right@0.5+1.5",
                FaultKind::Sim(rig_fault::FaultKind::DriveSilent(Drives::Right)),
                0.5,
                1.5,
            ),
            (
                "drive-silent:both@3+0.25",
                FaultKind::Sim(rig_fault::FaultKind::DriveSilent(Drives::Both)),
                3.0,
                0.25,
            ),
            (
                "scanner-drop@8",
                FaultKind::Sim(rig_fault::FaultKind::ScannerDrop),
                8.0,
                0.0,
            ),
            (
                "nav200-garbage@8+3",
                FaultKind::Sim(rig_fault::FaultKind::Nav200Garbage),
                8.0,
                3.0,
            ),
        ] {
            let f: Fault = text.parse().unwrap();
            assert_eq!(
                f,
                Fault {
                    kind,
                    at_s,
                    duration_s
                },
                "{text}"
            );
            // Printed as parsed: the form agv-sim is given.
            assert_eq!(f.to_string(), text);
            assert!(f.kind.is_simulators());
        }
        for bad in [
            "kill:estimator",
            "kill:@3",
            "kill@3",
            "kill:estimator@3+1",
            "stop:estimator@3",
            "kill:estimator@-1",
            "kill:estimator@soon",
            "kill:estimator@inf",
            "drive-silent@8+2",
            "drive-silent:middle@8+2",
            "drive-silent:left@8",
            "drive-silent:left@8+0",
            "drive-silent:left@8+x",
            "scanner-drop@8+1",
            "scanner-drop:x@8",
            "nav200-garbage@8",
        ] {
            let e = bad.parse::<Fault>().unwrap_err();
            assert!(e.to_string().contains(bad), "{e}");
        }
    }
}
