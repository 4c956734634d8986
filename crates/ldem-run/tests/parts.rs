//! A run in parts (`ldem_run::run_in_parts`, parts on threads here, MPI ranks in `ldem`) gives
//! the run of one process: its rows, responses, event catalogue and final state, its
//! observer's view of the state where it asks for it, and a resume from a checkpoint.

use ldem_core::part::{self, Channels};
use ldem_core::solver::SolverState;
use ldem_run::catalogue::{BarRecord, Catalogue};
use ldem_run::{
    BarEvents, Case, Observer, Preparation, Resume, RunOptions, RunResult, Step, prepare,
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
}

impl Observer for Watch {
    fn wants_state(&mut self, steps: u64, _stopping: bool) -> bool {
        steps > 0 && (steps.is_multiple_of(self.every) || steps == self.resume_at)
    }
    fn step(&mut self, s: &Step<'_>) -> bool {
        assert!(
            s.solver.steps() <= s.steps,
            "the copy is of this step or an earlier one"
        );
        self.last_step = s.steps;
        if s.steps > 0 && s.steps.is_multiple_of(self.every) {
            assert_eq!(
                s.solver.steps(),
                s.steps,
                "the solver is the state of this step"
            );
            self.states.push((
                s.steps,
                s.solver.state(),
                s.solver.previous_positions().to_vec(),
            ));
        }
        if s.steps == self.resume_at {
            self.resume = Some(Resume {
                solver: s.solver.state(),
                own: false,
                state: *s.state,
                rows: s.rows.to_vec(),
            });
        }
        true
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
    assert!(a.solver.state() == b.solver.state(), "{what}: final state");
    assert!(
        a.solver.previous_positions() == b.solver.previous_positions(),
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
fn part_0_without_the_whole_lattice_is_refused_by_every_part() {
    // Part 0's observer reads the whole lattice: a run whose part 0 prepared only its share
    // ends at every part with an error (none waits for another).
    let case = Case::default_with(&["geometry.modules=[30,8,8]".into()]).unwrap();
    let handles: Vec<_> = part::channels(3)
        .into_iter()
        .enumerate()
        .map(|(k, ch)| {
            let case = case.clone();
            std::thread::spawn(move || {
                let prepared = Preparation::Part(prepare_part(&case, k, 3).unwrap());
                run_in_parts(&case, prepared, &RunOptions::default(), None, ch, &mut ())
                    .err()
                    .map(|e| e.to_string())
            })
        })
        .collect();
    for (k, h) in handles.into_iter().enumerate() {
        let e = h.join().unwrap().expect("refused");
        let want = if k == 0 {
            "prepares the whole case"
        } else {
            "part 0 of 3 could not start"
        };
        assert!(e.contains(want), "part {k}: {e}");
    }
}
