//! SVG plots of one mission and of benchmark comparisons (plotters, SVG backend).
//!
//! Mission figures follow the paper's §IV-B (MODEL.md §10):
//! - `mission.svg`: a full-mission overview of true and estimated castaway
//!   tracks (paper Fig. "estimates") and snapshots at a few steps (paper
//!   Fig. "multi-sen"): tracks so far, UAVs as squares, camera footprints as
//!   rectangles with half-extents `l_x = z·tan(θ/2)`, `l_y = z·tan(φ/2)`
//!   (paper eq. 4, MODEL.md §4) and 2σ ellipses of the position block of each
//!   fused covariance (MODEL.md §5);
//! - `altitude.svg`: UAV altitudes with the altitude floor (paper Fig. "altitudes");
//! - `covariance.svg`: `tr(P)` per castaway (the summand of the MPC objective,
//!   paper eq. 7) on a log axis, with the Riccati floor of MODEL.md §9.
//!
//! A crowd (more than [`CROWD_CASTAWAYS`] castaways) gets the density view
//! of [`crowd`] instead of one line per castaway: a heat map of the
//! castaways' positions and quantile bands of `tr(P)`, said in the titles.
//!
//! Generic comparison charts (REPORTING.md): lines with confidence bands,
//! empirical CDFs, Dolan–Moré performance profiles and box plots.
//!
//! Text: every user string (scenario and solver names, descriptions, axis
//! labels) goes through [`svg_text`] (control characters and characters XML
//! forbids become spaces; plotters escapes `< > & " '`), and titles, legend
//! entries and labels are fitted to their room by a conservative width
//! estimate ([`text_width_px`]: titles shrink to 13 px, then are cut with
//! `…`; the side legend widens to its longest entry, up to 40 % of the
//! figure). Series: one whose drawn points are exactly another's (two exact
//! solvers, one mission) is drawn dashed over it and its legend entry says
//! "identical to" the other, a series without data says "(no data)", and
//! earlier series get larger dots so that shared points stay visible.
//! Axes: a linear axis whose values are at most 20 distinct integers (a
//! fleet size) has its ticks exactly on them; a log axis labels every tick
//! in one format (scientific when any tick is outside `[1e-3, 1e5)`).
//!
//! Every function skips non-finite values (and non-positive ones on log axes)
//! and widens degenerate ranges, so empty, single-point or constant inputs give
//! a valid, labelled chart rather than a panic. Log axes are drawn as linear
//! axes over `log10` of the values with decade tick labels. Files are rendered
//! to a string and written atomically with [`crate::files::write_atomic`].
//!
//! Long missions: a time series (altitude, covariance trace) longer than
//! [`THIN_POINTS`] points is thinned before drawing ([`thin_series`]): the
//! time axis is cut into [`THIN_BUCKETS`] equal columns (about 2 px each in a
//! 960 px figure) and each column keeps its first, lowest, highest and last
//! point in their order (the M4 aggregation of Jugel et al., "M4: a
//! visualization-oriented time series data aggregation", VLDB 2014), so the
//! drawn line covers the same pixels, every extreme and both endpoints stay,
//! and the file stops growing with the number of steps. Flown tracks drop the
//! points closer than a pixel to the last one kept ([`draw_track`]).

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::files::{write_atomic, OutputError};
use crate::model::camera::Sensor;
use crate::scenario::Scenario;
use crate::sim::{AgentRow, MissionLog, TargetRow};

mod crowd;
pub use crowd::{is_crowd, CROWD_CASTAWAYS};

/// One line with an optional confidence band: points `(x, mean, lo, hi)`.
#[derive(Debug, Clone, PartialEq)]
pub struct BandSeries {
    /// Legend label.
    pub name: String,
    /// `(x, mean, lo, hi)`; a point with a non-finite `x` or `mean` is skipped,
    /// a non-finite `lo`/`hi` only interrupts the band.
    pub points: Vec<(f64, f64, f64, f64)>,
}

type DrawResult<T = ()> = Result<T, Box<dyn std::error::Error>>;
type Area<'b> = DrawingArea<SVGBackend<'b>, Shift>;
type Coord = Cartesian2d<AxisCoord, AxisCoord>;
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Coord>;
type Pt = (f64, f64);

const FONT: &str = "sans-serif";
/// Castaways: the paper's black, green and magenta first.
const TARGET_COLOURS: [RGBColor; 8] = [
    RGBColor(0, 0, 0),
    RGBColor(0, 150, 0),
    RGBColor(200, 0, 170),
    RGBColor(140, 86, 75),
    RGBColor(0, 160, 180),
    RGBColor(150, 150, 0),
    RGBColor(110, 110, 110),
    RGBColor(120, 60, 200),
];
/// UAVs: the paper's blue and red first, disjoint from the castaway colours.
const DRONE_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(0, 128, 128),
    RGBColor(0, 0, 128),
    RGBColor(230, 171, 2),
    RGBColor(106, 61, 154),
    RGBColor(128, 0, 0),
];
/// Series of comparison charts (Tableau 10).
const SERIES_COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
const GRID_BOLD: RGBColor = RGBColor(215, 215, 215);
const GRID_LIGHT: RGBColor = RGBColor(240, 240, 240);
/// Values beyond this magnitude are treated as non-finite (keeps spans finite).
const BIG: f64 = 1e300;

fn colour(palette: &[RGBColor], i: usize) -> RGBColor {
    palette[i % palette.len()]
}

// ---------------------------------------------------------------------------
// Axes
// ---------------------------------------------------------------------------

/// One axis in plotted coordinates (`log10` of the value on a log axis).
#[derive(Debug, Clone)]
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
    ticks: Vec<f64>,
    minor: Vec<f64>,
    /// Tick spacing of a linear axis (for label precision).
    step: f64,
    /// Labels of a log axis in scientific notation (any tick outside
    /// `[1e-3, 1e5)`), so that all its labels share one format.
    sci: bool,
}

fn usable(v: f64, log: bool) -> bool {
    v.is_finite() && v.abs() <= BIG && (!log || v > 0.0)
}

/// Bounds of the usable values (finite; positive on a log axis).
fn bounds(values: impl IntoIterator<Item = f64>, log: bool) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values {
        if usable(v, log) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    (lo <= hi).then_some((lo, hi))
}

fn merge(a: Option<(f64, f64)>, b: Option<(f64, f64)>) -> Option<(f64, f64)> {
    match (a, b) {
        (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
        (a, None) => a,
        (None, b) => b,
    }
}

/// A non-degenerate, finite interval around `[lo, hi]`.
fn widen(lo: f64, hi: f64) -> (f64, f64) {
    let lo = if lo.is_finite() {
        lo.clamp(-BIG, BIG)
    } else {
        0.0
    };
    let hi = if hi.is_finite() {
        hi.clamp(-BIG, BIG)
    } else {
        lo
    };
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    let scale = lo.abs().max(hi.abs());
    if hi - lo > 1e-9 * scale && hi - lo > 1e-300 {
        return (lo, hi);
    }
    let c = 0.5 * (lo + hi);
    let w = if c.abs() > 1e-300 { 0.1 * c.abs() } else { 1.0 };
    (c - w, c + w)
}

/// Ticks at a 1-2-5 spacing, about `n` of them.
fn nice_ticks(lo: f64, hi: f64, n: usize) -> (Vec<f64>, f64) {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return (vec![lo], 1.0);
    }
    let raw = span / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    let step = mag
        * if norm < 1.5 {
            1.0
        } else if norm < 3.0 {
            2.0
        } else if norm < 7.0 {
            5.0
        } else {
            10.0
        };
    let first = (lo / step).ceil();
    let last = (hi / step).floor();
    if !(step.is_finite() && step > 0.0 && first.is_finite() && last.is_finite()) {
        return (vec![lo, hi], span);
    }
    let count = last - first + 1.0;
    if !(1.0..=100.0).contains(&count) {
        return (vec![lo, hi], span);
    }
    let ticks = (0..count as usize)
        .map(|i| {
            let v = (first + i as f64) * step;
            if v.abs() < step * 1e-9 {
                0.0
            } else {
                v
            }
        })
        .collect();
    (ticks, step)
}

impl Axis {
    /// A linear axis over the bounds padded by `pad` of their span at each end.
    fn linear(b: Option<(f64, f64)>, pad: f64) -> Axis {
        let (lo, hi) = b.unwrap_or((0.0, 1.0));
        let (lo, hi) = widen(lo, hi);
        let p = (hi - lo) * pad;
        Axis::linear_exact(lo - p, hi + p, 6)
    }

    fn linear_exact(lo: f64, hi: f64, n_ticks: usize) -> Axis {
        let (lo, hi) = widen(lo, hi);
        let (ticks, step) = nice_ticks(lo, hi, n_ticks);
        Axis {
            lo,
            hi,
            log: false,
            ticks,
            minor: Vec::new(),
            step,
            sci: false,
        }
    }

    /// Ticks exactly at the distinct values `xs` when they are all integers
    /// and at most 20 (a discrete axis such as a fleet size: no tick at 1.5
    /// drones); otherwise the axis is left as it is.
    fn discrete(mut self, xs: impl IntoIterator<Item = f64>) -> Axis {
        let mut v: Vec<f64> = xs.into_iter().filter(|x| usable(*x, false)).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        if !v.is_empty() && v.len() <= 20 && v.iter().all(|x| x.fract() == 0.0) {
            self.ticks = v;
            self.minor.clear();
            self.step = 1.0;
        }
        self
    }

    /// A log axis over positive bounds, padded by `pad` of the span in decades.
    fn log(b: Option<(f64, f64)>, pad: f64) -> Axis {
        let (a, c) = b.map(|(l, h)| (l.log10(), h.log10())).unwrap_or((0.0, 1.0));
        let (a, c) = if c - a < 1e-9 {
            (a - 0.5, c + 0.5)
        } else {
            let p = (c - a) * pad;
            (a - p, c + p)
        };
        Axis::log_exact(a, c)
    }

    /// A log axis from `10^a` to `10^c`.
    fn log_exact(a: f64, c: f64) -> Axis {
        let (a, c) = widen(a.clamp(-300.0, 300.0), c.clamp(-300.0, 300.0));
        let (e0, e1) = (a.ceil() as i32, c.floor() as i32);
        let decades = (e1 - e0 + 1).max(0);
        let every = (decades / 11 + 1).max(1);
        let mut ticks: Vec<f64> = (e0..=e1)
            .filter(|e| (e - e0) % every == 0)
            .map(f64::from)
            .collect();
        let mut minor = Vec::new();
        if decades <= 10 {
            for e in (a.floor() as i32)..=(c.ceil() as i32) {
                for m in 2..=9 {
                    let v = f64::from(e) + f64::from(m).log10();
                    if v > a && v < c {
                        minor.push(v);
                    }
                }
            }
        }
        if ticks.len() < 3 {
            for &v in &minor {
                let m = (v - v.floor()).abs();
                if (m - 2f64.log10()).abs() < 1e-9 || (m - 5f64.log10()).abs() < 1e-9 {
                    ticks.push(v);
                }
            }
            ticks.sort_by(f64::total_cmp);
        }
        if ticks.len() < 2 {
            let (lin, _) = nice_ticks(10f64.powf(a), 10f64.powf(c), 5);
            ticks = lin
                .into_iter()
                .filter(|v| *v > 0.0)
                .map(f64::log10)
                .filter(|v| *v >= a && *v <= c)
                .collect();
        }
        let sci = ticks.iter().any(|t| !(1e-3..1e5).contains(&10f64.powf(*t)));
        Axis {
            lo: a,
            hi: c,
            log: true,
            ticks,
            minor,
            step: 1.0,
            sci,
        }
    }

