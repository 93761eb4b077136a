//! What can go wrong reading a world: [`WorldError`] (the file unreadable, not TOML, not
//! the format, or a value out of range, each naming the file, the line when known and the
//! key) and [`InvalidWorld`] (a value out of range in a world built in code, found by
//! [`World::validate`](super::World::validate)).

use std::fmt;
use std::path::{Path, PathBuf};

/// A world value out of range or inconsistent, found by
/// [`World::validate`](super::World::validate).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InvalidWorld {
    /// The key, in the file's notation (`obstacle[3].radius`).
    pub key: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for InvalidWorld {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.message)
    }
}

impl std::error::Error for InvalidWorld {}

/// A world file that could not be loaded. Displayed as one line:
/// `file:line: key: message` (the line and the key when known).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WorldError {
    /// The file could not be read.
    Read {
        /// The file.
        file: PathBuf,
        /// The operating system's reason.
        message: String,
    },
    /// The text is not valid TOML.
    Syntax {
        /// The file.
        file: PathBuf,
        /// 1-based line, when known.
        line: Option<usize>,
        /// The parser's message.
        message: String,
    },
    /// The TOML does not fit the format: an unknown key, a wrong type, a missing key.
    Schema {
        /// The file.
        file: PathBuf,
        /// 1-based line, when known.
        line: Option<usize>,
        /// Dotted key (`obstacle[3].radius`), empty for the file as a whole.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value is out of range or inconsistent with another.
    Invalid {
        /// The file.
        file: PathBuf,
        /// 1-based line, when known.
        line: Option<usize>,
        /// Dotted key (`obstacle[3].radius`).
        key: String,
        /// What is wrong.
        message: String,
    },
}

impl WorldError {
    /// The file.
    pub fn file(&self) -> &Path {
        match self {
            WorldError::Read { file, .. }
            | WorldError::Syntax { file, .. }
            | WorldError::Schema { file, .. }
            | WorldError::Invalid { file, .. } => file,
        }
    }

    /// The 1-based line, when known.
    pub fn line(&self) -> Option<usize> {
        match self {
            WorldError::Read { .. } => None,
            WorldError::Syntax { line, .. }
            | WorldError::Schema { line, .. }
            | WorldError::Invalid { line, .. } => *line,
        }
    }

    /// The dotted key, empty when the error is not about one key.
    pub fn key(&self) -> &str {
        match self {
            WorldError::Read { .. } | WorldError::Syntax { .. } => "",
            WorldError::Schema { key, .. } | WorldError::Invalid { key, .. } => key,
        }
    }

    /// What is wrong.
    pub fn message(&self) -> &str {
        match self {
            WorldError::Read { message, .. }
            | WorldError::Syntax { message, .. }
            | WorldError::Schema { message, .. }
            | WorldError::Invalid { message, .. } => message,
        }
    }
}

impl fmt::Display for WorldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file().display())?;
        if let Some(line) = self.line() {
            write!(f, ":{line}")?;
        }
        if let WorldError::Read { message, .. } = self {
            return write!(f, ": cannot read: {message}");
        }
        if !self.key().is_empty() {
            write!(f, ": {}", self.key())?;
        }
        write!(f, ": {}", self.message())
    }
}

impl std::error::Error for WorldError {}
