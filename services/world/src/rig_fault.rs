//! The simulator's faults of its emulated hardware, as written: `KIND[:ARG]@T[+D]`, the one
//! grammar that `agv demo --fault` and the fault campaign write and agv-sim reads (from
//! [`SIM_FAULTS_ENV`], comma separated):
//! - `drive-silent:right|left|both@T+D`: the drive's CAN transceiver is cut for D s;
//! - `scanner-drop@T`: the LMS151 closes its client's TCP connection;
//! - `nav200-garbage@T+D`: the NAV200 answers every request with random bytes for D s.
//!
//! What T counts from and what the simulator does with each fault is the simulator's
//! (agv-sim's fault schedule); this module is the description only.

use std::fmt;
use std::str::FromStr;

/// The environment variable in which agv-sim is given its faults (comma separated).
pub const SIM_FAULTS_ENV: &str = "AGV_SIM_FAULTS";

/// Which drives a `drive-silent` fault cuts off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveSet {
    /// The right drive (index 0).
    Right,
    /// The left drive (index 1).
    Left,
    /// Both drives.
    Both,
}

impl DriveSet {
    /// The drives, right first.
    pub fn mask(self) -> [bool; 2] {
        match self {
            DriveSet::Right => [true, false],
            DriveSet::Left => [false, true],
            DriveSet::Both => [true, true],
        }
    }

    /// As a bit set: bit 0 right, bit 1 left (the `drives` field of a `RigFault`).
    pub fn bits(self) -> u8 {
        match self {
            DriveSet::Right => 1,
            DriveSet::Left => 2,
            DriveSet::Both => 3,
        }
    }

    /// The name in a fault description.
    pub fn name(self) -> &'static str {
        match self {
            DriveSet::Right => "right",
            DriveSet::Left => "left",
            DriveSet::Both => "both",
        }
    }
}

/// What the simulator does to its hardware.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// The drives' CAN transceivers cut for the fault's duration.
    DriveSilent(DriveSet),
    /// The LMS151 closes its client's connection (once).
    ScannerDrop,
    /// The NAV200 answers with random bytes for the fault's duration.
    Nav200Garbage,
}

/// A fault and when it happens.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// What.
    pub kind: FaultKind,
    /// When, s after the schedule's origin.
    pub at_s: f64,
    /// How long, s (0 for a scanner drop).
    pub duration_s: f64,
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            FaultKind::DriveSilent(d) => {
                write!(
                    f,
                    "drive-silent:{}@{}+{}",
                    d.name(),
                    self.at_s,
                    self.duration_s
                )
            }
            FaultKind::ScannerDrop => write!(f, "scanner-drop@{}", self.at_s),
            FaultKind::Nav200Garbage => {
                write!(f, "nav200-garbage@{}+{}", self.at_s, self.duration_s)
            }
        }
    }
}

/// A fault description the simulator does not take: what was given and what is expected.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FaultParseError(String);

impl fmt::Display for FaultParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for FaultParseError {}

/// A time or duration of a fault description, s: a finite number >= 0; the error says which
/// (`what`: "time", "duration") and what was given.
pub fn seconds(what: &str, text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(_) => Err(format!(
            "the {what} {text:?} must be a finite number >= 0 s"
        )),
        Err(_) => Err(format!("the {what} {text:?} is not a number of seconds")),
    }
}

impl FromStr for Fault {
    type Err = FaultParseError;

    /// `drive-silent:left@8+2`, `scanner-drop@8`, `nav200-garbage@8+3`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |why: String| {
            FaultParseError(format!(
                "simulator fault {s:?}: {why} (expected drive-silent:right|left|both@T+D, \
                 scanner-drop@T or nav200-garbage@T+D)"
            ))
        };
        let (what, when) = s.rsplit_once('@').ok_or_else(|| bad("no @T".into()))?;
        let (at, duration) = match when.split_once('+') {
            Some((a, d)) => (a, Some(d)),
            None => (when, None),
        };
        let at_s = seconds("time", at).map_err(bad)?;
        let duration_s = duration
            .map(|d| seconds("duration", d))
            .transpose()
            .map_err(bad)?;
        let (kind, arg) = match what.split_once(':') {
            Some((k, a)) => (k, Some(a)),
            None => (what, None),
        };
        let kind = match (kind, arg) {
            ("drive-silent", Some(a)) => FaultKind::DriveSilent(match a {
                "right" => DriveSet::Right,
                "left" => DriveSet::Left,
                "both" => DriveSet::Both,
                other => return Err(bad(format!("drive {other:?} is not right, left or both"))),
            }),
            ("drive-silent", None) => {
                return Err(bad("drive-silent needs :right|left|both".into()));
            }
            ("scanner-drop", None) => FaultKind::ScannerDrop,
            ("nav200-garbage", None) => FaultKind::Nav200Garbage,
            ("scanner-drop" | "nav200-garbage", Some(a)) => {
                return Err(bad(format!("{kind} takes no argument (got {a:?})")));
            }
            (other, _) => {
                return Err(bad(format!(
                    "unknown kind {other:?} (known: drive-silent, scanner-drop, nav200-garbage)"
                )));
            }
        };
        let duration_s = match (kind, duration_s) {
            (FaultKind::ScannerDrop, None) => 0.0,
            (FaultKind::ScannerDrop, Some(_)) => {
                return Err(bad("scanner-drop is one event: no +D".into()));
            }
            (_, Some(d)) if d > 0.0 => d,
            (_, _) => return Err(bad("a duration +D > 0 s is needed".into())),
        };
        Ok(Fault {
            kind,
            at_s,
            duration_s,
        })
    }
}

/// Parses a comma-separated list of faults (the `AGV_SIM_FAULTS` form); empty: none.
pub fn parse_list(text: &str) -> Result<Vec<Fault>, FaultParseError> {
    text.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(str::parse)
        .collect()
}
