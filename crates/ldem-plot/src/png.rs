//! SVG -> PNG rendering with resvg, using only the font embedded in this crate.

use std::sync::{Arc, OnceLock};

use resvg::tiny_skia;
use resvg::usvg;

use crate::PlotError;
use crate::style::{EMBEDDED_FONT_NAME, FONT_DATA, MAX_SIDE};

/// The font database: the embedded DejaVu Sans only (no system fonts are read), also
/// standing in for the generic families `sans-serif`, `serif`, `monospace`, ...
fn font_db() -> Arc<usvg::fontdb::Database> {
    static DB: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = usvg::fontdb::Database::new();
        db.load_font_data(FONT_DATA.to_vec());
        db.set_sans_serif_family(EMBEDDED_FONT_NAME);
        db.set_serif_family(EMBEDDED_FONT_NAME);
        db.set_monospace_family(EMBEDDED_FONT_NAME);
        db.set_cursive_family(EMBEDDED_FONT_NAME);
        db.set_fantasy_family(EMBEDDED_FONT_NAME);
        Arc::new(db)
    })
    .clone()
}

/// Renders an SVG document to PNG bytes at the size given by the SVG's `width`/`height`,
/// on a white background. Text is set in the embedded DejaVu Sans whatever family it names.
///
/// Errors: the SVG does not parse, its size is zero or larger than 16384 pixels a side, or
/// PNG encoding fails.
pub fn svg_to_png(svg: &str) -> Result<Vec<u8>, PlotError> {
    let opt = usvg::Options {
        font_family: EMBEDDED_FONT_NAME.to_string(),
        fontdb: font_db(),
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_str(svg, &opt).map_err(|e| PlotError::Svg(e.to_string()))?;
    let size = tree.size().to_int_size();
    let (w, h) = (size.width(), size.height());
    if w > MAX_SIDE || h > MAX_SIDE {
        return Err(PlotError::InvalidSize {
            width: w,
            height: h,
            min: 1,
            max: MAX_SIDE,
        });
    }
    let mut pixmap = tiny_skia::Pixmap::new(w, h).ok_or(PlotError::InvalidSize {
        width: w,
        height: h,
        min: 1,
        max: MAX_SIDE,
    })?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        tiny_skia::Transform::identity(),
        &mut pixmap.as_mut(),
    );
    pixmap
        .encode_png()
        .map_err(|e| PlotError::Png(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_font_is_found() {
        let db = font_db();
        assert_eq!(db.len(), 1);
        let q = usvg::fontdb::Query {
            families: &[usvg::fontdb::Family::SansSerif],
            ..Default::default()
        };
        assert!(db.query(&q).is_some());
    }

    #[test]
    fn bad_svg_is_an_error() {
        assert!(matches!(svg_to_png("not svg"), Err(PlotError::Svg(_))));
        assert!(
            svg_to_png("<svg xmlns='http://www.w3.org/2000/svg' width='0' height='10'/>").is_err()
        );
    }

    #[test]
    fn text_is_drawn_with_the_embedded_font() {
        // a text element alone: if the font were missing, the picture would stay white
        let svg = r##"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="60">
            <text x="10" y="40" font-family="Nonexistent Family" font-size="30" fill="#000">Ag 1e-4</text></svg>"##;
        let png = svg_to_png(svg).unwrap();
        let pm = tiny_skia::Pixmap::decode_png(&png).unwrap();
        let dark = pm.pixels().iter().filter(|p| p.red() < 100).count();
        assert!(dark > 100, "only {dark} dark pixels: glyphs not rendered");
    }
}
