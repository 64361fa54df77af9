//! The user-facing error of the command line: one line, naming the problem and the fix.

use spherojam_io::IoError;
use std::path::PathBuf;

/// Everything that can stop a command. Bad input exits with code 2.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// A file could not be read, written or decoded (the error of the file formats' crate).
    #[error(transparent)]
    Io(#[from] IoError),
    /// An input file or argument is malformed or holds an invalid value.
    #[error("{0}")]
    Input(String),
    /// Some runs of a sweep failed (each failure is recorded in its run directory).
    #[error("{0}")]
    Failed(String),
}

impl CliError {
    /// `path` could not be read.
    pub fn read(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        CliError::Io(IoError::Read { path: path.into(), source })
    }

    /// `path` could not be written.
    pub fn write(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        CliError::Io(IoError::Write { path: path.into(), source })
    }

    /// Process exit code: 2 for bad input, unreadable or malformed files, 1 for failures
    /// writing output or failed runs.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Io(IoError::Read { .. } | IoError::Format(_)) | CliError::Input(_) => 2,
            CliError::Io(IoError::Write { .. }) | CliError::Failed(_) => 1,
        }
    }
}
