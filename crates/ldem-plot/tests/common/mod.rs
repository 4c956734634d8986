//! Helpers shared by the integration tests: a small SVG element scanner and PNG checks.
#![allow(dead_code)]

use std::collections::HashMap;

use resvg::tiny_skia::Pixmap;

/// One SVG element: its attributes and its text content (for `<text>`), trimmed.
#[derive(Debug, Clone)]
pub struct Element {
    pub attrs: HashMap<String, String>,
    pub text: String,
}

impl Element {
    pub fn attr(&self, name: &str) -> &str {
        self.attrs.get(name).map(String::as_str).unwrap_or("")
    }

    pub fn num(&self, name: &str) -> f64 {
        self.attr(name)
            .parse()
            .unwrap_or_else(|_| panic!("attribute {name} of {:?} is not a number", self.attrs))
    }
}

/// All `<tag ...>` elements of an SVG document, in document order.
pub fn elements(svg: &str, tag: &str) -> Vec<Element> {
    let open = format!("<{tag} ");
    let close = format!("</{tag}>");
    let mut out = Vec::new();
    let mut rest = svg;
    while let Some(i) = rest.find(&open) {
        rest = &rest[i + open.len()..];
        let end = rest.find('>').expect("unterminated tag");
        let head = &rest[..end];
        let self_closing = head.ends_with('/');
        let attrs = parse_attrs(head.trim_end_matches('/'));
        let text = if self_closing {
            String::new()
        } else {
            let body = &rest[end + 1..];
            let stop = body.find(&close).unwrap_or(0);
            body[..stop].trim().to_string()
        };
        out.push(Element { attrs, text });
        rest = &rest[end..];
    }
    out
}

fn parse_attrs(s: &str) -> HashMap<String, String> {
    let mut map = HashMap::new();
    let mut rest = s.trim();
    while let Some(eq) = rest.find('=') {
        let name = rest[..eq].trim().to_string();
        let after = &rest[eq + 1..];
        let q = after.chars().next().expect("attribute value");
        let after = &after[1..];
        let stop = after.find(q).expect("closing quote");
        map.insert(name, after[..stop].to_string());
        rest = after[stop + 1..].trim_start();
    }
    map
}

/// Points of a `points="x,y x,y"` polyline attribute.
pub fn polyline_points(e: &Element) -> Vec<(f64, f64)> {
    e.attr("points")
        .split_whitespace()
        .map(|p| {
            let (x, y) = p.split_once(',').expect("x,y");
            (x.parse().unwrap(), y.parse().unwrap())
        })
        .collect()
}

/// Segments `M x y L x y` of a path `d` attribute written by the lattice picture.
pub fn path_segments(d: &str) -> Vec<((f64, f64), (f64, f64))> {
    d.split('M')
        .filter(|s| !s.is_empty())
        .map(|seg| {
            let (a, b) = seg.split_once('L').expect("M..L.. segment");
            let p = |s: &str| {
                let mut it = s.split_whitespace().map(|v| v.parse::<f64>().unwrap());
                (it.next().unwrap(), it.next().unwrap())
            };
            (p(a), p(b))
        })
        .collect()
}

/// Checks the PNG signature and IHDR chunk; returns (width, height) read from IHDR.
pub fn png_header_size(png: &[u8]) -> (u32, u32) {
    assert!(png.len() > 33, "PNG too short: {} bytes", png.len());
    assert_eq!(
        &png[..8],
        &[137, 80, 78, 71, 13, 10, 26, 10],
        "PNG signature"
    );
    assert_eq!(&png[8..12], &[0, 0, 0, 13], "IHDR length");
    assert_eq!(&png[12..16], b"IHDR", "first chunk is IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&png[16..20]), be(&png[20..24]))
}

pub fn decode(png: &[u8]) -> Pixmap {
    Pixmap::decode_png(png).expect("PNG decodes")
}

pub fn distinct_colours(pm: &Pixmap) -> usize {
    let mut set = std::collections::HashSet::new();
    for p in pm.pixels() {
        set.insert((p.red(), p.green(), p.blue()));
    }
    set.len()
}

/// Whether some pixel within `r` pixels of `(x, y)` is within `tol` (per channel) of `rgb`.
pub fn colour_near(pm: &Pixmap, x: f64, y: f64, r: i32, rgb: (u8, u8, u8), tol: i32) -> bool {
    let (cx, cy) = (x.round() as i32, y.round() as i32);
    for dy in -r..=r {
        for dx in -r..=r {
            let (px, py) = (cx + dx, cy + dy);
            if px < 0 || py < 0 || px >= pm.width() as i32 || py >= pm.height() as i32 {
                continue;
            }
            let p = pm.pixel(px as u32, py as u32).unwrap();
            let d = [
                (i32::from(p.red()) - i32::from(rgb.0)).abs(),
                (i32::from(p.green()) - i32::from(rgb.1)).abs(),
                (i32::from(p.blue()) - i32::from(rgb.2)).abs(),
            ];
            if d.iter().all(|&v| v <= tol) {
                return true;
            }
        }
    }
    false
}

/// Number of pixels darker than `level` (all channels) in the rectangle.
pub fn dark_pixels(pm: &Pixmap, x0: u32, y0: u32, x1: u32, y1: u32, level: u8) -> usize {
    let mut n = 0;
    for y in y0..y1.min(pm.height()) {
        for x in x0..x1.min(pm.width()) {
            let p = pm.pixel(x, y).unwrap();
            if p.red() < level && p.green() < level && p.blue() < level {
                n += 1;
            }
        }
    }
    n
}
