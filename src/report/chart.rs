//! Interactive plots of a report page (issue 23): the data of a figure as a
//! value, drawn in the browser by `chart.js` over the same numbers the SVG
//! of [`super::plots`] draws.
//!
//! Each constructor takes the arguments of the SVG function it mirrors
//! (plus, where the caller has them, a label per point: the seed, the
//! instance), so the page and the file show the same points. On the page a
//! point under the pointer shows its series, label and values; a click on a
//! legend entry hides or shows that series; an axis drawn on a log scale can
//! be switched to linear and back. The SVG stays the figure of `report.md`
//! and the fallback of the page (it is shown when the script does not run).
//!
//! Kinds ([`Mark`]):
//! - `line`: points joined in order, with a band from `lo` to `hi`
//!   ([`super::plots::line_band_svg`]);
//! - `step`: a step function through the points (ECDFs,
//!   [`super::plots::ecdf_svg`]; performance profiles,
//!   [`super::plots::performance_profile_svg`]);
//! - `box`: per group and series, a box from the lower to the upper quartile
//!   (type-7 quantiles, as the SVG), the median, whiskers from the minimum to
//!   the 95th percentile, a ring at the maximum, and every point
//!   ([`super::plots::grouped_distribution_svg`],
//!   [`super::plots::distribution_svg`]).
//!
//! The JSON sits in a `<script type="application/json">` element with `<`,
//! `>`, `&`, U+2028 and U+2029 escaped ([`script_json`]); the script reads it
//! with `JSON.parse` and sets every string with `textContent`. Non-finite
//! numbers are dropped here (the SVG skips them too).

use serde::Serialize;

use super::plots::{quantile, BandSeries};

/// Most points of one series written to the page; a longer series keeps
/// evenly spaced ones (by rank) and says so in the chart's note.
pub const MAX_POINTS_PER_SERIES: usize = 5_000;

/// A value with the text that names it on the page (a seed, an instance).
pub type Labelled = (f64, String);

/// One group of a box chart: its name, and per series the labelled values.
pub type LabelledGroup = (String, Vec<Vec<Labelled>>);

/// How the points of a chart are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mark {
    Line,
    Step,
    Box,
}

/// One axis: its label and whether it starts on a log scale (`toggle`:
/// whether the page offers the other scale).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChartAxis {
    pub label: String,
    pub log: bool,
    pub toggle: bool,
}

/// An axis label without the "log scale" note of the SVG's (the page adds
/// the scale it draws).
fn scale_free(label: &str) -> String {
    label
        .replace(", log scale)", ")")
        .replace(" (log scale)", "")
        .replace(", log scale", "")
}

impl ChartAxis {
    fn linear(label: &str) -> ChartAxis {
        ChartAxis {
            label: scale_free(label),
            log: false,
            toggle: false,
        }
    }
    /// A log axis (when `log`) that can be switched to linear, else linear.
    fn switchable(label: &str, log: bool) -> ChartAxis {
        ChartAxis {
            label: scale_free(label),
            log,
            toggle: log,
        }
    }
}

/// One series: parallel arrays (`lo`, `hi` and `label` empty when unused).
/// In a `box` chart `x` is each point's group.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct ChartSeries {
    pub name: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub lo: Vec<Option<f64>>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub hi: Vec<Option<f64>>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub label: Vec<String>,
    /// The boxes of a `box` chart, one per group with data.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub boxes: Vec<BoxStats>,
}

/// One box of a `box` chart: group `g`, `n` values, and the statistics the
/// SVG draws (type-7 quantiles of every usable value, thinned or not).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoxStats {
    pub g: usize,
    pub n: usize,
    pub min: f64,
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub p95: f64,
    pub max: f64,
}

impl BoxStats {
    fn of(g: usize, sorted: &[f64]) -> Option<BoxStats> {
        Some(BoxStats {
            g,
            n: sorted.len(),
            min: *sorted.first()?,
            q1: quantile(sorted, 0.25),
            median: quantile(sorted, 0.5),
            q3: quantile(sorted, 0.75),
            p95: quantile(sorted, 0.95),
            max: *sorted.last()?,
        })
    }
}

