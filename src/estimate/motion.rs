//! The filter's prediction, with or without the forecast drift
//! (`estimator.motion = "drift-aware"`, issue 27; docs/MODEL-NOTES.md,
//! "Drift-aware prediction").
//!
//! A [`Motion`] is a linear residual model ([`KalmanModel`]: `F`, `Q`) and,
//! for `drift-aware`, the forecast's drift field `v_f` ([`DriftField`]). One
//! step from `τ` (time `t = τ·δt`) moves the mean by the forecast drift
//! evaluated at the estimate, then by the residual model:
//!
//! ```text
//! m' = F m + [v_f(m_xy, t)·δt; 0],    P' = F P Fᵀ + Q
//! ```
//!
//! (MODEL.md §2 is an explicit Euler step at the castaway's position, so with a
//! perfect forecast and a perfect estimate the prediction is the truth.) The
//! covariance recursion does not depend on the mean, so the MPC's covariance
//! algebra and every admissible bound of `bnb` are those of the linear model;
//! the drift enters the problem as the per-step displacements of each target's
//! predicted mean ([`Motion::displacements`], `TargetPrior::drift`), and the
//! evaluator adds them after `F m` exactly as [`Motion::predict_mean`] does,
//! so the filter, the clustering and the MPC predict the same means bit for bit.
//!
//! The residual's noise is derived ([`residual_model`]), not tuned: per axis, a
//! white velocity error of variance
//!
//! ```text
//! σ_w² = ε²·V²/2 + s²·G²/2 + σ_n²
//! ```
//!
//! (`V²` and `G²` the time-mean square wave speed and square Frobenius norm of
//! the wave velocity's Jacobian, [`DriftField::wave_moments`], averaged over
//! the path on which the forecast drifts the datum during the mission,
//! [`mission_moments`];
//! `ε` the forecast's stated relative wave error; `s` = `estimator.cue_std`,
//! the position error at which the drift is evaluated; `σ_n` the forecast sea's
//! drift noise), and a persistent velocity error of spread `σ_p` per axis (the
//! stated current and leeway error). `random-walk`: `Q_pp = (σ_w² + σ_p²)·δt²`
//! (`rw_std² = (σ_w² + σ_p²)·δt`). `damped`: the velocity state is the drift the
//! forecast misses, an Ornstein–Uhlenbeck process of spread `σ_p` (floored at
//! 1 cm/s so `P` stays invertible) and time constant `forecast.error_time`,
//! with `σ_w²·δt²` added to `Q_pp`, and its initial velocity variance `σ_p²`.

use std::sync::Arc;

use nalgebra::Vector4;

use crate::estimate::kalman::{Estimate, KalmanModel};
use crate::estimate::{EstimatorConfig, MotionModel, Residual};
use crate::model::forecast::{DriftField, StatedError};

/// The smallest velocity spread of the `damped` residual (m/s).
pub const MIN_RESIDUAL_VELOCITY_STD: f64 = 0.01;

/// One step of prediction (module docs).
#[derive(Debug, Clone)]
pub struct Motion {
    /// The linear (residual) model: `F`, `Q`.
    pub kalman: KalmanModel,
    /// The forecast drift, for `drift-aware`.
    pub field: Option<Arc<DriftField>>,
}

/// The derived noise of a `drift-aware` residual, per axis (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualNoise {
    /// `σ_w`: the white velocity error.
    pub white_std: f64,
    /// `σ_p`: the persistent velocity error.
    pub persistent_std: f64,
}

/// The wave moments ([`DriftField::wave_moments`]) averaged over the points
/// the forecast drifts the datum through in `steps` steps of `dt` (the
/// forecast's own expectation of where the castaways will be; no truth).
pub fn mission_moments(field: &DriftField, datum: [f64; 2], dt: f64, steps: usize) -> (f64, f64) {
    let mut p = datum;
    let (mut v2, mut g2) = field.wave_moments(p);
    for s in 0..steps {
        let v = field.velocity(p, s as f64 * dt);
        p = [p[0] + v[0] * dt, p[1] + v[1] * dt];
        let (a, b) = field.wave_moments(p);
        v2 += a;
        g2 += b;
    }
    let n = (steps + 1) as f64;
    (v2 / n, g2 / n)
}

