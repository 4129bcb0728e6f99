//! The per-target Kalman filter on `s = [x, y, vx, vy]` (paper eq. 9, MODEL.md §5)
//! and its three motion models (`estimator.motion`, docs/MODEL-NOTES.md).
//!
//! Every model is a per-axis linear Gauss–Markov model `s' = F s + w`, with
//! `F = [[I, a·I], [0, b·I]]` and `w ~ N(0, Q)`, discretised exactly from its
//! continuous-time form over `δt`:
//!
//! - `cv` (the paper): white acceleration, `a = δt`, `b = 1`,
//!   `Q = σ_a²·[[δt⁴/4·I, δt³/2·I], [δt³/2·I, δt²·I]]` (the paper's discrete
//!   white-noise acceleration form, kept bit for bit);
//! - `random-walk`: the position diffuses, `dx = q dW` with `q` = `rw_std`
//!   (m/√s): `a = 0`, `b = 0`, `Q_pp = q²·δt·I`. The velocity entries carry no
//!   information: their mean stays 0 and their variance is the constant
//!   `Q_vv = q²/δt·I` (the variance of a step's mean velocity), which keeps `P`
//!   invertible for covariance intersection and adds a constant to `tr(P)`;
//! - `damped`: integrated Ornstein–Uhlenbeck velocity, `dv = −v/τ dt + √(2σ_v²/τ) dW`,
//!   `dx = v dt` (τ = `velocity_tau`, σ_v = `velocity_std`, the stationary
//!   velocity spread): with `φ = e^{−δt/τ}`, `a = τ(1 − φ)`, `b = φ`,
//!   `Q_vv = σ_v²(1 − φ²)`, `Q_pv = σ_v²τ(1 − φ)²`,
//!   `Q_pp = 2σ_v²τ[δt − 2τ(1 − φ) + τ(1 − φ²)/2]`.
//!
//! `C = [I 0]`, `R = r²·I₂`. Filters hold no state (as in adskalman-rs): an
//! [`Estimate`] goes in and comes out. The measurement update of the running
//! filter uses the Joseph form; the planning recursion ([`KalmanModel::update_cov`])
//! uses the cheaper standard form, symmetrised, which is algebraically identical.
//! The planning recursion's *expected* update ([`KalmanModel::update_cov_weighted`],
//! `P ← P − γ·K C P`) weights the gain term by the probability `γ` that the
//! measurement happens (MODEL-NOTES.md, "Expected visibility").

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use serde::{Deserialize, Serialize};

use crate::estimate::{EstimatorConfig, MotionModel};

/// Mean and covariance of one target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub mean: Vector4<f64>,
    pub cov: Matrix4<f64>,
}

impl Estimate {
    pub fn position(&self) -> [f64; 2] {
        [self.mean[0], self.mean[1]]
    }
}

/// The filter's process model: time step, the per-axis transition
/// `F = [[1, a], [0, b]]` and `Q`.
///
/// Serialised in frozen instances; `pv`/`vv` are written only when the model is
/// not the constant-velocity one, so instances written before the motion models
/// existed load as that model and re-serialise byte for byte.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "KalmanModelRepr", into = "KalmanModelRepr")]
pub struct KalmanModel {
    pub dt: f64,
    pub q: Matrix4<f64>,
    /// `a`: how much of the velocity a step adds to the position.
    pub pv: f64,
    /// `b`: how much of the velocity a step keeps.
    pub vv: f64,
}

#[derive(Serialize, Deserialize)]
struct KalmanModelRepr {
    dt: f64,
    q: Matrix4<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pv: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    vv: Option<f64>,
}

impl From<KalmanModel> for KalmanModelRepr {
    fn from(k: KalmanModel) -> KalmanModelRepr {
        let cv = k.pv == k.dt && k.vv == 1.0;
        KalmanModelRepr {
            dt: k.dt,
            q: k.q,
            pv: (!cv).then_some(k.pv),
            vv: (!cv).then_some(k.vv),
        }
    }
}

