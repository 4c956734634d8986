//! The cracked-lattice picture: it draws exactly the bars it says, broken ones in the
//! broken colour and where they are, keeps large lattices small, and rejects bad input.

mod common;

use common::*;
use ldem_plot::style::BROKEN;
use ldem_plot::{
    DEFAULT_MAX_BARS, LatticeView, PlotError, lattice_picture, lattice_svg, svg_to_png,
};

/// A cubic lattice of `n` cells per side along x, y, z (unit spacing), axial bars only.
fn cube(nx: usize, ny: usize, nz: usize) -> (Vec<[f64; 3]>, Vec<[u32; 2]>) {
    let id = |i: usize, j: usize, k: usize| ((i * (ny + 1) + j) * (nz + 1) + k) as u32;
    let mut nodes = Vec::new();
    let mut bars = Vec::new();
    for i in 0..=nx {
        for j in 0..=ny {
            for k in 0..=nz {
                nodes.push([i as f64, j as f64, k as f64]);
                if i < nx {
                    bars.push([id(i, j, k), id(i + 1, j, k)]);
                }
                if j < ny {
                    bars.push([id(i, j, k), id(i, j + 1, k)]);
                }
                if k < nz {
                    bars.push([id(i, j, k), id(i, j, k + 1)]);
                }
            }
        }
    }
    (nodes, bars)
}

/// Breaks the x bars between x = cut and x = cut + 1; damages their x neighbours by 0.5.
fn crack(nodes: &[[f64; 3]], bars: &[[u32; 2]], cut: f64) -> (Vec<f64>, Vec<bool>) {
    let mut damage = vec![0.0; bars.len()];
    let mut broken = vec![false; bars.len()];
    for (i, b) in bars.iter().enumerate() {
        let (p, q) = (nodes[b[0] as usize], nodes[b[1] as usize]);
        let xmin = p[0].min(q[0]);
        if p[0] != q[0] && xmin == cut {
            broken[i] = true;
            damage[i] = 1.0;
        } else if p[0] != q[0] && (xmin - cut).abs() == 1.0 {
            damage[i] = 0.5;
        }
    }
    (damage, broken)
}

/// A drawn segment: two pixel points.
type Segment = ((f64, f64), (f64, f64));

/// `class="bars ..."` paths per panel: (view, class, data-bars, segments).
fn bar_paths(svg: &str) -> Vec<(String, String, usize, Vec<Segment>)> {
    let mut out = Vec::new();
    for (k, chunk) in svg.split("<g class=\"panel\"").skip(1).enumerate() {
        let view = if k == 0 { "oblique" } else { "side" };
        let chunk = &chunk[..chunk.find("</g>").unwrap()];
        for e in elements(chunk, "path") {
            if e.attr("class").starts_with("bars") {
                out.push((
                    view.to_string(),
                    e.attr("class").to_string(),
                    e.attr("data-bars").parse().unwrap(),
                    path_segments(e.attr("d")),
                ));
            }
        }
    }
    out
}

fn caption(svg: &str) -> String {
    elements(svg, "text")
        .into_iter()
        .find(|e| e.attr("class") == "caption")
        .expect("caption")
        .text
}

