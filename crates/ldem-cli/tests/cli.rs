//! The `ldem` command as a user runs it: outputs, error paths and exit codes.

mod common;
use common::{checkpoint_header, checkpoint_step, ldem, ldem_path, stderr_of};

use std::path::Path;

/// A small, fast version of the default case.
const SMALL: [&str; 4] = [
    "--set",
    "geometry.modules=[20,4,4]",
    "--set",
    "output.samples=50",
];

#[test]
fn run_writes_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = ldem()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .args(SMALL)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    for f in ["case.toml", "history.csv", "summary.json", "final.vtu"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let history = std::fs::read_to_string(out.join("history.csv")).unwrap();
    let header: Vec<&str> = history.lines().next().unwrap().split(',').collect();
    for col in [
        "time",
        "strain",
        "stress",
        "energy_kinetic",
        "energy_elastic",
        "energy_fracture",
        "energy_damping",
        "work_external",
        "energy_residual",
        "damaged_bars",
        "broken_bars",
    ] {
        assert!(header.contains(&col), "column {col} missing");
    }
    let rows = history.lines().count() - 1;
    // Between samples/2 and 2 * samples rows (the interval doubles as the run goes on) for a
    // run much longer than 50 steps.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["history_rows"].as_u64().unwrap() as usize, rows);
    assert!((25..=100).contains(&rows), "{rows} rows");
    for key in [
        "sigma_f",
        "sigma_r",
        "eps_r",
        "eps_max",
        "energy_elastic_max",
        "energy_kinetic_max",
        "energy_fracture_max",
        "energy_fracture_final",
        "energy_residual_max",
        "nodes",
        "bars",
        "steps",
        "dt",
        "damaged_bars",
        "broken_bars",
        "threads",
        "wall_seconds",
        "bar_steps_per_second",
        "version",
    ] {
        assert!(summary.get(key).is_some(), "summary key {key} missing");
    }
    assert_eq!(summary["stop_reason"], "specimen-failed");
    // Closed-form counts of a 20 x 4 x 4 box (docs/model.md §1).
    assert_eq!(summary["nodes"], 21 * 5 * 5 + 20 * 4 * 4);
    assert_eq!(
        summary["bars"],
        20 * 5 * 5 + 2 * 21 * 4 * 5 + (19 * 16 + 2 * 20 * 3 * 4) + 8 * 320
    );
    // The case as run has every default filled in and parses back to the same case.
    let case = std::fs::read_to_string(out.join("case.toml")).unwrap();
    assert!(case.contains("modules = [20, 4, 4]"), "{case}");
    assert!(case.contains("time_step_safety"));
    let again = dir.path().join("again");
    let o = ldem()
        .args(["run", "--quiet", "--out"])
        .arg(&again)
        .arg(out.join("case.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert_eq!(
        std::fs::read(out.join("history.csv")).unwrap(),
        std::fs::read(again.join("history.csv")).unwrap(),
        "rerunning case.toml must reproduce the history byte for byte"
    );
}

#[test]
fn threads_do_not_change_the_history() {
    let dir = tempfile::tempdir().unwrap();
    let mut outs = Vec::new();
    for t in ["1", "2"] {
        let out = dir.path().join(format!("t{t}"));
        let o = ldem()
            .args(["run", "--quiet", "--threads", t, "--out"])
            .arg(&out)
            .args([
                "--set",
                "geometry.modules=[30,8,8]",
                "--set",
                "output.vtk=false",
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr_of(&o));
        outs.push(std::fs::read(out.join("history.csv")).unwrap());
    }
    assert_eq!(outs[0], outs[1]);
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn expect_error(args: &[&str], code: i32, needles: &[&str]) {
    let o = ldem().args(args).output().unwrap();
    assert_eq!(o.status.code(), Some(code), "{args:?}: {}", stderr_of(&o));
    let e = stderr_of(&o);
    for n in needles {
        assert!(e.contains(n), "{args:?}: message lacks {n:?}: {e}");
    }
}

#[test]
fn invalid_cases_exit_65_with_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let unknown = write(
        dir.path(),
        "u.toml",
        "[material]\nyoung_modulus = 1e9\nyoungs = 3\n",
    );
    expect_error(
        &["check", unknown.to_str().unwrap()],
        65,
        &["youngs", "line 3"],
    );
    let wrong = write(dir.path(), "w.toml", "[geometry]\nmodules = \"many\"\n");
    expect_error(
        &["check", wrong.to_str().unwrap()],
        65,
        &["modules", "line 2"],
    );
    let neg = write(dir.path(), "n.toml", "[material]\ndensity = -1.0\n");
    expect_error(
        &["check", neg.to_str().unwrap()],
        65,
        &["material.density", "-1"],
    );
    expect_error(
        &["check", "--set", "material.poisson_ratio=0.5"],
        65,
        &["material.poisson_ratio", "(0, 0.5)"],
    );
    expect_error(
        &["check", "--set", "geometry.modules=[0,4,4]"],
        65,
        &["geometry.modules"],
    );
    // kr < 1: the message names the largest module size that works (0.68 / Rf^2 = 0.02727 m
    // for the default material, docs/model.md §4).
    expect_error(
        &["check", "--set", "geometry.module_size=0.05"],
        65,
        &["kr", "2.727273e-2"],
    );
    let empty = write(dir.path(), "e.toml", "# nothing\n\n");
    expect_error(
        &["check", empty.to_str().unwrap()],
        65,
        &["empty", "ldem init"],
    );
    let bad_utf8 = dir.path().join("b.toml");
    std::fs::write(&bad_utf8, [0x66u8, 0xff, 0xfe]).unwrap();
    expect_error(&["check", bad_utf8.to_str().unwrap()], 65, &["UTF-8"]);
    expect_error(
        &["check", "--set", "geometry.modules=[100000,100000,100000]"],
        65,
        &["geometry.modules"],
    );
}

#[test]
fn io_and_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    expect_error(
        &["check", "/nonexistent/case.toml"],
        74,
        &["/nonexistent/case.toml"],
    );
    expect_error(&["run", "--bogus"], 2, &["--bogus"]);
    expect_error(&["check", "--set", "nokeyvalue"], 2, &["KEY=VALUE"]);
    // A non-empty output directory is refused without --force.
    let out = dir.path().join("full");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let args = ["run", "--quiet", "--out", out.to_str().unwrap()];
    expect_error(&args, 74, &["not empty", "--force"]);
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "mine"
    );
    let file = write(dir.path(), "file", "x");
    expect_error(
        &["run", "--quiet", "--out", file.to_str().unwrap()],
        74,
        &["not a directory"],
    );
}

