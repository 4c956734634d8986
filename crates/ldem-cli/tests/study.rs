//! The heterogeneity studies as a user runs them: `ldem mc`, `ldem size-effect`,
//! `ldem rate-effect`; their determinism, the statistical size effect and the error paths.
//!
//! Every case here is tiny (12 x 3 x 3 modules of 0.02 m, the paper's material 1), slow
//! (strain rate 0.2 1/s, peak after about 600 steps), damped (Df = 2000 1/s) and ramped, so
//! that the tension test is quasi-static.

mod common;
use common::{ldem, stderr_of};

use std::collections::HashMap;
use std::path::Path;

const CASE: &str = r#"
name = "tiny"
[geometry]
modules = [12, 3, 3]
module_size = 0.02
[material]
damping = 2000.0
[loading]
strain_rate = 0.2
ramp_time = 2e-4
[output]
samples = 100
[random]
seed = 7
[random.fracture_energy]
cv = 0.5
correlation_length = 0.12
generator = "spectral"
"#;

fn write_case(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("case.toml");
    std::fs::write(&p, CASE).unwrap();
    p
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A CSV file as rows of column -> value.
fn csv_rows(p: &Path) -> Vec<HashMap<String, String>> {
    let text = read(p);
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect()
}

fn f(row: &HashMap<String, String>, key: &str) -> f64 {
    row.get(key)
        .unwrap_or_else(|| panic!("column {key} missing"))
        .parse()
        .unwrap()
}

#[test]
fn mc_is_the_same_on_one_and_two_threads_and_another_seed_differs() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path());
    let run = |name: &str, threads: &str, seed: &str| {
        let out = dir.path().join(name);
        let o = ldem()
            .args([
                "mc",
                "-n",
                "3",
                "--quiet",
                "--threads",
                threads,
                "--seed",
                seed,
            ])
            .arg(&case)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr_of(&o));
        out
    };
    let a = run("a", "1", "7");
    let b = run("b", "2", "7");
    let c = run("c", "2", "8");
    for f in [
        "realizations.csv",
        "statistics.csv",
        "statistics.md",
        "mean_curve.csv",
        "mc_curves.svg",
        "case.toml",
    ] {
        assert_eq!(
            read(&a.join(f)),
            read(&b.join(f)),
            "{f} differs between 1 and 2 threads"
        );
    }
    assert!(a.join("mc_curves.png").is_file());
    // Each realization's run directory, without plots or VTK.
    for k in 0..3 {
        let d = a.join(format!("realizations/k{k:04}"));
        assert!(d.join("summary.json").is_file() && d.join("history.csv").is_file());
        assert!(!d.join("final.vtu").exists() && !d.join("stress_strain.png").exists());
    }
    assert_ne!(
        read(&a.join("realizations.csv")),
        read(&c.join("realizations.csv"))
    );
    // The rows: realizations in order, distinct seeds, one statistics row per response.
    let rows = csv_rows(&a.join("realizations.csv"));
    assert_eq!(rows.len(), 3);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r["k"], k.to_string());
    }
    assert_ne!(rows[0]["seed"], rows[1]["seed"]);
    let sigma: Vec<f64> = rows.iter().map(|r| f(r, "sigma_r")).collect();
    assert!(sigma[0] != sigma[1] && sigma[1] != sigma[2]);
    let stats = csv_rows(&a.join("statistics.csv"));
    let s = stats.iter().find(|r| r["response"] == "sigma_r").unwrap();
    let mean = sigma.iter().sum::<f64>() / 3.0;
    assert!((f(s, "mean") - mean).abs() <= 1e-12 * mean);
    // t(0.975, 2) = 4.302652729749464.
    assert!((f(s, "t975") - 4.302652729749464).abs() < 1e-9);
    let half = f(s, "t975") * f(s, "sd") / 3f64.sqrt();
    assert!((f(s, "ci95_low") - (mean - half)).abs() <= 1e-9 * mean);
    assert!(f(s, "q025") >= f(s, "min") && f(s, "q975") <= f(s, "max"));
    for key in [
        "sigma_f",
        "eps_r",
        "eps_max",
        "energy_elastic_max",
        "energy_kinetic_max",
        "energy_fracture_max",
        "energy_fracture_final",
        "broken_bars",
    ] {
        assert!(stats.iter().any(|r| r["response"] == key), "{key} missing");
    }
}

