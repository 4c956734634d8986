//! Heterogeneity studies: Monte Carlo realizations of a case with random fields
//! ([`monte_carlo`]), the size effect of geometrically similar specimens ([`size_effect`])
//! and the rate effect ([`rate_effect`]), with their statistics and fits, as typed results.
//!
//! Every realization is one run on one thread; the realizations run in parallel on
//! [`StudyOptions::threads`], and their results are collected in realization order, so a
//! study's results do not depend on the number of threads. The seed of realization `k` of a
//! Monte Carlo study is `Streams::new(seed).realization_seed(k)`; in the size- and
//! rate-effect studies, group `i` (a size or a rate) draws from
//! `Streams::new(seed).realization(i)`, so realization `k` of group `i` has the seed
//! `Streams::new(seed).realization(i).realization_seed(k)`: independent of the other groups
//! and of the number of realizations. `seed` is the case's `random.seed` (one from the clock
//! if it has none and draws at random, as for a run).
//!
//! A study keeps no files. A caller that wants each realization's outputs (its run
//! directory) gives a [`RecorderFactory`]: it makes a [`Recorder`] (an [`Observer`] with a
//! `finish`) for each realization, which sees the run and its result.
//!
//! A study can be continued: realizations it finished before (recorded by the caller, e.g.
//! in a journal of the study's directory) are given in [`StudyOptions::done`] and are taken
//! as they are instead of being run again, so a study resumed after an interruption gives
//! the same results as one never interrupted.
//!
//! A study whose stop flag is set starts no new realization; the running ones stop at their
//! next step (their recorders finish them as interrupted), and the study returns
//! [`Error::Interrupted`] (signal 0): an interrupted study has no statistics.

use crate::response::Response;
use crate::run::{Observer, RunOptions, RunResult, StopReason, run_prepared, thread_pool};
use crate::stats::{Bazant, PowerLaw, Stats, bazant_fit, interpolate, power_law_fit};
use ldem_case::{Case, Error, prepare, resolve_seed, seed_of};
use ldem_core::experiment::{Responses, Sample};
use ldem_field::Streams;
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The responses a study reports per realization and summarises, in the order of its files.
pub const RESPONSES: [Response; 9] = [
    Response::SigmaF,
    Response::SigmaR,
    Response::EpsR,
    Response::EpsMax,
    Response::EnergyElasticMax,
    Response::EnergyKineticMax,
    Response::EnergyFractureMax,
    Response::EnergyFractureFinal,
    Response::BrokenBars,
];

/// Points of a Monte Carlo study's mean stress-strain curve.
pub const MEAN_CURVE_POINTS: usize = 201;

/// The most realizations a study takes (per group).
pub const MAX_REALIZATIONS: usize = 100_000;

/// One realization to run, as a [`Recorder`] sees it.
#[derive(Clone, Debug)]
pub struct Realization {
    /// The group (size or rate; 0 in a Monte Carlo study).
    pub group: usize,
    /// The realization within its group.
    pub k: usize,
    /// Its seed.
    pub seed: u64,
    /// Its case: the group's with the seed set and the name of the realization, without
    /// plots, VTK or frames.
    pub case: Case,
    /// How messages name it: `realization 3`, `size_D0.24m, realization 3`.
    pub label: String,
    /// A directory for its outputs, relative to the study's: `realizations/k0003`,
    /// `size_D0.24m/k0003`.
    pub dir: PathBuf,
}

/// Sees one realization's run ([`Observer`]) and its result.
pub trait Recorder: Observer + Send {
    /// After the run (finished, interrupted or failed numerically), before the study judges
    /// it, with the b-value of its acoustic emission; an error ends the study.
    fn finish(
        &mut self,
        _result: &RunResult,
        _b_value: Option<&crate::ae::BValue>,
    ) -> Result<(), Error> {
        Ok(())
    }
    /// The run could not be prepared or started.
    fn failed(&mut self, _error: &Error) {}
}

/// Makes the [`Recorder`] of a realization, before it runs; an error ends the study.
pub type RecorderFactory = dyn Fn(&Realization) -> Result<Box<dyn Recorder>, Error> + Send + Sync;

