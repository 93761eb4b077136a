//! The `estimator` process's start: where its checkpoint is and who it is
//! ([`checkpoint::Identity`]), the checkpoint read once and judged by [`Node::start`], the
//! landmark map file read and set, and the start lines. A bad value is a [`StartError`]
//! naming the configuration key, for the process's one-line configuration error (exit 2).

use std::fmt;
use std::path::PathBuf;

use agv_config::Config;
use agv_ipc::DOMAIN_ENV;
use tracing::info;

use crate::checkpoint::{self, Identity, Loaded};
use crate::map::MapFileError;
use crate::{EkfNewError, Found, Node, NodeParams, SetMapError};

/// Why the estimator cannot start on its configuration.
#[derive(Debug)]
pub enum StartError {
    /// `estimator.map_file` cannot be read or is not a map.
    MapFile {
        /// The configured path.
        path: String,
        /// Why.
        source: MapFileError,
    },
    /// The map in `estimator.map_file` does not fit the filter (too many landmarks, ...).
    SetMap {
        /// The configured path.
        path: String,
        /// Why.
        source: SetMapError,
    },
    /// The filter's parameters (`[estimator]`) are unusable.
    Filter(EkfNewError),
}

impl StartError {
    /// The configuration key at fault.
    pub fn key(&self) -> &'static str {
        match self {
            Self::MapFile { .. } | Self::SetMap { .. } => "estimator.map_file",
            Self::Filter(_) => "estimator",
        }
    }
}

impl fmt::Display for StartError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::MapFile { path, source } => write!(f, "{path}: {source}"),
            Self::SetMap { path, source } => write!(f, "{path}: {source}"),
            Self::Filter(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for StartError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::MapFile { source, .. } => Some(source),
            Self::SetMap { source, .. } => Some(source),
            Self::Filter(e) => Some(e),
        }
    }
}

/// The started node and the files of its process.
#[derive(Debug)]
pub struct Started {
    /// The node, resumed from the checkpoint or started afresh.
    pub node: Node,
    /// The checkpoint's path (`estimator.checkpoint_path`, or [`checkpoint::default_path`]
    /// of the IPC domain when empty).
    pub checkpoint_path: PathBuf,
    /// Where the confirmed landmarks go on a clean stop (`estimator.save_map_file`; empty:
    /// nowhere).
    pub save_map: PathBuf,
}

/// Starts the node on `config` at the monotonic time `now_ns`: reads the IPC domain
/// ([`DOMAIN_ENV`]), the checkpoint and the landmark map file; logs the map and the start.
pub fn start(config: &Config, now_ns: u64) -> Result<Started, StartError> {
    let domain = std::env::var(DOMAIN_ENV).ok().filter(|d| !d.is_empty());
    let checkpoint_path = match config.estimator.checkpoint_path.as_str() {
        "" => checkpoint::default_path(domain.as_deref()),
        p => PathBuf::from(p),
    };
    let identity = Identity {
        domain: domain.unwrap_or_default(),
        boot_id: checkpoint::boot_id(),
        wheel_radius_m: config.vehicle.wheel_radius_m,
        half_track_m: config.vehicle.half_track_m,
    };
    let map_file = &config.estimator.map_file;
    let map = match map_file.as_str() {
        "" => None,
        path => match crate::map::read_map_file(path.as_ref()) {
            Ok(m) => Some(m),
            Err(source) => {
                let path = path.to_string();
                return Err(StartError::MapFile { path, source });
            }
        },
    };
    let params = NodeParams::from_config(config);
    let (mut node, start) = {
        let loaded = checkpoint::load(&checkpoint_path);
        let unreadable;
        let found = match &loaded {
            Loaded::Missing => Found::Missing,
            Loaded::Unreadable(e) => {
                unreadable = e.to_string();
                Found::Unreadable(&unreadable)
            }
            Loaded::Bytes(b) => Found::Bytes(b),
        };
        Node::start(params, identity, now_ns, found).map_err(StartError::Filter)?
    };
    if let Some(map) = &map {
        node.set_map(map).map_err(|source| StartError::SetMap {
            path: map_file.clone(),
            source,
        })?;
        info!(
            map_file = %map_file,
            landmarks = map.len(),
            localize = params.ekf.localize,
            "landmark map loaded"
        );
    }
    start.log(&checkpoint_path);
    Ok(Started {
        node,
        checkpoint_path,
        save_map: PathBuf::from(&config.estimator.save_map_file),
    })
}
