//! Heterogeneity studies: Monte Carlo realizations of a case with random fields (`ldem mc`),
//! the size effect of geometrically similar specimens (`ldem size-effect`) and the rate
//! effect (`ldem rate-effect`), with their statistics, fits and plots.
//!
//! Every realization is one `run_case` on one thread; the realizations run in parallel, and
//! their results are collected in realization order, so a study's outputs do not depend on
//! the number of threads. The seed of realization `k` is
//! `Streams::new(seed).realization_seed(k)` for `ldem mc`; in the size- and rate-effect
//! studies, group `i` (a size or a rate) draws from `Streams::new(seed).realization(i)`, so
//! realization `k` of group `i` has the seed `Streams::new(seed).realization(i)
//! .realization_seed(k)`: independent of the other groups and of `-n`.

use crate::commands::{self, RunOutcome};
use crate::error::CliError;
use ldem_case::case::Case;
use ldem_core::tension::Responses;
use ldem_field::Streams;
use ldem_io::output::write_atomic;
use ldem_io::pictures::write_svg_png;
use ldem_plot::{ErrorBar, LinePlot, LineStyle, Series, error_bar_plot_svg, line_plot_svg};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

// ---------------------------------------------------------------------------------------
// Command-line arguments
// ---------------------------------------------------------------------------------------

/// The options every study shares.
#[derive(clap::Args, Debug)]
pub struct StudyOptions {
    /// Realizations (per size or rate in the size and rate studies).
    #[arg(short = 'n', long = "realizations", value_name = "N")]
    pub n: usize,
    /// Output directory (default: runs/NAME-mc, runs/NAME-size-effect, runs/NAME-rate-effect).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a case value, as for `ldem run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Worker threads, realizations running in parallel (overrides run.threads; 0: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print nothing but errors.
    #[arg(long)]
    pub quiet: bool,
    /// Write into an output directory that is not empty.
    #[arg(long)]
    pub force: bool,
    /// Seed the realizations' seeds derive from (overrides random.seed).
    #[arg(long)]
    pub seed: Option<u64>,
}

#[derive(clap::Args, Debug)]
pub struct McArgs {
    /// The case file (TOML), with its `[random]` fields.
    pub case: PathBuf,
    #[command(flatten)]
    pub study: StudyOptions,
}

#[derive(clap::Args, Debug)]
pub struct SizeEffectArgs {
    /// The case file (TOML): its specimen's shape, material, loading and random fields.
    pub case: PathBuf,
    /// Specimen lengths D along x [m], comma separated; the module size is held fixed, so
    /// each D must give whole module counts (see --round).
    #[arg(long, value_delimiter = ',', required = true, value_name = "D1,D2,...")]
    pub sizes: Vec<f64>,
    /// Round module counts that are not whole to the nearest whole number (and say so)
    /// instead of refusing the size.
    #[arg(long)]
    pub round: bool,
    #[command(flatten)]
    pub study: StudyOptions,
}

#[derive(clap::Args, Debug)]
pub struct RateEffectArgs {
    /// The case file (TOML).
    pub case: PathBuf,
    /// Overall strain rates [1/s], comma separated.
    #[arg(long, value_delimiter = ',', required = true, value_name = "R1,R2,...")]
    pub rates: Vec<f64>,
    #[command(flatten)]
    pub study: StudyOptions,
}

// ---------------------------------------------------------------------------------------
// Statistics
// ---------------------------------------------------------------------------------------

/// `ln Gamma(x)` for `x > 0` (Lanczos, g = 7, 9 terms; relative error about 1e-15).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, &c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Continued fraction of the incomplete beta function (modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=500 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    h
}

/// The regularised incomplete beta function `I_x(a, b)`.
pub fn incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    let front = ln_front.exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    }
}

/// The CDF of Student's t distribution with `dof` degrees of freedom.
pub fn student_t_cdf(t: f64, dof: f64) -> f64 {
    let x = dof / (dof + t * t);
    let tail = 0.5 * incomplete_beta(0.5 * dof, 0.5, x);
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The quantile `t_{p, dof}` of Student's t distribution (`0 < p < 1`, `dof > 0`), by
/// bisection on the CDF; NaN for other arguments.
pub fn student_t_quantile(p: f64, dof: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && dof > 0.0 && dof.is_finite()) {
        return f64::NAN;
    }
    if p < 0.5 {
        return -student_t_quantile(1.0 - p, dof);
    }
    if p == 0.5 {
        return 0.0;
    }
    // Upper bracket: doubled until the CDF passes p.
    let mut hi = 1.0;
    while student_t_cdf(hi, dof) < p && hi < 1e300 {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if student_t_cdf(mid, dof) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-15 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The empirical `p`-quantile of sorted values, interpolated linearly between order
/// statistics (Hyndman and Fan's type 7, the default of R and NumPy).
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let h = (n - 1) as f64 * p.clamp(0.0, 1.0);
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
        }
    }
}

/// Sample statistics of one response over the realizations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stats {
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation (divisor n - 1; NaN for n = 1).
    pub sd: f64,
    /// sd / |mean|.
    pub cv: f64,
    /// Standard error of the mean, sd / sqrt(n).
    pub se: f64,
    /// t_{0.975, n-1}.
    pub t: f64,
    /// mean - t se.
    pub ci_low: f64,
    /// mean + t se.
    pub ci_high: f64,
    /// Empirical 2.5 % quantile.
    pub q025: f64,
    /// Empirical 97.5 % quantile.
    pub q975: f64,
    pub min: f64,
    pub max: f64,
}

/// Mean, spread and 95 % intervals of `v`.
pub fn stats(v: &[f64]) -> Stats {
    let n = v.len();
    let nf = n as f64;
    let constant = n > 0 && v.iter().all(|&x| x == v[0]);
    // Identical values have exactly their value as mean and no spread (a sum would round).
    let mean = if constant {
        v[0]
    } else {
        v.iter().sum::<f64>() / nf
    };
    let sd = if constant && n > 1 {
        0.0
    } else if n > 1 {
        (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (nf - 1.0)).sqrt()
    } else {
        f64::NAN
    };
    let se = sd / nf.sqrt();
    let t = student_t_quantile(0.975, nf - 1.0);
    let mut sorted = v.to_vec();
    sorted.sort_by(f64::total_cmp);
    Stats {
        n,
        mean,
        sd,
        cv: sd / mean.abs(),
        se,
        t,
        ci_low: mean - t * se,
        ci_high: mean + t * se,
        q025: quantile(&sorted, 0.025),
        q975: quantile(&sorted, 0.975),
        min: sorted.first().copied().unwrap_or(f64::NAN),
        max: sorted.last().copied().unwrap_or(f64::NAN),
    }
}

/// An ordinary least-squares line `y = intercept + slope x`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearFit {
    pub intercept: f64,
    pub slope: f64,
    /// Standard errors from the residual variance (NaN with fewer than 3 points).
    pub se_intercept: f64,
    pub se_slope: f64,
    /// Covariance of intercept and slope.
    pub cov: f64,
    /// Points used.
    pub n: usize,
    /// Coefficient of determination.
    pub r2: f64,
}

/// Least squares of `y` on `x`; `None` with fewer than 2 points or no spread in `x`.
pub fn linear_fit(x: &[f64], y: &[f64]) -> Option<LinearFit> {
    let n = x.len().min(y.len());
    if n < 2 {
        return None;
    }
    let nf = n as f64;
    let xm = x[..n].iter().sum::<f64>() / nf;
    let ym = y[..n].iter().sum::<f64>() / nf;
    let sxx: f64 = x[..n].iter().map(|a| (a - xm) * (a - xm)).sum();
    let sxy: f64 = x[..n]
        .iter()
        .zip(&y[..n])
        .map(|(a, b)| (a - xm) * (b - ym))
        .sum();
    let syy: f64 = y[..n].iter().map(|b| (b - ym) * (b - ym)).sum();
    if !(sxx > 0.0 && sxx.is_finite()) {
        return None;
    }
    let slope = sxy / sxx;
    let intercept = ym - slope * xm;
    let ssr: f64 = x[..n]
        .iter()
        .zip(&y[..n])
        .map(|(a, b)| {
            let r = b - intercept - slope * a;
            r * r
        })
        .sum();
    let s2 = if n > 2 { ssr / (nf - 2.0) } else { f64::NAN };
    Some(LinearFit {
        intercept,
        slope,
        se_intercept: (s2 * (1.0 / nf + xm * xm / sxx)).sqrt(),
        se_slope: (s2 / sxx).sqrt(),
        cov: -xm * s2 / sxx,
        n,
        r2: if syy > 0.0 { 1.0 - ssr / syy } else { 1.0 },
    })
}

/// The paper's eq. 5, `Y = Ya lambda^r`, fitted by least squares of `ln Y` on `ln lambda`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerLaw {
    /// The response at lambda = 1.
    pub ya: f64,
    /// The exponent.
    pub r: f64,
    /// Standard error of r.
    pub r_se: f64,
    /// Points used.
    pub n: usize,
}

/// Fits `y = ya lambda^r` to points with `lambda > 0`, `y > 0` (others are left out).
pub fn power_law_fit(lambda: &[f64], y: &[f64]) -> Option<PowerLaw> {
    let (lx, ly): (Vec<f64>, Vec<f64>) = lambda
        .iter()
        .zip(y)
        .filter(|(l, v)| **l > 0.0 && **v > 0.0 && l.is_finite() && v.is_finite())
        .map(|(l, v)| (l.ln(), v.ln()))
        .unzip();
    let f = linear_fit(&lx, &ly)?;
    Some(PowerLaw {
        ya: f.intercept.exp(),
        r: f.slope,
        r_se: f.se_slope,
        n: f.n,
    })
}