impl From<KalmanModelRepr> for KalmanModel {
    fn from(r: KalmanModelRepr) -> KalmanModel {
        KalmanModel {
            dt: r.dt,
            q: r.q,
            pv: r.pv.unwrap_or(r.dt),
            vv: r.vv.unwrap_or(1.0),
        }
    }
}

/// `f(x) = x − 2(1 − e^{−x}) + (1 − e^{−2x})/2`, the bracket of the damped
/// model's `Q_pp = 2σ_v²τ²·f(δt/τ)`. For `x ≥ 0.02` it is `direct()` (the
/// closed form, as always computed); below, the closed form cancels (its
/// terms are `O(x)` and the result `O(x³)`, so it loses `1/x²` of its digits
/// and even turns negative for `τ ≫ δt`), and the Taylor series
/// `Σ_{n≥3} (−1)ⁿ (2 − 2ⁿ⁻¹) xⁿ/n!` is summed to `x⁹` instead (truncation
/// below 1e-13 relative, as is the closed form's rounding at the switch).
fn damped_position_bracket(x: f64, direct: impl FnOnce() -> f64) -> f64 {
    if x >= 0.02 {
        return direct();
    }
    let mut term = x * x / 2.0; // xⁿ/n! at n = 2
    let mut sum = 0.0;
    for n in 3..=9u32 {
        term *= x / f64::from(n);
        let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
        sum += sign * (2.0 - 2f64.powi(n as i32 - 1)) * term;
    }
    sum
}

/// `Q` with per-axis blocks `[[pp, pv], [pv, vv]]`.
fn per_axis_q(pp: f64, pv: f64, vv: f64) -> Matrix4<f64> {
    #[rustfmt::skip]
    let q = Matrix4::new(
        pp, 0.0, pv, 0.0,
        0.0, pp, 0.0, pv,
        pv, 0.0, vv, 0.0,
        0.0, pv, 0.0, vv,
    );
    q
}

impl KalmanModel {
    /// The paper's constant-velocity model with white-acceleration spread `σ_a`.
    pub fn new(dt: f64, accel_std: f64) -> KalmanModel {
        let s2 = accel_std * accel_std;
        let (a, b, c) = (dt.powi(4) / 4.0 * s2, dt.powi(3) / 2.0 * s2, dt * dt * s2);
        KalmanModel {
            dt,
            q: per_axis_q(a, b, c),
            pv: dt,
            vv: 1.0,
        }
    }

    /// Position random walk with diffusion `rw_std` (m/√s), see the module docs.
    pub fn random_walk(dt: f64, rw_std: f64) -> KalmanModel {
        let q2 = rw_std * rw_std;
        KalmanModel {
            dt,
            q: per_axis_q(q2 * dt, 0.0, q2 / dt),
            pv: 0.0,
            vv: 0.0,
        }
    }

    /// Integrated Ornstein–Uhlenbeck velocity with time constant `tau` (s) and
    /// stationary velocity spread `velocity_std` (m/s), see the module docs.
    pub fn damped(dt: f64, tau: f64, velocity_std: f64) -> KalmanModel {
        let phi = (-dt / tau).exp();
        let s2 = velocity_std * velocity_std;
        let one_m_phi = 1.0 - phi;
        let one_m_phi2 = 1.0 - phi * phi;
        let pp = 2.0
            * s2
            * tau
            * tau
            * damped_position_bracket(dt / tau, || {
                (dt - 2.0 * tau * one_m_phi + 0.5 * tau * one_m_phi2) / tau
            });
        KalmanModel {
            dt,
            q: per_axis_q(pp, s2 * tau * one_m_phi * one_m_phi, s2 * one_m_phi2),
            pv: tau * one_m_phi,
            vv: phi,
        }
    }

    /// The model `estimator.motion` names, with its parameters. `drift-aware`
    /// derives its residual from the forecast
    /// ([`crate::estimate::motion::Motion::from_config`]); without one, its
    /// residual here is the random walk of `rw_std`.
    pub fn from_config(dt: f64, e: &EstimatorConfig) -> KalmanModel {
        match e.motion {
            MotionModel::Cv => KalmanModel::new(dt, e.accel_std),
            MotionModel::RandomWalk | MotionModel::DriftAware => {
                KalmanModel::random_walk(dt, e.rw_std)
            }
            MotionModel::Damped => KalmanModel::damped(dt, e.velocity_tau, e.velocity_std),
        }
    }

