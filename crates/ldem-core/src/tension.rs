//! The paper's test (its section 5 and Fig. 2): a prism pulled in tension by prescribed
//! displacement of its end faces, the nominal stress-strain curve, energies, and the response
//! measures of its Table 5 (model reference §8).

use crate::lattice::Lattice;
use crate::solver::{BarSums, Constraint, Energies, Loading, Ramp, Solver, StepReport};
use NumericalError::{NonFinite, Runaway};

/// Transverse motion of the end-face nodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lateral {
    /// Free, with the three rigid-body modes the axial constraints leave (translation along y
    /// and z, rotation about x) removed by three transverse constraints on the `x = 0` face:
    /// the face node nearest the face centre is held in y and z, and the face node with the
    /// same z farthest from it in y is held in z. These are statically determinate: they carry
    /// no force in a symmetric test. The default.
    Free,
    /// Held: every end-face node is fixed in y and z.
    Fixed,
}

/// Geometry of the tension test.
#[derive(Clone, Debug, PartialEq)]
pub struct TensionSetup {
    /// The loading for the solver: end faces apart along x at `±velocity/2`.
    pub loading: Loading,
    /// Specimen length along x [m].
    pub length: f64,
    /// Section area `W_y W_z` [m^2].
    pub section_area: f64,
    /// Relative velocity of the two ends [m/s] (`strain_rate * length`).
    pub velocity: f64,
}

impl TensionSetup {
    /// Sets up the test on a lattice: the end faces are the nodes at the smallest and largest
    /// x (within 1e-9 of the module size), the overall strain rate is `strain_rate` [1/s].
    pub fn new(lattice: &Lattice, strain_rate: f64, ramp_time: f64, lateral: Lateral) -> Self {
        let (lo, hi) = lattice.bounds();
        let length = hi[0] - lo[0];
        let section_area = (hi[1] - lo[1]) * (hi[2] - lo[2]);
        let velocity = strain_rate * length;
        let tol = 1e-9 * lattice.module_size;
        let near: Vec<u32> = (0..lattice.node_count() as u32)
            .filter(|&i| (lattice.positions[i as usize][0] - lo[0]).abs() <= tol)
            .collect();
        let far: Vec<u32> = (0..lattice.node_count() as u32)
            .filter(|&i| (lattice.positions[i as usize][0] - hi[0]).abs() <= tol)
            .collect();
        let lateral_mask = match lateral {
            Lateral::Free => 0u8,
            Lateral::Fixed => 0b110,
        };
        let mut constraints: Vec<Constraint> = Vec::new();
        for (nodes, sign) in [(&near, -1.0), (&far, 1.0)] {
            for &i in nodes {
                constraints.push(Constraint {
                    node: i,
                    mask: 0b001 | lateral_mask,
                    amplitude: [sign * 0.5 * velocity, 0.0, 0.0],
                });
            }
        }
        if lateral == Lateral::Free && !near.is_empty() {
            let centre = [0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])];
            let p = |i: u32| lattice.positions[i as usize];
            let dist = |i: u32| (p(i)[1] - centre[0]).hypot(p(i)[2] - centre[1]);
            let a = near
                .iter()
                .copied()
                .min_by(|&x, &y| dist(x).total_cmp(&dist(y)).then(x.cmp(&y)))
                .expect("non-empty face");
            let b = near
                .iter()
                .copied()
                .filter(|&i| (p(i)[2] - p(a)[2]).abs() <= tol && i != a)
                .max_by(|&x, &y| {
                    (p(x)[1] - p(a)[1])
                        .abs()
                        .total_cmp(&(p(y)[1] - p(a)[1]).abs())
                        .then(y.cmp(&x))
                });
            for c in constraints.iter_mut() {
                if c.node == a {
                    c.mask |= 0b110;
                } else if Some(c.node) == b {
                    c.mask |= 0b100;
                }
            }
        }
        TensionSetup {
            loading: Loading {
                constraints,
                ramp: Ramp { ramp_time },
                groups: vec![near, far],
            },
            length,
            section_area,
            velocity,
        }
    }

    /// Overall strain at time `t`: elongation / length.
    pub fn strain(&self, t: f64) -> f64 {
        self.velocity * self.loading.ramp.s(t) / self.length
    }

    /// Nominal stress from a step's reactions: the mean over the two ends of the axial force
    /// the bars exert on that end's nodes (positive in tension), over the section area.
    pub fn stress(&self, report: &StepReport) -> f64 {
        let near = report.reactions[0][0];
        let far = -report.reactions[1][0];
        0.5 * (near + far) / self.section_area
    }
}

