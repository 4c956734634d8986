//! A run in parts (`ldem_run::run_in_parts`, parts on threads here, MPI ranks in `ldem`) gives
//! the run of one process: its rows, responses, event catalogue and final state, its
//! observer's view of the state where it asks for it, and a resume from a checkpoint; with no
//! part holding the whole lattice, the same rows, responses and catalogue, and pieces of the
//! final state.

use ldem_core::part::{self, Channels};
use ldem_core::solver::SolverState;
use ldem_run::catalogue::{BarRecord, Catalogue};
use ldem_run::{
    BarEvents, Case, Observer, Piece, Preparation, Resume, RunOptions, RunResult, Step, prepare,
    prepare_part, run_in_parts, run_prepared,
};

/// Records what an observer sees: the rows (through the result), the event catalogue, and the
/// state of the solver at the steps it asks for (every `every` steps).
#[derive(Default)]
struct Watch {
    every: u64,
    states: Vec<(u64, SolverState, Vec<[f64; 3]>)>,
    catalogue: Catalogue,
    last_step: u64,
    /// A resume point taken at `resume_at`.
    resume_at: u64,
    resume: Option<Resume>,
    /// Part 0's: whether the parts write pieces of the final state; each part's piece.
    pieces_wanted: bool,
    piece: Option<Cut>,
}

/// What a part's piece of the final state holds: from node `lo` the previous positions and
/// velocities, from bar `bar_lo` the bar states (whole lattice's indices).
#[derive(Debug)]
struct Cut {
    lo: usize,
    bar_lo: usize,
    previous: Vec<[f64; 3]>,
    velocities: Vec<[f64; 3]>,
    bars: Vec<ldem_core::law::BarState>,
}

impl Observer for Watch {
    fn wants_state(&mut self, steps: u64, _stopping: bool) -> bool {
        steps > 0 && (steps.is_multiple_of(self.every) || steps == self.resume_at)
    }
    fn step(&mut self, s: &Step<'_>) -> bool {
        self.last_step = s.steps;
        // Part 0 that holds only its share has no copy of the whole to show.
        let Some(solver) = s.solver else {
            return true;
        };
        assert!(
            solver.steps() <= s.steps,
            "the copy is of this step or an earlier one"
        );
        if s.steps > 0 && s.steps.is_multiple_of(self.every) {
            assert_eq!(
                solver.steps(),
                s.steps,
                "the solver is the state of this step"
            );
            self.states.push((
                s.steps,
                solver.state(),
                solver.previous_positions().to_vec(),
            ));
        }
        if s.steps == self.resume_at {
            self.resume = Some(Resume {
                solver: solver.state(),
                own: false,
                state: *s.state,
                rows: s.rows.to_vec(),
            });
        }
        true
    }
    fn wants_pieces(&mut self) -> bool {
        self.pieces_wanted
    }
    fn write_piece(&mut self, p: &Piece<'_>) -> Option<Result<String, String>> {
        let (part, s) = (p.part, p.solver);
        let nodes = part.lo - part.base..part.end - part.base;
        self.piece = Some(Cut {
            lo: part.lo,
            bar_lo: part.bar_lo,
            previous: s.previous_positions()[nodes].to_vec(),
            velocities: p.velocities.to_vec(),
            bars: (part.halo_bars..s.model().bar_count())
                .map(|b| s.bar_state(b))
                .collect(),
        });
        Some(Ok(format!("piece-{}", p.index)))
    }
    fn bar_events(&mut self, events: &BarEvents<'_>) {
        self.catalogue.bar_events(events);
    }
}

fn case() -> Case {
    // A 30 x 8 x 8 box (4,431 nodes: five node blocks), a Weibull field of fracture energy so
    // that bars soften and break along the bar.
    Case::default_with(&[
        "geometry.modules=[30,8,8]".into(),
        "random.seed=5".into(),
        "random.fracture_energy.cv=0.3".into(),
        "random.fracture_energy.correlation_length=0.05".into(),
        "output.samples=60".into(),
    ])
    .unwrap()
}

fn one_process(case: &Case, resume: Option<Resume>) -> (RunResult, Watch) {
    let mut w = Watch {
        every: 50,
        resume_at: 120,
        ..Watch::default()
    };
    let options = RunOptions {
        threads: Some(2),
        ..Default::default()
    };
    let r = run_prepared(case, prepare(case).unwrap(), &options, resume, &mut w).unwrap();
    (r, w)
}

