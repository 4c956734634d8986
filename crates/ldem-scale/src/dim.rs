//! Physical dimensions over the base quantities mass (M), length (L) and time (T), with
//! rational exponents, and dimensioned variables.

use std::fmt;

use crate::linalg::{add, mul, neg, normalize};
use crate::{Rational, ScaleError};

/// A dimension `M^mass L^length T^time`. Exponents are rational (the failure factor `Rf`
/// is `L^-1/2`).
///
/// The fields are public; values built with `Ratio::new_raw` and a zero denominator are
/// refused by every operation of this crate with [`ScaleError::ZeroDenominator`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Dim {
    /// Exponent of mass.
    pub mass: Rational,
    /// Exponent of length.
    pub length: Rational,
    /// Exponent of time.
    pub time: Rational,
}

const fn int(n: i64) -> Rational {
    Rational::new_raw(n, 1)
}

impl Dim {
    /// Dimensionless: `1`.
    pub const NONE: Dim = Dim::new(int(0), int(0), int(0));
    /// Mass `M`.
    pub const MASS: Dim = Dim::new(int(1), int(0), int(0));
    /// Length `L`.
    pub const LENGTH: Dim = Dim::new(int(0), int(1), int(0));
    /// Time `T`.
    pub const TIME: Dim = Dim::new(int(0), int(0), int(1));

    /// A dimension from its three exponents.
    pub const fn new(mass: Rational, length: Rational, time: Rational) -> Dim {
        Dim { mass, length, time }
    }

    /// A dimension with integer exponents, e.g. `Dim::ints(1, -1, -2)` for a stress.
    pub const fn ints(mass: i64, length: i64, time: i64) -> Dim {
        Dim::new(int(mass), int(length), int(time))
    }

    /// The exponents in the order M, L, T.
    pub fn exponents(&self) -> [Rational; 3] {
        [self.mass, self.length, self.time]
    }

    /// The same dimension with every exponent in lowest terms and a positive denominator.
    pub fn normalized(&self) -> Result<Dim, ScaleError> {
        let what = "a dimension";
        Ok(Dim::new(
            normalize(&self.mass, what)?,
            normalize(&self.length, what)?,
            normalize(&self.time, what)?,
        ))
    }

    /// `true` when every exponent is zero (a pure number).
    pub fn is_dimensionless(&self) -> bool {
        // Compare numerators only: this never divides, whatever the denominators are.
        self.exponents().iter().all(|e| *e.numer() == 0)
    }

    /// Product of two dimensions: exponents add.
    pub fn checked_mul(&self, other: &Dim) -> Result<Dim, ScaleError> {
        let (a, b) = (self.normalized()?, other.normalized()?);
        let ctx = "a product of dimensions";
        Ok(Dim::new(
            add(&a.mass, &b.mass, ctx)?,
            add(&a.length, &b.length, ctx)?,
            add(&a.time, &b.time, ctx)?,
        ))
    }

    /// Quotient of two dimensions: exponents subtract.
    pub fn checked_div(&self, other: &Dim) -> Result<Dim, ScaleError> {
        self.checked_mul(&other.checked_inv()?)
    }

    /// Reciprocal: every exponent changes sign.
    pub fn checked_inv(&self) -> Result<Dim, ScaleError> {
        let a = self.normalized()?;
        let ctx = "the reciprocal of a dimension";
        Ok(Dim::new(
            neg(&a.mass, ctx)?,
            neg(&a.length, ctx)?,
            neg(&a.time, ctx)?,
        ))
    }

    /// Power by a rational: every exponent is multiplied by `p`.
    pub fn checked_pow(&self, p: Rational) -> Result<Dim, ScaleError> {
        let a = self.normalized()?;
        let p = normalize(&p, "a power of a dimension")?;
        let ctx = "a power of a dimension";
        Ok(Dim::new(
            mul(&a.mass, &p, ctx)?,
            mul(&a.length, &p, ctx)?,
            mul(&a.time, &p, ctx)?,
        ))
    }
}

/// Writes an exponent the way this crate prints them: `2`, `-1`, `1/2`, `-1/2`.
pub(crate) fn fmt_exponent(e: &Rational) -> String {
    // Read the fields directly: no arithmetic, so nothing can panic on odd values.
    if *e.denom() == 1 {
        format!("{}", e.numer())
    } else {
        format!("{}/{}", e.numer(), e.denom())
    }
}

