//! Statistics of the realizations of a study and the fits of its laws: sample statistics
//! with Student's 95 % interval of the mean ([`Stats`]), empirical quantiles, Student's t
//! distribution, least-squares lines, the paper's power law (eq. 5) and Bažant's size effect
//! law.
//!
//! One convention for what does not exist: with one value there is no spread, and with
//! fewer than three points a line has no standard errors. Such quantities are `None`; files
//! write them as `null` (JSON), `nan` (CSV) and `—` (Markdown).

/// Continued fraction of the incomplete beta function (modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=500 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    h
}

/// The regularised incomplete beta function `I_x(a, b)`.
pub fn incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front =
        libm::lgamma(a + b) - libm::lgamma(a) - libm::lgamma(b) + a * x.ln() + b * (1.0 - x).ln();
    let front = ln_front.exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    }
}

/// The CDF of Student's t distribution with `dof` degrees of freedom.
pub fn student_t_cdf(t: f64, dof: f64) -> f64 {
    let x = dof / (dof + t * t);
    let tail = 0.5 * incomplete_beta(0.5 * dof, 0.5, x);
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The quantile `t_{p, dof}` of Student's t distribution (`0 < p < 1`, `dof > 0`), by
/// bisection on the CDF; NaN for other arguments.
pub fn student_t_quantile(p: f64, dof: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && dof > 0.0 && dof.is_finite()) {
        return f64::NAN;
    }
    if p < 0.5 {
        return -student_t_quantile(1.0 - p, dof);
    }
    if p == 0.5 {
        return 0.0;
    }
    // Upper bracket: doubled until the CDF passes p.
    let mut hi = 1.0;
    while student_t_cdf(hi, dof) < p && hi < 1e300 {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if student_t_cdf(mid, dof) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-15 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The empirical `p`-quantile of sorted values, interpolated linearly between order
/// statistics (Hyndman and Fan's type 7, the default of R and NumPy).
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let h = (n - 1) as f64 * p.clamp(0.0, 1.0);
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
        }
    }
}

/// Sample statistics of one response over the realizations.
///
/// With n = 1 the spread and the interval of the mean do not exist: `sd`, `cv`, `se`, `t`,
/// `ci_low` and `ci_high` are `None` (`null` in JSON, `nan` in CSV, `—` in Markdown); the
/// quantiles, the minimum and the maximum are the value itself. With n = 0 every number is
/// NaN and the spread `None`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Stats {
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation (divisor n - 1).
    pub sd: Option<f64>,
    /// sd / |mean|.
    pub cv: Option<f64>,
    /// Standard error of the mean, sd / sqrt(n).
    pub se: Option<f64>,
    /// t_{0.975, n-1}.
    pub t: Option<f64>,
    /// mean - t se.
    pub ci_low: Option<f64>,
    /// mean + t se.
    pub ci_high: Option<f64>,
    /// Empirical 2.5 % quantile.
    pub q025: f64,
    /// Empirical 97.5 % quantile.
    pub q975: f64,
    pub min: f64,
    pub max: f64,
}

