//! A run directory: `case.toml`, `status.json`, `history.csv` (rewritten every
//! [`FLUSH_SECONDS`] during the run), `checkpoint.bin`, `frames/` with `lattice.pvd`, and at
//! the end `summary.json`, `final.vtu` and the pictures. [`RunDir`] is the [`Observer`] that
//! writes them; [`RunDir::finish`] writes what a run leaves. A [`RunDir`] holds the
//! directory's lock ([`DirLock`]) for as long as it lives: one process writes a run
//! directory at a time.

use crate::checkpoint::{self, Checkpoint, Saved};
use crate::events::EventsWriter;
use crate::lock::DirLock;
use crate::output::{self, write_atomic};
use crate::pictures::{self, Frames};
use ldem_case::case::Interval;
use ldem_case::{Case, Error};
use ldem_core::solver::SolverState;
use ldem_core::tension::RunState;
use ldem_run::{BarEvents, Observer, Resume, RunInfo, RunResult, Step, StopReason};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Wall seconds between rewrites of `history.csv` during a run.
pub const FLUSH_SECONDS: f64 = 10.0;

/// Prepares an output directory: created if missing; refused if not empty unless `force`.
pub fn prepare_out(dir: &Path, force: bool) -> Result<(), Error> {
    if dir.exists() {
        if !dir.is_dir() {
            return Err(Error::io(dir, "exists and is not a directory"));
        }
        let mut entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
        if entries.next().is_some() && !force {
            return Err(Error::io(
                dir,
                "the output directory exists and is not empty; use --force to write into it, or choose another with --out",
            ));
        }
    } else {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    Ok(())
}

/// The state of a run directory in `status.json`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    /// A process is running it.
    Running,
    /// It reached one of its ends (`stop_reason` says which).
    Finished,
    /// It was stopped by a signal; `ldem run --resume` continues it.
    Interrupted,
    /// It ended with an error (`message` says which).
    Error,
}

impl State {
    /// The word in `status.json`.
    pub fn name(self) -> &'static str {
        match self {
            State::Running => "running",
            State::Finished => "finished",
            State::Interrupted => "interrupted",
            State::Error => "error",
        }
    }
}

/// Writes `status.json`: the state, how the run stopped (for a finished one), a message, and
/// the step and time reached.
pub fn write_status(
    dir: &Path,
    state: State,
    stop_reason: Option<StopReason>,
    message: Option<&str>,
    step: u64,
    time: f64,
) -> Result<(), Error> {
    let v = serde_json::json!({
        "status": state.name(),
        "stop_reason": stop_reason.map(StopReason::name),
        "message": message,
        "step": step,
        "time": time,
        "version": env!("CARGO_PKG_VERSION"),
        "commit": ldem_run::COMMIT,
    });
    let text = serde_json::to_string_pretty(&v).unwrap_or_default() + "\n";
    write_atomic(&dir.join("status.json"), text.as_bytes())
}

/// The observer that writes a run directory as the run goes.
pub struct RunDir {
    dir: PathBuf,
    case: Case,
    case_text: String,
    checkpoint_every: Interval,
    last_checkpoint: Instant,
    last_flush: Instant,
    frames: Option<Frames>,
    resumed_frames: Option<(u64, Vec<(u64, f64)>)>,
    /// The run's time step (a frame's time, from its step).
    dt: f64,
    extra_columns: Vec<String>,
    /// `events.csv`, with `output.events`.
    events: Option<EventsWriter>,
    error: Option<Error>,
    message: Option<String>,
    _lock: DirLock,
}

/// What `ldem run --resume` finds in a directory ([`RunDir::resume_state`]).
#[derive(Debug)]
pub enum ResumeState {
    /// The run reached its end at `step` (its status is `finished`; or, for a run without
    /// a checkpoint, its summary has a complete stop reason: the summary is written after
    /// every other output): nothing to resume.
    Finished { step: u64 },
    /// The run stopped before it wrote a checkpoint: it can only be run again.
    NoCheckpoint { checkpoint_every: String },
    /// The run stopped (a signal, a kill, an error) after its checkpoint at `step`, which
    /// belongs to its case: it can be resumed.
    Interrupted {
        step: u64,
        case: Box<Case>,
        checkpoint: Box<Checkpoint>,
    },
}

