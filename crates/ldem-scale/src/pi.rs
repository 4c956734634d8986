//! The Buckingham-pi solver: dimensionless groups of a list of variables, solved exactly
//! over the rationals.

use std::fmt;

use num_traits::{One, Zero};

use crate::dim::{Dim, Variable, fmt_power};
use crate::linalg::{self, Matrix, add, neg, normalize};
use crate::{Rational, ScaleError};

/// A product of powers of variables, `prod(x_i^e_i)`.
///
/// Groups returned by [`pi_groups`] have a *subject*: the one non-eliminated variable, with
/// exponent 1; the other nonzero exponents belong to eliminated variables.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    names: Vec<String>,
    dims: Vec<Dim>,
    exponents: Vec<Rational>,
    subject: Option<usize>,
}

impl Group {
    /// A group over `vars` from `(name, exponent)` pairs; names not listed get exponent 0.
    /// Used to write the paper's named groups (e.g. `gamma = Rf^2 E^1/2 rho^-1/2 epsdot_a^-1`).
    pub fn from_exponents(
        vars: &[Variable],
        pairs: &[(&str, Rational)],
    ) -> Result<Group, ScaleError> {
        check_names(vars)?;
        let mut exponents = vec![Rational::zero(); vars.len()];
        for (name, e) in pairs {
            let i = index_of(vars, name)?;
            let e = normalize(e, &format!("the exponent of {name}"))?;
            exponents[i] = add(&exponents[i], &e, "a group's exponents")?;
        }
        Ok(Group {
            names: vars.iter().map(|v| v.name.clone()).collect(),
            dims: vars.iter().map(|v| v.dim).collect(),
            exponents,
            subject: None,
        })
    }

    /// Names of all variables the group is written over (input order).
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Exponent of every variable, aligned with [`Group::names`].
    pub fn exponents(&self) -> &[Rational] {
        &self.exponents
    }

    /// Exponent of one variable (`None` if the name is not among the variables).
    pub fn exponent(&self, name: &str) -> Option<Rational> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.exponents[i])
    }

    /// The non-eliminated variable the group was built for, if any.
    pub fn subject(&self) -> Option<&str> {
        self.subject.map(|i| self.names[i].as_str())
    }

    /// The variables with a nonzero exponent, in input order.
    pub fn factors(&self) -> impl Iterator<Item = (&str, Rational)> {
        self.names
            .iter()
            .zip(&self.exponents)
            .filter(|(_, e)| !e.is_zero())
            .map(|(n, e)| (n.as_str(), *e))
    }

    /// The group's dimension, `prod(dim_i^e_i)`; [`Dim::NONE`] for a true pi group.
    pub fn dimension(&self) -> Result<Dim, ScaleError> {
        let mut d = Dim::NONE;
        for (dim, e) in self.dims.iter().zip(&self.exponents) {
            if !e.is_zero() {
                d = d.checked_mul(&dim.checked_pow(*e)?)?;
            }
        }
        Ok(d)
    }

    /// `true` when the group is a pure number (`false` also if its dimension overflows).
    pub fn is_dimensionless(&self) -> bool {
        self.dimension().is_ok_and(|d| d.is_dimensionless())
    }

    /// The group's value with the variables' values taken by name from `vars`.
    /// NaN when a variable is missing or a fractional power of a negative value is asked
    /// for; use [`Group::try_value`] to learn which.
    pub fn value(&self, vars: &[Variable]) -> f64 {
        self.try_value(vars).unwrap_or(f64::NAN)
    }

    /// As [`Group::value`], but a missing variable is an error. Integral exponents use
    /// `powi` (exact for small powers), fractional ones `powf`.
    pub fn try_value(&self, vars: &[Variable]) -> Result<f64, ScaleError> {
        let mut v = 1.0;
        for (name, e) in self.factors() {
            let x = vars
                .iter()
                .find(|var| var.name == name)
                .ok_or_else(|| unknown(name, vars))?
                .value;
            v *= power(x, &e);
        }
        Ok(v)
    }
}

