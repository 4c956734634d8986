//! Pictures side by side: several SVG documents stacked into one.

use crate::PlotError;

/// The `width` and `height` attributes of an SVG document's root element.
fn size_of(svg: &str) -> Option<(f64, f64)> {
    let start = svg.find("<svg")?;
    let end = start + svg[start..].find('>')?;
    let tag = &svg[start..end];
    let attr = |name: &str| -> Option<f64> {
        let key = format!(" {name}=\"");
        let at = tag.find(&key)? + key.len();
        let len = tag[at..].find('"')?;
        tag[at..at + len].trim_end_matches("px").parse().ok()
    };
    Some((attr("width")?, attr("height")?))
}

/// The documents `svgs` one below the other, in order, as one document as wide as the widest.
/// Each keeps its own coordinates (nested `<svg>` elements placed by `x` and `y`).
pub fn stack_svgs(svgs: &[String]) -> Result<String, PlotError> {
    let mut body = String::new();
    let (mut width, mut height) = (0.0f64, 0.0f64);
    for (k, svg) in svgs.iter().enumerate() {
        let (w, h) = size_of(svg).ok_or_else(|| {
            PlotError::InvalidInput(format!(
                "picture {k} has no <svg> root with a width and a height"
            ))
        })?;
        let start = svg.find("<svg").unwrap_or(0);
        body.push_str(&format!("<svg x=\"0\" y=\"{height}\""));
        body.push_str(&svg[start + 4..]);
        body.push('\n');
        width = width.max(w);
        height += h;
    }
    Ok(format!(
        "<svg width=\"{width}\" height=\"{height}\" viewBox=\"0 0 {width} {height}\" xmlns=\"http://www.w3.org/2000/svg\">\n{body}</svg>\n"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(w: u32, h: u32, colour: &str) -> String {
        format!(
            "<svg width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" xmlns=\"http://www.w3.org/2000/svg\"><rect x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\" fill=\"{colour}\"/></svg>"
        )
    }

    #[test]
    fn stacked_pictures_keep_their_sizes_and_render_one_below_the_other() {
        let svg = stack_svgs(&[rect(40, 10, "#FF0000"), rect(30, 20, "#0000FF")]).unwrap();
        assert_eq!(size_of(&svg), Some((40.0, 30.0)));
        let png = crate::svg_to_png(&svg).unwrap();
        // The pixels of the stacked picture, rendered as `svg_to_png` renders it.
        let tree = resvg::usvg::Tree::from_str(&svg, &resvg::usvg::Options::default()).unwrap();
        let mut pix = resvg::tiny_skia::Pixmap::new(40, 30).unwrap();
        resvg::render(
            &tree,
            resvg::tiny_skia::Transform::default(),
            &mut pix.as_mut(),
        );
        let at = |x: u32, y: u32| {
            let p = pix.pixel(x, y).unwrap();
            (p.red(), p.green(), p.blue(), p.alpha())
        };
        assert_eq!(at(5, 5), (255, 0, 0, 255), "the first picture on top");
        assert_eq!(at(5, 25), (0, 0, 255, 255), "the second below it");
        assert_eq!(at(35, 25).3, 0, "nothing right of the narrower one");
        assert!(png.starts_with(b"\x89PNG"));
        assert!(stack_svgs(&["<g/>".to_string()]).is_err());
    }
}
