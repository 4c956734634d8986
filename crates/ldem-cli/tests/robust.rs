//! Run and study directories that cannot be corrupted: checksummed checkpoints, a lock per
//! directory, resume messages, atomic writes, and studies that survive a kill.

mod common;
use common::{checkpoint_step, ldem, ldem_path, stderr_of};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A run of a few seconds with a checkpoint every 10 steps, no VTK, no pictures.
const RUN: [&str; 8] = [
    "--set",
    "geometry.modules=[50,10,10]",
    "--set",
    "output.vtk=false",
    "--set",
    "output.plots=false",
    "--set",
    "run.checkpoint_every=\"10 steps\"",
];

/// Every file under `dir` (relative path) with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut m = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                m.insert(
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    m
}

/// Spawns `ldem run --quiet --threads 1 --out DIR` with `extra` and waits until its
/// checkpoint is at step `step` or later (or it ends).
fn spawn_run(dir: &Path, extra: &[&str], step: u64) -> std::process::Child {
    let mut child = std::process::Command::new(ldem_path())
        .args(["run", "--quiet", "--threads", "1", "--out"])
        .arg(dir)
        .args(RUN)
        .args(extra)
        .spawn()
        .unwrap();
    let until = Instant::now() + Duration::from_secs(60);
    while Instant::now() < until {
        if checkpoint_step(dir).is_some_and(|s| s >= step) || child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child
}

/// The uninterrupted run of [`RUN`] into `dir`.
fn whole_run(dir: &Path) {
    let o = ldem()
        .args(["run", "--quiet", "--threads", "1", "--out"])
        .arg(dir)
        .args(RUN)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
}

#[test]
fn flipped_or_truncated_checkpoints_are_refused_and_change_nothing() {
    let t = tempfile::tempdir().unwrap();
    let whole = t.path().join("whole");
    whole_run(&whole);
    let cut = t.path().join("cut");
    let mut child = spawn_run(&cut, &[], 40);
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before step 40"
    );
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let good = std::fs::read(cut.join("checkpoint.bin")).unwrap();
    let step = checkpoint_step(&cut).unwrap();
    let n = good.len();
    assert!(n > 10_000, "{n} bytes");
    // Positions in the magic, the length fields, the version, the case text, the node
    // state, the bar state, the history rows near the end, and the trailer.
    let positions = [3, 13, 28, 200, n / 5, n / 2, n - 200, n - 3];
    let mut refused = 0;
    for &at in &positions {
        let mut bad = good.clone();
        bad[at] ^= 0x5a;
        std::fs::write(cut.join("checkpoint.bin"), &bad).unwrap();
        let before = snapshot(&cut);
        let o = ldem().args(["run", "--resume"]).arg(&cut).output().unwrap();
        let e = stderr_of(&o);
        assert_eq!(o.status.code(), Some(65), "byte {at}: {e}");
        let kind = if at < 8 { "foreign" } else { "corrupted" };
        assert!(
            e.contains(kind) && e.contains("checkpoint.bin"),
            "byte {at}: {e}"
        );
        assert!(
            snapshot(&cut) == before,
            "byte {at}: the refusal changed the directory"
        );
        refused += 1;
    }
    // Truncated, at the header and in the middle.
    for len in [20, n / 2] {
        std::fs::write(cut.join("checkpoint.bin"), &good[..len]).unwrap();
        let before = snapshot(&cut);
        let o = ldem().args(["run", "--resume"]).arg(&cut).output().unwrap();
        let e = stderr_of(&o);
        assert_eq!(o.status.code(), Some(65), "{len} bytes: {e}");
        assert!(e.contains("truncated"), "{len} bytes: {e}");
        assert!(
            snapshot(&cut) == before,
            "{len} bytes: the directory changed"
        );
        refused += 1;
    }
    eprintln!("{refused} damaged checkpoints of {n} bytes refused");
    // The good checkpoint back: the resume finishes the run as if never interrupted.
    std::fs::write(cut.join("checkpoint.bin"), &good).unwrap();
    let o = ldem()
        .args(["run", "--threads", "2", "--resume"])
        .arg(&cut)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert!(
        stderr_of(&o).contains(&format!(
            "interrupted at step {step}: resuming on 2 threads"
        )),
        "{}",
        stderr_of(&o)
    );
    assert!(
        std::fs::read(whole.join("history.csv")).unwrap()
            == std::fs::read(cut.join("history.csv")).unwrap(),
        "history.csv differs from the uninterrupted run's"
    );
    assert!(!cut.join(".lock").exists());
}

