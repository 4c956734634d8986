//! One run in memory: a case is prepared ([`ldem_case::prepare`]), stepped to its end on the
//! requested threads, and returned as a typed [`RunResult`] (the history rows, the responses,
//! how it stopped, the final state). Whatever should happen during the run (progress,
//! checkpoints, frames, files) is an [`Observer`]; a stop flag ends it at the next step.

use ldem_case::{Case, Error, Prepared, prepare, sampling};
use ldem_core::experiment::{
    self, Event, Monitor, Responses, RunState, Sample, Sampling, StopReason as LoopStop, TestKind,
};
use ldem_core::solver::{BarEvent, EventPlace, Solver, SolverState};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// How to run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Worker threads; `None`: the case's `run.threads` (0 there: one per core).
    pub threads: Option<usize>,
    /// Set to `true` (from a signal handler, another thread, Python's Ctrl-C) to stop the run
    /// at the next step: it ends with [`StopReason::Interrupted`] and its results so far.
    pub stop: Option<Arc<AtomicBool>>,
}

/// Where a resumed run continues from (what a checkpoint holds besides the case).
#[derive(Clone, Debug, PartialEq)]
pub struct Resume {
    /// The solver's state: the whole lattice's, or (`own`) only a part's share of it.
    pub solver: SolverState,
    /// `solver` is a part's own share (a part prepared alone, [`ldem_case::prepare_part`],
    /// resuming from a checkpoint of a run in parts): the positions and velocities of its
    /// model's nodes and the states of its bars, halo bars first.
    pub own: bool,
    /// The run's bookkeeping.
    pub state: RunState,
    /// The history rows so far.
    pub rows: Vec<Sample>,
}

/// What a run is, known before its first step.
#[derive(Clone, Debug)]
pub struct RunInfo {
    /// Names of the test's extra history columns (CMOD, lateral strain, ...).
    pub extra_columns: Vec<String>,
    /// The time step \[s\].
    pub dt: f64,
    /// How the history is sampled.
    pub sampling: Sampling,
    /// Steps the run will take if it has an end time or strain; `None` for a run to failure.
    pub planned_steps: Option<u64>,
    /// Nodes and bars.
    pub nodes: usize,
    pub bars: usize,
    /// Worker threads.
    pub threads: usize,
    /// The step the run starts at (0, or the checkpoint's step).
    pub first_step: u64,
}

/// The run as an observer sees it before a step.
pub struct Step<'a> {
    /// Steps taken so far, and the time `t_n` \[s\].
    pub steps: u64,
    pub time: f64,
    /// The solver (positions, velocities, bar states of the steps so far). In a run in parts
    /// ([`crate::run_in_parts`]) it is the whole lattice's as of the last step at which an observer
    /// asked for it ([`Observer::wants_state`]), or the run stopped; `None` where part 0
    /// holds only its own share ([`crate::Preparation::Part`]).
    pub solver: Option<&'a Solver>,
    /// The run's bookkeeping (with the solver's state, a checkpoint).
    pub state: &'a RunState,
    /// The history rows so far.
    pub rows: &'a [Sample],
    /// The stop flag is set: this is the last step; an observer that checkpoints does it now.
    pub stopping: bool,
    /// A run in parts: the solver is a copy, and the observer's checkpoints are the parts'
    /// files (`saved`), not the solver's state.
    pub in_parts: bool,
    /// A run in parts at a step its observer said a checkpoint is due
    /// ([`Observer::checkpoint_due`]): every part's file as its observer saved it
    /// ([`Observer::save_part`]), or what went wrong.
    pub saved: Option<Result<&'a SavedParts, String>>,
    /// A run in parts without a copy of the whole, at a step its observer said a frame is due
    /// in pieces ([`Observer::frame_pieces_due`]): every part's piece of the frame of the last
    /// step, as its observer wrote it, or what went wrong.
    pub pieces: Option<Result<&'a [String], String>>,
}