/// With no randomness every realization is the same: no spread at any size, and the ratio of
/// strengths between sizes is the lattice's deterministic one. With a random Gf field the mean
/// strength falls with size, beyond that deterministic ratio.
#[test]
fn the_size_effect_comes_from_the_random_field() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path());
    let study = |name: &str, n: &str, cv: &str| {
        let out = dir.path().join(name);
        let o = ldem()
            .args(["size-effect", "--sizes", "0.24,0.72", "-n", n, "--quiet"])
            .arg(&case)
            .args(["--set", &format!("random.fracture_energy.cv={cv}")])
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr_of(&o));
        for f in [
            "size_effect.csv",
            "size_effect.md",
            "size_effect.svg",
            "size_effect.png",
            "fits.csv",
            "realizations.csv",
        ] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
        csv_rows(&out.join("size_effect.csv"))
    };
    let det = study("cv0", "2", "0");
    assert_eq!(det.len(), 2);
    assert_eq!(
        (&det[0]["modules_x"], &det[1]["modules_x"]),
        (&"12".to_string(), &"36".to_string())
    );
    assert_eq!(det[1]["modules_y"], "9");
    for r in &det {
        assert_eq!(f(r, "sigma_r_sd"), 0.0, "CV = 0: the realizations differ");
        assert_eq!(f(r, "sigma_r_ci95_low"), f(r, "sigma_r_ci95_high"));
    }
    let det_ratio = f(&det[1], "strength_ratio");
    assert!(
        det_ratio.is_finite() && (det_ratio - 1.0).abs() < 0.15,
        "{det_ratio}"
    );

    // A Weibull CV of 1 with a correlation length of half the small specimen's length: the
    // small specimen holds about 2 correlation lengths, the large one 6. n = 30 (see the
    // report: at n = 12 the one-sided test fails for some seeds).
    let n = 30.0;
    let rnd = study("cv1", "30", "1.0");
    let (m1, m3) = (f(&rnd[0], "sigma_r_mean"), f(&rnd[1], "sigma_r_mean"));
    let (s1, s3) = (f(&rnd[0], "sigma_r_sd"), f(&rnd[1], "sigma_r_sd"));
    let se = ((s1 * s1 + s3 * s3) / n).sqrt();
    // One-sided comparison of the means at 5 %: t(0.95, 29) = 1.699 (the smaller of the
    // Welch degrees of freedom, conservative).
    assert!(
        m1 - m3 > 1.699 * se,
        "mean strength {m1:e} (D = 0.24 m) vs {m3:e} (D = 0.72 m), standard error of the difference {se:e}"
    );
    // Beyond the deterministic lattice effect.
    assert!(m3 / m1 < det_ratio, "{} vs {det_ratio}", m3 / m1);
    let md = read(&dir.path().join("cv1/size_effect.md"));
    assert!(md.contains("D0") && md.contains("1 / Rf²") && md.contains("correlation length"));
}

