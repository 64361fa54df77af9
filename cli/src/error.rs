//! The user-facing error of the command line: one line, naming the problem and the fix.

use std::path::PathBuf;

/// Everything that can stop a command. Bad input exits with code 2.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// An input file is malformed or holds an invalid value.
    #[error("{0}")]
    Input(String),
    /// Some runs of a sweep failed (each failure is recorded in its run directory).
    #[error("{0}")]
    Failed(String),
}

impl CliError {
    /// Process exit code: 2 for bad input or unreadable files, 1 for failures writing output or
    /// failed runs.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Read { .. } | CliError::Input(_) => 2,
            CliError::Write { .. } | CliError::Failed(_) => 1,
        }
    }
}

impl From<spherojam_io::IoError> for CliError {
    fn from(e: spherojam_io::IoError) -> Self {
        use spherojam_io::IoError as E;
        match e {
            E::Read { path, source } => CliError::Read { path, source },
            E::Write { path, source } => CliError::Write { path, source },
            E::Format(msg) => CliError::Input(msg),
        }
    }
}
