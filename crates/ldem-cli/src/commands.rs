//! The sub-commands.

use crate::error::CliError;
use ldem_case::case::Case;
use ldem_case::{load_case, resolve_seed};
use ldem_io::output;
use ldem_io::{ResumeState, RunDir};
use ldem_run::{Observer, RunInfo, RunOptions, Step, StopReason};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The case file (TOML); the embedded default case if not given.
    pub case: Option<PathBuf>,
    /// Output directory (default: runs/NAME, NAME the case's name).
    #[arg(short, long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Override a case value: a dotted key and a TOML value, e.g. geometry.modules=\[40,8,8\].
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Worker threads (overrides run.threads; 0: one per core).
    #[arg(short = 'j', long, value_name = "N")]
    pub threads: Option<usize>,
    /// Print nothing but errors.
    #[arg(short, long)]
    pub quiet: bool,
    /// Write into an output directory that is not empty.
    #[arg(short, long)]
    pub force: bool,
    /// Seed of every random draw (overrides random.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Continue the run in DIR from its last checkpoint (no CASE, --out or --set).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["case", "out", "set", "seed"])]
    pub resume: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct CheckArgs {
    /// The case file (TOML); the embedded default case if not given.
    pub case: Option<PathBuf>,
    /// Override a case value, as for `ldem run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Seed of every random draw (overrides random.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Also show the lattice split into N parts, as `mpirun -n N ldem run` splits it: each
    /// part's nodes and bars, its halo, the positions it receives per step.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub ranks: Option<u64>,
}

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Thread counts to measure, comma separated.
    #[arg(short = 'j', long, default_value = "1,2", value_delimiter = ',')]
    pub threads: Vec<usize>,
    /// Steps per measurement.
    #[arg(long, default_value_t = 2000)]
    pub steps: u64,
    /// Measurements per thread count (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Modules of the box.
    #[arg(long, default_value = "20,20,40", value_delimiter = ',')]
    pub modules: Vec<usize>,
    /// The bar kernel: auto (the fastest this CPU runs), scalar, avx2 or avx512.
    #[arg(long, default_value = "auto")]
    pub kernel: String,
    /// MiB of each of the three arrays of the memory-bandwidth triad (default: four times
    /// the largest cache, 64 to 1024 MiB).
    #[arg(long)]
    pub triad_mib: Option<usize>,
    /// Repetitions of the triad per thread count (the fastest is kept).
    #[arg(long, default_value_t = 5)]
    pub triad_repeat: usize,
    /// Steps between sampled steps (energies and bar counts summed in the step's pass, as a
    /// history row needs); 1 measures the sampled step alone.
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..))]
    pub sample_every: u64,
    /// Software prefetch in the vector kernels: auto (where a step's streamed arrays exceed
    /// 24 MiB), on or off. Results are the same; only the speed differs.
    #[arg(long, value_enum, default_value_t = Switch::Auto)]
    pub prefetch: Switch,
    /// Compact streams in the vector kernels: auto (as for --prefetch), on or off. On, the
    /// bars' ends are rebuilt from the nodes' kinds (2 bytes per node), their entries read
    /// from a 1-byte copy and the nodes' dt/m, masses and constraints from a 1-byte class,
    /// where the lattice allows it. Results are the same.
    #[arg(long, value_enum, default_value_t = Switch::Auto)]
    pub compact: Switch,
}

/// `ldem bench --prefetch` and `--compact`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Switch {
    Auto,
    On,
    Off,
}

impl Switch {
    /// As `Solver::set_prefetch` and `Solver::set_compact` take it.
    fn choice(self) -> Option<bool> {
        match self {
            Switch::Auto => None,
            Switch::On => Some(true),
            Switch::Off => Some(false),
        }
    }

    /// As the command line spells it.
    fn name(self) -> &'static str {
        match self {
            Switch::Auto => "auto",
            Switch::On => "on",
            Switch::Off => "off",
        }
    }
}

