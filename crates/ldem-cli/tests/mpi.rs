//! `ldem run` on several MPI ranks (`mpirun -n 2` and `-n 3`): the bytes of one process's run,
//! a resume on another rank count, one message for a bad case, and a job that ends when one of
//! its ranks is killed. Built with the feature `mpi`; needs Open MPI's `mpirun` (CI installs it).
#![cfg(feature = "mpi")]

mod common;
use common::{checkpoint_step, ldem, ldem_path, stderr_of};

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn mpirun(n: usize) -> Command {
    let mut c = Command::new("mpirun");
    c.args([
        "--allow-run-as-root",
        "--oversubscribe",
        "-n",
        &n.to_string(),
    ])
    .arg(ldem_path());
    c
}

fn run_ok(mut c: Command) -> Output {
    let o = c.output().expect("mpirun runs");
    assert!(o.status.success(), "{}", stderr_of(&o));
    o
}

/// `ldem run -q --out OUT ARGS...` in one process, without MPI, which must succeed.
fn one_process(out: &Path, args: &[&str]) {
    let o = ldem()
        .args(["run", "-q", "--out"])
        .arg(out)
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
}

/// Every file under a run or study directory (frames and realizations included) but those
/// that may differ between runs of one case: the status, the checkpoint, the ranks' traffic,
/// the lock, a study's journal (its lines come in the order the realizations end, on threads
/// too), and the timing lines of the summaries.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    fn walk(root: &Path, at: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        for e in std::fs::read_dir(at).unwrap().flatten() {
            let p = e.path();
            let rel = p.strip_prefix(root).unwrap().to_string_lossy().to_string();
            let name = e.file_name().to_string_lossy().to_string();
            if p.is_dir() {
                // A run in parts' checkpoint files (a one-process run has none).
                if name != "checkpoint.parts" {
                    walk(root, &p, out);
                }
            } else if ![
                "journal.csv",
                "status.json",
                "checkpoint.bin",
                "ranks.json",
                ".lock",
            ]
            .contains(&name.as_str())
            {
                let mut b = std::fs::read(&p).unwrap();
                if name == "summary.json" {
                    let s = String::from_utf8(b).unwrap();
                    b = s
                        .lines()
                        .filter(|l| {
                            ![
                                "\"threads\"",
                                "\"wall_seconds\"",
                                "\"bar_steps_per_second\"",
                            ]
                            .iter()
                            .any(|k| l.trim_start().starts_with(k))
                        })
                        .collect::<Vec<_>>()
                        .join("\n")
                        .into_bytes();
                }
                out.push((rel, b));
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

/// [`assert_same`] but for the VTK pieces (one in one process, one per rank on ranks) and the
/// parallel files over them: the names of the files compared.
fn assert_same_but_pieces(a: &Path, b: &Path) -> Vec<String> {
    let kept = |d: &Path| {
        files(d)
            .into_iter()
            .filter(|(f, _)| {
                !f.starts_with("final/") && f != "final.pvtu" && !f.starts_with("frames/")
            })
            .collect::<Vec<_>>()
    };
    let (x, y) = (kept(a), kept(b));
    let names = |v: &[(String, Vec<u8>)]| v.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(
        names(&x),
        names(&y),
        "the files of {} and {}",
        a.display(),
        b.display()
    );
    for ((f, x), (_, y)) in x.iter().zip(&y) {
        assert!(
            x == y,
            "{f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
    names(&x)
}

fn assert_same(a: &Path, b: &Path) {
    let (x, y) = (files(a), files(b));
    let names = |v: &[(String, Vec<u8>)]| v.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(
        names(&x),
        names(&y),
        "the files of {} and {}",
        a.display(),
        b.display()
    );
    assert!(x.len() >= 6, "{:?}", names(&x));
    for ((f, x), (_, y)) in x.iter().zip(&y) {
        assert!(
            x == y,
            "{f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

/// A box of five node blocks with a Weibull fracture energy (bars soften and break all
/// along), with frames and the catalogue of bar events.
const VARIED: [&str; 14] = [
    "--set",
    "geometry.modules=[30,8,8]",
    "--set",
    "random.seed=5",
    "--set",
    "random.fracture_energy.cv=0.3",
    "--set",
    "random.fracture_energy.correlation_length=0.05",
    "--set",
    "output.samples=80",
    "--set",
    "output.frames=5",
    "--set",
    "output.events=true",
];

#[test]
fn a_run_on_two_and_three_ranks_writes_the_bytes_of_one_process() {
    let tmp = tempfile::tempdir().unwrap();
    let one = tmp.path().join("one");
    one_process(&one, &[&["-j", "2"][..], &VARIED].concat());
    for n in [2, 3] {
        let out = tmp.path().join(format!("ranks-{n}"));
        let mut c = mpirun(n);
        c.args(["run", "-q", "-j", "1", "--out"])
            .arg(&out)
            .args(VARIED);
        run_ok(c);
        assert_same(&one, &out);
        assert!(out.join("frames").is_dir() && out.join("events.csv").is_file());
        // Each rank's share and traffic.
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("ranks.json")).unwrap())
                .unwrap();
        assert_eq!(r["ranks"], n);
        let per = r["per_rank"].as_array().unwrap();
        assert_eq!(per.len(), n);
        let own: u64 = per.iter().map(|p| p["own_nodes"].as_u64().unwrap()).sum();
        assert_eq!(own, 4431, "every node owned once");
        assert!(
            per.iter()
                .all(|p| p["halo_bytes_sent"].as_u64().unwrap() > 0)
        );
    }
}

#[test]
fn a_run_on_three_ranks_none_holding_the_whole_lattice_writes_the_files_of_one_process() {
    // The final state and the frames in pieces: no output needs the whole lattice, so rank 0
    // prepares and holds only its share, as the others do; the events' records come from the
    // ranks that own their bars, the final picture from the bars each gives to draw.
    let tmp = tempfile::tempdir().unwrap();
    let args = [&VARIED[..], &["--set", "output.vtk_pieces=true"]].concat();
    let one = tmp.path().join("one");
    one_process(&one, &[&["-j", "2"][..], &args].concat());
    let out = tmp.path().join("ranks-3");
    let mut c = mpirun(3);
    c.args(["run", "-j", "1", "--out"]).arg(&out).args(&args);
    let o = run_ok(c);
    let err = stderr_of(&o);
    assert!(err.contains("no rank holds the whole lattice"), "{err}");
    let a = assert_same_but_pieces(&one, &out);
    let pvd = std::fs::read_to_string(out.join("lattice.pvd")).unwrap();
    let frame = pvd
        .split("file=\"")
        .nth(1)
        .map(|f| f[..f.find('"').unwrap()].to_string());
    let frame = frame.expect("frames");
    let frame_pvtu = std::fs::read_to_string(out.join(&frame)).unwrap();
    assert_eq!(
        frame_pvtu.matches("<Piece Source=").count(),
        3,
        "{frame_pvtu}"
    );
    for name in ["history.csv", "summary.json", "events.csv", "final.png"] {
        assert!(a.iter().any(|f| f == name), "{name}");
    }
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("ranks.json")).unwrap()).unwrap();
    assert_eq!(r["rank_0_holds_the_whole_lattice"], false);
    let own: u64 = r["per_rank"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["own_nodes"].as_u64().unwrap())
        .sum();
    assert_eq!(own, 4431, "every node owned once");
    // A piece per rank, listed by final.pvtu, each a VTU file of its own nodes and bars.
    let pvtu = std::fs::read_to_string(out.join("final.pvtu")).unwrap();
    for k in 0..3 {
        let piece = format!("final/piece-{k}.vtu");
        assert!(
            pvtu.contains(&format!("<Piece Source=\"{piece}\"/>")),
            "{pvtu}"
        );
        let v = ldem_io::output::read_vtu(&std::fs::read(out.join(&piece)).unwrap()).unwrap();
        assert!(v.points > 0 && v.cells > 0, "{piece}");
    }
    assert!(!out.join("final.vtu").exists() && !out.join("final/piece-3.vtu").exists());
}

#[test]
fn a_run_killed_on_three_ranks_none_holding_the_whole_resumes_on_two() {
    // Every rank, rank 0 too, reads only its share of the checkpoint's files.
    let tmp = tempfile::tempdir().unwrap();
    let set = [&LONG[..], &["--set", "output.vtk_pieces=true"]].concat();
    let one = tmp.path().join("one");
    one_process(&one, &set);
    let out = tmp.path().join("killed");
    let mut c = mpirun(3);
    c.args(["run", "-q", "-j", "1", "--out"])
        .arg(&out)
        .args(&set);
    killed_after_checkpoint(c, &out, 3);
    let mut c = mpirun(2);
    c.args(["run", "-q", "-j", "1", "--resume"]).arg(&out);
    run_ok(c);
    assert_same_but_pieces(&one, &out);
    let r = std::fs::read_to_string(out.join("ranks.json")).unwrap();
    assert!(
        r.contains("\"rank_0_holds_the_whole_lattice\": false"),
        "{r}"
    );
    assert!(out.join("final/piece-1.vtu").is_file() && out.join("final.pvtu").is_file());
}

#[test]
fn a_notched_beam_on_three_ranks_has_the_cmod_of_one_process() {
    let tmp = tempfile::tempdir().unwrap();
    let case =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/gallery/notched-beam.toml");
    // Loaded twenty times faster than the gallery's, to stay short (3,370 steps to failure).
    let set = [
        "--set",
        "loading.strain_rate=1.0",
        "--set",
        "loading.ramp_time=1e-5",
        "--set",
        "output.samples=60",
    ];
    let one = tmp.path().join("one");
    let o = ldem()
        .args(["run", "-q", "--out"])
        .arg(&one)
        .arg(&case)
        .args(set)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let head = std::fs::read_to_string(one.join("history.csv")).unwrap();
    assert!(head.lines().next().unwrap().contains("cmod"));
    let out = tmp.path().join("three");
    let mut c = mpirun(3);
    c.args(["run", "-q", "-j", "1", "--out"])
        .arg(&out)
        .arg(&case)
        .args(set);
    run_ok(c);
    assert_same(&one, &out);
}

/// A run long enough to be killed after its second checkpoint.
const LONG: [&str; 10] = [
    "--set",
    "geometry.modules=[40,10,10]",
    "--set",
    "run.end_time=2e-3",
    "--set",
    "run.stop_at_failure=false",
    "--set",
    "run.checkpoint_every=\"100 steps\"",
    "--set",
    "output.samples=100",
];

#[test]
fn a_run_killed_on_two_ranks_resumes_on_three_with_the_bytes_of_one_process() {
    let tmp = tempfile::tempdir().unwrap();
    let one = tmp.path().join("one");
    one_process(&one, &LONG);
    let out = tmp.path().join("killed");
    let mut c = mpirun(2);
    c.args(["run", "-q", "-j", "1", "--out"])
        .arg(&out)
        .args(LONG);
    let step = killed_after_checkpoint(c, &out, 2);
    // The checkpoint is a manifest and a file per rank, of its step only (an older one may
    // be left only by a kill between the manifest and their removal).
    let manifest = std::fs::read(out.join("checkpoint.bin")).unwrap();
    assert_eq!(&manifest[..8], b"LDEMCKM1");
    let parts: Vec<String> = std::fs::read_dir(out.join("checkpoint.parts"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&format!("step-{step}.")))
        .collect();
    assert_eq!(parts.len(), 2, "{parts:?}");
    // A copy resumes in one process, the directory itself on 3 ranks: both give the bytes
    // of the uninterrupted run.
    let copy = tmp.path().join("copy");
    copy_dir(&out, &copy);
    let o = ldem()
        .args(["run", "-q", "--resume"])
        .arg(&copy)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert_same(&one, &copy);
    let mut c = mpirun(3);
    c.args(["run", "-q", "-j", "1", "--resume"]).arg(&out);
    run_ok(c);
    assert_same(&one, &out);
}

/// Runs `c` (an `mpirun` of `ranks` ranks writing into `out`) and kills every rank without
/// warning once the run has a checkpoint past its first (at step 200 or later); mpirun then
/// ends. The checkpoint's step.
fn killed_after_checkpoint(mut c: Command, out: &Path, ranks: usize) -> u64 {
    let mut job = c
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while checkpoint_step(out).is_none_or(|s| s < 200) {
        assert!(start.elapsed() < Duration::from_secs(120), "no checkpoint");
        assert!(
            job.try_wait().unwrap().is_none(),
            "the run ended before it was killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    for rank in 0..ranks {
        if let Some(p) = rank_pid(out, rank) {
            let _ = Command::new("kill").args(["-9", &p.to_string()]).status();
        }
    }
    let t = Instant::now();
    while job.try_wait().unwrap().is_none() {
        assert!(t.elapsed() < Duration::from_secs(60), "mpirun still runs");
        std::thread::sleep(Duration::from_millis(20));
    }
    let step = checkpoint_step(out).unwrap();
    assert!(step >= 200, "checkpoint at step {step}");
    step
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let (p, q) = (e.path(), to.join(e.file_name()));
        if e.file_name() == ".lock" {
            continue;
        }
        if p.is_dir() {
            copy_dir(&p, &q);
        } else {
            std::fs::copy(&p, &q).unwrap();
        }
    }
}

#[test]
fn a_bad_case_on_three_ranks_says_so_once_and_exits_65() {
    let tmp = tempfile::tempdir().unwrap();
    let mut c = mpirun(3);
    c.args(["run", "-q", "--out"])
        .arg(tmp.path().join("bad"))
        .args(["--set", "geometry.modules=[0,8,8]"]);
    let o = c.output().unwrap();
    let err = stderr_of(&o);
    assert_eq!(o.status.code(), Some(65), "{err}");
    assert_eq!(
        err.matches("every count must be at least 1").count(),
        1,
        "{err}"
    );
}

#[test]
fn a_job_whose_rank_is_killed_ends_instead_of_waiting() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("long");
    let mut c = mpirun(2);
    c.args(["run", "-q", "-j", "1", "--out"])
        .arg(&out)
        .args([
            "--set",
            "geometry.modules=[60,12,12]",
            "--set",
            "run.end_time=1",
            "--set",
            "run.stop_at_failure=false",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut job = c.spawn().unwrap();
    // Rank 1 is the process whose environment says so.
    let start = Instant::now();
    let rank1 = loop {
        assert!(start.elapsed() < Duration::from_secs(60), "no rank 1 found");
        if let Some(p) = rank_pid(&out, 1) {
            break p;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    std::thread::sleep(Duration::from_millis(500));
    let killed = Command::new("kill")
        .args(["-9", &rank1.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let t = Instant::now();
    let status = loop {
        if let Some(s) = job.try_wait().unwrap() {
            break s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the job still runs 60 s after rank 1 was killed"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(!status.success(), "{status:?}");
}

/// The process id of rank `rank` of the `ldem run` writing into `out`.
fn rank_pid(out: &Path, rank: usize) -> Option<u32> {
    let want = format!("OMPI_COMM_WORLD_RANK={rank}");
    let out = out.to_string_lossy().to_string();
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        if !cmd.contains(&out) || cmd.starts_with("mpirun") || !cmd.contains(" run ") {
            continue;
        }
        let Ok(env) = std::fs::read(e.path().join("environ")) else {
            continue;
        };
        if env.split(|&b| b == 0).any(|v| v == want.as_bytes()) {
            return Some(pid);
        }
    }
    None
}

#[test]
fn studies_on_three_ranks_write_the_outputs_of_the_study_on_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let case = tmp.path().join("case.toml");
    let o = ldem().args(["init"]).arg(&case).output().unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let set = [
        "--set",
        "geometry.modules=[20,4,4]",
        "--set",
        "random.seed=11",
        "--set",
        "random.fracture_energy.cv=0.3",
        "--set",
        "random.fracture_energy.correlation_length=0.05",
        "--set",
        "output.samples=60",
    ];
    for (what, extra) in [
        ("mc", vec!["-n", "5"]),
        ("size-effect", vec!["-n", "2", "--sizes", "0.3,0.4"]),
    ] {
        let threads = tmp.path().join(format!("{what}-threads"));
        let o = ldem()
            .args([what, "-q", "-j", "2", "-o"])
            .arg(&threads)
            .arg(&case)
            .args(&extra)
            .args(set)
            .output()
            .unwrap();
        assert!(o.status.success(), "{what}: {}", stderr_of(&o));
        let ranks = tmp.path().join(format!("{what}-ranks"));
        let mut c = mpirun(3);
        c.args([what, "-q", "-j", "1", "-o"])
            .arg(&ranks)
            .arg(&case)
            .args(&extra)
            .args(set);
        run_ok(c);
        let (a, b) = (files(&threads), files(&ranks));
        let names = |v: &[(String, Vec<u8>)]| v.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
        assert_eq!(names(&a), names(&b), "{what}");
        assert!(a.len() > 10, "{what}: {:?}", names(&a));
        for ((f, x), (_, y)) in a.iter().zip(&b) {
            assert!(x == y, "{what}: {f} differs");
        }
        // The journal has every realization once, whatever order they ended in.
        let lines = |d: &Path| {
            let mut l: Vec<String> = std::fs::read_to_string(d.join("journal.csv"))
                .unwrap()
                .lines()
                .map(String::from)
                .collect();
            l.sort();
            l
        };
        assert_eq!(lines(&threads), lines(&ranks), "{what}: journal");
    }
}