impl ResumeState {
    /// The case and checkpoint of a run that can be resumed; a finished run, or one that
    /// stopped before its first checkpoint, refused with what to do (a case error).
    pub fn resumable(self, dir: &Path) -> Result<(Case, Checkpoint), Error> {
        match self {
            ResumeState::Interrupted {
                case, checkpoint, ..
            } => Ok((*case, *checkpoint)),
            ResumeState::Finished { step } => Err(Error::Case(format!(
                "{}: finished at step {step}: nothing to resume",
                dir.display()
            ))),
            ResumeState::NoCheckpoint { checkpoint_every } => Err(Error::Case(format!(
                "{}: stopped before its first checkpoint (run.checkpoint_every = {checkpoint_every}): run it again",
                dir.display()
            ))),
        }
    }
}

fn json_of(path: &Path) -> Option<serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

impl RunDir {
    fn new(dir: &Path, case: &Case, lock: DirLock) -> Result<RunDir, Error> {
        Ok(RunDir {
            dir: dir.to_path_buf(),
            case: case.clone(),
            case_text: case.to_toml(),
            checkpoint_every: case.run.checkpoint_every.interval().map_err(Error::Case)?,
            last_checkpoint: Instant::now(),
            last_flush: Instant::now(),
            frames: None,
            resumed_frames: None,
            dt: f64::NAN,
            extra_columns: Vec::new(),
            events: None,
            error: None,
            message: None,
            _lock: lock,
        })
    }

    /// A new run directory for `case` (created; refused if not empty unless `force`, and
    /// refused while another process holds its lock, `force` or not), with its `case.toml`
    /// and a `running` status.
    pub fn create(dir: &Path, case: &Case, force: bool) -> Result<RunDir, Error> {
        prepare_out(dir, force)?;
        let lock = DirLock::acquire(dir)?;
        output::remove_stale_temporaries(dir);
        output::remove_stale_temporaries(&dir.join("frames"));
        // A run written over another (--force) does not keep its checkpoint, which would
        // belong to the other case, nor its summary, which would claim a finished run.
        for stale in [checkpoint::FILE, "summary.json", crate::events::FILE] {
            let p = dir.join(stale);
            if p.exists() {
                std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
            }
        }
        // Nor another run's checkpoint files or pieces of its final state.
        for stale in [checkpoint::PARTS_DIR, PIECES_DIR] {
            let p = dir.join(stale);
            if p.exists() {
                std::fs::remove_dir_all(&p).map_err(|e| Error::io(&p, e))?;
            }
        }
        write_atomic(&dir.join("case.toml"), case.to_toml().as_bytes())?;
        write_status(dir, State::Running, None, None, 0, 0.0)?;
        let mut w = RunDir::new(dir, case, lock)?;
        if case.output.events {
            w.events = Some(EventsWriter::create(dir)?);
        }
        Ok(w)
    }

