//! `ldem` under an MPI launcher (`mpirun -n 4 ldem run case.toml`; the feature `mpi`): one
//! run in parts, a part per rank (`ldem_run::run_in_parts`), rank 0 writing the run
//! directory. Every rank reads the same case; rank 0 prepares the whole lattice (its observer
//! writes the outputs, and its time step is every rank's), the others only their own share of
//! it (`ldem_case::prepare_part`). The seed of a case that draws at random without one is
//! rank 0's.
//!
//! Errors: an error before the run (a bad case, a directory that cannot be written, more ranks
//! than the lattice has node blocks) is agreed by all ranks: one message (rank 0's, or the
//! first failing rank's), every rank exiting with its code. A panic on any rank prints its
//! message and ends the whole job (`MPI_Abort`), so no rank waits for it forever; so does a
//! killed rank (the launcher ends the job).

use crate::Command;
use crate::commands::{Progress, RunArgs, conclude};
use crate::error::{CliError, ExitCode};
use crate::study_cmd::{self, McArgs, RateEffectArgs, SizeEffectArgs, StudyArgs};
use ldem_case::{load_case, resolve_seed};
use ldem_io::RunDir;
use ldem_mpi::{Mpi, World};
use ldem_run::{Resume, RunOptions};
use std::path::PathBuf;

/// Exit code of a failure of MPI itself (a message too large, a library without the thread
/// support `ldem` needs).
pub const MPI_FAILURE: i32 = 70;

/// Runs `command` on this rank of an MPI job; returns the process's exit code.
pub fn main(command: Command) -> i32 {
    let world = match World::init() {
        Ok(w) => w,
        Err(e) => {
            eprintln!("ldem: MPI: {e}");
            return MPI_FAILURE;
        }
    };
    let (rank, size) = world.rank();
    if size == 1 {
        return match crate::dispatch(command) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("ldem: {e}");
                e.exit_code()
            }
        };
    }
    // A panic on one rank ends the job, instead of leaving the others waiting for it.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        hook(info);
        eprintln!("ldem (rank {rank} of {size}): ending every rank of the job");
        ldem_mpi::abort_world(MPI_FAILURE);
    }));
    match command {
        Command::Run(a) => run(a, &world),
        Command::Mc(a) => {
            let again = a.clone();
            study(Command::Mc(a), &world, move |dir| {
                Command::Mc(McArgs {
                    case: None,
                    study: resumed(again.study, dir),
                })
            })
        }
        Command::SizeEffect(a) => {
            let again = a.clone();
            study(Command::SizeEffect(a), &world, move |dir| {
                Command::SizeEffect(SizeEffectArgs {
                    case: None,
                    study: resumed(again.study.clone(), dir),
                    ..again
                })
            })
        }
        Command::RateEffect(a) => {
            let again = a.clone();
            study(Command::RateEffect(a), &world, move |dir| {
                Command::RateEffect(RateEffectArgs {
                    case: None,
                    study: resumed(again.study.clone(), dir),
                    ..again
                })
            })
        }
        _ => {
            if rank == 0 {
                eprintln!(
                    "ldem: on {size} MPI ranks only `ldem run` (a run in parts) and the studies `ldem mc`, `size-effect` and `rate-effect` (realizations spread over the ranks) run; run this command without mpirun (or with -n 1)"
                );
            }
            2
        }
    }
}

/// The arguments of `--resume DIR` for a study's arguments.
fn resumed(a: StudyArgs, dir: PathBuf) -> StudyArgs {
    StudyArgs {
        n: None,
        out: None,
        set: Vec::new(),
        seed: None,
        force: false,
        resume: Some(dir),
        ..a
    }
}

