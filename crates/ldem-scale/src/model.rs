//! The paper's LDEM inputs, its groups of eq. 10-13 / Table 2, its characteristic lengths
//! and strain rates (Table 3), and the single-case groups used to compare two cases.

use crate::dim::{Dim, Variable};
use crate::pi::{Group, check_names, pi_groups};
use crate::{Rational, ScaleError};

/// The variable names this crate uses for the model's inputs.
pub mod names {
    /// Young's modulus `E` \[M L^-1 T^-2\].
    pub const YOUNG_MODULUS: &str = "E";
    /// Density `rho` \[M L^-3\].
    pub const DENSITY: &str = "rho";
    /// Specific fracture energy `Gf` \[M T^-2\].
    pub const FRACTURE_ENERGY: &str = "Gf";
    /// Failure factor `Rf` \[L^-1/2\].
    pub const FAILURE_FACTOR: &str = "Rf";
    /// Mass-proportional damping `Df` \[T^-1\].
    pub const DAMPING: &str = "Df";
    /// Poisson's ratio `nu` \[1\].
    pub const POISSON_RATIO: &str = "nu";
    /// Specimen size (length) `d` \[L\].
    pub const SIZE: &str = "d";
    /// Applied strain rate `epsdot` \[T^-1\].
    pub const STRAIN_RATE: &str = "epsdot";
    /// Cubic module side `L` \[L\].
    pub const MODULE_SIZE: &str = "L";
    /// The reference size of the paper's eq. 10, `d_a` \[L\].
    pub const REFERENCE_SIZE: &str = "d_a";
    /// The reference strain rate of the paper's eq. 10, `epsdot_a` \[T^-1\].
    pub const REFERENCE_STRAIN_RATE: &str = "epsdot_a";
}
use names::*;

const fn q(n: i64, d: i64) -> Rational {
    Rational::new_raw(n, d)
}

/// Dimension of a stress or modulus, `M L^-1 T^-2`.
pub const DIM_STRESS: Dim = Dim::ints(1, -1, -2);
/// Dimension of a density, `M L^-3`.
pub const DIM_DENSITY: Dim = Dim::ints(1, -3, 0);
/// Dimension of an energy per area, `M T^-2`.
pub const DIM_FRACTURE_ENERGY: Dim = Dim::ints(1, 0, -2);
/// Dimension of the failure factor, `L^-1/2`.
pub const DIM_FAILURE_FACTOR: Dim = Dim::new(q(0, 1), q(-1, 2), q(0, 1));
/// Dimension of a rate, `T^-1`.
pub const DIM_RATE: Dim = Dim::ints(0, 0, -1);

/// The inputs of one LDEM case: a material, a specimen size, a strain rate and a module
/// size, in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct LdemInputs {
    /// `E` \[Pa\].
    pub young_modulus: f64,
    /// `rho` \[kg/m^3\].
    pub density: f64,
    /// `Gf` \[N/m\].
    pub fracture_energy: f64,
    /// `Rf` \[m^-1/2\].
    pub failure_factor: f64,
    /// `Df` \[1/s\], damping `C = Df M`.
    pub damping: f64,
    /// `nu` \[-\].
    pub poisson_ratio: f64,
    /// Specimen length `d` \[m\].
    pub size: f64,
    /// Applied strain rate `epsdot` \[1/s\].
    pub strain_rate: f64,
    /// Cubic module side `L` \[m\].
    pub module_size: f64,
    /// Further inputs: a random field's `CV` (dimensionless), its correlation length \[L\],
    /// aspect ratios, ... Names must differ from the built-in ones.
    pub extra: Vec<Variable>,
}

fn invalid(name: &str, value: f64, requirement: &str) -> ScaleError {
    ScaleError::InvalidInput {
        name: name.to_string(),
        value,
        requirement: requirement.to_string(),
    }
}

impl LdemInputs {
    /// The dimensioned inputs: `E, rho, Gf, Rf, Df, nu, d, epsdot, L`, then the extras.
    pub fn variables(&self) -> Vec<Variable> {
        let mut v = vec![
            Variable::new(YOUNG_MODULUS, DIM_STRESS, self.young_modulus),
            Variable::new(DENSITY, DIM_DENSITY, self.density),
            Variable::new(FRACTURE_ENERGY, DIM_FRACTURE_ENERGY, self.fracture_energy),
            Variable::new(FAILURE_FACTOR, DIM_FAILURE_FACTOR, self.failure_factor),
            Variable::new(DAMPING, DIM_RATE, self.damping),
            Variable::new(POISSON_RATIO, Dim::NONE, self.poisson_ratio),
            Variable::new(SIZE, Dim::LENGTH, self.size),
            Variable::new(STRAIN_RATE, DIM_RATE, self.strain_rate),
            Variable::new(MODULE_SIZE, Dim::LENGTH, self.module_size),
        ];
        v.extend(self.extra.iter().cloned());
        v
    }