/// The derived noise (module docs) of a forecast whose wave moments over the
/// mission are `(v2, g2)` ([`mission_moments`]).
pub fn residual_noise(
    field: &DriftField,
    stated: &StatedError,
    (v2, g2): (f64, f64),
    cue_std: f64,
) -> ResidualNoise {
    let eps = stated.wave_relative;
    let white2 = 0.5 * eps * eps * v2 + 0.5 * cue_std * cue_std * g2 + field.noise_std.powi(2);
    ResidualNoise {
        white_std: white2.sqrt(),
        persistent_std: stated.persistent_std,
    }
}

/// The residual model of `drift-aware` with noise `n` (module docs), and the
/// initial velocity variance it asks for (`damped` only).
pub fn residual_model(
    dt: f64,
    residual: Residual,
    n: &ResidualNoise,
    error_time: f64,
) -> (KalmanModel, Option<f64>) {
    let white_pp = n.white_std * n.white_std * dt * dt;
    match residual {
        Residual::RandomWalk => {
            let rw2 = (n.white_std.powi(2) + n.persistent_std.powi(2)) * dt;
            (KalmanModel::random_walk(dt, rw2.sqrt()), None)
        }
        Residual::Damped => {
            let sv = n.persistent_std.max(MIN_RESIDUAL_VELOCITY_STD);
            let mut k = KalmanModel::damped(dt, error_time, sv);
            k.q[(0, 0)] += white_pp;
            k.q[(1, 1)] += white_pp;
            (k, Some(sv * sv))
        }
    }
}

impl Motion {
    /// A linear model without drift (`cv`, `random-walk`, `damped`).
    pub fn linear(kalman: KalmanModel) -> Motion {
        Motion {
            kalman,
            field: None,
        }
    }

    /// The model `estimator.motion` names; `forecast` gives the drift field
    /// and the noise the forecast implies (used by `drift-aware` only).
    /// Returns the initial velocity variance the model asks for, if any.
    pub fn from_config(
        dt: f64,
        e: &EstimatorConfig,
        forecast: impl FnOnce() -> (DriftField, ResidualNoise, f64),
    ) -> (Motion, Option<f64>) {
        if e.motion != MotionModel::DriftAware {
            return (Motion::linear(KalmanModel::from_config(dt, e)), None);
        }
        let (field, noise, error_time) = forecast();
        let (kalman, v0) = residual_model(dt, e.residual, &noise, error_time);
        (
            Motion {
                kalman,
                field: Some(Arc::new(field)),
            },
            v0,
        )
    }

    /// The forecast displacement over one step from `m` at step `step`.
    #[inline]
    fn drift(&self, m: &Vector4<f64>, step: usize) -> Option<[f64; 2]> {
        let f = self.field.as_ref()?;
        let dt = self.kalman.dt;
        let v = f.velocity([m[0], m[1]], step as f64 * dt);
        Some([v[0] * dt, v[1] * dt])
    }

    /// `F m`, plus the drift over the step from `step` (module docs).
    pub fn predict_mean(&self, m: &Vector4<f64>, step: usize) -> Vector4<f64> {
        let mut out = self.kalman.predict_mean(m);
        if let Some(d) = self.drift(m, step) {
            out[0] += d[0];
            out[1] += d[1];
        }
        out
    }

    /// One prediction of an estimate from step `step`.
    pub fn predict(&self, e: &Estimate, step: usize) -> Estimate {
        Estimate {
            mean: self.predict_mean(&e.mean, step),
            cov: self.kalman.predict_cov(&e.cov),
        }
    }

