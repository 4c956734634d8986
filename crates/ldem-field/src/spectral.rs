//! The spectral generator: a stationary standard Gaussian field with correlation `rho`
//! (`docs/model.md` §6: a Gaussian field by circulant embedding, mapped to Weibull through
//! its CDF), by circulant embedding and FFT (Dietrich and Newsam 1997).
//!
//! # Grid
//!
//! Along each axis the nodes are `min[a] + i h_a` with `h_a = lc_a / 4`
//! ([`POINTS_PER_CORRELATION_LENGTH`]; the grid is uniform in the scaled coordinates
//! `x_a / lc_a` in which `rho` is isotropic). The periodic grid has `N_a` nodes, the
//! smallest 7-smooth number (fast FFT sizes) with `N_a h_a >= extent_a + R lc_a`, the
//! padding `R = 8` for the exponential and `R = 5` for the Gaussian correlation (more than
//! the `2 lc` that keeps the wrap-around away: a padding of only 2 lc leaves 4 % (exponential)
//! to 14 % (Gaussian) of the spectrum negative on small boxes, this one less than 1e-3 on the
//! cubes of 0 to 16 lc tried). Two nodes of the box at lag `d` carry the exact `rho(d)` when `d <= N h / 2`
//! (always the case when `extent <= R lc`) and otherwise the wrapped
//! `rho(N h - d) <= rho(R lc)`, i.e. `<= exp(-8) = 3.4e-4` (exponential) or `<= exp(-25)`
//! (Gaussian). The grid is refused above [`crate::MAX_GRID_CELLS`] cells (about 24 bytes
//! each at the peak).
//!
//! # Sampling
//!
//! 1. `c(i, j, k) = rho(s)` with `s` the scaled periodic lag `(min(i, N_x - i), ..) / 4`.
//! 2. Its 3D DFT (successive 1D FFTs along x, y, z) gives the eigenvalues `lambda_k` of the
//!    circulant covariance. Negative eigenvalues (the embedding of a non-periodic correlation
//!    need not be positive definite) are set to 0; [`SpectralField::clipped_fraction`]
//!    reports `sum |lambda_-| / sum |lambda|` (below 1e-3 with the padding above; 0 to
//!    rounding for boxes of a few lengths or more).
//! 3. `Z = DFT(sqrt(lambda_k / N) xi_k)` with `xi_k = a_k + i b_k`, `(a_k, b_k)` standard
//!    normal pairs drawn in flat-index order (`i` fastest) from the caller's stream. `Re Z`
//!    is a Gaussian field whose covariance `c_eff` is exactly the (clipped) circulant one;
//!    `Im Z` (an independent copy) is discarded.
//! 4. At a point, the 8 surrounding nodes are trilinearly interpolated and the result is
//!    divided by its exact standard deviation `sqrt(sum_c sum_c' w_c w_c' c_eff(c - c'))`
//!    (from the 8 values of `c_eff` at lags in `{0, 1}^3` nodes), so that every point is
//!    exactly standard normal, on and between nodes (plain interpolation would lower the
//!    variance between nodes, e.g. to `(1 + e^-0.25) / 2 = 0.89` mid-way along an axis
//!    for the exponential correlation).
//! 5. The Weibull value is `quantile(Phi(z))` ([`Weibull::quantile_of_normal`]).
//!
//! FFTs use rustfft's scalar planner (no run-time choice of SIMD kernels), so the same seed
//! gives the same bits on any machine whose `f64` arithmetic and `sin`/`cos` (FFT twiddles)
//! agree.

use core::f64::consts::PI;

use rand::Rng;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlannerScalar};

use crate::error::FieldError;
use crate::spec::{
    Bounds, Correlation, FieldSpec, checked_dims, locate, validate_bounds, validate_points,
};
use crate::streams::normal_pair;
use crate::weibull::Weibull;

/// Grid nodes per correlation length along each axis.
pub const POINTS_PER_CORRELATION_LENGTH: usize = 4;

/// Peak memory per grid cell: one `Complex<f64>` work array plus the `f64` field.
const BYTES_PER_CELL: u64 = 24;

