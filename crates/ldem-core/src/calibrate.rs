//! Calibration of the bars' peak strain to a tensile strength (`docs/calibration.md`).
//!
//! The lattice's tensile strength is not `E eps_p`: a bar family peaks at `eps_p`, but the
//! others still carry load, and with a large `kr` the x bars soften so slowly that the stress
//! keeps rising until the diagonals peak, at about twice `E eps_p`. [`calibrate_peak_strain`]
//! finds the `eps_p` at which the lattice's strength is a given `ft`.
//!
//! **The lattice's quasi-static uniaxial tensile strength** (the definition used here) is the
//! peak nominal stress of the representative prism [`PRISM`] (8 x 4 x 4 modules of the module
//! size in question, the material's `E`, `rho`, `nu`, `Gf`, peak-strain form and
//! fracture-area rule) in the tension test of [`Experiment::tension`] with free lateral
//! faces, where
//!
//! - the bars within one module of each loaded face (midpoint at most one module from it)
//!   get [`END_FACTOR`] times the peak strain and the strain at which tension is lost (so the
//!   same `kr`): the measured strength is the interior's, not the concentration at the end
//!   faces (there the centre lattice is not gripped and the end modules' corner x bars carry
//!   about 1.5 times the mean strain);
//! - the loading is slow and smooth: the nominal strain `ft / E` is reached after
//!   [`TRANSITS_TO_FT`] transits of a wave along the prism (`8 L / c`, `c = sqrt(E / rho)`),
//!   the velocity rising linearly over the first half of that; the peak comes after 2 to 6
//!   times that many transits (45 to 110 measured), with a kinetic energy of 0.5e-4 to 2e-4
//!   of the work;
//! - a light mass-proportional damping `Df = DAMPING_TRANSITS c / (8 L)` replaces the
//!   material's (it takes out ringing, and biases the end reactions by about
//!   `DAMPING_TRANSITS / (8 * transits to the peak)`, below 5e-4);
//! - the time step is 0.9 of the Gershgorin bound.
//!
//! The run stops once the stress has fallen below 0.95 of its peak (the stress-strain curve
//! of the homogeneous lattice has one maximum: where the x bars or the diagonals peak).
//!
//! Every quantity of the definition is a multiple of the module size and the wave transit,
//! so the strength over
//! `E eps_p` depends only on the dimensionless inputs (`nu`, the rules, `kr`) and the
//! calibrated `eps_p` on `ft / E`, `nu`, the rules and `Gf / (E L)`: the module size enters
//! through `kr` alone.

use crate::body::Body;
use crate::experiment::{Experiment, Lateral, Sampling, StopRule, run};
use crate::material::Material;
use crate::model::{BarFields, Model};
use crate::solver::Solver;
use crate::timestep::gershgorin;

/// Modules of the representative prism along x (the loading axis), y and z.
pub const PRISM: [usize; 3] = [8, 4, 4];
/// Factor on the peak strain (and `eps_r`) of the bars within one module of a loaded face.
pub const END_FACTOR: f64 = 2.0;
/// Wave transits along the prism until the nominal strain reaches `ft / E`.
pub const TRANSITS_TO_FT: f64 = 20.0;
/// `Df` in units of `c / length` of the prism.
pub const DAMPING_TRANSITS: f64 = 0.1;
/// The first guess of `eps_p` over `ft / E` (the strength is about 1.8 `E eps_p` at a large `kr`).
pub const START: f64 = 0.55;
/// Relative tolerance on the strength reached.
pub const TOLERANCE: f64 = 1e-4;
/// Most strength runs of a calibration.
pub const MAX_RUNS: usize = 40;

/// The result of a calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    /// The target tensile strength `ft` \[Pa\].
    pub target: f64,
    /// The bars' peak strain.
    pub eps_p: f64,
    /// The failure factor that gives it, `Rf` \[m^-1/2\].
    pub failure_factor: f64,
    /// `kr` of the normal bars.
    pub kr_normal: f64,
    /// `kr` of the diagonals.
    pub kr_diagonal: f64,
    /// The strength of the representative prism at this `eps_p` \[Pa\].
    pub strength: f64,
    /// Strength runs made.
    pub iterations: usize,
    /// Kinetic energy over the external work at the peak of the last run.
    pub kinetic_ratio: f64,
}