/// A study on the ranks of a job: every rank runs its share of the realizations into the
/// study directory rank 0 opens (each realization's run directory and journal line, as on
/// threads); then rank 0 makes the study's outputs from the journal (`again`: the command
/// that resumes the study in a directory, which then has nothing left to run), byte for byte
/// those of the study on threads.
fn study(command: Command, world: &World, again: impl FnOnce(PathBuf) -> Command) -> i32 {
    let (rank, size) = world.rank();
    study_cmd::set_share(Some(study_cmd::Share {
        rank,
        size,
        all: ldem_mpi::all_true,
        first: ldem_mpi::first_u64,
    }));
    let share = crate::dispatch(command);
    study_cmd::set_share(None);
    let code = match &share {
        Err(CliError::Interrupted { signal: 0, message })
            if message.starts_with(ldem_run::study::SHARE_DONE) =>
        {
            0
        }
        Ok(()) => 0,
        Err(e) => e.exit_code(),
    };
    let mut mpi = world.transport();
    let codes: Vec<i32> =
        ldem_core::part::Transport::all_gather(&mut mpi, code.to_le_bytes().to_vec())
            .iter()
            .map(|b| i32::from_le_bytes(b[..4].try_into().unwrap_or([0; 4])))
            .collect();
    if let Some(first) = codes.iter().position(|&c| c != 0) {
        if rank == first
            && let Err(e) = &share
        {
            let who = if rank == 0 {
                String::new()
            } else {
                format!(" (rank {rank} of {size})")
            };
            eprintln!("ldem{who}: {e}");
        }
        return codes[first];
    }
    if rank != 0 {
        return 0;
    }
    let Some(dir) = study_cmd::shared_out() else {
        eprintln!("ldem: the study's directory is not known");
        return MPI_FAILURE;
    };
    study_cmd::OUTPUTS_PASS.store(true, std::sync::atomic::Ordering::Relaxed);
    match crate::dispatch(again(dir)) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("ldem: {e}");
            e.exit_code()
        }
    }
}

/// What a rank has before the run.
struct Ready {
    case: ldem_case::case::Case,
    prepared: ldem_run::Preparation,
    resume: Option<Resume>,
    /// Rank 0's run directory.
    dir: Option<RunDir>,
    /// The run directory, where every rank saves its files of the checkpoints.
    out: PathBuf,
    threads: usize,
    quiet: bool,
}

fn run(a: RunArgs, world: &World) -> i32 {
    let (rank, size) = world.rank();
    // A finished run has nothing to resume, as without MPI (every rank reads the same status).
    if let Some(d) = &a.resume
        && let Ok(ldem_io::ResumeState::Finished { step }) = RunDir::resume_state(d)
    {
        if rank == 0 && !a.quiet {
            eprintln!(
                "ldem: {}: finished at step {step}: nothing to resume",
                d.display()
            );
        }
        return 0;
    }
    let mut mpi = world.transport();
    let ready = ready(&a, rank, &mut mpi);
    // Every rank says whether it is ready; the first failure is the one reported.
    let codes: Vec<i32> = ldem_core::part::Transport::all_gather(
        &mut mpi,
        ready
            .as_ref()
            .err()
            .map_or(0, |e| e.exit_code())
            .to_le_bytes()
            .to_vec(),
    )
    .iter()
    .map(|b| i32::from_le_bytes(b[..4].try_into().unwrap_or([0; 4])))
    .collect();
    if let Some(first) = codes.iter().position(|&c| c != 0) {
        if let Err(e) = &ready
            && rank == first
        {
            let who = if rank == 0 {
                String::new()
            } else {
                format!(" (rank {rank} of {size})")
            };
            eprintln!("ldem{who}: {e}");
            if let Some(d) = ready.as_ref().ok().and_then(|r| r.dir.as_ref()) {
                d.write_error(e);
            }
        }
        // A rank that was ready but another was not: rank 0 records it in its directory.
        if let (Ok(r), 0) = (&ready, rank)
            && let Some(d) = &r.dir
        {
            d.write_error(&CliError::Usage(format!(
                "rank {first} of {size} could not start the run"
            )));
        }
        return codes[first];
    }
    let Ok(Ready {
        case,
        prepared,
        resume,
        mut dir,
        out,
        threads,
        quiet,
    }) = ready
    else {
        return MPI_FAILURE;
    };
    // This rank's share: own and halo nodes, own and halo bars (for ranks.json).
    let extent = |p: &ldem_core::part::Part| {
        [
            p.hi - p.lo,
            (p.end - p.base) - (p.hi - p.lo),
            p.bar_hi - p.bar_lo,
            p.halo_bars,
        ]
    };
    let share = match &prepared {
        ldem_run::Preparation::Whole(p) => ldem_core::part::split(&p.model, size)
            .ok()
            .and_then(|r| r.get(rank).copied())
            .map(|(lo, hi)| {
                extent(&ldem_core::part::extent(
                    &p.model,
                    &p.setup.loading,
                    rank,
                    lo,
                    hi,
                ))
            }),
        ldem_run::Preparation::Part(p) => Some(extent(&p.part)),
    }
    .unwrap_or_default();
    let whole_at_0 = ldem_run::whole_needed(&case);
    if rank == 0 && !quiet && case.output.vtk_pieces {
        match &whole_at_0 {
            Some(why) => eprintln!("ldem: rank 0 holds the whole lattice: {why}"),
            None => eprintln!(
                "ldem: no rank holds the whole lattice; the final state is written in pieces"
            ),
        }
    }
    let whole_at_0 = whole_at_0.is_some();
    let options = RunOptions {
        threads: Some(threads),
        stop: Some(crate::signals::install()),
    };
    let quiet = quiet || rank != 0;
    let mut progress = Progress::new(quiet);
    let result = match &mut dir {
        Some(d) => ldem_run::run_in_parts(
            &case,
            prepared,
            &options,
            resume,
            &mut mpi,
            &mut (&mut progress, &mut *d),
        ),
        None => ldem_run::run_in_parts(
            &case,
            prepared,
            &options,
            resume,
            &mut mpi,
            &mut ldem_io::PartDir::new(&out),
        ),
    };
    progress.finish();
    let t = mpi.traffic();
    let report = ldem_core::part::Transport::gather(
        &mut mpi,
        format!(
            "{} {} {:.6} {} {} {:.6} {} {} {:.6} {} {} {} {}",
            t.exchanges,
            t.halo_bytes,
            t.halo_seconds,
            t.collectives,
            t.collective_bytes,
            t.collective_seconds,
            t.gathers,
            t.gather_bytes,
            t.gather_seconds,
            share[0],
            share[1],
            share[2],
            share[3]
        )
        .into_bytes(),
    );
    let result = match result {
        Ok(r) => r,
        Err(e) => {
            if rank == 0 {
                eprintln!("ldem: {e}");
                if let Some(d) = &dir {
                    d.write_error(&e);
                }
            }
            return e.exit_code();
        }
    };
    let (Some(result), Some(dir)) = (result, dir.as_mut()) else {
        return 0;
    };
    if let Some(all) = report {
        let ranks = ranks_json(&all, &result, whole_at_0);
        let path = dir.dir().join("ranks.json");
        if let Err(e) = ldem_io::write_atomic(&path, ranks.as_bytes()) {
            eprintln!("ldem: {e}");
            return e.exit_code();
        }
        if !a.quiet {
            eprintln!(
                "ldem: {size} ranks x {threads} thread{}; what each rank sent and waited for is in {}",
                if threads == 1 { "" } else { "s" },
                path.display()
            );
        }
    }
    match conclude(&result, dir, a.quiet) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("ldem: {e}");
            e.exit_code()
        }
    }
}

