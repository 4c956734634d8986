//! The cracked-lattice picture (the paper's Fig. 5): an oblique 3D view and the x-z side
//! view of the bars, coloured by damage, written directly as SVG.

use std::fmt::Write as _;

use crate::PlotError;
use crate::style::{self, BROKEN, DAMAGE_STOPS, FONT_FAMILY, INK, INTACT, OUTLINE, Rgb};

/// Default bar budget: lattices with more bars show only their damaged bars.
pub const DEFAULT_MAX_BARS: usize = 20_000;

/// Azimuth of the oblique view about the vertical z axis, degrees.
pub const AZIMUTH_DEG: f64 = 30.0;
/// Elevation of the oblique view above the x-y plane, degrees.
pub const ELEVATION_DEG: f64 = 20.0;

/// Number of colour classes for partly damaged bars.
const DAMAGE_BINS: usize = 8;
const _: () = assert!(DAMAGE_BINS <= u8::MAX as usize, "a damage bin fits a byte");

/// What to draw: the lattice's nodes and bars with each bar's damage state.
#[derive(Debug, Clone, PartialEq)]
pub struct LatticeView<'a> {
    /// Node positions, `[x, y, z]` (z is drawn vertical). Current positions, or reference
    /// positions plus displacement when [`LatticeView::reference`] is given.
    pub nodes: &'a [[f64; 3]],
    /// Reference (undeformed) node positions. When given, each node is drawn at
    /// `reference + displacement_scale * (nodes - reference)`; when `None`, `nodes` are drawn
    /// as they are and `displacement_scale` is ignored.
    pub reference: Option<&'a [[f64; 3]]>,
    /// Bars as pairs of node indices.
    pub bars: &'a [[u32; 2]],
    /// Damage of each bar, 0 intact .. 1 fully damaged.
    pub damage: &'a [f64],
    /// Broken flag of each bar (a bar with damage >= 1 counts as broken too).
    pub broken: &'a [bool],
    /// Title above the picture; empty for none.
    pub title: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Magnification of displacements, used with [`LatticeView::reference`].
    pub displacement_scale: f64,
    /// With more bars than this, intact bars are not drawn (only the outline, damaged
    /// and broken bars), and at most this many bars are drawn, most damaged first.
    pub max_bars: usize,
    /// Segments (pairs of node indices) that outline the body, e.g. its edges: drawn in the
    /// outline's colour instead of the bounding box when not every bar is drawn, so that the
    /// shape of a body (a cylinder, a notch, a hole) shows. At most `max_bars / 2` of them are
    /// drawn, evenly sampled.
    pub outline: Option<&'a [[u32; 2]]>,
    /// When `nodes` and `bars` are only some of a lattice's (those to draw: every bar of a
    /// lattice of at most [`LatticeView::max_bars`] bars, else its damaged and broken ones,
    /// gathered from the parts of a lattice in parts): the whole lattice's bar count and the
    /// bounding box of all its nodes, which the picture is laid out and captioned by.
    pub whole: Option<WholeLattice>,
}

/// What a [`LatticeView`] of some of a lattice's bars needs to know of the whole lattice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WholeLattice {
    /// The number of bars.
    pub bars: usize,
    /// The bounding box of all the nodes (as drawn), `(lo, hi)`.
    pub bounds: ([f64; 3], [f64; 3]),
}

impl<'a> LatticeView<'a> {
    /// A 1000 x 560 view of the lattice as given (no reference, scale 1, budget
    /// [`DEFAULT_MAX_BARS`]).
    pub fn new(
        nodes: &'a [[f64; 3]],
        bars: &'a [[u32; 2]],
        damage: &'a [f64],
        broken: &'a [bool],
    ) -> Self {
        LatticeView {
            nodes,
            reference: None,
            bars,
            damage,
            broken,
            title: String::new(),
            width: 1000,
            height: 560,
            displacement_scale: 1.0,
            max_bars: DEFAULT_MAX_BARS,
            outline: None,
            whole: None,
        }
    }
}