/// A checkpoint of a run in parts: the step, the whole's work and damping, the lattice's
/// nodes and bars, and each part's file in part order.
#[derive(Clone, Debug, PartialEq)]
pub struct SavedParts {
    pub step: u64,
    pub work: f64,
    pub damping: f64,
    pub nodes: u64,
    pub bars: u64,
    pub parts: Vec<SavedPart>,
}

/// One part's file of a checkpoint of a run in parts: the part's own nodes and bars (whole
/// lattice's indices), the file (relative to the run directory), its length and hash.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SavedPart {
    pub lo: u64,
    pub hi: u64,
    pub bar_lo: u64,
    pub bar_hi: u64,
    pub file: String,
    pub bytes: u64,
    pub hash: u64,
}

/// Sees a run as it goes. Every method has an empty default.
pub trait Observer {
    /// Before the first step.
    fn started(&mut self, _info: &RunInfo) {}
    /// Before every step; `false` stops the run (as the stop flag does).
    fn step(&mut self, _step: &Step<'_>) -> bool {
        true
    }
    /// Before [`Observer::step`] at step `steps` (`stopping`: the run's last): whether it will
    /// read the state of the solver then (positions, velocities, bar states). A run in parts
    /// gathers the whole lattice's state only when some observer says so.
    fn wants_state(&mut self, _steps: u64, _stopping: bool) -> bool {
        false
    }
    /// A new history row.
    fn sample(&mut self, _row: &Sample) {}
    /// The history was thinned: only rows whose step is a multiple of `every` remain.
    fn decimate(&mut self, _every: u64) {}
    /// Bars reached their peak or broke during a step.
    fn bar_events(&mut self, _events: &BarEvents<'_>) {}
    /// Whether [`Observer::bar_events`] uses the events: a whole run works out their places
    /// ([`BarEvents::places`], a law evaluation per event) and calls it only when some
    /// observer says so. `true` unless an observer says otherwise.
    fn wants_bar_events(&self) -> bool {
        true
    }
    /// A run in parts, part 0's observer, before [`Observer::step`] at step `steps`: whether
    /// it checkpoints then. If so every part saves its share ([`Observer::save_part`]) and
    /// the step gets the files ([`Step::saved`]).
    fn checkpoint_due(&mut self, _steps: u64, _stopping: bool, _state: &RunState) -> bool {
        false
    }
    /// A run in parts: saves this part's share of the state (`own`; `ranges` its nodes
    /// `lo..hi` and bars `bar_lo..bar_hi` of the whole lattice; part `index`): the file, its
    /// length and hash, or what went wrong; `None` from an observer that does not save.
    fn save_part(
        &mut self,
        _index: usize,
        _own: &SolverState,
        _ranges: [u64; 4],
    ) -> Option<Result<(String, u64, u64), String>> {
        None
    }
    /// A run in parts whose part 0 holds only its share, part 0's observer, before
    /// [`Observer::step`] at step `steps`: whether every part writes its piece of the state of
    /// the last step then ([`Observer::write_piece`], [`Step::pieces`]): a frame.
    fn frame_pieces_due(&mut self, _steps: u64) -> bool {
        false
    }
    /// A run in parts whose part 0 holds only its share, part 0's observer, at the end after
    /// `steps` steps: whether every part writes its piece of the last step's frame
    /// ([`RunResult::frame_pieces`]).
    fn last_frame_pieces_due(&mut self, _steps: u64) -> bool {
        false
    }
    /// A run in parts whose part 0 holds only its share, part 0's observer, at the end: the
    /// most bars the picture of the final lattice draws, if it draws one: every part then
    /// gives its bars to draw ([`RunResult::picture`]).
    fn final_picture_budget(&mut self) -> Option<usize> {
        None
    }
    /// A run in parts, part 0's observer, at the end: whether every part writes its piece of
    /// the final state ([`Observer::write_piece`]).
    fn wants_pieces(&mut self) -> bool {
        false
    }
    /// A run in parts whose part 0's observer wants pieces: writes this part's piece of the
    /// final state: the file written (its name as part 0's observer will list it), or what
    /// went wrong; `None` from an observer that does not write.
    fn write_piece(&mut self, _piece: &crate::parts::Piece<'_>) -> Option<Result<String, String>> {
        None
    }
}

/// The bars that reached their peak or broke during one step.
pub struct BarEvents<'a> {
    /// The step (from `t_n` to `t_n + dt`).
    pub step: u64,
    /// `t_n` \[s\].
    pub time: f64,
    /// The bars, in increasing bar order.
    pub events: &'a [BarEvent],
    /// Each event's place and energies ([`Solver::event_place`]), in the events' order.
    pub places: &'a [EventPlace],
    /// The solver after the step (the bars' new states); `None` in a run in parts whose
    /// part 0 holds only its share.
    pub solver: Option<&'a Solver>,
}