#[test]
fn a_time_step_past_the_limit_is_a_numerical_failure_with_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("blow");
    // 3 L/c is five times the stability limit: the run must stop with exit code 4.
    let o = ldem()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .args(SMALL)
        .args(["--set", "run.time_step=4.2e-6"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(4), "{}", stderr_of(&o));
    assert!(stderr_of(&o).contains("time_step"));
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("numerical-failure"));
    assert!(out.join("history.csv").is_file());
}

#[test]
fn init_writes_the_default_case_which_checks() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("case.toml");
    ldem().arg("init").arg(&p).assert().success();
    let o = ldem().arg("check").arg(&p).output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    // 100 x 20 x 20 modules: closed-form counts and the default material's derived values.
    assert!(text.contains("nodes: 84541"), "{text}");
    assert!(text.contains("bars: 564540"), "{text}");
    assert!(text.contains("eps_p: 1.118034e-4"), "{text}");
    assert!(text.contains("1/Rf^2 = 4.000000e-2 m"), "{text}");
    // A second init refuses to overwrite.
    expect_error(&["init", p.to_str().unwrap()], 74, &["--force"]);
}

/// Width and height from a PNG's IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    assert_eq!(&bytes[12..16], b"IHDR");
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    (w, h)
}

/// Tick labels of an SVG axis: (pixel, value) pairs of the `<text>` elements whose attribute
/// `key` equals `value` (the labels of one axis share an x or a y).
fn ticks(svg: &str, fixed: &str, coord: &str) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for part in svg.split("<text ").skip(1) {
        let (attrs, rest) = part.split_once('>').unwrap();
        if !attrs.contains(fixed) {
            continue;
        }
        let text = rest.split('<').next().unwrap().trim();
        let Ok(v) = text.parse::<f64>() else { continue };
        let pos = attrs
            .split(&format!("{coord}=\""))
            .nth(1)
            .and_then(|s| s.split('"').next())
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap();
        out.push((pos, v));
    }
    out
}

