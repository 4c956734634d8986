//! The crate's error type: every message names the variable, says what is wrong and what
//! would be right.

use thiserror::Error;

/// Everything that can go wrong in the scale-law computations.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ScaleError {
    /// A variable has an empty name.
    #[error(
        "variable number {index} (counting from 0) has an empty name; give every variable a name such as \"E\" or \"d_a\""
    )]
    EmptyName {
        /// Position of the variable in the input list.
        index: usize,
    },

    /// Two variables share a name.
    #[error("variable \"{name}\" appears more than once; every variable needs a unique name")]
    DuplicateVariable {
        /// The repeated name.
        name: String,
    },

    /// A name (to eliminate, to look up, to change) is not among the variables.
    #[error("\"{name}\" is not one of the variables ({available}); check the spelling")]
    UnknownVariable {
        /// The name asked for.
        name: String,
        /// The names that exist, comma separated.
        available: String,
    },

    /// The same variable is listed twice in the eliminated set.
    #[error("\"{name}\" is listed twice in the eliminated set; list each variable once")]
    DuplicateEliminated {
        /// The repeated name.
        name: String,
    },

    /// A dimensionless variable was put in the eliminated set.
    #[error(
        "{name} cannot be eliminated: it is dimensionless, so it cannot make any other variable dimensionless; eliminate only dimensional variables"
    )]
    DimensionlessEliminated {
        /// The dimensionless variable.
        name: String,
    },

    /// The eliminated ("repeating") variables are dimensionally dependent.
    #[error(
        "{names} cannot be eliminated together: their dimensions are dependent ({relation} is dimensionless); replace one of them by a variable that brings a new dimension"
    )]
    DependentEliminated {
        /// The eliminated set, e.g. `E, d_a and epsdot_a`.
        names: String,
        /// A dimensionless product of eliminated variables that proves the dependence.
        relation: String,
    },

    /// The eliminated variables do not span the dimensions of all variables.
    #[error(
        "the eliminated set [{names}] does not span {missing}: {variable} [{dim}] cannot be made dimensionless with it; eliminate {needed} dimensionally independent variables that together involve every base dimension the variables use"
    )]
    NotSpanning {
        /// The eliminated set, comma separated.
        names: String,
        /// What is not spanned: base dimensions such as `T`, or `the dimension of X`.
        missing: String,
        /// A variable that cannot be made dimensionless with the eliminated set.
        variable: String,
        /// That variable's dimension.
        dim: String,
        /// The rank of the dimension matrix: how many variables must be eliminated.
        needed: usize,
    },

    /// Exact rational arithmetic left the range of `i64`.
    #[error(
        "exponent arithmetic overflowed 64-bit rationals in {context}; use exponents with smaller numerators and denominators"
    )]
    Overflow {
        /// Where it happened.
        context: String,
    },

    /// A rational exponent was built with a zero denominator (e.g. by `Ratio::new_raw`).
    #[error(
        "an exponent of {what} has a zero denominator; build exponents with Rational::new(n, d) and d != 0"
    )]
    ZeroDenominator {
        /// Which quantity.
        what: String,
    },

    /// A model input is outside its physical range.
    #[error("input {name} = {value} is invalid: it must be {requirement}")]
    InvalidInput {
        /// The input's name (E, rho, ...).
        name: String,
        /// The value given.
        value: f64,
        /// What would be right.
        requirement: String,
    },

    /// `paper_groups` was given two cases of different materials.
    #[error(
        "the paper's eq. 10 compares two sizes of one material with one module size: {name} differs between case a ({a}) and case b ({b}); give both the same {name}, or use compare() for two different materials"
    )]
    DifferentMaterial {
        /// The input that differs.
        name: String,
        /// Its value in case a.
        a: f64,
        /// Its value in case b.
        b: f64,
    },

    /// The two compared cases do not carry the same extra variables.
    #[error(
        "extra variable \"{name}\" of case {present_in} is missing from case {missing_from}; give both cases the same extra variables"
    )]
    MissingExtra {
        /// The extra variable's name.
        name: String,
        /// The case that has it (`a` or `b`).
        present_in: char,
        /// The case that lacks it.
        missing_from: char,
    },

    /// An extra variable has different dimensions in the two cases.
    #[error(
        "extra variable \"{name}\" has dimension [{a}] in case a but [{b}] in case b; one quantity must have one dimension"
    )]
    ExtraDimensionMismatch {
        /// The extra variable's name.
        name: String,
        /// Dimension in case a.
        a: String,
        /// Dimension in case b.
        b: String,
    },

    /// A tolerance was negative or not finite.
    #[error("tolerance {value} is invalid: it must be finite and >= 0 (e.g. 1e-9)")]
    InvalidTolerance {
        /// The value given.
        value: f64,
    },

    /// A scale factor was not a positive finite number.
    #[error("{name} = {value} is invalid: scale factors must be finite and > 0")]
    InvalidFactor {
        /// Which factor.
        name: String,
        /// The value given.
        value: f64,
    },

    /// Eq. 18 was given no responses of material 1.
    #[error(
        "eq. 18 needs the responses of material 1, the one at the reference size a first; the list is empty"
    )]
    NoResponses,

    /// Eq. 18 would divide by zero or by a non-finite number.
    #[error(
        "eq. 18 divides by Y1a, the response of material 1 at the reference size, which is {value}; use a reference size whose response is finite and nonzero"
    )]
    BadReference {
        /// The value of Y1a.
        value: f64,
    },
}
