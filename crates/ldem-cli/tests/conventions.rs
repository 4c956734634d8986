//! What users expect of a command-line tool: completions, a manual page, short flags, the
//! version with its commit, exit codes in every help, and an export of the final state.

mod common;
use assert_cmd::Command;
use common::ldem;

use std::path::Path;

fn stdout(args: &[&str]) -> String {
    let out = ldem().args(args).output().unwrap();
    assert!(out.status.success(), "ldem {args:?}: {out:?}");
    String::from_utf8(out.stdout).unwrap()
}

/// Every subcommand of `ldem --help` (the lines of its Commands list).
fn subcommands() -> Vec<String> {
    let help = stdout(&["--help"]);
    let list = help.split("Commands:").nth(1).unwrap();
    let list = list.split("\n\n").next().unwrap();
    let names: Vec<String> = list
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|n| n != "help")
        .collect();
    for n in [
        "run",
        "check",
        "export",
        "completions",
        "man",
        "size-effect",
    ] {
        assert!(names.iter().any(|x| x == n), "{n} not in {names:?}");
    }
    names
}

#[test]
fn completions_cover_every_subcommand() {
    let names = subcommands();
    let bash = stdout(&["completions", "bash"]);
    assert!(bash.contains("complete -F _ldem"), "{}", &bash[..200]);
    for n in &names {
        assert!(bash.contains(n.as_str()), "bash completion lacks {n}");
    }
    // Every flag of `ldem run`, short and long.
    for f in [
        "--out",
        "-o",
        "--threads",
        "-j",
        "--quiet",
        "-q",
        "--force",
        "-f",
    ] {
        assert!(bash.contains(f), "bash completion lacks {f}");
    }
    for shell in ["zsh", "fish", "elvish", "powershell"] {
        let s = stdout(&["completions", shell]);
        assert!(s.contains("size-effect") && s.contains("export"), "{shell}");
    }
    let bad = ldem().args(["completions", "tcsh"]).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

/// The keys of the default case: every key of the case it writes out with every default filled
/// in (`ldem run` copies it into case.toml), and those its comments show (`# key = value`).
fn default_case_keys(case_toml: &str) -> Vec<String> {
    let mut keys = Vec::new();
    let mut section = String::new();
    for text in [case_toml, ldem_case::DEFAULT_CASE] {
        for line in text.lines() {
            let l = line.trim_start_matches('#').trim();
            if let Some(s) = l.strip_prefix("[[").or_else(|| l.strip_prefix('[')) {
                section = s.split(']').next().unwrap().to_string();
            } else if let Some((k, _)) = l.split_once(" = ")
                && !k.is_empty()
                && k.chars().all(|c| c.is_ascii_lowercase() || c == '_')
            {
                keys.push(if section.is_empty() {
                    k.to_string()
                } else {
                    format!("{section}.{k}")
                });
            }
        }
        section.clear();
    }
    keys.sort();
    keys.dedup();
    keys
}

#[test]
fn man_page_covers_every_subcommand_and_every_case_key() {
    let page = stdout(&["man"]);
    assert!(page.contains(".TH ldem 1"), "{}", &page[..300]);
    let plain = page.replace("\\-", "-");
    for n in subcommands() {
        assert!(plain.contains(&format!("ldem-{n}")), "man page lacks {n}");
    }
    for s in ["CASE FILE", "EXIT STATUS", "SUBCOMMANDS"] {
        assert!(page.contains(s), "man page lacks {s}");
    }
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("r");
    ldem()
        .args(["run", "-q", "-o"])
        .arg(&run)
        .args([
            "--set",
            "geometry.modules=[4,2,2]",
            "--set",
            "output.plots=false",
        ])
        .assert()
        .success();
    let keys = default_case_keys(&std::fs::read_to_string(run.join("case.toml")).unwrap());
    assert!(keys.len() > 35, "{keys:?}");
    for k in [
        "run.end_time",
        "geometry.notch.depth",
        "random.unstable_bars",
        "test.platen",
    ] {
        assert!(keys.iter().any(|x| x == k), "{k} not in {keys:?}");
    }
    let case_section = plain.split(".SH \"CASE FILE\"").nth(1).unwrap();
    let case_section = case_section.split(".SH \"EXIT STATUS\"").next().unwrap();
    let headings: Vec<&str> = case_section
        .split(".TP\n")
        .skip(1)
        .map(|t| t.lines().next().unwrap())
        .collect();
    for k in &keys {
        // `\fBa.b, a.c\fR`, or an array of tables: `\fB[[geometry.notch]] normal, depth\fR`.
        let (table, last) = k.rsplit_once('.').unwrap_or(("", k));
        let found = headings.iter().any(|h| {
            let keys = h.trim_start_matches("\\fB").split("\\fR").next().unwrap();
            keys.split(", ").any(|x| x == k)
                || (keys.starts_with(&format!("[[{table}]]"))
                    && keys.split([' ', ',']).any(|x| x == last))
        });
        assert!(
            found,
            "{k} has no entry in the man page's CASE FILE section"
        );
    }
    // Pages per subcommand with --out.
    let out = dir.path().join("man");
    ldem().args(["man", "-o"]).arg(&out).assert().success();
    for n in [
        "ldem.1",
        "ldem-run.1",
        "ldem-export.1",
        "ldem-scale-groups.1",
    ] {
        let text = std::fs::read_to_string(out.join(n)).unwrap();
        assert!(text.starts_with(".ie") || text.starts_with(".TH"), "{n}");
    }
    assert_eq!(std::fs::read_to_string(out.join("ldem.1")).unwrap(), page);
}

#[test]
fn short_flags_run_a_small_case() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("left-over"), "x").unwrap();
    let args = |cmd: &mut Command| {
        cmd.args(["run", "-o"])
            .arg(&out)
            .args(["-q", "-j", "1", "--set", "geometry.modules=[10,2,2]"])
            .args(["--set", "output.plots=false"]);
    };
    // Not empty: refused without -f (74), written with it, and -q prints nothing.
    let mut c = ldem();
    args(&mut c);
    c.assert().code(74);
    let mut c = ldem();
    args(&mut c);
    let o = c.arg("-f").output().unwrap();
    assert!(o.status.success(), "{o:?}");
    assert!(o.stdout.is_empty() && o.stderr.is_empty(), "{o:?}");
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"threads\": 1"), "{summary}");
    // `ldem plot -o`, `ldem init -f`, `ldem bench -j`.
    let png = dir.path().join("p.png");
    ldem()
        .args(["plot", "-o"])
        .arg(&png)
        .arg(&out)
        .assert()
        .success();
    assert!(png.is_file() && dir.path().join("p.svg").is_file());
    let case = dir.path().join("case.toml");
    ldem().arg("init").arg(&case).assert().success();
    ldem().arg("init").arg(&case).assert().code(74);
    ldem().arg("init").arg(&case).arg("-f").assert().success();
    // `ldem bench` on a 2 x 2 x 2 box, one short measurement, with `extra` arguments.
    let bench_with = |extra: &[&str]| {
        let mut args = vec![
            "bench",
            "-j",
            "1",
            "--steps",
            "3",
            "--repeat",
            "1",
            "--modules",
            "2,2,2",
            "--triad-mib",
            "8",
        ];
        args.extend_from_slice(extra);
        stdout(&args)
    };
    let bench = bench_with(&[]);
    // The roofline line: the fraction of the triad's bandwidth, a positive number.
    let roofline = bench
        .lines()
        .rfind(|l| l.starts_with("roofline,"))
        .unwrap_or_else(|| panic!("no roofline line in {bench}"));
    let fraction: f64 = roofline.rsplit(',').next().unwrap().parse().unwrap();
    assert!(fraction.is_finite() && fraction > 0.0, "{roofline}");
    // A 2 x 2 x 2 box streams far less than 24 MiB a step: no prefetch unless asked.
    assert!(bench.contains("ldem prefetch: auto (off)"), "{bench}");
    for (choice, line) in [
        ("on", "ldem prefetch: on (on)"),
        ("off", "ldem prefetch: off (off)"),
    ] {
        let out = bench_with(&["--triad-repeat", "1", "--prefetch", choice]);
        assert!(out.contains(line), "{out}");
    }
    ldem()
        .args(["bench", "--prefetch", "sometimes"])
        .assert()
        .code(2);
    // Nor the compact streams; asked for, a vector kernel reads them (the box has a few
    // kinds), and the byte budget of the roofline is theirs: 2 bytes per bar and 118 per node
    // in place of 13 and 116, fewer per bar-step.
    assert!(bench.contains("ldem compact: auto (off)"), "{bench}");
    let budget = |out: &str| -> f64 {
        let l = out.lines().rfind(|l| l.starts_with("roofline,")).unwrap();
        l.split(',').nth(2).unwrap().parse().unwrap()
    };
    let on = bench_with(&["--triad-repeat", "1", "--compact", "on"]);
    let off = bench_with(&["--triad-repeat", "1", "--compact", "off"]);
    assert!(off.contains("ldem compact: off (off)"), "{off}");
    if on.contains("ldem kernel: auto (scalar)") {
        assert!(on.contains("ldem compact: on (off)"), "{on}");
    } else {
        assert!(on.contains("ldem compact: on (on)"), "{on}");
        assert!(budget(&on) < budget(&off) - 5.0, "{on}\n{off}");
    }
    ldem()
        .args(["bench", "--compact", "always"])
        .assert()
        .code(2);
}

