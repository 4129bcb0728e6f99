//! Mission replay (issue 23): a self-contained HTML fragment of a recorded
//! mission that plays it back top-down in the browser, made from the
//! scenario and its [`MissionLog`] when the run folder is written.
//!
//! What a frame shows, from the log's rows (README, "Output of `castaway
//! run`"): the castaways' true positions (`targets.csv` x_true, y_true) and
//! fused estimates (x_est, y_est) with the 2-σ ellipse of the position block
//! of the fused covariance (p_xx, p_xy, p_yy; the ellipse of
//! [`super::plots`]' `mission.svg`), each drone's camera footprint (paper
//! eq. 3, MODEL.md §4: half-extents `z·tan(θ/2)`, `z·tan(φ/2)` from
//! [`Sensor::half_extent`]) filled in the colour of its altitude, the
//! applied horizon plans (`plans.csv`, kind `applied`), the detections of the
//! step (`measurements.csv`), and the castaways the harness counts as lost
//! ([`is_lost`]: fused tr(P_xy) > 100 m² or position error > 10 m). Under
//! the map a time series of Σ tr(P) (the 4×4 trace summed over every
//! castaway), the drones' altitudes and the count of lost castaways, with a
//! cursor at the frame.
//!
//! The data goes in as JSON in a `<script type="application/json">`
//! element with every `<` written `\u003c`, so nothing in it can close the
//! element; the page's script reads it with `JSON.parse` and sets the one
//! string of the scenario it shows (the name) with `textContent`. Numbers
//! are rounded to what the picture needs (positions 0.01 m, covariances and
//! traces 3–4 significant digits). Large missions are thinned by design:
//! at most [`MAX_SHOWN_TARGETS`] castaways are drawn (every k-th by index;
//! the series count them all), and the castaway data, plans and detections
//! are kept every `stride`-th step so that drawn castaways and drones times
//! frames stay within [`SAMPLE_BUDGET`]; the page says so when it thins.
//! `#frame=N` opens the replay at step N (paused); `#bench` draws every frame
//! twice and writes the second pass's draw times into `#replay-bench`.

use std::fmt::Write as _;

use crate::metrics::{is_lost, is_lost_with};
use crate::model::camera::Sensor;
use crate::scenario::Scenario;
use crate::sim::log::{MissionLog, TargetRow};

/// Most castaways the replay draws; more are thinned to every k-th by index.
pub const MAX_SHOWN_TARGETS: usize = 100;

/// Most (castaway + drone) × frame samples of the replay's frame data; a
/// longer mission keeps every `stride`-th step.
pub const SAMPLE_BUDGET: usize = 70_000;

/// The replay data of a mission, before it becomes JSON.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    pub name: String,
    pub dt: f64,
    /// The last step (frames run from step 0 to it).
    pub last: usize,
    /// Steps per frame.
    pub stride: usize,
    pub altitude: (f64, f64),
    /// tan(θ/2), tan(φ/2).
    pub fov: (f64, f64),
    pub total_targets: usize,
    pub horizon: usize,
    /// Drones: positions at every step 0..=last (None where not flying).
    pub agents: Vec<AgentTrack>,
    /// Shown castaways, sampled at the frames.
    pub targets: Vec<TargetTrack>,
    /// Per frame: detections of shown castaways since the previous frame.
    pub detections: Vec<Vec<Detection>>,
    /// Per frame: the applied plans of the solves at the frame's step.
    pub plans: Vec<Vec<PlanPath>>,
    /// Σ tr(P) over every castaway at each step 0..=last.
    pub trace_sum: Vec<f64>,
    /// Castaways lost ([`is_lost`]) at each step 0..=last.
    pub lost_count: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct AgentTrack {
    pub id: usize,
    pub xyz: Vec<Option<[f64; 3]>>,
}

/// One castaway at the frames: true and estimated position, position
/// covariance block, and whether it is lost.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetTrack {
    pub id: usize,
    pub frames: Vec<Option<TargetFrame>>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetFrame {
    pub truth: [f64; 2],
    pub est: [f64; 2],
    /// p_xx, p_xy, p_yy.
    pub p: [f64; 3],
    pub lost: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    pub step: usize,
    pub agent: usize,
    pub target: usize,
    pub y: [f64; 2],
}

#[derive(Debug, Clone, PartialEq)]
pub struct PlanPath {
    pub agent: usize,
    /// Planned positions (x, y) one to K steps ahead.
    pub points: Vec<[f64; 2]>,
}