/// The SVG of a [`LatticeView`] and what it shows.
#[derive(Debug, Clone, PartialEq)]
pub struct LatticePicture {
    /// The SVG document.
    pub svg: String,
    /// Bars drawn in each of the two panels.
    pub drawn_bars: usize,
    /// Bars in the lattice.
    pub total_bars: usize,
    /// Bars with damage > 0 that are not broken.
    pub damaged_bars: usize,
    /// Broken bars.
    pub broken_bars: usize,
    /// Whether every bar was drawn (otherwise intact bars were left out).
    pub all_bars_drawn: bool,
}

/// Draws the lattice as SVG: see [`lattice_picture`].
pub fn lattice_svg(view: &LatticeView) -> Result<String, PlotError> {
    lattice_picture(view).map(|p| p.svg)
}

/// Bar class: intact, damage bin `0..DAMAGE_BINS`, or broken. Two bytes: one is held per bar
/// (a `usize` bin made it 16, 72 MB on 4.5 M bars).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Class {
    Intact,
    Damaged(u8),
    Broken,
}

/// Draws the lattice: left (or top) an oblique orthographic view (azimuth
/// [`AZIMUTH_DEG`], elevation [`ELEVATION_DEG`]), right (or bottom) the side view with x
/// horizontal and z vertical. Intact bars are faint grey-blue, damaged ones run through
/// yellow and orange by damage, broken ones are strong red and drawn last, on top. The
/// body's bounding box is outlined; a colour bar and a caption with bar counts are added.
///
/// Each class of bars is one `<path class="bars ...">` element per panel whose `d` holds
/// one `M x y L x y` segment per bar, which keeps large pictures small.
///
/// Errors: no node or no bar, `damage`/`broken`/`reference` of the wrong length, a bar
/// index out of range, a non-finite coordinate, damage or scale, a bad picture size.
pub fn lattice_picture(view: &LatticeView) -> Result<LatticePicture, PlotError> {
    style::check_size(view.width, view.height)?;
    let pos = positions(view)?;
    let nb = view.bars.len();
    // The whole lattice's bar count (the view's bars, or those of the lattice they are some
    // of).
    let total = view.whole.map_or(nb, |w| w.bars);
    if total == 0 {
        return Err(PlotError::NothingToPlot("the lattice has no bars".into()));
    }
    if view.damage.len() != nb || view.broken.len() != nb {
        return Err(PlotError::InvalidInput(format!(
            "{nb} bars but {} damage values and {} broken flags",
            view.damage.len(),
            view.broken.len()
        )));
    }
    for (i, b) in view.bars.iter().enumerate() {
        if b.iter().any(|&n| n as usize >= pos.len()) {
            return Err(PlotError::InvalidInput(format!(
                "bar {i} joins nodes {} and {} but there are {} nodes",
                b[0],
                b[1],
                pos.len()
            )));
        }
    }
    if let Some(i) = view.damage.iter().position(|d| d.is_nan()) {
        return Err(PlotError::InvalidInput(format!("damage of bar {i} is NaN")));
    }

    let class: Vec<Class> = (0..nb)
        .map(|i| {
            let d = view.damage[i];
            if view.broken[i] || d >= 1.0 {
                Class::Broken
            } else if d > 0.0 {
                Class::Damaged(((d * DAMAGE_BINS as f64) as usize).min(DAMAGE_BINS - 1) as u8)
            } else {
                Class::Intact
            }
        })
        .collect();
    let broken_bars = class.iter().filter(|c| **c == Class::Broken).count();
    let damaged_bars = class
        .iter()
        .filter(|c| matches!(c, Class::Damaged(_)))
        .count();

    // which bars to draw
    let budget = view.max_bars.max(1);
    let all_bars_drawn = total <= budget;
    if all_bars_drawn && nb != total {
        return Err(PlotError::InvalidInput(format!(
            "{nb} of a lattice's {total} bars, but a lattice of at most {budget} bars is drawn whole"
        )));
    }
    let mut shown: Vec<usize> = if all_bars_drawn {
        (0..nb).collect()
    } else {
        (0..nb).filter(|&i| class[i] != Class::Intact).collect()
    };
    let truncated = shown.len() > budget;
    if truncated {
        shown.sort_by(|&a, &b| {
            class[b]
                .cmp(&class[a])
                .then(view.damage[b].total_cmp(&view.damage[a]))
        });
        // Every bar of the classes above the cut; within the class at the cut, an evenly
        // spaced sample in bar order, so that the sample covers the whole body rather than
        // its first bars.
        let cut = class[shown[budget - 1]];
        let mut picked: Vec<usize> = shown.iter().copied().filter(|&i| class[i] > cut).collect();
        let mut mid: Vec<usize> = shown.iter().copied().filter(|&i| class[i] == cut).collect();
        mid.sort_unstable();
        let need = budget.saturating_sub(picked.len());
        picked.extend((0..need).map(|k| mid[k * mid.len() / need]));
        shown = picked;
    }
    let n_intact_shown = shown.iter().filter(|&&i| class[i] == Class::Intact).count();
    let outline: Option<Vec<[u32; 2]>> = match view.outline {
        Some(edges) => {
            if let Some(e) = edges
                .iter()
                .find(|e| e.iter().any(|&n| n as usize >= pos.len()))
            {
                return Err(PlotError::InvalidInput(format!(
                    "an outline segment joins nodes {} and {} but there are {} nodes",
                    e[0],
                    e[1],
                    pos.len()
                )));
            }
            let cap = (budget / 2).max(1);
            Some(if edges.len() > cap {
                (0..cap).map(|k| edges[k * edges.len() / cap]).collect()
            } else {
                edges.to_vec()
            })
        }
        None => None,
    };
    let outline = outline.as_deref();

    // layout
    let (w, h) = (f64::from(view.width), f64::from(view.height));
    let title_h = if view.title.trim().is_empty() {
        10.0
    } else {
        40.0
    };
    let caption_h = 30.0;
    let bar_w = 86.0;
    let area = (12.0, title_h, w - bar_w - 12.0, h - caption_h);
    let views = [View::Oblique, View::Side];
    let extents: Vec<Extent> = views
        .iter()
        .map(|v| match view.whole {
            Some(w) => Extent::of_box(w.bounds, *v),
            None => Extent::of(&pos, *v),
        })
        .collect();
    let panels = layout(area, &extents);

    let mut svg = String::with_capacity(4096 + shown.len() * 60);
    let _ = write!(
        svg,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="{FONT_FAMILY}">
<rect x="0" y="0" width="{w}" height="{h}" fill="#FFFFFF"/>
"##
    );
    if !view.title.trim().is_empty() {
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="27" text-anchor="middle" font-size="19" fill="{}">{}</text>"#,
            w / 2.0,
            INK.hex(),
            style::xml_escape(&view.title)
        );
    }

    // classes in drawing order: intact, damage bins ascending, broken on top
    let mut order: Vec<Class> = vec![Class::Intact];
    order.extend((0..DAMAGE_BINS as u8).map(Class::Damaged));
    order.push(Class::Broken);

    for ((v, ext), panel) in views.iter().zip(&extents).zip(&panels) {
        let map = PanelMap::new(ext, panel);
        let name = match v {
            View::Oblique => "oblique view",
            View::Side => "side view (x horizontal, z vertical)",
        };
        let _ = writeln!(
            svg,
            r#"<g class="panel" data-view="{}">"#,
            match v {
                View::Oblique => "oblique",
                View::Side => "side",
            }
        );
        let (body_l, body_t, body_b) = map.body_px(ext);
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="13" fill="{}">{name}</text>"#,
            panel.x + panel.w / 2.0,
            (body_t - 12.0).max(panel.y + 13.0),
            INK.hex()
        );
        // the body's outline: its edges when given and not every bar is drawn, else the
        // bounding box
        let mut d = String::new();
        match outline {
            Some(edges) if !all_bars_drawn => {
                for [a, b] in edges {
                    let pa = map.apply(project(pos[*a as usize], *v));
                    let pb = map.apply(project(pos[*b as usize], *v));
                    let _ = write!(d, "M{:.1} {:.1}L{:.1} {:.1}", pa.0, pa.1, pb.0, pb.1);
                }
            }
            _ => {
                for (a, b) in box_edges(ext.bbox) {
                    let (pa, pb) = (map.apply(project(a, *v)), map.apply(project(b, *v)));
                    let _ = write!(d, "M{:.1} {:.1}L{:.1} {:.1}", pa.0, pa.1, pb.0, pb.1);
                }
            }
        }
        let _ = writeln!(
            svg,
            r#"<path class="outline" fill="none" stroke="{}" stroke-width="1" stroke-opacity="0.8" d="{d}"/>"#,
            OUTLINE.hex()
        );
        for cls in &order {
            let members: Vec<usize> = shown
                .iter()
                .copied()
                .filter(|&i| class[i] == *cls)
                .collect();
            if members.is_empty() {
                continue;
            }
            let (colour, opacity, width, cname) = class_style(*cls, n_intact_shown);
            let mut d = String::with_capacity(members.len() * 28);
            for &i in &members {
                let [a, b] = view.bars[i];
                let pa = map.apply(project(pos[a as usize], *v));
                let pb = map.apply(project(pos[b as usize], *v));
                let _ = write!(d, "M{:.1} {:.1}L{:.1} {:.1}", pa.0, pa.1, pb.0, pb.1);
            }
            let _ = writeln!(
                svg,
                r#"<path class="bars {cname}" data-bars="{}" fill="none" stroke="{}" stroke-opacity="{opacity:.2}" stroke-width="{width:.1}" stroke-linecap="round" d="{d}"/>"#,
                members.len(),
                colour.hex()
            );
        }
        axes_triad(
            &mut svg,
            *v,
            body_l,
            (body_b + 38.0).min(panel.y + panel.h - 6.0),
        );
        svg.push_str("</g>\n");
    }

    colour_bar(
        &mut svg,
        w - bar_w + 4.0,
        title_h + 20.0,
        (h - title_h - caption_h - 40.0).min(260.0),
    );

    let nb = total;
    let caption = if all_bars_drawn {
        format!("{nb} bars: {damaged_bars} damaged, {broken_bars} broken (all bars drawn)")
    } else if truncated {
        format!(
            "showing {} most damaged of {nb} bars ({damaged_bars} damaged, {broken_bars} broken; intact bars not drawn)",
            shown.len()
        )
    } else {
        format!(
            "showing {} damaged of {nb} bars ({broken_bars} broken; intact bars not drawn)",
            shown.len()
        )
    };
    let _ = writeln!(
        svg,
        r#"<text class="caption" x="{:.1}" y="{:.1}" text-anchor="middle" font-size="13" fill="{}">{}</text>"#,
        (w - bar_w) / 2.0,
        h - 10.0,
        INK.hex(),
        style::xml_escape(&caption)
    );
    svg.push_str("</svg>\n");

    Ok(LatticePicture {
        svg,
        drawn_bars: shown.len(),
        total_bars: nb,
        damaged_bars,
        broken_bars,
        all_bars_drawn,
    })
}