#[test]
fn pictures_are_pngs_of_the_run_data() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("pics");
    let o = ldem()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .args(SMALL)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    for (name, size) in [
        ("stress_strain", (800, 500)),
        ("energies", (800, 500)),
        ("final", (1000, 560)),
    ] {
        let png = std::fs::read(out.join(format!("{name}.png"))).unwrap();
        assert_eq!(png_size(&png), size, "{name}.png");
        // Not blank: a PNG of one colour compresses to well under 5 kB at this size.
        assert!(png.len() > 20_000, "{name}.png is only {} bytes", png.len());
        assert!(out.join(format!("{name}.svg")).is_file());
    }
    // The stress-strain polyline is the history: map each (strain, stress) row through the
    // axes' tick labels and find it among the polyline's vertices (to 1.5 px; the plot keeps
    // one vertex per pixel).
    let svg = std::fs::read_to_string(out.join("stress_strain.svg")).unwrap();
    assert!(svg.contains("material-1"), "the title names the case");
    let xt = ticks(&svg, "y=\"444\"", "x");
    let yt = ticks(&svg, "text-anchor=\"end\"", "y");
    assert!(xt.len() >= 2 && yt.len() >= 2, "{xt:?} {yt:?}");
    let map = |t: &[(f64, f64)], v: f64| {
        let (a, b) = (t[0], t[t.len() - 1]);
        a.0 + (v - a.1) * (b.0 - a.0) / (b.1 - a.1)
    };
    let line = svg
        .split("<polyline ")
        .filter(|p| p.contains("stroke=\"#1F77B4\""))
        .map(|p| {
            p.split("points=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap()
        })
        .max_by_key(|p| p.len())
        .unwrap();
    let vertices: Vec<(f64, f64)> = line
        .split_whitespace()
        .map(|xy| {
            let (x, y) = xy.split_once(',').unwrap();
            (x.parse().unwrap(), y.parse().unwrap())
        })
        .collect();
    let history = std::fs::read_to_string(out.join("history.csv")).unwrap();
    let mut checked = 0;
    for l in history.lines().skip(1) {
        let v: Vec<f64> = l.split(',').map(|s| s.parse().unwrap()).collect();
        let (px, py) = (map(&xt, v[1]), map(&yt, v[2]));
        let near = vertices
            .iter()
            .map(|&(x, y)| (x - px).hypot(y - py))
            .fold(f64::INFINITY, f64::min);
        assert!(near <= 1.5, "row {l}: nearest vertex {near} px away");
        checked += 1;
    }
    assert!(checked > 20);
}

