//! The "poles" generator of the LDEM codes of the field (`docs/model.md` §6).
//!
//! Independent Weibull values are drawn on a grid of poles at `min[a] + i lc_a`,
//! `i = 0 .. n_a - 1`, with `n_a = ceil(extent_a / lc_a) + 1` (a flat axis has one pole),
//! so that the last pole reaches or passes `max[a]`. They are drawn in the order
//! `i` fastest, then `j`, then `k` (flat index `i + n_x (j + n_y k)`), one `u64` each.
//! A point takes the trilinear interpolation of the 8 poles of its cell.
//!
//! The interpolation keeps the mean but lowers the spread between poles: with weights
//! `w_c`, the variance is `sum w_c^2` times the pole variance; per axis
//! `f^2 + (1 - f)^2 >= 1/2`, so at a cell centre the CV is `CV / sqrt 8 = 0.354 CV`, and the
//! marginal there is no longer Weibull. This is the behaviour of the codes and is kept as is;
//! the [spectral generator](crate::spectral) has the exact marginal at every point.

use rand::Rng;

use crate::error::FieldError;
use crate::spec::{Bounds, FieldSpec, checked_dims, locate, validate_bounds, validate_points};
use crate::weibull::Weibull;

/// A sampled poles field.
#[derive(Debug, Clone, PartialEq)]
pub struct PolesField {
    bounds: Bounds,
    spacing: [f64; 3],
    dims: [usize; 3],
    values: Vec<f64>,
}

impl PolesField {
    /// Draws the pole values of `spec` over `bounds` from `rng` (nothing is drawn when
    /// `spec.cv == 0`: every pole is the mean).
    pub fn generate<R: Rng + ?Sized>(
        spec: &FieldSpec,
        bounds: &Bounds,
        rng: &mut R,
    ) -> Result<Self, FieldError> {
        spec.validate()?;
        validate_bounds(bounds)?;
        let (min, max) = bounds;
        let lc = spec.correlation_length;
        let dims_f: [f64; 3] = core::array::from_fn(|a| {
            // Relative slack 1e-9 so that a box of exactly m lengths gets m + 1 poles.
            let r = (max[a] - min[a]) / lc[a];
            libm::ceil(r - 1e-9 * r.max(1.0)).max(0.0) + 1.0
        });
        let dims = checked_dims("poles", dims_f, 8)?;
        let n = dims[0] * dims[1] * dims[2];
        let values = if spec.cv == 0.0 {
            vec![spec.mean; n]
        } else {
            let w = Weibull::from_mean_cv(spec.mean, spec.cv)?;
            (0..n).map(|_| w.draw(rng)).collect()
        };
        Ok(Self {
            bounds: *bounds,
            spacing: lc,
            dims,
            values,
        })
    }

    /// Number of poles along each axis.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Pole values, flat index `i + n_x (j + n_y k)`.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Position of pole `(i, j, k)`: `min + (i, j, k) * lc`; `None` outside the grid.
    pub fn pole_position(&self, idx: [usize; 3]) -> Option<[f64; 3]> {
        if (0..3).any(|a| idx[a] >= self.dims[a]) {
            return None;
        }
        Some(core::array::from_fn(|a| {
            self.bounds.0[a] + idx[a] as f64 * self.spacing[a]
        }))
    }

    /// Value of pole `(i, j, k)`; `None` outside the grid.
    pub fn pole_value(&self, idx: [usize; 3]) -> Option<f64> {
        self.pole_position(idx)?;
        Some(self.values[self.flat(idx)])
    }

    fn flat(&self, idx: [usize; 3]) -> usize {
        idx[0] + self.dims[0] * (idx[1] + self.dims[1] * idx[2])
    }

    /// Trilinear interpolation at `p` of the 8 poles around it. Points outside the pole grid
    /// are clamped onto it (use [`PolesField::sample`] for checked input).
    pub fn evaluate(&self, p: [f64; 3]) -> f64 {
        let loc: [(usize, f64); 3] =
            core::array::from_fn(|a| locate(p[a], self.bounds.0[a], self.spacing[a], self.dims[a]));
        let mut sum = 0.0;
        for corner in 0..8usize {
            let mut w = 1.0;
            let mut idx = [0usize; 3];
            for a in 0..3 {
                let (i, f) = loc[a];
                let up = (corner >> a) & 1 == 1;
                w *= if up { f } else { 1.0 - f };
                idx[a] = (i + usize::from(up)).min(self.dims[a] - 1);
            }
            if w != 0.0 {
                sum += w * self.values[self.flat(idx)];
            }
        }
        sum
    }

