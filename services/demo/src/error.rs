//! Why a demo could not run: each error names the file, the process or the stage, and keeps
//! the underlying error as its source.

use std::fmt;
use std::path::PathBuf;

use agv_ipc::IpcError;
use agv_launcher::LaunchError;

/// A demo that could not run.
#[derive(Debug)]
#[non_exhaustive]
pub enum DemoError {
    /// A file or directory of the run could not be created or written.
    Write {
        /// The file or directory.
        path: PathBuf,
        /// The OS's error.
        source: std::io::Error,
    },
    /// A path could not be made absolute (for the processes, which run elsewhere).
    Path {
        /// The path.
        path: PathBuf,
        /// The OS's error.
        source: std::io::Error,
    },
    /// `--map FILE` names no file.
    NoMapFile(PathBuf),
    /// No free loopback port for the simulated LMS151.
    NoFreePort(std::io::Error),
    /// The vehicle configuration could not be read, or the demo's copy of it is invalid.
    Config(agv_config::ConfigError),
    /// The demo's copy of the configuration could not be written as TOML.
    ConfigText(toml::ser::Error),
    /// The world file could not be read.
    World(agv_world::WorldError),
    /// The world's map could not be exported.
    Map(agv_world::ExportError),
    /// The launch profile could not be read.
    Profile(LaunchError),
    /// The process set could not be started.
    Launch {
        /// The launcher's error.
        source: LaunchError,
        /// The processes' log.
        log: PathBuf,
    },
    /// A process failed while the set was starting.
    StartUpFailed {
        /// The launcher's status of every process at the time.
        status: String,
    },
    /// No pose was published within 60 s of the start.
    NoPose,
    /// The shared-memory transport failed.
    Ipc(IpcError),
    /// The processes' output could not be duplicated into the log.
    Log(std::io::Error),
}

impl fmt::Display for DemoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Write { path, source } => write!(f, "cannot write {}: {source}", path.display()),
            Self::Path { path, source } => write!(f, "{}: {source}", path.display()),
            Self::NoMapFile(p) => write!(f, "--map {}: no such file", p.display()),
            Self::NoFreePort(e) => write!(f, "no free loopback port for the simulated LMS151: {e}"),
            Self::Config(e) => write!(f, "{e}"),
            Self::ConfigText(e) => write!(f, "the demo's configuration: {e}"),
            Self::World(e) => write!(f, "{e}"),
            Self::Map(e) => write!(f, "{e}"),
            Self::Profile(e) => write!(f, "{e}"),
            Self::Launch { source, log } => write!(f, "{source} (see {})", log.display()),
            Self::StartUpFailed { status } => {
                write!(f, "a process failed during start-up: {status}")
            }
            Self::NoPose => f.write_str("no PoseEstimate within 60 s of the start"),
            Self::Ipc(e) => write!(f, "{e}"),
            Self::Log(e) => write!(f, "cannot duplicate the processes' log: {e}"),
        }
    }
}

impl std::error::Error for DemoError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Write { source, .. } | Self::Path { source, .. } => Some(source),
            Self::NoFreePort(e) | Self::Log(e) => Some(e),
            Self::Config(e) => Some(e),
            Self::ConfigText(e) => Some(e),
            Self::World(e) => Some(e),
            Self::Map(e) => Some(e),
            Self::Profile(e) | Self::Launch { source: e, .. } => Some(e),
            Self::Ipc(e) => Some(e),
            Self::NoMapFile(_) | Self::StartUpFailed { .. } | Self::NoPose => None,
        }
    }
}

impl From<IpcError> for DemoError {
    fn from(e: IpcError) -> Self {
        Self::Ipc(e)
    }
}

impl From<agv_config::ConfigError> for DemoError {
    fn from(e: agv_config::ConfigError) -> Self {
        Self::Config(e)
    }
}