impl Replay {
    /// The frames' steps: 0, stride, 2·stride, … and the last step.
    pub fn frame_steps(&self) -> Vec<usize> {
        frame_steps(self.last, self.stride)
    }
}

fn frame_steps(last: usize, stride: usize) -> Vec<usize> {
    let mut s: Vec<usize> = (0..=last).step_by(stride.max(1)).collect();
    if s.last() != Some(&last) {
        s.push(last);
    }
    s
}

/// Indices of the castaways drawn out of `total`: all up to
/// [`MAX_SHOWN_TARGETS`], else evenly spaced by index.
pub fn shown_targets(total: usize) -> Vec<usize> {
    if total <= MAX_SHOWN_TARGETS {
        return (0..total).collect();
    }
    (0..MAX_SHOWN_TARGETS)
        .map(|i| i * total / MAX_SHOWN_TARGETS)
        .collect()
}

/// Steps per frame so that (`shown` + `agents`) × frames ≤ [`SAMPLE_BUDGET`].
pub fn stride_for(shown: usize, agents: usize, last: usize) -> usize {
    let samples = (shown + agents).max(1) * (last + 1);
    samples.div_ceil(SAMPLE_BUDGET).max(1)
}

impl Replay {
    /// The replay of a recorded mission.
    pub fn new(scenario: &Scenario, log: &MissionLog) -> Replay {
        let sensor = Sensor::new(&scenario.camera, &scenario.detection);
        let last = log
            .agents
            .iter()
            .map(|r| r.step)
            .chain(log.targets.iter().map(|r| r.step))
            .max()
            .unwrap_or(0);
        let n_agents = log.agents.iter().map(|r| r.agent + 1).max().unwrap_or(0);
        let total_targets = log.targets.iter().map(|r| r.target + 1).max().unwrap_or(0);
        let shown = shown_targets(total_targets);
        let stride = stride_for(shown.len(), n_agents, last);
        let steps = frame_steps(last, stride);
        let (trace_sum, lost_count) = series(log, last);
        Replay {
            name: scenario.name.clone(),
            dt: scenario.time.dt,
            last,
            stride,
            altitude: (scenario.uav.min_altitude, scenario.uav.max_altitude),
            fov: (sensor.tan_half_x, sensor.tan_half_y),
            total_targets,
            horizon: scenario.horizon(),
            agents: agent_tracks(log, n_agents, last),
            targets: target_tracks(log, &shown, &steps),
            detections: detections(log, &shown, &steps),
            plans: plans(log, &steps),
            trace_sum,
            lost_count,
        }
    }
}

fn agent_tracks(log: &MissionLog, n: usize, last: usize) -> Vec<AgentTrack> {
    let mut tracks: Vec<AgentTrack> = (0..n)
        .map(|id| AgentTrack {
            id,
            xyz: vec![None; last + 1],
        })
        .collect();
    for r in &log.agents {
        tracks[r.agent].xyz[r.step] = Some([r.x, r.y, r.z]);
    }
    tracks
}

/// Frame index of each step: the frame at or after it (a detection between
/// two frames shows at the later one).
fn frame_of_step(steps: &[usize], last: usize) -> Vec<usize> {
    let mut of = vec![0; last + 1];
    let mut f = 0;
    for (s, slot) in of.iter_mut().enumerate() {
        while steps[f] < s {
            f += 1;
        }
        *slot = f;
    }
    of
}

fn target_tracks(log: &MissionLog, shown: &[usize], steps: &[usize]) -> Vec<TargetTrack> {
    let last = steps.last().copied().unwrap_or(0);
    let frame = frame_of_step(steps, last);
    let mut slot = vec![usize::MAX; shown.last().map_or(0, |&j| j + 1)];
    for (k, &j) in shown.iter().enumerate() {
        slot[j] = k;
    }
    let mut tracks: Vec<TargetTrack> = shown
        .iter()
        .map(|&id| TargetTrack {
            id,
            frames: vec![None; steps.len()],
        })
        .collect();
    for r in &log.targets {
        let k = slot.get(r.target).copied().unwrap_or(usize::MAX);
        let f = frame[r.step];
        if k == usize::MAX || steps[f] != r.step {
            continue;
        }
        let error = target_error(r);
        tracks[k].frames[f] = Some(TargetFrame {
            truth: [r.x_true, r.y_true],
            est: [r.x_est, r.y_est],
            p: [r.p_xx, r.p_xy, r.p_yy],
            lost: is_lost(r.p_xx + r.p_yy, error),
        });
    }
    tracks
}