impl Stats {
    /// Mean, spread and 95 % intervals of `v`.
    pub fn of(v: &[f64]) -> Stats {
        let n = v.len();
        let nf = n as f64;
        let constant = n > 0 && v.iter().all(|&x| x == v[0]);
        // Identical values have exactly their value as mean and no spread (a sum would round).
        let mean = if constant {
            v[0]
        } else {
            v.iter().sum::<f64>() / nf
        };
        let sd = if constant && n > 1 {
            Some(0.0)
        } else if n > 1 {
            Some((v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (nf - 1.0)).sqrt())
        } else {
            None
        };
        let se = sd.map(|sd| sd / nf.sqrt());
        let t = (n > 1).then(|| student_t_quantile(0.975, nf - 1.0));
        let half = se.zip(t).map(|(se, t)| t * se);
        let mut sorted = v.to_vec();
        sorted.sort_by(f64::total_cmp);
        Stats {
            n,
            mean,
            sd,
            cv: sd.map(|sd| sd / mean.abs()),
            se,
            t,
            ci_low: half.map(|h| mean - h),
            ci_high: half.map(|h| mean + h),
            q025: quantile(&sorted, 0.025),
            q975: quantile(&sorted, 0.975),
            min: sorted.first().copied().unwrap_or(f64::NAN),
            max: sorted.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// Mean, spread and 95 % intervals of `v` ([`Stats::of`]).
pub fn stats(v: &[f64]) -> Stats {
    Stats::of(v)
}

/// An ordinary least-squares line `y = intercept + slope x`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct LinearFit {
    pub intercept: f64,
    pub slope: f64,
    /// Standard errors from the residual variance (`None` with fewer than 3 points: the line
    /// passes through both).
    pub se_intercept: Option<f64>,
    pub se_slope: Option<f64>,
    /// Covariance of intercept and slope (`None` with fewer than 3 points).
    pub cov: Option<f64>,
    /// Points used.
    pub n: usize,
    /// Coefficient of determination.
    pub r2: f64,
}

/// Least squares of `y` on `x`; `None` with fewer than 2 points or no spread in `x`.
pub fn linear_fit(x: &[f64], y: &[f64]) -> Option<LinearFit> {
    let n = x.len().min(y.len());
    if n < 2 {
        return None;
    }
    let nf = n as f64;
    let xm = x[..n].iter().sum::<f64>() / nf;
    let ym = y[..n].iter().sum::<f64>() / nf;
    let sxx: f64 = x[..n].iter().map(|a| (a - xm) * (a - xm)).sum();
    let sxy: f64 = x[..n]
        .iter()
        .zip(&y[..n])
        .map(|(a, b)| (a - xm) * (b - ym))
        .sum();
    let syy: f64 = y[..n].iter().map(|b| (b - ym) * (b - ym)).sum();
    if !(sxx > 0.0 && sxx.is_finite()) {
        return None;
    }
    let slope = sxy / sxx;
    let intercept = ym - slope * xm;
    let ssr: f64 = x[..n]
        .iter()
        .zip(&y[..n])
        .map(|(a, b)| {
            let r = b - intercept - slope * a;
            r * r
        })
        .sum();
    let s2 = (n > 2).then(|| ssr / (nf - 2.0));
    Some(LinearFit {
        intercept,
        slope,
        se_intercept: s2.map(|s2| (s2 * (1.0 / nf + xm * xm / sxx)).sqrt()),
        se_slope: s2.map(|s2| (s2 / sxx).sqrt()),
        cov: s2.map(|s2| -xm * s2 / sxx),
        n,
        r2: if syy > 0.0 { 1.0 - ssr / syy } else { 1.0 },
    })
}

/// The paper's eq. 5, `Y = Ya lambda^r`, fitted by least squares of `ln Y` on `ln lambda`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PowerLaw {
    /// The response at lambda = 1.
    pub ya: f64,
    /// The exponent.
    pub r: f64,
    /// Standard error of r (`None` with fewer than 3 points).
    pub r_se: Option<f64>,
    /// Points used.
    pub n: usize,
}

/// Fits `y = ya lambda^r` to points with `lambda > 0`, `y > 0` (others are left out).
pub fn power_law_fit(lambda: &[f64], y: &[f64]) -> Option<PowerLaw> {
    let (lx, ly): (Vec<f64>, Vec<f64>) = lambda
        .iter()
        .zip(y)
        .filter(|(l, v)| **l > 0.0 && **v > 0.0 && l.is_finite() && v.is_finite())
        .map(|(l, v)| (l.ln(), v.ln()))
        .unzip();
    let f = linear_fit(&lx, &ly)?;
    Some(PowerLaw {
        ya: f.intercept.exp(),
        r: f.slope,
        r_se: f.se_slope,
        n: f.n,
    })
}

/// Bažant's size effect law `sigma_N = B ft / sqrt(1 + D / D0)`, fitted through its linear
/// form `(ft / sigma_N)^2 = 1/B^2 + D / (B^2 D0)`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Bazant {
    pub b: f64,
    /// Standard error of B (`None` with two sizes, through which the law passes exactly).
    pub b_se: Option<f64>,
    /// Transitional size \[m\]; infinite when the strength does not fall with size.
    pub d0: f64,
    /// Standard error of D0 (`None` with two sizes, or when D0 is infinite).
    pub d0_se: Option<f64>,
    /// The tensile strength used, E eps_p \[Pa\].
    pub ft: f64,
    /// The regression it comes from.
    pub line: LinearFit,
}