    fn new(b: Option<(f64, f64)>, log: bool, pad: f64) -> Axis {
        if log {
            Axis::log(b, pad)
        } else {
            Axis::linear(b, pad)
        }
    }

    /// Maps a value into plotted coordinates (`None` if it cannot be shown).
    fn map(&self, v: f64) -> Option<f64> {
        if !usable(v, self.log) {
            None
        } else if self.log {
            Some(v.log10())
        } else {
            Some(v)
        }
    }

    /// Like [`Axis::map`], clamping non-positive values to the bottom of a log axis.
    fn map_clamped(&self, v: f64) -> Option<f64> {
        if self.log && v.is_finite() && v <= 0.0 {
            Some(self.lo)
        } else {
            self.map(v).map(|p| p.clamp(self.lo, self.hi))
        }
    }

    fn label(&self, v: f64) -> String {
        if self.log && self.sci {
            fmt_sci(10f64.powf(v), 2)
        } else if self.log {
            fmt_sig(10f64.powf(v), 3)
        } else {
            fmt_step(v, self.step)
        }
    }

    fn spec(&self) -> AxisCoord {
        AxisCoord {
            lo: self.lo,
            hi: self.hi,
            ticks: self.ticks.clone(),
            minor: self.minor.clone(),
        }
    }
}

/// A linear plotters coordinate over `[lo, hi]` (never degenerate) with
/// fixed bold and light key points; labels come from the chart's formatters.
struct AxisCoord {
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
    minor: Vec<f64>,
}

impl Ranged for AxisCoord {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let t = (*v - self.lo) / (self.hi - self.lo);
        let px = f64::from(limit.0) + t * f64::from(limit.1 - limit.0);
        if px.is_nan() {
            limit.0
        } else {
            // Far-off points saturate well outside the area instead of wrapping.
            px.clamp(-1e6, 1e6).round() as i32
        }
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor.clone()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.lo..self.hi
    }
}

fn trim_zeros(s: String) -> String {
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn fmt_sci(v: f64, digits: usize) -> String {
    let s = format!("{:.*e}", digits.saturating_sub(1), v);
    match s.split_once('e') {
        Some((m, e)) => format!("{}e{}", trim_zeros(m.to_string()), e),
        None => s,
    }
}

/// A value with `digits` significant digits, scientific outside [1e-3, 1e5).
fn fmt_sig(v: f64, digits: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return fmt_sci(v, digits);
    }
    let d = (digits as i32 - 1 - a.log10().floor() as i32).clamp(0, 12) as usize;
    trim_zeros(format!("{v:.d$}"))
}

/// A tick label with the precision of the tick spacing.
fn fmt_step(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !((1e-3..1e6).contains(&a) && step.is_finite() && step > 0.0) {
        return fmt_sci(v, 3);
    }
    let d = (-step.log10().floor()).clamp(0.0, 9.0) as usize;
    format!("{v:.d$}")
}

// ---------------------------------------------------------------------------
// Rendering helpers
// ---------------------------------------------------------------------------

/// Renders into an SVG string and writes it atomically to `path`.
fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> DrawResult,
) -> Result<(), OutputError> {
    let svg = render_to_string(path, size, draw)?;
    write_atomic(path, svg.as_bytes())
}

/// The SVG text [`render`] writes to `path` (errors name `path`).
fn render_to_string(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> DrawResult,
) -> Result<String, OutputError> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| OutputError::format(path, e))?;
        draw(&root).map_err(|e| OutputError::format(path, e))?;
        root.present().map_err(|e| OutputError::format(path, e))?;
    }
    Ok(buf)
}

fn text_style(size: u32, h: HPos, v: VPos) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font()).pos(Pos::new(h, v))
}

/// Builds a chart with a caption, axis labels and the mesh drawn.
fn chart<'a, 'b>(
    area: &'a Area<'b>,
    title: &str,
    x: &Axis,
    y: &Axis,
    x_label: &str,
    y_label: &str,
    caption_size: u32,
) -> DrawResult<Chart<'a, 'b>> {
    let (w, h) = area.dim_in_pixel();
    let (title, size) = fit_title(title, caption_size, w);
    let mut c = ChartBuilder::on(area)
        .caption(title, (FONT, size))
        .margin(10)
        .x_label_area_size(48)
        .y_label_area_size(68)
        .build_cartesian_2d(x.spec(), y.spec())?;
    let xf = |v: &f64| x.label(*v);
    let yf = |v: &f64| y.label(*v);
    c.configure_mesh()
        .x_desc(fit(x_label, 15.0, f64::from(w.saturating_sub(100))))
        .y_desc(fit(y_label, 15.0, f64::from(h.saturating_sub(80))))
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .bold_line_style(GRID_BOLD)
        .light_line_style(GRID_LIGHT)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .draw()?;
    Ok(c)
}

/// A legend entry's symbol.
#[derive(Debug, Clone, Copy)]
enum Mark {
    Line(RGBColor, u32),
    Dashed(RGBColor),
    Band(RGBColor),
    Square(RGBColor),
    Dot(RGBColor),
    Cross(RGBColor),
    Frame(RGBColor),
    Ring(RGBColor),
}

fn draw_mark(area: &Area<'_>, m: Mark, (x, y): (i32, i32)) -> DrawResult {
    match m {
        Mark::Line(c, w) => {
            area.draw(&PathElement::new(
                vec![(x, y), (x + 26, y)],
                c.stroke_width(w),
            ))?;
        }
        Mark::Dashed(c) => {
            area.draw(&DashedPathElement::new(
                vec![(x, y), (x + 26, y)],
                5,
                3,
                c.stroke_width(2),
            ))?;
        }
        Mark::Band(c) => {
            area.draw(&Rectangle::new(
                [(x, y - 6), (x + 26, y + 6)],
                c.mix(0.2).filled(),
            ))?;
        }
        Mark::Square(c) => {
            area.draw(&Rectangle::new(
                [(x + 8, y - 5), (x + 18, y + 5)],
                c.filled(),
            ))?;
        }
        Mark::Dot(c) => {
            area.draw(&Circle::new((x + 13, y), 5, c.filled()))?;
        }
        Mark::Cross(c) => {
            area.draw(&Cross::new((x + 13, y), 5, c.stroke_width(2)))?;
        }
        Mark::Frame(c) => {
            area.draw(&Rectangle::new(
                [(x + 2, y - 7), (x + 24, y + 7)],
                c.mix(0.10).filled(),
            ))?;
            area.draw(&Rectangle::new([(x + 2, y - 7), (x + 24, y + 7)], c))?;
        }
        Mark::Ring(c) => {
            area.draw(&Circle::new((x + 13, y), 7, c.stroke_width(1)))?;
        }
    }
    Ok(())
}

/// Every string from a user (scenario and solver names, descriptions, labels)
/// passes through here before it reaches the SVG: control characters (line
/// breaks and tabs too) and the characters XML 1.0 forbids become spaces,
/// runs of spaces one, and the ends are trimmed. plotters then escapes
/// `< > & " '` in text and attributes, so the result is well-formed text.
pub fn svg_text(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        let bad = c.is_control() || matches!(c, '\u{FFFE}' | '\u{FFFF}') || c.is_whitespace();
        if bad {
            if !out.ends_with(' ') {
                out.push(' ');
            }
        } else {
            out.push(c);
        }
    }
    out.trim().to_string()
}

/// A conservative width estimate of `s` at font `size` px: 0.62 em per ASCII
/// character and 1 em for any other (wide scripts, symbols), wider than the
/// average glyph of a sans-serif font.
pub fn text_width_px(s: &str, size: f64) -> f64 {
    s.chars()
        .map(|c| if c.is_ascii() { 0.62 } else { 1.0 })
        .sum::<f64>()
        * size
}

/// plotters writes a font of nominal size `s` as `font-size = s / 1.24` in
/// the SVG: the size that the width estimates use.
const RENDERED: f64 = 1.0 / 1.24;

/// `s` cleaned by [`svg_text`] and cut with `…` to fit `max_px` at the
/// nominal font `size`.
fn fit(s: &str, size: f64, max_px: f64) -> String {
    let clean = svg_text(s);
    let size = size * RENDERED;
    if text_width_px(&clean, size) <= max_px {
        return clean;
    }
    let mut out = String::new();
    let mut w = text_width_px("…", size);
    for c in clean.chars() {
        let cw = text_width_px(c.encode_utf8(&mut [0; 4]), size);
        if w + cw > max_px {
            break;
        }
        w += cw;
        out.push(c);
    }
    out.push('…');
    out
}

/// A title for `width_px`: the font shrinks from `size` down to 13 px before
/// the text is cut.
fn fit_title(title: &str, size: u32, width_px: u32) -> (String, u32) {
    let room = f64::from(width_px.saturating_sub(24));
    let clean = svg_text(title);
    let mut sz = size;
    while sz > 13 && text_width_px(&clean, f64::from(sz) * RENDERED) > room {
        sz -= 1;
    }
    (fit(&clean, f64::from(sz), room), sz)
}

/// Draws legend entries in a grid of `cols` columns from `origin`.
fn draw_legend(
    area: &Area<'_>,
    entries: &[(String, Vec<Mark>)],
    origin: (i32, i32),
    col_width: i32,
    cols: usize,
) -> DrawResult {
    let cols = cols.max(1);
    let row_h = 22;
    let room = f64::from((col_width - 36).max(24));
    for (k, (label, marks)) in entries.iter().enumerate() {
        let x = origin.0 + (k % cols) as i32 * col_width;
        let y = origin.1 + (k / cols) as i32 * row_h;
        for &m in marks {
            draw_mark(area, m, (x, y))?;
        }
        area.draw(&Text::new(
            fit_entry(label, room),
            (x + 32, y),
            text_style(13, HPos::Left, VPos::Center),
        ))?;
    }
    Ok(())
}

/// Splits `root` into a chart area and a legend strip at the right, and
/// draws the legend there.
fn with_side_legend<'b>(root: &Area<'b>, entries: &[(String, Vec<Mark>)]) -> DrawResult<Area<'b>> {
    let (w, _) = root.dim_in_pixel();
    // As wide as the longest label needs, between 180 px and 40 % of the figure.
    let need = entries
        .iter()
        .map(|(l, _)| text_width_px(&svg_text(&l.replace(NOTE, "")), 13.0 * RENDERED))
        .fold(0.0, f64::max);
    // (36 px of symbol and gap, 8 of margin, 8 to spare for rounding.)
    let legend_w = ((need.ceil() as i32 + 52).max(180))
        .min(w as i32 * 2 / 5)
        .max(0) as u32;
    let (plot, side) = root.split_horizontally(w.saturating_sub(legend_w));
    draw_legend(&side, entries, (4, 60), legend_w as i32 - 8, 1)?;
    Ok(plot)
}