#[test]
fn small_lattice_draws_every_bar_once_per_panel_and_the_broken_ones_in_red() {
    let (nodes, bars) = cube(6, 2, 3);
    let (damage, broken) = crack(&nodes, &bars, 3.0);
    let n_broken = broken.iter().filter(|b| **b).count();
    assert_eq!(n_broken, 3 * 4);
    let mut view = LatticeView::new(&nodes, &bars, &damage, &broken);
    view.title = "crack & <test>".into();
    let pic = lattice_picture(&view).unwrap();
    assert!(pic.all_bars_drawn);
    assert_eq!(pic.drawn_bars, bars.len());
    assert_eq!(pic.broken_bars, n_broken);

    let paths = bar_paths(&pic.svg);
    for view_name in ["oblique", "side"] {
        let mine: Vec<_> = paths.iter().filter(|p| p.0 == view_name).collect();
        let segs: usize = mine.iter().map(|p| p.3.len()).sum();
        assert_eq!(segs, bars.len(), "{view_name}: segments drawn");
        for p in &mine {
            assert_eq!(p.2, p.3.len(), "data-bars matches the path");
        }
        let red: Vec<_> = mine.iter().filter(|p| p.1 == "bars broken").collect();
        assert_eq!(red.len(), 1);
        assert_eq!(red[0].3.len(), n_broken);
        // broken bars are drawn last, on top
        assert_eq!(mine.last().unwrap().1, "bars broken");
    }
    // the broken path's colour is the broken colour, full opacity
    let e = elements(&pic.svg, "path")
        .into_iter()
        .find(|e| e.attr("class") == "bars broken")
        .unwrap();
    assert_eq!(e.attr("stroke"), BROKEN.hex());
    assert_eq!(e.attr("stroke-opacity"), "1.00");
    // intact bars are faint
    let i = elements(&pic.svg, "path")
        .into_iter()
        .find(|e| e.attr("class") == "bars intact")
        .unwrap();
    assert!(i.num("stroke-opacity") < 0.5);

    // side view: x maps linearly to pixels, so all broken segments span the same columns
    // (x = 3..4 of 0..6, i.e. the middle of the body)
    let side = paths
        .iter()
        .find(|p| p.0 == "side" && p.1 == "bars broken")
        .unwrap();
    let cols: Vec<(f64, f64)> = side
        .3
        .iter()
        .map(|(a, b)| (a.0.min(b.0), a.0.max(b.0)))
        .collect();
    for c in &cols {
        assert!((c.0 - cols[0].0).abs() < 0.11 && (c.1 - cols[0].1).abs() < 0.11);
    }
    let all_x: Vec<f64> = paths
        .iter()
        .filter(|p| p.0 == "side")
        .flat_map(|p| p.3.iter().flat_map(|(a, b)| [a.0, b.0]))
        .collect();
    let (lo, hi) = all_x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
            (l.min(x), h.max(x))
        });
    let at = |x: f64| lo + (hi - lo) * x / 6.0;
    assert!((cols[0].0 - at(3.0)).abs() < 0.6 && (cols[0].1 - at(4.0)).abs() < 0.6);

    assert!(caption(&pic.svg).contains(&format!("{} bars", bars.len())));
    assert!(
        pic.svg.contains("crack &amp; &lt;test&gt;"),
        "title escaped"
    );
    assert!(!pic.svg.contains("<test>"));
}

#[test]
fn png_of_the_lattice_is_valid_and_shows_red_cracks() {
    let (nodes, bars) = cube(6, 2, 3);
    let (damage, broken) = crack(&nodes, &bars, 3.0);
    let mut view = LatticeView::new(&nodes, &bars, &damage, &broken);
    view.width = 700;
    view.height = 400;
    view.title = "final".into();
    let png = svg_to_png(&lattice_svg(&view).unwrap()).unwrap();
    assert_eq!(png_header_size(&png), (700, 400));
    let pm = decode(&png);
    assert!(distinct_colours(&pm) > 10);
    let red = pm
        .pixels()
        .iter()
        .filter(|p| p.red() > 150 && p.green() < 60 && p.blue() < 60)
        .count();
    assert!(red > 100, "only {red} red pixels");
    assert!(dark_pixels(&pm, 0, 0, 700, 40, 120) > 30, "title glyphs");
    assert!(
        dark_pixels(&pm, 0, 370, 700, 400, 120) > 60,
        "caption glyphs"
    );
}