/// `ldem run`.
pub fn run(a: RunArgs) -> Result<(), CliError> {
    if let Some(dir) = &a.resume {
        return resume(dir, a.threads, a.quiet);
    }
    let mut case = load_case(a.case.as_deref(), &a.set)?;
    if let Some(s) = a.seed {
        case.random.seed = Some(s);
        case.validate()?;
    }
    resolve_seed(&mut case);
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&case.name));
    let threads = a.threads.unwrap_or(case.run.threads as usize);
    if !a.quiet {
        for w in case.warnings() {
            eprintln!("ldem: warning: {w}");
        }
    }
    run_case(&case, &out, threads, a.quiet, a.force).map(|_| ())
}

/// Runs a case into `out` (created; refused if not empty unless `force`) on `threads`
/// threads (0: one per core), writing every output. A numerical failure is an error (exit 4)
/// after the outputs are written; the responses of a run that reached its end.
pub fn run_case(
    case: &Case,
    out: &Path,
    threads: usize,
    quiet: bool,
    force: bool,
) -> Result<ldem_core::experiment::Responses, CliError> {
    case.check_memory(ldem_io::available_memory())?;
    let mut dir = RunDir::create(out, case, force)?;
    run_with(
        case,
        dir_prepare(case, &dir)?,
        &mut dir,
        threads,
        quiet,
        None,
    )
}

fn dir_prepare(case: &Case, dir: &RunDir) -> Result<ldem_case::Prepared, CliError> {
    ldem_case::prepare(case).inspect_err(|e| dir.write_error(e))
}

/// `ldem run --resume DIR`: continues a run from its checkpoint, and says what it does: a
/// finished run has nothing to resume (exit 0, with the message); a run stopped before its
/// first checkpoint can only be run again (exit 65); a directory that is not a run directory
/// is an I/O error (exit 74); a checkpoint that is truncated, corrupted, foreign or of another
/// case is refused (exit 65) and nothing in the directory is changed; one held by a live
/// process is refused (exit 74).
fn resume(dir: &Path, threads: Option<usize>, quiet: bool) -> Result<(), CliError> {
    let (step, case, ck) = match RunDir::resume_state(dir)? {
        ResumeState::Finished { step } => {
            if !quiet {
                eprintln!(
                    "ldem: {}: finished at step {step}: nothing to resume",
                    dir.display()
                );
            }
            return Ok(());
        }
        ResumeState::NoCheckpoint { checkpoint_every } => {
            return Err(CliError::Case(format!(
                "{}: stopped before its first checkpoint (run.checkpoint_every = {checkpoint_every}): run it again (`ldem run {}/case.toml --out {} --force`)",
                dir.display(),
                dir.display(),
                dir.display()
            )));
        }
        ResumeState::Interrupted {
            step,
            case,
            checkpoint,
        } => (step, *case, *checkpoint),
    };
    let threads = threads.unwrap_or(case.run.threads as usize);
    let n = ldem_run::thread_pool(threads)?.current_num_threads();
    let (case, resume, mut writer) = RunDir::resume_from(dir, case, ck)?;
    if !quiet {
        eprintln!("ldem: interrupted at step {step}: resuming on {n} threads");
    }
    let prepared = dir_prepare(&case, &writer)?;
    run_with(&case, prepared, &mut writer, threads, quiet, Some(resume)).map(|_| ())
}

/// Runs a prepared case into a run directory, with the progress on standard error and the
/// signals to the stop flag; reports the end.
fn run_with(
    case: &Case,
    prepared: ldem_case::Prepared,
    dir: &mut RunDir,
    threads: usize,
    quiet: bool,
    resume: Option<ldem_run::Resume>,
) -> Result<ldem_core::experiment::Responses, CliError> {
    let options = RunOptions {
        threads: Some(threads),
        stop: Some(crate::signals::install()),
    };
    let mut progress = Progress::new(quiet);
    let result = ldem_run::run_prepared(
        case,
        prepared,
        &options,
        resume,
        &mut (&mut progress, &mut *dir),
    );
    progress.finish();
    let result = result.inspect_err(|e| dir.write_error(e))?;
    conclude(&result, dir, quiet)?;
    Ok(result.responses)
}

