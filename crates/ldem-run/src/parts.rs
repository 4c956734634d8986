//! One run in parts: every part (an MPI rank, say) reads the same case, prepares it (part 0
//! the whole, the others the whole or only their share, [`Preparation`]), steps its share of
//! the lattice ([`ldem_core::part`]) and takes the same decisions from the same step reports;
//! part 0 holds the observer, a copy of the whole lattice's solver for it, and the result;
//! every part saves its share of the checkpoints.
//! The history, the responses and the final state are those of a run in one process, bit for
//! bit (`docs/parallel.md`).

use crate::run::{BarEvents, Observer, Resume, RunOptions, RunResult, SavedPart, SavedParts, Step};
use ldem_case::{Case, Error, Prepared, PreparedPart, sampling};
use ldem_core::experiment::{self, Event, Experiment, Monitor, RunState, Sample, Stepping};
use ldem_core::law::BarState;
use ldem_core::model::Model;
use ldem_core::part::{self, Distributed, Part, Transport};
use ldem_core::solver::{BarEvent, Solver};
use std::sync::atomic::Ordering;
use std::time::Instant;

/// What every part says before a step, and what they agree.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Wish {
    stop: bool,
    state: bool,
    checkpoint: bool,
    /// Every part writes its piece of a frame.
    pieces: bool,
}

fn agree(t: &mut impl Transport, w: Wish) -> Wish {
    let all = t.all_gather_byte(
        u8::from(w.stop)
            | (u8::from(w.state) << 1)
            | (u8::from(w.checkpoint) << 2)
            | (u8::from(w.pieces) << 3),
    );
    // Part 0 (the observer's) decides whether the state is gathered, whether the parts
    // checkpoint and whether they write a frame's pieces; any part may stop.
    Wish {
        stop: all.iter().any(|&b| b & 1 != 0),
        state: all.first().is_some_and(|&b| b & 2 != 0),
        checkpoint: all.first().is_some_and(|&b| b & 4 != 0),
        pieces: all.first().is_some_and(|&b| b & 8 != 0),
    }
}

/// Every part saves its share of the state through its observer; part 0 gets every part's
/// file in part order, or the first failure (`None` at the other parts).
fn save_parts<T: Transport, O: Observer>(
    d: &mut Distributed<T>,
    observer: &mut O,
) -> Option<Result<SavedParts, String>> {
    let p = &d.parts[d.index];
    let ranges = [p.lo, p.hi, p.bar_lo, p.bar_hi].map(|v| v as u64);
    let own = d.own_state();
    let (step, work, damping) = (own.step, own.work, own.damping);
    let mine = match observer.save_part(d.index, &own, ranges) {
        Some(Ok((file, bytes, hash))) => {
            let mut b = vec![1u8];
            b.extend_from_slice(&bytes.to_le_bytes());
            b.extend_from_slice(&hash.to_le_bytes());
            b.extend_from_slice(file.as_bytes());
            b
        }
        Some(Err(e)) => [&[0u8][..], e.as_bytes()].concat(),
        None => [&[0u8][..], b"it has no directory to save its checkpoint in"].concat(),
    };
    let all = d.transport().gather(mine)?;
    let mut saved = Vec::with_capacity(all.len());
    for (k, (b, p)) in all.iter().zip(&d.parts).enumerate() {
        let word = |at: usize| {
            b.get(at..at + 8)
                .and_then(|w| w.try_into().ok())
                .map(u64::from_le_bytes)
        };
        match (b.first(), word(1), word(9)) {
            (Some(1), Some(bytes), Some(hash)) => saved.push(SavedPart {
                lo: p.lo as u64,
                hi: p.hi as u64,
                bar_lo: p.bar_lo as u64,
                bar_hi: p.bar_hi as u64,
                file: String::from_utf8_lossy(&b[17..]).into_owned(),
                bytes,
                hash,
            }),
            _ => {
                return Some(Err(format!(
                    "part {k} could not save its checkpoint: {}",
                    String::from_utf8_lossy(b.get(1..).unwrap_or_default())
                )));
            }
        }
    }
    let last = d.parts.last();
    Some(Ok(SavedParts {
        step,
        work,
        damping,
        nodes: last.map_or(0, |p| p.hi) as u64,
        bars: last.map_or(0, |p| p.bar_hi) as u64,
        parts: saved,
    }))
}

