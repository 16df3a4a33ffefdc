//! Layout and drawing, shared by both back ends: ranges, ticks, margins, panels, legends,
//! drawn on a [`Canvas`].

use super::text::{GLYPH, text_width};
use super::{Color, Figure, Legend, Panel, Step, format_tick, nice_ticks};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Rect {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) w: f64,
    pub(super) h: f64,
}

impl Rect {
    pub(super) const fn new(x: f64, y: f64, w: f64, h: f64) -> Self {
        Self { x, y, w, h }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Stroke {
    pub(super) color: Color,
    pub(super) width: f64,
    pub(super) alpha: f64,
    /// Dash and gap lengths in pixels.
    pub(super) dash: Option<[f64; 2]>,
}

impl Stroke {
    pub(super) fn new(color: Color, width: f64, alpha: f64, dashed: bool) -> Self {
        let width = if width.is_finite() {
            width.clamp(0.5, 20.0)
        } else {
            1.5
        };
        let alpha = if alpha.is_finite() {
            alpha.clamp(0.0, 1.0)
        } else {
            1.0
        };
        let dash = dashed.then_some([6.0 * width, 4.0 * width]);
        Self {
            color,
            width,
            alpha,
            dash,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Anchor {
    Start,
    Middle,
    End,
}

/// How a string is placed: `(x, y)` is its anchor point on the vertical middle of the text.
#[derive(Debug, Clone, Copy)]
pub(super) struct TextStyle {
    pub(super) scale: u32,
    pub(super) anchor: Anchor,
    pub(super) color: Color,
    /// Written upwards (rotated −90°), always centred on the anchor point.
    pub(super) vertical: bool,
}

impl TextStyle {
    pub(super) fn new(scale: u32, anchor: Anchor, color: Color) -> Self {
        Self {
            scale,
            anchor,
            color,
            vertical: false,
        }
    }
}

/// What a back end draws; all coordinates in pixels, y down.
pub(super) trait Canvas {
    fn fill_rect(&mut self, r: Rect, color: Color, alpha: f64);
    fn polyline(&mut self, pts: &[(f64, f64)], stroke: &Stroke, clip: Option<Rect>);
    fn text(&mut self, x: f64, y: f64, text: &str, style: TextStyle);
}

/// Pixel coordinates are clamped to this magnitude, so far-off points stay finite and short.
pub(super) const FAR_PX: f64 = 1e6;

/// Fits `lo..hi` (or the data) into a range with positive finite span.
pub(super) fn resolve_range(fixed: Option<(f64, f64)>, data: impl Iterator<Item = f64>) -> (f64, f64) {
    if let Some((a, b)) = fixed {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        if lo.is_finite() && hi.is_finite() && hi - lo > 0.0 && (hi - lo).is_finite() {
            return (lo, hi);
        }
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in data.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return (0.0, 1.0);
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else if lo == 0.0 {
        0.5
    } else {
        0.1 * lo.abs()
    };
    let (lo, hi) = (lo - pad, hi + pad);
    if lo.is_finite() && hi.is_finite() && (hi - lo).is_finite() && hi > lo {
        (lo, hi)
    } else {
        (0.0, 1.0)
    }
}

/// One panel's ranges, ticks and plot area.
pub(super) struct PanelLayout {
    pub(super) cell: Rect,
    pub(super) plot: Rect,
    pub(super) x: (f64, f64),
    pub(super) y: (f64, f64),
    pub(super) xticks: Vec<(f64, String)>,
    pub(super) yticks: Vec<(f64, String)>,
}

impl PanelLayout {
    pub(super) fn px(&self, (x, y): (f64, f64)) -> (f64, f64) {
        let u = self.plot.x + (x - self.x.0) / (self.x.1 - self.x.0) * self.plot.w;
        let v = self.plot.y + self.plot.h - (y - self.y.0) / (self.y.1 - self.y.0) * self.plot.h;
        (u.clamp(-FAR_PX, FAR_PX), v.clamp(-FAR_PX, FAR_PX))
    }
}

pub(super) fn labelled_ticks(lo: f64, hi: f64, target: usize) -> Vec<(f64, String)> {
    let ticks = nice_ticks(lo, hi, target);
    let step = Step::new(lo, hi, target).unwrap_or(Step { m: 1.0, e: 0 });
    let mag = ticks.iter().map(|t| t.abs()).fold(0.0, f64::max);
    ticks
        .into_iter()
        .map(|t| (t, format_tick(t, step, mag)))
        .collect()
}

/// Sizes shared by layout and drawing, in pixels.
pub(super) struct Metrics {
    pub(super) s: u32,
    pub(super) pad: f64,
    pub(super) gap: f64,
    pub(super) tick: f64,
    pub(super) line_h: f64,
}

pub(super) fn layout(fig: &Figure) -> (Metrics, f64, Vec<PanelLayout>) {
    let (w, h) = fig.dims();
    let s = fig.text_scale.clamp(1, 8);
    let sf = f64::from(s);
    let m = Metrics {
        s,
        pad: 8.0 * sf,
        gap: 4.0 * sf,
        tick: 4.0 * sf,
        line_h: GLYPH * sf,
    };
    let title_h = if fig.title.is_empty() {
        m.pad
    } else {
        2.0 * m.line_h + 2.0 * m.pad
    };
    let n = fig.panels.len().max(1);
    let cols = fig.columns.clamp(1, n);
    let rows = n.div_ceil(cols);
    let (cw, ch) = (
        f64::from(w) / cols as f64,
        (f64::from(h) - title_h).max(1.0) / rows as f64,
    );
    let top = |p: &Panel| m.pad + if p.title.is_empty() { 0.0 } else { m.line_h + m.gap };
    let bottom = |p: &Panel| {
        m.tick
            + m.gap
            + m.line_h
            + if p.xlabel.is_empty() {
                0.0
            } else {
                m.gap + m.line_h
            }
            + m.pad
    };
    // y ticks first: they set the left margin, the same down a column so the axes line up.
    let mut panels: Vec<PanelLayout> = fig
        .panels
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let cell = Rect::new((i % cols) as f64 * cw, title_h + (i / cols) as f64 * ch, cw, ch);
            let xs = p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0));
            let ys = p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1));
            let x = resolve_range(p.x_range, xs.chain(p.vlines.iter().map(|l| l.at)));
            let y = resolve_range(p.y_range, ys.chain(p.hlines.iter().map(|l| l.at)));
            let plot_h = (ch - top(p) - bottom(p)).round().max(1.0);
            let target = (plot_h / (3.0 * m.line_h)).clamp(2.0, 8.0) as usize;
            let plot = Rect::new(0.0, (cell.y + top(p)).round(), 1.0, plot_h);
            PanelLayout {
                cell,
                plot,
                x,
                y,
                xticks: Vec::new(),
                yticks: labelled_ticks(y.0, y.1, target),
            }
        })
        .collect();
    // The left margin fits the widest y tick label and any y label of the column.
    let mut left = vec![0.0f64; cols];
    for (i, (l, p)) in panels.iter().zip(&fig.panels).enumerate() {
        let ylabel = if p.ylabel.is_empty() {
            0.0
        } else {
            m.line_h + 2.0 * m.gap
        };
        let ticks = l.yticks.iter().map(|t| text_width(&t.1, s)).fold(0.0, f64::max);
        left[i % cols] = left[i % cols].max(m.pad + ylabel + ticks + m.gap + m.tick);
    }
    for (i, l) in panels.iter_mut().enumerate() {
        l.plot.x = (l.cell.x + left[i % cols]).round();
        l.plot.w = (l.cell.x + l.cell.w - 3.0 * m.pad - l.plot.x).round().max(1.0);
        // As many x ticks as fit with two glyphs between labels.
        let mut target = (l.plot.w / (10.0 * m.line_h)).clamp(2.0, 10.0) as usize;
        loop {
            l.xticks = labelled_ticks(l.x.0, l.x.1, target);
            let need: f64 = l
                .xticks
                .iter()
                .map(|t| text_width(&t.1, s) + 2.0 * m.line_h)
                .sum();
            if need <= l.plot.w || target <= 2 {
                break;
            }
            target -= 1;
        }
    }
    (m, title_h, panels)
}

