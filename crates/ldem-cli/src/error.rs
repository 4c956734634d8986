//! Errors and exit codes.
//!
//! | code | meaning |
//! |---|---|
//! | 0 | success |
//! | 2 | bad command line |
//! | 4 | numerical failure (a NaN, or an energy residual that runs away); what was computed so far is written |
//! | 65 | invalid case |
//! | 70 | MPI failure (the feature `mpi`): a panic on a rank, which ends the job |
//! | 74 | input/output error |
//! | 130, 143 | interrupted by SIGINT (Ctrl-C) or SIGTERM; outputs so far are written |

/// The libraries' error, with the exit code the command gives it.
pub use ldem_case::Error as CliError;

/// The exit codes of the command, for `--help`.
pub const EXIT_CODES: &str = "Exit codes: 0 success; 2 bad command line; 4 numerical failure (outputs so far written); 65 invalid case; 70 MPI failure (a panic on a rank ends the job); 74 input/output error; 130/143 interrupted by SIGINT/SIGTERM (outputs so far written, `ldem run --resume` continues).";

/// The process exit code of an error.
pub trait ExitCode {
    fn exit_code(&self) -> i32;
}

impl ExitCode for CliError {
    fn exit_code(&self) -> i32 {
        match self {
            CliError::Usage(_) => 2,
            CliError::Case(_) => 65,
            CliError::Io { .. } => 74,
            CliError::Numerical(_) => 4,
            CliError::Interrupted { signal, .. } => 128 + signal,
        }
    }
}
