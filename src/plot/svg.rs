//! The SVG back end: SVG 1.1 text.

use std::fmt::Write as _;

use super::Color;
use super::layout::{Anchor, Canvas, Rect, Stroke, TextStyle};
use super::text::font_px;

pub(super) struct Svg {
    pub(super) out: String,
    pub(super) clips: Vec<Rect>,
}

pub(super) fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // Control characters are not allowed in XML 1.0.
            c if (c as u32) < 0x20 && c != '\t' && c != '\n' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

impl Canvas for Svg {
    fn fill_rect(&mut self, r: Rect, color: Color, alpha: f64) {
        let _ = writeln!(
            self.out,
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\" fill-opacity=\"{alpha:.3}\"/>",
            r.x,
            r.y,
            r.w,
            r.h,
            color.hex()
        );
    }

    fn polyline(&mut self, pts: &[(f64, f64)], stroke: &Stroke, clip: Option<Rect>) {
        let clip_attr = match clip {
            None => String::new(),
            Some(r) => {
                let id = match self.clips.iter().position(|c| *c == r) {
                    Some(id) => id,
                    None => {
                        self.clips.push(r);
                        let id = self.clips.len() - 1;
                        let _ = writeln!(
                            self.out,
                            "<clipPath id=\"c{id}\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath>",
                            r.x, r.y, r.w, r.h
                        );
                        id
                    }
                };
                format!(" clip-path=\"url(#c{id})\"")
            }
        };
        let dash = stroke
            .dash
            .map(|[on, off]| format!(" stroke-dasharray=\"{on:.1},{off:.1}\""))
            .unwrap_or_default();
        let _ = write!(self.out, "<polyline points=\"");
        for (i, (x, y)) in pts.iter().enumerate() {
            let _ = write!(self.out, "{}{x:.2},{y:.2}", if i == 0 { "" } else { " " });
        }
        let _ = writeln!(
            self.out,
            "\" fill=\"none\" stroke=\"{}\" stroke-width=\"{}\" stroke-opacity=\"{:.3}\" \
             stroke-linejoin=\"round\" stroke-linecap=\"round\"{dash}{clip_attr}/>",
            stroke.color.hex(),
            stroke.width,
            stroke.alpha
        );
    }

    fn text(&mut self, x: f64, y: f64, text: &str, style: TextStyle) {
        let size = font_px(style.scale);
        let anchor = match (style.anchor, style.vertical) {
            (Anchor::Middle, _) | (_, true) => "middle",
            (Anchor::Start, false) => "start",
            (Anchor::End, false) => "end",
        };
        let rotate = if style.vertical {
            format!(" transform=\"rotate(-90 {x:.1} {y:.1})\"")
        } else {
            String::new()
        };
        let _ = writeln!(
            self.out,
            "<text x=\"{x:.1}\" y=\"{:.1}\" font-family=\"DejaVu Sans, Verdana, sans-serif\" font-size=\"{size}\" \
             text-anchor=\"{anchor}\" fill=\"{}\"{rotate}>{}</text>",
            y + 0.35 * size,
            style.color.hex(),
            escape(text)
        );
    }
}