    /// What a directory holds for a resume, read without changing anything: its case, and
    /// whether the run finished, stopped before its first checkpoint or can be resumed from
    /// its checkpoint. A directory without `case.toml` is not a run directory (I/O error); a
    /// checkpoint that is truncated, corrupted, foreign or of another case is refused (case
    /// error).
    pub fn resume_state(dir: &Path) -> Result<ResumeState, Error> {
        if !dir.is_dir() {
            return Err(Error::io(
                dir,
                "not a run directory (no such directory); give one that `ldem run` wrote",
            ));
        }
        // A directory a live process writes is neither finished nor resumable.
        DirLock::check_free(dir)?;
        let cp = dir.join("case.toml");
        if !cp.is_file() {
            return Err(Error::io(
                dir,
                "not a run directory (it has no case.toml); give one that `ldem run` wrote (a study directory is resumed by its own command, e.g. `ldem mc --resume DIR`)",
            ));
        }
        if dir.join("study.toml").is_file() {
            return Err(Error::io(
                dir,
                "a study directory, not a run directory: resume it with the command of its study (`ldem mc --resume DIR`, `ldem size-effect --resume DIR` or `ldem rate-effect --resume DIR`, as its study.toml says)",
            ));
        }
        if ["status.json", "summary.json", checkpoint::FILE]
            .iter()
            .all(|f| !dir.join(f).exists())
        {
            return Err(Error::io(
                dir,
                "not a run directory (it has no status.json, summary.json or checkpoint.bin); give one that `ldem run` wrote",
            ));
        }
        let text = std::fs::read_to_string(&cp).map_err(|e| Error::io(&cp, e))?;
        let case = Case::parse(&text, &cp.display().to_string(), &[])?;
        let status = json_of(&dir.join("status.json"));
        let summary = json_of(&dir.join("summary.json"));
        let finished_step = status
            .as_ref()
            .filter(|s| s["status"] == State::Finished.name())
            .and_then(|s| s["step"].as_u64());
        let summary_end = summary
            .as_ref()
            .filter(|s| {
                s["stop_reason"].as_str().is_some_and(|r| {
                    [
                        StopReason::SpecimenFailed,
                        StopReason::EndTime,
                        StopReason::EndStrain,
                    ]
                    .iter()
                    .any(|x| x.name() == r)
                })
            })
            .and_then(|s| s["steps"].as_u64());
        if !dir.join(checkpoint::FILE).exists() {
            if let Some(step) = finished_step.or(summary_end) {
                return Ok(ResumeState::Finished { step });
            }
            return Ok(ResumeState::NoCheckpoint {
                checkpoint_every: match &case.run.checkpoint_every {
                    ldem_case::case::CheckpointEvery::Seconds(v) => format!("{v} (wall seconds)"),
                    ldem_case::case::CheckpointEvery::Text(t) => format!("{t:?}"),
                },
            });
        }
        let ck = Checkpoint::read(dir)?;
        if ck.case_text != case.to_toml() {
            return Err(Error::Case(format!(
                "{}: the checkpoint belongs to another case than {}; start a new run instead (nothing was changed)",
                dir.join(checkpoint::FILE).display(),
                cp.display()
            )));
        }
        let step = ck.solver.step();
        if let Some(step) = finished_step {
            return Ok(ResumeState::Finished { step });
        }
        // A summary of a complete run but no `finished` status: the process was killed
        // while it ended. Resuming from the checkpoint writes the same outputs again, so it
        // is resumed rather than taken as finished.
        Ok(ResumeState::Interrupted {
            step,
            case: Box::new(case),
            checkpoint: Box::new(ck),
        })
    }

    /// Opens an interrupted run directory: its case, where to resume, and the writer (which
    /// holds the directory's lock). Frames written after the checkpoint are removed (they are
    /// written again). Nothing is changed in the directory unless the checkpoint can be
    /// resumed and the lock is taken; a finished run or one without a checkpoint is refused.
    pub fn resume(dir: &Path) -> Result<(Case, Resume, RunDir), Error> {
        let (case, checkpoint) = RunDir::resume_state(dir)?.resumable(dir)?;
        RunDir::resume_from(dir, case, checkpoint)
    }

    /// Opens a run directory to resume from a checkpoint [`RunDir::resume_state`] accepted.
    pub fn resume_from(
        dir: &Path,
        case: Case,
        ck: Checkpoint,
    ) -> Result<(Case, Resume, RunDir), Error> {
        RunDir::resume_with(dir, case, ck, |ck| ck.into_resume(dir))
    }

    /// [`RunDir::resume_from`] for part 0 of a run in parts that holds only its share `part`:
    /// of a run in parts' files it reads only its share ([`Checkpoint::into_resume_own`]).
    pub fn resume_share_from(
        dir: &Path,
        case: Case,
        ck: Checkpoint,
        part: &ldem_core::part::Part,
    ) -> Result<(Case, Resume, RunDir), Error> {
        RunDir::resume_with(dir, case, ck, |ck| ck.into_resume_own(dir, part))
    }

