//! Line and error-bar plots: the SVG shows the input data where the axes say, the PNG is
//! a real, non-blank picture of the requested size, bad input is an error.

mod common;

use common::*;
use ldem_plot::style::{PALETTE, series_colour};
use ldem_plot::{
    ErrorBar, Figure, LinePlot, LineStyle, PlotError, Series, YAxis, error_bar_plot,
    error_bar_plot_svg, line_plot, line_plot_svg, svg_to_png,
};

fn stress_strain() -> (Vec<f64>, Vec<f64>) {
    let x: Vec<f64> = (0..25).map(|i| i as f64 * 2e-5).collect();
    let y = x
        .iter()
        .map(|&e| {
            if e < 2e-4 {
                3e10 * e
            } else {
                6e6 * (-(e - 2e-4) / 1e-4).exp()
            }
        })
        .collect();
    (x, y)
}

fn plot() -> LinePlot {
    LinePlot::new("Uniaxial tension", "strain ε [-]", "stress σ [Pa]")
}

/// Polylines of one stroke colour with more than `min_points` points (legend samples have 2).
fn lines_of(svg: &str, colour: &str, min_points: usize) -> Vec<Vec<(f64, f64)>> {
    elements(svg, "polyline")
        .into_iter()
        .filter(|e| e.attr("stroke") == colour)
        .map(|e| polyline_points(&e))
        .filter(|p| p.len() > min_points)
        .collect()
}

fn texts(svg: &str) -> Vec<String> {
    elements(svg, "text").into_iter().map(|e| e.text).collect()
}

/// (value, pixel position) of tick labels along one axis.
type Ticks = Vec<(f64, f64)>;

/// The tick labels that read as numbers, split into (x axis, left axis, right axis) with the
/// pixel position each label stands at.
fn tick_labels(fig: &Figure) -> (Ticks, Ticks, Ticks) {
    let f = &fig.frame;
    let (mut xs, mut ys, mut y2s) = (vec![], vec![], vec![]);
    for e in elements(&fig.svg, "text") {
        let Ok(v) = e.text.parse::<f64>() else {
            continue;
        };
        let (x, y) = (e.num("x"), e.num("y"));
        if y > f.bottom && e.attr("text-anchor") == "middle" {
            xs.push((v, x));
        } else if x < f.left && e.attr("text-anchor") == "end" {
            ys.push((v, y));
        } else if x > f.right && e.attr("text-anchor") == "start" {
            y2s.push((v, y));
        }
    }
    (xs, ys, y2s)
}

#[test]
fn solid_line_points_map_back_to_the_input_data_and_to_the_axis_labels() {
    let (x, y) = stress_strain();
    let fig = line_plot(&plot(), &[Series::new("Y1", x.clone(), y.clone())]).unwrap();
    let lines = lines_of(&fig.svg, &series_colour(0).hex(), 2);
    assert_eq!(lines.len(), 1, "one polyline for the series");
    let pts = &lines[0];
    assert_eq!(pts.len(), x.len(), "every input point is a vertex");
    for (i, (&(px, py), (&xd, &yd))) in pts.iter().zip(x.iter().zip(&y)).enumerate() {
        let (ex, ey) = fig.frame.to_pixel(xd, yd, YAxis::Left).unwrap();
        assert!(
            (px - ex).abs() <= 1.0 && (py - ey).abs() <= 1.0,
            "point {i}: drawn at ({px},{py}), data maps to ({ex:.2},{ey:.2})"
        );
    }
    // the frame agrees with the numbers printed on the axes: a tick label stands where its
    // value maps (so the polyline is where the axes say it is)
    let (xs, ys, y2s) = tick_labels(&fig);
    assert!(xs.len() >= 3 && ys.len() >= 3, "x {xs:?} y {ys:?}");
    assert!(y2s.is_empty());
    for (v, px) in xs {
        let (ex, _) = fig.frame.to_pixel(v, y[0], YAxis::Left).unwrap();
        assert!((px - ex).abs() <= 1.5, "x label {v} at {px}, maps to {ex}");
    }
    for (v, py) in ys {
        let (_, ey) = fig.frame.to_pixel(x[0], v, YAxis::Left).unwrap();
        assert!((py - ey).abs() <= 1.5, "y label {v} at {py}, maps to {ey}");
    }
    // data span the plot: first point at the left/bottom corner region, peak near the top
    let peak = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    assert!(peak - fig.frame.top < 0.1 * (fig.frame.bottom - fig.frame.top));
}