    /// Values at `points`, after checking they are finite and inside the box.
    pub fn sample(&self, points: &[[f64; 3]]) -> Result<Vec<f64>, FieldError> {
        validate_points(points, &self.bounds, &self.spacing)?;
        // In parallel: each value depends on its point alone, and the values come back in
        // the points' order (the same values on any number of threads).
        use rayon::prelude::*;
        Ok(points.par_iter().map(|&p| self.evaluate(p)).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{Correlation, Generator};
    use crate::streams::{Purpose, Streams};

    fn spec(cv: f64, lc: [f64; 3]) -> FieldSpec {
        FieldSpec {
            mean: 10.0,
            cv,
            correlation_length: lc,
            generator: Generator::Poles,
            correlation: Correlation::Exponential,
        }
    }

    #[test]
    fn grid_covers_the_box() {
        let mut rng = Streams::new(1).stream(Purpose::FractureEnergy);
        let b = ([0.0, -1.0, 2.0], [1.0, 1.3, 2.0]);
        let f = PolesField::generate(&spec(0.3, [0.25, 0.5, 1.0]), &b, &mut rng).unwrap();
        // x: 1/0.25 = 4 exactly -> 5 poles; y: 2.3/0.5 = 4.6 -> 6 poles; z flat -> 1 pole.
        assert_eq!(f.dims(), [5, 6, 1]);
        assert_eq!(f.values().len(), 30);
        assert!(f.pole_position([4, 5, 0]).unwrap()[1] >= 1.3);
        assert_eq!(f.pole_position([5, 0, 0]), None);
    }

    #[test]
    fn reproduces_pole_values_at_poles() {
        let mut rng = Streams::new(2).stream(Purpose::YoungModulus);
        let b = ([0.0; 3], [1.0, 0.8, 0.6]);
        let f = PolesField::generate(&spec(0.4, [0.2, 0.2, 0.3]), &b, &mut rng).unwrap();
        let [nx, ny, nz] = f.dims();
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let p = f.pole_position([i, j, k]).unwrap();
                    let v = f.evaluate(p);
                    let want = f.pole_value([i, j, k]).unwrap();
                    // Tolerance 1e-12 relative: at a pole one weight is 1 up to the rounding
                    // of (x - min)/lc, a few ulps.
                    assert!(
                        (v - want).abs() < 1e-12 * want,
                        "pole {i},{j},{k}: {v} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn interpolation_is_trilinear_midpoint() {
        let mut rng = Streams::new(3).stream(Purpose::Density);
        let b = ([0.0; 3], [1.0; 3]);
        let f = PolesField::generate(&spec(0.5, [1.0; 3]), &b, &mut rng).unwrap();
        assert_eq!(f.dims(), [2, 2, 2]);
        let centre = f.evaluate([0.5; 3]);
        let avg = f.values().iter().sum::<f64>() / 8.0;
        // Tolerance 1e-12 relative: 8 products by 0.125 in a different summation order.
        assert!((centre - avg).abs() < 1e-12 * avg);
        // Along an edge: linear between its two poles.
        let e = f.evaluate([0.25, 0.0, 0.0]);
        let lin = 0.75 * f.values()[0] + 0.25 * f.values()[1];
        assert!((e - lin).abs() < 1e-12 * lin);
    }

    #[test]
    fn pole_marginal_is_the_weibull_law() {
        // 40^3 = 64 000 iid poles; SE of the mean CV/sqrt(n) = 0.00079 relative, of the CV
        // about 0.00060 (delta method): asserted within about 4 SE.
        let mut rng = Streams::new(4).stream(Purpose::FractureEnergy);
        let b = ([0.0; 3], [39.0; 3]);
        let f = PolesField::generate(&spec(0.2, [1.0; 3]), &b, &mut rng).unwrap();
        assert_eq!(f.values().len(), 64_000);
        let s = crate::FieldStats::new(f.values()).unwrap();
        assert!((s.mean / 10.0 - 1.0).abs() < 0.0032, "mean {}", s.mean);
        assert!((s.cv - 0.2).abs() < 0.0024, "cv {}", s.cv);
    }

    #[test]
    fn too_many_poles_is_an_error() {
        let mut rng = Streams::new(5).stream(Purpose::FractureEnergy);
        let b = ([0.0; 3], [1.0; 3]);
        let e = PolesField::generate(&spec(0.2, [1e-4; 3]), &b, &mut rng).unwrap_err();
        assert!(matches!(
            e,
            FieldError::GridTooLarge {
                generator: "poles",
                ..
            }
        ));
    }
}