/// Bazant's size effect law `sigma_N = B ft / sqrt(1 + D / D0)`, fitted through its linear
/// form `(ft / sigma_N)^2 = 1/B^2 + D / (B^2 D0)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bazant {
    pub b: f64,
    pub b_se: f64,
    /// Transitional size [m]; infinite when the strength does not fall with size.
    pub d0: f64,
    pub d0_se: f64,
    /// The tensile strength used, E eps_p [Pa].
    pub ft: f64,
    /// The regression it comes from.
    pub line: LinearFit,
}

impl Bazant {
    /// sigma_N at size d.
    pub fn at(&self, d: f64) -> f64 {
        self.b * self.ft / (1.0 + d / self.d0).sqrt()
    }
}

/// Fits Bazant's law to sizes `d` and strengths `sigma` (points with sigma <= 0 are left out).
/// Standard errors follow from those of the regression by the delta method.
pub fn bazant_fit(d: &[f64], sigma: &[f64], ft: f64) -> Option<Bazant> {
    let (x, y): (Vec<f64>, Vec<f64>) = d
        .iter()
        .zip(sigma)
        .filter(|(_, s)| **s > 0.0 && s.is_finite())
        .map(|(&d, &s)| (d, (ft / s) * (ft / s)))
        .unzip();
    let line = linear_fit(&x, &y)?;
    let (a, b) = (line.intercept, line.slope);
    if a <= 0.0 {
        return None;
    }
    let bb = 1.0 / a.sqrt();
    let b_se = 0.5 * a.powf(-1.5) * line.se_intercept;
    let (d0, d0_se) = if b > 0.0 {
        let d0 = a / b;
        let rel2 = (line.se_intercept / a).powi(2) + (line.se_slope / b).powi(2)
            - 2.0 * line.cov / (a * b);
        (d0, d0 * rel2.max(0.0).sqrt())
    } else {
        (f64::INFINITY, f64::NAN)
    };
    Some(Bazant {
        b: bb,
        b_se,
        d0,
        d0_se,
        ft,
        line,
    })
}

// ---------------------------------------------------------------------------------------
// Running realizations
// ---------------------------------------------------------------------------------------

/// The responses of a realization, in the order of `realizations.csv`.
pub const RESPONSES: [(&str, &str); 9] = [
    ("sigma_f", "Pa"),
    ("sigma_r", "Pa"),
    ("eps_r", "-"),
    ("eps_max", "-"),
    ("energy_elastic_max", "J"),
    ("energy_kinetic_max", "J"),
    ("energy_fracture_max", "J"),
    ("energy_fracture_final", "J"),
    ("broken_bars", "-"),
];

fn response_values(r: &Responses) -> [f64; 9] {
    [
        r.stress_first_damage,
        r.peak_stress,
        r.strain_at_peak,
        r.strain_at_end,
        r.energy_elastic_max,
        r.energy_kinetic_max,
        r.energy_fracture_max,
        r.energy_fracture_final,
        r.broken_bars as f64,
    ]
}

const SIGMA_R: usize = 1;
const EPS_R: usize = 2;
const ENERGY_FINAL: usize = 7;

/// One realization to run.
struct Job {
    group: usize,
    k: usize,
    seed: u64,
    case: Case,
    dir: PathBuf,
    label: String,
}

/// What a realization gave.
struct Done {
    group: usize,
    k: usize,
    seed: u64,
    values: [f64; 9],
    status: String,
    curve: Vec<(f64, f64)>,
}

fn with_context(e: CliError, ctx: &str) -> CliError {
    match e {
        CliError::Usage(s) => CliError::Usage(format!("{ctx}: {s}")),
        CliError::Case(s) => CliError::Case(format!("{ctx}: {s}")),
        CliError::Numerical(s) => CliError::Numerical(format!("{ctx}: {s}")),
        CliError::Io { path, message } => CliError::Io {
            path,
            message: format!("{message} ({ctx})"),
        },
        CliError::Interrupted { signal, message } => CliError::Interrupted {
            signal,
            message: format!("{ctx}: {message}"),
        },
    }
}

/// The case of one realization: the seed set, no plots, no VTK, no frames.
fn realization_case(base: &Case, seed: u64, name: String) -> Case {
    let mut c = base.clone();
    c.name = name;
    c.random.seed = Some(seed);
    c.output.plots = false;
    c.output.vtk = false;
    c.output.frames = 0;
    c
}

/// Runs the jobs in parallel on `threads` workers (0: one per core), each on one thread, and
/// returns their results in job order. After the first error no new job starts; the error of
/// the first failed job (in job order) is returned.
fn run_jobs(
    jobs: Vec<Job>,
    threads: usize,
    quiet: bool,
    force: bool,
) -> Result<Vec<Done>, CliError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start {threads} threads: {e}")))?;
    let total = jobs.len();
    let done = AtomicUsize::new(0);
    let abort = AtomicBool::new(false);
    let results: Vec<Option<Result<Done, CliError>>> = pool.install(|| {
        jobs.into_par_iter()
            .map(|j| {
                if abort.load(Ordering::Relaxed) {
                    return None;
                }
                let r = commands::run_case(&j.case, &j.dir, 1, true, force);
                let r = match r {
                    Ok(RunOutcome {
                        responses,
                        status,
                        rows,
                        ..
                    }) => {
                        let values = response_values(&responses);
                        if !quiet {
                            let m = done.fetch_add(1, Ordering::Relaxed) + 1;
                            eprintln!(
                                "ldem: [{m}/{total}] {} (seed {}): {status}, sigma_r = {:.4e} Pa at strain {:.4e}, {} bars broken",
                                j.label, j.seed, values[SIGMA_R], values[EPS_R], values[8]
                            );
                        }
                        Ok(Done {
                            group: j.group,
                            k: j.k,
                            seed: j.seed,
                            values,
                            status,
                            curve: rows.iter().map(|s| (s.strain, s.stress)).collect(),
                        })
                    }
                    Err(e) => {
                        abort.store(true, Ordering::Relaxed);
                        Err(with_context(e, &format!("{} (seed {})", j.label, j.seed)))
                    }
                };
                Some(r)
            })
            .collect()
    });
    let mut out = Vec::with_capacity(total);
    let mut first_err = None;
    for r in results {
        match r {
            Some(Ok(d)) => out.push(d),
            Some(Err(e)) if first_err.is_none() => first_err = Some(e),
            _ => {}
        }
    }
    match first_err {
        Some(e) => Err(e),
        None => Ok(out),
    }
}

/// The common start of a study: the case with overrides and the seed, the realization count
/// checked, warnings printed.
fn load_study_case(
    path: &Path,
    set: &[String],
    seed: Option<u64>,
    n: usize,
    quiet: bool,
) -> Result<Case, CliError> {
    if n == 0 {
        return Err(CliError::Usage(
            "-n 0: a study needs at least one realization (-n N, N >= 1; N >= 2 for a spread)"
                .into(),
        ));
    }
    if n > 100_000 {
        return Err(CliError::Usage(format!(
            "-n {n}: at most 100000 realizations"
        )));
    }
    let mut case = ldem_case::load_case(Some(path), set)?;
    if let Some(s) = seed {
        case.random.seed = Some(s);
    }
    let had_seed = case.random.seed.is_some();
    ldem_case::resolve_seed(&mut case);
    if !quiet {
        for w in case.warnings() {
            eprintln!("ldem: warning: {w}");
        }
        if !case.random.is_random() {
            eprintln!(
                "ldem: warning: nothing in the case is random (random.fracture_energy, random.young_modulus and random.coordinate_cv are off): every realization gives the same result"
            );
        } else if !had_seed {
            eprintln!(
                "ldem: random.seed not set: seed {} taken from the clock (recorded in case.toml)",
                ldem_case::seed_of(&case)
            );
        }
    }
    Ok(case)
}

// ---------------------------------------------------------------------------------------
// Formatting
// ---------------------------------------------------------------------------------------

/// Four significant digits.
fn sci(x: f64) -> String {
    if x.is_nan() {
        "—".into()
    } else if x.is_infinite() {
        if x > 0.0 { "∞".into() } else { "-∞".into() }
    } else if x == 0.0 {
        "0".into()
    } else {
        format!("{x:.4e}")
    }
}

/// A CSV number: Rust's shortest round-trip form, `nan` and `inf` as such.
fn num(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{x:e}")
    }
}

fn markdown_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = format!("| {} |\n|", header.join(" | "));
    for _ in header {
        s.push_str("---|");
    }
    s.push('\n');
    for r in rows {
        let _ = writeln!(s, "| {} |", r.join(" | "));
    }
    s
}

fn plot_warning(what: &str, e: impl std::fmt::Display, quiet: bool) {
    if !quiet {
        eprintln!("ldem: warning: {what} not drawn: {e}");
    }
}

fn stats_columns(prefix: &str) -> String {
    format!(
        "{prefix}_mean,{prefix}_sd,{prefix}_cv,{prefix}_ci95_low,{prefix}_ci95_high,{prefix}_q025,{prefix}_q975"
    )
}

fn stats_cells(s: &Stats) -> String {
    format!(
        "{},{},{},{},{},{},{}",
        num(s.mean),
        num(s.sd),
        num(s.cv),
        num(s.ci_low),
        num(s.ci_high),
        num(s.q025),
        num(s.q975)
    )
}

fn seeds_line(case: &Case, n: usize) -> String {
    format!(
        "Seed {} ({} realization{}); realization seeds derive from it through `Streams::realization_seed`.",
        ldem_case::seed_of(case),
        n,
        if n == 1 { "" } else { "s" }
    )
}