/// No observer.
impl Observer for () {
    fn wants_bar_events(&self) -> bool {
        false
    }
}

impl<O: Observer + ?Sized> Observer for &mut O {
    fn started(&mut self, info: &RunInfo) {
        (**self).started(info)
    }
    fn step(&mut self, step: &Step<'_>) -> bool {
        (**self).step(step)
    }
    fn wants_state(&mut self, steps: u64, stopping: bool) -> bool {
        (**self).wants_state(steps, stopping)
    }
    fn sample(&mut self, row: &Sample) {
        (**self).sample(row)
    }
    fn decimate(&mut self, every: u64) {
        (**self).decimate(every)
    }
    fn bar_events(&mut self, events: &BarEvents<'_>) {
        (**self).bar_events(events)
    }
    fn wants_bar_events(&self) -> bool {
        (**self).wants_bar_events()
    }
    fn checkpoint_due(&mut self, steps: u64, stopping: bool, state: &RunState) -> bool {
        (**self).checkpoint_due(steps, stopping, state)
    }
    fn save_part(
        &mut self,
        index: usize,
        own: &SolverState,
        ranges: [u64; 4],
    ) -> Option<Result<(String, u64, u64), String>> {
        (**self).save_part(index, own, ranges)
    }
    fn frame_pieces_due(&mut self, steps: u64) -> bool {
        (**self).frame_pieces_due(steps)
    }
    fn last_frame_pieces_due(&mut self, steps: u64) -> bool {
        (**self).last_frame_pieces_due(steps)
    }
    fn final_picture_budget(&mut self) -> Option<usize> {
        (**self).final_picture_budget()
    }
    fn wants_pieces(&mut self) -> bool {
        (**self).wants_pieces()
    }
    fn write_piece(&mut self, piece: &crate::parts::Piece<'_>) -> Option<Result<String, String>> {
        (**self).write_piece(piece)
    }
}

/// Two observers, in order.
impl<A: Observer, B: Observer> Observer for (A, B) {
    fn started(&mut self, info: &RunInfo) {
        self.0.started(info);
        self.1.started(info);
    }
    fn step(&mut self, step: &Step<'_>) -> bool {
        // Both see every step, even when the first asks to stop.
        let a = self.0.step(step);
        let b = self.1.step(step);
        a && b
    }
    fn wants_state(&mut self, steps: u64, stopping: bool) -> bool {
        let a = self.0.wants_state(steps, stopping);
        let b = self.1.wants_state(steps, stopping);
        a || b
    }
    fn sample(&mut self, row: &Sample) {
        self.0.sample(row);
        self.1.sample(row);
    }
    fn decimate(&mut self, every: u64) {
        self.0.decimate(every);
        self.1.decimate(every);
    }
    fn bar_events(&mut self, events: &BarEvents<'_>) {
        self.0.bar_events(events);
        self.1.bar_events(events);
    }
    fn wants_bar_events(&self) -> bool {
        self.0.wants_bar_events() || self.1.wants_bar_events()
    }
    fn checkpoint_due(&mut self, steps: u64, stopping: bool, state: &RunState) -> bool {
        let a = self.0.checkpoint_due(steps, stopping, state);
        let b = self.1.checkpoint_due(steps, stopping, state);
        a || b
    }
    /// The first observer that saves.
    fn save_part(
        &mut self,
        index: usize,
        own: &SolverState,
        ranges: [u64; 4],
    ) -> Option<Result<(String, u64, u64), String>> {
        self.0
            .save_part(index, own, ranges)
            .or_else(|| self.1.save_part(index, own, ranges))
    }
    fn frame_pieces_due(&mut self, steps: u64) -> bool {
        let a = self.0.frame_pieces_due(steps);
        let b = self.1.frame_pieces_due(steps);
        a || b
    }
    fn last_frame_pieces_due(&mut self, steps: u64) -> bool {
        let a = self.0.last_frame_pieces_due(steps);
        let b = self.1.last_frame_pieces_due(steps);
        a || b
    }
    /// The first observer's budget, else the second's.
    fn final_picture_budget(&mut self) -> Option<usize> {
        let a = self.0.final_picture_budget();
        let b = self.1.final_picture_budget();
        a.or(b)
    }
    fn wants_pieces(&mut self) -> bool {
        let a = self.0.wants_pieces();
        let b = self.1.wants_pieces();
        a || b
    }
    /// The first observer that writes.
    fn write_piece(&mut self, piece: &crate::parts::Piece<'_>) -> Option<Result<String, String>> {
        self.0
            .write_piece(piece)
            .or_else(|| self.1.write_piece(piece))
    }
}