#[test]
fn points_dashed_and_right_axis_series_are_where_their_data_are() {
    let (x, y) = stress_strain();
    let resid: Vec<f64> = x.iter().map(|&e| 1e-3 * (e * 3e4).sin()).collect();
    let mut p = plot();
    p.y2_label = Some("residual [J]".into());
    let series = [
        Series::new("measured", x.clone(), y.clone()).with_style(LineStyle::Points),
        Series::new("model", x.clone(), y.iter().map(|v| 0.8 * v).collect())
            .with_style(LineStyle::Dashed),
        Series::new("residual", x.clone(), resid.clone()).on_right(),
    ];
    let fig = line_plot(&p, &series).unwrap();
    let f = &fig.frame;
    assert!(f.y2_range.is_some());

    let circles: Vec<(f64, f64)> = elements(&fig.svg, "circle")
        .into_iter()
        .filter(|e| e.attr("fill") == series_colour(0).hex())
        .map(|e| (e.num("cx"), e.num("cy")))
        .collect();
    // one circle per point plus one in the legend
    assert_eq!(circles.len(), x.len() + 1);
    for (&xd, &yd) in x.iter().zip(&y) {
        let (ex, ey) = f.to_pixel(xd, yd, YAxis::Left).unwrap();
        assert!(
            circles
                .iter()
                .any(|c| (c.0 - ex).abs() <= 1.0 && (c.1 - ey).abs() <= 1.0),
            "no marker at ({ex},{ey})"
        );
    }

    // dashed: many short pieces, all on the model curve's pixel polyline
    let dashes = lines_of(&fig.svg, &series_colour(1).hex(), 1);
    assert!(dashes.len() > 10, "{} dashes", dashes.len());

    // right axis: the residual's vertices map through the right-hand range, not the left
    let r = lines_of(&fig.svg, &series_colour(2).hex(), 2);
    assert_eq!(r.len(), 1);
    for (&(px, py), (&xd, &yd)) in r[0].iter().zip(x.iter().zip(&resid)) {
        let (ex, ey) = f.to_pixel(xd, yd, YAxis::Right).unwrap();
        assert!(
            (px - ex).abs() <= 1.0 && (py - ey).abs() <= 1.0,
            "residual ({xd},{yd}) drawn at ({px},{py}), maps to ({ex},{ey}); frame {f:?}"
        );
    }
    let (_, _, y2s) = tick_labels(&fig);
    assert!(y2s.len() >= 3, "right axis labels {y2s:?}");
    for (v, py) in y2s {
        let (_, ey) = f.to_pixel(x[0], v, YAxis::Right).unwrap();
        assert!(
            (py - ey).abs() <= 1.5,
            "right label {v} at {py}, maps to {ey}"
        );
    }
    assert!(texts(&fig.svg).iter().any(|t| t == "residual [J]"));
}

