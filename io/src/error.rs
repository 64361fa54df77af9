//! The error of reading and writing run files: one line naming the file and what is wrong.

use std::path::PathBuf;

/// Why a file could not be read, written or decoded.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file was read but is malformed, corrupt or does not fit its run (the message names
    /// the file, the problem and the fix).
    #[error("{0}")]
    Format(String),
}