/// A sampled spectral field.
#[derive(Debug, Clone, PartialEq)]
pub struct SpectralField {
    bounds: Bounds,
    mean: f64,
    correlation_length: [f64; 3],
    spacing: [f64; 3],
    dims: [usize; 3],
    /// `Re Z` on the periodic grid, flat index `i + N_x (j + N_y k)`.
    values: Vec<f64>,
    /// `c_eff` at node lags `(dx, dy, dz)` in `{0, 1}^3`, index `dx + 2 dy + 4 dz`.
    cov8: [f64; 8],
    clipped_fraction: f64,
    marginal: Option<Weibull>,
}

impl SpectralField {
    /// Generates the Gaussian field of `spec` over `bounds` from `rng`. With `spec.cv == 0`
    /// nothing is generated nor drawn: the field is the mean everywhere.
    pub fn generate<R: Rng + ?Sized>(
        spec: &FieldSpec,
        bounds: &Bounds,
        rng: &mut R,
    ) -> Result<Self, FieldError> {
        spec.validate()?;
        validate_bounds(bounds)?;
        let lc = spec.correlation_length;
        let ppl = POINTS_PER_CORRELATION_LENGTH as f64;
        let spacing = lc.map(|l| l / ppl);
        let mut field = Self {
            bounds: *bounds,
            mean: spec.mean,
            correlation_length: lc,
            spacing,
            dims: [0; 3],
            values: Vec::new(),
            cov8: [0.0; 8],
            clipped_fraction: 0.0,
            marginal: None,
        };
        if spec.cv == 0.0 {
            return Ok(field);
        }
        let marginal = Weibull::from_mean_cv(spec.mean, spec.cv)?;
        let reach = match spec.correlation {
            Correlation::Exponential => 8.0,
            Correlation::Gaussian => 5.0,
        };
        let (min, max) = bounds;
        // Node counts in grid units (h = lc / ppl).
        let raw: [f64; 3] = core::array::from_fn(|a| {
            let m = (max[a] - min[a]) / spacing[a];
            let pad = reach * ppl;
            libm::ceil(m + pad)
        });
        checked_dims("spectral", raw, BYTES_PER_CELL)?;
        let smooth = checked_dims("spectral", raw, BYTES_PER_CELL)?.map(next_7_smooth);
        let dims = checked_dims("spectral", smooth.map(|n| n as f64), BYTES_PER_CELL)?;
        let [nx, ny, nz] = dims;
        let n = nx * ny * nz;

        // 1. Correlation on the periodic grid.
        let sq: [Vec<f64>; 3] = core::array::from_fn(|a| {
            (0..dims[a])
                .map(|i| {
                    let m = i.min(dims[a] - i) as f64 / ppl;
                    m * m
                })
                .collect()
        });
        let mut buf = Vec::with_capacity(n);
        for k in 0..nz {
            for j in 0..ny {
                let syz = sq[1][j] + sq[2][k];
                for &sx in &sq[0] {
                    let s = libm::sqrt(sx + syz);
                    buf.push(Complex::new(spec.correlation.rho(s), 0.0));
                }
            }
        }
        // 2. Spectrum.
        let mut planner = FftPlannerScalar::<f64>::new();
        let ffts = [nx, ny, nz].map(|len| planner.plan_fft_forward(len));
        fft3(&mut buf, dims, &ffts);
        let cos: [Vec<f64>; 3] = core::array::from_fn(|a| {
            (0..dims[a])
                .map(|i| libm::cos(2.0 * PI * i as f64 / dims[a] as f64))
                .collect()
        });
        let (mut pos, mut neg) = (0.0, 0.0);
        let mut cov8 = [0.0; 8];
        let mut flat = 0;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let lam = buf[flat].re;
                    flat += 1;
                    if lam > 0.0 {
                        pos += lam;
                        let c = [cos[0][i], cos[1][j], cos[2][k]];
                        for (d, acc) in cov8.iter_mut().enumerate() {
                            let mut t = lam;
                            for (a, ca) in c.iter().enumerate() {
                                if (d >> a) & 1 == 1 {
                                    t *= ca;
                                }
                            }
                            *acc += t;
                        }
                    } else {
                        neg -= lam;
                    }
                }
            }
        }
        if !(pos > 0.0 && pos.is_finite()) {
            return Err(FieldError::DegenerateSpectrum);
        }
        let inv_n = 1.0 / n as f64;
        for c in &mut cov8 {
            *c *= inv_n;
        }
        // 3. Random spectral amplitudes, then the field.
        for z in buf.iter_mut() {
            let amp = libm::sqrt(z.re.max(0.0) * inv_n);
            let (a, b) = normal_pair(rng);
            *z = Complex::new(amp * a, amp * b);
        }
        fft3(&mut buf, dims, &ffts);
        field.values = buf.iter().map(|z| z.re).collect();
        field.dims = dims;
        field.cov8 = cov8;
        field.clipped_fraction = neg / (pos + neg);
        field.marginal = Some(marginal);
        Ok(field)
    }

    /// Nodes of the periodic grid along each axis (`[0; 3]` for a deterministic field).
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Node spacing `lc_a / 4` along each axis.
    pub fn spacing(&self) -> [f64; 3] {
        self.spacing
    }

    /// Position of node `(i, j, k)`: `min + (i, j, k) * h`; `None` outside the grid.
    pub fn node_position(&self, idx: [usize; 3]) -> Option<[f64; 3]> {
        if (0..3).any(|a| idx[a] >= self.dims[a]) {
            return None;
        }
        Some(core::array::from_fn(|a| {
            self.bounds.0[a] + idx[a] as f64 * self.spacing[a]
        }))
    }

    /// `sum |negative eigenvalues| / sum |eigenvalues|` of the embedding (0 when exact).
    pub fn clipped_fraction(&self) -> f64 {
        self.clipped_fraction
    }

    /// Covariance of the generated (un-normalised) node values at node lag `delta` in
    /// `{0, 1}^3`: `c_eff(delta)`; `c_eff(0)` is 1 up to the clipped spectrum.
    pub fn node_covariance(&self, delta: [bool; 3]) -> f64 {
        self.cov8[usize::from(delta[0]) + 2 * usize::from(delta[1]) + 4 * usize::from(delta[2])]
    }

    /// The Weibull marginal (`None` for a deterministic field).
    pub fn marginal(&self) -> Option<Weibull> {
        self.marginal
    }

    /// The standard normal value at `p` (variance-normalised trilinear interpolation; points
    /// outside the grid are clamped onto it). 0 for a deterministic field.
    pub fn gaussian(&self, p: [f64; 3]) -> f64 {
        if self.values.is_empty() {
            return 0.0;
        }
        let loc: [(usize, f64); 3] =
            core::array::from_fn(|a| locate(p[a], self.bounds.0[a], self.spacing[a], self.dims[a]));
        let [nx, ny, _] = self.dims;
        let mut sum = 0.0;
        for corner in 0..8usize {
            let mut w = 1.0;
            let mut idx = [0usize; 3];
            for a in 0..3 {
                let (i, f) = loc[a];
                let up = (corner >> a) & 1 == 1;
                w *= if up { f } else { 1.0 - f };
                idx[a] = i + usize::from(up);
            }
            if w != 0.0 {
                sum += w * self.values[idx[0] + nx * (idx[1] + ny * idx[2])];
            }
        }
        // Variance of the interpolant: sum over lag patterns delta of c_eff(delta) times
        // prod_a s_a(delta_a), s(0) = f^2 + (1-f)^2, s(1) = 2 f (1-f).
        let s: [[f64; 2]; 3] =
            loc.map(|(_, f)| [f * f + (1.0 - f) * (1.0 - f), 2.0 * f * (1.0 - f)]);
        let mut var = 0.0;
        for (d, c) in self.cov8.iter().enumerate() {
            var += c * s[0][d & 1] * s[1][(d >> 1) & 1] * s[2][(d >> 2) & 1];
        }
        if var > 0.0 {
            sum / libm::sqrt(var)
        } else {
            0.0
        }
    }

    /// The field value at `p`: `quantile(Phi(gaussian(p)))`, or the mean if deterministic.
    pub fn evaluate(&self, p: [f64; 3]) -> f64 {
        match &self.marginal {
            Some(w) => w.quantile_of_normal(self.gaussian(p)),
            None => self.mean,
        }
    }

    /// Values at `points`, after checking they are finite and inside the box.
    pub fn sample(&self, points: &[[f64; 3]]) -> Result<Vec<f64>, FieldError> {
        validate_points(points, &self.bounds, &self.correlation_length)?;
        // In parallel: each value depends on its point alone, and the values come back in
        // the points' order (the same values on any number of threads).
        use rayon::prelude::*;
        Ok(points.par_iter().map(|&p| self.evaluate(p)).collect())
    }
}