/// Splits a polyline (data coordinates) into pieces that lie inside `b`
/// (`[x0, x1] × [y0, y1]`), cutting segments at the border (Liang–Barsky).
fn clip_polyline(points: &[Pt], b: (f64, f64, f64, f64)) -> Vec<Vec<Pt>> {
    let mut out: Vec<Vec<Pt>> = Vec::new();
    let mut cur: Vec<Pt> = Vec::new();
    let flush = |cur: &mut Vec<Pt>, out: &mut Vec<Vec<Pt>>| {
        if cur.len() >= 2 {
            out.push(std::mem::take(cur));
        } else {
            cur.clear();
        }
    };
    for w in points.windows(2) {
        match clip_segment(w[0], w[1], b) {
            Some((p, q)) => {
                if cur.last().is_none_or(|l| *l != p) {
                    flush(&mut cur, &mut out);
                    cur.push(p);
                }
                cur.push(q);
            }
            None => flush(&mut cur, &mut out),
        }
    }
    flush(&mut cur, &mut out);
    out
}

fn clip_segment(p: Pt, q: Pt, (x0, x1, y0, y1): (f64, f64, f64, f64)) -> Option<(Pt, Pt)> {
    if ![p.0, p.1, q.0, q.1].iter().all(|v| v.is_finite()) {
        return None;
    }
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (pk, qk) in [
        (-dx, p.0 - x0),
        (dx, x1 - p.0),
        (-dy, p.1 - y0),
        (dy, y1 - p.1),
    ] {
        if pk == 0.0 {
            if qk < 0.0 {
                return None;
            }
        } else {
            let r = qk / pk;
            if pk < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    Some((
        (p.0 + t0 * dx, p.1 + t0 * dy),
        (p.0 + t1 * dx, p.1 + t1 * dy),
    ))
}

/// A "no data" note in the middle of a chart.
fn note_no_data(c: &mut Chart<'_, '_>, x: &Axis, y: &Axis) -> DrawResult {
    c.draw_series(std::iter::once(Text::new(
        "no data",
        (0.5 * (x.lo + x.hi), 0.5 * (y.lo + y.hi)),
        text_style(18, HPos::Center, VPos::Center).color(&RGBColor(120, 120, 120)),
    )))?;
    Ok(())
}

/// Usable values of one series, sorted.
fn sorted_usable(v: &[f64], log: bool) -> Vec<f64> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| usable(*x, log)).collect();
    s.sort_by(f64::total_cmp);
    s
}

/// Quantile with linear interpolation (type 7) of sorted, non-empty data
/// (also the interactive boxes' of [`super::chart`], so both draw the same).
pub(crate) fn quantile(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    if n == 1 {
        return sorted[0];
    }
    let h = (n - 1) as f64 * q.clamp(0.0, 1.0);
    let i = h.floor() as usize;
    let j = (i + 1).min(n - 1);
    sorted[i] + (h - i as f64) * (sorted[j] - sorted[i])
}

// ---------------------------------------------------------------------------
// Generic comparison charts
// ---------------------------------------------------------------------------

/// For each series, the first earlier series whose drawn points are the same
/// (it would be drawn exactly over it and hide it): such a series is drawn
/// dashed on top, and its legend entry says "identical to" the other.
fn identical_to<T: PartialEq>(series: &[Vec<T>]) -> Vec<Option<usize>> {
    (0..series.len())
        .map(|k| (0..k).find(|&j| !series[k].is_empty() && series[j] == series[k]))
        .collect()
}

/// Separates a legend entry's name from its note: [`draw_legend`] cuts the
/// name, never the note, when the entry is too long.
const NOTE: char = '\u{1F}';

/// A legend label with the notes of [`identical_to`] and of a series
/// without data (after [`NOTE`]; more notes may be appended).
fn legend_label(name: &str, names: &[String], same: Option<usize>, empty: bool) -> String {
    match (same, empty) {
        (_, true) => format!("{}{NOTE} (no data)", svg_text(name)),
        (Some(j), _) => format!(
            "{}{NOTE} (identical to {}, dashed)",
            svg_text(name),
            svg_text(&names[j])
        ),
        _ => format!("{}{NOTE}", svg_text(name)),
    }
}

/// A legend entry fitted to `room` px: the name is cut, the note after
/// [`NOTE`] (if any) is kept whole.
fn fit_entry(label: &str, room: f64) -> String {
    match label.rsplit_once(NOTE) {
        Some((name, note)) => {
            let note = svg_text(note);
            let note = if note.is_empty() {
                note
            } else {
                format!(" {note}")
            };
            let left = room - text_width_px(&note, 13.0 * RENDERED);
            format!("{}{note}", fit(name, 13.0, left.max(40.0)))
        }
        None => fit(label, 13.0, room),
    }
}

/// Lines with shaded bands (e.g. covariance vs fleet size per C); `log_y` for
/// a log axis. Points are sorted by `x`; on a log axis a non-positive `lo` is
/// drawn at the bottom of the axis.
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn line_band_svg(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[BandSeries],
    log_y: bool,
) -> Result<(), OutputError> {
    let xs = series
        .iter()
        .flat_map(|s| s.points.iter().filter(|p| usable(p.1, log_y)).map(|p| p.0));
    let all_x: Vec<f64> = xs.collect();
    let x = Axis::linear(bounds(all_x.iter().copied(), false), 0.03).discrete(all_x);
    let ys = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| usable(p.0, false) && usable(p.1, log_y))
        .flat_map(|p| [p.1, p.2, p.3]);
    let y = Axis::new(bounds(ys, log_y), log_y, 0.05);
    let drawn: Vec<Vec<(u64, u64, u64, u64)>> = series
        .iter()
        .map(|s| {
            let mut v: Vec<_> = s
                .points
                .iter()
                .filter(|p| usable(p.0, false) && usable(p.1, log_y))
                .map(|p| (p.0.to_bits(), p.1.to_bits(), p.2.to_bits(), p.3.to_bits()))
                .collect();
            v.sort_unstable();
            v
        })
        .collect();
    let same = identical_to(&drawn);
    let names: Vec<String> = series.iter().map(|s| s.name.clone()).collect();
    let entries: Vec<(String, Vec<Mark>)> = series
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let c = colour(&SERIES_COLOURS, k);
            let line = if same[k].is_some() {
                Mark::Dashed(c)
            } else {
                Mark::Line(c, 2)
            };
            (
                legend_label(&s.name, &names, same[k], drawn[k].is_empty()),
                vec![Mark::Band(c), line],
            )
        })
        .collect();
    let n_series = series.len();
    render(path, (960, 600), |root| {
        let plot = with_side_legend(root, &entries)?;
        let mut c = chart(&plot, title, &x, &y, x_label, y_label, 22)?;
        let mut lines: Vec<Vec<Pt>> = Vec::with_capacity(series.len());
        for (k, s) in series.iter().enumerate() {
            let col = colour(&SERIES_COLOURS, k);
            let mut pts: Vec<(f64, f64, Option<f64>, Option<f64>)> = s
                .points
                .iter()
                .filter(|p| usable(p.0, false))
                .filter_map(|p| {
                    let m = y.map(p.1)?;
                    let lo = if p.2.is_finite() {
                        y.map_clamped(p.2)
                    } else {
                        None
                    };
                    let hi = if p.3.is_finite() {
                        y.map_clamped(p.3)
                    } else {
                        None
                    };
                    Some((p.0, m, lo, hi))
                })
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            // Bands over runs of points with both bounds.
            let mut run: Vec<(f64, f64, f64)> = Vec::new();
            let mut runs: Vec<Vec<(f64, f64, f64)>> = Vec::new();
            for p in &pts {
                match (p.2, p.3) {
                    (Some(lo), Some(hi)) => run.push((p.0, lo.min(hi), lo.max(hi))),
                    _ => runs.push(std::mem::take(&mut run)),
                }
            }
            runs.push(run);
            for r in runs.iter().filter(|r| !r.is_empty()) {
                if r.len() == 1 {
                    let (px, lo, hi) = r[0];
                    c.draw_series(std::iter::once(PathElement::new(
                        vec![(px, lo), (px, hi)],
                        col.mix(0.5).stroke_width(6),
                    )))?;
                } else {
                    let mut poly: Vec<Pt> = r.iter().map(|p| (p.0, p.1)).collect();
                    poly.extend(r.iter().rev().map(|p| (p.0, p.2)));
                    c.draw_series(std::iter::once(Polygon::new(poly, col.mix(0.2).filled())))?;
                }
            }
            lines.push(pts.iter().map(|p| (p.0, p.1)).collect());
        }
        // Lines over all bands.
        for (k, line) in lines.iter().enumerate() {
            let col = colour(&SERIES_COLOURS, k);
            if line.len() >= 2 && same[k].is_some() {
                c.draw_series(std::iter::once(DashedPathElement::new(
                    line.clone(),
                    7,
                    5,
                    col.stroke_width(2),
                )))?;
            } else if line.len() >= 2 {
                c.draw_series(std::iter::once(PathElement::new(
                    line.clone(),
                    col.stroke_width(2),
                )))?;
            }
            // Earlier series get larger dots, so a point shared with a later
            // series still shows as a ring around the later one's dot.
            let r = 3 + (n_series - 1 - k).min(3) as i32;
            c.draw_series(line.iter().map(|&p| Circle::new(p, r, col.filled())))?;
        }
        if lines.iter().all(|l| l.is_empty()) {
            note_no_data(&mut c, &x, &y)?;
        }
        Ok(())
    })
}

