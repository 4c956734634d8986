//! Two-parameter Weibull marginal defined by its mean and coefficient of variation.
//!
//! `docs/model.md` §6: the shape `g` solves
//! `CV^2 = Gamma(1 + 2/g) / Gamma(1 + 1/g)^2 - 1` and the scale is
//! `b = mean / Gamma(1 + 1/g)`. The CDF is `F(x) = 1 - exp(-(x/b)^g)` for `x >= 0`.

use crate::error::FieldError;

/// Smallest non-zero coefficient of variation accepted by [`shape_from_cv`].
///
/// Below it the Gamma formula loses relative accuracy (the two `lgamma` terms cancel); use
/// `cv = 0` for a deterministic field instead.
pub const MIN_CV: f64 = 1e-6;

/// Largest coefficient of variation accepted by [`shape_from_cv`] (shape about 0.411).
pub const MAX_CV: f64 = 3.0;

/// Bracket of the shape search, in `g` (its logarithm is bisected).
/// `CV(0.1)` is about 430 and `CV(1e8)` about 1.3e-8, so every CV in
/// [`MIN_CV`, `MAX_CV`] is strictly inside.
const SHAPE_LO: f64 = 0.1;
const SHAPE_HI: f64 = 1e8;

/// `CV^2` of a Weibull law of shape `g`: `Gamma(1+2/g)/Gamma(1+1/g)^2 - 1`, evaluated as
/// `expm1(lgamma(1+2/g) - 2 lgamma(1+1/g))` to keep relative accuracy for large `g`.
pub fn cv_squared_of_shape(shape: f64) -> f64 {
    let x = 1.0 / shape;
    libm::expm1(libm::lgamma(1.0 + 2.0 * x) - 2.0 * libm::lgamma(1.0 + x))
}

/// Shape `g` of the Weibull law whose coefficient of variation is `cv`.
///
/// `CV(g)` is strictly decreasing, so the root is found by bisection on `ln g` over
/// `[0.1, 1e8]` until the bracket stops shrinking (machine precision); this cannot fail to
/// converge. `cv` must lie in [`MIN_CV`, `MAX_CV`].
pub fn shape_from_cv(cv: f64) -> Result<f64, FieldError> {
    if !(MIN_CV..=MAX_CV).contains(&cv) {
        return Err(FieldError::invalid(
            "cv",
            cv,
            format!("a Weibull coefficient of variation in [{MIN_CV:e}, {MAX_CV}]"),
        ));
    }
    let target = cv * cv;
    let mut lo = libm::log(SHAPE_LO); // CV too large here
    let mut hi = libm::log(SHAPE_HI); // CV too small here
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if cv_squared_of_shape(libm::exp(mid)) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(libm::exp(0.5 * (lo + hi)))
}

/// Two-parameter Weibull distribution `F(x) = 1 - exp(-(x/scale)^shape)`, `x >= 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weibull {
    /// Shape (Weibull modulus) `g > 0`.
    pub shape: f64,
    /// Scale `b > 0`, in the unit of the field.
    pub scale: f64,
}

impl Weibull {
    /// A Weibull law from its shape and scale (both finite and positive).
    pub fn new(shape: f64, scale: f64) -> Result<Self, FieldError> {
        if !(shape.is_finite() && shape > 0.0) {
            return Err(FieldError::invalid(
                "shape",
                shape,
                "a finite positive number".into(),
            ));
        }
        if !(scale.is_finite() && scale > 0.0) {
            return Err(FieldError::invalid(
                "scale",
                scale,
                "a finite positive number".into(),
            ));
        }
        Ok(Self { shape, scale })
    }

    /// The Weibull law with the given mean and coefficient of variation
    /// (`docs/model.md` §6). `mean` finite and positive, `cv` in
    /// [`MIN_CV`, `MAX_CV`] (`cv = 0` is no Weibull law; [`crate::FieldSpec`] treats it as a
    /// constant field).
    pub fn from_mean_cv(mean: f64, cv: f64) -> Result<Self, FieldError> {
        if !(mean.is_finite() && mean > 0.0) {
            return Err(FieldError::invalid(
                "mean",
                mean,
                "a finite positive number (a Weibull variable is positive)".into(),
            ));
        }
        let shape = shape_from_cv(cv)?;
        let scale = mean / libm::tgamma(1.0 + 1.0 / shape);
        Self::new(shape, scale)
    }

    /// Mean `b Gamma(1 + 1/g)`.
    pub fn mean(&self) -> f64 {
        self.scale * libm::tgamma(1.0 + 1.0 / self.shape)
    }