/// Ends a run into its run directory: writes what the run leaves, reports the end on standard
/// error, and returns the run as an error when it was interrupted or failed numerically.
pub(crate) fn conclude(
    result: &ldem_run::RunResult,
    dir: &mut RunDir,
    quiet: bool,
) -> Result<(), CliError> {
    dir.conclude(result, || format!("signal {}", crate::signals::received()))?;
    let out = dir.dir();
    let r = &result.responses;
    if !quiet {
        eprintln!(
            "ldem: {} after {} steps (t = {:.4e} s) in {:.1} s: peak load {:.4e} N, {} = {:.4e} Pa at strain {:.4e}, {} of {} bars broken; outputs in {}",
            result.stop_reason.describe(),
            r.steps,
            result.time_end,
            result.wall_seconds,
            r.peak_load,
            if result.test == ldem_core::experiment::TestKind::Tension {
                "sigma_r"
            } else {
                "sigma_n"
            },
            r.peak_stress,
            r.strain_at_peak,
            r.broken_bars,
            result.bars,
            out.display()
        );
    }
    if !quiet && r.kinetic_ratio_at_peak > 0.01 {
        eprintln!(
            "ldem: warning: at the peak load the kinetic energy was {:.1} % of the external work: the test was not quasi-static, and the peak holds a dynamic part; a lower loading.strain_rate, a longer loading.ramp_time or more damping makes it so (ldem check prints the loading time in wave transits)",
            100.0 * r.kinetic_ratio_at_peak
        );
    }
    match result.stop_reason {
        StopReason::Interrupted => {
            let signal = crate::signals::received();
            Err(CliError::Interrupted {
                signal,
                message: format!("outputs so far are in {}", out.display()),
            })
        }
        StopReason::NumericalFailure => Err(CliError::Numerical(format!(
            "{}. What was computed so far, the state at that step included (final.vtu), is in {}. Try a smaller run.time_step_safety (or remove run.time_step), a finer lattice, or a velocity ramp (loading.ramp_time) for a fast loading.",
            result.failure.as_deref().unwrap_or(""),
            out.display()
        ))),
        _ => Ok(()),
    }
}

/// A progress bar on a terminal, periodic lines otherwise.
pub(crate) struct Progress {
    bar: Option<indicatif::ProgressBar>,
    quiet: bool,
    last: Instant,
    start: Instant,
    planned_steps: Option<u64>,
}

impl Progress {
    pub(crate) fn new(quiet: bool) -> Progress {
        Progress {
            bar: None,
            quiet,
            last: Instant::now(),
            start: Instant::now(),
            planned_steps: None,
        }
    }

    pub(crate) fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

impl Observer for Progress {
    fn wants_bar_events(&self) -> bool {
        false
    }

    fn started(&mut self, info: &RunInfo) {
        let planned = info.planned_steps;
        self.planned_steps = planned;
        self.bar = (!self.quiet && std::io::stderr().is_terminal()).then(|| {
            let b = match planned {
                Some(n) => indicatif::ProgressBar::new(n),
                None => indicatif::ProgressBar::new_spinner(),
            };
            let style = match planned {
                Some(_) => "{bar:30} {pos}/{len} steps, {per_sec}, {eta} left  {msg}",
                None => "{spinner} {pos} steps, {per_sec}, {elapsed}  {msg}",
            };
            if let Ok(s) = indicatif::ProgressStyle::with_template(style) {
                b.set_style(s);
            }
            b
        });
    }

