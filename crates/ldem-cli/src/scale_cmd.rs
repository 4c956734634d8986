//! `ldem scale`: the scale law of Iturrioz, Morquio, Bittencourt and d'Avila (*Performance of
//! the discrete element method to represent the scale effect*, sections 3 to 6) on case files
//! and runs: the dimensionless groups of a case, the comparison of two cases, the exactly
//! similar case in other units, the paper's verification of its section 5 (Table 5) and its
//! eq. 18.
//!
//! The inputs of a case that enter the groups ([`inputs`]): `E, rho, Gf, Rf, Df, nu`, the bar
//! length `d = modules[0] * module_size`, the strain rate `epsdot`, the module size `L` (as
//! `L/d`), the aspect ratios `Wy/d = modules[1]/modules[0]` and `Wz/d = modules[2]/modules[0]`,
//! the velocity ramp `t_ramp` and, when set, the end time `t_end` and the fixed time step
//! `dt_fixed`. The choices and the dimensionless numerical settings of a case (peak-strain and
//! fracture-area rules, lateral condition, stop rule, time-step safety and bound, history
//! samples) are not groups, but the discrete model is exactly similar only if they agree too
//! ([`settings`]).

use crate::commands;
use crate::error::CliError;
use ldem_case::case::{Case, CorrelationLength, FractureAreaChoice};
use ldem_core::tension::{Responses, Sample};
use ldem_io::output;
use ldem_scale::{
    Comparison, DEFAULT_TOLERANCE, Dim, LdemInputs, ScaleError, Variable, characteristic,
    compare_with_tolerance, paper_named_groups, relative_difference,
};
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
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The new case's name (default: the case's name with "-similar" appended).
    #[arg(long)]
    pub name: Option<String>,
    /// Overwrite OUT if it exists.
    #[arg(long)]
    pub force: bool,
}

#[derive(clap::Args, Debug)]
pub struct VerifyArgs {
    /// The folder with 1.toml, 1a.toml (material 1), 2.toml, 2a.toml (material 2).
    pub dir: PathBuf,
    /// Output folder (default: runs/verify-NAME, NAME the folder's name); the runs go into
    /// its sub-folders 1, 1a, 2, 2a and 1-perturbed.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (0: one per core; default: each case's run.threads).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write into an output folder that is not empty.
    #[arg(long)]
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
    #[arg(long)]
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
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads for --check (0: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write into an output folder that is not empty.
    #[arg(long)]
    pub force: bool,
    /// Relative difference under which two group values agree.
    #[arg(long, default_value_t = DEFAULT_TOLERANCE)]
    pub tolerance: f64,
    /// Print only the results.
    #[arg(long)]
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

// ---------------------------------------------------------------------------------------
// Cases and their inputs

/// Name of the extra input `modules[1] / modules[0]`.
pub const V_WY: &str = "Wy/d";
/// Name of the extra input `modules[2] / modules[0]`.
pub const V_WZ: &str = "Wz/d";
/// Name of the extra input `loading.ramp_time`.
pub const V_RAMP: &str = "t_ramp";
/// Name of the extra input `run.end_time`.
pub const V_END: &str = "t_end";
/// Name of the extra input `run.time_step`.
pub const V_DT: &str = "dt_fixed";

fn scale_err(e: ScaleError) -> CliError {
    CliError::Case(e.to_string())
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
    let meta = std::fs::metadata(&file).map_err(|e| CliError::io(&file, e))?;
    if meta.len() > ldem_case::case::MAX_CASE_BYTES as u64 {
        return Err(CliError::Case(format!(
            "{}: the case file is {} bytes; a case file is at most {} bytes",
            file.display(),
            meta.len(),
            ldem_case::case::MAX_CASE_BYTES
        )));
    }
    let bytes = std::fs::read(&file).map_err(|e| CliError::io(&file, e))?;
    let text = String::from_utf8(bytes).map_err(|e| {
        CliError::Case(format!(
            "{}: not UTF-8 text (invalid byte at offset {})",
            file.display(),
            e.utf8_error().valid_up_to()
        ))
    })?;
    let origin = file.display().to_string();
    // Every check but whether the lattice fits this machine's memory (a case may be written
    // for a larger one).
    Case::parse(&text, &origin, &[])
}

/// Bar length `d = modules[0] * module_size` [m].
pub fn bar_length(case: &Case) -> f64 {
    case.geometry.modules[0] as f64 * case.geometry.module_size
}

/// Specimen volume [m^3].
fn volume(case: &Case) -> f64 {
    let [x, y, z] = case.geometry.modules.map(|n| n as f64);
    x * y * z * case.geometry.module_size.powi(3)
}

/// Which optional inputs enter the groups: the end time, the fixed time step and the random
/// fields of `Gf` and `E` (coefficient of variation and correlation lengths). Two cases are
/// compared on the optional inputs both have; a difference in what is set is a setting that
/// differs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Optional {
    pub end_time: bool,
    pub time_step: bool,
    pub field_gf: bool,
    pub field_e: bool,
}

impl Optional {
    /// What `case` sets.
    pub fn of(case: &Case) -> Optional {
        Optional {
            end_time: case.run.end_time.is_some(),
            time_step: case.run.time_step.is_some(),
            field_gf: case.random.fracture_energy.is_some(),
            field_e: case.random.young_modulus.is_some(),
        }
    }

