//! The command is a layer over the libraries: a case run through `ldem_run::run` with an
//! `ldem_io::RunDir` writes the same files, byte for byte, as `ldem run`, for every kind of
//! test (the extra history columns included).

use assert_cmd::Command;
use ldem_io::RunDir;
use ldem_run::{Case, RunOptions, StopReason, run};
use std::path::Path;

fn command_run(out: &Path, set: &[&str]) {
    let mut c = Command::cargo_bin("ldem").unwrap();
    c.args(["run", "--quiet", "--out"]).arg(out);
    for s in set {
        c.args(["--set", s]);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn library_run(out: &Path, set: &[&str]) -> ldem_run::RunResult {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let case = Case::default_with(&set).unwrap();
    let mut dir = RunDir::create(out, &case, false).unwrap();
    let options = RunOptions {
        threads: Some(2),
        ..Default::default()
    };
    let result = run(&case, &options, &mut dir).unwrap();
    dir.finish(&result).unwrap();
    result
}

fn same_files(set: &[&str], files: &[&str]) {
    let t = tempfile::tempdir().unwrap();
    let (a, b) = (t.path().join("command"), t.path().join("library"));
    command_run(&a, set);
    let result = library_run(&b, set);
    assert_eq!(result.stop_reason, StopReason::SpecimenFailed);
    for f in files {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert!(
            x == y,
            "{f} differs between `ldem run` and the library ({set:?})"
        );
    }
    // The summaries agree but for the wall time and the threads.
    let json = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    let (mut x, mut y) = (json(&a), json(&b));
    for v in [&mut x, &mut y] {
        for k in ["wall_seconds", "bar_steps_per_second", "threads"] {
            v.as_object_mut().unwrap().remove(k);
        }
    }
    assert_eq!(x, y);
    // The typed result is what the files hold.
    let history = std::fs::read_to_string(b.join("history.csv")).unwrap();
    assert_eq!(history.lines().count(), result.rows.len() + 1);
    assert_eq!(
        y["broken_bars"].as_u64().unwrap() as usize,
        result.responses.broken_bars
    );
}

#[test]
fn a_library_run_writes_the_files_of_the_command() {
    same_files(
        &["geometry.modules=[16,3,3]", "output.plots=false"],
        &["case.toml", "history.csv", "final.vtu"],
    );
}

#[test]
fn a_library_bending_run_writes_the_files_of_the_command() {
    same_files(
        &[
            "geometry.modules=[24,3,6]",
            "test.kind=\"three-point-bending\"",
            "output.plots=false",
            "loading.strain_rate=2",
        ],
        &["case.toml", "history.csv", "final.vtu"],
    );
}
