//! Text: the bundled font, its size at a text scale, and the width the layout gives a string.

use ab_glyph::{Font as _, FontRef, GlyphId};

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/LICENSE_DEJAVU`), the font of
/// both back ends: the PNG draws its outlines, the SVG names it, the layout measures it.
pub(super) static FONT_TTF: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The bundled font, parsed once.
#[allow(
    clippy::expect_used,
    reason = "the font is compiled in and a test parses it: a failure is a build fault"
)]
pub(super) fn font() -> &'static FontRef<'static> {
    static FONT: std::sync::OnceLock<FontRef<'static>> = std::sync::OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(FONT_TTF).expect("the bundled DejaVu Sans parses"))
}

/// Pixels per font unit at text `scale`.
pub(super) fn font_unit_px(f: &FontRef<'_>, scale: u32) -> f64 {
    font_px(scale) / f64::from(f.units_per_em().unwrap_or(2048.0))
}

/// Height of a line of text in the layout at scale 1 \[px\] (about the capitals' height of
/// [`font_px`]; descenders reach into the gaps).
pub(super) const GLYPH: f64 = 8.0;

/// Font size at text `scale` \[px\].
pub(super) fn font_px(scale: u32) -> f64 {
    11.0 * f64::from(scale)
}

/// The glyphs of `text` and their pen positions along the baseline \[font units\], with
/// the advance of the whole string: the font's advances and kerning (combining marks take
/// no room).
pub(super) fn glyphs(f: &FontRef<'_>, text: &str) -> (Vec<(GlyphId, f32)>, f32) {
    let mut out = Vec::with_capacity(text.len());
    let mut pen = 0.0f32;
    let mut prev = None;
    for ch in text.chars() {
        let id = f.glyph_id(ch);
        if let Some(p) = prev {
            pen += f.kern_unscaled(p, id);
        }
        out.push((id, pen));
        pen += f.h_advance_unscaled(id);
        prev = Some(id);
    }
    (out, pen)
}

/// Width in pixels of `text` at `scale`.
pub(super) fn text_width(text: &str, scale: u32) -> f64 {
    let f = font();
    f64::from(glyphs(f, text).1) * font_unit_px(f, scale)
}