/// When a run stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StopRule {
    /// Stop at this time [s], if set.
    pub end_time: Option<f64>,
    /// Stop at this overall strain, if set.
    pub end_strain: Option<f64>,
    /// Stop once the specimen has failed: after the peak, the stress has fallen below
    /// `failure_fraction` of the peak (and some bar has broken).
    pub at_failure: bool,
    /// Fraction of the peak stress below which the specimen has failed (default 0.01).
    pub failure_fraction: f64,
}

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// The end time was reached.
    EndTime,
    /// The end strain was reached.
    EndStrain,
    /// The specimen failed.
    Failed,
    /// The caller asked to stop.
    Interrupted,
}

impl StopReason {
    /// A short name for files.
    pub fn name(self) -> &'static str {
        match self {
            StopReason::EndTime => "end_time",
            StopReason::EndStrain => "end_strain",
            StopReason::Failed => "failed",
            StopReason::Interrupted => "interrupted",
        }
    }
}

/// One row of the history.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Step index.
    pub step: u64,
    /// Time [s].
    pub time: f64,
    /// Overall strain.
    pub strain: f64,
    /// Nominal stress [Pa].
    pub stress: f64,
    /// Energies.
    pub energies: Energies,
    /// Bar counts.
    pub bars: BarSums,
}

/// The paper's response measures (its Table 5) and run statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Responses {
    /// Stress when the first bar reached its peak strain [Pa].
    pub sigma_f: f64,
    /// Peak stress [Pa].
    pub sigma_r: f64,
    /// Overall strain at the peak stress.
    pub eps_r: f64,
    /// Overall strain at failure (or at the end of the run).
    pub eps_max: f64,
    /// Largest elastic energy over the samples [J].
    pub energy_elastic_max: f64,
    /// Largest kinetic energy over the steps [J].
    pub energy_kinetic_max: f64,
    /// Largest fracture energy over the samples [J].
    pub energy_fracture_max: f64,
    /// Fracture energy at the end [J].
    pub energy_fracture_final: f64,
    /// Largest |residual| over the samples / largest energy term over the run.
    pub energy_residual_max: f64,
    /// Steps taken.
    pub steps: u64,
    /// Bars damaged at the end.
    pub damaged_bars: usize,
    /// Bars broken at the end.
    pub broken_bars: usize,
}

/// Events a run reports to its observer.
pub enum Event<'a> {
    /// A history row.
    Sample(&'a Sample),
    /// The history reached its row budget: the sampling interval doubles to this many steps,
    /// and rows whose step is not a multiple of it are to be dropped.
    Decimate(u64),
}

/// How often the history is sampled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sampling {
    /// Steps between rows at the start.
    pub every: u64,
    /// When the history holds this many rows, the interval doubles and every other row is
    /// dropped (so a run of unknown length keeps between half and all of this many rows).
    pub max_rows: u64,
}

/// A numerical failure of a run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NumericalError {
    /// A non-finite value appeared.
    #[error("a non-finite {what} appeared at step {step} (t = {time:e} s)")]
    NonFinite {
        /// What quantity.
        what: &'static str,
        /// Step.
        step: u64,
        /// Time.
        time: f64,
    },
    /// The energy residual ran away.
    #[error(
        "the energy balance residual reached {ratio:.3} of the largest energy term at step {step} (t = {time:e} s): the integration is unstable"
    )]
    Runaway {
        /// Ratio.
        ratio: f64,
        /// Step.
        step: u64,
        /// Time.
        time: f64,
    },
}

/// The bookkeeping of a run between steps (what a checkpoint holds besides the solver).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunState {
    /// The responses so far.
    pub r: Responses,
    /// Largest energy term so far.
    pub largest: f64,
    /// Largest |residual| so far.
    pub residual_max: f64,
    /// Whether a bar has reached its peak.
    pub first_damage: bool,
    /// Whether the failure criterion was met at the last step.
    pub failed: bool,
    /// Steps between history rows now.
    pub sample_every: u64,
    /// History rows kept so far.
    pub rows: u64,
}

impl RunState {
    /// The state at the start of a run.
    pub fn new(sampling: Sampling) -> Self {
        RunState {
            r: Responses::default(),
            largest: 0.0,
            residual_max: 0.0,
            first_damage: false,
            failed: false,
            sample_every: sampling.every.max(1),
            rows: 0,
        }
    }
}

