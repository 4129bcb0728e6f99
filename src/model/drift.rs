//! Castaway drift: the modified Stokes drift of paper eq. 5 as fixed by MODEL.md §2,
//! plus the optional uniform current, Leeway-style wind drift and drift noise,
//! and the replay of recorded trajectories.
//!
//! Per wave source `s`: `q = 2π/L`, `Z = tanh(qD)`, `T = sqrt(2πL/(gZ))`,
//! `ω = 2π/T`; the radial water speed at distance `d` is
//! `v = (ωh/2)·exp(−w·d)·sin(q·d − ω·t)`. The vertical coordinate is the surface
//! elevation `η = Σ (h/2)·exp(−w·d)·cos(q·d − ω·t)`, for display only.
//!
//! The scenario's `[sea]` table is defined here, with the model that reads it;
//! `crate::scenario` re-exports it.

use std::path::Path;

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::ScenarioError;
use crate::rng::stream_rng;

/// One wave source of the modified Stokes drift (MODEL.md §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaveSource {
    /// Origin `o_s` (m).
    pub origin: [f64; 2],
    /// Wave height `h_s` (m).
    pub height: f64,
    /// Decay rate `w_s ≥ 0` (1/m).
    pub decay: f64,
    /// Wavelength `L_s` (m).
    pub wavelength: f64,
}

/// Leeway-style wind drift of a person in water (MODEL.md §2, optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindConfig {
    pub enabled: bool,
    /// 10 m wind speed (m/s).
    pub speed: f64,
    /// Direction the wind blows *towards*, degrees counter-clockwise from +x.
    pub direction_deg: f64,
    /// Downwind leeway slope (fraction of wind speed).
    pub downwind_slope: f64,
    /// Crosswind slope magnitude; each castaway draws ±this once (seeded, stream `wind`).
    pub crosswind_slope: f64,
}

