//! The PNG back end: tiny-skia paints, the bundled font gives the glyph outlines.

use std::io;

use ab_glyph::{Font as _, OutlineCurve};
use tiny_skia::{FillRule, LineCap, LineJoin, Mask, Paint, PathBuilder, Pixmap, StrokeDash, Transform};

use super::Color;
use super::layout::{Anchor, Canvas, Rect, Stroke, TextStyle};
use super::text::{font, font_px, font_unit_px, glyphs, text_width};

/// An RGBA pixmap (opaque: the figure starts white) and the clip masks made so far.
pub(super) struct Pixels {
    pub(super) pixmap: Pixmap,
    pub(super) masks: Vec<(Rect, Mask)>,
}

impl Pixels {
    pub(super) fn new(w: u32, h: u32) -> io::Result<Self> {
        let pixmap = Pixmap::new(w, h).ok_or_else(|| io::Error::other(format!("no {w}×{h} pixmap")))?;
        Ok(Self {
            pixmap,
            masks: Vec::new(),
        })
    }

    pub(super) fn paint(color: Color, alpha: f64) -> Paint<'static> {
        let mut paint = Paint::default();
        let a = (alpha.clamp(0.0, 1.0) * 255.0).round() as u8;
        paint.set_color_rgba8(color.r, color.g, color.b, a);
        paint.anti_alias = true;
        paint
    }

    /// The mask of `clip` (made once per rectangle).
    pub(super) fn mask(&mut self, clip: Rect) -> Option<usize> {
        if let Some(i) = self.masks.iter().position(|(r, _)| *r == clip) {
            return Some(i);
        }
        let rect = tiny_skia::Rect::from_xywh(clip.x as f32, clip.y as f32, clip.w as f32, clip.h as f32)?;
        let mut mask = Mask::new(self.pixmap.width(), self.pixmap.height())?;
        mask.fill_path(
            &PathBuilder::from_rect(rect),
            FillRule::Winding,
            false,
            Transform::identity(),
        );
        self.masks.push((clip, mask));
        Some(self.masks.len() - 1)
    }
}

impl Canvas for Pixels {
    fn fill_rect(&mut self, r: Rect, color: Color, alpha: f64) {
        if let Some(rect) = tiny_skia::Rect::from_xywh(r.x as f32, r.y as f32, r.w as f32, r.h as f32) {
            self.pixmap
                .fill_rect(rect, &Self::paint(color, alpha), Transform::identity(), None);
        }
    }

    fn polyline(&mut self, pts: &[(f64, f64)], stroke: &Stroke, clip: Option<Rect>) {
        let mut pb = PathBuilder::new();
        for (i, &(x, y)) in pts.iter().enumerate() {
            if i == 0 {
                pb.move_to(x as f32, y as f32);
            } else {
                pb.line_to(x as f32, y as f32);
            }
        }
        let Some(path) = pb.finish() else { return };
        let style = tiny_skia::Stroke {
            width: stroke.width as f32,
            line_cap: LineCap::Round,
            line_join: LineJoin::Round,
            dash: stroke
                .dash
                .and_then(|[on, off]| StrokeDash::new(vec![on as f32, off as f32], 0.0)),
            ..tiny_skia::Stroke::default()
        };
        let paint = Self::paint(stroke.color, stroke.alpha);
        let mask = clip.and_then(|r| self.mask(r));
        let mask = mask.map(|i| &self.masks[i].1);
        // One path, stroked once: a light line darkens its joins no more than SVG does.
        self.pixmap
            .stroke_path(&path, &paint, &style, Transform::identity(), mask);
    }

    fn text(&mut self, x: f64, y: f64, text: &str, style: TextStyle) {
        let f = font();
        let k = font_unit_px(f, style.scale);
        let width = text_width(text, style.scale);
        let start = match (style.anchor, style.vertical) {
            (Anchor::Middle, _) | (_, true) => -width / 2.0,
            (Anchor::Start, false) => 0.0,
            (Anchor::End, false) => -width,
        };
        // Glyph outlines in font units (y up) along a baseline 0.35 em below the anchor, as
        // the SVG places its text; rotated −90° about the anchor when vertical.
        let mut pb = PathBuilder::new();
        for (id, pen) in glyphs(f, text).0 {
            let Some(outline) = f.outline(id) else { continue };
            let mut at = None;
            for curve in &outline.curves {
                let (first, last) = match curve {
                    OutlineCurve::Line(a, b) => (a, b),
                    OutlineCurve::Quad(a, _, b) => (a, b),
                    OutlineCurve::Cubic(a, _, _, b) => (a, b),
                };
                if at != Some((first.x, first.y)) {
                    pb.move_to(pen + first.x, first.y);
                }
                match curve {
                    OutlineCurve::Line(_, b) => pb.line_to(pen + b.x, b.y),
                    OutlineCurve::Quad(_, c, b) => pb.quad_to(pen + c.x, c.y, pen + b.x, b.y),
                    OutlineCurve::Cubic(_, c1, c2, b) => {
                        pb.cubic_to(pen + c1.x, c1.y, pen + c2.x, c2.y, pen + b.x, b.y);
                    }
                }
                at = Some((last.x, last.y));
            }
        }
        let Some(path) = pb.finish() else { return };
        let size = font_px(style.scale);
        let local = Transform::from_row(k as f32, 0.0, 0.0, -k as f32, start as f32, (0.35 * size) as f32);
        let place = if style.vertical {
            Transform::from_translate(x as f32, y as f32).pre_rotate(-90.0)
        } else {
            Transform::from_translate(x as f32, y as f32)
        };
        self.pixmap.fill_path(
            &path,
            &Self::paint(style.color, 1.0),
            FillRule::Winding,
            place.pre_concat(local),
            None,
        );
    }
}