#[test]
fn a_second_process_on_a_run_directory_is_refused_naming_the_holder() {
    let t = tempfile::tempdir().unwrap();
    let whole = t.path().join("whole");
    whole_run(&whole);
    let dir = t.path().join("busy");
    let mut first = spawn_run(&dir, &[], 20);
    assert!(first.try_wait().unwrap().is_none(), "the first run ended");
    let pid = first.id();
    let lock = std::fs::read_to_string(dir.join(".lock")).unwrap();
    assert!(lock.contains(&format!("pid {pid}\n")), "{lock}");
    // A new run into it, even with --force, and a resume of it: both refused while the
    // first lives.
    for args in [
        vec!["run", "--force", "--quiet", "--out", dir.to_str().unwrap()],
        vec!["run", "--resume", dir.to_str().unwrap()],
    ] {
        let o = ldem()
            .args(&args)
            .args(if args[1] == "--force" { &RUN[..] } else { &[] })
            .output()
            .unwrap();
        let e = stderr_of(&o);
        assert_eq!(o.status.code(), Some(74), "{args:?}: {e}");
        assert!(e.contains(&format!("process {pid}")), "{args:?}: {e}");
    }
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first run was stopped"
    );
    // kill -9 of the holder: the lock goes with it, and the directory resumes.
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(
        dir.join(".lock").exists(),
        "a killed process leaves its lock file"
    );
    let o = ldem()
        .args(["run", "--quiet", "--resume"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert!(
        std::fs::read(whole.join("history.csv")).unwrap()
            == std::fs::read(dir.join("history.csv")).unwrap()
    );
    assert!(!dir.join(".lock").exists());
}

#[test]
fn resume_says_what_it_finds() {
    let t = tempfile::tempdir().unwrap();
    // A finished run: nothing to resume, exit 0, nothing changed.
    let done = t.path().join("done");
    let o = ldem()
        .args(["run", "--quiet", "--out"])
        .arg(&done)
        .args([
            "--set",
            "geometry.modules=[20,4,4]",
            "--set",
            "output.plots=false",
        ])
        .args(["--set", "run.checkpoint_every=\"5 steps\""])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let steps = serde_json::from_str::<serde_json::Value>(
        &std::fs::read_to_string(done.join("status.json")).unwrap(),
    )
    .unwrap()["step"]
        .as_u64()
        .unwrap();
    let before = snapshot(&done);
    let o = ldem()
        .args(["run", "--resume"])
        .arg(&done)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr_of(&o));
    assert!(
        stderr_of(&o).contains(&format!("finished at step {steps}: nothing to resume")),
        "{}",
        stderr_of(&o)
    );
    assert!(snapshot(&done) == before);
    // A run killed before its first checkpoint.
    let early = t.path().join("early");
    let mut child = std::process::Command::new(ldem_path())
        .args(["run", "--quiet", "--out"])
        .arg(&early)
        .args(RUN)
        .args(["--set", "run.checkpoint_every=0"])
        .spawn()
        .unwrap();
    while !early.join("status.json").exists() {
        std::thread::sleep(Duration::from_millis(5));
    }
    // While it runs, a resume is refused as in use (not as without a checkpoint).
    let o = ldem()
        .args(["run", "--resume"])
        .arg(&early)
        .output()
        .unwrap();
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended too soon"
    );
    assert_eq!(o.status.code(), Some(74), "{}", stderr_of(&o));
    assert!(
        stderr_of(&o).contains(&format!("in use by process {}", child.id())),
        "{}",
        stderr_of(&o)
    );
    child.kill().unwrap();
    child.wait().unwrap();
    let o = ldem()
        .args(["run", "--resume"])
        .arg(&early)
        .output()
        .unwrap();
    let e = stderr_of(&o);
    assert_eq!(o.status.code(), Some(65), "{e}");
    assert!(
        e.contains("stopped before its first checkpoint (run.checkpoint_every = 0")
            && e.contains("run it again"),
        "{e}"
    );
    // A checkpoint of another case.
    let other = t.path().join("other");
    let mut child = spawn_run(&other, &[], 10);
    child.kill().unwrap();
    child.wait().unwrap();
    let case = std::fs::read_to_string(other.join("case.toml")).unwrap();
    std::fs::write(
        other.join("case.toml"),
        case.replace("density = 1000.0", "density = 1001.0"),
    )
    .unwrap();
    let before = snapshot(&other);
    let o = ldem()
        .args(["run", "--resume"])
        .arg(&other)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(65), "{}", stderr_of(&o));
    assert!(stderr_of(&o).contains("another case"), "{}", stderr_of(&o));
    assert!(snapshot(&other) == before);
    // Not a run directory: an empty one, a missing one.
    let empty = t.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    for d in [&empty, &t.path().join("missing")] {
        let o = ldem().args(["run", "--resume"]).arg(d).output().unwrap();
        assert_eq!(o.status.code(), Some(74), "{}", stderr_of(&o));
        assert!(
            stderr_of(&o).contains("not a run directory"),
            "{}",
            stderr_of(&o)
        );
    }
}