#[test]
fn over_budget_only_damaged_bars_and_the_outline_are_drawn() {
    let (nodes, bars) = cube(10, 4, 4);
    let (damage, broken) = crack(&nodes, &bars, 5.0);
    let n_damaged = damage.iter().filter(|d| **d > 0.0).count();
    let mut view = LatticeView::new(&nodes, &bars, &damage, &broken);
    view.max_bars = 100;
    assert!(bars.len() > 100 && n_damaged <= 100);
    let pic = lattice_picture(&view).unwrap();
    assert!(!pic.all_bars_drawn);
    assert_eq!(pic.drawn_bars, n_damaged);
    let paths = bar_paths(&pic.svg);
    assert!(paths.iter().all(|p| p.1 != "bars intact"));
    for v in ["oblique", "side"] {
        let n: usize = paths.iter().filter(|p| p.0 == v).map(|p| p.3.len()).sum();
        assert_eq!(n, n_damaged);
    }
    let outlines: Vec<_> = elements(&pic.svg, "path")
        .into_iter()
        .filter(|e| e.attr("class") == "outline")
        .collect();
    assert_eq!(outlines.len(), 2);
    assert!(
        outlines
            .iter()
            .all(|o| path_segments(o.attr("d")).len() == 12)
    );
    assert_eq!(
        caption(&pic.svg),
        format!(
            "showing {n_damaged} damaged of {} bars ({} broken; intact bars not drawn)",
            bars.len(),
            pic.broken_bars
        )
    );

    // more damaged bars than the budget: the most damaged (broken first) are kept
    view.max_bars = 20;
    let pic = lattice_picture(&view).unwrap();
    assert_eq!(pic.drawn_bars, 20);
    let paths = bar_paths(&pic.svg);
    let side: Vec<_> = paths.iter().filter(|p| p.0 == "side").collect();
    assert_eq!(
        side.len(),
        1,
        "only broken bars fit: {:?}",
        side.iter().map(|p| &p.1).collect::<Vec<_>>()
    );
    assert_eq!(side[0].1, "bars broken");
    assert!(caption(&pic.svg).starts_with("showing 20 most damaged of"));
}

#[test]
fn default_budget_keeps_a_large_lattice_small() {
    let (nodes, bars) = cube(30, 30, 30);
    assert!(bars.len() > DEFAULT_MAX_BARS);
    let (damage, broken) = crack(&nodes, &bars, 15.0);
    let view = LatticeView::new(&nodes, &bars, &damage, &broken);
    let pic = lattice_picture(&view).unwrap();
    assert!(!pic.all_bars_drawn);
    assert_eq!(pic.drawn_bars, damage.iter().filter(|d| **d > 0.0).count());
    assert!(pic.svg.len() < 400_000, "{} bytes", pic.svg.len());
    assert!(caption(&pic.svg).contains(&format!("of {} bars", bars.len())));
}

#[test]
fn displacement_scale_with_reference() {
    let (reference, bars) = cube(3, 1, 2);
    let current: Vec<[f64; 3]> = reference
        .iter()
        .map(|p| [p[0] + 0.01 * p[2], p[1], p[2]])
        .collect();
    let (damage, broken) = crack(&reference, &bars, 1.0);
    let plain_ref = lattice_svg(&LatticeView::new(&reference, &bars, &damage, &broken)).unwrap();
    let plain_cur = lattice_svg(&LatticeView::new(&current, &bars, &damage, &broken)).unwrap();
    let mut v = LatticeView::new(&current, &bars, &damage, &broken);
    v.reference = Some(&reference);
    v.displacement_scale = 0.0;
    assert_eq!(
        lattice_svg(&v).unwrap(),
        plain_ref,
        "scale 0 draws the reference"
    );
    v.displacement_scale = 1.0;
    assert_eq!(
        lattice_svg(&v).unwrap(),
        plain_cur,
        "scale 1 draws the current state"
    );
    v.displacement_scale = 50.0;
    let magnified = lattice_svg(&v).unwrap();
    assert_ne!(magnified, plain_cur);
}

