//! Line plots (stress-strain curves, energies over time) and error-bar plots (size effect),
//! drawn with plotters' SVG backend.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::PlotError;
use crate::style::{self, FONT_FAMILY, GRID, GRID_LIGHT, INK, Rgb};
use crate::ticks::{Axis, from_plot, to_plot};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LineStyle {
    /// A continuous line through the points (broken where a value is not finite).
    #[default]
    Solid,
    /// A dashed line through the points.
    Dashed,
    /// A filled circle at each point, no line.
    Points,
}

/// Which vertical axis a series belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum YAxis {
    /// The main axis, on the left.
    #[default]
    Left,
    /// The secondary axis, on the right (always linear), e.g. for an energy-balance residual.
    Right,
}

/// One curve: paired `x` and `y` values in data units.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend text (the legend is shown when more than one series or group has a label).
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates; must have the same length as `x`.
    pub y: Vec<f64>,
    /// How it is drawn.
    pub style: LineStyle,
    /// Against which axis it is drawn.
    pub axis: YAxis,
}

impl Series {
    /// A solid series on the left axis.
    pub fn new(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Series {
            label: label.into(),
            x,
            y,
            style: LineStyle::Solid,
            axis: YAxis::Left,
        }
    }

    /// The same series drawn with `style`.
    pub fn with_style(mut self, style: LineStyle) -> Self {
        self.style = style;
        self
    }

    /// The same series against the right-hand axis.
    pub fn on_right(mut self) -> Self {
        self.axis = YAxis::Right;
        self
    }
}

/// Title, axis labels (with units, e.g. `"strain ε \[-\]"`), size and axis scales of a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct LinePlot {
    /// Title above the plot; empty for none.
    pub title: String,
    /// Label of the horizontal axis, with its unit.
    pub x_label: String,
    /// Label of the left vertical axis, with its unit (drawn rotated).
    pub y_label: String,
    /// Label of the right vertical axis, used when a series has [`YAxis::Right`].
    pub y2_label: Option<String>,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Logarithmic horizontal axis (values `<= 0` are skipped).
    pub log_x: bool,
    /// Logarithmic left vertical axis (values `<= 0` are skipped).
    pub log_y: bool,
}

impl LinePlot {
    /// An 800 x 500 plot with linear axes.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        LinePlot {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            y2_label: None,
            width: 800,
            height: 500,
            log_x: false,
            log_y: false,
        }
    }
}

/// A measured point with its spread, e.g. mean nominal strength of a size with min/max or
/// ± one standard deviation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorBar {
    /// Abscissa (e.g. specimen size).
    pub x: f64,
    /// Central value, drawn as a filled circle.
    pub y: f64,
    /// Lower end of the bar.
    pub y_low: f64,
    /// Upper end of the bar.
    pub y_high: f64,
}

/// A drawn plot: the SVG text plus where its data area lies, so a caller can place
/// annotations or check the drawing.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// The SVG document.
    pub svg: String,
    /// Pixel position and data ranges of the plotting area.
    pub frame: Frame,
}

/// The plotting area of a [`Figure`]: its pixel rectangle and the data ranges of its axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Pixel column of the left end of the horizontal axis.
    pub left: f64,
    /// Pixel column of the right end of the horizontal axis.
    pub right: f64,
    /// Pixel row of the top of the vertical axes.
    pub top: f64,
    /// Pixel row of the bottom of the vertical axes.
    pub bottom: f64,
    /// Horizontal data range `(min, max)` (data units, also on a log axis).
    pub x_range: (f64, f64),
    /// Left vertical data range.
    pub y_range: (f64, f64),
    /// Right vertical data range, when a series uses the right axis.
    pub y2_range: Option<(f64, f64)>,
    /// Horizontal axis is logarithmic.
    pub log_x: bool,
    /// Left vertical axis is logarithmic.
    pub log_y: bool,
}

