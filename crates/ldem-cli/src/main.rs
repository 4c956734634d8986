//! `ldem`: lattice discrete element simulations of fracture in quasi-brittle solids.

mod commands;
mod error;
mod events_cmd;
mod export_cmd;
mod man;
#[cfg(feature = "mpi")]
mod mpi_cmd;
mod plot_cmd;
mod report;
mod scale_cmd;
mod signals;
mod study_cmd;

use error::ExitCode as _;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use std::path::PathBuf;

/// Lattice discrete element method (LDEM) simulations of fracture in quasi-brittle solids.
#[derive(Parser, Debug)]
#[command(name = "ldem", version = ldem_run::VERSION, about, long_about = None, after_help = error::EXIT_CODES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
pub(crate) enum Command {
    /// Run a case (its specimen and test) to its end, with history, summary and final state.
    Run(commands::RunArgs),
    /// Validate a case and print what follows from it (lattice, bars, time step, memory).
    Check(commands::CheckArgs),
    /// Write the default case, commented, to FILE (or to standard output).
    Init {
        /// Where to write it; standard output if not given.
        file: Option<PathBuf>,
        /// Overwrite FILE if it exists.
        #[arg(short, long)]
        force: bool,
    },
    /// Measure bar-steps per second and bytes per bar on a 20 x 20 x 40 box.
    Bench(commands::BenchArgs),
    /// Plot the histories of one or more runs on one set of axes.
    Plot(plot_cmd::PlotArgs),
    /// The scale law: dimensionless groups, similar cases, the paper's verification and eq. 18.
    Scale(scale_cmd::ScaleArgs),
    /// Monte Carlo: N realizations of a heterogeneous case, their mean, spread and curves.
    Mc(study_cmd::McArgs),
    /// The size effect: similar specimens of growing size, N realizations each, and fits.
    SizeEffect(study_cmd::SizeEffectArgs),
    /// The rate effect: one specimen at several strain rates, N realizations each.
    RateEffect(study_cmd::RateEffectArgs),
    /// Acoustic emission of a run recorded with output.events: events, b-values, pictures.
    Events(events_cmd::EventsArgs),
    /// Write the final state of a finished run in another format (a LAMMPS data file).
    Export(export_cmd::ExportArgs),
    /// Print the completion script of a shell (bash, zsh, fish, elvish, powershell).
    Completions(man::CompletionsArgs),
    /// Print the manual page (or write one per subcommand into --out DIR).
    Man(man::ManArgs),
}

/// The command line, with the exit codes in the help of every command and subcommand.
fn command() -> clap::Command {
    fn with_codes(c: clap::Command) -> clap::Command {
        let names: Vec<String> = c
            .get_subcommands()
            .map(|s| s.get_name().to_string())
            .collect();
        names
            .into_iter()
            .fold(c.after_help(error::EXIT_CODES), |c, n| {
                c.mut_subcommand(n, with_codes)
            })
    }
    with_codes(Cli::command())
}

fn main() {
    // Writing into a closed pipe (`ldem check | head`) ends the program quietly, as for any
    // Unix tool, instead of failing on the next print.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        // A file-size limit makes writes fail with an error (exit 74) instead of killing us.
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    // Arrays of a MiB or more get pages of their own, returned to the system when freed: a
    // fixed threshold (glibc otherwise raises it to the largest array freed, up to 32 MiB, and
    // keeps what is freed below it for later), so that a study or `ldem scale verify` running
    // case after case peaks at its largest case, not at that plus what the cases before it
    // left (docs/performance.md, "What a run holds").
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: a malloc tuning call, before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 20);
    }
    let cli = match command()
        .try_get_matches()
        .and_then(|m| Cli::from_arg_matches(&m))
    {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            std::process::exit(if e.use_stderr() { 2 } else { 0 });
        }
    };
    #[cfg(feature = "mpi")]
    if ldem_mpi::launched() {
        std::process::exit(mpi_cmd::main(cli.command));
    }
    let result = dispatch(cli.command);
    if let Err(e) = result {
        eprintln!("ldem: {e}");
        std::process::exit(e.exit_code());
    }
}

/// Runs one command in this process.
pub(crate) fn dispatch(cmd: Command) -> Result<(), error::CliError> {
    match cmd {
        Command::Run(a) => commands::run(a),
        Command::Check(a) => commands::check(a),
        Command::Init { file, force } => commands::init(file, force),
        Command::Bench(a) => commands::bench(a),
        Command::Plot(a) => plot_cmd::plot(a),
        Command::Scale(a) => scale_cmd::run(a),
        Command::Mc(a) => study_cmd::mc(a),
        Command::SizeEffect(a) => study_cmd::size_effect(a),
        Command::RateEffect(a) => study_cmd::rate_effect(a),
        Command::Events(a) => events_cmd::events(a),
        Command::Export(a) => export_cmd::export(a),
        Command::Completions(a) => man::completions(a, command()),
        Command::Man(a) => man::man(a, command()),
    }
}