/// How to run a study.
#[derive(Clone, Default)]
pub struct StudyOptions {
    /// Worker threads, realizations running in parallel; `None`: the case's `run.threads`
    /// (0 there: one per core).
    pub threads: Option<usize>,
    /// Set to `true` to stop the study (see the module's documentation).
    pub stop: Option<Arc<AtomicBool>>,
    /// Makes each realization's recorder; `None`: nothing is recorded.
    pub recorder: Option<Arc<RecorderFactory>>,
    /// Realizations finished before, as `(group, result)`: a realization whose group, `k`
    /// and seed match one of them is not run (and gets no recorder); its result is taken
    /// as it is. Only complete runs belong here (a stop reason for which
    /// [`StopReason::is_complete`] holds); others are run again.
    pub done: Vec<(usize, RealizationResult)>,
    /// `Some((part, parts))`: run only this part's share of the realizations, those whose
    /// index in the study's order (groups one after the other) is `part` modulo `parts` (the
    /// ranks of an MPI job, each its share, their recorders writing into one study). The study
    /// then ends with [`Error::Interrupted`] (signal 0, a message starting with
    /// [`SHARE_DONE`]) once its share is done; the study's results come from a run without a
    /// share over every realization `done`.
    pub share: Option<(usize, usize)>,
}

/// How a study run with [`StudyOptions::share`] says that its share is done.
pub const SHARE_DONE: &str = "ran its share of the realizations";

/// What a realization gave.
#[derive(Clone, Debug)]
pub struct RealizationResult {
    /// The realization within its group.
    pub k: usize,
    /// Its seed.
    pub seed: u64,
    /// How its run ended: [`StopReason::SpecimenFailed`], or one of the planned ends.
    pub stop_reason: StopReason,
    /// Its response measures.
    pub responses: Responses,
    /// Its history rows.
    pub rows: Vec<Sample>,
    /// The b-value of its acoustic emission over the whole run (its bar ruptures read with
    /// the case's `[ae]` keys, [`crate::ae::analyse`]); `None` with too few events.
    pub b_value: Option<crate::ae::BValue>,
}

impl RealizationResult {
    /// The value of a response.
    pub fn value(&self, r: Response) -> f64 {
        r.of(&self.responses)
    }

    /// The stress-strain curve: (nominal strain, nominal stress \[Pa\]) of the history rows.
    pub fn curve(&self) -> Vec<(f64, f64)> {
        self.rows.iter().map(|s| (s.strain, s.stress)).collect()
    }
}

/// One point of a mean stress-strain curve.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct CurvePoint {
    /// Nominal strain.
    pub strain: f64,
    /// Mean nominal stress \[Pa\] of the realizations there (`None` if none is).
    pub mean: Option<f64>,
    /// Its sample standard deviation (`None` with fewer than two realizations there).
    pub sd: Option<f64>,
    /// Realizations there.
    pub realizations: usize,
}

/// The realizations of one case and their statistics.
#[derive(Clone, Debug)]
pub struct Group {
    /// The case (before the realizations' seeds).
    pub case: Case,
    /// The directory of its realizations' outputs (`realizations`, `size_D0.24m`, `rate_5`).
    pub name: String,
    /// The realizations, in order.
    pub realizations: Vec<RealizationResult>,
    /// The statistics of every response ([`Response::ALL`], in that order) over them.
    pub stats: Vec<(Response, Stats)>,
}

impl Group {
    fn new(case: Case, name: String, realizations: Vec<RealizationResult>) -> Group {
        let stats = Response::ALL
            .iter()
            .map(|&r| {
                let v: Vec<f64> = realizations.iter().map(|d| d.value(r)).collect();
                (r, Stats::of(&v))
            })
            .collect();
        Group {
            case,
            name,
            realizations,
            stats,
        }
    }

    /// The b-values of the realizations that have one.
    pub fn b_values(&self) -> Vec<f64> {
        self.realizations
            .iter()
            .filter_map(|d| d.b_value.map(|b| b.b))
            .collect()
    }

    /// The statistics of the b-values (over the realizations that have one).
    pub fn b_value_stats(&self) -> Stats {
        Stats::of(&self.b_values())
    }

    /// The values of a response, realization by realization.
    pub fn values(&self, r: Response) -> Vec<f64> {
        self.realizations.iter().map(|d| d.value(r)).collect()
    }

    /// The statistics of a response.
    pub fn stats(&self, r: Response) -> &Stats {
        &self
            .stats
            .iter()
            .find(|(x, _)| *x == r)
            .expect("every response has its statistics")
            .1
    }

    /// The cross-section of the specimen normal to x \[m^2\] (modules along y and z).
    pub fn section_area(&self) -> f64 {
        let g = &self.case.geometry;
        g.modules[1] as f64 * g.modules[2] as f64 * g.module_size * g.module_size
    }