impl Frame {
    /// The pixel position of the data point `(x, y)` on `axis`; `None` when it cannot be
    /// drawn (not finite, or not positive on a log axis).
    pub fn to_pixel(&self, x: f64, y: f64, axis: YAxis) -> Option<(f64, f64)> {
        let (yr, ylog) = match (axis, self.y2_range) {
            (YAxis::Right, Some(r)) => (r, false),
            _ => (self.y_range, self.log_y),
        };
        let px = to_plot(x, self.log_x)?;
        let py = to_plot(y, ylog)?;
        let (x0, x1) = (
            to_plot(self.x_range.0, self.log_x)?,
            to_plot(self.x_range.1, self.log_x)?,
        );
        let (y0, y1) = (to_plot(yr.0, ylog)?, to_plot(yr.1, ylog)?);
        Some(self.map_plot(px, py, (x0, x1), (y0, y1)))
    }

    /// Maps plot-space coordinates (log10 already applied) to pixels.
    fn map_plot(&self, px: f64, py: f64, xr: (f64, f64), yr: (f64, f64)) -> (f64, f64) {
        (
            self.left + (px - xr.0) / (xr.1 - xr.0) * (self.right - self.left),
            self.bottom + (py - yr.0) / (yr.1 - yr.0) * (self.top - self.bottom),
        )
    }
}

/// Draws `series` as an SVG line plot.
///
/// Non-finite points (and points `<= 0` on a log axis) are skipped, a line is broken there.
/// Series without any drawable point are left out (also from the legend). Errors: no drawable
/// point at all, `x`/`y` of different lengths, a size outside 64..=16384 pixels.
pub fn line_plot_svg(plot: &LinePlot, series: &[Series]) -> Result<String, PlotError> {
    line_plot(plot, series).map(|f| f.svg)
}

/// Like [`line_plot_svg`], also returning the [`Frame`] of the plotting area.
pub fn line_plot(plot: &LinePlot, series: &[Series]) -> Result<Figure, PlotError> {
    render(plot, series, &[])
}

/// Draws groups of points with error bars (each group one colour and one legend entry,
/// e.g. one per material or boundary condition) and fitted `curves` (e.g. Bažant's size-effect
/// law), typically with `log_x` and `log_y` set. Curves take the colours after the groups'.
///
/// A bar whose lower end is `<= 0` on a log axis is drawn down to the bottom of the axis.
pub fn error_bar_plot_svg(
    plot: &LinePlot,
    points: &[(String, Vec<ErrorBar>)],
    curves: &[Series],
) -> Result<String, PlotError> {
    error_bar_plot(plot, points, curves).map(|f| f.svg)
}

/// Like [`error_bar_plot_svg`], also returning the [`Frame`] of the plotting area.
pub fn error_bar_plot(
    plot: &LinePlot,
    points: &[(String, Vec<ErrorBar>)],
    curves: &[Series],
) -> Result<Figure, PlotError> {
    render(plot, curves, points)
}

/// A series cut into drawable runs, in plot space.
struct Prepared<'a> {
    label: &'a str,
    colour: Rgb,
    style: LineStyle,
    axis: YAxis,
    runs: Vec<Vec<(f64, f64)>>,
}

/// One error bar in plot space; `None` where a value cannot be drawn.
#[derive(Clone, Copy)]
struct BarPt {
    x: f64,
    y: Option<f64>,
    lo: Option<f64>,
    hi: Option<f64>,
}

/// An error-bar group in plot space.
struct PreparedBars<'a> {
    label: &'a str,
    colour: Rgb,
    bars: Vec<BarPt>,
}

