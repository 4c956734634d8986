//! The sub-commands.

use crate::case::{Case, DEFAULT_CASE, TimeStepBound};
use crate::error::CliError;
use crate::output;
use ldem_core::lattice::{Family, Lattice};
use ldem_core::model::{BarFields, Model};
use ldem_core::solver::Solver;
use ldem_core::tension::{self, Event, Sample, Sampling, TensionSetup};
use ldem_core::timestep;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The case file (TOML); the embedded default case if not given.
    pub case: Option<PathBuf>,
    /// Output directory (default: runs/NAME, NAME the case's name).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a case value: a dotted key and a TOML value, e.g. geometry.modules=[40,8,8].
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Worker threads (overrides run.threads; 0: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print nothing but errors.
    #[arg(long)]
    pub quiet: bool,
    /// Write into an output directory that is not empty.
    #[arg(long)]
    pub force: bool,
}

#[derive(clap::Args, Debug)]
pub struct CheckArgs {
    /// The case file (TOML); the embedded default case if not given.
    pub case: Option<PathBuf>,
    /// Override a case value, as for `ldem run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Thread counts to measure, comma separated.
    #[arg(long, default_value = "1,2", value_delimiter = ',')]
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
}

/// Reads and parses a case (the default one when no path is given).
pub fn load_case(path: Option<&Path>, set: &[String]) -> Result<Case, CliError> {
    match path {
        None => Case::parse(DEFAULT_CASE, "default case", set),
        Some(p) => {
            let meta = std::fs::metadata(p).map_err(|e| CliError::io(p, e))?;
            if meta.len() > crate::case::MAX_CASE_BYTES as u64 {
                return Err(CliError::Case(format!(
                    "{}: the case file is {} bytes; a case file is at most {} bytes",
                    p.display(),
                    meta.len(),
                    crate::case::MAX_CASE_BYTES
                )));
            }
            let bytes = std::fs::read(p).map_err(|e| CliError::io(p, e))?;
            let text = String::from_utf8(bytes).map_err(|e| {
                CliError::Case(format!(
                    "{}: not UTF-8 text (invalid byte at offset {})",
                    p.display(),
                    e.utf8_error().valid_up_to()
                ))
            })?;
            Case::parse(&text, &p.display().to_string(), set)
        }
    }
}

/// Everything derived from a case before a run.
pub struct Prepared {
    pub lattice: Lattice,
    pub model: Model,
    pub setup: TensionSetup,
    pub omega_bound: f64,
    pub dt: f64,
    pub dt_source: String,
}

/// Builds the lattice, the model, the loading and the time step.
pub fn prepare(case: &Case) -> Result<Prepared, CliError> {
    let lattice = case.box_spec().generate();
    let material = case.material();
    let model = Model::new(&lattice, &material, &BarFields::default());
    let (n, worst) = model.unstable_bars();
    if let Some(w) = worst {
        return Err(CliError::Case(format!(
            "{n} bars have kr < 1 (worst: bar {} with kr = {:.4}); the largest module size that works for this material is {:.6e} m",
            w.bar,
            w.kr,
            material.largest_stable_module()
        )));
    }
    let (omega_bound, label) = match case.run.time_step_bound {
        TimeStepBound::Gershgorin => (timestep::gershgorin(&model), "Gershgorin bound"),
        TimeStepBound::Power => (
            timestep::power_iteration(&model, 200) * 1.05,
            "power-iteration estimate x 1.05",
        ),
    };
    let (dt, dt_source) = match case.run.time_step {
        Some(dt) => (dt, "fixed by run.time_step".to_string()),
        None => (
            case.run.time_step_safety * 2.0 / omega_bound,
            format!("{} x 2 / omega_max ({label})", case.run.time_step_safety),
        ),
    };
    let setup = TensionSetup::new(
        &lattice,
        case.loading.strain_rate,
        case.loading.ramp_time,
        case.lateral(),
    );
    Ok(Prepared {
        lattice,
        model,
        setup,
        omega_bound,
        dt,
        dt_source,
    })
}

/// How the history is sampled: rows over the planned duration, or, for a run to failure,
/// over twice the time to the peak strain, with the interval doubling as needed.
pub fn sampling(case: &Case, dt: f64) -> Sampling {
    let r = &case.run;
    let horizon = if r.end_time.is_some() || r.end_strain.is_some() {
        case.planned_duration()
    } else {
        (2.0 * case.material().eps_p() / case.loading.strain_rate + 0.5 * case.loading.ramp_time)
            .min(case.planned_duration())
    };
    let every = (horizon / case.output.samples as f64 / dt).round().max(1.0);
    Sampling {
        every: if every.is_finite() && every < 1e15 {
            every as u64
        } else {
            1
        },
        max_rows: 2 * case.output.samples,
    }
}

