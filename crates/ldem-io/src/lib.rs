//! The files of the lattice discrete element method: run directories (written by an
//! observer of the run), the history as CSV, the summary as JSON, the state as VTK, the
//! checkpoint codec, the pictures of a run, and exports of its final state (LAMMPS data).
//!
//! ```
//! use ldem_io::RunDir;
//! use ldem_run::{Case, RunOptions, run};
//! let dir = tempfile::tempdir().unwrap();
//! let case = Case::default_with(&[
//!     "geometry.modules=[10,2,2]".into(),
//!     "output.plots=false".into(),
//! ])
//! .unwrap();
//! let mut writer = RunDir::create(dir.path(), &case, false).unwrap();
//! let result = run(&case, &RunOptions::default(), &mut writer).unwrap();
//! writer.finish(&result).unwrap();
//! let history = std::fs::read_to_string(dir.path().join("history.csv")).unwrap();
//! assert_eq!(history.lines().count(), result.rows.len() + 1);
//! ```

pub mod acoustic;
pub mod checkpoint;
pub mod events;
pub mod export;
pub mod lock;
pub mod output;
pub mod pictures;
pub mod rundir;

pub use checkpoint::Checkpoint;
pub use lock::DirLock;
pub use output::{append_line, history_csv, write_atomic};
pub use rundir::{PartDir, ResumeState, RunDir, State, prepare_out, write_status};

/// Available memory of this machine from /proc/meminfo, if known.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