/// Empirical CDFs, one per series (non-finite values skipped; the legend
/// gives the count used), with an optional vertical reference line (e.g. the
/// 2.5 m safety distance).
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn ecdf_svg(
    path: &Path,
    title: &str,
    x_label: &str,
    series: &[(String, Vec<f64>)],
    vline: Option<f64>,
) -> Result<(), OutputError> {
    let sorted: Vec<Vec<f64>> = series
        .iter()
        .map(|(_, v)| sorted_usable(v, false))
        .collect();
    let vline = vline.filter(|v| usable(*v, false));
    let b = merge(
        bounds(sorted.iter().flatten().copied(), false),
        vline.map(|v| (v, v)),
    );
    let x = Axis::linear(b, 0.04);
    let y = Axis::linear_exact(-0.02, 1.02, 5);
    let bits: Vec<Vec<u64>> = sorted
        .iter()
        .map(|s| s.iter().map(|v| v.to_bits()).collect())
        .collect();
    let same = identical_to(&bits);
    let names: Vec<String> = series.iter().map(|(n, _)| n.clone()).collect();
    let mut entries: Vec<(String, Vec<Mark>)> = series
        .iter()
        .zip(&sorted)
        .enumerate()
        .map(|(k, ((name, _), s))| {
            let c = colour(&SERIES_COLOURS, k);
            let label = legend_label(name, &names, same[k], s.is_empty());
            let mark = if same[k].is_some() {
                Mark::Dashed(c)
            } else {
                Mark::Line(c, 2)
            };
            (format!("{label} (n={})", s.len()), vec![mark])
        })
        .collect();
    if let Some(v) = vline {
        entries.push((
            format!("reference {}", fmt_sig(v, 3)),
            vec![Mark::Dashed(BLACK)],
        ));
    }
    render(path, (960, 600), |root| {
        let plot = with_side_legend(root, &entries)?;
        let mut c = chart(&plot, title, &x, &y, x_label, "share ≤ x", 22)?;
        for (k, s) in sorted.iter().enumerate() {
            if s.is_empty() {
                continue;
            }
            let n = s.len() as f64;
            let mut pts: Vec<Pt> = vec![(x.lo, 0.0)];
            for (i, &v) in s.iter().enumerate() {
                pts.push((v, i as f64 / n));
                pts.push((v, (i + 1) as f64 / n));
            }
            pts.push((x.hi, 1.0));
            let col = colour(&SERIES_COLOURS, k).stroke_width(2);
            if same[k].is_some() {
                c.draw_series(std::iter::once(DashedPathElement::new(pts, 7, 5, col)))?;
            } else {
                c.draw_series(std::iter::once(PathElement::new(pts, col)))?;
            }
        }
        if let Some(v) = vline {
            c.draw_series(std::iter::once(DashedPathElement::new(
                vec![(v, y.lo), (v, y.hi)],
                7,
                4,
                BLACK.stroke_width(2),
            )))?;
        }
        if sorted.iter().all(|s| s.is_empty()) {
            note_no_data(&mut c, &x, &y)?;
        }
        Ok(())
    })
}

/// One box of a distribution chart at `cx` with half width `hw`: quartile box
/// with the median, whiskers from the minimum to the 95th percentile, a ring
/// at the maximum, the points when there are at most 60, and `n=` above.
fn draw_box(
    c: &mut Chart<'_, '_>,
    y: &Axis,
    cx: f64,
    hw: f64,
    s: &[f64],
    col: RGBColor,
    note_n: bool,
) -> DrawResult {
    let note = |c: &mut Chart<'_, '_>, t: String| -> DrawResult {
        c.draw_series(std::iter::once(Text::new(
            t,
            (cx, y.hi),
            text_style(12, HPos::Center, VPos::Top).color(&RGBColor(90, 90, 90)),
        )))?;
        Ok(())
    };
    if s.is_empty() && note_n {
        note(c, "no data".into())?;
        return Ok(());
    }
    if s.is_empty() {
        // In a group, the slot's own note, turned along the (empty) slot:
        // the group's count sits at the top.
        c.draw_series(std::iter::once(Text::new(
            "no data".to_string(),
            (cx, 0.5 * (y.lo + y.hi)),
            text_style(11, HPos::Center, VPos::Center)
                .color(&RGBColor(90, 90, 90))
                .transform(FontTransform::Rotate270),
        )))?;
        return Ok(());
    }
    let m = |v: f64| y.map(v).unwrap_or(y.lo);
    let (mn, q1, md, q3, p95, mx) = (
        m(s[0]),
        m(quantile(s, 0.25)),
        m(quantile(s, 0.5)),
        m(quantile(s, 0.75)),
        m(quantile(s, 0.95)),
        m(s[s.len() - 1]),
    );
    c.draw_series(std::iter::once(PathElement::new(
        vec![(cx, mn), (cx, q1)],
        BLACK.stroke_width(1),
    )))?;
    c.draw_series(std::iter::once(PathElement::new(
        vec![(cx, q3), (cx, p95)],
        BLACK.stroke_width(1),
    )))?;
    c.draw_series([mn, p95].map(|v| {
        PathElement::new(
            vec![(cx - hw / 2.0, v), (cx + hw / 2.0, v)],
            BLACK.stroke_width(1),
        )
    }))?;
    c.draw_series(std::iter::once(Rectangle::new(
        [(cx - hw, q1), (cx + hw, q3)],
        col.mix(0.35).filled(),
    )))?;
    c.draw_series(std::iter::once(Rectangle::new(
        [(cx - hw, q1), (cx + hw, q3)],
        col.stroke_width(1),
    )))?;
    c.draw_series(std::iter::once(PathElement::new(
        vec![(cx - hw, md), (cx + hw, md)],
        BLACK.stroke_width(3),
    )))?;
    c.draw_series(std::iter::once(Circle::new(
        (cx, mx),
        4,
        BLACK.stroke_width(1),
    )))?;
    if s.len() <= 60 {
        // Deterministic jitter (golden-ratio sequence) across the box.
        c.draw_series(s.iter().enumerate().map(|(i, &v)| {
            let j = ((i as f64 * 0.618_033_988_75).fract() - 0.5) * 1.6 * hw;
            Circle::new((cx + j, m(v)), 2, col.mix(0.8).filled())
        }))?;
    }
    if note_n {
        note(c, format!("n={}", s.len()))?;
    }
    Ok(())
}

/// Distributions grouped by category (scenario) and coloured by series
/// (solver), with a legend naming each series and the full category names
/// under the groups, turned to read downwards; `log_y` for a log axis.
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn grouped_distribution_svg(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[(String, Vec<Vec<f64>>)],
    series: &[String],
    log_y: bool,
) -> Result<(), OutputError> {
    let sorted: Vec<Vec<Vec<f64>>> = groups
        .iter()
        .map(|(_, v)| v.iter().map(|x| sorted_usable(x, log_y)).collect())
        .collect();
    let n_groups = groups.len().max(1);
    let per = series.len().max(1);
    let width = (330 + 26 * n_groups * per).clamp(800, 2400) as u32;
    let y = Axis::new(
        bounds(sorted.iter().flatten().flatten().copied(), log_y),
        log_y,
        0.06,
    );
    let mut x = Axis::linear_exact(0.0, n_groups as f64, 1);
    x.ticks = (0..groups.len()).map(|i| i as f64 + 0.5).collect();
    let longest = groups
        .iter()
        .map(|(g, _)| text_width_px(&svg_text(g), 13.0 * RENDERED))
        .fold(0.0, f64::max);
    let label_area = (20 + longest as u32).clamp(40, 320);
    let names: Vec<String> = groups.iter().map(|(g, _)| g.clone()).collect();
    let entries: Vec<(String, Vec<Mark>)> = series
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let empty = sorted.iter().all(|g| g.get(k).is_none_or(|b| b.is_empty()));
            (
                legend_label(s, series, None, empty),
                vec![Mark::Square(colour(&SERIES_COLOURS, k))],
            )
        })
        .collect();
    render(path, (width, 560 + label_area), |root| {
        let plot = with_side_legend(root, &entries)?;
        let (title, size) = fit_title(title, 22, plot.dim_in_pixel().0);
        let mut c = ChartBuilder::on(&plot)
            .caption(title, (FONT, size))
            .margin(10)
            .x_label_area_size(label_area)
            .y_label_area_size(68)
            .build_cartesian_2d(x.spec(), y.spec())?;
        // The group names are drawn below the axis, turned to read downwards
        // from their tick (mesh labels would be centred on it).
        let xf = |_: &f64| String::new();
        let yf = |v: &f64| y.label(*v);
        c.configure_mesh()
            .disable_x_mesh()
            .x_desc("box: quartiles, bar: median, whiskers: min to p95, ring: max")
            .y_desc(fit(y_label, 14.0, 480.0))
            .x_label_formatter(&xf)
            .y_label_formatter(&yf)
            .bold_line_style(GRID_BOLD)
            .light_line_style(GRID_LIGHT)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .draw()?;
        for (gi, name) in names.iter().enumerate() {
            let (px, py) = c.backend_coord(&(gi as f64 + 0.5, y.lo));
            plot.draw(&Text::new(
                fit(name, 13.0, f64::from(label_area.saturating_sub(16))),
                (px - 6, py + 8),
                text_style(13, HPos::Left, VPos::Center).transform(FontTransform::Rotate90),
            ))?;
        }
        let slot = 0.84 / per as f64;
        for (gi, boxes) in sorted.iter().enumerate() {
            for (k, b) in boxes.iter().enumerate() {
                let cx = gi as f64 + 0.08 + slot * (k as f64 + 0.5);
                draw_box(
                    &mut c,
                    &y,
                    cx,
                    0.4 * slot,
                    b,
                    colour(&SERIES_COLOURS, k),
                    false,
                )?;
            }
            // One count per group: the missions behind its boxes.
            let n = boxes.iter().map(Vec::len).max().unwrap_or(0);
            c.draw_series(std::iter::once(Text::new(
                format!("n={n}"),
                (gi as f64 + 0.5, y.hi),
                text_style(12, HPos::Center, VPos::Top).color(&RGBColor(90, 90, 90)),
            )))?;
            if gi > 0 {
                c.draw_series(std::iter::once(PathElement::new(
                    vec![(gi as f64, y.lo), (gi as f64, y.hi)],
                    GRID_BOLD.stroke_width(1),
                )))?;
            }
        }
        if sorted.iter().flatten().all(|s| s.is_empty()) {
            note_no_data(&mut c, &x, &y)?;
        }
        Ok(())
    })
}

/// Dolan–Moré performance profile: per series the ratios `r = t / min_s t`
/// per problem (`f64::INFINITY` for failures); `x = τ` on a log axis from 1
/// to the largest finite ratio ×1.1, `y = ρ_s(τ)`, the share of the series'
/// problems with `r ≤ τ` (failures count in the denominator; NaN and
/// non-positive ratios are skipped; ratios below 1 count from τ = 1).
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn performance_profile_svg(
    path: &Path,
    title: &str,
    series: &[(String, Vec<f64>)],
) -> Result<(), OutputError> {
    // (finite ratios sorted, problems counted)
    let data: Vec<(Vec<f64>, usize)> = series
        .iter()
        .map(|(_, r)| {
            let counted = r.iter().filter(|v| **v > 0.0).count();
            (sorted_usable(r, true), counted)
        })
        .collect();
    let r_max = data
        .iter()
        .flat_map(|(s, _)| s.last().copied())
        .fold(1.0f64, f64::max);
    let x = Axis::log_exact(0.0, (r_max * 1.1).log10());
    let y = Axis::linear_exact(-0.02, 1.02, 5);
    // The ratios' bits and, last, the problems counted.
    let bits: Vec<Vec<u64>> = data
        .iter()
        .map(|(s, n)| {
            let mut b: Vec<u64> = s.iter().map(|v| v.to_bits()).collect();
            if *n > 0 {
                b.push(*n as u64);
            }
            b
        })
        .collect();
    let same = identical_to(&bits);
    let names: Vec<String> = series.iter().map(|(n, _)| n.clone()).collect();
    let entries: Vec<(String, Vec<Mark>)> = series
        .iter()
        .zip(&data)
        .enumerate()
        .map(|(k, ((name, _), (s, n)))| {
            let fails = n - s.len();
            let mut label = legend_label(name, &names, same[k], *n == 0);
            if fails > 0 {
                label.push_str(&format!(" ({fails}/{n} failed)"));
            }
            let c = colour(&SERIES_COLOURS, k);
            let mark = if same[k].is_some() {
                Mark::Dashed(c)
            } else {
                Mark::Line(c, 2)
            };
            (label, vec![mark])
        })
        .collect();
    render(path, (960, 600), |root| {
        let plot = with_side_legend(root, &entries)?;
        let mut c = chart(
            &plot,
            title,
            &x,
            &y,
            "τ (ratio to the best solver, log scale)",
            "share of problems with r ≤ τ",
            22,
        )?;
        for (k, (s, n)) in data.iter().enumerate() {
            if *n == 0 {
                continue;
            }
            let nf = *n as f64;
            let below = s.iter().take_while(|r| **r <= 1.0).count();
            let mut pts: Vec<Pt> = vec![(x.lo, below as f64 / nf)];
            for (i, &r) in s.iter().enumerate().skip(below) {
                let lx = r.log10();
                pts.push((lx, i as f64 / nf));
                pts.push((lx, (i + 1) as f64 / nf));
            }
            pts.push((x.hi, s.len() as f64 / nf));
            let col = colour(&SERIES_COLOURS, k).stroke_width(2);
            if same[k].is_some() {
                c.draw_series(std::iter::once(DashedPathElement::new(pts, 7, 5, col)))?;
            } else {
                c.draw_series(std::iter::once(PathElement::new(pts, col)))?;
            }
        }
        if data.iter().all(|(_, n)| *n == 0) {
            note_no_data(&mut c, &x, &y)?;
        }
        Ok(())
    })
}

