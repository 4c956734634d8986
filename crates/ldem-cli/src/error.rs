//! Errors and exit codes.
//!
//! | code | meaning |
//! |---|---|
//! | 0 | success |
//! | 2 | bad command line |
//! | 4 | numerical failure (a NaN, or an energy residual that runs away); what was computed so far is written |
//! | 65 | invalid case |
//! | 74 | input/output error |
//! | 130, 143 | interrupted by SIGINT (Ctrl-C) or SIGTERM; outputs so far are written |

/// An error of the `ldem` command, with its exit code.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad command line (exit 2).
    #[error("{0}")]
    Usage(String),
    /// Invalid case (exit 65).
    #[error("invalid case: {0}")]
    Case(String),
    /// Input/output error (exit 74).
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    /// Numerical failure (exit 4).
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// Interrupted by a signal (exit 128 + signal).
    #[error("interrupted by signal {signal}: {message}")]
    Interrupted { signal: i32, message: String },
}

impl CliError {
    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Usage(_) => 2,
            CliError::Case(_) => 65,
            CliError::Io { .. } => 74,
            CliError::Numerical(_) => 4,
            CliError::Interrupted { signal, .. } => 128 + signal,
        }
    }

    /// An I/O error on a path.
    pub fn io(path: &std::path::Path, e: impl std::fmt::Display) -> CliError {
        CliError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        }
    }
}