fn thread_pool(n: usize) -> Result<rayon::ThreadPool, CliError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start {n} threads: {e}")))
}

/// Prepares an output directory: created if missing; refused if not empty unless `force`.
fn prepare_out(dir: &Path, force: bool) -> Result<(), CliError> {
    if dir.exists() {
        if !dir.is_dir() {
            return Err(CliError::io(dir, "exists and is not a directory"));
        }
        let mut entries = std::fs::read_dir(dir).map_err(|e| CliError::io(dir, e))?;
        if entries.next().is_some() && !force {
            return Err(CliError::io(
                dir,
                "the output directory exists and is not empty; use --force to write into it, or choose another with --out",
            ));
        }
    } else {
        std::fs::create_dir_all(dir).map_err(|e| CliError::io(dir, e))?;
    }
    Ok(())
}

/// `ldem run`.
pub fn run(a: RunArgs) -> Result<(), CliError> {
    let case = load_case(a.case.as_deref(), &a.set)?;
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
    pub responses: tension::Responses,
    /// How it stopped (`failed`, `end_time`, `end_strain`).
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
    let pool = thread_pool(threads)?;
    let threads = pool.current_num_threads();
    prepare_out(out, force)?;
    output::write_atomic(&out.join("case.toml"), case.to_toml().as_bytes())?;
    pool.install(|| run_in(case, out, threads, quiet))
}

