//! Runs of the lattice discrete element method in memory: one run with its observers and a
//! typed result, and the studies built on runs ([`study`]: Monte Carlo, size and rate
//! effects, with their statistics and fits from [`stats`]) and the scale law's verification
//! and prediction ([`scale`]).
//!
//! ```
//! use ldem_run::{Case, RunOptions, StopReason, run};
//! // The default case on a short, coarse bar, run to failure on one thread.
//! let case = Case::default_with(&["geometry.modules=[10,2,2]".into()]).unwrap();
//! let options = RunOptions { threads: Some(1), ..Default::default() };
//! let result = run(&case, &options, &mut ()).unwrap();
//! assert_eq!(result.stop_reason, StopReason::SpecimenFailed);
//! let s = result.summary();
//! assert!(s.sigma_r.unwrap() > 0.0 && s.broken_bars > 0);
//! ```

pub mod ae;
pub mod bench;
pub mod catalogue;
pub mod check;
pub mod drawing;
pub mod parts;
pub mod response;
pub mod run;
pub mod scale;
pub mod stats;
pub mod study;

pub use check::{Check, PartFigures, check, check_with};
pub use ldem_case::{Case, Error, Prepared, PreparedPart, prepare, prepare_part};
pub use parts::{Piece, Preparation, run_in_parts, whole_needed};
pub use response::Response;
pub use run::{
    BarEvents, Observer, Resume, RunInfo, RunOptions, RunResult, SavedPart, SavedParts, Step,
    StopReason, Summary, run, run_prepared, thread_pool,
};
pub use stats::Stats;
pub use study::{
    MonteCarlo, RateEffect, Realization, RealizationResult, Recorder, SizeEffect, StudyOptions,
    monte_carlo, rate_effect, size_effect,
};

/// The commit this library was built from ("unknown" outside a git checkout).
pub const COMMIT: &str = env!("LDEM_COMMIT");

/// The version and the commit, as `ldem --version` prints them.
pub const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("LDEM_COMMIT"),
    ")"
);
