//! Replay of a text log through the estimator, with the error against a ground truth.
//!
//! # Log format
//! One record per line, whitespace-separated; `#` starts a comment (whole line or trailing);
//! blank lines are ignored. Times T in s, lengths in m, angles in rad (REP-103).
//!
//! | record | meaning |
//! |---|---|
//! | `init X Y THETA` | initial pose (before any `odom`/`wheels`/`obs`; default 0 0 0) |
//! | `odom T V OMEGA` | commanded or measured body velocity (m/s, rad/s) |
//! | `wheels T DPHI_R DPHI_L` | wheel angle increments since the previous `wheels` record (rad) |
//! | `obs T RANGE BEARING [ID]` | a landmark observation from the vehicle centre; consecutive `obs` lines with the same T are one update |
//! | `truth T X Y THETA` | ground-truth pose, only for the error figures |
//!
//! Times must not decrease from one timed record to the next. A log uses either `odom` or
//! `wheels` records as its motion input, not both.
//!
//! `odom` velocities become wheel increments through the vehicle model: dphi = the true
//! inverse of eq. (3) ([`agv_model::DiffDrive::wheel_speeds`], with r and b of
//! [`EkfParams`]) times the time since the previous record. Which velocity covers an interval
//! is [`OdomHold`]: by default ([`OdomHold::Previous`]) an `odom` record is a command that
//! holds until the next record (zero-order hold), and the filter is also advanced to the time
//! of every `obs` batch before its update, so observations are applied at their own time.
//!
//! # Error figures
//! For every `odom`/`wheels` record the estimate (and the dead-reckoning pose: the same
//! increments integrated with no update) is compared with the truth *linearly interpolated*
//! at that time between the two truth records around it (heading along the shorter arc),
//! provided they are at most [`ReplayParams::max_truth_gap_s`] apart; estimates outside the
//! truth's time span or in a longer gap are not evaluated. The position error is the
//! Euclidean distance in the world frame, with no alignment (the `init` pose puts the
//! estimate in the truth's frame).

use core::fmt;

use agv_model::{DiffDrive, Pose2, Twist, Wheels, wrap_angle};
use serde::{Deserialize, Serialize};

use crate::ekf::{
    Counters, Ekf, EkfNewError, EkfParams, EkfStatus, Observation, PredictError, SetMapError,
    UpdateError,
};
use crate::map::MapLandmark;

/// One record of a log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Record {
    /// `init X Y THETA`.
    Init(Pose2),
    /// `odom T V OMEGA`.
    Odom {
        /// Time, s.
        t: f64,
        /// Body velocity.
        twist: Twist,
    },
    /// `wheels T DPHI_R DPHI_L`.
    Wheels {
        /// Time, s.
        t: f64,
        /// Wheel angle increments, rad.
        dphi: Wheels,
    },
    /// `obs T RANGE BEARING [ID]`.
    Obs {
        /// Time, s.
        t: f64,
        /// The observation.
        obs: Observation,
    },
    /// `truth T X Y THETA`.
    Truth {
        /// Time, s.
        t: f64,
        /// The true pose.
        pose: Pose2,
    },
}

impl Record {
    /// The record's time, `None` for `init`.
    pub fn time(&self) -> Option<f64> {
        match *self {
            Record::Init(_) => None,
            Record::Odom { t, .. }
            | Record::Wheels { t, .. }
            | Record::Obs { t, .. }
            | Record::Truth { t, .. } => Some(t),
        }
    }
}

/// A record and the line (1-based) it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogLine {
    /// Line number, 1-based.
    pub line: usize,
    /// The record.
    pub record: Record,
}

