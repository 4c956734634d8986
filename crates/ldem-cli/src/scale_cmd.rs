//! `ldem scale`: the scale law of Iturrioz, Morquio, Bittencourt and d'Avila (*Performance of
//! the discrete element method to represent the scale effect*, sections 3 to 6) on case files
//! and run directories: the dimensionless groups of a case, the comparison of two cases, the
//! exactly similar case in other units, the paper's verification of its section 5 (Table 5)
//! and its eq. 18. The law itself is [`ldem_run::scale`]; this is its command line: the
//! arguments, the files read and written, the tables printed.

use crate::commands::{self, Progress};
use crate::error::CliError;
use crate::report::{csv_line, markdown_table, num, text_table};
use ldem_case::case::Case;
use ldem_io::{RunDir, output};
use ldem_run::scale::{
    self, CaseComparison, FinishedRun, RunHook, TABLE5, Verification, VerifyOptions, bar_length,
    case_key, factors_between, inputs, make_similar, table5_name, table5_values,
};
use ldem_run::{RunOptions, RunResult, StopReason};
use ldem_scale::DEFAULT_TOLERANCE;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// `ldem scale` and its sub-commands.
#[derive(clap::Args, Debug)]
pub struct ScaleArgs {
    #[command(subcommand)]
    pub command: ScaleCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum ScaleCommand {
    /// The dimensionless groups of each case and the material's characteristic lengths and
    /// strain rates (the paper's Tables 2 and 3).
    Groups {
        /// Case files (TOML) or run directories (their case.toml).
        #[arg(required = true)]
        cases: Vec<PathBuf>,
    },
    /// Are two cases similar? Every group for both, with the relative difference, and the
    /// inputs of B that would restore similarity.
    Compare {
        /// The reference case (file or run directory).
        a: PathBuf,
        /// The case compared with it.
        b: PathBuf,
        /// Relative difference under which two group values agree.
        #[arg(long, default_value_t = DEFAULT_TOLERANCE)]
        tolerance: f64,
    },
    /// Write the case exactly similar to CASE with lengths, times and masses multiplied by
    /// the given factors (the module counts unchanged).
    Make(MakeArgs),
    /// The paper's section 5: check the four similarity conditions on the cases 1, 1a, 2, 2a
    /// of DIR (files 1.toml, 1a.toml, 2.toml, 2a.toml), run them and print its Table 5 and
    /// how exactly the similar pairs agree.
    Verify(VerifyArgs),
    /// The paper's eq. 18: the responses of material 2 at sizes b, c, ... from runs of
    /// material 1 at sizes a, b, c, ... and one run of material 2 at size a.
    Predict(PredictArgs),
}

#[derive(clap::Args, Debug)]
pub struct MakeArgs {
    /// The case (file or run directory).
    pub case: PathBuf,
    /// Factor on every length.
    #[arg(long)]
    pub length: f64,
    /// Factor on every time.
    #[arg(long)]
    pub time: f64,
    /// Factor on every mass.
    #[arg(long)]
    pub mass: f64,
    /// Where to write the new case (standard output if not given).
    #[arg(short = 'o', long)]
    pub out: Option<PathBuf>,
    /// The new case's name (default: the case's name with "-similar" appended).
    #[arg(long)]
    pub name: Option<String>,
    /// Overwrite OUT if it exists.
    #[arg(short = 'f', long)]
    pub force: bool,
}

#[derive(clap::Args, Debug)]
pub struct VerifyArgs {
    /// The folder with 1.toml, 1a.toml (material 1), 2.toml, 2a.toml (material 2).
    #[arg(required_unless_present = "resume")]
    pub dir: Option<PathBuf>,
    /// Continue the verification in OUT (killed or interrupted): the folder of the cases and
    /// the options are read from OUT, the runs that finished are taken as they are, the
    /// others run again (no DIR, --out, --force, --run-anyway, --tolerance, --perturbation).
    #[arg(
        long,
        value_name = "OUT",
        conflicts_with_all = ["dir", "out", "force", "run_anyway", "tolerance", "perturbation"]
    )]
    pub resume: Option<PathBuf>,
    /// Output folder (default: runs/verify-NAME, NAME the folder's name); the runs go into
    /// its sub-folders 1, 1a, 2, 2a and 1-perturbed.
    #[arg(short = 'o', long)]
    pub out: Option<PathBuf>,
    /// Worker threads (0: one per core; default: each case's run.threads).
    #[arg(short = 'j', long)]
    pub threads: Option<usize>,
    /// Write into an output folder that is not empty.
    #[arg(short = 'f', long)]
    pub force: bool,
    /// Run even if a similarity condition fails.
    #[arg(long)]
    pub run_anyway: bool,
    /// Relative difference under which two group values agree.
    #[arg(long, default_value_t = DEFAULT_TOLERANCE)]
    pub tolerance: f64,
    /// Relative perturbation of case 1's E for the sensitivity run.
    #[arg(long, default_value_t = 1e-12)]
    pub perturbation: f64,
    /// Print only the results.
    #[arg(short = 'q', long)]
    pub quiet: bool,
}