    /// Checks every input: `E, rho, Gf, Rf, d, L > 0`, `Df >= 0`, `-1 < nu < 0.5`,
    /// `epsdot != 0`, all finite, extras finite with unique names.
    pub fn validate(&self) -> Result<(), ScaleError> {
        let positive = "finite and > 0";
        for (name, v) in [
            (YOUNG_MODULUS, self.young_modulus),
            (DENSITY, self.density),
            (FRACTURE_ENERGY, self.fracture_energy),
            (FAILURE_FACTOR, self.failure_factor),
            (SIZE, self.size),
            (MODULE_SIZE, self.module_size),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(name, v, positive));
            }
        }
        if !(self.damping.is_finite() && self.damping >= 0.0) {
            return Err(invalid(
                DAMPING,
                self.damping,
                "finite and >= 0 (0 means no damping)",
            ));
        }
        let nu = self.poisson_ratio;
        if !(nu.is_finite() && nu > -1.0 && nu < 0.5) {
            return Err(invalid(POISSON_RATIO, nu, "finite, > -1 and < 0.5"));
        }
        if !(self.strain_rate.is_finite() && self.strain_rate != 0.0) {
            return Err(invalid(
                STRAIN_RATE,
                self.strain_rate,
                "finite and nonzero (the groups divide by it)",
            ));
        }
        for x in &self.extra {
            if !x.value.is_finite() {
                return Err(invalid(&x.name, x.value, "finite"));
            }
        }
        check_names(&self.variables())
    }

    /// The value of the input called `name` (`None` if there is none).
    pub fn value_of(&self, name: &str) -> Option<f64> {
        self.variables()
            .into_iter()
            .find(|v| v.name == name)
            .map(|v| v.value)
    }

    /// A copy with the input called `name` set to `value` (built-in or extra).
    pub fn with_value(&self, name: &str, value: f64) -> Result<LdemInputs, ScaleError> {
        let mut c = self.clone();
        let slot = match name {
            YOUNG_MODULUS => &mut c.young_modulus,
            DENSITY => &mut c.density,
            FRACTURE_ENERGY => &mut c.fracture_energy,
            FAILURE_FACTOR => &mut c.failure_factor,
            DAMPING => &mut c.damping,
            POISSON_RATIO => &mut c.poisson_ratio,
            SIZE => &mut c.size,
            STRAIN_RATE => &mut c.strain_rate,
            MODULE_SIZE => &mut c.module_size,
            _ => match c.extra.iter_mut().find(|x| x.name == name) {
                Some(x) => &mut x.value,
                None => {
                    return Err(ScaleError::UnknownVariable {
                        name: name.to_string(),
                        available: self
                            .variables()
                            .iter()
                            .map(|v| v.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                    });
                }
            },
        };
        *slot = value;
        Ok(c)
    }
}

/// Relative closeness used to decide "same material" in [`paper_groups`].
const SAME_MATERIAL_TOL: f64 = 1e-12;

fn close(a: f64, b: f64, tol: f64) -> bool {
    a == b || (a - b).abs() <= tol * a.abs().max(b.abs())
}

/// Checks that `a` and `b` differ only in size and strain rate (the paper's eq. 10).
fn check_same_material(a: &LdemInputs, b: &LdemInputs) -> Result<(), ScaleError> {
    let (va, vb) = (a.variables(), b.variables());
    for x in &va {
        if x.name == SIZE || x.name == STRAIN_RATE {
            continue;
        }
        let Some(y) = vb.iter().find(|y| y.name == x.name) else {
            return Err(ScaleError::MissingExtra {
                name: x.name.clone(),
                present_in: 'a',
                missing_from: 'b',
            });
        };
        if !close(x.value, y.value, SAME_MATERIAL_TOL) {
            return Err(ScaleError::DifferentMaterial {
                name: x.name.clone(),
                a: x.value,
                b: y.value,
            });
        }
    }
    if let Some(y) = vb.iter().find(|y| !va.iter().any(|x| x.name == y.name)) {
        return Err(ScaleError::MissingExtra {
            name: y.name.clone(),
            present_in: 'b',
            missing_from: 'a',
        });
    }
    Ok(())
}