/// A run on `parts` parts on threads; `alone`: the parts but part 0 prepare only their own
/// share of the lattice (`prepare_part`), otherwise every part prepares the whole case.
fn in_parts(case: &Case, parts: usize, resume: Option<Resume>, alone: bool) -> (RunResult, Watch) {
    let handles: Vec<_> = part::channels(parts)
        .into_iter()
        .enumerate()
        .map(|(k, ch): (usize, Channels)| {
            let (case, resume) = (case.clone(), resume.clone());
            std::thread::spawn(move || {
                let mut w = Watch {
                    every: 50,
                    resume_at: 120,
                    ..Watch::default()
                };
                let options = RunOptions {
                    threads: Some(1),
                    ..Default::default()
                };
                let prepared = if alone && k > 0 {
                    Preparation::Part(prepare_part(&case, k, parts).unwrap())
                } else {
                    Preparation::Whole(prepare(&case).unwrap())
                };
                let r = run_in_parts(&case, prepared, &options, resume, ch, &mut w).unwrap();
                (r, w)
            })
        })
        .collect();
    let mut first = None;
    for (k, h) in handles.into_iter().enumerate() {
        let (r, w) = h.join().unwrap();
        match (k, r) {
            (0, Some(r)) => first = Some((r, w)),
            (0, None) => panic!("part 0 returns the result"),
            (_, Some(_)) => panic!("part {k} returns a result"),
            (_, None) => {
                // The other parts' observers are not called.
                assert!(w.states.is_empty() && w.catalogue.records.is_empty());
                assert_eq!(w.last_step, 0);
            }
        }
    }
    first.unwrap()
}

fn same(a: &RunResult, b: &RunResult, what: &str) {
    let text = |r: &RunResult| format!("{:?} {:?}", r.rows, r.extra_columns);
    assert_eq!(text(a), text(b), "{what}: history");
    assert_eq!(
        format!("{:?}", a.responses),
        format!("{:?}", b.responses),
        "{what}"
    );
    assert_eq!(a.stop_reason, b.stop_reason, "{what}");
    let (a, b) = (a.solver.as_ref().unwrap(), b.solver.as_ref().unwrap());
    assert!(a.state() == b.state(), "{what}: final state");
    assert!(
        a.previous_positions() == b.previous_positions(),
        "{what}: final previous positions"
    );
}

fn records(c: &Catalogue) -> Vec<String> {
    c.records
        .iter()
        .map(|r: &BarRecord| format!("{r:?}"))
        .collect()
}

#[test]
fn a_run_in_parts_is_the_run_of_one_process() {
    let case = case();
    let (want, ww) = one_process(&case, None);
    assert!(want.responses.broken_bars > 50, "{:?}", want.responses);
    assert!(
        ww.states.len() >= 3,
        "{} states over {} steps",
        ww.states.len(),
        want.responses.steps
    );
    for parts in [2, 3] {
        // On 3 parts, parts 1 and 2 make only their own share of the lattice.
        let alone = parts == 3;
        let (got, gw) = in_parts(&case, parts, None, alone);
        let what = format!("{parts} parts (alone: {alone})");
        same(&got, &want, &what);
        assert_eq!(
            records(&gw.catalogue),
            records(&ww.catalogue),
            "{what}: events"
        );
        assert_eq!(gw.states.len(), ww.states.len());
        for (a, b) in gw.states.iter().zip(&ww.states) {
            assert_eq!(a.0, b.0);
            assert!(a.1 == b.1, "{what}: state at step {}", a.0);
            assert!(a.2 == b.2, "{what}: previous positions at step {}", a.0);
        }
        // Resumed from the one-process run's state at step 120, on 2 or 3 parts.
        let (resumed, _) = in_parts(&case, parts, ww.resume.clone(), !alone);
        same(&resumed, &want, &format!("{what}, resumed at step 120"));
    }
    // And a checkpoint of a run in parts resumes in one process.
    let (_, gw) = in_parts(&case, 2, None, true);
    let (resumed, _) = one_process(&case, gw.resume);
    same(&resumed, &want, "one process resumed from 2 parts");
}