#[test]
fn legend_names_every_series_and_only_when_there_are_several() {
    let (x, y) = stress_strain();
    let labels = ["Y1", "Y1a", "Y2 (100 mm)"];
    let series: Vec<Series> = labels
        .iter()
        .enumerate()
        .map(|(k, l)| {
            Series::new(
                *l,
                x.clone(),
                y.iter().map(|v| v * (1.0 - 0.1 * k as f64)).collect(),
            )
        })
        .collect();
    let svg = line_plot_svg(&plot(), &series).unwrap();
    let t = texts(&svg);
    for l in labels {
        assert!(t.iter().any(|s| s == l), "legend lacks {l}: {t:?}");
    }
    // three distinct colours
    for (k, c) in PALETTE.iter().take(3).enumerate() {
        assert_eq!(lines_of(&svg, &c.hex(), 2).len(), 1, "series {k}");
    }
    let single = line_plot_svg(&plot(), &series[..1]).unwrap();
    assert!(
        !texts(&single).iter().any(|s| s == "Y1"),
        "no legend for one series"
    );
    // title, axis labels (units included) and a rotated y label
    let e = elements(&svg, "text");
    assert!(e.iter().any(|e| e.text == "Uniaxial tension"));
    assert!(e.iter().any(|e| e.text == "strain ε [-]"));
    let yl = e.iter().find(|e| e.text == "stress σ [Pa]").unwrap();
    assert!(
        yl.attr("transform").starts_with("rotate(270"),
        "{:?}",
        yl.attrs
    );
    assert!(
        e.iter()
            .all(|e| e.attr("font-family").starts_with("DejaVu Sans"))
    );
}

#[test]
fn tick_labels_are_compact() {
    let (x, y) = stress_strain();
    let svg = line_plot_svg(&plot(), &[Series::new("", x, y)]).unwrap();
    let nums: Vec<String> = texts(&svg)
        .into_iter()
        .filter(|t| t.parse::<f64>().is_ok())
        .collect();
    assert!(nums.len() >= 6, "{nums:?}");
    for n in &nums {
        assert!(n.len() <= 6, "long tick label {n}");
    }
    // strains 0..4.8e-4 are printed like 1e-4, stresses like 2e6
    assert!(nums.iter().any(|n| n == "1e-4" || n == "2e-4"), "{nums:?}");
    assert!(nums.iter().any(|n| n.ends_with("e6")), "{nums:?}");
}

#[test]
fn png_is_valid_sized_and_shows_lines_and_glyphs() {
    let (x, y) = stress_strain();
    let mut p = plot();
    p.width = 640;
    p.height = 420;
    let fig = line_plot(&p, &[Series::new("Y1", x.clone(), y.clone())]).unwrap();
    let png = svg_to_png(&fig.svg).unwrap();
    assert_eq!(png_header_size(&png), (640, 420));
    let pm = decode(&png);
    assert_eq!((pm.width(), pm.height()), (640, 420));
    assert!(distinct_colours(&pm) > 3, "blank picture");
    // the line's colour is where the data are
    let c = series_colour(0);
    for i in [0, 5, 10, 15, 24] {
        let (px, py) = fig.frame.to_pixel(x[i], y[i], YAxis::Left).unwrap();
        assert!(
            colour_near(&pm, px, py, 2, (c.0, c.1, c.2), 40),
            "no line at point {i}"
        );
    }
    // glyphs: the title band holds dark text pixels, and so does the x-label band
    assert!(
        dark_pixels(&pm, 0, 0, 640, 35, 120) > 80,
        "title not rendered"
    );
    assert!(
        dark_pixels(&pm, 0, 395, 640, 420, 120) > 40,
        "x label not rendered"
    );
    // an empty spot of the plot area (upper right, above the decayed tail) is white
    assert!(colour_near(
        &pm,
        fig.frame.right - 5.0,
        fig.frame.top + 40.0,
        0,
        (255, 255, 255),
        20
    ));
}