impl Calibration {
    /// `E eps_p / ft`: the strength the raw rule `ft = E eps_p` would claim, over the target.
    pub fn raw_ratio(&self, material: &Material) -> f64 {
        material.young_modulus * self.eps_p / self.target
    }
}

/// Why no peak strain gives the strength asked for.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// An input is out of range.
    #[error("{key} = {value}: {what}")]
    Input {
        /// The key (as in case files).
        key: &'static str,
        /// The value.
        value: f64,
        /// What is wrong and what would be right.
        what: String,
    },
    /// Even the largest peak strain with `kr >= 1` gives a lattice weaker than `ft`.
    #[error(
        "material.tensile_strength = {target} Pa: at module size {module} m the lattice reaches at most {reached:.6e} Pa with kr >= 1 (eps_p <= {eps_max:.6e}); kr = 2 Gf A_f / (EA eps_p^2 l0) would fall below 1. Use a module size below about {module_hint:.3e} m, a lower tensile strength, or a larger fracture energy"
    )]
    TooStrong {
        /// `ft` \[Pa\].
        target: f64,
        /// The module size \[m\].
        module: f64,
        /// The strength at the largest stable `eps_p` \[Pa\].
        reached: f64,
        /// That `eps_p`.
        eps_max: f64,
        /// A module size at which `eps_p = ft / E` keeps `kr >= 1` \[m\].
        module_hint: f64,
    },
    /// A strength run failed or did not reach a peak.
    #[error("the calibration of material.tensile_strength failed: {0}")]
    Run(String),
}

fn input(key: &'static str, value: f64, what: impl Into<String>) -> CalibrationError {
    CalibrationError::Input {
        key,
        value,
        what: what.into(),
    }
}

/// One strength run of a prism.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StrengthRun {
    /// Peak nominal stress \[Pa\].
    pub strength: f64,
    /// Stress when the first bar reached its peak strain \[Pa\].
    pub first_damage: f64,
    /// Nominal strain at the peak.
    pub strain_at_peak: f64,
    /// Kinetic energy over the external work at the peak.
    pub kinetic_ratio: f64,
    /// Wave transits along the prism until the peak.
    pub transits_to_peak: f64,
    /// Steps run.
    pub steps: u64,
}

/// The material with the failure factor that gives the peak strain `eps_p`.
pub fn with_peak_strain(material: &Material, eps_p: f64) -> Material {
    let mut m = *material;
    m.failure_factor = 1.0;
    m.failure_factor = eps_p / m.eps_p();
    m
}

/// The strength of the representative prism ([`PRISM`]) with bars of peak strain `eps_p`, the
/// loading scaled to the target `ft` (see the module docs).
pub fn prism_strength(
    material: &Material,
    module_size: f64,
    eps_p: f64,
    ft: f64,
) -> Result<StrengthRun, CalibrationError> {
    strength_of(material, PRISM, module_size, eps_p, ft)
}

/// [`prism_strength`] with bars of the softening law `softening`.
pub fn prism_strength_with(
    material: &Material,
    module_size: f64,
    eps_p: f64,
    ft: f64,
    softening: crate::law::Softening,
) -> Result<StrengthRun, CalibrationError> {
    strength_of_with(material, PRISM, module_size, eps_p, ft, softening)
}

/// [`prism_strength`] for a prism of any number of modules (at least 3 along x).
pub fn strength_of(
    material: &Material,
    modules: [usize; 3],
    module_size: f64,
    eps_p: f64,
    ft: f64,
) -> Result<StrengthRun, CalibrationError> {
    strength_of_with(
        material,
        modules,
        module_size,
        eps_p,
        ft,
        crate::law::Softening::Linear,
    )
}