struct PartsLoop<'o, O: Observer> {
    observer: &'o mut O,
    /// This part holds the observer (part 0).
    here: bool,
    /// Part 0's copy of the whole lattice's solver (`None` at the other parts, and at part 0
    /// when it holds only its share).
    whole: Option<Solver>,
    rows: Vec<Sample>,
    stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    error: Option<Error>,
    /// Part 0 holds the whole lattice: the parts gather its state when asked and at the end.
    gathers: bool,
}

impl<O: Observer> PartsLoop<'_, O> {
    /// Gathers the whole lattice's state into part 0's copy.
    fn gather<T: Transport>(&mut self, d: &mut Distributed<T>) {
        // Each part's share written into the copy as it arrives (part 0 holds one part's
        // bytes at a time beside the copy).
        if let Err(e) = d.gather_into(self.whole.as_mut()) {
            self.error = Some(Error::Case(e.to_string()));
        }
    }
}

impl<O: Observer, T: Transport> Monitor<Distributed<T>> for PartsLoop<'_, O> {
    fn keep_going(&mut self, d: &mut Distributed<T>, state: &RunState) -> bool {
        let steps = Stepping::steps(d);
        let stopping = self
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
            || self.error.is_some();
        let wants = self.whole.is_some() && self.observer.wants_state(steps, stopping);
        let checkpoint = self.here && self.observer.checkpoint_due(steps, stopping, state);
        // Without a copy of the whole, a frame is written in pieces by every part.
        let pieces = self.here && self.whole.is_none() && self.observer.frame_pieces_due(steps);
        let agreed = agree(
            d.transport(),
            Wish {
                stop: stopping,
                state: wants,
                checkpoint,
                pieces,
            },
        );
        let stopping = agreed.stop;
        // Part 0 asks for the state only if it holds the whole (and then the parts gather it
        // for the last step too): every part knows it from part 0's wish.
        if agreed.state || (stopping && self.gathers) {
            self.gather(d);
        }
        let saved = if agreed.checkpoint {
            save_parts(d, &mut *self.observer)
        } else {
            None
        };
        let frame = (agreed.pieces && steps > 0).then(|| {
            write_pieces(d, &mut *self.observer, Some(steps - 1)).map_err(|e| e.to_string())
        });
        let go = match self.here {
            true => self.observer.step(&Step {
                steps,
                time: Stepping::time(d),
                solver: self.whole.as_ref(),
                state,
                rows: &self.rows,
                stopping,
                in_parts: true,
                saved: saved.as_ref().map(|r| r.as_ref().map_err(Clone::clone)),
                pieces: frame.as_ref().map(|r| match r {
                    Ok(names) => Ok(&names[..]),
                    Err(e) => Err(e.clone()),
                }),
            }),
            false => true,
        };
        // Part 0's observer may stop the run (an error while writing): all parts stop.
        let go = !agree(
            d.transport(),
            Wish {
                stop: !go,
                ..Wish::default()
            },
        )
        .stop;
        go && !stopping
    }

    fn event(&mut self, event: Event<'_>) {
        if !self.here {
            return;
        }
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

    fn bar_events(&mut self, step: u64, time: f64, events: &[BarEvent], d: &Distributed<T>) {
        if !self.here {
            return;
        }
        // The event bars' new states into the copy, so that the observer reads them there.
        if let Some(whole) = &mut self.whole {
            for (e, &(secant, eps_max)) in events.iter().zip(d.event_states()) {
                whole.set_bar_state(e.bar as usize, BarState { secant, eps_max });
            }
        }
        self.observer.bar_events(&BarEvents {
            step,
            time,
            events,
            places: d.event_places(),
            solver: self.whole.as_ref(),
        });
    }
}

/// Runs a prepared case as one of the parts of `transport` (every part calls it with the same
/// case, its preparation of it, [`Preparation`], and a `resume` or none), from the start or
/// from `resume` (the whole lattice's state, or a part's own share of a run in parts'
/// checkpoint, from a run on any number of parts): the run's result at part 0, `None` at the
/// others. `observer` is part 0's; the others' are only asked to save their share of the
/// checkpoints part 0's says are due ([`Observer::save_part`]).
pub fn run_in_parts<T: Transport + Send>(
    case: &Case,
    prepared: Preparation,
    options: &RunOptions,
    resume: Option<Resume>,
    transport: T,
    observer: &mut (impl Observer + Send),
) -> Result<Option<RunResult>, Error> {
    let threads = options.threads.unwrap_or(case.run.threads as usize);
    let pool = crate::run::thread_pool(threads)?;
    let threads = pool.current_num_threads();
    pool.install(|| {
        run_parts_in_pool(
            case, prepared, options, resume, transport, threads, observer,
        )
    })
}

