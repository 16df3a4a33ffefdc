//! Line plots for the CLI (`catchds repro fig3`, demo plots): one [`Figure`] of panels laid
//! out once and drawn by two back ends, SVG 1.1 text ([`Figure::to_svg`]) and an RGBA PNG
//! ([`Figure::to_png`]), so both files show the same thing. Fig. 3 of Kim, Gribovskaya &
//! Billard (Humanoids 2010) is one panel per dimension of ξ = [x, y, z, ox, oy, oz, ρ] over
//! time, demonstrations as light lines, target jumps as vertical lines.
//!
//! The PNG is painted by `tiny-skia` (anti-aliased strokes with round joins and caps, a
//! polyline stroked as one path so a light line does not darken where its segments meet,
//! as SVG's `stroke-opacity` does not), and its text is the outlines of the bundled DejaVu
//! Sans (`ab_glyph`), the font the SVG names and the layout measures. `plotters` was the
//! other candidate: its bitmap back end draws lines without anti-aliasing and only in whole
//! pixel widths, so the demonstrations' 1-px light lines of Fig. 3 came out jagged; this
//! module keeps its own layout (panels, ticks, legends) over these two painters.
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

mod layout;
mod png;
mod svg;
#[cfg(test)]
mod tests;
mod text;

use layout::render;
use png::Pixels;
use svg::{Svg, escape};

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

/// A reference line across a panel: vertical at x = `at` (e.g. the time of a target jump,
/// [`Panel::vline`]) or horizontal at y = `at` (e.g. a target value, [`Panel::hline`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RefLine {
    /// Position in data coordinates.
    pub at: f64,
    /// Line colour.
    pub color: Color,
    /// Legend entry (lines sharing a label share one entry) (default: `None`).
    pub label: Option<String>,
    /// Dashed (default: `true`).
    pub dashed: bool,
}

impl RefLine {
    /// A dashed, unlabelled line at `at`.
    pub fn new(at: f64, color: Color) -> Self {
        Self {
            at,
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
    pub vlines: Vec<RefLine>,
    /// Horizontal reference lines, drawn under the series.
    pub hlines: Vec<RefLine>,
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
    pub fn vline(mut self, line: RefLine) -> Self {
        self.vlines.push(line);
        self
    }
    /// Adds a horizontal reference line.
    #[must_use]
    pub fn hline(mut self, line: RefLine) -> Self {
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
    /// Text scale: the font is `11 × text_scale` px and a line of text `8 × text_scale` px
    /// tall, titles twice that; clamped to [1, 8] (default: `1`).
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

    /// The figure as an 8-bit RGBA PNG file (opaque).
    pub fn to_png(&self) -> io::Result<Vec<u8>> {
        let (w, h) = self.dims();
        let mut pixels = Pixels::new(w, h)?;
        render(self, &mut pixels);
        pixels.pixmap.encode_png().map_err(io::Error::other)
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