fn prepare_series<'a>(plot: &LinePlot, s: &'a Series, colour: Rgb) -> Prepared<'a> {
    let ylog = plot.log_y && s.axis == YAxis::Left;
    let mut runs = Vec::new();
    let mut run = Vec::new();
    for (&x, &y) in s.x.iter().zip(&s.y) {
        match (to_plot(x, plot.log_x), to_plot(y, ylog)) {
            (Some(px), Some(py)) => run.push((px, py)),
            _ => {
                if !run.is_empty() {
                    runs.push(std::mem::take(&mut run));
                }
            }
        }
    }
    if !run.is_empty() {
        runs.push(run);
    }
    if s.style == LineStyle::Points {
        runs = vec![runs.concat()];
        runs.retain(|r| !r.is_empty());
    }
    Prepared {
        label: &s.label,
        colour,
        style: s.style,
        axis: s.axis,
        runs,
    }
}

fn prepare_bars<'a>(
    plot: &LinePlot,
    label: &'a str,
    bars: &[ErrorBar],
    colour: Rgb,
) -> PreparedBars<'a> {
    let bars = bars
        .iter()
        .filter_map(|b| {
            let x = to_plot(b.x, plot.log_x)?;
            let (lo, hi) = if b.y_low <= b.y_high {
                (b.y_low, b.y_high)
            } else {
                (b.y_high, b.y_low)
            };
            let y = to_plot(b.y, plot.log_y);
            let lo = to_plot(lo, plot.log_y);
            let hi = to_plot(hi, plot.log_y);
            (y.is_some() || hi.is_some()).then_some(BarPt { x, y, lo, hi })
        })
        .collect();
    PreparedBars {
        label,
        colour,
        bars,
    }
}

fn draw_err<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> PlotError {
    PlotError::Draw(e.to_string())
}

fn colour(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

fn min_max(it: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    it.fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((a, b)) => Some((a.min(v), b.max(v))),
    })
}

fn render(
    plot: &LinePlot,
    series: &[Series],
    groups: &[(String, Vec<ErrorBar>)],
) -> Result<Figure, PlotError> {
    style::check_size(plot.width, plot.height)?;
    for s in series {
        if s.x.len() != s.y.len() {
            return Err(PlotError::LengthMismatch {
                label: s.label.clone(),
                x_len: s.x.len(),
                y_len: s.y.len(),
            });
        }
    }
    let bars: Vec<PreparedBars> = groups
        .iter()
        .enumerate()
        .map(|(i, (l, b))| prepare_bars(plot, l, b, style::series_colour(i)))
        .filter(|g| !g.bars.is_empty())
        .collect();
    let lines: Vec<Prepared> = series
        .iter()
        .enumerate()
        .map(|(i, s)| prepare_series(plot, s, style::series_colour(groups.len() + i)))
        .filter(|p| !p.runs.is_empty())
        .collect();
    if lines.is_empty() && bars.is_empty() {
        return Err(PlotError::NothingToPlot(format!(
            "no finite{} data point in {} series and {} error-bar groups",
            if plot.log_x || plot.log_y {
                " (and positive, on a log axis)"
            } else {
                ""
            },
            series.len(),
            groups.len()
        )));
    }

    // ranges in plot space
    let pts = |axis: YAxis| {
        lines
            .iter()
            .filter(move |p| p.axis == axis)
            .flat_map(|p| p.runs.iter().flatten().copied())
    };
    let bar_x = bars.iter().flat_map(|g| g.bars.iter().map(|b| b.x));
    let bar_y = bars
        .iter()
        .flat_map(|g| g.bars.iter().flat_map(|b| [b.y, b.lo, b.hi]).flatten());
    let xr = min_max(
        pts(YAxis::Left)
            .chain(pts(YAxis::Right))
            .map(|p| p.0)
            .chain(bar_x),
    )
    .ok_or_else(|| PlotError::NothingToPlot("no x value".into()))?;
    let left = min_max(pts(YAxis::Left).map(|p| p.1).chain(bar_y));
    let right = min_max(pts(YAxis::Right).map(|p| p.1));
    let has_right = right.is_some();
    for (lo, hi) in [Some(xr), left, right].into_iter().flatten() {
        if !(hi - lo).is_finite() {
            return Err(PlotError::InvalidInput(format!(
                "data range {lo:e}..{hi:e} is too large to draw"
            )));
        }
    }

    let nx = ((plot.width.saturating_sub(160)) / 90).max(2) as usize;
    let ny = ((plot.height.saturating_sub(120)) / 55).max(2) as usize;
    let xa = Axis::new(xr.0, xr.1, plot.log_x, nx);
    let (ya, y2a) = match (left, right) {
        (Some(l), Some(r)) => (
            Axis::new(l.0, l.1, plot.log_y, ny),
            Axis::new(r.0, r.1, false, ny),
        ),
        (Some(l), None) => {
            let a = Axis::new(l.0, l.1, plot.log_y, ny);
            (a.clone(), a)
        }
        (None, Some(r)) => {
            let a = Axis::new(r.0, r.1, false, ny);
            (a.clone(), a)
        }
        (None, None) => unreachable!("checked above: something to plot"),
    };
    // a left axis that only mirrors right-hand data is linear, whatever log_y says
    let log_y_left = ya.log;

    let draw = |legend: Legend| -> Result<(String, Frame, bool), PlotError> {
        let mut svg = String::new();
        let (frame, free) = {
            let root =
                SVGBackend::with_string(&mut svg, (plot.width, plot.height)).into_drawing_area();
            root.fill(&WHITE).map_err(draw_err)?;
            let r = draw_chart(
                &root, plot, &xa, &ya, &y2a, has_right, log_y_left, &lines, &bars, legend,
            )?;
            root.present().map_err(draw_err)?;
            r
        };
        Ok((svg, frame, free))
    };
    let (mut svg, mut frame, free) = draw(Legend::InCorner)?;
    if !free {
        // Every corner holds data under the legend: draw again with the legend in a margin
        // right of the axes.
        let labels = lines
            .iter()
            .map(|s| s.label)
            .chain(bars.iter().map(|g| g.label));
        let width = legend_width(labels);
        (svg, frame, _) = draw(Legend::Right(width.min(plot.width / 2)))?;
    }
    Ok(Figure { svg, frame })
}