/// Small random realizations of about 0.3 s each.
fn study_args() -> Vec<String> {
    [
        "geometry.modules=[10,2,2]",
        "random.fracture_energy={cv=0.3, correlation_length=0.04}",
        "random.seed=7",
        "loading.strain_rate=0.02",
    ]
    .iter()
    .flat_map(|s| ["--set".to_string(), s.to_string()])
    .collect()
}

/// The study's outputs but its journal and its realizations' folders, for comparison.
fn study_outputs(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut m = BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if p.is_file() && name != "journal.csv" {
            m.insert(PathBuf::from(name), std::fs::read(&p).unwrap());
        }
    }
    m
}

fn journaled(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("journal.csv"))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

#[test]
fn a_study_killed_and_resumed_equals_the_uninterrupted_study() {
    let t = tempfile::tempdir().unwrap();
    let case = t.path().join("c.toml");
    std::fs::write(&case, ldem_case::DEFAULT_CASE).unwrap();
    let whole = t.path().join("whole");
    let o = ldem()
        .args(["mc", "-n", "6", "-j", "2", "-q", "-o"])
        .arg(&whole)
        .arg(&case)
        .args(study_args())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let cut = t.path().join("cut");
    let mut child = std::process::Command::new(ldem_path())
        .args(["mc", "-n", "6", "-j", "2", "-q", "-o"])
        .arg(&cut)
        .arg(&case)
        .args(study_args())
        .spawn()
        .unwrap();
    // Kill -9 once one more realization is journaled (and a moment later, so that the
    // others are caught running), at most 4 times; resume each time.
    let mut kills = Vec::new();
    for round in 0..4 {
        let last = journaled(&cut);
        let until = Instant::now() + Duration::from_secs(60);
        while journaled(&cut) <= last
            && child.try_wait().unwrap().is_none()
            && Instant::now() < until
        {
            std::thread::sleep(Duration::from_millis(2));
        }
        std::thread::sleep(Duration::from_millis(20 * round));
        if child.try_wait().unwrap().is_some() {
            break;
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        kills.push(journaled(&cut));
        // What a kill in the middle of an atomic write leaves: the resume removes it.
        std::fs::write(
            cut.join(format!(".statistics.csv.{}.0.tmp", child.id())),
            b"x",
        )
        .unwrap();
        child = std::process::Command::new(ldem_path())
            .args(["mc", "-j", "2", "-q", "--resume"])
            .arg(&cut)
            .spawn()
            .unwrap();
    }
    assert!(child.wait().unwrap().success());
    eprintln!(
        "killed {} times, with {kills:?} realizations journaled",
        kills.len()
    );
    assert!(kills.len() >= 2, "killed {} times", kills.len());
    // Killed at least once with some done and some left: the resume had work of both kinds.
    assert!(kills.iter().any(|&k| k > 0 && k < 6), "{kills:?}");
    assert_eq!(journaled(&cut), 6);
    let (a, b) = (study_outputs(&whole), study_outputs(&cut));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        assert!(b[name] == *bytes, "{} differs", name.display());
    }
    for k in 0..6 {
        let f = PathBuf::from("realizations")
            .join(format!("k{k:04}"))
            .join("history.csv");
        assert!(
            std::fs::read(whole.join(&f)).unwrap() == std::fs::read(cut.join(&f)).unwrap(),
            "{} differs",
            f.display()
        );
    }
}