/// Colour, opacity, stroke width and class name of a bar class.
fn class_style(c: Class, n_intact: usize) -> (Rgb, f64, f64, String) {
    match c {
        Class::Intact => {
            // many faint bars add up: thin them out as the count grows
            let op = (18.0 / (n_intact.max(1) as f64).sqrt()).clamp(0.06, 0.45);
            (INTACT, op, 0.7, "intact".into())
        }
        Class::Damaged(b) => {
            let t = (b as f64 + 0.5) / DAMAGE_BINS as f64;
            (
                style::damage_colour(t),
                0.5 + 0.45 * t,
                1.0 + 0.6 * t,
                format!("damaged damage-bin-{b}"),
            )
        }
        Class::Broken => (BROKEN, 1.0, 1.8, "broken".into()),
    }
}

/// Drawn node positions, checked.
fn positions(view: &LatticeView) -> Result<Vec<[f64; 3]>, PlotError> {
    if view.nodes.is_empty() && view.whole.is_none() {
        return Err(PlotError::NothingToPlot("the lattice has no nodes".into()));
    }
    let pos: Vec<[f64; 3]> = match view.reference {
        None => view.nodes.to_vec(),
        Some(r) => {
            if r.len() != view.nodes.len() {
                return Err(PlotError::InvalidInput(format!(
                    "{} nodes but {} reference positions",
                    view.nodes.len(),
                    r.len()
                )));
            }
            if !view.displacement_scale.is_finite() {
                return Err(PlotError::InvalidInput(
                    "displacement scale is not finite".into(),
                ));
            }
            let s = view.displacement_scale;
            r.iter()
                .zip(view.nodes)
                .map(|(r, n)| std::array::from_fn(|k| r[k] + s * (n[k] - r[k])))
                .collect()
        }
    };
    if let Some(i) = pos.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(PlotError::InvalidInput(format!(
            "node {i} has a non-finite coordinate"
        )));
    }
    Ok(pos)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum View {
    Oblique,
    Side,
}

