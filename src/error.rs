//! The library's typed errors: each names the file, line, packet or value that was wrong.

use std::path::PathBuf;

/// Everything that can go wrong in the library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O failure on a named file or directory.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory involved.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// An image that cannot be read or is empty.
    #[error("{path}: cannot read image: {reason}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// A video file that cannot be opened or decoded.
    #[error("cannot read the video {path}: {reason}")]
    Video {
        /// The video file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// Malformed content at a place in a file (line 0 when not line-based).
    #[error("{path}:{line}: {reason}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number, or 0 for the whole file.
        line: usize,
        /// What was wrong.
        reason: String,
    },
    /// An argument or value that does not make sense.
    #[error("invalid {what}: {reason}")]
    Invalid {
        /// The argument or value.
        what: String,
        /// Why.
        reason: String,
    },
    /// A failure of the vehicle link (drone network, video decoder, ...).
    #[error("{0}")]
    Link(String),
    /// The terminal could not be read or drawn on (keys, raw mode, the pilot's view).
    #[error("{0}")]
    Terminal(String),
    /// A failure while flying the simulator forest of a seed.
    #[error("forest {seed}: {source}")]
    InForest {
        /// The forest's seed.
        seed: u64,
        /// What went wrong.
        #[source]
        source: Box<Error>,
    },
    /// A directory another running process is writing (its lock file names that process).
    #[error(
        "{path} is being written by another process (pid {pid}); wait for it to finish (if \
         that process is not sudav, remove the lock file {lock})"
    )]
    Busy {
        /// The directory.
        path: PathBuf,
        /// The writer holding the lock.
        pid: u32,
        /// The lock file.
        lock: PathBuf,
    },
    /// The person stopped the run where it can be resumed (not a failure).
    #[error("{0}")]
    Stopped(String),
    /// The process's signal handlers could not be installed.
    #[error("{0}")]
    Signal(String),
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// An [`Error::Parse`] at `path:line`.
    pub fn parse(path: impl Into<PathBuf>, line: usize, reason: impl Into<String>) -> Self {
        Error::Parse {
            path: path.into(),
            line,
            reason: reason.into(),
        }
    }

    /// An [`Error::Invalid`] for `what`.
    pub fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            reason: reason.into(),
        }
    }
}