/// [`strength_of`] with bars of the softening law `softening`.
pub fn strength_of_with(
    material: &Material,
    modules: [usize; 3],
    module_size: f64,
    eps_p: f64,
    ft: f64,
    softening: crate::law::Softening,
) -> Result<StrengthRun, CalibrationError> {
    let run_err = |e: String| CalibrationError::Run(e);
    if modules[0] < 3 {
        return Err(run_err(format!(
            "a strength prism needs at least 3 modules along x, not {}",
            modules[0]
        )));
    }
    let body = Body::full(modules, module_size).map_err(|e| run_err(e.to_string()))?;
    let lattice = body.generate();
    let length = modules[0] as f64 * module_size;
    let mut mat = with_peak_strain(material, eps_p);
    let c = mat.wave_speed();
    let transit = length / c;
    mat.damping = DAMPING_TRANSITS / transit;
    let mut model = Model::new(&lattice, &mat, &BarFields::default());
    strengthen_ends(&mut model, length, module_size);
    model.set_softening(softening);
    model.sort_bars();
    let e_ft = ft / mat.young_modulus;
    let time_to_ft = TRANSITS_TO_FT * transit;
    let ramp_time = 0.5 * time_to_ft;
    // strain(t) = rate (t - t_r / 2) after the ramp: ft / E at time_to_ft.
    let rate = e_ft / (time_to_ft - 0.5 * ramp_time);
    let test = Experiment::tension(&lattice, Some(&body), rate, ramp_time, Lateral::Free)
        .map_err(|e| run_err(e.to_string()))?;
    let dt = 0.9 * 2.0 / gershgorin(&model);
    let mut solver =
        Solver::new(model, test.loading.clone(), dt).map_err(|e| run_err(e.to_string()))?;
    let stop = StopRule {
        end_time: None,
        // Far past any peak: the strength over E eps_p is at most about 3.
        end_strain: Some(12.0 * eps_p + 4.0 * e_ft),
        at_failure: true,
        failure_fraction: 0.95,
    };
    let sampling = Sampling {
        every: 1 << 20,
        max_rows: 1 << 20,
    };
    let (r, reason) = run(&mut solver, &test, &stop, sampling, |_| true, |_| {})
        .map_err(|b| run_err(b.0.to_string()))?;
    if reason != crate::experiment::StopReason::Failed
        || r.peak_stress.is_nan()
        || r.peak_stress <= 0.0
    {
        return Err(run_err(format!(
            "the prism did not fail before the nominal strain {:.4e} (peak {:.4e} Pa)",
            12.0 * eps_p + 4.0 * e_ft,
            r.peak_stress
        )));
    }
    Ok(StrengthRun {
        strength: r.peak_stress,
        first_damage: r.stress_first_damage,
        strain_at_peak: r.strain_at_peak,
        kinetic_ratio: r.kinetic_ratio_at_peak,
        transits_to_peak: (r.strain_at_peak / rate + 0.5 * ramp_time) / transit,
        steps: r.steps,
    })
}

/// The energy a crack of the lattice dissipates per unit area, measured on a notched tension
/// specimen: a prism of 9 x 4 x 4 modules with the strong end zones of the strength prism and
/// two notches of one module at mid-length (from the bottom and the top faces, through the
/// thickness), so that the crack forms in the 4 x 2 module ligament; pulled slowly (the
/// nominal strain `eps_p` after 20 wave transits) to twice the opening at which the bar of the
/// largest rupture strain breaks over a module. The result is the fracture energy dissipated
/// over the ligament's area. It need not be `Gf`: the two halves separate once the bars of one
/// crack surface are broken, and a centre node left hanging by a few bars to one side swings
/// free without breaking them (a mechanism of the pin-jointed lattice), so a crack may
/// dissipate less than the plane's `Gf` per unit area; the damage around it adds to it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrackEnergy {
    /// Energy dissipated per unit area of the ligament \[N/m\].
    pub per_area: f64,
    /// The ligament's area \[m^2\].
    pub ligament: f64,
    /// Bars broken at the end.
    pub broken_bars: usize,
    /// `Gf A_f` of the broken bars over the ligament's area \[N/m\] (the rest of `per_area` is
    /// the damage of bars that did not break).
    pub broken_per_area: f64,
    /// Steps run.
    pub steps: u64,
}

