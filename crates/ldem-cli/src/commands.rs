//! The sub-commands.

use crate::case::{Case, DEFAULT_CASE, Interval, TimeStepBound};
use crate::error::CliError;
use crate::output;
use ldem_core::experiment::{self as tension, Event, Experiment, Sample, Sampling};
use ldem_core::lattice::{Family, Lattice};
use ldem_core::model::{BarFields, Model};
use ldem_core::solver::Solver;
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
    /// The bar kernel: auto (the fastest this CPU runs), scalar, avx2 or avx512.
    #[arg(long, default_value = "auto")]
    pub kernel: String,
}

/// Reads and parses a case (the default one when no path is given).
pub fn load_case(path: Option<&Path>, set: &[String]) -> Result<Case, CliError> {
    match path {
        None => {
            let mut case = Case::parse(DEFAULT_CASE, "default case", set)?;
            if case.geometry.voxels.is_some() {
                crate::specimen::resolve_voxels(&mut case, None)?;
                case.validate()?;
            }
            Ok(case)
        }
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
            let empty = text
                .lines()
                .all(|l| l.trim().is_empty() || l.trim_start().starts_with('#'));
            if empty {
                return Err(CliError::Case(format!(
                    "{}: the case file is empty; `ldem init FILE` writes a complete, commented one (or leave out CASE to run the default case)",
                    p.display()
                )));
            }
            let mut case = Case::parse(&text, &p.display().to_string(), set)?;
            if case.geometry.voxels.is_some() {
                crate::specimen::resolve_voxels(&mut case, p.parent())?;
                case.validate()?;
            }
            Ok(case)
        }
    }
}

/// Everything derived from a case before a run.
pub struct Prepared {
    pub body: ldem_core::body::Body,
    pub lattice: Lattice,
    pub model: Model,
    pub setup: Experiment,
    pub omega_bound: f64,
    pub dt: f64,
    pub dt_source: String,
    /// Lines on the random fields and clipped bars, for `ldem check`.
    pub report: Vec<String>,
}

/// The seed a case's draws come from (0 when nothing is random and no seed is set).
pub fn seed_of(case: &Case) -> u64 {
    case.random.seed.unwrap_or(0)
}

/// Gives a case that draws at random and has no seed one from the clock.
pub fn resolve_seed(case: &mut Case) {
    if case.random.seed.is_none() && case.random.is_random() {
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(1);
        case.random.seed = Some(t % 1_000_000_007);
    }
}

/// Samples the random fields of a case at the bar midpoints.
fn sample_fields(
    case: &Case,
    lattice: &Lattice,
    report: &mut Vec<String>,
) -> Result<BarFields, CliError> {
    use ldem_field::{Correlation, FieldSpec, FieldStats, Generator, Purpose, Streams, Weibull};
    let streams = Streams::new(seed_of(case));
    let mids: Vec<[f64; 3]> = lattice
        .ends
        .iter()
        .map(|&[i, j]| {
            let (a, b) = (lattice.positions[i as usize], lattice.positions[j as usize]);
            [
                0.5 * (a[0] + b[0]),
                0.5 * (a[1] + b[1]),
                0.5 * (a[2] + b[2]),
            ]
        })
        .collect();
    let bounds = lattice.bounds();
    let mut one = |key: &str,
                   f: &Option<crate::case::FieldChoice>,
                   mean: f64,
                   purpose: Purpose|
     -> Result<Option<Vec<f64>>, CliError> {
        let Some(f) = f else { return Ok(None) };
        if f.cv == 0.0 {
            return Ok(None);
        }
        let spec = FieldSpec {
            mean,
            cv: f.cv,
            correlation_length: f.correlation_length.per_axis(),
            generator: match f.generator {
                crate::case::GeneratorChoice::Poles => Generator::Poles,
                crate::case::GeneratorChoice::Spectral => Generator::Spectral,
            },
            correlation: match f.correlation {
                crate::case::CorrelationChoice::Exponential => Correlation::Exponential,
                crate::case::CorrelationChoice::Gaussian => Correlation::Gaussian,
            },
        };
        let values = ldem_field::sample(&spec, bounds, &mids, &mut streams.stream(purpose))
            .map_err(|e| CliError::Case(format!("{key}: {e}")))?;
        if let (Ok(st), Ok(w)) = (FieldStats::new(&values), Weibull::from_mean_cv(mean, f.cv)) {
            let (q05, q95) = (w.quantile(0.05), w.quantile(0.95));
            report.push(format!(
                "{key}: Weibull shape {:.4}, sampled mean {:.6e} (target {mean:.6e}), CV {:.4} (target {}), min {:.4e}, max {:.4e}; {} bars below the 5 % quantile {q05:.4e}, {} above the 95 % quantile {q95:.4e}",
                w.shape,
                st.mean,
                st.cv,
                f.cv,
                st.min,
                st.max,
                st.count_below(q05),
                st.count_above(q95)
            ));
        }
        Ok(Some(values))
    };
    let m = &case.material;
    Ok(BarFields {
        fracture_energy: one(
            "random.fracture_energy",
            &case.random.fracture_energy,
            m.fracture_energy,
            Purpose::FractureEnergy,
        )?,
        young_modulus: one(
            "random.young_modulus",
            &case.random.young_modulus,
            m.young_modulus,
            Purpose::YoungModulus,
        )?,
    })
}

