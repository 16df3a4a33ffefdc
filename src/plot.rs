//! Line plots for the CLI (`catchds repro fig3`, demo plots): one [`Figure`] of panels laid
//! out once and drawn by two back ends, SVG 1.1 text ([`Figure::to_svg`]) and an RGB PNG
//! ([`Figure::to_png`]), so both files show the same thing. Fig. 3 of Kim, Gribovskaya &
//! Billard (Humanoids 2010) is one panel per dimension of ξ = [x, y, z, ox, oy, oz, ρ] over
//! time, demonstrations as light lines, target jumps as vertical lines.
//!
//! The PNG rasteriser is distance based: a pixel is covered by `w/2 + 0.5 − d` (clamped to
//! [0, 1]), `d` its centre's distance to the segment, so lines are anti-aliased with round
//! joins and caps. A polyline is accumulated in a coverage mask (max over its segments) and
//! composited once, which is what SVG's `stroke-opacity` does: a light line does not darken
//! where its segments meet. Text uses the 8×8 glyphs of `font8x8`, scaled by whole pixels.
//! Non-finite points break a line; empty panels draw empty axes; nothing here panics on data.
//!
//! ```ignore
//! let panel = Panel::new("x [m]").xlabel("t [s]").series(Series::new(pts, palette(0)).label("DS"));
//! Figure::new("Fig. 3").columns(2).panel(panel).save("fig3.svg", "fig3.png")?;
//! ```

#![allow(
    dead_code,
    reason = "a small plotting API; each command uses the part it needs"
)]

use std::fmt::Write as _;
use std::io;
use std::path::Path;

/// An sRGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Color {
    /// Red, 0–255.
    pub r: u8,
    /// Green, 0–255.
    pub g: u8,
    /// Blue, 0–255.
    pub b: u8,
}

impl Color {
    /// A colour from its three channels.
    pub const fn rgb(r: u8, g: u8, b: u8) -> Self {
        Self { r, g, b }
    }
    /// Black.
    pub const BLACK: Self = Self::rgb(0, 0, 0);
    /// White, the background.
    pub const WHITE: Self = Self::rgb(255, 255, 255);
    /// Dark grey, for axes and text.
    pub const DARK_GREY: Self = Self::rgb(60, 60, 60);
    /// Mid grey, for demonstrations.
    pub const GREY: Self = Self::rgb(128, 128, 128);

    fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.r, self.g, self.b)
    }
}

/// Eight distinguishable line colours (the Tableau 10 hues).
pub const PALETTE: [Color; 8] = [
    Color::rgb(31, 119, 180),
    Color::rgb(214, 39, 40),
    Color::rgb(44, 160, 44),
    Color::rgb(255, 127, 14),
    Color::rgb(148, 103, 189),
    Color::rgb(140, 86, 75),
    Color::rgb(227, 119, 194),
    Color::rgb(23, 190, 207),
];

/// The `i`-th palette colour, cycling.
pub fn palette(i: usize) -> Color {
    PALETTE[i % PALETTE.len()]
}

/// One polyline in a panel, in data coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend entry; `None` keeps the line out of the legend (default: `None`).
    pub label: Option<String>,
    /// The points, drawn in order; a non-finite coordinate breaks the line there.
    pub points: Vec<(f64, f64)>,
    /// Line colour.
    pub color: Color,
    /// Line width in pixels, clamped to [0.5, 20] (default: `1.5`).
    pub width: f64,
    /// Opacity in [0, 1]; ~0.3 for light demonstration lines (default: `1.0`).
    pub alpha: f64,
    /// Dashed (dash 6w, gap 4w for width w) instead of solid (default: `false`).
    pub dashed: bool,
}

impl Series {
    /// A solid, opaque, unlabelled line through `points`.
    pub fn new(points: Vec<(f64, f64)>, color: Color) -> Self {
        Self {
            label: None,
            points,
            color,
            width: 1.5,
            alpha: 1.0,
            dashed: false,
        }
    }
    /// A line through `(xs[i], ys[i])`, as many points as the shorter slice.
    pub fn from_xy(xs: &[f64], ys: &[f64], color: Color) -> Self {
        Self::new(xs.iter().copied().zip(ys.iter().copied()).collect(), color)
    }
    /// Sets the legend label.
    #[must_use]
    pub fn label(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }
    /// Sets the line width in pixels.
    #[must_use]
    pub fn width(mut self, width: f64) -> Self {
        self.width = width;
        self
    }
    /// Sets the opacity.
    #[must_use]
    pub fn alpha(mut self, alpha: f64) -> Self {
        self.alpha = alpha;
        self
    }
    /// Makes the line dashed.
    #[must_use]
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
}

/// A vertical reference line across a panel at `x`, e.g. the time of a target jump.
#[derive(Debug, Clone, PartialEq)]
pub struct VLine {
    /// Position in data coordinates.
    pub x: f64,
    /// Line colour.
    pub color: Color,
    /// Legend entry (lines sharing a label share one entry) (default: `None`).
    pub label: Option<String>,
    /// Dashed (default: `true`).
    pub dashed: bool,
}