/// `x^e` in f64: `powi` for integral exponents that fit in i32, `powf` otherwise.
pub(crate) fn power(x: f64, e: &Rational) -> f64 {
    let (n, d) = (*e.numer(), *e.denom());
    if d == 1
        && let Ok(n) = i32::try_from(n)
    {
        return x.powi(n);
    }
    x.powf(n as f64 / d as f64)
}

impl fmt::Display for Group {
    /// The subject (or else the first variable with a positive exponent) first, then the
    /// others in input order: `Gf E^-1 d_a^-1`, `Rf d_a^1/2`, `rho E^-1 d_a^2 epsdot_a^2`.
    /// A group with no nonzero exponent prints as `1`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let lead = self.subject.or_else(|| {
            self.exponents
                .iter()
                .position(|e| *e.numer() > 0 && *e.denom() > 0)
        });
        let mut order: Vec<usize> = lead.into_iter().collect();
        order.extend((0..self.names.len()).filter(|&i| Some(i) != lead));
        let parts: Vec<String> = order
            .iter()
            .filter_map(|&i| fmt_power(&self.names[i], &self.exponents[i]))
            .collect();
        if parts.is_empty() {
            f.write_str("1")
        } else {
            f.write_str(&parts.join(" "))
        }
    }
}

/// The groups of [`pi_groups_auto`] together with the eliminated set it chose.
#[derive(Debug, Clone, PartialEq)]
pub struct AutoGroups {
    /// The variables chosen as repeating (eliminated) variables, in input order.
    pub eliminated: Vec<String>,
    /// One group per non-eliminated variable.
    pub groups: Vec<Group>,
}

/// `"a"`, `"a and b"`, `"a, b and c"`.
pub(crate) fn join_and(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => (*one).to_string(),
        [init @ .., last] => format!("{} and {last}", init.join(", ")),
    }
}