fn detections(log: &MissionLog, shown: &[usize], steps: &[usize]) -> Vec<Vec<Detection>> {
    let last = steps.last().copied().unwrap_or(0);
    let frame = frame_of_step(steps, last);
    let mut out = vec![Vec::new(); steps.len()];
    for m in &log.measurements {
        if m.step > last || shown.binary_search(&m.target).is_err() {
            continue;
        }
        out[frame[m.step]].push(Detection {
            step: m.step,
            agent: m.agent,
            target: m.target,
            y: [m.y_x, m.y_y],
        });
    }
    out
}

fn plans(log: &MissionLog, steps: &[usize]) -> Vec<Vec<PlanPath>> {
    let last = steps.last().copied().unwrap_or(0);
    let frame = frame_of_step(steps, last);
    let mut out: Vec<Vec<PlanPath>> = vec![Vec::new(); steps.len()];
    for r in log.plans.iter().filter(|r| r.kind == "applied") {
        if r.step > last || steps[frame[r.step]] != r.step {
            continue;
        }
        let (Some(x), Some(y)) = (r.x, r.y) else {
            continue;
        };
        let paths = &mut out[frame[r.step]];
        match paths.last_mut() {
            Some(p) if p.agent == r.agent => p.points.push([x, y]),
            _ => paths.push(PlanPath {
                agent: r.agent,
                points: vec![[x, y]],
            }),
        }
    }
    out
}

/// The distance between a row's estimate and its castaway (m).
fn target_error(r: &TargetRow) -> f64 {
    (r.x_est - r.x_true).hypot(r.y_est - r.y_true)
}

/// Σ tr(P) and the lost count over every castaway, per step.
fn series(log: &MissionLog, last: usize) -> (Vec<f64>, Vec<usize>) {
    let mut trace = vec![0.0; last + 1];
    let mut lost = vec![0; last + 1];
    for r in &log.targets {
        trace[r.step] += r.trace_p;
        if is_lost_with(r.p_xx + r.p_yy, || target_error(r)) {
            lost[r.step] += 1;
        }
    }
    (trace, lost)
}

/// `v` with at most `decimals` decimals, trailing zeros trimmed (`null` for
/// NaN and infinities, which JSON lacks): the bytes of `format!("{v:.d$}")`
/// trimmed, and `-0` written `0`. The rounded value is written with integer
/// formatting ([`rounded_units`]) unless it lies too close to a tie to be
/// sure of the formatter's rounding; then the formatter writes it.
fn fixed(out: &mut String, v: f64, decimals: usize) {
    if !v.is_finite() {
        out.push_str("null");
        return;
    }
    match rounded_units(v, decimals) {
        Some(units) => write_units(out, v < 0.0, units, decimals),
        None => fixed_by_format(out, v, decimals),
    }
}

/// Exact powers of ten (every one below 2^53).
const POW10: [u64; 16] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
    10_000_000_000,
    100_000_000_000,
    1_000_000_000_000,
    10_000_000_000_000,
    100_000_000_000_000,
    1_000_000_000_000_000,
];

/// `|v| · 10^decimals` rounded to the nearest integer, as the exact decimal
/// expansion of `v` rounds (what `format!` writes), when that is certain:
/// the product `s` is one rounding (at most `s · 2^-53`) from the exact
/// one, so its nearest integer is the exact one's unless `s` lies within
/// that of a half. `None` near a half, for more than 15 decimals, or for
/// `s ≥ 2^52`.
fn rounded_units(v: f64, decimals: usize) -> Option<u64> {
    let scale = *POW10.get(decimals)? as f64;
    let s = v.abs() * scale;
    if s.is_nan() || s >= 4_503_599_627_370_496.0 {
        return None;
    }
    // Exact: 0 ≤ s < 2^52, so the truncation is the floor and the
    // difference is representable.
    let whole = s as u64;
    let frac = s - whole as f64;
    let err = s * f64::EPSILON + f64::MIN_POSITIVE;
    if (frac - 0.5).abs() <= err {
        return None;
    }
    Some(whole + u64::from(frac > 0.5))
}

