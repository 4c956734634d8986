//! Similarity of two cases: comparison of their groups, the inputs that restore a broken
//! group, exactly similar scaled inputs, and the paper's eq. 18 prediction.

use std::fmt;

use crate::dim::{Dim, Variable};
use crate::model::{CASE_ELIMINATED, LdemInputs};
use crate::pi::{Group, pi_groups, power};
use crate::{Rational, ScaleError};

/// Default relative tolerance under which two group values count as equal.
pub const DEFAULT_TOLERANCE: f64 = 1e-9;

/// `|b - a| / max(|a|, |b|)`, and 0 when `a == b` (including both 0).
pub fn relative_difference(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (b - a).abs() / a.abs().max(b.abs())
    }
}

/// A change of one input of case b, and its effect.
#[derive(Debug, Clone, PartialEq)]
pub struct Restore {
    /// The input's name (`E`, `rho`, ...).
    pub variable: String,
    /// Its value in case b.
    pub current: f64,
    /// The value that restores the group(s), the other inputs held fixed.
    pub restoring: f64,
}

impl Restore {
    /// `inputs` with this change applied.
    pub fn apply(&self, inputs: &LdemInputs) -> Result<LdemInputs, ScaleError> {
        inputs.with_value(&self.variable, self.restoring)
    }
}

/// One group evaluated for both cases.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupComparison {
    /// The group (exponents over the case variables).
    pub group: Group,
    /// Value for case a.
    pub value_a: f64,
    /// Value for case b.
    pub value_b: f64,
    /// [`relative_difference`] of the two values.
    pub relative_difference: f64,
    /// When the values differ at all: the group's own (non-eliminated) input of case b and
    /// the value `x' = x (Pi_a / Pi_b)^(1/exponent)` that restores this group alone.
    /// `None` when the values are equal or no real value restores it (e.g. `Pi_b = 0`).
    pub restore: Option<Restore>,
}

impl GroupComparison {
    /// `true` when the two values agree within `tol` (relative). NaN never agrees.
    pub fn agrees(&self, tol: f64) -> bool {
        self.relative_difference <= tol
    }
}

/// Result of [`compare`].
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Every case group, in the order of [`crate::case_groups`].
    pub groups: Vec<GroupComparison>,
    /// Inputs of case b each of which, changed alone to `restoring`, makes *every* group
    /// agree within [`Comparison::tolerance`]: the single-input explanations of the
    /// dissimilarity. Empty when the cases are similar or no single input explains it.
    /// Eliminated inputs (`E`, `d`, `epsdot`) are candidates too: when one of them is
    /// wrong, every group containing it breaks, and this list names it.
    pub single_input_fixes: Vec<Restore>,
    /// The tolerance used for `single_input_fixes`.
    pub tolerance: f64,
}

impl Comparison {
    /// `true` when every group agrees within the relative tolerance `tol`.
    pub fn similar(&self, tol: f64) -> bool {
        self.groups.iter().all(|g| g.agrees(tol))
    }

    /// [`Comparison::similar`] at the comparison's own tolerance.
    pub fn is_similar(&self) -> bool {
        self.similar(self.tolerance)
    }

    /// The groups that differ by more than `tol`.
    pub fn differing(&self, tol: f64) -> Vec<&GroupComparison> {
        self.groups.iter().filter(|g| !g.agrees(tol)).collect()
    }

    /// The comparison of the group whose display is `label` (e.g. `"Gf E^-1 d^-1"`).
    pub fn group(&self, label: &str) -> Option<&GroupComparison> {
        self.groups.iter().find(|g| g.group.to_string() == label)
    }
}

impl fmt::Display for Comparison {
    /// One line per group (value a, value b, relative difference, restoring input), then the
    /// single-input explanations.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for g in &self.groups {
            write!(
                f,
                "{:<28} a = {:<14.6e} b = {:<14.6e} rel. diff = {:.3e}",
                g.group.to_string(),
                g.value_a,
                g.value_b,
                g.relative_difference
            )?;
            if !g.agrees(self.tolerance)
                && let Some(r) = &g.restore
            {
                write!(f, "  (restored by {} = {:e})", r.variable, r.restoring)?;
            }
            writeln!(f)?;
        }
        if self.is_similar() {
            writeln!(f, "similar (tolerance {:e})", self.tolerance)
        } else if self.single_input_fixes.is_empty() {
            writeln!(f, "not similar; no single input of case b explains it")
        } else {
            for r in &self.single_input_fixes {
                writeln!(
                    f,
                    "not similar; case b's {} = {:e} alone explains it: {:e} restores every group",
                    r.variable, r.current, r.restoring
                )?;
            }
            Ok(())
        }
    }
}