    /// Coefficient of variation `sqrt(Gamma(1+2/g)/Gamma(1+1/g)^2 - 1)`.
    pub fn cv(&self) -> f64 {
        libm::sqrt(cv_squared_of_shape(self.shape))
    }

    /// `F(x) = 1 - exp(-(x/b)^g)`; 0 for `x <= 0`, NaN for NaN.
    pub fn cdf(&self, x: f64) -> f64 {
        if x.is_nan() {
            return f64::NAN;
        }
        if x <= 0.0 {
            return 0.0;
        }
        -libm::expm1(-libm::pow(x / self.scale, self.shape))
    }

    /// Survival function `1 - F(x) = exp(-(x/b)^g)`, accurate in the upper tail; 1 for
    /// `x <= 0`, NaN for NaN.
    pub fn sf(&self, x: f64) -> f64 {
        if x.is_nan() {
            return f64::NAN;
        }
        if x <= 0.0 {
            return 1.0;
        }
        libm::exp(-libm::pow(x / self.scale, self.shape))
    }

    /// Inverse CDF `b (-ln(1-p))^(1/g)` for `p` in `[0, 1]` (`p = 1` gives infinity);
    /// NaN outside `[0, 1]`.
    pub fn quantile(&self, p: f64) -> f64 {
        if !(0.0..=1.0).contains(&p) {
            return f64::NAN;
        }
        self.at_cumulative_hazard(-libm::log1p(-p))
    }

    /// Value whose upper-tail probability `1 - F(x)` is `q`, i.e. `b (-ln q)^(1/g)`, for
    /// `q` in `[0, 1]`; NaN outside. Accurate for tiny `q` where `quantile(1 - q)` is not.
    pub fn quantile_upper(&self, q: f64) -> f64 {
        if !(0.0..=1.0).contains(&q) {
            return f64::NAN;
        }
        self.at_cumulative_hazard(-libm::log(q))
    }

    /// The Weibull value with the same probability as the standard normal value `z`:
    /// `quantile(Phi(z))`, with `Phi(z) = erfc(-z/sqrt 2)/2`. The tail on the side of `z` is
    /// evaluated directly (`erfc` then `log` or `log1p`), so neither tail loses accuracy.
    /// The result is finite for every finite `z` with `|z| < 38`.
    pub fn quantile_of_normal(&self, z: f64) -> f64 {
        if z.is_nan() {
            return f64::NAN;
        }
        let hazard = if z < 0.0 {
            // p = Phi(z) is small: H = -ln(1 - p) = -log1p(-p).
            let p = 0.5 * libm::erfc(-z * core::f64::consts::FRAC_1_SQRT_2);
            -libm::log1p(-p)
        } else {
            // q = 1 - Phi(z) = Phi(-z): H = -ln q.
            let q = 0.5 * libm::erfc(z * core::f64::consts::FRAC_1_SQRT_2);
            -libm::log(q)
        };
        self.at_cumulative_hazard(hazard)
    }

    /// `b H^(1/g)` for the cumulative hazard `H = (x/b)^g >= 0`.
    fn at_cumulative_hazard(&self, hazard: f64) -> f64 {
        self.scale * libm::pow(hazard, 1.0 / self.shape)
    }

    /// An independent draw `b (-ln U)^(1/g)` with `U` uniform on `(0, 1]`
    /// ([`crate::streams::uniform_open0`]); consumes one `u64` of `rng`.
    pub fn draw<R: rand::Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        self.quantile_upper(crate::streams::uniform_open0(rng))
    }
}