    fn step(&mut self, st: &Step<'_>) -> bool {
        let s = st;
        if self.quiet || !s.steps.is_multiple_of(64) {
            return true;
        }
        let now = Instant::now();
        if let Some(b) = &self.bar {
            b.set_position(s.steps);
            b.set_message(format!("t = {:.3e} s", s.time));
            return true;
        }
        if now.duration_since(self.last).as_secs_f64() >= 5.0 {
            self.last = now;
            let el = now.duration_since(self.start).as_secs_f64();
            let rate = s.steps as f64 / el.max(1e-9);
            let left = self
                .planned_steps
                .map(|n| {
                    format!(
                        ", about {:.0} s left",
                        (n.saturating_sub(s.steps)) as f64 / rate
                    )
                })
                .unwrap_or_default();
            eprintln!(
                "ldem: step {} t = {:.4e} s, {:.0} steps/s{left}",
                s.steps, s.time, rate
            );
        }
        true
    }
}

/// `ldem check`.
pub fn check(a: CheckArgs) -> Result<(), CliError> {
    let mut case = load_case(a.case.as_deref(), &a.set)?;
    if let Some(s) = a.seed {
        case.random.seed = Some(s);
        case.validate()?;
    }
    case.check_memory(ldem_io::available_memory())?;
    let k = ldem_run::check_with(&case, a.ranks.map(|n| n as usize))?;
    print!("{}", check_text(&k, &case));
    if let Some(parts) = &k.parts {
        print!(
            "{}",
            parts_text(parts.as_ref().map_err(|e| CliError::Usage(e.clone()))?)
        );
        match ldem_run::whole_needed(&case) {
            Some(why) => println!("  rank 0 also holds a copy of the whole lattice: {why}"),
            None => {
                println!("  no rank holds the whole lattice: every output comes from the parts")
            }
        }
    }
    Ok(())
}

/// The lines of `ldem check --ranks N`.
fn parts_text(parts: &[ldem_run::PartFigures]) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let n = parts.len();
    let bars: Vec<usize> = parts.iter().map(|p| p.own_bars).collect();
    let mean = bars.iter().sum::<usize>() as f64 / n.max(1) as f64;
    let most = bars.iter().copied().max().unwrap_or(0);
    let _ = writeln!(
        o,
        "in {n} parts (mpirun -n {n}): own bars {} to {most} per part (the largest {:.3} of the mean); halo {} to {} nodes per part, {:.0} to {:.0} kB of positions received per step",
        bars.iter().copied().min().unwrap_or(0),
        most as f64 / mean.max(1.0),
        parts.iter().map(|p| p.halo_nodes).min().unwrap_or(0),
        parts.iter().map(|p| p.halo_nodes).max().unwrap_or(0),
        parts.iter().map(|p| 24 * p.halo_nodes).min().unwrap_or(0) as f64 / 1e3,
        parts.iter().map(|p| 24 * p.halo_nodes).max().unwrap_or(0) as f64 / 1e3,
    );
    for (k, p) in parts.iter().enumerate() {
        let _ = writeln!(
            o,
            "  part {k}: nodes {}..{} ({}), {} bars, halo {} nodes and {} bars",
            p.lo,
            p.hi,
            p.hi - p.lo,
            p.own_bars,
            p.halo_nodes,
            p.halo_bars
        );
    }
    o
}

