//! Pictures for `ldem`, the lattice discrete element simulator of fracture in
//! quasi-brittle solids: the plots of the paper's Figs. 3 and 4 (stress-strain curves,
//! energies over time with the energy-balance residual on a second axis), size-effect plots
//! (points with error bars and fitted curves on log-log axes), and the cracked lattice of
//! Fig. 5 (oblique and side views, bars coloured by damage).
//!
//! Everything is returned in memory: SVG as a `String`, PNG as bytes. The caller writes
//! files. No system font is needed: the SVGs name the family [`style::FONT_FAMILY`]
//! (`"DejaVu Sans, sans-serif"`) and [`svg_to_png`] renders them with DejaVu Sans, embedded
//! in this crate (`fonts/DejaVuSans.ttf`, Bitstream Vera licence with public-domain DejaVu
//! changes, see `fonts/LICENSE-DejaVu.txt`).
//!
//! # Line plots
//!
//! ```
//! use ldem_plot::{LinePlot, LineStyle, Series, line_plot_svg, svg_to_png};
//!
//! let strain: Vec<f64> = (0..50).map(|i| i as f64 * 1e-5).collect();
//! let stress: Vec<f64> = strain.iter().map(|e| 3e10 * e * (-e / 2e-4_f64).exp()).collect();
//! let mut plot = LinePlot::new("Uniaxial tension", "strain ε [-]", "stress σ [Pa]");
//! plot.y2_label = Some("residual [J]".into());
//! let series = [
//!     Series::new("Y1", strain.clone(), stress.clone()),
//!     Series::new("Y1a", strain.clone(), stress.iter().map(|s| 0.9 * s).collect())
//!         .with_style(LineStyle::Dashed),
//! ];
//! let svg = line_plot_svg(&plot, &series).unwrap();
//! let png = svg_to_png(&svg).unwrap();
//! assert_eq!(&png[1..4], b"PNG");
//! ```
//!
//! Tick labels are short (`0.5`, `250`, `1e-4`, `2.5e7`). Non-finite values (and values
//! `<= 0` on a log axis) are skipped and break the line; a zero data range is widened; when
//! nothing at all is left to draw the functions return [`PlotError::NothingToPlot`]. Series
//! with [`YAxis::Right`] are drawn against a linear secondary axis on the right. Each series
//! gets the next colour of [`style::PALETTE`]; a legend is drawn, in the emptiest corner,
//! when more than one series has a label.
//!
//! # The cracked lattice
//!
//! ```
//! use ldem_plot::{LatticeView, lattice_svg};
//!
//! let nodes = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 1.0]];
//! let bars = [[0, 1], [1, 2]];
//! let damage = [0.0, 1.0];
//! let broken = [false, true];
//! let mut view = LatticeView::new(&nodes, &bars, &damage, &broken);
//! view.title = "final configuration".into();
//! let svg = lattice_svg(&view).unwrap();
//! assert!(svg.contains("class=\"bars broken\""));
//! ```
//!
//! Lattices with more than [`LatticeView::max_bars`] bars (default [`DEFAULT_MAX_BARS`])
//! show the bounding box and only their damaged bars, and say so in the caption.

pub mod compose;
pub mod error;
pub mod lattice;
pub mod line;
pub mod png;
pub mod style;
mod ticks;

pub use compose::stack_svgs;
pub use error::PlotError;
pub use lattice::{
    DEFAULT_MAX_BARS, LatticePicture, LatticeView, WholeLattice, lattice_picture, lattice_svg,
};
pub use line::{
    ErrorBar, Figure, Frame, LinePlot, LineStyle, Series, YAxis, error_bar_plot,
    error_bar_plot_svg, line_plot, line_plot_svg,
};
pub use png::svg_to_png;