#[test]
fn plot_command_and_its_errors() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a");
    let o = ldem()
        .args(["run", "--quiet", "--out"])
        .arg(&a)
        .args(SMALL)
        .args(["--set", "output.plots=false", "--set", "output.vtk=false"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert!(
        !a.join("stress_strain.png").exists(),
        "output.plots = false"
    );
    let png = dir.path().join("cmp.png");
    let o = ldem()
        .arg("plot")
        .arg(&a)
        .arg(&a)
        .args(["--dimensionless", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert_eq!(png_size(&std::fs::read(&png).unwrap()), (800, 500));
    let svg = std::fs::read_to_string(png.with_extension("svg")).unwrap();
    assert!(svg.contains("stress / (E eps_p)"));
    expect_error(
        &["plot", a.to_str().unwrap(), "--y", "nonsense"],
        2,
        &["nonsense", "energy_kinetic"],
    );
    expect_error(&["plot", "/nonexistent/run"], 74, &["/nonexistent/run"]);
}

/// `ldem plot --csv`: any table, one line per value of `--by`, log axes; its errors.
#[test]
fn plot_of_a_csv_file_draws_one_line_per_group() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("speed.csv");
    std::fs::write(
        &csv,
        "program,bars,rate\nldem,1e5,2e8\nLAMMPS,1e5,7e7\nldem,1e7,1.5e8\nLAMMPS,1e7,6e7\n",
    )
    .unwrap();
    let png = dir.path().join("speed.png");
    let o = ldem()
        .args(["plot", "--csv"])
        .arg(&csv)
        .args([
            "--x", "bars", "--y", "rate", "--by", "program", "--log-x", "--log-y",
        ])
        .arg("--out")
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert_eq!(png_size(&std::fs::read(&png).unwrap()), (800, 500));
    let svg = std::fs::read_to_string(png.with_extension("svg")).unwrap();
    // One legend entry per group, in the order the groups first appear; log ticks.
    let (a, b) = (
        svg.find("program = ldem").expect("ldem's line"),
        svg.find("program = LAMMPS").expect("LAMMPS's line"),
    );
    assert!(a < b);
    assert!(!svg.contains("program = program"));
    assert!(svg.contains("1e7"), "a decade tick on the log x axis");
    let f = csv.to_str().unwrap();
    expect_error(
        &["plot", "--csv", f, "--x", "bars", "--y", "speed"],
        2,
        &["no column `speed`", "program, bars, rate"],
    );
    // A text value where a number is needed: the line and the column named.
    expect_error(
        &["plot", "--csv", f, "--x", "program", "--y", "rate"],
        74,
        &["line 2", "`program`", "\"ldem\""],
    );
    // Run directories or a CSV file, not both; --by needs --csv.
    expect_error(
        &["plot", "--csv", f, "somedir"],
        2,
        &["cannot be used with"],
    );
    expect_error(&["plot", "somedir", "--by", "program"], 2, &["--csv"]);
}

fn summary_without_timing(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("summary.json"))
        .unwrap()
        .lines()
        .filter(|l| {
            !l.contains("wall_seconds") && !l.contains("bar_steps") && !l.contains("threads")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The step and the per-bar (secant stiffness, largest strain) of the checkpoint in a run
/// directory: after the step (see [`checkpoint_header`]) come the positions and velocities
/// (a u64 count and 3 f64 each), then the secants and the largest strains (a u64 count and an
/// f64 each).
fn checkpoint_bars(dir: &Path) -> Option<(u64, Vec<f64>, Vec<f64>)> {
    let b = std::fs::read(dir.join("checkpoint.bin")).ok()?;
    let u64_at = |at: usize| -> Option<u64> {
        Some(u64::from_le_bytes(
            b.get(at..at.checked_add(8)?)?.try_into().ok()?,
        ))
    };
    let (mut at, step) = checkpoint_header(&b)?;
    for _ in 0..2 {
        let n = usize::try_from(u64_at(at)?).ok()?;
        at = at.checked_add(8)?.checked_add(n.checked_mul(24)?)?;
    }
    let mut floats = || -> Option<Vec<f64>> {
        let n = usize::try_from(u64_at(at)?).ok()?;
        let v = (0..n)
            .map(|k| u64_at(at + 8 + 8 * k).map(f64::from_bits))
            .collect();
        at = at.checked_add(8)?.checked_add(n.checked_mul(8)?)?;
        v
    };
    let secant = floats()?;
    let eps_max = floats()?;
    Some((step, secant, eps_max))
}

#[test]
fn killed_and_resumed_runs_equal_the_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "--set",
        "geometry.modules=[50,10,10]",
        "--set",
        "output.frames=4",
        "--set",
        "run.checkpoint_every=\"10 steps\"",
        "--set",
        "output.events=true",
    ];
    let whole = dir.path().join("whole");
    let o = ldem()
        .args(["run", "--quiet", "--threads", "2", "--out"])
        .arg(&whole)
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    // Kill -9 the run at growing delays, resume (possibly killed again) until it finishes.
    // The run starts on 2 threads; the resumes alternate between 1 and 3.
    let cut = dir.path().join("cut");
    let mut child = std::process::Command::new(ldem_path())
        .args(["run", "--quiet", "--threads", "2", "--out"])
        .arg(&cut)
        .args(args)
        .spawn()
        .unwrap();
    // The resume running now: the checkpoint step it started from, its thread count and the
    // file its stderr goes to.
    let mut resumed: Option<(u64, usize, std::path::PathBuf)> = None;
    // Its stderr holds "interrupted at step S: resuming on T threads", S the checkpoint's step read just
    // before it started (exact: both are the same integer).
    let says_resumed = |r: &(u64, usize, std::path::PathBuf)| {
        let needle = format!("interrupted at step {}: resuming on {} threads", r.0, r.1);
        std::fs::read_to_string(&r.2).is_ok_and(|e| e.contains(&needle))
    };
    let mut kills = 0;
    let mut starts = Vec::new();
    let mut finished_before_kill = false;
    for round in 0..40 {
        // Sleep, and meanwhile watch the checkpoint: a resume from step S writes its first
        // checkpoint at the next multiple of 10 after S, never one before S, as a run from
        // step 0 would (every 10 steps, about 60 ms apart here; polled every 5 ms).
        let until = std::time::Instant::now() + std::time::Duration::from_millis(100 + 50 * round);
        while std::time::Instant::now() < until {
            if let (Some((s, _, _)), Some(now)) = (&resumed, checkpoint_step(&cut)) {
                assert!(
                    now >= *s,
                    "checkpoint at step {now} during a resume from step {s}"
                );
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if !cut.join("checkpoint.bin").exists() {
            continue;
        }
        if let Some(r) = &resumed {
            // Kill a resume only once it has said where it started (within 20 s).
            for _ in 0..2000 {
                if says_resumed(r) || child.try_wait().unwrap().is_some() {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
            assert!(
                says_resumed(r),
                "no \"interrupted at step {}: resuming on {} threads\" in: {}",
                r.0,
                r.1,
                std::fs::read_to_string(&r.2).unwrap()
            );
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        kills += 1;
        if std::fs::read_to_string(cut.join("status.json"))
            .is_ok_and(|s| s.contains("\"finished\""))
        {
            // It finished between the last look and the kill: nothing is left to resume.
            finished_before_kill = true;
            break;
        }
        let step = checkpoint_step(&cut).expect("a readable checkpoint after the kill");
        assert!(step > 0);
        starts.push(step);
        let threads = if kills % 2 == 1 { 1 } else { 3 };
        let log = dir.path().join(format!("resume{kills}.txt"));
        child = std::process::Command::new(ldem_path())
            .args(["run", "--threads", &threads.to_string(), "--resume"])
            .arg(&cut)
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        resumed = Some((step, threads, log));
    }
    if !finished_before_kill {
        let status = child.wait().unwrap();
        assert!(status.success());
    }
    eprintln!("killed {kills} times, resumed at steps {starts:?}");
    assert!(
        kills >= 2 || (kills == 1 && !finished_before_kill),
        "the run finished before it could be killed"
    );
    let last = resumed.unwrap();
    assert!(
        says_resumed(&last),
        "no \"interrupted at step {}: resuming on {} threads\" in: {}",
        last.0,
        last.1,
        std::fs::read_to_string(&last.2).unwrap()
    );
    for f in ["history.csv", "final.vtu", "lattice.pvd", "events.csv"] {
        assert!(
            std::fs::read(whole.join(f)).unwrap() == std::fs::read(cut.join(f)).unwrap(),
            "{f} differs after {kills} kills"
        );
    }
    // The catalogue is not trivially equal: the run broke bars, each recorded once.
    let events = std::fs::read_to_string(whole.join("events.csv")).unwrap();
    let breaks = events.lines().filter(|l| l.contains(",break,")).count();
    let whole_summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(
        Some(breaks as u64),
        whole_summary["broken_bars"].as_u64(),
        "{breaks} break lines"
    );
    assert!(breaks > 10, "{breaks} breaks");
    assert_eq!(summary_without_timing(&whole), summary_without_timing(&cut));
    // The last resume ran on the threads it was given, not the original run's 2.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cut.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["threads"].as_u64(), Some(last.1 as u64));
    let st = std::fs::read_to_string(cut.join("status.json")).unwrap();
    assert!(st.contains("\"finished\""), "{st}");
}

/// Sends `signal` (a name for `kill -s`) to a run once it has written a checkpoint (every 50
/// steps); the run must exit with `code` (128 + the signal's `number`, signals.rs), having
/// written its outputs, a checkpoint and an `interrupted` status; resuming then finishes it.
fn interrupted_run_writes_outputs(signal: &str, number: i32, code: i32) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("int");
    let mut child = std::process::Command::new(ldem_path())
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .args([
            "--set",
            "geometry.modules=[50,10,10]",
            "--set",
            "output.vtk=false",
            "--set",
            "output.plots=false",
            "--set",
            "run.checkpoint_every=\"50 steps\"",
        ])
        .spawn()
        .unwrap();
    // Wait until the run is stepping (its first checkpoint, at step 50 of about 345), then
    // interrupt it.
    for _ in 0..3000 {
        if checkpoint_step(&out).is_some() || child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let seen = checkpoint_step(&out).expect("no checkpoint: the run ended or never stepped");
    let pid = child.id().to_string();
    std::process::Command::new("kill")
        .args(["-s", signal, &pid])
        .status()
        .unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(code), "SIG{signal}");
    let st: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("status.json")).unwrap()).unwrap();
    assert_eq!(st["status"], "interrupted", "{st}");
    assert_eq!(st["message"], format!("signal {number}"), "{st}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["stop_reason"], "interrupted", "{summary}");
    // The run stopped after step 50 and before the end. The checkpoint is that of the step
    // the signal was seen at, before the one sampled step that ends the run (tension.rs
    // run_from): its step is exactly the last history row's, one less than the steps taken.
    let steps = st["step"].as_u64().unwrap();
    assert!(steps > seen && steps < 345, "{st}");
    assert_eq!(summary["steps"].as_u64(), Some(steps));
    assert_eq!(checkpoint_step(&out), Some(steps - 1));
    let history = std::fs::read_to_string(out.join("history.csv")).unwrap();
    let last = history.lines().last().unwrap();
    assert_eq!(
        last.rsplit(',').next(),
        Some((steps - 1).to_string().as_str()),
        "{last}"
    );
    assert_eq!(
        history.lines().count() - 1,
        summary["history_rows"].as_u64().unwrap() as usize
    );
    // Resuming finishes it.
    let o = ldem()
        .args(["run", "--quiet", "--resume"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let st = std::fs::read_to_string(out.join("status.json")).unwrap();
    assert!(st.contains("\"finished\""), "{st}");
}

#[test]
fn sigint_writes_outputs_and_exits_130() {
    interrupted_run_writes_outputs("INT", 2, 130);
}

#[test]
fn sigterm_writes_outputs_and_exits_143() {
    interrupted_run_writes_outputs("TERM", 15, 143);
}

#[test]
fn checkpoints_of_another_case_or_garbage_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let o = ldem()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .args(SMALL)
        .args(["--set", "run.checkpoint_every=\"5 steps\""])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    // Edit the case: the checkpoint no longer belongs to it.
    let case = std::fs::read_to_string(out.join("case.toml")).unwrap();
    std::fs::write(
        out.join("case.toml"),
        case.replace("density = 1000.0", "density = 1001.0"),
    )
    .unwrap();
    expect_error(
        &["run", "--resume", out.to_str().unwrap()],
        65,
        &["another case"],
    );
    std::fs::write(out.join("case.toml"), case).unwrap();
    // A checkpoint of another version, intact: its length and complement, the version, and
    // the FNV-1a 64 hash of what comes before.
    let mut other = b"LDEMCKP5".to_vec();
    let n = 8 + 16 + 8 + 5 + 8;
    other.extend_from_slice(&(n as u64).to_le_bytes());
    other.extend_from_slice(&(!(n as u64)).to_le_bytes());
    other.extend_from_slice(&5u64.to_le_bytes());
    other.extend_from_slice(b"9.9.9");
    let h = other.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    });
    other.extend_from_slice(&h.to_le_bytes());
    std::fs::write(out.join("checkpoint.bin"), other).unwrap();
    expect_error(
        &["run", "--resume", out.to_str().unwrap()],
        65,
        &["9.9.9", "foreign"],
    );
    std::fs::write(out.join("checkpoint.bin"), b"LDEMCKP3").unwrap();
    expect_error(
        &["run", "--resume", out.to_str().unwrap()],
        65,
        &["earlier format"],
    );
    std::fs::write(out.join("checkpoint.bin"), b"garbage").unwrap();
    expect_error(
        &["run", "--resume", out.to_str().unwrap()],
        65,
        &["checkpoint"],
    );
    expect_error(
        &["check", "--set", "run.checkpoint_every=\"often\""],
        65,
        &["run.checkpoint_every"],
    );
}

#[test]
fn a_full_disk_is_an_io_error_that_keeps_what_was_there() {
    // A file-size limit of 64 KiB (ulimit -f 64): the VTK output cannot be written.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("full");
    let cmd = format!(
        "ulimit -f 64; exec {} run --quiet --out {} --set geometry.modules=[20,4,4] --set output.plots=false",
        ldem_path().display(),
        out.display()
    );
    let o = std::process::Command::new("bash")
        .args(["-c", &cmd])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(74), "{}", stderr_of(&o));
    assert!(stderr_of(&o).contains("final.vtu"), "{}", stderr_of(&o));
    // The files written before are intact, and status.json says why it failed.
    assert!(out.join("history.csv").is_file());
    let st = std::fs::read_to_string(out.join("status.json")).unwrap();
    assert!(st.contains("\"error\""), "{st}");
    // The failed atomic write left no temporary behind, and no partial final.vtu.
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert!(
        !names
            .iter()
            .any(|n| n.ends_with(".tmp") || n == "final.vtu"),
        "{names:?}"
    );
}

fn summary_of(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The values of a named array of a VTU file (zlib-compressed, appended), as f64.
fn vtu_array(vtu: &[u8], name: &str) -> Vec<f64> {
    let a = ldem_io::output::read_vtu(vtu).unwrap();
    let ty = &a.arrays.iter().find(|x| x.0 == name).expect(name).1;
    match ty.as_str() {
        "Float64" => a.f64s(name).unwrap(),
        "Int32" => a.i32s(name).unwrap().into_iter().map(f64::from).collect(),
        "Int64" => a
            .i64s(name)
            .unwrap()
            .into_iter()
            .map(|v| v as f64)
            .collect(),
        t => panic!("{name}: type not read here: {t}"),
    }
}

/// Perturbed coordinates at a module size just under the stability limit (0.027 m against
/// 0.02727 m, `docs/model.md` §4: kr of the normal bars 0.6818 / (Rf^2 L) = 1.0101): the
/// longer bars get kr < 1. Without `clip` the case is refused; with it, the run runs, and
/// each clipped bar gets `eps_r = eps_p`. Observable in final.vtu, whose per-bar
/// `fracture_energy_gf_af` is `EA eps_p eps_r l0 / 2` (model.rs) beside `stiffness_ea`,
/// `peak_strain` and the initial positions, and in the checkpoint, where a broken bar's largest
/// strain is its eps_r (law.rs `soften`) and its secant 0.
#[test]
fn clipped_unstable_bars_run_and_break_at_their_peak_strain() {
    let dir = tempfile::tempdir().unwrap();
    let case = [
        "--set",
        "geometry.modules=[20,4,4]",
        "--set",
        "geometry.module_size=0.027",
        "--set",
        "random.coordinate_cv=0.02",
        "--set",
        "random.seed=5",
        "--set",
        "output.plots=false",
        "--set",
        "run.checkpoint_every=\"10 steps\"",
    ];
    expect_error(
        &[&["check"], &case[..]].concat(),
        65,
        &["kr < 1", "random.unstable_bars = \"clip\""],
    );
    let clip = ["--set", "random.unstable_bars=\"clip\""];
    let o = ldem().arg("check").args(case).args(clip).output().unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    // "N bars had kr < 1 (worst W, bar B): clipped to kr = 1 ..."
    let line = text
        .lines()
        .find(|l| l.contains("bars had kr < 1"))
        .unwrap_or_else(|| panic!("no clipped bars reported: {text}"));
    let clipped: usize = line.split_whitespace().next().unwrap().parse().unwrap();
    let worst: f64 = line
        .split("(worst ")
        .nth(1)
        .and_then(|r| r.split(',').next())
        .and_then(|w| w.parse().ok())
        .unwrap();
    let worst_bar: usize = line
        .split(", bar ")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .and_then(|b| b.parse().ok())
        .unwrap();
    assert!(line.contains("clipped to kr = 1"), "{line}");
    assert!(clipped > 0 && worst < 1.0, "{line}");
    let out = dir.path().join("clip");
    let o = ldem()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .args(case)
        .args(clip)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let summary = summary_of(&out);
    assert_eq!(summary["stop_reason"], "specimen-failed", "{summary}");
    // eps_p of the homogeneous material (summary.json; each bar's is the same expression):
    // compared to a relative 1e-15 (a few ulps: serde_json reads decimals to within an ulp
    // or two). The bars' kr lie 1e-4 and more from 1 (the worst is 0.92).
    let eps_p = summary["eps_p"].as_f64().unwrap();
    let tol = 1e-15 * eps_p;
    let (step, secant, eps_max) = checkpoint_bars(&out).unwrap();
    assert_eq!(secant.len(), summary["bars"].as_u64().unwrap() as usize);
    let broken: Vec<(usize, f64)> = (0..secant.len())
        .filter(|&b| secant[b] == 0.0)
        .map(|b| (b, eps_max[b]))
        .collect();
    // An unclipped bar with kr < 1 would break at eps_r = kr eps_p < eps_p.
    let below: Vec<&(usize, f64)> = broken.iter().filter(|b| b.1 < eps_p - tol).collect();
    assert!(
        below.is_empty(),
        "{} bars broken below eps_p {eps_p:e}, e.g. (bar, eps_r) {:?}",
        below.len(),
        &below[..below.len().min(4)]
    );
    let at_peak = broken.iter().filter(|b| (b.1 - eps_p).abs() <= tol).count();
    eprintln!(
        "{clipped} bars clipped; at step {step} {} bars broken, {at_peak} of them at eps_r = eps_p",
        broken.len()
    );
    assert!(
        at_peak > 0 && at_peak <= clipped,
        "{at_peak} broken bars with eps_r = eps_p, {clipped} clipped"
    );
    if secant[worst_bar] == 0.0 {
        assert!(
            (eps_max[worst_bar] - eps_p).abs() <= tol,
            "the worst bar, broken, at {:e}",
            eps_max[worst_bar]
        );
    }
    // Bar by bar from final.vtu: kr before clipping, 2 Gf A_f / (EA eps_p^2 l0), is
    // 2 Gf c / (k E eps_p^2 l0) with the boundary factor cancelled (docs/model.md §4):
    // c = 3/22, k = phi = 0.4 for normal bars; c = 4/22, k = (2 delta / sqrt 3) phi with
    // delta = 1.125 for diagonals (nu = 0.25; E = 2e11 Pa, Gf = 100 N/m).
    let vtu = std::fs::read(out.join("final.vtu")).unwrap();
    let (ea, peak, gf_af) = (
        vtu_array(&vtu, "stiffness_ea"),
        vtu_array(&vtu, "peak_strain"),
        vtu_array(&vtu, "fracture_energy_gf_af"),
    );
    let (family, conn) = (vtu_array(&vtu, "family"), vtu_array(&vtu, "connectivity"));
    let (points, disp) = (vtu_array(&vtu, "Points"), vtu_array(&vtu, "displacement"));
    let x0 =
        |i: usize| -> [f64; 3] { std::array::from_fn(|k| points[3 * i + k] - disp[3 * i + k]) };
    let nb = ea.len();
    assert_eq!(nb, secant.len());
    let phi = 0.4;
    let diag_k = 2.0 * 1.125 / 3f64.sqrt() * phi;
    let mut predicted = 0;
    for b in 0..nb {
        let (a, c) = (x0(conn[2 * b] as usize), x0(conn[2 * b + 1] as usize));
        let l0 = ((a[0] - c[0]).powi(2) + (a[1] - c[1]).powi(2) + (a[2] - c[2]).powi(2)).sqrt();
        let (c_a, k) = if family[b] == 2.0 {
            (4.0 / 22.0, diag_k)
        } else {
            (3.0 / 22.0, phi)
        };
        assert!(
            (peak[b] - eps_p).abs() <= tol,
            "bar {b}: eps_p {:e}",
            peak[b]
        );
        let kr = 2.0 * 100.0 * c_a / (k * 2e11 * eps_p * eps_p * l0);
        if kr < 1.0 {
            predicted += 1;
        }
        // The bar's eps_r, from what it dissipates when broken, against max(kr, 1) eps_p:
        // relative 1e-12 (l0 from positions less displacements, rounded to about 1e-15).
        let eps_r = 2.0 * gf_af[b] / (ea[b] * peak[b] * l0);
        let want = kr.max(1.0) * eps_p;
        assert!(
            (eps_r - want).abs() <= 1e-12 * want,
            "bar {b}: eps_r {eps_r:e}, expected {want:e} (kr before clipping {kr})"
        );
        if b == worst_bar {
            // ldem check prints the worst kr to 4 decimals.
            assert!(
                (kr - worst).abs() <= 5e-5,
                "worst bar {b}: kr {kr} vs {worst}"
            );
        }
        // A broken bar's largest strain is its eps_r.
        if secant[b] == 0.0 {
            assert!(
                (eps_max[b] - want).abs() <= 1e-12 * want,
                "broken bar {b}: eps_max {:e}, eps_r {want:e}",
                eps_max[b]
            );
        }
    }
    assert_eq!(
        predicted, clipped,
        "bars with kr < 1 from final.vtu vs ldem check"
    );
}

/// `material.peak_strain = "plane-strain"`: eps_p = Rf sqrt(Gf / (E (1 - nu^2))) (material.rs,
/// `docs/model.md` §4) in the summary and in every bar of the run: the checkpoint's bars that
/// have not reached their peak keep their largest strain at its initial value, their eps_p
/// (solver.rs), so the smallest largest strain is the bars' eps_p.
#[test]
fn plane_strain_peak_strain_is_the_bars_peak_strain() {
    let dir = tempfile::tempdir().unwrap();
    // The default material: E = 2e11 Pa, Gf = 100 N/m, Rf = 5, nu = 0.25.
    let classic = 5.0 * (100.0f64 / 2e11).sqrt();
    let plane = 5.0 * (100.0f64 / (2e11 * (1.0 - 0.25 * 0.25))).sqrt();
    // 1 / sqrt(1 - nu^2) = 1.0328.
    assert!(plane / classic > 1.03);
    for (form, expected) in [("classic", classic), ("plane-strain", plane)] {
        let out = dir.path().join(form);
        let o = ldem()
            .args(["run", "--quiet", "--out"])
            .arg(&out)
            .args(SMALL)
            .args([
                "--set",
                &format!("material.peak_strain=\"{form}\""),
                "--set",
                "run.checkpoint_every=\"10 steps\"",
                "--set",
                "output.plots=false",
                "--set",
                "output.vtk=false",
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr_of(&o));
        let summary = summary_of(&out);
        // Relative 1e-15: the same expression, evaluated here.
        let eps_p = summary["eps_p"].as_f64().unwrap();
        assert!(
            (eps_p - expected).abs() <= 1e-15 * expected,
            "{form}: summary eps_p {eps_p:e}, formula {expected:e}"
        );
        let (_, _, eps_max) = checkpoint_bars(&out).unwrap();
        let smallest = eps_max.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(
            (smallest - expected).abs() <= 1e-15 * expected,
            "{form}: the bars' eps_p {smallest:e}, formula {expected:e}"
        );
    }
    // ldem check: the same, and kr of the normal bars (15/22) / (Rf^2 L) (1 - nu^2) =
    // 1.363636 x 0.9375 = 1.278409 (kr scales as 1 / eps_p^2), to its 7 printed digits.
    let o = ldem()
        .arg("check")
        .args(SMALL)
        .args(["--set", "material.peak_strain=\"plane-strain\""])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(text.contains("eps_p: 1.154701e-4"), "{text}");
    assert!(
        text.lines()
            .any(|l| l.contains("centre-normal") && l.contains("kr = 1.278409")),
        "{text}"
    );
}

#[test]
fn check_shows_the_split_into_ranks_and_refuses_more_ranks_than_node_blocks() {
    let o = ldem().args(["check", "--ranks", "3"]).output().unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(text.contains("in 3 parts (mpirun -n 3)"), "{text}");
    // The parts cover the nodes in order, each once, on block boundaries.
    let mut next = 0usize;
    let mut bars = 0usize;
    for line in text.lines().filter(|l| l.trim_start().starts_with("part ")) {
        let nodes = line.split("nodes ").nth(1).unwrap();
        let range = nodes.split_whitespace().next().unwrap();
        let (lo, hi) = range.split_once("..").unwrap();
        let (lo, hi): (usize, usize) = (lo.parse().unwrap(), hi.parse().unwrap());
        assert_eq!(lo, next, "{line}");
        assert_eq!(lo % 1024, 0, "{line}");
        next = hi;
        bars += line
            .split("), ")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse::<usize>()
            .unwrap();
    }
    let total = |key: &str| -> usize {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|l| l.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap()
    };
    assert_eq!(next, total("nodes: "), "every node in one part");
    assert_eq!(bars, total("bars: "), "every bar in one part");
    // The default case writes one final.vtu: rank 0 holds the whole lattice for it.
    assert!(
        text.contains("rank 0 also holds a copy of the whole lattice: output.vtk"),
        "{text}"
    );
    let o = ldem()
        .args(["check", "--ranks", "3", "--set", "output.vtk_pieces=true"])
        .args(["--set", "output.plots=false"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(text.contains("no rank holds the whole lattice"), "{text}");
    let o = ldem()
        .args([
            "check",
            "--ranks",
            "200",
            "--set",
            "geometry.modules=[20,4,4]",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr_of(&o));
    assert!(
        stderr_of(&o).contains("so at most 1 parts"),
        "{}",
        stderr_of(&o)
    );
}