#[derive(clap::Args, Debug)]
pub struct PredictArgs {
    /// Run directories of material 1, the first at the reference size a, then b, c, ...
    #[arg(long = "material1", num_args = 2.., required = true, value_name = "RUN")]
    pub material1: Vec<PathBuf>,
    /// The run directory of material 2 at size a.
    #[arg(long = "material2", required = true, value_name = "RUN")]
    pub material2: PathBuf,
    /// Also run material 2 at b, c, ... (the cases similar to material 1's, with the factors
    /// that map 1a to 2a) and report the prediction error.
    #[arg(long)]
    pub check: bool,
    /// Output folder for the table and, with --check, the runs (default with --check:
    /// runs/predict-NAME, NAME the name of material 2's case at a).
    #[arg(short = 'o', long)]
    pub out: Option<PathBuf>,
    /// Worker threads for --check (0: one per core).
    #[arg(short = 'j', long)]
    pub threads: Option<usize>,
    /// Write into an output folder that is not empty.
    #[arg(short = 'f', long)]
    pub force: bool,
    /// Relative difference under which two group values agree.
    #[arg(long, default_value_t = DEFAULT_TOLERANCE)]
    pub tolerance: f64,
    /// Print only the results.
    #[arg(short = 'q', long)]
    pub quiet: bool,
}

/// `ldem scale`.
pub fn run(a: ScaleArgs) -> Result<(), CliError> {
    match a.command {
        ScaleCommand::Groups { cases } => groups(&cases),
        ScaleCommand::Compare { a, b, tolerance } => compare_cmd(&a, &b, tolerance),
        ScaleCommand::Make(m) => make(m),
        ScaleCommand::Verify(v) => verify(v),
        ScaleCommand::Predict(p) => predict(p),
    }
}

/// Reads a case from a TOML file or a run directory (its `case.toml`). Every value is
/// checked as `ldem run` checks it, except the memory the lattice would need: the scale
/// commands that do not run a case work for lattices larger than this machine.
pub fn read_case(path: &Path) -> Result<Case, CliError> {
    let file = if path.is_dir() {
        let f = path.join("case.toml");
        if !f.is_file() {
            return Err(CliError::io(
                path,
                "is a directory without case.toml; give a case file or a run directory",
            ));
        }
        f
    } else {
        path.to_path_buf()
    };
    // Every check but whether the lattice fits this machine's memory (a case may be written
    // for a larger one).
    ldem_case::load_case(Some(&file), &[])
}

/// A number for the tables: seven significant digits.
fn sci(x: f64) -> String {
    crate::report::sci(x, 6)
}

fn label(path: &Path, case: &Case) -> String {
    if case.name.is_empty() {
        path.display().to_string()
    } else {
        case.name.clone()
    }
}

fn strings<const N: usize>(cells: [&str; N]) -> Vec<String> {
    cells.iter().map(|s| s.to_string()).collect()
}

fn full_validate(case: &Case, path: &Path) -> Result<(), CliError> {
    case.validate()
        .map_err(|e| CliError::Case(format!("{}: {e}", path.display())))
}

// ---------------------------------------------------------------------------------------
// ldem scale groups

