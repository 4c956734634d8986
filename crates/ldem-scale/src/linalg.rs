//! Exact rational arithmetic that cannot panic, and Gaussian elimination over the rationals.
//!
//! `num_rational::Ratio<i64>` panics (or wraps) on overflow in its operator impls, and its
//! gcd panics on `i64::MIN`. Every operation here goes through the `Checked*` traits and
//! rejects `i64::MIN` numerators and denominators, so overflow becomes
//! [`ScaleError::Overflow`] instead of a panic.

use num_traits::{CheckedAdd, CheckedDiv, CheckedMul, CheckedSub, One, Zero};

use crate::{Rational, ScaleError};

/// A dense matrix stored by rows. All rows have the same length (callers build them so).
pub(crate) type Matrix = Vec<Vec<Rational>>;

fn overflow(context: &str) -> ScaleError {
    ScaleError::Overflow {
        context: context.to_string(),
    }
}

/// Rejects values whose numerator or denominator is `i64::MIN` (their gcd and negation
/// overflow inside `num_rational`).
fn guard(r: Rational, context: &str) -> Result<Rational, ScaleError> {
    if *r.numer() == i64::MIN || *r.denom() == i64::MIN {
        Err(overflow(context))
    } else {
        Ok(r)
    }
}

/// Brings a user-supplied rational (possibly built with `new_raw`) to lowest terms with a
/// positive denominator, or reports why it cannot be used.
pub(crate) fn normalize(r: &Rational, what: &str) -> Result<Rational, ScaleError> {
    let (n, d) = (*r.numer(), *r.denom());
    if d == 0 {
        return Err(ScaleError::ZeroDenominator {
            what: what.to_string(),
        });
    }
    if n == i64::MIN || d == i64::MIN {
        return Err(overflow(what));
    }
    // Safe: d != 0 and neither value is i64::MIN, so gcd and negation cannot overflow.
    Ok(Rational::new(n, d))
}

pub(crate) fn add(a: &Rational, b: &Rational, ctx: &str) -> Result<Rational, ScaleError> {
    guard(a.checked_add(b).ok_or_else(|| overflow(ctx))?, ctx)
}

pub(crate) fn sub(a: &Rational, b: &Rational, ctx: &str) -> Result<Rational, ScaleError> {
    guard(a.checked_sub(b).ok_or_else(|| overflow(ctx))?, ctx)
}

pub(crate) fn mul(a: &Rational, b: &Rational, ctx: &str) -> Result<Rational, ScaleError> {
    guard(a.checked_mul(b).ok_or_else(|| overflow(ctx))?, ctx)
}

/// Division; the callers never divide by zero (pivots are nonzero), but a zero divisor is
/// reported as an overflow rather than a panic.
pub(crate) fn div(a: &Rational, b: &Rational, ctx: &str) -> Result<Rational, ScaleError> {
    guard(a.checked_div(b).ok_or_else(|| overflow(ctx))?, ctx)
}

pub(crate) fn neg(a: &Rational, ctx: &str) -> Result<Rational, ScaleError> {
    sub(&Rational::zero(), a, ctx)
}

/// Number of columns of a matrix whose rows all have the same length.
fn ncols(m: &Matrix) -> usize {
    m.first().map_or(0, Vec::len)
}

/// Reduced row echelon form. Returns the reduced matrix and the pivot column of each
/// nonzero row, in order.
pub(crate) fn rref(m: &Matrix) -> Result<(Matrix, Vec<usize>), ScaleError> {
    const CTX: &str = "Gaussian elimination";
    let mut a = m.clone();
    let rows = a.len();
    let cols = ncols(&a);
    let mut pivots = Vec::new();
    let mut r = 0;
    for c in 0..cols {
        if r == rows {
            break;
        }
        let Some(p) = (r..rows).find(|&i| !a[i][c].is_zero()) else {
            continue;
        };
        a.swap(r, p);
        let pivot = a[r][c];
        if !pivot.is_one() {
            for x in a[r].iter_mut() {
                *x = div(x, &pivot, CTX)?;
            }
        }
        let pivot_row = a[r].clone();
        for (i, row) in a.iter_mut().enumerate() {
            if i == r || row[c].is_zero() {
                continue;
            }
            let factor = row[c];
            for (x, p) in row.iter_mut().zip(&pivot_row) {
                let t = mul(&factor, p, CTX)?;
                *x = sub(x, &t, CTX)?;
            }
        }
        pivots.push(c);
        r += 1;
    }
    Ok((a, pivots))
}

/// Rank of a matrix.
pub(crate) fn rank(m: &Matrix) -> Result<usize, ScaleError> {
    Ok(rref(m)?.1.len())
}