/// What is wrong with a line of a log.
#[derive(Debug, Clone, PartialEq)]
pub enum ParseErrorKind {
    /// The first token is not a record name.
    UnknownRecord {
        /// The token.
        token: String,
    },
    /// The line ends before a field.
    Missing {
        /// The field, as in the format (`RANGE`).
        field: &'static str,
    },
    /// A field is not a number.
    BadNumber {
        /// The field.
        field: &'static str,
        /// The token.
        token: String,
    },
    /// A field is NaN or infinite.
    NotFinite {
        /// The field.
        field: &'static str,
        /// The token.
        token: String,
    },
    /// `ID` is not an integer in 0..=4294967295.
    BadId {
        /// The token.
        token: String,
    },
    /// A token after the last field.
    Extra {
        /// The token.
        token: String,
    },
    /// The time is before the previous timed record's.
    TimeBackwards {
        /// This record's time.
        t: f64,
        /// The previous record's time.
        previous: f64,
    },
    /// `init` after the first `odom`, `wheels` or `obs` record.
    InitAfterStart,
    /// Both `odom` and `wheels` records in one log.
    MixedMotion,
}

impl fmt::Display for ParseErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParseErrorKind::UnknownRecord { token } => write!(
                f,
                "unknown record '{token}' (expected init, odom, wheels, obs or truth)"
            ),
            ParseErrorKind::Missing { field } => write!(f, "missing {field}"),
            ParseErrorKind::BadNumber { field, token } => {
                write!(f, "bad number '{token}' for {field}")
            }
            ParseErrorKind::NotFinite { field, token } => {
                write!(f, "bad number '{token}' for {field} (must be finite)")
            }
            ParseErrorKind::BadId { token } => {
                write!(
                    f,
                    "bad id '{token}' for ID (must be an integer 0..=4294967295)"
                )
            }
            ParseErrorKind::Extra { token } => {
                write!(f, "unexpected '{token}' after the last field")
            }
            ParseErrorKind::TimeBackwards { t, previous } => {
                write!(f, "time {t} is before the previous record's {previous}")
            }
            ParseErrorKind::InitAfterStart => {
                f.write_str("init after the first odom, wheels or obs record")
            }
            ParseErrorKind::MixedMotion => {
                f.write_str("odom and wheels records in one log (use one motion input)")
            }
        }
    }
}

/// Error of [`parse_log`]: the line (1-based) and what is wrong with it.
#[derive(Debug, Clone, PartialEq)]
pub struct ParseError {
    /// Line number, 1-based.
    pub line: usize,
    /// What is wrong.
    pub kind: ParseErrorKind,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: {}", self.line, self.kind)
    }
}

impl std::error::Error for ParseError {}

/// Tokens of an error message are cut to this many characters.
const MAX_TOKEN_CHARS: usize = 40;

fn token_string(token: &str) -> String {
    if token.chars().count() > MAX_TOKEN_CHARS {
        let mut s: String = token.chars().take(MAX_TOKEN_CHARS).collect();
        s.push_str("...");
        s
    } else {
        token.to_owned()
    }
}

struct Fields<'a, I: Iterator<Item = &'a str>> {
    tokens: I,
}

impl<'a, I: Iterator<Item = &'a str>> Fields<'a, I> {
    fn num(&mut self, field: &'static str) -> Result<f64, ParseErrorKind> {
        let token = self
            .tokens
            .next()
            .ok_or(ParseErrorKind::Missing { field })?;
        let v: f64 = token.parse().map_err(|_| ParseErrorKind::BadNumber {
            field,
            token: token_string(token),
        })?;
        if !v.is_finite() {
            return Err(ParseErrorKind::NotFinite {
                field,
                token: token_string(token),
            });
        }
        Ok(v)
    }

    fn pose(&mut self) -> Result<Pose2, ParseErrorKind> {
        Ok(Pose2 {
            x: self.num("X")?,
            y: self.num("Y")?,
            theta: self.num("THETA")?,
        })
    }

    fn optional_id(&mut self) -> Result<Option<u32>, ParseErrorKind> {
        match self.tokens.next() {
            None => Ok(None),
            Some(token) => token.parse().map(Some).map_err(|_| ParseErrorKind::BadId {
                token: token_string(token),
            }),
        }
    }

    fn end(&mut self) -> Result<(), ParseErrorKind> {
        match self.tokens.next() {
            None => Ok(()),
            Some(token) => Err(ParseErrorKind::Extra {
                token: token_string(token),
            }),
        }
    }
}