    /// The transition matrix `F`.
    pub fn transition(&self) -> Matrix4<f64> {
        let (a, b) = (self.pv, self.vv);
        #[rustfmt::skip]
        let f = Matrix4::new(
            1.0, 0.0, a, 0.0,
            0.0, 1.0, 0.0, a,
            0.0, 0.0, b, 0.0,
            0.0, 0.0, 0.0, b,
        );
        f
    }

    /// `F m`.
    #[inline]
    pub fn predict_mean(&self, m: &Vector4<f64>) -> Vector4<f64> {
        if self.vv == 1.0 {
            // The constant-velocity model, with the paper's float operations.
            return Vector4::new(m[0] + self.pv * m[2], m[1] + self.pv * m[3], m[2], m[3]);
        }
        Vector4::new(
            m[0] + self.pv * m[2],
            m[1] + self.pv * m[3],
            self.vv * m[2],
            self.vv * m[3],
        )
    }

    /// `F P Fᵀ + Q`, by blocks: with `P = [[Pa, Pb], [Pbᵀ, Pd]]`,
    /// `F P Fᵀ = [[Pa + a(Pb + Pbᵀ) + a²Pd, b(Pb + a·Pd)], [·, b²Pd]]`.
    #[inline]
    pub fn predict_cov(&self, p: &Matrix4<f64>) -> Matrix4<f64> {
        let d = self.pv;
        let mut out = *p;
        for i in 0..2 {
            for j in 0..2 {
                out[(i, j)] =
                    p[(i, j)] + d * (p[(i, j + 2)] + p[(i + 2, j)]) + d * d * p[(i + 2, j + 2)];
                out[(i, j + 2)] = p[(i, j + 2)] + d * p[(i + 2, j + 2)];
                out[(i + 2, j)] = p[(i + 2, j)] + d * p[(i + 2, j + 2)];
            }
        }
        if self.vv != 1.0 {
            let b = self.vv;
            for i in 0..2 {
                for j in 0..2 {
                    out[(i, j + 2)] *= b;
                    out[(i + 2, j)] *= b;
                    out[(i + 2, j + 2)] *= b * b;
                }
            }
        }
        out + self.q
    }

    pub fn predict(&self, e: &Estimate) -> Estimate {
        Estimate {
            mean: self.predict_mean(&e.mean),
            cov: self.predict_cov(&e.cov),
        }
    }