    /// The mean stress-strain curve on a common grid of `points` (at least 2) strains from 0
    /// to the largest final strain. Beyond its last row a realization whose specimen failed
    /// counts with stress 0; one that stopped otherwise is left out there.
    pub fn mean_curve(&self, points: usize) -> Vec<CurvePoint> {
        let curves: Vec<(Vec<(f64, f64)>, bool)> = self
            .realizations
            .iter()
            .map(|d| (d.curve(), d.stop_reason == StopReason::SpecimenFailed))
            .collect();
        mean_curve(&curves, points)
    }
}

fn mean_curve(curves: &[(Vec<(f64, f64)>, bool)], points: usize) -> Vec<CurvePoint> {
    let points = points.max(2);
    let end = curves
        .iter()
        .filter_map(|(c, _)| c.last().map(|p| p.0))
        .fold(0.0, f64::max);
    (0..points)
        .map(|i| {
            let x = end * i as f64 / (points - 1) as f64;
            let vals: Vec<f64> = curves
                .iter()
                .filter_map(|(c, failed)| {
                    interpolate(c, x).or_else(|| {
                        let last = c.last()?;
                        (x > last.0 && *failed).then_some(0.0)
                    })
                })
                .collect();
            let n = vals.len();
            let mean = (n > 0).then(|| vals.iter().sum::<f64>() / n as f64);
            let sd = mean.filter(|_| n > 1).map(|m| {
                (vals.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1) as f64).sqrt()
            });
            CurvePoint {
                strain: x,
                mean,
                sd,
                realizations: n,
            }
        })
        .collect()
}

/// A Monte Carlo study of one case.
#[derive(Clone, Debug)]
pub struct MonteCarlo {
    /// The case, with the seed the study used.
    pub case: Case,
    /// The seed the realizations' seeds derive from.
    pub seed: u64,
    /// The realizations and their statistics.
    pub group: Group,
    /// The mean stress-strain curve ([`MEAN_CURVE_POINTS`] points, [`Group::mean_curve`]).
    pub mean_curve: Vec<CurvePoint>,
}

impl MonteCarlo {
    /// The realizations, in order.
    pub fn realizations(&self) -> &[RealizationResult] {
        &self.group.realizations
    }

    /// The statistics of a response over the realizations.
    pub fn stats(&self, r: Response) -> &Stats {
        self.group.stats(r)
    }
}

/// A power-law fit `Y = Ya x^r` of one response over every realization of a study.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PowerFit {
    /// The response's name in files (a [`Response::key`], or
    /// `energy_fracture_final_per_area`).
    pub key: &'static str,
    /// `None` when the values are not positive or the study has one group.
    pub fit: Option<PowerLaw>,
}

/// One size of a size-effect study.
#[derive(Clone, Debug)]
pub struct Size {
    /// The specimen's characteristic size D \[m\].
    pub d: f64,
    /// D over the smallest size D₁.
    pub lambda: f64,
    /// Its module counts.
    pub modules: [u64; 3],
    /// Its cross-section normal to x \[m^2\].
    pub section_area: f64,
    /// Its realizations and their statistics.
    pub group: Group,
    /// The statistics of the final fracture energy per cross-section area \[J/m^2\].
    pub energy_per_area: Stats,
    /// Its mean strength over that of the smallest size.
    pub strength_ratio: f64,
}

/// A size-effect study: geometrically similar specimens, module size held fixed.
#[derive(Clone, Debug)]
pub struct SizeEffect {
    /// The case, with the seed the study used.
    pub case: Case,
    /// The seed the realizations' seeds derive from.
    pub seed: u64,
    /// Realizations per size.
    pub n: usize,
    /// The sizes, smallest first.
    pub sizes: Vec<Size>,
    /// What was rounded (see [`size_cases`]).
    pub notes: Vec<String>,
    /// The paper's eq. 5 with lambda = D / D₁ over every realization: `sigma_r`, `eps_r`,
    /// `energy_fracture_final`, `energy_fracture_final_per_area`.
    pub power_laws: Vec<PowerFit>,
    /// Bažant's law through the mean strengths of the sizes (its linear form magnifies the
    /// weakest realizations, which would pull a fit over every realization below the means).
    pub bazant: Option<Bazant>,
    /// The tensile strength of Bažant's law, E eps_p of the case's mean material \[Pa\].
    pub ft: f64,
}

/// The dynamic increase factor of a rate: its mean strength over that of the lowest rate,
/// with a 95 % interval by the delta method on the ratio of two independent means
/// (`None` with one realization per rate).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Dif {
    pub value: f64,
    pub ci_low: Option<f64>,
    pub ci_high: Option<f64>,
}