impl Bazant {
    /// sigma_N at size d.
    pub fn at(&self, d: f64) -> f64 {
        self.b * self.ft / (1.0 + d / self.d0).sqrt()
    }
}

/// Fits Bažant's law to sizes `d` and strengths `sigma` (points with sigma <= 0 are left
/// out). Standard errors follow from those of the regression by the delta method.
pub fn bazant_fit(d: &[f64], sigma: &[f64], ft: f64) -> Option<Bazant> {
    let (x, y): (Vec<f64>, Vec<f64>) = d
        .iter()
        .zip(sigma)
        .filter(|(_, s)| **s > 0.0 && s.is_finite())
        .map(|(&d, &s)| (d, (ft / s) * (ft / s)))
        .unzip();
    let line = linear_fit(&x, &y)?;
    let (a, b) = (line.intercept, line.slope);
    if a <= 0.0 {
        return None;
    }
    let bb = 1.0 / a.sqrt();
    let b_se = line.se_intercept.map(|se| 0.5 * a.powf(-1.5) * se);
    let (d0, d0_se) = if b > 0.0 {
        let d0 = a / b;
        let se = match (line.se_intercept, line.se_slope, line.cov) {
            (Some(sa), Some(sb), Some(cov)) => {
                let rel2 = (sa / a).powi(2) + (sb / b).powi(2) - 2.0 * cov / (a * b);
                Some(d0 * rel2.max(0.0).sqrt())
            }
            _ => None,
        };
        (d0, se)
    } else {
        (f64::INFINITY, None)
    };
    Some(Bazant {
        b: bb,
        b_se,
        d0,
        d0_se,
        ft,
        line,
    })
}

