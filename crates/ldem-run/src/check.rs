//! What follows from a case before it runs: the lattice, the test's node sets, the bars per
//! family, the time step and its bound, the material's characteristic lengths and strain
//! rates, the strength and crack energy of this lattice, the memory. `ldem check` prints it;
//! the Python package returns it as a dict.

use ldem_case::case::TimeStepBound;
use ldem_case::{Case, Error, prepare, sampling, seed_of};
use ldem_core::lattice::Family;
use ldem_core::timestep;
use serde::Serialize;

/// The derived figures of a case.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Check {
    /// The lattice in parts, when asked for ([`check_with`]); why it cannot be split so.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parts: Option<Result<Vec<PartFigures>, String>>,
    pub name: String,
    /// Warnings that do not stop a run.
    pub warnings: Vec<String>,
    /// The seed of the random draws, when the case draws at random.
    pub seed: Option<u64>,
    /// Whether that seed will come from the clock (`random.seed` not set).
    pub seed_from_clock: bool,
    /// Lines on the random fields and clipped bars.
    pub fields: Vec<String>,
    pub modules: [u64; 3],
    /// Module size L \[m\].
    pub module_size: f64,
    /// The box of modules \[m\].
    pub dimensions: [f64; 3],
    /// The shape, when the body is not the full box.
    pub shape: Option<ShapeFigures>,
    pub nodes: usize,
    pub bars: usize,
    /// The lattice's mass and rho times the body's volume \[kg\].
    pub total_mass: f64,
    pub nominal_mass: f64,
    pub test: TestFigures,
    pub quasi_static: QuasiStatic,
    /// The lattice constants delta and phi (docs/model.md §2).
    pub delta: f64,
    pub phi: f64,
    /// The bars' peak strain.
    pub eps_p: f64,
    /// The bilinear law, when chosen.
    pub bilinear: Option<Bilinear>,
    /// The calibration to `material.tensile_strength`, when given.
    pub calibration: Option<Calibrated>,
    /// Tension strength of a representative prism of this lattice \[Pa\] and over `E eps_p`,
    /// or why it was not measured.
    pub lattice_strength: Option<f64>,
    pub lattice_strength_ratio: Option<f64>,
    pub lattice_strength_error: Option<String>,
    /// The energy a notched prism of this lattice dissipates per unit area, or why it was
    /// not measured.
    pub crack_energy: Option<CrackFigures>,
    pub crack_energy_error: Option<String>,
    pub families: Vec<FamilyFigures>,
    /// The largest module size with kr >= 1 \[m\].
    pub largest_stable_module: f64,
    /// Rigorous upper bounds of the highest angular frequency \[rad/s\]: Gershgorin's of
    /// `M^-1 K` and the scaled one of the bar-space form (`docs/model.md` §5).
    pub omega_gershgorin: f64,
    pub omega_bar_space: f64,
    /// An estimate of it from below \[rad/s\] (Lanczos), its steps and its relative Ritz
    /// residual.
    pub omega_estimate: f64,
    pub estimate_steps: usize,
    pub estimate_residual: f64,
    /// The time step \[s\], over L/c, and where it came from.
    pub dt: f64,
    pub dt_over_transit: f64,
    pub dt_source: String,
    /// The fixed rule 0.6 L/c \[s\].
    pub dt_fixed_rule: f64,
    pub planned: Planned,
    /// Steps between history rows at the start, and the row budget.
    pub sample_every: u64,
    pub max_rows: u64,
    /// 1/Rf^2 and Gf/E \[m\].
    pub length_rf: f64,
    pub length_gf_e: f64,
    /// Rf^2 sqrt(E/rho) and Df \[1/s\].
    pub rate_rf: f64,
    pub rate_damping: f64,
    /// Entries of the model's table of distinct bar constants.
    pub bar_constants: usize,
    /// Estimated peak bytes of the run.
    pub memory_bytes: u64,
}

/// A body that is not the full box.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ShapeFigures {
    pub shape: String,
    pub notches: usize,
    pub holes: usize,
    pub modules_present: usize,
    pub modules_total: usize,
}

/// The test.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TestFigures {
    pub kind: String,
    pub characteristic_size: f64,
    pub stress_formula: String,
    pub gauge_length: f64,
    pub velocity: f64,
    pub node_sets: Vec<NodeSetFigures>,
    pub gauges: Vec<GaugeFigures>,
}

/// A node set of the test: its prescribed velocity per axis (`None`: free).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NodeSetFigures {
    pub name: String,
    pub nodes: usize,
    pub velocity: [Option<f64>; 3],
    /// Whether its reaction is part of the load (else it removes a rigid-body mode).
    pub loads: bool,
}

/// A gauge of the test.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GaugeFigures {
    pub name: String,
    pub nodes_a: usize,
    pub nodes_b: usize,
    pub axis: String,
}

/// How quasi-static the loading is.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct QuasiStatic {
    /// Time for the nominal strain to reach eps_p \[s\].
    pub time_to_peak_strain: f64,
    /// That time in wave transits of the longest side.
    pub transits: f64,
    pub longest_side: f64,
    pub wave_speed: f64,
}

