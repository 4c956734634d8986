//! Sample statistics of a sampled field (for `ldem check` reports), with a fixed summation
//! order (index order, Neumaier-compensated), so the same values give the same statistics.

use crate::error::FieldError;

/// Statistics of a sample of field values.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldStats {
    /// Number of values.
    pub count: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (divisor `count - 1`; 0 for a single value).
    pub std_dev: f64,
    /// Coefficient of variation `std_dev / mean` (infinite or NaN when the mean is 0).
    pub cv: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    values: Vec<f64>,
}

impl FieldStats {
    /// Statistics of `values` (non-empty, all finite).
    pub fn new(values: &[f64]) -> Result<Self, FieldError> {
        if values.is_empty() {
            return Err(FieldError::EmptySample);
        }
        if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(FieldError::NonFiniteValue { index, value });
        }
        let n = values.len() as f64;
        let mean = neumaier(values.iter().copied()) / n;
        let ss = neumaier(values.iter().map(|v| (v - mean) * (v - mean)));
        let std_dev = if values.len() > 1 {
            libm::sqrt(ss / (n - 1.0))
        } else {
            0.0
        };
        // The extremes and the counts below without sorting (a sort of a field of 12 M values
        // took a second and a half of the case's preparation); the values are finite.
        let min = values.iter().copied().fold(f64::INFINITY, f64::min);
        let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Ok(Self {
            count: values.len(),
            mean,
            std_dev,
            cv: std_dev / mean,
            min,
            max,
            values: values.to_vec(),
        })
    }

    /// Number of values strictly below `q`.
    pub fn count_below(&self, q: f64) -> usize {
        self.values.iter().filter(|&&v| v < q).count()
    }

    /// Number of values strictly above `q`.
    pub fn count_above(&self, q: f64) -> usize {
        self.values.iter().filter(|&&v| v > q).count()
    }
}

/// Neumaier-compensated sum, in iteration order.
fn neumaier(values: impl Iterator<Item = f64>) -> f64 {
    let (mut sum, mut comp) = (0.0f64, 0.0f64);
    for v in values {
        let t = sum + v;
        if sum.abs() >= v.abs() {
            comp += (sum - t) + v;
        } else {
            comp += (v - t) + sum;
        }
        sum = t;
    }
    sum + comp
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_sample() {
        let s = FieldStats::new(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap();
        assert_eq!(s.count, 8);
        // Exact in binary: mean 5, sum of squares 32, sample variance 32/7.
        assert_eq!(s.mean, 5.0);
        // Tolerance 1e-15: one sqrt and one division.
        assert!((s.std_dev - (32.0f64 / 7.0).sqrt()).abs() < 1e-15);
        assert!((s.cv - (32.0f64 / 7.0).sqrt() / 5.0).abs() < 1e-15);
        assert_eq!((s.min, s.max), (2.0, 9.0));
        assert_eq!(s.count_below(4.0), 1);
        assert_eq!(s.count_below(4.5), 4);
        assert_eq!(s.count_above(5.0), 2);
        assert_eq!(s.count_above(1.0), 8);
        assert_eq!(s.count_above(9.0), 0);
    }

    #[test]
    fn compensated_sum_and_errors() {
        // 1e16 + 1 + ... : naive summation would lose the ones.
        let mut v = vec![1e16];
        v.extend(std::iter::repeat_n(1.0, 1000));
        v.push(-1e16);
        assert_eq!(neumaier(v.iter().copied()), 1000.0);
        assert_eq!(FieldStats::new(&[]), Err(FieldError::EmptySample));
        assert!(matches!(
            FieldStats::new(&[1.0, f64::NAN]),
            Err(FieldError::NonFiniteValue { index: 1, .. })
        ));
        let one = FieldStats::new(&[3.0]).unwrap();
        assert_eq!((one.std_dev, one.cv), (0.0, 0.0));
    }
}