    /// What both set.
    pub fn both(a: &Case, b: &Case) -> Optional {
        let (x, y) = (Optional::of(a), Optional::of(b));
        Optional {
            end_time: x.end_time && y.end_time,
            time_step: x.time_step && y.time_step,
            field_gf: x.field_gf && y.field_gf,
            field_e: x.field_e && y.field_e,
        }
    }
}

/// The case's inputs for the dimensional analysis, with the optional ones asked for.
pub fn inputs_with(case: &Case, opt: Optional) -> LdemInputs {
    let m = &case.material;
    let g = &case.geometry;
    let nx = g.modules[0] as f64;
    let mut extra = vec![
        Variable::new(V_WY, Dim::NONE, g.modules[1] as f64 / nx),
        Variable::new(V_WZ, Dim::NONE, g.modules[2] as f64 / nx),
        Variable::new(V_RAMP, Dim::TIME, case.loading.ramp_time),
    ];
    // The specimen's own lengths as ratios to d, and the velocities of custom node sets.
    let d = bar_length(case);
    for (name, value) in ldem_case::specimen::length_ratios(case, d) {
        extra.push(Variable::new(name, Dim::NONE, value));
    }
    for (name, value) in ldem_case::specimen::velocities(case) {
        extra.push(Variable::new(name, Dim::ints(0, 1, -1), value));
    }
    if let (true, Some(t)) = (opt.end_time, case.run.end_time) {
        extra.push(Variable::new(V_END, Dim::TIME, t));
    }
    if let (true, Some(dt)) = (opt.time_step, case.run.time_step) {
        extra.push(Variable::new(V_DT, Dim::TIME, dt));
    }
    for (on, field, tag) in [
        (opt.field_gf, &case.random.fracture_energy, "Gf"),
        (opt.field_e, &case.random.young_modulus, "E"),
    ] {
        if let (true, Some(f)) = (on, field) {
            extra.push(Variable::new(format!("cv_{tag}"), Dim::NONE, f.cv));
            for (axis, l) in ["x", "y", "z"].iter().zip(f.correlation_length.per_axis()) {
                extra.push(Variable::new(format!("lcorr_{tag}_{axis}"), Dim::LENGTH, l));
            }
        }
    }
    LdemInputs {
        young_modulus: m.young_modulus,
        density: m.density,
        fracture_energy: m.fracture_energy,
        failure_factor: m.failure_factor,
        damping: m.damping,
        poisson_ratio: m.poisson_ratio,
        size: bar_length(case),
        strain_rate: case.loading.strain_rate,
        module_size: g.module_size,
        extra,
    }
}

/// Every input of the case.
pub fn inputs(case: &Case) -> LdemInputs {
    inputs_with(case, Optional::of(case))
}

/// The case key behind an input name.
pub fn case_key(var: &str) -> &'static str {
    match var {
        "E" => "material.young_modulus",
        "rho" => "material.density",
        "Gf" => "material.fracture_energy",
        "Rf" => "material.failure_factor",
        "Df" => "material.damping",
        "nu" => "material.poisson_ratio",
        "d" => "bar length, geometry.modules[0] * geometry.module_size",
        "epsdot" => "loading.strain_rate",
        "L" => "geometry.module_size",
        V_WY => "geometry.modules[1] / geometry.modules[0]",
        V_WZ => "geometry.modules[2] / geometry.modules[0]",
        V_RAMP => "loading.ramp_time",
        V_END => "run.end_time",
        V_DT => "run.time_step",
        "cv_Gf" => "random.fracture_energy.cv",
        "cv_E" => "random.young_modulus.cv",
        v if v.starts_with("lcorr_Gf") => "random.fracture_energy.correlation_length",
        v if v.starts_with("lcorr_E") => "random.young_modulus.correlation_length",
        v if v.ends_with("/d") || v.ends_with("/d^2") => {
            "a length of the specimen ([geometry], [test]) over d"
        }
        v if v.starts_with("v_") => "test.node_set velocity",
        _ => "?",
    }
}

fn json_name<T: serde::Serialize>(x: &T) -> String {
    match serde_json::to_value(x) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(v) => v.to_string(),
        Err(_) => "?".into(),
    }
}

/// The choices and dimensionless numerical settings that must agree (besides the groups)
/// for two cases to be exactly similar as discrete models.
pub fn settings(case: &Case) -> Vec<(&'static str, String)> {
    let m = &case.material;
    let r = &case.run;
    let set = |o: Option<f64>| match o {
        Some(_) => "set".to_string(),
        None => "not set".to_string(),
    };
    vec![
        ("material.peak_strain", json_name(&m.peak_strain)),
        ("material.fracture_area", json_name(&m.fracture_area)),
        (
            "material.fracture_area_coefficient",
            match m.fracture_area {
                FractureAreaChoice::Proportional => format!("{:e}", m.fracture_area_coefficient),
                FractureAreaChoice::Balanced => "unused".into(),
            },
        ),
        ("loading.lateral", json_name(&case.loading.lateral)),
        ("run.end_time", set(r.end_time)),
        (
            "run.end_strain",
            r.end_strain.map_or("not set".into(), |e| format!("{e:e}")),
        ),
        ("run.stop_at_failure", r.stop_at_failure.to_string()),
        ("run.failure_fraction", format!("{:e}", r.failure_fraction)),
        ("run.strain_limit", format!("{:e}", r.strain_limit)),
        ("run.time_step", set(r.time_step)),
        ("run.time_step_safety", format!("{:e}", r.time_step_safety)),
        ("run.time_step_bound", json_name(&r.time_step_bound)),
        ("output.samples", case.output.samples.to_string()),
        (
            "random.seed",
            case.random.seed.map_or("not set".into(), |x| x.to_string()),
        ),
        (
            "random.fracture_energy",
            field_setting(&case.random.fracture_energy),
        ),
        (
            "random.young_modulus",
            field_setting(&case.random.young_modulus),
        ),
        (
            "random.coordinate_cv",
            format!("{:e}", case.random.coordinate_cv),
        ),
        (
            "random.unstable_bars",
            json_name(&case.random.unstable_bars),
        ),
    ]
}

/// A random field's choices (its cv and correlation lengths are groups).
fn field_setting(f: &Option<ldem_case::case::FieldChoice>) -> String {
    match f {
        None => "not set".into(),
        Some(f) => format!(
            "generator {}, correlation {}",
            json_name(&f.generator),
            json_name(&f.correlation)
        ),
    }
}

/// The settings that differ: key, value in a, value in b.
pub fn setting_differences(a: &Case, b: &Case) -> Vec<(&'static str, String, String)> {
    settings(a)
        .into_iter()
        .zip(settings(b))
        .filter(|((_, x), (_, y))| x != y)
        .map(|((k, x), (_, y))| (k, x, y))
        .collect()
}