impl VLine {
    /// A dashed, unlabelled vertical line.
    pub fn new(x: f64, color: Color) -> Self {
        Self {
            x,
            color,
            label: None,
            dashed: true,
        }
    }
    /// Sets the legend label.
    #[must_use]
    pub fn label(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }
}

/// A horizontal reference line across a panel at `y`, e.g. a target value.
#[derive(Debug, Clone, PartialEq)]
pub struct HLine {
    /// Position in data coordinates.
    pub y: f64,
    /// Line colour.
    pub color: Color,
    /// Legend entry (default: `None`).
    pub label: Option<String>,
    /// Dashed (default: `true`).
    pub dashed: bool,
}

impl HLine {
    /// A dashed, unlabelled horizontal line.
    pub fn new(y: f64, color: Color) -> Self {
        Self {
            y,
            color,
            label: None,
            dashed: true,
        }
    }
    /// Sets the legend label.
    #[must_use]
    pub fn label(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }
}

/// Where a panel draws its legend, inside the plot area.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Legend {
    /// No legend.
    Hidden,
    /// Top right corner (the default).
    #[default]
    UpperRight,
    /// Top left corner.
    UpperLeft,
    /// Bottom right corner.
    LowerRight,
    /// Bottom left corner.
    LowerLeft,
}

/// One set of axes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// Title above the plot area (default: empty, none drawn).
    pub title: String,
    /// Label under the x axis (default: empty).
    pub xlabel: String,
    /// Label left of the y axis, written upwards (default: empty).
    pub ylabel: String,
    /// Lines, drawn in order (later on top).
    pub series: Vec<Series>,
    /// Vertical reference lines, drawn under the series.
    pub vlines: Vec<VLine>,
    /// Horizontal reference lines, drawn under the series.
    pub hlines: Vec<HLine>,
    /// Fixed x range; `None` (or an empty/non-finite one) fits the data with 5 % padding.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range; as `x_range`.
    pub y_range: Option<(f64, f64)>,
    /// Legend position; only labelled lines appear (default: [`Legend::UpperRight`]).
    pub legend: Legend,
    /// Hide the light grid at the ticks (default: `false`, grid shown).
    pub no_grid: bool,
}

impl Panel {
    /// An empty panel with a title.
    pub fn new(title: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            ..Self::default()
        }
    }
    /// Sets the x-axis label.
    #[must_use]
    pub fn xlabel(mut self, label: impl Into<String>) -> Self {
        self.xlabel = label.into();
        self
    }
    /// Sets the y-axis label.
    #[must_use]
    pub fn ylabel(mut self, label: impl Into<String>) -> Self {
        self.ylabel = label.into();
        self
    }
    /// Adds a line.
    #[must_use]
    pub fn series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }
    /// Adds a vertical reference line.
    #[must_use]
    pub fn vline(mut self, line: VLine) -> Self {
        self.vlines.push(line);
        self
    }
    /// Adds a horizontal reference line.
    #[must_use]
    pub fn hline(mut self, line: HLine) -> Self {
        self.hlines.push(line);
        self
    }
    /// Fixes the x range.
    #[must_use]
    pub fn x_range(mut self, lo: f64, hi: f64) -> Self {
        self.x_range = Some((lo, hi));
        self
    }
    /// Fixes the y range.
    #[must_use]
    pub fn y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }
    /// Sets the legend position.
    #[must_use]
    pub fn legend(mut self, legend: Legend) -> Self {
        self.legend = legend;
        self
    }
}

/// A titled grid of panels, filled row by row.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Title across the top (default: empty, none drawn).
    pub title: String,
    /// The panels, row-major.
    pub panels: Vec<Panel>,
    /// Panels per row, at least 1 (default: `1`).
    pub columns: usize,
    /// Width in pixels, clamped to [64, 16384] (default: `1600`).
    pub width_px: u32,
    /// Height in pixels, clamped to [64, 16384] (default: `1200`).
    pub height_px: u32,
    /// Text scale: 8×8 glyphs are drawn `text_scale` pixels per dot, titles twice that,
    /// clamped to [1, 8] (default: `1`).
    pub text_scale: u32,
}