/// The text of `ldem check`.
fn check_text(k: &ldem_run::Check, case: &Case) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    macro_rules! out {
        ($($t:tt)*) => {{ let _ = writeln!(o, $($t)*); }};
    }
    for w in &k.warnings {
        out!("warning: {w}");
    }
    if let Some(seed) = k.seed {
        out!(
            "random: seed {seed}{}",
            if k.seed_from_clock {
                " (random.seed not set: a run takes one from the clock and records it)"
            } else {
                ""
            }
        );
    }
    for f in &k.fields {
        out!("{f}");
    }
    let l = k.module_size;
    let (m, d) = (k.modules, k.dimensions);
    out!("case: {}", k.name);
    out!(
        "body: {} x {} x {} modules of {} m = {} x {} x {} m",
        m[0],
        m[1],
        m[2],
        l,
        d[0],
        d[1],
        d[2]
    );
    if let Some(s) = &k.shape {
        out!(
            "shape: {}, {} notches, {} holes: {} of {} modules ({:.2} %)",
            s.shape,
            s.notches,
            s.holes,
            s.modules_present,
            s.modules_total,
            100.0 * s.modules_present as f64 / s.modules_total as f64
        );
    }
    out!("nodes: {}", k.nodes);
    out!("bars: {}", k.bars);
    out!(
        "total mass: {:.6e} kg (rho * volume = {:.6e} kg)",
        k.total_mass,
        k.nominal_mass
    );
    let t = &k.test;
    out!(
        "test: {}, characteristic size D = {:.6e} m, nominal stress {}, nominal strain = displacement / {:.6e} m, loading velocity {:.6e} m/s",
        t.kind,
        t.characteristic_size,
        t.stress_formula,
        t.gauge_length,
        t.velocity
    );
    for set in &t.node_sets {
        let v: Vec<String> = (0..3)
            .map(|a| match set.velocity[a] {
                None => format!("{} free", ["x", "y", "z"][a]),
                Some(0.0) => format!("{} held", ["x", "y", "z"][a]),
                Some(v) => format!("{} {v:.4e} m/s", ["x", "y", "z"][a]),
            })
            .collect();
        out!(
            "  node set {:<16} {:>7} nodes: {}{}",
            set.name,
            set.nodes,
            v.join(", "),
            if set.loads {
                ""
            } else {
                " (removes a rigid-body mode)"
            }
        );
    }
    for g in &t.gauges {
        out!(
            "  gauge {:<20} {} - {} nodes along {}",
            g.name,
            g.nodes_b,
            g.nodes_a,
            g.axis
        );
    }
    let q = &k.quasi_static;
    out!(
        "quasi-static indicator: the loading reaches the nominal strain eps_p in {:.4e} s = {:.1} wave transit times of the specimen ({} m at c = {:.1} m/s); a quasi-static test needs tens (runs report energy_kinetic / work_external at the peak load)",
        q.time_to_peak_strain,
        q.transits,
        q.longest_side,
        q.wave_speed
    );
    out!(
        "lattice constants: delta = {:.6}, phi = {:.6}",
        k.delta,
        k.phi
    );
    out!("eps_p: {:.6e}", k.eps_p);
    if let Some(b) = &k.bilinear {
        out!(
            "softening: bilinear, knee at {:.4} of the peak force and {:.4} of the softening range; tension is lost at up to {:.4} eps_p, where the linear law with the same Gf A_f ends at kr eps_p",
            b.knee_force,
            b.knee_strain,
            b.end_over_eps_p
        );
    }
    if let Some(c) = &k.calibration {
        out!(
            "calibrated to material.tensile_strength = {:.6e} Pa: Rf = {:.6} m^-1/2, eps_p = {:.6e}, kr = {:.4} (normal bars), {:.4} (diagonals); the representative prism reaches {:.6e} Pa ({:+.2e} relative) after {} runs; E eps_p / ft = {:.4} (eps_p = ft / E would be {:.3} times this eps_p)",
            c.target,
            c.failure_factor,
            c.eps_p,
            c.kr_normal,
            c.kr_diagonal,
            c.strength,
            c.strength / c.target - 1.0,
            c.runs,
            c.raw_ratio,
            1.0 / c.raw_ratio
        );
    }
    match (k.lattice_strength, k.lattice_strength_ratio) {
        (Some(s), Some(r)) => out!(
            "lattice tension strength: about {r:.4} E eps_p = {s:.6e} Pa (representative {} x {} x {} prism with strong ends, docs/calibration.md)",
            ldem_core::calibrate::PRISM[0],
            ldem_core::calibrate::PRISM[1],
            ldem_core::calibrate::PRISM[2]
        ),
        _ => out!(
            "lattice tension strength: not measured ({})",
            k.lattice_strength_error.as_deref().unwrap_or("")
        ),
    }
    match &k.crack_energy {
        Some(c) => out!(
            "crack energy: a notched 9 x 4 x 4 prism of this lattice dissipates {:.4} Gf per unit area of its ligament ({:.4} Gf in its {} broken bars; Gf = {} N/m; docs/calibration.md)",
            c.per_area_over_gf,
            c.broken_over_gf,
            c.broken_bars,
            case.material.fracture_energy
        ),
        None => out!(
            "crack energy: not measured ({})",
            k.crack_energy_error.as_deref().unwrap_or("")
        ),
    }
    for f in &k.families {
        out!(
            "  {:<14} {:>9} bars, EA = {:.6e} N (interior), kr = {:.6}, A_f = {:.6e} m^2 (interior)",
            f.family,
            f.bars,
            f.ea,
            f.kr,
            f.fracture_area
        );
    }
    out!(
        "largest module size with kr >= 1: {:.6e} m",
        k.largest_stable_module
    );
    out!(
        "omega_max: bounds {:.6e} rad/s (Gershgorin), {:.6e} rad/s (bar-space Gershgorin); estimate {:.6e} rad/s (Lanczos, {} steps, Ritz residual {:.1e}, from below)",
        k.omega_gershgorin,
        k.omega_bar_space,
        k.omega_estimate,
        k.estimate_steps,
        k.estimate_residual
    );
    out!(
        "time step: {:.6e} s = {:.4} L/c, {}; the fixed rule 0.6 L/c would be {:.6e} s",
        k.dt,
        k.dt_over_transit,
        k.dt_source,
        k.dt_fixed_rule
    );
    let p = &k.planned;
    out!(
        "planned: {} (history every {} steps, at most {} rows)",
        if p.to_failure {
            format!(
                "until failure, at the latest strain {:.4e} ({} eps_p)",
                p.strain_limit, p.strain_limit_over_eps_p
            )
        } else {
            format!("{:.6e} s, about {:.0} steps", p.duration, p.steps)
        },
        k.sample_every,
        k.max_rows
    );
    out!(
        "material characteristic lengths: 1/Rf^2 = {:.6e} m, Gf/E = {:.6e} m",
        k.length_rf,
        k.length_gf_e
    );
    out!(
        "material characteristic strain rates: Rf^2 sqrt(E/rho) = {:.6e} 1/s, Df = {:.6e} 1/s",
        k.rate_rf,
        k.rate_damping
    );
    let frame = output::vtu_bytes(k.nodes, k.bars);
    let mib = |b: f64| b / (1 << 20) as f64;
    out!(
        "output: final.vtu at most {:.1} MiB (compressed, typically 4 to 5 times less); {} frames of the ParaView series (output.frames), at most {:.1} MiB each, {:.1} MiB in all",
        mib(frame as f64),
        case.output.frames,
        mib(frame as f64),
        mib((case.output.frames + 1) as f64 * frame as f64)
            * f64::from(u8::from(case.output.frames > 0))
    );
    out!(
        "memory: about {:.1} MiB ({:.0} bytes per bar); {} distinct sets of bar constants for {} bars (docs/performance.md)",
        mib(k.memory_bytes as f64),
        k.memory_bytes as f64 / k.bars as f64,
        k.bar_constants,
        k.bars
    );
    o
}

