//! Specimens and tests from case files: shapes, notches, voxel files, the test kinds' columns
//! and summary keys, and the errors of bad specimen input.

mod common;
use common::{ldem, stderr_of};

use std::path::Path;

/// Writes an `.npy` file of `u1` values in C order (NumPy's version-1 format).
fn write_npy(path: &Path, shape: &[usize], data: &[u8], descr: &str) {
    let dims: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
    let shape_text = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header =
        format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_text}, }}");
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    std::fs::write(path, out).unwrap();
}

/// A concrete-like material with bars that soften far from the loading in these short runs.
const CONCRETE: &str = r#"
[material]
young_modulus = 30e9
density = 2400
poisson_ratio = 0.25
fracture_energy = 100
failure_factor = 1.732
damping = 100
"#;

fn run_case(dir: &Path, name: &str, text: &str, extra: &[&str]) -> std::process::Output {
    let case = dir.join(format!("{name}.toml"));
    std::fs::write(&case, text).unwrap();
    ldem()
        .args(["run", "--quiet", "--out"])
        .arg(dir.join(name))
        .arg(&case)
        .args(extra)
        .output()
        .unwrap()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn header(dir: &Path) -> Vec<String> {
    let h = std::fs::read_to_string(dir.join("history.csv")).unwrap();
    h.lines()
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect()
}

#[test]
fn a_full_box_from_a_voxel_file_gives_the_box_s_bytes() {
    // The general (mask) path with every module present is the box: same history.csv and
    // final.vtu, byte for byte.
    let dir = tempfile::tempdir().unwrap();
    let npy = dir.path().join("full.npy");
    write_npy(&npy, &[20, 4, 4], &[1u8; 20 * 4 * 4], "|u1");
    let common = ["--set", "output.plots=false", "--set", "output.samples=40"];
    let a = run_case(
        dir.path(),
        "box",
        "[geometry]\nmodules = [20, 4, 4]\n",
        &common,
    );
    assert!(a.status.success(), "{}", stderr_of(&a));
    let b = run_case(
        dir.path(),
        "voxels",
        "[geometry]\nshape = \"voxels\"\nvoxels = \"full.npy\"\n",
        &common,
    );
    assert!(b.status.success(), "{}", stderr_of(&b));
    for f in ["history.csv", "final.vtu"] {
        let x = std::fs::read(dir.path().join("box").join(f)).unwrap();
        let y = std::fs::read(dir.path().join("voxels").join(f)).unwrap();
        assert!(x == y, "{f} differs");
    }
    // The run's case.toml holds the voxel file's absolute path and its module counts.
    let case = std::fs::read_to_string(dir.path().join("voxels/case.toml")).unwrap();
    assert!(
        case.contains(&npy.canonicalize().unwrap().display().to_string()),
        "{case}"
    );
    assert!(case.contains("modules = [\n    20,") || case.contains("modules = [20, 4, 4]"));
}

#[test]
fn three_point_bending_writes_its_columns_and_responses() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        "name = \"beam\"\n[geometry]\nmodules = [21, 2, 6]\nmodule_size = 0.01\n[[geometry.notch]]\ndepth = 0.02\n{CONCRETE}\n[loading]\nstrain_rate = 0.05\nramp_time = 1e-3\n[test]\nkind = \"three-point-bending\"\n[run]\nfailure_fraction = 0.5\n"
    );
    let o = run_case(dir.path(), "beam", &text, &["--set", "output.samples=30"]);
    assert!(o.status.success(), "{}", stderr_of(&o));
    let run = dir.path().join("beam");
    let h = header(&run);
    for c in [
        "load",
        "displacement",
        "cmod",
        "reaction_load_z",
        "reaction_support_pinned_x",
        "reaction_support_pinned_z",
        "reaction_support_roller_z",
    ] {
        assert!(h.contains(&c.to_string()), "column {c} missing in {h:?}");
    }
    let s = summary(&run);
    assert_eq!(s["test"], "three-point-bending");
    for k in [
        "peak_load",
        "displacement_at_peak",
        "sigma_n",
        "kinetic_ratio_at_peak",
    ] {
        assert!(s[k].as_f64().is_some(), "{k} missing");
    }
    // sigma_n = 3 P S / (2 b D^2) with S = 2.5 D = 0.15 m, b = 0.02 m, D = 0.06 m: the ratio
    // of the summary's two values, to round-off (1e-12).
    let (p, sn) = (
        s["peak_load"].as_f64().unwrap(),
        s["sigma_n"].as_f64().unwrap(),
    );
    let expected = 3.0 * p * 0.15 / (2.0 * 0.02 * 0.06 * 0.06);
    assert!(
        p > 0.0 && ((sn - expected) / expected).abs() < 1e-12,
        "{sn} vs {expected}"
    );
    // The supports carry the load: the load equals minus the sum of the support reactions
    // along z plus the inertia of the beam, which is small in this slow loading (the peak
    // load is reached after some 30 wave transits of the beam): within 2 % at the peak.
    let text = std::fs::read_to_string(run.join("history.csv")).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let k = h.iter().position(|c| c == "load").unwrap();
    let last = rows
        .iter()
        .max_by(|a, b| a[k].total_cmp(&b[k]))
        .unwrap()
        .clone();
    let col = |name: &str| last[h.iter().position(|c| c == name).unwrap()];
    let supports = col("reaction_support_pinned_z") + col("reaction_support_roller_z");
    assert!(
        (col("load") + supports).abs() < 0.02 * col("load"),
        "load {} against supports {supports}",
        col("load")
    );
    for f in ["load_displacement.png", "load_cmod.png", "final.png"] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
}

