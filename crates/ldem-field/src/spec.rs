//! What field to sample ([`FieldSpec`]) and the checks of its inputs (spec, box, points).

use crate::error::FieldError;
use crate::weibull::{MAX_CV, MIN_CV};

/// Largest grid (poles or spectral nodes) a generator builds: `2^26` cells.
pub const MAX_GRID_CELLS: u64 = 1 << 26;

/// The sampling box: `(min corner, max corner)`; `min[a] <= max[a]` (a flat box, with
/// `min[a] == max[a]`, is allowed).
pub type Bounds = ([f64; 3], [f64; 3]);

/// How the spatial correlation is produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Generator {
    /// Independent Weibull values on a grid of poles spaced at the correlation length, each
    /// point trilinearly interpolated between the 8 poles around it (the LDEM codes of the
    /// field; `docs/model.md` §6). [`FieldSpec::correlation`] is not used.
    #[default]
    Poles,
    /// Stationary Gaussian field with the correlation function [`FieldSpec::correlation`]
    /// (circulant embedding and FFT), mapped point by point to the Weibull marginal.
    Spectral,
}

/// Correlation function `rho` of the spectral generator's Gaussian field, in the scaled lag
/// `s = sqrt(sum_a (r_a / lc_a)^2)` (anisotropic scaling by the per-axis lengths).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Correlation {
    /// `rho = exp(-s)`.
    #[default]
    Exponential,
    /// `rho = exp(-s^2)`.
    Gaussian,
}

impl Correlation {
    /// `rho(s)` for the scaled lag `s >= 0`.
    pub fn rho(self, s: f64) -> f64 {
        match self {
            Correlation::Exponential => libm::exp(-s),
            Correlation::Gaussian => libm::exp(-s * s),
        }
    }
}

/// A random field: Weibull marginal of given mean and CV, and its spatial correlation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldSpec {
    /// Mean of the field (finite, positive), in its own unit.
    pub mean: f64,
    /// Coefficient of variation: 0 (deterministic field: the mean everywhere, no random draw)
    /// or in [`MIN_CV`, `MAX_CV`].
    pub cv: f64,
    /// Correlation length along x, y, z (finite, positive; same unit as the points). An
    /// isotropic length is given as three equal values ([`FieldSpec::isotropic`]).
    pub correlation_length: [f64; 3],
    /// Generator of the correlation.
    pub generator: Generator,
    /// Correlation function (spectral generator only).
    pub correlation: Correlation,
}

impl FieldSpec {
    /// A field with the same correlation length along the three axes.
    pub fn isotropic(
        mean: f64,
        cv: f64,
        correlation_length: f64,
        generator: Generator,
        correlation: Correlation,
    ) -> Self {
        Self {
            mean,
            cv,
            correlation_length: [correlation_length; 3],
            generator,
            correlation,
        }
    }

    /// A deterministic field (`cv = 0`) equal to `mean` everywhere.
    pub fn deterministic(mean: f64) -> Self {
        Self::isotropic(mean, 0.0, 1.0, Generator::Poles, Correlation::Exponential)
    }

    /// Checks every parameter; the error names the first wrong one, its value and the
    /// admissible range. The correlation lengths are checked even when `cv = 0`.
    pub fn validate(&self) -> Result<(), FieldError> {
        if !(self.mean.is_finite() && self.mean > 0.0) {
            return Err(FieldError::invalid(
                "mean",
                self.mean,
                "a finite positive number (the marginal is a Weibull law, positive)".into(),
            ));
        }
        if !(self.cv == 0.0 || (MIN_CV..=MAX_CV).contains(&self.cv)) {
            return Err(FieldError::invalid(
                "cv",
                self.cv,
                format!(
                    "0 (deterministic field) or a coefficient of variation in \
                     [{MIN_CV:e}, {MAX_CV}]"
                ),
            ));
        }
        const NAMES: [&str; 3] = [
            "correlation_length[0]",
            "correlation_length[1]",
            "correlation_length[2]",
        ];
        for (name, &lc) in NAMES.iter().zip(&self.correlation_length) {
            if !(lc.is_finite() && lc > 0.0) {
                return Err(FieldError::invalid(
                    name,
                    lc,
                    "a finite positive length (same unit as the points)".into(),
                ));
            }
        }
        Ok(())
    }
}

/// Checks that `bounds` is a box with finite corners and `min <= max` per axis.
pub fn validate_bounds(bounds: &Bounds) -> Result<(), FieldError> {
    let (min, max) = bounds;
    for a in 0..3 {
        if !(min[a].is_finite() && max[a].is_finite() && min[a] <= max[a]) {
            return Err(FieldError::InvalidBounds {
                axis: a,
                min: min[a],
                max: max[a],
            });
        }
    }
    Ok(())
}

/// Checks that every point is finite and inside `bounds`, up to a tolerance of
/// `1e-9 * (extent_a + scale[a])` per axis (points within it are clamped by the generators).
pub(crate) fn validate_points(
    points: &[[f64; 3]],
    bounds: &Bounds,
    scale: &[f64; 3],
) -> Result<(), FieldError> {
    let (min, max) = bounds;
    let tol: [f64; 3] = core::array::from_fn(|a| 1e-9 * ((max[a] - min[a]) + scale[a]));
    for (index, p) in points.iter().enumerate() {
        if !p.iter().all(|x| x.is_finite()) {
            return Err(FieldError::NonFinitePoint { index, point: *p });
        }
        if (0..3).any(|a| p[a] < min[a] - tol[a] || p[a] > max[a] + tol[a]) {
            return Err(FieldError::PointOutsideBounds {
                index,
                point: *p,
                min: *min,
                max: *max,
            });
        }
    }
    Ok(())
}