/// What a part brings to a run in parts: the whole case prepared ([`ldem_case::prepare`]),
/// or only its own part ([`ldem_case::prepare_part`], without the whole lattice's bars).
///
/// Where part 0 brings the whole, it keeps a copy of the whole lattice's solver for its
/// observer ([`Step::solver`], [`Observer::bar_events`], [`RunResult::solver`]) and its time
/// step is the run's. Where it brings only its part, no part holds the whole lattice: the
/// parts compute the time step together ([`ldem_case::time_step_in_parts`], the same bits),
/// its observer sees no solver (`Step::solver` is `None`, no bar events) and the final state
/// stays in the parts, each writing its piece ([`Observer::write_piece`]).
pub enum Preparation {
    Whole(Prepared),
    Part(PreparedPart),
}

/// Why part 0 of a run of `case` in parts must hold the whole lattice (prepare the whole
/// case, [`Preparation::Whole`]) for the outputs a run directory writes, or `None` when its
/// share is enough: every output then comes from the step reports, the parts' checkpoint
/// files and their pieces of the final state (`output.vtk_pieces`).
pub fn whole_needed(case: &Case) -> Option<String> {
    let o = &case.output;
    if o.vtk && !o.vtk_pieces {
        Some(
            "output.vtk writes one final.vtu (output.vtk_pieces = true writes a piece per rank)"
                .into(),
        )
    } else if o.frames > 0 && !o.vtk_pieces {
        Some("output.frames writes each frame as one file (output.vtk_pieces = true writes a piece per rank)".into())
    } else if case.run.time_step_bound == ldem_case::case::TimeStepBound::Power {
        Some("run.time_step_bound = \"power\" iterates over the whole lattice".into())
    } else {
        None
    }
}

/// A part's own share, ready to step, before the parts agree to start.
struct Share {
    model: Model,
    part: Part,
    setup: Experiment,
    nodes: usize,
    bars: usize,
    /// Every part's own nodes.
    ranges: Vec<(usize, usize)>,
    /// Part 0's when it brought the whole: the whole lattice's solver, its time step and
    /// bound.
    whole: Option<(Solver, f64, f64)>,
}

fn share(prepared: Preparation, index: usize, count: usize) -> Result<Share, Error> {
    match prepared {
        Preparation::Whole(p) => {
            let Prepared {
                lattice,
                model,
                setup,
                omega_bound,
                dt,
                ..
            } = p;
            let (nodes, bars) = (lattice.node_count(), lattice.bar_count());
            drop(lattice);
            let ranges = part::split(&model, count).map_err(|e| Error::Usage(e.to_string()))?;
            let &(lo, hi) = ranges
                .get(index)
                .ok_or_else(|| Error::Usage(format!("part {index} of {count}")))?;
            let (own, part) = part::part_of(&model, &setup.loading, index, lo, hi);
            let whole = if index == 0 {
                let s = Solver::new(model, setup.loading.clone(), dt)
                    .map_err(|e| Error::Case(e.to_string()))?;
                Some((s, dt, omega_bound))
            } else {
                None
            };
            Ok(Share {
                model: own,
                part,
                setup,
                nodes,
                bars,
                ranges,
                whole,
            })
        }
        Preparation::Part(p) => {
            if p.part.index != index || p.ranges.len() != count {
                return Err(Error::Usage(format!(
                    "a share prepared as part {} of {} run as part {index} of {count}",
                    p.part.index,
                    p.ranges.len()
                )));
            }
            Ok(Share {
                model: p.model,
                part: p.part,
                setup: p.setup,
                nodes: p.nodes,
                bars: p.bars,
                ranges: p.ranges,
                whole: None,
            })
        }
    }
}