#[test]
fn compression_brazilian_and_custom_run() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "cube",
            "[geometry]\nmodules = [6, 6, 6]\nmodule_size = 0.01\n[test]\nkind = \"compression\"\nplaten = \"fixed\"\n",
            vec!["lateral_expansion", "reaction_near_x", "reaction_far_y"],
        ),
        (
            "disc",
            "[geometry]\nshape = \"cylinder\"\naxis = \"y\"\nmodules = [16, 3, 16]\nmodule_size = 0.005\n[test]\nkind = \"brazilian\"\nstrip_width = 0.015\n",
            vec!["reaction_top_z", "reaction_bottom_z"],
        ),
        (
            "custom",
            "[geometry]\nmodules = [10, 3, 3]\nmodule_size = 0.01\n[test]\nkind = \"custom\"\nload_set = \"pull\"\n[[test.node_set]]\nname = \"base\"\nface = \"-x\"\nvelocity = { x = 0.0, y = 0.0, z = 0.0 }\n[[test.node_set]]\nname = \"pull\"\nface = \"+x\"\nvelocity = { x = 0.01 }\n",
            vec!["reaction_base_x", "reaction_base_y", "reaction_pull_x"],
        ),
    ];
    for (name, geometry, columns) in cases {
        let text = format!("name = \"{name}\"\n{geometry}{CONCRETE}\n[run]\nend_time = 2e-4\n");
        let o = run_case(
            dir.path(),
            name,
            &text,
            &["--set", "output.samples=20", "--set", "output.plots=false"],
        );
        assert!(o.status.success(), "{name}: {}", stderr_of(&o));
        let h = header(&dir.path().join(name));
        for c in columns {
            assert!(h.contains(&c.to_string()), "{name}: {c} missing in {h:?}");
        }
        let s = summary(&dir.path().join(name));
        // Loading has begun: a positive load against the prescribed motion.
        assert!(s["peak_load"].as_f64().unwrap() > 0.0, "{name}: {s}");
    }
}

