//! `ldem export RUN_DIR --format lammps-data [--out FILE]`: the final state of a run in
//! another program's format.

use crate::error::CliError;
use ldem_io::export::{FinalState, lammps_data};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Formats of `ldem export`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// A LAMMPS data file (atom_style bond), which OVITO and LAMMPS read: nodes as atoms
    /// (molecule = fragment, type = nodal mass), unbroken bars as bonds (type = bar family:
    /// 1 corner-normal, 2 centre-normal, 3 diagonal); broken bars are left out.
    LammpsData,
}

#[derive(clap::Args, Debug)]
pub struct ExportArgs {
    /// The directory of a finished run (with summary.json, case.toml and final.vtu).
    pub run_dir: PathBuf,
    /// The format to write.
    #[arg(long, value_enum, default_value = "lammps-data")]
    pub format: Format,
    /// Output file; standard output if not given.
    #[arg(short, long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Overwrite FILE if it exists.
    #[arg(short, long)]
    pub force: bool,
}

/// `ldem export`.
pub fn export(a: ExportArgs) -> Result<(), CliError> {
    let state = FinalState::read(&a.run_dir)?;
    let text = match a.format {
        Format::LammpsData => lammps_data(&state),
    };
    match a.out {
        None => std::io::stdout()
            .write_all(text.as_bytes())
            .map_err(|e| CliError::io(Path::new("standard output"), e)),
        Some(p) => {
            if p.exists() && !a.force {
                return Err(CliError::io(&p, "exists; use --force to overwrite it"));
            }
            ldem_io::write_atomic(&p, text.as_bytes())
        }
    }
}
