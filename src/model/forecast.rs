//! The forecast: the sea state the trackers believe (`[forecast]`, issue 27).
//!
//! The truth drifts with the scenario's `[sea]` (MODEL.md §2). A search cell
//! launches with a *forecast* of that sea, and the `drift-aware` filter
//! (`crate::estimate::motion`) predicts with it. By default the forecast is the
//! scenario's own sea; a scenario states a different one with `forecast.sea`
//! (a `[sea]` table), and perturbs it with errors whose magnitudes are fields
//! and whose signs and directions come from named random streams derived from
//! `seeds.master` ([`derive_seed`] with the labels below), so the truth, which
//! draws only from the `[seeds]` streams, never moves:
//!
//! | field | perturbation | stream |
//! |---|---|---|
//! | `omit_waves` | the sources of the given indices are not in the forecast | — |
//! | `amplitude_error` = e | each source's height `h·(1 ± e)` | `forecast-amplitude` |
//! | `direction_error_deg` = θ | each source's origin rotated by ±θ about the castaways' initial centroid, so its waves reach them from a direction θ off | `forecast-direction` |
//! | `current_bias` = b | the forecast current is the sea's plus `b·(cos β, sin β)`, β uniform in [0, 2π) | `forecast-current` |
//! | `wind_speed_error` = e_w, `wind_direction_error_deg` = θ_w | the forecast wind speed `U·(1 ± e_w)`, its direction ±θ_w | `forecast-wind` |
//!
//! One draw per source (and per perturbation) is made whether or not its
//! magnitude is zero, so changing one magnitude does not change the signs of
//! another. The forecast's believed leeway is the downwind part of the Leeway
//! drift of its wind; the crosswind part, whose sign each castaway draws, is
//! not known to the forecast and enters its stated error
//! ([`StatedError`]). The magnitudes are also what the forecast *states* as its
//! error (an honest forecast); `stated_drift_std` overrides the stated
//! persistent part (a forecast that knows less, or claims more, than it errs).

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::model::drift::{Sea, SeaConfig};
use crate::rng::{derive_seed, stream_rng};

/// Labels of the forecast's random streams (derived from `seeds.master`).
pub const FORECAST_STREAMS: [&str; 4] = [
    "forecast-amplitude",
    "forecast-direction",
    "forecast-current",
    "forecast-wind",
];

/// The `[forecast]` table (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForecastConfig {
    /// An explicit forecast sea; none: the scenario's own `[sea]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sea: Option<SeaConfig>,
    /// Indices of the sea's wave sources the forecast does not have.
    pub omit_waves: Vec<usize>,
    /// Relative wave-height error e, [0, 1].
    pub amplitude_error: f64,
    /// Wave direction error θ (degrees), [0, 90].
    pub direction_error_deg: f64,
    /// Magnitude of the current's error b (m/s), [0, 10].
    pub current_bias: f64,
    /// Relative wind speed error, [0, 1].
    pub wind_speed_error: f64,
    /// Wind direction error (degrees), [0, 180].
    pub wind_direction_error_deg: f64,
    /// The forecast's stated 1σ per axis of the persistent drift it does not
    /// model (m/s), [0, 10]; none: derived from the errors above.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stated_drift_std: Option<f64>,
    /// Correlation time of the persistent error (s), (0, 1e6]: the time
    /// constant of the `damped` residual's velocity.
    pub error_time: f64,
}

impl Default for ForecastConfig {
    fn default() -> Self {
        ForecastConfig {
            sea: None,
            omit_waves: Vec::new(),
            amplitude_error: 0.0,
            direction_error_deg: 0.0,
            current_bias: 0.0,
            wind_speed_error: 0.0,
            wind_direction_error_deg: 0.0,
            stated_drift_std: None,
            error_time: 3600.0,
        }
    }
}

/// What the forecast states about its own error, per axis (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatedError {
    /// Relative error of the wave velocity: `√(e² + (2 sin(θ/2))²)`.
    pub wave_relative: f64,
    /// 1σ per axis of the persistent (current, leeway) velocity error (m/s).
    pub persistent_std: f64,
}

/// The drift the forecast predicts: its sea and its believed leeway.
#[derive(Debug, Clone)]
pub struct DriftField {
    pub sea: Sea,
    /// Believed leeway velocity (m/s), the same for every castaway.
    pub leeway: [f64; 2],
    /// Per-step drift noise of the forecast sea (m/s per axis).
    pub noise_std: f64,
}

impl DriftField {
    /// The forecast velocity at `p`, time `t`.
    pub fn velocity(&self, p: [f64; 2], t: f64) -> [f64; 2] {
        let v = self.sea.velocity(p[0], p[1], t);
        [v[0] + self.leeway[0], v[1] + self.leeway[1]]
    }