/// [`CrackEnergy`] of the lattice of `material` (its own peak strain) at `module_size`.
pub fn crack_energy(
    material: &Material,
    module_size: f64,
    softening: crate::law::Softening,
) -> Result<CrackEnergy, CalibrationError> {
    use crate::body::{Axis, Notch, Shape};
    let run_err = |e: String| CalibrationError::Run(e);
    let l = module_size;
    let modules = [9, 4, 4];
    let notch = |from_high| Notch {
        normal: Axis::X,
        position: 4.5 * l,
        from_axis: Axis::Z,
        from_high,
        depth: l,
        width: l,
        extent: None,
    };
    let body = Body::shaped(modules, l, &Shape::Box, &[notch(false), notch(true)], &[])
        .map_err(|e| run_err(e.to_string()))?;
    let lattice = body.generate();
    let length = 9.0 * l;
    let mut mat = *material;
    let eps_p = mat.eps_p();
    let transit = length / mat.wave_speed();
    mat.damping = DAMPING_TRANSITS / transit;
    let mut model = Model::new(&lattice, &mat, &BarFields::default());
    strengthen_ends(&mut model, length, l);
    model.set_softening(softening);
    model.sort_bars();
    // The nominal strain at which the ligament has opened by the largest rupture strain of
    // its bars over a module, twice over: past any complete separation.
    let kr_max = (0..model.bar_count())
        .map(|b| model.eps_r(b) / model.eps_p(b))
        .fold(1.0, f64::max);
    let time_to_eps_p = TRANSITS_TO_FT * transit;
    let ramp_time = 0.5 * time_to_eps_p;
    let rate = eps_p / (time_to_eps_p - 0.5 * ramp_time);
    let test = Experiment::tension(&lattice, Some(&body), rate, ramp_time, Lateral::Free)
        .map_err(|e| run_err(e.to_string()))?;
    let dt = 0.9 * 2.0 / gershgorin(&model);
    let mut solver =
        Solver::new(model, test.loading.clone(), dt).map_err(|e| run_err(e.to_string()))?;
    let end_strain = 2.0 * (kr_max * eps_p * l / length + 4.0 * eps_p);
    // Not stopped when the load has fallen (the bars of the tail carry little but still
    // dissipate): run to that strain.
    let stop = StopRule {
        end_time: None,
        end_strain: Some(end_strain),
        at_failure: false,
        failure_fraction: 0.01,
    };
    let sampling = Sampling {
        every: 1 << 20,
        max_rows: 1 << 20,
    };
    let (r, _) = run(&mut solver, &test, &stop, sampling, |_| true, |_| {})
        .map_err(|b| run_err(b.0.to_string()))?;
    let broken = solver.broken();
    let m = solver.model();
    let broken_energy: f64 = (0..m.bar_count())
        .filter(|&b| broken[b])
        .map(|b| m.fracture_energy_of(b))
        .sum();
    let ligament = 8.0 * l * l;
    Ok(CrackEnergy {
        per_area: r.energy_fracture_final / ligament,
        ligament,
        broken_bars: r.broken_bars,
        broken_per_area: broken_energy / ligament,
        steps: r.steps,
    })
}

/// The end zones of a test prism of `length` along x: the bars whose midpoint lies within one
/// module of a loaded face get [`END_FACTOR`] times their `eps_p` and `eps_r` (`kr` unchanged).
fn strengthen_ends(model: &mut Model, length: f64, module_size: f64) {
    let tol = 1e-9 * module_size;
    let strong: Vec<bool> = model
        .ends
        .iter()
        .map(|&[i, j]| {
            let x = 0.5 * (model.positions[i as usize][0] + model.positions[j as usize][0]);
            x <= module_size + tol || x >= length - module_size - tol
        })
        .collect();
    model.update_bars(|b, mut k| {
        strong[b].then(|| {
            k.eps_p *= END_FACTOR;
            k.eps_r *= END_FACTOR;
            k
        })
    });
}

/// Checks the inputs of a calibration.
fn check_inputs(material: &Material, module_size: f64, ft: f64) -> Result<(), CalibrationError> {
    let pos = |key, v: f64, unit: &str| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(input(
                key,
                v,
                format!("must be a positive finite number [{unit}]"),
            ))
        }
    };
    pos("material.tensile_strength", ft, "Pa")?;
    pos("material.young_modulus", material.young_modulus, "Pa")?;
    pos("material.density", material.density, "kg/m^3")?;
    pos("material.fracture_energy", material.fracture_energy, "N/m")?;
    pos("geometry.module_size", module_size, "m")?;
    let nu = material.poisson_ratio;
    // Near 0.5 the diagonals' stiffness grows without bound and the time step with it shrinks.
    if !(0.01..=0.45).contains(&nu) {
        return Err(input(
            "material.poisson_ratio",
            nu,
            "the calibration of material.tensile_strength works for nu in [0.01, 0.45]",
        ));
    }
    let strain = ft / material.young_modulus;
    if !(1e-9..=1e-2).contains(&strain) {
        return Err(input(
            "material.tensile_strength",
            ft,
            format!(
                "ft / E = {strain:.3e}: the calibration works for ft / E in [1e-9, 1e-2] (a quasi-brittle solid's is about 1e-4)"
            ),
        ));
    }
    Ok(())
}