/// `units / 10^decimals` with its trailing zeros trimmed, `-` first when
/// negative and not zero.
fn write_units(out: &mut String, negative: bool, units: u64, decimals: usize) {
    if units == 0 {
        out.push('0');
        return;
    }
    if negative {
        out.push('-');
    }
    let scale = POW10[decimals];
    let mut buffer = itoa::Buffer::new();
    out.push_str(buffer.format(units / scale));
    let mut frac = units % scale;
    if frac == 0 {
        return;
    }
    let mut digits = decimals;
    while frac.is_multiple_of(10) {
        frac /= 10;
        digits -= 1;
    }
    out.push('.');
    let text = buffer.format(frac);
    for _ in text.len()..digits {
        out.push('0');
    }
    out.push_str(text);
}

/// [`fixed`] by the formatter: its digits, trailing zeros trimmed.
fn fixed_by_format(out: &mut String, v: f64, decimals: usize) {
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        &s
    };
    out.push_str(if s == "-0" { "0" } else { s });
}

/// `v` with `digits` significant digits (`null` for NaN and infinities).
fn significant(out: &mut String, v: f64, digits: usize) {
    if !v.is_finite() {
        out.push_str("null");
        return;
    }
    if v == 0.0 {
        out.push('0');
        return;
    }
    let mag = v.abs().log10().floor() as i32;
    if (-3..6).contains(&mag) {
        fixed(out, v, (digits as i32 - 1 - mag).max(0) as usize);
    } else {
        let s = format!("{v:.prec$e}", prec = digits.saturating_sub(1));
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = if m.contains('.') {
            m.trim_end_matches('0').trim_end_matches('.')
        } else {
            m
        };
        let _ = write!(out, "{m}e{e}");
    }
}

/// A JSON string literal of `s` with `<`, `>` and `&` as `\u` escapes, so
/// that it can sit inside a `<script>` element.
fn json_string(out: &mut String, s: &str) {
    let lit = serde_json::to_string(s).unwrap_or_else(|_| "\"\"".into());
    for ch in lit.chars() {
        match ch {
            '<' => out.push_str("\\u003c"),
            '>' => out.push_str("\\u003e"),
            '&' => out.push_str("\\u0026"),
            '\u{2028}' => out.push_str("\\u2028"),
            '\u{2029}' => out.push_str("\\u2029"),
            c => out.push(c),
        }
    }
}

/// `[a,b,…]` of `items`, each written by `each`.
fn array<T>(out: &mut String, items: &[T], mut each: impl FnMut(&mut String, &T)) {
    out.push('[');
    for (i, x) in items.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        each(out, x);
    }
    out.push(']');
}

/// Positions in metres to 0.01 m.
fn metres(out: &mut String, v: f64) {
    fixed(out, v, 2);
}

impl Replay {
    /// The replay as compact JSON (the format the page's script reads).
    ///
    /// `agents[i].x/y/z` per step (null where the drone is not flying);
    /// `targets[k]` per frame: `xt`, `yt`, `xe`, `ye`, `p` (flat p_xx, p_xy,
    /// p_yy triples) and `lost` (a string of `0`/`1`); `det` per frame: flat
    /// `[step, agent, target, y_x, y_y, …]`; `plans` per frame:
    /// `[agent, x1, y1, …, xK, yK]` each; `trace` and `lostCount` per step.
    pub fn json(&self) -> String {
        let mut o = String::with_capacity(64 * 1024);
        o.push_str("{\"name\":");
        json_string(&mut o, &self.name);
        let _ = write!(
            o,
            ",\"last\":{},\"stride\":{},\"totalTargets\":{},\"horizon\":{},\"dt\":",
            self.last, self.stride, self.total_targets, self.horizon
        );
        significant(&mut o, self.dt, 6);
        o.push_str(",\"alt\":");
        array(&mut o, &[self.altitude.0, self.altitude.1], |o, v| {
            significant(o, *v, 6)
        });
        o.push_str(",\"fov\":");
        array(&mut o, &[self.fov.0, self.fov.1], |o, v| {
            significant(o, *v, 6)
        });
        o.push_str(",\"frames\":");
        array(&mut o, &self.frame_steps(), |o, s| {
            let _ = write!(o, "{s}");
        });
        o.push_str(",\"agents\":");
        array(&mut o, &self.agents, agent_json);
        o.push_str(",\"targets\":");
        let (mut positions, mut covs) = (WrittenTexts::new(), WrittenTexts::new());
        array(&mut o, &self.targets, |o, t| {
            target_json(o, t, &mut positions, &mut covs)
        });
        o.push_str(",\"det\":");
        array(&mut o, &self.detections, |o, ds| {
            array(o, ds, |o, d| {
                let _ = write!(o, "{},{},{},", d.step, d.agent, d.target);
                metres(o, d.y[0]);
                o.push(',');
                metres(o, d.y[1]);
            });
        });
        o.push_str(",\"plans\":");
        array(&mut o, &self.plans, |o, ps| {
            array(o, ps, |o, p| {
                let _ = write!(o, "[{}", p.agent);
                for q in &p.points {
                    o.push(',');
                    metres(o, q[0]);
                    o.push(',');
                    metres(o, q[1]);
                }
                o.push(']');
            })
        });
        o.push_str(",\"trace\":");
        array(&mut o, &self.trace_sum, |o, v| significant(o, *v, 4));
        o.push_str(",\"lostCount\":");
        array(&mut o, &self.lost_count, |o, v| {
            let _ = write!(o, "{v}");
        });
        o.push('}');
        o
    }
}