impl Figure {
    /// An empty 1600×1200 figure, one column.
    pub fn new(title: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            panels: Vec::new(),
            columns: 1,
            width_px: 1600,
            height_px: 1200,
            text_scale: 1,
        }
    }
    /// Sets the panels per row.
    #[must_use]
    pub fn columns(mut self, columns: usize) -> Self {
        self.columns = columns;
        self
    }
    /// Sets the size in pixels.
    #[must_use]
    pub fn size(mut self, width_px: u32, height_px: u32) -> Self {
        self.width_px = width_px;
        self.height_px = height_px;
        self
    }
    /// Adds a panel.
    #[must_use]
    pub fn panel(mut self, panel: Panel) -> Self {
        self.panels.push(panel);
        self
    }

    /// The figure as a standalone SVG 1.1 document.
    pub fn to_svg(&self) -> String {
        let (w, h) = self.dims();
        let mut svg = Svg {
            out: String::new(),
            clips: Vec::new(),
        };
        let _ = write!(
            svg.out,
            "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" \
             version=\"1.1\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n<title>{}</title>\n",
            escape(&self.title)
        );
        render(self, &mut svg);
        svg.out.push_str("</svg>\n");
        svg.out
    }

    /// The figure as an 8-bit RGB PNG file.
    pub fn to_png(&self) -> io::Result<Vec<u8>> {
        let (w, h) = self.dims();
        let mut raster = Raster::new(w as usize, h as usize);
        render(self, &mut raster);
        let mut out = Vec::new();
        let mut encoder = png::Encoder::new(&mut out, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(&raster.rgb)?;
        writer.finish()?;
        Ok(out)
    }

    /// Writes [`Figure::to_svg`] to `path`.
    pub fn write_svg(&self, path: impl AsRef<Path>) -> io::Result<()> {
        std::fs::write(path, self.to_svg())
    }

    /// Writes [`Figure::to_png`] to `path`.
    pub fn write_png(&self, path: impl AsRef<Path>) -> io::Result<()> {
        std::fs::write(path, self.to_png()?)
    }

    /// Writes both files.
    pub fn save(&self, svg_path: impl AsRef<Path>, png_path: impl AsRef<Path>) -> io::Result<()> {
        self.write_svg(svg_path)?;
        self.write_png(png_path)
    }

    fn dims(&self) -> (u32, u32) {
        (self.width_px.clamp(64, 16384), self.height_px.clamp(64, 16384))
    }
}

/// Round tick values in `[lo, hi]` with a step of 1, 2 or 5 × 10^k, about `target` of them
/// (never more than `target + 1`). Empty for a non-finite range or `target == 0`; a single
/// tick for `lo == hi`.
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    if !(lo.is_finite() && hi.is_finite()) || target == 0 {
        return Vec::new();
    }
    if lo == hi {
        return vec![lo];
    }
    let Some(step) = Step::new(lo, hi, target) else {
        return Vec::new();
    };
    let (first, last) = (
        (lo / step.value() - 1e-9).ceil(),
        (hi / step.value() + 1e-9).floor(),
    );
    if !(first.is_finite() && last.is_finite()) || last - first > target as f64 + 1.0 {
        return Vec::new();
    }
    let mut ticks = Vec::new();
    let mut k = first;
    while k <= last {
        ticks.push(step.tick(k));
        k += 1.0;
    }
    ticks
}

/// A tick step `m · 10^e` with `m` in {1, 2, 5}.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Step {
    m: f64,
    e: i32,
}

impl Step {
    /// The smallest 1-2-5 step that gives at most `target` intervals over `hi − lo > 0`.
    fn new(lo: f64, hi: f64, target: usize) -> Option<Self> {
        let raw = (hi - lo) / target as f64;
        if !(raw.is_finite() && raw > 0.0) {
            return None;
        }
        let e = raw.log10().floor() as i32;
        let norm = raw / 10f64.powi(e);
        let step = match [1.0, 2.0, 5.0].into_iter().find(|&m| norm <= m * (1.0 + 1e-9)) {
            Some(m) => Self { m, e },
            None => Self { m: 1.0, e: e + 1 },
        };
        (step.value().is_finite() && step.value() > 0.0).then_some(step)
    }

    fn value(self) -> f64 {
        self.m * 10f64.powi(self.e)
    }

    /// `k · step`, divided rather than multiplied by the power of ten for fractional steps
    /// so that e.g. 3 × 0.1 comes out as 0.3, not 0.30000000000000004.
    fn tick(self, k: f64) -> f64 {
        let v = if self.e < 0 {
            k * self.m / 10f64.powi(-self.e)
        } else {
            k * self.m * 10f64.powi(self.e)
        };
        if k == 0.0 { 0.0 } else { v }
    }
}

/// A tick label: fixed with as many decimals as `step` needs, or scientific when the
/// largest tick magnitude `mag` is ≥ 10⁶ or below 10⁻³.
fn format_tick(v: f64, step: Step, mag: f64) -> String {
    let s = if mag >= 1e6 || (mag > 0.0 && mag < 1e-3) {
        let digits = (mag.log10().floor() as i32 - step.e).clamp(0, 15) as usize;
        format!("{v:.digits$e}")
    } else {
        let decimals = (-step.e).clamp(0, 15) as usize;
        format!("{v:.decimals$}")
    };
    // No "-0.0".
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| matches!(c, '0' | '.' | 'e')) => rest.to_string(),
        _ => s,
    }
}

// ---------------------------------------------------------------------------------------
// Layout and rendering, shared by both back ends.