/// Solves `a x = b` exactly. `Ok(None)` when the system is inconsistent; free unknowns are 0.
pub(crate) fn solve(a: &Matrix, b: &[Rational]) -> Result<Option<Vec<Rational>>, ScaleError> {
    let n = ncols(a);
    let aug: Matrix = a
        .iter()
        .zip(b)
        .map(|(row, &bi)| {
            let mut r = row.clone();
            r.push(bi);
            r
        })
        .collect();
    let (red, pivots) = rref(&aug)?;
    if pivots.last() == Some(&n) {
        return Ok(None);
    }
    let mut x = vec![Rational::zero(); n];
    for (row, &c) in pivots.iter().enumerate() {
        x[c] = red[row][n];
    }
    Ok(Some(x))
}

/// A basis of the null space of `m` (one vector per free column).
pub(crate) fn nullspace(m: &Matrix) -> Result<Vec<Vec<Rational>>, ScaleError> {
    const CTX: &str = "null space";
    let n = ncols(m);
    let (red, pivots) = rref(m)?;
    let mut basis = Vec::new();
    for f in (0..n).filter(|c| !pivots.contains(c)) {
        let mut v = vec![Rational::zero(); n];
        v[f] = Rational::one();
        for (row, &c) in pivots.iter().enumerate() {
            v[c] = neg(&red[row][f], CTX)?;
        }
        basis.push(v);
    }
    Ok(basis)
}

/// Transpose of a matrix.
pub(crate) fn transpose(m: &Matrix) -> Matrix {
    let cols = ncols(m);
    (0..cols)
        .map(|j| m.iter().map(|row| row[j]).collect())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(n: i64, d: i64) -> Rational {
        Rational::new(n, d)
    }

    fn ints(rows: &[&[i64]]) -> Matrix {
        rows.iter()
            .map(|row| row.iter().map(|&v| r(v, 1)).collect())
            .collect()
    }

    #[test]
    fn rank_of_known_matrices() {
        assert_eq!(rank(&ints(&[&[1, 2], &[2, 4]])).unwrap(), 1);
        assert_eq!(rank(&ints(&[&[1, 2], &[3, 4]])).unwrap(), 2);
        assert_eq!(rank(&ints(&[&[0, 0], &[0, 0]])).unwrap(), 0);
        assert_eq!(rank(&Matrix::new()).unwrap(), 0);
    }

    #[test]
    fn solve_exact_with_halves() {
        // x/2 + y = 1, x - y = 1/2  ->  x = 1, y = 1/2
        let a = vec![vec![r(1, 2), r(1, 1)], vec![r(1, 1), r(-1, 1)]];
        let x = solve(&a, &[r(1, 1), r(1, 2)]).unwrap().unwrap();
        assert_eq!(x, vec![r(1, 1), r(1, 2)]);
        // inconsistent: x = 1 and x = 2
        let a = ints(&[&[1], &[1]]);
        assert_eq!(solve(&a, &[r(1, 1), r(2, 1)]).unwrap(), None);
    }

    #[test]
    fn nullspace_vectors_are_in_the_kernel() {
        let m = ints(&[&[1, 1, 1, 0], &[-1, -3, 0, 1]]);
        let ns = nullspace(&m).unwrap();
        assert_eq!(ns.len(), 2);
        for v in &ns {
            for row in &m {
                let s = row
                    .iter()
                    .zip(v)
                    .fold(Rational::zero(), |acc, (a, b)| acc + a * b);
                assert!(s.is_zero());
            }
        }
    }

    #[test]
    fn overflow_is_an_error_not_a_panic() {
        let big = r(i64::MAX, 1);
        assert!(matches!(
            add(&big, &big, "t"),
            Err(ScaleError::Overflow { .. })
        ));
        assert!(matches!(
            mul(&big, &r(2, 1), "t"),
            Err(ScaleError::Overflow { .. })
        ));
        // i64::MIN itself is refused (its gcd and negation overflow inside num-rational).
        assert!(matches!(
            normalize(&Rational::new_raw(i64::MIN, 1), "t"),
            Err(ScaleError::Overflow { .. })
        ));
        assert!(matches!(
            normalize(&Rational::new_raw(1, 0), "t"),
            Err(ScaleError::ZeroDenominator { .. })
        ));
        assert_eq!(normalize(&Rational::new_raw(2, -4), "t").unwrap(), r(-1, 2));
        // A product landing exactly on i64::MIN is refused too.
        assert!(matches!(
            mul(&r(i64::MIN / 2, 1), &r(2, 1), "t"),
            Err(ScaleError::Overflow { .. })
        ));
    }

    #[test]
    fn elimination_with_huge_coprime_denominators_errors() {
        let p = 1_000_000_007;
        let q = 998_244_353;
        let m = vec![
            vec![r(1, p), r(1, q), r(1, 3)],
            vec![r(1, q), r(1, p), r(1, 5)],
            vec![r(1, 7), r(1, 11), r(1, p)],
        ];
        // The exact elimination needs denominators beyond i64: an error, not a panic.
        assert!(matches!(rank(&m), Err(ScaleError::Overflow { .. })));
    }
}
