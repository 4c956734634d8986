//! Errors of the field generators: each names the offending input, its value and what is
//! admissible, so that a case-file author can fix it.

/// Everything that can go wrong when building or sampling a random field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldError {
    /// A scalar parameter is out of its admissible range.
    #[error("`{field}` = {value} is not admissible: expected {admissible}")]
    InvalidParameter {
        /// Name of the parameter, as in [`crate::FieldSpec`] (e.g. `correlation_length\[1\]`).
        field: &'static str,
        /// The value given.
        value: f64,
        /// The admissible values, in words.
        admissible: String,
    },
    /// The sampling box is not a box.
    #[error(
        "bounds along axis {axis}: min = {min}, max = {max}; expected finite values with min <= max"
    )]
    InvalidBounds {
        /// Axis 0, 1 or 2 (x, y, z).
        axis: usize,
        /// Lower bound given.
        min: f64,
        /// Upper bound given.
        max: f64,
    },
    /// A point has a NaN or infinite coordinate.
    #[error("point {index} = {point:?} has a non-finite coordinate")]
    NonFinitePoint {
        /// Index of the point in the slice passed.
        index: usize,
        /// The point.
        point: [f64; 3],
    },
    /// A point lies outside the sampling box (beyond a relative tolerance of 1e-9).
    #[error(
        "point {index} = {point:?} lies outside the field box {min:?} .. {max:?}; enlarge the bounds"
    )]
    PointOutsideBounds {
        /// Index of the point in the slice passed.
        index: usize,
        /// The point.
        point: [f64; 3],
        /// Box lower corner.
        min: [f64; 3],
        /// Box upper corner.
        max: [f64; 3],
    },
    /// The generator's grid would be too large for memory.
    #[error(
        "{generator} grid of {dims:?} = {cells} cells (about {bytes} bytes) exceeds the limit of \
         {limit} cells; increase the correlation length or shrink the box"
    )]
    GridTooLarge {
        /// `"poles"` or `"spectral"`.
        generator: &'static str,
        /// Grid points per axis (saturated at `u64::MAX`).
        dims: [u64; 3],
        /// Total grid cells (saturated).
        cells: u64,
        /// Estimated memory in bytes (saturated).
        bytes: u64,
        /// The limit in cells.
        limit: u64,
    },
    /// Statistics of an empty sample were requested.
    #[error("no values to compute statistics of")]
    EmptySample,
    /// A value of a sample is NaN or infinite.
    #[error("value {index} = {value} is not finite")]
    NonFiniteValue {
        /// Index of the value.
        index: usize,
        /// The value.
        value: f64,
    },
    /// The circulant embedding produced no positive eigenvalue (cannot happen for a valid
    /// correlation function; reported rather than panicking).
    #[error("spectral generator: the embedded correlation has no positive spectrum")]
    DegenerateSpectrum,
}

impl FieldError {
    pub(crate) fn invalid(field: &'static str, value: f64, admissible: String) -> Self {
        Self::InvalidParameter {
            field,
            value,
            admissible,
        }
    }
}