    fn resume_with(
        dir: &Path,
        case: Case,
        mut ck: Checkpoint,
        load: impl FnOnce(Checkpoint) -> Result<Resume, Error>,
    ) -> Result<(Case, Resume, RunDir), Error> {
        let step = ck.solver.step();
        let (frame_every, frames, events_bytes) = (
            ck.frame_every,
            std::mem::take(&mut ck.frames),
            ck.events_bytes,
        );
        // The state first (a run in parts' files read and checked), so that nothing is
        // changed if it cannot be.
        let resume = load(ck)?;
        let lock = DirLock::acquire(dir)?;
        output::remove_stale_temporaries(dir);
        output::remove_stale_temporaries(&dir.join("frames"));
        if let Ok(entries) = std::fs::read_dir(dir.join("frames")) {
            for e in entries.flatten() {
                // A frame's file (`.vtu`, or `.pvtu` and the folder of its pieces).
                let name = e.file_name().to_string_lossy().to_string();
                let stem = name.strip_prefix("frame_").map(|n| {
                    n.strip_suffix(".vtu")
                        .or_else(|| n.strip_suffix(".pvtu"))
                        .unwrap_or(n)
                });
                let k = stem.and_then(|n| n.parse::<u64>().ok());
                if k.is_some_and(|k| k >= step) {
                    let p = e.path();
                    let _ = if p.is_dir() {
                        std::fs::remove_dir_all(&p)
                    } else {
                        std::fs::remove_file(&p)
                    };
                }
            }
        }
        let mut w = RunDir::new(dir, &case, lock)?;
        if case.output.events {
            w.events = Some(EventsWriter::resume(dir, events_bytes)?);
        }
        w.resumed_frames = Some((frame_every, frames));
        write_status(dir, State::Running, None, Some("resumed"), step, 0.0)?;
        Ok((case, resume, w))
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The first error met while writing during the run (the run was stopped by it).
    pub fn take_error(&mut self) -> Option<Error> {
        self.error.take()
    }

    /// A message for `status.json` at the end (what interrupted the run).
    pub fn set_message(&mut self, message: impl Into<String>) {
        self.message = Some(message.into());
    }

    /// Marks the directory as ended by an error.
    pub fn write_error(&self, e: &Error) {
        let _ = write_status(&self.dir, State::Error, None, Some(&e.to_string()), 0, 0.0);
    }

    /// Ends a run into its directory, the one way every caller does it: an error met while
    /// writing during the run is recorded and returned; otherwise what the run leaves is
    /// written ([`RunDir::finish`]), with `interrupted_by` (the signal or what stopped it) in
    /// the status of an interrupted run; a failure to write is recorded in the status too.
    pub fn conclude(
        &mut self,
        result: &RunResult,
        interrupted_by: impl FnOnce() -> String,
    ) -> Result<(), Error> {
        if let Some(e) = self.take_error() {
            self.write_error(&e);
            return Err(e);
        }
        if result.stop_reason == StopReason::Interrupted {
            self.set_message(interrupted_by());
        }
        self.finish(result).inspect_err(|e| self.write_error(e))
    }

    /// Writes what a run leaves: `history.csv`, `final.vtu`, the last frame and
    /// `lattice.pvd`, the pictures, `summary.json`, and the status. The parallel parts run on
    /// a pool of the run's thread count made for them and dropped after: no thread outlives
    /// the call (a library caller's process keeps the threads it had).
    pub fn finish(&mut self, result: &RunResult) -> Result<(), Error> {
        ldem_run::thread_pool(result.threads)?.install(|| self.write_end(result))
    }

    fn write_end(&mut self, result: &RunResult) -> Result<(), Error> {
        let dir = self.dir.clone();
        let dir = dir.as_path();
        if let Some(ev) = &mut self.events {
            ev.flush(true)?;
        }
        write_atomic(
            &dir.join("history.csv"),
            output::history_csv(&result.rows, &result.extra_columns).as_bytes(),
        )?;
        let case = &self.case;
        let frames = &mut self.frames;
        let solver = result.solver.as_ref();
        // `final.vtu`'s arrays are compressed on every thread first; writing it (and the last
        // frame) then overlaps the pictures, which need none of it.
        let final_vtu = match (solver, &result.pieces[..]) {
            (Some(s), []) if case.output.vtk && !case.output.vtk_pieces => {
                Some(output::vtu_parts(s))
            }
            _ => None,
        };
        let files = move || -> Result<(), Error> {
            if case.output.vtk {
                match (solver, &result.pieces[..]) {
                    // A run in parts: every part wrote its piece.
                    (_, pieces @ [_, ..]) => {
                        write_atomic(&dir.join(PVTU), output::pvtu(pieces).as_bytes())?
                    }
                    (Some(s), []) if case.output.vtk_pieces => {
                        let piece =
                            output::write_piece(dir, PIECES_DIR, 0, &output::vtu_whole_piece(s))?;
                        write_atomic(&dir.join(PVTU), output::pvtu(&[piece]).as_bytes())?
                    }
                    (Some(_), []) => {
                        if let Some(parts) = final_vtu {
                            output::write_atomic_parts(&dir.join("final.vtu"), &parts)?
                        }
                    }
                    (None, []) => {
                        return Err(Error::Usage(
                            "the final state stayed in the parts of the run and none wrote its piece: set output.vtk_pieces = true, or prepare the whole lattice at part 0".into(),
                        ));
                    }
                }
            }
            if let Some(frames) = frames {
                // The last step's frame: from the solver, or over the parts' pieces.
                match (solver, result.responses.steps.checked_sub(1)) {
                    (Some(s), _) => frames.write(dir, s)?,
                    (None, Some(step)) if !result.frame_pieces.is_empty() => frames.write_pieces(
                        dir,
                        step,
                        step as f64 * result.dt,
                        &result.frame_pieces,
                    )?,
                    _ => {}
                }
                frames.finish(dir)?;
            }
            Ok(())
        };
        let pictures = || -> Result<(), Error> {
            if case.output.plots {
                pictures::curves(dir, &case.name, &result.rows, &result.extra_columns)?;
                // The final lattice: from the solver, or from what the parts gave of it.
                match (solver, &result.picture) {
                    (Some(s), _) => pictures::lattice(dir, &case.name, s)?,
                    (None, Some(p)) => pictures::lattice_of_shares(dir, &case.name, p)?,
                    (None, None) => {}
                }
            }
            Ok(())
        };
        let (files, pictures) = rayon::join(files, pictures);
        files?;
        pictures?;
        if case.output.events {
            crate::acoustic::write(dir, case, case.output.plots)?;
        }
        // After every other output: a summary means they are all written.
        let summary = serde_json::to_string_pretty(&result.summary()).unwrap_or_default() + "\n";
        write_atomic(&dir.join("summary.json"), summary.as_bytes())?;
        let (steps, time) = (result.responses.steps, result.time_end);
        match result.stop_reason {
            StopReason::NumericalFailure => write_status(
                dir,
                State::Error,
                Some(StopReason::NumericalFailure),
                Some(&format!(
                    "numerical failure: {}",
                    result.failure.as_deref().unwrap_or("")
                )),
                steps,
                time,
            ),
            StopReason::Interrupted => write_status(
                dir,
                State::Interrupted,
                Some(StopReason::Interrupted),
                self.message.as_deref(),
                steps,
                time,
            ),
            r => write_status(dir, State::Finished, Some(r), None, steps, time),
        }
    }

    /// Whether a checkpoint is due at step `steps` (`stopping`: the run's last; none after
    /// a numerical failure).
    fn checkpoint_now(&self, steps: u64, stopping: bool, state: &RunState) -> bool {
        let due = match self.checkpoint_every {
            Interval::Never => false,
            Interval::Seconds(sec) => self.last_checkpoint.elapsed().as_secs_f64() >= sec,
            Interval::Steps(k) => steps > 0 && steps.is_multiple_of(k),
        };
        (due || stopping) && !state.failed
    }

    fn checkpoint(&mut self, s: &Step<'_>, solver: Saved) {
        let (frames, frame_every) = match &self.frames {
            Some(f) => (f.written().to_vec(), f.every),
            None => (Vec::new(), 1),
        };
        // The catalogue on the disk up to the checkpoint's step before the checkpoint that
        // records its length.
        let events_bytes = match &mut self.events {
            Some(ev) => match ev.flush(true) {
                Ok(()) => ev.bytes(),
                Err(e) => {
                    self.error = Some(e);
                    return;
                }
            },
            None => 0,
        };
        let ck = Checkpoint {
            case_text: self.case_text.clone(),
            solver,
            run: *s.state,
            rows: s.rows.to_vec(),
            frames,
            frame_every,
            events_bytes,
        };
        if let Err(e) = write_atomic(&self.dir.join(checkpoint::FILE), &ck.encode()) {
            self.error = Some(e);
        } else if let Saved::Parts(p) = &ck.solver {
            checkpoint::remove_other_parts(&self.dir, p);
        }
    }
}

/// The observer of a part other than part 0 of a run in parts: it saves the part's files of
/// the run's checkpoints into the run directory that part 0 writes (a directory every part
/// sees).
pub struct PartDir {
    dir: PathBuf,
}

impl PartDir {
    /// The observer of a part of the run written into `dir`.
    pub fn new(dir: &Path) -> PartDir {
        PartDir {
            dir: dir.to_path_buf(),
        }
    }
}

/// The parallel VTK file of a final state written in pieces, and the folder of its pieces.
pub const PVTU: &str = "final.pvtu";
pub const PIECES_DIR: &str = "final";

/// Writes a part's piece of the final state (`final/piece-K.vtu`) or of a frame
/// (`frames/frame_STEP/piece-K.vtu`) into the run directory `dir`: its name relative to `dir`,
/// or what went wrong.
fn write_piece_into(dir: &Path, piece: &ldem_run::Piece<'_>) -> Result<String, String> {
    let folder = match piece.frame {
        Some(step) => Frames::pieces_dir(step),
        None => PIECES_DIR.to_string(),
    };
    output::write_piece(dir, &folder, piece.index, &output::vtu_piece(piece))
        .map_err(|e| e.to_string())
}

impl Observer for PartDir {
    fn wants_bar_events(&self) -> bool {
        false
    }

