//! From a case to a prepared model: one way to read a case (file, text or the default) and
//! one preparation (body, lattice, test, random fields, perturbed coordinates, kr clipping,
//! time step, sampling) that every caller uses.

use crate::case::{Case, DEFAULT_CASE, TimeStepBound};
use crate::error::Error;
use ldem_core::experiment::{Experiment, Sampling};
use ldem_core::lattice::Lattice;
use ldem_core::model::{BarFields, Model};
use ldem_core::timestep;
use std::path::Path;

/// Estimated peak bytes of a run with this many nodes, bars and entries of distinct bar
/// constants (`Model::table`; about one per bar with random fields or perturbed coordinates,
/// a few dozen otherwise): the solver and the model (120 bytes per node, 29 per bar, 41 per
/// entry, `docs/performance.md`), the lattice while the model is made, and the end of the run
/// (`final.vtu` and the pictures, about 40 bytes per bar). Measured on the default case at
/// 200 x 40 x 40 modules (657,881 nodes, 4,497,880 bars, 100 entries): 378 MB of peak
/// resident size, against this estimate's 425 MB.
pub fn memory_estimate(nodes: usize, bars: usize, entries: usize) -> u64 {
    nodes as u64 * 168 + bars as u64 * 70 + entries as u64 * 60
}

