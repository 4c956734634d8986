//! The heterogeneity studies as the command runs them: `ldem mc`, `ldem size-effect`,
//! `ldem rate-effect`. The studies themselves (realizations, seeds, statistics, fits) are
//! `ldem_run::study`; this module reads the arguments, writes each realization's run
//! directory (through a `Recorder` around `ldem_io::RunDir`), and turns the typed results
//! into the study's files: CSV tables, a Markdown report and the pictures.

use crate::error::CliError;
use crate::report::{count, csv_line, markdown_table, num, text_table};
use ldem_case::case::Case;
use ldem_io::RunDir;
use ldem_io::output::write_atomic;
use ldem_io::pictures::write_svg_png;
use ldem_plot::{ErrorBar, LinePlot, LineStyle, Series, error_bar_plot_svg, line_plot_svg};
use ldem_run::study::{
    self, Group, PowerFit, RESPONSES, Realization, RealizationResult, Recorder, RecorderFactory,
};
use ldem_run::{Observer, Response, RunInfo, RunResult, Stats, Step, StopReason};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

// ---------------------------------------------------------------------------------------
// Command-line arguments
// ---------------------------------------------------------------------------------------

/// The options every study shares.
#[derive(clap::Args, Debug, Clone)]
pub struct StudyArgs {
    /// Realizations (per size or rate in the size and rate studies).
    #[arg(
        short = 'n',
        long = "realizations",
        value_name = "N",
        required_unless_present = "resume"
    )]
    pub n: Option<usize>,
    /// Output directory (default: runs/NAME-mc, runs/NAME-size-effect, runs/NAME-rate-effect).
    #[arg(short = 'o', long)]
    pub out: Option<PathBuf>,
    /// Override a case value, as for `ldem run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Worker threads, realizations running in parallel (overrides run.threads; 0: one per core).
    #[arg(short = 'j', long)]
    pub threads: Option<usize>,
    /// Print nothing but errors.
    #[arg(short = 'q', long)]
    pub quiet: bool,
    /// Write into an output directory that is not empty.
    #[arg(short = 'f', long)]
    pub force: bool,
    /// Seed the realizations' seeds derive from (overrides random.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Continue the study in DIR (killed or interrupted): its case and arguments are read
    /// from DIR, only the realizations not yet finished are run (no CASE, -n, --out, --set,
    /// --seed).
    #[arg(
        long,
        value_name = "DIR",
        conflicts_with_all = ["case", "n", "out", "set", "seed", "force"]
    )]
    pub resume: Option<PathBuf>,
}

#[derive(clap::Args, Debug, Clone)]
pub struct McArgs {
    /// The case file (TOML), with its `[random]` fields.
    #[arg(required_unless_present = "resume")]
    pub case: Option<PathBuf>,
    #[command(flatten)]
    pub study: StudyArgs,
}

#[derive(clap::Args, Debug, Clone)]
pub struct SizeEffectArgs {
    /// The case file (TOML): its specimen's shape, material, loading and random fields.
    #[arg(required_unless_present = "resume")]
    pub case: Option<PathBuf>,
    /// Specimen lengths D along x \[m\], comma separated; the module size is held fixed, so
    /// each D must give whole module counts (see --round).
    #[arg(
        long,
        value_delimiter = ',',
        required_unless_present = "resume",
        conflicts_with = "resume",
        value_name = "D1,D2,..."
    )]
    pub sizes: Vec<f64>,
    /// Round module counts that are not whole to the nearest whole number (and say so)
    /// instead of refusing the size.
    #[arg(long, conflicts_with = "resume")]
    pub round: bool,
    #[command(flatten)]
    pub study: StudyArgs,
}

#[derive(clap::Args, Debug, Clone)]
pub struct RateEffectArgs {
    /// The case file (TOML).
    #[arg(required_unless_present = "resume")]
    pub case: Option<PathBuf>,
    /// Overall strain rates \[1/s\], comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        required_unless_present = "resume",
        conflicts_with = "resume",
        value_name = "R1,R2,..."
    )]
    pub rates: Vec<f64>,
    #[command(flatten)]
    pub study: StudyArgs,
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
    if n > study::MAX_REALIZATIONS {
        return Err(CliError::Usage(format!(
            "-n {n}: at most {} realizations",
            study::MAX_REALIZATIONS
        )));
    }
    let mut case = ldem_case::load_case(Some(path), set)?;
    if let Some(s) = seed {
        case.random.seed = Some(s);
        case.validate()?;
    }
    let had_seed = case.random.seed.is_some();
    ldem_case::resolve_seed(&mut case);
    // On the ranks of an MPI job, rank 0's seed (from its clock when the case has none).
    if let Some(sh) = share() {
        let s = (sh.first)(case.random.seed.unwrap_or(u64::MAX));
        case.random.seed = (s != u64::MAX).then_some(s);
    }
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

/// Four significant digits; `—` for what does not exist.
fn sci(x: f64) -> String {
    crate::report::sci(x, 4)
}

/// A value that may not exist (a spread of one realization), as NaN: `nan` in CSV, `—` in
/// Markdown.
fn opt(x: Option<f64>) -> f64 {
    x.unwrap_or(f64::NAN)
}

/// Four decimals, `—` for what does not exist.
fn dec4(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.4}"),
        Some(v) => sci(v),
        None => "—".into(),
    }
}

/// A response's value in a CSV file: counts as integers.
fn value_cell(r: Response, v: f64) -> String {
    if r.is_count() { count(v) } else { num(v) }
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
        num(opt(s.sd)),
        num(opt(s.cv)),
        num(opt(s.ci_low)),
        num(opt(s.ci_high)),
        num(s.q025),
        num(s.q975)
    )
}

/// A mean with its 95 % interval, for the reports.
fn mean_ci(s: &Stats) -> String {
    format!(
        "{} [{}, {}]",
        sci(s.mean),
        sci(opt(s.ci_low)),
        sci(opt(s.ci_high))
    )
}