/// A description of the case's random fields, for the reports.
fn random_description(case: &Case) -> Vec<String> {
    let mut v = Vec::new();
    for (key, f) in [
        ("fracture_energy (Gf)", &case.random.fracture_energy),
        ("young_modulus (E)", &case.random.young_modulus),
    ] {
        if let Some(f) = f
            && f.cv > 0.0
        {
            let lc = f.correlation_length.per_axis();
            v.push(format!(
                "{key}: Weibull, CV = {}, correlation length {} m, generator {:?}, correlation {:?}",
                f.cv,
                if lc[0] == lc[1] && lc[1] == lc[2] {
                    format!("{}", lc[0])
                } else {
                    format!("[{}, {}, {}]", lc[0], lc[1], lc[2])
                },
                f.generator,
                f.correlation
            ));
        }
    }
    if case.random.coordinate_cv > 0.0 {
        v.push(format!(
            "node coordinates perturbed by N(0,1) x {} x L",
            case.random.coordinate_cv
        ));
    }
    if v.is_empty() {
        v.push("nothing random (every realization is the same)".into());
    }
    v
}

/// The correlation lengths of the case's random fields [m].
fn correlation_lengths(case: &Case) -> Vec<(&'static str, [f64; 3])> {
    let mut v = Vec::new();
    if let Some(f) = &case.random.fracture_energy
        && f.cv > 0.0
    {
        v.push(("Gf", f.correlation_length.per_axis()));
    }
    if let Some(f) = &case.random.young_modulus
        && f.cv > 0.0
    {
        v.push(("E", f.correlation_length.per_axis()));
    }
    v
}

// ---------------------------------------------------------------------------------------
// Mean curve
// ---------------------------------------------------------------------------------------

/// Linear interpolation of a curve with increasing x at `x`; `None` outside it.
fn interpolate(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    let first = curve.first()?;
    let last = curve.last()?;
    if x < first.0 || x > last.0 {
        return None;
    }
    let i = curve.partition_point(|p| p.0 < x);
    if i == 0 {
        return Some(first.1);
    }
    let (a, b) = (curve[i - 1], curve[i.min(curve.len() - 1)]);
    if b.0 == a.0 {
        return Some(b.1);
    }
    Some(a.1 + (x - a.0) / (b.0 - a.0) * (b.1 - a.1))
}

/// The mean stress-strain curve on a common grid of `points` strains from 0 to the largest
/// final strain: (strain, mean, sd, count). Beyond its last row a realization that failed
/// counts with stress 0; one that stopped otherwise is left out there.
fn mean_curve(done: &[Done], points: usize) -> Vec<(f64, f64, f64, usize)> {
    let end = done
        .iter()
        .filter_map(|d| d.curve.last().map(|p| p.0))
        .fold(0.0, f64::max);
    (0..points)
        .map(|i| {
            let x = end * i as f64 / (points - 1) as f64;
            let vals: Vec<f64> = done
                .iter()
                .filter_map(|d| {
                    interpolate(&d.curve, x).or_else(|| {
                        let last = d.curve.last()?;
                        (x > last.0 && d.status == "specimen-failed").then_some(0.0)
                    })
                })
                .collect();
            let n = vals.len();
            if n == 0 {
                return (x, f64::NAN, f64::NAN, 0);
            }
            let m = vals.iter().sum::<f64>() / n as f64;
            let sd = if n > 1 {
                (vals.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1) as f64).sqrt()
            } else {
                f64::NAN
            };
            (x, m, sd, n)
        })
        .collect()
}

/// Makes the grey realization curves of an SVG thin and translucent.
fn thin_grey(svg: String) -> String {
    svg.replace(
        "stroke=\"#7F7F7F\" stroke-width=\"2\"",
        "stroke=\"#7F7F7F\" stroke-width=\"1\" stroke-opacity=\"0.6\"",
    )
}

/// Puts series at chosen palette positions: `(palette index, series)`; the gaps are filled
/// with empty series (drawn as nothing) so that the plot's colours follow the indices.
fn coloured(groups: usize, wanted: Vec<(usize, Series)>) -> Vec<Series> {
    let mut out: Vec<Series> = Vec::new();
    for (colour, s) in wanted {
        while (groups + out.len()) % 10 != colour % 10 {
            out.push(Series::new("", vec![], vec![]));
        }
        out.push(s);
    }
    out
}

const GREY: usize = 7;
const RED: usize = 3;

// ---------------------------------------------------------------------------------------
// ldem mc
// ---------------------------------------------------------------------------------------

