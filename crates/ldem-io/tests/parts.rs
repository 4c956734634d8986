//! The checkpoints of a run in parts (parts on threads here, MPI ranks in `ldem`): every part
//! saves its own file through its observer (`RunDir` at part 0, `PartDir` at the others) and
//! part 0 writes the manifest; a run stopped after it resumes in one process, or on another
//! number of parts each reading only its share, with the results of the run never stopped.
//! And the final state and frames of a run in parts written in pieces, none holding the whole
//! lattice: put together, the files of one process.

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
    let state = |r: &RunResult| r.solver.as_ref().map(ldem_core::solver::Solver::state);
    assert!(state(a) == state(b), "{what}: final state");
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

/// A run of `case` into `dir` in one process, its outputs written.
fn one_process_into(case: &Case, dir: &Path) -> RunResult {
    let mut w = RunDir::create(dir, case, false).unwrap();
    let r = run_prepared(
        case,
        prepare(case).unwrap(),
        &RunOptions::default(),
        None,
        &mut w,
    )
    .unwrap();
    w.finish(&r).unwrap();
    r
}

/// A run of `case` into `dir` on `n` parts of which none holds the whole lattice (part 0
/// prepares only its share too), its outputs written.
fn shares_into(case: &Case, n: usize, dir: &Path) -> RunResult {
    assert_eq!(ldem_run::whole_needed(case), None);
    let handles: Vec<_> = part::channels(n)
        .into_iter()
        .enumerate()
        .map(|(k, ch): (usize, Channels)| {
            let (case, dir) = (case.clone(), dir.to_path_buf());
            std::thread::spawn(move || {
                let options = RunOptions {
                    threads: Some(1),
                    stop: None,
                };
                let p = Preparation::Part(prepare_part(&case, k, n).unwrap());
                if k == 0 {
                    let mut w = RunDir::create(&dir, &case, false).unwrap();
                    let r = run_in_parts(&case, p, &options, None, ch, &mut w).unwrap();
                    let r = r.expect("part 0's result");
                    w.finish(&r).unwrap();
                    Some(r)
                } else {
                    run_in_parts(&case, p, &options, None, ch, &mut PartDir::new(&dir)).unwrap()
                }
            })
        })
        .collect();
    let all: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    all.into_iter().next().flatten().unwrap()
}

/// The arrays of a VTU file.
fn vtu_at(path: &Path) -> ldem_io::output::VtuArrays {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    ldem_io::output::read_vtu(&bytes).unwrap()
}

/// `final.pvtu`'s pieces read back and put together by their `node` and `bar` ids: the arrays
/// of the whole lattice's `final.vtu` (points and cells in the whole's order, connectivity in
/// the whole's node indices), each value bit for bit as every piece that holds it has it.
fn assemble(pvtu: &Path, nodes: usize, bars: usize) -> Vec<(String, Vec<u8>)> {
    // The pieces' paths are relative to the parallel file.
    let dir = pvtu.parent().unwrap();
    let pvtu = std::fs::read_to_string(pvtu).unwrap();
    let sources: Vec<&str> = pvtu
        .split("<Piece Source=\"")
        .skip(1)
        .map(|s| &s[..s.find('"').unwrap()])
        .collect();
    let arrays = vtu_at(&dir.join(sources[0])).arrays;
    let mut out: Vec<(String, Vec<Option<Vec<u8>>>)> = arrays
        .iter()
        .filter(|a| a.0 != "node" && a.0 != "bar")
        .map(|a| (a.0.clone(), Vec::new()))
        .collect();
    for src in &sources {
        let v = vtu_at(&dir.join(src));
        let ids = |name: &str| v.i64s(name).unwrap();
        let (node, bar) = (ids("node"), ids("bar"));
        assert_eq!((node.len(), bar.len()), (v.points, v.cells), "{src}");
        for (name, slots) in &mut out {
            let (_, ty, comps, bytes) = v.arrays.iter().find(|a| &a.0 == name).unwrap();
            let per_point = matches!(name.as_str(), "displacement" | "velocity" | "Points");
            slots.resize(if per_point { nodes } else { bars }, None);
            let size = match ty.as_str() {
                "Float64" | "Int64" => 8,
                "Int32" => 4,
                _ => 1,
            };
            // A point's or a cell's values (a bar's two ends in `connectivity`).
            let width = if name == "connectivity" {
                16
            } else {
                size * comps
            };
            for (k, chunk) in bytes.chunks_exact(width).enumerate() {
                let (at, value) = if per_point {
                    (node[k] as usize, chunk.to_vec())
                } else if name == "connectivity" {
                    // Two ends of bar k, local to the piece: to the whole's nodes.
                    let end = |c: &[u8]| node[i64::from_le_bytes(c.try_into().unwrap()) as usize];
                    let ends = [end(&chunk[..8]), end(&chunk[8..])];
                    (
                        bar[k] as usize,
                        ends.iter().flat_map(|e| e.to_le_bytes()).collect(),
                    )
                } else if name == "offsets" {
                    (bar[k] as usize, (2 * (bar[k] + 1)).to_le_bytes().to_vec())
                } else {
                    (bar[k] as usize, chunk.to_vec())
                };
                match &slots[at] {
                    Some(old) => {
                        assert_eq!(old, &value, "{src}: {name} {at} differs between pieces")
                    }
                    None => slots[at] = Some(value),
                }
            }
        }
    }
    out.into_iter()
        .map(|(name, slots)| {
            let bytes = slots
                .into_iter()
                .enumerate()
                .flat_map(|(k, s)| s.unwrap_or_else(|| panic!("{name} {k} in no piece")))
                .collect();
            (name, bytes)
        })
        .collect()
}