#[test]
fn sigint_stops_a_rate_study_that_resumes_to_the_same_outputs() {
    let t = tempfile::tempdir().unwrap();
    let case = t.path().join("c.toml");
    std::fs::write(&case, ldem_case::DEFAULT_CASE).unwrap();
    let args = |out: &Path| {
        let mut v: Vec<String> = [
            "rate-effect",
            "-n",
            "3",
            "-j",
            "2",
            "-q",
            "--rates",
            "0.02,0.04",
            "-o",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        v.push(out.display().to_string());
        v.push(case.display().to_string());
        v.extend(study_args());
        v
    };
    let whole = t.path().join("whole");
    let o = ldem().args(args(&whole)).output().unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let cut = t.path().join("cut");
    let mut child = std::process::Command::new(ldem_path())
        .args(args(&cut))
        .spawn()
        .unwrap();
    let until = Instant::now() + Duration::from_secs(30);
    while journaled(&cut) < 1 && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(5));
    }
    // The study holds its directory: a second one on it is refused, naming it.
    let o = ldem()
        .args(["rate-effect", "--resume"])
        .arg(&cut)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(74), "{}", stderr_of(&o));
    assert!(
        stderr_of(&o).contains(&format!("process {}", child.id())),
        "{}",
        stderr_of(&o)
    );
    std::process::Command::new("kill")
        .args(["-s", "INT", &child.id().to_string()])
        .status()
        .unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    let kept = journaled(&cut);
    assert!((1..6).contains(&kept), "{kept} journaled");
    assert!(!cut.join("realizations.csv").exists());
    // Another command on it is refused; its own continues it.
    let o = ldem().args(["mc", "--resume"]).arg(&cut).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr_of(&o));
    assert!(
        stderr_of(&o).contains("ldem rate-effect --resume"),
        "{}",
        stderr_of(&o)
    );
    let o = ldem()
        .args(["rate-effect", "-j", "2", "--resume"])
        .arg(&cut)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert!(
        stderr_of(&o).contains(&format!("{kept} of 6 realizations finished before")),
        "{}",
        stderr_of(&o)
    );
    let (a, b) = (study_outputs(&whole), study_outputs(&cut));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        assert!(b[name] == *bytes, "{} differs", name.display());
    }
}

/// Material 1 of the paper on a small bar (as tests/scale.rs makes it).
fn small_case(name: &str, nx: u64, rate: f64) -> String {
    format!(
        "name = \"{name}\"\n[geometry]\nmodules = [{nx}, {w}, {w}]\nmodule_size = 0.02\n\
         [material]\nyoung_modulus = 2e11\ndensity = 1e3\nfracture_energy = 1e2\n\
         failure_factor = 5.0\ndamping = 10.0\n[loading]\nstrain_rate = {rate:e}\n\
         ramp_time = {ramp:e}\n[output]\nsamples = 100\nvtk = false\n",
        w = nx / 5,
        ramp = 5e-4 / rate
    )
}