/// Distribution per category (e.g. solve times per solver): a box from the
/// lower to the upper quartile with the median, whiskers from the minimum to
/// the 95th percentile and a ring at the maximum, plus the points themselves
/// when there are at most 60; `log_y` for a log axis (non-positive values
/// skipped).
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn distribution_svg(
    path: &Path,
    title: &str,
    y_label: &str,
    series: &[(String, Vec<f64>)],
    log_y: bool,
) -> Result<(), OutputError> {
    let sorted: Vec<Vec<f64>> = series
        .iter()
        .map(|(_, v)| sorted_usable(v, log_y))
        .collect();
    let n_cat = series.len().max(1);
    let width = (200 + 110 * n_cat).clamp(700, 1600) as u32;
    let y = Axis::new(bounds(sorted.iter().flatten().copied(), log_y), log_y, 0.06);
    let mut x = Axis::linear_exact(0.0, n_cat as f64, 1);
    x.ticks = (0..series.len()).map(|i| i as f64 + 0.5).collect();
    let plot_w = width as i32 - 100;
    let room = f64::from((plot_w / n_cat as i32 - 6).max(20));
    let names: Vec<String> = series.iter().map(|(n, _)| fit(n, 13.0, room)).collect();
    let (title, size) = fit_title(title, 22, width);
    render(path, (width, 600), |root| {
        let mut c = ChartBuilder::on(root)
            .caption(title, (FONT, size))
            .margin(10)
            .x_label_area_size(48)
            .y_label_area_size(68)
            .build_cartesian_2d(x.spec(), y.spec())?;
        let xf = |v: &f64| {
            let i = (v - 0.5).round();
            if i >= 0.0 && (i as usize) < names.len() {
                names[i as usize].clone()
            } else {
                String::new()
            }
        };
        let yf = |v: &f64| y.label(*v);
        c.configure_mesh()
            .disable_x_mesh()
            .x_desc("box: quartiles, bar: median, whiskers: min to p95, ring: max")
            .y_desc(y_label)
            .x_label_formatter(&xf)
            .y_label_formatter(&yf)
            .bold_line_style(GRID_BOLD)
            .light_line_style(GRID_LIGHT)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .draw()?;
        for (k, s) in sorted.iter().enumerate() {
            draw_box(
                &mut c,
                &y,
                k as f64 + 0.5,
                0.28,
                s,
                colour(&SERIES_COLOURS, k),
                true,
            )?;
        }
        if sorted.iter().all(|s| s.is_empty()) {
            note_no_data(&mut c, &x, &y)?;
        }
        Ok(())
    })
}

// ---------------------------------------------------------------------------
// Mission plots
// ---------------------------------------------------------------------------

/// Rows of one mission grouped per agent and per target, sorted by step.
struct Tracks<'a> {
    agents: Vec<(usize, Vec<&'a AgentRow>)>,
    targets: Vec<(usize, Vec<&'a TargetRow>)>,
    last_step: usize,
}

impl<'a> Tracks<'a> {
    fn new(log: &'a MissionLog) -> Tracks<'a> {
        let agents = group_by_key(&log.agents, |r| r.agent, |r| r.step);
        let targets = group_by_key(&log.targets, |r| r.target, |r| r.step);
        let last_step = log
            .agents
            .iter()
            .map(|r| r.step)
            .chain(log.targets.iter().map(|r| r.step))
            .max()
            .unwrap_or(0);
        Tracks {
            agents,
            targets,
            last_step,
        }
    }
}

/// `rows` grouped by `key` (in increasing order), each group sorted by
/// `step` (stable: equal steps keep their order). A mission's keys are the
/// indices `0..n`, so the groups sit in a vector indexed by key (one pass);
/// sparse keys go through a map.
fn group_by_key<R>(
    rows: &[R],
    key: impl Fn(&R) -> usize,
    step: impl Fn(&R) -> usize,
) -> Vec<(usize, Vec<&R>)> {
    let top = rows.iter().map(&key).max().unwrap_or(0);
    let mut groups: Vec<(usize, Vec<&R>)> = if top <= 4 * rows.len() + 64 {
        // Counted first, so that each group is allocated once.
        let mut sizes = vec![0usize; top + 1];
        for r in rows {
            sizes[key(r)] += 1;
        }
        let mut by_key: Vec<Vec<&R>> = sizes.into_iter().map(Vec::with_capacity).collect();
        for r in rows {
            by_key[key(r)].push(r);
        }
        (0..).zip(by_key).filter(|(_, g)| !g.is_empty()).collect()
    } else {
        let mut by_key: BTreeMap<usize, Vec<&R>> = BTreeMap::new();
        for r in rows {
            by_key.entry(key(r)).or_default().push(r);
        }
        by_key.into_iter().collect()
    };
    for (_, g) in &mut groups {
        if !g.is_sorted_by_key(|r| step(r)) {
            g.sort_by_key(|r| step(r));
        }
    }
    groups
}

/// Rows up to and including `step`.
fn upto<'r, R>(rows: &'r [&'r R], step: usize, key: impl Fn(&R) -> usize) -> &'r [&'r R] {
    let n = rows.partition_point(|r| key(r) <= step);
    &rows[..n]
}

/// The row at exactly `step`.
fn at<'r, R>(rows: &[&'r R], step: usize, key: impl Fn(&R) -> usize) -> Option<&'r R> {
    rows.binary_search_by_key(&step, |r| key(r))
        .ok()
        .map(|i| rows[i])
}

fn finite_pt(x: f64, y: f64) -> Option<Pt> {
    (usable(x, false) && usable(y, false)).then_some((x, y))
}

/// Footprint rectangle `[x ± l_x] × [y ± l_y]` of a UAV row.
fn footprint(sensor: &Sensor, r: &AgentRow) -> Option<(f64, f64, f64, f64)> {
    let (lx, ly) = sensor.half_extent(r.z.max(0.0));
    let f = (r.x - lx, r.x + lx, r.y - ly, r.y + ly);
    [f.0, f.1, f.2, f.3]
        .iter()
        .all(|v| usable(*v, false))
        .then_some(f)
}

/// The 2σ ellipse of the position covariance block, as a closed polyline.
fn ellipse(r: &TargetRow) -> Option<Vec<Pt>> {
    let (a, b, c) = (r.p_xx, r.p_xy, r.p_yy);
    if ![a, b, c, r.x_est, r.y_est]
        .iter()
        .all(|v| usable(*v, false))
    {
        return None;
    }
    let mean = 0.5 * (a + c);
    let d = (0.25 * (a - c).powi(2) + b * b).sqrt();
    let (l1, l2) = ((mean + d).max(0.0), (mean - d).max(0.0));
    let th = 0.5 * (2.0 * b).atan2(a - c);
    let (s1, s2) = (2.0 * l1.sqrt(), 2.0 * l2.sqrt());
    let (ct, st) = (th.cos(), th.sin());
    let pts: Vec<Pt> = (0..=72)
        .map(|k| {
            let t = k as f64 / 72.0 * std::f64::consts::TAU;
            let (u, v) = (s1 * t.cos(), s2 * t.sin());
            (r.x_est + ct * u - st * v, r.y_est + st * u + ct * v)
        })
        .collect();
    pts.iter()
        .all(|p| p.0.is_finite() && p.1.is_finite())
        .then_some(pts)
}

/// Snapshot steps: 0, T/4, T/2, 3T/4 and T (deduplicated).
fn snapshot_steps(last: usize) -> Vec<usize> {
    let mut s: Vec<usize> = [0, last / 4, last / 2, last - last / 4, last].to_vec();
    s.dedup();
    s
}

/// Grows `(x0, x1, y0, y1)` so that one metre is as long on both axes of a
/// `w × h` pixel plot.
fn equal_aspect(b: (f64, f64, f64, f64), w: f64, h: f64) -> (f64, f64, f64, f64) {
    let (sx, sy) = (b.1 - b.0, b.3 - b.2);
    if !(w > 0.0 && h > 0.0 && sx > 0.0 && sy > 0.0) {
        return b;
    }
    let scale = (sx / w).max(sy / h);
    let (cx, cy) = (0.5 * (b.0 + b.1), 0.5 * (b.2 + b.3));
    (
        cx - 0.5 * scale * w,
        cx + 0.5 * scale * w,
        cy - 0.5 * scale * h,
        cy + 0.5 * scale * h,
    )
}

/// Padded data box of the given points, at least `min_span` wide.
fn panel_box(b: Option<(f64, f64, f64, f64)>, min_span: f64) -> (f64, f64, f64, f64) {
    let (x0, x1, y0, y1) = b.unwrap_or((-min_span, min_span, -min_span, min_span));
    let pad = |lo: f64, hi: f64| {
        let (lo, hi) = widen(lo, hi);
        let p = 0.08 * (hi - lo);
        let (lo, hi) = (lo - p, hi + p);
        if hi - lo < min_span {
            let c = 0.5 * (lo + hi);
            (c - 0.5 * min_span, c + 0.5 * min_span)
        } else {
            (lo, hi)
        }
    };
    let (x0, x1) = pad(x0, x1);
    let (y0, y1) = pad(y0, y1);
    (x0, x1, y0, y1)
}

fn grow(b: &mut Option<(f64, f64, f64, f64)>, x: f64, y: f64) {
    if !(usable(x, false) && usable(y, false)) {
        return;
    }
    *b = Some(match *b {
        None => (x, x, y, y),
        Some((x0, x1, y0, y1)) => (x0.min(x), x1.max(x), y0.min(y), y1.max(y)),
    });
}

