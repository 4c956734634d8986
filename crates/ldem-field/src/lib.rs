//! Correlated Weibull random fields for the lattice discrete element method.
//!
//! This crate samples the random material fields of an LDEM model (the specific fracture
//! energy `Gf`, Young's modulus `E`, ...) at given points (e.g. bar midpoints),
//! deterministically from a seed. It follows `docs/model.md` §6 ("Random fields", after
//! section 6d of the paper on the scale effect in DEM, Rios and Riera 2004 and Kosteski et
//! al.): a field is described by its mean, its coefficient of variation and its correlation
//! length, the marginal law is a two-parameter Weibull law, and every draw comes from the
//! case seed.
//!
//! It does no I/O and prints nothing.
//!
//! # Marginal ([`weibull`])
//!
//! The Weibull shape `g` solves `CV^2 = Gamma(1 + 2/g) / Gamma(1 + 1/g)^2 - 1` (bisection on
//! `ln g`, [`shape_from_cv`]) and the scale is `b = mean / Gamma(1 + 1/g)`
//! ([`Weibull::from_mean_cv`]). `CV = 0` means a deterministic field: the mean everywhere,
//! and no random number is drawn. Otherwise `CV` must lie in `[1e-6, 3]`.
//!
//! # Generators
//!
//! * [`Generator::Poles`] ([`poles`]), the generator of the LDEM codes of the field:
//!   independent Weibull values on a grid of poles spaced at the correlation length along
//!   each axis, from the box's min corner until the box is covered; each point takes the
//!   trilinear interpolation of the 8 poles around it. The interpolation keeps the mean and
//!   reproduces the pole values at the poles, but lowers the CV between them (down to
//!   `CV / sqrt 8` at a cell centre) and the marginal there is not Weibull; this is the
//!   behaviour of those codes and is kept as is.
//! * [`Generator::Spectral`] ([`spectral`]): a stationary standard Gaussian field with the
//!   correlation `rho` ([`Correlation::Exponential`] `exp(-s)` or [`Correlation::Gaussian`]
//!   `exp(-s^2)`, `s = |(r_x / lc_x, r_y / lc_y, r_z / lc_z)|`) on a padded periodic grid of
//!   spacing `lc / 4`, by circulant embedding and FFT (negative eigenvalues of the embedding
//!   are clipped to 0 and the clipped fraction is reported), interpolated trilinearly and
//!   renormalised to unit variance at every point, then mapped to the Weibull marginal by
//!   `w = quantile(Phi(z))`. The marginal is thus exactly Weibull at every point and the
//!   correlation of the underlying Gaussian is `rho` at the grid nodes.
//!
//! Both refuse grids above [`MAX_GRID_CELLS`] (`2^26`) cells with an error giving the size in
//! cells and bytes.
//!
//! # Reproducibility ([`streams`])
//!
//! [`Streams::new`]`(seed)` gives one independent ChaCha20 stream per [`Purpose`] (one per
//! field, one for the coordinates, one per Monte Carlo realization): a stream is a function
//! of `(seed, purpose)` only, never of the order of requests or of threads. The generators
//! consume their stream in a documented order, and nothing here runs in parallel, so the
//! same seed gives the same bits. Nothing panics on bad input: every entry point returns
//! a [`FieldError`] naming the parameter, its value and the admissible range.
//!
//! # Example
//!
//! ```
//! use ldem_field::{Correlation, FieldSpec, Generator, Purpose, Streams, sample};
//!
//! let spec = FieldSpec::isotropic(100.0, 0.3, 0.02, Generator::Poles, Correlation::Exponential);
//! let streams = Streams::new(12345);
//! let mut rng = streams.stream(Purpose::FractureEnergy);
//! let bounds = ([0.0; 3], [0.1, 0.1, 0.1]);
//! let points = [[0.05, 0.05, 0.05], [0.0, 0.1, 0.02]];
//! let gf = sample(&spec, bounds, &points, &mut rng).unwrap();
//! assert_eq!(gf.len(), 2);
//! ```

pub mod error;
pub mod perturb;
pub mod poles;
pub mod spec;
pub mod spectral;
pub mod stats;
pub mod streams;
pub mod weibull;

pub use error::FieldError;
pub use perturb::{MAX_COORDINATE_CV, perturb_coordinates};
pub use poles::PolesField;
pub use spec::{Bounds, Correlation, FieldSpec, Generator, MAX_GRID_CELLS, validate_bounds};
pub use spectral::SpectralField;
pub use stats::FieldStats;
pub use streams::{FieldRng, MAX_SEED, Purpose, Streams};
pub use weibull::{MAX_CV, MIN_CV, Weibull, shape_from_cv, standard_normal_cdf};

use rand::Rng;