fn agent_json(o: &mut String, a: &AgentTrack) {
    let _ = write!(o, "{{\"id\":{}", a.id);
    for (key, axis) in [("x", 0), ("y", 1), ("z", 2)] {
        let _ = write!(o, ",\"{key}\":");
        array(o, &a.xyz, |o, p| match p {
            Some(p) => metres(o, p[axis]),
            None => o.push_str("null"),
        });
    }
    o.push('}');
}

/// Where the text of a value already written to the JSON lies, by a hash of
/// the value's bits: a value that repeats (a stale estimate from frame to
/// frame, the one covariance of the castaways no drone has seen yet) is
/// copied instead of formatted again, the same bytes.
struct WrittenTexts {
    /// (bits, start, end) per slot; `end == 0`: empty.
    slots: Vec<(u64, usize, usize)>,
}

/// Slots of [`WrittenTexts`] (a power of two).
const WRITTEN_SLOTS: usize = 1024;

impl WrittenTexts {
    fn new() -> WrittenTexts {
        WrittenTexts {
            slots: vec![(0, 0, 0); WRITTEN_SLOTS],
        }
    }

    /// The slot of a value's bits: their top ten bits after a multiplication
    /// by a large odd constant (Fibonacci hashing).
    fn slot(bits: u64) -> usize {
        (bits.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 54) as usize
    }

    /// `write(out, v)`, or the copy of what it wrote for the same bits last
    /// time (one `write` per memo, so the same bits give the same text).
    fn write(&mut self, out: &mut String, v: f64, write: impl FnOnce(&mut String, f64)) {
        let bits = v.to_bits();
        let slot = Self::slot(bits);
        let (kept, start, end) = self.slots[slot];
        if end > 0 && kept == bits {
            out.extend_from_within(start..end);
            return;
        }
        let start = out.len();
        write(out, v);
        self.slots[slot] = (bits, start, out.len());
    }
}

fn target_json(
    o: &mut String,
    t: &TargetTrack,
    positions: &mut WrittenTexts,
    covs: &mut WrittenTexts,
) {
    let _ = write!(o, "{{\"id\":{}", t.id);
    for (key, point, axis) in [("xt", 0, 0), ("yt", 0, 1), ("xe", 1, 0), ("ye", 1, 1)] {
        let _ = write!(o, ",\"{key}\":");
        array(o, &t.frames, |o, f| match f {
            Some(f) if point == 1 => positions.write(o, f.est[axis], metres),
            Some(f) => metres(o, f.truth[axis]),
            None => o.push_str("null"),
        });
    }
    o.push_str(",\"p\":[");
    let three = |o: &mut String, v| significant(o, v, 3);
    for (i, f) in t.frames.iter().enumerate() {
        if i > 0 {
            o.push(',');
        }
        match f {
            Some(f) => {
                covs.write(o, f.p[0], three);
                o.push(',');
                covs.write(o, f.p[1], three);
                o.push(',');
                covs.write(o, f.p[2], three);
            }
            None => o.push_str("null,null,null"),
        }
    }
    o.push_str("],\"lost\":\"");
    for f in &t.frames {
        o.push(if f.is_some_and(|f| f.lost) { '1' } else { '0' });
    }
    o.push_str("\"}");
}