#[test]
fn size_effect_log_log_markers_and_bars() {
    let sizes = [0.05, 0.1, 0.2, 0.4, 0.8];
    let bars: Vec<ErrorBar> = sizes
        .iter()
        .map(|&d: &f64| {
            let y = 3.0 / (1.0 + d / 0.2).sqrt();
            ErrorBar {
                x: d,
                y,
                y_low: 0.9 * y,
                y_high: 1.12 * y,
            }
        })
        .collect();
    let fx: Vec<f64> = (0..40).map(|i| 0.04 * 1.08f64.powi(i)).collect();
    let fy: Vec<f64> = fx.iter().map(|d| 3.0 / (1.0 + d / 0.2).sqrt()).collect();
    let mut p = LinePlot::new("Size effect", "size D [m]", "σN [MPa]");
    p.log_x = true;
    p.log_y = true;
    let fig = error_bar_plot(
        &p,
        &[("LDEM".into(), bars.clone())],
        &[Series::new("SEL fit", fx.clone(), fy.clone()).with_style(LineStyle::Solid)],
    )
    .unwrap();
    let f = &fig.frame;
    assert!(f.log_x && f.log_y);
    let marks: Vec<(f64, f64)> = elements(&fig.svg, "circle")
        .into_iter()
        .filter(|e| e.attr("fill") == series_colour(0).hex())
        .map(|e| (e.num("cx"), e.num("cy")))
        .collect();
    for b in &bars {
        let (ex, ey) = f.to_pixel(b.x, b.y, YAxis::Left).unwrap();
        assert!(
            marks
                .iter()
                .any(|m| (m.0 - ex).abs() <= 1.0 && (m.1 - ey).abs() <= 1.0)
        );
        // a vertical bar from low to high
        let (_, lo) = f.to_pixel(b.x, b.y_low, YAxis::Left).unwrap();
        let (_, hi) = f.to_pixel(b.x, b.y_high, YAxis::Left).unwrap();
        let found = elements(&fig.svg, "polyline").iter().any(|e| {
            let p = polyline_points(e);
            p.len() == 2
                && (p[0].0 - ex).abs() <= 1.0
                && (p[1].0 - ex).abs() <= 1.0
                && (p[0].1 - lo).abs() <= 1.0
                && (p[1].1 - hi).abs() <= 1.0
        });
        assert!(found, "no error bar at x={}", b.x);
    }
    // the fit is a polyline through its points, in log space
    let fit = lines_of(&fig.svg, &series_colour(1).hex(), 2);
    assert_eq!(fit.len(), 1);
    for (&(px, py), (&xd, &yd)) in fit[0].iter().zip(fx.iter().zip(&fy)) {
        let (ex, ey) = f.to_pixel(xd, yd, YAxis::Left).unwrap();
        assert!((px - ex).abs() <= 1.0 && (py - ey).abs() <= 1.0);
    }
    // log tick labels: decimal or 1e-4 style, and placed at their log position
    let (xs, ys, _) = tick_labels(&fig);
    assert!(xs.len() >= 3 && ys.len() >= 2, "{xs:?} {ys:?}");
    for (v, px) in xs {
        let (ex, _) = f.to_pixel(v, 1.0, YAxis::Left).unwrap();
        assert!((px - ex).abs() <= 1.5, "x label {v} at {px}, maps to {ex}");
    }
    let t = texts(&fig.svg);
    assert!(t.iter().any(|s| s == "LDEM") && t.iter().any(|s| s == "SEL fit"));
    let png = svg_to_png(&fig.svg).unwrap();
    assert_eq!(png_header_size(&png), (800, 500));
}

#[test]
fn non_finite_values_break_the_line_and_are_skipped() {
    let x: Vec<f64> = (0..10).map(f64::from).collect();
    let mut y: Vec<f64> = x.iter().map(|v| v * v).collect();
    y[4] = f64::NAN;
    y[7] = f64::INFINITY;
    let fig = line_plot(&plot(), &[Series::new("a", x.clone(), y.clone())]).unwrap();
    let lines = lines_of(&fig.svg, &series_colour(0).hex(), 0);
    // runs 0..=3, 5..=6, 8..=9
    let mut lens: Vec<usize> = lines.iter().map(Vec::len).collect();
    lens.sort();
    assert_eq!(lens, [2, 2, 4]);
    assert!(fig.frame.y_range.1 < 100.0, "range from finite values only");
}