/// An error bar at the mean and its 95 % interval (the mean alone where none exists).
fn error_bar(x: f64, y: f64, low: Option<f64>, high: Option<f64>) -> ErrorBar {
    ErrorBar {
        x,
        y,
        y_low: low.filter(|v| v.is_finite()).unwrap_or(y),
        y_high: high.filter(|v| v.is_finite()).unwrap_or(y),
    }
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

/// The correlation lengths of the case's random fields \[m\].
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
// Plots
// ---------------------------------------------------------------------------------------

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
// Realizations on disk
// ---------------------------------------------------------------------------------------

/// The run directory of one realization, and its line on standard error when it ends.
struct RealizationDir {
    dir: RunDir,
    label: String,
    seed: u64,
    group: usize,
    k: usize,
    rel: PathBuf,
    journal: Arc<Journal>,
    quiet: bool,
    done: Arc<AtomicUsize>,
    total: usize,
}

impl Observer for RealizationDir {
    fn wants_bar_events(&self) -> bool {
        false
    }
    fn started(&mut self, info: &RunInfo) {
        self.dir.started(info)
    }
    fn step(&mut self, step: &Step<'_>) -> bool {
        self.dir.step(step)
    }
    fn wants_state(&mut self, steps: u64, stopping: bool) -> bool {
        self.dir.wants_state(steps, stopping)
    }
    fn sample(&mut self, row: &ldem_core::experiment::Sample) {
        self.dir.sample(row)
    }
    fn decimate(&mut self, every: u64) {
        self.dir.decimate(every)
    }
}

impl Recorder for RealizationDir {
    fn finish(
        &mut self,
        result: &RunResult,
        b: Option<&ldem_run::ae::BValue>,
    ) -> Result<(), CliError> {
        self.dir
            .conclude(result, || format!("signal {}", crate::signals::received()))?;
        if result.stop_reason.is_complete() {
            // After its run directory is complete: a journaled realization is never run again.
            self.journal
                .record(self.group, self.k, self.seed, &self.rel, result, b)?;
        }
        if !self.quiet && result.stop_reason.is_complete() {
            let m = self.done.fetch_add(1, Ordering::Relaxed) + 1;
            let r = &result.responses;
            eprintln!(
                "ldem: [{m}/{}] {} (seed {}): {}, sigma_r = {:.4e} Pa at strain {:.4e}, {} bars broken",
                self.total,
                self.label,
                self.seed,
                result.stop_reason.name(),
                r.peak_stress,
                r.strain_at_peak,
                r.broken_bars
            );
        }
        Ok(())
    }

    fn failed(&mut self, error: &CliError) {
        self.dir.write_error(error);
    }
}

/// The study's options: each realization's run directory under `out` (written into when
/// `force`), recorded in the study's journal when it ends; the realizations already done;
/// the signals to the stop flag.
fn options(a: &StudyArgs, sd: &StudyDir, total: usize) -> study::StudyOptions {
    let (out, force, quiet) = (sd.out.clone(), a.force || sd.resumed, a.quiet);
    let done = Arc::new(AtomicUsize::new(sd.done.len()));
    let journal = sd.journal.clone();
    let recorder: Arc<RecorderFactory> = Arc::new(move |r: &Realization| {
        r.case.check_memory(ldem_io::available_memory())?;
        let dir = RunDir::create(&out.join(&r.dir), &r.case, force)?;
        Ok(Box::new(RealizationDir {
            dir,
            label: r.label.clone(),
            seed: r.seed,
            group: r.group,
            k: r.k,
            rel: r.dir.clone(),
            journal: journal.clone(),
            quiet,
            done: done.clone(),
            total,
        }) as Box<dyn Recorder>)
    });
    study::StudyOptions {
        threads: a.threads,
        stop: Some(crate::signals::install()),
        recorder: Some(recorder),
        done: sd.done.clone(),
        share: share().map(|s| (s.rank, s.size)),
    }
}

// ---------------------------------------------------------------------------------------
// The study directory: lock, saved arguments, journal
// ---------------------------------------------------------------------------------------

/// File of the study's arguments in its directory.
pub(crate) const STUDY_FILE: &str = "study.toml";
/// File of the journal of finished realizations in a study directory.
const JOURNAL_FILE: &str = "journal.csv";

/// The columns of `journal.csv`: a realization's place, seed, stop reason and directory,
/// then its responses (f64 as the 16 hex digits of their bits, counts as integers), then
/// its b-value (empty cells without one).
const JOURNAL_COLUMNS: &str = "group,k,seed,stop_reason,dir,stress_first_damage,peak_stress,strain_at_peak,strain_at_end,energy_elastic_max,energy_kinetic_max,energy_fracture_max,energy_fracture_final,energy_residual_max,peak_load,displacement_at_peak,kinetic_ratio_at_peak,steps,damaged_bars,broken_bars,b_value,b_se_aki,b_se_shi_bolt,b_mc,b_n";

/// The journal of a study directory: one line per finished realization, appended and
/// flushed to the disk as it ends.
struct Journal {
    path: PathBuf,
    lock: std::sync::Mutex<()>,
}

fn hex(v: f64) -> String {
    format!("{:016x}", v.to_bits())
}

/// The journal's cells of a run's responses: the f64 as the hex digits of their bits, the
/// counts as integers (15 cells, in the order of [`JOURNAL_COLUMNS`]).
pub(crate) fn responses_cells(r: &ldem_core::experiment::Responses) -> String {
    let mut line = String::new();
    for v in r.floats() {
        line.push_str(&hex(v));
        line.push(',');
    }
    let _ = write!(line, "{},{},{}", r.steps, r.damaged_bars, r.broken_bars);
    line
}

/// The journal's cells of a b-value (5 cells, empty without one).
fn b_cells(b: Option<&ldem_run::ae::BValue>) -> String {
    match b {
        Some(b) => format!(
            "{},{},{},{},{}",
            hex(b.b),
            hex(b.se_aki),
            hex(b.se_shi_bolt),
            hex(b.mc),
            b.n
        ),
        None => ",,,,".into(),
    }
}

/// The b-value of 5 journal cells ([`b_cells`]), exactly: `Some(None)` for empty cells,
/// `None` for cells that are not a b-value.
fn b_of(c: &[&str]) -> Option<Option<ldem_run::ae::BValue>> {
    if c.len() != 5 {
        return None;
    }
    if c.iter().all(|x| x.is_empty()) {
        return Some(None);
    }
    let f = |i: usize| u64::from_str_radix(c[i], 16).ok().map(f64::from_bits);
    Some(Some(ldem_run::ae::BValue {
        b: f(0)?,
        se_aki: f(1)?,
        se_shi_bolt: f(2)?,
        mc: f(3)?,
        n: c[4].parse().ok()?,
    }))
}

/// The responses of 15 journal cells ([`responses_cells`]), exactly.
pub(crate) fn responses_of(c: &[&str]) -> Option<ldem_core::experiment::Responses> {
    if c.len() != 15 {
        return None;
    }
    let f = |i: usize| u64::from_str_radix(c[i], 16).ok().map(f64::from_bits);
    Some(ldem_core::experiment::Responses {
        stress_first_damage: f(0)?,
        peak_stress: f(1)?,
        strain_at_peak: f(2)?,
        strain_at_end: f(3)?,
        energy_elastic_max: f(4)?,
        energy_kinetic_max: f(5)?,
        energy_fracture_max: f(6)?,
        energy_fracture_final: f(7)?,
        energy_residual_max: f(8)?,
        peak_load: f(9)?,
        displacement_at_peak: f(10)?,
        kinetic_ratio_at_peak: f(11)?,
        steps: c[12].parse().ok()?,
        damaged_bars: c[13].parse().ok()?,
        broken_bars: c[14].parse().ok()?,
    })
}

/// A complete stop reason from its name.
pub(crate) fn complete_stop(name: &str) -> Option<StopReason> {
    [
        StopReason::SpecimenFailed,
        StopReason::EndTime,
        StopReason::EndStrain,
    ]
    .into_iter()
    .find(|r| r.name() == name)
}

/// Reads a complete journal: the lines after `header` that end with a newline (a line cut
/// by a kill is dropped from the file). Refused if the header is not `header`.
pub(crate) fn read_journal(path: &Path, header: &str) -> Result<Vec<String>, CliError> {
    let text = std::fs::read_to_string(path).map_err(|e| CliError::io(path, e))?;
    let complete = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    if complete.lines().next() != Some(header) {
        return Err(CliError::io(
            path,
            "not the journal of an ldem study (its header differs); start the study again",
        ));
    }
    if complete.len() != text.len() {
        write_atomic(path, complete.as_bytes())?;
    }
    Ok(complete.lines().skip(1).map(str::to_string).collect())
}

impl Journal {
    fn record(
        &self,
        group: usize,
        k: usize,
        seed: u64,
        dir: &Path,
        result: &RunResult,
        b: Option<&ldem_run::ae::BValue>,
    ) -> Result<(), CliError> {
        let line = format!(
            "{group},{k},{seed},{},{},{},{}",
            result.stop_reason.name(),
            dir.to_string_lossy(),
            responses_cells(&result.responses),
            b_cells(b)
        );
        let _guard = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        ldem_io::append_line(&self.path, &line)
    }
}

/// One line of the journal: the group and the realization (its rows read from its
/// `history.csv`), or `None` for a line that is not complete.
fn journal_line(line: &str, out: &Path) -> Option<(usize, RealizationResult)> {
    let c: Vec<&str> = line.split(',').collect();
    if c.len() != JOURNAL_COLUMNS.split(',').count() {
        return None;
    }
    let stop_reason = complete_stop(c[3])?;
    let responses = responses_of(&c[5..20])?;
    let b_value = b_of(&c[20..])?;
    let history = std::fs::read_to_string(out.join(c[4]).join("history.csv")).ok()?;
    let (rows, _) = ldem_io::output::parse_history_csv(&history).ok()?;
    Some((
        c[0].parse().ok()?,
        RealizationResult {
            k: c[1].parse().ok()?,
            seed: c[2].parse().ok()?,
            stop_reason,
            responses,
            rows,
            b_value,
        },
    ))
}

/// A study directory being written: its lock (held while the study runs), its journal, and
/// the realizations a resumed study finished before.
struct StudyDir {
    out: PathBuf,
    /// `None` on the ranks of an MPI job but rank 0 (which holds it).
    _lock: Option<ldem_io::DirLock>,
    journal: Arc<Journal>,
    done: Vec<(usize, RealizationResult)>,
    resumed: bool,
}

impl StudyDir {
    /// A new study directory: prepared (refused if not empty unless `force`), locked, with
    /// its case, its arguments and an empty journal.
    fn create(out: &Path, force: bool, case: &Case, saved: &str) -> Result<StudyDir, CliError> {
        ldem_io::prepare_out(out, force)?;
        let lock = ldem_io::DirLock::acquire(out)?;
        write_atomic(&out.join("case.toml"), case.to_toml().as_bytes())?;
        write_atomic(&out.join(STUDY_FILE), saved.as_bytes())?;
        let path = out.join(JOURNAL_FILE);
        write_atomic(&path, format!("{JOURNAL_COLUMNS}\n").as_bytes())?;
        Ok(StudyDir {
            out: out.to_path_buf(),
            _lock: Some(lock),
            journal: Arc::new(Journal {
                path,
                lock: Default::default(),
            }),
            done: Vec::new(),
            resumed: false,
        })
    }

    /// An existing study directory to continue: locked, the temporary files of a killed
    /// write removed, its journal read (a line cut by a kill is dropped), the realizations it
    /// lists taken as done.
    fn resume(out: &Path, quiet: bool) -> Result<StudyDir, CliError> {
        let lock = ldem_io::DirLock::acquire(out)?;
        ldem_io::output::remove_stale_temporaries(out);
        let mut sd = StudyDir::attach(out, true, quiet)?;
        sd._lock = Some(lock);
        Ok(sd)
    }

    /// The directory another rank of an MPI job holds (its rank 0): its journal to append to
    /// and, for a resumed study, the realizations it lists as done; without its lock.
    fn attach(out: &Path, resumed: bool, quiet: bool) -> Result<StudyDir, CliError> {
        let path = out.join(JOURNAL_FILE);
        if !resumed {
            return Ok(StudyDir {
                out: out.to_path_buf(),
                _lock: None,
                journal: Arc::new(Journal {
                    path,
                    lock: Default::default(),
                }),
                done: Vec::new(),
                resumed: false,
            });
        }
        let lines = read_journal(&path, JOURNAL_COLUMNS)?;
        let mut done: Vec<(usize, RealizationResult)> = Vec::new();
        for line in &lines {
            match journal_line(line, out) {
                Some((g, d)) => {
                    if !done.iter().any(|(h, e)| *h == g && e.k == d.k) {
                        done.push((g, d));
                    }
                }
                None => {
                    if !quiet {
                        eprintln!(
                            "ldem: warning: {}: a line whose realization cannot be read back is run again: {line}",
                            path.display()
                        );
                    }
                }
            }
        }
        Ok(StudyDir {
            out: out.to_path_buf(),
            _lock: None,
            journal: Arc::new(Journal {
                path,
                lock: Default::default(),
            }),
            done,
            resumed: true,
        })
    }
}

/// A study spread over the ranks of an MPI job (`mpi_cmd`): rank `rank` of `size` runs the
/// realizations of its share ([`study::StudyOptions::share`]) into the study directory that
/// rank 0 creates or resumes (and locks); the study's outputs are then rank 0's, from the
/// journal, as `--resume` makes them.
#[derive(Clone, Copy)]
pub(crate) struct Share {
    pub rank: usize,
    pub size: usize,
    /// Whether every rank says `true` (a collective).
    pub all: fn(bool) -> bool,
    /// Rank 0's value (a collective).
    pub first: fn(u64) -> u64,
}

static SHARE: std::sync::Mutex<Option<Share>> = std::sync::Mutex::new(None);
static SHARE_OUT: std::sync::Mutex<Option<PathBuf>> = std::sync::Mutex::new(None);

/// Set while rank 0 of an MPI job makes a study's outputs from its journal (a `--resume` of a
/// study whose every realization is done: nothing to announce).
pub(crate) static OUTPUTS_PASS: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

/// Sets (or clears) the share of this process in a study.
#[cfg_attr(not(feature = "mpi"), allow(dead_code))]
pub(crate) fn set_share(s: Option<Share>) {
    if let Ok(mut g) = SHARE.lock() {
        *g = s;
    }
}

fn share() -> Option<Share> {
    SHARE.lock().ok().and_then(|g| *g)
}

/// The directory of the last study opened with a share.
#[cfg_attr(not(feature = "mpi"), allow(dead_code))]
pub(crate) fn shared_out() -> Option<PathBuf> {
    SHARE_OUT.lock().ok().and_then(|g| g.clone())
}

/// The study directory: created at `out` (with `force`, recording `saved`) or resumed
/// (`resume`; then `force` and `saved` are not used), and locked; with a share, by rank 0
/// alone, the other ranks attaching to it once it exists.
fn open_study_dir(
    resume: Option<&Path>,
    out: &Path,
    force: bool,
    case: &Case,
    saved: &str,
    quiet: bool,
) -> Result<StudyDir, CliError> {
    let open = || match resume {
        Some(dir) => StudyDir::resume(dir, quiet),
        None => StudyDir::create(out, force, case, saved),
    };
    let Some(sh) = share() else {
        return open();
    };
    let dir = resume.unwrap_or(out).to_path_buf();
    if let Ok(mut g) = SHARE_OUT.lock() {
        *g = Some(dir.clone());
    }
    let first = (sh.rank == 0).then(open);
    let ok = first.as_ref().is_none_or(|r| r.is_ok());
    if !(sh.all)(ok) {
        return match first {
            Some(Err(e)) => Err(e),
            _ => Err(CliError::Io {
                path: dir.display().to_string(),
                message: "rank 0 could not open the study directory".into(),
            }),
        };
    }
    match first {
        Some(r) => r,
        None => StudyDir::attach(&dir, resume.is_some(), quiet),
    }
}

/// The arguments of a study as `study.toml` keeps them (floats as text of their shortest
/// round-trip form).
fn saved_args(command: &str, n: usize, values: &[(&str, &[f64])], round: bool) -> String {
    let mut s = format!(
        "# The arguments of this study, for `ldem {command} --resume`; its case is case.toml.\ncommand = \"{command}\"\nrealizations = {n}\nround = {round}\n"
    );
    for (key, v) in values {
        let items: Vec<String> = v.iter().map(|x| format!("\"{x:e}\"")).collect();
        let _ = writeln!(s, "{key} = [{}]", items.join(", "));
    }
    s
}

/// The arguments a study directory keeps: the realizations, the values of `key` (sizes or
/// rates, empty for none) and `round`; refused if it is not a study of `command`.
fn read_saved(dir: &Path, command: &str, key: &str) -> Result<(usize, Vec<f64>, bool), CliError> {
    let t = read_study_file(dir, command)?;
    let p = dir.join(STUDY_FILE);
    let bad = |what: &str| CliError::Case(format!("{}: {what}", p.display()));
    let n = t
        .get("realizations")
        .and_then(|v| v.as_integer())
        .and_then(|n| usize::try_from(n).ok())
        .ok_or_else(|| bad("no realizations"))?;
    let round = t.get("round").and_then(|v| v.as_bool()).unwrap_or(false);
    let values = match t.get(key) {
        None => Vec::new(),
        Some(v) => v
            .as_array()
            .ok_or_else(|| bad(key))?
            .iter()
            .map(|x| x.as_str().and_then(|s| s.parse::<f64>().ok()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| bad(key))?,
    };
    Ok((n, values, round))
}

/// The `study.toml` of a study directory of `command`, refused if there is none or it is
/// another command's.
pub(crate) fn read_study_file(dir: &Path, command: &str) -> Result<toml::Table, CliError> {
    let p = dir.join(STUDY_FILE);
    if !dir.is_dir() {
        return Err(CliError::io(
            dir,
            format!("no such study directory; give one that `ldem {command}` wrote"),
        ));
    }
    let text = std::fs::read_to_string(&p).map_err(|_| {
        CliError::io(
            dir,
            format!(
                "not a study directory (it has no {STUDY_FILE}); give one that `ldem {command}` wrote (a run directory is resumed by `ldem run --resume`)"
            ),
        )
    })?;
    let bad = |what: &str| CliError::Case(format!("{}: {what}", p.display()));
    let t: toml::Table = text.parse().map_err(|e| bad(&format!("{e}")))?;
    let c = t.get("command").and_then(|v| v.as_str()).unwrap_or("");
    if c != command {
        return Err(CliError::Usage(format!(
            "{} is a study of `ldem {c}`: resume it with `ldem {c} --resume {}`",
            dir.display(),
            dir.display()
        )));
    }
    Ok(t)
}

/// The arguments of a `--resume DIR` study: the case from DIR, the output DIR.
fn resumed_args(a: &mut StudyArgs, dir: &Path, n: usize) -> PathBuf {
    a.n = Some(n);
    a.out = Some(dir.to_path_buf());
    dir.join("case.toml")
}

/// Says, for a resumed study, how many realizations are done and how many are left.
fn announce(sd: &StudyDir, total: usize, quiet: bool) {
    if sd.resumed && !quiet && !OUTPUTS_PASS.load(std::sync::atomic::Ordering::Relaxed) {
        let done = sd.done.len().min(total);
        eprintln!(
            "ldem: {}: {done} of {total} realizations finished before; running the {} left",
            sd.out.display(),
            total - done
        );
    }
}

/// An interrupted study exits with the signal that stopped it.
fn with_signal(e: CliError) -> CliError {
    match e {
        CliError::Interrupted { signal: 0, message } => CliError::Interrupted {
            signal: crate::signals::received(),
            message: format!(
                "{message}; the finished ones are kept, and `--resume DIR` continues the study"
            ),
        },
        e => e,
    }
}

// ---------------------------------------------------------------------------------------
// ldem mc
// ---------------------------------------------------------------------------------------

/// `realizations.csv`: one row per realization, `x_name` the group's value first if given.
fn realizations_csv(
    groups: &[(Option<f64>, &Group)],
    x_name: Option<&str>,
    per_area: bool,
) -> String {
    let mut csv = String::new();
    if let Some(x) = x_name {
        csv.push_str(x);
        csv.push(',');
    }
    csv.push_str("k,seed,stop_reason");
    for r in RESPONSES {
        csv.push(',');
        csv.push_str(r.key());
    }
    if per_area {
        csv.push_str(",energy_fracture_final_per_area");
    }
    csv.push_str(",b_value,b_value_se");
    csv.push('\n');
    for (x, g) in groups {
        for d in &g.realizations {
            if let Some(x) = x {
                let _ = write!(csv, "{},", num(*x));
            }
            let _ = write!(csv, "{},{},{}", d.k, d.seed, d.stop_reason.name());
            for r in RESPONSES {
                csv.push(',');
                csv.push_str(&value_cell(r, d.value(r)));
            }
            if per_area {
                csv.push(',');
                csv.push_str(&num(
                    d.value(Response::EnergyFractureFinal) / g.section_area()
                ));
            }
            match d.b_value {
                Some(b) => {
                    let _ = write!(csv, ",{},{}", num(b.b), num(b.se_aki));
                }
                None => csv.push_str(",,"),
            }
            csv.push('\n');
        }
    }
    csv
}

/// A line of `statistics.csv`; `cell` formats the minimum and the maximum.
fn statistics_line(key: &str, unit: &str, s: &Stats, cell: impl Fn(f64) -> String) -> String {
    csv_line(&[
        key.to_string(),
        unit.to_string(),
        s.n.to_string(),
        num(s.mean),
        num(opt(s.sd)),
        num(opt(s.cv)),
        num(opt(s.se)),
        num(opt(s.t)),
        num(opt(s.ci_low)),
        num(opt(s.ci_high)),
        num(s.q025),
        num(s.q975),
        cell(s.min),
        cell(s.max),
    ])
}

/// A row of the table of `statistics.md`.
fn statistics_row(name: String, unit: &str, s: &Stats) -> Vec<String> {
    vec![
        name,
        unit.to_string(),
        sci(s.mean),
        sci(opt(s.sd)),
        dec4(s.cv),
        format!("[{}, {}]", sci(opt(s.ci_low)), sci(opt(s.ci_high))),
        format!("[{}, {}]", sci(s.q025), sci(s.q975)),
        sci(s.min),
        sci(s.max),
    ]
}

fn unfailed(realizations: &[RealizationResult]) -> usize {
    realizations
        .iter()
        .filter(|d| d.stop_reason != StopReason::SpecimenFailed)
        .count()
}

/// `ldem mc`.
pub fn mc(mut a: McArgs) -> Result<(), CliError> {
    let resume = a.study.resume.clone();
    let case_path = match &resume {
        Some(dir) => {
            let (n, _, _) = read_saved(dir, "mc", "")?;
            resumed_args(&mut a.study, dir, n)
        }
        None => a.case.clone().unwrap_or_default(),
    };
    let n = a.study.n.unwrap_or(0);
    let case = load_study_case(&case_path, &a.study.set, a.study.seed, n, a.study.quiet)?;
    let out = a
        .study
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-mc", case.name)));
    let sd = open_study_dir(
        resume.as_deref(),
        &out,
        a.study.force,
        &case,
        &saved_args("mc", n, &[], false),
        a.study.quiet,
    )?;
    announce(&sd, n, a.study.quiet);
    let mc = study::monte_carlo(&case, n, &options(&a.study, &sd, n)).map_err(with_signal)?;
    let done = mc.realizations();

    write_atomic(
        &out.join("realizations.csv"),
        realizations_csv(&[(None, &mc.group)], None, false).as_bytes(),
    )?;

    // statistics
    let mut csv =
        String::from("response,unit,n,mean,sd,cv,se,t975,ci95_low,ci95_high,q025,q975,min,max\n");
    for r in RESPONSES {
        csv.push_str(&statistics_line(r.key(), r.unit(), mc.stats(r), |v| {
            value_cell(r, v)
        }));
    }
    let bs = mc.group.b_value_stats();
    csv.push_str(&statistics_line("b_value", "-", &bs, num));
    write_atomic(&out.join("statistics.csv"), csv.as_bytes())?;
    let mut rows: Vec<Vec<String>> = RESPONSES
        .iter()
        .map(|&r| statistics_row(format!("`{}`", r.key()), r.unit(), mc.stats(r)))
        .collect();
    rows.push(statistics_row(
        format!("`b_value` ({} of {n})", bs.n),
        "-",
        &bs,
    ));
    let unfailed = unfailed(done);
    let mut md = format!("# Monte Carlo: {}\n\n", case.name);
    let _ = writeln!(md, "{}\n", seeds_line(&mc.case, n));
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
        "\nThe interval of the mean is mean ± t s / sqrt(N) with t = t(0.975, N-1) = {} (Student; none with N = 1); the quantiles are empirical (linear interpolation between order statistics, R's type 7).{}",
        sci(opt(mc.stats(RESPONSES[0]).t)),
        if unfailed > 0 {
            format!(
                " {unfailed} realization(s) stopped before failing (stop_reason in realizations.csv)."
            )
        } else {
            String::new()
        }
    );
    write_atomic(&out.join("statistics.md"), md.as_bytes())?;

    // mean curve and plot
    let mean = &mc.mean_curve;
    let mut csv = String::from("strain,stress_mean,stress_sd,realizations\n");
    for p in mean {
        let _ = writeln!(
            csv,
            "{},{},{},{}",
            num(p.strain),
            num(opt(p.mean)),
            num(opt(p.sd)),
            p.realizations
        );
    }
    write_atomic(&out.join("mean_curve.csv"), csv.as_bytes())?;
    let mut wanted = Vec::new();
    for (i, d) in done.iter().enumerate() {
        let (x, y): (Vec<f64>, Vec<f64>) = d.curve().into_iter().unzip();
        let label = if i == 0 {
            format!("realizations ({})", done.len())
        } else {
            String::new()
        };
        wanted.push((GREY, Series::new(label, x, y)));
    }
    let mx: Vec<f64> = mean.iter().map(|p| p.strain).collect();
    let my: Vec<f64> = mean.iter().map(|p| opt(p.mean)).collect();
    let msd: Vec<f64> = mean.iter().map(|p| opt(p.sd)).collect();
    wanted.push((RED, Series::new("mean", mx.clone(), my.clone())));
    if done.len() > 1 {
        wanted.push((
            RED,
            Series::new(
                "mean ± s.d.",
                mx.clone(),
                my.iter().zip(&msd).map(|(m, s)| m + s).collect(),
            )
            .with_style(LineStyle::Dashed),
        ));
        wanted.push((
            RED,
            Series::new("", mx, my.iter().zip(&msd).map(|(m, s)| m - s).collect())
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
        let s = mc.stats(Response::SigmaR);
        eprintln!(
            "ldem: {} realizations: sigma_r mean {:.4e} Pa, s.d. {:.4e} Pa (CV {:.4}), 95 % interval of the mean [{:.4e}, {:.4e}] Pa; outputs in {}",
            done.len(),
            s.mean,
            opt(s.sd),
            opt(s.cv),
            opt(s.ci_low),
            opt(s.ci_high),
            out.display()
        );
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Fits
// ---------------------------------------------------------------------------------------

fn power_rows(fits: &[PowerFit]) -> Vec<Vec<String>> {
    fits.iter()
        .map(|p| match &p.fit {
            Some(f) => vec![
                format!("`{}`", p.key),
                sci(f.ya),
                format!("{:.4}", f.r),
                dec4(f.r_se),
                f.n.to_string(),
            ],
            None => vec![
                format!("`{}`", p.key),
                "—".into(),
                "no fit (values not positive, or one group)".into(),
                "—".into(),
                "0".into(),
            ],
        })
        .collect()
}

fn power_csv(fits: &[PowerFit], out: &mut String) {
    for p in fits {
        if let Some(f) = &p.fit {
            let _ = writeln!(out, "power_law,{},Ya,{},", p.key, num(f.ya));
            let _ = writeln!(
                out,
                "power_law,{},r,{},{}",
                p.key,
                num(f.r),
                num(opt(f.r_se))
            );
        }
    }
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
pub fn size_effect(mut a: SizeEffectArgs) -> Result<(), CliError> {
    let resume = a.study.resume.clone();
    let case_path = match &resume {
        Some(dir) => {
            let (n, sizes, round) = read_saved(dir, "size-effect", "sizes")?;
            a.sizes = sizes;
            a.round = round;
            resumed_args(&mut a.study, dir, n)
        }
        None => a.case.clone().unwrap_or_default(),
    };
    let n = a.study.n.unwrap_or(0);
    let case = load_study_case(&case_path, &a.study.set, a.study.seed, n, a.study.quiet)?;
    let cases = study::size_cases(&case, &a.sizes, a.round)?;
    if !a.study.quiet {
        for n in cases.iter().filter_map(|c| c.note.as_ref()) {
            eprintln!("ldem: warning: {n}");
        }
    }
    let out = a
        .study
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-size-effect", case.name)));
    let sd = open_study_dir(
        resume.as_deref(),
        &out,
        a.study.force,
        &case,
        &saved_args("size-effect", n, &[("sizes", &a.sizes)], a.round),
        a.study.quiet,
    )?;
    let total = cases.len() * n;
    announce(&sd, total, a.study.quiet);
    let se = study::size_effect(&case, &a.sizes, a.round, n, &options(&a.study, &sd, total))
        .map_err(with_signal)?;
    let sizes = &se.sizes;
    let groups: Vec<(Option<f64>, &Group)> = sizes.iter().map(|s| (Some(s.d), &s.group)).collect();
    write_atomic(
        &out.join("realizations.csv"),
        realizations_csv(&groups, Some("D"), true).as_bytes(),
    )?;
    let ft = se.ft;
    let d0 = sizes[0].d;

    // size_effect.csv
    let mut csv = format!(
        "D,lambda,modules_x,modules_y,modules_z,section_area,n,{},strength_ratio,{},{},{},b_value_n,{}\n",
        stats_columns("sigma_r"),
        stats_columns("eps_r"),
        stats_columns("energy_fracture_final"),
        stats_columns("energy_fracture_final_per_area"),
        stats_columns("b_value")
    );
    let mut rows = Vec::new();
    for z in sizes {
        let g = &z.group;
        let m = z.modules;
        let (s, e, w) = (
            g.stats(Response::SigmaR),
            g.stats(Response::EpsR),
            g.stats(Response::EnergyFractureFinal),
        );
        let (area, wa) = (z.section_area, &z.energy_per_area);
        let bs = g.b_value_stats();
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            num(z.d),
            num(z.lambda),
            m[0],
            m[1],
            m[2],
            num(area),
            g.realizations.len(),
            stats_cells(s),
            num(z.strength_ratio),
            stats_cells(e),
            stats_cells(w),
            stats_cells(wa),
            bs.n,
            stats_cells(&bs)
        );
        rows.push(vec![
            format!("{}", z.d),
            format!("{:.4}", z.lambda),
            format!("{} x {} x {}", m[0], m[1], m[2]),
            g.realizations.len().to_string(),
            mean_ci(s),
            format!("{:.4}", z.strength_ratio),
            mean_ci(e),
            mean_ci(w),
            mean_ci(wa),
            if bs.n > 0 {
                format!("{} ({})", mean_ci(&bs), bs.n)
            } else {
                "—".into()
            },
        ]);
    }
    write_atomic(&out.join("size_effect.csv"), csv.as_bytes())?;

    // fits
    let fits = &se.power_laws;
    let (xs, ys): (Vec<f64>, Vec<f64>) = sizes
        .iter()
        .flat_map(|z| {
            z.group
                .values(Response::SigmaR)
                .into_iter()
                .map(move |v| (z.d, v))
        })
        .unzip();
    let bazant = se.bazant;
    let mut fcsv = String::from("fit,response,parameter,value,standard_error\n");
    power_csv(fits, &mut fcsv);
    if let Some(b) = &bazant {
        let _ = writeln!(fcsv, "bazant,sigma_r,ft,{},", num(b.ft));
        let _ = writeln!(fcsv, "bazant,sigma_r,B,{},{}", num(b.b), num(opt(b.b_se)));
        let _ = writeln!(
            fcsv,
            "bazant,sigma_r,D0,{},{}",
            num(b.d0),
            num(opt(b.d0_se))
        );
    }
    write_atomic(&out.join("fits.csv"), fcsv.as_bytes())?;

    // size_effect.md
    let (dc1, dc2) = material_lengths(&case);
    let mut md = format!("# Size effect: {}\n\n", case.name);
    let _ = writeln!(
        md,
        "Geometrically similar specimens with the module size held fixed (L = {} m): the module counts scale with D / D_case, D the length along x. {} realizations per size. {}\n",
        case.geometry.module_size,
        n,
        seeds_line(&case, n)
    );
    md.push_str("Random input:\n\n");
    for l in random_description(&case) {
        let _ = writeln!(md, "- {l}");
    }
    for n in &se.notes {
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
            "AE b-value (realizations with one)",
        ],
        &rows,
    ));
    md.push_str("\n## Power law (the paper's eq. 5): Y = Ya λ^r\n\nLeast squares of ln Y on ln λ over every realization; Ya is the fitted response at the smallest size D₁.\n\n");
    md.push_str(&markdown_table(
        &["response", "Ya", "r", "standard error of r", "points"],
        &power_rows(fits),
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
                sci(opt(b.b_se)),
                sci(b.d0),
                sci(opt(b.d0_se)),
                sci(b.line.intercept),
                sci(opt(b.line.se_intercept)),
                sci(b.line.slope),
                sci(opt(b.line.se_slope)),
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
            sizes.first().map_or(0.0, |z| z.d),
            sizes.last().map_or(0.0, |z| z.d),
            sizes.len()
        )
    ));
    write_atomic(&out.join("size_effect.md"), md.as_bytes())?;

    // plot
    let bars: Vec<ErrorBar> = sizes
        .iter()
        .map(|z| {
            let s = z.group.stats(Response::SigmaR);
            error_bar(z.d, s.mean, s.ci_low, s.ci_high)
        })
        .collect();
    let (lo, hi) = (
        sizes.iter().map(|z| z.d).fold(f64::INFINITY, f64::min) / 1.25,
        sizes.iter().map(|z| z.d).fold(0.0, f64::max) * 1.25,
    );
    let grid: Vec<f64> = (0..=100)
        .map(|i| lo * (hi / lo).powf(i as f64 / 100.0))
        .collect();
    let mut wanted = Vec::new();
    if let Some(p) = fits.first().and_then(|f| f.fit) {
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
            case.name, n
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
        let rows: Vec<Vec<String>> = sizes
            .iter()
            .map(|z| {
                let s = z.group.stats(Response::SigmaR);
                vec![
                    format!("{}", z.d),
                    format!("{:.4e}", s.mean),
                    format!("[{}, {}]", sci(opt(s.ci_low)), sci(opt(s.ci_high))),
                    format!("{:.4}", z.strength_ratio),
                ]
            })
            .collect();
        for line in text_table(&["D [m]", "sigma_r [Pa]", "95 % interval", "ratio"], &rows).lines()
        {
            eprintln!("ldem: {line}");
        }
        if let Some(p) = fits.first().and_then(|f| f.fit) {
            eprintln!(
                "ldem: eq. 5 fit of sigma_r: r = {:.4} ± {:.4}",
                p.r,
                opt(p.r_se)
            );
        }
        if let Some(b) = &bazant {
            eprintln!(
                "ldem: Bazant fit: B = {:.4} ± {:.4}, D0 = {:.4e} ± {:.4e} m",
                b.b,
                opt(b.b_se),
                b.d0,
                opt(b.d0_se)
            );
        }
        eprintln!("ldem: outputs in {}", out.display());
    }
    Ok(())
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
pub fn rate_effect(mut a: RateEffectArgs) -> Result<(), CliError> {
    let resume = a.study.resume.clone();
    let case_path = match &resume {
        Some(dir) => {
            let (n, rates, _) = read_saved(dir, "rate-effect", "rates")?;
            a.rates = rates;
            resumed_args(&mut a.study, dir, n)
        }
        None => a.case.clone().unwrap_or_default(),
    };
    let n = a.study.n.unwrap_or(0);
    let case = load_study_case(&case_path, &a.study.set, a.study.seed, n, a.study.quiet)?;
    let cases = study::rate_cases(&case, &a.rates)?;
    let out = a
        .study
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-rate-effect", case.name)));
    let sd = open_study_dir(
        resume.as_deref(),
        &out,
        a.study.force,
        &case,
        &saved_args("rate-effect", n, &[("rates", &a.rates)], false),
        a.study.quiet,
    )?;
    let total = cases.len() * n;
    announce(&sd, total, a.study.quiet);
    let re = study::rate_effect(&case, &a.rates, n, &options(&a.study, &sd, total))
        .map_err(with_signal)?;
    let rates = &re.rates;
    let groups: Vec<(Option<f64>, &Group)> =
        rates.iter().map(|r| (Some(r.rate), &r.group)).collect();
    write_atomic(
        &out.join("realizations.csv"),
        realizations_csv(&groups, Some("strain_rate"), false).as_bytes(),
    )?;
    let r0 = rates[0].rate;
    let s0 = *rates[0].group.stats(Response::SigmaR);
    let mut csv = format!(
        "strain_rate,theta,n,{},dif,dif_ci95_low,dif_ci95_high,{},{}\n",
        stats_columns("sigma_r"),
        stats_columns("eps_r"),
        stats_columns("energy_fracture_final")
    );
    let mut rows = Vec::new();
    for z in rates {
        let g = &z.group;
        let (s, e, w) = (
            g.stats(Response::SigmaR),
            g.stats(Response::EpsR),
            g.stats(Response::EnergyFractureFinal),
        );
        let d = z.dif;
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{}",
            num(z.rate),
            num(z.theta),
            g.realizations.len(),
            stats_cells(s),
            num(d.value),
            num(opt(d.ci_low)),
            num(opt(d.ci_high)),
            stats_cells(e),
            stats_cells(w)
        );
        rows.push(vec![
            format!("{}", z.rate),
            format!("{:.4}", z.theta),
            g.realizations.len().to_string(),
            mean_ci(s),
            format!("{:.4} [{}, {}]", d.value, dec4(d.ci_low), dec4(d.ci_high)),
            mean_ci(e),
            mean_ci(w),
        ]);
    }
    write_atomic(&out.join("rate_effect.csv"), csv.as_bytes())?;
    let fits = &re.power_laws;
    let mut fcsv = String::from("fit,response,parameter,value,standard_error\n");
    power_csv(fits, &mut fcsv);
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
        n,
        seeds_line(&case, n)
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
        &power_rows(fits),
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
                sci(rates.last().map_or(r0, |z| z.rate) / rc1),
            ],
            vec![
                "ε̇_c2 = Df".into(),
                sci(rc2),
                sci(r0 / rc2),
                sci(rates.last().map_or(r0, |z| z.rate) / rc2),
            ],
        ],
    ));
    let rmax = rates.last().map_or(r0, |z| z.rate);
    let _ = writeln!(md, "\n{}", rate_comment(r0, rmax, rc1, rc2));
    write_atomic(&out.join("rate_effect.md"), md.as_bytes())?;

    // plot: DIF against rate
    let bars: Vec<ErrorBar> = rates
        .iter()
        .map(|z| error_bar(z.rate, z.dif.value, z.dif.ci_low, z.dif.ci_high))
        .collect();
    let (lo, hi) = (r0 / 1.25, rmax * 1.25);
    let grid: Vec<f64> = (0..=100)
        .map(|i| lo * (hi / lo).powf(i as f64 / 100.0))
        .collect();
    let mut wanted = Vec::new();
    if let Some(p) = fits.first().and_then(|f| f.fit) {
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
            case.name, n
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
        for z in rates {
            eprintln!(
                "ldem: rate {} 1/s: sigma_r = {:.4e} Pa, DIF {:.4} [{:.4}, {:.4}]",
                z.rate,
                z.group.stats(Response::SigmaR).mean,
                z.dif.value,
                opt(z.dif.ci_low),
                opt(z.dif.ci_high)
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
