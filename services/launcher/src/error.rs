//! What can go wrong in the launcher, `agv goal`, `agv map save` and `agv status`: each error names the
//! file, process or goal, and keeps the underlying error as its source.

use std::fmt;
use std::path::PathBuf;

use agv_ipc::IpcError;

/// A launcher error: which profile / process / goal, what happened.
#[derive(Debug)]
#[non_exhaustive]
pub enum LaunchError {
    /// A profile file could not be read.
    ReadProfile {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A profile is not valid TOML of the profile schema, or breaks a rule of it.
    Profile {
        /// The file.
        path: PathBuf,
        /// The 1-based line, where the parser knows it.
        line: Option<usize>,
        /// What is wrong, on one line.
        message: String,
    },
    /// No status file: no process set runs in this domain.
    NotRunning {
        /// The status file looked for.
        path: PathBuf,
        /// Why it could not be read.
        source: std::io::Error,
    },
    /// The status file is not the launcher's JSON.
    Status {
        /// The status file.
        path: PathBuf,
        /// The parser's error.
        source: serde_json::Error,
    },
    /// The shared-memory transport failed.
    Ipc(IpcError),
    /// A process could not be started.
    Spawn {
        /// The process's name in the profile.
        process: String,
        /// The program.
        program: PathBuf,
        /// The OS's error.
        source: std::io::Error,
    },
    /// A process exited before it reported ready.
    ExitedBeforeReady {
        /// The process's name in the profile.
        process: String,
        /// How it ended (exit code or signal).
        status: String,
    },
    /// A process did not report ready in time.
    NotReady {
        /// The process's name in the profile.
        process: String,
        /// Its `ready_timeout_s`.
        timeout_s: f64,
        /// The log text it was to print.
        ready_log: String,
    },
    /// A stop (SIGINT/SIGTERM) was requested while the set was starting.
    StopDuringStartUp,
    /// A goal ended without being reached.
    Goal {
        /// The goal's id.
        goal_id: u32,
        /// How it ended.
        problem: GoalProblem,
    },
    /// No planner answered a cancel within 3 s.
    NoPlannerForCancel {
        /// The domain (`default` for none).
        domain: String,
    },
    /// `agv goal` or `agv map save` was interrupted (a goal stays in force).
    Interrupted,
    /// `agv map save`: the estimator wrote no map.
    MapSave(MapSaveProblem),
}

/// Why `agv map save` got no map written.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum MapSaveProblem {
    /// No answer within the timeout.
    NoAnswer {
        /// The domain (`default` for none).
        domain: String,
        /// The timeout, s.
        timeout_s: f64,
        /// The request reached a subscriber (an estimator) that did not answer.
        delivered: bool,
    },
    /// The estimator has no file to write (`estimator.save_map_file` empty, as when
    /// localising).
    NotConfigured,
    /// The write failed.
    Failed {
        /// The file tried.
        path: String,
        /// The OS's error, as the estimator reported it.
        error: String,
    },
    /// The estimator answered that it was still writing the previous map, every time it
    /// was asked within the timeout (a slow or stuck disk).
    StillBusy {
        /// The timeout, s.
        timeout_s: f64,
    },
    /// `--timeout` not a finite number of seconds in (0, 3600].
    BadTimeout {
        /// The value given.
        timeout_s: f64,
    },
    /// An answer this version does not know.
    UnknownOutcome {
        /// Its code.
        code: u8,
    },
}

/// How a goal followed by `agv goal --wait` ended without being reached.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum GoalProblem {
    /// The planner gave up on it (no path within `planner.give_up_s`).
    GaveUp,
    /// It was cancelled.
    Cancelled,
    /// No planner answered within 3 s.
    NoPlanner {
        /// The domain (`default` for none).
        domain: String,
    },
    /// Not reached within the timeout.
    NotReached {
        /// The timeout, s.
        timeout_s: f64,
    },
}

