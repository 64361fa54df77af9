//! The user-facing error of the command line: one line, naming the problem and the fix.

use spherojam_core::{BoxError, SetupError, SimError};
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
    /// The system the parameters describe cannot be built (the engine's error).
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The box cannot hold the list's cutoff (the engine's error).
    #[error(transparent)]
    Box(#[from] BoxError),
    /// A simulation cannot be assembled from the parameters (the engine's error).
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A run stopped because its physics broke down (a non-finite state, an overlap too deep).
    #[error("{source}; the last good checkpoint is in {}", dir.display())]
    Stopped {
        /// Why it stopped.
        source: SimError,
        /// The run directory.
        dir: PathBuf,
    },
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

    /// Process exit code: 2 for bad input, unreadable or malformed files and runs stopped by
    /// their physics (a parameter such as dt is the fix), 1 for failures writing output or
    /// failed sweep runs.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Io(IoError::Read { .. } | IoError::Format(_))
            | CliError::Input(_)
            | CliError::Setup(_)
            | CliError::Box(_)
            | CliError::Sim(_)
            | CliError::Stopped { .. } => 2,
            CliError::Io(IoError::Write { .. }) | CliError::Failed(_) => 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run stopped by its physics is one line naming the engine's reason and where the
    /// last good checkpoint is, and exits with code 2, as the engine's setup errors do.
    #[test]
    fn stops_name_the_reason_and_the_checkpoint() {
        let source = SimError::DeepOverlap { step: 7, i: 1, j: 2, mu: 1e-4 };
        let e = CliError::Stopped { source, dir: PathBuf::from("runs/a") };
        let msg = e.to_string();
        assert!(msg.starts_with("overlap too deep at step 7: particles 1 and 2"), "{msg}");
        assert!(msg.ends_with("; the last good checkpoint is in runs/a"), "{msg}");
        assert!(!msg.contains('\n'));
        assert_eq!(e.exit_code(), 2);
        let setup = CliError::from(SetupError::from(
            spherojam_core::limits::PHI.check("phi", 2.0).unwrap_err(),
        ));
        assert_eq!(setup.exit_code(), 2);
    }
}