#[test]
fn version_has_the_commit_and_every_help_the_exit_codes() {
    let v = stdout(&["--version"]);
    assert!(v.starts_with("ldem "), "{v}");
    assert!(
        v.contains(ldem_run::COMMIT),
        "{v} lacks {}",
        ldem_run::COMMIT
    );
    assert!(!ldem_run::COMMIT.is_empty());
    for sub in subcommands() {
        let h = stdout(&[sub.as_str(), "--help"]);
        assert!(
            h.contains("Exit codes:") && h.contains("65 invalid case"),
            "ldem {sub} --help lacks the exit codes"
        );
    }
    let h = stdout(&["scale", "groups", "--help"]);
    assert!(h.contains("Exit codes:"));
}

/// The lines of a section of a LAMMPS data file (between its header and the next blank line
/// after its body).
fn section<'a>(text: &'a str, name: &str) -> Vec<&'a str> {
    let Some(at) = text.find(&format!("\n{name}")) else {
        return Vec::new();
    };
    text[at + 1..]
        .lines()
        .skip(2)
        .take_while(|l| !l.trim().is_empty())
        .collect()
}

fn header_count(text: &str, what: &str) -> usize {
    text.lines()
        .find_map(|l| l.strip_suffix(what).and_then(|n| n.trim().parse().ok()))
        .unwrap_or_else(|| panic!("no '{what}' line"))
}

