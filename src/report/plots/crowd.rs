//! The density view of a crowd's mission plots (issue 28): above
//! [`CROWD_CASTAWAYS`] castaways, one line, dot and legend entry per
//! castaway neither reads (eight colours repeat, the tracks cover the sea)
//! nor stays cheap (the SVG grows with C × T), so `mission.svg` and
//! `covariance.svg` aggregate instead, and say so in their titles:
//!
//! - `mission.svg`: the same panels (full mission, snapshots at 0, T/4, T/2,
//!   3T/4, T), with the castaways' true positions counted on a grid of
//!   square cells, [`HEAT_CELLS`] across the full-mission panel and
//!   [`SNAPSHOT_HEAT_CELLS`] across a snapshot (a 2-D histogram drawn as
//!   a heat map, square-root colour scale from one castaway (lightest) to
//!   the panel's largest count (darkest); the full-mission panel counts
//!   castaway-steps), under the
//!   UAV tracks, camera footprints (paper eq. 4) and positions as in the
//!   per-castaway view;
//! - `covariance.svg`: per step the quantiles of `tr(P)` over the castaways
//!   (MODEL.md §9, the summand of paper eq. 7): the median as a line, the
//!   25–75 % and 5–95 % of castaways as bands and the largest as a thin
//!   line, on the log axis with the Riccati floor, each series thinned as
//!   the per-castaway lines are ([`super::thin_series`]).
//!
//! `altitude.svg` draws one line per UAV in both views. The figure's size is
//! O(steps + cells) rather than O(C × steps); the work to build it is one
//! pass over the rows plus, per step, the selection of the ranks of `tr(P)`
//! that the quantiles read.

use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::{
    at, colour, draw_legend, draw_track, equal_aspect, finite_pt, fit_title, fmt_sig, footprint,
    grow, inside, merge, note_no_data, panel_box, panel_plot_px, quantile, render,
    render_to_string, scenario_title, snapshot_steps, text_style, thin_series, time_of, upto,
    usable, usable_dt, Area, Axis, DrawResult, Mark, Pt, Tracks, DRONE_COLOURS, FONT, GRID_BOLD,
    GRID_LIGHT, PANEL_CAPTION, PANEL_H, PANEL_MARGIN, PANEL_W, PANEL_XLAB, PANEL_YLAB,
};
use crate::estimate::kalman::KalmanModel;
use crate::files::{write_atomic, OutputError};
use crate::model::camera::Sensor;
use crate::scenario::Scenario;
use std::path::Path;

/// Missions with more castaways than this get the density view; up to it,
/// one line and legend entry per castaway (the view of every scenario of the
/// library, whose largest has 10).
pub const CROWD_CASTAWAYS: usize = 50;

/// Cells of the heat map across the full-mission panel's width (about 8 px
/// each): it counts castaway-steps, C × T of them.
pub const HEAT_CELLS: usize = 64;

/// Cells across a snapshot panel (about 16 px each). A snapshot counts only
/// the C castaways of one step: on 64 cells the 1,000 castaways of a 120 m
/// square hold 1–5 a cell, a speckle of single castaways rather than a
/// density; on 32 most occupied cells hold several and the crowd's thinning
/// and gaps show. (It also halves the snapshots' SVG elements.)
pub const SNAPSHOT_HEAT_CELLS: usize = 32;

/// The heat map's lightest (one castaway) and darkest (the panel's most) colours.
const HEAT_LIGHT: RGBColor = RGBColor(198, 219, 239);
const HEAT_DARK: RGBColor = RGBColor(8, 48, 107);
/// The colour of the tr(P) quantile bands and line.
const BAND: RGBColor = RGBColor(31, 119, 180);

/// Whether a mission of `castaways` gets the density view.
pub fn is_crowd(castaways: usize) -> bool {
    castaways > CROWD_CASTAWAYS
}