/// Samples the field `spec` over the box `bounds` at `points` (each inside the box up to a
/// relative tolerance of 1e-9), drawing from `rng` (normally
/// [`Streams::stream`] of the field's [`Purpose`]). `cv = 0` returns the mean at every point
/// and draws nothing. See the crate documentation for the two generators.
pub fn sample<R: Rng + ?Sized>(
    spec: &FieldSpec,
    bounds: Bounds,
    points: &[[f64; 3]],
    rng: &mut R,
) -> Result<Vec<f64>, FieldError> {
    spec.validate()?;
    validate_bounds(&bounds)?;
    spec::validate_points(points, &bounds, &spec.correlation_length)?;
    if spec.cv == 0.0 {
        return Ok(vec![spec.mean; points.len()]);
    }
    match spec.generator {
        Generator::Poles => PolesField::generate(spec, &bounds, rng)?.sample(points),
        Generator::Spectral => SpectralField::generate(spec, &bounds, rng)?.sample(points),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(n: usize, seed: u64) -> Vec<[f64; 3]> {
        let mut rng = Streams::new(seed).stream(Purpose::Other(0));
        (0..n)
            .map(|_| {
                [
                    streams::uniform01(&mut rng),
                    streams::uniform01(&mut rng) * 0.5,
                    streams::uniform01(&mut rng) * 0.25,
                ]
            })
            .collect()
    }

    const BOUNDS: Bounds = ([0.0; 3], [1.0, 0.5, 0.25]);

    fn specs() -> [FieldSpec; 3] {
        [
            FieldSpec::isotropic(2.0, 0.3, 0.1, Generator::Poles, Correlation::Exponential),
            FieldSpec::isotropic(2.0, 0.3, 0.1, Generator::Spectral, Correlation::Exponential),
            FieldSpec {
                correlation_length: [0.2, 0.1, 0.05],
                ..FieldSpec::isotropic(2.0, 0.3, 0.1, Generator::Spectral, Correlation::Gaussian)
            },
        ]
    }

    #[test]
    fn same_seed_same_bits_different_seed_different() {
        let pts = points(500, 1);
        for spec in specs() {
            let run = |seed: u64| {
                let mut rng = Streams::new(seed).stream(Purpose::FractureEnergy);
                sample(&spec, BOUNDS, &pts, &mut rng).unwrap()
            };
            let a = run(10);
            let b = run(10);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "{:?}", spec.generator);
            let c = run(11);
            assert!(
                a.iter().zip(&c).filter(|(x, y)| x != y).count() > 490,
                "{:?}",
                spec.generator
            );
            // Another purpose of the same seed is another field.
            let mut rng = Streams::new(10).stream(Purpose::YoungModulus);
            let d = sample(&spec, BOUNDS, &pts, &mut rng).unwrap();
            assert_ne!(a, d);
            assert!(a.iter().all(|x| x.is_finite() && *x > 0.0));
        }
    }

    #[test]
    fn zero_cv_is_the_mean_and_draws_nothing() {
        let pts = points(50, 2);
        for spec in specs() {
            let spec = FieldSpec { cv: 0.0, ..spec };
            let mut rng = Streams::new(3).stream(Purpose::Density);
            let v = sample(&spec, BOUNDS, &pts, &mut rng).unwrap();
            assert!(v.iter().all(|&x| x == 2.0));
            let mut fresh = Streams::new(3).stream(Purpose::Density);
            assert_eq!(rng.next_u64(), fresh.next_u64(), "the stream was consumed");
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let pts = points(10, 3);
        let mut rng = Streams::new(4).stream(Purpose::FractureEnergy);
        let good = specs()[1];
        let bad_spec = FieldSpec {
            correlation_length: [0.1, f64::NAN, 0.1],
            ..good
        };
        assert!(matches!(
            sample(&bad_spec, BOUNDS, &pts, &mut rng),
            Err(FieldError::InvalidParameter {
                field: "correlation_length[1]",
                ..
            })
        ));
        assert!(matches!(
            sample(&good, ([0.0; 3], [1.0, -0.5, 0.25]), &pts, &mut rng),
            Err(FieldError::InvalidBounds { axis: 1, .. })
        ));
        assert!(matches!(
            sample(&good, BOUNDS, &[[2.0, 0.0, 0.0]], &mut rng),
            Err(FieldError::PointOutsideBounds { index: 0, .. })
        ));
        assert!(matches!(
            sample(&good, BOUNDS, &[[0.5, 0.1, f64::NAN]], &mut rng),
            Err(FieldError::NonFinitePoint { index: 0, .. })
        ));
        let tiny = FieldSpec {
            correlation_length: [1e-5; 3],
            ..good
        };
        assert!(matches!(
            sample(&tiny, BOUNDS, &pts, &mut rng),
            Err(FieldError::GridTooLarge { .. })
        ));
        let e = sample(&FieldSpec { cv: 7.0, ..good }, BOUNDS, &pts, &mut rng).unwrap_err();
        assert!(e.to_string().contains("`cv` = 7"), "{e}");
        // An empty point set is fine.
        assert_eq!(sample(&good, BOUNDS, &[], &mut rng), Ok(vec![]));
    }
}