#[test]
fn export_lammps_data_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    ldem()
        .args(["run", "-q", "-o"])
        .arg(&run)
        .args([
            "--set",
            "geometry.modules=[10,2,2]",
            "--set",
            "output.plots=false",
        ])
        .assert()
        .success();
    let file = dir.path().join("final.data");
    ldem()
        .args(["export"])
        .arg(&run)
        .args(["--format", "lammps-data", "-o"])
        .arg(&file)
        .assert()
        .success();
    let text = std::fs::read_to_string(&file).unwrap();
    // Standard output gives the same text.
    assert_eq!(stdout(&["export", run.to_str().unwrap()]), text);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let nodes = summary["nodes"].as_u64().unwrap() as usize;
    let bars = summary["bars"].as_u64().unwrap() as usize;
    let broken = summary["broken_bars"].as_u64().unwrap() as usize;
    assert!(broken > 0, "the small run breaks bars");
    assert_eq!(header_count(&text, " atoms"), nodes);
    assert_eq!(header_count(&text, " bonds"), bars - broken);
    assert_eq!(header_count(&text, " bond types"), 3);
    let atom_types = header_count(&text, " atom types");
    let atoms = section(&text, "Atoms # bond");
    let bonds = section(&text, "Bonds");
    let masses = section(&text, "Masses");
    assert_eq!(
        (atoms.len(), bonds.len(), masses.len()),
        (nodes, bars - broken, atom_types)
    );
    // The final positions, as final.vtu has them, within the printed precision (which is
    // Rust's shortest round-trip form: exact).
    let vtu = ldem_io::output::read_vtu(&std::fs::read(run.join("final.vtu")).unwrap()).unwrap();
    let points = vtu.f64s("Points").unwrap();
    let mut total_mass = 0.0;
    let mass_of: Vec<f64> = masses
        .iter()
        .map(|l| l.split_whitespace().nth(1).unwrap().parse().unwrap())
        .collect();
    for (i, l) in atoms.iter().enumerate() {
        let f: Vec<&str> = l.split_whitespace().collect();
        assert_eq!(f.len(), 6, "{l}");
        assert_eq!(f[0].parse::<usize>().unwrap(), i + 1);
        let ty: usize = f[2].parse().unwrap();
        assert!((1..=atom_types).contains(&ty));
        total_mass += mass_of[ty - 1];
        for k in 0..3 {
            let x: f64 = f[3 + k].parse().unwrap();
            assert_eq!(x, points[3 * i + k], "atom {} coordinate {k}", i + 1);
        }
    }
    // The lumped masses add up to the body's: rho L^3 per module, 10 x 2 x 2 modules.
    let want = 1e3 * 0.02f64.powi(3) * 40.0;
    assert!(
        (total_mass - want).abs() < 1e-12 * want,
        "{total_mass} kg, {want} kg"
    );
    // Bonds: the unbroken bars, with their family as type, between existing atoms.
    let conn = vtu.i64s("connectivity").unwrap();
    let family = vtu.i32s("family").unwrap();
    let flags = vtu.i32s("broken").unwrap();
    let unbroken: Vec<usize> = (0..bars).filter(|&b| flags[b] == 0).collect();
    for (l, &b) in bonds.iter().zip(&unbroken) {
        let f: Vec<usize> = l.split_whitespace().map(|v| v.parse().unwrap()).collect();
        assert_eq!(
            f[1..],
            [
                family[b] as usize + 1,
                conn[2 * b] as usize + 1,
                conn[2 * b + 1] as usize + 1
            ]
        );
    }
    // The box holds every atom.
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let line = text
            .lines()
            .find(|l| l.ends_with(&format!("{axis}lo {axis}hi")))
            .unwrap();
        let b: Vec<f64> = line
            .split_whitespace()
            .take(2)
            .map(|v| v.parse().unwrap())
            .collect();
        assert!(points.chunks(3).all(|p| p[k] > b[0] && p[k] < b[1]));
    }
}