    /// The gain term `K C P` of a position measurement with noise variance `r2`
    /// per axis, `K = P Cᵀ (C P Cᵀ + r²I)⁻¹`.
    #[inline(always)]
    pub fn gain_term(&self, p: &Matrix4<f64>, r2: f64) -> Matrix4<f64> {
        let s = Matrix2::new(p[(0, 0)] + r2, p[(0, 1)], p[(1, 0)], p[(1, 1)] + r2);
        let det = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)];
        let inv = Matrix2::new(s[(1, 1)], -s[(0, 1)], -s[(1, 0)], s[(0, 0)]) / det;
        // P Cᵀ = first two columns of P; C P = first two rows.
        let pct = p.fixed_view::<4, 2>(0, 0).into_owned();
        let k = pct * inv;
        let cp = p.fixed_view::<2, 4>(0, 0).into_owned();
        k * cp
    }

    /// Covariance after a position measurement with noise variance `r2` per axis
    /// (standard form `P − K C P`, symmetrised).
    #[inline(always)]
    pub fn update_cov(&self, p: &Matrix4<f64>, r2: f64) -> Matrix4<f64> {
        let out = p - self.gain_term(p, r2);
        (out + out.transpose()) * 0.5
    }

    /// The expected update `P − γ·K C P` (symmetrised) of a measurement that
    /// happens with probability `γ`: the mean of the updated and the
    /// un-updated covariance, weighted by `γ` and `1 − γ`.
    #[inline(always)]
    pub fn update_cov_weighted(&self, p: &Matrix4<f64>, r2: f64, gamma: f64) -> Matrix4<f64> {
        apply_gain(p, &self.gain_term(p, r2), gamma)
    }

    /// Measurement update with `y` and noise variance `r2` per axis (Joseph form).
    pub fn update(&self, e: &Estimate, y: [f64; 2], r2: f64) -> Estimate {
        let p = &e.cov;
        let s = Matrix2::new(p[(0, 0)] + r2, p[(0, 1)], p[(1, 0)], p[(1, 1)] + r2);
        let det = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)];
        let inv = Matrix2::new(s[(1, 1)], -s[(0, 1)], -s[(1, 0)], s[(0, 0)]) / det;
        let k = p.fixed_view::<4, 2>(0, 0).into_owned() * inv;
        let innov = Vector2::new(y[0] - e.mean[0], y[1] - e.mean[1]);
        let mean = e.mean + k * innov;
        let mut ikc = Matrix4::identity();
        for i in 0..4 {
            ikc[(i, 0)] -= k[(i, 0)];
            ikc[(i, 1)] -= k[(i, 1)];
        }
        let joseph = ikc * p * ikc.transpose() + k * k.transpose() * r2;
        Estimate {
            mean,
            cov: (joseph + joseph.transpose()) * 0.5,
        }
    }

    /// Steady-state posterior `tr(P)` of a target observed every step with noise
    /// variance `r2` (the Riccati floor of MODEL.md §9).
    pub fn riccati_floor(&self, r2: f64) -> f64 {
        let mut p = Matrix4::identity();
        let mut last = f64::INFINITY;
        for _ in 0..100_000 {
            p = self.update_cov(&self.predict_cov(&p), r2);
            let t = p.trace();
            if (t - last).abs() <= 1e-14 * t.max(1.0) {
                break;
            }
            last = t;
        }
        p.trace()
    }
}

/// Moments of `N(m, σ²)` restricted to `[a, b]`: (mean, variance), or `None`
/// when the interval holds (numerically) no mass.
fn truncated_moments(m: f64, sigma: f64, a: f64, b: f64) -> Option<(f64, f64)> {
    use crate::model::gaussian::interval_mass;
    let z = interval_mass(m - 0.5 * (a + b), 0.5 * (b - a), sigma);
    if z < 1e-12 {
        return None;
    }
    let phi = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let (al, be) = ((a - m) / sigma, (b - m) / sigma);
    let (pa, pb) = (phi(al), phi(be));
    let r = (pa - pb) / z;
    let mean = m + sigma * r;
    let var = sigma * sigma * (1.0 + (al * pa - be * pb) / z - r * r);
    Some((mean, var.max(0.0)))
}