/// How a run ended. One vocabulary for files and messages: [`StopReason::name`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopReason {
    /// The specimen broke: the load fell below `run.failure_fraction` of its peak.
    SpecimenFailed,
    /// `run.end_time` was reached.
    EndTime,
    /// `run.end_strain` (or `run.end_displacement`) was reached.
    EndStrain,
    /// The stop flag was set, or an observer stopped the run.
    Interrupted,
    /// The integration failed (a NaN, or a runaway energy residual); see
    /// [`RunResult::failure`].
    NumericalFailure,
}

impl StopReason {
    /// The name in files (`summary.json`'s `stop_reason`).
    pub fn name(self) -> &'static str {
        match self {
            StopReason::SpecimenFailed => "specimen-failed",
            StopReason::EndTime => "end-time",
            StopReason::EndStrain => "end-strain",
            StopReason::Interrupted => "interrupted",
            StopReason::NumericalFailure => "numerical-failure",
        }
    }

    /// How a person says it.
    pub fn describe(self) -> &'static str {
        match self {
            StopReason::SpecimenFailed => "specimen failed",
            StopReason::EndTime => "end time reached",
            StopReason::EndStrain => "end strain reached",
            StopReason::Interrupted => "interrupted",
            StopReason::NumericalFailure => "numerical failure",
        }
    }

    /// The run reached one of its ends (not interrupted, not failed numerically).
    pub fn is_complete(self) -> bool {
        matches!(
            self,
            StopReason::SpecimenFailed | StopReason::EndTime | StopReason::EndStrain
        )
    }
}

impl From<LoopStop> for StopReason {
    fn from(r: LoopStop) -> Self {
        match r {
            LoopStop::Failed => StopReason::SpecimenFailed,
            LoopStop::EndTime => StopReason::EndTime,
            LoopStop::EndStrain => StopReason::EndStrain,
            LoopStop::Interrupted => StopReason::Interrupted,
        }
    }
}