/// Builds the body, its lattice, the test, the random fields, the model and the time step.
pub fn prepare(case: &Case) -> Result<Prepared, CliError> {
    let body = crate::specimen::body(case)?;
    let mut lattice = body.generate();
    let material = case.material();
    // The test's node sets are selected on the regular lattice; perturbed coordinates keep the
    // loaded and supported nodes' coordinate along the loading axis, so that the end faces
    // and the support and load lines stay planes.
    let setup = crate::specimen::experiment(case, &lattice, &body)?;
    let mut report = Vec::new();
    if case.random.coordinate_cv > 0.0 {
        let mut p = lattice.positions.clone();
        let mut rng =
            ldem_field::Streams::new(seed_of(case)).stream(ldem_field::Purpose::Coordinates);
        ldem_field::perturb_coordinates(
            &mut p,
            case.random.coordinate_cv,
            case.geometry.module_size,
            &mut rng,
        )
        .map_err(|e| CliError::Case(format!("random.coordinate_cv: {e}")))?;
        for set in setup.sets.iter().filter(|s| s.report) {
            let a = setup.axis.index();
            for &i in &set.nodes {
                p[i as usize][a] = lattice.positions[i as usize][a];
            }
        }
        lattice.positions = p;
        report.push(format!(
            "node coordinates perturbed by N(0,1) * {} * L (the loaded and supported nodes kept in place along the loading axis)",
            case.random.coordinate_cv
        ));
    }
    let fields = sample_fields(case, &lattice, &mut report)?;
    let mut model = Model::new(&lattice, &material, &fields);
    let (n, worst) = model.unstable_bars();
    if let Some(w) = worst {
        match case.random.unstable_bars {
            crate::case::UnstablePolicy::Clip if case.random.is_random() => {
                for b in 0..model.bar_count() {
                    if model.eps_r[b] < model.eps_p[b] {
                        model.eps_r[b] = model.eps_p[b];
                    }
                }
                report.push(format!(
                    "{n} bars had kr < 1 (worst {:.4}, bar {}): clipped to kr = 1 (random.unstable_bars = \"clip\"); they dissipate EA eps_p^2 l0 / 2, more than their Gf A_f",
                    w.kr, w.bar
                ));
            }
            _ => {
                return Err(CliError::Case(format!(
                    "{n} bars have kr < 1 (worst: bar {} with kr = {:.4}); the largest module size that works for this material is {:.6e} m{}",
                    w.bar,
                    w.kr,
                    material.largest_stable_module(),
                    if case.random.is_random() {
                        "; or lower random.coordinate_cv, or set random.unstable_bars = \"clip\""
                    } else {
                        ""
                    }
                )));
            }
        }
    }
    model.set_softening(case.softening());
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
    Ok(Prepared {
        body,
        lattice,
        model,
        setup,
        omega_bound,
        dt,
        dt_source,
        report,
    })
}