#[test]
fn export_says_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let fails = |d: &Path, code: i32, words: &str| {
        let o = ldem().arg("export").arg(d).output().unwrap();
        assert_eq!(o.status.code(), Some(code), "{o:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(words), "{e}");
    };
    fails(&dir.path().join("nothing"), 74, "is not a run directory");
    fails(dir.path(), 74, "summary.json: is missing");
    // A run without final.vtu.
    let run = dir.path().join("novtk");
    ldem()
        .args(["run", "-q", "-o"])
        .arg(&run)
        .args([
            "--set",
            "geometry.modules=[4,2,2]",
            "--set",
            "output.plots=false",
        ])
        .args(["--set", "output.vtk=false"])
        .assert()
        .success();
    fails(&run, 74, "output.vtk = false");
    // The output file is not overwritten without -f.
    let run2 = dir.path().join("r2");
    ldem()
        .args(["run", "-q", "-o"])
        .arg(&run2)
        .args([
            "--set",
            "geometry.modules=[4,2,2]",
            "--set",
            "output.plots=false",
        ])
        .assert()
        .success();
    let f = dir.path().join("x.data");
    std::fs::write(&f, "keep").unwrap();
    ldem()
        .arg("export")
        .arg(&run2)
        .arg("-o")
        .arg(&f)
        .assert()
        .code(74);
    assert_eq!(std::fs::read_to_string(&f).unwrap(), "keep");
    ldem()
        .arg("export")
        .arg(&run2)
        .args(["-f", "-o"])
        .arg(&f)
        .assert()
        .success();
    // A truncated final.vtu is refused with the reason.
    let vtu = run2.join("final.vtu");
    let bytes = std::fs::read(&vtu).unwrap();
    std::fs::write(&vtu, &bytes[..bytes.len() * 2 / 3]).unwrap();
    fails(&run2, 74, "final.vtu");
}