/// Every part writes its piece of the final state (`frame` `None`) or of the frame of step
/// `frame` through its observer; part 0 gets every piece's file in part order, or the first
/// failure (the others an empty list).
fn write_pieces<T: Transport, O: Observer>(
    d: &mut Distributed<T>,
    observer: &mut O,
    frame: Option<u64>,
) -> Result<Vec<String>, Error> {
    let velocities = d.piece_velocities();
    let count = d.parts.len();
    let piece = Piece {
        index: d.index,
        count,
        frame,
        solver: &d.solver,
        part: &d.parts[d.index],
        velocities: &velocities,
    };
    let mine = match observer.write_piece(&piece) {
        Some(Ok(file)) => [&[1u8][..], file.as_bytes()].concat(),
        Some(Err(e)) => [&[0u8][..], e.as_bytes()].concat(),
        None => [&[0u8][..], b"it has no directory to write its piece in"].concat(),
    };
    let Some(all) = d.transport().gather(mine) else {
        return Ok(Vec::new());
    };
    let mut files = Vec::with_capacity(all.len());
    for (k, b) in all.iter().enumerate() {
        let text = String::from_utf8_lossy(b.get(1..).unwrap_or_default()).into_owned();
        if b.first() != Some(&1) {
            return Err(Error::Case(format!(
                "part {k} could not write its piece of the final state: {text}"
            )));
        }
        files.push(text);
    }
    Ok(files)
}

/// A part's share of the final state of a run in parts, for its piece of a parallel VTK file
/// (`final.pvtu`): the part's nodes `lo..end` (its own and the second ends of its bars above
/// them) and its own bars.
pub struct Piece<'a> {
    /// The part, and the number of parts.
    pub index: usize,
    pub count: usize,
    /// The step of the frame this piece belongs to (the solver's last step); `None` for the
    /// final state.
    pub frame: Option<u64>,
    /// The part's solver (its model's node `k` is the whole lattice's `part.base + k`; its
    /// bars `part.halo_bars..` are the whole's `part.bar_lo..part.bar_hi`): the positions
    /// `x_n` of every node of its model and the states of its bars are current.
    pub solver: &'a Solver,
    pub part: &'a Part,
    /// The velocities of the nodes `part.lo..part.end` (the solver's are current only for
    /// its own nodes; those above come from their owners).
    pub velocities: &'a [[f64; 3]],
}