/// Where a plot's legend goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Legend {
    /// Inside the axes, in the corner with the fewest data points.
    InCorner,
    /// In a margin of this many pixels right of the axes (and of a right-hand axis).
    Right(u32),
}

/// Rough width in pixels of a label of `chars` characters at SVG font size `px`.
fn text_width(chars: usize, px: f64) -> u32 {
    (chars as f64 * px * 0.62).ceil() as u32
}

#[allow(clippy::too_many_arguments)]
fn draw_chart(
    root: &DrawingArea<SVGBackend, Shift>,
    plot: &LinePlot,
    xa: &Axis,
    ya: &Axis,
    y2a: &Axis,
    has_right: bool,
    log_y_left: bool,
    lines: &[Prepared],
    bars: &[PreparedBars],
    legend: Legend,
) -> Result<(Frame, bool), PlotError> {
    // plotters writes font-size = size / 1.24 into the SVG
    let tick_font = (FONT_FAMILY, 16).into_font().color(&colour(INK));
    let desc_font = (FONT_FAMILY, 18).into_font().color(&colour(INK));
    let title_font = (FONT_FAMILY, 24).into_font().color(&colour(INK));

    let mut builder = ChartBuilder::on(root);
    if !plot.title.trim().is_empty() {
        builder.caption(&plot.title, title_font);
    }
    let left_area = text_width(ya.max_label_chars(), TICK_PX) + 40;
    let right_area = text_width(y2a.max_label_chars(), TICK_PX) + 40;
    builder
        .margin(14)
        .margin_right(
            if has_right { 16 } else { 28 }
                + match legend {
                    Legend::InCorner => 0,
                    Legend::Right(w) => w + 12,
                },
        )
        .x_label_area_size(52)
        .y_label_area_size(left_area);
    if has_right {
        builder.right_y_label_area_size(right_area);
    }
    let spec = |a: &Axis| a.coord();
    let chart = builder
        .build_cartesian_2d(spec(xa), spec(ya))
        .map_err(draw_err)?;
    // plotters maps the primary axes onto pixels x0..=x1-1 and y1-1..=y0 but the secondary
    // ones onto x0..=x1 and y1..=y0; stretch the secondary ranges by one pixel so that both
    // put a value on the same pixel
    let (px, py) = chart.plotting_area().get_pixel_range();
    let lx = f64::from((px.end - px.start).max(2));
    let ly = f64::from((py.end - py.start).max(2));
    let x2 = xa.coord_over(xa.lo, xa.lo + (xa.hi - xa.lo) * lx / (lx - 1.0));
    let y2 = y2a.coord_over(y2a.hi - (y2a.hi - y2a.lo) * ly / (ly - 1.0), y2a.hi);
    let mut chart = chart.set_secondary_coord(x2, y2);

    let xf = |v: &f64| xa.label(*v);
    let yf = |v: &f64| ya.label(*v);
    let y2f = |v: &f64| y2a.label(*v);
    chart
        .configure_mesh()
        .x_desc(&plot.x_label)
        .y_desc(&plot.y_label)
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .label_style(tick_font.clone())
        .axis_desc_style(desc_font.clone())
        .bold_line_style(colour(GRID))
        .light_line_style(colour(GRID_LIGHT))
        .axis_style(colour(INK))
        .draw()
        .map_err(draw_err)?;
    if has_right {
        chart
            .configure_secondary_axes()
            .y_desc(plot.y2_label.as_deref().unwrap_or(""))
            .y_label_formatter(&y2f)
            .label_style(tick_font.clone())
            .axis_desc_style(desc_font.clone())
            .axis_style(colour(INK))
            .draw()
            .map_err(draw_err)?;
    }

    let frame = Frame {
        left: f64::from(px.start),
        right: f64::from(px.end - 1),
        top: f64::from(py.start),
        bottom: f64::from(py.end - 1),
        x_range: (from_plot(xa.lo, xa.log), from_plot(xa.hi, xa.log)),
        y_range: (from_plot(ya.lo, ya.log), from_plot(ya.hi, ya.log)),
        y2_range: has_right.then_some((y2a.lo, y2a.hi)),
        log_x: xa.log,
        log_y: log_y_left,
    };
    let to_px = |p: (f64, f64), axis: YAxis| {
        let a = if axis == YAxis::Right { y2a } else { ya };
        frame.map_plot(p.0, p.1, (xa.lo, xa.hi), (a.lo, a.hi))
    };

    let mut labelled = 0usize;
    // The legend's entries, in order.
    let mut entries: Vec<(&str, RGBColor, Glyph)> = Vec::new();
    let mut occupancy: Vec<(f64, f64)> = Vec::new();
    let mut note = |p: (f64, f64)| {
        occupancy.push((
            (p.0 - frame.left) / (frame.right - frame.left),
            (p.1 - frame.top) / (frame.bottom - frame.top),
        ))
    };

    for g in bars {
        let c = colour(g.colour);
        let line = c.stroke_width(2);
        for &BarPt { x, lo, hi, .. } in &g.bars {
            let lo = lo.unwrap_or(ya.lo);
            if let Some(hi) = hi {
                note(to_px((x, hi), YAxis::Left));
                note(to_px((x, lo), YAxis::Left));
                let cap = |v: f64| {
                    EmptyElement::at((x, v)) + PathElement::new(vec![(-5, 0), (5, 0)], line)
                };
                chart
                    .draw_series([PathElement::new(vec![(x, lo), (x, hi)], line)])
                    .map_err(draw_err)?;
                chart.draw_series([cap(lo), cap(hi)]).map_err(draw_err)?;
            }
        }
        let marks = g
            .bars
            .iter()
            .filter_map(|&BarPt { x, y, .. }| y.map(|y| Circle::new((x, y), 4, c.filled())));
        let anno = chart.draw_series(marks).map_err(draw_err)?;
        if !g.label.is_empty() {
            labelled += 1;
            entries.push((g.label, c, Glyph::ErrorBar));
        }
        if !g.label.is_empty() && legend == Legend::InCorner {
            anno.label(g.label).legend(move |(x, y)| {
                EmptyElement::at((x + 10, y))
                    + PathElement::new(vec![(0, -7), (0, 7)], line)
                    + Circle::new((0, 0), 4, c.filled())
            });
        }
        for &BarPt { x, y, .. } in &g.bars {
            if let Some(y) = y {
                note(to_px((x, y), YAxis::Left));
            }
        }
    }

    for s in lines {
        let c = colour(s.colour);
        let st = c.stroke_width(2);
        let mut first = true;
        for run in &s.runs {
            let run = decimate(run, |p| to_px(p, s.axis));
            // The points and the segments between them (straight in pixels, log axes too): a
            // line that crosses a corner where it has no point keeps the legend out of it.
            let px: Vec<(f64, f64)> = run.iter().map(|&p| to_px(p, s.axis)).collect();
            for q in line_samples(&px) {
                note(q);
            }
            macro_rules! draw {
                ($elems:expr) => {
                    match s.axis {
                        YAxis::Left => chart.draw_series($elems),
                        YAxis::Right => chart.draw_secondary_series($elems),
                    }
                    .map_err(draw_err)?
                };
            }
            let anno = match s.style {
                LineStyle::Solid => draw!(LineSeries::new(run, st)),
                LineStyle::Dashed => draw!(DashedLineSeries::new(run, 9, 6, st)),
                LineStyle::Points => draw!(run.iter().map(|&p| Circle::new(p, 3, c.filled()))),
            };
            let entry = first && !s.label.is_empty();
            if entry {
                first = false;
                labelled += 1;
                entries.push((s.label, c, Glyph::Line(s.style)));
            }
            if entry && legend == Legend::InCorner {
                let anno = anno.label(s.label);
                match s.style {
                    LineStyle::Points => {
                        anno.legend(move |(x, y)| Circle::new((x + 10, y), 3, c.filled()));
                    }
                    LineStyle::Dashed => {
                        anno.legend(move |(x, y)| {
                            EmptyElement::at((x, y))
                                + PathElement::new(vec![(0, 0), (8, 0)], st)
                                + PathElement::new(vec![(13, 0), (20, 0)], st)
                        });
                    }
                    LineStyle::Solid => {
                        anno.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], st));
                    }
                }
            }
        }
    }

    // The corner and whether it is free of data.
    let (corner, n) = legend_corner(&occupancy);
    if let (true, Legend::Right(width)) = (labelled > 1, legend) {
        let right_axis = if has_right { right_area } else { 0 };
        let at = (px.end + right_axis as i32 + 12, py.start);
        draw_legend(root, at, width, &entries, &tick_font)?;
    } else if labelled > 1 {
        chart
            .configure_series_labels()
            .position(corner)
            .margin(12)
            .legend_area_size(30)
            .label_font(tick_font)
            .background_style(WHITE.mix(0.85))
            .border_style(colour(GRID).stroke_width(1))
            .draw()
            .map_err(draw_err)?;
    }
    Ok((frame, labelled <= 1 || n == 0))
}