/// Grid cell index and fractional position of coordinate `x` on a uniform 1D grid of `n >= 1`
/// nodes `origin + i h`: `(i, f)` with `0 <= i <= n - 2` (0 when `n == 1`), `f` in `[0, 1]`.
pub(crate) fn locate(x: f64, origin: f64, h: f64, n: usize) -> (usize, f64) {
    if n < 2 {
        return (0, 0.0);
    }
    let t = (x - origin) / h;
    let last = (n - 2) as f64;
    let i = libm::floor(t).clamp(0.0, last);
    let f = (t - i).clamp(0.0, 1.0);
    (i as usize, f)
}

/// Cells of a grid with `dims` nodes, checked against [`MAX_GRID_CELLS`]; `dims_f` are the
/// node counts as computed in floating point (possibly huge or infinite).
pub(crate) fn checked_dims(
    generator: &'static str,
    dims_f: [f64; 3],
    bytes_per_cell: u64,
) -> Result<[usize; 3], FieldError> {
    let sat = |x: f64| {
        if x.is_finite() && x < u64::MAX as f64 {
            x as u64
        } else {
            u64::MAX
        }
    };
    let dims = dims_f.map(sat);
    let cells = dims
        .iter()
        .try_fold(1u64, |acc, &d| acc.checked_mul(d))
        .unwrap_or(u64::MAX);
    if cells > MAX_GRID_CELLS {
        return Err(FieldError::GridTooLarge {
            generator,
            dims,
            cells,
            bytes: cells.saturating_mul(bytes_per_cell),
            limit: MAX_GRID_CELLS,
        });
    }
    // Every dim is <= 2^26 here, so it fits a usize.
    Ok(dims.map(|d| d as usize))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good() -> FieldSpec {
        FieldSpec::isotropic(100.0, 0.2, 0.05, Generator::Poles, Correlation::Exponential)
    }

    #[test]
    fn validate_accepts_good_and_deterministic() {
        assert_eq!(good().validate(), Ok(()));
        assert_eq!(FieldSpec::deterministic(3.0).validate(), Ok(()));
    }

    #[test]
    fn validate_names_the_wrong_parameter() {
        let cases: Vec<(FieldSpec, &str)> = vec![
            (FieldSpec { cv: -0.1, ..good() }, "`cv` = -0.1"),
            (
                FieldSpec {
                    cv: f64::NAN,
                    ..good()
                },
                "`cv` = NaN",
            ),
            (FieldSpec { cv: 4.0, ..good() }, "`cv` = 4"),
            (FieldSpec { cv: 1e-8, ..good() }, "`cv`"),
            (
                FieldSpec {
                    mean: 0.0,
                    ..good()
                },
                "`mean` = 0",
            ),
            (
                FieldSpec {
                    mean: f64::INFINITY,
                    ..good()
                },
                "`mean` = inf",
            ),
            (
                FieldSpec {
                    correlation_length: [1.0, 0.0, 1.0],
                    ..good()
                },
                "`correlation_length[1]` = 0",
            ),
            (
                FieldSpec {
                    correlation_length: [1.0, 1.0, -2.0],
                    ..good()
                },
                "`correlation_length[2]` = -2",
            ),
        ];
        for (spec, expected) in cases {
            let msg = spec.validate().unwrap_err().to_string();
            assert!(msg.contains(expected), "{msg:?} lacks {expected:?}");
            assert!(
                msg.contains("expected"),
                "{msg:?} gives no admissible range"
            );
        }
        let msg = FieldSpec { cv: 4.0, ..good() }
            .validate()
            .unwrap_err()
            .to_string();
        assert!(msg.contains("[1e-6, 3]"), "{msg}");
    }

    #[test]
    fn bounds_and_points_checks() {
        assert!(validate_bounds(&([0.0; 3], [1.0, 1.0, 0.0])).is_ok());
        assert!(matches!(
            validate_bounds(&([0.0; 3], [1.0, -1.0, 1.0])),
            Err(FieldError::InvalidBounds { axis: 1, .. })
        ));
        assert!(validate_bounds(&([f64::NAN, 0.0, 0.0], [1.0; 3])).is_err());
        let b = ([0.0; 3], [1.0; 3]);
        let s = [0.1; 3];
        assert!(validate_points(&[[1.0 + 1e-12, 0.5, 0.0]], &b, &s).is_ok());
        assert!(matches!(
            validate_points(&[[0.5; 3], [1.1, 0.5, 0.5]], &b, &s),
            Err(FieldError::PointOutsideBounds { index: 1, .. })
        ));
        assert!(matches!(
            validate_points(&[[0.5, f64::NAN, 0.5]], &b, &s),
            Err(FieldError::NonFinitePoint { index: 0, .. })
        ));
    }

    #[test]
    fn locate_clamps() {
        assert_eq!(locate(0.0, 0.0, 1.0, 1), (0, 0.0));
        assert_eq!(locate(2.5, 0.0, 1.0, 4), (2, 0.5));
        assert_eq!(locate(3.0, 0.0, 1.0, 4), (2, 1.0));
        assert_eq!(locate(-1e-12, 0.0, 1.0, 4), (0, 0.0));
    }

    #[test]
    fn grid_limit() {
        assert_eq!(checked_dims("poles", [4.0, 5.0, 6.0], 8), Ok([4, 5, 6]));
        let e = checked_dims("spectral", [1e4, 1e4, 1e4], 24).unwrap_err();
        assert!(matches!(
            e,
            FieldError::GridTooLarge {
                cells: 1_000_000_000_000,
                bytes: 24_000_000_000_000,
                ..
            }
        ));
        assert!(checked_dims("poles", [f64::INFINITY, 1.0, 1.0], 8).is_err());
    }
}
