//! The sub-commands.

use crate::error::CliError;
use ldem_case::case::Case;
use ldem_case::{load_case, resolve_seed};
use ldem_case::{prepare, sampling, seed_of};
use ldem_core::experiment::Sample;
use ldem_core::lattice::Family;
use ldem_core::solver::Solver;
use ldem_core::timestep;
use ldem_io::RunDir;
use ldem_io::output;
use ldem_run::thread_pool;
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
    /// Override a case value: a dotted key and a TOML value, e.g. geometry.modules=[40,8,8].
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
}

/// `ldem run`.
pub fn run(a: RunArgs) -> Result<(), CliError> {
    if let Some(dir) = &a.resume {
        return resume(dir, a.threads, a.quiet);
    }
    let mut case = load_case(a.case.as_deref(), &a.set)?;
    if let Some(s) = a.seed {
        case.random.seed = Some(s);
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

/// What a run gives back to the commands that run cases (studies, the scale law).
pub struct RunOutcome {
    /// The paper's response measures.
    pub responses: ldem_core::experiment::Responses,
    /// How it stopped ([`StopReason::name`]).
    pub status: String,
    /// The history rows.
    pub rows: Vec<Sample>,
    /// The summary as written to `summary.json`.
    pub summary: serde_json::Value,
}

/// Runs a case into `out` (created; refused if not empty unless `force`) on `threads`
/// threads (0: one per core), writing every output. A numerical failure is an error (exit 4)
/// after the outputs are written.
pub fn run_case(
    case: &Case,
    out: &Path,
    threads: usize,
    quiet: bool,
    force: bool,
) -> Result<RunOutcome, CliError> {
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

/// `ldem run --resume DIR`: continues a run from its checkpoint, refusing one of another case
/// or version.
fn resume(dir: &Path, threads: Option<usize>, quiet: bool) -> Result<(), CliError> {
    let (case, resume, mut writer) = RunDir::resume(dir)?;
    let threads = threads.unwrap_or(case.run.threads as usize);
    let n = ldem_run::thread_pool(threads)?.current_num_threads();
    if !quiet {
        eprintln!(
            "ldem: resuming at step {} on {n} threads",
            resume.solver.step
        );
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
) -> Result<RunOutcome, CliError> {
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
    let result = match result {
        Ok(r) => r,
        Err(e) => {
            dir.write_error(&e);
            return Err(e);
        }
    };
    if let Some(e) = dir.take_error() {
        dir.write_error(&e);
        return Err(e);
    }
    if result.stop_reason == StopReason::Interrupted {
        dir.set_message(format!("signal {}", crate::signals::received()));
    }
    dir.finish(&result).inspect_err(|e| dir.write_error(e))?;
    let out = dir.dir();
    let r = &result.responses;
    if !quiet {
        eprintln!(
            "ldem: {} after {} steps (t = {:.4e} s) in {:.1} s: peak load {:.4e} N, {} = {:.4e} Pa at strain {:.4e}, {} of {} bars broken; outputs in {}",
            result.stop_reason.describe(),
            r.steps,
            result.solver.time(),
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
        _ => Ok(RunOutcome {
            responses: result.responses,
            status: result.stop_reason.name().to_string(),
            summary: serde_json::to_value(result.summary()).unwrap_or_default(),
            rows: result.rows,
        }),
    }
}

/// A progress bar on a terminal, periodic lines otherwise.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    quiet: bool,
    last: Instant,
    start: Instant,
    planned_steps: Option<u64>,
}

impl Progress {
    fn new(quiet: bool) -> Progress {
        Progress {
            bar: None,
            quiet,
            last: Instant::now(),
            start: Instant::now(),
            planned_steps: None,
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

impl Observer for Progress {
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
        let s = st.solver;
        if self.quiet || !s.steps().is_multiple_of(64) {
            return true;
        }
        let now = Instant::now();
        if let Some(b) = &self.bar {
            b.set_position(s.steps());
            b.set_message(format!("t = {:.3e} s", s.time()));
            return true;
        }
        if now.duration_since(self.last).as_secs_f64() >= 5.0 {
            self.last = now;
            let el = now.duration_since(self.start).as_secs_f64();
            let rate = s.steps() as f64 / el.max(1e-9);
            let left = self
                .planned_steps
                .map(|n| {
                    format!(
                        ", about {:.0} s left",
                        (n.saturating_sub(s.steps())) as f64 / rate
                    )
                })
                .unwrap_or_default();
            eprintln!(
                "ldem: step {} t = {:.4e} s, {:.0} steps/s{left}",
                s.steps(),
                s.time(),
                rate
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
    }
    case.check_memory(ldem_io::available_memory())?;
    for w in case.warnings() {
        println!("warning: {w}");
    }
    let p = prepare(&case)?;
    let mat = case.material();
    let m = &p.model;
    if case.random.is_random() {
        println!(
            "random: seed {}{}",
            seed_of(&case),
            if case.random.seed.is_none() {
                " (random.seed not set: a run takes one from the clock and records it)"
            } else {
                ""
            }
        );
    }
    for line in &p.report {
        println!("{line}");
    }
    let l = case.geometry.module_size;
    let c = mat.wave_speed();
    let spec = case.box_spec();
    let dims = spec.dimensions();
    println!("case: {}", case.name);
    println!(
        "body: {} x {} x {} modules of {} m = {} x {} x {} m",
        spec.modules[0], spec.modules[1], spec.modules[2], l, dims[0], dims[1], dims[2]
    );
    let present = p.body.present_count();
    if !p.body.is_full() {
        println!(
            "shape: {:?}, {} notches, {} holes: {present} of {} modules ({:.2} %)",
            case.geometry.shape,
            case.geometry.notch.len(),
            case.geometry.hole.len(),
            p.body.mask().len(),
            100.0 * present as f64 / p.body.mask().len() as f64
        );
    }
    println!("nodes: {}", m.node_count());
    println!("bars: {}", m.bar_count());
    println!(
        "total mass: {:.6e} kg (rho * volume = {:.6e} kg)",
        m.total_mass(),
        mat.density * present as f64 * l * l * l
    );
    let t = &p.setup;
    println!(
        "test: {}, characteristic size D = {:.6e} m, nominal stress {}, nominal strain = displacement / {:.6e} m, loading velocity {:.6e} m/s",
        t.kind.name(),
        t.characteristic_size,
        t.stress_formula,
        t.gauge_length,
        t.velocity
    );
    for set in &t.sets {
        let v: Vec<String> = (0..3)
            .map(|a| match set.velocity[a] {
                None => format!("{} free", ["x", "y", "z"][a]),
                Some(0.0) => format!("{} held", ["x", "y", "z"][a]),
                Some(v) => format!("{} {v:.4e} m/s", ["x", "y", "z"][a]),
            })
            .collect();
        println!(
            "  node set {:<16} {:>7} nodes: {}{}",
            set.name,
            set.nodes.len(),
            v.join(", "),
            if set.report {
                ""
            } else {
                " (removes a rigid-body mode)"
            }
        );
    }
    for g in &t.gauges {
        println!(
            "  gauge {:<20} {} - {} nodes along {}",
            g.name,
            g.b.len(),
            g.a.len(),
            g.axis.name()
        );
    }
    let longest = dims.iter().cloned().fold(0.0, f64::max);
    let transit = longest / mat.wave_speed();
    let rate = ldem_case::specimen::nominal_strain_rate(&case);
    let to_peak = mat.eps_p() / rate + 0.5 * case.loading.ramp_time;
    println!(
        "quasi-static indicator: the loading reaches the nominal strain eps_p in {to_peak:.4e} s = {:.1} wave transit times of the specimen ({longest} m at c = {:.1} m/s); a quasi-static test needs tens (runs report energy_kinetic / work_external at the peak load)",
        to_peak / transit,
        mat.wave_speed()
    );
    let k = mat.constants();
    println!(
        "lattice constants: delta = {:.6}, phi = {:.6}",
        k.delta, k.phi
    );
    println!("eps_p: {:.6e}", mat.eps_p());
    if let ldem_core::law::Softening::Bilinear {
        knee_force,
        knee_strain,
    } = case.softening()
    {
        println!(
            "softening: bilinear, knee at {knee_force:.4} of the peak force and {knee_strain:.4} of the softening range; tension is lost at up to {:.4} eps_p, where the linear law with the same Gf A_f ends at kr eps_p",
            m.eps_r
                .iter()
                .zip(&m.eps_p)
                .map(|(r, p)| r / p)
                .fold(0.0, f64::max)
        );
    }
    if let Some(c) = case.material.calibration {
        println!(
            "calibrated to material.tensile_strength = {:.6e} Pa: Rf = {:.6} m^-1/2, eps_p = {:.6e}, kr = {:.4} (normal bars), {:.4} (diagonals); the representative prism reaches {:.6e} Pa ({:+.2e} relative) after {} runs; E eps_p / ft = {:.4} (eps_p = ft / E would be {:.3} times this eps_p)",
            c.target,
            c.failure_factor,
            c.eps_p,
            c.kr_normal,
            c.kr_diagonal,
            c.strength,
            c.strength / c.target - 1.0,
            c.iterations,
            c.raw_ratio(&mat),
            1.0 / c.raw_ratio(&mat)
        );
    }
    let raw = mat.young_modulus * mat.eps_p();
    // A calibrated case has measured it already.
    let strength = match case.material.calibration {
        Some(c) => Ok(c.strength),
        None => {
            ldem_core::calibrate::prism_strength_with(&mat, l, mat.eps_p(), raw, case.softening())
                .map(|s| s.strength)
        }
    };
    match strength {
        Ok(s) => println!(
            "lattice tension strength: about {:.4} E eps_p = {:.6e} Pa (representative {} x {} x {} prism with strong ends, docs/calibration.md)",
            s / raw,
            s,
            ldem_core::calibrate::PRISM[0],
            ldem_core::calibrate::PRISM[1],
            ldem_core::calibrate::PRISM[2]
        ),
        Err(e) => println!("lattice tension strength: not measured ({e})"),
    }
    match ldem_core::calibrate::crack_energy(&mat, l, case.softening()) {
        Ok(c) => println!(
            "crack energy: a notched 9 x 4 x 4 prism of this lattice dissipates {:.4} Gf per unit area of its ligament ({:.4} Gf in its {} broken bars; Gf = {} N/m; docs/calibration.md)",
            c.per_area / mat.fracture_energy,
            c.broken_per_area / mat.fracture_energy,
            c.broken_bars,
            mat.fracture_energy
        ),
        Err(e) => println!("crack energy: not measured ({e})"),
    }
    for f in Family::ALL {
        let bars: Vec<usize> = (0..m.bar_count()).filter(|&b| m.family[b] == f).collect();
        if bars.is_empty() {
            continue;
        }
        let ea_full = bars.iter().map(|&b| m.ea[b]).fold(0.0, f64::max);
        let kr = m.kr(bars[0]);
        println!(
            "  {:<14} {:>9} bars, EA = {:.6e} N (interior), kr = {:.6}, A_f = {:.6e} m^2 (interior)",
            f.name(),
            bars.len(),
            ea_full,
            kr,
            bars.iter().map(|&b| m.fracture_area[b]).fold(0.0, f64::max)
        );
    }
    println!(
        "largest module size with kr >= 1: {:.6e} m",
        mat.largest_stable_module()
    );
    let power = timestep::power_iteration(m, 200);
    println!(
        "omega_max: bound {:.6e} rad/s (Gershgorin), estimate {:.6e} rad/s (power iteration, from below)",
        timestep::gershgorin(m),
        power
    );
    println!(
        "time step: {:.6e} s = {:.4} L/c, {}; the fixed rule 0.6 L/c would be {:.6e} s",
        p.dt,
        p.dt * c / l,
        p.dt_source,
        0.6 * l / c
    );
    let s = sampling(&case, p.dt);
    println!(
        "planned: {} (history every {} steps, at most {} rows)",
        match (case.run.end_time, case.end_strain()) {
            (None, None) => format!(
                "until failure, at the latest strain {:.4e} ({} eps_p)",
                case.run.strain_limit * mat.eps_p(),
                case.run.strain_limit
            ),
            _ => format!(
                "{:.6e} s, about {:.0} steps",
                case.planned_duration(),
                case.planned_duration() / p.dt
            ),
        },
        s.every,
        s.max_rows
    );
    println!(
        "material characteristic lengths: 1/Rf^2 = {:.6e} m, Gf/E = {:.6e} m",
        1.0 / (mat.failure_factor * mat.failure_factor),
        mat.fracture_energy / mat.young_modulus
    );
    println!(
        "material characteristic strain rates: Rf^2 sqrt(E/rho) = {:.6e} 1/s, Df = {:.6e} 1/s",
        mat.failure_factor * mat.failure_factor * c,
        mat.damping
    );
    let frame = output::vtu_bytes(m.node_count(), m.bar_count());
    println!(
        "output: final.vtu about {:.1} MiB; {} frames of the ParaView series (output.frames), about {:.1} MiB each, {:.1} MiB in all",
        frame as f64 / (1 << 20) as f64,
        case.output.frames,
        frame as f64 / (1 << 20) as f64,
        (case.output.frames + 1) as f64 * frame as f64 / (1 << 20) as f64
            * f64::from(u8::from(case.output.frames > 0))
    );
    let bytes = ldem_case::memory_estimate(m.node_count(), m.bar_count());
    println!(
        "memory: about {:.1} MiB ({:.0} bytes per bar)",
        bytes as f64 / (1 << 20) as f64,
        bytes as f64 / m.bar_count() as f64
    );
    Ok(())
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

/// `ldem bench`: the peer benchmark's lattice and loading (shared bench deck: E = 30 GPa,
/// rho = 2400 kg/m^3, nu = 0.25, L = 0.01 m, Df = 2000 1/s, one end pulled at 0.03 m/s),
/// timed over the stepping loop alone.
pub fn bench(a: BenchArgs) -> Result<(), CliError> {
    let [nx, ny, nz] = match a.modules[..] {
        [x, y, z] if x > 0 && y > 0 && z > 0 => [x, y, z],
        _ => {
            return Err(CliError::Usage(
                "--modules takes three positive counts, e.g. 20,20,40".into(),
            ));
        }
    };
    let mut case = Case {
        name: "bench".into(),
        ..Case::default()
    };
    // The long axis is x here (z in the LAMMPS deck): 40 x 20 x 20 modules.
    case.geometry.modules = [nz as u64, nx as u64, ny as u64];
    case.geometry.module_size = 0.01;
    case.material.young_modulus = 30e9;
    case.material.density = 2400.0;
    case.material.damping = 2000.0;
    case.material.fracture_energy = 100.0;
    case.material.failure_factor = 5.0;
    case.loading.strain_rate = 0.03 / (nz as f64 * 0.01);
    case.validate()?;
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
    for &t in &a.threads {
        let pool = thread_pool(t)?;
        let mut rates = Vec::new();
        for run in 1..=a.repeat.max(1) {
            let p = prepare(&case)?;
            let bars = p.model.bar_count();
            let (secs, rss) = pool.install(|| {
                let mut s = Solver::new(p.model, p.setup.loading.clone(), p.dt)
                    .map_err(|e| CliError::Case(e.to_string()))?;
                s.set_kernel(kernel)
                    .map_err(|e| CliError::Usage(format!("--kernel {}: {e}", a.kernel)))?;
                drop(p.lattice);
                let t0 = Instant::now();
                for n in 0..a.steps {
                    std::hint::black_box(s.step(n % 500 == 0));
                }
                Ok::<_, CliError>((t0.elapsed().as_secs_f64(), peak_rss_bytes().unwrap_or(0)))
            })?;
            let rate = bars as f64 * a.steps as f64 / secs;
            rates.push(rate);
            println!(
                "ldem,{t},{run},{secs:.5},{rate:.0},{rss},{:.1}",
                rss as f64 / bars as f64
            );
        }
        rates.sort_by(f64::total_cmp);
        medians.push((t, rates[rates.len() / 2]));
    }
    println!("ldem,threads,median_bar_steps_per_second");
    for (t, m) in medians {
        println!("ldem,{t},{m:.0}");
    }
    Ok(())
}