#[test]
fn bad_lattice_input_is_an_error() {
    let (nodes, bars) = cube(2, 1, 1);
    let damage = vec![0.0; bars.len()];
    let broken = vec![false; bars.len()];
    let ok = LatticeView::new(&nodes, &bars, &damage, &broken);
    assert!(lattice_svg(&ok).is_ok());

    let empty: [[f64; 3]; 0] = [];
    let v = LatticeView::new(&empty, &bars, &damage, &broken);
    assert!(matches!(lattice_svg(&v), Err(PlotError::NothingToPlot(_))));
    let v = LatticeView::new(&nodes, &[], &[], &[]);
    assert!(matches!(lattice_svg(&v), Err(PlotError::NothingToPlot(_))));
    let v = LatticeView::new(&nodes, &bars, &damage[1..], &broken);
    assert!(matches!(lattice_svg(&v), Err(PlotError::InvalidInput(_))));
    let v = LatticeView::new(&nodes, &bars, &damage, &broken[1..]);
    assert!(matches!(lattice_svg(&v), Err(PlotError::InvalidInput(_))));
    let bad_bars = [[0u32, 999]];
    let v = LatticeView::new(&nodes, &bad_bars, &[0.0], &[false]);
    assert!(matches!(lattice_svg(&v), Err(PlotError::InvalidInput(_))));
    let mut nan_nodes = nodes.clone();
    nan_nodes[1][2] = f64::NAN;
    let v = LatticeView::new(&nan_nodes, &bars, &damage, &broken);
    assert!(matches!(lattice_svg(&v), Err(PlotError::InvalidInput(_))));
    let mut nan_damage = damage.clone();
    nan_damage[0] = f64::NAN;
    let v = LatticeView::new(&nodes, &bars, &nan_damage, &broken);
    assert!(matches!(lattice_svg(&v), Err(PlotError::InvalidInput(_))));
    let mut v = LatticeView::new(&nodes, &bars, &damage, &broken);
    v.reference = Some(&nodes[1..]);
    assert!(matches!(lattice_svg(&v), Err(PlotError::InvalidInput(_))));
    let mut v = LatticeView::new(&nodes, &bars, &damage, &broken);
    v.height = 3;
    assert!(matches!(
        lattice_svg(&v),
        Err(PlotError::InvalidSize { .. })
    ));

    // degenerate geometry draws: all nodes at one point, a flat body
    let same = vec![[1.0, 1.0, 1.0]; nodes.len()];
    let v = LatticeView::new(&same, &bars, &damage, &broken);
    let svg = lattice_svg(&v).unwrap();
    assert!(!svg.contains("NaN") && !svg.contains("inf"));
    assert!(svg_to_png(&svg).is_ok());
}

/// The outline segments of a view: every `M..L..` pair of the panel's `outline` path.
fn outline_segments(svg: &str) -> Vec<usize> {
    svg.match_indices(r#"<path class="outline""#)
        .map(|(at, _)| {
            let rest = &svg[at..];
            let d = rest
                .split(" d=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap();
            d.matches('M').count()
        })
        .collect()
}

#[test]
fn a_large_lattice_is_outlined_by_its_edges_when_given() {
    // 10 x 4 x 4 cells: 1,000 bars. With a budget of 100 bars the intact ones are not drawn;
    // the outline is the 3 segments given, in each of the two panels, instead of the
    // bounding box's 12 edges; with every bar drawn the box is outlined.
    let (nodes, bars) = cube(10, 4, 4);
    let (damage, broken) = crack(&nodes, &bars, 4.0);
    let edges = [bars[0], bars[1], bars[2]];
    let mut view = LatticeView::new(&nodes, &bars, &damage, &broken);
    view.max_bars = 100;
    view.outline = Some(&edges);
    let svg = lattice_svg(&view).unwrap();
    assert_eq!(outline_segments(&svg), vec![3, 3]);
    view.outline = None;
    assert_eq!(outline_segments(&lattice_svg(&view).unwrap()), vec![12, 12]);
    view.outline = Some(&edges);
    view.max_bars = DEFAULT_MAX_BARS;
    assert_eq!(outline_segments(&lattice_svg(&view).unwrap()), vec![12, 12]);
    // More outline segments than half the budget: an even sample of max_bars / 2.
    let many: Vec<[u32; 2]> = bars.clone();
    view.outline = Some(&many);
    view.max_bars = 100;
    assert_eq!(outline_segments(&lattice_svg(&view).unwrap()), vec![50, 50]);
    // A segment naming a node that does not exist is refused.
    let bad = [[0, 99_999]];
    view.outline = Some(&bad);
    assert!(matches!(
        lattice_svg(&view),
        Err(PlotError::InvalidInput(_))
    ));
}