    fn write_piece(&mut self, piece: &ldem_run::Piece<'_>) -> Option<Result<String, String>> {
        Some(write_piece_into(&self.dir, piece))
    }

    fn save_part(
        &mut self,
        index: usize,
        own: &SolverState,
        ranges: [u64; 4],
    ) -> Option<Result<(String, u64, u64), String>> {
        save_part_into(&self.dir, index, own, ranges)
    }
}

/// [`Observer::save_part`] into the run directory `dir`, for part 0 (`RunDir`) and the others
/// (`PartDir`).
fn save_part_into(
    dir: &Path,
    index: usize,
    own: &SolverState,
    ranges: [u64; 4],
) -> Option<Result<(String, u64, u64), String>> {
    Some(checkpoint::write_part(dir, index, own, ranges).map_err(|e| e.to_string()))
}

impl Observer for RunDir {
    fn started(&mut self, info: &RunInfo) {
        self.extra_columns = info.extra_columns.clone();
        self.dt = info.dt;
        if self.case.output.frames > 0 {
            // Frames at every `ratio`-th history row, thinned with the history.
            let ratio = self
                .case
                .output
                .samples
                .div_ceil(self.case.output.frames.max(1))
                .max(1);
            self.frames = Some(
                match self.resumed_frames.take() {
                    Some((every, written)) => Frames::resumed(every, written),
                    None => Frames::new(info.sampling.every * ratio),
                }
                .in_pieces(self.case.output.vtk_pieces),
            );
        }
    }