const PANEL_W: u32 = 560;
const PANEL_H: u32 = 500;
const PANEL_MARGIN: u32 = 8;
const PANEL_XLAB: u32 = 40;
const PANEL_YLAB: u32 = 58;
const PANEL_CAPTION: u32 = 17;

/// Pixel size of a panel's plotting area (panel minus margins, labels, caption).
fn panel_plot_px(w: u32, h: u32) -> (f64, f64) {
    let pw = w.saturating_sub(2 * PANEL_MARGIN + PANEL_YLAB);
    let ph = h.saturating_sub(2 * PANEL_MARGIN + PANEL_XLAB + PANEL_CAPTION + 10);
    (f64::from(pw.max(1)), f64::from(ph.max(1)))
}

/// Time-axis columns of [`thin_series`].
pub const THIN_BUCKETS: usize = 400;
/// Series up to this many points are drawn as they are (four per column).
pub const THIN_POINTS: usize = 4 * THIN_BUCKETS;

/// A time series `(t, v)` with non-decreasing `t`, thinned to at most
/// [`THIN_POINTS`] points (see the module doc): unchanged when not longer;
/// otherwise per column of equal time span the first, lowest, highest and
/// last point (ties to the earliest), in their original order. Deterministic.
pub fn thin_series(pts: &[Pt]) -> Vec<Pt> {
    if pts.len() <= THIN_POINTS {
        return pts.to_vec();
    }
    let (t0, t1) = (pts[0].0, pts[pts.len() - 1].0);
    let span = t1 - t0;
    let column = |t: f64| -> usize {
        if !(span > 0.0 && span.is_finite()) {
            return 0;
        }
        // A float in [0, 1] times the columns; the last point closes the last column.
        ((((t - t0) / span) * THIN_BUCKETS as f64) as usize).min(THIN_BUCKETS - 1)
    };
    let mut out = Vec::with_capacity(THIN_POINTS);
    let mut k = 0;
    while k < pts.len() {
        let col = column(pts[k].0);
        let mut end = k + 1;
        while end < pts.len() && column(pts[end].0) == col {
            end += 1;
        }
        let (mut lo, mut hi) = (k, k);
        for i in k..end {
            if pts[i].1 < pts[lo].1 {
                lo = i;
            }
            if pts[i].1 > pts[hi].1 {
                hi = i;
            }
        }
        let mut keep = [k, lo, hi, end - 1];
        keep.sort_unstable();
        for (n, &i) in keep.iter().enumerate() {
            if n == 0 || i != keep[n - 1] {
                out.push(pts[i]);
            }
        }
        k = end;
    }
    out
}

/// Draws a polyline clipped to the chart's box, solid or dashed.
/// Points closer than `min_step` (data units) to the last kept one are
/// dropped first (sub-pixel detail of long missions).
fn draw_track(
    c: &mut Chart<'_, '_>,
    pts: &[Pt],
    b: (f64, f64, f64, f64),
    style: ShapeStyle,
    dashed: bool,
    min_step: f64,
) -> DrawResult {
    let mut kept: Vec<Pt> = Vec::with_capacity(pts.len());
    for (k, &p) in pts.iter().enumerate() {
        let far = kept
            .last()
            .is_none_or(|l: &Pt| (p.0 - l.0).hypot(p.1 - l.1) >= min_step);
        if far || k + 1 == pts.len() {
            kept.push(p);
        }
    }
    for piece in clip_polyline(&kept, b) {
        if dashed {
            c.draw_series(std::iter::once(DashedPathElement::new(piece, 6, 4, style)))?;
        } else {
            c.draw_series(std::iter::once(PathElement::new(piece, style)))?;
        }
    }
    Ok(())
}

fn inside(p: Pt, b: (f64, f64, f64, f64)) -> bool {
    p.0 >= b.0 && p.0 <= b.1 && p.1 >= b.2 && p.1 <= b.3
}

/// One panel of `mission.svg`: the full mission (`step = None`) or a snapshot.
fn mission_panel(
    area: &Area<'_>,
    tracks: &Tracks<'_>,
    sensor: &Sensor,
    step: Option<usize>,
    title: &str,
) -> DrawResult {
    let upto_step = step.unwrap_or(tracks.last_step);
    // Data box.
    let mut b = None;
    match step {
        None => {
            for (_, rows) in &tracks.targets {
                for r in rows {
                    grow(&mut b, r.x_true, r.y_true);
                    grow(&mut b, r.x_est, r.y_est);
                }
            }
            for (_, rows) in &tracks.agents {
                for r in rows {
                    grow(&mut b, r.x, r.y);
                }
            }
        }
        Some(s) => {
            for (_, rows) in &tracks.targets {
                if let Some(r) = at(rows, s, |r| r.step) {
                    grow(&mut b, r.x_true, r.y_true);
                    grow(&mut b, r.x_est, r.y_est);
                }
            }
            for (_, rows) in &tracks.agents {
                if let Some(r) = at(rows, s, |r| r.step) {
                    grow(&mut b, r.x, r.y);
                    if let Some(f) = footprint(sensor, r) {
                        grow(&mut b, f.0, f.2);
                        grow(&mut b, f.1, f.3);
                    }
                }
            }
        }
    }
    let (w, h) = area.dim_in_pixel();
    let (pw, ph) = panel_plot_px(w, h);
    let bx = equal_aspect(panel_box(b, 10.0), pw, ph);
    let x = Axis::linear_exact(bx.0, bx.1, 5);
    let y = Axis::linear_exact(bx.2, bx.3, 5);
    let bx = (x.lo, x.hi, y.lo, y.hi);
    // Half a pixel in metres.
    let px = 0.5 * (x.hi - x.lo) / pw;
    let (title, size) = fit_title(title, PANEL_CAPTION, w);
    let mut c = ChartBuilder::on(area)
        .caption(title, (FONT, size))
        .margin(PANEL_MARGIN)
        .x_label_area_size(PANEL_XLAB)
        .y_label_area_size(PANEL_YLAB)
        .build_cartesian_2d(x.spec(), y.spec())?;
    let xf = |v: &f64| x.label(*v);
    let yf = |v: &f64| y.label(*v);
    c.configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .bold_line_style(GRID_BOLD)
        .light_line_style(GRID_LIGHT)
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .draw()?;

    // Footprints first (underneath everything).
    if let Some(s) = step {
        for (i, rows) in &tracks.agents {
            let col = colour(&DRONE_COLOURS, *i);
            let Some(r) = at(rows, s, |r| r.step) else {
                continue;
            };
            let Some(f) = footprint(sensor, r) else {
                continue;
            };
            let f = (f.0.max(bx.0), f.1.min(bx.1), f.2.max(bx.2), f.3.min(bx.3));
            if f.0 < f.1 && f.2 < f.3 {
                c.draw_series(std::iter::once(Rectangle::new(
                    [(f.0, f.2), (f.1, f.3)],
                    col.mix(0.10).filled(),
                )))?;
                c.draw_series(std::iter::once(Rectangle::new(
                    [(f.0, f.2), (f.1, f.3)],
                    col.stroke_width(1),
                )))?;
            }
        }
    }
    // UAV tracks: complete in the overview, the recent trail in a snapshot.
    let trail = (tracks.last_step / 10).clamp(5, 60);
    for (i, rows) in &tracks.agents {
        let col = colour(&DRONE_COLOURS, *i);
        let rows = upto(rows, upto_step, |r| r.step);
        let first = match step {
            Some(s) => rows.partition_point(|r| r.step + trail < s),
            None => 0,
        };
        let rows = &rows[first..];
        let pts: Vec<Pt> = rows.iter().filter_map(|r| finite_pt(r.x, r.y)).collect();
        draw_track(&mut c, &pts, bx, col.mix(0.55).stroke_width(1), false, px)?;
    }
    // Castaway tracks, true (solid) and estimated (dashed).
    for (j, rows) in &tracks.targets {
        let col = colour(&TARGET_COLOURS, *j);
        let rows = upto(rows, upto_step, |r| r.step);
        let truth: Vec<Pt> = rows
            .iter()
            .filter_map(|r| finite_pt(r.x_true, r.y_true))
            .collect();
        let est: Vec<Pt> = rows
            .iter()
            .filter_map(|r| finite_pt(r.x_est, r.y_est))
            .collect();
        draw_track(&mut c, &truth, bx, col.stroke_width(2), false, px)?;
        draw_track(&mut c, &est, bx, col.mix(0.8).stroke_width(1), true, px)?;
        if step.is_none() {
            // Start (ring) and end (dot) of the true track.
            if let Some(&p) = truth.first().filter(|p| inside(**p, bx)) {
                c.draw_series(std::iter::once(Circle::new(p, 5, col.stroke_width(1))))?;
            }
            if let Some(&p) = truth.last().filter(|p| inside(**p, bx)) {
                c.draw_series(std::iter::once(Circle::new(p, 4, col.filled())))?;
            }
        }
    }
    if let Some(s) = step {
        for (j, rows) in &tracks.targets {
            let col = colour(&TARGET_COLOURS, *j);
            let Some(r) = at(rows, s, |r| r.step) else {
                continue;
            };
            if let Some(e) = ellipse(r) {
                draw_track(&mut c, &e, bx, col.stroke_width(1), false, 0.0)?;
            }
            if let Some(p) = finite_pt(r.x_true, r.y_true).filter(|p| inside(*p, bx)) {
                c.draw_series(std::iter::once(Circle::new(p, 5, col.filled())))?;
            }
            if let Some(p) = finite_pt(r.x_est, r.y_est).filter(|p| inside(*p, bx)) {
                c.draw_series(std::iter::once(Cross::new(p, 5, col.stroke_width(2))))?;
            }
        }
    }
    // UAVs as squares at their position (current, or final for the overview).
    for (i, rows) in &tracks.agents {
        let col = colour(&DRONE_COLOURS, *i);
        let r = match step {
            Some(s) => at(rows, s, |r| r.step),
            None => rows.last().copied(),
        };
        if let Some(p) = r
            .and_then(|r| finite_pt(r.x, r.y))
            .filter(|p| inside(*p, bx))
        {
            c.draw_series(std::iter::once(
                EmptyElement::at(p) + Rectangle::new([(-5, -5), (5, 5)], col.filled()),
            ))?;
        }
    }
    if tracks.agents.is_empty() && tracks.targets.is_empty() {
        note_no_data(&mut c, &x, &y)?;
    }
    Ok(())
}

fn time_of(step: usize, dt: f64) -> f64 {
    step as f64 * dt
}

/// Writes `mission.svg`, `altitude.svg` and `covariance.svg` into `dir`
/// (see the module docs for what each shows; above [`CROWD_CASTAWAYS`]
/// castaways `mission.svg` and `covariance.svg` are the density view of
/// [`crowd`]).
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn write_mission_plots(
    dir: &Path,
    scenario: &Scenario,
    log: &MissionLog,
) -> Result<(), OutputError> {
    let tracks = Tracks::new(log);
    let sensor = Sensor::new(&scenario.camera, &scenario.detection);
    if is_crowd(tracks.targets.len()) {
        write_altitude_svg(&dir.join("altitude.svg"), scenario, &tracks)?;
        return crowd::write_crowd_plots(dir, scenario, &tracks, &sensor);
    }
    write_mission_svg(&dir.join("mission.svg"), scenario, &tracks, &sensor)?;
    write_altitude_svg(&dir.join("altitude.svg"), scenario, &tracks)?;
    write_covariance_svg(&dir.join("covariance.svg"), scenario, &tracks)
}