/// The replay section of a run's page: controls, the map and series
/// canvases, a legend, the data and the script (element ids `replay`,
/// `replay-data`, `replay-bench`).
pub fn section(scenario: &Scenario, log: &MissionLog) -> String {
    let r = Replay::new(scenario, log);
    section_of(&r, "replay")
}

/// [`section`] of a built [`Replay`], its elements' ids starting with `id`
/// (trusted: the caller's, never from the data). A page may hold several
/// (each section's script sets up the sections not set up yet).
pub fn section_of(r: &Replay, id: &str) -> String {
    section_headed(r, id, "<h2>Mission replay</h2>")
}

/// Replays of one mission flown by several solvers, side by side and in
/// sync (a compare's mission view): one cursor for all, so stepping,
/// scrubbing or playing one shows the same step in the others. Each
/// replay's title is its solver's name (set as text by the script).
pub fn side_by_side(scenario: &Scenario, runs: &[(String, &MissionLog)]) -> String {
    let mut html = String::from(
        "<h3>Replays side by side</h3>\n<p>The same mission flown by each solver, one cursor for \
         both: a step, a scrub or playing in one moves the other to the same step.</p>\n\
         <div class=\"replay-sync\">\n",
    );
    for (k, (name, log)) in runs.iter().enumerate() {
        let mut r = Replay::new(scenario, log);
        r.name = format!("solver {name}");
        html.push_str(&section_headed(
            &r,
            &format!("replay-{k}"),
            "<h4>Replay</h4>",
        ));
    }
    html.push_str(
        "</div>\n<style>.replay-sync{display:flex;flex-wrap:wrap;gap:1rem}\
         .replay-sync>section{flex:1 1 520px;min-width:0}</style>\n",
    );
    html
}

fn section_headed(r: &Replay, id: &str, heading: &str) -> String {
    let mut html = String::with_capacity(128 * 1024);
    let _ = write!(
        html,
        "<section id=\"{id}\" class=\"replay\" aria-label=\"mission replay\">\n{heading}\n"
    );
    let _ = writeln!(html, "<p class=\"replay-note\">{}</p>", note(r));
    html.push_str(CONTROLS);
    html.push_str(LEGEND);
    let _ = write!(
        html,
        "<script type=\"application/json\" id=\"{id}-data\" class=\"replay-data\">"
    );
    html.push_str(&r.json());
    let _ = writeln!(
        html,
        "</script>\n<pre id=\"{id}-bench\" class=\"replay-bench\" hidden></pre>"
    );
    let _ = write!(
        html,
        "<style>{REPLAY_STYLE}</style>\n<script>{REPLAY_SCRIPT}</script>\n</section>\n"
    );
    html
}

/// What the replay shows and how it was thinned (trusted text: numbers only).
fn note(r: &Replay) -> String {
    let shown = r.targets.len();
    let mut s = format!(
        "Top-down replay of the {} steps: every drone and {} castaway{}. \
         Space plays or pauses, the arrow keys step, a click on the series below jumps there; \
         <code>#frame=N</code> in the address opens step N.",
        r.last,
        if shown == r.total_targets {
            format!("all {}", r.total_targets)
        } else {
            format!("{shown} of the {}", r.total_targets)
        },
        if r.total_targets == 1 { "" } else { "s" }
    );
    if shown < r.total_targets {
        let _ = write!(
            s,
            " <strong>Thinned:</strong> the map draws {shown} castaways evenly spaced by index \
             (at most {MAX_SHOWN_TARGETS}) and their detections; the series below count all {}.",
            r.total_targets
        );
    }
    if r.stride > 1 {
        let _ = write!(
            s,
            " <strong>Thinned:</strong> castaways, plans and detections are kept every {} steps \
             (castaways and drones × frames ≤ {SAMPLE_BUDGET}); a frame shows the detections \
             since the previous one; drones and the series keep every step.",
            r.stride
        );
    }
    s
}