/// The *negative information* of a missed detection (`estimator.negative_information`):
/// a camera at `camera` whose footprint has half extents `(lx, ly)` detects a
/// target in its footprint with probability `p_detect`, and did not. The
/// posterior `∝ N(m, P)·(1 − p·1_footprint)` is not Gaussian; it is replaced by
/// the Gaussian with its mean and covariance (moment matching), with the
/// position block kept diagonal by adding `|P_xy|` to both variances (which
/// dominates the matched block), and the velocity moved by regression on the
/// position (`v = m_v + B(x − m_x) + ε`, `B = P_vx P_xx⁻¹`, exact for the moments).
/// Returns the estimate unchanged when the footprint holds less than 1e-9 of
/// the detection probability mass, or when the position block is not diagonal.
pub fn missed_detection(
    e: &Estimate,
    camera: [f64; 3],
    half: (f64, f64),
    p_detect: f64,
) -> Estimate {
    let p = &e.cov;
    let (sxx, syy) = (p[(0, 0)], p[(1, 1)]);
    if p[(0, 1)] != 0.0 || sxx <= 0.0 || syy <= 0.0 || p_detect <= 0.0 {
        return *e;
    }
    let (sx, sy) = (sxx.sqrt(), syy.sqrt());
    let (mx, my) = (e.mean[0], e.mean[1]);
    let (lx, ly) = half;
    let (Some((rx, vx)), Some((ry, vy))) = (
        truncated_moments(mx, sx, camera[0] - lx, camera[0] + lx),
        truncated_moments(my, sy, camera[1] - ly, camera[1] + ly),
    ) else {
        return *e;
    };
    use crate::model::gaussian::interval_mass;
    let mass = interval_mass(mx - camera[0], lx, sx) * interval_mass(my - camera[1], ly, sy);
    let q = p_detect * mass;
    if !(1e-9..1.0).contains(&q) {
        return *e;
    }
    let w = 1.0 - q;
    // Moments of the mixture (1/w)·[N(m, P) − q·N restricted to the footprint].
    let ex = (mx - q * rx) / w;
    let ey = (my - q * ry) / w;
    let exx = (sxx + mx * mx - q * (vx + rx * rx)) / w - ex * ex;
    let eyy = (syy + my * my - q * (vy + ry * ry)) / w - ey * ey;
    let exy = (mx * my - q * rx * ry) / w - ex * ey;
    let c_new = Matrix2::new(exx.max(0.0) + exy.abs(), 0.0, 0.0, eyy.max(0.0) + exy.abs());
    // Velocity by regression on the position.
    let pxx = Matrix2::new(sxx, 0.0, 0.0, syy);
    let pvx = p.fixed_view::<2, 2>(2, 0).into_owned();
    let pvv = p.fixed_view::<2, 2>(2, 2).into_owned();
    let b = pvx * Matrix2::new(1.0 / sxx, 0.0, 0.0, 1.0 / syy);
    let dpos = Vector2::new(ex - mx, ey - my);
    let v = Vector2::new(e.mean[2], e.mean[3]) + b * dpos;
    let cvx = b * c_new;
    let cvv = pvv - b * pxx * b.transpose() + b * c_new * b.transpose();
    let mut cov = Matrix4::zeros();
    cov.fixed_view_mut::<2, 2>(0, 0).copy_from(&c_new);
    cov.fixed_view_mut::<2, 2>(2, 0).copy_from(&cvx);
    cov.fixed_view_mut::<2, 2>(0, 2).copy_from(&cvx.transpose());
    cov.fixed_view_mut::<2, 2>(2, 2).copy_from(&cvv);
    let cov = (cov + cov.transpose()) * 0.5;
    if !cov.iter().all(|x| x.is_finite()) || cov.cholesky().is_none() {
        return *e;
    }
    Estimate {
        mean: Vector4::new(ex, ey, v[0], v[1]),
        cov,
    }
}

/// `P − γ·D` symmetrised, with `D` a gain term ([`KalmanModel::gain_term`]).
/// With `γ = 1` it is bit for bit [`KalmanModel::update_cov`].
#[inline(always)]
pub fn apply_gain(p: &Matrix4<f64>, d: &Matrix4<f64>, gamma: f64) -> Matrix4<f64> {
    let out = p - d * gamma;
    (out + out.transpose()) * 0.5
}

/// `tr(apply_gain(p, d, γ))`, bit for bit, from the diagonals alone (the
/// symmetrisation leaves a diagonal entry unchanged, and the sum runs in the
/// order of nalgebra's `trace`).
#[inline]
pub fn apply_gain_trace(p: &Matrix4<f64>, d: &Matrix4<f64>, gamma: f64) -> f64 {
    let mut t = 0.0;
    for i in 0..4 {
        t += p[(i, i)] - d[(i, i)] * gamma;
    }
    t
}