/// A finished (or stopped) run.
pub struct RunResult {
    /// The case's name.
    pub name: String,
    /// The test.
    pub test: TestKind,
    /// How the nominal stress of the test is computed.
    pub stress_formula: String,
    /// The specimen's characteristic size D \[m\].
    pub characteristic_size: f64,
    /// Names of the test's extra history columns.
    pub extra_columns: Vec<String>,
    /// The history rows.
    pub rows: Vec<Sample>,
    /// The response measures.
    pub responses: Responses,
    /// Whether a bar reached its peak strain (else `sigma_f` was not reached).
    pub first_damage: bool,
    /// How the run ended.
    pub stop_reason: StopReason,
    /// What failed, for [`StopReason::NumericalFailure`].
    pub failure: Option<String>,
    /// The final state: positions, velocities, bar strains and damage; `None` for a run in
    /// parts whose part 0 held only its own share ([`crate::Preparation::Part`]): each part
    /// then holds its own (`crate::parts::Piece`).
    pub solver: Option<Solver>,
    /// The time at the end \[s\].
    pub time_end: f64,
    /// A run in parts whose observer asked for pieces ([`Observer::wants_pieces`]): every
    /// part's piece of the final state, in part order, as its observer wrote it.
    pub pieces: Vec<String>,
    /// Such a run whose observer asked for the last step's frame in pieces
    /// ([`Observer::last_frame_pieces_due`]): every part's piece of it.
    pub frame_pieces: Vec<String>,
    /// Such a run whose observer asked for the picture of the final lattice
    /// ([`Observer::final_picture_budget`]): what every part gave of it.
    pub picture: Option<crate::drawing::LatticeShares>,
    /// The material's peak strain.
    pub eps_p: f64,
    /// Time step \[s\] and the bound on the highest frequency it came from \[rad/s\].
    pub dt: f64,
    pub omega_bound: f64,
    pub nodes: usize,
    pub bars: usize,
    pub threads: usize,
    /// Wall time of the steps \[s\].
    pub wall_seconds: f64,
}

impl RunResult {
    /// Bar-steps per second of the loop.
    pub fn bar_steps_per_second(&self) -> f64 {
        self.bars as f64 * self.responses.steps as f64 / self.wall_seconds.max(1e-9)
    }

    /// The run's responses and figures, as `summary.json` holds them.
    pub fn summary(&self) -> Summary {
        let r = &self.responses;
        let peak = (r.peak_load > 0.0 || r.peak_stress > 0.0).then_some(());
        Summary {
            name: self.name.clone(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            commit: crate::COMMIT.to_string(),
            stop_reason: self.stop_reason,
            test: self.test.name().to_string(),
            sigma_f: self.first_damage.then_some(r.stress_first_damage),
            sigma_r: peak.map(|_| r.peak_stress),
            eps_r: peak.map(|_| r.strain_at_peak),
            eps_max: r.strain_at_end,
            energy_elastic_max: r.energy_elastic_max,
            energy_kinetic_max: r.energy_kinetic_max,
            energy_fracture_max: r.energy_fracture_max,
            energy_fracture_final: r.energy_fracture_final,
            energy_residual_max: r.energy_residual_max,
            peak_load: peak.map(|_| r.peak_load),
            displacement_at_peak: peak.map(|_| r.displacement_at_peak),
            sigma_n: peak.map(|_| r.peak_stress),
            sigma_n_formula: self.stress_formula.clone(),
            kinetic_ratio_at_peak: peak.map(|_| r.kinetic_ratio_at_peak),
            characteristic_size: self.characteristic_size,
            eps_p: self.eps_p,
            nodes: self.nodes,
            bars: self.bars,
            steps: r.steps,
            dt: self.dt,
            omega_max_bound: self.omega_bound,
            time_end: self.time_end,
            history_rows: self.rows.len(),
            damaged_bars: r.damaged_bars,
            broken_bars: r.broken_bars,
            threads: self.threads,
            wall_seconds: self.wall_seconds,
            bar_steps_per_second: self.bar_steps_per_second(),
        }
    }

    /// The run as an error when it did not end well: a numerical failure, or an interruption.
    pub fn error(&self) -> Option<Error> {
        match self.stop_reason {
            StopReason::NumericalFailure => {
                Some(Error::Numerical(self.failure.clone().unwrap_or_default()))
            }
            StopReason::Interrupted => Some(Error::Interrupted {
                signal: 0,
                message: format!("stopped at step {}", self.responses.steps),
            }),
            _ => None,
        }
    }
}

/// The summary of a run: its responses (`None` where the run did not reach them: `sigma_f`
/// before any bar reached its peak), the lattice, the time step, the speed.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    pub name: String,
    pub version: String,
    pub commit: String,
    pub stop_reason: StopReason,
    pub test: String,
    /// Nominal stress when the first bar reached its peak strain \[Pa\].
    pub sigma_f: Option<f64>,
    /// Peak nominal stress \[Pa\].
    pub sigma_r: Option<f64>,
    /// The specimen's nominal strain at the peak stress.
    pub eps_r: Option<f64>,
    /// Nominal strain at the end.
    pub eps_max: f64,
    pub energy_elastic_max: f64,
    pub energy_kinetic_max: f64,
    pub energy_fracture_max: f64,
    pub energy_fracture_final: f64,
    pub energy_residual_max: f64,
    pub peak_load: Option<f64>,
    pub displacement_at_peak: Option<f64>,
    pub sigma_n: Option<f64>,
    pub sigma_n_formula: String,
    pub kinetic_ratio_at_peak: Option<f64>,
    pub characteristic_size: f64,
    pub eps_p: f64,
    pub nodes: usize,
    pub bars: usize,
    pub steps: u64,
    pub dt: f64,
    pub omega_max_bound: f64,
    pub time_end: f64,
    pub history_rows: usize,
    pub damaged_bars: usize,
    pub broken_bars: usize,
    pub threads: usize,
    pub wall_seconds: f64,
    pub bar_steps_per_second: f64,
}