/// The note every density-view figure carries in its title.
fn view_note(castaways: usize) -> String {
    format!(
        "density view: {castaways} castaways > {CROWD_CASTAWAYS}, aggregated, not drawn one by one"
    )
}

/// `mission.svg` and `covariance.svg` in the density view.
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub(super) fn write_crowd_plots(
    dir: &Path,
    scenario: &Scenario,
    tracks: &Tracks<'_>,
    sensor: &Sensor,
) -> Result<(), OutputError> {
    write_density_svg(&dir.join("mission.svg"), scenario, tracks, sensor)?;
    write_quantile_svg(&dir.join("covariance.svg"), scenario, tracks)
}

/// A 2-D histogram over a panel's box: square cells, row-major counts.
struct Heat {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    counts: Vec<u32>,
}

impl Heat {
    /// A grid of `across` cells over the box's width, as many rows of the
    /// same square cells as its height needs (at most 4 × `across`).
    fn new(b: (f64, f64, f64, f64), across: usize) -> Heat {
        let cell = (b.1 - b.0) / across as f64;
        let ny = ((b.3 - b.2) / cell).ceil();
        let ny = if ny.is_finite() && ny >= 1.0 {
            (ny as usize).min(4 * across)
        } else {
            1
        };
        Heat {
            x0: b.0,
            y0: b.2,
            cell,
            nx: across,
            ny,
            counts: vec![0; across * ny],
        }
    }

    /// Counts the point if it lies in the box (a non-finite one never does).
    fn add(&mut self, x: f64, y: f64) {
        let (fx, fy) = ((x - self.x0) / self.cell, (y - self.y0) / self.cell);
        if fx >= 0.0 && fy >= 0.0 && fx < self.nx as f64 && fy < self.ny as f64 {
            self.counts[fy as usize * self.nx + fx as usize] += 1;
        }
    }

    fn max(&self) -> u32 {
        self.counts.iter().copied().max().unwrap_or(0)
    }

    /// The non-empty cells, clipped to the box `b`: each one's corners in
    /// the chart's coordinates and its colour.
    fn cells(&self, b: (f64, f64, f64, f64)) -> impl Iterator<Item = ([Pt; 2], RGBColor)> + '_ {
        let top = self.max();
        let cells = self.counts.iter().enumerate().filter(|(_, &n)| n > 0);
        cells.map(move |(k, &n)| {
            let (i, j) = ((k % self.nx) as f64, (k / self.nx) as f64);
            let x0 = self.x0 + i * self.cell;
            let y0 = self.y0 + j * self.cell;
            let corners = [
                (x0, y0),
                ((x0 + self.cell).min(b.1), (y0 + self.cell).min(b.3)),
            ];
            (corners, cell_colour(n, top))
        })
    }

    /// Draws the non-empty cells, clipped to the box `b`, as layer `layer`
    /// of `layers` ([`HeatLayers`]).
    fn draw(
        &self,
        c: &mut super::Chart<'_, '_>,
        b: (f64, f64, f64, f64),
        layers: &mut HeatLayers,
    ) -> DrawResult {
        let mut text = String::new();
        for (corners, colour) in self.cells(b) {
            let [p, q] = corners.map(|pt| c.backend_coord(&pt));
            push_filled_rect(&mut text, p, q, colour);
        }
        let marker = layers.marker(text);
        c.draw_series(std::iter::once(Rectangle::new(
            [(b.0, b.2), (b.0, b.2)],
            marker.filled(),
        )))?;
        Ok(())
    }
}

/// The heat maps of a figure, written without plotters' per-element cost
/// (the SVG backend formats and allocates every attribute of every
/// rectangle: 5,700 instructions a cell, 33 M for the six panels of a
/// 1,000-castaway mission). Each panel draws one marker, a rectangle of no
/// size in a colour no other element uses, where its cells belong in the
/// drawing order; the cells' text — the very bytes plotters writes for
/// their rectangles (a test compares them) — replaces the marker once the
/// figure is rendered.
#[derive(Default)]
struct HeatLayers {
    texts: Vec<String>,
}