fn groups(paths: &[PathBuf]) -> Result<(), CliError> {
    let cases: Vec<Case> = paths
        .iter()
        .map(|p| read_case(p))
        .collect::<Result<_, _>>()?;
    let mut header = vec!["".to_string()];
    header.extend(paths.iter().zip(&cases).map(|(p, c)| label(p, c)));
    let row = |name: &str, f: &dyn Fn(&Case) -> String| {
        let mut r = vec![name.to_string()];
        r.extend(cases.iter().map(f));
        r
    };
    println!("inputs:");
    let mut inp = vec![
        row("bar length d = modules[0] L [m]", &|c| sci(bar_length(c))),
        row("modules", &|c| {
            let m = c.geometry.modules;
            format!("{} x {} x {}", m[0], m[1], m[2])
        }),
    ];
    for n in ["E", "rho", "Gf", "Rf", "Df", "nu", "epsdot", "L"] {
        inp.push(row(&format!("{n} ({})", case_key(n)), &|c| {
            sci(inputs(c).value_of(n).unwrap_or(f64::NAN))
        }));
    }
    print!("{}", text_table(&header, &inp));

    let groups: Vec<scale::Groups> = cases.iter().map(scale::groups).collect::<Result<_, _>>()?;
    // The groups, E, d and epsdot eliminated; the union over the cases, in order.
    let mut names: Vec<&str> = Vec::new();
    for g in groups.iter().flat_map(|g| &g.pi) {
        if !names.contains(&g.name.as_str()) {
            names.push(&g.name);
        }
    }
    let rows: Vec<Vec<String>> = names
        .iter()
        .map(|n| {
            let mut r = vec![n.to_string()];
            r.extend(
                groups
                    .iter()
                    .map(|g| g.pi_group(n).map_or("-".to_string(), |x| sci(x.value))),
            );
            r
        })
        .collect();
    println!("\ndimensionless groups (E, d, epsdot eliminated; Wy/d, Wz/d the aspect ratios):");
    print!("{}", text_table(&header, &rows));

    let named_row = |label: String, f: &dyn Fn(&scale::Groups) -> f64| {
        let mut r = vec![label];
        r.extend(groups.iter().map(|g| sci(f(g))));
        r
    };
    let mut t2: Vec<Vec<String>> = (0..groups.first().map_or(0, |g| g.paper.len()))
        .map(|k| {
            let g0 = &groups[0].paper[k];
            named_row(format!("{} = {}", g0.name, g0.expression), &|g| {
                g.paper[k].value
            })
        })
        .collect();
    t2.push(named_row("L / d".into(), &|g| g.module_over_length));
    t2.push(named_row("eps_p (derived)".into(), &|g| g.eps_p));
    println!("\nthe paper's Table 2 groups with d_a = d, epsdot_a = epsdot (lambda = theta = 1):");
    print!("{}", text_table(&header, &t2));

    let t3: Vec<Vec<String>> = (0..groups.first().map_or(0, |g| g.characteristic.len()))
        .map(|k| {
            let g0 = &groups[0].characteristic[k];
            let unit = if g0.name.starts_with("d_") {
                "m"
            } else {
                "1/s"
            };
            named_row(format!("{} = {} [{unit}]", g0.name, g0.expression), &|g| {
                g.characteristic[k].value
            })
        })
        .collect();
    println!("\ncharacteristic lengths and strain rates (the paper's Table 3):");
    print!("{}", text_table(&header, &t3));
    Ok(())
}

// ---------------------------------------------------------------------------------------
// ldem scale compare

/// The comparison as text: every group, the settings, the verdict and the restoring inputs.
fn comparison_text(name_a: &str, name_b: &str, a: &Case, b: &Case, c: &CaseComparison) -> String {
    let g = &c.groups;
    let header = strings(["group", name_a, name_b, "rel. diff", ""]);
    let rows: Vec<Vec<String>> = g
        .groups
        .iter()
        .map(|r| {
            vec![
                r.group.to_string(),
                sci(r.value_a),
                sci(r.value_b),
                format!("{:.3e}", r.relative_difference),
                if r.agrees(g.tolerance) {
                    String::new()
                } else {
                    "differs".into()
                },
            ]
        })
        .collect();
    let mut s = text_table(&header, &rows);
    if c.settings.is_empty() {
        s.push_str("settings (choices, stop rule, time step, samples): all equal\n");
    } else {
        s.push_str(
            "settings that differ (they must agree for the discrete models to be similar):\n",
        );
        for (k, x, y) in &c.settings {
            let _ = writeln!(s, "  {k}: {name_a} {x}, {name_b} {y}");
        }
    }
    let (lf, tf, mf) = factors_between(a, b);
    if c.is_similar() {
        let _ = writeln!(
            s,
            "similar (every group within {:e}): {name_b} = {name_a} with lengths x {lf:.9e}, times x {tf:.9e}, masses x {mf:.9e}",
            g.tolerance
        );
        return s;
    }
    if g.is_similar() {
        s.push_str("not similar: the groups agree but the settings above differ\n");
        return s;
    }
    let _ = writeln!(
        s,
        "not similar: {} of {} groups differ (tolerance {:e}). Each broken group, and the input of {name_b} that restores it alone (the others held fixed):",
        g.differing(g.tolerance).len(),
        g.groups.len(),
        g.tolerance
    );
    for r in g.differing(g.tolerance) {
        match &r.restore {
            Some(x) => {
                let _ = writeln!(
                    s,
                    "  {}: {} [{}] = {:e} -> {:.9e}",
                    r.group,
                    x.variable,
                    case_key(&x.variable),
                    x.current,
                    x.restoring
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "  {}: no real value of its own input restores it",
                    r.group
                );
            }
        }
    }
    if g.single_input_fixes.is_empty() {
        let _ = writeln!(
            s,
            "no single input of {name_b} restores every group; the factors implied by d, epsdot and E are lengths x {lf:.6e}, times x {tf:.6e}, masses x {mf:.6e}: `ldem scale make {name_a} --length {lf:e} --time {tf:e} --mass {mf:e}` gives the case similar to {name_a} with them"
        );
    } else {
        let _ = writeln!(
            s,
            "inputs of {name_b} each of which alone restores every group, the others held fixed:"
        );
        for x in &g.single_input_fixes {
            let _ = writeln!(
                s,
                "  {} [{}] = {:e} -> {:.9e}",
                x.variable,
                case_key(&x.variable),
                x.current,
                x.restoring
            );
        }
    }
    s
}