    /// The drift displacements `d_1 … d_K` of the `K`-step prediction of `m`
    /// from step `step` (`m_k = F m_{k−1} + d_k`), none without a drift field.
    pub fn displacements(&self, m: &Vector4<f64>, step: usize, k: usize) -> Option<Vec<[f64; 2]>> {
        self.field.as_ref()?;
        let mut cur = *m;
        let mut out = Vec::with_capacity(k);
        for s in 0..k {
            let d = self.drift(&cur, step + s).unwrap_or([0.0; 2]);
            cur = self.kalman.predict_mean(&cur);
            cur[0] += d[0];
            cur[1] += d[1];
            out.push(d);
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::drift::{Sea, SeaConfig};
    use crate::model::forecast::ForecastConfig;

    fn field() -> DriftField {
        ForecastConfig::default().drift_field(&SeaConfig::default(), [20.0, 20.0], 1)
    }

    #[test]
    fn with_a_perfect_forecast_the_prediction_of_a_perfect_estimate_is_the_truth() {
        let sea = Sea::new(&SeaConfig::default());
        let n = ResidualNoise {
            white_std: 0.3,
            persistent_std: 0.0,
        };
        let (k, _) = residual_model(1.0, Residual::RandomWalk, &n, 3600.0);
        let m = Motion {
            kalman: k,
            field: Some(Arc::new(field())),
        };
        let mut p = [21.0, 18.5];
        let mut est = Vector4::new(p[0], p[1], 0.0, 0.0);
        for step in 0..50 {
            p = sea.step(p, step as f64, 1.0, [0.0, 0.0]);
            est = m.predict_mean(&est, step);
            assert!((est[0] - p[0]).abs() < 1e-9 && (est[1] - p[1]).abs() < 1e-9);
        }
        // The displacements reproduce the chain of predictions.
        let m0 = Vector4::new(21.0, 18.5, 0.0, 0.0);
        let d = m.displacements(&m0, 7, 4).unwrap();
        let mut cur = m0;
        for (s, dk) in d.iter().enumerate() {
            let next = m.predict_mean(&cur, 7 + s);
            let mut by_d = m.kalman.predict_mean(&cur);
            by_d[0] += dk[0];
            by_d[1] += dk[1];
            assert_eq!(next, by_d);
            cur = next;
        }
    }

    #[test]
    fn the_derived_noise_follows_the_forecast_error_and_the_gradient() {
        let f = field();
        let (v2, g2) = f.wave_moments([20.0, 20.0]);
        // The first source dominates: A = (ωh/2)e^{−wd} ≈ 2.31 m/s at 28.3 m, q ≈ 0.246.
        assert!((v2 - 0.5 * 2.31f64.powi(2)).abs() < 0.1, "{v2}");
        assert!((g2 / v2 - 0.246f64.powi(2)).abs() < 0.01, "{}", g2 / v2);
        let perfect = StatedError {
            wave_relative: 0.0,
            persistent_std: 0.0,
        };
        let n0 = residual_noise(&f, &perfect, (v2, g2), 1.0);
        assert!((n0.white_std - (0.5 * g2).sqrt()).abs() < 1e-12);
        let worse = StatedError {
            wave_relative: 0.2,
            persistent_std: 0.1,
        };
        let n1 = residual_noise(&f, &worse, (v2, g2), 1.0);
        // Over a mission the castaways drift away from the strongest source.
        let (mv2, mg2) = mission_moments(&f, [20.0, 20.0], 1.0, 600);
        assert!(mv2 < v2 && mg2 < g2, "{mv2} {mg2}");
        assert!(n1.white_std > n0.white_std && n1.persistent_std == 0.1);
        let (rw, v0) = residual_model(1.0, Residual::RandomWalk, &n1, 3600.0);
        assert!(v0.is_none());
        assert!((rw.q[(0, 0)] - (n1.white_std.powi(2) + 0.01)).abs() < 1e-12);
        let (d, v0) = residual_model(1.0, Residual::Damped, &n1, 3600.0);
        assert_eq!(v0, Some(0.1f64.powi(2)));
        assert!(d.q[(0, 0)] > n1.white_std.powi(2) && d.vv < 1.0 && d.vv > 0.999);
    }
}