/// `ranks.json`: per rank, its share of the lattice (own and halo nodes, own and halo bars),
/// the halo exchanges and collectives, the bytes it sent in them and the seconds it spent in
/// MPI calls, against the run's wall time.
fn ranks_json(all: &[Vec<u8>], result: &ldem_run::RunResult, whole_at_0: bool) -> String {
    let size = all.len();
    let wall = result.wall_seconds;
    let rows: Vec<serde_json::Value> = all
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let t = String::from_utf8_lossy(b).to_string();
            let v: Vec<&str> = t.split_whitespace().collect();
            let int = |i: usize| v.get(i).and_then(|x| x.parse::<u64>().ok()).unwrap_or(0);
            let sec = |i: usize| {
                v.get(i)
                    .and_then(|x| x.parse::<f64>().ok())
                    .unwrap_or(f64::NAN)
            };
            let mut row = serde_json::json!({
                "rank": k,
                "halo_exchanges": int(0),
                "halo_bytes_sent": int(1),
                "halo_bytes_sent_per_exchange": int(1) / int(0).max(1),
                "halo_seconds": sec(2),
                "collectives": int(3),
                "collective_bytes_sent": int(4),
                "collective_seconds": sec(5),
                "state_gathers": int(6),
                "state_gather_bytes_sent": int(7),
                "state_gather_seconds": sec(8),
                "stepping_mpi_fraction_of_wall": (sec(2) + sec(5)) / wall.max(1e-9),
            });
            row["own_nodes"] = int(9).into();
            row["halo_nodes"] = int(10).into();
            row["own_bars"] = int(11).into();
            row["halo_bars"] = int(12).into();
            row
        })
        .collect();
    serde_json::to_string_pretty(&serde_json::json!({
        "ranks": size,
        "threads_per_rank": result.threads,
        "wall_seconds": wall,
        "steps": result.responses.steps,
        "rank_0_holds_the_whole_lattice": whole_at_0,
        "per_rank": rows,
    }))
    .unwrap_or_default()
        + "\n"
}