#[test]
fn a_run_in_more_parts_than_node_blocks_is_refused() {
    let case = Case::default_with(&["geometry.modules=[10,2,2]".into()]).unwrap();
    let handles: Vec<_> = part::channels(2)
        .into_iter()
        .map(|ch| {
            let case = case.clone();
            std::thread::spawn(move || {
                let prepared = Preparation::Whole(prepare(&case).unwrap());
                run_in_parts(&case, prepared, &RunOptions::default(), None, ch, &mut ())
                    .err()
                    .map(|e| e.to_string())
            })
        })
        .collect();
    for h in handles {
        let e = h.join().unwrap().expect("refused");
        assert!(e.contains("at most 1 parts"), "{e}");
    }
}

#[test]
fn a_run_whose_parts_all_hold_only_their_share_is_the_run_of_one_process() {
    // No part holds the whole lattice: the parts compute the time step together, part 0's
    // observer sees no solver, and each part writes its piece of the final state.
    let case = case();
    let (want, ww) = one_process(&case, None);
    let whole = want.solver.as_ref().unwrap();
    assert!(ww.catalogue.records.len() > 50);
    for parts in [2, 3] {
        let handles: Vec<_> = part::channels(parts)
            .into_iter()
            .enumerate()
            .map(|(k, ch)| {
                let case = case.clone();
                std::thread::spawn(move || {
                    let mut w = Watch {
                        every: 50,
                        pieces_wanted: true,
                        ..Watch::default()
                    };
                    let prepared = Preparation::Part(prepare_part(&case, k, parts).unwrap());
                    let options = RunOptions {
                        threads: Some(1),
                        ..Default::default()
                    };
                    let r = run_in_parts(&case, prepared, &options, None, ch, &mut w).unwrap();
                    (r, w)
                })
            })
            .collect();
        let mut covered = (0, 0);
        for (k, h) in handles.into_iter().enumerate() {
            let (r, w) = h.join().unwrap();
            let what = format!("{parts} parts, part {k}");
            if k == 0 {
                let r = r.expect("part 0 returns the result");
                let text = |r: &RunResult| format!("{:?} {:?}", r.rows, r.responses);
                assert_eq!(text(&r), text(&want), "{what}: history and responses");
                assert_eq!(r.dt.to_bits(), want.dt.to_bits(), "{what}: the time step");
                assert_eq!(
                    r.omega_bound.to_bits(),
                    want.omega_bound.to_bits(),
                    "{what}"
                );
                assert_eq!(r.time_end.to_bits(), want.time_end.to_bits(), "{what}");
                assert!(
                    r.solver.is_none() && w.states.is_empty(),
                    "{what}: no whole"
                );
                // The events' records from the parts that own their bars.
                assert_eq!(
                    records(&w.catalogue),
                    records(&ww.catalogue),
                    "{what}: events"
                );
                let names: Vec<String> = (0..parts).map(|k| format!("piece-{k}")).collect();
                assert_eq!(r.pieces, names, "{what}: the pieces");
                assert!(w.last_step > 0);
            } else {
                assert!(r.is_none(), "{what}");
            }
            // The piece: the one-process final state at its nodes and bars, bit for bit.
            let c = w.piece.expect("every part writes its piece");
            let n = c.previous.len();
            assert!(
                c.previous[..] == whole.previous_positions()[c.lo..c.lo + n],
                "{what}: positions"
            );
            assert!(
                c.velocities[..] == whole.velocities()[c.lo..c.lo + n],
                "{what}: velocities (the halo's from their owners)"
            );
            let states: Vec<_> = (c.bar_lo..c.bar_lo + c.bars.len())
                .map(|b| whole.bar_state(b))
                .collect();
            assert!(c.bars == states, "{what}: bar states");
            assert_eq!(
                c.bar_lo, covered.1,
                "{what}: the pieces' bars follow each other"
            );
            assert!(
                c.lo == covered.0,
                "{what}: the pieces' own nodes follow each other"
            );
            covered = (c.lo + own_nodes(&case, parts, k), c.bar_lo + c.bars.len());
        }
        assert_eq!(
            covered,
            (whole.model().node_count(), whole.model().bar_count())
        );
    }
}

/// The own nodes of part `k` of `case` on `parts` parts.
fn own_nodes(case: &Case, parts: usize, k: usize) -> usize {
    let (lo, hi) = prepare_part(case, k, parts).unwrap().ranges[k];
    hi - lo
}