/// The data of one interactive figure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Chart {
    pub title: String,
    pub mark: Mark,
    pub x: ChartAxis,
    pub y: ChartAxis,
    /// Category names of a `box` chart (its x is the group index).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub groups: Vec<String>,
    pub series: Vec<ChartSeries>,
    /// A vertical reference line (e.g. the safety distance).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vline: Option<f64>,
    /// What the page should say about the data (thinning).
    #[serde(skip_serializing_if = "String::is_empty")]
    pub note: String,
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl Chart {
    /// The chart of [`super::plots::line_band_svg`]: one line per series
    /// with its band; `labels[s][i]`, when given, names point `i` of series
    /// `s` (e.g. the missions it averages).
    pub fn bands(
        title: &str,
        x_label: &str,
        y_label: &str,
        series: &[BandSeries],
        log_y: bool,
        labels: Option<&[Vec<String>]>,
    ) -> Chart {
        let series = series
            .iter()
            .enumerate()
            .map(|(s, b)| {
                let mut out = ChartSeries {
                    name: b.name.clone(),
                    ..ChartSeries::default()
                };
                for (i, &(x, mean, lo, hi)) in b.points.iter().enumerate() {
                    if !(x.is_finite() && mean.is_finite()) {
                        continue;
                    }
                    out.x.push(x);
                    out.y.push(mean);
                    out.lo.push(finite(lo));
                    out.hi.push(finite(hi));
                    if let Some(l) = labels.and_then(|l| l.get(s)).and_then(|l| l.get(i)) {
                        out.label.push(l.clone());
                    }
                }
                if out.label.len() != out.x.len() {
                    out.label.clear();
                }
                out
            })
            .collect();
        Chart {
            title: title.to_string(),
            mark: Mark::Line,
            x: ChartAxis::linear(x_label),
            y: ChartAxis::switchable(y_label, log_y),
            groups: Vec::new(),
            series,
            vline: None,
            note: String::new(),
        }
    }

    /// Lines without bands (`covariance_time.svg`,
    /// [`super::plots::covariance_by_solver`]): `(x, y)` per series.
    pub fn lines(
        title: &str,
        x_label: &str,
        y_label: &str,
        series: &[(String, Vec<(f64, f64)>)],
        log_y: bool,
    ) -> Chart {
        let series = series
            .iter()
            .map(|(name, pts)| {
                let pts: Vec<&(f64, f64)> = pts
                    .iter()
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .collect();
                ChartSeries {
                    name: name.clone(),
                    x: pts.iter().map(|p| p.0).collect(),
                    y: pts.iter().map(|p| p.1).collect(),
                    ..ChartSeries::default()
                }
            })
            .collect();
        Chart {
            title: title.to_string(),
            mark: Mark::Line,
            x: ChartAxis::linear(x_label),
            y: ChartAxis::switchable(y_label, log_y),
            groups: Vec::new(),
            series,
            vline: None,
            note: String::new(),
        }
    }

    /// The chart of [`super::plots::ecdf_svg`]: for each series the step
    /// function of its empirical CDF (non-finite values skipped).
    pub fn ecdf(
        title: &str,
        x_label: &str,
        series: &[(String, Vec<f64>)],
        vline: Option<f64>,
    ) -> Chart {
        let mut note = String::new();
        let series = series
            .iter()
            .map(|(name, values)| {
                let sorted = sorted_finite(values);
                let n = sorted.len() as f64;
                let kept = thin_ranks(sorted.len(), MAX_POINTS_PER_SERIES);
                if kept.len() < sorted.len() {
                    note = format!(
                        "Each line is drawn through at most {MAX_POINTS_PER_SERIES} of its points, evenly spaced by rank."
                    );
                }
                // From 0 at the smallest value, a step up at each kept one.
                let mut x: Vec<f64> = sorted.first().copied().into_iter().collect();
                let mut y: Vec<f64> = x.iter().map(|_| 0.0).collect();
                x.extend(kept.iter().map(|&i| sorted[i]));
                y.extend(kept.iter().map(|&i| (i + 1) as f64 / n));
                ChartSeries {
                    name: name.clone(),
                    x,
                    y,
                    ..ChartSeries::default()
                }
            })
            .collect();
        Chart {
            title: title.to_string(),
            mark: Mark::Step,
            x: ChartAxis::linear(x_label),
            y: ChartAxis::linear("share of values ≤ x"),
            groups: Vec::new(),
            series,
            vline: vline.and_then(finite),
            note,
        }
    }

    /// The chart of [`super::plots::performance_profile_svg`]: ρ_s(τ), the
    /// share of a series' problems with ratio r ≤ τ, from τ = 1 (failures,
    /// non-finite ratios, count in the denominator only; non-positive ratios
    /// are skipped, ratios below 1 count from τ = 1, as in the SVG).
    pub fn profile(title: &str, series: &[(String, Vec<f64>)]) -> Chart {
        let series = series
            .iter()
            .map(|(name, ratios)| {
                let counted = ratios.iter().filter(|v| **v > 0.0).count();
                let sorted: Vec<f64> = sorted_finite(ratios)
                    .into_iter()
                    .filter(|r| *r > 0.0)
                    .collect();
                let n = counted.max(1) as f64;
                let below = sorted.iter().take_while(|r| **r <= 1.0).count();
                let mut out = ChartSeries {
                    name: name.clone(),
                    ..ChartSeries::default()
                };
                if counted == 0 {
                    return out;
                }
                out.x.push(1.0);
                out.y.push(below as f64 / n);
                out.label
                    .push(format!("{below} of {counted} problems within τ = 1"));
                for (i, &r) in sorted.iter().enumerate().skip(below) {
                    out.x.push(r);
                    out.y.push((i + 1) as f64 / n);
                    out.label
                        .push(format!("{} of {counted} problems within τ", i + 1));
                }
                let failed = counted - sorted.len();
                if failed > 0 {
                    // As the SVG's legend says it.
                    out.name.push_str(&format!(" ({failed}/{counted} failed)"));
                    if let Some(l) = out.label.last_mut() {
                        l.push_str(&format!("; {failed} failed"));
                    }
                }
                out
            })
            .collect();
        Chart {
            title: title.to_string(),
            mark: Mark::Step,
            x: ChartAxis::switchable("τ (ratio to the best solver)", true),
            y: ChartAxis::linear("share of problems with r ≤ τ"),
            groups: Vec::new(),
            series,
            vline: None,
            note: String::new(),
        }
    }

    /// The chart of [`super::plots::grouped_distribution_svg`]: one box per
    /// group and series, every point labelled (`groups[g].1[s]` are the
    /// `(value, label)` of series `s` in group `g`).
    pub fn boxes(
        title: &str,
        y_label: &str,
        groups: &[LabelledGroup],
        series: &[String],
        log_y: bool,
    ) -> Chart {
        let mut out: Vec<ChartSeries> = series
            .iter()
            .map(|name| ChartSeries {
                name: name.clone(),
                ..ChartSeries::default()
            })
            .collect();
        let mut note = String::new();
        for (g, (_, per_series)) in groups.iter().enumerate() {
            for (s, points) in per_series.iter().enumerate().take(out.len()) {
                let usable: Vec<&Labelled> = points
                    .iter()
                    .filter(|(v, _)| v.is_finite() && (!log_y || *v > 0.0))
                    .collect();
                let kept = thin_ranks(usable.len(), MAX_POINTS_PER_SERIES);
                if kept.len() < usable.len() {
                    note = format!(
                        "At most {MAX_POINTS_PER_SERIES} points per box are drawn (evenly spaced in the rows' order); the boxes use them all."
                    );
                }
                let o = &mut out[s];
                for &i in &kept {
                    o.x.push(g as f64);
                    o.y.push(usable[i].0);
                    o.label.push(usable[i].1.clone());
                }
                let sorted = sorted_finite(&usable.iter().map(|p| p.0).collect::<Vec<_>>());
                if let Some(b) = BoxStats::of(g, &sorted) {
                    o.boxes.push(b);
                }
            }
        }
        Chart {
            title: title.to_string(),
            mark: Mark::Box,
            x: ChartAxis::linear(""),
            y: ChartAxis::switchable(y_label, log_y),
            groups: groups.iter().map(|(g, _)| g.clone()).collect(),
            series: out,
            vline: None,
            note,
        }
    }

    /// The chart of [`super::plots::distribution_svg`]: one box per series,
    /// each its own group.
    pub fn distribution(
        title: &str,
        y_label: &str,
        series: &[(String, Vec<Labelled>)],
        log_y: bool,
    ) -> Chart {
        let names: Vec<String> = series.iter().map(|(n, _)| n.clone()).collect();
        let groups: Vec<LabelledGroup> = series
            .iter()
            .enumerate()
            .map(|(k, (name, points))| {
                let mut per = vec![Vec::new(); series.len()];
                per[k] = points.clone();
                (name.clone(), per)
            })
            .collect();
        let mut c = Chart::boxes(title, y_label, &groups, &names, log_y);
        c.x.label = "box: quartiles, bar: median, whiskers: min to p95, ring: max".into();
        c
    }

    /// The chart as JSON that can sit inside a `<script>` element.
    pub fn json(&self) -> String {
        script_json(&serde_json::to_string(self).unwrap_or_else(|_| "null".into()))
    }
}