/// Marker colours are `#0102NN` for layer NN: darker than any heat colour
/// (whose red is at least `HEAT_DARK`'s 8) and none of the drone colours.
const MARKER_RED: u8 = 1;
const MARKER_GREEN: u8 = 2;

impl HeatLayers {
    /// Keeps `text` as the next layer; its marker's colour.
    fn marker(&mut self, text: String) -> RGBColor {
        let layer = self.texts.len().min(255) as u8;
        self.texts.push(text);
        RGBColor(MARKER_RED, MARKER_GREEN, layer)
    }

    /// `svg` with each layer's marker element replaced by its cells. An
    /// error unless each marker appears exactly once.
    fn splice(self, svg: &str) -> Result<String, String> {
        let mut out =
            String::with_capacity(svg.len() + self.texts.iter().map(String::len).sum::<usize>());
        let mut rest = svg;
        for (layer, text) in self.texts.iter().enumerate() {
            let tail = format!(
                "fill=\"#{MARKER_RED:02X}{MARKER_GREEN:02X}{:02X}\" stroke=\"none\"/>\n",
                layer.min(255)
            );
            let (before, after) = rest
                .split_once(&tail)
                .ok_or_else(|| format!("heat map layer {layer}: its marker is missing"))?;
            let start = before
                .rfind("<rect ")
                .ok_or_else(|| format!("heat map layer {layer}: its marker is not a rectangle"))?;
            out.push_str(&before[..start]);
            out.push_str(text);
            rest = after;
        }
        out.push_str(rest);
        Ok(out)
    }
}

/// `<rect …/>` of a filled rectangle with corners `p` and `q` (pixels), as
/// plotters' SVG backend writes it.
fn push_filled_rect(out: &mut String, p: (i32, i32), q: (i32, i32), colour: RGBColor) {
    let (x0, y0) = (p.0.min(q.0), p.1.min(q.1));
    let (x1, y1) = (p.0.max(q.0), p.1.max(q.1));
    let mut int = itoa::Buffer::new();
    out.push_str("<rect x=\"");
    out.push_str(int.format(x0));
    out.push_str("\" y=\"");
    out.push_str(int.format(y0));
    out.push_str("\" width=\"");
    out.push_str(int.format(x1 - x0));
    out.push_str("\" height=\"");
    out.push_str(int.format(y1 - y0));
    out.push_str("\" opacity=\"1\" fill=\"#");
    for channel in [colour.0, colour.1, colour.2] {
        const HEX: &[u8; 16] = b"0123456789ABCDEF";
        out.push(char::from(HEX[usize::from(channel >> 4)]));
        out.push(char::from(HEX[usize::from(channel & 15)]));
    }
    out.push_str("\" stroke=\"none\"/>\n");
}

/// The colour of a cell holding `n ≥ 1` of a panel whose most is `top`:
/// one castaway the lightest colour, `top` the darkest.
fn cell_colour(n: u32, top: u32) -> RGBColor {
    let span = f64::from(top.max(2) - 1);
    heat_colour(f64::from(n.saturating_sub(1)) / span)
}

/// The heat map's colour at `f` of the way from one castaway (0) to the
/// panel's largest count (1), on a square-root scale.
fn heat_colour(f: f64) -> RGBColor {
    let t = f.clamp(0.0, 1.0).sqrt();
    let mix = |a: u8, b: u8| (f64::from(a) + t * (f64::from(b) - f64::from(a))).round() as u8;
    RGBColor(
        mix(HEAT_LIGHT.0, HEAT_DARK.0),
        mix(HEAT_LIGHT.1, HEAT_DARK.1),
        mix(HEAT_LIGHT.2, HEAT_DARK.2),
    )
}