/// The centre of the 1-pixel line nearest to `v`, so 1-pixel lines stay sharp.
pub(super) fn snap(v: f64) -> f64 {
    v.floor() + 0.5
}

pub(super) fn render(fig: &Figure, c: &mut dyn Canvas) {
    let (w, h) = fig.dims();
    c.fill_rect(Rect::new(0.0, 0.0, f64::from(w), f64::from(h)), Color::WHITE, 1.0);
    let (m, title_h, layouts) = layout(fig);
    if !fig.title.is_empty() {
        c.text(
            f64::from(w) / 2.0,
            title_h / 2.0,
            &fig.title,
            TextStyle::new(2 * m.s, Anchor::Middle, Color::BLACK),
        );
    }
    for (p, l) in fig.panels.iter().zip(&layouts) {
        draw_panel(c, &m, p, l);
    }
}

pub(super) fn draw_panel(c: &mut dyn Canvas, m: &Metrics, p: &Panel, l: &PanelLayout) {
    let r = l.plot;
    let (x0, y0, x1, y1) = (r.x, r.y, r.x + r.w, r.y + r.h);
    let axis = Stroke::new(Color::DARK_GREY, 1.0, 1.0, false);
    let grid = Stroke::new(Color::rgb(225, 225, 225), 1.0, 1.0, false);
    let style = |anchor| TextStyle::new(m.s, anchor, Color::DARK_GREY);
    let xt: Vec<(f64, &str)> = l
        .xticks
        .iter()
        .map(|(v, s)| (snap(l.px((*v, 0.0)).0), s.as_str()))
        .collect();
    let yt: Vec<(f64, &str)> = l
        .yticks
        .iter()
        .map(|(v, s)| (snap(l.px((0.0, *v)).1), s.as_str()))
        .collect();
    if !p.no_grid {
        for &(x, _) in &xt {
            c.polyline(&[(x, y0), (x, y1)], &grid, Some(r));
        }
        for &(y, _) in &yt {
            c.polyline(&[(x0, y), (x1, y)], &grid, Some(r));
        }
    }
    for v in p.vlines.iter().filter(|v| v.at.is_finite()) {
        let x = l.px((v.at, 0.0)).0;
        c.polyline(
            &[(x, y0), (x, y1)],
            &Stroke::new(v.color, 1.5, 1.0, v.dashed),
            Some(r),
        );
    }
    for hl in p.hlines.iter().filter(|hl| hl.at.is_finite()) {
        let y = l.px((0.0, hl.at)).1;
        c.polyline(
            &[(x0, y), (x1, y)],
            &Stroke::new(hl.color, 1.5, 1.0, hl.dashed),
            Some(r),
        );
    }
    for s in &p.series {
        let stroke = Stroke::new(s.color, s.width, s.alpha, s.dashed);
        // Split at non-finite points: each finite run is its own polyline.
        for run in s.points.split(|q| !(q.0.is_finite() && q.1.is_finite())) {
            let px: Vec<(f64, f64)> = run.iter().map(|&q| l.px(q)).collect();
            if px.len() >= 2 {
                c.polyline(&px, &stroke, Some(r));
            }
        }
    }
    let (fx0, fy0, fx1, fy1) = (snap(x0 - 1.0), snap(y0 - 1.0), snap(x1), snap(y1));
    c.polyline(
        &[(fx0, fy0), (fx1, fy0), (fx1, fy1), (fx0, fy1), (fx0, fy0)],
        &axis,
        None,
    );
    let ly = fy1 + m.tick + m.gap + m.line_h / 2.0;
    for &(x, s) in &xt {
        c.polyline(&[(x, fy1), (x, fy1 + m.tick)], &axis, None);
        c.text(x, ly, s, style(Anchor::Middle));
    }
    for &(y, s) in &yt {
        c.polyline(&[(fx0 - m.tick, y), (fx0, y)], &axis, None);
        c.text(fx0 - m.tick - m.gap, y, s, style(Anchor::End));
    }
    let mid = (x0 + x1) / 2.0;
    if !p.title.is_empty() {
        let t = TextStyle::new(m.s, Anchor::Middle, Color::BLACK);
        c.text(mid, y0 - m.gap - m.line_h / 2.0, &p.title, t);
    }
    if !p.xlabel.is_empty() {
        c.text(mid, ly + m.line_h + m.gap, &p.xlabel, style(Anchor::Middle));
    }
    if !p.ylabel.is_empty() {
        let v = TextStyle {
            vertical: true,
            ..style(Anchor::Middle)
        };
        c.text(l.cell.x + m.pad + m.line_h / 2.0, (y0 + y1) / 2.0, &p.ylabel, v);
    }
    draw_legend(c, m, p, r);
}