/// The nine variables of the paper's eq. 10, in its order:
/// `E, rho, Gf, Rf, Df, d, d_a, epsdot, epsdot_a`, with the material of `a`, the reference
/// size and rate `d_a, epsdot_a` of `a` and the size and rate `d, epsdot` of `b`.
///
/// Both cases must be one material with one module size (the paper holds `L` fixed, so it
/// does not enter eq. 10); otherwise [`ScaleError::DifferentMaterial`].
pub fn paper_variables(a: &LdemInputs, b: &LdemInputs) -> Result<Vec<Variable>, ScaleError> {
    a.validate()?;
    b.validate()?;
    check_same_material(a, b)?;
    Ok(vec![
        Variable::new(YOUNG_MODULUS, DIM_STRESS, a.young_modulus),
        Variable::new(DENSITY, DIM_DENSITY, a.density),
        Variable::new(FRACTURE_ENERGY, DIM_FRACTURE_ENERGY, a.fracture_energy),
        Variable::new(FAILURE_FACTOR, DIM_FAILURE_FACTOR, a.failure_factor),
        Variable::new(DAMPING, DIM_RATE, a.damping),
        Variable::new(SIZE, Dim::LENGTH, b.size),
        Variable::new(REFERENCE_SIZE, Dim::LENGTH, a.size),
        Variable::new(STRAIN_RATE, DIM_RATE, b.strain_rate),
        Variable::new(REFERENCE_STRAIN_RATE, DIM_RATE, a.strain_rate),
    ])
}

/// The six groups of the paper's eq. 13: [`paper_variables`] with `E, d_a, epsdot_a`
/// eliminated, in the order
/// `rho E^-1 d_a^2 epsdot_a^2`, `Gf E^-1 d_a^-1`, `Rf d_a^1/2`, `Df epsdot_a^-1`,
/// `d d_a^-1`, `epsdot epsdot_a^-1`.
/// See the crate documentation for how they map to the named groups of Table 2.
pub fn paper_groups(a: &LdemInputs, b: &LdemInputs) -> Result<Vec<Group>, ScaleError> {
    let vars = paper_variables(a, b)?;
    pi_groups(
        &vars,
        &[YOUNG_MODULUS, REFERENCE_SIZE, REFERENCE_STRAIN_RATE],
    )
}

/// One of the paper's named groups of Table 2, written as a [`Group`] over
/// [`paper_variables`].
#[derive(Debug, Clone, PartialEq)]
pub struct NamedGroup {
    /// `lambda`, `mu`, `eta`, `theta`, `gamma` or `pi`.
    pub name: &'static str,
    /// Its exponents over `E, rho, Gf, Rf, Df, d, d_a, epsdot, epsdot_a`.
    pub group: Group,
}

/// The named groups of Table 2 as exact exponent vectors:
///
/// | name | Table 2 | exponents |
/// |---|---|---|
/// | `lambda` | `d / d_a` | `d d_a^-1` |
/// | `mu` | `Rf^-2 / d_a = d_c1 / d_a` | `Rf^-2 d_a^-1` |
/// | `eta` | `Gf / (E d_a) = d_c2 / d_a` | `Gf E^-1 d_a^-1` |
/// | `theta` | `epsdot / epsdot_a` | `epsdot epsdot_a^-1` |
/// | `gamma` | `Rf^2 sqrt(E/rho) / epsdot_a = epsdot_c1 / epsdot_a` | `E^1/2 rho^-1/2 Rf^2 epsdot_a^-1` |
/// | `pi` | `Df / epsdot_a = epsdot_c2 / epsdot_a` | `Df epsdot_a^-1` |
pub fn paper_named_group_definitions(
    a: &LdemInputs,
    b: &LdemInputs,
) -> Result<Vec<NamedGroup>, ScaleError> {
    let vars = paper_variables(a, b)?;
    let one = q(1, 1);
    let m1 = q(-1, 1);
    let defs: [(&'static str, Vec<(&str, Rational)>); 6] = [
        ("lambda", vec![(SIZE, one), (REFERENCE_SIZE, m1)]),
        ("mu", vec![(FAILURE_FACTOR, q(-2, 1)), (REFERENCE_SIZE, m1)]),
        (
            "eta",
            vec![
                (FRACTURE_ENERGY, one),
                (YOUNG_MODULUS, m1),
                (REFERENCE_SIZE, m1),
            ],
        ),
        (
            "theta",
            vec![(STRAIN_RATE, one), (REFERENCE_STRAIN_RATE, m1)],
        ),
        (
            "gamma",
            vec![
                (YOUNG_MODULUS, q(1, 2)),
                (DENSITY, q(-1, 2)),
                (FAILURE_FACTOR, q(2, 1)),
                (REFERENCE_STRAIN_RATE, m1),
            ],
        ),
        ("pi", vec![(DAMPING, one), (REFERENCE_STRAIN_RATE, m1)]),
    ];
    defs.into_iter()
        .map(|(name, pairs)| {
            Ok(NamedGroup {
                name,
                group: Group::from_exponents(&vars, &pairs)?,
            })
        })
        .collect()
}

/// Values of the paper's named groups (Table 2 naming; eq. 7 swaps the names `pi` and
/// `gamma`, see the crate documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperGroups {
    /// `d / d_a`.
    pub lambda: f64,
    /// `d_c1 / d_a = Rf^-2 / d_a`.
    pub mu: f64,
    /// `d_c2 / d_a = Gf / (E d_a)`.
    pub eta: f64,
    /// `epsdot / epsdot_a`.
    pub theta: f64,
    /// `epsdot_c1 / epsdot_a = Rf^2 sqrt(E/rho) / epsdot_a`.
    pub gamma: f64,
    /// `epsdot_c2 / epsdot_a = Df / epsdot_a`.
    pub pi: f64,
}