fn write_density_svg(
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
    let entries = density_entries(tracks);
    let width = PANEL_W * cols as u32;
    let col_w = 185;
    let legend_cols = ((width as i32 - 20) / col_w).max(1) as usize;
    let legend_rows = entries.len().div_ceil(legend_cols) as u32;
    let legend_h = 16 + 22 * legend_rows;
    let title_h = 62;
    let height = title_h + PANEL_H * rows as u32 + legend_h;
    let (title, size) = fit_title(&scenario_title(scenario, tracks), 22, width);
    let (note, note_size) = fit_title(&view_note(tracks.targets.len()), 15, width);
    let mut layers = HeatLayers::default();
    let svg = render_to_string(path, (width, height), |root| {
        root.draw(&Text::new(
            title.clone(),
            (width as i32 / 2, 10),
            text_style(size, HPos::Center, VPos::Top),
        ))?;
        root.draw(&Text::new(
            note.clone(),
            (width as i32 / 2, 38),
            text_style(note_size, HPos::Center, VPos::Top),
        ))?;
        let (_, rest) = root.split_vertically(title_h);
        let (grid, legend) = rest.split_vertically(PANEL_H * rows as u32);
        let panels = grid.split_evenly((rows, cols));
        let mut it = panels.iter();
        if let Some(a) = it.next() {
            let span = format!(
                "full mission, 0–{} s",
                fmt_sig(time_of(tracks.last_step, dt), 4)
            );
            density_panel(a, tracks, sensor, None, &span, &mut layers)?;
        }
        for (a, &s) in it.zip(&steps) {
            let at_step = format!("step {s} (t = {} s)", fmt_sig(time_of(s, dt), 4));
            density_panel(a, tracks, sensor, Some(s), &at_step, &mut layers)?;
        }
        draw_legend(&legend, &entries, (14, 18), col_w, legend_cols)?;
        Ok(())
    })?;
    let svg = layers
        .splice(&svg)
        .map_err(|e| OutputError::format(path, e))?;
    write_atomic(path, svg.as_bytes())
}

