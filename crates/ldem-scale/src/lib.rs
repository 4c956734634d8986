//! # ldem-scale: the scale law of the lattice discrete element method, exactly
//!
//! Dimensional analysis for LDEM fracture simulations, after *Performance of the discrete
//! element method to represent the scale effect* (sections 3 to 6). No I/O.
//!
//! ## Method
//!
//! Every input is a [`Variable`] with a [`Dim`] `M^m L^l T^t`; exponents are exact
//! rationals ([`Rational`] = `Ratio<i64>`), since the failure factor `Rf` is `L^-1/2`.
//! For `n` variables the dimension matrix (3 rows M, L, T; one column per variable) has
//! rank `r` ([`dimension_rank`]); Buckingham's theorem gives `n - r` independent
//! dimensionless groups. [`pi_groups`] takes `r` *eliminated* ("repeating") variables,
//! which must be dimensionally independent and span the dimensions of all variables, and
//! for every other variable `X` solves `D_elim k = -D_X` by Gaussian elimination over the
//! rationals, giving the group `X * prod(eliminated^k)` ([`Group`]). A dimensionless
//! variable (`nu`, `CV`) is its own group. [`pi_groups_auto`] picks the first independent
//! columns. Different eliminated sets give different but equivalent groups
//! ([`same_span`]). All rational arithmetic is checked: overflow of `i64` is
//! [`ScaleError::Overflow`], never a panic.
//!
//! ## The paper's groups (eq. 10 to 13, Table 2)
//!
//! Two sizes of one material: variables `E, rho, Gf, Rf, Df, d, d_a, epsdot, epsdot_a`
//! ([`paper_variables`]). The paper's eq. 12 is the dimension matrix; eliminating
//! `a1, a7, a9` (i.e. `E, d_a, epsdot_a`) gives eq. 13, which [`paper_groups`] reproduces
//! exactly (one group per non-eliminated variable, in input order):
//!
//! | solver group | eq. 13 | Table 2 name |
//! |---|---|---|
//! | `rho E^-1 d_a^2 epsdot_a^2` | `rho epsdot_a^2 d_a^2 / E` | enters `gamma` |
//! | `Gf E^-1 d_a^-1` | `Gf / (E d_a)` | `eta = d_c2/d_a` |
//! | `Rf d_a^1/2` | `Rf d_a^1/2` | `mu = (Rf d_a^1/2)^-2 = d_c1/d_a` |
//! | `Df epsdot_a^-1` | `Df / epsdot_a` | `pi = epsdot_c2/epsdot_a` |
//! | `d d_a^-1` | `d / d_a` | `lambda` |
//! | `epsdot epsdot_a^-1` | `epsdot / epsdot_a` | `theta` |
//!
//! and `gamma = Rf^2 sqrt(E/rho) / epsdot_a = (Rf d_a^1/2)^2 (rho d_a^2 epsdot_a^2 / E)^-1/2`
//! `= epsdot_c1/epsdot_a`. [`paper_named_groups`] returns the six named values,
//! [`paper_named_group_definitions`] their exact exponents (they span the same space as
//! eq. 13's groups). Naming: the paper's eq. 7 calls `epsdot_c1/epsdot_a` "pi" and
//! `epsdot_c2/epsdot_a` "gamma", its Table 2 the other way round; this crate follows
//! Table 2. [`characteristic`] gives Table 3: `d_c1 = 1/Rf^2`, `d_c2 = Gf/E`,
//! `epsdot_c1 = Rf^2 sqrt(E/rho)`, `epsdot_c2 = Df`.
//!
//! ## Comparing two cases (sections 5, 6)
//!
//! [`case_groups`] makes the groups of a single case ([`LdemInputs`]) with `E, d, epsdot`
//! eliminated: `rho E^-1 d^2 epsdot^2`, `Gf E^-1 d^-1`, `Rf d^1/2`, `Df epsdot^-1`, `nu`,
//! `L d^-1` and one per extra input. Two cases whose groups all agree are similar, and
//! every dimensionless response agrees (eq. 16, 17). The module size `L` enters as `L/d`:
//! the paper holds `L` fixed between sizes of one material and so omits it from eq. 10,
//! but between two materials `L/d` must agree too (Table 4 does scale `l_c` with `d`).
//! [`compare`] evaluates every group for two cases, names for each broken group the input
//! of case b that restores it (`x' = x (Pi_a/Pi_b)^(1/exponent)`), and lists the single
//! inputs of case b (eliminated ones included) that explain the whole difference.
//! [`LdemInputs::scaled`] builds the exactly similar case in another unit system
//! ([`scale_value`]: `Lf^l Tf^t Mf^m`); [`predict`] is eq. 18, `Y2i = (Y1i/Y1a) Y2a`.
//!
//! ## The paper's Table 4
//!
//! Material 2 of Table 4 is material 1 with lengths x 0.25 (`d`, `l_c`), times x 0.01
//! (`epsdot`, `Df`) and masses x 1: `rho` 1e3 -> 6.4e4, `Gf` 1e2 -> 1e6 and `Rf` 5 -> 10
//! all follow. `E` must then go 2e11 -> 8e15 Pa; the printed 17500 Pa breaks both groups
//! containing `E` (`rho d^2 epsdot^2 / E`: 2e-8 vs 9142.9; `Gf/(E d)`: 2.5e-10 vs 114.3),
//! and [`compare`] names `E = 8e15` as the one input that restores them all. The printed
//! value is a transcription error (as is the unit `m^1/2` printed for `Rf`, which is
//! `m^-1/2`).
//!
//! ```
//! use ldem_scale::{LdemInputs, compare};
//!
//! let m1 = LdemInputs {
//!     young_modulus: 2e11, density: 1e3, fracture_energy: 1e2, failure_factor: 5.0,
//!     damping: 10.0, poisson_ratio: 0.25, size: 2.0, strain_rate: 1.0,
//!     module_size: 0.01, extra: vec![],
//! };
//! let printed = LdemInputs {
//!     young_modulus: 17500.0, density: 6.4e4, fracture_energy: 1e6, failure_factor: 10.0,
//!     damping: 1000.0, size: 0.5, strain_rate: 100.0, module_size: 2.5e-3, ..m1.clone()
//! };
//! let c = compare(&m1, &printed)?;
//! assert!(!c.is_similar());
//! assert_eq!(c.single_input_fixes[0].variable, "E");
//! assert!((c.single_input_fixes[0].restoring / 8e15 - 1.0).abs() < 1e-12);
//! assert!(compare(&m1, &m1.scaled(0.25, 0.01, 1.0)?)?.is_similar());
//! # Ok::<(), ldem_scale::ScaleError>(())
//! ```

mod dim;
mod error;
mod linalg;
mod model;
mod pi;
mod similarity;

/// Exact rational exponents.
pub type Rational = num_rational::Ratio<i64>;

pub use dim::{Dim, Variable};
pub use error::ScaleError;
pub use model::{
    CASE_ELIMINATED, Characteristic, DIM_DENSITY, DIM_FAILURE_FACTOR, DIM_FRACTURE_ENERGY,
    DIM_RATE, DIM_STRESS, LdemInputs, NamedGroup, PaperGroups, case_groups, case_groups_with,
    characteristic, names, paper_groups, paper_named_group_definitions, paper_named_groups,
    paper_variables,
};
pub use pi::{
    AutoGroups, Group, dimension_rank, exponent_rank, pi_groups, pi_groups_auto, same_span,
};
pub use similarity::{
    Comparison, DEFAULT_TOLERANCE, GroupComparison, Restore, compare, compare_with_tolerance,
    predict, relative_difference, scale_value,
};