/// How the history is sampled: rows over the planned duration, or, for a run to failure,
/// over twice the time to the peak strain, with the interval doubling as needed.
pub fn sampling(case: &Case, dt: f64) -> Sampling {
    let r = &case.run;
    let horizon = if r.end_time.is_some() || case.end_strain().is_some() {
        case.planned_duration()
    } else {
        (2.0 * case.material().eps_p() / crate::specimen::nominal_strain_rate(case)
            + 0.5 * case.loading.ramp_time)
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
pub fn prepare_out(dir: &Path, force: bool) -> Result<(), CliError> {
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
    pub responses: tension::Responses,
    /// How it stopped (`failed`, `end_time`, `end_strain`).
    #[allow(dead_code)]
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
    with_status(out, None, 0, || {
        pool.install(|| run_in(case, out, threads, quiet, None))
    })
}

/// Marks a run directory `running`, runs `f`, and marks it `failed` with the reason if `f`
/// fails in a way that did not write its own status (numerical failures and interruptions
/// do).
fn with_status<T>(
    out: &Path,
    note: Option<&str>,
    step: u64,
    f: impl FnOnce() -> Result<T, CliError>,
) -> Result<T, CliError> {
    crate::signals::install();
    write_status(out, "running", note, step, 0.0)?;
    let result = f();
    if let Err(e) = &result
        && !matches!(e, CliError::Interrupted { .. } | CliError::Numerical(_))
    {
        let _ = write_status(out, "failed", Some(&e.to_string()), 0, 0.0);
    }
    result
}

/// `ldem run --resume DIR`: continues a run from its checkpoint, refusing one of another case
/// or version.
fn resume(dir: &Path, threads: Option<usize>, quiet: bool) -> Result<(), CliError> {
    let cp = dir.join("case.toml");
    let text = std::fs::read_to_string(&cp).map_err(|e| CliError::io(&cp, e))?;
    let case = Case::parse(&text, &cp.display().to_string(), &[])?;
    let ck = crate::checkpoint::Checkpoint::read(dir)?;
    if ck.case_text != case.to_toml() {
        return Err(CliError::Case(format!(
            "{}: the checkpoint belongs to another case than {}; start a new run instead",
            dir.join(crate::checkpoint::FILE).display(),
            cp.display()
        )));
    }
    let pool = thread_pool(threads.unwrap_or(case.run.threads as usize))?;
    let n = pool.current_num_threads();
    let step = ck.solver.step;
    if !quiet {
        eprintln!("ldem: resuming at step {step} on {n} threads");
    }
    with_status(dir, Some("resumed"), step, || {
        pool.install(|| run_in(&case, dir, n, quiet, Some(ck)))
    })
    .map(|_| ())
}

/// Writes `status.json`: `running`, `finished` (with how the run stopped), `failed` (with the
/// reason) or `interrupted`, and the step and time reached.
pub fn write_status(
    out: &Path,
    status: &str,
    reason: Option<&str>,
    step: u64,
    time: f64,
) -> Result<(), CliError> {
    let v = serde_json::json!({
        "status": status,
        "reason": reason,
        "step": step,
        "time": time,
        "version": env!("CARGO_PKG_VERSION"),
    });
    let text = serde_json::to_string_pretty(&v).unwrap_or_default() + "\n";
    output::write_atomic(&out.join("status.json"), text.as_bytes())
}

/// Wall seconds between rewrites of `history.csv` during a run.
const FLUSH_SECONDS: f64 = 10.0;

fn run_in(
    case: &Case,
    out: &Path,
    threads: usize,
    quiet: bool,
    resume: Option<crate::checkpoint::Checkpoint>,
) -> Result<RunOutcome, CliError> {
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
    let columns = setup.columns();
    let sampling = sampling(case, dt);
    let stop = case.stop_rule();
    let eps_p = case.material().eps_p();
    let mut solver =
        Solver::new(model, setup.loading.clone(), dt).map_err(|e| CliError::Case(e.to_string()))?;
    let mut run_state = tension::RunState::new(sampling);
    let mut resumed_rows = Vec::new();
    let mut resumed_frames = None;
    if let Some(ck) = resume {
        let resumed_step = ck.solver.step;
        solver
            .restore(ck.solver)
            .map_err(|e| CliError::Case(format!("the checkpoint does not fit the case: {e}")))?;
        run_state = ck.run;
        resumed_rows = ck.rows;
        // Frames the interrupted run wrote after its checkpoint are written again.
        if let Ok(entries) = std::fs::read_dir(out.join("frames")) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().to_string();
                let step = name
                    .strip_prefix("frame_")
                    .and_then(|n| n.strip_suffix(".vtu"))
                    .and_then(|n| n.parse::<u64>().ok());
                if step.is_some_and(|k| k >= resumed_step) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        resumed_frames = Some((ck.frame_every, ck.frames));
    }
    let case_text = case.to_toml();
    let checkpoint_every = case
        .run
        .checkpoint_every
        .interval()
        .map_err(CliError::Case)?;
    let mut last_checkpoint = Instant::now();
    let mut checkpoint_error: Option<CliError> = None;
    let rows: std::cell::RefCell<Vec<Sample>> = std::cell::RefCell::new(resumed_rows);
    let start = Instant::now();
    let mut last_flush = Instant::now();
    let mut flush_error: Option<CliError> = None;
    let mut progress = Progress::new(quiet, case, dt);
    // Frames at every `frame_ratio`-th history row, thinned with the history.
    let frame_ratio = case
        .output
        .samples
        .div_ceil(case.output.frames.max(1))
        .max(1);
    let frames = std::cell::RefCell::new(match resumed_frames {
        Some((every, written)) => crate::pictures::Frames::resumed(every, written),
        None => crate::pictures::Frames::new(sampling.every * frame_ratio),
    });
    let mut frame_error: Option<CliError> = None;
    let want_frames = case.output.frames > 0;
    let result = tension::run_from(
        &mut solver,
        &setup,
        &stop,
        sampling,
        &mut run_state,
        |s, st| {
            progress.tick(s);
            // The frame of the last step first, so that a checkpoint lists it.
            {
                let mut fr = frames.borrow_mut();
                if want_frames
                    && frame_error.is_none()
                    && fr.due(s)
                    && let Err(e) = fr.write(out, s)
                {
                    frame_error = Some(e);
                }
            }
            let due = match checkpoint_every {
                Interval::Never => false,
                Interval::Seconds(sec) => last_checkpoint.elapsed().as_secs_f64() >= sec,
                Interval::Steps(k) => s.steps() > 0 && s.steps().is_multiple_of(k),
            };
            let stopping = crate::signals::received() != 0;
            if (due || stopping) && checkpoint_error.is_none() && !st.failed {
                last_checkpoint = Instant::now();
                let fr = frames.borrow();
                let ck = crate::checkpoint::Checkpoint {
                    case_text: case_text.clone(),
                    solver: s.state(),
                    run: *st,
                    rows: rows.borrow().clone(),
                    frames: fr.written().to_vec(),
                    frame_every: fr.every,
                };
                drop(fr);
                if let Err(e) =
                    output::write_atomic(&out.join(crate::checkpoint::FILE), &ck.encode())
                {
                    checkpoint_error = Some(e);
                }
            }
            // history.csv on disk is at most FLUSH_SECONDS behind the run.
            if last_flush.elapsed().as_secs_f64() >= FLUSH_SECONDS && flush_error.is_none() {
                last_flush = Instant::now();
                let text = output::history_csv(&rows.borrow(), &columns);
                if let Err(e) = output::write_atomic(&out.join("history.csv"), text.as_bytes()) {
                    flush_error = Some(e);
                }
            }
            if stopping || flush_error.is_some() || checkpoint_error.is_some() {
                return false;
            }
            frame_error.is_none()
        },
        |e| match e {
            Event::Sample(s) => rows.borrow_mut().push(s.clone()),
            Event::Decimate(k) => {
                rows.borrow_mut().retain(|s| s.step % k == 0);
                if want_frames {
                    frames.borrow_mut().thin(out, k * frame_ratio);
                }
            }
        },
    );
    let rows = rows.into_inner();
    if let Some(e) = frame_error.or(flush_error).or(checkpoint_error) {
        return Err(e);
    }
    progress.finish();
    let wall = start.elapsed().as_secs_f64();
    let (responses, status, said, failure) = match result {
        Ok((r, reason)) => (r, reason.name().to_string(), reason.describe(), None),
        Err(b) => {
            let (e, r) = *b;
            (
                r,
                "numerical-failure".to_string(),
                "numerical failure",
                Some(e),
            )
        }
    };
    output::write_atomic(
        &out.join("history.csv"),
        output::history_csv(&rows, &columns).as_bytes(),
    )?;
    let r = &responses;
    let summary = serde_json::json!({
        "name": case.name,
        "version": env!("CARGO_PKG_VERSION"),
        "status": status,
        "test": setup.kind.name(),
        "sigma_f": r.sigma_f,
        "sigma_r": r.sigma_r,
        "eps_r": r.eps_r,
        "eps_max": r.eps_max,
        "energy_elastic_max": r.energy_elastic_max,
        "energy_kinetic_max": r.energy_kinetic_max,
        "energy_fracture_max": r.energy_fracture_max,
        "energy_fracture_final": r.energy_fracture_final,
        "energy_residual_max": r.energy_residual_max,
        "peak_load": r.peak_load,
        "displacement_at_peak": r.displacement_at_peak,
        "sigma_n": r.sigma_r,
        "sigma_n_formula": setup.stress_formula,
        "kinetic_ratio_at_peak": r.kinetic_ratio_at_peak,
        "characteristic_size": setup.characteristic_size,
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
        frames.write(out, &solver)?;
        frames.finish(out)?;
    }
    if case.output.plots {
        crate::pictures::curves(out, &case.name, &rows, &columns)?;
        crate::pictures::lattice(out, &case.name, &solver)?;
    }
    if !quiet {
        eprintln!(
            "ldem: {said} after {} steps (t = {:.4e} s) in {wall:.1} s: peak load {:.4e} N, {} = {:.4e} Pa at strain {:.4e}, {} of {bars} bars broken; outputs in {}",
            r.steps,
            solver.time(),
            r.peak_load,
            if setup.kind == ldem_core::experiment::TestKind::Tension {
                "sigma_r"
            } else {
                "sigma_n"
            },
            r.sigma_r,
            r.eps_r,
            r.broken_bars,
            out.display()
        );
    }
    if !quiet && r.kinetic_ratio_at_peak > 0.01 {
        eprintln!(
            "ldem: warning: at the peak load the kinetic energy was {:.1} % of the external work: the test was not quasi-static, and the peak holds a dynamic part; a lower loading.strain_rate, a longer loading.ramp_time or more damping makes it so (ldem check prints the loading time in wave transits)",
            100.0 * r.kinetic_ratio_at_peak
        );
    }
    let signal = crate::signals::received();
    if let Some(e) = &failure {
        write_status(
            out,
            "failed",
            Some(&format!("numerical failure: {e}")),
            r.steps,
            solver.time(),
        )?;
    } else if status == "interrupted" {
        write_status(
            out,
            "interrupted",
            Some(&format!("signal {signal}")),
            r.steps,
            solver.time(),
        )?;
        return Err(CliError::Interrupted {
            signal,
            message: format!("outputs so far are in {}", out.display()),
        });
    } else {
        write_status(out, "finished", Some(&status), r.steps, solver.time())?;
    }
    if let Some(e) = failure {
        return Err(CliError::Numerical(format!(
            "{e}. What was computed so far, the state at that step included (final.vtu), is in {}. Try a smaller run.time_step_safety (or remove run.time_step), a finer lattice, or a velocity ramp (loading.ramp_time) for a fast loading.",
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
        let planned = if case.run.end_time.is_some() || case.end_strain().is_some() {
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

    fn tick(&mut self, s: &Solver) {
        if self.quiet || !s.steps().is_multiple_of(64) {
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
    let mut case = load_case(a.case.as_deref(), &a.set)?;
    if let Some(s) = a.seed {
        case.random.seed = Some(s);
    }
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
    let rate = crate::specimen::nominal_strain_rate(&case);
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