/// Runs a tension test from the start, sampled as `sampling` says (the first row is at
/// `t = 0`, and the last step is always sampled); `keep_going` is polled before every step
/// and may stop the run (interrupted).
pub fn run(
    solver: &mut Solver,
    setup: &TensionSetup,
    stop: &StopRule,
    sampling: Sampling,
    mut keep_going: impl FnMut(&Solver) -> bool,
    observe: impl FnMut(Event<'_>),
) -> Result<(Responses, StopReason), Box<(NumericalError, Responses)>> {
    let mut state = RunState::new(sampling);
    run_from(
        solver,
        setup,
        stop,
        sampling,
        &mut state,
        |s, _| keep_going(s),
        observe,
    )
}

/// Runs (or continues) a tension test from `state`; `keep_going` sees the solver and the
/// run state before every step: a checkpoint taken there resumes exactly.
pub fn run_from(
    solver: &mut Solver,
    setup: &TensionSetup,
    stop: &StopRule,
    sampling: Sampling,
    state: &mut RunState,
    mut keep_going: impl FnMut(&Solver, &RunState) -> bool,
    mut observe: impl FnMut(Event<'_>),
) -> Result<(Responses, StopReason), Box<(NumericalError, Responses)>> {
    let max_rows = sampling.max_rows.max(2);
    let RunState {
        mut r,
        mut largest,
        mut residual_max,
        mut first_damage,
        mut failed,
        mut sample_every,
        mut rows,
    } = *state;
    loop {
        let n = solver.steps();
        let t = solver.time();
        let strain = setup.strain(t);
        *state = RunState {
            r,
            largest,
            residual_max,
            first_damage,
            failed,
            sample_every,
            rows,
        };
        let reason = if failed {
            Some(StopReason::Failed)
        } else if !keep_going(solver, state) {
            Some(StopReason::Interrupted)
        } else if stop.end_time.is_some_and(|e| t >= e * (1.0 - 1e-12)) {
            Some(StopReason::EndTime)
        } else if stop.end_strain.is_some_and(|e| strain >= e * (1.0 - 1e-12)) {
            Some(StopReason::EndStrain)
        } else {
            None
        };
        let sample = n.is_multiple_of(sample_every) || reason.is_some();
        let report = solver.step(sample);
        let stress = setup.stress(&report);
        r.steps = solver.steps();
        if !stress.is_finite() || !report.kinetic.is_finite() {
            let what = if stress.is_finite() {
                "kinetic energy"
            } else {
                "stress"
            };
            return Err(Box::new((
                NonFinite {
                    what,
                    step: n,
                    time: t,
                },
                r,
            )));
        }
        if !first_damage && report.newly_damaged > 0 {
            first_damage = true;
            r.sigma_f = stress;
        }
        if stress > r.sigma_r {
            r.sigma_r = stress;
            r.eps_r = strain;
        }
        r.energy_kinetic_max = r.energy_kinetic_max.max(report.kinetic);
        if let Some(bars) = report.bars {
            let e = Solver::energies(&report, &bars);
            largest = largest.max(e.largest());
            residual_max = residual_max.max(e.residual().abs());
            r.energy_residual_max = if largest > 0.0 {
                residual_max / largest
            } else {
                0.0
            };
            r.energy_elastic_max = r.energy_elastic_max.max(e.elastic);
            r.energy_fracture_max = r.energy_fracture_max.max(e.fracture);
            r.energy_fracture_final = e.fracture;
            r.damaged_bars = bars.damaged;
            r.broken_bars = bars.broken;
            r.eps_max = strain;
            let s = Sample {
                step: n,
                time: t,
                strain,
                stress,
                energies: e,
                bars,
            };
            observe(Event::Sample(&s));
            rows += 1;
            if rows >= max_rows && reason.is_none() {
                sample_every *= 2;
                rows = rows.div_ceil(2);
                observe(Event::Decimate(sample_every));
            }
            // A residual above half the largest energy term, once energies are meaningful,
            // means the integration has blown up.
            if n >= 2 && r.energy_residual_max > 0.5 {
                let ratio = r.energy_residual_max;
                return Err(Box::new((
                    Runaway {
                        ratio,
                        step: n,
                        time: t,
                    },
                    r,
                )));
            }
        }
        if let Some(reason) = reason {
            return Ok((r, reason));
        }
        // Failed: some bar has reached its peak and the stress has fallen below the fraction
        // of the peak; the next step is sampled and ends the run.
        failed = stop.at_failure && first_damage && stress < stop.failure_fraction * r.sigma_r;
    }
}