    /// A frame, or the last step (a run in parts' checkpoints are its parts' files, which do
    /// not need the whole state).
    fn wants_state(&mut self, steps: u64, stopping: bool) -> bool {
        let frame = self.frames.as_ref().is_some_and(|f| f.due(steps));
        frame || stopping
    }

    fn checkpoint_due(&mut self, steps: u64, stopping: bool, state: &RunState) -> bool {
        self.checkpoint_now(steps, stopping, state)
    }

    fn save_part(
        &mut self,
        index: usize,
        own: &SolverState,
        ranges: [u64; 4],
    ) -> Option<Result<(String, u64, u64), String>> {
        save_part_into(&self.dir, index, own, ranges)
    }

    fn wants_pieces(&mut self) -> bool {
        self.case.output.vtk && self.case.output.vtk_pieces
    }

    fn frame_pieces_due(&mut self, steps: u64) -> bool {
        self.case.output.vtk_pieces && self.frames.as_ref().is_some_and(|f| f.due(steps))
    }

    fn final_picture_budget(&mut self) -> Option<usize> {
        self.case
            .output
            .plots
            .then_some(ldem_plot::DEFAULT_MAX_BARS)
    }

    fn last_frame_pieces_due(&mut self, steps: u64) -> bool {
        self.case.output.vtk_pieces
            && self
                .frames
                .as_ref()
                .is_some_and(|f| steps.checked_sub(1).is_some_and(|s| !f.has(s)))
    }