#[derive(Debug, Clone, Copy, PartialEq)]
struct Rect {
    x: f64,
    y: f64,
    w: f64,
    h: f64,
}

impl Rect {
    const fn new(x: f64, y: f64, w: f64, h: f64) -> Self {
        Self { x, y, w, h }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Stroke {
    color: Color,
    width: f64,
    alpha: f64,
    /// Dash and gap lengths in pixels.
    dash: Option<[f64; 2]>,
}

impl Stroke {
    fn new(color: Color, width: f64, alpha: f64, dashed: bool) -> Self {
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
enum Anchor {
    Start,
    Middle,
    End,
}

/// How a string is placed: `(x, y)` is its anchor point on the vertical middle of the text.
#[derive(Debug, Clone, Copy)]
struct TextStyle {
    scale: u32,
    anchor: Anchor,
    color: Color,
    /// Written upwards (rotated −90°), always centred on the anchor point.
    vertical: bool,
}

impl TextStyle {
    fn new(scale: u32, anchor: Anchor, color: Color) -> Self {
        Self {
            scale,
            anchor,
            color,
            vertical: false,
        }
    }
}

/// What a back end draws; all coordinates in pixels, y down.
trait Canvas {
    fn fill_rect(&mut self, r: Rect, color: Color, alpha: f64);
    fn polyline(&mut self, pts: &[(f64, f64)], stroke: &Stroke, clip: Option<Rect>);
    fn text(&mut self, x: f64, y: f64, text: &str, style: TextStyle);
}

const GLYPH: f64 = 8.0;
/// Pixel coordinates are clamped to this magnitude, so far-off points stay finite and short.
const FAR_PX: f64 = 1e6;

/// Width in pixels of `text` at `scale` (combining marks take no room).
fn text_width(text: &str, scale: u32) -> f64 {
    text.chars().filter(|c| !is_combining(*c)).count() as f64 * GLYPH * f64::from(scale)
}

fn is_combining(c: char) -> bool {
    ('\u{0300}'..='\u{036f}').contains(&c)
}

/// Fits `lo..hi` (or the data) into a range with positive finite span.
fn resolve_range(fixed: Option<(f64, f64)>, data: impl Iterator<Item = f64>) -> (f64, f64) {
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
struct PanelLayout {
    cell: Rect,
    plot: Rect,
    x: (f64, f64),
    y: (f64, f64),
    xticks: Vec<(f64, String)>,
    yticks: Vec<(f64, String)>,
}

impl PanelLayout {
    fn px(&self, (x, y): (f64, f64)) -> (f64, f64) {
        let u = self.plot.x + (x - self.x.0) / (self.x.1 - self.x.0) * self.plot.w;
        let v = self.plot.y + self.plot.h - (y - self.y.0) / (self.y.1 - self.y.0) * self.plot.h;
        (u.clamp(-FAR_PX, FAR_PX), v.clamp(-FAR_PX, FAR_PX))
    }
}

fn labelled_ticks(lo: f64, hi: f64, target: usize) -> Vec<(f64, String)> {
    let ticks = nice_ticks(lo, hi, target);
    let step = Step::new(lo, hi, target).unwrap_or(Step { m: 1.0, e: 0 });
    let mag = ticks.iter().map(|t| t.abs()).fold(0.0, f64::max);
    ticks
        .into_iter()
        .map(|t| (t, format_tick(t, step, mag)))
        .collect()
}

/// Sizes shared by layout and drawing, in pixels.
struct Metrics {
    s: u32,
    pad: f64,
    gap: f64,
    tick: f64,
    line_h: f64,
}

fn layout(fig: &Figure) -> (Metrics, f64, Vec<PanelLayout>) {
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
            let x = resolve_range(p.x_range, xs.chain(p.vlines.iter().map(|l| l.x)));
            let y = resolve_range(p.y_range, ys.chain(p.hlines.iter().map(|l| l.y)));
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
fn snap(v: f64) -> f64 {
    v.floor() + 0.5
}

fn render(fig: &Figure, c: &mut dyn Canvas) {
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

fn draw_panel(c: &mut dyn Canvas, m: &Metrics, p: &Panel, l: &PanelLayout) {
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
    for v in p.vlines.iter().filter(|v| v.x.is_finite()) {
        let x = l.px((v.x, 0.0)).0;
        c.polyline(
            &[(x, y0), (x, y1)],
            &Stroke::new(v.color, 1.5, 1.0, v.dashed),
            Some(r),
        );
    }
    for hl in p.hlines.iter().filter(|hl| hl.y.is_finite()) {
        let y = l.px((0.0, hl.y)).1;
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

fn draw_legend(c: &mut dyn Canvas, m: &Metrics, p: &Panel, r: Rect) {
    let mut entries: Vec<(&str, Stroke)> = Vec::new();
    let lines = p
        .series
        .iter()
        .map(|s| (&s.label, Stroke::new(s.color, s.width, 1.0, s.dashed)));
    let vl = p
        .vlines
        .iter()
        .map(|v| (&v.label, Stroke::new(v.color, 1.5, 1.0, v.dashed)));
    let hl = p
        .hlines
        .iter()
        .map(|v| (&v.label, Stroke::new(v.color, 1.5, 1.0, v.dashed)));
    for (label, stroke) in lines.chain(vl).chain(hl) {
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

// ---------------------------------------------------------------------------------------
// SVG back end.

struct Svg {
    out: String,
    clips: Vec<Rect>,
}

fn escape(s: &str) -> String {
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
        let size = 11.0 * f64::from(style.scale);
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
            "<text x=\"{x:.1}\" y=\"{:.1}\" font-family=\"monospace\" font-size=\"{size}\" \
             text-anchor=\"{anchor}\" fill=\"{}\"{rotate}>{}</text>",
            y + 0.35 * size,
            style.color.hex(),
            escape(text)
        );
    }
}

// ---------------------------------------------------------------------------------------
// PNG back end.

/// An RGB image and a same-sized coverage mask for the polyline being drawn.
struct Raster {
    w: usize,
    h: usize,
    rgb: Vec<u8>,
    mask: Vec<f32>,
    /// Pixels touched in `mask`: `[x0, y0, x1, y1]`, inclusive.
    dirty: Option<[usize; 4]>,
}

impl Raster {
    fn new(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            rgb: vec![255; w * h * 3],
            mask: vec![0.0; w * h],
            dirty: None,
        }
    }

    fn blend(&mut self, i: usize, j: usize, color: Color, a: f32) {
        let k = (j * self.w + i) * 3;
        for (c, src) in [color.r, color.g, color.b].into_iter().enumerate() {
            let dst = f32::from(self.rgb[k + c]);
            self.rgb[k + c] = (dst + (f32::from(src) - dst) * a).round().clamp(0.0, 255.0) as u8;
        }
    }

    /// Integer pixel bounds `[x0, x1) × [y0, y1)` of `clip` within the image.
    fn bounds(&self, clip: Option<Rect>) -> [i64; 4] {
        let (w, h) = (self.w as i64, self.h as i64);
        match clip {
            None => [0, 0, w, h],
            Some(r) => [
                (r.x.round() as i64).clamp(0, w),
                (r.y.round() as i64).clamp(0, h),
                ((r.x + r.w).round() as i64).clamp(0, w),
                ((r.y + r.h).round() as i64).clamp(0, h),
            ],
        }
    }

    /// Adds the coverage of segment `a`–`b` (half width `half`) to the mask, within `b4`.
    fn stamp(&mut self, a: (f64, f64), b: (f64, f64), half: f64, b4: [i64; 4]) {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len2 = dx * dx + dy * dy;
        let reach = half + 0.5;
        let span = 2.0 * reach + 1.0;
        let shallow = dx.abs() >= dy.abs();
        // Walk the major axis; cover a band of the minor axis around the line.
        let (a_maj, a_min, d_maj, d_min) = if shallow {
            (a.0, a.1, dx, dy)
        } else {
            (a.1, a.0, dy, dx)
        };
        let (lo_maj, hi_maj, lo_min, hi_min) = if shallow {
            (b4[0], b4[2], b4[1], b4[3])
        } else {
            (b4[1], b4[3], b4[0], b4[2])
        };
        let from = ((a_maj.min(a_maj + d_maj) - reach).floor() as i64).max(lo_maj);
        let to = ((a_maj.max(a_maj + d_maj) + reach).ceil() as i64).min(hi_maj - 1);
        for i in from..=to {
            let t = if d_maj != 0.0 {
                ((i as f64 + 0.5 - a_maj) / d_maj).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let c = a_min + t * d_min;
            let j0 = ((c - span).floor() as i64).max(lo_min);
            let j1 = ((c + span).ceil() as i64).min(hi_min - 1);
            for j in j0..=j1 {
                let (px, py) = if shallow {
                    (i as f64 + 0.5, j as f64 + 0.5)
                } else {
                    (j as f64 + 0.5, i as f64 + 0.5)
                };
                let t = if len2 > 0.0 {
                    (((px - a.0) * dx + (py - a.1) * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let d = (px - a.0 - t * dx).hypot(py - a.1 - t * dy);
                let cov = (reach - d).clamp(0.0, 1.0) as f32;
                if cov > 0.0 {
                    let (x, y) = (px as usize, py as usize);
                    let m = &mut self.mask[y * self.w + x];
                    *m = m.max(cov);
                    let d = self.dirty.get_or_insert([x, y, x, y]);
                    *d = [d[0].min(x), d[1].min(y), d[2].max(x), d[3].max(y)];
                }
            }
        }
    }
}

/// The part `[t0, t1]` of segment `a`–`b` inside `r` (Liang–Barsky), if any.
fn clip_segment(a: (f64, f64), b: (f64, f64), r: [f64; 4]) -> Option<(f64, f64)> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - r[0]),
        (dx, r[2] - a.0),
        (-dy, a.1 - r[1]),
        (dy, r[3] - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else if p < 0.0 {
            t0 = t0.max(q / p);
        } else {
            t1 = t1.min(q / p);
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

impl Canvas for Raster {
    fn fill_rect(&mut self, r: Rect, color: Color, alpha: f64) {
        let [x0, y0, x1, y1] = self.bounds(Some(r));
        for j in y0..y1 {
            for i in x0..x1 {
                self.blend(i as usize, j as usize, color, alpha as f32);
            }
        }
    }

    fn polyline(&mut self, pts: &[(f64, f64)], stroke: &Stroke, clip: Option<Rect>) {
        let b4 = self.bounds(clip);
        let half = stroke.width / 2.0;
        let e = half + 2.0;
        let work = [
            b4[0] as f64 - e,
            b4[1] as f64 - e,
            b4[2] as f64 + e,
            b4[3] as f64 + e,
        ];
        let mut travelled = 0.0; // arc length before the current segment, for the dash phase
        for seg in pts.windows(2) {
            let (a, b) = (seg[0], seg[1]);
            let len = (b.0 - a.0).hypot(b.1 - a.1);
            let at = |u: f64| {
                if len > 0.0 {
                    (a.0 + (b.0 - a.0) * u / len, a.1 + (b.1 - a.1) * u / len)
                } else {
                    a
                }
            };
            if let Some((t0, t1)) = clip_segment(a, b, work) {
                let (s, end) = (t0 * len, t1 * len);
                match stroke.dash {
                    None => self.stamp(at(s), at(end), half, b4),
                    Some([on, off]) => {
                        // Dash k covers arc length [k·period, k·period + on) of the polyline.
                        let period = on + off;
                        let mut k = ((travelled + s) / period).floor();
                        loop {
                            let ds = k * period - travelled;
                            if ds >= end {
                                break;
                            }
                            let (u0, u1) = (ds.max(s), (ds + on).min(end));
                            if u1 > u0 {
                                self.stamp(at(u0), at(u1), half, b4);
                            }
                            k += 1.0;
                        }
                    }
                }
            }
            travelled = if let Some([on, off]) = stroke.dash {
                (travelled + len) % (on + off)
            } else {
                0.0
            };
        }
        if let Some([x0, y0, x1, y1]) = self.dirty.take() {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let cov = std::mem::take(&mut self.mask[y * self.w + x]);
                    if cov > 0.0 {
                        self.blend(x, y, stroke.color, cov * stroke.alpha as f32);
                    }
                }
            }
        }
    }

    fn text(&mut self, x: f64, y: f64, text: &str, style: TextStyle) {
        let s = style.scale as usize;
        let tw = text_width(text, style.scale);
        let th = GLYPH * f64::from(style.scale);
        // Top-left corner of the text box before rotation.
        let (left, top) = if style.vertical {
            ((x - th / 2.0).round(), (y + tw / 2.0).round())
        } else {
            let off = match style.anchor {
                Anchor::Start => 0.0,
                Anchor::Middle => tw / 2.0,
                Anchor::End => tw,
            };
            ((x - off).round(), (y - th / 2.0).round())
        };
        for (n, ch) in text.chars().filter(|c| !is_combining(*c)).enumerate() {
            let rows = glyph(ch);
            for (gy, row) in rows.iter().enumerate() {
                for gx in (0..8).filter(|gx| row & (1 << gx) != 0) {
                    for (sy, sx) in (0..s).flat_map(|sy| (0..s).map(move |sx| (sy, sx))) {
                        let u = (n * 8 + gx) * s + sx; // along the text
                        let v = gy * s + sy; // down the glyph
                        let (px, py) = if style.vertical {
                            (left + v as f64, top - 1.0 - u as f64)
                        } else {
                            (left + u as f64, top + v as f64)
                        };
                        if px >= 0.0 && py >= 0.0 && (px as usize) < self.w && (py as usize) < self.h {
                            self.blend(px as usize, py as usize, style.color, 1.0);
                        }
                    }
                }
            }
        }
    }
}

/// The 8×8 bitmap of `ch` (bit 0 is the leftmost pixel); `?` where font8x8 has none.
fn glyph(ch: char) -> [u8; 8] {
    use font8x8::legacy::{BASIC_LEGACY, GREEK_LEGACY, LATIN_LEGACY};
    let c = match ch {
        '\u{2212}' | '\u{2013}' | '\u{2014}' => '-',
        '\u{2018}' | '\u{2019}' => '\'',
        '\u{201c}' | '\u{201d}' => '"',
        c => c,
    } as usize;
    match c {
        0x20..=0x7e => BASIC_LEGACY[c],
        0xa0..=0xff => LATIN_LEGACY[c - 0xa0],
        0x390..=0x3c9 => GREEK_LEGACY[c - 0x390],
        _ => BASIC_LEGACY['?' as usize],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    fn pixel(img: &(u32, u32, Vec<u8>), x: f64, y: f64) -> [u8; 3] {
        let k = ((y as usize) * img.0 as usize + x as usize) * 3;
        [img.2[k], img.2[k + 1], img.2[k + 2]]
    }

    /// A panel with fixed ranges [0, 10] × [0, 1] and a horizontal red line at y = 0.5.
    fn one_line(alpha: f64) -> Figure {
        let red = Color::rgb(255, 0, 0);
        let line = Series::new(vec![(0.0, 0.5), (10.0, 0.5)], red)
            .width(3.0)
            .alpha(alpha);
        let mut panel = Panel::new("p")
            .xlabel("t [s]")
            .ylabel("x [m]")
            .x_range(0.0, 10.0)
            .y_range(0.0, 1.0);
        panel.no_grid = true;
        Figure::new("T").size(400, 300).panel(panel.series(line))
    }

    #[test]
    fn png_decodes_to_the_size_with_the_line_where_it_was_drawn() {
        let fig = one_line(1.0);
        let img = decode(&fig.to_png().unwrap());
        assert_eq!((img.0, img.1), (400, 300));
        let (_, _, layouts) = layout(&fig);
        let l = &layouts[0];
        let (lx, ly) = l.px((5.0, 0.5));
        let (_, qy) = l.px((5.0, 0.75)); // a quarter of the range above the line: background
        assert_eq!(pixel(&img, lx, ly), [255, 0, 0]);
        assert_eq!(pixel(&img, lx, qy), [255, 255, 255]);
        // Just beyond the 3-px line (1.5 px half width + 0.5 px anti-aliasing): untouched.
        assert_eq!(pixel(&img, lx, ly + 2.5), [255, 255, 255]);
        // Somewhere the text and axes are dark: the left frame edge.
        assert!(pixel(&img, l.plot.x - 1.0, l.plot.y + l.plot.h / 2.0)[0] < 100);
    }

    #[test]
    fn light_lines_blend_with_the_background_once() {
        let img = decode(&one_line(0.25).to_png().unwrap());
        let (_, _, layouts) = layout(&one_line(0.25));
        let (x, y) = layouts[0].px((5.0, 0.5));
        // 255 − 0.25·255 ≈ 191 in green and blue; red stays 255.
        assert_eq!(pixel(&img, x, y), [255, 191, 191]);
        // Where two segments meet, still one layer of paint.
        let fig = one_line(0.25);
        let mut fig2 = fig.clone();
        fig2.panels[0].series[0].points = vec![(0.0, 0.5), (5.0, 0.5), (10.0, 0.5)];
        assert_eq!(
            pixel(&decode(&fig2.to_png().unwrap()), x + 0.5, y),
            [255, 191, 191]
        );
    }

    #[test]
    fn dashed_lines_have_gaps() {
        let mut fig = one_line(1.0);
        fig.panels[0].series[0].dashed = true;
        let img = decode(&fig.to_png().unwrap());
        let (_, _, layouts) = layout(&fig);
        let l = &layouts[0];
        let (_, y) = l.px((0.0, 0.5));
        let row: Vec<bool> = (l.plot.x as usize..(l.plot.x + l.plot.w) as usize)
            .map(|x| pixel(&img, x as f64, y) == [255, 0, 0])
            .collect();
        let on = row.iter().filter(|b| **b).count();
        let changes = row.windows(2).filter(|w| w[0] != w[1]).count();
        // Dash 18 px, gap 12 px: a bit under half the row is solid red (round caps eat gaps), many dashes.
        assert!(
            on > row.len() / 4 && on < row.len() * 3 / 4,
            "{on} of {}",
            row.len()
        );
        assert!(changes > 10, "{changes}");
    }

    #[test]
    fn svg_has_the_polylines_ticks_and_labels() {
        let svg = Figure::new("Fig <3>")
            .panel(
                Panel::new("x")
                    .series(
                        Series::new(vec![(0.0, 0.0), (1.0, 2.0)], palette(0))
                            .label("DS & DMP")
                            .alpha(0.3),
                    )
                    .series(Series::new(vec![(0.0, 1.0), (1.0, 1.0)], palette(1)).dashed())
                    .vline(VLine::new(0.5, Color::GREY).label("jump"))
                    .y_range(0.0, 2.0),
            )
            .to_svg();
        assert!(svg.starts_with("<?xml") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("xmlns=\"http://www.w3.org/2000/svg\""));
        // Each line once in the plot, and the labelled ones again as their legend sample.
        for (c, n) in [(palette(0), 2), (palette(1), 1), (Color::GREY, 2)] {
            assert_eq!(
                svg.matches(&format!("stroke=\"{}\"", c.hex())).count(),
                n,
                "{c:?}"
            );
        }
        assert!(svg.contains("stroke-opacity=\"0.300\"") && svg.contains("stroke-dasharray"));
        assert!(svg.contains(">Fig &lt;3&gt;</text>") && svg.contains(">DS &amp; DMP</text>"));
        for tick in ["0.0", "0.5", "1.0", "1.5", "2.0"] {
            assert!(svg.contains(&format!(">{tick}</text>")), "tick {tick}");
        }
        // Every element opened is closed: as many `<` as `>` and balanced text tags.
        assert_eq!(svg.matches('<').count(), svg.matches('>').count());
        assert_eq!(svg.matches("<text").count(), svg.matches("</text>").count());
    }

    #[test]
    fn nice_ticks_are_1_2_5_steps_covering_the_range() {
        assert_eq!(nice_ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(
            nice_ticks(-0.3, 0.3, 6),
            vec![-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3]
        );
        assert_eq!(nice_ticks(1.0, 1.0, 5), vec![1.0]);
        assert!(nice_ticks(f64::NAN, 1.0, 5).is_empty() && nice_ticks(0.0, 1.0, 0).is_empty());
        for (lo, hi, n) in [
            (0.013, 0.981, 5),
            (-7.3e4, 2.1e5, 7),
            (3.2, 3.2001, 4),
            (-1.0, -0.5, 3),
        ] {
            let t = nice_ticks(lo, hi, n);
            let step = t[1] - t[0];
            let mant = step / 10f64.powf(step.log10().floor());
            assert!(
                [1.0, 2.0, 5.0].iter().any(|m| (mant - m).abs() < 1e-6),
                "{lo}..{hi}: step {step}"
            );
            assert!(t.len() >= 2 && t.len() <= n + 1, "{t:?}");
            assert!(
                t[0] >= lo - 1e-12 && t[0] - step < lo,
                "{t:?} starts late for {lo}"
            );
            assert!(
                *t.last().unwrap() <= hi + 1e-12 && t.last().unwrap() + step > hi,
                "{t:?} for {hi}"
            );
        }
        let tenth = Step { m: 1.0, e: -1 };
        assert_eq!(format_tick(0.30000000000000004, tenth, 1.0), "0.3");
        assert_eq!(format_tick(-1e-17, tenth, 1.0), "0.0");
        assert_eq!(format_tick(250.0, Step { m: 5.0, e: 1 }, 300.0), "250");
        assert_eq!(format_tick(1.25e7, Step { m: 5.0, e: 5 }, 2e7), "1.25e7");
        assert_eq!(format_tick(3.20005, Step { m: 5.0, e: -5 }, 3.2001), "3.20005");
    }

    #[test]
    fn non_finite_and_empty_data_do_not_panic() {
        let bad = vec![
            (0.0, f64::NAN),
            (1.0, 1.0),
            (f64::INFINITY, 2.0),
            (2.0, 3.0),
            (3.0, 1e300),
            (4.0, -1e308),
        ];
        let fig = Figure::new("")
            .columns(3)
            .panel(Panel::new("nan").series(Series::new(bad, palette(2)).dashed().width(f64::NAN)))
            .panel(Panel::new("empty"))
            .panel(
                Panel::new("no points")
                    .series(Series::new(Vec::new(), palette(3)))
                    .x_range(1.0, 1.0),
            )
            .panel(
                Panel::new("")
                    .vline(VLine::new(f64::NAN, Color::BLACK))
                    .y_range(f64::NAN, 0.0),
            )
            .size(0, 100_000);
        let img = decode(&fig.to_png().unwrap());
        assert_eq!((img.0, img.1), (64, 16384));
        let svg = fig.to_svg();
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
        assert_eq!(
            Figure::new("none")
                .size(100, 80)
                .to_png()
                .map(|p| decode(&p).0)
                .unwrap(),
            100
        );
    }

    #[test]
    fn text_uses_the_font_and_reads_upwards_when_vertical() {
        let mut r = Raster::new(40, 40);
        let style = TextStyle::new(1, Anchor::Start, Color::BLACK);
        r.text(0.0, 4.0, "\u{2212}", style); // minus sign, drawn as '-': row 3 of the glyph
        let row3: Vec<u8> = (0..8).map(|x| r.rgb[(3 * 40 + x) * 3]).collect();
        assert_eq!(row3, [0, 0, 0, 0, 0, 0, 255, 255]); // font8x8 '-': 0x3F, bit 0 leftmost
        let mut v = Raster::new(40, 40);
        v.text(
            20.0,
            20.0,
            "-",
            TextStyle {
                vertical: true,
                anchor: Anchor::Middle,
                ..style
            },
        );
        // Rotated: the dash becomes a bar in column 3 of the 8×8 box at (16, 16), drawn from
        // the bottom up (its first glyph column at the bottom).
        let col: Vec<u8> = (16..24).map(|y| v.rgb[(y * 40 + 19) * 3]).collect();
        assert_eq!(col, [255, 255, 0, 0, 0, 0, 0, 0]);
    }
}