/// Drops points that fall on the same pixel as the previously kept one (the last point is
/// always kept), so long time histories give small SVGs without visible change.
fn decimate(run: &[(f64, f64)], to_px: impl Fn((f64, f64)) -> (f64, f64)) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(run.len().min(4096));
    let mut last: Option<(i64, i64)> = None;
    for (i, &p) in run.iter().enumerate() {
        let q = to_px(p);
        let key = (q.0.round() as i64, q.1.round() as i64);
        if last != Some(key) || i + 1 == run.len() {
            out.push(p);
            last = Some(key);
        }
    }
    out
}

/// The mark of one legend entry.
#[derive(Clone, Copy)]
enum Glyph {
    Line(LineStyle),
    ErrorBar,
}

/// Pixel size of the tick labels' font as written into the SVG (plotters writes font-size =
/// size / 1.24).
const TICK_PX: f64 = 16.0 / 1.24;

/// Rough width in pixels of the legend box for these labels at the tick font: the mark
/// (30 px), the longest text (a proportional font's mean advance, narrower than
/// [`text_width`]'s bound) and the padding (24 px).
fn legend_width<'a>(labels: impl Iterator<Item = &'a str>) -> u32 {
    let chars = labels.map(|l| l.chars().count()).max().unwrap_or(0);
    (chars as f64 * TICK_PX * 0.56).ceil() as u32 + 30 + 24
}

