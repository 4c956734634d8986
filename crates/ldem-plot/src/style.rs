//! Colours, fonts and sizes shared by every picture.
//!
//! The text of every SVG names [`FONT_FAMILY`]; [`crate::svg_to_png`] renders it with the
//! DejaVu Sans font shipped inside this crate ([`FONT_DATA`]), so no system font is needed.

/// An RGB colour, 8 bits per channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// The colour as an SVG/CSS hex string, upper case as plotters writes it (`#1F77B4`).
    pub fn hex(self) -> String {
        format!("#{:02X}{:02X}{:02X}", self.0, self.1, self.2)
    }

    /// Linear interpolation between two colours, `t` in `[0, 1]`.
    pub fn lerp(self, other: Rgb, t: f64) -> Rgb {
        let t = t.clamp(0.0, 1.0);
        let mix = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * t).round() as u8;
        Rgb(
            mix(self.0, other.0),
            mix(self.1, other.1),
            mix(self.2, other.2),
        )
    }
}

/// The family name written in every SVG `font-family` attribute. The first name is the
/// embedded font; the generic fallback helps browsers that lack it.
pub const FONT_FAMILY: &str = "DejaVu Sans, sans-serif";

/// The family name of the embedded font, as stored in the font file.
pub const EMBEDDED_FONT_NAME: &str = "DejaVu Sans";

/// DejaVu Sans 2.37 (Debian package fonts-dejavu-core), licence in `fonts/LICENSE-DejaVu.txt`
/// (Bitstream Vera licence; DejaVu changes are in the public domain).
pub static FONT_DATA: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// Line colours, one per series in order, repeating after the last
/// (the "Tableau 10" palette, matplotlib's default cycle).
pub const PALETTE: [Rgb; 10] = [
    Rgb(0x1F, 0x77, 0xB4),
    Rgb(0xFF, 0x7F, 0x0E),
    Rgb(0x2C, 0xA0, 0x2C),
    Rgb(0xD6, 0x27, 0x28),
    Rgb(0x94, 0x67, 0xBD),
    Rgb(0x8C, 0x56, 0x4B),
    Rgb(0xE3, 0x77, 0xC2),
    Rgb(0x7F, 0x7F, 0x7F),
    Rgb(0xBC, 0xBD, 0x22),
    Rgb(0x17, 0xBE, 0xCF),
];

/// Colour of the `i`-th series.
pub fn series_colour(i: usize) -> Rgb {
    PALETTE[i % PALETTE.len()]
}

/// Colour of text, axes and frames.
pub const INK: Rgb = Rgb(0x22, 0x22, 0x22);
/// Colour of the major grid lines.
pub const GRID: Rgb = Rgb(0xDD, 0xDD, 0xDD);
/// Colour of the minor grid lines.
pub const GRID_LIGHT: Rgb = Rgb(0xF0, 0xF0, 0xF0);

/// Colour of a broken bar in the lattice picture (strong red).
pub const BROKEN: Rgb = Rgb(0xC0, 0x00, 0x00);
/// Colour of an intact bar in the lattice picture (faint grey-blue).
pub const INTACT: Rgb = Rgb(0x9A, 0xAE, 0xC6);
/// Colour of the body's bounding-box outline in the lattice picture.
pub const OUTLINE: Rgb = Rgb(0x55, 0x55, 0x55);

/// Stops of the damage colour map: damage value and colour, from intact to broken.
pub const DAMAGE_STOPS: [(f64, Rgb); 5] = [
    (0.0, INTACT),
    (0.25, Rgb(0xF2, 0xD0, 0x8C)),
    (0.5, Rgb(0xF5, 0x9A, 0x4A)),
    (0.75, Rgb(0xE0, 0x4A, 0x26)),
    (1.0, BROKEN),
];

/// The damage colour map: faint grey-blue at 0 (intact) through yellow and orange to strong red
/// at 1 (broken). Values outside `[0, 1]` are clamped and NaN counts as 0.
pub fn damage_colour(d: f64) -> Rgb {
    let d = if d.is_nan() { 0.0 } else { d.clamp(0.0, 1.0) };
    for w in DAMAGE_STOPS.windows(2) {
        let ((d0, c0), (d1, c1)) = (w[0], w[1]);
        if d <= d1 {
            return c0.lerp(c1, (d - d0) / (d1 - d0));
        }
    }
    BROKEN
}

/// Smallest width or height, in pixels, of any picture.
pub const MIN_SIDE: u32 = 64;
/// Largest width or height, in pixels, of any picture.
pub const MAX_SIDE: u32 = 16_384;

/// Checks a requested picture size against [`MIN_SIDE`] and [`MAX_SIDE`].
pub fn check_size(width: u32, height: u32) -> Result<(), crate::PlotError> {
    let ok = |s: u32| (MIN_SIDE..=MAX_SIDE).contains(&s);
    if ok(width) && ok(height) {
        Ok(())
    } else {
        Err(crate::PlotError::InvalidSize {
            width,
            height,
            min: MIN_SIDE,
            max: MAX_SIDE,
        })
    }
}

/// Escapes text for use in SVG character data or attribute values.
pub fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if (c as u32) < 0x20 && c != '\t' && c != '\n' => {}
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn damage_map_ends_and_monotone_redness() {
        assert_eq!(damage_colour(0.0), INTACT);
        assert_eq!(damage_colour(1.0), BROKEN);
        assert_eq!(damage_colour(7.0), BROKEN);
        assert_eq!(damage_colour(f64::NAN), INTACT);
        // blue channel falls from intact to broken
        assert!(damage_colour(0.5).2 < INTACT.2);
    }

    #[test]
    fn size_limits() {
        assert!(check_size(800, 500).is_ok());
        assert!(check_size(0, 500).is_err());
        assert!(check_size(800, 100_000).is_err());
    }

    #[test]
    fn escape() {
        assert_eq!(xml_escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}