fn run_in(case: &Case, out: &Path, threads: usize, quiet: bool) -> Result<RunOutcome, CliError> {
    let p = prepare(case)?;
    let Prepared {
        lattice,
        model,
        setup,
        omega_bound,
        dt,
        ..
    } = p;
    let (nodes, bars) = (lattice.node_count(), lattice.bar_count());
    drop(lattice);
    let sampling = sampling(case, dt);
    let stop = case.stop_rule();
    let eps_p = case.material().eps_p();
    let mut solver =
        Solver::new(model, setup.loading.clone(), dt).map_err(|e| CliError::Case(e.to_string()))?;
    let mut rows: Vec<Sample> = Vec::new();
    let start = Instant::now();
    let mut progress = Progress::new(quiet, case, dt);
    // Frames at every `frame_ratio`-th history row, thinned with the history.
    let frame_ratio = case
        .output
        .samples
        .div_ceil(case.output.frames.max(1))
        .max(1);
    let frames =
        std::cell::RefCell::new(crate::pictures::Frames::new(sampling.every * frame_ratio));
    let mut frame_error: Option<CliError> = None;
    let want_frames = case.output.frames > 0;
    let result = tension::run(
        &mut solver,
        &setup,
        &stop,
        sampling,
        |s| {
            progress.tick(s, eps_p);
            let mut fr = frames.borrow_mut();
            if want_frames
                && frame_error.is_none()
                && s.steps() % fr.every == 0
                && let Err(e) = fr.write(out, s)
            {
                frame_error = Some(e);
            }
            frame_error.is_none()
        },
        |e| match e {
            Event::Sample(s) => rows.push(*s),
            Event::Decimate(k) => {
                rows.retain(|s| s.step % k == 0);
                if want_frames {
                    frames.borrow_mut().thin(out, k * frame_ratio);
                }
            }
        },
    );
    if let Some(e) = frame_error {
        return Err(e);
    }
    progress.finish();
    let wall = start.elapsed().as_secs_f64();
    let (responses, status, failure) = match result {
        Ok((r, reason)) => (r, reason.name().to_string(), None),
        Err((e, r)) => (r, "numerical-failure".to_string(), Some(e)),
    };
    output::write_atomic(
        &out.join("history.csv"),
        output::history_csv(&rows).as_bytes(),
    )?;
    let r = &responses;
    let summary = serde_json::json!({
        "name": case.name,
        "version": env!("CARGO_PKG_VERSION"),
        "status": status,
        "sigma_f": r.sigma_f,
        "sigma_r": r.sigma_r,
        "eps_r": r.eps_r,
        "eps_max": r.eps_max,
        "energy_elastic_max": r.energy_elastic_max,
        "energy_kinetic_max": r.energy_kinetic_max,
        "energy_fracture_max": r.energy_fracture_max,
        "energy_fracture_final": r.energy_fracture_final,
        "energy_residual_max": r.energy_residual_max,
        "eps_p": eps_p,
        "nodes": nodes,
        "bars": bars,
        "steps": r.steps,
        "dt": dt,
        "omega_max_bound": omega_bound,
        "time_end": solver.time(),
        "history_rows": rows.len(),
        "damaged_bars": r.damaged_bars,
        "broken_bars": r.broken_bars,
        "threads": threads,
        "wall_seconds": wall,
        "bar_steps_per_second": bars as f64 * r.steps as f64 / wall.max(1e-9),
    });
    let text = serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n";
    output::write_atomic(&out.join("summary.json"), text.as_bytes())?;
    if case.output.vtk {
        output::write_atomic(&out.join("final.vtu"), output::vtu(&solver).as_bytes())?;
    }
    let mut frames = frames.into_inner();
    if want_frames {
        if frames.every > 0
            && !out
                .join(format!("frames/frame_{:09}.vtu", solver.steps()))
                .exists()
        {
            frames.write(out, &solver)?;
        }
        frames.finish(out)?;
    }
    if case.output.plots {
        crate::pictures::curves(out, &case.name, &rows)?;
        crate::pictures::lattice(out, &case.name, &solver)?;
    }
    if !quiet {
        eprintln!(
            "ldem: {status} after {} steps (t = {:.4e} s) in {wall:.1} s: sigma_r = {:.4e} Pa at strain {:.4e}, {} of {bars} bars broken; outputs in {}",
            r.steps,
            solver.time(),
            r.sigma_r,
            r.eps_r,
            r.broken_bars,
            out.display()
        );
    }
    if let Some(e) = failure {
        return Err(CliError::Numerical(format!(
            "{e}. What was computed so far is in {}. Try a smaller run.time_step_safety, or remove run.time_step.",
            out.display()
        )));
    }
    Ok(RunOutcome {
        responses,
        status,
        rows,
        summary,
    })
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
    fn new(quiet: bool, case: &Case, dt: f64) -> Progress {
        let planned = if case.run.end_time.is_some() || case.run.end_strain.is_some() {
            Some((case.planned_duration() / dt).ceil() as u64)
        } else {
            None
        };
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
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
        Progress {
            bar,
            quiet,
            last: Instant::now(),
            start: Instant::now(),
            planned_steps: planned,
        }
    }

    fn tick(&mut self, s: &Solver, eps_p: f64) {
        if self.quiet || s.steps() % 64 != 0 {
            return;
        }
        let now = Instant::now();
        if let Some(b) = &self.bar {
            b.set_position(s.steps());
            b.set_message(format!("t = {:.3e} s", s.time()));
            return;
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
            let strain_over = s.time() * 0.0 + eps_p * 0.0;
            let _ = strain_over;
            eprintln!(
                "ldem: step {} t = {:.4e} s, {:.0} steps/s{left}",
                s.steps(),
                s.time(),
                rate
            );
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// `ldem check`.
pub fn check(a: CheckArgs) -> Result<(), CliError> {
    let case = load_case(a.case.as_deref(), &a.set)?;
    for w in case.warnings() {
        println!("warning: {w}");
    }
    let p = prepare(&case)?;
    let mat = case.material();
    let m = &p.model;
    let l = case.geometry.module_size;
    let c = mat.wave_speed();
    let spec = case.box_spec();
    let dims = spec.dimensions();
    println!("case: {}", case.name);
    println!(
        "body: {} x {} x {} modules of {} m = {} x {} x {} m",
        spec.modules[0], spec.modules[1], spec.modules[2], l, dims[0], dims[1], dims[2]
    );
    println!("nodes: {}", m.node_count());
    println!("bars: {}", m.bar_count());
    println!(
        "total mass: {:.6e} kg (rho * volume = {:.6e} kg)",
        m.total_mass(),
        mat.density * dims[0] * dims[1] * dims[2]
    );
    let k = mat.constants();
    println!(
        "lattice constants: delta = {:.6}, phi = {:.6}",
        k.delta, k.phi
    );
    println!("eps_p: {:.6e}", mat.eps_p());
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
        match (case.run.end_time, case.run.end_strain) {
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
    let bytes = crate::memory_estimate(m.node_count(), m.bar_count());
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
            print!("{DEFAULT_CASE}");
            Ok(())
        }
        Some(p) => {
            if p.exists() && !force {
                return Err(CliError::io(&p, "exists; use --force to overwrite it"));
            }
            std::fs::write(&p, DEFAULT_CASE).map_err(|e| CliError::io(&p, e))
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
    let mut case = Case::default();
    case.name = "bench".into();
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