fn sorted_finite(v: &[f64]) -> Vec<f64> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    s
}

/// Indices `0..n` thinned to at most `max` evenly spaced ones, always
/// keeping the first and the last.
fn thin_ranks(n: usize, max: usize) -> Vec<usize> {
    if n <= max || max < 2 {
        return (0..n).collect();
    }
    let mut out: Vec<usize> = (0..max)
        .map(|k| (k as f64 * (n - 1) as f64 / (max - 1) as f64).round() as usize)
        .collect();
    out.dedup();
    out
}

/// A JSON text with `<`, `>`, `&`, U+2028 and U+2029 as `\u` escapes (they
/// can only occur inside its strings), so it cannot end the `<script>`
/// element that holds it.
pub fn script_json(json: &str) -> String {
    let mut out = String::with_capacity(json.len() + 16);
    for ch in json.chars() {
        match ch {
            '<' => out.push_str("\\u003c"),
            '>' => out.push_str("\\u003e"),
            '&' => out.push_str("\\u0026"),
            '\u{2028}' => out.push_str("\\u2028"),
            '\u{2029}' => out.push_str("\\u2029"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_profile_steps_as_the_svg_counts() {
        // Two problems at r = 1, one at 2, one failed (∞), one skipped (0).
        let c = Chart::profile(
            "p",
            &[("s".into(), vec![1.0, 1.0, 2.0, f64::INFINITY, 0.0])],
        );
        let s = &c.series[0];
        assert_eq!(s.name, "s (1/4 failed)");
        assert_eq!(s.x, vec![1.0, 2.0]);
        assert_eq!(s.y, vec![0.5, 0.75]);
        assert!(s.label[1].ends_with("; 1 failed"), "{:?}", s.label);
        assert!(c.x.log && c.x.toggle);
    }

    #[test]
    fn boxes_hold_the_type_7_quartiles_of_every_value() {
        let pts: Vec<Labelled> = (1..=5).map(|i| (i as f64, format!("seed {i}"))).collect();
        let c = Chart::boxes(
            "b",
            "y (log scale)",
            &[("g".into(), vec![pts])],
            &["s".into()],
            true,
        );
        let b = &c.series[0].boxes[0];
        assert_eq!(
            (b.min, b.q1, b.median, b.q3, b.max),
            (1.0, 2.0, 3.0, 4.0, 5.0)
        );
        assert!((b.p95 - 4.8).abs() < 1e-12);
        assert_eq!(c.series[0].label[4], "seed 5");
        assert_eq!(c.y.label, "y", "the page adds the scale it draws");
    }

    #[test]
    fn an_ecdf_starts_at_zero_and_long_series_are_thinned() {
        let c = Chart::ecdf(
            "e",
            "x",
            &[("s".into(), vec![3.0, 1.0, f64::NAN, 2.0])],
            Some(2.5),
        );
        assert_eq!(c.series[0].x, vec![1.0, 1.0, 2.0, 3.0]);
        assert_eq!(c.series[0].y[0], 0.0);
        assert_eq!(c.series[0].y[3], 1.0);
        let many: Vec<f64> = (0..20_000).map(f64::from).collect();
        let c = Chart::ecdf("e", "x", &[("s".into(), many)], None);
        assert!(c.series[0].x.len() <= MAX_POINTS_PER_SERIES + 1);
        assert_eq!(*c.series[0].x.last().unwrap(), 19_999.0);
        assert!(!c.note.is_empty());
    }

    #[test]
    fn hostile_names_cannot_end_the_script_element() {
        let c = Chart::lines(
            "</script><script>alert(1)</script>",
            "x",
            "y",
            &[("a&b\u{2028}<!--".into(), vec![(0.0, 1.0), (f64::NAN, 2.0)])],
            false,
        );
        let j = c.json();
        assert!(
            !j.contains('<') && !j.contains('>') && !j.contains('&'),
            "{j}"
        );
        assert!(!j.contains('\u{2028}'));
        let back: serde_json::Value = serde_json::from_str(&j).unwrap();
        assert_eq!(back["title"], "</script><script>alert(1)</script>");
        assert_eq!(
            back["series"][0]["x"].as_array().unwrap().len(),
            1,
            "non-finite dropped"
        );
    }
}