/// Smallest `m >= n` whose prime factors are all in {2, 3, 5, 7} (`n >= 1`).
fn next_7_smooth(n: usize) -> usize {
    let mut m = n.max(1);
    loop {
        let mut r = m;
        for p in [2, 3, 5, 7] {
            while r.is_multiple_of(p) {
                r /= p;
            }
        }
        if r == 1 {
            return m;
        }
        m += 1;
    }
}

/// In-place 3D forward DFT of `buf` (flat index `i + nx (j + ny k)`) by 1D FFTs along x, y,
/// then z; `ffts` are the plans of lengths `dims`.
fn fft3(buf: &mut [Complex<f64>], dims: [usize; 3], ffts: &[std::sync::Arc<dyn Fft<f64>>; 3]) {
    let [nx, ny, nz] = dims;
    let scratch_len = ffts
        .iter()
        .map(|f| f.get_inplace_scratch_len())
        .max()
        .unwrap_or(0);
    let mut scratch = vec![Complex::new(0.0, 0.0); scratch_len];
    // x: rows are contiguous.
    ffts[0].process_with_scratch(buf, &mut scratch);
    // y: transpose each xy slab so that y lines are contiguous.
    let mut lines = vec![Complex::new(0.0, 0.0); nx * ny.max(nz)];
    for slab in buf.chunks_exact_mut(nx * ny) {
        let t = &mut lines[..nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                t[i * ny + j] = slab[j * nx + i];
            }
        }
        ffts[1].process_with_scratch(t, &mut scratch);
        for j in 0..ny {
            for i in 0..nx {
                slab[j * nx + i] = t[i * ny + j];
            }
        }
    }
    // z: gather the xz plane of each j.
    for j in 0..ny {
        let t = &mut lines[..nx * nz];
        for k in 0..nz {
            let row = nx * (j + ny * k);
            for i in 0..nx {
                t[i * nz + k] = buf[row + i];
            }
        }
        ffts[2].process_with_scratch(t, &mut scratch);
        for k in 0..nz {
            let row = nx * (j + ny * k);
            for i in 0..nx {
                buf[row + i] = t[i * nz + k];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::Generator;
    use crate::streams::{Purpose, Streams};

    fn spec(cv: f64, lc: f64, correlation: Correlation) -> FieldSpec {
        FieldSpec::isotropic(5.0, cv, lc, Generator::Spectral, correlation)
    }

    #[test]
    fn smooth_sizes() {
        assert_eq!(next_7_smooth(88), 90);
        assert_eq!(next_7_smooth(64), 64);
        assert_eq!(next_7_smooth(11), 12);
        assert_eq!(next_7_smooth(0), 1);
    }

    #[test]
    fn fft3_matches_direct_dft() {
        let dims = [4usize, 3, 5];
        let n = 60;
        let mut rng = Streams::new(9).stream(Purpose::Other(1));
        let x: Vec<Complex<f64>> = (0..n)
            .map(|_| {
                let (a, b) = normal_pair(&mut rng);
                Complex::new(a, b)
            })
            .collect();
        let mut planner = FftPlannerScalar::<f64>::new();
        let ffts = dims.map(|len| planner.plan_fft_forward(len));
        let mut y = x.clone();
        fft3(&mut y, dims, &ffts);
        for (q, yq) in y.iter().enumerate() {
            let kq = [q % 4, (q / 4) % 3, q / 12];
            let mut s = Complex::new(0.0, 0.0);
            for (p, xp) in x.iter().enumerate() {
                let kp = [p % 4, (p / 4) % 3, p / 12];
                let ph: f64 = (0..3)
                    .map(|a| (kq[a] * kp[a]) as f64 / dims[a] as f64)
                    .sum::<f64>();
                s += xp * Complex::from_polar(1.0, -2.0 * PI * ph);
            }
            // Tolerance 1e-12: 60-term sums of unit-size values, rounding ~1e-15 each.
            assert!((s - yq).norm() < 1e-12, "bin {q}");
        }
    }

    /// Per realization `r` in `0..reals` (seed 2024, realization streams): the node
    /// covariance estimate `C(0) = mean z^2` and the sample correlations
    /// `C(L) / C(0)`, `C(L) = mean z(p) z(p + L e_a)` over box nodes and the three axes, for
    /// the node lags `lags\[1..\]` (`lags\[0\]` must be 0). Also the largest clipped fraction.
    fn lag_estimates(corr: Correlation, lags: &[usize], reals: u32) -> (Vec<Vec<f64>>, f64) {
        let m = 16 * POINTS_PER_CORRELATION_LENGTH; // box of 16 lc: m + 1 nodes per axis
        let bounds = ([0.0; 3], [16.0; 3]);
        let s = spec(0.2, 1.0, corr);
        let streams = Streams::new(2024);
        let mut clipped: f64 = 0.0;
        let mut out = Vec::new();
        for r in 0..reals {
            let mut rng = streams.realization(r).stream(Purpose::FractureEnergy);
            let f = SpectralField::generate(&s, &bounds, &mut rng).unwrap();
            clipped = clipped.max(f.clipped_fraction());
            let w = m + 1;
            let mut z = vec![0.0; w * w * w];
            for k in 0..w {
                for j in 0..w {
                    for i in 0..w {
                        z[i + w * (j + w * k)] = f.gaussian(f.node_position([i, j, k]).unwrap());
                    }
                }
            }
            let at = |i: usize, j: usize, k: usize| z[i + w * (j + w * k)];
            let mut c = Vec::new();
            for &lag in lags {
                let (mut acc, mut cnt) = (0.0, 0usize);
                for k in 0..w {
                    for j in 0..w {
                        for i in 0..w {
                            let v = at(i, j, k);
                            if i + lag < w {
                                acc += v * at(i + lag, j, k);
                                cnt += 1;
                            }
                            if j + lag < w {
                                acc += v * at(i, j + lag, k);
                                cnt += 1;
                            }
                            if k + lag < w {
                                acc += v * at(i, j, k + lag);
                                cnt += 1;
                            }
                        }
                    }
                }
                c.push(acc / cnt as f64);
            }
            let c0 = c[0];
            out.push(
                c.iter()
                    .enumerate()
                    .map(|(l, &x)| if l == 0 { x } else { x / c0 })
                    .collect(),
            );
        }
        (out, clipped)
    }

    /// Checks the mean over realizations of each estimate against `target(lag)` within
    /// 4 standard errors, the SE being estimated from the spread between the (independent)
    /// realizations; also checks that this SE is small enough for the test to discriminate
    /// (below `max_se`).
    fn check_lags(corr: Correlation, target: impl Fn(f64) -> f64, max_se: f64) {
        let lags = [0, 2, 4, 8]; // 0, lc/2, lc, 2 lc
        let reals = 12;
        let (est, clipped) = lag_estimates(corr, &lags, reals);
        // The embedding is nearly exact with the padding used (the grid covariance is rho
        // up to the clipped spectrum).
        assert!(clipped < 1e-3, "clipped fraction {clipped}");
        let r = f64::from(reals);
        for (l, &lag) in lags.iter().enumerate() {
            let v: Vec<f64> = est.iter().map(|e| e[l]).collect();
            let mean = v.iter().sum::<f64>() / r;
            let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (r - 1.0);
            let se = (var / r).sqrt();
            let want = target(lag as f64 / 4.0);
            assert!(se < max_se, "{corr:?} lag {lag}: SE {se} too large to test");
            assert!(
                (mean - want).abs() < 4.0 * se,
                "{corr:?} lag {lag}: {mean} vs {want} (SE {se})"
            );
        }
    }

    #[test]
    fn exponential_correlation_at_lags() {
        // Target rho = exp(-r / lc) at r = 0, lc/2, lc, 2 lc (C(0) against 1, the others as
        // sample correlations). SE cap 0.015: by Isserlis the variance of C(0) over one box is
        // about 2 * 64 pi / 65^3 (SE 0.036 per realization, 0.010 over 12); the ratios are
        // more precise.
        check_lags(Correlation::Exponential, |s| libm::exp(-s), 0.015);
    }

    #[test]
    fn gaussian_correlation_at_lags() {
        // Target rho = exp(-(r / lc)^2). SE cap 0.015 as above (sum rho^2 per lc^3 is
        // 64 (pi/2)^(3/2) = 126 < 64 pi).
        check_lags(Correlation::Gaussian, |s| libm::exp(-s * s), 0.015);
    }

    #[test]
    fn unit_variance_between_nodes_and_weibull_marginal() {
        // Points at cell centres (the worst case of interpolation: without the variance
        // normalisation E z^2 would be about 0.75 there) over 8 realizations.
        let lc = 1.0;
        let bounds = ([0.0; 3], [12.0; 3]);
        let s = spec(0.3, lc, Correlation::Exponential);
        let h = lc / 4.0;
        let n = 48; // cells per axis in the box
        let pts: Vec<[f64; 3]> = (0..n * n * n)
            .map(|q| {
                let (i, j, k) = (q % n, (q / n) % n, q / (n * n));
                [
                    (i as f64 + 0.5) * h,
                    (j as f64 + 0.5) * h,
                    (k as f64 + 0.5) * h,
                ]
            })
            .collect();
        let reals = 8;
        let (mut z2, mut all) = (0.0, Vec::new());
        for r in 0..reals {
            let mut rng = Streams::new(77)
                .realization(r)
                .stream(Purpose::YoungModulus);
            let f = SpectralField::generate(&s, &bounds, &mut rng).unwrap();
            z2 += pts.iter().map(|&p| f.gaussian(p).powi(2)).sum::<f64>() / pts.len() as f64;
            all.extend(f.sample(&pts).unwrap());
        }
        z2 /= f64::from(reals);
        // SE of mean z^2: sqrt(2 sum rho^2 / M) with sum rho^2 = 64 pi per lc^3 over a box
        // of 1728 lc^3: sqrt(2 pi / 1728) = 0.060 per realization, 0.021 over 8.
        // Tolerance 0.085 = 4 SE (and far from the 0.75 of plain interpolation).
        assert!((z2 - 1.0).abs() < 0.085, "E z^2 = {z2}");
        let st = crate::FieldStats::new(&all).unwrap();
        // SE of the mean of z: sqrt(sum rho / M) = sqrt(8 pi / 1728) = 0.12 per
        // realization, 0.043 over 8; relative SE of the Weibull mean ~ CV * 0.043 = 0.013.
        // Tolerance 0.05 relative (4 SE). The sample CV has a similar SE (~0.012 absolute
        // from the same effective sample of ~550 independent values): tolerance 0.05.
        assert!((st.mean / 5.0 - 1.0).abs() < 0.05, "mean {}", st.mean);
        assert!((st.cv - 0.3).abs() < 0.05, "cv {}", st.cv);
        assert!(st.min > 0.0);
    }

    #[test]
    fn flat_box_and_huge_box() {
        let mut rng = Streams::new(1).stream(Purpose::Density);
        let s = spec(0.2, 0.5, Correlation::Exponential);
        let f = SpectralField::generate(&s, &([0.0; 3], [4.0, 4.0, 0.0]), &mut rng).unwrap();
        // Flat axis: 0 + 8 lc of padding = 32 nodes (2^5); x, y: 8 lc + 8 lc = 64 nodes.
        assert_eq!(f.dims(), [64, 64, 32]);
        assert!(f.clipped_fraction() < 1e-3, "{}", f.clipped_fraction());
        // A box smaller than lc: still a nearly exact embedding.
        for corr in [Correlation::Exponential, Correlation::Gaussian] {
            let g = SpectralField::generate(&spec(0.2, 2.0, corr), &([0.0; 3], [1.0; 3]), &mut rng)
                .unwrap();
            assert!(
                g.clipped_fraction() < 1e-3,
                "{corr:?}: {}",
                g.clipped_fraction()
            );
            // c_eff(0) is 1 up to the clipped spectrum; tolerance 2e-3 = twice the clip bound.
            assert!((g.node_covariance([false; 3]) - 1.0).abs() < 2e-3);
        }
        let v = f.sample(&[[1.0, 2.0, 0.0], [4.0, 4.0, 0.0]]).unwrap();
        assert!(v.iter().all(|x| x.is_finite() && *x > 0.0));
        let e = SpectralField::generate(&s, &([0.0; 3], [1000.0; 3]), &mut rng).unwrap_err();
        assert!(
            matches!(
                e,
                FieldError::GridTooLarge {
                    generator: "spectral",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("bytes"));
    }
}