/// Linear interpolation of a curve with increasing x at `x`; `None` outside it.
pub fn interpolate(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    let first = curve.first()?;
    let last = curve.last()?;
    if x < first.0 || x > last.0 {
        return None;
    }
    let i = curve.partition_point(|p| p.0 < x);
    if i == 0 {
        return Some(first.1);
    }
    let (a, b) = (curve[i - 1], curve[i.min(curve.len() - 1)]);
    if b.0 == a.0 {
        return Some(b.1);
    }
    Some(a.1 + (x - a.0) / (b.0 - a.0) * (b.1 - a.1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    #[test]
    fn lgamma_known_values() {
        assert!(libm::lgamma(1.0).abs() < 1e-14 && libm::lgamma(2.0).abs() < 1e-14);
        assert!((libm::lgamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-14);
        // Gamma(5) = 24.
        assert!((libm::lgamma(5.0) - 24f64.ln()).abs() < 1e-13);
        assert!((libm::lgamma(10.5) - 1_133_278.388_948_785_6_f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn t_quantiles_match_the_tables() {
        // t(0.975, dof), to the digits of the usual tables (R's qt).
        for (dof, t) in [
            (1.0, 12.706_204_736_174_7),
            (2.0, 4.302_652_729_749_464),
            (4.0, 2.776_445_105_197_799),
            (9.0, 2.262_157_162_798_205),
            (29.0, 2.045_229_642_132_703),
            (1000.0, 1.962_339_080_826_408),
        ] {
            let q = student_t_quantile(0.975, dof);
            assert!(close(q, t, 1e-10), "dof {dof}: {q} vs {t}");
        }
        // dof = 1 is Cauchy: t = tan(pi (p - 1/2)).
        let p = 0.9;
        assert!(close(
            student_t_quantile(p, 1.0),
            (std::f64::consts::PI * (p - 0.5)).tan(),
            1e-10
        ));
        assert!(close(
            student_t_quantile(0.025, 4.0),
            -2.776_445_105_197_799,
            1e-10
        ));
        assert!(student_t_quantile(0.975, 0.0).is_nan());
    }

    #[test]
    fn stats_by_hand() {
        // N = 5: mean 3, s = sqrt(2.5), se = sqrt(0.5), t(0.975, 4) = 2.7764451051977987.
        let s = stats(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(s.n, 5);
        assert!(close(s.mean, 3.0, 1e-15));
        assert!(close(s.sd.unwrap(), 2.5f64.sqrt(), 1e-15));
        assert!(close(s.cv.unwrap(), 2.5f64.sqrt() / 3.0, 1e-15));
        let half = 2.776_445_105_197_799 * 0.5f64.sqrt();
        assert!(close(s.ci_low.unwrap(), 3.0 - half, 1e-10));
        assert!(close(s.ci_high.unwrap(), 3.0 + half, 1e-10));
        // Type 7: h = 4 p; 2.5 % -> 1 + 0.1 = 1.1; 97.5 % -> 4 + 0.9 = 4.9.
        assert!(close(s.q025, 1.1, 1e-14));
        assert!(close(s.q975, 4.9, 1e-14));
        assert_eq!((s.min, s.max), (1.0, 5.0));
        let one = stats(&[2.0]);
        assert_eq!(one.mean, 2.0);
        // One value: no spread, no interval; its quantiles are the value.
        assert_eq!((one.sd, one.cv, one.se, one.t), (None, None, None, None));
        assert_eq!((one.ci_low, one.ci_high), (None, None));
        assert_eq!((one.q025, one.q975, one.min, one.max), (2.0, 2.0, 2.0, 2.0));
        // Identical values: a spread of exactly zero and an interval of width zero.
        let same = stats(&[1.5, 1.5, 1.5]);
        assert_eq!(
            (same.mean, same.sd, same.ci_low),
            (1.5, Some(0.0), Some(1.5))
        );
    }

    #[test]
    fn linear_fit_by_hand() {
        // y = 1 + 2x with residuals +-0.1: x = 0,1,2,3; y = 1.1, 2.9, 5.1, 6.9.
        let f = linear_fit(&[0.0, 1.0, 2.0, 3.0], &[1.1, 2.9, 5.1, 6.9]).unwrap();
        // Sxx = 5, Sxy = 9.8 -> slope 1.96, intercept 4 - 1.96 * 1.5 = 1.06.
        assert!(close(f.slope, 1.96, 1e-12));
        assert!(close(f.intercept, 1.06, 1e-12));
        // Residuals: 0.04, -0.12, 0.12, -0.04 -> SSR = 0.032, s^2 = 0.016.
        assert!(close(f.se_slope.unwrap(), (0.016f64 / 5.0).sqrt(), 1e-10));
        assert!(close(
            f.se_intercept.unwrap(),
            (0.016f64 * (0.25 + 2.25 / 5.0)).sqrt(),
            1e-10
        ));
        assert!(close(f.cov.unwrap(), -1.5 * 0.016 / 5.0, 1e-10));
        assert!(linear_fit(&[1.0, 1.0], &[1.0, 2.0]).is_none());
    }

    #[test]
    fn power_law_recovers_a_known_exponent() {
        let lambda = [1.0, 2.0, 4.0, 8.0, 16.0];
        let y: Vec<f64> = lambda.iter().map(|l: &f64| 3.5e6 * l.powf(-0.3)).collect();
        let p = power_law_fit(&lambda, &y).unwrap();
        assert!((p.r + 0.3).abs() < 1e-13, "{}", p.r);
        assert!(close(p.ya, 3.5e6, 1e-12));
        assert!(p.r_se.unwrap() < 1e-12);
        assert_eq!(p.n, 5);
    }

    #[test]
    fn bazant_recovers_b_and_d0() {
        let (b, d0, ft): (f64, f64, f64) = (0.8, 0.35, 2.4e6);
        let d = [0.1, 0.2, 0.4, 0.8, 1.6];
        let s: Vec<f64> = d.iter().map(|x| b * ft / (1.0 + x / d0).sqrt()).collect();
        let f = bazant_fit(&d, &s, ft).unwrap();
        assert!(close(f.b, b, 1e-12), "{}", f.b);
        assert!(close(f.d0, d0, 1e-12), "{}", f.d0);
        assert!(f.b_se.unwrap() < 1e-10 && f.d0_se.unwrap() < 1e-10);
        assert!(close(f.at(0.5), b * ft / (1.0 + 0.5 / d0).sqrt(), 1e-12));
        // No size effect: D0 infinite.
        let flat = bazant_fit(&d, &[1e6; 5], ft).unwrap();
        assert!(flat.d0.is_infinite() || flat.d0 > 1e12);
        // Two sizes: the law passes through both, and has no standard errors.
        let two = bazant_fit(&d[..2], &s[..2], ft).unwrap();
        assert!(close(two.d0, d0, 1e-12), "{}", two.d0);
        assert_eq!((two.b_se, two.d0_se), (None, None));
    }

    // The reference values of the next four tests come from numpy 2.4.6 and scipy 1.17.1
    // (Python 3.11.7), by the calls quoted in each, printed with repr (17 significant digits).

    #[test]
    fn power_law_fit_matches_scipy_linregress() {
        let lam = [1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 4.0, 4.0, 8.0];
        let y = [
            3.1e6, 2.8e6, 3.4e6, 2.6e6, 2.9e6, 2.45e6, 2.2e6, 2.5e6, 1.9e6,
        ];
        // scipy.stats.linregress(np.log(lam), np.log(y)): slope, intercept, stderr,
        // intercept_stderr, rvalue**2.
        let (slope, intercept, se_slope, se_intercept, r2) = (
            -0.220_277_513_731_186_43,
            14.946_016_838_088_38,
            0.038_449_990_573_998_81,
            0.039_729_714_282_842_055,
            0.824_212_036_142_268_2,
        );
        // np.polyfit(np.log(lam), np.log(y), 1, cov=True)[1][0, 1]: cov(slope, intercept).
        let cov = -0.001_138_611_135_748_38;
        let p = power_law_fit(&lam, &y).unwrap();
        // Relative tolerance 1e-12 on each (the same least squares, summed in another order).
        assert!(close(p.r, slope, 1e-12), "r {}", p.r);
        assert!(close(p.r_se.unwrap(), se_slope, 1e-12), "r_se {:?}", p.r_se);
        // np.exp(intercept) = 3097224.1662874063.
        assert!(close(p.ya, 3_097_224.166_287_406_3, 1e-12), "ya {}", p.ya);
        assert_eq!(p.n, 9);
        let (lx, ly): (Vec<f64>, Vec<f64>) =
            lam.iter().zip(&y).map(|(l, v)| (l.ln(), v.ln())).unzip();
        let f = linear_fit(&lx, &ly).unwrap();
        assert!(close(f.intercept, intercept, 1e-12), "{}", f.intercept);
        assert!(
            close(f.se_intercept.unwrap(), se_intercept, 1e-12),
            "{:?}",
            f.se_intercept
        );
        assert!(close(f.cov.unwrap(), cov, 1e-12), "{:?}", f.cov);
        assert!(close(f.r2, r2, 1e-12), "{}", f.r2);
        // Points with a non-positive value are left out: the same fit (exactly).
        let (mut lam0, mut y0) = (lam.to_vec(), y.to_vec());
        lam0.push(16.0);
        y0.push(0.0);
        assert_eq!(power_law_fit(&lam0, &y0), Some(p));
    }

    #[test]
    fn bazant_fit_matches_scipy() {
        let ft = 3.0e6;
        let d = [0.1, 0.2, 0.4, 0.8, 1.6];
        let s = [2.61e6, 2.38e6, 2.12e6, 1.71e6, 1.33e6];
        // scipy.stats.linregress(D, (ft / sigma)**2): intercept, intercept_stderr, slope,
        // stderr; np.polyfit(D, (ft / sigma)**2, 1, cov=True)[1][0, 1]: their covariance.
        let (a, a_se, b, b_se, cov) = (
            1.055_130_752_905_673_3,
            0.027_006_616_923_313_163,
            2.516_988_842_686_016_5,
            0.032_702_277_303_345_476,
            -0.000_663_052_143_311_35,
        );
        // scipy.optimize.curve_fit(lambda D, B, D0: 1 / B**2 + D / (B**2 * D0), D,
        //     (ft / sigma)**2, p0=[1, 1], jac=<its analytic Jacobian>, ftol=1e-15, xtol=1e-15,
        //     gtol=1e-15): popt and np.sqrt(np.diag(pcov)). The covariance curve_fit gives the
        // parameters (B, D0) of this linear model is the delta method's of the line's.
        let (bb, d0, bb_se, d0_se) = (
            0.973_524_441_332_57,
            0.419_203_587_640_732_6,
            0.012_458_930_601_797_96,
            0.015_249_284_306_042_08,
        );
        let f = bazant_fit(&d, &s, ft).unwrap();
        // The regression: relative 1e-12 (the same least squares).
        assert!(close(f.line.intercept, a, 1e-12), "{}", f.line.intercept);
        assert!(
            close(f.line.se_intercept.unwrap(), a_se, 1e-12),
            "{:?}",
            f.line.se_intercept
        );
        assert!(close(f.line.slope, b, 1e-12), "{}", f.line.slope);
        assert!(
            close(f.line.se_slope.unwrap(), b_se, 1e-12),
            "{:?}",
            f.line.se_slope
        );
        assert!(close(f.line.cov.unwrap(), cov, 1e-12), "{:?}", f.line.cov);
        // B and D0: relative 1e-10 (curve_fit's iterations converge to about 1e-12); their
        // standard errors: relative 1e-8 (curve_fit's covariance is taken at its optimum).
        assert!(close(f.b, bb, 1e-10), "B {}", f.b);
        assert!(close(f.d0, d0, 1e-10), "D0 {}", f.d0);
        assert!(close(f.b_se.unwrap(), bb_se, 1e-8), "B se {:?}", f.b_se);
        assert!(close(f.d0_se.unwrap(), d0_se, 1e-8), "D0 se {:?}", f.d0_se);
        assert_eq!(f.ft, ft);
    }

    #[test]
    fn t_quantiles_match_scipy() {
        // scipy.stats.t.ppf(p, dof), fractional dof included.
        for (p, dof, t) in [
            (0.975, 1.0, 12.706_204_736_174_694),
            (0.975, 2.0, 4.302_652_729_749_462),
            (0.975, 3.0, 3.182_446_305_283_707_8),
            (0.975, 5.0, 2.570_581_835_636_314_6),
            (0.975, 10.0, 2.228_138_851_986_274),
            (0.975, 30.0, 2.042_272_456_301_237_8),
            (0.975, 100.0, 1.983_971_518_523_551_8),
            (0.95, 7.0, 1.894_578_605_090_006_2),
            (0.995, 4.0, 4.604_094_871_349_992),
            (0.9, 2.5, 1.730_250_928_807_176_6),
            (0.6, 12.0, 0.259_032_745_676_887_33),
        ] {
            let q = student_t_quantile(p, dof);
            // Relative 1e-10: the bisection stops at 1e-15, the incomplete beta is good to
            // about 1e-13.
            assert!(close(q, t, 1e-10), "t({p}, {dof}) = {q}, scipy {t}");
        }
    }

    #[test]
    fn stats_match_scipy() {
        let v = [2.61e6, 2.38e6, 2.12e6, 1.71e6, 1.33e6, 2.05e6, 1.98e6];
        // v.mean(), v.std(ddof=1), scipy.stats.sem(v),
        // scipy.stats.t.interval(0.95, 6, loc=mean, scale=sem),
        // np.quantile(v, 0.025), np.quantile(v, 0.975) (method "linear", type 7).
        let s = stats(&v);
        assert_eq!(s.n, 7);
        // Relative 1e-14 for the sums, 1e-10 for what holds t (see above), 1e-14 for the
        // quantiles (one interpolation).
        assert!(close(s.mean, 2_025_714.285_714_285_7, 1e-14), "{}", s.mean);
        assert!(
            close(s.sd.unwrap(), 420_747.633_895_392_7, 1e-14),
            "{:?}",
            s.sd
        );
        assert!(
            close(s.se.unwrap(), 159_027.657_715_151_38, 1e-14),
            "{:?}",
            s.se
        );
        assert!(
            close(s.ci_low.unwrap(), 1_636_587.625_391_254_7, 1e-10),
            "{:?}",
            s.ci_low
        );
        assert!(
            close(s.ci_high.unwrap(), 2_414_840.946_037_316_7, 1e-10),
            "{:?}",
            s.ci_high
        );
        assert!(close(s.q025, 1_387_000.0, 1e-14), "{}", s.q025);
        assert!(close(s.q975, 2_575_500.0, 1e-14), "{}", s.q975);
    }

    #[test]
    fn quantile_and_interpolation() {
        assert!(quantile(&[], 0.5).is_nan());
        assert_eq!(quantile(&[7.0], 0.025), 7.0);
        assert_eq!(quantile(&[1.0, 3.0], 0.5), 2.0);
        let c = [(0.0, 0.0), (1.0, 2.0), (3.0, 0.0)];
        assert_eq!(interpolate(&c, 0.5), Some(1.0));
        assert_eq!(interpolate(&c, 2.0), Some(1.0));
        assert_eq!(interpolate(&c, 3.0), Some(0.0));
        assert_eq!(interpolate(&c, 3.5), None);
    }
}