/// The bilinear softening.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Bilinear {
    pub knee_force: f64,
    pub knee_strain: f64,
    /// The largest eps_r / eps_p of the bars.
    pub end_over_eps_p: f64,
}

/// The calibration to a tensile strength.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Calibrated {
    pub target: f64,
    pub failure_factor: f64,
    pub eps_p: f64,
    pub kr_normal: f64,
    pub kr_diagonal: f64,
    pub strength: f64,
    pub runs: usize,
    /// E eps_p / ft.
    pub raw_ratio: f64,
}

/// The crack energy of this lattice.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CrackFigures {
    /// Per unit area of the ligament over Gf.
    pub per_area_over_gf: f64,
    /// That of the broken bars alone over Gf.
    pub broken_over_gf: f64,
    pub broken_bars: usize,
}

/// The bars of one family.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FamilyFigures {
    pub family: String,
    pub bars: usize,
    /// EA and A_f of an interior bar.
    pub ea: f64,
    pub kr: f64,
    pub fracture_area: f64,
}

/// What the run will do.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Planned {
    /// A run to failure (no end time or strain).
    pub to_failure: bool,
    /// The strain limit of a run to failure, and in eps_p.
    pub strain_limit: f64,
    pub strain_limit_over_eps_p: f64,
    /// The planned duration \[s\] and steps of a run with an end.
    pub duration: f64,
    pub steps: f64,
}

/// The derived figures of a case (it is prepared: lattice, fields, time step; the lattice
/// strength and crack energy are measured on small prisms, under a second).
pub fn check(case: &Case) -> Result<Check, Error> {
    check_with(case, None)
}

/// One part of a lattice split for a run on MPI ranks ([`ldem_core::part`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PartFigures {
    /// The own nodes `lo..hi`.
    pub lo: usize,
    pub hi: usize,
    pub own_bars: usize,
    /// Nodes of the part's model it does not own (their positions come from the other parts
    /// every step), and the bars of other parts it evaluates for their second end.
    pub halo_nodes: usize,
    pub halo_bars: usize,
}