const CONTROLS: &str = "<div class=\"replay-controls\">\
<button type=\"button\" data-act=\"first\" title=\"first step (Home)\">&#xAB; first</button>\
<button type=\"button\" data-act=\"back\" title=\"step back (&#x2190;)\">&#x25C0;&#xFE0E; step</button>\
<button type=\"button\" data-act=\"play\" title=\"play / pause (space)\" class=\"replay-play\">&#x25B6;&#xFE0E; play</button>\
<button type=\"button\" data-act=\"fwd\" title=\"step forward (&#x2192;)\">step &#x25B6;&#xFE0E;</button>\
<input type=\"range\" class=\"replay-scrub\" min=\"0\" max=\"0\" value=\"0\" aria-label=\"step\">\
<label>speed <select class=\"replay-speed\" aria-label=\"speed\">\
<option value=\"1\">1&#xD7;</option><option value=\"2\">2&#xD7;</option>\
<option value=\"5\">5&#xD7;</option><option value=\"10\" selected>10&#xD7;</option>\
<option value=\"20\">20&#xD7;</option><option value=\"50\">50&#xD7;</option></select></label>\
<label title=\"follow the drones and castaways, or show the whole mission\">\
<input type=\"checkbox\" class=\"replay-follow\" checked> follow</label>\
<span class=\"replay-clock\"></span></div>\n\
<div class=\"replay-stage\"><canvas class=\"replay-map\" aria-label=\"top-down map of the mission\"></canvas>\
<div class=\"replay-title\"></div></div>\n\
<canvas class=\"replay-series\" aria-label=\"sum of tr(P), altitudes and lost castaways over time\"></canvas>\n";

const LEGEND: &str = "<ul class=\"replay-legend\">\
<li><span class=\"sw dot-true\"></span>castaway, true position (grey: its recent track)</li>\
<li><span class=\"sw dot-est\"></span>fused estimate with its 2-&#x3C3; ellipse</li>\
<li><span class=\"sw dot-lost\"></span>lost (tr(P<sub>xy</sub>) &gt; 100 m&#xB2; or error &gt; 10 m)</li>\
<li><span class=\"sw dot-det\"></span>detection this step (line from the drone)</li>\
<li><span class=\"sw sw-plan\"></span>planned horizon path</li>\
<li><span class=\"sw sw-fp\"></span>camera footprint, coloured by altitude (scale on the map)</li>\
</ul>\n";