/// One rate of a rate-effect study.
#[derive(Clone, Debug)]
pub struct Rate {
    /// The overall strain rate \[1/s\].
    pub rate: f64,
    /// The rate over the lowest rate.
    pub theta: f64,
    /// Its realizations and their statistics.
    pub group: Group,
    /// Its dynamic increase factor.
    pub dif: Dif,
}

/// A rate-effect study: one specimen at several overall strain rates.
#[derive(Clone, Debug)]
pub struct RateEffect {
    /// The case, with the seed the study used.
    pub case: Case,
    /// The seed the realizations' seeds derive from.
    pub seed: u64,
    /// Realizations per rate.
    pub n: usize,
    /// The rates, lowest first.
    pub rates: Vec<Rate>,
    /// The paper's eq. 5 with theta over every realization: `sigma_r`, `eps_r`,
    /// `energy_fracture_final`.
    pub power_laws: Vec<PowerFit>,
}

/// The case of one size of a size-effect study.
#[derive(Clone, Debug)]
pub struct SizeCase {
    /// Its characteristic size D \[m\] (after rounding).
    pub d: f64,
    pub case: Case,
    /// The directory of its realizations (`size_D0.24m`).
    pub name: String,
    /// What was rounded, if anything.
    pub note: Option<String>,
}

/// The case of one rate of a rate-effect study.
#[derive(Clone, Debug)]
pub struct RateCase {
    pub rate: f64,
    pub case: Case,
    /// The directory of its realizations (`rate_5`).
    pub name: String,
}

fn check_n(n: usize) -> Result<(), Error> {
    if n == 0 {
        return Err(Error::Usage(
            "a study needs at least one realization (two or more for a spread)".into(),
        ));
    }
    if n > MAX_REALIZATIONS {
        return Err(Error::Usage(format!(
            "{n} realizations: at most {MAX_REALIZATIONS}"
        )));
    }
    Ok(())
}