#[test]
fn rate_effect_writes_the_dynamic_increase_factor() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path());
    let out = dir.path().join("rate");
    let o = ldem()
        .args(["rate-effect", "--rates", "0.2,5", "-n", "1", "--quiet"])
        .arg(&case)
        .args(["--set", "random.fracture_energy.cv=0"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let rows = csv_rows(&out.join("rate_effect.csv"));
    assert_eq!(rows.len(), 2);
    assert_eq!(f(&rows[0], "dif"), 1.0);
    // Deterministic: 1.049 at the time of writing (a modest rate effect at 25 times the
    // rate, far below Df = 2000 1/s and Rf² sqrt(E/rho) = 3.5e5 1/s).
    assert!(f(&rows[1], "dif") > 1.01, "a faster test is stronger");
    for f in [
        "rate_effect.md",
        "rate_effect.svg",
        "rate_effect.png",
        "fits.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert!(read(&out.join("rate_effect.md")).contains("Rf² sqrt(E/ρ)"));
}

/// Least squares of `y` on `x` through the normal equations: the coefficients
/// `(X'X)^-1 X'y` and their covariance `s^2 (X'X)^-1`, `s^2 = SSR / (n - 2)`, as
/// `([intercept, slope], [[var a, cov], [cov, var b]])`.
fn normal_equations(x: &[f64], y: &[f64]) -> ([f64; 2], [[f64; 2]; 2]) {
    let n = x.len() as f64;
    let (sx, sxx) = (x.iter().sum::<f64>(), x.iter().map(|v| v * v).sum::<f64>());
    let sy = y.iter().sum::<f64>();
    let sxy = x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
    let det = n * sxx - sx * sx;
    let inv = [[sxx / det, -sx / det], [-sx / det, n / det]];
    let a = inv[0][0] * sy + inv[0][1] * sxy;
    let b = inv[1][0] * sy + inv[1][1] * sxy;
    let ssr: f64 = x.iter().zip(y).map(|(u, v)| (v - a - b * u).powi(2)).sum();
    let s2 = ssr / (n - 2.0);
    (
        [a, b],
        [
            [s2 * inv[0][0], s2 * inv[0][1]],
            [s2 * inv[1][0], s2 * inv[1][1]],
        ],
    )
}

/// The fits a size-effect study writes (fits.csv) are those of the per-realization values it
/// writes (realizations.csv), recomputed here another way: the power law over every
/// realization with lambda = D / D_1, Bazant's law through the means of the sizes with
/// f_t = E eps_p of the case's material and the delta method written with the gradient.
#[test]
fn size_effect_fits_are_those_of_its_realizations() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path());
    let out = dir.path().join("fits");
    let o = ldem()
        .args([
            "size-effect",
            "--sizes",
            "0.24,0.32,0.40",
            "-n",
            "3",
            "--quiet",
        ])
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let rows = csv_rows(&out.join("realizations.csv"));
    assert_eq!(rows.len(), 9);
    let fits = csv_rows(&out.join("fits.csv"));
    let fit = |kind: &str, response: &str, parameter: &str| -> (f64, Option<f64>) {
        let r = fits
            .iter()
            .find(|r| r["fit"] == kind && r["response"] == response && r["parameter"] == parameter)
            .unwrap_or_else(|| panic!("fits.csv: no {kind} {response} {parameter}"));
        (f(r, "value"), r["standard_error"].parse().ok())
    };
    // The CSV numbers are Rust's shortest round-trip forms, so the inputs here are the
    // study's own to the bit; the fits differ by the order of the sums only: relative 1e-9.
    let near = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() <= 1e-9 * b.abs(),
            "{what}: written {a:e}, recomputed {b:e}"
        )
    };
    let d1 = 0.24;
    let lx: Vec<f64> = rows.iter().map(|r| (f(r, "D") / d1).ln()).collect();
    for response in [
        "sigma_r",
        "eps_r",
        "energy_fracture_final",
        "energy_fracture_final_per_area",
    ] {
        let ly: Vec<f64> = rows.iter().map(|r| f(r, response).ln()).collect();
        let ([a, b], c) = normal_equations(&lx, &ly);
        near(
            fit("power_law", response, "Ya").0,
            a.exp(),
            &format!("{response} Ya"),
        );
        let (r, r_se) = fit("power_law", response, "r");
        near(r, b, &format!("{response} r"));
        near(r_se.unwrap(), c[1][1].sqrt(), &format!("{response} r se"));
    }
    // Bazant: the means of the three sizes, and f_t = E eps_p = E Rf sqrt(Gf / E) =
    // Rf sqrt(Gf E) of the paper's material 1 (E = 2e11 Pa, Gf = 100 N/m, Rf = 5, the
    // defaults the case keeps; docs/model.md §4).
    let ft = 5.0 * (100.0f64 * 2e11).sqrt();
    near(fit("bazant", "sigma_r", "ft").0, ft, "ft");
    let sizes = [0.24, 0.32, 0.40];
    let means: Vec<f64> = sizes
        .iter()
        .map(|&d| {
            let v: Vec<f64> = rows
                .iter()
                .filter(|r| f(r, "D") == d)
                .map(|r| f(r, "sigma_r"))
                .collect();
            assert_eq!(v.len(), 3, "D = {d}");
            v.iter().sum::<f64>() / 3.0
        })
        .collect();
    let y: Vec<f64> = means.iter().map(|m| (ft / m).powi(2)).collect();
    let ([a, b], c) = normal_equations(&sizes, &y);
    assert!(
        a > 0.0 && b > 0.0,
        "this study's strength falls with size: {a} {b}"
    );
    let (bb, bb_se) = fit("bazant", "sigma_r", "B");
    near(bb, 1.0 / a.sqrt(), "B");
    // d B / d a = -a^-1.5 / 2.
    near(bb_se.unwrap(), 0.5 * a.powf(-1.5) * c[0][0].sqrt(), "B se");
    let (d0, d0_se) = fit("bazant", "sigma_r", "D0");
    near(d0, a / b, "D0");
    // D0 = a / b: gradient (1 / b, -a / b^2).
    let g = [1.0 / b, -a / (b * b)];
    let var = g[0] * g[0] * c[0][0] + 2.0 * g[0] * g[1] * c[0][1] + g[1] * g[1] * c[1][1];
    near(d0_se.unwrap(), var.sqrt(), "D0 se");
    // size_effect.csv's means and 95 % intervals are those of the realizations too:
    // mean -+ t sd / sqrt(3), t = scipy.stats.t.ppf(0.975, 2) = 4.302652729749462 (scipy
    // 1.17.1), sd the sample standard deviation (divisor n - 1 = 2).
    let table = csv_rows(&out.join("size_effect.csv"));
    assert_eq!(table.len(), 3);
    for ((r, m), &d) in table.iter().zip(&means).zip(&sizes) {
        near(f(r, "D"), d, "D");
        near(f(r, "sigma_r_mean"), *m, "sigma_r_mean");
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| f(r, "D") == d)
            .map(|r| f(r, "sigma_r"))
            .collect();
        let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 2.0).sqrt();
        near(f(r, "sigma_r_sd"), sd, "sigma_r_sd");
        let half = 4.302_652_729_749_462 * sd / 3f64.sqrt();
        near(f(r, "sigma_r_ci95_low"), m - half, "sigma_r_ci95_low");
        near(f(r, "sigma_r_ci95_high"), m + half, "sigma_r_ci95_high");
    }
}