/// The peak strain at which the lattice's quasi-static uniaxial tensile strength at module
/// size `module_size` (see the module docs) is `ft`, and the failure factor that gives it with
/// the material's peak-strain form. `material.failure_factor` and `material.damping` are not
/// used.
///
/// The strength grows with `eps_p` (and `kr` falls as `1 / eps_p^2`). The search starts at
/// `eps_p = ft / E`, takes a fixed-point step `eps_p ft / S`, then secant steps on
/// `log eps_p` kept inside the bracket found (bisection when a step leaves it), until the
/// strength is within [`TOLERANCE`] of `ft`. `eps_p` never exceeds the largest value with
/// `kr >= 1` for both families; if that is not strong enough, the error says so.
pub fn calibrate_peak_strain(
    material: &Material,
    module_size: f64,
    ft: f64,
) -> Result<Calibration, CalibrationError> {
    calibrate_peak_strain_with(material, module_size, ft, crate::law::Softening::Linear)
}

/// [`calibrate_peak_strain`] for bars of the softening law `softening`.
pub fn calibrate_peak_strain_with(
    material: &Material,
    module_size: f64,
    ft: f64,
    softening: crate::law::Softening,
) -> Result<Calibration, CalibrationError> {
    check_inputs(material, module_size, ft)?;
    let e = material.young_modulus;
    // Largest eps_p with kr >= 1: kr is proportional to 1 / eps_p^2.
    let at = |eps: f64| with_peak_strain(material, eps);
    let probe = at(ft / e);
    let kr_min = probe
        .kr(false, module_size)
        .min(probe.kr(true, module_size));
    let eps_max = ft / e * kr_min.sqrt();
    let module_hint = module_size * kr_min;
    let mut runs = 0usize;
    let mut strength = |eps: f64| -> Result<StrengthRun, CalibrationError> {
        runs += 1;
        prism_strength_with(material, module_size, eps, ft, softening)
    };
    // Bracket in log eps_p: lo below (strength < ft), hi above.
    let mut lo: Option<(f64, f64)> = None;
    let mut hi: Option<(f64, f64)> = None;
    let mut x = (START * ft / e).min(eps_max).ln();
    let mut last: Option<(f64, StrengthRun)> = None;
    let mut prev: Option<(f64, f64)> = None;
    for _ in 0..MAX_RUNS {
        let eps = x.exp();
        let s = strength(eps)?;
        let g = (s.strength / ft).ln();
        if (s.strength / ft - 1.0).abs() <= TOLERANCE {
            last = Some((eps, s));
            break;
        }
        if g < 0.0 {
            lo = Some((x, g));
        } else {
            hi = Some((x, g));
        }
        let at_max = eps >= eps_max * (1.0 - 1e-12);
        if g < 0.0 && at_max {
            return Err(CalibrationError::TooStrong {
                target: ft,
                module: module_size,
                reached: s.strength,
                eps_max,
                module_hint,
            });
        }
        // The next point: a secant step through the last two points, or a fixed-point step
        // (strength roughly proportional to eps_p) from the first.
        let mut next = match prev {
            Some((xp, gp)) if (g - gp).abs() > 0.0 => x - g * (x - xp) / (g - gp),
            _ => x - g,
        };
        if !next.is_finite() {
            next = x - g;
        }
        // At most a factor e per step until the root is bracketed.
        next = next.clamp(x - 1.0, x + 1.0).min(eps_max.ln());
        if let (Some((xl, _)), Some((xh, _))) = (lo, hi)
            && !(next > xl.min(xh) && next < xl.max(xh))
        {
            next = 0.5 * (xl + xh);
        }
        prev = Some((x, g));
        x = next;
        last = Some((eps, s));
    }
    let Some((eps, s)) = last.filter(|(_, s)| (s.strength / ft - 1.0).abs() <= TOLERANCE) else {
        return Err(CalibrationError::Run(format!(
            "no peak strain within {MAX_RUNS} runs gave a strength within {TOLERANCE:e} of {ft} Pa"
        )));
    };
    let m = at(eps);
    Ok(Calibration {
        target: ft,
        eps_p: eps,
        failure_factor: m.failure_factor,
        kr_normal: m.kr(false, module_size),
        kr_diagonal: m.kr(true, module_size),
        strength: s.strength,
        iterations: runs,
        kinetic_ratio: s.kinetic_ratio,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::{FractureArea, PeakStrain};

    /// A normal-strength concrete: E 37 GPa, Gf 143 N/m, ft 3.9 MPa (the values of `docs/model.md` §10).
    fn concrete() -> Material {
        Material {
            young_modulus: 37e9,
            density: 2400.0,
            poisson_ratio: 0.25,
            fracture_energy: 143.0,
            failure_factor: 1.0,
            damping: 0.0,
            peak_strain: PeakStrain::Classic,
            fracture_area: FractureArea::Balanced,
        }
    }

    /// The peak nominal stress of a prism of `modules` built here from the public API, with
    /// the strong-end rule of the definition re-implemented: bars whose midpoint lies within
    /// one module of a loaded face get twice the peak strain and `eps_r`.
    fn independent_strength(m: &Material, modules: [usize; 3], l: f64, ft: f64) -> f64 {
        let body = Body::full(modules, l).unwrap();
        let lattice = body.generate();
        let length = modules[0] as f64 * l;
        let mut mat = *m;
        let transit = length / mat.wave_speed();
        mat.damping = 0.1 / transit;
        let mut model = Model::new(&lattice, &mat, &BarFields::default());
        let strong: Vec<bool> = model
            .ends
            .iter()
            .map(|&[i, j]| {
                let x = 0.5 * (model.positions[i as usize][0] + model.positions[j as usize][0]);
                x < 1.0001 * l || x > length - 1.0001 * l
            })
            .collect();
        model.update_bars(|b, mut k| {
            strong[b].then(|| {
                k.eps_p *= 2.0;
                k.eps_r *= 2.0;
                k
            })
        });
        model.sort_bars();
        // ft / E reached after 30 transits (the definition: 20), velocity ramped over 10.
        let ramp = 10.0 * transit;
        let rate = ft / m.young_modulus / (30.0 * transit - 0.5 * ramp);
        let test = Experiment::tension(&lattice, Some(&body), rate, ramp, Lateral::Free).unwrap();
        let dt = 0.9 * 2.0 / gershgorin(&model);
        let mut solver = Solver::new(model, test.loading.clone(), dt).unwrap();
        let stop = StopRule {
            end_time: None,
            end_strain: Some(20.0 * ft / m.young_modulus),
            at_failure: true,
            failure_fraction: 0.9,
        };
        let sampling = Sampling {
            every: 100_000,
            max_rows: 1000,
        };
        let (r, _) = run(&mut solver, &test, &stop, sampling, |_| true, |_| {}).unwrap();
        // Quasi-static at the peak: kinetic energy below 1e-3 of the work.
        assert!(
            r.kinetic_ratio_at_peak < 1e-3,
            "{}",
            r.kinetic_ratio_at_peak
        );
        r.peak_stress
    }

    #[test]
    fn calibrated_strength_holds_in_a_longer_prism() {
        // That concrete at 5 mm and 20 mm modules:
        // a 12 x 4 x 4 prism (the definition's is 8 x 4 x 4), loaded 1.5 times slower, with
        // the calibrated Rf reaches ft within 2 %. Measured: -0.6 % and -0.2 %.
        let ft = 3.9e6;
        for l in [0.005, 0.02] {
            let c = calibrate_peak_strain(&concrete(), l, ft).unwrap();
            assert!((c.strength / ft - 1.0).abs() <= TOLERANCE, "{c:?}");
            assert!(c.kinetic_ratio < 1e-3, "{c:?}");
            let mut m = concrete();
            m.failure_factor = c.failure_factor;
            let s = independent_strength(&m, [12, 4, 4], l, ft);
            assert!(
                (s / ft - 1.0).abs() < 0.02,
                "L = {l}: {s} Pa against {ft} Pa"
            );
        }
    }

    #[test]
    fn calibrated_peak_strain_is_below_ft_over_e() {
        // With kr large the lattice is stronger than E eps_p, so eps_p < ft / E: E eps_p / ft
        // is 0.54 at 5 mm (kr_n 161) and 0.62 at 20 mm (kr_n 31) (measured). A larger module
        // has a smaller kr, whose x bars soften faster, so the lattice's strength over E eps_p
        // falls and the ratio rises towards 1.
        let m = concrete();
        let ft = 3.9e6;
        let fine = calibrate_peak_strain(&m, 0.005, ft).unwrap();
        let coarse = calibrate_peak_strain(&m, 0.02, ft).unwrap();
        let (rf, rc) = (fine.raw_ratio(&m), coarse.raw_ratio(&m));
        assert!(rf < 0.7 && rc < 0.8, "{rf} {rc}");
        assert!(rc > rf + 0.02, "{rf} {rc}");
        assert!(fine.kr_normal > 100.0 && coarse.kr_normal > 10.0);
        assert!(coarse.kr_diagonal > coarse.kr_normal);
        // Deterministic: the same inputs give the same bits.
        assert_eq!(calibrate_peak_strain(&m, 0.02, ft).unwrap(), coarse);
        // The failure factor reproduces eps_p with the classic rule: eps_p = Rf sqrt(Gf / E).
        let back = fine.failure_factor * (m.fracture_energy / m.young_modulus).sqrt();
        assert!((back / fine.eps_p - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_peak_strain_form_changes_rf_not_eps_p() {
        // The definition depends on eps_p, not on how Rf maps to it: with the plane-strain
        // form the calibrated eps_p is the classic one (to the 1e-4 tolerance of the search,
        // here 2e-3 to allow for a different path) and Rf is smaller by sqrt(1 - nu^2).
        let mut m = concrete();
        let classic = calibrate_peak_strain(&m, 0.02, 3.9e6).unwrap();
        m.peak_strain = PeakStrain::PlaneStrain;
        let plane = calibrate_peak_strain(&m, 0.02, 3.9e6).unwrap();
        assert!(
            (plane.eps_p / classic.eps_p - 1.0).abs() < 2e-3,
            "{plane:?}"
        );
        let expected = (1.0f64 - 0.0625).sqrt();
        let ratio = plane.failure_factor / classic.failure_factor;
        assert!(
            (ratio / expected - 1.0).abs() < 2e-3,
            "{ratio} vs {expected}"
        );
        let mut back = m;
        back.failure_factor = plane.failure_factor;
        assert!((back.eps_p() / plane.eps_p - 1.0).abs() < 1e-12);
    }

    #[test]
    fn calibration_refusals() {
        let m = concrete();
        // A 0.5 m module: at eps_p = ft / E, kr_n = 0.47 (47 at 5 mm, proportional to 1/L),
        // so eps_p can be at most 0.69 ft / E, where the lattice is weaker than ft.
        let e = calibrate_peak_strain(&m, 0.5, 3.9e6).unwrap_err();
        assert!(matches!(e, CalibrationError::TooStrong { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains("material.tensile_strength") && msg.contains("module size"));
        for ft in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = calibrate_peak_strain(&m, 0.005, ft).unwrap_err();
            assert!(e.to_string().contains("material.tensile_strength"), "{e}");
        }
        // ft / E = 0.1: out of the range the calibration works in.
        let e = calibrate_peak_strain(&m, 0.005, 3.7e9).unwrap_err();
        assert!(e.to_string().contains("ft / E"), "{e}");
        let e = calibrate_peak_strain(&m, f64::NAN, 3.9e6).unwrap_err();
        assert!(e.to_string().contains("geometry.module_size"), "{e}");
    }

    #[test]
    fn a_crack_of_the_lattice_dissipates_what_its_bars_do() {
        // Every broken bar has dissipated its Gf A_f and the others something between 0 and
        // theirs, so the crack's energy is at least the broken bars' share, to round-off
        // (1e-9 relative); with the balanced rule (a plane of bars: exactly Gf per unit area)
        // it lies within a factor of two of Gf. Measured at 20 mm modules: 0.826 Gf with the
        // linear law (41 bars broken: the centre nodes of the crack's slab swing free on
        // their remaining bars), and the same order with the bilinear law.
        let m = concrete();
        for softening in [
            crate::law::Softening::Linear,
            crate::law::Softening::Bilinear {
                knee_force: 1.0 / 3.0,
                knee_strain: 0.15,
            },
        ] {
            let c = crack_energy(&m, 0.02, softening).unwrap();
            let ratio = c.per_area / m.fracture_energy;
            eprintln!(
                "{softening:?}: {ratio:.4} Gf ({:.4} Gf in the broken bars), {} bars broken, {} steps",
                c.broken_per_area / m.fracture_energy,
                c.broken_bars,
                c.steps
            );
            assert!(c.per_area >= c.broken_per_area * (1.0 - 1e-9), "{c:?}");
            assert!(ratio > 0.5 && ratio < 2.0, "{softening:?}: {ratio}");
            assert!(c.broken_bars > 0);
        }
    }
}