/// Whether a symmetric matrix is positive definite (Cholesky succeeds).
pub fn is_spd(p: &Matrix4<f64>) -> bool {
    (p - p.transpose()).abs().max() <= 1e-9 * p.abs().max().max(1.0) && p.cholesky().is_some()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_damped_position_noise_is_accurate_and_positive_for_any_time_constant() {
        // The series and the closed form agree where both are accurate.
        for x in [0.005, 0.01, 0.019, 0.0199] {
            let direct = x - 2.0 * (-f64::exp_m1(-x)) + 0.5 * (-f64::exp_m1(-2.0 * x));
            let series = damped_position_bracket(x, || unreachable!());
            assert!(
                (series - direct).abs() <= 1e-9 * direct,
                "{x}: {series} vs {direct}"
            );
        }
        // Far below the switch the closed form fails; the series is x³/3 to leading order.
        for tau in [1e2, 1e4, 1e6] {
            let k = KalmanModel::damped(0.01, tau, 1.0);
            let x: f64 = 0.01 / tau;
            let want =
                2.0 * tau * tau * (x.powi(3) / 3.0 - x.powi(4) / 4.0 + 7.0 * x.powi(5) / 60.0);
            assert!(k.q[(0, 0)] > 0.0, "τ = {tau}: {}", k.q[(0, 0)]);
            assert!((k.q[(0, 0)] - want).abs() <= 1e-9 * want, "τ = {tau}");
            let (pp, pv, vv) = (k.q[(0, 0)], k.q[(0, 2)], k.q[(2, 2)]);
            assert!(pp * vv - pv * pv >= -1e-9 * pp * vv, "τ = {tau}: Q not PSD");
        }
    }

    #[test]
    fn one_predict_and_update_by_hand() {
        let kf = KalmanModel::new(1.0, 1.0);
        let e = Estimate {
            mean: Vector4::new(1.0, 2.0, 0.5, -0.5),
            cov: Matrix4::identity(),
        };
        let p = kf.predict(&e);
        assert_eq!(p.mean, Vector4::new(1.5, 1.5, 0.5, -0.5));
        // Position variance 1 + 1 + 1/4, cross 1 + 1/2, velocity 1 + 1.
        assert!((p.cov[(0, 0)] - 2.25).abs() < 1e-15);
        assert!((p.cov[(0, 2)] - 1.5).abs() < 1e-15);
        assert!((p.cov[(2, 2)] - 2.0).abs() < 1e-15);
        assert_eq!(p.cov[(0, 1)], 0.0);
        // Update with y = (2, 1), r² = 0.25: per axis S = 2.5, K = (0.9, 0.6).
        let u = kf.update(&p, [2.0, 1.0], 0.25);
        assert!((u.mean[0] - (1.5 + 0.9 * 0.5)).abs() < 1e-12);
        assert!((u.mean[2] - (0.5 + 0.6 * 0.5)).abs() < 1e-12);
        assert!((u.mean[1] - (1.5 - 0.9 * 0.5)).abs() < 1e-12);
        // P'xx = 2.25 − 0.9·2.25 = 0.225; P'xv = 1.5 − 0.9·1.5 = 0.15; P'vv = 2 − 0.6·1.5 = 1.1.
        assert!((u.cov[(0, 0)] - 0.225).abs() < 1e-12);
        assert!((u.cov[(0, 2)] - 0.15).abs() < 1e-12);
        assert!((u.cov[(2, 2)] - 1.1).abs() < 1e-12);
        let fast = kf.update_cov(&p.cov, 0.25);
        assert!((fast - u.cov).abs().max() < 1e-12);
    }

    /// `(F, Q)` of two steps of `m`: `F₂ = F F`, `Q₂ = F Q Fᵀ + Q`.
    fn twice(m: &KalmanModel) -> (Matrix4<f64>, Matrix4<f64>) {
        let f = m.transition();
        (f * f, f * m.q * f.transpose() + m.q)
    }

    #[test]
    fn random_walk_and_damped_are_exact_discretisations() {
        // Exact discretisations compose: two steps of δt/2 are one step of δt
        // (the paper's discrete white-noise CV model is not, and is kept as is).
        for (half, full) in [
            (
                KalmanModel::damped(0.5, 0.5, 0.7),
                KalmanModel::damped(1.0, 0.5, 0.7),
            ),
            (
                KalmanModel::damped(0.25, 3.0, 1.5),
                KalmanModel::damped(0.5, 3.0, 1.5),
            ),
        ] {
            let (f2, q2) = twice(&half);
            assert!((f2 - full.transition()).abs().max() < 1e-14);
            assert!((q2 - full.q).abs().max() < 1e-14, "{q2} vs {}", full.q);
        }
        let (half, full) = (
            KalmanModel::random_walk(0.5, 0.71),
            KalmanModel::random_walk(1.0, 0.71),
        );
        let (f2, q2) = twice(&half);
        assert_eq!(f2, full.transition());
        // Position block composes; the velocity entries are the constant q²/δt.
        assert!((q2[(0, 0)] - full.q[(0, 0)]).abs() < 1e-15);
        assert!((full.q[(2, 2)] - 0.71 * 0.71).abs() < 1e-15);
        // A long time constant tends to constant velocity with white velocity noise.
        let slow = KalmanModel::damped(1.0, 1e6, 1.0);
        assert!((slow.pv - 1.0).abs() < 1e-6 && (slow.vv - 1.0).abs() < 1e-6);
        // The CV model keeps the paper's float operations.
        let cv = KalmanModel::new(1.0, 1.0);
        let e = Estimate {
            mean: Vector4::new(1.0, 2.0, 0.3, -0.2),
            cov: Matrix4::identity() * 2.0,
        };
        assert_eq!(cv.predict_mean(&e.mean), Vector4::new(1.3, 1.8, 0.3, -0.2));
    }

    #[test]
    fn weighted_updates_reduce_to_the_update_bit_for_bit() {
        let kf = KalmanModel::new(1.0, 1.0);
        let mut p = Matrix4::identity();
        for _ in 0..3 {
            p = kf.predict_cov(&p);
        }
        p[(0, 2)] += 0.1;
        p[(2, 0)] += 0.1;
        let r2 = 0.04;
        assert_eq!(kf.update_cov_weighted(&p, r2, 1.0), kf.update_cov(&p, r2));
        let d = kf.gain_term(&p, r2);
        for g in [0.0, 1e-300, 0.3, 0.875, 1.0] {
            let m = apply_gain(&p, &d, g);
            assert_eq!(apply_gain_trace(&p, &d, g), m.trace());
            assert!(m.trace() <= p.trace());
        }
        // γ interpolates the trace between no update and the full update.
        let mid = apply_gain(&p, &d, 0.5).trace();
        assert!((mid - 0.5 * (p.trace() + kf.update_cov(&p, r2).trace())).abs() < 1e-12);
    }

    #[test]
    fn a_missed_detection_pushes_the_estimate_out_of_the_footprint() {
        let e = Estimate {
            mean: Vector4::new(2.0, 0.0, 0.0, 0.0),
            cov: Matrix4::from_diagonal(&Vector4::new(4.0, 4.0, 1.0, 1.0)),
        };
        let half = (3.0, 3.0);
        // Footprint centred at the origin: the mean moves away from it (+x), and
        // the position spread grows along x (the mass left is in the far tail).
        let m = missed_detection(&e, [0.0, 0.0, 30.0], half, 0.8);
        assert!(m.mean[0] > 2.5, "{}", m.mean);
        assert!(m.mean[1].abs() < 1e-12);
        assert!(m.cov[(0, 0)] > 0.0 && m.cov[(0, 1)] == 0.0);
        assert!(crate::estimate::kalman::is_spd(&m.cov));
        // A footprint far from the target carries no information.
        assert_eq!(missed_detection(&e, [100.0, 0.0, 30.0], half, 0.8), e);
        // A centred miss keeps the mean and widens the distribution.
        let c = Estimate {
            mean: Vector4::zeros(),
            ..e
        };
        let m = missed_detection(&c, [0.0, 0.0, 30.0], half, 0.8);
        assert!(m.mean.norm() < 1e-9);
        assert!(m.cov[(0, 0)] > 4.0 && m.cov[(1, 1)] > 4.0);
        // Velocity correlated with the position moves by regression.
        let mut corr = e;
        corr.cov[(0, 2)] = 0.5;
        corr.cov[(2, 0)] = 0.5;
        let m = missed_detection(&corr, [0.0, 0.0, 30.0], half, 0.8);
        assert!(m.mean[2] > 0.0, "{}", m.mean);
    }

    #[test]
    fn riccati_floor_is_a_fixed_point() {
        let kf = KalmanModel::new(1.0, 1.0);
        let r2 = (0.005f64 * 25.0 / 0.875).powi(2);
        let floor = kf.riccati_floor(r2);
        assert!(floor > 0.0 && floor < 2.0, "floor {floor}");
    }
}