fn compare_cmd(pa: &Path, pb: &Path, tol: f64) -> Result<(), CliError> {
    if !(tol.is_finite() && tol >= 0.0) {
        return Err(CliError::Usage(format!(
            "--tolerance {tol}: must be a finite number >= 0"
        )));
    }
    let a = read_case(pa)?;
    let b = read_case(pb)?;
    let c = scale::compare(&a, &b, tol)?;
    let (na, nb) = (label(pa, &a), label(pb, &b));
    let (na, nb) = if na == nb {
        (pa.display().to_string(), pb.display().to_string())
    } else {
        (na, nb)
    };
    println!("A = {} ({na}), B = {} ({nb})", pa.display(), pb.display());
    print!("{}", comparison_text(&na, &nb, &a, &b, &c));
    Ok(())
}

// ---------------------------------------------------------------------------------------
// ldem scale make

fn make(m: MakeArgs) -> Result<(), CliError> {
    for (name, v) in [
        ("--length", m.length),
        ("--time", m.time),
        ("--mass", m.mass),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(CliError::Usage(format!(
                "{name} {v}: a scale factor must be a positive finite number"
            )));
        }
    }
    let case = read_case(&m.case)?;
    let mut new = make_similar(&case, m.length, m.time, m.mass)?;
    new.name = m.name.unwrap_or_else(|| format!("{}-similar", case.name));
    let check = scale::compare(&case, &new, DEFAULT_TOLERANCE)?;
    if !check.is_similar() {
        return Err(CliError::Case(format!(
            "the scaled case is not similar to {} (a factor too far from 1 for 64-bit numbers?):\n{}",
            m.case.display(),
            comparison_text(&case.name, &new.name, &case, &new, &check)
        )));
    }
    let text = format!(
        "# Made by `ldem scale make` from {}: lengths x {:e}, times x {:e}, masses x {:e}.\n# Exactly similar to it: every dimensionless group equal, the same module counts.\n\n{}",
        m.case.display(),
        m.length,
        m.time,
        m.mass,
        new.to_toml()
    );
    match m.out {
        None => print!("{text}"),
        Some(p) => {
            if p.exists() && !m.force {
                return Err(CliError::io(&p, "exists; use --force to overwrite it"));
            }
            output::write_atomic(&p, text.as_bytes())?;
            eprintln!(
                "ldem: wrote {} ({}), similar to {}",
                p.display(),
                new.name,
                m.case.display()
            );
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// ldem scale verify

fn verify(mut v: VerifyArgs) -> Result<(), CliError> {
    if let Some(out) = &v.resume {
        let t = crate::study_cmd::read_study_file(out, "scale verify")?;
        let p = out.join(crate::study_cmd::STUDY_FILE);
        let bad = |what: &str| CliError::Case(format!("{}: {what}", p.display()));
        let f = |key: &str| -> Result<f64, CliError> {
            t.get(key)
                .and_then(|x| x.as_str())
                .and_then(|x| x.parse().ok())
                .ok_or_else(|| bad(key))
        };
        v.tolerance = f("tolerance")?;
        v.perturbation = f("perturbation")?;
        v.run_anyway = t
            .get("run_anyway")
            .and_then(|x| x.as_bool())
            .unwrap_or(false);
        v.dir = Some(PathBuf::from(
            t.get("cases")
                .and_then(|x| x.as_str())
                .ok_or_else(|| bad("cases"))?,
        ));
        v.out = Some(out.clone());
    }
    let dir = v.dir.clone().unwrap_or_default();
    if !(v.tolerance.is_finite() && v.tolerance >= 0.0) {
        return Err(CliError::Usage(format!(
            "--tolerance {}: must be a finite number >= 0",
            v.tolerance
        )));
    }
    if !(v.perturbation.is_finite() && v.perturbation > 0.0 && v.perturbation < 1e-3) {
        return Err(CliError::Usage(format!(
            "--perturbation {}: must be a small positive number (e.g. 1e-12)",
            v.perturbation
        )));
    }
    if !dir.is_dir() {
        return Err(CliError::io(
            &dir,
            "is not a folder; give the folder that holds 1.toml, 1a.toml, 2.toml and 2a.toml",
        ));
    }
    let paths: Vec<PathBuf> = scale::VERIFY_RUNS[..4]
        .iter()
        .map(|n| dir.join(format!("{n}.toml")))
        .collect();
    let missing: Vec<String> = paths
        .iter()
        .filter(|p| !p.is_file())
        .map(|p| p.display().to_string())
        .collect();
    if !missing.is_empty() {
        return Err(CliError::Io {
            path: dir.display().to_string(),
            message: format!(
                "missing {}; the verification needs the four cases of the paper's section 5 as 1.toml, 1a.toml (material 1) and 2.toml, 2a.toml (material 2)",
                missing.join(", ")
            ),
        });
    }
    let cases: Vec<Case> = paths
        .iter()
        .map(|p| read_case(p))
        .collect::<Result<_, _>>()?;
    let cases: [Case; 4] = [
        cases[0].clone(),
        cases[1].clone(),
        cases[2].clone(),
        cases[3].clone(),
    ];

    let conds = scale::conditions(&cases, v.tolerance)?;
    println!("similarity conditions of the paper's section 5:");
    for c in &conds {
        println!(
            "  {} {}{}",
            if c.ok { "ok  " } else { "FAIL" },
            c.text,
            if c.detail.is_empty() {
                String::new()
            } else {
                format!(": {}", c.detail)
            }
        );
    }
    let failed: Vec<&scale::Condition> = conds.iter().filter(|c| !c.ok).collect();
    if !failed.is_empty() && !v.run_anyway {
        return Err(CliError::Case(format!(
            "the cases in {} are not similar as the paper's section 5 requires: {}. Fix the cases (`ldem scale compare` names the inputs that restore each group, `ldem scale make` writes an exactly similar case), or pass --run-anyway",
            dir.display(),
            failed
                .iter()
                .map(|c| c.text.split(' ').next().unwrap_or(""))
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    for (c, p) in cases.iter().zip(&paths) {
        full_validate(c, p)?;
    }

    let out = v.out.clone().unwrap_or_else(|| {
        let base = dir
            .canonicalize()
            .ok()
            .and_then(|d| d.file_name().map(|n| n.to_string_lossy().to_string()))
            .unwrap_or_else(|| "cases".into());
        PathBuf::from("runs").join(format!("verify-{base}"))
    });
    let resumed = v.resume.is_some();
    let (lock, done) = if resumed {
        let lock = ldem_io::DirLock::acquire(&out)?;
        output::remove_stale_temporaries(&out);
        let lines = crate::study_cmd::read_journal(&out.join(VERIFY_JOURNAL), VERIFY_COLUMNS)?;
        let done: Vec<Journaled> = lines
            .iter()
            .filter_map(|l| Journaled::parse(l, &out))
            .collect();
        if !v.quiet {
            eprintln!(
                "ldem: {}: {} of {} runs finished before; running the others",
                out.display(),
                done.len(),
                scale::VERIFY_RUNS.len()
            );
        }
        (lock, done)
    } else {
        ldem_io::prepare_out(&out, v.force)?;
        let lock = ldem_io::DirLock::acquire(&out)?;
        let cases_dir = dir.canonicalize().map_err(|e| CliError::io(&dir, e))?;
        let saved = format!(
            "# The arguments of this verification, for `ldem scale verify --resume`.\ncommand = \"scale verify\"\ncases = {}\ntolerance = \"{:e}\"\nperturbation = \"{:e}\"\nrun_anyway = {}\n",
            toml::Value::String(cases_dir.to_string_lossy().to_string()),
            v.tolerance,
            v.perturbation,
            v.run_anyway
        );
        output::write_atomic(&out.join(crate::study_cmd::STUDY_FILE), saved.as_bytes())?;
        output::write_atomic(
            &out.join(VERIFY_JOURNAL),
            format!("{VERIFY_COLUMNS}\n").as_bytes(),
        )?;
        (lock, Vec::new())
    };

    let options = VerifyOptions {
        tolerance: v.tolerance,
        perturbation: v.perturbation,
        // The conditions were checked above.
        run_anyway: true,
    };
    let run_options = RunOptions {
        threads: v.threads,
        stop: Some(crate::signals::install()),
    };
    let mut hook = DirHook {
        out: &out,
        quiet: v.quiet,
        force: v.force || resumed,
        done,
    };
    let ver = scale::verify(&cases, &options, &run_options, &mut hook)?;
    drop(lock);
    write_verification(&ver, &dir, &out)
}

/// The runs of the verification into sub-folders of `out`, as `ldem run` writes them: the
/// progress on standard error, the run directory, the end reported.
struct DirHook<'a> {
    out: &'a Path,
    quiet: bool,
    force: bool,
    done: Vec<Journaled>,
}

/// The journal of a verification: one line per run that finished.
const VERIFY_JOURNAL: &str = "journal.csv";
/// Its columns: the run, its stop reason, its time step (the hex digits of the f64's bits),
/// and its responses as in a study's journal.
const VERIFY_COLUMNS: &str = "name,stop_reason,dt,stress_first_damage,peak_stress,strain_at_peak,strain_at_end,energy_elastic_max,energy_kinetic_max,energy_fracture_max,energy_fracture_final,energy_residual_max,peak_load,displacement_at_peak,kinetic_ratio_at_peak,steps,damaged_bars,broken_bars";

/// A run of the verification read back from the journal and its `history.csv`.
struct Journaled {
    name: String,
    stop_reason: StopReason,
    dt: f64,
    responses: ldem_core::experiment::Responses,
    rows: Vec<ldem_core::experiment::Sample>,
    case_text: String,
}

impl Journaled {
    fn parse(line: &str, out: &Path) -> Option<Journaled> {
        let c: Vec<&str> = line.split(',').collect();
        if c.len() != VERIFY_COLUMNS.split(',').count() {
            return None;
        }
        let dir = out.join(c[0]);
        let history = std::fs::read_to_string(dir.join("history.csv")).ok()?;
        Some(Journaled {
            name: c[0].to_string(),
            stop_reason: crate::study_cmd::complete_stop(c[1])?,
            dt: f64::from_bits(u64::from_str_radix(c[2], 16).ok()?),
            responses: crate::study_cmd::responses_of(&c[3..])?,
            rows: ldem_io::output::parse_history_csv(&history).ok()?.0,
            case_text: std::fs::read_to_string(dir.join("case.toml")).ok()?,
        })
    }
}

impl RunHook for DirHook<'_> {
    type Observer = (Progress, RunDir);

    fn done(&mut self, name: &str, case: &Case) -> Option<scale::VerifyRun> {
        let j = self
            .done
            .iter()
            .find(|j| j.name == name && j.case_text == case.to_toml())?;
        if !self.quiet {
            eprintln!(
                "ldem: {name} finished before: taken from {}",
                self.out.join(name).display()
            );
        }
        Some(scale::VerifyRun {
            name: scale::VERIFY_RUNS[0],
            case: case.clone(),
            responses: j.responses,
            stop_reason: j.stop_reason,
            history: scale::dimensionless(case, &j.rows),
            dt_tau: j.dt * case.loading.strain_rate,
            steps: j.rows.iter().map(|r| r.step).collect(),
        })
    }

    fn start(&mut self, name: &str, case: &Case) -> Result<Self::Observer, CliError> {
        let dir = self.out.join(name);
        if !self.quiet {
            let m = case.geometry.modules;
            eprintln!(
                "ldem: running {name} ({} x {} x {} modules of {:e} m) into {}",
                m[0],
                m[1],
                m[2],
                case.geometry.module_size,
                dir.display()
            );
        }
        case.check_memory(ldem_io::available_memory())?;
        Ok((
            Progress::new(self.quiet),
            RunDir::create(&dir, case, self.force)?,
        ))
    }

    fn finish(
        &mut self,
        name: &str,
        (progress, mut dir): Self::Observer,
        result: Result<&RunResult, &CliError>,
    ) -> Result<(), CliError> {
        progress.finish();
        let r = match result {
            Ok(r) => r,
            Err(e) => {
                dir.write_error(e);
                return Ok(());
            }
        };
        commands::conclude(r, &mut dir, self.quiet)?;
        if r.stop_reason.is_complete() {
            ldem_io::append_line(
                &self.out.join(VERIFY_JOURNAL),
                &format!(
                    "{name},{},{:016x},{}",
                    r.stop_reason.name(),
                    r.dt.to_bits(),
                    crate::study_cmd::responses_cells(&r.responses)
                ),
            )?;
        }
        if r.stop_reason != StopReason::SpecimenFailed {
            eprintln!(
                "ldem: warning: {name} stopped ({}) before the specimen failed; its responses are those of the run so far",
                r.stop_reason.name()
            );
        }
        Ok(())
    }
}

/// Writes and prints Table 5 and the exactness of a verification of the cases in `dir`.
fn write_verification(ver: &Verification, dir: &Path, out: &Path) -> Result<(), CliError> {
    let header = strings([
        "response",
        "unit",
        "Y1",
        "Y1a",
        "Y2",
        "Y2a",
        "Y1/Y1a",
        "Y2/Y2a",
        "rel. diff",
        "paper Y1/Y1a",
        "paper Y2/Y2a",
        "paper rel. diff",
    ]);
    let rows: Vec<Vec<String>> = ver
        .table5
        .iter()
        .map(|t| {
            vec![
                table5_name(t.response).to_string(),
                t.response.unit().to_string(),
                format!("{:.4e}", t.y1),
                format!("{:.4e}", t.y1a),
                format!("{:.4e}", t.y2),
                format!("{:.4e}", t.y2a),
                format!("{:.6e}", t.ratio1),
                format!("{:.6e}", t.ratio2),
                format!("{:.2e}", t.difference),
                format!("{}", t.paper1),
                format!("{}", t.paper2),
                format!("{:.2e}", t.paper_difference),
            ]
        })
        .collect();
    let mut csv = csv_line(&[
        "response",
        "unit",
        "Y1",
        "Y1a",
        "Y2",
        "Y2a",
        "Y1/Y1a",
        "Y2/Y2a",
        "relative_difference",
        "paper_Y1/Y1a",
        "paper_Y2/Y2a",
        "paper_relative_difference",
    ]);
    for t in &ver.table5 {
        let mut line = vec![
            table5_name(t.response).to_string(),
            t.response.unit().to_string(),
        ];
        line.extend(
            [
                t.y1,
                t.y1a,
                t.y2,
                t.y2a,
                t.ratio1,
                t.ratio2,
                t.difference,
                t.paper1,
                t.paper2,
                t.paper_difference,
            ]
            .map(num),
        );
        csv.push_str(&csv_line(&line));
    }

    let ex_header = strings([
        "pair",
        "what",
        "before collapse",
        "(worst)",
        "after collapse",
        "(worst)",
        "rows before/after",
        "dt*epsdot rel. diff",
        "same sample steps",
    ]);
    let ex_rows: Vec<Vec<String>> = ver
        .exactness
        .iter()
        .map(|e| {
            vec![
                format!("{} vs {}", e.a, e.b),
                e.what.to_string(),
                format!("{:.3e}", e.diff.before),
                e.diff.worst_before.to_string(),
                format!("{:.3e}", e.diff.after),
                e.diff.worst_after.to_string(),
                format!("{}/{}", e.diff.rows_before, e.diff.rows_after),
                format!("{:.2e}", e.dt_difference),
                if e.same_steps { "yes" } else { "no" }.to_string(),
            ]
        })
        .collect();
    let mut ex_csv = csv_line(&[
        "a",
        "b",
        "what",
        "before",
        "worst_before",
        "after",
        "worst_after",
        "rows_before",
        "rows_after",
        "tau_peak",
        "dt_relative_difference",
        "same_sample_steps",
    ]);
    for e in &ver.exactness {
        ex_csv.push_str(&csv_line(&[
            e.a.to_string(),
            e.b.to_string(),
            e.what.to_string(),
            num(e.diff.before),
            e.diff.worst_before.to_string(),
            num(e.diff.after),
            e.diff.worst_after.to_string(),
            e.diff.rows_before.to_string(),
            e.diff.rows_after.to_string(),
            num(e.diff.tau_peak),
            num(e.dt_difference),
            e.same_steps.to_string(),
        ]));
    }

    let cond_md: String = ver
        .conditions
        .iter()
        .map(|c| {
            format!(
                "- {} {}{}\n",
                if c.ok { "ok:" } else { "FAILS:" },
                c.text,
                if c.detail.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", c.detail)
                }
            )
        })
        .collect();
    let note = format!(
        "Differences of the dimensionless histories (tau = time x strain rate; stress / (E eps_p); energies / (E eps_p^2 volume)): the largest over the quantities of max |a - b| / max |q|, up to the peak stress of the first case (before the collapse) and after it. The sensitivity row compares case 1 with itself with E x (1 + {:e}).",
        ver.perturbation
    );
    let md = format!(
        "# The paper's Table 5 for the cases of {}\n\nSimilarity conditions (section 5):\n\n{cond_md}\n{}\nThe paper's eq. 17 asks Y1/Y1a = Y2/Y2a.\n\n## Exactness\n\n{}\n{note}\n",
        dir.display(),
        markdown_table(&header, &rows),
        markdown_table(&ex_header, &ex_rows)
    );
    output::write_atomic(&out.join("table5.csv"), csv.as_bytes())?;
    output::write_atomic(&out.join("table5.md"), md.as_bytes())?;
    output::write_atomic(&out.join("exactness.csv"), ex_csv.as_bytes())?;

    println!("\nthe paper's Table 5 for these runs (eq. 17: Y1/Y1a = Y2/Y2a):");
    print!("{}", text_table(&header, &rows));
    println!("\nexactness of the similar pairs, and the problem's own sensitivity:");
    print!("{}", text_table(&ex_header, &ex_rows));
    println!("{note}");
    println!(
        "written: {}, {}, {}",
        out.join("table5.csv").display(),
        out.join("table5.md").display(),
        out.join("exactness.csv").display()
    );
    Ok(())
}

// ---------------------------------------------------------------------------------------
// ldem scale predict

/// A finished run directory: its case and its Table 5 responses from summary.json.
fn read_run(dir: &Path) -> Result<FinishedRun, CliError> {
    let summary_path = dir.join("summary.json");
    if !dir.is_dir() || !summary_path.is_file() {
        return Err(CliError::io(
            dir,
            "is not a run directory (no summary.json); give the output folders of `ldem run`",
        ));
    }
    let text =
        std::fs::read_to_string(&summary_path).map_err(|e| CliError::io(&summary_path, e))?;
    let json: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| CliError::Case(format!("{}: {e}", summary_path.display())))?;
    let mut responses = [0.0; 7];
    for (y, r) in responses.iter_mut().zip(TABLE5) {
        let key = r.key();
        *y = json[key].as_f64().ok_or_else(|| {
            CliError::Case(format!(
                "{}: no number \"{key}\"; run the case again with this version of ldem",
                summary_path.display()
            ))
        })?;
    }
    if json["status"].as_str() == Some("numerical-failure") {
        return Err(CliError::Case(format!(
            "{}: the run ended in a numerical failure; its responses cannot be used",
            dir.display()
        )));
    }
    Ok(FinishedRun {
        label: dir.display().to_string(),
        case: read_case(dir)?,
        responses,
    })
}

fn predict(p: PredictArgs) -> Result<(), CliError> {
    let m1: Vec<FinishedRun> = p
        .material1
        .iter()
        .map(|d| read_run(d))
        .collect::<Result<_, _>>()?;
    let r2a = read_run(&p.material2)?;
    let prediction = scale::predict(&m1, &r2a, p.tolerance)?;
    let r1a = &m1[0];
    let (lf, tf, mf) = prediction.factors;
    if !p.quiet {
        eprintln!(
            "ldem: material 2 at a = material 1 at a with lengths x {lf:.9e}, times x {tf:.9e}, masses x {mf:.9e}"
        );
    }
    let out =
        if p.check {
            Some(p.out.clone().unwrap_or_else(|| {
                PathBuf::from("runs").join(format!("predict-{}", r2a.case.name))
            }))
        } else {
            p.out.clone()
        };
    if let Some(o) = &out {
        ldem_io::prepare_out(o, p.force)?;
    }
    let mut header = strings(["size", "case of material 2", "d [m]", "epsdot [1/s]"]);
    for r in TABLE5 {
        header.push(format!("{} [{}]", table5_name(r), r.unit()));
    }
    if p.check {
        header.push("largest rel. error".into());
    }
    let mut rows = Vec::new();
    let mut csv = csv_line(
        &["size", "case", "d", "strain_rate", "kind"]
            .into_iter()
            .chain(TABLE5.map(table5_name))
            .collect::<Vec<_>>(),
    );
    for s in &prediction.sizes {
        let (i, c2) = (s.index, &s.case);
        let r1 = &m1[i];
        let size = format!(
            "{} ({})",
            char::from(b'a' + (i as u8).min(25)),
            r1.case.name
        );
        let csv_of = |kind: &str, values: &[f64; 7]| {
            let mut l = vec![
                size.clone(),
                c2.name.clone(),
                num(bar_length(c2)),
                num(c2.loading.strain_rate),
                kind.to_string(),
            ];
            l.extend(values.map(num));
            csv_line(&l)
        };
        let mut row = vec![
            size.clone(),
            c2.name.clone(),
            sci(bar_length(c2)),
            sci(c2.loading.strain_rate),
        ];
        csv.push_str(&csv_of("predicted", &s.responses));
        row.extend(s.responses.map(sci));
        let (true, Some(o)) = (p.check, &out) else {
            rows.push(row);
            continue;
        };
        full_validate(c2, &p.material1[i])?;
        let dir = o.join(&c2.name);
        let t = p.threads.unwrap_or(c2.run.threads as usize);
        if !p.quiet {
            eprintln!("ldem: running {} into {}", c2.name, dir.display());
        }
        let run = commands::run_case(c2, &dir, t, p.quiet, p.force)?;
        let measured = table5_values(&run);
        let errors = scale::prediction_errors(&measured, &s.responses);
        let worst = errors.iter().copied().fold(0.0, f64::max);
        row.push(format!("{worst:.3e}"));
        rows.push(row);
        let blank = |what: &str| vec![String::new(), what.into(), String::new(), String::new()];
        let mut mrow = blank("measured");
        mrow.extend(measured.map(sci));
        mrow.push(String::new());
        rows.push(mrow);
        let mut erow = blank("rel. error");
        erow.extend(errors.map(|x| format!("{x:.3e}")));
        erow.push(String::new());
        rows.push(erow);
        csv.push_str(&csv_of("measured", &measured));
        csv.push_str(&csv_of("relative_error", &errors));
    }
    println!(
        "eq. 18, Y2i = (Y1i / Y1a) Y2a, with a = {} (material 1) and {} (material 2):",
        r1a.label, r2a.label
    );
    print!("{}", text_table(&header, &rows));
    if let Some(o) = &out {
        output::write_atomic(&o.join("prediction.csv"), csv.as_bytes())?;
        let md = format!(
            "# Eq. 18 from {} (material 1 at a) and {} (material 2 at a)\n\n{}",
            r1a.label,
            r2a.label,
            markdown_table(&header, &rows)
        );
        output::write_atomic(&o.join("prediction.md"), md.as_bytes())?;
        println!(
            "written: {}, {}",
            o.join("prediction.csv").display(),
            o.join("prediction.md").display()
        );
    }
    Ok(())
}