const REPLAY_STYLE: &str = "
.replay-controls{display:flex;flex-wrap:wrap;gap:.4rem;align-items:center;margin:.5rem 0}
.replay-controls button{font:inherit;padding:.15rem .6rem;cursor:pointer}
.replay-scrub{flex:1 1 18rem}
.replay-clock{font-variant-numeric:tabular-nums;min-width:19rem;color:#1b1f24}
.replay-stage{position:relative}
.replay-map{display:block;width:100%;border:1px solid #d0d7de;background:#eef4f9}
.replay-title{position:absolute;right:.5rem;top:.3rem;font-size:.8rem;color:#57606a;max-width:40%;overflow:hidden;white-space:nowrap;text-overflow:ellipsis}
.replay-series{display:block;width:100%;height:300px;margin-top:.4rem;border:1px solid #d0d7de;cursor:crosshair;background:#fff}
.replay-legend{list-style:none;padding:0;display:flex;flex-wrap:wrap;gap:.3rem 1.2rem;font-size:.85rem;color:#3d444d;margin:.3rem 0}
.replay-legend .sw{display:inline-block;width:14px;height:14px;vertical-align:-2px;margin-right:.35rem}
.dot-true{border-radius:50%;background:#1b1f24;transform:scale(.6)}
.dot-est{border-radius:50%;border:2px solid #1f6feb;box-sizing:border-box}
.dot-lost{border-radius:50%;border:2px solid #d1242f;box-sizing:border-box}
.dot-det{border-radius:50%;background:#1a7f37;transform:scale(.6)}
.sw-plan{border-top:2px dashed #57606a;height:0!important;vertical-align:3px!important}
.sw-fp{background:linear-gradient(90deg,#440154,#3b528b,#21918c,#5ec962,#fde725);opacity:.6}
";

const REPLAY_SCRIPT: &str = include_str!("replay.js");

#[cfg(test)]
mod tests {
    use super::*;

    fn num(f: impl FnOnce(&mut String)) -> String {
        let mut s = String::new();
        f(&mut s);
        s
    }

    #[test]
    fn written_texts_copy_exactly_what_was_written() {
        // Repeats, both zeros, NaNs, and two values of one slot (which evict
        // each other), written with separators as the JSON is.
        let slot = |v: f64| WrittenTexts::slot(v.to_bits());
        let twin = (1..1_000_000)
            .map(|k| f64::from(k) / 64.0)
            .find(|&v| v != 1.5 && slot(v) == slot(1.5))
            .unwrap();
        let pool = [1.5, -0.0, 0.0, f64::NAN, 1234.5678, 1e-9, twin, 1.5, twin];
        let values: Vec<f64> = (0..60)
            .map(|k| pool[(k * 7 + k / 3) % pool.len()])
            .collect();
        for write in [metres as fn(&mut String, f64), |o: &mut String, v| {
            significant(o, v, 3)
        }] {
            let mut memo = WrittenTexts::new();
            let (mut copied, mut plain) = (String::from("["), String::from("["));
            for &v in &values {
                memo.write(&mut copied, v, write);
                write(&mut plain, v);
                copied.push(',');
                plain.push(',');
            }
            assert_eq!(copied, plain);
        }
    }

    #[test]
    fn numbers_are_rounded_and_json_safe() {
        assert_eq!(num(|o| metres(o, 12.3456)), "12.35");
        assert_eq!(num(|o| metres(o, -0.001)), "0");
        assert_eq!(num(|o| metres(o, 3.0)), "3");
        assert_eq!(num(|o| metres(o, f64::NAN)), "null");
        assert_eq!(num(|o| significant(o, 0.000_012_345, 3)), "1.23e-5");
        assert_eq!(num(|o| significant(o, 1234.5678, 4)), "1235");
        assert_eq!(num(|o| significant(o, 2.5e9, 3)), "2.5e9");
        assert_eq!(num(|o| significant(o, f64::INFINITY, 3)), "null");
        for s in ["1.23e-5", "2.5e9"] {
            assert!(serde_json::from_str::<f64>(s).is_ok(), "{s}");
        }
    }

    /// The formatter's bytes, trimmed, for any value and precision.
    fn by_format(v: f64, decimals: usize) -> String {
        num(|o| fixed_by_format(o, v, decimals))
    }

    #[test]
    fn fixed_writes_the_formatters_bytes_at_ties_and_edges() {
        for (v, d) in [
            (0.125, 2),
            (0.375, 2),
            (2.5, 0),
            (3.5, 0),
            (-2.5, 0),
            (-0.005, 2),
            (-0.0, 2),
            (0.0, 0),
            (1e-300, 3),
            (-1e-300, 3),
            (123.455, 2),
            (0.995, 2),
            (9.995, 2),
            (99.9999999, 3),
            (4503599627370495.0, 0),
            (4503599627370497.0, 0),
            (1e20, 2),
            (-45.0, 2),
            (7.1, 15),
            (7.1, 16),
        ] {
            assert_eq!(num(|o| fixed(o, v, d)), by_format(v, d), "{v} at {d}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(3000))]

        /// Integer formatting gives the formatter's bytes: values on a
        /// grid of halves (ties), around them, and at any scale.
        #[test]
        fn fixed_equals_the_formatter(
            units in -2_000_000i64..2_000_000,
            nudge in proptest::sample::select(vec![0.0, 1e-12, -1e-12, 1e-17, 0.3]),
            mantissa in -1.0..1.0f64,
            exponent in -12i32..18,
            d in 0usize..9,
        ) {
            let tie = (units as f64 + 0.5) / POW10[d] as f64 + nudge;
            proptest::prop_assert_eq!(num(|o| fixed(o, tie, d)), by_format(tie, d));
            let any = mantissa * 10f64.powi(exponent);
            proptest::prop_assert_eq!(num(|o| fixed(o, any, d)), by_format(any, d));
        }
    }

    #[test]
    fn strings_cannot_close_the_script_element() {
        let s = num(|o| json_string(o, "</script><!-- & é\n\"q\""));
        assert!(
            !s.contains('<') && !s.contains('>') && !s.contains('&'),
            "{s}"
        );
        let back: String = serde_json::from_str(&s).unwrap();
        assert_eq!(back, "</script><!-- & é\n\"q\"");
    }

    #[test]
    fn frames_keep_every_stride_th_step_and_the_last() {
        assert_eq!(frame_steps(10, 1).len(), 11);
        assert_eq!(frame_steps(10, 4), vec![0, 4, 8, 10]);
        assert_eq!(
            frame_of_step(&[0, 4, 8, 10], 10),
            vec![0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3]
        );
        assert_eq!(stride_for(10, 10, 600), 1);
        assert_eq!(stride_for(100, 10, 6000), 10);
        assert_eq!(shown_targets(10).len(), 10);
        let s = shown_targets(10_000);
        assert_eq!((s.len(), s[1], s[99]), (100, 100, 9900));
    }
}
