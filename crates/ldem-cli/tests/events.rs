//! Acoustic emission from the command: `output.events` records the bar events, `ldem events`
//! reads them as AE events and b-values, `ldem plot --table` draws their columns.

mod common;
use common::{ldem, stderr_of};

use std::path::Path;

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// A heterogeneous bar (random fracture energy) run to failure with its events.
fn run(dir: &Path, threads: &str, extra: &[&str]) {
    let mut args = vec![
        "run",
        "--quiet",
        "--threads",
        threads,
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "geometry.modules=[40,8,8]",
        "--set",
        "random.seed=11",
        "--set",
        "random.fracture_energy={cv=0.4, correlation_length=0.03}",
        "--set",
        "output.events=true",
        "--set",
        "output.vtk=false",
    ];
    args.extend_from_slice(extra);
    let o = ldem().args(&args).output().unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
}

#[test]
fn a_run_with_events_writes_its_catalogue_and_acoustic_emission() {
    let tmp = tempfile::tempdir().unwrap();
    let (one, two) = (tmp.path().join("one"), tmp.path().join("two"));
    run(&one, "1", &[]);
    run(&two, "2", &["--set", "output.plots=false"]);
    // The catalogue and what is read from it: the same bytes on 1 and 2 threads.
    for f in ["events.csv", "ae_events.csv", "b_value.csv", "events.vtu"] {
        assert!(
            std::fs::read(one.join(f)).unwrap() == std::fs::read(two.join(f)).unwrap(),
            "{f} differs between 1 and 2 threads"
        );
    }
    assert!(one.join("ae.png").is_file() && one.join("ae.svg").is_file());
    assert!(
        !two.join("ae.png").exists(),
        "no pictures with output.plots = false"
    );
    let summary = json(&one.join("summary.json"));
    let ae = json(&one.join("ae_summary.json"));
    let broken = summary["broken_bars"].as_u64().unwrap();
    assert!(broken > 20, "{broken} broken bars");
    assert_eq!(ae["ruptures"].as_u64(), Some(broken));
    let events = std::fs::read_to_string(one.join("events.csv")).unwrap();
    let peaks = events.lines().filter(|l| l.contains(",peak,")).count() as u64;
    assert_eq!(Some(peaks), summary["damaged_bars"].as_u64());
    // ae_events.csv: one line per event; the cumulative columns end at the totals.
    let table = std::fs::read_to_string(one.join("ae_events.csv")).unwrap();
    let n = ae["events"].as_u64().unwrap() as usize;
    assert!(n > 0 && n <= broken as usize);
    assert_eq!(table.lines().count(), n + 1);
    let last: Vec<&str> = table.lines().last().unwrap().split(',').collect();
    assert_eq!(last[9], n.to_string());
    let total: f64 = last[10].parse().unwrap();
    let e_total = ae["energy_total"].as_f64().unwrap();
    assert!(
        (total - e_total).abs() <= 1e-12 * e_total,
        "{total} vs {e_total}"
    );
    // The AE energy is the fracture energy of the broken bars: at most the run's total.
    let fracture = summary["energy_fracture_final"].as_f64().unwrap();
    assert!(e_total > 0.0 && e_total <= fracture * (1.0 + 1e-12));
    // `ldem events` again gives the same files; its summary names the counts.
    let before = std::fs::read(one.join("ae_events.csv")).unwrap();
    let o = ldem()
        .args(["events", one.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains(&format!("{broken} ruptures in {n} AE events")),
        "{text}"
    );
    assert_eq!(std::fs::read(one.join("ae_events.csv")).unwrap(), before);
    // A radius of zero puts every rupture in an event of its own but for ruptures at the
    // same point: at least as many events, each of one bar here.
    let o = ldem()
        .args([
            "events",
            "-q",
            "--set",
            "ae.radius=0",
            one.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let single = json(&one.join("ae_summary.json"));
    assert_eq!(single["events"].as_u64(), Some(broken));
    // `ldem plot` draws an event column.
    let png = tmp.path().join("cum.png");
    let o = ldem()
        .args([
            "plot",
            one.to_str().unwrap(),
            "--table",
            "ae_events.csv",
            "--x",
            "time",
            "--y",
            "cumulative_energy",
            "--out",
            png.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert!(png.is_file());
}

#[test]
fn events_of_runs_without_them_and_bad_keys_are_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let plain = tmp.path().join("plain");
    let o = ldem()
        .args(["run", "-q", "--out", plain.to_str().unwrap()])
        .args([
            "--set",
            "geometry.modules=[10,2,2]",
            "--set",
            "output.vtk=false",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert!(!plain.join("events.csv").exists(), "off by default");
    let o = ldem()
        .args(["events", plain.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(74), "{}", stderr_of(&o));
    assert!(
        stderr_of(&o).contains("output.events=true"),
        "{}",
        stderr_of(&o)
    );
    let o = ldem()
        .args(["events", "--set", "geometry.modules=[3,3,3]"])
        .arg(&plain)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr_of(&o));
    assert!(stderr_of(&o).contains("ae."), "{}", stderr_of(&o));
    let o = ldem()
        .args([
            "check",
            "--set",
            "ae.b_window=3",
            "--set",
            "ae.reference_energy=-1",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(65), "{}", stderr_of(&o));
    let e = stderr_of(&o);
    assert!(
        e.contains("ae.b_window = 3") && e.contains("ae.reference_energy = -1"),
        "{e}"
    );
    let o = ldem()
        .args(["events", tmp.path().join("nothing").to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(74), "{}", stderr_of(&o));
}