fn run_parts_in_pool<T: Transport>(
    case: &Case,
    prepared: Preparation,
    options: &RunOptions,
    resume: Option<Resume>,
    mut transport: T,
    threads: usize,
    observer: &mut (impl Observer + Send),
) -> Result<Option<RunResult>, Error> {
    let (index, count) = transport.part();
    let share = share(prepared, index, count);
    // Every part says whether it has its share; part 0 gives the time step if it prepared
    // the whole. A part that failed makes every part return (none waits for it).
    let mine = match &share {
        Ok(s) => {
            let mut b = vec![1u8];
            if let Some((_, dt, _)) = &s.whole {
                b.extend_from_slice(&dt.to_bits().to_le_bytes());
            }
            b
        }
        Err(_) => vec![0u8],
    };
    let all = transport.all_gather(mine);
    let share = share?;
    if let Some(k) = all.iter().position(|b| b.first() != Some(&1)) {
        return Err(Error::Usage(format!("part {k} of {count} could not start")));
    }
    let Share {
        model,
        part,
        setup,
        nodes,
        bars,
        ranges,
        whole,
    } = share;
    let (mut whole, dt, omega_bound) = match (all[0].get(1..9), whole) {
        (Some(b), whole) => {
            let dt = f64::from_bits(u64::from_le_bytes(b.try_into().unwrap_or([0; 8])));
            match whole {
                Some((s, _, omega)) => (Some(s), dt, omega),
                None => (None, dt, f64::NAN),
            }
        }
        // No part holds the whole lattice: the time step from every part's share.
        (None, _) => {
            let t = ldem_case::time_step_in_parts(case, &model, &part, &ranges, &mut transport)?;
            (None, t.dt, t.omega_bound)
        }
    };
    // Part 0 sent its time step: it holds the whole lattice.
    let gathers = all[0].len() > 1;
    let sampling = sampling(case, dt);
    let stop = case.stop_rule();
    let mut d = Distributed::from_part(model, part, &setup.loading, dt, transport)
        .map_err(|e| Error::Case(e.to_string()))?;
    let mut state = RunState::new(sampling);
    let mut rows = Vec::new();
    if let Some(r) = resume {
        let fit = |e: String| Error::Case(format!("the checkpoint does not fit the case: {e}"));
        let restored = match (r.own, &mut whole) {
            (true, Some(_)) => Err(
                "part 0 of a run in parts resumes from the whole lattice's state, not its share"
                    .to_string(),
            ),
            (true, None) => d.restore_own(r.solver).map_err(|e| e.to_string()),
            (false, w) => d
                .restore(&r.solver)
                .map_err(|e| e.to_string())
                .and_then(|()| {
                    w.as_mut()
                        .map_or(Ok(()), |w| w.restore(r.solver).map_err(|e| e.to_string()))
                }),
        };
        // Every part says whether it restored its state: a part that could not makes every
        // part return (none waits for it).
        let ok = d.transport().all_gather_byte(u8::from(restored.is_ok()));
        restored.map_err(fit)?;
        if let Some(k) = ok.iter().position(|&b| b != 1) {
            return Err(fit(format!("part {k} could not take its share")));
        }
        state = r.state;
        rows = r.rows;
    }
    let info = crate::run::run_info(
        case,
        &setup,
        dt,
        sampling,
        [nodes, bars, threads],
        Stepping::steps(&d),
    );
    let here = index == 0;
    if here {
        observer.started(&info);
    }
    let mut lp = PartsLoop {
        observer,
        here,
        whole,
        rows,
        stop: options.stop.clone(),
        error: None,
        gathers,
    };
    d.transport().stepping_starts();
    // As a whole run's (`run::run_prepared`): made before the steps are timed.
    d.solver.prepare_steps();
    let start = Instant::now();
    let result = experiment::run_monitored(&mut d, &setup, &stop, sampling, &mut state, &mut lp);
    let wall_seconds = start.elapsed().as_secs_f64();
    // The final state: at part 0, or in every part's piece.
    if gathers {
        lp.gather(&mut d);
    }
    // Part 0's observer asks, in one agreement: the final state in pieces and, without a copy
    // of the whole, the last step's frame in pieces (as a run in one process writes it at the
    // end) and the picture of the final lattice with at most `budget` bars.
    let last = Stepping::steps(&d).checked_sub(1);
    let ok = here && lp.error.is_none() && !gathers;
    let frame = ok && last.is_some() && lp.observer.last_frame_pieces_due(Stepping::steps(&d));
    let wants_pieces = here && lp.error.is_none() && lp.observer.wants_pieces();
    let budget = if ok {
        lp.observer.final_picture_budget().unwrap_or(0)
    } else {
        0
    };
    let mut mine = vec![u8::from(wants_pieces) | (u8::from(frame) << 1)];
    mine.extend_from_slice(&(budget as u64).to_le_bytes());
    let agreed = d
        .transport()
        .all_gather(mine)
        .into_iter()
        .next()
        .unwrap_or_default();
    let wanted = agreed.first().copied().unwrap_or(0);
    let budget = agreed
        .get(1..9)
        .and_then(|b| b.try_into().ok())
        .map_or(0, u64::from_le_bytes) as usize;
    let frame_pieces = if wanted & 2 != 0 {
        write_pieces(&mut d, &mut *lp.observer, last)
    } else {
        Ok(Vec::new())
    };
    let pieces = if wanted & 1 != 0 {
        write_pieces(&mut d, &mut *lp.observer, None)
    } else {
        Ok(Vec::new())
    };
    // The picture of the final lattice, from every part's bars to draw.
    let picture = (budget > 0)
        .then(|| {
            let (solver, part, transport) = d.solver_part_transport();
            crate::drawing::gather(solver, part, bars, budget, transport)
        })
        .flatten();
    // Every collective is done: a part may return now without another waiting for it.
    if let Some(e) = lp.error.take() {
        return Err(e);
    }
    let (pieces, frame_pieces) = (pieces?, frame_pieces?);
    if !here {
        return Ok(None);
    }
    let time_end = Stepping::time(&d);
    let mut r = crate::run::run_result(
        case,
        &setup,
        info,
        crate::run::Ran {
            result,
            rows: lp.rows,
            first_damage: state.first_damage,
            solver: lp.whole.take(),
            time_end,
            omega_bound,
            wall_seconds,
        },
    );
    r.pieces = pieces;
    r.frame_pieces = frame_pieces;
    r.picture = picture;
    Ok(Some(r))
}