/// Runs a case from the start.
pub fn run(
    case: &Case,
    options: &RunOptions,
    observer: &mut (impl Observer + Send),
) -> Result<RunResult, Error> {
    // The preparation's parallel parts (the time-step bound) on the run's pool too: no
    // thread outlives the run.
    let threads = options.threads.unwrap_or(case.run.threads as usize);
    let pool = thread_pool(threads)?;
    let threads = pool.current_num_threads();
    pool.install(|| {
        let prepared = prepare(case)?;
        run_in_pool(case, prepared, options, None, threads, observer)
    })
}

/// A thread pool of `n` threads (0: one per core).
pub fn thread_pool(n: usize) -> Result<rayon::ThreadPool, Error> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| Error::Usage(format!("cannot start {n} threads: {e}")))
}

struct Loop<'o, O: Observer> {
    observer: &'o mut O,
    rows: Vec<Sample>,
    stop: Option<Arc<AtomicBool>>,
}

impl<O: Observer> Monitor for Loop<'_, O> {
    fn keep_going(&mut self, solver: &mut Solver, state: &RunState) -> bool {
        let stopping = self
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed));
        let go = self.observer.step(&Step {
            steps: solver.steps(),
            time: solver.time(),
            solver: Some(solver),
            state,
            rows: &self.rows,
            stopping,
            in_parts: false,
            saved: None,
            pieces: None,
        });
        go && !stopping
    }

    fn event(&mut self, event: Event<'_>) {
        match event {
            Event::Sample(s) => {
                self.observer.sample(s);
                self.rows.push(s.clone());
            }
            Event::Decimate(k) => {
                self.rows.retain(|s| s.step % k == 0);
                self.observer.decimate(k);
            }
        }
    }

    fn bar_events(&mut self, step: u64, time: f64, events: &[BarEvent], solver: &Solver) {
        if !self.observer.wants_bar_events() {
            return;
        }
        let places: Vec<EventPlace> = events
            .iter()
            .map(|e| solver.event_place(e.bar as usize, e.kind))
            .collect();
        self.observer.bar_events(&BarEvents {
            step,
            time,
            events,
            places: &places,
            solver: Some(solver),
        });
    }
}

/// Runs a prepared case, from the start or from `resume`. A numerical failure is a result
/// (with [`StopReason::NumericalFailure`] and the state at that step), not an error: its
/// outputs are worth writing. Errors: the case does not fit the solver or the checkpoint.
pub fn run_prepared(
    case: &Case,
    prepared: Prepared,
    options: &RunOptions,
    resume: Option<Resume>,
    observer: &mut (impl Observer + Send),
) -> Result<RunResult, Error> {
    let threads = options.threads.unwrap_or(case.run.threads as usize);
    let pool = thread_pool(threads)?;
    let threads = pool.current_num_threads();
    pool.install(|| run_in_pool(case, prepared, options, resume, threads, observer))
}