/// The data box of a panel: every true position (and UAV, and footprint at
/// a snapshot) it shows.
fn density_box(
    tracks: &Tracks<'_>,
    sensor: &Sensor,
    step: Option<usize>,
) -> Option<(f64, f64, f64, f64)> {
    let mut b = None;
    for (_, rows) in &tracks.targets {
        match step {
            None => rows.iter().for_each(|r| grow(&mut b, r.x_true, r.y_true)),
            Some(s) => {
                if let Some(r) = at(rows, s, |r| r.step) {
                    grow(&mut b, r.x_true, r.y_true);
                }
            }
        }
    }
    for (_, rows) in &tracks.agents {
        match step {
            None => rows.iter().for_each(|r| grow(&mut b, r.x, r.y)),
            Some(s) => {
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
    b
}

/// One panel of the density view: the full mission (`step = None`) or a
/// snapshot.
fn density_panel(
    area: &Area<'_>,
    tracks: &Tracks<'_>,
    sensor: &Sensor,
    step: Option<usize>,
    caption: &str,
    layers: &mut HeatLayers,
) -> DrawResult {
    let (w, h) = area.dim_in_pixel();
    let (pw, ph) = panel_plot_px(w, h);
    let bx = equal_aspect(panel_box(density_box(tracks, sensor, step), 10.0), pw, ph);
    let x = Axis::linear_exact(bx.0, bx.1, 5);
    let y = Axis::linear_exact(bx.2, bx.3, 5);
    let bx = (x.lo, x.hi, y.lo, y.hi);
    let across = if step.is_none() {
        HEAT_CELLS
    } else {
        SNAPSHOT_HEAT_CELLS
    };
    let mut heat = Heat::new(bx, across);
    for (_, rows) in &tracks.targets {
        match step {
            None => rows.iter().for_each(|r| heat.add(r.x_true, r.y_true)),
            Some(s) => {
                if let Some(r) = at(rows, s, |r| r.step) {
                    heat.add(r.x_true, r.y_true);
                }
            }
        }
    }
    let what = if step.is_none() {
        "castaway-steps"
    } else {
        "castaways"
    };
    let title = format!(
        "{caption}: most {} {what} per {} m cell",
        heat.max(),
        fmt_sig(heat.cell, 2)
    );
    let (title, size) = fit_title(&title, PANEL_CAPTION, w);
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
    heat.draw(&mut c, bx, layers)?;
    draw_uavs(&mut c, tracks, sensor, step, bx)?;
    if tracks.agents.is_empty() && tracks.targets.is_empty() {
        note_no_data(&mut c, &x, &y)?;
    }
    Ok(())
}

/// Footprints (at a snapshot), UAV tracks (complete in the overview, the
/// recent trail in a snapshot) and UAV positions, as the per-castaway view
/// draws them.
fn draw_uavs(
    c: &mut super::Chart<'_, '_>,
    tracks: &Tracks<'_>,
    sensor: &Sensor,
    step: Option<usize>,
    bx: (f64, f64, f64, f64),
) -> DrawResult {
    let px = 0.5 * (bx.1 - bx.0) / f64::from(PANEL_W);
    let upto_step = step.unwrap_or(tracks.last_step);
    let trail = (tracks.last_step / 10).clamp(5, 60);
    for (i, rows) in &tracks.agents {
        let col = colour(&DRONE_COLOURS, *i);
        if let Some(f) = step
            .and_then(|s| at(rows, s, |r| r.step))
            .and_then(|r| footprint(sensor, r))
        {
            let f = (f.0.max(bx.0), f.1.min(bx.1), f.2.max(bx.2), f.3.min(bx.3));
            if f.0 < f.1 && f.2 < f.3 {
                let corners = [(f.0, f.2), (f.1, f.3)];
                c.draw_series(std::iter::once(Rectangle::new(
                    corners,
                    col.mix(0.10).filled(),
                )))?;
                c.draw_series(std::iter::once(Rectangle::new(
                    corners,
                    col.stroke_width(1),
                )))?;
            }
        }
        let rows = upto(rows, upto_step, |r| r.step);
        let first = step.map_or(0, |s| rows.partition_point(|r| r.step + trail < s));
        let pts: Vec<Pt> = rows[first..]
            .iter()
            .filter_map(|r| finite_pt(r.x, r.y))
            .collect();
        draw_track(c, &pts, bx, col.mix(0.8).stroke_width(2), false, px)?;
        let now = match step {
            Some(s) => at(rows, s, |r| r.step),
            None => rows.last().copied(),
        };
        if let Some(p) = now
            .and_then(|r| finite_pt(r.x, r.y))
            .filter(|p| inside(*p, bx))
        {
            c.draw_series(std::iter::once(
                EmptyElement::at(p) + Rectangle::new([(-5, -5), (5, 5)], col.filled()),
            ))?;
        }
    }
    Ok(())
}

/// The legend of the density view: UAVs, the colour scale and the marks.
fn density_entries(tracks: &Tracks<'_>) -> Vec<(String, Vec<Mark>)> {
    let mut entries: Vec<(String, Vec<Mark>)> = tracks
        .agents
        .iter()
        .map(|(i, _)| {
            (
                format!("UAV {i}"),
                vec![Mark::Square(colour(&DRONE_COLOURS, *i))],
            )
        })
        .collect();
    let grey = RGBColor(60, 60, 60);
    entries.extend([
        (
            "1 castaway per cell".to_string(),
            vec![Mark::Square(heat_colour(0.0))],
        ),
        (
            "most in the panel (√)".to_string(),
            vec![Mark::Square(heat_colour(1.0))],
        ),
        ("UAV track".to_string(), vec![Mark::Line(grey, 2)]),
        ("camera footprint".to_string(), vec![Mark::Frame(grey)]),
    ]);
    entries
}

/// Per step with a usable `tr(P)`: the step and the sorted positive values.
fn traces_by_step(tracks: &Tracks<'_>) -> Vec<(usize, Vec<f64>)> {
    let mut by_step: Vec<Vec<f64>> = vec![Vec::new(); tracks.last_step + 1];
    for (_, rows) in &tracks.targets {
        for r in rows {
            if usable(r.trace_p, true) {
                by_step[r.step].push(r.trace_p);
            }
        }
    }
    by_step
        .into_iter()
        .enumerate()
        .filter(|(_, v)| !v.is_empty())
        .map(|(s, mut v)| {
            let ranks = ranks_read(v.len());
            place_ranks(&mut v, &ranks);
            (s, v)
        })
        .collect()
}

/// The quantiles the figure draws (with the least and the largest).
const DRAWN_QUANTILES: [f64; 7] = [0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0];

/// The ranks [`quantile`] reads for [`DRAWN_QUANTILES`] of `n` values,
/// increasing, without repeats.
fn ranks_read(n: usize) -> Vec<usize> {
    let last = n.saturating_sub(1);
    let mut ranks: Vec<usize> = DRAWN_QUANTILES
        .iter()
        .flat_map(|&q| {
            let i = (last as f64 * q).floor() as usize;
            [i.min(last), (i + 1).min(last)]
        })
        .collect();
    ranks.sort_unstable();
    ranks.dedup();
    ranks
}

/// Puts the value of each rank of `ranks` (increasing) where a sort by
/// `total_cmp` would put it — the same bits, so [`quantile`] reads what it
/// reads of the sorted values — by selections that split the ranks in
/// halves (O(n log k) for k ranks instead of a sort's O(n log n)), on
/// integer keys that order as `total_cmp` orders the values.
fn place_ranks(v: &mut [f64], ranks: &[usize]) {
    let mut keys: Vec<i64> = v.iter().map(|&x| total_order_key(x.to_bits())).collect();
    place_key_ranks(&mut keys, ranks);
    for (x, &k) in v.iter_mut().zip(&keys) {
        *x = f64::from_bits(total_order_key(k as u64) as u64);
    }
}

/// The integer whose order is `f64::total_cmp`'s (its own inverse): the
/// bits, with all but the sign flipped for negative values.
fn total_order_key(bits: u64) -> i64 {
    let k = bits as i64;
    k ^ ((((k >> 63) as u64) >> 1) as i64)
}

/// [`place_ranks`] on the keys.
fn place_key_ranks(v: &mut [i64], ranks: &[usize]) {
    let Some(&rank) = ranks.get(ranks.len() / 2) else {
        return;
    };
    if rank >= v.len() {
        return;
    }
    let (below, _, above) = v.select_nth_unstable(rank);
    let (left, right) = ranks.split_at(ranks.len() / 2);
    place_key_ranks(below, left);
    let shifted: Vec<usize> = right[1..].iter().map(|r| r - rank - 1).collect();
    place_key_ranks(above, &shifted);
}

/// The quantiles drawn: (lower, upper) of the two bands, the median, and
/// the largest.
const BANDS: [(f64, f64, f64); 2] = [(0.05, 0.95, 0.15), (0.25, 0.75, 0.35)];

fn write_quantile_svg(
    path: &Path,
    scenario: &Scenario,
    tracks: &Tracks<'_>,
) -> Result<(), OutputError> {
    let (dt, x_label) = usable_dt(scenario);
    let floor = riccati_floor(scenario);
    let steps = traces_by_step(tracks);
    let x = Axis::linear(
        Some((0.0, time_of(tracks.last_step, dt))).filter(|(_, b)| b.is_finite()),
        0.0,
    );
    let yb = merge(
        steps
            .iter()
            .map(|(_, v)| (v[0], v[v.len() - 1]))
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1))),
        floor.map(|f| (f, f)),
    );
    let y = Axis::log(yb, 0.04);
    // A quantile series on the axis: (t, log10 of the q-quantile).
    let series = |q: f64| -> Vec<Pt> {
        steps
            .iter()
            .filter_map(|(s, v)| Some((time_of(*s, dt), y.map(quantile(v, q))?)))
            .collect()
    };
    let mut entries = vec![
        (
            "median over castaways".to_string(),
            vec![Mark::Line(BAND, 2)],
        ),
        (
            "25–75 % of castaways".to_string(),
            vec![Mark::Band(BAND), Mark::Band(BAND), Mark::Band(BAND)],
        ),
        ("5–95 % of castaways".to_string(), vec![Mark::Band(BAND)]),
        (
            "largest".to_string(),
            vec![Mark::Line(RGBColor(214, 39, 40), 1)],
        ),
    ];
    if let Some(f) = floor {
        entries.push((
            format!("Riccati floor {}", fmt_sig(f, 3)),
            vec![Mark::Dashed(RGBColor(120, 120, 120))],
        ));
    }
    let title = format!(
        "tr(P) quantiles over castaways per step, density view ({} > {CROWD_CASTAWAYS} castaways)",
        tracks.targets.len()
    );
    render(path, (960, 540), |root| {
        let plot = super::with_side_legend(root, &entries)?;
        let mut c = super::chart(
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
        for (lo, hi, alpha) in BANDS {
            let mut poly = thin_series(&series(hi));
            poly.extend(thin_series(&series(lo)).into_iter().rev());
            if poly.len() >= 3 {
                c.draw_series(std::iter::once(Polygon::new(
                    poly,
                    BAND.mix(alpha).filled(),
                )))?;
            }
        }
        let lines = [
            (thin_series(&series(0.5)), BAND.stroke_width(2)),
            (
                thin_series(&series(1.0)),
                RGBColor(214, 39, 40).stroke_width(1),
            ),
        ];
        for (pts, style) in lines {
            if pts.len() == 1 {
                c.draw_series(std::iter::once(Circle::new(pts[0], 3, style.filled())))?;
            }
            c.draw_series(std::iter::once(PathElement::new(pts, style)))?;
        }
        if steps.is_empty() {
            note_no_data(&mut c, &x, &y)?;
        }
        Ok(())
    })
}

/// The Riccati floor of `tr(P)` at the lowest altitude (MODEL.md §9), if
/// the scenario gives a usable one (as the per-castaway view).
fn riccati_floor(scenario: &Scenario) -> Option<f64> {
    let sensor = Sensor::new(&scenario.camera, &scenario.detection);
    let r2 = sensor.sigma(scenario.uav.min_altitude).powi(2);
    let ok = r2.is_finite()
        && r2 > 0.0
        && scenario.time.dt.is_finite()
        && scenario.time.dt > 0.0
        && scenario.estimator.accel_std.is_finite();
    ok.then(|| KalmanModel::from_config(scenario.time.dt, &scenario.estimator).riccati_floor(r2))
        .filter(|f| usable(*f, true))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two panels of heat maps over boxes that cut cells at their edges,
    /// with points outside them: once through plotters' rectangles, once
    /// spliced in as text (with a line drawn over each, so that the order
    /// of the elements shows).
    fn heat_figure(spliced: bool) -> String {
        let boxes = [(-13.7, 41.2, -5.0, 30.3), (0.0, 9.0, 0.0, 3.1)];
        let mut layers = HeatLayers::default();
        let svg = render_to_string(Path::new("test.svg"), (640, 300), |root| {
            for (area, b) in root.split_evenly((1, 2)).iter().zip(boxes) {
                let mut heat = Heat::new(b, 17);
                for k in 0..500 {
                    let t = f64::from(k);
                    let x = b.0 - 1.0 + (t * 7.31) % (b.1 - b.0 + 3.0);
                    let y = b.2 - 1.0 + (t * t * 0.37) % (b.3 - b.2 + 2.0);
                    heat.add(x, y);
                }
                let (x, y) = (
                    Axis::linear_exact(b.0, b.1, 5),
                    Axis::linear_exact(b.2, b.3, 5),
                );
                let mut c = ChartBuilder::on(area)
                    .margin(7)
                    .x_label_area_size(20)
                    .y_label_area_size(30)
                    .build_cartesian_2d(x.spec(), y.spec())?;
                if spliced {
                    heat.draw(&mut c, b, &mut layers)?;
                } else {
                    c.draw_series(
                        heat.cells(b)
                            .map(|(corners, colour)| Rectangle::new(corners, colour.filled())),
                    )?;
                }
                c.draw_series(std::iter::once(PathElement::new(
                    vec![(b.0, b.2), (b.1, b.3)],
                    BLACK,
                )))?;
            }
            Ok(())
        })
        .unwrap();
        if spliced {
            layers.splice(&svg).unwrap()
        } else {
            svg
        }
    }

    proptest::proptest! {
        /// Ties, zeros of both signs and every length: each rank read holds
        /// the sorted value's bits.
        #[test]
        fn placed_ranks_hold_the_sorted_values(
            v in proptest::collection::vec(
                proptest::prop_oneof![
                    -3.0..3.0f64,
                    proptest::strategy::Just(0.0),
                    proptest::strategy::Just(-0.0),
                    proptest::strategy::Just(1.0),
                    // Every bit pattern: NaNs of both signs, infinities, subnormals.
                    proptest::strategy::Strategy::prop_map(proptest::prelude::any::<u64>(), f64::from_bits),
                ],
                1..300,
            ),
        ) {
            let mut sorted = v.clone();
            sorted.sort_by(f64::total_cmp);
            let mut placed = v;
            let ranks = ranks_read(placed.len());
            place_ranks(&mut placed, &ranks);
            for &r in &ranks {
                proptest::prop_assert_eq!(placed[r].to_bits(), sorted[r].to_bits(), "rank {}", r);
            }
            for q in DRAWN_QUANTILES {
                proptest::prop_assert_eq!(quantile(&placed, q).to_bits(), quantile(&sorted, q).to_bits());
            }
        }
    }

    #[test]
    fn spliced_heat_cells_are_the_bytes_plotters_writes() {
        let plotters = heat_figure(false);
        assert!(plotters.matches("<rect").count() > 100);
        assert_eq!(heat_figure(true), plotters);
    }

    #[test]
    fn a_missing_marker_is_an_error() {
        let mut layers = HeatLayers::default();
        let colour = layers.marker("<rect/>".into());
        assert_eq!(colour, RGBColor(1, 2, 0));
        assert!(layers.splice("<svg><rect x=\"1\"/></svg>").is_err());
    }

    #[test]
    fn one_castaway_is_the_lightest_cell_and_the_most_the_darkest() {
        for top in [1, 2, 5, 235] {
            assert_eq!(cell_colour(1, top), HEAT_LIGHT, "top {top}");
            assert_eq!(
                cell_colour(top.max(1), top),
                if top > 1 { HEAT_DARK } else { HEAT_LIGHT }
            );
        }
        assert_eq!(cell_colour(3, 5), heat_colour(0.5));
    }

    #[test]
    fn the_heat_map_counts_points_inside_its_box_only() {
        let mut h = Heat::new((0.0, 64.0, 0.0, 10.0), HEAT_CELLS);
        assert_eq!((h.nx, h.ny, h.cell), (HEAT_CELLS, 10, 1.0));
        for (x, y) in [
            (0.0, 0.0),
            (0.5, 0.9),
            (63.9, 9.9),
            (64.0, 5.0),
            (-0.1, 1.0),
            (f64::NAN, 1.0),
        ] {
            h.add(x, y);
        }
        assert_eq!(h.counts[0], 2);
        assert_eq!(h.counts[9 * HEAT_CELLS + 63], 1);
        assert_eq!(h.counts.iter().sum::<u32>(), 3);
        assert_eq!(h.max(), 2);
    }
}