/// The paper's named groups for reference case `a` and case `b`, computed from the solver's
/// eq. 13 groups through the exact mapping
/// `lambda = d/d_a`, `mu = (Rf d_a^1/2)^-2`, `eta = Gf/(E d_a)`, `theta = epsdot/epsdot_a`,
/// `gamma = (Rf d_a^1/2)^2 (rho d_a^2 epsdot_a^2 / E)^-1/2`, `pi = Df/epsdot_a`.
pub fn paper_named_groups(a: &LdemInputs, b: &LdemInputs) -> Result<PaperGroups, ScaleError> {
    let vars = paper_variables(a, b)?;
    let g = paper_groups(a, b)?;
    let v: Vec<f64> = g.iter().map(|g| g.value(&vars)).collect();
    // v = [rho-group, Gf-group, Rf-group, Df-group, d-group, epsdot-group] (eq. 13 order)
    let (p_rho, p_gf, p_rf, p_df, p_d, p_eps) = (v[0], v[1], v[2], v[3], v[4], v[5]);
    Ok(PaperGroups {
        lambda: p_d,
        mu: p_rf.powi(-2),
        eta: p_gf,
        theta: p_eps,
        gamma: p_rf.powi(2) / p_rho.sqrt(),
        pi: p_df,
    })
}

/// The material's characteristic lengths and strain rates (the paper's Table 3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Characteristic {
    /// `d_c1 = 1 / Rf^2` \[m\]: half the side of the cube whose elastic energy at the critical
    /// strain breaks one face (the paper's eq. 23).
    pub d_c1: f64,
    /// `d_c2 = Gf / E` \[m\].
    pub d_c2: f64,
    /// `epsdot_c1 = Rf^2 sqrt(E/rho)` \[1/s\]: the wave speed over `d_c1` (eq. 25).
    pub epsdot_c1: f64,
    /// `epsdot_c2 = Df` \[1/s\].
    pub epsdot_c2: f64,
}

/// Table 3 for the material of `a`.
pub fn characteristic(a: &LdemInputs) -> Result<Characteristic, ScaleError> {
    a.validate()?;
    let rf2 = a.failure_factor * a.failure_factor;
    Ok(Characteristic {
        d_c1: 1.0 / rf2,
        d_c2: a.fracture_energy / a.young_modulus,
        epsdot_c1: rf2 * (a.young_modulus / a.density).sqrt(),
        epsdot_c2: a.damping,
    })
}

/// The default eliminated set of the single-case groups: `E, d, epsdot`.
pub const CASE_ELIMINATED: [&str; 3] = [YOUNG_MODULUS, SIZE, STRAIN_RATE];

/// The dimensionless groups of one case, with `E, d, epsdot` eliminated, in input order:
/// `rho E^-1 d^2 epsdot^2`, `Gf E^-1 d^-1`, `Rf d^1/2`, `Df epsdot^-1`, `nu`, `L d^-1`,
/// then one group per extra (a dimensionless extra is its own group, a correlation length
/// `l` gives `l d^-1`).
///
/// The module size enters as `L / d`. The paper holds `L` fixed between the sizes of one
/// material, so it leaves `L` out of eq. 10; two *materials* (or two unit systems) are only
/// similar if `L / d` agrees too, which is why its Table 4 scales `l_c` with the size.
pub fn case_groups(a: &LdemInputs) -> Result<Vec<Group>, ScaleError> {
    case_groups_with(a, &CASE_ELIMINATED)
}

/// As [`case_groups`] with another eliminated set (three dimensionally independent inputs).
pub fn case_groups_with(a: &LdemInputs, eliminate: &[&str]) -> Result<Vec<Group>, ScaleError> {
    a.validate()?;
    pi_groups(&a.variables(), eliminate)
}