    /// Time means at `c` over the sources (whose periods differ, so their
    /// cross terms average out): `Σ A²/2` (the mean square wave speed) and
    /// `Σ A²(q² + w² + 1/d²)/2` (the mean square Frobenius norm of the wave
    /// velocity's Jacobian), with `A = (ωh/2)·e^{−wd}` each source's speed
    /// amplitude at distance `d`.
    pub fn wave_moments(&self, c: [f64; 2]) -> (f64, f64) {
        let (mut v2, mut j2) = (0.0, 0.0);
        for w in &self.sea.waves {
            let d = (c[0] - w.origin[0]).hypot(c[1] - w.origin[1]).max(1e-3);
            let a = 0.5 * w.omega * w.height * (-w.decay * d).exp();
            v2 += 0.5 * a * a;
            j2 += 0.5 * a * a * (w.q * w.q + w.decay * w.decay + 1.0 / (d * d));
        }
        (v2, j2)
    }
}

/// Leeway velocity of the downwind part of a sea's wind, and the crosswind magnitude.
fn leeway(sea: &SeaConfig) -> ([f64; 2], f64) {
    let w = &sea.wind;
    if !w.enabled {
        return ([0.0, 0.0], 0.0);
    }
    let th = w.direction_deg.to_radians();
    let down = w.downwind_slope * w.speed;
    (
        [down * th.cos(), down * th.sin()],
        w.crosswind_slope * w.speed,
    )
}

/// `±1` from one draw.
fn sign(rng: &mut impl Rng) -> f64 {
    if rng.random_bool(0.5) {
        1.0
    } else {
        -1.0
    }
}

impl ForecastConfig {
    /// Whether the forecast is the scenario's own sea (nothing set).
    pub fn is_default(&self) -> bool {
        *self == ForecastConfig::default()
    }

    /// The forecast sea: the base (`sea` or the scenario's), without the
    /// omitted sources, perturbed (module docs). `centre` is the castaways'
    /// initial centroid, `master` the scenario's `seeds.master`.
    pub fn forecast_sea(&self, truth: &SeaConfig, centre: [f64; 2], master: u64) -> SeaConfig {
        let mut sea = self.sea.clone().unwrap_or_else(|| truth.clone());
        let mut keep = 0usize;
        sea.waves.retain(|_| {
            keep += 1;
            !self.omit_waves.contains(&(keep - 1))
        });
        let mut amp = stream_rng(derive_seed(master, FORECAST_STREAMS[0]));
        let mut dir = stream_rng(derive_seed(master, FORECAST_STREAMS[1]));
        for w in sea.waves.iter_mut() {
            w.height *= 1.0 + sign(&mut amp) * self.amplitude_error;
            let th = sign(&mut dir) * self.direction_error_deg.to_radians();
            if th != 0.0 {
                let (dx, dy) = (w.origin[0] - centre[0], w.origin[1] - centre[1]);
                let (s, c) = th.sin_cos();
                w.origin = [centre[0] + c * dx - s * dy, centre[1] + s * dx + c * dy];
            }
        }
        let mut cur = stream_rng(derive_seed(master, FORECAST_STREAMS[2]));
        let beta: f64 = cur.random_range(0.0..std::f64::consts::TAU);
        sea.current[0] += self.current_bias * beta.cos();
        sea.current[1] += self.current_bias * beta.sin();
        let mut wind = stream_rng(derive_seed(master, FORECAST_STREAMS[3]));
        sea.wind.speed *= 1.0 + sign(&mut wind) * self.wind_speed_error;
        sea.wind.direction_deg += sign(&mut wind) * self.wind_direction_error_deg;
        sea
    }

    /// The drift field of the forecast sea.
    pub fn drift_field(&self, truth: &SeaConfig, centre: [f64; 2], master: u64) -> DriftField {
        let sea = self.forecast_sea(truth, centre, master);
        DriftField {
            sea: Sea::new(&sea),
            leeway: leeway(&sea).0,
            noise_std: sea.drift_noise_std,
        }
    }

    /// The error the forecast states (module docs): the wave part from the
    /// amplitude and direction errors; the persistent part per axis from the
    /// current bias, the wind errors' effect on the leeway and the unknown
    /// crosswind leeway, each of random direction (so half its square per
    /// axis), unless `stated_drift_std` sets it.
    pub fn stated_error(&self, truth: &SeaConfig) -> StatedError {
        let base = self.sea.as_ref().unwrap_or(truth);
        let (down, cross) = leeway(base);
        let l = down[0].hypot(down[1]);
        let th = self.direction_error_deg.to_radians();
        let chord = |a: f64| 2.0 * (0.5 * a).sin();
        let wave_relative = self.amplitude_error.hypot(chord(th));
        let wind = l * self
            .wind_speed_error
            .hypot(chord(self.wind_direction_error_deg.to_radians()));
        let persistent = (0.5 * (self.current_bias.powi(2) + wind * wind + cross * cross)).sqrt();
        StatedError {
            wave_relative,
            persistent_std: self.stated_drift_std.unwrap_or(persistent),
        }
    }
}