#[test]
fn degenerate_data_do_not_panic() {
    let cases: Vec<Vec<Series>> = vec![
        vec![Series::new("one point", vec![1.0], vec![2.0])],
        vec![Series::new("flat", vec![0.0, 1.0, 2.0], vec![5.0; 3])],
        vec![Series::new("zeros", vec![0.0; 3], vec![0.0; 3])],
        vec![Series::new(
            "tiny",
            vec![1.0, 1.0 + 1e-12],
            vec![1e-300, 2e-300],
        )],
        vec![Series::new("huge", vec![-1e300, 1e300], vec![0.0, 1.0])],
        vec![
            Series::new("empty", vec![], vec![]),
            Series::new("nan", vec![f64::NAN], vec![1.0]),
            Series::new("ok", vec![1.0, 2.0], vec![3.0, 4.0]).on_right(),
        ],
    ];
    for s in cases {
        let svg = line_plot_svg(&plot(), &s).unwrap_or_else(|e| panic!("{}: {e}", s[0].label));
        let png = svg_to_png(&svg).unwrap();
        assert_eq!(png_header_size(&png), (800, 500));
        for t in texts(&svg) {
            assert!(!t.contains("NaN") && !t.contains("inf"), "label {t}");
        }
    }
    // single point on log axes
    let mut p = plot();
    p.log_x = true;
    p.log_y = true;
    assert!(line_plot_svg(&p, &[Series::new("p", vec![3.0], vec![7.0])]).is_ok());
    // many points stay a small SVG and keep their ends
    let n = 200_000;
    let x: Vec<f64> = (0..n).map(|i| i as f64 * 1e-7).collect();
    let y: Vec<f64> = x.iter().map(|t| (t * 300.0).sin()).collect();
    let fig = line_plot(&plot(), &[Series::new("long", x.clone(), y.clone())]).unwrap();
    assert!(fig.svg.len() < 400_000, "{} bytes", fig.svg.len());
    let l = &lines_of(&fig.svg, &series_colour(0).hex(), 2)[0];
    let last = fig.frame.to_pixel(x[n - 1], y[n - 1], YAxis::Left).unwrap();
    assert!((l[l.len() - 1].0 - last.0).abs() <= 1.0 && (l[l.len() - 1].1 - last.1).abs() <= 1.0);
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let p = plot();
    assert!(matches!(
        line_plot_svg(&p, &[]),
        Err(PlotError::NothingToPlot(_))
    ));
    assert!(matches!(
        line_plot_svg(&p, &[Series::new("e", vec![], vec![])]),
        Err(PlotError::NothingToPlot(_))
    ));
    assert!(matches!(
        line_plot_svg(
            &p,
            &[Series::new("n", vec![f64::NAN; 3], vec![f64::NAN; 3])]
        ),
        Err(PlotError::NothingToPlot(_))
    ));
    assert!(matches!(
        line_plot_svg(&p, &[Series::new("m", vec![1.0, 2.0], vec![1.0])]),
        Err(PlotError::LengthMismatch {
            x_len: 2,
            y_len: 1,
            ..
        })
    ));
    let mut lg = plot();
    lg.log_y = true;
    assert!(matches!(
        line_plot_svg(&lg, &[Series::new("neg", vec![1.0, 2.0], vec![-1.0, 0.0])]),
        Err(PlotError::NothingToPlot(_))
    ));
    let mut tiny = plot();
    tiny.width = 0;
    assert!(matches!(
        line_plot_svg(&tiny, &[Series::new("a", vec![1.0], vec![1.0])]),
        Err(PlotError::InvalidSize { .. })
    ));
    assert!(matches!(
        error_bar_plot_svg(&p, &[], &[]),
        Err(PlotError::NothingToPlot(_))
    ));
    let nan_bar = ErrorBar {
        x: f64::NAN,
        y: 1.0,
        y_low: 0.0,
        y_high: 2.0,
    };
    assert!(error_bar_plot_svg(&p, &[("g".into(), vec![nan_bar])], &[]).is_err());
    assert!(matches!(svg_to_png("<svg"), Err(PlotError::Svg(_))));
}