impl fmt::Display for LaunchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ReadProfile { path, source } => {
                write!(f, "{}: cannot read: {source}", path.display())
            }
            Self::Profile {
                path,
                line: Some(l),
                message,
            } => write!(f, "{}:{l}: {message}", path.display()),
            Self::Profile {
                path,
                line: None,
                message,
            } => write!(f, "{}: {message}", path.display()),
            Self::NotRunning { path, source } => write!(
                f,
                "no process set is running here ({}: {source}); start one with `agv run --profile NAME`",
                path.display()
            ),
            Self::Status { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Ipc(e) => write!(f, "{e}"),
            Self::Spawn {
                process,
                program,
                source,
            } => write!(f, "{process}: cannot start {}: {source}", program.display()),
            Self::ExitedBeforeReady { process, status } => {
                write!(f, "{process} exited before it was ready ({status})")
            }
            Self::NotReady {
                process,
                timeout_s,
                ready_log,
            } => write!(
                f,
                "{process} was not ready within {timeout_s:.1} s (waited for a line containing {ready_log:?})"
            ),
            Self::StopDuringStartUp => f.write_str("stop requested during start-up"),
            Self::Goal { goal_id, problem } => match problem {
                GoalProblem::GaveUp => write!(
                    f,
                    "goal {goal_id}: the planner gave up on it (no path within planner.give_up_s)"
                ),
                GoalProblem::Cancelled => write!(f, "goal {goal_id}: cancelled"),
                GoalProblem::NoPlanner { domain } => write!(
                    f,
                    "goal {goal_id}: no planner answered within 3 s: is a process set running in domain {domain}?"
                ),
                GoalProblem::NotReached { timeout_s } => {
                    write!(f, "goal {goal_id}: not reached within {timeout_s:.0} s")
                }
            },
            Self::NoPlannerForCancel { domain } => write!(
                f,
                "no planner answered within 3 s: is a process set running in domain {domain}?"
            ),
            Self::Interrupted => f.write_str("interrupted (a goal stays in force)"),
            Self::MapSave(p) => match p {
                MapSaveProblem::NoAnswer {
                    domain,
                    timeout_s,
                    delivered: true,
                } => write!(
                    f,
                    "the estimator in domain {domain} took the request but did not answer within {timeout_s:.1} s (its log says what it did)"
                ),
                MapSaveProblem::NoAnswer {
                    domain,
                    timeout_s,
                    delivered: false,
                } => write!(
                    f,
                    "no estimator took the request within {timeout_s:.1} s: is a process set running in domain {domain}?"
                ),
                MapSaveProblem::NotConfigured => f.write_str(
                    "the estimator wrote nothing: its estimator.save_map_file is empty (set it to a file in the configuration; when localising the map is the file it loaded)",
                ),
                MapSaveProblem::Failed { path, error } => {
                    write!(f, "the estimator could not write {path}: {error}")
                }
                MapSaveProblem::StillBusy { timeout_s } => write!(
                    f,
                    "the estimator was still writing the previous map every time it was asked within {timeout_s:.1} s: nothing new written (is its disk slow or full? its log says)"
                ),
                MapSaveProblem::BadTimeout { timeout_s } => write!(
                    f,
                    "--timeout {timeout_s}: must be a number of seconds above 0 and at most 3600"
                ),
                MapSaveProblem::UnknownOutcome { code } => write!(
                    f,
                    "the estimator answered with outcome code {code}, unknown to this agv: is it another version?"
                ),
            },
        }
    }
}

impl std::error::Error for LaunchError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::ReadProfile { source, .. }
            | Self::NotRunning { source, .. }
            | Self::Spawn { source, .. } => Some(source),
            Self::Status { source, .. } => Some(source),
            Self::Ipc(e) => Some(e),
            _ => None,
        }
    }
}

impl From<IpcError> for LaunchError {
    fn from(e: IpcError) -> Self {
        Self::Ipc(e)
    }
}