#[test]
fn the_final_state_in_pieces_is_the_whole_final_vtu_and_no_part_holds_the_whole() {
    let mut case = case();
    case.output.vtk = true;
    case.output.frames = 4;
    case.run.checkpoint_every = ldem_case::case::CheckpointEvery::Seconds(0.0);
    let tmp = tempfile::tempdir().unwrap();
    let whole_dir = tmp.path().join("one");
    let want = one_process_into(&case, &whole_dir);
    let whole = vtu_at(&whole_dir.join("final.vtu"));
    let (nn, nb) = (whole.points, whole.cells);
    let arrays_of = |v: &ldem_io::output::VtuArrays| -> Vec<(String, Vec<u8>)> {
        v.arrays
            .iter()
            .map(|a| (a.0.clone(), a.3.clone()))
            .collect()
    };
    let want_arrays = arrays_of(&whole);
    // The frames: lattice.pvd's steps and times, each frame's arrays.
    let pvd = |d: &Path| std::fs::read_to_string(d.join("lattice.pvd")).unwrap();
    let want_pvd = pvd(&whole_dir);
    let frames: Vec<String> = want_pvd
        .split("file=\"")
        .skip(1)
        .map(|f| f[..f.find('"').unwrap()].to_string())
        .collect();
    assert!(frames.len() >= 4, "{want_pvd}");
    let frames_match = |d: &Path, what: &str| {
        assert_eq!(
            pvd(d),
            want_pvd.replace(".vtu\"", ".pvtu\""),
            "{what}: lattice.pvd"
        );
        for f in &frames {
            let want = arrays_of(&vtu_at(&whole_dir.join(f)));
            let got = assemble(&d.join(f.replace(".vtu", ".pvtu")), nn, nb);
            assert_eq!(got, want, "{what}: {f}");
        }
    };
    let history = |d: &Path| std::fs::read(d.join("history.csv")).unwrap();
    case.output.vtk_pieces = true;
    // One process: one piece, the whole lattice.
    let one_dir = tmp.path().join("one-piece");
    one_process_into(&case, &one_dir);
    assert!(!one_dir.join("final.vtu").exists());
    assert_eq!(
        assemble(&one_dir.join("final.pvtu"), nn, nb),
        want_arrays,
        "one process, one piece"
    );
    frames_match(&one_dir, "one process");
    for n in [2, 3] {
        let dir = tmp.path().join(format!("{n}"));
        let got = shares_into(&case, n, &dir);
        assert!(got.solver.is_none(), "part 0 held only its share");
        assert_eq!(got.pieces.len(), n);
        assert_eq!(history(&dir), history(&whole_dir), "{n} parts: history.csv");
        assert_eq!(
            format!("{:?}", got.responses),
            format!("{:?}", want.responses),
            "{n} parts"
        );
        assert_eq!(
            assemble(&dir.join("final.pvtu"), nn, nb),
            want_arrays,
            "{n} parts: the pieces"
        );
        frames_match(&dir, &format!("{n} parts"));
        let summary = |d: &Path| {
            let mut v: serde_json::Value =
                serde_json::from_slice(&std::fs::read(d.join("summary.json")).unwrap()).unwrap();
            for k in ["threads", "wall_seconds", "bar_steps_per_second"] {
                v[k] = serde_json::Value::Null;
            }
            v
        };
        assert_eq!(
            summary(&dir),
            summary(&whole_dir),
            "{n} parts: summary.json"
        );
    }
}

#[test]
fn the_picture_of_the_final_lattice_drawn_from_the_parts_is_the_one_of_one_process() {
    // A lattice of more bars than the picture draws (its damaged and broken bars given by the
    // parts) and one of fewer (every bar given).
    let tmp = tempfile::tempdir().unwrap();
    let mut drew = Vec::new();
    for modules in ["[30,8,8]", "[24,7,7]"] {
        let mut case = case();
        case.geometry.modules =
            toml::from_str::<toml::Value>(&format!("m = {modules}")).unwrap()["m"]
                .clone()
                .try_into()
                .unwrap();
        case.output.plots = true;
        case.run.checkpoint_every = ldem_case::case::CheckpointEvery::Seconds(0.0);
        let one = tmp.path().join(format!("one-{modules}"));
        let want = one_process_into(&case, &one);
        drew.push(want.bars > ldem_plot::DEFAULT_MAX_BARS);
        let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
        for n in [2, 3] {
            let dir = tmp.path().join(format!("{n}-{modules}"));
            let got = shares_into(&case, n, &dir);
            assert!(got.solver.is_none() && got.picture.is_some());
            for f in [
                "final.svg",
                "final.png",
                "stress_strain.svg",
                "energies.svg",
            ] {
                assert!(
                    read(&dir, f) == read(&one, f),
                    "{modules} on {n} parts: {f}"
                );
            }
        }
    }
    assert_eq!(drew, [true, false], "one lattice drawn in part, one whole");
}