/// `x (ratio)^(1/e)` in real numbers, `None` if not a finite real.
fn restoring_value(x: f64, ratio: f64, e: &Rational) -> Option<f64> {
    let (n, d) = (*e.numer(), *e.denom());
    if n == 0 || !ratio.is_finite() {
        return None;
    }
    // 1/e = d/n; the root taken is the |n|-th one.
    let p = d as f64 / n as f64;
    let factor = if ratio >= 0.0 {
        ratio.powf(p)
    } else if n % 2 != 0 {
        let mag = (-ratio).powf(p);
        if d % 2 != 0 { -mag } else { mag }
    } else {
        return None;
    };
    let v = x * factor;
    v.is_finite().then_some(v)
}

fn value_in(vars: &[Variable], name: &str) -> Option<f64> {
    vars.iter().find(|v| v.name == name).map(|v| v.value)
}

/// Case b's variables in case a's order, checking the extras match by name and dimension.
fn aligned_variables(a: &LdemInputs, b: &LdemInputs) -> Result<Vec<Variable>, ScaleError> {
    let (va, vb) = (a.variables(), b.variables());
    let mut out = Vec::with_capacity(va.len());
    for x in &va {
        let y = vb
            .iter()
            .find(|y| y.name == x.name)
            .ok_or_else(|| ScaleError::MissingExtra {
                name: x.name.clone(),
                present_in: 'a',
                missing_from: 'b',
            })?;
        if x.dim.normalized()? != y.dim.normalized()? {
            return Err(ScaleError::ExtraDimensionMismatch {
                name: x.name.clone(),
                a: x.dim.to_string(),
                b: y.dim.to_string(),
            });
        }
        out.push(y.clone());
    }
    if let Some(y) = vb.iter().find(|y| !va.iter().any(|x| x.name == y.name)) {
        return Err(ScaleError::MissingExtra {
            name: y.name.clone(),
            present_in: 'b',
            missing_from: 'a',
        });
    }
    Ok(out)
}

/// [`compare_with_tolerance`] at [`DEFAULT_TOLERANCE`].
pub fn compare(a: &LdemInputs, b: &LdemInputs) -> Result<Comparison, ScaleError> {
    compare_with_tolerance(a, b, DEFAULT_TOLERANCE)
}

/// Evaluates every case group ([`crate::case_groups`], `E, d, epsdot` eliminated) for both
/// cases, with the restoring input of each differing group and the single inputs of case b
/// that explain the whole difference.
pub fn compare_with_tolerance(
    a: &LdemInputs,
    b: &LdemInputs,
    tol: f64,
) -> Result<Comparison, ScaleError> {
    if !(tol.is_finite() && tol >= 0.0) {
        return Err(ScaleError::InvalidTolerance { value: tol });
    }
    a.validate()?;
    b.validate()?;
    let va = a.variables();
    let vb = aligned_variables(a, b)?;
    let groups = pi_groups(&va, &CASE_ELIMINATED)?;

    let mut rows = Vec::with_capacity(groups.len());
    for g in groups {
        let pa = g.try_value(&va)?;
        let pb = g.try_value(&vb)?;
        let rel = relative_difference(pa, pb);
        let restore = if rel > 0.0 {
            g.subject().and_then(|s| {
                let x = value_in(&vb, s)?;
                let e = g.exponent(s)?;
                let restoring = restoring_value(x, pa / pb, &e)?;
                Some(Restore {
                    variable: s.to_string(),
                    current: x,
                    restoring,
                })
            })
        } else {
            None
        };
        rows.push(GroupComparison {
            group: g,
            value_a: pa,
            value_b: pb,
            relative_difference: rel,
            restore,
        });
    }

    let mut fixes = Vec::new();
    if !rows.iter().all(|r| r.agrees(tol)) {
        for (k, v) in vb.iter().enumerate() {
            // A differing group that contains v fixes the candidate value ...
            let Some((row, e)) = rows.iter().find_map(|r| {
                let e = r.group.exponent(&v.name)?;
                (!r.agrees(tol) && *e.numer() != 0).then_some((r, e))
            }) else {
                continue;
            };
            let Some(x_new) = restoring_value(v.value, row.value_a / row.value_b, &e) else {
                continue;
            };
            // ... and every group must then agree.
            let mut trial = vb.clone();
            trial[k].value = x_new;
            let all_agree = rows.iter().all(|r| {
                r.group
                    .try_value(&trial)
                    .is_ok_and(|p| relative_difference(r.value_a, p) <= tol)
            });
            if all_agree {
                fixes.push(Restore {
                    variable: v.name.clone(),
                    current: v.value,
                    restoring: x_new,
                });
            }
        }
    }
    Ok(Comparison {
        groups: rows,
        single_input_fixes: fixes,
        tolerance: tol,
    })
}

/// The factor by which a quantity of dimension `dim` changes when lengths are multiplied
/// by `length_factor`, times by `time_factor` and masses by `mass_factor`:
/// `Lf^l Tf^t Mf^m`. NaN for a fractional exponent of a negative factor.
pub fn scale_value(dim: &Dim, length_factor: f64, time_factor: f64, mass_factor: f64) -> f64 {
    let d = dim.normalized().unwrap_or(*dim);
    power(length_factor, &d.length) * power(time_factor, &d.time) * power(mass_factor, &d.mass)
}