fn fails_with(args: &[&str], code: i32, needle: &str) {
    let o = ldem().args(args).output().unwrap();
    let err = stderr_of(&o);
    assert_eq!(o.status.code(), Some(code), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: `{needle}` not in: {err}");
}

#[test]
fn bad_field_parameters_are_invalid_cases() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path());
    let case = case.to_str().unwrap();
    let out = dir.path().join("o");
    let out = out.to_str().unwrap();
    fails_with(
        &[
            "mc",
            case,
            "-n",
            "2",
            "--out",
            out,
            "--set",
            "random.fracture_energy.cv=-0.1",
        ],
        65,
        "random.fracture_energy.cv = -0.1",
    );
    fails_with(
        &[
            "mc",
            case,
            "-n",
            "2",
            "--out",
            out,
            "--set",
            "random.fracture_energy.correlation_length=0",
        ],
        65,
        "correlation_length = 0: must be a positive length",
    );
    // Close to the largest stable module (0.0273 m), perturbed coordinates make bars with
    // kr < 1: refused (random.unstable_bars = "refuse" by default).
    fails_with(
        &[
            "mc",
            case,
            "-n",
            "2",
            "--out",
            out,
            "--force",
            "--set",
            "geometry.module_size=0.027",
            "--set",
            "random.coordinate_cv=0.1",
        ],
        65,
        "kr < 1",
    );
    fails_with(
        &[
            "size-effect",
            case,
            "--sizes",
            "0.24,0.72",
            "-n",
            "2",
            "--out",
            out,
            "--force",
            "--set",
            "random.young_modulus.cv=0.2",
        ],
        65,
        "missing field `correlation_length`",
    );
}

