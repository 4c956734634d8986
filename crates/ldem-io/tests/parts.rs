//! The checkpoints of a run in parts (parts on threads here, MPI ranks in `ldem`): every part
//! saves its own file through its observer (`RunDir` at part 0, `PartDir` at the others) and
//! part 0 writes the manifest; a run stopped after it resumes in one process, or on another
//! number of parts each reading only its share, with the results of the run never stopped.

use ldem_core::part::{self, Channels};
use ldem_io::{Checkpoint, PartDir, RunDir, checkpoint};
use ldem_run::{
    Case, Observer, Preparation, Resume, RunOptions, RunResult, Step, prepare, prepare_part,
    run_in_parts, run_prepared,
};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

fn case() -> Case {
    // Five node blocks, a Weibull fracture energy: bars soften and break all along.
    Case::default_with(&[
        "geometry.modules=[30,8,8]".into(),
        "random.seed=5".into(),
        "random.fracture_energy.cv=0.3".into(),
        "random.fracture_energy.correlation_length=0.05".into(),
        "output.samples=60".into(),
        "output.vtk=false".into(),
        "output.plots=false".into(),
        "run.checkpoint_every=\"100 steps\"".into(),
    ])
    .unwrap()
}

/// Sets the stop flag once the run reaches step `at`.
struct StopAt {
    flag: Arc<AtomicBool>,
    at: u64,
}

impl Observer for StopAt {
    fn step(&mut self, s: &Step<'_>) -> bool {
        if s.steps >= self.at {
            self.flag.store(true, Ordering::Relaxed);
        }
        true
    }
}

/// A run on `n` parts (parts but 0 prepared alone) into `dir`, from the start (stopped at
/// step `stop_at`) or resumed from `dir`'s checkpoint: part 0's result.
fn in_parts(case: &Case, n: usize, dir: &Path, stop_at: Option<u64>) -> RunResult {
    let flag = Arc::new(AtomicBool::new(false));
    let resuming = stop_at.is_none();
    let handles: Vec<_> = part::channels(n)
        .into_iter()
        .enumerate()
        .map(|(k, ch): (usize, Channels)| {
            let (case, dir, flag) = (case.clone(), dir.to_path_buf(), flag.clone());
            std::thread::spawn(move || {
                let options = RunOptions {
                    threads: Some(1),
                    stop: Some(flag.clone()),
                };
                if k == 0 {
                    let prepared = Preparation::Whole(prepare(&case).unwrap());
                    let (resume, w): (Option<Resume>, RunDir) = if resuming {
                        let (_, r, w) = RunDir::resume(&dir).unwrap();
                        (Some(r), w)
                    } else {
                        (None, RunDir::create(&dir, &case, false).unwrap())
                    };
                    let mut obs = (
                        w,
                        StopAt {
                            flag,
                            at: stop_at.unwrap_or(u64::MAX),
                        },
                    );
                    run_in_parts(&case, prepared, &options, resume, ch, &mut obs).unwrap()
                } else {
                    let p = prepare_part(&case, k, n).unwrap();
                    let resume = resuming.then(|| {
                        let ck = Checkpoint::read(&dir).unwrap();
                        let r = ck.into_resume_own(&dir, &p.part).unwrap();
                        assert!(r.own, "part {k} reads only its share");
                        r
                    });
                    let mut obs = PartDir::new(&dir);
                    run_in_parts(&case, Preparation::Part(p), &options, resume, ch, &mut obs)
                        .unwrap()
                }
            })
        })
        .collect();
    let mut out = None;
    for (k, h) in handles.into_iter().enumerate() {
        let r = h.join().unwrap();
        assert_eq!(r.is_some(), k == 0, "part {k}'s result");
        out = out.or(r);
    }
    out.unwrap()
}

fn same(a: &RunResult, b: &RunResult, what: &str) {
    assert_eq!(
        format!("{:?}", a.rows),
        format!("{:?}", b.rows),
        "{what}: history"
    );
    assert_eq!(
        format!("{:?}", a.responses),
        format!("{:?}", b.responses),
        "{what}"
    );
    assert_eq!(a.stop_reason, b.stop_reason, "{what}");
    assert!(a.solver.state() == b.solver.state(), "{what}: final state");
}

#[test]
fn a_run_in_parts_checkpoints_a_file_per_part_and_resumes_on_any_number() {
    let case = case();
    let tmp = tempfile::tempdir().unwrap();
    let want = run_prepared(
        &case,
        prepare(&case).unwrap(),
        &RunOptions::default(),
        None,
        &mut (),
    )
    .unwrap();
    assert!(want.responses.broken_bars > 50, "{:?}", want.responses);
    let steps = want.responses.steps;
    for (before, after) in [(2, 3), (3, 2)] {
        let dir = tmp.path().join(format!("{before}-{after}"));
        let stopped = in_parts(&case, before, &dir, Some(steps / 2));
        assert!(stopped.responses.steps < steps, "stopped early");
        // The manifest and a file per part of its step (the periodic checkpoints' files gone).
        let ck = Checkpoint::read(&dir).unwrap();
        let checkpoint::Saved::Parts(p) = &ck.solver else {
            panic!("a run in parts saves its parts");
        };
        // Taken as the run stopped, before its last (sampled) step.
        assert_eq!(
            p.step + 1,
            stopped.responses.steps,
            "the last step's checkpoint"
        );
        assert_eq!(p.parts.len(), before);
        let files = std::fs::read_dir(dir.join(checkpoint::PARTS_DIR))
            .unwrap()
            .count();
        assert_eq!(files, before, "older parts' files removed");
        // In one process from a copy of the files, and on `after` parts.
        let copy = tmp.path().join(format!("{before}-{after}-copy"));
        std::fs::create_dir_all(copy.join(checkpoint::PARTS_DIR)).unwrap();
        for e in std::fs::read_dir(&dir).unwrap().flatten() {
            if e.path().is_file() && e.file_name() != ".lock" {
                std::fs::copy(e.path(), copy.join(e.file_name())).unwrap();
            }
        }
        for q in &p.parts {
            std::fs::copy(dir.join(&q.file), copy.join(&q.file)).unwrap();
        }
        let (c, r, mut w) = RunDir::resume(&copy).unwrap();
        let one = run_prepared(
            &c,
            prepare(&c).unwrap(),
            &RunOptions::default(),
            Some(r),
            &mut w,
        )
        .unwrap();
        same(
            &one,
            &want,
            &format!("{before} parts resumed in one process"),
        );
        let resumed = in_parts(&case, after, &dir, None);
        same(
            &resumed,
            &want,
            &format!("{before} parts resumed on {after}"),
        );
    }
}