/// `ldem init`.
pub fn init(file: Option<PathBuf>, force: bool) -> Result<(), CliError> {
    match file {
        None => {
            print!("{}", ldem_case::DEFAULT_CASE);
            Ok(())
        }
        Some(p) => {
            if p.exists() && !force {
                return Err(CliError::io(&p, "exists; use --force to overwrite it"));
            }
            std::fs::write(&p, ldem_case::DEFAULT_CASE).map_err(|e| CliError::io(&p, e))
        }
    }
}

fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// `ldem bench`: `ldem_run::bench` on a box of `--modules`, per thread count, with the
/// process's peak resident size; medians per thread count; then per thread count the triad's
/// memory bandwidth (after the measurements, so that its arrays are not in their peak
/// resident size) and the fraction of it the median rate moves (docs/performance.md).
pub fn bench(a: BenchArgs) -> Result<(), CliError> {
    let modules = match a.modules[..] {
        [x, y, z] => [x, y, z],
        _ => {
            return Err(CliError::Usage(
                "--modules takes three positive counts, e.g. 20,20,40".into(),
            ));
        }
    };
    let case = ldem_run::bench::bench_case(modules)?;
    let kernel: ldem_core::Kernel = a.kernel.parse().map_err(|e| {
        CliError::Usage(format!(
            "--kernel {}: {e}; this CPU runs {}",
            a.kernel,
            ldem_core::Kernel::supported()
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })?;
    println!(
        "ldem kernel: {} ({})",
        kernel.name(),
        kernel.resolve().name()
    );
    println!("ldem,threads,run,loop_seconds,bar_steps_per_second,peak_rss_bytes,bytes_per_bar");
    let mut medians = Vec::new();
    let mut budget = 0.0;
    let (mut prefetched, mut compacted) = (false, false);
    for &t in &a.threads {
        let mut rates = Vec::new();
        for run in 1..=a.repeat.max(1) {
            let (m, rss) = ldem_run::bench::measure(
                &case,
                kernel,
                ldem_run::bench::Sweep {
                    prefetch: a.prefetch.choice(),
                    compact: a.compact.choice(),
                },
                t,
                run,
                a.steps,
                a.sample_every,
                |_| peak_rss_bytes().unwrap_or(0),
            )?;
            (prefetched, compacted) = (m.prefetch, m.compact);
            rates.push(m.rate());
            budget = m.bytes_per_bar_step();
            println!(
                "ldem,{t},{run},{:.5},{:.0},{rss},{:.1}",
                m.loop_seconds,
                m.rate(),
                rss as f64 / m.bars as f64
            );
        }
        rates.sort_by(f64::total_cmp);
        medians.push((t, rates[rates.len() / 2]));
    }
    let on_off = |b: bool| if b { "on" } else { "off" };
    println!(
        "ldem prefetch: {} ({})",
        a.prefetch.name(),
        on_off(prefetched)
    );
    println!("ldem compact: {} ({})", a.compact.name(), on_off(compacted));
    println!("ldem,threads,median_bar_steps_per_second");
    for &(t, m) in &medians {
        println!("ldem,{t},{m:.0}");
    }
    let elements = a
        .triad_mib
        .map_or_else(ldem_run::bench::default_triad_bytes, |m| m << 20)
        / 8;
    println!("triad,threads,array_mib,best_seconds,bytes_per_second");
    let mut triads = Vec::new();
    for &(t, _) in &medians {
        let tr = ldem_run::bench::triad(t, elements, a.triad_repeat)?;
        println!(
            "triad,{t},{:.1},{:.6},{:.4e}",
            (tr.elements * 8) as f64 / (1 << 20) as f64,
            tr.best_seconds,
            tr.bandwidth()
        );
        triads.push(tr.bandwidth());
    }
    println!(
        "roofline,threads,bytes_per_bar_step,median_bar_steps_per_second,bytes_per_second,triad_bytes_per_second,fraction"
    );
    for (&(t, m), bw) in medians.iter().zip(triads) {
        println!(
            "roofline,{t},{budget:.2},{m:.0},{:.4e},{bw:.4e},{:.3}",
            m * budget,
            m * budget / bw
        );
    }
    Ok(())
}