/// [`check`], and with `parts` the lattice's split into that many parts (the ranks of `mpirun
/// -n parts ldem run`): [`Check::parts`].
pub fn check_with(case: &Case, parts: Option<usize>) -> Result<Check, Error> {
    let p = prepare(case)?;
    let split = parts.map(|n| {
        ldem_core::part::split(&p.model, n)
            .map(|ranges| {
                ranges
                    .iter()
                    .enumerate()
                    .map(|(k, &(lo, hi))| {
                        let q = ldem_core::part::extent(&p.model, &p.setup.loading, k, lo, hi);
                        PartFigures {
                            lo,
                            hi,
                            own_bars: q.bar_hi - q.bar_lo,
                            halo_nodes: (q.end - q.base) - (q.hi - q.lo),
                            halo_bars: q.halo_bars,
                        }
                    })
                    .collect()
            })
            .map_err(|e| e.to_string())
    });
    let mat = case.material();
    let m = &p.model;
    let l = case.geometry.module_size;
    let c = mat.wave_speed();
    let spec = case.box_spec();
    let dims = spec.dimensions();
    let present = p.body.present_count();
    let t = &p.setup;
    let longest = dims.iter().cloned().fold(0.0, f64::max);
    let transit = longest / c;
    let rate = ldem_case::specimen::nominal_strain_rate(case);
    let to_peak = mat.eps_p() / rate + 0.5 * case.loading.ramp_time;
    let k = mat.constants();
    let raw = mat.young_modulus * mat.eps_p();
    // A calibrated case has measured it already.
    let strength = match case.material.calibration {
        Some(c) => Ok(c.strength),
        None => {
            ldem_core::calibrate::prism_strength_with(&mat, l, mat.eps_p(), raw, case.softening())
                .map(|s| s.strength)
        }
    };
    let crack = ldem_core::calibrate::crack_energy(&mat, l, case.softening());
    // Bars per entry of the table of distinct constants; a family's figures from its entries.
    let table = m.table();
    let mut per_entry = vec![0usize; table.len()];
    for &c in m.classes() {
        per_entry[c as usize] += 1;
    }
    let families = Family::ALL
        .into_iter()
        .filter_map(|f| {
            let entries: Vec<usize> = (0..table.len())
                .filter(|&c| table.family[c] == f && per_entry[c] > 0)
                .collect();
            let first = (0..m.bar_count()).find(|&b| m.family(b) == f)?;
            Some(FamilyFigures {
                family: f.name().to_string(),
                bars: entries.iter().map(|&c| per_entry[c]).sum(),
                ea: entries.iter().map(|&c| table.ea(c)).fold(0.0, f64::max),
                kr: m.kr(first),
                fracture_area: entries
                    .iter()
                    .map(|&c| table.fracture_area[c])
                    .fold(0.0, f64::max),
            })
        })
        .collect();
    let s = sampling(case, p.dt);
    let estimate = timestep::lanczos(m, timestep::LANCZOS_STEPS, timestep::LANCZOS_TOLERANCE);
    Ok(Check {
        parts: split,
        name: case.name.clone(),
        warnings: case.warnings(),
        seed: case.random.is_random().then(|| seed_of(case)),
        seed_from_clock: case.random.is_random() && case.random.seed.is_none(),
        fields: p.report.clone(),
        modules: case.geometry.modules,
        module_size: l,
        dimensions: dims,
        shape: (!p.body.is_full()).then(|| ShapeFigures {
            shape: format!("{:?}", case.geometry.shape),
            notches: case.geometry.notch.len(),
            holes: case.geometry.hole.len(),
            modules_present: present,
            modules_total: p.body.mask().len(),
        }),
        nodes: m.node_count(),
        bars: m.bar_count(),
        total_mass: m.total_mass(),
        nominal_mass: mat.density * present as f64 * l * l * l,
        test: TestFigures {
            kind: t.kind.name().to_string(),
            characteristic_size: t.characteristic_size,
            stress_formula: t.stress_formula.to_string(),
            gauge_length: t.gauge_length,
            velocity: t.velocity,
            node_sets: t
                .sets
                .iter()
                .map(|s| NodeSetFigures {
                    name: s.name.clone(),
                    nodes: s.nodes.len(),
                    velocity: s.velocity,
                    loads: s.report,
                })
                .collect(),
            gauges: t
                .gauges
                .iter()
                .map(|g| GaugeFigures {
                    name: g.name.clone(),
                    nodes_a: g.a.len(),
                    nodes_b: g.b.len(),
                    axis: g.axis.name().to_string(),
                })
                .collect(),
        },
        quasi_static: QuasiStatic {
            time_to_peak_strain: to_peak,
            transits: to_peak / transit,
            longest_side: longest,
            wave_speed: c,
        },
        delta: k.delta,
        phi: k.phi,
        eps_p: mat.eps_p(),
        bilinear: match case.softening() {
            ldem_core::law::Softening::Bilinear {
                knee_force,
                knee_strain,
            } => Some(Bilinear {
                knee_force,
                knee_strain,
                end_over_eps_p: m
                    .table()
                    .eps_r
                    .iter()
                    .zip(&m.table().eps_p)
                    .map(|(r, p)| r / p)
                    .fold(0.0, f64::max),
            }),
            _ => None,
        },
        calibration: case.material.calibration.map(|c| Calibrated {
            target: c.target,
            failure_factor: c.failure_factor,
            eps_p: c.eps_p,
            kr_normal: c.kr_normal,
            kr_diagonal: c.kr_diagonal,
            strength: c.strength,
            runs: c.iterations,
            raw_ratio: c.raw_ratio(&mat),
        }),
        lattice_strength: strength.as_ref().ok().copied(),
        lattice_strength_ratio: strength.as_ref().ok().map(|s| s / raw),
        lattice_strength_error: strength.as_ref().err().map(|e| e.to_string()),
        crack_energy: crack.as_ref().ok().map(|c| CrackFigures {
            per_area_over_gf: c.per_area / mat.fracture_energy,
            broken_over_gf: c.broken_per_area / mat.fracture_energy,
            broken_bars: c.broken_bars,
        }),
        crack_energy_error: crack.as_ref().err().map(|e| e.to_string()),
        families,
        largest_stable_module: mat.largest_stable_module(),
        // The one the case's own bound was computed from, when it was (the same computation).
        omega_gershgorin: p
            .omega_gershgorin
            .unwrap_or_else(|| timestep::gershgorin(m)),
        // The case's own bound when it is this one (the same computation).
        omega_bar_space: if case.run.time_step_bound == TimeStepBound::BarSpace {
            p.omega_bound
        } else {
            timestep::bar_space_bound(m, timestep::BAR_ITERATIONS)
        },
        omega_estimate: estimate.omega,
        estimate_steps: estimate.steps,
        estimate_residual: estimate.residual,
        dt: p.dt,
        dt_over_transit: p.dt * c / l,
        dt_source: p.dt_source.clone(),
        dt_fixed_rule: 0.6 * l / c,
        planned: Planned {
            to_failure: case.run.end_time.is_none() && case.end_strain().is_none(),
            strain_limit: case.run.strain_limit * mat.eps_p(),
            strain_limit_over_eps_p: case.run.strain_limit,
            duration: case.planned_duration(),
            steps: case.planned_duration() / p.dt,
        },
        sample_every: s.every,
        max_rows: s.max_rows,
        length_rf: 1.0 / (mat.failure_factor * mat.failure_factor),
        length_gf_e: mat.fracture_energy / mat.young_modulus,
        rate_rf: mat.failure_factor * mat.failure_factor * c,
        rate_damping: mat.damping,
        bar_constants: m.table().len(),
        memory_bytes: ldem_case::memory_estimate(m.node_count(), m.bar_count(), m.table().len()),
    })
}