impl Default for WindConfig {
    fn default() -> Self {
        WindConfig {
            enabled: false,
            speed: 10.0,
            direction_deg: 0.0,
            downwind_slope: 0.01,
            crosswind_slope: 0.005,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SeaConfig {
    pub waves: Vec<WaveSource>,
    /// Water depth D (m).
    pub depth: f64,
    /// Gravitational acceleration g (m/s²).
    pub gravity: f64,
    /// Uniform surface current (m/s), added to every castaway's drift.
    pub current: [f64; 2],
    /// Standard deviation of per-step Gaussian drift noise per axis (m/s), stream `drift`.
    pub drift_noise_std: f64,
    pub wind: WindConfig,
}

impl Default for SeaConfig {
    fn default() -> Self {
        SeaConfig {
            waves: vec![
                WaveSource {
                    origin: [0.0, 0.0],
                    height: 4.05,
                    decay: 0.0109,
                    wavelength: 25.56,
                },
                WaveSource {
                    origin: [350.0, 0.0],
                    height: 4.19,
                    decay: 0.0133,
                    wavelength: 26.34,
                },
                WaveSource {
                    origin: [0.0, 350.0],
                    height: 3.888,
                    decay: 0.0126,
                    wavelength: 24.43,
                },
            ],
            depth: 100.0,
            gravity: 9.81,
            current: [0.0, 0.0],
            drift_noise_std: 0.0,
            wind: WindConfig::default(),
        }
    }
}

/// A replayed trajectory table: `positions[step][target] = (x, y, z)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    pub positions: Vec<Vec<[f64; 3]>>,
}

/// One wave source with its derived constants.
#[derive(Debug, Clone, Copy)]
pub struct Wave {
    pub origin: [f64; 2],
    pub height: f64,
    pub decay: f64,
    /// Wave number q.
    pub q: f64,
    /// Angular frequency ω.
    pub omega: f64,
}

impl Wave {
    pub fn new(src: &WaveSource, depth: f64, gravity: f64) -> Wave {
        let q = std::f64::consts::TAU / src.wavelength;
        let z = (q * depth).tanh();
        let period = (std::f64::consts::TAU * src.wavelength / (gravity * z)).sqrt();
        Wave {
            origin: src.origin,
            height: src.height,
            decay: src.decay,
            q,
            omega: std::f64::consts::TAU / period,
        }
    }

    /// Horizontal drift velocity induced at `(x, y)` and time `t`.
    pub fn velocity(&self, x: f64, y: f64, t: f64) -> [f64; 2] {
        let dx = x - self.origin[0];
        let dy = y - self.origin[1];
        let d = dx.hypot(dy);
        let phi = dy.atan2(dx);
        let v = 0.5
            * self.omega
            * self.height
            * (-self.decay * d).exp()
            * (self.q * d - self.omega * t).sin();
        [v * phi.cos(), v * phi.sin()]
    }

    /// Surface elevation contributed at `(x, y)` and time `t`.
    pub fn elevation(&self, x: f64, y: f64, t: f64) -> f64 {
        let d = (x - self.origin[0]).hypot(y - self.origin[1]);
        0.5 * self.height * (-self.decay * d).exp() * (self.q * d - self.omega * t).cos()
    }
}

/// The sea: wave sources plus current.
#[derive(Debug, Clone)]
pub struct Sea {
    pub waves: Vec<Wave>,
    pub current: [f64; 2],
}

impl Sea {
    pub fn new(cfg: &SeaConfig) -> Sea {
        Sea {
            waves: cfg
                .waves
                .iter()
                .map(|w| Wave::new(w, cfg.depth, cfg.gravity))
                .collect(),
            current: cfg.current,
        }
    }

    /// Water velocity (waves + current) at `(x, y)`, time `t`.
    pub fn velocity(&self, x: f64, y: f64, t: f64) -> [f64; 2] {
        self.waves.iter().fold(self.current, |acc, w| {
            let v = w.velocity(x, y, t);
            [acc[0] + v[0], acc[1] + v[1]]
        })
    }

    pub fn elevation(&self, x: f64, y: f64, t: f64) -> f64 {
        self.waves.iter().map(|w| w.elevation(x, y, t)).sum()
    }

    /// One explicit-Euler drift step of a castaway at `p` from time `t` (MODEL.md §2),
    /// with an extra per-castaway velocity (wind leeway, noise).
    pub fn step(&self, p: [f64; 2], t: f64, dt: f64, extra_velocity: [f64; 2]) -> [f64; 2] {
        let v = self.velocity(p[0], p[1], t);
        [
            p[0] + (v[0] + extra_velocity[0]) * dt,
            p[1] + (v[1] + extra_velocity[1]) * dt,
        ]
    }
}

/// What the drift model reads from a scenario (`Scenario::drift_setup`).
#[derive(Debug, Clone, Copy)]
pub struct DriftSetup<'a> {
    /// The `[sea]` table: waves, current, wind and drift noise.
    pub sea: &'a SeaConfig,
    /// Time step δt (s).
    pub dt: f64,
    /// Mission length in steps.
    pub steps: usize,
    /// The castaways' initial (x, y) positions.
    pub starts: &'a [[f64; 2]],
    /// Seed of the `wind` stream (each castaway's crosswind sign).
    pub wind_seed: u64,
    /// Seed of the `drift` stream (drift noise).
    pub drift_seed: u64,
}

/// Ground-truth castaway positions for a whole mission: `truth[step][target] = (x, y, z)`,
/// steps `0..=steps`. Independent of the planner, so every solver sees the same sea.
pub fn truth_trajectories(setup: &DriftSetup, replay: Option<&Replay>) -> Vec<Vec<[f64; 3]>> {
    if let Some(r) = replay {
        return r.positions[..=setup.steps].to_vec();
    }
    let sea = Sea::new(setup.sea);
    let dt = setup.dt;
    let steps = setup.steps;
    let wind = &setup.sea.wind;
    let c = setup.starts.len();
    // Leeway velocity per castaway: downwind slope plus a crosswind of random sign.
    let mut wind_rng = stream_rng(setup.wind_seed);
    let leeway: Vec<[f64; 2]> = (0..c)
        .map(|_| {
            if !wind.enabled {
                return [0.0, 0.0];
            }
            let sign = if wind_rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let th = wind.direction_deg.to_radians();
            let (dir, perp) = ([th.cos(), th.sin()], [-th.sin(), th.cos()]);
            let down = wind.downwind_slope * wind.speed;
            let cross = sign * wind.crosswind_slope * wind.speed;
            [
                down * dir[0] + cross * perp[0],
                down * dir[1] + cross * perp[1],
            ]
        })
        .collect();
    let mut noise_rng = stream_rng(setup.drift_seed);
    let sd = setup.sea.drift_noise_std;
    let mut pos: Vec<[f64; 2]> = setup.starts.to_vec();
    let mut out = Vec::with_capacity(steps + 1);
    let record = |pos: &[[f64; 2]], t: f64| -> Vec<[f64; 3]> {
        pos.iter()
            .map(|p| [p[0], p[1], sea.elevation(p[0], p[1], t)])
            .collect()
    };
    out.push(record(&pos, 0.0));
    for step in 0..steps {
        let t = step as f64 * dt;
        for (j, p) in pos.iter_mut().enumerate() {
            let mut extra = leeway[j];
            if sd > 0.0 {
                let nx: f64 = StandardNormal.sample(&mut noise_rng);
                let ny: f64 = StandardNormal.sample(&mut noise_rng);
                extra[0] += sd * nx;
                extra[1] += sd * ny;
            }
            *p = sea.step(*p, t, dt, extra);
        }
        out.push(record(&pos, (step + 1) as f64 * dt));
    }
    out
}

/// Reads a replay CSV with header `step,target,x,y[,z]`. Every target must have a
/// row for every step `0..=steps`; target ids lie in `0..max_targets`.
///
/// # Errors
/// Unreadable file, malformed rows, non-finite values or missing steps, naming
/// the scenario file, the field `castaways.replay` and the CSV row.
pub fn load_replay(
    path: &Path,
    scenario_file: &str,
    steps: usize,
    max_targets: usize,
) -> Result<Replay, ScenarioError> {
    let field = "castaways.replay";
    let csv_name = path.display().to_string();
    let bad =
        |msg: String| ScenarioError::invalid(scenario_file, field, format!("{csv_name}: {msg}"));
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| bad(format!("cannot read: {e}")))?;
    let headers = reader
        .headers()
        .map_err(|e| bad(format!("bad header: {e}")))?
        .clone();
    let names: Vec<&str> = headers.iter().collect();
    if names.len() < 4
        || names[..4] != ["step", "target", "x", "y"]
        || (names.len() == 5 && names[4] != "z")
        || names.len() > 5
    {
        return Err(bad(format!(
            "header must be step,target,x,y[,z], found {}",
            names.join(",")
        )));
    }
    // Sizes read from the file are checked against the scenario limits before
    // anything is allocated from them: a target id names one of at most
    // `max_targets` castaways (`castaways.count`'s maximum), and rows beyond
    // `time.steps` are not kept.
    let mut rows: Vec<(usize, usize, [f64; 3])> = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| bad(format!("line {line}: {e}")))?;
        let int = |k: usize| -> Result<usize, ScenarioError> {
            rec.get(k)
                .and_then(|s| s.parse::<usize>().ok())
                .ok_or_else(|| {
                    bad(format!(
                        "line {line}: column {} must be a non-negative integer",
                        names[k]
                    ))
                })
        };
        let num = |k: usize| -> Result<f64, ScenarioError> {
            match rec.get(k).map(|s| s.parse::<f64>()) {
                Some(Ok(x)) if x.is_finite() => Ok(x),
                None if k == 4 => Ok(0.0),
                _ => Err(bad(format!(
                    "line {line}: column {} must be a finite number",
                    names.get(k).copied().unwrap_or("z")
                ))),
            }
        };
        let step = int(0)?;
        let target = int(1)?;
        if target >= max_targets {
            return Err(bad(format!(
                "line {line}: target {target} is outside the allowed range 0..={} (castaways.count allows 1..={max_targets})",
                max_targets - 1
            )));
        }
        let p = [
            num(2)?,
            num(3)?,
            if names.len() == 5 { num(4)? } else { 0.0 },
        ];
        if step <= steps {
            rows.push((step, target, p));
        }
    }
    let targets = rows.iter().map(|r| r.1 + 1).max().unwrap_or(0);
    if targets == 0 {
        return Err(bad("has no rows".into()));
    }
    // Every (step, target) needs a row: a file with fewer rows than that is
    // refused before the table is allocated, so the table never outgrows the file.
    let needed = (steps + 1).saturating_mul(targets);
    if rows.len() < needed {
        let mut seen = vec![0usize; targets];
        for r in &rows {
            seen[r.1] += 1;
        }
        let short = seen.iter().position(|&n| n < steps + 1).unwrap_or(0);
        let mut have: Vec<usize> = rows.iter().filter(|r| r.1 == short).map(|r| r.0).collect();
        have.sort_unstable();
        have.dedup();
        let missing = have
            .iter()
            .enumerate()
            .find(|(i, s)| *i != **s)
            .map_or(have.len(), |(i, _)| i);
        return Err(bad(format!(
            "target {short} has no row for step {missing} (every target needs steps 0..={steps}, time.steps = {steps}; the file has {} rows within them, {targets} target(s) need {needed})",
            rows.len()
        )));
    }
    let mut table: Vec<Vec<Option<[f64; 3]>>> = vec![vec![None; targets]; steps + 1];
    for (step, target, p) in rows {
        if table[step][target].is_some() {
            return Err(bad(format!(
                "duplicate row for step {step}, target {target}"
            )));
        }
        table[step][target] = Some(p);
    }
    let mut positions = Vec::with_capacity(steps + 1);
    for (step, row) in table.into_iter().enumerate() {
        let mut out = Vec::with_capacity(targets);
        for (target, p) in row.into_iter().enumerate() {
            out.push(p.ok_or_else(|| {
                bad(format!(
                    "target {target} has no row for step {step} (every target needs steps 0..={steps}, time.steps = {steps})"
                ))
            })?);
        }
        positions.push(out);
    }
    Ok(Replay { positions })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_drift_step_matches_hand_computation() {
        // One source at the origin, h = 2, w = 0.01, L = 20, D = 100, g = 9.81.
        let src = WaveSource {
            origin: [0.0, 0.0],
            height: 2.0,
            decay: 0.01,
            wavelength: 20.0,
        };
        let w = Wave::new(&src, 100.0, 9.81);
        let q = std::f64::consts::TAU / 20.0;
        let period = (std::f64::consts::TAU * 20.0 / (9.81 * (q * 100.0).tanh())).sqrt();
        let omega = std::f64::consts::TAU / period;
        assert!((w.q - 0.314_159_265_358_979_3).abs() < 1e-12);
        assert!((period - 3.579_071_944).abs() < 1e-8, "period {period}");
        // Castaway at (3, 4): d = 5, φ = atan2(4, 3); t = 2.
        let v = 0.5 * omega * 2.0 * (-0.05f64).exp() * (q * 5.0 - omega * 2.0).sin();
        let sea = Sea {
            waves: vec![w],
            current: [0.0, 0.0],
        };
        let next = sea.step([3.0, 4.0], 2.0, 1.0, [0.0, 0.0]);
        assert!((next[0] - (3.0 + v * 0.6)).abs() < 1e-12);
        assert!((next[1] - (4.0 + v * 0.8)).abs() < 1e-12);
        // And by numbers, computed independently: ω = 1.7555348, v = −1.5572243.
        assert!((omega - 1.755_534_788).abs() < 1e-8, "omega {omega}");
        assert!((next[0] - 2.065_665_402).abs() < 1e-8, "x {}", next[0]);
        assert!((next[1] - 2.754_220_535).abs() < 1e-8, "y {}", next[1]);
    }
}