/// Seconds per step if `dt` is usable, else 1 (the axis then counts steps).
fn usable_dt(scenario: &Scenario) -> (f64, &'static str) {
    let dt = scenario.time.dt;
    if dt.is_finite() && dt > 0.0 {
        (dt, "time [s]")
    } else {
        (1.0, "step")
    }
}

fn scenario_title(scenario: &Scenario, tracks: &Tracks<'_>) -> String {
    let name = if scenario.name.is_empty() {
        "mission"
    } else {
        scenario.name.as_str()
    };
    format!(
        "{name}: {} UAVs, {} castaways, {} steps",
        tracks.agents.len(),
        tracks.targets.len(),
        tracks.last_step
    )
}

fn write_mission_svg(
    path: &Path,
    scenario: &Scenario,
    tracks: &Tracks<'_>,
    sensor: &Sensor,
) -> Result<(), OutputError> {
    let (dt, _) = usable_dt(scenario);
    let steps = snapshot_steps(tracks.last_step);
    let n_panels = 1 + steps.len();
    let cols = n_panels.min(3);
    let rows = n_panels.div_ceil(cols);
    let entries = mission_entries(tracks);
    let width = PANEL_W * cols as u32;
    let col_w = 185;
    let legend_cols = ((width as i32 - 20) / col_w).max(1) as usize;
    let legend_rows = entries.len().div_ceil(legend_cols) as u32;
    let legend_h = 16 + 22 * legend_rows;
    let title_h = 40;
    let height = title_h + PANEL_H * rows as u32 + legend_h;
    let (title, size) = fit_title(&scenario_title(scenario, tracks), 22, width);
    render(path, (width, height), |root| {
        root.draw(&Text::new(
            title.clone(),
            (width as i32 / 2, 10),
            text_style(size, HPos::Center, VPos::Top),
        ))?;
        let (_, rest) = root.split_vertically(title_h);
        let (grid, legend) = rest.split_vertically(PANEL_H * rows as u32);
        let panels = grid.split_evenly((rows, cols));
        let mut it = panels.iter();
        if let Some(a) = it.next() {
            mission_panel(
                a,
                tracks,
                sensor,
                None,
                &format!(
                    "full mission, steps 0–{} (0–{} s)",
                    tracks.last_step,
                    fmt_sig(time_of(tracks.last_step, dt), 4)
                ),
            )?;
        }
        for (a, &s) in it.zip(&steps) {
            mission_panel(
                a,
                tracks,
                sensor,
                Some(s),
                &format!("step {s} (t = {} s)", fmt_sig(time_of(s, dt), 4)),
            )?;
        }
        draw_legend(&legend, &entries, (14, 18), col_w, legend_cols)?;
        Ok(())
    })
}

/// The legend of the mission view: castaways, UAVs and the marks.
fn mission_entries(tracks: &Tracks<'_>) -> Vec<(String, Vec<Mark>)> {
    let mut entries: Vec<(String, Vec<Mark>)> = Vec::new();
    for (j, _) in &tracks.targets {
        entries.push((
            format!("castaway {j}"),
            vec![Mark::Dot(colour(&TARGET_COLOURS, *j))],
        ));
    }
    for (i, _) in &tracks.agents {
        entries.push((
            format!("UAV {i}"),
            vec![Mark::Square(colour(&DRONE_COLOURS, *i))],
        ));
    }
    let grey = RGBColor(60, 60, 60);
    entries.extend([
        ("true track".to_string(), vec![Mark::Line(grey, 2)]),
        ("estimated track".to_string(), vec![Mark::Dashed(grey)]),
        ("estimate now".to_string(), vec![Mark::Cross(grey)]),
        ("2σ position ellipse".to_string(), vec![Mark::Ring(grey)]),
        ("camera footprint".to_string(), vec![Mark::Frame(grey)]),
        (
            "recent UAV track".to_string(),
            vec![Mark::Line(RGBColor(160, 160, 160), 1)],
        ),
    ]);
    entries
}

fn write_altitude_svg(
    path: &Path,
    scenario: &Scenario,
    tracks: &Tracks<'_>,
) -> Result<(), OutputError> {
    let (dt, x_label) = usable_dt(scenario);
    let floor = Some(scenario.uav.min_altitude).filter(|v| usable(*v, false));
    let lines: Vec<(usize, Vec<Pt>)> = tracks
        .agents
        .iter()
        .map(|(i, rows)| {
            let pts = rows
                .iter()
                .filter_map(|r| finite_pt(time_of(r.step, dt), r.z))
                .collect();
            (*i, pts)
        })
        .collect();
    let x = Axis::linear(
        Some((0.0, time_of(tracks.last_step, dt))).filter(|(_, b)| b.is_finite()),
        0.0,
    );
    let yb = merge(
        bounds(lines.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)), false),
        floor.map(|f| (f, f)),
    );
    let y = Axis::linear(yb, 0.08);
    let mut entries: Vec<(String, Vec<Mark>)> = lines
        .iter()
        .map(|(i, _)| {
            (
                format!("UAV {i}"),
                vec![Mark::Line(colour(&DRONE_COLOURS, *i), 2)],
            )
        })
        .collect();
    if let Some(f) = floor {
        entries.push((
            format!("altitude floor {} m", fmt_sig(f, 4)),
            vec![Mark::Dashed(BLACK)],
        ));
    }
    let title = format!("UAV altitude ({})", scenario_title(scenario, tracks));
    render(path, (960, 540), |root| {
        let plot = with_side_legend(root, &entries)?;
        let mut c = chart(&plot, &title, &x, &y, x_label, "altitude z [m]", 20)?;
        if let Some(f) = floor {
            c.draw_series(std::iter::once(DashedPathElement::new(
                vec![(x.lo, f), (x.hi, f)],
                8,
                5,
                BLACK.stroke_width(2),
            )))?;
        }
        for (i, pts) in &lines {
            let col = colour(&DRONE_COLOURS, *i);
            if pts.len() == 1 {
                c.draw_series(std::iter::once(Circle::new(pts[0], 3, col.filled())))?;
            }
            c.draw_series(std::iter::once(PathElement::new(
                thin_series(pts),
                col.stroke_width(2),
            )))?;
        }
        if lines.iter().all(|(_, p)| p.is_empty()) {
            note_no_data(&mut c, &x, &y)?;
        }
        Ok(())
    })
}

fn write_covariance_svg(
    path: &Path,
    scenario: &Scenario,
    tracks: &Tracks<'_>,
) -> Result<(), OutputError> {
    let (dt, x_label) = usable_dt(scenario);
    let floor = {
        let sensor = Sensor::new(&scenario.camera, &scenario.detection);
        let r2 = sensor.sigma(scenario.uav.min_altitude).powi(2);
        let ok = r2.is_finite()
            && r2 > 0.0
            && scenario.time.dt.is_finite()
            && scenario.time.dt > 0.0
            && scenario.estimator.accel_std.is_finite();
        ok.then(|| scenario.motion().0.kalman.riccati_floor(r2))
            .filter(|f| usable(*f, true))
    };
    let x = Axis::linear(
        Some((0.0, time_of(tracks.last_step, dt))).filter(|(_, b)| b.is_finite()),
        0.0,
    );
    let yb = merge(
        bounds(
            tracks
                .targets
                .iter()
                .flat_map(|(_, rows)| rows.iter().map(|r| r.trace_p)),
            true,
        ),
        floor.map(|f| (f, f)),
    );
    let y = Axis::log(yb, 0.04);
    let lines: Vec<(usize, Vec<Pt>)> = tracks
        .targets
        .iter()
        .map(|(j, rows)| {
            let pts = rows
                .iter()
                .filter_map(|r| Some((time_of(r.step, dt), y.map(r.trace_p)?)))
                .collect();
            (*j, pts)
        })
        .collect();
    let mut entries: Vec<(String, Vec<Mark>)> = lines
        .iter()
        .map(|(j, _)| {
            (
                format!("castaway {j}"),
                vec![Mark::Line(colour(&TARGET_COLOURS, *j), 2)],
            )
        })
        .collect();
    if let Some(f) = floor {
        entries.push((
            format!("Riccati floor {}", fmt_sig(f, 3)),
            vec![Mark::Dashed(RGBColor(120, 120, 120))],
        ));
    }
    let title = format!(
        "Covariance trace per castaway ({})",
        scenario_title(scenario, tracks)
    );
    render(path, (960, 540), |root| {
        let plot = with_side_legend(root, &entries)?;
        let mut c = chart(
            &plot,
            &title,
            &x,
            &y,
            x_label,
            "tr(P) (m² + m²/s², log scale)",
            20,
        )?;
        if let Some(f) = floor.and_then(|f| y.map(f)) {
            c.draw_series(std::iter::once(DashedPathElement::new(
                vec![(x.lo, f), (x.hi, f)],
                8,
                5,
                RGBColor(120, 120, 120).stroke_width(2),
            )))?;
        }
        for (j, pts) in &lines {
            let col = colour(&TARGET_COLOURS, *j);
            if pts.len() == 1 {
                c.draw_series(std::iter::once(Circle::new(pts[0], 3, col.filled())))?;
            }
            c.draw_series(std::iter::once(PathElement::new(
                thin_series(pts),
                col.stroke_width(2),
            )))?;
        }
        if lines.iter().all(|(_, p)| p.is_empty()) {
            note_no_data(&mut c, &x, &y)?;
        }
        Ok(())
    })
}

/// The flown paths of several solvers on one mission, one full-mission panel
/// each (same scenario and seed, so the castaways' true tracks are the same),
/// side by side with one legend. `runs` pairs a panel caption with the log.
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn write_paths_side_by_side(
    path: &Path,
    scenario: &Scenario,
    runs: &[(String, &MissionLog)],
) -> Result<(), OutputError> {
    let sensor = Sensor::new(&scenario.camera, &scenario.detection);
    let tracks: Vec<Tracks<'_>> = runs.iter().map(|(_, log)| Tracks::new(log)).collect();
    let Some(first) = tracks.first() else {
        return Ok(());
    };
    let cols = tracks.len().max(1);
    let entries = mission_entries(first);
    // A panel identical to an earlier one (the same flown paths) says so.
    let flown: Vec<Vec<[u64; 3]>> = runs
        .iter()
        .map(|(_, log)| {
            log.agents
                .iter()
                .map(|r| [r.x.to_bits(), r.y.to_bits(), r.z.to_bits()])
                .collect()
        })
        .collect();
    let same = identical_to(&flown);
    let width = PANEL_W * cols as u32;
    let col_w = 185;
    let legend_cols = ((width as i32 - 20) / col_w).max(1) as usize;
    let legend_h = 16 + 22 * entries.len().div_ceil(legend_cols) as u32;
    let title_h = 40;
    let height = title_h + PANEL_H + legend_h;
    let title = format!(
        "Flown paths by solver ({})",
        scenario_title(scenario, first)
    );
    let (title, size) = fit_title(&title, 22, width);
    render(path, (width, height), |root| {
        root.draw(&Text::new(
            title.clone(),
            (width as i32 / 2, 10),
            text_style(size, HPos::Center, VPos::Top),
        ))?;
        let (_, rest) = root.split_vertically(title_h);
        let (grid, legend) = rest.split_vertically(PANEL_H);
        let panels = grid.split_evenly((1, cols));
        for (k, ((area, t), (caption, _))) in panels.iter().zip(&tracks).zip(runs).enumerate() {
            let caption = match same[k] {
                Some(j) => format!(
                    "{} (identical to {})",
                    svg_text(caption),
                    svg_text(&runs[j].0)
                ),
                None => caption.clone(),
            };
            mission_panel(area, t, &sensor, None, &caption)?;
        }
        draw_legend(&legend, &entries, (14, 18), col_w, legend_cols)?;
        Ok(())
    })
}