/// Orthographic projection; returns (right, up) screen coordinates in model units.
fn project(p: [f64; 3], v: View) -> (f64, f64) {
    match v {
        View::Side => (p[0], p[2]),
        View::Oblique => {
            let (a, e) = (AZIMUTH_DEG.to_radians(), ELEVATION_DEG.to_radians());
            let u = p[0] * a.cos() + p[1] * a.sin();
            let depth = -p[0] * a.sin() + p[1] * a.cos();
            (u, p[2] * e.cos() + depth * e.sin())
        }
    }
}

/// The bounding box of the body and its projected extent in one view.
struct Extent {
    bbox: ([f64; 3], [f64; 3]),
    u: (f64, f64),
    v: (f64, f64),
}

impl Extent {
    fn of(pos: &[[f64; 3]], view: View) -> Self {
        Extent::of_box(bounds(pos), view)
    }

    /// The extent of a body whose nodes' bounding box is `(lo, hi)`.
    fn of_box((lo, hi): ([f64; 3], [f64; 3]), view: View) -> Self {
        let (mut u, mut v) = (
            (f64::INFINITY, f64::NEG_INFINITY),
            (f64::INFINITY, f64::NEG_INFINITY),
        );
        for (a, b) in box_edges((lo, hi)) {
            for q in [project(a, view), project(b, view)] {
                u = (u.0.min(q.0), u.1.max(q.0));
                v = (v.0.min(q.1), v.1.max(q.1));
            }
        }
        Extent {
            bbox: (lo, hi),
            u,
            v,
        }
    }