fn with_context(e: Error, ctx: &str) -> Error {
    match e {
        Error::Usage(s) => Error::Usage(format!("{ctx}: {s}")),
        Error::Case(s) => Error::Case(format!("{ctx}: {s}")),
        Error::Numerical(s) => Error::Numerical(format!("{ctx}: {s}")),
        Error::Io { path, message } => Error::Io {
            path,
            message: format!("{message} ({ctx})"),
        },
        Error::Interrupted { signal, message } => Error::Interrupted {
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

fn stopped(options: &StudyOptions) -> bool {
    options
        .stop
        .as_ref()
        .is_some_and(|s| s.load(Ordering::Relaxed))
}

fn run_realization(j: &Realization, options: &StudyOptions) -> Result<RealizationResult, Error> {
    if let Some((_, d)) = options.done.iter().find(|(g, d)| {
        *g == j.group && d.k == j.k && d.seed == j.seed && d.stop_reason.is_complete()
    }) {
        return Ok(d.clone());
    }
    let ctx = format!("{} (seed {})", j.label, j.seed);
    let mut recorder = match &options.recorder {
        Some(f) => Some(f(j).map_err(|e| with_context(e, &ctx))?),
        None => None,
    };
    let run_options = RunOptions {
        threads: Some(1),
        stop: options.stop.clone(),
    };
    // The catalogue of bar events in memory, for the b-value.
    let mut catalogue = crate::catalogue::Catalogue::default();
    let result = prepare(&j.case).and_then(|p| match recorder.as_deref_mut() {
        Some(r) => {
            let r: &mut dyn Recorder = r;
            run_prepared(&j.case, p, &run_options, None, &mut (&mut catalogue, r))
        }
        None => run_prepared(&j.case, p, &run_options, None, &mut catalogue),
    });
    let result = match result {
        Ok(r) => r,
        Err(e) => {
            if let Some(r) = &mut recorder {
                r.failed(&e);
            }
            return Err(with_context(e, &ctx));
        }
    };
    let ae = crate::ae::analyse(&catalogue.records, &crate::ae::AeOptions::of(&j.case));
    if let Some(r) = &mut recorder {
        r.finish(&result, ae.b.as_ref())
            .map_err(|e| with_context(e, &ctx))?;
    }
    if let Some(e) = result.error() {
        return Err(with_context(e, &ctx));
    }
    Ok(RealizationResult {
        k: j.k,
        seed: j.seed,
        stop_reason: result.stop_reason,
        responses: result.responses,
        rows: result.rows,
        b_value: ae.b,
    })
}

/// Runs the realizations in parallel on the study's threads, each on one thread, and returns
/// their results in order. After the first error no new realization starts; the error of the
/// first failed realization (in order) is returned.
fn run_all(
    base: &Case,
    jobs: &[Realization],
    options: &StudyOptions,
) -> Result<Vec<RealizationResult>, Error> {
    let threads = options.threads.unwrap_or(base.run.threads as usize);
    let pool = thread_pool(threads)?;
    let abort = AtomicBool::new(false);
    let mine = |i: usize| {
        options
            .share
            .is_none_or(|(part, parts)| i % parts.max(1) == part)
    };
    let results: Vec<Option<Result<RealizationResult, Error>>> = pool.install(|| {
        jobs.par_iter()
            .enumerate()
            .map(|(i, j)| {
                if !mine(i) || abort.load(Ordering::Relaxed) || stopped(options) {
                    return None;
                }
                let r = run_realization(j, options);
                if r.is_err() {
                    abort.store(true, Ordering::Relaxed);
                }
                Some(r)
            })
            .collect()
    });
    let total = results.len();
    let share = (0..total).filter(|&i| mine(i)).count();
    let mut out = Vec::with_capacity(total);
    for r in results {
        match r {
            Some(Ok(d)) => out.push(d),
            Some(Err(e)) => return Err(e),
            None => {}
        }
    }
    if options.share.is_some() && out.len() == share && !stopped(options) {
        return Err(Error::Interrupted {
            signal: 0,
            message: format!("{SHARE_DONE}: {share} of {total}"),
        });
    }
    if out.len() < total {
        return Err(Error::Interrupted {
            signal: 0,
            message: format!(
                "the study stopped after {} of {total} realizations",
                out.len()
            ),
        });
    }
    Ok(out)
}

/// The case with its seed resolved, and the seed.
fn seeded(case: &Case) -> (Case, u64) {
    let mut case = case.clone();
    resolve_seed(&mut case);
    let seed = seed_of(&case);
    (case, seed)
}

/// `n` Monte Carlo realizations of a case: realization `k` has the seed
/// `Streams::new(seed).realization_seed(k)`.
///
/// ```
/// use ldem_run::study::{StudyOptions, monte_carlo};
/// use ldem_run::{Case, Response};
/// // Two realizations of a short, coarse bar with a random fracture energy.
/// let case = Case::default_with(&[
///     "geometry.modules=[10,2,2]".into(),
///     "random.seed=3".into(),
///     "random.fracture_energy={cv=0.3, correlation_length=0.04}".into(),
/// ])
/// .unwrap();
/// let options = StudyOptions { threads: Some(1), ..Default::default() };
/// let mc = monte_carlo(&case, 2, &options).unwrap();
/// let [a, b] = [0, 1].map(|k| mc.realizations()[k].value(Response::SigmaR));
/// assert!(a != b && a > 0.0);
/// let s = mc.stats(Response::SigmaR);
/// assert_eq!((s.n, s.mean), (2, (a + b) / 2.0));
/// ```
pub fn monte_carlo(case: &Case, n: usize, options: &StudyOptions) -> Result<MonteCarlo, Error> {
    check_n(n)?;
    let (case, seed) = seeded(case);
    let streams = Streams::new(seed);
    let jobs: Vec<Realization> = (0..n)
        .map(|k| {
            let seed = streams.realization_seed(k as u32);
            Realization {
                group: 0,
                k,
                seed,
                case: realization_case(&case, seed, format!("{}-k{k:04}", case.name)),
                label: format!("realization {k}"),
                dir: PathBuf::from("realizations").join(format!("k{k:04}")),
            }
        })
        .collect();
    let done = run_all(&case, &jobs, options)?;
    let group = Group::new(case.clone(), "realizations".into(), done);
    let mean_curve = group.mean_curve(MEAN_CURVE_POINTS);
    Ok(MonteCarlo {
        case,
        seed,
        group,
        mean_curve,
    })
}

/// Runs `n` realizations of each group's case; group `i` draws from
/// `Streams::new(seed).realization(i)`.
fn run_groups(
    base: &Case,
    seed: u64,
    cases: Vec<(Case, String)>,
    n: usize,
    options: &StudyOptions,
) -> Result<Vec<Group>, Error> {
    let streams = Streams::new(seed);
    let mut jobs = Vec::new();
    for (i, (c, dir)) in cases.iter().enumerate() {
        let gs = streams.realization(i as u32);
        for k in 0..n {
            let seed = gs.realization_seed(k as u32);
            jobs.push(Realization {
                group: i,
                k,
                seed,
                case: realization_case(c, seed, format!("{}-{dir}-k{k:04}", base.name)),
                label: format!("{dir}, realization {k}"),
                dir: PathBuf::from(dir).join(format!("k{k:04}")),
            });
        }
    }
    let mut done = run_all(base, &jobs, options)?.into_iter();
    Ok(cases
        .into_iter()
        .map(|(case, name)| {
            let r: Vec<RealizationResult> = done.by_ref().take(n).collect();
            Group::new(case, name, r)
        })
        .collect())
}

/// Power-law fits `Y = Ya x^r` over every realization, x relative to the first group's.
fn power_fits(groups: &[(f64, &Group)], per_area: bool) -> Vec<PowerFit> {
    let x0 = groups[0].0;
    let mut lx = Vec::new();
    let mut cols: [Vec<f64>; 4] = Default::default();
    for (x, g) in groups {
        let area = g.section_area();
        for d in &g.realizations {
            lx.push(x / x0);
            cols[0].push(d.value(Response::SigmaR));
            cols[1].push(d.value(Response::EpsR));
            cols[2].push(d.value(Response::EnergyFractureFinal));
            cols[3].push(d.value(Response::EnergyFractureFinal) / area);
        }
    }
    let mut v = vec![
        PowerFit {
            key: Response::SigmaR.key(),
            fit: power_law_fit(&lx, &cols[0]),
        },
        PowerFit {
            key: Response::EpsR.key(),
            fit: power_law_fit(&lx, &cols[1]),
        },
        PowerFit {
            key: Response::EnergyFractureFinal.key(),
            fit: power_law_fit(&lx, &cols[2]),
        },
    ];
    if per_area {
        v.push(PowerFit {
            key: "energy_fracture_final_per_area",
            fit: power_law_fit(&lx, &cols[3]),
        });
    }
    v
}

/// At least two distinct positive values, sorted.
fn check_groups(values: &[f64], what: &str, unit: &str) -> Result<Vec<f64>, Error> {
    if values.len() < 2 {
        return Err(Error::Usage(format!(
            "--{what}: give at least two {what}, comma separated (e.g. --{what} 1,2,4)"
        )));
    }
    for &v in values {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::Usage(format!(
                "--{what} {v}: every value must be a positive finite number [{unit}]"
            )));
        }
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    if v.windows(2).any(|w| w[0] == w[1]) {
        return Err(Error::Usage(format!(
            "--{what}: the values must be distinct"
        )));
    }
    Ok(v)
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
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

/// The module counts of a specimen of length `d` similar to the case's (module size fixed).
fn similar_modules(case: &Case, d: f64, round: bool) -> Result<([u64; 3], Option<String>), Error> {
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
        Err(Error::Usage(format!(
            "--sizes {d}: {text}, not whole numbers. The module size is held fixed, so the sizes must be multiples of {step} x {} m = {} m; or use --round to round the module counts",
            g.module_size,
            step as f64 * g.module_size
        )))
    }
}

/// The cases of a size-effect study: for each size D \[m\] (at least two, distinct,
/// positive), the case's specimen scaled to the length D along x with the module size held
/// fixed, smallest first. Sizes that do not give whole module counts are refused, or with
/// `round` rounded to the nearest (with a note). Errors name the command's arguments
/// (`--sizes`, `--round`).
pub fn size_cases(case: &Case, sizes: &[f64], round: bool) -> Result<Vec<SizeCase>, Error> {
    let sizes = check_groups(sizes, "sizes", "m")?;
    let mut cases = Vec::new();
    for &d in &sizes {
        let (modules, note) = similar_modules(case, d, round)?;
        let lambda = modules[0] as f64 / case.geometry.modules[0] as f64;
        let mut c = ldem_case::specimen::scale_specimen(case, lambda, lambda)?;
        c.geometry.modules = modules;
        c.validate()
            .map_err(|e| with_context(e, &format!("size {d} m")))?;
        let dd = ldem_case::specimen::characteristic_size(&c);
        cases.push(SizeCase {
            d: dd,
            case: c,
            name: format!("size_D{}m", dir_value(dd)),
            note,
        });
    }
    if cases.windows(2).any(|w| w[0].d == w[1].d) {
        return Err(Error::Usage(
            "--sizes: two sizes round to the same module counts".into(),
        ));
    }
    Ok(cases)
}

/// The cases of a rate-effect study: for each overall strain rate \[1/s\] (at least two,
/// distinct, positive), the case at that rate with its velocity ramp held at the same strain
/// (its time scaled by the case's rate over the rate), lowest first.
pub fn rate_cases(case: &Case, rates: &[f64]) -> Result<Vec<RateCase>, Error> {
    let rates = check_groups(rates, "rates", "1/s")?;
    let mut cases = Vec::new();
    for &r in &rates {
        let mut c = case.clone();
        c.loading.ramp_time = case.loading.ramp_time * case.loading.strain_rate / r;
        c.loading.strain_rate = r;
        c.validate()
            .map_err(|e| with_context(e, &format!("rate {r} 1/s")))?;
        cases.push(RateCase {
            rate: r,
            case: c,
            name: format!("rate_{}", dir_value(r)),
        });
    }
    Ok(cases)
}

/// A size-effect study: `n` realizations of each of the specimens [`size_cases`] gives;
/// realization `k` of size `i` (smallest first) has the seed
/// `Streams::new(seed).realization(i).realization_seed(k)`.
pub fn size_effect(
    case: &Case,
    sizes: &[f64],
    round: bool,
    n: usize,
    options: &StudyOptions,
) -> Result<SizeEffect, Error> {
    check_n(n)?;
    let (case, seed) = seeded(case);
    let cases = size_cases(&case, sizes, round)?;
    let ds: Vec<f64> = cases.iter().map(|c| c.d).collect();
    let notes: Vec<String> = cases.iter().filter_map(|c| c.note.clone()).collect();
    let groups = run_groups(
        &case,
        seed,
        cases.into_iter().map(|c| (c.case, c.name)).collect(),
        n,
        options,
    )?;
    let pairs: Vec<(f64, &Group)> = ds.iter().copied().zip(&groups).collect();
    let power_laws = power_fits(&pairs, true);
    let (mx, my): (Vec<f64>, Vec<f64>) = pairs
        .iter()
        .map(|(d, g)| (*d, g.stats(Response::SigmaR).mean))
        .unzip();
    let ft = case.material().young_modulus * case.material().eps_p();
    let bazant = bazant_fit(&mx, &my, ft);
    let d1 = ds[0];
    let ref_strength = groups[0].stats(Response::SigmaR).mean;
    let sizes = ds
        .iter()
        .zip(groups)
        .map(|(&d, group)| {
            let area = group.section_area();
            let per_area: Vec<f64> = group
                .values(Response::EnergyFractureFinal)
                .iter()
                .map(|v| v / area)
                .collect();
            Size {
                d,
                lambda: d / d1,
                modules: group.case.geometry.modules,
                section_area: area,
                energy_per_area: Stats::of(&per_area),
                strength_ratio: group.stats(Response::SigmaR).mean / ref_strength,
                group,
            }
        })
        .collect();
    Ok(SizeEffect {
        case,
        seed,
        n,
        sizes,
        notes,
        power_laws,
        bazant,
        ft,
    })
}

/// The dynamic increase factor of `s` against the lowest rate's `s0`.
fn dif(s: &Stats, s0: &Stats, lowest: bool) -> Dif {
    let d = s.mean / s0.mean;
    let rel = if lowest {
        s.se.map(|se| se / s.mean)
    } else {
        s.se.zip(s0.se)
            .map(|(se, se0)| ((se / s.mean).powi(2) + (se0 / s0.mean).powi(2)).sqrt())
    };
    let dof = if lowest {
        s.n as f64 - 1.0
    } else {
        (s.n + s0.n) as f64 - 2.0
    };
    let t = crate::stats::student_t_quantile(0.975, dof);
    let half = rel.map(|rel| t * rel);
    Dif {
        value: d,
        ci_low: half.map(|h| d * (1.0 - h)),
        ci_high: half.map(|h| d * (1.0 + h)),
    }
}

/// A rate-effect study: `n` realizations at each of the rates [`rate_cases`] gives;
/// realization `k` of rate `i` (lowest first) has the seed
/// `Streams::new(seed).realization(i).realization_seed(k)`.
pub fn rate_effect(
    case: &Case,
    rates: &[f64],
    n: usize,
    options: &StudyOptions,
) -> Result<RateEffect, Error> {
    check_n(n)?;
    let (case, seed) = seeded(case);
    let cases = rate_cases(&case, rates)?;
    let rs: Vec<f64> = cases.iter().map(|c| c.rate).collect();
    let groups = run_groups(
        &case,
        seed,
        cases.into_iter().map(|c| (c.case, c.name)).collect(),
        n,
        options,
    )?;
    let pairs: Vec<(f64, &Group)> = rs.iter().copied().zip(&groups).collect();
    let power_laws = power_fits(&pairs, false);
    let r0 = rs[0];
    let s0 = *groups[0].stats(Response::SigmaR);
    let rates = rs
        .iter()
        .zip(groups)
        .enumerate()
        .map(|(i, (&rate, group))| Rate {
            rate,
            theta: rate / r0,
            dif: dif(group.stats(Response::SigmaR), &s0, i == 0),
            group,
        })
        .collect();
    Ok(RateEffect {
        case,
        seed,
        n,
        rates,
        power_laws,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Counting;
    impl Observer for Counting {}
    impl Recorder for Counting {}

    #[test]
    fn done_realizations_are_taken_and_not_run_again() {
        let case = Case::default_with(&[
            "geometry.modules=[10,2,2]".into(),
            "random.seed=3".into(),
            "random.fracture_energy={cv=0.3, correlation_length=0.04}".into(),
        ])
        .unwrap();
        let whole = monte_carlo(&case, 3, &StudyOptions::default()).unwrap();
        let made = Arc::new(std::sync::Mutex::new(Vec::new()));
        let m = made.clone();
        let recorder: Arc<RecorderFactory> = Arc::new(move |r: &Realization| {
            m.lock().unwrap().push(r.k);
            Ok(Box::new(Counting) as Box<dyn Recorder>)
        });
        // Realizations 0 and 2 done before, with a marker in their responses; 1 with the
        // wrong seed (another study's), so it runs.
        let mut done: Vec<(usize, RealizationResult)> = [0, 1, 2]
            .iter()
            .map(|&k| (0, whole.realizations()[k].clone()))
            .collect();
        done[0].1.responses.steps = 1;
        done[1].1.seed ^= 1;
        done[2].1.responses.steps = 2;
        let options = StudyOptions {
            threads: Some(1),
            recorder: Some(recorder),
            done,
            ..Default::default()
        };
        let again = monte_carlo(&case, 3, &options).unwrap();
        assert_eq!(*made.lock().unwrap(), [1]);
        let steps: Vec<u64> = again
            .realizations()
            .iter()
            .map(|d| d.responses.steps)
            .collect();
        assert_eq!(steps[0], 1);
        assert_eq!(steps[2], 2);
        assert_eq!(steps[1], whole.realizations()[1].responses.steps);
        assert_eq!(
            again.realizations()[1].value(Response::SigmaR).to_bits(),
            whole.realizations()[1].value(Response::SigmaR).to_bits()
        );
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
        assert!(matches!(e, Error::Usage(_)), "{e}");
        let (m, note) = similar_modules(&case, 0.3, true).unwrap();
        assert_eq!(m, [15, 4, 4]);
        assert!(note.unwrap().contains("rounded"));
    }

    #[test]
    fn mean_curve_counts_failed_specimens_as_unloaded() {
        // One failed at strain 1, one stopped (not failed) at strain 1, one reaching 2.
        let curves = vec![
            (vec![(0.0, 0.0), (1.0, 2.0)], true),
            (vec![(0.0, 0.0), (1.0, 4.0)], false),
            (vec![(0.0, 0.0), (2.0, 6.0)], true),
        ];
        let c = mean_curve(&curves, 3);
        assert_eq!(c.len(), 3);
        assert_eq!(
            (c[1].strain, c[1].mean, c[1].realizations),
            (1.0, Some(3.0), 3)
        );
        // At strain 2: the failed one counts 0, the stopped one is left out.
        assert_eq!(
            (c[2].strain, c[2].mean, c[2].realizations),
            (2.0, Some(3.0), 2)
        );
        assert_eq!(c[2].sd, Some(18f64.sqrt()));
        let one = mean_curve(&curves[..1], 2);
        assert_eq!((one[1].mean, one[1].sd), (Some(2.0), None));
    }

    #[test]
    fn dif_of_one_realization_has_no_interval() {
        let s0 = Stats::of(&[2.0]);
        let s = Stats::of(&[3.0]);
        let d = dif(&s, &s0, false);
        assert_eq!((d.value, d.ci_low, d.ci_high), (1.5, None, None));
        let s0 = Stats::of(&[2.0, 2.2]);
        let d = dif(&s0, &s0, true);
        assert_eq!(d.value, 1.0);
        assert!(d.ci_low.unwrap() < 1.0 && d.ci_high.unwrap() > 1.0);
    }
}
