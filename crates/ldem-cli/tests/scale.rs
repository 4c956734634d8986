//! `ldem scale` as a user runs it: groups, compare, make, verify and predict, on the paper's
//! example cases and on small lattices (20 x 4 x 4 modules) that run in a second.

mod common;
use common::ldem;

use std::path::{Path, PathBuf};

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paper")
}

fn run_ok(args: &[&str]) -> String {
    let o = ldem().args(args).output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).to_string()
}

fn expect_error(args: &[&str], code: i32, needles: &[&str]) {
    let o = ldem().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(code), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: {n:?} not in {err}");
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Material 1 of the paper on a small bar: `nx x nx/5 x nx/5` modules of 0.02 m at `rate`,
/// ramped over a strain of 5e-4 as the examples are.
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

/// The four cases of the paper's section 5 on small lattices: 1 and 1a of material 1 (20 and
/// 30 modules long, strain rates 1 and 10), 2 and 2a made similar with `ldem scale make`.
fn small_set(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("1.toml"), small_case("1", 20, 1.0)).unwrap();
    std::fs::write(dir.join("1a.toml"), small_case("1a", 30, 10.0)).unwrap();
    for (from, to) in [("1", "2"), ("1a", "2a")] {
        run_ok(&[
            "scale",
            "make",
            s(&dir.join(format!("{from}.toml"))),
            "--length",
            "0.25",
            "--time",
            "0.01",
            "--mass",
            "1",
            "--name",
            to,
            "--out",
            s(&dir.join(format!("{to}.toml"))),
        ]);
    }
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn groups_of_the_paper_cases() {
    let e = examples();
    let out = run_ok(&[
        "scale",
        "groups",
        s(&e.join("1.toml")),
        s(&e.join("2.toml")),
    ]);
    for needle in [
        "rho E^-1 d^2 epsdot^2",
        "Gf E^-1 d^-1",
        "Rf d^1/2",
        "Df epsdot^-1",
        "L d^-1",
        "Wy/d",
        "t_ramp epsdot",
        "mu = (1/Rf^2) / d",
        "d_c1 = 1/Rf^2 [m]",
        // d_c1: 1/25 and 1/100 m; epsdot_c1 = Rf^2 sqrt(E/rho): 25 sqrt(2e8), 100 sqrt(1.25e11)
        "4.000000e-2",
        "1.000000e-2",
        "3.535534e5",
        "3.535534e7",
    ] {
        assert!(out.contains(needle), "{needle:?} not in\n{out}");
    }
}

#[test]
fn the_printed_table_4_is_not_similar_and_e_restores_it() {
    let e = examples();
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(e.join("2.toml")).unwrap();
    let printed = text.replace("young_modulus = 8e15 ", "young_modulus = 17500");
    assert_ne!(printed, text);
    let p = dir.path().join("printed-2.toml");
    std::fs::write(&p, printed).unwrap();
    let out = run_ok(&["scale", "compare", s(&e.join("1.toml")), s(&p)]);
    assert!(out.contains("not similar: 2 of 9 groups differ"), "{out}");
    assert!(
        out.contains("E [material.young_modulus] = 1.75e4 -> 8.000000000e15"),
        "{out}"
    );
    // The corrected cases are similar, at both resolutions.
    for set in [e.clone(), e.join("reduced")] {
        for (a, b) in [("1", "2"), ("1a", "2a")] {
            let out = run_ok(&[
                "scale",
                "compare",
                s(&set.join(format!("{a}.toml"))),
                s(&set.join(format!("{b}.toml"))),
            ]);
            assert!(
                out.contains("similar (every group within 1e-9)")
                    && out.contains("lengths x 2.500000000e-1, times x 1.000000000e-2"),
                "{out}"
            );
        }
    }
}

#[test]
fn make_writes_an_exactly_similar_case() {
    let dir = tempfile::tempdir().unwrap();
    let src = examples().join("reduced/1.toml");
    let out = dir.path().join("m.toml");
    let args = [
        "scale",
        "make",
        s(&src),
        "--length",
        "3",
        "--time",
        "0.5",
        "--mass",
        "7",
        "--out",
        s(&out),
    ];
    run_ok(&args);
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("name = \"1-similar\""), "{text}");
    assert!(text.contains("modules = [100, 20, 20]"), "{text}");
    let cmp = run_ok(&["scale", "compare", s(&src), s(&out)]);
    assert!(cmp.contains("similar (every group within 1e-9)"), "{cmp}");
    // Not overwritten without --force; bad factors are refused.
    expect_error(&args, 74, &["exists; use --force"]);
    expect_error(
        &[
            "scale",
            "make",
            s(&src),
            "--length",
            "0",
            "--time",
            "1",
            "--mass",
            "1",
        ],
        2,
        &["--length 0"],
    );
}