/// Height of one legend entry \[px\].
const LEGEND_ROW: i32 = 22;

/// A legend `width` pixels wide drawn on `root` with its upper left corner at `at`: a white
/// box with the grid's border, one row per entry (its mark, then its text).
fn draw_legend(
    root: &DrawingArea<SVGBackend, Shift>,
    at: (i32, i32),
    width: u32,
    entries: &[(&str, RGBColor, Glyph)],
    font: &TextStyle,
) -> Result<(), PlotError> {
    let w = width as i32;
    let h = LEGEND_ROW * entries.len() as i32 + 12;
    let (x0, y0) = at;
    root.draw(&Rectangle::new(
        [(x0, y0), (x0 + w, y0 + h)],
        WHITE.filled(),
    ))
    .map_err(draw_err)?;
    root.draw(&Rectangle::new(
        [(x0, y0), (x0 + w, y0 + h)],
        colour(GRID).stroke_width(1),
    ))
    .map_err(draw_err)?;
    for (k, &(label, c, glyph)) in entries.iter().enumerate() {
        let y = y0 + 6 + LEGEND_ROW / 2 + LEGEND_ROW * k as i32;
        let x = x0 + 10;
        let st = c.stroke_width(2);
        match glyph {
            Glyph::Line(LineStyle::Solid) => {
                root.draw(&PathElement::new(vec![(x, y), (x + 20, y)], st))
                    .map_err(draw_err)?;
            }
            Glyph::Line(LineStyle::Dashed) => {
                root.draw(&PathElement::new(vec![(x, y), (x + 8, y)], st))
                    .map_err(draw_err)?;
                root.draw(&PathElement::new(vec![(x + 13, y), (x + 20, y)], st))
                    .map_err(draw_err)?;
            }
            Glyph::Line(LineStyle::Points) => {
                root.draw(&Circle::new((x + 10, y), 3, c.filled()))
                    .map_err(draw_err)?;
            }
            Glyph::ErrorBar => {
                root.draw(&PathElement::new(
                    vec![(x + 10, y - 7), (x + 10, y + 7)],
                    st,
                ))
                .map_err(draw_err)?;
                root.draw(&Circle::new((x + 10, y), 4, c.filled()))
                    .map_err(draw_err)?;
            }
        }
        root.draw(&Text::new(
            label.to_string(),
            (x + 30, y),
            font.clone().pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Left,
                plotters::style::text_anchor::VPos::Center,
            )),
        ))
        .map_err(draw_err)?;
    }
    Ok(())
}