#[test]
fn bad_study_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path());
    let case = case.to_str().unwrap();
    let out = dir.path().join("o");
    let out = out.to_str().unwrap();
    fails_with(
        &["mc", case, "-n", "0", "--out", out],
        2,
        "at least one realization",
    );
    fails_with(
        &["mc", "/nonexistent/case.toml", "-n", "2", "--out", out],
        74,
        "/nonexistent/case.toml",
    );
    fails_with(&["mc", case, "--out", out], 2, "--realizations");
    fails_with(
        &[
            "size-effect",
            case,
            "--sizes",
            "0.24,0.3",
            "-n",
            "2",
            "--out",
            out,
        ],
        2,
        "multiples of 4 x 0.02 m = 0.08 m",
    );
    fails_with(
        &[
            "size-effect",
            case,
            "--sizes",
            "0.24",
            "-n",
            "2",
            "--out",
            out,
        ],
        2,
        "at least two",
    );
    fails_with(
        &[
            "rate-effect",
            case,
            "--rates",
            "1,-2",
            "-n",
            "2",
            "--out",
            out,
        ],
        2,
        "positive",
    );
    // A non-empty output directory needs --force.
    std::fs::create_dir_all(dir.path().join("full")).unwrap();
    std::fs::write(dir.path().join("full/x"), "x").unwrap();
    let full = dir.path().join("full");
    fails_with(
        &["mc", case, "-n", "1", "--out", full.to_str().unwrap()],
        74,
        "--force",
    );
}

/// `ldem mc` writes what the library's Monte Carlo study computes: the same seeds, stop
/// reasons and responses (to the bit: the CSV numbers are shortest round-trip forms), counts
/// as integers.
#[test]
fn mc_writes_the_library_study() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path());
    let out = dir.path().join("mc");
    let o = ldem()
        .args(["mc", "-n", "2", "--quiet", "--threads", "2"])
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let c = ldem_case::load_case(Some(&case), &[]).unwrap();
    let options = ldem_run::StudyOptions {
        threads: Some(1),
        ..Default::default()
    };
    let mc = ldem_run::monte_carlo(&c, 2, &options).unwrap();
    let rows = csv_rows(&out.join("realizations.csv"));
    assert_eq!(rows.len(), 2);
    for (row, d) in rows.iter().zip(mc.realizations()) {
        assert_eq!(row["seed"], d.seed.to_string());
        assert_eq!(row["stop_reason"], d.stop_reason.name());
        for r in ldem_run::study::RESPONSES {
            assert_eq!(f(row, r.key()), d.value(r), "{}", r.key());
        }
        assert_eq!(row["broken_bars"], d.responses.broken_bars.to_string());
    }
    let stats = csv_rows(&out.join("statistics.csv"));
    let s = stats.iter().find(|r| r["response"] == "sigma_r").unwrap();
    assert_eq!(f(s, "mean"), mc.stats(ldem_run::Response::SigmaR).mean);
}