/// Parses a log (see the [module documentation](self)). Never panics; the first bad line is
/// the error.
pub fn parse_log(text: &str) -> Result<Vec<LogLine>, ParseError> {
    let mut out = Vec::new();
    let mut last_t: Option<f64> = None;
    let mut started = false;
    let (mut has_odom, mut has_wheels) = (false, false);
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.split('#').next().unwrap_or("");
        let mut tokens = content.split_whitespace();
        let Some(kind) = tokens.next() else {
            continue;
        };
        let err = |kind| ParseError { line, kind };
        let mut f = Fields { tokens };
        let record = match kind {
            "init" => {
                if started {
                    return Err(err(ParseErrorKind::InitAfterStart));
                }
                Record::Init(f.pose().map_err(err)?)
            }
            "odom" => {
                let t = f.num("T").map_err(err)?;
                let v = f.num("V").map_err(err)?;
                let omega = f.num("OMEGA").map_err(err)?;
                has_odom = true;
                Record::Odom {
                    t,
                    twist: Twist { v, omega },
                }
            }
            "wheels" => {
                let t = f.num("T").map_err(err)?;
                let right = f.num("DPHI_R").map_err(err)?;
                let left = f.num("DPHI_L").map_err(err)?;
                has_wheels = true;
                Record::Wheels {
                    t,
                    dphi: Wheels { right, left },
                }
            }
            "obs" => {
                let t = f.num("T").map_err(err)?;
                let range = f.num("RANGE").map_err(err)?;
                let bearing = f.num("BEARING").map_err(err)?;
                let id = f.optional_id().map_err(err)?;
                Record::Obs {
                    t,
                    obs: Observation { range, bearing, id },
                }
            }
            "truth" => {
                let t = f.num("T").map_err(err)?;
                Record::Truth {
                    t,
                    pose: f.pose().map_err(err)?,
                }
            }
            other => {
                return Err(err(ParseErrorKind::UnknownRecord {
                    token: token_string(other),
                }));
            }
        };
        f.end().map_err(err)?;
        if has_odom && has_wheels {
            return Err(err(ParseErrorKind::MixedMotion));
        }
        if let Some(t) = record.time() {
            if let Some(previous) = last_t
                && t < previous
            {
                return Err(err(ParseErrorKind::TimeBackwards { t, previous }));
            }
            last_t = Some(t);
        }
        if matches!(
            record,
            Record::Odom { .. } | Record::Wheels { .. } | Record::Obs { .. }
        ) {
            started = true;
        }
        out.push(LogLine { line, record });
    }
    Ok(out)
}

/// Which velocity of the `odom` records covers the interval between two records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum OdomHold {
    /// The velocity of an `odom` record holds until the next record (a command: it acts after
    /// it was issued); the filter is advanced to every `odom` and `obs` time.
    #[default]
    Previous,
    /// The velocity of an `odom` record covers the interval since the previous `odom` record
    /// (a measured average); `obs` batches are applied at the filter's current time.
    Current,
}

/// Parameters of a replay: the filter's (r, b, k_r, k_l, R, gates, ...) and the evaluation's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayParams {
    /// The filter.
    pub ekf: EkfParams,
    /// How `odom` velocities become increments.
    pub odom_hold: OdomHold,
    /// Truth records farther apart than this are not interpolated between, s.
    pub max_truth_gap_s: f64,
}

impl Default for ReplayParams {
    fn default() -> Self {
        Self {
            ekf: EkfParams::default(),
            odom_hold: OdomHold::Previous,
            max_truth_gap_s: 1.0,
        }
    }
}

/// A pose at a time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimedPose {
    /// Time, s.
    pub t: f64,
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad.
    pub theta: f64,
}

/// A landmark of the final map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LandmarkSummary {
    /// The filter's id.
    pub id: u32,
    /// The observations' identity, if they carried one.
    pub tag: Option<u32>,
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Standard deviation of x, m.
    pub sigma_x: f64,
    /// Standard deviation of y, m.
    pub sigma_y: f64,
    /// Covariance of (x, y): `[var_xx, var_xy, var_yy]`, m^2.
    pub covariance: [f64; 3],
    /// Observations associated.
    pub sightings: u32,
    /// Confirmed (else tentative).
    pub confirmed: bool,
}