    fn size(&self) -> (f64, f64) {
        let span = (self.u.1 - self.u.0).max(self.v.1 - self.v.0);
        let floor = if span > 0.0 { span * 1e-3 } else { 1.0 };
        (
            (self.u.1 - self.u.0).max(floor),
            (self.v.1 - self.v.0).max(floor),
        )
    }
}

/// The bounding box `(lo, hi)` of `pos`; over several sets of nodes, the box of their boxes
/// (each coordinate's smallest and largest: the same numbers in any order).
pub fn bounds(pos: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pos {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// The 12 edges of a box.
fn box_edges((lo, hi): ([f64; 3], [f64; 3])) -> Vec<([f64; 3], [f64; 3])> {
    let corner = |i: usize| -> [f64; 3] {
        std::array::from_fn(|k| if i >> k & 1 == 1 { hi[k] } else { lo[k] })
    };
    let mut edges = Vec::with_capacity(12);
    for i in 0..8usize {
        for k in 0..3 {
            if i >> k & 1 == 0 {
                edges.push((corner(i), corner(i | 1 << k)));
            }
        }
    }
    edges
}

/// A panel rectangle in pixels.
#[derive(Debug, Clone, Copy)]
struct Panel {
    x: f64,
    y: f64,
    w: f64,
    h: f64,
}

/// Places the two panels side by side or stacked, whichever draws them larger.
fn layout(area: (f64, f64, f64, f64), ext: &[Extent]) -> [Panel; 2] {
    let (x0, y0, x1, y1) = area;
    let (aw, ah, gap) = ((x1 - x0).max(20.0), (y1 - y0).max(20.0), 24.0);
    let scale = |pw: f64, ph: f64| {
        ext.iter()
            .map(|e| {
                let (sw, sh) = e.size();
                ((pw - 20.0) / sw).min((ph - 62.0) / sh)
            })
            .fold(f64::INFINITY, f64::min)
    };
    let side = ((aw - gap) / 2.0, ah);
    let stack = (aw, (ah - gap) / 2.0);
    if scale(side.0, side.1) >= scale(stack.0, stack.1) {
        [
            Panel {
                x: x0,
                y: y0,
                w: side.0,
                h: side.1,
            },
            Panel {
                x: x0 + side.0 + gap,
                y: y0,
                w: side.0,
                h: side.1,
            },
        ]
    } else {
        [
            Panel {
                x: x0,
                y: y0,
                w: stack.0,
                h: stack.1,
            },
            Panel {
                x: x0,
                y: y0 + stack.1 + gap,
                w: stack.0,
                h: stack.1,
            },
        ]
    }
}

/// Model (right, up) -> pixel, fitting an extent into a panel with equal scales.
struct PanelMap {
    s: f64,
    ox: f64,
    oy: f64,
}

impl PanelMap {
    fn new(e: &Extent, p: &Panel) -> Self {
        let (sw, sh) = e.size();
        let (iw, ih) = ((p.w - 20.0).max(1.0), (p.h - 62.0).max(1.0));
        let s = (iw / sw).min(ih / sh);
        let cu = 0.5 * (e.u.0 + e.u.1);
        let cv = 0.5 * (e.v.0 + e.v.1);
        // drawing area: below an 18 px band for the label, above 44 px for the axes triad
        let (cx, cy) = (p.x + p.w / 2.0, p.y + 18.0 + ih / 2.0);
        PanelMap {
            s,
            ox: cx - s * cu,
            oy: cy + s * cv,
        }
    }

    /// Left, top and bottom pixel of the body's projected extent.
    fn body_px(&self, e: &Extent) -> (f64, f64, f64) {
        let (l, t) = self.apply((e.u.0, e.v.1));
        let (_, b) = self.apply((e.u.1, e.v.0));
        (l, t, b)
    }

    fn apply(&self, q: (f64, f64)) -> (f64, f64) {
        (self.ox + self.s * q.0, self.oy - self.s * q.1)
    }
}

/// Small axis arrows with their origin at pixel `(bx, by)`, below the body's left end.
fn axes_triad(svg: &mut String, v: View, bx: f64, by: f64) {
    let bx = bx + 4.0;
    let axes: Vec<(&str, (f64, f64))> = match v {
        View::Side => vec![("x", (1.0, 0.0)), ("z", (0.0, 1.0))],
        View::Oblique => ["x", "y", "z"]
            .into_iter()
            .enumerate()
            .map(|(k, n)| {
                let mut e = [0.0; 3];
                e[k] = 1.0;
                (n, project(e, v))
            })
            .collect(),
    };
    let ink = INK.hex();
    for (name, (du, dv)) in axes {
        let (ex, ey) = (bx + 22.0 * du, by - 22.0 * dv);
        let _ = writeln!(
            svg,
            r#"<line class="triad" x1="{bx:.1}" y1="{by:.1}" x2="{ex:.1}" y2="{ey:.1}" stroke="{ink}" stroke-width="1.2"/><text x="{:.1}" y="{:.1}" font-size="11" fill="{ink}" text-anchor="middle">{name}</text>"#,
            bx + 30.0 * du,
            by - 30.0 * dv + 4.0
        );
    }
}

/// A vertical damage colour bar with its labels.
fn colour_bar(svg: &mut String, x: f64, y: f64, h: f64) {
    let h = h.max(60.0);
    let ink = INK.hex();
    let _ = writeln!(
        svg,
        r#"<defs><linearGradient id="ldem-damage" x1="0" y1="1" x2="0" y2="0">"#
    );
    for (d, c) in DAMAGE_STOPS {
        let _ = writeln!(svg, r#"<stop offset="{d}" stop-color="{}"/>"#, c.hex());
    }
    let _ = writeln!(svg, "</linearGradient></defs>");
    let _ = writeln!(
        svg,
        r#"<g class="colour-bar"><text x="{:.1}" y="{:.1}" font-size="13" fill="{ink}">damage</text>
<rect x="{x:.1}" y="{y:.1}" width="16" height="{h:.1}" fill="url(#ldem-damage)" stroke="{ink}" stroke-width="0.6"/>
<text x="{:.1}" y="{:.1}" font-size="12" fill="{ink}">1 broken</text>
<text x="{:.1}" y="{:.1}" font-size="12" fill="{ink}">0.5</text>
<text x="{:.1}" y="{:.1}" font-size="12" fill="{ink}">0 intact</text></g>"#,
        x - 2.0,
        y - 8.0,
        x + 20.0,
        y + 9.0,
        x + 20.0,
        y + h / 2.0 + 4.0,
        x + 20.0,
        y + h
    );
}