#[test]
fn shaped_bodies_report_their_modules_and_mass() {
    // A cylinder of diameter 12 modules: ldem check counts its modules and its mass is
    // rho x modules x L^3.
    let o = ldem()
        .args([
            "check",
            "--set",
            "geometry.shape=cylinder",
            "--set",
            "geometry.modules=[10,12,12]",
            "--set",
            "geometry.module_size=0.01",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    let shape = text.lines().find(|l| l.starts_with("shape:")).unwrap();
    // 12 modules across: the module centres within a radius of 6 modules of the axis, 112
    // per slice (counted: (i + 0.5)^2 + (j + 0.5)^2 <= 36 over i, j in -6..6), 10 slices.
    assert!(shape.contains("1120 of 1440 modules"), "{shape}");
    let mass = text.lines().find(|l| l.starts_with("total mass")).unwrap();
    // rho = 1000, L^3 = 1e-6: 1.12 kg.
    assert!(
        mass.contains("1.120000e0 kg (rho * volume = 1.120000e0 kg)"),
        "{mass}"
    );
}

fn refused(args: &[&str], key: &str) {
    let o = ldem().arg("check").args(args).output().unwrap();
    let e = stderr_of(&o);
    assert_eq!(o.status.code(), Some(65), "{args:?}: {e}");
    assert!(
        e.contains(key),
        "{args:?}: the message does not name {key}: {e}"
    );
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn bad_specimens_are_refused_with_the_key() {
    let beam = [
        "--set",
        "test.kind=three-point-bending",
        "--set",
        "geometry.modules=[21,2,6]",
        "--set",
        "geometry.module_size=0.01",
    ];
    let with = |extra: &[&'static str]| -> Vec<&'static str> {
        let mut v = beam.to_vec();
        v.extend_from_slice(extra);
        v
    };
    // A notch deeper than the beam.
    refused(
        &with(&["--set", "geometry.notch=[{depth = 0.07}]"]),
        "geometry.notch[0].depth",
    );
    // A span longer than the beam.
    refused(&with(&["--set", "test.span=0.5"]), "test.span");
    // A load width of zero.
    refused(&with(&["--set", "test.load_width=0"]), "test.load_width");
    // A disc too small for its strips, and a Brazilian test on a box.
    let disc = [
        "--set",
        "test.kind=brazilian",
        "--set",
        "geometry.shape=cylinder",
        "--set",
        "geometry.axis=y",
        "--set",
        "geometry.modules=[20,2,20]",
        "--set",
        "geometry.module_size=0.01",
    ];
    // A disc of 20 modules is flat over 6 modules at its top and bottom (the module centres
    // of its top row within the radius: |x - xc| <= sqrt(10^2 - 9.5^2) = 3.1 modules).
    let mut d = disc.to_vec();
    d.extend_from_slice(&["--set", "test.strip_width=0.11"]);
    refused(&d, "test.strip_width");
    let mut d = disc.to_vec();
    d.extend_from_slice(&["--set", "test.strip_width=0.08"]);
    refused(&d, "test.strip_width");
    let mut d = disc.to_vec();
    d.extend_from_slice(&["--set", "test.strip_width=0.06"]);
    let o = ldem().arg("check").args(&d).output().unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    refused(&["--set", "test.kind=brazilian"], "geometry.shape");
    // A shape with no module left.
    refused(
        &[
            "--set",
            "geometry.shape=cylinder",
            "--set",
            "geometry.diameter=0.001",
        ],
        "no module is left",
    );
    // A dog-bone whose neck is wider than its ends.
    refused(
        &[
            "--set",
            "geometry.shape=dog-bone",
            "--set",
            "geometry.neck_width=1.0",
        ],
        "geometry.neck_width",
    );
    // Node sets on a built-in test; a custom test without a load set.
    refused(
        &["--set", "test.node_set=[{name = \"a\", face = \"-x\"}]"],
        "test.node_set",
    );
    refused(
        &[
            "--set",
            "test.kind=custom",
            "--set",
            "test.node_set=[{name = \"a\", face = \"-x\", velocity = { x = 1.0 }}]",
        ],
        "test.load_set",
    );
}

#[test]
fn bad_voxel_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let check = |file: &str| {
        let case = dir.path().join("v.toml");
        std::fs::write(
            &case,
            format!("[geometry]\nshape = \"voxels\"\nvoxels = \"{file}\"\n"),
        )
        .unwrap();
        let o = ldem().arg("check").arg(&case).output().unwrap();
        (o.status.code(), stderr_of(&o))
    };
    write_npy(&dir.path().join("f8.npy"), &[2, 2, 2], &[0u8; 64], "<f8");
    let (code, e) = check("f8.npy");
    assert_eq!(code, Some(65), "{e}");
    assert!(e.contains("uint8 or bool"), "{e}");
    write_npy(&dir.path().join("2d.npy"), &[4, 4], &[1u8; 16], "|u1");
    let (code, e) = check("2d.npy");
    assert_eq!(code, Some(65), "{e}");
    assert!(e.contains("3-D"), "{e}");
    // A header that claims more modules than this machine's memory holds (2 x 10^9 modules,
    // some 28 x 10^9 bars): refused from the header, before any data are read.
    write_npy(
        &dir.path().join("huge.npy"),
        &[2000, 1000, 1000],
        &[],
        "|u1",
    );
    let (code, e) = check("huge.npy");
    assert_eq!(code, Some(65), "{e}");
    assert!(e.contains("geometry.modules"), "{e}");
    write_npy(&dir.path().join("empty.npy"), &[3, 3, 3], &[0u8; 27], "|u1");
    let (code, e) = check("empty.npy");
    assert_eq!(code, Some(65), "{e}");
    assert!(e.contains("no module is left"), "{e}");
    let (code, e) = check("missing.npy");
    assert_eq!(code, Some(65), "{e}");
    assert!(e.contains("geometry.voxels"), "{e}");
}

const NOTCHED_BEAM: &str = r#"
name = "nb"
[geometry]
modules = [21, 2, 6]
module_size = 0.01
[[geometry.notch]]
depth = 0.02
[material]
young_modulus = 30e9
density = 2400
fracture_energy = 100
failure_factor = 1.732
damping = 100
[loading]
strain_rate = 0.2
ramp_time = 2e-4
[test]
kind = "three-point-bending"
span = 0.15
[run]
failure_fraction = 0.3
[output]
plots = false
vtk = false
"#;

#[test]
fn a_size_effect_study_scales_every_length_of_a_notched_beam() {
    // D is the beam's depth; the span (given) and the notch depth scale with it, the module
    // size does not.
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("nb.toml");
    std::fs::write(&case, NOTCHED_BEAM).unwrap();
    let out = dir.path().join("se");
    let o = ldem()
        .args([
            "size-effect",
            "--quiet",
            "--sizes",
            "0.06,0.12",
            "-n",
            "1",
            "--out",
        ])
        .arg(&out)
        .arg(&case)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let table = std::fs::read_to_string(out.join("size_effect.csv")).unwrap();
    let d: Vec<&str> = table
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(d, vec!["6e-2", "1.2e-1"]);
    let big = std::fs::read_to_string(out.join("size_D0.12m/k0000/case.toml")).unwrap();
    let parsed: toml::Table = toml::from_str(&big).unwrap();
    let g = &parsed["geometry"];
    assert_eq!(
        g["modules"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_integer().unwrap())
            .collect::<Vec<_>>(),
        vec![42, 4, 12]
    );
    assert_eq!(g["module_size"].as_float(), Some(0.01));
    assert_eq!(g["notch"][0]["depth"].as_float(), Some(0.04));
    assert_eq!(parsed["test"]["span"].as_float(), Some(0.3));
    // The larger beam's summary names its D.
    let s = summary(&out.join("size_D0.12m/k0000"));
    assert_eq!(s["characteristic_size"].as_f64(), Some(0.12));
    assert_eq!(s["test"], "three-point-bending");
}

#[test]
fn the_scale_law_carries_the_specimen_s_lengths() {
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("nb.toml");
    std::fs::write(&case, NOTCHED_BEAM).unwrap();
    let o = ldem()
        .args(["scale", "groups"])
        .arg(&case)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    // d = 21 x 0.01 m: notch depth 0.02 / 0.21 and span 0.15 / 0.21.
    for (group, value) in [("notch1_depth/d", 0.02 / 0.21), ("span/d", 0.15 / 0.21)] {
        let line = text
            .lines()
            .find(|l| l.starts_with(group))
            .unwrap_or_else(|| panic!("{group} missing: {text}"));
        let v: f64 = line.split_whitespace().last().unwrap().parse().unwrap();
        assert!((v - value).abs() < 1e-6 * value, "{line}");
    }
    // The similar case at twice the lengths has twice the notch and the span, and is similar.
    let twice = dir.path().join("twice.toml");
    let o = ldem()
        .args([
            "scale", "make", "--length", "2", "--time", "2", "--mass", "8", "--out",
        ])
        .arg(&twice)
        .arg(&case)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let parsed: toml::Table = toml::from_str(&std::fs::read_to_string(&twice).unwrap()).unwrap();
    assert_eq!(
        parsed["geometry"]["notch"][0]["depth"].as_float(),
        Some(0.04)
    );
    assert_eq!(parsed["test"]["span"].as_float(), Some(0.3));
    let o = ldem()
        .args(["scale", "compare"])
        .arg(&case)
        .arg(&twice)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && text.contains("similar (every group within"),
        "{text}"
    );
    // A deeper notch breaks similarity in that group alone.
    let deeper = std::fs::read_to_string(&twice)
        .unwrap()
        .replace("depth = 0.04", "depth = 0.05");
    std::fs::write(&twice, deeper).unwrap();
    let o = ldem()
        .args(["scale", "compare"])
        .arg(&case)
        .arg(&twice)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("not similar: 1 of") && text.contains("notch1_depth/d"),
        "{text}"
    );
}

#[test]
fn a_run_stops_at_an_end_displacement() {
    // A beam stopped at a deflection of 2e-5 m: the run ends by its end strain (the
    // deflection over the gauge length S^2 / (6 D)), and the last row's displacement is the one
    // asked for to within one step's advance (the load point moves 2.6e-3 m/s x 5.4e-7 s).
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("nb.toml");
    std::fs::write(&case, NOTCHED_BEAM).unwrap();
    let out = dir.path().join("run");
    let o = ldem()
        .args([
            "run",
            "--quiet",
            "--set",
            "run.end_displacement=2e-5",
            "--out",
        ])
        .arg(&out)
        .arg(&case)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let s = summary(&out);
    assert_eq!(s["stop_reason"], "end-strain", "{s}");
    let h = header(&out);
    let k = h.iter().position(|c| c == "displacement").unwrap();
    let text = std::fs::read_to_string(out.join("history.csv")).unwrap();
    let last: f64 = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .nth(k)
        .unwrap()
        .parse()
        .unwrap();
    let dt = s["dt"].as_f64().unwrap();
    // v = strain_rate S^2 / (6 D) = 0.2 x 0.15^2 / 0.36.
    let v = 0.2 * 0.15 * 0.15 / 0.36;
    assert!(
        last >= 2e-5 * (1.0 - 1e-9) && last <= 2e-5 + v * dt * 1.0001,
        "{last}"
    );
}

#[test]
fn every_example_case_is_valid() {
    // Every case file of the gallery and examples/ is checked as a user would (`ldem check
    // FILE`), the voxel file of the L-shaped panel read relative to its case file. (The
    // paper's cases, at its resolution of up to 44 M bars, are checked by the scale tests.)
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    let mut cases = Vec::new();
    for dir in [root.clone(), root.join("gallery")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                cases.push(p);
            }
        }
    }
    cases.sort();
    assert!(cases.len() >= 8, "{cases:?}");
    for case in &cases {
        let o = ldem().arg("check").arg(case).output().unwrap();
        assert!(o.status.success(), "{}: {}", case.display(), stderr_of(&o));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("test: "), "{}: {text}", case.display());
    }
}