fn available(vars: &[Variable]) -> String {
    vars.iter()
        .map(|v| v.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn unknown(name: &str, vars: &[Variable]) -> ScaleError {
    ScaleError::UnknownVariable {
        name: name.to_string(),
        available: available(vars),
    }
}

fn index_of(vars: &[Variable], name: &str) -> Result<usize, ScaleError> {
    vars.iter()
        .position(|v| v.name == name)
        .ok_or_else(|| unknown(name, vars))
}

/// Every name nonempty and unique.
pub(crate) fn check_names(vars: &[Variable]) -> Result<(), ScaleError> {
    for (i, v) in vars.iter().enumerate() {
        if v.name.is_empty() {
            return Err(ScaleError::EmptyName { index: i });
        }
        if vars[..i].iter().any(|w| w.name == v.name) {
            return Err(ScaleError::DuplicateVariable {
                name: v.name.clone(),
            });
        }
    }
    Ok(())
}

/// The dimension matrix: 3 rows (M, L, T), one column per variable, exponents normalized.
fn dimension_matrix(vars: &[Variable]) -> Result<Matrix, ScaleError> {
    let mut cols = Vec::with_capacity(vars.len());
    for v in vars {
        let d = v.dim.normalized().map_err(|e| match e {
            ScaleError::ZeroDenominator { .. } => ScaleError::ZeroDenominator {
                what: format!("the dimension of {}", v.name),
            },
            other => other,
        })?;
        cols.push(d.exponents().to_vec());
    }
    Ok(if cols.is_empty() {
        vec![Vec::new(); 3]
    } else {
        linalg::transpose(&cols)
    })
}

fn columns(m: &Matrix, idx: &[usize]) -> Matrix {
    m.iter()
        .map(|row| idx.iter().map(|&j| row[j]).collect())
        .collect()
}

/// Rank of the dimension matrix of `vars`: the number of independent dimensions they
/// involve, hence the number of variables to eliminate.
pub fn dimension_rank(vars: &[Variable]) -> Result<usize, ScaleError> {
    linalg::rank(&dimension_matrix(vars)?)
}

/// Buckingham-pi groups of `vars` with the repeating variables `eliminate`.
///
/// The eliminated variables must be dimensionally independent and span the dimensions of
/// all variables; then each other variable `X` gets exactly one group
/// `X * prod(eliminated^k)` with rational `k` solved exactly, in input order. A
/// dimensionless variable (`nu`, `CV`) is its own group. Their number is
/// `vars.len() - dimension_rank(vars)`.
pub fn pi_groups(vars: &[Variable], eliminate: &[&str]) -> Result<Vec<Group>, ScaleError> {
    check_names(vars)?;
    let dm = dimension_matrix(vars)?;
    let mut elim = Vec::with_capacity(eliminate.len());
    for name in eliminate {
        let i = index_of(vars, name)?;
        if elim.contains(&i) {
            return Err(ScaleError::DuplicateEliminated {
                name: (*name).to_string(),
            });
        }
        elim.push(i);
    }
    let elim_names: Vec<&str> = elim.iter().map(|&i| vars[i].name.as_str()).collect();

    // 1. independent
    let sub = columns(&dm, &elim);
    let sub_rank = linalg::rank(&sub)?;
    if sub_rank < elim.len() {
        if let Some(&i) = elim.iter().find(|&&i| vars[i].dim.is_dimensionless()) {
            return Err(ScaleError::DimensionlessEliminated {
                name: vars[i].name.clone(),
            });
        }
        let relation = linalg::nullspace(&sub)?
            .into_iter()
            .next()
            .map(|mut k| {
                // Write the relation with its first nonzero exponent positive.
                if k.iter()
                    .find(|e| !e.is_zero())
                    .is_some_and(|e| *e.numer() < 0)
                {
                    k = k
                        .iter()
                        .map(|e| neg(e, "a relation"))
                        .collect::<Result<_, _>>()?;
                }
                let evars: Vec<Variable> = elim.iter().map(|&i| vars[i].clone()).collect();
                Ok::<_, ScaleError>(
                    Group {
                        names: elim_names.iter().map(|s| s.to_string()).collect(),
                        dims: evars.iter().map(|v| v.dim).collect(),
                        exponents: k,
                        subject: None,
                    }
                    .to_string(),
                )
            })
            .transpose()?
            .unwrap_or_default();
        return Err(ScaleError::DependentEliminated {
            names: join_and(&elim_names),
            relation,
        });
    }

    // 2. spanning
    let full_rank = linalg::rank(&dm)?;
    if sub_rank < full_rank {
        return Err(not_spanning(vars, &dm, &sub, &elim_names, full_rank)?);
    }

    // 3. one group per non-eliminated variable
    let mut groups = Vec::with_capacity(vars.len() - elim.len());
    for j in (0..vars.len()).filter(|j| !elim.contains(j)) {
        let rhs: Vec<Rational> = dm
            .iter()
            .map(|row| neg(&row[j], "the right-hand side"))
            .collect::<Result<_, _>>()?;
        let k = linalg::solve(&sub, &rhs)?
            .ok_or_else(|| not_spanning_for(vars, j, &elim_names, full_rank))?;
        let mut exponents = vec![Rational::zero(); vars.len()];
        exponents[j] = Rational::one();
        for (&i, ki) in elim.iter().zip(k) {
            exponents[i] = ki;
        }
        groups.push(Group {
            names: vars.iter().map(|v| v.name.clone()).collect(),
            dims: vars.iter().map(|v| v.dim).collect(),
            exponents,
            subject: Some(j),
        });
    }
    Ok(groups)
}

fn not_spanning_for(vars: &[Variable], j: usize, elim: &[&str], needed: usize) -> ScaleError {
    ScaleError::NotSpanning {
        names: elim.join(", "),
        missing: format!("the dimension of {}", vars[j].name),
        variable: vars[j].name.clone(),
        dim: vars[j].dim.to_string(),
        needed,
    }
}

/// Builds the "does not span" error: which base dimensions (M, L, T) the variables use but
/// the eliminated set cannot reach, and one variable that cannot be made dimensionless.
fn not_spanning(
    vars: &[Variable],
    dm: &Matrix,
    sub: &Matrix,
    elim: &[&str],
    needed: usize,
) -> Result<ScaleError, ScaleError> {
    let mut missing = Vec::new();
    for (k, base) in ["M", "L", "T"].iter().enumerate() {
        let e: Vec<Rational> = (0..3)
            .map(|i| {
                if i == k {
                    Rational::one()
                } else {
                    Rational::zero()
                }
            })
            .collect();
        if linalg::solve(dm, &e)?.is_some() && linalg::solve(sub, &e)?.is_none() {
            missing.push(*base);
        }
    }
    let mut culprit = None;
    for j in 0..vars.len() {
        let col: Vec<Rational> = dm.iter().map(|row| row[j]).collect();
        if linalg::solve(sub, &col)?.is_none() {
            culprit = Some(j);
            break;
        }
    }
    let j = culprit.unwrap_or(0);
    let mut err = not_spanning_for(vars, j, elim, needed);
    if !missing.is_empty()
        && let ScaleError::NotSpanning { missing: m, .. } = &mut err
    {
        // More unreachable base dimensions than missing rank: a combination is reachable.
        let deficit = needed - linalg::rank(sub)?;
        *m = if missing.len() > deficit {
            format!("{} separately", join_and(&missing))
        } else {
            join_and(&missing)
        };
    }
    Ok(err)
}

/// Chooses the eliminated set automatically: the first columns (in input order) that are
/// dimensionally independent of the ones before, then calls [`pi_groups`].
pub fn pi_groups_auto(vars: &[Variable]) -> Result<AutoGroups, ScaleError> {
    check_names(vars)?;
    let dm = dimension_matrix(vars)?;
    let mut chosen: Vec<usize> = Vec::new();
    for j in 0..vars.len() {
        let mut trial = chosen.clone();
        trial.push(j);
        if linalg::rank(&columns(&dm, &trial))? == trial.len() {
            chosen = trial;
        }
    }
    let eliminated: Vec<String> = chosen.iter().map(|&i| vars[i].name.clone()).collect();
    let names: Vec<&str> = eliminated.iter().map(String::as_str).collect();
    let groups = pi_groups(vars, &names)?;
    Ok(AutoGroups { eliminated, groups })
}

/// The exponent matrices of two lists of groups over the union of their variable names
/// (in order of first appearance).
fn exponent_matrices(a: &[Group], b: &[Group]) -> (Matrix, Matrix) {
    let mut names: Vec<&str> = Vec::new();
    for g in a.iter().chain(b) {
        for n in &g.names {
            if !names.contains(&n.as_str()) {
                names.push(n);
            }
        }
    }
    let rows = |gs: &[Group]| -> Matrix {
        gs.iter()
            .map(|g| {
                names
                    .iter()
                    .map(|n| g.exponent(n).unwrap_or_else(Rational::zero))
                    .collect()
            })
            .collect()
    };
    (rows(a), rows(b))
}

/// Rank of the exponent matrix of `groups` (one row per group); equal to `groups.len()`
/// when the groups are independent.
pub fn exponent_rank(groups: &[Group]) -> Result<usize, ScaleError> {
    linalg::rank(&exponent_matrices(groups, &[]).0)
}

/// `true` when two sets of groups span the same space of dimensionless products: the rank
/// of the stacked exponent matrix equals the rank of each. (Any two valid eliminated sets
/// of the same variables give such sets.)
pub fn same_span(a: &[Group], b: &[Group]) -> Result<bool, ScaleError> {
    let (ma, mb) = exponent_matrices(a, b);
    let ra = linalg::rank(&ma)?;
    let rb = linalg::rank(&mb)?;
    let mut stacked = ma;
    stacked.extend(mb);
    let rab = linalg::rank(&stacked)?;
    Ok(rab == ra && rab == rb)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(n: i64, d: i64) -> Rational {
        Rational::new(n, d)
    }

    fn half(n: i64) -> Rational {
        r(n, 2)
    }

    /// The paper's nine variables of eq. 10, in its order.
    fn paper_vars() -> Vec<Variable> {
        vec![
            Variable::new("E", Dim::ints(1, -1, -2), 2e11),
            Variable::new("rho", Dim::ints(1, -3, 0), 1e3),
            Variable::new("Gf", Dim::ints(1, 0, -2), 1e2),
            Variable::new("Rf", Dim::new(r(0, 1), half(-1), r(0, 1)), 5.0),
            Variable::new("Df", Dim::ints(0, 0, -1), 10.0),
            Variable::new("d", Dim::LENGTH, 3.0),
            Variable::new("d_a", Dim::LENGTH, 2.0),
            Variable::new("epsdot", Dim::ints(0, 0, -1), 10.0),
            Variable::new("epsdot_a", Dim::ints(0, 0, -1), 1.0),
        ]
    }

    #[test]
    fn every_group_is_dimensionless_and_counted_by_rank() {
        let vars = paper_vars();
        let rank = dimension_rank(&vars).unwrap();
        assert_eq!(rank, 3);
        let groups = pi_groups(&vars, &["E", "d_a", "epsdot_a"]).unwrap();
        assert_eq!(groups.len(), vars.len() - rank);
        for g in &groups {
            assert!(g.is_dimensionless(), "{g} is not dimensionless");
            assert_eq!(g.dimension().unwrap(), Dim::NONE);
        }
        assert_eq!(exponent_rank(&groups).unwrap(), groups.len());
    }

    #[test]
    fn display_of_groups() {
        let groups = pi_groups(&paper_vars(), &["E", "d_a", "epsdot_a"]).unwrap();
        let shown: Vec<String> = groups.iter().map(|g| g.to_string()).collect();
        assert_eq!(
            shown,
            [
                "rho E^-1 d_a^2 epsdot_a^2",
                "Gf E^-1 d_a^-1",
                "Rf d_a^1/2",
                "Df epsdot_a^-1",
                "d d_a^-1",
                "epsdot epsdot_a^-1",
            ]
        );
        let vars = paper_vars();
        let gamma = Group::from_exponents(
            &vars,
            &[
                ("E", half(1)),
                ("rho", half(-1)),
                ("Rf", r(2, 1)),
                ("epsdot_a", r(-1, 1)),
            ],
        )
        .unwrap();
        assert_eq!(gamma.to_string(), "E^1/2 rho^-1/2 Rf^2 epsdot_a^-1");
        let inv = Group::from_exponents(&vars, &[("E", r(-1, 1)), ("Gf", r(1, 1))]).unwrap();
        assert_eq!(inv.to_string(), "Gf E^-1");
        let one = Group::from_exponents(&vars, &[]).unwrap();
        assert_eq!(one.to_string(), "1");
    }

    #[test]
    fn another_eliminated_set_spans_the_same_space() {
        let vars = paper_vars();
        let a = pi_groups(&vars, &["E", "d_a", "epsdot_a"]).unwrap();
        let b = pi_groups(&vars, &["rho", "d", "Df"]).unwrap();
        assert_ne!(a, b);
        assert!(same_span(&a, &b).unwrap());
        let auto = pi_groups_auto(&vars).unwrap();
        assert_eq!(auto.eliminated, ["E", "rho", "Gf"]);
        assert!(same_span(&a, &auto.groups).unwrap());
        // A strictly smaller set does not span the same space.
        assert!(!same_span(&a, &b[..5]).unwrap());
        // Nor does a set with one group replaced by a non-member product.
        let mut c = a.clone();
        c[0] = Group::from_exponents(&vars, &[("rho", r(1, 1))]).unwrap();
        assert!(!same_span(&a, &c).unwrap());
    }

    #[test]
    fn dimensionless_inputs_are_their_own_group() {
        let mut vars = paper_vars();
        vars.push(Variable::new("nu", Dim::NONE, 0.25));
        vars.push(Variable::new("CV", Dim::NONE, 0.3));
        let groups = pi_groups(&vars, &["E", "d_a", "epsdot_a"]).unwrap();
        assert_eq!(groups.len(), 8);
        assert_eq!(groups[6].to_string(), "nu");
        assert_eq!(groups[7].to_string(), "CV");
        assert_eq!(groups[7].value(&vars), 0.3); // exact: a single power 1
        assert!(matches!(
            pi_groups(&vars, &["nu", "d_a", "epsdot_a"]),
            Err(ScaleError::DimensionlessEliminated { name }) if name == "nu"
        ));
        // Only dimensionless variables: rank 0, nothing to eliminate.
        let only = vec![Variable::new("nu", Dim::NONE, 0.2)];
        assert_eq!(dimension_rank(&only).unwrap(), 0);
        assert_eq!(pi_groups(&only, &[]).unwrap().len(), 1);
        assert!(pi_groups(&[], &[]).unwrap().is_empty());
    }

    #[test]
    fn dependent_eliminated_set_is_an_error() {
        let err = pi_groups(&paper_vars(), &["E", "Gf", "d_a"]).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.starts_with(
                "E, Gf and d_a cannot be eliminated together: their dimensions are dependent"
            ),
            "{msg}"
        );
        assert!(msg.contains("(E Gf^-1 d_a is dimensionless)"), "{msg}");
        let err = pi_groups(&paper_vars(), &["d", "d_a", "E"]).unwrap_err();
        assert!(
            matches!(&err, ScaleError::DependentEliminated { names, .. } if names == "d, d_a and E"),
            "{err}"
        );
    }

    #[test]
    fn non_spanning_set_is_an_error() {
        let err = pi_groups(&paper_vars(), &["rho", "d_a"]).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("does not span T"), "{msg}");
        assert!(msg.contains("E [M L^-1 T^-2]"), "{msg}");
        assert!(msg.contains("eliminate 3"), "{msg}");
        let err = pi_groups(&paper_vars(), &[]).unwrap_err();
        assert!(
            err.to_string().contains("does not span M, L and T"),
            "{err}"
        );
    }

    #[test]
    fn name_errors() {
        let vars = paper_vars();
        assert!(matches!(
            pi_groups(&vars, &["E", "dd", "epsdot_a"]),
            Err(ScaleError::UnknownVariable { name, .. }) if name == "dd"
        ));
        assert!(matches!(
            pi_groups(&vars, &["E", "E", "epsdot_a"]),
            Err(ScaleError::DuplicateEliminated { name }) if name == "E"
        ));
        let mut dup = vars.clone();
        dup.push(Variable::new("rho", Dim::NONE, 1.0));
        assert!(matches!(
            pi_groups(&dup, &["E", "d_a", "epsdot_a"]),
            Err(ScaleError::DuplicateVariable { name }) if name == "rho"
        ));
        let mut empty = vars;
        empty[2].name.clear();
        assert!(matches!(
            pi_groups_auto(&empty),
            Err(ScaleError::EmptyName { index: 2 })
        ));
    }

    #[test]
    fn group_values() {
        let vars = paper_vars();
        let groups = pi_groups(&vars, &["E", "d_a", "epsdot_a"]).unwrap();
        // rho d_a^2 epsdot_a^2 / E = 1e3 * 4 * 1 / 2e11 = 2e-8
        assert!((groups[0].value(&vars) - 2e-8).abs() <= 1e-22);
        // Rf d_a^1/2 = 5 sqrt(2)
        assert!((groups[2].value(&vars) - 5.0 * 2f64.sqrt()).abs() <= 1e-14);
        // A variable missing from the values gives NaN / an error naming it.
        assert!(groups[0].value(&vars[1..]).is_nan());
        assert!(matches!(
            groups[0].try_value(&vars[1..]),
            Err(ScaleError::UnknownVariable { name, .. }) if name == "E"
        ));
    }

    #[test]
    fn huge_exponents_give_overflow_errors() {
        let vars = vec![
            Variable::new("a", Dim::ints(i64::MAX, 1, 0), 1.0),
            Variable::new("b", Dim::ints(1, i64::MAX, 0), 1.0),
            Variable::new("c", Dim::ints(i64::MAX - 1, i64::MAX - 2, 0), 1.0),
        ];
        assert!(matches!(
            pi_groups_auto(&vars),
            Err(ScaleError::Overflow { .. })
        ));
        let bad = vec![Variable::new(
            "x",
            Dim::new(Rational::new_raw(1, 0), r(0, 1), r(0, 1)),
            1.0,
        )];
        assert!(matches!(
            dimension_rank(&bad),
            Err(ScaleError::ZeroDenominator { what }) if what == "the dimension of x"
        ));
    }
}