fn run_in_pool(
    case: &Case,
    prepared: Prepared,
    options: &RunOptions,
    resume: Option<Resume>,
    threads: usize,
    observer: &mut (impl Observer + Send),
) -> Result<RunResult, Error> {
    let Prepared {
        lattice,
        model,
        setup,
        omega_bound,
        dt,
        ..
    } = prepared;
    let (nodes, bars) = (lattice.node_count(), lattice.bar_count());
    drop(lattice);
    let sampling = sampling(case, dt);
    let stop = case.stop_rule();
    let mut solver =
        Solver::new(model, setup.loading.clone(), dt).map_err(|e| Error::Case(e.to_string()))?;
    let mut state = RunState::new(sampling);
    let mut rows = Vec::new();
    if let Some(r) = resume {
        if r.own {
            return Err(Error::Usage(
                "a part's share of a checkpoint resumes that part of a run in parts, not a whole run"
                    .into(),
            ));
        }
        solver
            .restore(r.solver)
            .map_err(|e| Error::Case(format!("the checkpoint does not fit the case: {e}")))?;
        state = r.state;
        rows = r.rows;
    }
    let info = run_info(
        case,
        &setup,
        dt,
        sampling,
        [nodes, bars, threads],
        solver.steps(),
    );
    observer.started(&info);
    let mut lp = Loop {
        observer,
        rows,
        stop: options.stop.clone(),
    };
    // The thread ranges and the compact streams' kinds, made before the steps are timed (as
    // `ldem bench` steps once before it times).
    solver.prepare_steps();
    let start = Instant::now();
    let result =
        experiment::run_monitored(&mut solver, &setup, &stop, sampling, &mut state, &mut lp);
    let wall_seconds = start.elapsed().as_secs_f64();
    Ok(run_result(
        case,
        &setup,
        info,
        Ran {
            result,
            rows: lp.rows,
            first_damage: state.first_damage,
            time_end: solver.time(),
            solver: Some(solver),
            omega_bound,
            wall_seconds,
        },
    ))
}

/// What a run is before its first step (`sizes`: its nodes, bars and threads).
pub(crate) fn run_info(
    case: &Case,
    setup: &experiment::Experiment,
    dt: f64,
    sampling: Sampling,
    [nodes, bars, threads]: [usize; 3],
    first_step: u64,
) -> RunInfo {
    RunInfo {
        extra_columns: setup.columns(),
        dt,
        sampling,
        planned_steps: (case.run.end_time.is_some() || case.end_strain().is_some())
            .then(|| (case.planned_duration() / dt).ceil() as u64),
        nodes,
        bars,
        threads,
        first_step,
    }
}

/// What a run loop left.
pub(crate) struct Ran {
    pub result: Result<(Responses, LoopStop), Box<(experiment::NumericalError, Responses)>>,
    pub rows: Vec<Sample>,
    pub first_damage: bool,
    /// The whole lattice's solver at the end (`None`: part 0 held only its share).
    pub solver: Option<Solver>,
    pub time_end: f64,
    pub omega_bound: f64,
    pub wall_seconds: f64,
}

/// The result of a run of `case` (`info` from [`run_info`]) from what its loop left.
pub(crate) fn run_result(
    case: &Case,
    setup: &experiment::Experiment,
    info: RunInfo,
    ran: Ran,
) -> RunResult {
    let (responses, stop_reason, failure) = match ran.result {
        Ok((r, reason)) => (r, StopReason::from(reason), None),
        Err(b) => {
            let (e, r) = *b;
            (r, StopReason::NumericalFailure, Some(e.to_string()))
        }
    };
    RunResult {
        name: case.name.clone(),
        test: setup.kind,
        stress_formula: setup.stress_formula.to_string(),
        characteristic_size: setup.characteristic_size,
        extra_columns: info.extra_columns,
        rows: ran.rows,
        responses,
        first_damage: ran.first_damage,
        stop_reason,
        failure,
        solver: ran.solver,
        time_end: ran.time_end,
        pieces: Vec::new(),
        frame_pieces: Vec::new(),
        picture: None,
        eps_p: case.material().eps_p(),
        dt: info.dt,
        omega_bound: ran.omega_bound,
        nodes: info.nodes,
        bars: info.bars,
        threads: info.threads,
        wall_seconds: ran.wall_seconds,
    }
}
