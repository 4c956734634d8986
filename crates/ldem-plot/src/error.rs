//! The error type of the crate.

/// Everything that can go wrong while making a picture.
///
/// Bad input never panics: it is reported as one of these variants.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    /// No finite (and, on a log axis, positive) data point was left to draw.
    #[error("nothing to plot: {0}")]
    NothingToPlot(String),
    /// A series has x and y vectors of different lengths.
    #[error("series `{label}`: x has {x_len} values but y has {y_len}")]
    LengthMismatch {
        /// Label of the offending series.
        label: String,
        /// Length of its x vector.
        x_len: usize,
        /// Length of its y vector.
        y_len: usize,
    },
    /// The requested picture size is zero, too small or too large.
    #[error("invalid picture size {width}x{height} (allowed {min}..={max} pixels per side)")]
    InvalidSize {
        /// Requested width in pixels.
        width: u32,
        /// Requested height in pixels.
        height: u32,
        /// Smallest allowed side.
        min: u32,
        /// Largest allowed side.
        max: u32,
    },
    /// Input that is inconsistent in some other way (bar index out of range, NaN coordinate...).
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The plotting library failed while drawing.
    #[error("drawing failed: {0}")]
    Draw(String),
    /// The SVG given to [`crate::svg_to_png`] could not be parsed.
    #[error("SVG could not be parsed: {0}")]
    Svg(String),
    /// The rendered picture could not be encoded as PNG.
    #[error("PNG encoding failed: {0}")]
    Png(String),
}