impl LdemInputs {
    /// The exactly similar case in a changed unit system: every dimensional input
    /// (extras and module size included) multiplied by [`scale_value`] of its dimension;
    /// dimensionless inputs unchanged. Its [`crate::case_groups`] equal this case's.
    ///
    /// Example: the paper's material 2 is material 1 with lengths x 0.25, times x 0.01,
    /// masses x 1.
    pub fn scaled(
        &self,
        length_factor: f64,
        time_factor: f64,
        mass_factor: f64,
    ) -> Result<LdemInputs, ScaleError> {
        for (name, v) in [
            ("length factor", length_factor),
            ("time factor", time_factor),
            ("mass factor", mass_factor),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ScaleError::InvalidFactor {
                    name: name.to_string(),
                    value: v,
                });
            }
        }
        let mut out = self.clone();
        for v in self.variables() {
            if v.dim.is_dimensionless() {
                continue;
            }
            let f = scale_value(&v.dim, length_factor, time_factor, mass_factor);
            out = out.with_value(&v.name, v.value * f)?;
        }
        Ok(out)
    }
}

/// The paper's eq. 18: `Y2i = (Y1i / Y1a) Y2a` for every response `y1[i]` of material 1
/// (`y1\[0\]` is `Y1a`, the reference size), given the response `y2a` of material 2 at the
/// reference size. The result has one entry per `y1` (its first is `y2a`).
///
/// Valid only when the two materials' groups agree at every size (eq. 19).
///
/// # Errors
/// [`ScaleError::NoResponses`] for an empty `y1`; [`ScaleError::BadReference`] when
/// `Y1a` is 0 or not finite.
pub fn predict(y1: &[f64], y2a: f64) -> Result<Vec<f64>, ScaleError> {
    let &y1a = y1.first().ok_or(ScaleError::NoResponses)?;
    if y1a == 0.0 || !y1a.is_finite() {
        return Err(ScaleError::BadReference { value: y1a });
    }
    Ok(y1.iter().map(|y| y / y1a * y2a).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restoring_values() {
        let one = Rational::new(1, 1);
        assert_eq!(restoring_value(3.0, 2.0, &one), Some(6.0));
        // exponent 2: x sqrt(ratio)
        assert_eq!(restoring_value(3.0, 4.0, &Rational::new(2, 1)), Some(6.0));
        // exponent -1: x / ratio
        assert_eq!(restoring_value(3.0, 4.0, &Rational::new(-1, 1)), Some(0.75));
        // exponent 1/2: x ratio^2
        assert_eq!(restoring_value(3.0, -2.0, &Rational::new(1, 2)), Some(12.0));
        // exponent 2 with a negative ratio: no real root
        assert_eq!(restoring_value(3.0, -4.0, &Rational::new(2, 1)), None);
        // exponent 3 with a negative ratio: real cube root
        let v = restoring_value(1.0, -8.0, &Rational::new(3, 1)).unwrap();
        assert!((v + 2.0).abs() <= 1e-15);
        assert_eq!(restoring_value(3.0, f64::INFINITY, &one), None);
    }

    #[test]
    fn relative_differences() {
        assert_eq!(relative_difference(0.0, 0.0), 0.0);
        assert_eq!(relative_difference(1.0, 2.0), 0.5);
        assert_eq!(relative_difference(-1.0, 1.0), 2.0);
        assert!(relative_difference(f64::NAN, 1.0).is_nan());
    }

    #[test]
    fn scale_values() {
        // stress: Lf^-1 Tf^-2 Mf
        let s = scale_value(&Dim::ints(1, -1, -2), 0.25, 0.01, 1.0);
        assert!((s - 4e4).abs() <= 4e4 * 1e-15);
        // L^-1/2 with Lf = 0.25: 2
        let rf = Dim::new(
            Rational::new(0, 1),
            Rational::new(-1, 2),
            Rational::new(0, 1),
        );
        assert!((scale_value(&rf, 0.25, 1.0, 1.0) - 2.0).abs() <= 1e-15);
        assert_eq!(scale_value(&Dim::NONE, 0.25, 0.01, 7.0), 1.0);
    }

    #[test]
    fn predict_eq18() {
        let y = predict(&[2.0, 4.0, 6.0], 10.0).unwrap();
        assert_eq!(y, vec![10.0, 20.0, 30.0]);
        assert_eq!(predict(&[], 1.0), Err(ScaleError::NoResponses));
        assert_eq!(
            predict(&[0.0, 1.0], 1.0),
            Err(ScaleError::BadReference { value: 0.0 })
        );
        assert!(predict(&[f64::NAN, 1.0], 1.0).is_err());
    }
}