    fn write_piece(&mut self, piece: &ldem_run::Piece<'_>) -> Option<Result<String, String>> {
        Some(write_piece_into(&self.dir, piece))
    }

    fn step(&mut self, s: &Step<'_>) -> bool {
        if self.error.is_some() {
            return false;
        }
        // The frame of the last step first, so that a checkpoint lists it: from the solver,
        // or over the pieces the parts wrote.
        if let Some(fr) = &mut self.frames
            && fr.due(s.steps)
        {
            let written = match (s.solver, &s.pieces) {
                (Some(solver), _) => fr.write(&self.dir, solver),
                (None, Some(Ok(pieces))) => {
                    let step = s.steps - 1;
                    fr.write_pieces(&self.dir, step, step as f64 * self.dt, pieces)
                }
                (None, Some(Err(e))) => Err(Error::Io {
                    path: self.dir.join("frames").display().to_string(),
                    message: e.clone(),
                }),
                (None, None) => Ok(()),
            };
            if let Err(e) = written {
                self.error = Some(e);
                return false;
            }
        }
        if s.in_parts {
            // A run in parts: the parts saved their files when this observer said a
            // checkpoint was due; the manifest lists them.
            match &s.saved {
                Some(Ok(saved)) => {
                    self.last_checkpoint = Instant::now();
                    self.checkpoint(s, Saved::Parts((*saved).clone()));
                }
                Some(Err(e)) => {
                    self.error = Some(Error::Io {
                        path: self.dir.display().to_string(),
                        message: e.clone(),
                    });
                }
                None => {}
            }
        } else if let Some(solver) = s.solver
            && self.checkpoint_now(s.steps, s.stopping, s.state)
        {
            self.last_checkpoint = Instant::now();
            self.checkpoint(s, Saved::Whole(solver.state()));
        }
        // history.csv on disk is at most FLUSH_SECONDS behind the run.
        if self.last_flush.elapsed().as_secs_f64() >= FLUSH_SECONDS && self.error.is_none() {
            self.last_flush = Instant::now();
            let text = output::history_csv(s.rows, &self.extra_columns);
            if let Err(e) = write_atomic(&self.dir.join("history.csv"), text.as_bytes()) {
                self.error = Some(e);
            }
            if let Some(ev) = &mut self.events
                && let Err(e) = ev.flush(false)
            {
                self.error = Some(e);
            }
        }
        self.error.is_none()
    }

    fn wants_bar_events(&self) -> bool {
        self.events.is_some()
    }

    fn bar_events(&mut self, events: &BarEvents<'_>) {
        if let Some(ev) = &mut self.events
            && self.error.is_none()
            && let Err(e) = ev.write(ldem_run::catalogue::records(events))
        {
            self.error = Some(e);
        }
    }

    fn decimate(&mut self, every: u64) {
        if let Some(fr) = &mut self.frames {
            let ratio = self
                .case
                .output
                .samples
                .div_ceil(self.case.output.frames.max(1))
                .max(1);
            fr.thin(&self.dir, every * ratio);
        }
    }
}