/// Error of a pose track against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorMetrics {
    /// Poses compared with the truth.
    pub evaluated: usize,
    /// RMS of the position error, m.
    pub ate_rmse_m: f64,
    /// Largest position error, m.
    pub ate_max_m: f64,
    /// RMS of the heading error, degrees.
    pub heading_rmse_deg: f64,
    /// Position error of the last pose evaluated, m.
    pub final_error_m: f64,
    /// RMS of the position error after the rigid 2-D motion (rotation and translation,
    /// least squares) that best aligns the track with the truth, m: the error of the
    /// track's *shape*, without the frame offset SLAM cannot observe (a heading error made
    /// before the first landmarks rotates the whole map).
    pub ate_aligned_rmse_m: f64,
}

/// Result of a replay.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplaySummary {
    /// The filter's final pose.
    pub final_pose: TimedPose,
    /// Its covariance (x, y, theta), row-major.
    pub final_pose_covariance: [f64; 9],
    /// The filter's final status.
    pub status: EkfStatus,
    /// Dead reckoning's final pose (same increments, no updates).
    pub dead_reckoning_final_pose: TimedPose,
    /// The final map.
    pub landmarks: Vec<LandmarkSummary>,
    /// The filter's counters.
    pub counts: Counters,
    /// The estimate after every `odom`/`wheels` record.
    pub poses: Vec<TimedPose>,
    /// The estimate's error, if the log has `truth` records.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ekf_error: Option<ErrorMetrics>,
    /// Dead reckoning's error, if the log has `truth` records.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dead_reckoning_error: Option<ErrorMetrics>,
}

/// Error of [`run`].
#[derive(Debug, Clone, PartialEq)]
pub enum RunError {
    /// The parameters or the `init` pose are not accepted by the filter.
    Filter(EkfNewError),
    /// The landmark map is not accepted by the filter ([`Ekf::set_map`]).
    Map(SetMapError),
    /// The prediction of a motion record failed.
    Predict {
        /// Line of the record.
        line: usize,
        /// The filter's error.
        error: PredictError,
    },
    /// The update of an `obs` batch failed.
    Update {
        /// Line of the batch's first record.
        line: usize,
        /// The filter's error.
        error: UpdateError,
    },
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunError::Filter(e) => write!(f, "replay: {e}"),
            RunError::Map(e) => write!(f, "replay: {e}"),
            RunError::Predict { line, error } => write!(f, "replay: line {line}: {error}"),
            RunError::Update { line, error } => write!(f, "replay: line {line}: {error}"),
        }
    }
}

impl std::error::Error for RunError {}

/// Error of [`replay`].
#[derive(Debug, Clone, PartialEq)]
pub enum ReplayError {
    /// The log does not parse.
    Parse(ParseError),
    /// The run failed.
    Run(RunError),
}