/// The fused covariance over time of one mission flown by several solvers:
/// per solver, the mean over castaways of the fused `tr(P)` at each step (log
/// scale), with the Riccati floor of MODEL.md §9 when it is defined.
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn write_covariance_by_solver_svg(
    path: &Path,
    scenario: &Scenario,
    runs: &[(String, &MissionLog)],
) -> Result<(), OutputError> {
    draw_covariance_by_solver(path, &covariance_by_solver(scenario, runs))
}

/// The data of `covariance_time.svg`: per solver, the mean fused tr(P) over
/// the castaways at each step `(t, mean)`.
#[derive(Debug, Clone, PartialEq)]
pub struct CovarianceBySolver {
    pub title: String,
    pub x_label: &'static str,
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

/// The y label of `covariance_time.svg`.
pub const COVARIANCE_BY_SOLVER_Y: &str = "mean tr(P) (m² + m²/s², log scale)";

/// [`CovarianceBySolver`] of the runs.
pub fn covariance_by_solver(
    scenario: &Scenario,
    runs: &[(String, &MissionLog)],
) -> CovarianceBySolver {
    let (dt, x_label) = usable_dt(scenario);
    let mean_trace = |log: &MissionLog| -> Vec<(f64, f64)> {
        let mut by_step: BTreeMap<usize, (f64, usize)> = BTreeMap::new();
        for r in &log.targets {
            let e = by_step.entry(r.step).or_insert((0.0, 0));
            e.0 += r.trace_p;
            e.1 += 1;
        }
        by_step
            .into_iter()
            .map(|(s, (sum, n))| (time_of(s, dt), sum / n as f64))
            .collect()
    };
    let series: Vec<(String, Vec<(f64, f64)>)> = runs
        .iter()
        .map(|(name, log)| (name.clone(), mean_trace(log)))
        .collect();
    let title = match runs.first() {
        Some((_, log)) => format!(
            "Mean tr(P) per solver ({})",
            scenario_title(scenario, &Tracks::new(log))
        ),
        None => "Mean tr(P) per solver".to_string(),
    };
    CovarianceBySolver {
        title,
        x_label,
        series,
    }
}

/// Draws `covariance_time.svg` from its data ([`covariance_by_solver`]).
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn draw_covariance_by_solver(
    path: &Path,
    data: &CovarianceBySolver,
) -> Result<(), OutputError> {
    let (title, x_label, series) = (&data.title, data.x_label, &data.series);
    let x = Axis::linear(
        bounds(
            series.iter().flat_map(|(_, p)| p.iter().map(|q| q.0)),
            false,
        ),
        0.0,
    );
    let y = Axis::log(
        bounds(series.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)), true),
        0.04,
    );
    let bits: Vec<Vec<(u64, u64)>> = series
        .iter()
        .map(|(_, p)| p.iter().map(|q| (q.0.to_bits(), q.1.to_bits())).collect())
        .collect();
    let same = identical_to(&bits);
    let names: Vec<String> = series.iter().map(|(n, _)| n.clone()).collect();
    let entries: Vec<(String, Vec<Mark>)> = series
        .iter()
        .enumerate()
        .map(|(k, (name, p))| {
            let c = colour(&SERIES_COLOURS, k);
            let mark = if same[k].is_some() {
                Mark::Dashed(c)
            } else {
                Mark::Line(c, 2)
            };
            (
                legend_label(name, &names, same[k], p.is_empty()),
                vec![mark],
            )
        })
        .collect();
    render(path, (960, 540), |root| {
        let plot = with_side_legend(root, &entries)?;
        let mut c = chart(&plot, title, &x, &y, x_label, COVARIANCE_BY_SOLVER_Y, 20)?;
        let mut any = false;
        for (k, (_, pts)) in series.iter().enumerate() {
            let col = colour(&SERIES_COLOURS, k);
            let mapped: Vec<Pt> = pts
                .iter()
                .filter_map(|&(t, v)| Some((t, y.map(v)?)))
                .collect();
            any |= !mapped.is_empty();
            if same[k].is_some() {
                c.draw_series(std::iter::once(DashedPathElement::new(
                    thin_series(&mapped),
                    7,
                    5,
                    col.stroke_width(2),
                )))?;
            } else {
                c.draw_series(std::iter::once(PathElement::new(
                    thin_series(&mapped),
                    col.stroke_width(2),
                )))?;
            }
        }
        if !any {
            note_no_data(&mut c, &x, &y)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// Dense and sparse keys, steps out of order and repeated: the groups
        /// a map and a stable sort give.
        #[test]
        fn grouping_equals_a_map_and_a_stable_sort(
            rows in proptest::collection::vec((0usize..6, 0usize..5, proptest::bool::ANY), 0..60),
        ) {
            let rows: Vec<(usize, usize, usize)> = rows
                .iter()
                .enumerate()
                .map(|(i, &(k, s, far))| (if far { k * 1_000_000 } else { k }, s, i))
                .collect();
            let mut map: BTreeMap<usize, Vec<&(usize, usize, usize)>> = BTreeMap::new();
            for r in &rows {
                map.entry(r.0).or_default().push(r);
            }
            let mut expected: Vec<_> = map.into_iter().collect();
            for (_, g) in &mut expected {
                g.sort_by_key(|r| r.1);
            }
            proptest::prop_assert_eq!(group_by_key(&rows, |r| r.0, |r| r.1), expected);
        }
    }

    #[test]
    fn widen_never_returns_an_empty_interval() {
        for (lo, hi) in [
            (0.0, 0.0),
            (5.0, 5.0),
            (1e-12, 1e-12),
            (f64::NAN, 1.0),
            (3.0, 1.0),
            (-BIG, BIG),
        ] {
            let (a, b) = widen(lo, hi);
            assert!(
                a < b && a.is_finite() && b.is_finite(),
                "{lo} {hi} -> {a} {b}"
            );
        }
    }

    #[test]
    fn nice_ticks_are_round_and_inside() {
        let (t, step) = nice_ticks(0.3, 9.7, 5);
        assert_eq!(step, 2.0);
        assert_eq!(t, vec![2.0, 4.0, 6.0, 8.0]);
    }

    #[test]
    fn log_axis_ticks_at_decades() {
        let a = Axis::log(Some((1e-3, 1e2)), 0.0);
        assert_eq!(a.ticks, vec![-3.0, -2.0, -1.0, 0.0, 1.0, 2.0]);
        assert_eq!(a.label(-3.0), "0.001");
        assert_eq!(a.label(2.0), "100");
        // A narrow range still gets at least two ticks.
        let b = Axis::log_exact(0.0, 1.1f64.log10());
        assert!(b.ticks.len() >= 2, "{:?}", b.ticks);
    }

    #[test]
    fn thinning_bounds_the_points_and_keeps_extremes_and_endpoints() {
        // Short series are kept whole.
        let short: Vec<Pt> = (0..THIN_POINTS)
            .map(|k| (k as f64, (k % 7) as f64))
            .collect();
        assert_eq!(thin_series(&short), short);
        // A long noisy series with one spike and one dip.
        let n = 20_000;
        let mut long: Vec<Pt> = (0..n)
            .map(|k| {
                (
                    k as f64 * 0.5,
                    ((k * 7919) % 101) as f64 + (k as f64 / 1000.0).sin(),
                )
            })
            .collect();
        long[12_345].1 = 1e6;
        long[777].1 = -1e6;
        let thin = thin_series(&long);
        assert!(
            thin.len() <= THIN_POINTS && thin.len() > THIN_BUCKETS,
            "{}",
            thin.len()
        );
        assert_eq!(thin.first(), long.first());
        assert_eq!(thin.last(), long.last());
        assert!(thin.contains(&long[12_345]) && thin.contains(&long[777]));
        // A subsequence of the input, in order; and per column the same range.
        let mut it = long.iter();
        assert!(thin.iter().all(|p| it.any(|q| q == p)));
        let col = |t: f64| ((t / long[n - 1].0) * THIN_BUCKETS as f64) as usize;
        for c in [0, 17, THIN_BUCKETS / 2, THIN_BUCKETS - 1] {
            let range = |v: &[Pt]| {
                v.iter()
                    .filter(|p| col(p.0).min(THIN_BUCKETS - 1) == c)
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                        (a.min(p.1), b.max(p.1))
                    })
            };
            assert_eq!(range(&thin), range(&long), "column {c}");
        }
        assert_eq!(thin_series(&long), thin, "deterministic");
    }

    #[test]
    fn clip_cuts_at_the_border() {
        let pieces = clip_polyline(&[(-1.0, 0.5), (2.0, 0.5)], (0.0, 1.0, 0.0, 1.0));
        assert_eq!(pieces, vec![vec![(0.0, 0.5), (1.0, 0.5)]]);
        let gone = clip_polyline(&[(2.0, 2.0), (3.0, 3.0)], (0.0, 1.0, 0.0, 1.0));
        assert!(gone.is_empty());
    }

    #[test]
    fn ellipse_axes_follow_the_covariance() {
        let r = TargetRow {
            step: 0,
            target: 0,
            x_true: 0.0,
            y_true: 0.0,
            z_true: 0.0,
            x_est: 1.0,
            y_est: 2.0,
            vx_est: 0.0,
            vy_est: 0.0,
            p_xx: 4.0,
            p_xy: 0.0,
            p_yy: 1.0,
            trace_p: 5.0,
            detections: 0,
        };
        let e = ellipse(&r).unwrap();
        // 2σ semi-axes: 4 along x, 2 along y.
        assert!((e[0].0 - 5.0).abs() < 1e-12 && (e[0].1 - 2.0).abs() < 1e-12);
        assert!((e[18].0 - 1.0).abs() < 1e-9 && (e[18].1 - 4.0).abs() < 1e-9);
    }

    #[test]
    fn quantiles_interpolate() {
        let s = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&s, 0.5), 2.5);
        assert_eq!(quantile(&s, 0.0), 1.0);
        assert_eq!(quantile(&s, 1.0), 4.0);
    }
}