/// `ldem mc`.
pub fn mc(a: McArgs) -> Result<(), CliError> {
    let case = load_study_case(
        &a.case,
        &a.study.set,
        a.study.seed,
        a.study.n,
        a.study.quiet,
    )?;
    let out = a
        .study
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-mc", case.name)));
    ldem_io::prepare_out(&out, a.study.force)?;
    write_atomic(&out.join("case.toml"), case.to_toml().as_bytes())?;
    let threads = a.study.threads.unwrap_or(case.run.threads as usize);
    let streams = Streams::new(ldem_case::seed_of(&case));
    let jobs: Vec<Job> = (0..a.study.n)
        .map(|k| {
            let seed = streams.realization_seed(k as u32);
            Job {
                group: 0,
                k,
                seed,
                case: realization_case(&case, seed, format!("{}-k{k:04}", case.name)),
                dir: out.join("realizations").join(format!("k{k:04}")),
                label: format!("realization {k}"),
            }
        })
        .collect();
    let done = run_jobs(jobs, threads, a.study.quiet, a.study.force)?;

    // realizations.csv
    let mut csv = String::from("k,seed,status");
    for (name, _) in RESPONSES {
        csv.push(',');
        csv.push_str(name);
    }
    csv.push('\n');
    for d in &done {
        let _ = write!(csv, "{},{},{}", d.k, d.seed, d.status);
        for v in d.values {
            csv.push(',');
            csv.push_str(&num(v));
        }
        csv.push('\n');
    }
    write_atomic(&out.join("realizations.csv"), csv.as_bytes())?;

    // statistics
    let all: Vec<Stats> = (0..RESPONSES.len())
        .map(|i| stats(&done.iter().map(|d| d.values[i]).collect::<Vec<_>>()))
        .collect();
    let mut csv =
        String::from("response,unit,n,mean,sd,cv,se,t975,ci95_low,ci95_high,q025,q975,min,max\n");
    for ((name, unit), s) in RESPONSES.iter().zip(&all) {
        let _ = writeln!(
            csv,
            "{name},{unit},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.n,
            num(s.mean),
            num(s.sd),
            num(s.cv),
            num(s.se),
            num(s.t),
            num(s.ci_low),
            num(s.ci_high),
            num(s.q025),
            num(s.q975),
            num(s.min),
            num(s.max)
        );
    }
    write_atomic(&out.join("statistics.csv"), csv.as_bytes())?;
    let rows: Vec<Vec<String>> = RESPONSES
        .iter()
        .zip(&all)
        .map(|((name, unit), s)| {
            vec![
                format!("`{name}`"),
                unit.to_string(),
                sci(s.mean),
                sci(s.sd),
                if s.cv.is_finite() {
                    format!("{:.4}", s.cv)
                } else {
                    sci(s.cv)
                },
                format!("[{}, {}]", sci(s.ci_low), sci(s.ci_high)),
                format!("[{}, {}]", sci(s.q025), sci(s.q975)),
                sci(s.min),
                sci(s.max),
            ]
        })
        .collect();
    let unfailed = done
        .iter()
        .filter(|d| d.status != "specimen-failed")
        .count();
    let mut md = format!("# Monte Carlo: {}\n\n", case.name);
    let _ = writeln!(md, "{}\n", seeds_line(&case, a.study.n));
    md.push_str("Random input:\n\n");
    for l in random_description(&case) {
        let _ = writeln!(md, "- {l}");
    }
    md.push('\n');
    md.push_str(&markdown_table(
        &[
            "response",
            "unit",
            "mean",
            "s.d.",
            "CV",
            "95 % interval of the mean",
            "2.5–97.5 % quantiles",
            "min",
            "max",
        ],
        &rows,
    ));
    let _ = writeln!(
        md,
        "\nThe interval of the mean is mean ± t s / sqrt(N) with t = t(0.975, N-1) = {} (Student); the quantiles are empirical (linear interpolation between order statistics, R's type 7).{}",
        sci(all[0].t),
        if unfailed > 0 {
            format!(
                " {unfailed} realization(s) stopped before failing (status in realizations.csv)."
            )
        } else {
            String::new()
        }
    );
    write_atomic(&out.join("statistics.md"), md.as_bytes())?;

    // mean curve and plot
    let mean = mean_curve(&done, 201);
    let mut csv = String::from("strain,stress_mean,stress_sd,realizations\n");
    for &(x, m, s, n) in &mean {
        let _ = writeln!(csv, "{},{},{},{n}", num(x), num(m), num(s));
    }
    write_atomic(&out.join("mean_curve.csv"), csv.as_bytes())?;
    let mut wanted = Vec::new();
    for (i, d) in done.iter().enumerate() {
        let (x, y): (Vec<f64>, Vec<f64>) = d.curve.iter().copied().unzip();
        let label = if i == 0 {
            format!("realizations ({})", done.len())
        } else {
            String::new()
        };
        wanted.push((GREY, Series::new(label, x, y)));
    }
    let mx: Vec<f64> = mean.iter().map(|p| p.0).collect();
    wanted.push((
        RED,
        Series::new("mean", mx.clone(), mean.iter().map(|p| p.1).collect()),
    ));
    if done.len() > 1 {
        wanted.push((
            RED,
            Series::new(
                "mean ± s.d.",
                mx.clone(),
                mean.iter().map(|p| p.1 + p.2).collect(),
            )
            .with_style(LineStyle::Dashed),
        ));
        wanted.push((
            RED,
            Series::new("", mx, mean.iter().map(|p| p.1 - p.2).collect())
                .with_style(LineStyle::Dashed),
        ));
    }
    let plot = LinePlot::new(
        format!("{}: {} realizations and their mean", case.name, done.len()),
        "overall strain [-]",
        "nominal stress [Pa]",
    );
    match line_plot_svg(&plot, &coloured(0, wanted)) {
        Ok(svg) => write_svg_png(&out, "mc_curves", &thin_grey(svg))?,
        Err(e) => plot_warning("mc_curves", e, a.study.quiet),
    }
    if !a.study.quiet {
        let s = &all[SIGMA_R];
        eprintln!(
            "ldem: {} realizations: sigma_r mean {:.4e} Pa, s.d. {:.4e} Pa (CV {:.4}), 95 % interval of the mean [{:.4e}, {:.4e}] Pa; outputs in {}",
            done.len(),
            s.mean,
            s.sd,
            s.cv,
            s.ci_low,
            s.ci_high,
            out.display()
        );
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Groups (sizes or rates)
// ---------------------------------------------------------------------------------------

/// One group of a size- or rate-effect study and its realizations' statistics.
struct Group {
    /// The size D [m] or the rate [1/s].
    x: f64,
    case: Case,
    done: Vec<Done>,
}

impl Group {
    fn column(&self, i: usize) -> Vec<f64> {
        self.done.iter().map(|d| d.values[i]).collect()
    }
    fn stats(&self, i: usize) -> Stats {
        stats(&self.column(i))
    }
    fn section_area(&self) -> f64 {
        let g = &self.case.geometry;
        g.modules[1] as f64 * g.modules[2] as f64 * g.module_size * g.module_size
    }
}

/// Runs N realizations of each case; group i draws from `Streams::new(seed).realization(i)`.
fn run_groups(
    base: &Case,
    cases: Vec<(f64, Case, String)>,
    n: usize,
    out: &Path,
    threads: usize,
    quiet: bool,
    force: bool,
) -> Result<Vec<Group>, CliError> {
    let streams = Streams::new(ldem_case::seed_of(base));
    let mut jobs = Vec::new();
    for (i, (_, c, dir)) in cases.iter().enumerate() {
        let gs = streams.realization(i as u32);
        for k in 0..n {
            let seed = gs.realization_seed(k as u32);
            jobs.push(Job {
                group: i,
                k,
                seed,
                case: realization_case(c, seed, format!("{}-{dir}-k{k:04}", base.name)),
                dir: out.join(dir).join(format!("k{k:04}")),
                label: format!("{dir}, realization {k}"),
            });
        }
    }
    let done = run_jobs(jobs, threads, quiet, force)?;
    let mut groups: Vec<Group> = cases
        .into_iter()
        .map(|(x, case, _)| Group {
            x,
            case,
            done: Vec::new(),
        })
        .collect();
    for d in done {
        groups[d.group].done.push(d);
    }
    Ok(groups)
}

fn group_realizations_csv(groups: &[Group], x_name: &str, extra: bool) -> String {
    let mut csv = format!("{x_name},k,seed,status");
    for (name, _) in RESPONSES {
        csv.push(',');
        csv.push_str(name);
    }
    if extra {
        csv.push_str(",energy_fracture_final_per_area");
    }
    csv.push('\n');
    for g in groups {
        for d in &g.done {
            let _ = write!(csv, "{},{},{},{}", num(g.x), d.k, d.seed, d.status);
            for v in d.values {
                csv.push(',');
                csv.push_str(&num(v));
            }
            if extra {
                csv.push(',');
                csv.push_str(&num(d.values[ENERGY_FINAL] / g.section_area()));
            }
            csv.push('\n');
        }
    }
    csv
}

/// Power-law fits `Y = Ya x^r` of the responses over every realization, with x relative to
/// the first group's.
fn power_fits(groups: &[Group], per_area: bool) -> Vec<(&'static str, Option<PowerLaw>)> {
    let x0 = groups[0].x;
    let mut lx = Vec::new();
    let mut cols: [Vec<f64>; 4] = Default::default();
    for g in groups {
        for d in &g.done {
            lx.push(g.x / x0);
            cols[0].push(d.values[SIGMA_R]);
            cols[1].push(d.values[EPS_R]);
            cols[2].push(d.values[ENERGY_FINAL]);
            cols[3].push(d.values[ENERGY_FINAL] / g.section_area());
        }
    }
    let mut v = vec![
        ("sigma_r", power_law_fit(&lx, &cols[0])),
        ("eps_r", power_law_fit(&lx, &cols[1])),
        ("energy_fracture_final", power_law_fit(&lx, &cols[2])),
    ];
    if per_area {
        v.push((
            "energy_fracture_final_per_area",
            power_law_fit(&lx, &cols[3]),
        ));
    }
    v
}

fn power_rows(fits: &[(&str, Option<PowerLaw>)]) -> Vec<Vec<String>> {
    fits.iter()
        .map(|(name, f)| match f {
            Some(f) => vec![
                format!("`{name}`"),
                sci(f.ya),
                format!("{:.4}", f.r),
                if f.r_se.is_finite() {
                    format!("{:.4}", f.r_se)
                } else {
                    sci(f.r_se)
                },
                f.n.to_string(),
            ],
            None => vec![
                format!("`{name}`"),
                "—".into(),
                "no fit (values not positive, or one group)".into(),
                "—".into(),
                "0".into(),
            ],
        })
        .collect()
}

fn power_csv(fits: &[(&str, Option<PowerLaw>)], out: &mut String) {
    for (name, f) in fits {
        if let Some(f) = f {
            let _ = writeln!(out, "power_law,{name},Ya,{},", num(f.ya));
            let _ = writeln!(out, "power_law,{name},r,{},{}", num(f.r), num(f.r_se));
        }
    }
}

fn check_groups(values: &[f64], what: &str, unit: &str) -> Result<Vec<f64>, CliError> {
    if values.len() < 2 {
        return Err(CliError::Usage(format!(
            "--{what}: give at least two {what}, comma separated (e.g. --{what} 1,2,4)"
        )));
    }
    for &v in values {
        if !(v.is_finite() && v > 0.0) {
            return Err(CliError::Usage(format!(
                "--{what} {v}: every value must be a positive finite number [{unit}]"
            )));
        }
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    if v.windows(2).any(|w| w[0] == w[1]) {
        return Err(CliError::Usage(format!(
            "--{what}: the values must be distinct"
        )));
    }
    Ok(v)
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// The module counts of a specimen of length `d` similar to the case's (module size fixed).
fn similar_modules(
    case: &Case,
    d: f64,
    round: bool,
) -> Result<([u64; 3], Option<String>), CliError> {
    let g = &case.geometry;
    let d_case = ldem_case::specimen::characteristic_size(case);
    let lambda = d / d_case;
    let exact = g.modules.map(|m| m as f64 * lambda);
    let rounded = exact.map(|m| m.round().max(1.0));
    let whole = exact
        .iter()
        .zip(&rounded)
        .all(|(e, r)| (e - r).abs() <= 1e-6 * r.max(1.0));
    let counts = rounded.map(|m| m as u64);
    if whole {
        return Ok((counts, None));
    }
    let step = g.modules[0] / gcd(gcd(g.modules[0], g.modules[1]), g.modules[2]);
    let text = format!(
        "a specimen of size D = {d} m similar to the case's ({} x {} x {} modules of {} m, D = {d_case} m) needs {} x {} x {} modules",
        g.modules[0],
        g.modules[1],
        g.modules[2],
        g.module_size,
        fmt_count(exact[0]),
        fmt_count(exact[1]),
        fmt_count(exact[2]),
    );
    if round {
        Ok((
            counts,
            Some(format!(
                "{text}: rounded to {} x {} x {} (D = {} m; the aspect ratios change slightly)",
                counts[0],
                counts[1],
                counts[2],
                counts[0] as f64 * g.module_size
            )),
        ))
    } else {
        Err(CliError::Usage(format!(
            "--sizes {d}: {text}, not whole numbers. The module size is held fixed, so the sizes must be multiples of {step} x {} m = {} m; or use --round to round the module counts",
            g.module_size,
            step as f64 * g.module_size
        )))
    }
}

fn fmt_count(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// A compact label of a value for directory names.
fn dir_value(x: f64) -> String {
    let s = format!("{x}");
    if s.len() > 12 { format!("{x:e}") } else { s }
}

fn material_lengths(case: &Case) -> (f64, f64) {
    let m = case.material();
    (
        1.0 / (m.failure_factor * m.failure_factor),
        m.fracture_energy / m.young_modulus,
    )
}

// ---------------------------------------------------------------------------------------
// ldem size-effect
// ---------------------------------------------------------------------------------------

/// `ldem size-effect`.
pub fn size_effect(a: SizeEffectArgs) -> Result<(), CliError> {
    let case = load_study_case(
        &a.case,
        &a.study.set,
        a.study.seed,
        a.study.n,
        a.study.quiet,
    )?;
    let sizes = check_groups(&a.sizes, "sizes", "m")?;
    let mut cases = Vec::new();
    let mut notes = Vec::new();
    for &d in &sizes {
        let (modules, note) = similar_modules(&case, d, a.round)?;
        let lambda = modules[0] as f64 / case.geometry.modules[0] as f64;
        let mut c = ldem_case::specimen::scale_specimen(&case, lambda, lambda)?;
        c.geometry.modules = modules;
        c.validate()
            .map_err(|e| with_context(e, &format!("size {d} m")))?;
        if let Some(n) = note {
            if !a.study.quiet {
                eprintln!("ldem: warning: {n}");
            }
            notes.push(n);
        }
        let dd = ldem_case::specimen::characteristic_size(&c);
        cases.push((dd, c, format!("size_D{}m", dir_value(dd))));
    }
    if cases.windows(2).any(|w| w[0].0 == w[1].0) {
        return Err(CliError::Usage(
            "--sizes: two sizes round to the same module counts".into(),
        ));
    }
    let out = a
        .study
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-size-effect", case.name)));
    ldem_io::prepare_out(&out, a.study.force)?;
    write_atomic(&out.join("case.toml"), case.to_toml().as_bytes())?;
    let threads = a.study.threads.unwrap_or(case.run.threads as usize);
    let groups = run_groups(
        &case,
        cases,
        a.study.n,
        &out,
        threads,
        a.study.quiet,
        a.study.force,
    )?;

    write_atomic(
        &out.join("realizations.csv"),
        group_realizations_csv(&groups, "D", true).as_bytes(),
    )?;
    let ft = case.material().young_modulus * case.material().eps_p();
    let d0 = groups[0].x;
    let ref_strength = groups[0].stats(SIGMA_R).mean;

    // size_effect.csv
    let mut csv = format!(
        "D,lambda,modules_x,modules_y,modules_z,section_area,n,{},strength_ratio,{},{},{}\n",
        stats_columns("sigma_r"),
        stats_columns("eps_r"),
        stats_columns("energy_fracture_final"),
        stats_columns("energy_fracture_final_per_area")
    );
    let mut rows = Vec::new();
    for g in &groups {
        let m = g.case.geometry.modules;
        let (s, e, w) = (g.stats(SIGMA_R), g.stats(EPS_R), g.stats(ENERGY_FINAL));
        let area = g.section_area();
        let wa = stats(
            &g.column(ENERGY_FINAL)
                .iter()
                .map(|v| v / area)
                .collect::<Vec<_>>(),
        );
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            num(g.x),
            num(g.x / d0),
            m[0],
            m[1],
            m[2],
            num(area),
            g.done.len(),
            stats_cells(&s),
            num(s.mean / ref_strength),
            stats_cells(&e),
            stats_cells(&w),
            stats_cells(&wa)
        );
        let ci = |s: &Stats| format!("{} [{}, {}]", sci(s.mean), sci(s.ci_low), sci(s.ci_high));
        rows.push(vec![
            format!("{}", g.x),
            format!("{:.4}", g.x / d0),
            format!("{} x {} x {}", m[0], m[1], m[2]),
            g.done.len().to_string(),
            ci(&s),
            format!("{:.4}", s.mean / ref_strength),
            ci(&e),
            ci(&w),
            ci(&wa),
        ]);
    }
    write_atomic(&out.join("size_effect.csv"), csv.as_bytes())?;

    // fits
    let fits = power_fits(&groups, true);
    let (xs, ys): (Vec<f64>, Vec<f64>) = groups
        .iter()
        .flat_map(|g| g.done.iter().map(move |d| (g.x, d.values[SIGMA_R])))
        .unzip();
    // Bazant's law through the means: its linear form (ft / sigma)^2 magnifies the weakest
    // realizations, which would pull a fit over every realization below the means.
    let (mx, my): (Vec<f64>, Vec<f64>) =
        groups.iter().map(|g| (g.x, g.stats(SIGMA_R).mean)).unzip();
    let bazant = bazant_fit(&mx, &my, ft);
    let mut fcsv = String::from("fit,response,parameter,value,standard_error\n");
    power_csv(&fits, &mut fcsv);
    if let Some(b) = &bazant {
        let _ = writeln!(fcsv, "bazant,sigma_r,ft,{},", num(b.ft));
        let _ = writeln!(fcsv, "bazant,sigma_r,B,{},{}", num(b.b), num(b.b_se));
        let _ = writeln!(fcsv, "bazant,sigma_r,D0,{},{}", num(b.d0), num(b.d0_se));
    }
    write_atomic(&out.join("fits.csv"), fcsv.as_bytes())?;

    // size_effect.md
    let (dc1, dc2) = material_lengths(&case);
    let mut md = format!("# Size effect: {}\n\n", case.name);
    let _ = writeln!(
        md,
        "Geometrically similar specimens with the module size held fixed (L = {} m): the module counts scale with D / D_case, D the length along x. {} realizations per size. {}\n",
        case.geometry.module_size,
        a.study.n,
        seeds_line(&case, a.study.n)
    );
    md.push_str("Random input:\n\n");
    for l in random_description(&case) {
        let _ = writeln!(md, "- {l}");
    }
    for n in &notes {
        let _ = writeln!(md, "- {n}");
    }
    md.push_str("\nMeans with their 95 % intervals (mean ± t(0.975, N-1) s / sqrt(N)):\n\n");
    md.push_str(&markdown_table(
        &[
            "D [m]",
            "λ = D / D₁",
            "modules",
            "N",
            "σ_r [Pa]",
            "σ_r / σ_r(D₁)",
            "ε_r [-]",
            "fracture energy [J]",
            "per section area [J/m²]",
        ],
        &rows,
    ));
    md.push_str("\n## Power law (the paper's eq. 5): Y = Ya λ^r\n\nLeast squares of ln Y on ln λ over every realization; Ya is the fitted response at the smallest size D₁.\n\n");
    md.push_str(&markdown_table(
        &["response", "Ya", "r", "standard error of r", "points"],
        &power_rows(&fits),
    ));
    md.push_str("\n## Bažant's size effect law: σ_N = B f_t / sqrt(1 + D / D0)\n\n");
    let _ = writeln!(
        md,
        "f_t = E ε_p = {} Pa (the mean material's). Fitted through the linear form (f_t / σ_N)² = 1/B² + D / (B² D0) by least squares on the mean strengths of the sizes (the linear form magnifies the weakest realizations, so a fit over every realization would fall below the means); the standard errors follow from the regression's residuals by the delta method (none with two sizes, through which the law passes exactly).\n",
        sci(ft)
    );
    match &bazant {
        Some(b) => {
            let _ = writeln!(
                md,
                "- B = {} ± {}\n- D0 = {} ± {} m\n- regression: intercept {} ± {}, slope {} ± {} 1/m, R² = {:.4}\n",
                sci(b.b),
                sci(b.b_se),
                sci(b.d0),
                sci(b.d0_se),
                sci(b.line.intercept),
                sci(b.line.se_intercept),
                sci(b.line.slope),
                sci(b.line.se_slope),
                b.line.r2
            );
            if !b.d0.is_finite() {
                md.push_str("The fitted slope is not positive: the strength does not fall with size over these sizes, and D0 is not defined (infinite: no size effect).\n\n");
            }
        }
        None => md.push_str(
            "No fit (fewer than two positive strengths, or a non-positive intercept).\n\n",
        ),
    }
    md.push_str("## Characteristic lengths\n\n");
    md.push_str(&markdown_table(
        &["length", "value [m]", "D0 / length"],
        &characteristic_rows(&case, dc1, dc2, bazant.map(|b| b.d0)),
    ));
    md.push_str(&format!(
        "\n{}\n",
        d0_comment(
            bazant.map(|b| b.d0),
            dc1,
            dc2,
            &correlation_lengths(&case),
            groups.first().map_or(0.0, |g| g.x),
            groups.last().map_or(0.0, |g| g.x),
            groups.len()
        )
    ));
    write_atomic(&out.join("size_effect.md"), md.as_bytes())?;

    // plot
    let bars: Vec<ErrorBar> = groups
        .iter()
        .map(|g| {
            let s = g.stats(SIGMA_R);
            ErrorBar {
                x: g.x,
                y: s.mean,
                y_low: if s.ci_low.is_finite() {
                    s.ci_low
                } else {
                    s.mean
                },
                y_high: if s.ci_high.is_finite() {
                    s.ci_high
                } else {
                    s.mean
                },
            }
        })
        .collect();
    let (lo, hi) = (sizes_min(&groups) / 1.25, sizes_max(&groups) * 1.25);
    let grid: Vec<f64> = (0..=100)
        .map(|i| lo * (hi / lo).powf(i as f64 / 100.0))
        .collect();
    let mut wanted = Vec::new();
    if let Some(Some(p)) = fits.first().map(|f| f.1) {
        wanted.push((
            1,
            Series::new(
                format!("eq. 5: σ = {} (D/D₁)^{:.3}", sci(p.ya), p.r),
                grid.clone(),
                grid.iter().map(|d| p.ya * (d / d0).powf(p.r)).collect(),
            )
            .with_style(LineStyle::Dashed),
        ));
    }
    if let Some(b) = &bazant
        && b.d0.is_finite()
    {
        wanted.push((
            2,
            Series::new(
                format!("Bažant: B = {:.3}, D0 = {} m", b.b, sci(b.d0)),
                grid.clone(),
                grid.iter().map(|&d| b.at(d)).collect(),
            ),
        ));
    }
    wanted.push((
        GREY,
        Series::new("realizations", xs.clone(), ys.clone()).with_style(LineStyle::Points),
    ));
    let mut plot = LinePlot::new(
        format!(
            "{}: nominal strength against size ({} realizations per size)",
            case.name, a.study.n
        ),
        "specimen length D [m]",
        "nominal strength σ_r [Pa]",
    );
    plot.log_x = true;
    plot.log_y = true;
    let groups_pts = vec![("mean with 95 % interval".to_string(), bars)];
    match error_bar_plot_svg(&plot, &groups_pts, &coloured(1, wanted)) {
        Ok(svg) => write_svg_png(&out, "size_effect", &svg)?,
        Err(e) => plot_warning("size_effect", e, a.study.quiet),
    }
    if !a.study.quiet {
        for g in &groups {
            let s = g.stats(SIGMA_R);
            eprintln!(
                "ldem: D = {} m: sigma_r = {:.4e} Pa, 95 % interval [{:.4e}, {:.4e}] Pa, ratio {:.4}",
                g.x,
                s.mean,
                s.ci_low,
                s.ci_high,
                s.mean / ref_strength
            );
        }
        if let Some(Some(p)) = fits.first().map(|f| f.1) {
            eprintln!("ldem: eq. 5 fit of sigma_r: r = {:.4} ± {:.4}", p.r, p.r_se);
        }
        if let Some(b) = &bazant {
            eprintln!(
                "ldem: Bazant fit: B = {:.4} ± {:.4}, D0 = {:.4e} ± {:.4e} m",
                b.b, b.b_se, b.d0, b.d0_se
            );
        }
        eprintln!("ldem: outputs in {}", out.display());
    }
    Ok(())
}

fn sizes_min(groups: &[Group]) -> f64 {
    groups.iter().map(|g| g.x).fold(f64::INFINITY, f64::min)
}
fn sizes_max(groups: &[Group]) -> f64 {
    groups.iter().map(|g| g.x).fold(0.0, f64::max)
}

fn characteristic_rows(case: &Case, dc1: f64, dc2: f64, d0: Option<f64>) -> Vec<Vec<String>> {
    let ratio = |l: f64| d0.map_or("—".to_string(), |d| sci(d / l));
    let mut rows = vec![
        vec![
            "d_c1 = 1 / Rf² (paper's Table 3)".into(),
            sci(dc1),
            ratio(dc1),
        ],
        vec![
            "d_c2 = Gf / E (paper's Table 3)".into(),
            sci(dc2),
            ratio(dc2),
        ],
        vec![
            "module size L".into(),
            sci(case.geometry.module_size),
            ratio(case.geometry.module_size),
        ],
    ];
    for (name, lc) in correlation_lengths(case) {
        rows.push(vec![
            format!("correlation length of {name} (along x)"),
            sci(lc[0]),
            ratio(lc[0]),
        ]);
    }
    if let Some(d) = d0 {
        rows.push(vec!["fitted D0 (Bažant)".into(), sci(d), "1".into()]);
    }
    rows
}

fn d0_comment(
    d0: Option<f64>,
    dc1: f64,
    dc2: f64,
    lcs: &[(&str, [f64; 3])],
    dmin: f64,
    dmax: f64,
    sizes: usize,
) -> String {
    let Some(d0) = d0.filter(|d| d.is_finite()) else {
        return "No finite D0 was fitted, so there is nothing to compare the characteristic lengths with: over these sizes the strength shows no size effect (as expected of a homogeneous lattice, whose only lengths are the material's d_c1 and d_c2 and the module size, all held fixed).".into();
    };
    let mut s = format!(
        "The fitted transitional size D0 = {} m is {} times d_c1 = 1/Rf² and {} times d_c2 = Gf/E",
        sci(d0),
        sci(d0 / dc1),
        sci(d0 / dc2)
    );
    for (name, lc) in lcs {
        let _ = write!(
            s,
            ", and {} times the correlation length of {name} ({} m)",
            sci(d0 / lc[0]),
            sci(lc[0])
        );
    }
    s.push_str(". ");
    if d0 < dmin {
        s.push_str("D0 lies below the sizes studied: they are on the large-size (LEFM-like, slope -1/2) side of the law. ");
    } else if d0 > dmax {
        s.push_str("D0 lies above the sizes studied: they are on the small-size (strength-theory, flat) side of the law, and D0 is an extrapolation. ");
    } else {
        s.push_str("D0 lies within the sizes studied. ");
    }
    s.push_str("With a random field the strength also falls with size by the weakest-link (statistical) effect, which Bažant's deterministic law does not separate from the energetic one: D0 fitted here mixes both, and is a property of the material together with its field (CV and correlation length), not of the material alone.");
    if sizes == 2 {
        s.push_str(" With two sizes any two-parameter law passes through the two means: use three sizes or more to judge the law's shape.");
    }
    s
}

// ---------------------------------------------------------------------------------------
// ldem rate-effect
// ---------------------------------------------------------------------------------------

/// `ldem rate-effect`.
pub fn rate_effect(a: RateEffectArgs) -> Result<(), CliError> {
    let case = load_study_case(
        &a.case,
        &a.study.set,
        a.study.seed,
        a.study.n,
        a.study.quiet,
    )?;
    let rates = check_groups(&a.rates, "rates", "1/s")?;
    let mut cases = Vec::new();
    for &r in &rates {
        let mut c = case.clone();
        // The ramp is held at the same strain: its time scales with 1 / rate.
        c.loading.ramp_time = case.loading.ramp_time * case.loading.strain_rate / r;
        c.loading.strain_rate = r;
        c.validate()
            .map_err(|e| with_context(e, &format!("rate {r} 1/s")))?;
        cases.push((r, c, format!("rate_{}", dir_value(r))));
    }
    let out = a
        .study
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-rate-effect", case.name)));
    ldem_io::prepare_out(&out, a.study.force)?;
    write_atomic(&out.join("case.toml"), case.to_toml().as_bytes())?;
    let threads = a.study.threads.unwrap_or(case.run.threads as usize);
    let groups = run_groups(
        &case,
        cases,
        a.study.n,
        &out,
        threads,
        a.study.quiet,
        a.study.force,
    )?;
    write_atomic(
        &out.join("realizations.csv"),
        group_realizations_csv(&groups, "strain_rate", false).as_bytes(),
    )?;
    let r0 = groups[0].x;
    let s0 = groups[0].stats(SIGMA_R);
    // DIF and its 95 % interval: delta method on the ratio of two independent means.
    let dif = |g: &Group| -> (f64, f64, f64) {
        let s = g.stats(SIGMA_R);
        let d = s.mean / s0.mean;
        let rel = if std::ptr::eq(g, &groups[0]) {
            s.se / s.mean
        } else {
            ((s.se / s.mean).powi(2) + (s0.se / s0.mean).powi(2)).sqrt()
        };
        let dof = (s.n + if std::ptr::eq(g, &groups[0]) { 0 } else { s0.n }) as f64
            - if std::ptr::eq(g, &groups[0]) {
                1.0
            } else {
                2.0
            };
        let t = student_t_quantile(0.975, dof);
        (d, d * (1.0 - t * rel), d * (1.0 + t * rel))
    };
    let mut csv = format!(
        "strain_rate,theta,n,{},dif,dif_ci95_low,dif_ci95_high,{},{}\n",
        stats_columns("sigma_r"),
        stats_columns("eps_r"),
        stats_columns("energy_fracture_final")
    );
    let mut rows = Vec::new();
    for g in &groups {
        let (s, e, w) = (g.stats(SIGMA_R), g.stats(EPS_R), g.stats(ENERGY_FINAL));
        let (d, dl, dh) = dif(g);
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{}",
            num(g.x),
            num(g.x / r0),
            g.done.len(),
            stats_cells(&s),
            num(d),
            num(dl),
            num(dh),
            stats_cells(&e),
            stats_cells(&w)
        );
        let ci = |s: &Stats| format!("{} [{}, {}]", sci(s.mean), sci(s.ci_low), sci(s.ci_high));
        rows.push(vec![
            format!("{}", g.x),
            format!("{:.4}", g.x / r0),
            g.done.len().to_string(),
            ci(&s),
            format!("{:.4} [{:.4}, {:.4}]", d, dl, dh),
            ci(&e),
            ci(&w),
        ]);
    }
    write_atomic(&out.join("rate_effect.csv"), csv.as_bytes())?;
    let fits = power_fits(&groups, false);
    let mut fcsv = String::from("fit,response,parameter,value,standard_error\n");
    power_csv(&fits, &mut fcsv);
    write_atomic(&out.join("fits.csv"), fcsv.as_bytes())?;

    let mat = case.material();
    let rc1 = mat.failure_factor * mat.failure_factor * mat.wave_speed();
    let rc2 = mat.damping;
    let mut md = format!("# Rate effect: {}\n\n", case.name);
    let _ = writeln!(
        md,
        "One specimen ({} x {} x {} modules of {} m) at several overall strain rates, {} realizations per rate; the velocity ramp is held at the same strain (its time scaled by the case's rate over each rate). {}\n",
        case.geometry.modules[0],
        case.geometry.modules[1],
        case.geometry.modules[2],
        case.geometry.module_size,
        a.study.n,
        seeds_line(&case, a.study.n)
    );
    md.push_str("Random input:\n\n");
    for l in random_description(&case) {
        let _ = writeln!(md, "- {l}");
    }
    md.push_str("\nMeans with their 95 % intervals; the dynamic increase factor DIF is the mean strength over the mean strength at the lowest rate (its interval by the delta method):\n\n");
    md.push_str(&markdown_table(
        &[
            "rate [1/s]",
            "θ = rate / rate₁",
            "N",
            "σ_r [Pa]",
            "DIF",
            "ε_r [-]",
            "fracture energy [J]",
        ],
        &rows,
    ));
    md.push_str("\n## Power law (the paper's eq. 5 with θ): Y = Ya θ^r\n\nLeast squares of ln Y on ln θ over every realization; Ya is the fitted response at the lowest rate.\n\n");
    md.push_str(&markdown_table(
        &["response", "Ya", "r", "standard error of r", "points"],
        &power_rows(&fits),
    ));
    md.push_str("\n## Characteristic strain rates (the paper's Table 3)\n\n");
    md.push_str(&markdown_table(
        &[
            "rate",
            "value [1/s]",
            "lowest rate / it",
            "highest rate / it",
        ],
        &[
            vec![
                "ε̇_c1 = Rf² sqrt(E/ρ)".into(),
                sci(rc1),
                sci(r0 / rc1),
                sci(groups.last().map_or(r0, |g| g.x) / rc1),
            ],
            vec![
                "ε̇_c2 = Df".into(),
                sci(rc2),
                sci(r0 / rc2),
                sci(groups.last().map_or(r0, |g| g.x) / rc2),
            ],
        ],
    ));
    let rmax = groups.last().map_or(r0, |g| g.x);
    let _ = writeln!(md, "\n{}", rate_comment(r0, rmax, rc1, rc2));
    write_atomic(&out.join("rate_effect.md"), md.as_bytes())?;

    // plot: DIF against rate
    let bars: Vec<ErrorBar> = groups
        .iter()
        .map(|g| {
            let (d, dl, dh) = dif(g);
            ErrorBar {
                x: g.x,
                y: d,
                y_low: if dl.is_finite() { dl } else { d },
                y_high: if dh.is_finite() { dh } else { d },
            }
        })
        .collect();
    let (lo, hi) = (r0 / 1.25, rmax * 1.25);
    let grid: Vec<f64> = (0..=100)
        .map(|i| lo * (hi / lo).powf(i as f64 / 100.0))
        .collect();
    let mut wanted = Vec::new();
    if let Some(Some(p)) = fits.first().map(|f| f.1) {
        let scale = p.ya / s0.mean;
        wanted.push((
            1,
            Series::new(
                format!("eq. 5: DIF = {:.3} θ^{:.3}", scale, p.r),
                grid.clone(),
                grid.iter().map(|r| scale * (r / r0).powf(p.r)).collect(),
            )
            .with_style(LineStyle::Dashed),
        ));
    }
    let ys: Vec<f64> = bars
        .iter()
        .flat_map(|b| [b.y_low, b.y_high])
        .filter(|v| v.is_finite())
        .collect();
    let (ylo, yhi) = (
        ys.iter().copied().fold(f64::INFINITY, f64::min),
        ys.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    for (name, rc, colour) in [("ε̇_c1 = Rf² sqrt(E/ρ)", rc1, 4), ("ε̇_c2 = Df", rc2, 5)] {
        if rc >= lo && rc <= hi && ylo.is_finite() {
            wanted.push((
                colour,
                Series::new(name, vec![rc, rc], vec![ylo, yhi]).with_style(LineStyle::Dashed),
            ));
        }
    }
    let mut plot = LinePlot::new(
        format!(
            "{}: dynamic increase factor of the strength ({} realizations per rate)",
            case.name, a.study.n
        ),
        "overall strain rate [1/s]",
        "DIF = σ_r / σ_r(lowest rate) [-]",
    );
    plot.log_x = true;
    let groups_pts = vec![("mean with 95 % interval".to_string(), bars)];
    match error_bar_plot_svg(&plot, &groups_pts, &coloured(1, wanted)) {
        Ok(svg) => write_svg_png(&out, "rate_effect", &svg)?,
        Err(e) => plot_warning("rate_effect", e, a.study.quiet),
    }
    if !a.study.quiet {
        for g in &groups {
            let (d, dl, dh) = dif(g);
            eprintln!(
                "ldem: rate {} 1/s: sigma_r = {:.4e} Pa, DIF {:.4} [{:.4}, {:.4}]",
                g.x,
                g.stats(SIGMA_R).mean,
                d,
                dl,
                dh
            );
        }
        eprintln!("ldem: outputs in {}", out.display());
    }
    Ok(())
}

fn rate_comment(rmin: f64, rmax: f64, rc1: f64, rc2: f64) -> String {
    let side = |rc: f64, name: &str| {
        if rmax < rc {
            format!(
                "all the rates lie below {name} ({:.2e} to {:.2e} of it)",
                rmin / rc,
                rmax / rc
            )
        } else if rmin > rc {
            format!(
                "all the rates lie above {name} ({:.2e} to {:.2e} times it)",
                rmin / rc,
                rmax / rc
            )
        } else {
            format!("the rates span {name}")
        }
    };
    format!(
        "In the paper's terms the rate enters through θ and the two material strain rates: {}; {}. Rates well below both give a quasi-static response (DIF near 1); the strength grows as the rate approaches ε̇_c2 = Df (inertia and damping of the softening zone) and ε̇_c1 (elastic waves over the characteristic length 1/Rf²).",
        side(rc1, "ε̇_c1 = Rf² sqrt(E/ρ)"),
        side(rc2, "ε̇_c2 = Df")
    )
}

// ---------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    #[test]
    fn ln_gamma_known_values() {
        assert!(ln_gamma(1.0).abs() < 1e-14 && ln_gamma(2.0).abs() < 1e-14);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-14);
        // Gamma(5) = 24.
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
        assert!((ln_gamma(10.5) - 1_133_278.388_948_785_6_f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn t_quantiles_match_the_tables() {
        // t(0.975, dof), to the digits of the usual tables (R's qt).
        for (dof, t) in [
            (1.0, 12.706_204_736_174_7),
            (2.0, 4.302_652_729_749_464),
            (4.0, 2.776_445_105_197_799),
            (9.0, 2.262_157_162_798_205),
            (29.0, 2.045_229_642_132_703),
            (1000.0, 1.962_339_080_826_408),
        ] {
            let q = student_t_quantile(0.975, dof);
            assert!(close(q, t, 1e-10), "dof {dof}: {q} vs {t}");
        }
        // dof = 1 is Cauchy: t = tan(pi (p - 1/2)).
        let p = 0.9;
        assert!(close(
            student_t_quantile(p, 1.0),
            (std::f64::consts::PI * (p - 0.5)).tan(),
            1e-10
        ));
        assert!(close(
            student_t_quantile(0.025, 4.0),
            -2.776_445_105_197_799,
            1e-10
        ));
        assert!(student_t_quantile(0.975, 0.0).is_nan());
    }

    #[test]
    fn stats_by_hand() {
        // N = 5: mean 3, s = sqrt(2.5), se = sqrt(0.5), t(0.975, 4) = 2.7764451051977987.
        let s = stats(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(s.n, 5);
        assert!(close(s.mean, 3.0, 1e-15));
        assert!(close(s.sd, 2.5f64.sqrt(), 1e-15));
        assert!(close(s.cv, 2.5f64.sqrt() / 3.0, 1e-15));
        let half = 2.776_445_105_197_799 * 0.5f64.sqrt();
        assert!(close(s.ci_low, 3.0 - half, 1e-10));
        assert!(close(s.ci_high, 3.0 + half, 1e-10));
        // Type 7: h = 4 p; 2.5 % -> 1 + 0.1 = 1.1; 97.5 % -> 4 + 0.9 = 4.9.
        assert!(close(s.q025, 1.1, 1e-14));
        assert!(close(s.q975, 4.9, 1e-14));
        assert_eq!((s.min, s.max), (1.0, 5.0));
        let one = stats(&[2.0]);
        assert_eq!(one.mean, 2.0);
        assert!(one.sd.is_nan() && one.ci_low.is_nan());
    }

    #[test]
    fn linear_fit_by_hand() {
        // y = 1 + 2x with residuals +-0.1: x = 0,1,2,3; y = 1.1, 2.9, 5.1, 6.9.
        let f = linear_fit(&[0.0, 1.0, 2.0, 3.0], &[1.1, 2.9, 5.1, 6.9]).unwrap();
        // Sxx = 5, Sxy = 9.8 -> slope 1.96, intercept 4 - 1.96 * 1.5 = 1.06.
        assert!(close(f.slope, 1.96, 1e-12));
        assert!(close(f.intercept, 1.06, 1e-12));
        // Residuals: 0.04, -0.12, 0.12, -0.04 -> SSR = 0.032, s^2 = 0.016.
        assert!(close(f.se_slope, (0.016f64 / 5.0).sqrt(), 1e-10));
        assert!(close(
            f.se_intercept,
            (0.016f64 * (0.25 + 2.25 / 5.0)).sqrt(),
            1e-10
        ));
        assert!(close(f.cov, -1.5 * 0.016 / 5.0, 1e-10));
        assert!(linear_fit(&[1.0, 1.0], &[1.0, 2.0]).is_none());
    }

    #[test]
    fn power_law_recovers_a_known_exponent() {
        let lambda = [1.0, 2.0, 4.0, 8.0, 16.0];
        let y: Vec<f64> = lambda.iter().map(|l: &f64| 3.5e6 * l.powf(-0.3)).collect();
        let p = power_law_fit(&lambda, &y).unwrap();
        assert!((p.r + 0.3).abs() < 1e-13, "{}", p.r);
        assert!(close(p.ya, 3.5e6, 1e-12));
        assert!(p.r_se < 1e-12);
        assert_eq!(p.n, 5);
    }

    #[test]
    fn bazant_recovers_b_and_d0() {
        let (b, d0, ft): (f64, f64, f64) = (0.8, 0.35, 2.4e6);
        let d = [0.1, 0.2, 0.4, 0.8, 1.6];
        let s: Vec<f64> = d.iter().map(|x| b * ft / (1.0 + x / d0).sqrt()).collect();
        let f = bazant_fit(&d, &s, ft).unwrap();
        assert!(close(f.b, b, 1e-12), "{}", f.b);
        assert!(close(f.d0, d0, 1e-12), "{}", f.d0);
        assert!(f.b_se < 1e-10 && f.d0_se < 1e-10);
        assert!(close(f.at(0.5), b * ft / (1.0 + 0.5 / d0).sqrt(), 1e-12));
        // No size effect: D0 infinite.
        let flat = bazant_fit(&d, &[1e6; 5], ft).unwrap();
        assert!(flat.d0.is_infinite() || flat.d0 > 1e12);
    }

    // The reference values of the next four tests come from numpy 2.4.6 and scipy 1.17.1
    // (Python 3.11.7), by the calls quoted in each, printed with repr (17 significant digits).

    #[test]
    fn power_law_fit_matches_scipy_linregress() {
        let lam = [1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 4.0, 4.0, 8.0];
        let y = [
            3.1e6, 2.8e6, 3.4e6, 2.6e6, 2.9e6, 2.45e6, 2.2e6, 2.5e6, 1.9e6,
        ];
        // scipy.stats.linregress(np.log(lam), np.log(y)): slope, intercept, stderr,
        // intercept_stderr, rvalue**2.
        let (slope, intercept, se_slope, se_intercept, r2) = (
            -0.220_277_513_731_186_43,
            14.946_016_838_088_38,
            0.038_449_990_573_998_81,
            0.039_729_714_282_842_055,
            0.824_212_036_142_268_2,
        );
        // np.polyfit(np.log(lam), np.log(y), 1, cov=True)[1][0, 1]: cov(slope, intercept).
        let cov = -0.001_138_611_135_748_38;
        let p = power_law_fit(&lam, &y).unwrap();
        // Relative tolerance 1e-12 on each (the same least squares, summed in another order).
        assert!(close(p.r, slope, 1e-12), "r {}", p.r);
        assert!(close(p.r_se, se_slope, 1e-12), "r_se {}", p.r_se);
        // np.exp(intercept) = 3097224.1662874063.
        assert!(close(p.ya, 3_097_224.166_287_406_3, 1e-12), "ya {}", p.ya);
        assert_eq!(p.n, 9);
        let (lx, ly): (Vec<f64>, Vec<f64>) =
            lam.iter().zip(&y).map(|(l, v)| (l.ln(), v.ln())).unzip();
        let f = linear_fit(&lx, &ly).unwrap();
        assert!(close(f.intercept, intercept, 1e-12), "{}", f.intercept);
        assert!(
            close(f.se_intercept, se_intercept, 1e-12),
            "{}",
            f.se_intercept
        );
        assert!(close(f.cov, cov, 1e-12), "{}", f.cov);
        assert!(close(f.r2, r2, 1e-12), "{}", f.r2);
        // Points with a non-positive value are left out: the same fit (exactly).
        let (mut lam0, mut y0) = (lam.to_vec(), y.to_vec());
        lam0.push(16.0);
        y0.push(0.0);
        assert_eq!(power_law_fit(&lam0, &y0), Some(p));
    }

    #[test]
    fn bazant_fit_matches_scipy() {
        let ft = 3.0e6;
        let d = [0.1, 0.2, 0.4, 0.8, 1.6];
        let s = [2.61e6, 2.38e6, 2.12e6, 1.71e6, 1.33e6];
        // scipy.stats.linregress(D, (ft / sigma)**2): intercept, intercept_stderr, slope,
        // stderr; np.polyfit(D, (ft / sigma)**2, 1, cov=True)[1][0, 1]: their covariance.
        let (a, a_se, b, b_se, cov) = (
            1.055_130_752_905_673_3,
            0.027_006_616_923_313_163,
            2.516_988_842_686_016_5,
            0.032_702_277_303_345_476,
            -0.000_663_052_143_311_35,
        );
        // scipy.optimize.curve_fit(lambda D, B, D0: 1 / B**2 + D / (B**2 * D0), D,
        //     (ft / sigma)**2, p0=[1, 1], jac=<its analytic Jacobian>, ftol=1e-15, xtol=1e-15,
        //     gtol=1e-15): popt and np.sqrt(np.diag(pcov)). The covariance curve_fit gives the
        // parameters (B, D0) of this linear model is the delta method's of the line's.
        let (bb, d0, bb_se, d0_se) = (
            0.973_524_441_332_57,
            0.419_203_587_640_732_6,
            0.012_458_930_601_797_96,
            0.015_249_284_306_042_08,
        );
        let f = bazant_fit(&d, &s, ft).unwrap();
        // The regression: relative 1e-12 (the same least squares).
        assert!(close(f.line.intercept, a, 1e-12), "{}", f.line.intercept);
        assert!(
            close(f.line.se_intercept, a_se, 1e-12),
            "{}",
            f.line.se_intercept
        );
        assert!(close(f.line.slope, b, 1e-12), "{}", f.line.slope);
        assert!(close(f.line.se_slope, b_se, 1e-12), "{}", f.line.se_slope);
        assert!(close(f.line.cov, cov, 1e-12), "{}", f.line.cov);
        // B and D0: relative 1e-10 (curve_fit's iterations converge to about 1e-12); their
        // standard errors: relative 1e-8 (curve_fit's covariance is taken at its optimum).
        assert!(close(f.b, bb, 1e-10), "B {}", f.b);
        assert!(close(f.d0, d0, 1e-10), "D0 {}", f.d0);
        assert!(close(f.b_se, bb_se, 1e-8), "B se {}", f.b_se);
        assert!(close(f.d0_se, d0_se, 1e-8), "D0 se {}", f.d0_se);
        assert_eq!(f.ft, ft);
    }

    #[test]
    fn t_quantiles_match_scipy() {
        // scipy.stats.t.ppf(p, dof), fractional dof included.
        for (p, dof, t) in [
            (0.975, 1.0, 12.706_204_736_174_694),
            (0.975, 2.0, 4.302_652_729_749_462),
            (0.975, 3.0, 3.182_446_305_283_707_8),
            (0.975, 5.0, 2.570_581_835_636_314_6),
            (0.975, 10.0, 2.228_138_851_986_274),
            (0.975, 30.0, 2.042_272_456_301_237_8),
            (0.975, 100.0, 1.983_971_518_523_551_8),
            (0.95, 7.0, 1.894_578_605_090_006_2),
            (0.995, 4.0, 4.604_094_871_349_992),
            (0.9, 2.5, 1.730_250_928_807_176_6),
            (0.6, 12.0, 0.259_032_745_676_887_33),
        ] {
            let q = student_t_quantile(p, dof);
            // Relative 1e-10: the bisection stops at 1e-15, the incomplete beta is good to
            // about 1e-13.
            assert!(close(q, t, 1e-10), "t({p}, {dof}) = {q}, scipy {t}");
        }
    }

    #[test]
    fn stats_match_scipy() {
        let v = [2.61e6, 2.38e6, 2.12e6, 1.71e6, 1.33e6, 2.05e6, 1.98e6];
        // v.mean(), v.std(ddof=1), scipy.stats.sem(v),
        // scipy.stats.t.interval(0.95, 6, loc=mean, scale=sem),
        // np.quantile(v, 0.025), np.quantile(v, 0.975) (method "linear", type 7).
        let s = stats(&v);
        assert_eq!(s.n, 7);
        // Relative 1e-14 for the sums, 1e-10 for what holds t (see above), 1e-14 for the
        // quantiles (one interpolation).
        assert!(close(s.mean, 2_025_714.285_714_285_7, 1e-14), "{}", s.mean);
        assert!(close(s.sd, 420_747.633_895_392_7, 1e-14), "{}", s.sd);
        assert!(close(s.se, 159_027.657_715_151_38, 1e-14), "{}", s.se);
        assert!(
            close(s.ci_low, 1_636_587.625_391_254_7, 1e-10),
            "{}",
            s.ci_low
        );
        assert!(
            close(s.ci_high, 2_414_840.946_037_316_7, 1e-10),
            "{}",
            s.ci_high
        );
        assert!(close(s.q025, 1_387_000.0, 1e-14), "{}", s.q025);
        assert!(close(s.q975, 2_575_500.0, 1e-14), "{}", s.q975);
    }

    #[test]
    fn quantile_and_interpolation() {
        assert!(quantile(&[], 0.5).is_nan());
        assert_eq!(quantile(&[7.0], 0.025), 7.0);
        assert_eq!(quantile(&[1.0, 3.0], 0.5), 2.0);
        let c = [(0.0, 0.0), (1.0, 2.0), (3.0, 0.0)];
        assert_eq!(interpolate(&c, 0.5), Some(1.0));
        assert_eq!(interpolate(&c, 2.0), Some(1.0));
        assert_eq!(interpolate(&c, 3.0), Some(0.0));
        assert_eq!(interpolate(&c, 3.5), None);
    }

    #[test]
    fn whole_module_counts() {
        let mut case = Case::default();
        case.geometry.modules = [12, 3, 3];
        case.geometry.module_size = 0.02;
        let (m, note) = similar_modules(&case, 0.72, false).unwrap();
        assert_eq!(m, [36, 9, 9]);
        assert!(note.is_none());
        let e = similar_modules(&case, 0.3, false).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("multiples of 4 x 0.02 m"), "{text}");
        assert!(matches!(e, CliError::Usage(_)), "{e}");
        let (m, note) = similar_modules(&case, 0.3, true).unwrap();
        assert_eq!(m, [15, 4, 4]);
        assert!(note.unwrap().contains("rounded"));
    }

    #[test]
    fn coloured_places_series_at_palette_indices() {
        let s = coloured(
            1,
            vec![
                (7, Series::new("a", vec![1.0], vec![1.0])),
                (7, Series::new("b", vec![1.0], vec![1.0])),
                (3, Series::new("c", vec![1.0], vec![1.0])),
            ],
        );
        let pos: Vec<usize> = s
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.label.is_empty())
            .map(|(i, _)| (1 + i) % 10)
            .collect();
        assert_eq!(pos, [7, 7, 3]);
    }
}