/// Two cases compared: the groups (with `t_end`, `dt_fixed` where both set them) and the
/// settings.
pub struct CaseComparison {
    pub groups: Comparison,
    pub settings: Vec<(&'static str, String, String)>,
}

impl CaseComparison {
    /// Every group agrees and every setting is equal.
    pub fn is_similar(&self) -> bool {
        self.groups.is_similar() && self.settings.is_empty()
    }
}

/// Compares two cases.
pub fn compare_cases(a: &Case, b: &Case, tol: f64) -> Result<CaseComparison, CliError> {
    let opt = Optional::both(a, b);
    let groups = compare_with_tolerance(&inputs_with(a, opt), &inputs_with(b, opt), tol)
        .map_err(scale_err)?;
    Ok(CaseComparison {
        groups,
        settings: setting_differences(a, b),
    })
}

/// The base-dimension factors that map case `a` to case `b` if they are similar: lengths by
/// the bar lengths, times by the strain rates, masses by `E` (`E` is `M L^-1 T^-2`).
pub fn factors_between(a: &Case, b: &Case) -> (f64, f64, f64) {
    let lf = bar_length(b) / bar_length(a);
    let tf = a.loading.strain_rate / b.loading.strain_rate;
    let mf = b.material.young_modulus / a.material.young_modulus * lf * tf * tf;
    (lf, tf, mf)
}

/// The case exactly similar to `case` with lengths x `lf`, times x `tf`, masses x `mf`: every
/// dimensional input scaled by its own dimension, the module counts and every dimensionless
/// setting unchanged. The name is left as it is.
pub fn make_similar(case: &Case, lf: f64, tf: f64, mf: f64) -> Result<Case, CliError> {
    let s = inputs(case).scaled(lf, tf, mf).map_err(scale_err)?;
    let mut c = case.clone();
    c.material.young_modulus = s.young_modulus;
    c.material.density = s.density;
    c.material.fracture_energy = s.fracture_energy;
    c.material.failure_factor = s.failure_factor;
    // A tensile strength to calibrate to is a stress, like E (the calibration is then made
    // again for the similar case, to its tolerance of 1e-4).
    if let Some(ft) = &mut c.material.tensile_strength {
        *ft *= mf / (lf * tf * tf);
    }
    c.material.damping = s.damping;
    c.geometry.module_size = s.module_size;
    c.loading.strain_rate = s.strain_rate;
    let extra = |name: &str| s.extra.iter().find(|v| v.name == name).map(|v| v.value);
    c.loading.ramp_time = extra(V_RAMP).unwrap_or(0.0);
    c.run.end_time = extra(V_END);
    c.run.time_step = extra(V_DT);
    for f in [&mut c.random.fracture_energy, &mut c.random.young_modulus]
        .into_iter()
        .flatten()
    {
        f.correlation_length = match f.correlation_length {
            CorrelationLength::One(l) => CorrelationLength::One(l * lf),
            CorrelationLength::PerAxis(a) => CorrelationLength::PerAxis(a.map(|l| l * lf)),
        };
    }
    // The specimen's lengths scale with the lengths, the custom node sets' velocities with
    // lengths over times.
    let mut c = ldem_case::specimen::scale_specimen(&c, lf, lf / tf)?;
    c.geometry.module_size = s.module_size;
    // Every value must still be admissible (kr is dimensionless, so it is).
    c.validate().map_err(|e| {
        CliError::Case(format!(
            "the similar case (lengths x {lf:e}, times x {tf:e}, masses x {mf:e}) is not valid: {e}"
        ))
    })?;
    Ok(c)
}

fn label(path: &Path, case: &Case) -> String {
    if case.name.is_empty() {
        path.display().to_string()
    } else {
        case.name.clone()
    }
}

fn sci(x: f64) -> String {
    format!("{x:.6e}")
}

/// A plain text table: first column left-aligned, the others right-aligned.
fn text_table(header: &[String], rows: &[Vec<String>]) -> String {
    let n = header.len();
    let mut w = vec![0usize; n];
    for r in std::iter::once(header).chain(rows.iter().map(|r| r.as_slice())) {
        for (i, c) in r.iter().enumerate().take(n) {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let mut s = String::new();
    for r in std::iter::once(header).chain(rows.iter().map(|r| r.as_slice())) {
        let mut line = String::new();
        for (i, c) in r.iter().enumerate().take(n) {
            if i == 0 {
                let _ = write!(line, "{c:<width$}", width = w[0]);
            } else {
                let _ = write!(line, "  {c:>width$}", width = w[i]);
            }
        }
        s.push_str(line.trim_end());
        s.push('\n');
    }
    s
}

fn markdown_table(header: &[String], rows: &[Vec<String>]) -> String {
    let mut s = format!("| {} |\n", header.join(" | "));
    let _ = writeln!(
        s,
        "|{}",
        header
            .iter()
            .enumerate()
            .map(|(i, _)| if i == 0 { "---|" } else { "---:|" })
            .collect::<String>()
    );
    for r in rows {
        let _ = writeln!(s, "| {} |", r.join(" | "));
    }
    s
}

fn csv_line(cells: &[String]) -> String {
    let quoted: Vec<String> = cells
        .iter()
        .map(|c| {
            if c.contains([',', '"', '\n']) {
                format!("\"{}\"", c.replace('"', "\"\""))
            } else {
                c.clone()
            }
        })
        .collect();
    quoted.join(",") + "\n"
}

fn strings<const N: usize>(cells: [&str; N]) -> Vec<String> {
    cells.iter().map(|s| s.to_string()).collect()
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
    let mut rows: Vec<Vec<String>> = Vec::new();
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
    let names = ["E", "rho", "Gf", "Rf", "Df", "nu", "epsdot", "L"];
    for n in names {
        inp.push(row(&format!("{n} ({})", case_key(n)), &|c| {
            sci(inputs(c).value_of(n).unwrap_or(f64::NAN))
        }));
    }
    print!("{}", text_table(&header, &inp));

    // The groups, E, d and epsdot eliminated; the union over the cases, in order.
    let mut labels: Vec<String> = Vec::new();
    let mut values: Vec<Vec<(String, f64)>> = Vec::new();
    for c in &cases {
        let inp = inputs(c);
        let gs = ldem_scale::case_groups(&inp).map_err(scale_err)?;
        let vars = inp.variables();
        let mut v = Vec::new();
        for g in gs {
            let l = g.to_string();
            let x = g.try_value(&vars).map_err(scale_err)?;
            if !labels.contains(&l) {
                labels.push(l.clone());
            }
            v.push((l, x));
        }
        values.push(v);
    }
    for l in &labels {
        let mut r = vec![l.clone()];
        for v in &values {
            r.push(
                v.iter()
                    .find(|(k, _)| k == l)
                    .map_or("-".to_string(), |(_, x)| sci(*x)),
            );
        }
        rows.push(r);
    }
    println!("\ndimensionless groups (E, d, epsdot eliminated; Wy/d, Wz/d the aspect ratios):");
    print!("{}", text_table(&header, &rows));

    let mut t2 = Vec::new();
    let named: Vec<_> = cases
        .iter()
        .map(|c| paper_named_groups(&inputs(c), &inputs(c)).map_err(scale_err))
        .collect::<Result<_, _>>()?;
    let named_row = |name: &str, f: &dyn Fn(&ldem_scale::PaperGroups) -> f64| {
        let mut r = vec![name.to_string()];
        r.extend(named.iter().map(|g| sci(f(g))));
        r
    };
    t2.push(named_row("mu = (1/Rf^2) / d", &|g| g.mu));
    t2.push(named_row("eta = (Gf/E) / d", &|g| g.eta));
    t2.push(named_row("gamma = Rf^2 sqrt(E/rho) / epsdot", &|g| g.gamma));
    t2.push(named_row("pi = Df / epsdot", &|g| g.pi));
    t2.push(row("L / d", &|c| {
        sci(c.geometry.module_size / bar_length(c))
    }));
    t2.push(row("eps_p (derived)", &|c| sci(c.material().eps_p())));
    println!("\nthe paper's Table 2 groups with d_a = d, epsdot_a = epsdot (lambda = theta = 1):");
    print!("{}", text_table(&header, &t2));

    let ch: Vec<_> = cases
        .iter()
        .map(|c| characteristic(&inputs(c)).map_err(scale_err))
        .collect::<Result<_, _>>()?;
    let ch_row = |name: &str, f: &dyn Fn(&ldem_scale::Characteristic) -> f64| {
        let mut r = vec![name.to_string()];
        r.extend(ch.iter().map(|g| sci(f(g))));
        r
    };
    let t3 = vec![
        ch_row("d_c1 = 1/Rf^2 [m]", &|c| c.d_c1),
        ch_row("d_c2 = Gf/E [m]", &|c| c.d_c2),
        ch_row("epsdot_c1 = Rf^2 sqrt(E/rho) [1/s]", &|c| c.epsdot_c1),
        ch_row("epsdot_c2 = Df [1/s]", &|c| c.epsdot_c2),
    ];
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
    let c = compare_cases(&a, &b, tol)?;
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
    let check = compare_cases(&case, &new, DEFAULT_TOLERANCE)?;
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
// Responses and dimensionless histories

/// The paper's Table 5 responses: name, summary.json key, unit.
pub const RESPONSES: [(&str, &str, &str); 7] = [
    ("sigma_f", "sigma_f", "Pa"),
    ("sigma_r", "sigma_r", "Pa"),
    ("eps_max", "eps_max", "-"),
    ("eps_r", "eps_r", "-"),
    ("E_elastic", "energy_elastic_max", "J"),
    ("E_kinetic", "energy_kinetic_max", "J"),
    ("E_fracture", "energy_fracture_max", "J"),
];

/// The paper's Table 5, Y1/Y1a.
pub const PAPER_Y1: [f64; 7] = [4.15, 4.26, 5.81e-2, 3.97e-2, 0.60, 1.52, 0.32];
/// The paper's Table 5, Y2/Y2a.
pub const PAPER_Y2: [f64; 7] = [4.18, 4.25, 5.89e-2, 4.19e-2, 0.61, 1.52, 0.33];

/// The Table 5 responses of a run, in [`RESPONSES`] order.
pub fn response_values(r: &Responses) -> [f64; 7] {
    [
        r.stress_first_damage,
        r.peak_stress,
        r.strain_at_end,
        r.strain_at_peak,
        r.energy_elastic_max,
        r.energy_kinetic_max,
        r.energy_fracture_max,
    ]
}

/// Quantities of a dimensionless history.
pub const HISTORY_QUANTITIES: [&str; 6] = [
    "stress",
    "energy_kinetic",
    "energy_elastic",
    "energy_fracture",
    "energy_damping",
    "work_external",
];

/// A history in dimensionless form: `tau = time * strain_rate`, stress / (E eps_p), energies
/// / (E eps_p^2 volume).
#[derive(Clone, Debug, PartialEq)]
pub struct DimensionlessHistory {
    pub tau: Vec<f64>,
    pub values: [Vec<f64>; 6],
}

/// The dimensionless history of a run of `case`.
pub fn dimensionless(case: &Case, rows: &[Sample]) -> DimensionlessHistory {
    let e = case.material.young_modulus;
    let eps_p = case.material().eps_p();
    let s_ref = e * eps_p;
    let w_ref = e * eps_p * eps_p * volume(case);
    let rate = case.loading.strain_rate;
    let mut values: [Vec<f64>; 6] = Default::default();
    for r in rows {
        let en = &r.energies;
        let q = [
            r.stress / s_ref,
            en.kinetic / w_ref,
            en.elastic / w_ref,
            en.fracture / w_ref,
            en.damping / w_ref,
            en.work / w_ref,
        ];
        for (v, x) in values.iter_mut().zip(q) {
            v.push(x);
        }
    }
    DimensionlessHistory {
        tau: rows.iter().map(|r| r.time * rate).collect(),
        values,
    }
}

/// How far two dimensionless histories are apart, before and after the collapse.
#[derive(Clone, Debug, PartialEq)]
pub struct HistoryDifference {
    /// Largest difference, over the quantities, up to the peak stress of history a (the
    /// collapse): `max |qa - qb| / max |q|`.
    pub before: f64,
    /// The same after the peak.
    pub after: f64,
    /// The quantity with the largest difference before and after.
    pub worst_before: &'static str,
    pub worst_after: &'static str,
    /// Rows of a compared before and after (within the time span of b).
    pub rows_before: usize,
    pub rows_after: usize,
    /// `tau` of the peak stress of a.
    pub tau_peak: f64,
}

fn interpolate(tau: &[f64], v: &[f64], t: f64) -> Option<f64> {
    let n = tau.len();
    if n == 0 {
        return None;
    }
    let slack = 1e-9 * tau[n - 1].abs().max(f64::MIN_POSITIVE);
    if t < tau[0] - slack || t > tau[n - 1] + slack {
        return None;
    }
    let j = tau.partition_point(|&x| x <= t);
    if j == 0 {
        return Some(v[0]);
    }
    if j >= n {
        return Some(v[n - 1]);
    }
    let (t0, t1) = (tau[j - 1], tau[j]);
    if t1 == t0 {
        return Some(v[j]);
    }
    let w = (t - t0) / (t1 - t0);
    Some(v[j - 1] + w * (v[j] - v[j - 1]))
}

/// Compares history `b` with history `a` at the times of `a` (linear interpolation in `tau`;
/// exact when the samples coincide, as they do for similar cases).
pub fn history_difference(a: &DimensionlessHistory, b: &DimensionlessHistory) -> HistoryDifference {
    let stress = &a.values[0];
    let peak = (0..stress.len())
        .max_by(|&i, &j| stress[i].total_cmp(&stress[j]).then(j.cmp(&i)))
        .unwrap_or(0);
    let mut d = HistoryDifference {
        before: 0.0,
        after: 0.0,
        worst_before: HISTORY_QUANTITIES[0],
        worst_after: HISTORY_QUANTITIES[0],
        rows_before: 0,
        rows_after: 0,
        tau_peak: a.tau.get(peak).copied().unwrap_or(0.0),
    };
    let scales: Vec<f64> = (0..6)
        .map(|q| {
            a.values[q]
                .iter()
                .chain(&b.values[q])
                .fold(0.0f64, |m, x| m.max(x.abs()))
        })
        .collect();
    for (i, &t) in a.tau.iter().enumerate() {
        let mut compared = false;
        for q in 0..6 {
            let Some(y) = interpolate(&b.tau, &b.values[q], t) else {
                continue;
            };
            compared = true;
            let diff = if scales[q] > 0.0 {
                (a.values[q][i] - y).abs() / scales[q]
            } else {
                0.0
            };
            let diff = if diff.is_nan() { f64::INFINITY } else { diff };
            let (slot, worst) = if i <= peak {
                (&mut d.before, &mut d.worst_before)
            } else {
                (&mut d.after, &mut d.worst_after)
            };
            if diff > *slot {
                *slot = diff;
                *worst = HISTORY_QUANTITIES[q];
            }
        }
        if compared {
            if i <= peak {
                d.rows_before += 1;
            } else {
                d.rows_after += 1;
            }
        }
    }
    d
}

// ---------------------------------------------------------------------------------------
// ldem scale verify

struct Condition {
    text: &'static str,
    ok: bool,
    detail: String,
}

/// The material keys of a case (condition 1 of section 5).
fn material_of(c: &Case) -> Vec<(&'static str, String)> {
    let m = &c.material;
    let mut v = vec![
        ("material.young_modulus", m.young_modulus),
        ("material.density", m.density),
        ("material.fracture_energy", m.fracture_energy),
        ("material.failure_factor", m.failure_factor),
        ("material.damping", m.damping),
        ("material.poisson_ratio", m.poisson_ratio),
    ]
    .into_iter()
    .map(|(k, x)| (k, format!("{x:e}")))
    .collect::<Vec<_>>();
    v.push(("material.peak_strain", json_name(&m.peak_strain)));
    v.push(("material.fracture_area", json_name(&m.fracture_area)));
    if m.fracture_area == FractureAreaChoice::Proportional {
        v.push((
            "material.fracture_area_coefficient",
            format!("{:e}", m.fracture_area_coefficient),
        ));
    }
    // The random fields are the material's too (their correlation lengths are lengths of
    // the material).
    v.push((
        "random",
        serde_json::to_string(&c.random).unwrap_or_default(),
    ));
    v
}

fn material_differences(a: &Case, b: &Case) -> Vec<String> {
    let close = |x: &str, y: &str| match (x.parse::<f64>(), y.parse::<f64>()) {
        (Ok(x), Ok(y)) => relative_difference(x, y) <= 1e-12,
        _ => x == y,
    };
    material_of(a)
        .into_iter()
        .zip(material_of(b))
        .filter(|((_, x), (_, y))| !close(x, y))
        .map(|((k, x), (_, y))| format!("{k} {x} vs {y}"))
        .collect()
}

fn broken_summary(c: &CaseComparison) -> String {
    let g = &c.groups;
    let mut parts: Vec<String> = g
        .differing(g.tolerance)
        .iter()
        .map(|r| match &r.restore {
            Some(x) => format!(
                "{} ({:.3e} vs {:.3e}; restored by {} = {:.6e})",
                r.group, r.value_a, r.value_b, x.variable, x.restoring
            ),
            None => format!("{} ({:.3e} vs {:.3e})", r.group, r.value_a, r.value_b),
        })
        .collect();
    for x in &g.single_input_fixes {
        parts.push(format!(
            "{} [{}] = {:.6e} alone restores every group",
            x.variable,
            case_key(&x.variable),
            x.restoring
        ));
    }
    for (k, x, y) in &c.settings {
        parts.push(format!("{k} {x} vs {y}"));
    }
    parts.join("; ")
}

/// The four conditions of the paper's section 5 for the cases 1, 1a, 2, 2a.
fn conditions(c: &[Case; 4], tol: f64) -> Result<Vec<Condition>, CliError> {
    let [c1, c1a, c2, c2a] = c;
    let mut out = Vec::new();
    let mut diffs: Vec<String> = material_differences(c1, c1a)
        .into_iter()
        .map(|d| format!("(1, 1a) {d}"))
        .collect();
    diffs.extend(
        material_differences(c2, c2a)
            .into_iter()
            .map(|d| format!("(2, 2a) {d}")),
    );
    out.push(Condition {
        text: "(1) the same material within the pairs (1, 1a) and (2, 2a)",
        ok: diffs.is_empty(),
        detail: diffs.join("; "),
    });
    let r1 = bar_length(c1) / bar_length(c1a);
    let r2 = bar_length(c2) / bar_length(c2a);
    let rd = relative_difference(r1, r2);
    out.push(Condition {
        text: "(2) d1/d1a = d2/d2a",
        ok: rd <= tol,
        detail: format!("{r1:.9e} vs {r2:.9e}, rel. diff {rd:.3e}"),
    });
    let e1 = c1.loading.strain_rate / c1a.loading.strain_rate;
    let e2 = c2.loading.strain_rate / c2a.loading.strain_rate;
    let re = relative_difference(e1, e2);
    out.push(Condition {
        text: "(3) epsdot1/epsdot1a = epsdot2/epsdot2a",
        ok: re <= tol,
        detail: format!("{e1:.9e} vs {e2:.9e}, rel. diff {re:.3e}"),
    });
    let k12 = compare_cases(c1, c2, tol)?;
    let k1a2a = compare_cases(c1a, c2a, tol)?;
    let mut detail = Vec::new();
    if !k12.is_similar() {
        detail.push(format!("1 vs 2: {}", broken_summary(&k12)));
    }
    if !k1a2a.is_similar() {
        detail.push(format!("1a vs 2a: {}", broken_summary(&k1a2a)));
    }
    out.push(Condition {
        text: "(4) every dimensionless group (nu, L/d and the aspect ratios included) and setting equal between 1 and 2 and between 1a and 2a",
        ok: detail.is_empty(),
        detail: if detail.is_empty() {
            format!(
                "largest group difference {:.3e} (1, 2), {:.3e} (1a, 2a)",
                largest_group_difference(&k12),
                largest_group_difference(&k1a2a)
            )
        } else {
            detail.join("; ")
        },
    });
    Ok(out)
}

fn largest_group_difference(c: &CaseComparison) -> f64 {
    c.groups
        .groups
        .iter()
        .map(|g| g.relative_difference)
        .fold(0.0, f64::max)
}

fn full_validate(case: &Case, path: &Path) -> Result<(), CliError> {
    case.validate()
        .map_err(|e| CliError::Case(format!("{}: {e}", path.display())))
}

/// One run of the verification, in memory.
struct VerifyRun {
    name: &'static str,
    responses: [f64; 7],
    history: DimensionlessHistory,
    dt_tau: f64,
    steps: Vec<u64>,
}

fn run_one(
    name: &'static str,
    case: &Case,
    out: &Path,
    threads: Option<usize>,
    quiet: bool,
    force: bool,
) -> Result<VerifyRun, CliError> {
    let dir = out.join(name);
    let t = threads.unwrap_or(case.run.threads as usize);
    if !quiet {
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
    let o = commands::run_case(case, &dir, t, quiet, force)?;
    if o.status != "specimen-failed" {
        eprintln!(
            "ldem: warning: {name} stopped ({}) before the specimen failed; its responses are those of the run so far",
            o.status
        );
    }
    let dt = o.summary["dt"].as_f64().unwrap_or(f64::NAN);
    Ok(VerifyRun {
        name,
        responses: response_values(&o.responses),
        history: dimensionless(case, &o.rows),
        dt_tau: dt * case.loading.strain_rate,
        steps: o.rows.iter().map(|r| r.step).collect(),
    })
}

/// The exactness of a pair: history difference, time step and sample steps.
struct Exactness {
    a: &'static str,
    b: &'static str,
    what: &'static str,
    diff: HistoryDifference,
    dt_difference: f64,
    same_steps: bool,
}

fn exactness(a: &VerifyRun, b: &VerifyRun, what: &'static str) -> Exactness {
    let n = a.steps.len().min(b.steps.len());
    Exactness {
        a: a.name,
        b: b.name,
        what,
        diff: history_difference(&a.history, &b.history),
        dt_difference: relative_difference(a.dt_tau, b.dt_tau),
        same_steps: n > 0 && a.steps[..n] == b.steps[..n],
    }
}

fn verify(v: VerifyArgs) -> Result<(), CliError> {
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
    if !v.dir.is_dir() {
        return Err(CliError::io(
            &v.dir,
            "is not a folder; give the folder that holds 1.toml, 1a.toml, 2.toml and 2a.toml",
        ));
    }
    const NAMES: [&str; 4] = ["1", "1a", "2", "2a"];
    let paths: Vec<PathBuf> = NAMES
        .iter()
        .map(|n| v.dir.join(format!("{n}.toml")))
        .collect();
    let missing: Vec<String> = paths
        .iter()
        .filter(|p| !p.is_file())
        .map(|p| p.display().to_string())
        .collect();
    if !missing.is_empty() {
        return Err(CliError::Io {
            path: v.dir.display().to_string(),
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

    let conds = conditions(&cases, v.tolerance)?;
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
    let failed: Vec<&Condition> = conds.iter().filter(|c| !c.ok).collect();
    if !failed.is_empty() && !v.run_anyway {
        return Err(CliError::Case(format!(
            "the cases in {} are not similar as the paper's section 5 requires: {}. Fix the cases (`ldem scale compare` names the inputs that restore each group, `ldem scale make` writes an exactly similar case), or pass --run-anyway",
            v.dir.display(),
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
        let base = v
            .dir
            .canonicalize()
            .ok()
            .and_then(|d| d.file_name().map(|n| n.to_string_lossy().to_string()))
            .unwrap_or_else(|| "cases".into());
        PathBuf::from("runs").join(format!("verify-{base}"))
    });
    ldem_io::prepare_out(&out, v.force)?;

    let mut perturbed = cases[0].clone();
    perturbed.material.young_modulus *= 1.0 + v.perturbation;
    perturbed.name = format!("{}-perturbed", cases[0].name);
    let mut runs = Vec::new();
    for (name, c) in NAMES.iter().zip(&cases) {
        runs.push(run_one(name, c, &out, v.threads, v.quiet, v.force)?);
    }
    runs.push(run_one(
        "1-perturbed",
        &perturbed,
        &out,
        v.threads,
        v.quiet,
        v.force,
    )?);

    // Table 5.
    let (r1, r1a, r2, r2a) = (&runs[0], &runs[1], &runs[2], &runs[3]);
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
    // Per response: Y1, Y1a, Y2, Y2a, Y1/Y1a, Y2/Y2a, their relative difference, and the
    // paper's two ratios with theirs.
    let table: Vec<[f64; 10]> = (0..RESPONSES.len())
        .map(|k| {
            let q1 = r1.responses[k] / r1a.responses[k];
            let q2 = r2.responses[k] / r2a.responses[k];
            [
                r1.responses[k],
                r1a.responses[k],
                r2.responses[k],
                r2a.responses[k],
                q1,
                q2,
                relative_difference(q1, q2),
                PAPER_Y1[k],
                PAPER_Y2[k],
                relative_difference(PAPER_Y1[k], PAPER_Y2[k]),
            ]
        })
        .collect();
    let mut rows = Vec::new();
    for ((name, _, unit), v) in RESPONSES.iter().zip(&table) {
        rows.push(vec![
            name.to_string(),
            unit.to_string(),
            format!("{:.4e}", v[0]),
            format!("{:.4e}", v[1]),
            format!("{:.4e}", v[2]),
            format!("{:.4e}", v[3]),
            format!("{:.6e}", v[4]),
            format!("{:.6e}", v[5]),
            format!("{:.2e}", v[6]),
            format!("{}", v[7]),
            format!("{}", v[8]),
            format!("{:.2e}", v[9]),
        ]);
    }
    let mut csv = csv_line(&strings([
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
    ]));
    for ((name, _, unit), v) in RESPONSES.iter().zip(&table) {
        let mut line = vec![name.to_string(), unit.to_string()];
        line.extend(v.iter().map(|x| format!("{x:e}")));
        csv.push_str(&csv_line(&line));
    }

    // Exactness.
    let ex = [
        exactness(r1, r2, "similar pair"),
        exactness(r1a, r2a, "similar pair"),
        exactness(r1, &runs[4], "sensitivity: E x (1 + perturbation)"),
    ];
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
    let ex_rows: Vec<Vec<String>> = ex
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
    let mut ex_csv = csv_line(&strings([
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
    ]));
    for e in &ex {
        ex_csv.push_str(&csv_line(&[
            e.a.to_string(),
            e.b.to_string(),
            e.what.to_string(),
            format!("{:e}", e.diff.before),
            e.diff.worst_before.to_string(),
            format!("{:e}", e.diff.after),
            e.diff.worst_after.to_string(),
            e.diff.rows_before.to_string(),
            e.diff.rows_after.to_string(),
            format!("{:e}", e.diff.tau_peak),
            format!("{:e}", e.dt_difference),
            e.same_steps.to_string(),
        ]));
    }

    let cond_md: String = conds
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
        v.perturbation
    );
    let md = format!(
        "# The paper's Table 5 for the cases of {}\n\nSimilarity conditions (section 5):\n\n{cond_md}\n{}\nThe paper's eq. 17 asks Y1/Y1a = Y2/Y2a.\n\n## Exactness\n\n{}\n{note}\n",
        v.dir.display(),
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

/// A finished run: its case and its Table 5 responses from summary.json.
struct FinishedRun {
    path: PathBuf,
    case: Case,
    responses: [f64; 7],
}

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
    for (k, (_, key, _)) in RESPONSES.iter().enumerate() {
        responses[k] = json[key].as_f64().ok_or_else(|| {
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
        path: dir.to_path_buf(),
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
    let r1a = &m1[0];
    for r in &m1[1..] {
        let d = material_differences(&r1a.case, &r.case);
        if !d.is_empty() {
            return Err(CliError::Case(format!(
                "{} and {} are not one material (eq. 18 takes sizes of one material 1): {}",
                r1a.path.display(),
                r.path.display(),
                d.join("; ")
            )));
        }
    }
    let c = compare_cases(&r1a.case, &r2a.case, p.tolerance)?;
    if !c.is_similar() {
        return Err(CliError::Case(format!(
            "material 2 at size a ({}) is not similar to material 1 at size a ({}), as eq. 19 requires: {}",
            r2a.path.display(),
            r1a.path.display(),
            broken_summary(&c)
        )));
    }
    let (lf, tf, mf) = factors_between(&r1a.case, &r2a.case);
    if !p.quiet {
        eprintln!(
            "ldem: material 2 at a = material 1 at a with lengths x {lf:.9e}, times x {tf:.9e}, masses x {mf:.9e}"
        );
    }
    // Y2i = (Y1i / Y1a) Y2a for every response.
    let mut predicted = vec![[0.0; 7]; m1.len()];
    for k in 0..7 {
        let y1: Vec<f64> = m1.iter().map(|r| r.responses[k]).collect();
        let y = ldem_scale::predict(&y1, r2a.responses[k]).map_err(|e| {
            CliError::Case(format!("{} of {}: {e}", RESPONSES[k].0, r1a.path.display()))
        })?;
        for (i, x) in y.into_iter().enumerate() {
            predicted[i][k] = x;
        }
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
    for (n, _, u) in RESPONSES {
        header.push(format!("{n} [{u}]"));
    }
    if p.check {
        header.push("largest rel. error".into());
    }
    let mut rows = Vec::new();
    let mut csv = csv_line(&{
        let mut h = strings(["size", "case", "d", "strain_rate", "kind"]);
        h.extend(RESPONSES.iter().map(|r| r.0.to_string()));
        h
    });
    for (i, r1) in m1.iter().enumerate().skip(1) {
        let mut c2 = make_similar(&r1.case, lf, tf, mf)?;
        c2.name = format!("{}-material2", r1.case.name);
        let size = format!(
            "{} ({})",
            char::from(b'a' + (i as u8).min(25)),
            r1.case.name
        );
        let mut row = vec![
            size.clone(),
            c2.name.clone(),
            sci(bar_length(&c2)),
            sci(c2.loading.strain_rate),
        ];
        let mut line = vec![
            size.clone(),
            c2.name.clone(),
            format!("{:e}", bar_length(&c2)),
            format!("{:e}", c2.loading.strain_rate),
            "predicted".to_string(),
        ];
        line.extend(predicted[i].iter().map(|x| format!("{x:e}")));
        csv.push_str(&csv_line(&line));
        row.extend(predicted[i].iter().map(|x| sci(*x)));
        if let (true, Some(o)) = (p.check, &out) {
            full_validate(&c2, &r1.path)?;
            let dir = o.join(&c2.name);
            let t = p.threads.unwrap_or(c2.run.threads as usize);
            if !p.quiet {
                eprintln!("ldem: running {} into {}", c2.name, dir.display());
            }
            let run = commands::run_case(&c2, &dir, t, p.quiet, p.force)?;
            let measured = response_values(&run.responses);
            let errors: Vec<f64> = measured
                .iter()
                .zip(&predicted[i])
                .map(|(m, y)| relative_difference(*m, *y))
                .collect();
            let worst = errors.iter().copied().fold(0.0, f64::max);
            row.push(format!("{worst:.3e}"));
            rows.push(row);
            let mut mrow = vec![
                String::new(),
                "measured".into(),
                String::new(),
                String::new(),
            ];
            mrow.extend(measured.iter().map(|x| sci(*x)));
            mrow.push(String::new());
            rows.push(mrow);
            let mut erow = vec![
                String::new(),
                "rel. error".into(),
                String::new(),
                String::new(),
            ];
            erow.extend(errors.iter().map(|x| format!("{x:.3e}")));
            erow.push(String::new());
            rows.push(erow);
            for (kind, vals) in [("measured", measured.to_vec()), ("relative_error", errors)] {
                let mut l = vec![
                    size.clone(),
                    c2.name.clone(),
                    format!("{:e}", bar_length(&c2)),
                    format!("{:e}", c2.loading.strain_rate),
                    kind.to_string(),
                ];
                l.extend(vals.iter().map(|x| format!("{x:e}")));
                csv.push_str(&csv_line(&l));
            }
        } else {
            rows.push(row);
        }
    }
    println!(
        "eq. 18, Y2i = (Y1i / Y1a) Y2a, with a = {} (material 1) and {} (material 2):",
        r1a.path.display(),
        r2a.path.display()
    );
    print!("{}", text_table(&header, &rows));
    if let Some(o) = &out {
        output::write_atomic(&o.join("prediction.csv"), csv.as_bytes())?;
        let md = format!(
            "# Eq. 18 from {} (material 1 at a) and {} (material 2 at a)\n\n{}",
            r1a.path.display(),
            r2a.path.display(),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A small case of the paper's material 1: 20 x 4 x 4 modules of 0.025 m.
    fn small() -> Case {
        let mut c = Case {
            name: "small".into(),
            ..Case::default()
        };
        c.geometry.modules = [20, 4, 4];
        c.geometry.module_size = 0.025;
        c.output.samples = 100;
        c.output.vtk = false;
        c
    }

    #[test]
    fn inputs_follow_the_case() {
        let mut c = small();
        c.geometry.modules = [20, 4, 5];
        let i = inputs(&c);
        assert_eq!(i.size, 0.5);
        assert_eq!(i.value_of(V_WY), Some(0.2));
        assert_eq!(i.value_of(V_WZ), Some(0.25));
        assert_eq!(i.value_of(V_END), None);
        c.run.end_time = Some(1e-3);
        assert_eq!(inputs(&c).value_of(V_END), Some(1e-3));
        let labels: Vec<String> = ldem_scale::case_groups(&inputs(&c))
            .unwrap()
            .iter()
            .map(|g| g.to_string())
            .collect();
        for l in ["L d^-1", "Wy/d", "Wz/d", "t_ramp epsdot", "t_end epsdot"] {
            assert!(labels.iter().any(|x| x == l), "{l} missing from {labels:?}");
        }
    }

    #[test]
    fn make_scales_every_dimensional_input() {
        let mut c = small();
        c.loading.ramp_time = 1e-5;
        c.run.end_time = Some(1e-3);
        c.run.time_step = Some(1e-7);
        let s = make_similar(&c, 0.25, 0.01, 1.0).unwrap();
        let close = |a: f64, b: f64| relative_difference(a, b) < 1e-14;
        assert!(close(s.geometry.module_size, 0.025 * 0.25));
        assert!(close(s.material.young_modulus, 2e11 * 4.0 * 1e4));
        assert!(close(s.material.density, 1e3 * 64.0));
        assert!(close(s.material.fracture_energy, 1e2 * 1e4));
        assert!(close(s.material.failure_factor, 10.0));
        assert!(close(s.material.damping, 1000.0));
        assert!(close(s.loading.strain_rate, 100.0));
        assert!(close(s.loading.ramp_time, 1e-7));
        assert!(close(s.run.end_time.unwrap(), 1e-5));
        assert!(close(s.run.time_step.unwrap(), 1e-9));
        assert_eq!(s.geometry.modules, c.geometry.modules);
        assert_eq!(s.material.poisson_ratio, c.material.poisson_ratio);
        assert!(compare_cases(&c, &s, 1e-12).unwrap().is_similar());
        let (lf, tf, mf) = factors_between(&c, &s);
        assert!(close(lf, 0.25) && close(tf, 0.01) && close(mf, 1.0));
    }

    #[test]
    fn settings_and_groups_break_similarity() {
        let c = small();
        let mut d = c.clone();
        d.output.samples = 99;
        let k = compare_cases(&c, &d, 1e-9).unwrap();
        assert!(k.groups.is_similar() && !k.is_similar());
        assert_eq!(k.settings[0].0, "output.samples");
        let mut e = c.clone();
        e.geometry.modules = [20, 4, 5];
        let k = compare_cases(&c, &e, 1e-9).unwrap();
        assert!(!k.is_similar());
        assert!(k.groups.group(V_WZ).is_some_and(|g| !g.agrees(1e-9)));
        // end_time in one case only is a setting difference, not an error
        let mut f = c.clone();
        f.run.end_time = Some(1.0);
        assert!(!compare_cases(&c, &f, 1e-9).unwrap().is_similar());
    }

    #[test]
    fn random_fields_enter_the_groups_and_scale() {
        use ldem_case::case::{CorrelationChoice, FieldChoice, GeneratorChoice};
        let mut c = small();
        c.random.seed = Some(7);
        c.random.fracture_energy = Some(FieldChoice {
            cv: 0.2,
            correlation_length: CorrelationLength::One(0.1),
            generator: GeneratorChoice::Poles,
            correlation: CorrelationChoice::Exponential,
        });
        let labels: Vec<String> = ldem_scale::case_groups(&inputs(&c))
            .unwrap()
            .iter()
            .map(|g| g.to_string())
            .collect();
        assert!(labels.iter().any(|l| l == "cv_Gf"), "{labels:?}");
        assert!(labels.iter().any(|l| l == "lcorr_Gf_x d^-1"), "{labels:?}");
        let s = make_similar(&c, 0.25, 0.01, 1.0).unwrap();
        let f = s.random.fracture_energy.as_ref().unwrap();
        assert!(relative_difference(f.correlation_length.per_axis()[1], 0.025) < 1e-15);
        assert!(compare_cases(&c, &s, 1e-12).unwrap().is_similar());
        // a field in one case only, or another correlation length, breaks similarity
        assert!(!compare_cases(&small(), &c, 1e-9).unwrap().is_similar());
        let mut d = c.clone();
        d.random
            .fracture_energy
            .as_mut()
            .unwrap()
            .correlation_length = CorrelationLength::One(0.2);
        let k = compare_cases(&c, &d, 1e-9).unwrap();
        assert!(k.settings.is_empty() && !k.groups.is_similar());
        assert!(!material_differences(&c, &d).is_empty());
    }

    #[test]
    fn history_difference_windows() {
        let tau: Vec<f64> = (0..11).map(|i| i as f64 * 0.1).collect();
        let stress: Vec<f64> = tau
            .iter()
            .map(|t| if *t <= 0.5 { *t } else { 1.0 - t })
            .collect();
        let h = |s: Vec<f64>| DimensionlessHistory {
            tau: tau.clone(),
            values: [
                s,
                vec![0.0; 11],
                vec![0.0; 11],
                vec![0.0; 11],
                vec![0.0; 11],
                vec![0.0; 11],
            ],
        };
        let a = h(stress.clone());
        let mut s2 = stress.clone();
        s2[8] += 0.05;
        let b = h(s2);
        let d = history_difference(&a, &b);
        assert_eq!(d.before, 0.0);
        assert!((d.after - 0.1).abs() < 1e-12, "{}", d.after);
        assert_eq!((d.rows_before, d.rows_after), (6, 5));
        assert_eq!(d.tau_peak, 0.5);
        // interpolation at shifted times
        let mut c = a.clone();
        c.tau = tau.iter().map(|t| t + 0.05).collect();
        assert!(interpolate(&c.tau, &c.values[0], 0.0).is_none());
        assert!((interpolate(&a.tau, &a.values[0], 0.25).unwrap() - 0.25).abs() < 1e-15);
    }

    /// The discrete model is exactly similar: a case and its image in other units agree to
    /// round-off before the collapse; a case with one group broken (Df x 1.1) differs by far
    /// more.
    #[test]
    fn similar_runs_agree_and_broken_ones_do_not() {
        let dir = tempfile::tempdir().unwrap();
        let a = small();
        let b = make_similar(&a, 0.25, 0.01, 1.0).unwrap();
        let mut broken = a.clone();
        broken.material.damping *= 1.1;
        let run = |c: &Case, n: &str| {
            let o = commands::run_case(c, &dir.path().join(n), 1, true, false).unwrap();
            dimensionless(c, &o.rows)
        };
        let (ha, hb, hc) = (run(&a, "a"), run(&b, "b"), run(&broken, "c"));
        let similar = history_difference(&ha, &hb);
        let dissimilar = history_difference(&ha, &hc);
        assert!(similar.rows_before > 10, "{similar:?}");
        assert!(similar.before < 1e-9, "{similar:?}");
        assert!(dissimilar.before > 1e-4, "{dissimilar:?}");
    }
}