/// Writes `symbol` or `symbol^e` (nothing for a zero exponent).
pub(crate) fn fmt_power(symbol: &str, e: &Rational) -> Option<String> {
    if *e.numer() == 0 {
        None
    } else if *e.numer() == *e.denom() {
        Some(symbol.to_string())
    } else {
        Some(format!("{symbol}^{}", fmt_exponent(e)))
    }
}

impl fmt::Display for Dim {
    /// `M L^-1 T^-2`, `L^-1/2`, or `1` when dimensionless.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Lowest terms when possible, the raw fields otherwise (never panics).
        let d = self.normalized().unwrap_or(*self);
        let parts: Vec<String> = [("M", d.mass), ("L", d.length), ("T", d.time)]
            .iter()
            .filter_map(|(s, e)| fmt_power(s, e))
            .collect();
        if parts.is_empty() {
            f.write_str("1")
        } else {
            f.write_str(&parts.join(" "))
        }
    }
}

/// A named, dimensioned input value, e.g. `Gf` = 100 N/m with dimension `M T^-2`.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Name used in groups and messages (`"Gf"`, `"rho"`, `"epsdot_a"`).
    pub name: String,
    /// Its dimension.
    pub dim: Dim,
    /// Its value in a consistent unit system (SI throughout this project).
    pub value: f64,
}

impl Variable {
    /// A variable from its name, dimension and value.
    pub fn new(name: impl Into<String>, dim: Dim, value: f64) -> Variable {
        Variable {
            name: name.into(),
            dim,
            value,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(n: i64, d: i64) -> Rational {
        Rational::new(n, d)
    }

    #[test]
    fn display_forms() {
        assert_eq!(Dim::ints(1, -1, -2).to_string(), "M L^-1 T^-2");
        assert_eq!(Dim::new(r(0, 1), r(-1, 2), r(0, 1)).to_string(), "L^-1/2");
        assert_eq!(Dim::NONE.to_string(), "1");
        assert_eq!(Dim::ints(1, 0, -2).to_string(), "M T^-2");
        assert_eq!(Dim::TIME.checked_inv().unwrap().to_string(), "T^-1");
        // Non-reduced and zero-denominator values print without panicking.
        let raw = Dim::new(Rational::new_raw(2, 4), r(0, 1), r(0, 1));
        assert_eq!(raw.to_string(), "M^1/2");
        let bad = Dim::new(Rational::new_raw(1, 0), r(0, 1), r(0, 1));
        assert_eq!(bad.to_string(), "M^1/0");
    }

    #[test]
    fn multiplication_adds_exponents() {
        let stress = Dim::ints(1, -1, -2);
        let length = Dim::LENGTH;
        // Gf = stress * length
        assert_eq!(stress.checked_mul(&length).unwrap(), Dim::ints(1, 0, -2));
        assert_eq!(
            stress.checked_div(&stress).unwrap(),
            Dim::NONE,
            "x / x is dimensionless"
        );
        assert!(stress.checked_div(&stress).unwrap().is_dimensionless());
        assert!(!stress.is_dimensionless());
    }

    #[test]
    fn rational_powers() {
        // Rf = L^-1/2, so Rf^2 = L^-1 and sqrt(E) = M^1/2 L^-1/2 T^-1
        let rf = Dim::new(r(0, 1), r(-1, 2), r(0, 1));
        assert_eq!(rf.checked_pow(r(2, 1)).unwrap(), Dim::ints(0, -1, 0));
        let sqrt_e = Dim::ints(1, -1, -2).checked_pow(r(1, 2)).unwrap();
        assert_eq!(sqrt_e, Dim::new(r(1, 2), r(-1, 2), r(-1, 1)));
        assert_eq!(sqrt_e.to_string(), "M^1/2 L^-1/2 T^-1");
    }

    #[test]
    fn overflow_and_bad_exponents_are_errors() {
        let huge = Dim::ints(i64::MAX, 0, 0);
        assert!(matches!(
            huge.checked_mul(&huge),
            Err(ScaleError::Overflow { .. })
        ));
        assert!(matches!(
            huge.checked_pow(r(3, 1)),
            Err(ScaleError::Overflow { .. })
        ));
        let bad = Dim::new(Rational::new_raw(1, 0), r(0, 1), r(0, 1));
        assert!(matches!(
            bad.checked_mul(&Dim::NONE),
            Err(ScaleError::ZeroDenominator { .. })
        ));
    }
}