/// Reads the case (or the checkpoint) and prepares it; rank 0 opens the run directory.
fn ready(a: &RunArgs, rank: usize, mpi: &mut Mpi) -> Result<Ready, CliError> {
    let quiet = a.quiet;
    if let Some(d) = &a.resume {
        let (case, ck) = resume_on(d, mpi)?;
        let threads = a.threads.unwrap_or(case.run.threads as usize);
        let prepared = prepare_on(&case, rank, mpi)?;
        // A rank that holds the whole lattice reads the whole state; the others their share
        // of a run in parts' files. Rank 0 opens the directory to continue it (its lock).
        let (resume, dir) = match (rank, &prepared) {
            (0, ldem_run::Preparation::Whole(_)) => {
                let (_, r, w) = RunDir::resume_from(d, case.clone(), ck)?;
                (r, Some(w))
            }
            (0, ldem_run::Preparation::Part(p)) => {
                let (_, r, w) = RunDir::resume_share_from(d, case.clone(), ck, &p.part)?;
                (r, Some(w))
            }
            (_, ldem_run::Preparation::Part(p)) => (ck.into_resume_own(d, &p.part)?, None),
            (_, ldem_run::Preparation::Whole(_)) => (ck.into_resume(d)?, None),
        };
        if rank == 0 && !quiet {
            let n = ldem_run::thread_pool(threads)?.current_num_threads();
            let size = ldem_core::part::Transport::part(mpi).1;
            eprintln!(
                "ldem: interrupted at step {}: resuming on {size} ranks x {n} thread{}",
                resume.solver.step,
                if n == 1 { "" } else { "s" }
            );
        }
        return Ok(Ready {
            case,
            prepared,
            resume: Some(resume),
            dir,
            out: d.clone(),
            threads,
            quiet,
        });
    }
    let mut case = load_case(a.case.as_deref(), &a.set)?;
    if let Some(s) = a.seed {
        case.random.seed = Some(s);
        case.validate()?;
    }
    // One seed for every rank: rank 0's (from the clock when the case has none).
    resolve_seed(&mut case);
    let seeds = ldem_core::part::Transport::all_gather(
        mpi,
        case.random.seed.unwrap_or(u64::MAX).to_le_bytes().to_vec(),
    );
    let seed = u64::from_le_bytes(seeds[0][..8].try_into().unwrap_or([0xff; 8]));
    case.random.seed = (seed != u64::MAX).then_some(seed);
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&case.name));
    let threads = a.threads.unwrap_or(case.run.threads as usize);
    let dir = if rank == 0 {
        if !quiet {
            for w in case.warnings() {
                eprintln!("ldem: warning: {w}");
            }
        }
        // A rank's share of the lattice, or the whole where rank 0 must hold it.
        let size = ldem_core::part::Transport::part(mpi).1;
        let whole = ldem_run::whole_needed(&case).is_some();
        case.check_memory_in_parts(ldem_io::available_memory(), size, whole)?;
        Some(RunDir::create(&out, &case, a.force)?)
    } else {
        None
    };
    let prepared = prepare_on(&case, rank, mpi).inspect_err(|e| {
        if let Some(d) = &dir {
            d.write_error(e)
        }
    })?;
    Ok(Ready {
        case,
        prepared,
        resume: None,
        dir,
        out,
        threads,
        quiet,
    })
}

/// The case prepared on rank `rank`: only the rank's own share of the lattice
/// (`ldem_case::prepare_part`: the whole's nodes, not its bars), but at rank 0 the whole
/// when an output of the case needs it (`ldem_run::whole_needed`: its observer then writes
/// the whole lattice's outputs, and the time step is its).
fn prepare_on(
    case: &ldem_case::case::Case,
    rank: usize,
    mpi: &Mpi,
) -> Result<ldem_run::Preparation, CliError> {
    let size = ldem_core::part::Transport::part(mpi).1;
    Ok(if rank == 0 && ldem_run::whole_needed(case).is_some() {
        let p = ldem_case::prepare(case)?;
        // Too many ranks for the lattice: said by rank 0, as by the others.
        ldem_core::part::split(&p.model, size).map_err(|e| CliError::Usage(e.to_string()))?;
        ldem_run::Preparation::Whole(p)
    } else {
        ldem_run::Preparation::Part(ldem_case::prepare_part(case, rank, size)?)
    })
}

/// `--resume DIR`: every rank reads the checkpoint (without changing anything, and without
/// its state, which each reads once it knows its part) before rank 0 opens the directory to
/// continue it, which takes its lock.
fn resume_on(
    dir: &std::path::Path,
    mpi: &mut Mpi,
) -> Result<(ldem_case::case::Case, ldem_io::Checkpoint), CliError> {
    let state = RunDir::resume_state(dir);
    let read = ldem_core::part::Transport::all_gather(mpi, vec![u8::from(state.is_ok())]);
    if let Some(k) = read.iter().position(|b| b.first() != Some(&1)) {
        return Err(match state {
            Err(e) => e,
            Ok(_) => CliError::Io {
                path: dir.display().to_string(),
                message: format!("rank {k} could not read the run directory"),
            },
        });
    }
    state?.resumable(dir)
}