/// Reads and parses a case (the default one when no path is given).
pub fn load_case(path: Option<&Path>, set: &[String]) -> Result<Case, Error> {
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
            let meta = std::fs::metadata(p).map_err(|e| Error::io(p, e))?;
            if meta.len() > crate::case::MAX_CASE_BYTES as u64 {
                return Err(Error::Case(format!(
                    "{}: the case file is {} bytes; a case file is at most {} bytes",
                    p.display(),
                    meta.len(),
                    crate::case::MAX_CASE_BYTES
                )));
            }
            let bytes = std::fs::read(p).map_err(|e| Error::io(p, e))?;
            let text = String::from_utf8(bytes).map_err(|e| {
                Error::Case(format!(
                    "{}: not UTF-8 text (invalid byte at offset {})",
                    p.display(),
                    e.utf8_error().valid_up_to()
                ))
            })?;
            let empty = text
                .lines()
                .all(|l| l.trim().is_empty() || l.trim_start().starts_with('#'));
            if empty {
                return Err(Error::Case(format!(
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
    /// The Gershgorin bound \[rad/s\] when the case's bound was computed from it (the
    /// `gershgorin` and `bar-space` bounds), for `ldem check`.
    pub omega_gershgorin: Option<f64>,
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
/// The points are those of `lattice`'s bars; `bounds` the whole lattice's (the box the
/// fields are generated over, so that a part of the lattice samples the whole's field).
fn sample_fields(
    case: &Case,
    lattice: &Lattice,
    bounds: ([f64; 3], [f64; 3]),
    report: &mut Vec<String>,
) -> Result<BarFields, Error> {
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
    let mut one = |key: &str,
                   f: &Option<crate::case::FieldChoice>,
                   mean: f64,
                   purpose: Purpose|
     -> Result<Option<Vec<f64>>, Error> {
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
            .map_err(|e| Error::Case(format!("{key}: {e}")))?;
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

/// Perturbs the node coordinates of `lattice` as the case asks (nothing without
/// `random.coordinate_cv`). The test's node sets are selected on the regular lattice
/// (`setup`); the loaded and supported nodes keep their coordinate along the loading axis, so
/// that the end faces and the support and load lines stay planes.
fn perturb(
    case: &Case,
    setup: &Experiment,
    lattice: &mut Lattice,
    report: &mut Vec<String>,
) -> Result<(), Error> {
    if case.random.coordinate_cv <= 0.0 {
        return Ok(());
    }
    let mut p = lattice.positions.clone();
    let mut rng = ldem_field::Streams::new(seed_of(case)).stream(ldem_field::Purpose::Coordinates);
    ldem_field::perturb_coordinates(
        &mut p,
        case.random.coordinate_cv,
        case.geometry.module_size,
        &mut rng,
    )
    .map_err(|e| Error::Case(format!("random.coordinate_cv: {e}")))?;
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
    Ok(())
}

/// The model of `lattice` (the whole's, or a part's whose bar `b` is bar `bar_of(b)` of the
/// whole): the random fields sampled at its bars (over the whole lattice's `bounds`), the
/// material applied, the bars with `kr < 1` clipped or refused as the case says, its
/// softening law.
fn material_model(
    case: &Case,
    lattice: &Lattice,
    bounds: ([f64; 3], [f64; 3]),
    bar_of: impl Fn(usize) -> usize,
    report: &mut Vec<String>,
) -> Result<Model, Error> {
    let material = case.material();
    let fields = sample_fields(case, lattice, bounds, report)?;
    let mut model = Model::new(lattice, &material, &fields);
    let (n, worst) = model.unstable_bars();
    if let Some(w) = worst {
        let bar = bar_of(w.bar);
        match case.random.unstable_bars {
            crate::case::UnstablePolicy::Clip if case.random.is_random() => {
                model.update_bars(|_, mut k| {
                    (k.eps_r < k.eps_p).then(|| {
                        k.eps_r = k.eps_p;
                        k
                    })
                });
                report.push(format!(
                    "{n} bars had kr < 1 (worst {:.4}, bar {bar}): clipped to kr = 1 (random.unstable_bars = \"clip\"); they dissipate EA eps_p^2 l0 / 2, more than their Gf A_f",
                    w.kr
                ));
            }
            _ => {
                return Err(Error::Case(format!(
                    "{n} bars have kr < 1 (worst: bar {bar} with kr = {:.4}); the largest module size that works for this material is {:.6e} m{}",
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
    Ok(model)
}

/// Builds the body, its lattice, the test, the random fields, the model and the time step.
pub fn prepare(case: &Case) -> Result<Prepared, Error> {
    let body = crate::specimen::body(case)?;
    let mut lattice = body.generate();
    let setup = crate::specimen::experiment(case, &lattice, &body)?;
    let mut report = Vec::new();
    perturb(case, &setup, &mut lattice, &mut report)?;
    let bounds = lattice.bounds();
    let model = material_model(case, &lattice, bounds, |b| b, &mut report)?;
    let TimeStep {
        omega_bound,
        omega_gershgorin,
        dt,
        dt_source,
    } = time_step(case, |bound| match bound {
        TimeStepBound::Gershgorin => {
            let g = timestep::gershgorin(&model);
            Ok((g, g))
        }
        TimeStepBound::BarSpace => Ok(timestep::bar_space_and_gershgorin(
            &model,
            timestep::BAR_ITERATIONS,
        )),
        TimeStepBound::Power => Ok((timestep::power_iteration(&model, 200) * 1.05, f64::NAN)),
    })?;
    Ok(Prepared {
        body,
        lattice,
        model,
        setup,
        omega_bound,
        omega_gershgorin,
        dt,
        dt_source,
        report,
    })
}

/// A case's time step and the bound on the highest frequency it comes from.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeStep {
    /// The bound \[rad/s\] (`run.time_step_bound`).
    pub omega_bound: f64,
    /// The Gershgorin bound \[rad/s\] when the bound was computed from it (the `gershgorin`
    /// and `bar-space` bounds), for `ldem check`.
    pub omega_gershgorin: Option<f64>,
    pub dt: f64,
    pub dt_source: String,
}

/// The time step of `case` from `bound`, which gives the case's bound and the Gershgorin
/// bound (NaN for the power-iteration estimate, which is not computed from it):
/// `run.time_step_safety x 2 / omega_max`, or `run.time_step` when set (docs/model.md §5).
fn time_step(
    case: &Case,
    bound: impl FnOnce(TimeStepBound) -> Result<(f64, f64), Error>,
) -> Result<TimeStep, Error> {
    let (omega_bound, g) = bound(case.run.time_step_bound)?;
    let label = match case.run.time_step_bound {
        TimeStepBound::Gershgorin => "Gershgorin bound",
        TimeStepBound::BarSpace => "bar-space Gershgorin bound",
        TimeStepBound::Power => "power-iteration estimate x 1.05",
    };
    let (dt, dt_source) = match case.run.time_step {
        Some(dt) => (dt, "fixed by run.time_step".to_string()),
        None => (
            case.run.time_step_safety * 2.0 / omega_bound,
            format!("{} x 2 / omega_max ({label})", case.run.time_step_safety),
        ),
    };
    Ok(TimeStep {
        omega_bound,
        omega_gershgorin: (!g.is_nan()).then_some(g),
        dt,
        dt_source,
    })
}

/// The time step of a case in parts: every part calls it at once with its own share (its
/// model and place, [`prepare_part`]'s or `part::part_of`'s, and every part's own nodes) and
/// gets the time step [`prepare`] computes from the whole lattice, bit for bit
/// (`ldem_core::part::bounds_in_parts`). The power-iteration estimate
/// (`run.time_step_bound = "power"`) needs the whole lattice: every part refuses it alike.
pub fn time_step_in_parts<T: ldem_core::part::Transport>(
    case: &Case,
    model: &Model,
    part: &ldem_core::part::Part,
    ranges: &[(usize, usize)],
    transport: &mut T,
) -> Result<TimeStep, Error> {
    time_step(case, |bound| {
        let iterations = match bound {
            TimeStepBound::Gershgorin => None,
            TimeStepBound::BarSpace => Some(timestep::BAR_ITERATIONS),
            TimeStepBound::Power => {
                return Err(Error::Usage(
                    "run.time_step_bound = \"power\" needs the whole lattice in one process; a part of a run in parts computes \"bar-space\" or \"gershgorin\"".into(),
                ));
            }
        };
        ldem_core::part::bounds_in_parts(model, part, ranges, iterations, transport)
            .map_err(|e| Error::Case(format!("the time-step bound in parts: {e}")))
    })
}

/// What one part of a lattice in parts needs before a run (`docs/parallel.md`), made without
/// the whole lattice's bars: the whole test and counts, the split, and the part's own model.
pub struct PreparedPart {
    /// The whole lattice's test (its node sets and loading).
    pub setup: Experiment,
    /// The whole lattice's nodes and bars.
    pub nodes: usize,
    pub bars: usize,
    /// Every part's own nodes, in order ([`ldem_core::part::split_counted`]).
    pub ranges: Vec<(usize, usize)>,
    /// The part's model (its nodes from [`ldem_core::part::Part::base`], its halo bars, then
    /// its own bars), bit for bit what [`ldem_core::part::part_of`] takes from the whole
    /// lattice's prepared model.
    pub model: Model,
    /// Where it lies in the whole.
    pub part: ldem_core::part::Part,
}

/// Prepares part `index` of a case split into `count` parts, as [`prepare`] does the whole
/// but for the bars: the body's nodes (36 bytes each) and the whole test, the random
/// coordinates, the bars counted slab by slab, the split, then only the slabs of this part's
/// bars made, the random fields sampled at them and the material applied to them. The time
/// step is not computed (it needs every bar; a run in parts takes part 0's).
pub fn prepare_part(case: &Case, index: usize, count: usize) -> Result<PreparedPart, Error> {
    let body = crate::specimen::body(case)?;
    let mut nodes = body.nodes();
    let setup = crate::specimen::experiment(case, &nodes.lattice, &body)?;
    let mut report = Vec::new();
    perturb(case, &setup, &mut nodes.lattice, &mut report)?;
    let bounds = nodes.lattice.bounds();
    let bar_start = body.bar_start(&nodes);
    let ranges = ldem_core::part::split_counted(&bar_start, count)
        .map_err(|e| Error::Usage(e.to_string()))?;
    let &(lo, hi) = ranges
        .get(index)
        .ok_or_else(|| Error::Usage(format!("part {index} of {count}")))?;
    let (lattice, part) = body.part_lattice(&nodes, &bar_start, &setup.loading, index, lo, hi);
    let (n, b) = (
        nodes.lattice.node_count(),
        bar_start[bar_start.len() - 1] as usize,
    );
    drop(nodes);
    let global = |k: usize| match part.halo_ids.get(k) {
        Some(&g) => g as usize,
        None => part.bar_lo + k - part.halo_bars,
    };
    let model = material_model(case, &lattice, bounds, global, &mut report)?;
    Ok(PreparedPart {
        setup,
        nodes: n,
        bars: b,
        ranges,
        model,
        part,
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