/// Points taken along each segment of a line (for [`legend_corner`]).
const SEGMENT_SAMPLES: usize = 16;

/// The vertices of a polyline and [`SEGMENT_SAMPLES`]` - 1` points evenly spaced on each of
/// its segments, in order.
fn line_samples(v: &[(f64, f64)]) -> impl Iterator<Item = (f64, f64)> + '_ {
    v.windows(2)
        .flat_map(|w| {
            let (a, b) = (w[0], w[1]);
            (0..SEGMENT_SAMPLES).map(move |t| {
                let t = t as f64 / SEGMENT_SAMPLES as f64;
                (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
            })
        })
        .chain(v.last().copied())
}

/// The corner of the plotting area with the fewest data points, for the legend, and their
/// number. `occupancy` holds points in unit coordinates (0,0 = top left).
fn legend_corner(occupancy: &[(f64, f64)]) -> (SeriesLabelPosition, usize) {
    let corners = [
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::LowerRight, true, false),
        (SeriesLabelPosition::LowerLeft, false, false),
    ];
    let count = |right: bool, upper: bool| {
        occupancy
            .iter()
            .filter(|(u, v)| {
                let in_x = if right { *u > 0.55 } else { *u < 0.45 };
                let in_y = if upper { *v < 0.4 } else { *v > 0.6 };
                in_x && in_y
            })
            .count()
    };
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for (pos, right, upper) in corners {
        let n = count(right, upper);
        if n < best.0 {
            best = (n, pos);
        }
    }
    (best.1, best.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_legend_avoids_a_corner_that_a_line_crosses_between_its_points() {
        // Unit coordinates, (0, 0) top left. The segment from the top edge's middle to the
        // right edge's middle crosses the upper-right corner, where neither end lies.
        let line = [(0.5, 0.0), (1.0, 0.5)];
        // Its vertices alone leave every corner empty (the first, upper right, would win).
        assert!(matches!(
            legend_corner(&line),
            (SeriesLabelPosition::UpperRight, 0)
        ));
        let samples: Vec<(f64, f64)> = line_samples(&line).collect();
        assert_eq!(samples.len(), SEGMENT_SAMPLES + 1);
        assert_eq!(samples.first(), Some(&(0.5, 0.0)));
        assert_eq!(samples.last(), Some(&(1.0, 0.5)));
        assert!(matches!(
            legend_corner(&samples),
            (SeriesLabelPosition::UpperLeft, 0)
        ));
    }

    /// The x of the SVG `<text>` element whose content is `label`.
    fn text_x(svg: &str, label: &str) -> Option<f64> {
        svg.split("<text").skip(1).find_map(|t| {
            let (tag, rest) = t.split_once('>')?;
            if rest.split("</text>").next()?.trim() != label {
                return None;
            }
            let x = tag.find(" x=\"")? + 4;
            tag[x..].split('"').next()?.parse().ok()
        })
    }

    #[test]
    fn the_legend_moves_right_of_the_axes_when_every_corner_holds_data() {
        let plot = LinePlot::new("", "x", "y");
        // Two diagonals: each corner of the axes holds the end of one.
        let series = [
            Series::new("rising", vec![0.0, 1.0], vec![0.0, 1.0]),
            Series::new("falling", vec![0.0, 1.0], vec![1.0, 0.0]),
        ];
        let fig = line_plot(&plot, &series).unwrap();
        let x = text_x(&fig.svg, "rising").expect("the legend's text");
        assert!(
            x > fig.frame.right,
            "legend text at x = {x}, axes end at {}",
            fig.frame.right
        );
        assert!(
            f64::from(plot.width) > x,
            "legend text at x = {x} inside the figure"
        );
        // A diagonal and a line along the bottom leave the upper left corner free: the legend
        // goes there, inside the axes.
        let one = [
            Series::new("rising", vec![0.0, 1.0], vec![0.0, 1.0]),
            Series::new("flat", vec![0.0, 1.0], vec![0.0, 0.0]),
        ];
        let fig = line_plot(&plot, &one).unwrap();
        let x = text_x(&fig.svg, "rising").expect("the legend's text");
        assert!(
            x < 0.5 * (fig.frame.left + fig.frame.right) && x > fig.frame.left,
            "legend text at x = {x}, axes {}..{}",
            fig.frame.left,
            fig.frame.right
        );
    }
}