/// The paper's section 5 on small lattices: the conditions hold, Table 5's ratios agree
/// (eq. 17), the dimensionless histories of the similar pairs agree to round-off before the
/// collapse, and after it differ no more than case 1 and case 1 with E x (1 + 1e-12).
#[test]
fn verify_small_cases() {
    let dir = tempfile::tempdir().unwrap();
    let cases = dir.path().join("cases");
    small_set(&cases);
    let out = dir.path().join("out");
    let stdout = run_ok(&[
        "scale",
        "verify",
        s(&cases),
        "--out",
        s(&out),
        "--threads",
        "1",
        "--quiet",
    ]);
    assert!(!stdout.contains("FAIL"), "{stdout}");
    for f in ["table5.csv", "table5.md", "exactness.csv"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    for r in ["1", "1a", "2", "2a", "1-perturbed"] {
        assert!(out.join(r).join("history.csv").is_file(), "run {r} missing");
    }
    let t5 = csv_rows(&out.join("table5.csv"));
    assert_eq!(t5.len(), 8, "{t5:?}");
    for row in &t5[1..] {
        let rel: f64 = row[8].parse().unwrap();
        // the responses at or before the peak agree to round-off
        if ["sigma_f", "sigma_r", "eps_r"].contains(&row[0].as_str()) {
            assert!(rel < 1e-8, "{row:?}");
        }
    }
    let ex = csv_rows(&out.join("exactness.csv"));
    let get = |a: &str, b: &str, col: usize| -> f64 {
        ex.iter()
            .find(|r| r[0] == a && r[1] == b)
            .unwrap_or_else(|| panic!("{a} vs {b} missing: {ex:?}"))[col]
            .parse()
            .unwrap()
    };
    let sens_after = get("1", "1-perturbed", 5);
    for (a, b) in [("1", "2"), ("1a", "2a")] {
        let before = get(a, b, 3);
        let after = get(a, b, 5);
        assert!(before < 1e-9, "{a} vs {b} before the collapse: {before:e}");
        assert!(
            after <= 5.0 * sens_after.max(1e-9),
            "{a} vs {b} after the collapse: {after:e}, sensitivity {sens_after:e}"
        );
        assert!(
            get(a, b, 7) > 3.0,
            "{a} vs {b}: too few rows before the peak"
        );
    }
    // Running again into the same folder is refused without --force.
    expect_error(
        &["scale", "verify", s(&cases), "--out", s(&out)],
        74,
        &["not empty"],
    );
}

#[test]
fn verify_names_the_failing_conditions() {
    let dir = tempfile::tempdir().unwrap();
    let cases = dir.path().join("cases");
    small_set(&cases);
    // 2a with another damping: material 2 differs within its pair (1) and 1a, 2a are no longer
    // similar (4).
    let p = cases.join("2a.toml");
    let text = std::fs::read_to_string(&p).unwrap();
    let changed = text.replace("damping = 1000.0", "damping = 1100.0");
    assert_ne!(text, changed, "{text}");
    std::fs::write(&p, changed).unwrap();
    let o = ldem()
        .args(["scale", "verify", s(&cases), "--out"])
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(65));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stdout.contains("FAIL (1)") && stdout.contains("FAIL (4)"),
        "{stdout}"
    );
    assert!(
        stdout.contains("ok   (2)") && stdout.contains("ok   (3)"),
        "{stdout}"
    );
    assert!(stdout.contains("Df epsdot^-1"), "{stdout}");
    assert!(
        stderr.contains("(1), (4)") && stderr.contains("--run-anyway"),
        "{stderr}"
    );
    assert!(!dir.path().join("out").exists(), "nothing runs");
}

/// Eq. 18: material 1 at sizes a and b, material 2 at a; --check runs material 2 at b and
/// finds the prediction exact to round-off where the responses come before the collapse.
#[test]
fn predict_and_check() {
    let dir = tempfile::tempdir().unwrap();
    let cases = dir.path().join("cases");
    small_set(&cases);
    let run = |c: &str| {
        let out = dir.path().join(format!("run-{c}"));
        run_ok(&[
            "run",
            s(&cases.join(format!("{c}.toml"))),
            "--out",
            s(&out),
            "--quiet",
            "--threads",
            "1",
        ]);
        out
    };
    let (r1, r1a, r2) = (run("1"), run("1a"), run("2"));
    let out = dir.path().join("predict");
    let stdout = run_ok(&[
        "scale",
        "predict",
        "--material1",
        s(&r1),
        s(&r1a),
        "--material2",
        s(&r2),
        "--check",
        "--out",
        s(&out),
        "--threads",
        "1",
        "--quiet",
    ]);
    assert!(stdout.contains("1a-material2"), "{stdout}");
    let rows = csv_rows(&out.join("prediction.csv"));
    let err = rows
        .iter()
        .find(|r| r[4] == "relative_error")
        .expect("an error row");
    // columns: size, case, d, strain_rate, kind, sigma_f, sigma_r, eps_max, eps_r, ...
    for (k, name) in [(5, "sigma_f"), (6, "sigma_r"), (8, "eps_r")] {
        let e: f64 = err[k].parse().unwrap();
        assert!(e < 1e-8, "{name}: {e:e}");
    }
    assert!(out.join("1a-material2/summary.json").is_file());
    // Material 2 at a must be similar to material 1 at a.
    expect_error(
        &[
            "scale",
            "predict",
            "--material1",
            s(&r1a),
            s(&r1),
            "--material2",
            s(&r2),
        ],
        65,
        &["not similar to material 1 at size a"],
    );
}

#[test]
fn errors_a_user_can_act_on() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.toml");
    expect_error(&["scale", "groups", s(&missing)], 74, &["nope.toml"]);
    expect_error(
        &["scale", "verify", s(dir.path())],
        74,
        &["missing", "1.toml", "2a.toml"],
    );
    expect_error(
        &[
            "scale",
            "predict",
            "--material1",
            s(dir.path()),
            s(dir.path()),
            "--material2",
            s(dir.path()),
        ],
        74,
        &["not a run directory"],
    );
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[material]\nyoung_modulus = -1\n").unwrap();
    expect_error(
        &["scale", "compare", s(&bad), s(&bad)],
        65,
        &["material.young_modulus"],
    );
}