/// Standard normal CDF `Phi(z) = erfc(-z / sqrt 2) / 2`.
pub fn standard_normal_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z * core::f64::consts::FRAC_1_SQRT_2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::streams::{Purpose, Streams};

    #[test]
    fn shape_cv_round_trip() {
        // CV -> g -> CV on a fine grid of 0.05..2. Tolerance 1e-10: bisection pins g to
        // machine precision, the remaining error is that of lgamma (~1e-15 relative,
        // amplified by 1/(1/g) cancellation, < 1e-13 here).
        let mut cv = 0.05;
        while cv <= 2.0 + 1e-12 {
            let g = shape_from_cv(cv).unwrap();
            let back = libm::sqrt(cv_squared_of_shape(g));
            assert!((back - cv).abs() < 1e-10, "cv {cv}: g {g} gives {back}");
            cv += 0.0125;
        }
    }

    #[test]
    fn shape_known_value_cv_0_2() {
        // CV = 0.2 gives g = 5.7974000657..., checked independently by bisecting
        // math.gamma(1+2/g)/math.gamma(1+1/g)**2 - 1 = 0.04 in Python 3 (200 steps on
        // [1, 100]); the textbook "about 5.8" rounds it. Tolerance 1e-8: the Python value
        // is quoted to 10 digits.
        let g = shape_from_cv(0.2).unwrap();
        assert!((g - 5.797_400_065_7).abs() < 1e-8, "g = {g}");
        // Tolerance 1e-14: both sides of the Gamma formula, direct evaluation with tgamma.
        let direct = libm::tgamma(1.0 + 2.0 / g) / libm::tgamma(1.0 + 1.0 / g).powi(2) - 1.0;
        assert!((direct - 0.04).abs() < 1e-14, "CV^2 = {direct}");
        // CV = 1 is the exponential law, g = 1 exactly (Gamma(3)/Gamma(2)^2 - 1 = 1).
        // Tolerance 1e-12: bisection to machine precision.
        let g1 = shape_from_cv(1.0).unwrap();
        assert!((g1 - 1.0).abs() < 1e-12, "g = {g1}");
    }

    #[test]
    fn mean_scale_cdf_quantile_consistent() {
        let w = Weibull::from_mean_cv(75.0, 0.3).unwrap();
        // Tolerances 1e-12 relative: tgamma and the root are accurate to ~1e-15.
        assert!((w.mean() - 75.0).abs() < 75.0 * 1e-12);
        assert!((w.cv() - 0.3).abs() < 1e-12);
        for &p in &[1e-12, 0.001, 0.1, 0.5, 0.9, 0.999] {
            let x = w.quantile(p);
            // Tolerance 1e-12 relative on p: log1p/pow/expm1 round trip of a few ulps.
            assert!((w.cdf(x) - p).abs() < 1e-12 * p, "p {p}");
        }
        // Upper-tail quantile of tiny q stays accurate where 1 - q would round to 1.
        let q = 1e-300;
        let x = w.quantile_upper(q);
        let back = w.sf(x);
        // Tolerance 1e-10 relative: pow/exp of a hazard of ~690.
        assert!((back / q - 1.0).abs() < 1e-10);
        assert!(w.quantile(-0.1).is_nan() && w.quantile(1.5).is_nan());
        assert_eq!(w.cdf(-1.0), 0.0);
    }

    #[test]
    fn normal_mapping_matches_quantile() {
        let w = Weibull::from_mean_cv(1.0, 0.5).unwrap();
        for &z in &[-8.0, -2.0, -0.3, 0.0, 0.7, 3.0, 8.0] {
            let x = w.quantile_of_normal(z);
            // Tolerance 1e-9 relative: the tail probability on the side of z (down to 6e-16
            // at |z| = 8) must be reproduced; erfc, log and pow each add a few ulps, amplified
            // by the hazard exponent g (= 2.1 here) and by ln of the tail (~35).
            let (fx, phi) = if z < 0.0 {
                (w.cdf(x), standard_normal_cdf(z))
            } else {
                (w.sf(x), standard_normal_cdf(-z))
            };
            assert!((fx / phi - 1.0).abs() < 1e-9, "z {z}: {fx} vs {phi}");
        }
        assert!(w.quantile_of_normal(37.0).is_finite());
        assert!(w.quantile_of_normal(-37.0) > 0.0);
    }

    #[test]
    fn iid_sample_mean_and_cv() {
        // 200 000 draws. Standard error of the mean: CV/sqrt(n) = 0.00056 (relative). Standard
        // error of the sample CV (delta method, near-normal shape g = 4.5):
        // about CV*sqrt((1 + 2 CV^2)/(2n)) = 0.00042. Both asserted within about 4 SE.
        let w = Weibull::from_mean_cv(2.0, 0.25).unwrap();
        let mut rng = Streams::new(7).stream(Purpose::FractureEnergy);
        let n = 200_000;
        let v: Vec<f64> = (0..n).map(|_| w.draw(&mut rng)).collect();
        let s = crate::FieldStats::new(&v).unwrap();
        let se_mean = 0.25 / (n as f64).sqrt();
        assert!(
            (s.mean / 2.0 - 1.0).abs() < 4.0 * se_mean,
            "mean {}",
            s.mean
        );
        assert!((s.cv - 0.25).abs() < 0.0017, "cv {}", s.cv);
    }

    #[test]
    fn bad_parameters_are_errors() {
        for cv in [-0.1, f64::NAN, 0.0, 1e-9, 3.5, f64::INFINITY] {
            let e = shape_from_cv(cv).unwrap_err();
            assert!(e.to_string().contains("cv"), "{e}");
        }
        assert!(Weibull::from_mean_cv(-1.0, 0.2).is_err());
        assert!(Weibull::from_mean_cv(f64::NAN, 0.2).is_err());
        assert!(Weibull::new(0.0, 1.0).is_err());
        assert!(Weibull::new(1.0, f64::INFINITY).is_err());
    }
}