impl fmt::Display for ReplayError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReplayError::Parse(e) => write!(f, "replay: {e}"),
            ReplayError::Run(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for ReplayError {}

/// Parses and runs a log.
pub fn replay(text: &str, params: &ReplayParams) -> Result<ReplaySummary, ReplayError> {
    replay_on_map(text, params, &[])
}

/// Parses and runs a log with the filter starting from the landmark map `map`
/// ([`Ekf::set_map`]; localisation on it with [`EkfParams::localize`]).
pub fn replay_on_map(
    text: &str,
    params: &ReplayParams,
    map: &[MapLandmark],
) -> Result<ReplaySummary, ReplayError> {
    let lines = parse_log(text).map_err(ReplayError::Parse)?;
    run_on_map(&lines, params, map).map_err(ReplayError::Run)
}

fn timed(t: f64, p: Pose2) -> TimedPose {
    TimedPose {
        t,
        x: p.x,
        y: p.y,
        theta: p.theta,
    }
}

struct Runner {
    ekf: Ekf,
    drive: DiffDrive,
    dead_reckoning: Pose2,
}

impl Runner {
    fn advance(&mut self, line: usize, t: f64, dphi: Wheels) -> Result<(), RunError> {
        self.ekf
            .predict(t, dphi)
            .map_err(|error| RunError::Predict { line, error })?;
        self.dead_reckoning = self.drive.integrate(self.dead_reckoning, dphi);
        Ok(())
    }

    fn advance_twist(
        &mut self,
        line: usize,
        t: f64,
        twist: Twist,
        dt: f64,
    ) -> Result<(), RunError> {
        if dt <= 0.0 {
            return Ok(());
        }
        let w = self.drive.wheel_speeds(twist);
        self.advance(
            line,
            t,
            Wheels {
                right: w.right * dt,
                left: w.left * dt,
            },
        )
    }
}

/// Runs parsed records through a filter (and dead reckoning), see the
/// [module documentation](self).
pub fn run(lines: &[LogLine], params: &ReplayParams) -> Result<ReplaySummary, RunError> {
    run_on_map(lines, params, &[])
}

/// [`run`] with the filter starting from the landmark map `map` ([`Ekf::set_map`]).
pub fn run_on_map(
    lines: &[LogLine],
    params: &ReplayParams,
    map: &[MapLandmark],
) -> Result<ReplaySummary, RunError> {
    let init = lines
        .iter()
        .filter_map(|l| match l.record {
            Record::Init(p) => Some(p),
            _ => None,
        })
        .next_back()
        .unwrap_or_default();
    let mut ekf = Ekf::new(params.ekf, init).map_err(RunError::Filter)?;
    if !map.is_empty() {
        ekf.set_map(map).map_err(RunError::Map)?;
    }
    let mut runner = Runner {
        ekf,
        drive: params.ekf.drive(),
        dead_reckoning: Pose2 {
            theta: wrap_angle(init.theta),
            ..init
        },
    };
    let mut poses = Vec::new();
    let mut dr_poses = Vec::new();
    let mut truth: Vec<(f64, Pose2)> = Vec::new();
    // (time the filter was last advanced to, the velocity holding since then).
    let mut held: Option<(f64, Twist)> = None;
    let mut batch: Vec<Observation> = Vec::new();
    let mut k = 0;
    while k < lines.len() {
        let LogLine { line, record } = lines[k];
        k += 1;
        match record {
            Record::Init(_) => {}
            Record::Truth { t, pose } => truth.push((t, pose)),
            Record::Odom { t, twist } => {
                if let Some((t0, previous)) = held {
                    let v = match params.odom_hold {
                        OdomHold::Previous => previous,
                        OdomHold::Current => twist,
                    };
                    runner.advance_twist(line, t, v, t - t0)?;
                }
                held = Some((t, twist));
                poses.push(timed(t, runner.ekf.pose()));
                dr_poses.push(timed(t, runner.dead_reckoning));
            }
            Record::Wheels { t, dphi } => {
                runner.advance(line, t, dphi)?;
                poses.push(timed(t, runner.ekf.pose()));
                dr_poses.push(timed(t, runner.dead_reckoning));
            }
            Record::Obs { t, obs } => {
                batch.clear();
                batch.push(obs);
                while let Some(LogLine {
                    record: Record::Obs { t: t2, obs: o2 },
                    ..
                }) = lines.get(k)
                {
                    if *t2 != t {
                        break;
                    }
                    batch.push(*o2);
                    k += 1;
                }
                if params.odom_hold == OdomHold::Previous
                    && let Some((t0, twist)) = held
                {
                    runner.advance_twist(line, t, twist, t - t0)?;
                    held = Some((t, twist));
                }
                runner
                    .ekf
                    .update(t, &batch)
                    .map_err(|error| RunError::Update { line, error })?;
            }
        }
    }
    let last_t = lines
        .iter()
        .rev()
        .find_map(|l| l.record.time())
        .unwrap_or(0.0);
    let (ekf_error, dead_reckoning_error) = if truth.is_empty() {
        (None, None)
    } else {
        (
            Some(error_metrics(&poses, &truth, params.max_truth_gap_s)),
            Some(error_metrics(&dr_poses, &truth, params.max_truth_gap_s)),
        )
    };
    let ekf = &runner.ekf;
    let cov = ekf.pose_covariance();
    let mut final_pose_covariance = [0.0; 9];
    for (i, v) in final_pose_covariance.iter_mut().enumerate() {
        *v = cov[(i / 3, i % 3)];
    }
    Ok(ReplaySummary {
        final_pose: timed(last_t, ekf.pose()),
        final_pose_covariance,
        status: ekf.status(),
        dead_reckoning_final_pose: timed(last_t, runner.dead_reckoning),
        landmarks: ekf
            .landmarks()
            .map(|l| LandmarkSummary {
                id: l.id,
                tag: l.tag,
                x: l.x,
                y: l.y,
                sigma_x: l.covariance[(0, 0)].max(0.0).sqrt(),
                sigma_y: l.covariance[(1, 1)].max(0.0).sqrt(),
                covariance: [
                    l.covariance[(0, 0)],
                    0.5 * (l.covariance[(0, 1)] + l.covariance[(1, 0)]),
                    l.covariance[(1, 1)],
                ],
                sightings: l.sightings,
                confirmed: l.confirmed,
            })
            .collect(),
        counts: *ekf.counters(),
        poses,
        ekf_error,
        dead_reckoning_error,
    })
}

/// The truth at `t`, linearly interpolated between the records around it (heading along the
/// shorter arc) if they are at most `max_gap` apart; exact on a record's time; `None`
/// outside the truth's span. `truth` must be sorted by time.
pub fn truth_at(truth: &[(f64, Pose2)], t: f64, max_gap: f64) -> Option<Pose2> {
    let after = truth.partition_point(|(tt, _)| *tt < t);
    let (t1, p1) = *truth.get(after)?;
    if t1 == t {
        return Some(p1);
    }
    let (t0, p0) = *truth.get(after.checked_sub(1)?)?;
    if t1 - t0 > max_gap {
        return None;
    }
    Some(p0.lerp(p1, (t - t0) / (t1 - t0)))
}

/// Position and heading error of `poses` against `truth` (see [`truth_at`]). Allocates (a
/// copy of the pairs for the alignment).
pub fn error_metrics(poses: &[TimedPose], truth: &[(f64, Pose2)], max_gap: f64) -> ErrorMetrics {
    let (mut sum2, mut max, mut head2, mut last) = (0.0, 0.0f64, 0.0, 0.0);
    let mut pairs: Vec<([f64; 2], [f64; 2])> = Vec::new();
    for p in poses {
        let Some(tp) = truth_at(truth, p.t, max_gap) else {
            continue;
        };
        let e = (p.x - tp.x).hypot(p.y - tp.y);
        let h = wrap_angle(p.theta - tp.theta);
        sum2 += e * e;
        max = max.max(e);
        head2 += h * h;
        last = e;
        pairs.push(([p.x, p.y], [tp.x, tp.y]));
    }
    let n = pairs.len();
    let rms = |s: f64| {
        if n == 0 {
            f64::NAN
        } else {
            (s / n as f64).sqrt()
        }
    };
    ErrorMetrics {
        evaluated: n,
        ate_rmse_m: rms(sum2),
        ate_max_m: max,
        heading_rmse_deg: rms(head2).to_degrees(),
        final_error_m: last,
        ate_aligned_rmse_m: rms(aligned_sum2(&pairs)),
    }
}

/// Sum of squared residuals of `(estimate, truth)` pairs after the least-squares rigid
/// alignment of the estimates onto the truth (closed form in 2-D: centre both sets, rotate by
/// atan2(sum of cross products, sum of dot products)).
fn aligned_sum2(pairs: &[([f64; 2], [f64; 2])]) -> f64 {
    if pairs.is_empty() {
        return 0.0;
    }
    let n = pairs.len() as f64;
    let (mut pc, mut qc) = ([0.0; 2], [0.0; 2]);
    for (p, q) in pairs {
        for a in 0..2 {
            pc[a] += p[a] / n;
            qc[a] += q[a] / n;
        }
    }
    let (mut dot, mut cross) = (0.0, 0.0);
    for (p, q) in pairs {
        let (px, py, qx, qy) = (p[0] - pc[0], p[1] - pc[1], q[0] - qc[0], q[1] - qc[1]);
        dot += px * qx + py * qy;
        cross += px * qy - py * qx;
    }
    let (s, c) = cross.atan2(dot).sin_cos();
    pairs
        .iter()
        .map(|(p, q)| {
            let (px, py) = (p[0] - pc[0], p[1] - pc[1]);
            let (ex, ey) = (
                c * px - s * py - (q[0] - qc[0]),
                s * px + c * py - (q[1] - qc[1]),
            );
            ex * ex + ey * ey
        })
        .sum()
}

#[cfg(test)]
mod test {
    use super::*;

    fn err(text: &str) -> String {
        parse_log(text).unwrap_err().to_string()
    }

    #[test]
    fn parses_every_record() {
        let log = "# a comment\n\ninit 1 2 0.5\nodom 0.0 0.1 0.2 # trailing\nobs 0.5 2.0 -0.3 17\nobs 0.5 3.0 0.3\ntruth 0.5 1 2 0.5\n";
        let lines = parse_log(log).expect("parses");
        assert_eq!(lines.len(), 5);
        assert_eq!(lines[0].line, 3);
        assert_eq!(
            lines[0].record,
            Record::Init(Pose2 {
                x: 1.0,
                y: 2.0,
                theta: 0.5
            })
        );
        assert_eq!(
            lines[2].record,
            Record::Obs {
                t: 0.5,
                obs: Observation {
                    range: 2.0,
                    bearing: -0.3,
                    id: Some(17)
                }
            }
        );
        assert!(matches!(
            lines[3].record,
            Record::Obs {
                obs: Observation { id: None, .. },
                ..
            }
        ));
        let wheels = parse_log("wheels 1 0.5 -0.5\r\nwheels 2 0 0\r\n").expect("parses");
        assert_eq!(wheels.len(), 2);
    }

    #[test]
    fn errors_name_the_line_and_the_token() {
        assert_eq!(
            err("odom 0 0 0\n\n\n\n\n\n\n\n\n\n\nobs 1 abc 0.2\n"),
            "line 12: bad number 'abc' for RANGE"
        );
        assert_eq!(err("obs 1 2"), "line 1: missing BEARING");
        assert_eq!(
            err("obs 1 2 nan"),
            "line 1: bad number 'nan' for BEARING (must be finite)"
        );
        assert_eq!(
            err("obs 1 2 0.1 -4"),
            "line 1: bad id '-4' for ID (must be an integer 0..=4294967295)"
        );
        assert_eq!(
            err("obs 1 2 0.1 4 5"),
            "line 1: unexpected '5' after the last field"
        );
        assert_eq!(
            err("odometry 1 2 3"),
            "line 1: unknown record 'odometry' (expected init, odom, wheels, obs or truth)"
        );
        assert_eq!(
            err("odom 2 0 0\nodom 1 0 0"),
            "line 2: time 1 is before the previous record's 2"
        );
        assert_eq!(
            err("odom 1 0 0\ninit 0 0 0"),
            "line 2: init after the first odom, wheels or obs record"
        );
        assert_eq!(
            err("odom 1 0 0\nwheels 2 0 0"),
            "line 2: odom and wheels records in one log (use one motion input)"
        );
        assert_eq!(err("truth 1 2 3"), "line 1: missing THETA");
        assert_eq!(err("wheels x"), "line 1: bad number 'x' for T");
        assert_eq!(err("init 0 0"), "line 1: missing THETA");
        let long = format!("odom {} 0 0", "9".repeat(30) + &"x".repeat(30));
        assert!(err(&long).ends_with("...' for T"), "{}", err(&long));
    }

    #[test]
    fn velocity_input_matches_the_model() {
        // Straight at 0.5 m/s for 2 s in 0.5 s steps, then a quarter turn in place.
        let mut log = String::from("init 0 0 0\n");
        for i in 0..=4 {
            log.push_str(&format!("odom {} 0.5 0\n", f64::from(i) * 0.5));
        }
        log.push_str("odom 3.0 0 0.5\n");
        log.push_str(&format!("odom {} 0 0\n", 3.0 + std::f64::consts::PI));
        let s = replay(&log, &ReplayParams::default()).expect("runs");
        // The held 0.5 m/s covers 0..2 s and 2..3 s (held until the turn starts).
        assert!((s.final_pose.x - 1.5).abs() < 1e-9, "{:?}", s.final_pose);
        assert!((s.final_pose.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert_eq!(s.poses.len(), 7);
        assert_eq!(s.counts.predictions, 6);
        assert_eq!(s.final_pose, s.dead_reckoning_final_pose);
        let current = ReplayParams {
            odom_hold: OdomHold::Current,
            ..ReplayParams::default()
        };
        let s = replay(&log, &current).expect("runs");
        // Current: 0.5 m/s covers 0..2 s only; the turn covers 2..3 s (0.5 rad).
        assert!((s.final_pose.x - 1.0).abs() < 1e-9, "{:?}", s.final_pose);
        assert!((s.final_pose.theta - 0.5).abs() < 1e-9);
    }

    #[test]
    fn truth_interpolation_and_metrics() {
        let truth = [
            (
                0.0,
                Pose2 {
                    x: 0.0,
                    y: 0.0,
                    theta: 3.0,
                },
            ),
            (
                1.0,
                Pose2 {
                    x: 1.0,
                    y: 0.0,
                    theta: -3.0,
                },
            ),
            (
                5.0,
                Pose2 {
                    x: 2.0,
                    y: 0.0,
                    theta: 0.0,
                },
            ),
        ];
        let p = truth_at(&truth, 0.5, 1.0).expect("inside");
        assert!((p.x - 0.5).abs() < 1e-12);
        // Across the +-pi seam the short way: 3.0 -> -3.0 passes through pi.
        assert!(
            (p.theta.abs() - std::f64::consts::PI).abs() < 1e-9,
            "{}",
            p.theta
        );
        assert_eq!(truth_at(&truth, 1.0, 1.0).map(|p| p.x), Some(1.0));
        assert!(truth_at(&truth, 3.0, 1.0).is_none()); // Gap of 4 s.
        assert!(truth_at(&truth, -1.0, 1.0).is_none());
        assert!(truth_at(&truth, 6.0, 1.0).is_none());
        let poses = [
            TimedPose {
                t: 0.0,
                x: 0.0,
                y: 3.0,
                theta: 3.0,
            },
            TimedPose {
                t: 1.0,
                x: 1.0,
                y: 4.0,
                theta: -3.0,
            },
            TimedPose {
                t: 3.0,
                x: 9.0,
                y: 9.0,
                theta: 0.0,
            },
        ];
        let m = error_metrics(&poses, &truth, 1.0);
        assert_eq!(m.evaluated, 2);
        assert!((m.ate_rmse_m - 12.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(m.ate_max_m, 4.0);
        assert_eq!(m.heading_rmse_deg, 0.0);
        // A track that is the truth rotated and shifted aligns perfectly.
        let truth: Vec<(f64, Pose2)> = (0..10)
            .map(|i| {
                (
                    f64::from(i),
                    Pose2 {
                        x: f64::from(i),
                        y: f64::from(i * i) * 0.1,
                        theta: 0.0,
                    },
                )
            })
            .collect();
        let (s, c) = 0.7f64.sin_cos();
        let poses: Vec<TimedPose> = truth
            .iter()
            .map(|(t, p)| TimedPose {
                t: *t,
                x: c * p.x - s * p.y + 3.0,
                y: s * p.x + c * p.y - 1.0,
                theta: 0.7,
            })
            .collect();
        let m = error_metrics(&poses, &truth, 1.0);
        assert!(m.ate_rmse_m > 1.0);
        assert!(m.ate_aligned_rmse_m < 1e-9, "{m:?}");
    }

    #[test]
    fn a_bad_parameter_is_a_run_error() {
        let params = ReplayParams {
            ekf: EkfParams {
                kr: -1.0,
                ..EkfParams::default()
            },
            ..ReplayParams::default()
        };
        let e = replay("odom 0 0 0", &params).unwrap_err();
        assert_eq!(
            e.to_string(),
            "replay: EKF parameter kr: must be finite and >= 0 (got -1)"
        );
    }
}