#[test]
fn bilinear_softening_from_the_case_file() {
    // The same kr per family (the linear law's: the energy is the same), the knee reported,
    // and a beam run through failure keeps its energy balance (under 0.5 %).
    let check = |extra: &[&str]| {
        let o = ldem()
            .args(["check", "--set", "geometry.modules=[20,4,4]"])
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr_of(&o));
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let kr = |text: &str| -> Vec<String> {
        text.lines()
            .filter(|l| l.contains("kr ="))
            .map(str::to_string)
            .collect()
    };
    let linear = check(&[]);
    let bilinear = check(&["--set", "material.softening=bilinear"]);
    assert_eq!(kr(&linear), kr(&bilinear));
    assert!(
        bilinear.contains("softening: bilinear, knee at 0.3333"),
        "{bilinear}"
    );
    assert!(!linear.contains("softening: bilinear"));
    let o = ldem()
        .args([
            "check",
            "--set",
            "material.softening=bilinear",
            "--set",
            "material.knee_force=1.5",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(65));
    assert!(stderr_of(&o).contains("material.knee_force"));
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("nb.toml");
    std::fs::write(&case, NOTCHED_BEAM).unwrap();
    let out = dir.path().join("run");
    let o = ldem()
        .args([
            "run",
            "--quiet",
            "--set",
            "material.softening=bilinear",
            "--out",
        ])
        .arg(&out)
        .arg(&case)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let s = summary(&out);
    assert_eq!(s["stop_reason"], "specimen-failed");
    assert!(s["energy_residual_max"].as_f64().unwrap() < 5e-3, "{s}");
    assert!(s["broken_bars"].as_u64().unwrap() > 0);
}

/// The concrete of the gallery (E 33.6 GPa, Gf 141 N/m) on a small tension prism of 5 mm
/// modules, as `--set` arguments.
const CALIBRATED: [&str; 12] = [
    "--set",
    "material.young_modulus=33.6e9",
    "--set",
    "material.density=2400",
    "--set",
    "material.fracture_energy=141",
    "--set",
    "geometry.modules=[8,2,2]",
    "--set",
    "geometry.module_size=0.005",
    "--set",
    "material.damping=200",
];

#[test]
fn a_tensile_strength_calibrates_the_failure_factor() {
    // ft = 2.9 MPa: `ldem check` reports the calibration (E eps_p / ft = 0.525 at 5 mm, from
    // docs/calibration.md) and warns that the failure factor given is not used; the run's
    // case.toml holds the calibrated failure factor and checks to the same eps_p without the
    // warning.
    let dir = tempfile::tempdir().unwrap();
    let mut args = CALIBRATED.to_vec();
    args.extend(["--set", "material.tensile_strength=2.9e6"]);
    let o = ldem()
        .arg("check")
        .args(&args)
        .args(["--set", "material.failure_factor=1.332"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert_eq!(o.status.code(), Some(0), "{}", stderr_of(&o));
    assert!(
        out.contains("material.failure_factor = 1.332 is not used"),
        "{out}"
    );
    let line = out
        .lines()
        .find(|l| l.starts_with("calibrated to material.tensile_strength = 2.900000e6 Pa"))
        .unwrap_or_else(|| panic!("{out}"));
    let ratio: f64 = line
        .split("E eps_p / ft = ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .unwrap();
    assert!((ratio - 0.525).abs() < 0.005, "{line}");
    let eps_line = |text: &str| {
        text.lines()
            .find(|l| l.starts_with("eps_p: "))
            .map(str::to_string)
            .unwrap()
    };
    let run = dir.path().join("run");
    let o = ldem()
        .args(["run", "--quiet", "--out"])
        .arg(&run)
        .args(&args)
        .args(["--set", "run.end_strain=2e-5"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr_of(&o));
    let written = std::fs::read_to_string(run.join("case.toml")).unwrap();
    assert!(
        written.contains("tensile_strength = 2900000.0"),
        "{written}"
    );
    let o = ldem()
        .arg("check")
        .arg(run.join("case.toml"))
        .output()
        .unwrap();
    let again = String::from_utf8_lossy(&o.stdout).to_string();
    assert_eq!(o.status.code(), Some(0), "{}", stderr_of(&o));
    assert_eq!(eps_line(&again), eps_line(&out));
    assert!(!again.contains("is not used"), "{again}");
}

#[test]
fn bad_tensile_strengths_are_refused_with_the_key() {
    for bad in ["0", "-1", "nan", "inf", "3.36e9"] {
        let mut args = CALIBRATED.to_vec();
        let set = format!("material.tensile_strength={bad}");
        args.extend(["--set", &set]);
        refused(&args, "material.tensile_strength");
    }
    // A 0.5 m module: kr of the normal bars at eps_p = ft / E is 0.77 (77 at 5 mm), so no
    // stable eps_p gives 2.9 MPa; the message names the key and a module size that works.
    let mut args = CALIBRATED.to_vec();
    args.extend([
        "--set",
        "geometry.module_size=0.5",
        "--set",
        "material.tensile_strength=2.9e6",
    ]);
    refused(&args, "material.tensile_strength");
    refused(&args, "Use a module size below about");
}

#[test]
fn random_fields_and_perturbed_coordinates_work_on_a_shaped_body() {
    // A Brazilian disc with a Weibull field of Gf and perturbed coordinates: it runs, its
    // history is the same bytes on 1 and 2 threads, and another seed gives another history.
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("disc.toml");
    std::fs::write(
        &case,
        format!(
            "[geometry]\nshape = \"cylinder\"\naxis = \"y\"\nmodules = [16, 2, 16]\nmodule_size = 0.005\n{CONCRETE}\n[test]\nkind = \"brazilian\"\nstrip_width = 0.01\n[random]\nfracture_energy = {{ cv = 0.3, correlation_length = 0.02 }}\ncoordinate_cv = 0.02\n[run]\nend_time = 2e-4\n[output]\nplots = false\nvtk = false\n"
        ),
    )
    .unwrap();
    let run = |seed: &str, threads: &str, name: &str| {
        let out = dir.path().join(name);
        let o = ldem()
            .args([
                "run",
                "--quiet",
                "--seed",
                seed,
                "--threads",
                threads,
                "--out",
            ])
            .arg(&out)
            .arg(&case)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr_of(&o));
        std::fs::read(out.join("history.csv")).unwrap()
    };
    let a = run("11", "1", "a");
    assert!(a == run("11", "2", "b"), "1 and 2 threads differ");
    assert!(
        a != run("12", "2", "c"),
        "another seed gave the same history"
    );
}

#[test]
fn four_point_bending_loads_two_lines_and_reports_its_nominal_strength() {
    // A beam of 22 x 2 x 6 modules of 0.01 m: default span 3 D = 0.18 m, load span S / 3 =
    // 0.06 m, both on corner planes (mid-span x = 0.11 m). sigma_n = 3 P (S - S_l) / (2 b D^2)
    // = P S / (b D^2) for third-point loading, checked on the summary's values to 1e-12.
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        "name = \"fpb\"\n[geometry]\nmodules = [22, 2, 6]\nmodule_size = 0.01\n{CONCRETE}\n[loading]\nstrain_rate = 0.05\nramp_time = 1e-3\n[test]\nkind = \"four-point-bending\"\n[run]\nfailure_fraction = 0.5\n[output]\nplots = false\n"
    );
    let o = run_case(dir.path(), "fpb", &text, &["--set", "output.samples=40"]);
    assert!(o.status.success(), "{}", stderr_of(&o));
    let run = dir.path().join("fpb");
    let s = summary(&run);
    assert_eq!(s["test"], "four-point-bending");
    let (p, sn) = (
        s["peak_load"].as_f64().unwrap(),
        s["sigma_n"].as_f64().unwrap(),
    );
    let expected = p * 0.18 / (0.02 * 0.06 * 0.06);
    assert!(
        p > 0.0 && ((sn - expected) / expected).abs() < 1e-12,
        "{sn} vs {expected}"
    );
    // The load lines: ldem check counts the load set's nodes: two lines of 3 nodes across the
    // width (y = 0, 0.01, 0.02) at x = 0.08 and 0.14 m.
    let case = dir.path().join("fpb.toml");
    let o = ldem().arg("check").arg(&case).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    let load = text
        .lines()
        .find(|l| l.contains("node set load "))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(load.contains(" 6 nodes"), "{load}");
    // Equilibrium at the peak: the load against the support reactions, within 2 %.
    let h = header(&run);
    let csv = std::fs::read_to_string(run.join("history.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let peak = rows
        .iter()
        .max_by(|a, b| a[col("load")].total_cmp(&b[col("load")]))
        .unwrap();
    let supports = peak[col("reaction_support_pinned_z")] + peak[col("reaction_support_roller_z")];
    assert!(
        (peak[col("load")] + supports).abs() < 0.02 * peak[col("load")],
        "{} vs {supports}",
        peak[col("load")]
    );
}