#[test]
fn a_killed_verification_resumes_to_the_same_tables() {
    let t = tempfile::tempdir().unwrap();
    let cases = t.path().join("cases");
    std::fs::create_dir_all(&cases).unwrap();
    std::fs::write(cases.join("1.toml"), small_case("1", 20, 1.0)).unwrap();
    std::fs::write(cases.join("1a.toml"), small_case("1a", 30, 10.0)).unwrap();
    for (from, to) in [("1", "2"), ("1a", "2a")] {
        let o = ldem()
            .args(["scale", "make"])
            .arg(cases.join(format!("{from}.toml")))
            .args([
                "--length", "0.25", "--time", "0.01", "--mass", "1", "--name", to,
            ])
            .arg("--out")
            .arg(cases.join(format!("{to}.toml")))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr_of(&o));
    }
    let whole = t.path().join("whole");
    let o = ldem()
        .args(["scale", "verify", "-j", "1", "-q", "--out"])
        .arg(&whole)
        .arg(&cases)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let cut = t.path().join("cut");
    let mut child = std::process::Command::new(ldem_path())
        .args(["scale", "verify", "-j", "1", "-q", "--out"])
        .arg(&cut)
        .arg(&cases)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let until = Instant::now() + Duration::from_secs(60);
    while journaled(&cut) < 2 && child.try_wait().unwrap().is_none() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(
        child.try_wait().unwrap().is_none(),
        "the verification ended first"
    );
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let kept = journaled(&cut);
    assert!((2..5).contains(&kept), "{kept} runs journaled");
    assert!(!cut.join("table5.csv").exists());
    let o = ldem()
        .args(["scale", "verify", "-j", "1", "--resume"])
        .arg(&cut)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let e = stderr_of(&o);
    assert!(
        e.contains(&format!("{kept} of 5 runs finished before")),
        "{e}"
    );
    assert_eq!(
        e.matches("finished before: taken from").count(),
        kept,
        "{e}"
    );
    for f in ["table5.csv", "table5.md", "exactness.csv"] {
        assert!(
            std::fs::read(whole.join(f)).unwrap() == std::fs::read(cut.join(f)).unwrap(),
            "{f} differs"
        );
    }
}

#[test]
fn a_killed_size_study_resumes_to_the_same_fits() {
    let t = tempfile::tempdir().unwrap();
    let case = t.path().join("c.toml");
    std::fs::write(&case, ldem_case::DEFAULT_CASE).unwrap();
    let args = |out: &Path| {
        let mut v: Vec<String> = [
            "size-effect",
            "-n",
            "3",
            "-j",
            "2",
            "-q",
            "--sizes",
            "0.2,0.3",
            "-o",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        v.push(out.display().to_string());
        v.push(case.display().to_string());
        v.extend(study_args());
        v
    };
    let whole = t.path().join("whole");
    let o = ldem().args(args(&whole)).output().unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let cut = t.path().join("cut");
    let mut child = std::process::Command::new(ldem_path())
        .args(args(&cut))
        .spawn()
        .unwrap();
    let until = Instant::now() + Duration::from_secs(60);
    while journaled(&cut) < 2 && child.try_wait().unwrap().is_none() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(child.try_wait().unwrap().is_none(), "the study ended first");
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let kept = journaled(&cut);
    assert!((2..6).contains(&kept), "{kept} journaled");
    let o = ldem()
        .args(["size-effect", "-j", "2", "--resume"])
        .arg(&cut)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert!(
        stderr_of(&o).contains(&format!("{kept} of 6 realizations finished before")),
        "{}",
        stderr_of(&o)
    );
    let (a, b) = (study_outputs(&whole), study_outputs(&cut));
    assert!(
        a.contains_key(Path::new("size_effect.csv")),
        "{:?}",
        a.keys()
    );
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        assert!(b[name] == *bytes, "{} differs", name.display());
    }
}

/// A run written over another with `--force` leaves no checkpoint or summary of the other
/// case behind: `--resume` then speaks of the new run, not of a checkpoint of another case.
#[test]
fn a_forced_run_does_not_keep_the_previous_runs_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let o = ldem()
        .args(["run", "-q", "-o"])
        .arg(&out)
        .args(RUN)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert!(
        out.join("checkpoint.bin").is_file(),
        "the first run checkpoints"
    );
    // Another case into the same directory, without checkpoints.
    let o = ldem()
        .args(["run", "-q", "-f", "-o"])
        .arg(&out)
        .args([
            "--set",
            "geometry.modules=[8,2,2]",
            "--set",
            "output.plots=false",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert!(
        !out.join("checkpoint.bin").exists(),
        "the old checkpoint is gone"
    );
    let o = ldem().args(["run", "--resume"]).arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr_of(&o));
    assert!(
        stderr_of(&o).contains("nothing to resume"),
        "{}",
        stderr_of(&o)
    );
}