pub(super) fn draw_legend(c: &mut dyn Canvas, m: &Metrics, p: &Panel, r: Rect) {
    let mut entries: Vec<(&str, Stroke)> = Vec::new();
    let lines = p
        .series
        .iter()
        .map(|s| (&s.label, Stroke::new(s.color, s.width, 1.0, s.dashed)));
    let refs = p
        .vlines
        .iter()
        .chain(&p.hlines)
        .map(|v| (&v.label, Stroke::new(v.color, 1.5, 1.0, v.dashed)));
    for (label, stroke) in lines.chain(refs) {
        if let Some(label) = label.as_deref().filter(|l| !entries.iter().any(|e| e.0 == *l)) {
            entries.push((label, stroke));
        }
    }
    if entries.is_empty() || p.legend == Legend::Hidden {
        return;
    }
    let sample = 3.0 * m.line_h;
    let row_h = m.line_h + m.gap * 1.5;
    let label_w = entries.iter().map(|e| text_width(e.0, m.s)).fold(0.0, f64::max);
    let (bw, bh) = (
        m.gap * 3.0 + sample + label_w + m.gap,
        row_h * entries.len() as f64 + m.gap * 1.5,
    );
    let inset = m.gap * 1.5;
    let left = matches!(p.legend, Legend::UpperLeft | Legend::LowerLeft);
    let upper = matches!(p.legend, Legend::UpperLeft | Legend::UpperRight);
    let bx = (if left { r.x + inset } else { r.x + r.w - inset - bw }).round();
    let by = (if upper {
        r.y + inset
    } else {
        r.y + r.h - inset - bh
    })
    .round();
    c.fill_rect(Rect::new(bx, by, bw, bh), Color::WHITE, 0.85);
    let frame = Stroke::new(Color::rgb(190, 190, 190), 1.0, 1.0, false);
    let (fx0, fy0, fx1, fy1) = (snap(bx), snap(by), snap(bx + bw - 1.0), snap(by + bh - 1.0));
    c.polyline(
        &[(fx0, fy0), (fx1, fy0), (fx1, fy1), (fx0, fy1), (fx0, fy0)],
        &frame,
        None,
    );
    for (i, (label, stroke)) in entries.iter().enumerate() {
        let y = by + m.gap * 1.5 + row_h * i as f64 + m.line_h / 2.0;
        let sx = bx + m.gap * 1.5;
        c.polyline(&[(sx, y), (sx + sample, y)], stroke, None);
        let t = TextStyle::new(m.s, Anchor::Start, Color::BLACK);
        c.text(sx + sample + m.gap * 1.5, y, label, t);
    }
}
